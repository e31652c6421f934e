//! Evaluations on the actors (`distributed.eval_on_actors`): the learner hands each periodic
//! evaluation, and each final test split, whole to one actor (local, or on an actor host) with
//! the weights of its evaluation point, and trains on while it runs.
//!
//! - One evaluation never spans actors: its episodes run in one batch that shrinks as they end,
//!   as in the learner, so the same weights give the same bits (a batch of one row differs
//!   from a row of a larger batch in libtorch).
//! - Requests go round-robin over the local actors and the actor hosts' actors heard from
//!   lately (the learner host's bridge relays theirs); a local actor with a request
//!   outstanding is excused from the round (round.rs) until it reports.
//! - A request whose actor died (the supervisor restarted it) or that is not answered in time
//!   is issued again to the next actor (the result is the same: same weights, same seed); after
//!   [`MAX_ATTEMPTS`] tries the learner evaluates the kept weights itself. In time means within
//!   [`timeout`] until an evaluation of as many episodes has been answered, then within
//!   [`ANSWERED_FACTOR`] times the longest such answer (at least [`ANSWERED_FLOOR`]): a hung
//!   actor holds the metrics rows behind its evaluation for seconds, not minutes.
//! - No request goes to a straggler (stragglers.rs) while another actor can take it.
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

/// Once an evaluation of as many episodes has been answered, a try may take this many times
/// the longest answer: evaluations get shorter as the policy learns, and this machine's speed
/// drifts by 2-4x within hours.
pub const ANSWERED_FACTOR: u32 = 4;

/// The least time a try is given once the answered rule applies.
pub const ANSWERED_FLOOR: Duration = Duration::from_secs(10);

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
    /// The local actors first, then the actor hosts' actors heard from lately.
    actors: Vec<u32>,
    local: usize,
    next_actor: usize,
    next_request: u64,
    jobs: BTreeMap<Job, Pending>,
    /// Every request id issued, with its job: a late report of an earlier try counts as well.
    requests: HashMap<u64, Job>,
    max_episode_steps: u32,
    queue: usize,
    /// The longest answered try so far, by its number of episodes.
    answered: BTreeMap<u32, Duration>,
    /// Actors no request is given to while another can take it (stragglers).
    avoid: std::collections::BTreeSet<u32>,
    /// Actor hosts' actors that declined a request: never given another.
    declining: std::collections::BTreeSet<u32>,
    /// Local actors heard from since they (re)started.
    heard: std::collections::BTreeSet<u32>,
}

impl Evals {
    pub fn new(actors: impl IntoIterator<Item = u32>, max_episode_steps: u32, queue: usize) -> Evals {
        let actors: Vec<u32> = actors.into_iter().collect();
        Evals {
            local: actors.len(),
            actors,
            next_actor: 0,
            next_request: 1,
            jobs: BTreeMap::new(),
            requests: HashMap::new(),
            max_episode_steps,
            queue: queue.max(1),
            answered: BTreeMap::new(),
            avoid: Default::default(),
            declining: Default::default(),
            heard: Default::default(),
        }
    }

