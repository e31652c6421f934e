//! Evaluations on the actors (`distributed.eval_on_actors`): the learner hands each periodic
//! evaluation, and each final test split, whole to one local actor with the weights of its
//! evaluation point, and trains on while it runs.
//!
//! - One evaluation never spans actors: its episodes run in one batch that shrinks as they end,
//!   as in the learner, so the same weights give the same bits (a batch of one row differs
//!   from a row of a larger batch in libtorch).
//! - Requests go round-robin over the local actors; an actor with a request outstanding is
//!   excused from the round (round.rs) until it reports.
//! - A request whose actor died (the supervisor restarted it) or that is not answered within
//!   [`timeout`] is issued again to the next actor (the result is the same: same weights, same
//!   seed); after [`MAX_ATTEMPTS`] tries the learner evaluates the kept weights itself.
//! - Rows are written in order of their points ([`RowQueue`]), whichever report comes first.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

use navrl::env::Split;
use navrl::eval::EvalSummary;
use navrl::protocol::{EvalRequestPublisher, EvalSpec, SendError};

use crate::train::RowStats;

/// Tries on actors before the learner evaluates itself.
pub const MAX_ATTEMPTS: u32 = 3;

/// How long an actor may take for an evaluation before it is issued again: a minute, plus
/// 50 ms per possible step (`episodes x env.max_episode_steps`; a step renders a picture where
/// views change per visit, a few ms each on one core).
pub fn timeout(episodes: u32, max_episode_steps: u32) -> Duration {
    Duration::from_secs(60) + Duration::from_millis(50) * episodes.saturating_mul(max_episode_steps.max(1))
}

/// What an evaluation stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Job {
    /// The metrics row of this training-episode point.
    Row(u64),
    /// A final test, by split code (`navrl::protocol::split_code`).
    Test(u8),
}

/// One evaluation to run: its settings and the weights it evaluates.
#[derive(Clone, Debug)]
pub struct Work {
    pub salt: u64,
    pub episodes: u32,
    pub split: Split,
    pub greedy: bool,
    pub weights_version: u64,
    pub at_episodes: u64,
    pub weights: Arc<Vec<f32>>,
}

#[derive(Debug)]
struct Pending {
    work: Work,
    /// The actor it is issued to and when; `None`: waiting to be issued.
    issued: Option<(u32, Instant)>,
    /// Actors it was issued to (in order).
    tried: Vec<u32>,
}

/// Evaluations handed to actors, and those waiting for one.
pub struct Evals {
    actors: Vec<u32>,
    next_actor: usize,
    next_request: u64,
    jobs: BTreeMap<Job, Pending>,
    /// Every request id issued, with its job: a late report of an earlier try counts as well.
    requests: HashMap<u64, Job>,
    max_episode_steps: u32,
    queue: usize,
}

impl Evals {
    pub fn new(actors: impl IntoIterator<Item = u32>, max_episode_steps: u32, queue: usize) -> Evals {
        Evals {
            actors: actors.into_iter().collect(),
            next_actor: 0,
            next_request: 1,
            jobs: BTreeMap::new(),
            requests: HashMap::new(),
            max_episode_steps,
            queue: queue.max(1),
        }
    }

