//! Slow and hung actors (`distributed.straggler_timeout_s`, `distributed.hung_actor_timeout_s`).
//!
//! The round rule (round.rs) waits for every own actor's share, so one actor that stops
//! answering (SIGSTOP, a stuck system call, a machine swapping) would hold the learner. The
//! learner therefore times each actor it expects something from (its share of the round, or an
//! evaluation's report) from the last time it heard from it (a trajectory or a report) or from
//! the moment it began to expect something, whichever is later:
//! - silent past the straggler timeout: a straggler. The round goes on without it and the
//!   on-policy batch shrinks to the other actors' shares; each time counts in `perf/stragglers`,
//!   and no new evaluation is handed to it while another actor can take it.
//! - heard from again: waited for again. Its trajectories that arrive late are trained on like
//!   any other. Each carries its behaviour policy's probabilities and version, and ACER's
//!   truncated importance weights correct for the versions it lags (`perf/policy_lag_*`).
//! - silent past the hung-actor timeout: SIGKILLed, and a new actor starts in its place
//!   (`perf/actor_restarts`, like an actor that died). Whatever it was evaluating is issued again.
//!
//! An actor is timed only once it has sent a trajectory since it (re)started: its start-up
//! (libtorch, the world's views) can take long and has its own timeout on the actor's side
//! (`distributed.connect_timeout_s`). An evaluating actor is not replaced while its evaluation
//! is within its time (evals.rs): once that is over, the evaluation goes to another actor and
//! this one's silence is counted from when it was last heard from.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use super::round::Round;

/// Times the actors the round waits for.
#[derive(Debug)]
pub struct Watch {
    straggle_after: Option<Duration>,
    replace_after: Option<Duration>,
    /// Since when each actor the round waits for has been silent.
    silent_since: BTreeMap<u32, Instant>,
    /// Actors that sent a trajectory since they (re)started.
    heard: BTreeSet<u32>,
    straggling: BTreeSet<u32>,
    /// Times an actor became a straggler.
    pub stragglers: u64,
    /// Actors killed and replaced for being silent past the hung-actor timeout.
    pub replaced: u64,
}

fn after(seconds: f32) -> Option<Duration> {
    (seconds > 0.0).then(|| Duration::from_secs_f32(seconds))
}

impl Watch {
    /// Timeouts in seconds; 0 turns either rule off.
    pub fn new(straggler_timeout_s: f32, hung_actor_timeout_s: f32) -> Watch {
        Watch {
            straggle_after: after(straggler_timeout_s),
            replace_after: after(hung_actor_timeout_s),
            silent_since: BTreeMap::new(),
            heard: BTreeSet::new(),
            straggling: BTreeSet::new(),
            stragglers: 0,
            replaced: 0,
        }
    }

    /// A trajectory or an evaluation report of `actor` arrived.
    pub fn heard(&mut self, actor: u32, round: &mut Round) {
        self.heard.insert(actor);
        self.silent_since.remove(&actor);
        if self.straggling.remove(&actor) {
            round.straggling(actor, false);
            tracing::info!(actor, "the straggler is heard from again; the round waits for it again");
        }
    }

    /// `actor` was restarted: it is timed again from its first trajectory.
    pub fn restarted(&mut self, actor: u32, round: &mut Round) {
        self.heard.remove(&actor);
        self.silent_since.remove(&actor);
        if self.straggling.remove(&actor) {
            round.straggling(actor, false);
        }
    }

    pub fn is_straggling(&self, actor: u32) -> bool {
        self.straggling.contains(&actor)
    }

    /// Marks the stragglers at `now` and returns the actors silent past the hung-actor timeout,
    /// which the caller replaces (then calls [`Watch::replaced`]).
    pub fn check(&mut self, now: Instant, round: &mut Round) -> Vec<u32> {
        let mut hung = Vec::new();
        for a in round.actors().to_vec() {
            let evaluating = round.is_excused(a);
            if !self.heard.contains(&a) || !(round.owes(a) || evaluating) {
                self.silent_since.remove(&a);
                if self.straggling.remove(&a) {
                    round.straggling(a, false);
                }
                continue;
            }
            let silent = now.saturating_duration_since(*self.silent_since.entry(a).or_insert(now));
            if self.straggle_after.is_some_and(|t| silent >= t) && self.straggling.insert(a) {
                round.straggling(a, true);
                self.stragglers += 1;
                tracing::warn!(actor = a, silent_s = format!("{:.1}", silent.as_secs_f64()), "a straggler: the round goes on without its share");
            }
            if !evaluating && self.replace_after.is_some_and(|t| silent >= t) {
                hung.push(a);
            }
        }
        hung
    }