    /// The actor hosts' actors that may be given evaluations besides the local ones (those
    /// heard from lately); a job issued to one that drops out expires as any other.
    pub fn set_remote(&mut self, remote: impl IntoIterator<Item = u32>) {
        self.actors.truncate(self.local);
        for id in remote {
            if !self.actors.contains(&id) && !self.declining.contains(&id) {
                self.actors.push(id);
            }
        }
        self.next_actor %= self.actors.len().max(1);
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
            if self.outstanding() >= self.queue {
                break;
            }
            let n = self.actors.len();
            let Some(pick) = self.pick(&self.jobs[&job].tried) else { break };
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

    /// The position of the actor a job goes to next, counting on from the last one given a
    /// job, among those that can take one (see [`Evals::heard`]): one it has not tried and not
    /// avoided, else one not avoided, else one not tried, else any; `None` when none can.
    fn pick(&self, tried: &[u32]) -> Option<usize> {
        let n = self.actors.len();
        let order = || (0..n).map(|k| (self.next_actor + k) % n).filter(|&i| i >= self.local || self.heard.contains(&self.actors[i]));
        let fresh = |i: &usize| !tried.contains(&self.actors[*i]);
        let free = |i: &usize| !self.avoid.contains(&self.actors[*i]);
        order().find(|i| fresh(i) && free(i)).or_else(|| order().find(free)).or_else(|| order().find(fresh)).or_else(|| order().next())
    }

    /// A local actor sent a trajectory: it is running and subscribed to the requests, which
    /// keep no history, so only from now on may it be given one (a request published before
    /// an actor subscribed would be lost and cost its whole timeout). Actor hosts' actors are
    /// given requests only while heard from ([`Evals::set_remote`]).
    pub fn heard(&mut self, actor: u32) {
        self.heard.insert(actor);
    }

    /// Takes in a report: the job it answers, if that job is still open (a second answer of a
    /// job issued twice is the same result, and dropped).
    pub fn reported(&mut self, request_id: u64) -> Option<Job> {
        self.reported_at(request_id, Instant::now())
    }

    fn reported_at(&mut self, request_id: u64, now: Instant) -> Option<Job> {
        let job = *self.requests.get(&request_id)?;
        let p = self.jobs.remove(&job)?;
        if let Some((_, at)) = p.issued {
            let took = now.saturating_duration_since(at);
            let longest = self.answered.entry(p.work.episodes).or_default();
            *longest = (*longest).max(took);
        }
        Some(job)
    }

    /// `actor` declined request `request_id` (it runs no evaluations): the job is issued again
    /// at once, and `actor` is never given another.
    pub fn declined(&mut self, request_id: u64, actor: u32) {
        self.declining.insert(actor);
        if let Some(pos) = self.actors[self.local..].iter().position(|&a| a == actor) {
            self.actors.remove(self.local + pos);
        }
        self.next_actor %= self.actors.len().max(1);
        let Some(&job) = self.requests.get(&request_id) else { return };
        if let Some(p) = self.jobs.get_mut(&job) {
            if p.issued.is_some_and(|(a, _)| a == actor) {
                p.issued = None;
                // A decline is not a try: the job keeps its tries for actors that evaluate.
                p.tried.retain(|&a| a != actor);
            }
        }
    }

    /// Whether requests avoid `actor` while another actor can take them.
    pub fn avoid(&mut self, actor: u32, avoid: bool) {
        if avoid {
            self.avoid.insert(actor);
        } else {
            self.avoid.remove(&actor);
        }
    }

    /// How long a try of `episodes` episodes may take.
    pub fn limit(&self, episodes: u32) -> Duration {
        let first = timeout(episodes, self.max_episode_steps);
        match self.answered.get(&episodes) {
            Some(&longest) => (longest * ANSWERED_FACTOR).max(ANSWERED_FLOOR).min(first),
            None => first,
        }
    }

    /// `actor` was restarted: what it was running is issued again (to another actor first),
    /// and it gets none until it is heard again.
    pub fn restarted(&mut self, actor: u32) {
        self.heard.remove(&actor);
        for (job, p) in self.jobs.iter_mut() {
            if p.issued.is_some_and(|(a, _)| a == actor) {
                tracing::warn!(?job, actor, "the actor evaluating died; issuing the evaluation again");
                p.issued = None;
            }
        }
    }

    /// Jobs outstanding past their [`Evals::limit`] are issued again.
    pub fn expire(&mut self, now: Instant) {
        let limits: BTreeMap<u32, Duration> = self.jobs.values().map(|p| (p.work.episodes, self.limit(p.work.episodes))).collect();
        for (job, p) in self.jobs.iter_mut() {
            if let Some((actor, at)) = p.issued {
                if now.saturating_duration_since(at) > limits[&p.work.episodes] {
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

/// Metrics rows waiting for their evaluation, written in order of their points; each keeps
/// the work of its evaluation, for a checkpoint's `evals.bin`, until it is written.
#[derive(Default)]
pub struct RowQueue {
    rows: BTreeMap<u64, (RowStats, Work, Option<EvalSummary>)>,
}

impl RowQueue {
    pub fn push(&mut self, row: RowStats, work: Work) {
        self.rows.insert(row.at, (row, work, None));
    }

    /// The evaluation of point `at` is in.
    pub fn done(&mut self, at: u64, r: EvalSummary) {
        if let Some(e) = self.rows.get_mut(&at) {
            e.2 = Some(r);
        }
    }

    /// The rows that can be written now: from the oldest point on, as long as each is done.
    pub fn ready(&mut self) -> Vec<(RowStats, EvalSummary)> {
        let mut out = Vec::new();
        while let Some(e) = self.rows.first_entry() {
            if e.get().2.is_none() {
                break;
            }
            let (row, _, r) = e.remove();
            out.push((row, r.expect("checked")));
        }
        out
    }

    /// The rows not written yet with their evaluations' work, oldest point first.
    pub fn rows(&self) -> impl Iterator<Item = (&RowStats, &Work)> {
        self.rows.values().map(|(row, work, _)| (row, work))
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
        let oldest = |q: &RowQueue| q.rows().next().map(|(row, _)| row.at);
        for at in [100, 200, 300] {
            q.push(RowStats::for_test(at), work(50));
        }
        // Evaluation 200 and 300 finish before 100: nothing is written yet.
        q.done(300, summary(0.3));
        q.done(200, summary(0.2));
        assert!(q.ready().is_empty());
        assert_eq!(oldest(&q), Some(100));
        q.done(100, summary(0.1));
        let rows: Vec<(u64, f64)> = q.ready().into_iter().map(|(row, r)| (row.at, r.success_rate)).collect();
        assert_eq!(rows, [(100, 0.1), (200, 0.2), (300, 0.3)]);
        assert!(q.is_empty() && oldest(&q).is_none());
        // A later point waits only for the ones before it.
        q.push(RowStats::for_test(400), work(50));
        q.push(RowStats::for_test(500), work(50));
        q.done(400, summary(0.4));
        assert_eq!(q.ready().len(), 1);
        assert_eq!(oldest(&q), Some(500));
    }

    #[test]
    fn actor_hosts_actors_take_turns_and_one_that_declines_is_never_asked_again() {
        let t0 = Instant::now();
        let mut e = Evals::new([0, 1], 12, 2);
        e.set_remote([100, 101]);
        assert_eq!(e.actors, [0, 1, 100, 101]);
        e.set_remote([101, 0]);
        assert_eq!(e.actors, [0, 1, 101], "a local id is not added twice; 100 went quiet");
        e.add(Job::Row(100), work(50));
        let id = issue_by_hand(&mut e, Job::Row(100), 101, t0);
        e.declined(id, 101);
        let p = &e.jobs[&Job::Row(100)];
        assert!(p.issued.is_none() && p.tried.is_empty(), "waiting again, with every try left");
        assert_eq!(e.actors, [0, 1]);
        e.set_remote([100, 101]);
        assert_eq!(e.actors, [0, 1, 100], "101 declined: never again");
        // A local actor is never dropped by a decline.
        e.declined(id, 0);
        assert_eq!(e.actors, [0, 1, 100]);
    }

    #[test]
    fn a_timeout_grows_with_the_episodes() {
        assert!(timeout(100, 12) > timeout(50, 12));
        assert!(timeout(1, 1) >= Duration::from_secs(60));
    }

    fn work(episodes: u32) -> Work {
        Work { salt: 1, episodes, split: Split::TRAIN, greedy: false, weights_version: 0, at_episodes: 0, weights: Arc::new(Vec::new()) }
    }

    /// Issues `job` by hand (no publisher): as `issue` would, to `actor` at `at`.
    fn issue_by_hand(e: &mut Evals, job: Job, actor: u32, at: Instant) -> u64 {
        let id = e.next_request;
        e.next_request += 1;
        let p = e.jobs.get_mut(&job).unwrap();
        p.issued = Some((actor, at));
        p.tried.push(actor);
        e.requests.insert(id, job);
        id
    }

    #[test]
    fn once_an_evaluation_is_answered_a_try_of_its_size_gets_a_multiple_of_the_longest_answer() {
        let t0 = Instant::now();
        let mut e = Evals::new([0, 1], 12, 2);
        assert_eq!(e.limit(50), timeout(50, 12));
        e.add(Job::Row(100), work(50));
        let id = issue_by_hand(&mut e, Job::Row(100), 0, t0);
        assert_eq!(e.reported_at(id, t0 + Duration::from_secs(5)), Some(Job::Row(100)));
        assert_eq!(e.limit(50), Duration::from_secs(20), "4 x the 5 s answer");
        assert_eq!(e.limit(100), timeout(100, 12), "another size keeps the first rule");
        // A shorter answer does not lower it; a quick one is held at the floor.
        e.add(Job::Row(200), work(50));
        let id = issue_by_hand(&mut e, Job::Row(200), 1, t0);
        e.reported_at(id, t0 + Duration::from_secs(1));
        assert_eq!(e.limit(50), Duration::from_secs(20));
        let mut q = Evals::new([0], 12, 2);
        q.add(Job::Row(100), work(50));
        let id = issue_by_hand(&mut q, Job::Row(100), 0, t0);
        q.reported_at(id, t0 + Duration::from_millis(100));
        assert_eq!(q.limit(50), ANSWERED_FLOOR);
        // A try past its limit is issued again.
        q.add(Job::Row(300), work(50));
        issue_by_hand(&mut q, Job::Row(300), 0, t0);
        q.expire(t0 + ANSWERED_FLOOR - Duration::from_millis(1));
        assert!(q.busy(0));
        q.expire(t0 + ANSWERED_FLOOR + Duration::from_millis(1));
        assert!(!q.busy(0));
    }

    #[test]
    fn requests_go_round_robin_to_untried_actors_and_avoid_stragglers() {
        let mut e = Evals::new([0, 1, 2], 12, 2);
        [0, 1, 2].into_iter().for_each(|a| e.heard(a));
        assert_eq!(e.pick(&[]), Some(0));
        assert_eq!(e.pick(&[0]), Some(1));
        e.avoid(1, true);
        assert_eq!(e.pick(&[0]), Some(2), "1 is a straggler");
        assert_eq!(e.pick(&[0, 2]), Some(0), "tried, but not a straggler");
        e.avoid(0, true);
        e.avoid(2, true);
        assert_eq!(e.pick(&[0]), Some(1), "every actor avoided: one not tried");
        e.avoid(1, false);
        e.next_actor = 2;
        assert_eq!(e.pick(&[]), Some(1));
    }

    #[test]
    fn a_local_actor_gets_requests_only_once_heard_since_it_started() {
        let mut e = Evals::new([0, 1], 12, 2);
        assert_eq!(e.pick(&[]), None, "no actor has spoken yet: nothing is issued");
        e.heard(1);
        assert_eq!(e.pick(&[]), Some(1));
        e.heard(0);
        e.restarted(1);
        assert_eq!(e.pick(&[0]), Some(0), "1 restarted and is not heard yet: 0, tried or not");
        e.set_remote([100]);
        assert_eq!(e.pick(&[0]), Some(2), "an actor host's actor listed is one heard lately");
    }
}