    pub fn add(&mut self, job: Job, work: Work) {
        self.jobs.insert(job, Pending { work, issued: None, tried: Vec::new() });
    }

    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }

    /// Whether `actor` has an evaluation outstanding.
    pub fn busy(&self, actor: u32) -> bool {
        self.jobs.values().any(|p| p.issued.is_some_and(|(a, _)| a == actor))
    }

    fn outstanding(&self) -> usize {
        self.jobs.values().filter(|p| p.issued.is_some()).count()
    }

    /// Issues waiting jobs, oldest first, while fewer than the channel's queue are
    /// outstanding; each goes to the next actor in turn, preferring one it has not tried.
    pub fn issue(&mut self, publisher: &mut EvalRequestPublisher) -> Result<(), SendError> {
        let waiting: Vec<Job> = self.jobs.iter().filter(|(_, p)| p.issued.is_none() && p.tried.len() < MAX_ATTEMPTS as usize).map(|(j, _)| *j).collect();
        for job in waiting {
            if self.outstanding() >= self.queue || self.actors.is_empty() {
                break;
            }
            let tried = &self.jobs[&job].tried;
            let n = self.actors.len();
            let pick = (0..n).map(|k| (self.next_actor + k) % n).find(|&i| !tried.contains(&self.actors[i])).unwrap_or(self.next_actor % n);
            self.next_actor = (pick + 1) % n;
            let actor = self.actors[pick];
            let request_id = self.next_request;
            self.next_request += 1;
            let p = self.jobs.get_mut(&job).expect("listed above");
            let w = &p.work;
            let spec = EvalSpec {
                request_id,
                actor_id: actor,
                salt: w.salt,
                episodes: w.episodes,
                split: w.split,
                greedy: w.greedy,
                weights_version: w.weights_version,
                at_episodes: w.at_episodes,
            };
            publisher.publish(&spec, &w.weights)?;
            tracing::debug!(?job, actor, request_id, "evaluation issued");
            p.issued = Some((actor, Instant::now()));
            p.tried.push(actor);
            self.requests.insert(request_id, job);
        }
        Ok(())
    }

    /// Takes in a report: the job it answers, if that job is still open (a second answer of a
    /// job issued twice is the same result, and dropped).
    pub fn reported(&mut self, request_id: u64) -> Option<Job> {
        let job = *self.requests.get(&request_id)?;
        self.jobs.remove(&job)?;
        Some(job)
    }

    /// `actor` was restarted: what it was running is issued again (to another actor first).
    pub fn restarted(&mut self, actor: u32) {
        for (job, p) in self.jobs.iter_mut() {
            if p.issued.is_some_and(|(a, _)| a == actor) {
                tracing::warn!(?job, actor, "the actor evaluating died; issuing the evaluation again");
                p.issued = None;
            }
        }
    }

    /// Jobs outstanding past their [`timeout`] are issued again.
    pub fn expire(&mut self, now: Instant) {
        for (job, p) in self.jobs.iter_mut() {
            if let Some((actor, at)) = p.issued {
                if now.duration_since(at) > timeout(p.work.episodes, self.max_episode_steps) {
                    tracing::warn!(?job, actor, "no evaluation report in time; issuing the evaluation again");
                    p.issued = None;
                }
            }
        }
    }

    /// Jobs no actor answered after [`MAX_ATTEMPTS`] tries, taken out for the learner to run.
    pub fn given_up(&mut self) -> Vec<(Job, Work)> {
        let out: Vec<Job> = self.jobs.iter().filter(|(_, p)| p.issued.is_none() && p.tried.len() >= MAX_ATTEMPTS as usize).map(|(j, _)| *j).collect();
        out.into_iter().map(|j| (j, self.jobs.remove(&j).expect("listed").work)).collect()
    }
}

/// Metrics rows waiting for their evaluation, written in order of their points.
#[derive(Default)]
pub struct RowQueue {
    rows: BTreeMap<u64, (RowStats, Option<EvalSummary>)>,
}

impl RowQueue {
    pub fn push(&mut self, row: RowStats) {
        self.rows.insert(row.at, (row, None));
    }

    /// The evaluation of point `at` is in.
    pub fn done(&mut self, at: u64, r: EvalSummary) {
        if let Some(e) = self.rows.get_mut(&at) {
            e.1 = Some(r);
        }
    }

    /// The rows that can be written now: from the oldest point on, as long as each is done.
    pub fn ready(&mut self) -> Vec<(RowStats, EvalSummary)> {
        let mut out = Vec::new();
        while let Some(e) = self.rows.first_entry() {
            if e.get().1.is_none() {
                break;
            }
            let (row, r) = e.remove();
            out.push((row, r.expect("checked")));
        }
        out
    }

    /// The oldest point not written yet.
    pub fn oldest(&self) -> Option<u64> {
        self.rows.keys().next().copied()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(success: f64) -> EvalSummary {
        EvalSummary { episodes: 1, success_rate: success, mean_return: 0.0, mean_length: 0.0, mean_entropy: 0.0, draws: Default::default() }
    }

    #[test]
    fn rows_are_written_in_order_of_their_points_whichever_finishes_first() {
        let mut q = RowQueue::default();
        for at in [100, 200, 300] {
            q.push(RowStats::for_test(at));
        }
        // Evaluation 200 and 300 finish before 100: nothing is written yet.
        q.done(300, summary(0.3));
        q.done(200, summary(0.2));
        assert!(q.ready().is_empty());
        assert_eq!(q.oldest(), Some(100));
        q.done(100, summary(0.1));
        let rows: Vec<(u64, f64)> = q.ready().into_iter().map(|(row, r)| (row.at, r.success_rate)).collect();
        assert_eq!(rows, [(100, 0.1), (200, 0.2), (300, 0.3)]);
        assert!(q.is_empty() && q.oldest().is_none());
        // A later point waits only for the ones before it.
        q.push(RowStats::for_test(400));
        q.push(RowStats::for_test(500));
        q.done(400, summary(0.4));
        assert_eq!(q.ready().len(), 1);
        assert_eq!(q.oldest(), Some(500));
    }

    #[test]
    fn a_timeout_grows_with_the_episodes() {
        assert!(timeout(100, 12) > timeout(50, 12));
        assert!(timeout(1, 1) >= Duration::from_secs(60));
    }
}