    /// `actor` was killed and replaced for being silent.
    pub fn replaced(&mut self, actor: u32, round: &mut Round) {
        self.replaced += 1;
        self.restarted(actor, round);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secs(s: f32) -> Duration {
        Duration::from_secs_f32(s)
    }

    #[test]
    fn a_silent_actor_becomes_a_straggler_then_is_replaced_and_one_heard_from_is_waited_for_again() {
        let t0 = Instant::now();
        let mut r = Round::new([0, 1], 2, 0, 4);
        r.published(1);
        let mut w = Watch::new(2.0, 10.0);
        // Neither has sent anything since it started: start-up is not timed.
        assert!(w.check(t0 + secs(100.0), &mut r).is_empty());
        assert!(!r.complete());
        w.heard(0, &mut r);
        w.heard(1, &mut r);
        r.arrived(1, 1);
        r.arrived(1, 1);
        // Actor 0 owes its share from here on.
        assert!(w.check(t0, &mut r).is_empty());
        assert!(w.check(t0 + secs(1.9), &mut r).is_empty());
        assert!(!r.complete() && !w.is_straggling(0));
        assert!(w.check(t0 + secs(2.0), &mut r).is_empty());
        assert!(w.is_straggling(0) && r.complete(), "the round goes on without it");
        assert_eq!(w.stragglers, 1);
        // Counted once however long it stays silent.
        w.check(t0 + secs(5.0), &mut r);
        assert_eq!(w.stragglers, 1);
        assert_eq!(w.check(t0 + secs(10.0), &mut r), vec![0]);
        w.replaced(0, &mut r);
        assert!(!w.is_straggling(0) && w.replaced == 1);
        // The new actor is not timed before its first trajectory.
        assert!(w.check(t0 + secs(60.0), &mut r).is_empty());
        assert!(!r.complete(), "the round waits for the new actor's share");
    }

    #[test]
    fn a_trajectory_restarts_the_clock_and_an_actor_that_owes_nothing_is_not_timed() {
        let t0 = Instant::now();
        let mut r = Round::new([0], 2, 0, 2);
        r.published(1);
        let mut w = Watch::new(2.0, 0.0);
        w.heard(0, &mut r);
        w.check(t0, &mut r);
        w.check(t0 + secs(3.0), &mut r);
        assert!(w.is_straggling(0));
        // A late trajectory (an older version): heard from, waited for again, timed anew.
        r.arrived(0, 0);
        w.heard(0, &mut r);
        assert!(!w.is_straggling(0) && !r.complete());
        assert!(w.check(t0 + secs(3.5), &mut r).is_empty());
        assert!(w.check(t0 + secs(5.4), &mut r).is_empty() && !w.is_straggling(0));
        // Share sent: nothing owed, nothing timed, and no hung-actor rule at 0.
        r.arrived(0, 1);
        r.arrived(0, 1);
        assert!(w.check(t0 + secs(1000.0), &mut r).is_empty() && !w.is_straggling(0));
        // Evaluating: timed too, from when the evaluation began; a straggler (no new
        // evaluation goes to it) but not replaced while it evaluates.
        r.published(2);
        r.excuse(0, true);
        assert!(w.check(t0 + secs(2000.0), &mut r).is_empty() && !w.is_straggling(0));
        assert!(w.check(t0 + secs(2003.0), &mut r).is_empty() && w.is_straggling(0));
        // Its evaluation went to another actor: owing its share again, it has been silent since
        // t0 + 2000 and is replaced at once.
        r.excuse(0, false);
        let mut w2 = Watch::new(2.0, 10.0);
        w2.heard(0, &mut r);
        w2.check(t0 + secs(2000.0), &mut r);
        r.excuse(0, true);
        assert!(w2.check(t0 + secs(2011.0), &mut r).is_empty(), "not while it evaluates");
        r.excuse(0, false);
        assert_eq!(w2.check(t0 + secs(2011.0), &mut r), vec![0]);
        // A report is a sign of life.
        w2.heard(0, &mut r);
        assert!(w2.check(t0 + secs(2012.0), &mut r).is_empty() && !w2.is_straggling(0));
    }

    #[test]
    fn zero_timeouts_never_straggle_or_replace() {
        let t0 = Instant::now();
        let mut r = Round::new([0], 1, 0, 1);
        let mut w = Watch::new(0.0, 0.0);
        w.heard(0, &mut r);
        w.check(t0, &mut r);
        assert!(w.check(t0 + secs(1e6), &mut r).is_empty() && !w.is_straggling(0));
    }
}
