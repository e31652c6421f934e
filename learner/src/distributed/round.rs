//! When the learner's next on-policy batch is complete. Each actor sends
//! `distributed.trajectories_per_version` trajectories per weights version and then waits; the
//! learner waits until every one of its own actors has sent that share for the version it
//! published last, not merely until it holds a batch's worth of trajectories.
//!
//! Why: an actor stepping several environment copies finishes several trajectories in one
//! step, so one fast actor can fill the batch alone. Training on it at once would leave the
//! other actors to finish their share on weights that are by then one iteration old, and their
//! trajectories would arrive `1 + replay_ratio` updates stale (the policy lag measured 1.5-2.1
//! at 8 copies per actor before this rule). The extra trajectories of a step that overshoots a
//! share are kept for the next batch, so every trajectory still gets exactly one on-policy
//! update, as in the single-process mode.
//!
//! With `distributed.shares_ahead` = k > 0 an actor acts `1 + k` shares per version, so it
//! keeps acting while the learner trains on the share before: acting and learning overlap, and
//! a trajectory is acted with weights up to k iterations old. The learner then counts every
//! trajectory of its own actors, whatever version it acted with, and each publication uses up
//! one share per actor; the arrivals beyond it (the share acted during the training) count
//! towards the next round.
//!
//! An actor running an evaluation for the learner (`distributed.eval_on_actors`) sends no
//! trajectories meanwhile: it is excused, and the round does not wait for its share until it
//! has reported. An actor that owes its share for longer than `distributed.straggler_timeout_s`
//! is a straggler (stragglers.rs): the round goes on without it until it is heard from again.

use std::collections::{BTreeMap, BTreeSet};

/// Trajectories per local actor acted with the newest published version.
#[derive(Debug)]
pub struct Round {
    quota: u64,
    /// Shares an actor may run ahead; 0 counts only the newest version's trajectories.
    ahead: u64,
    version: u64,
    actors: Vec<u32>,
    sent: BTreeMap<u32, u64>,
    /// Actors the round does not wait for (they are evaluating).
    excused: BTreeSet<u32>,
    /// Actors the round does not wait for (silent past the straggler timeout).
    stragglers: BTreeSet<u32>,
}

impl Round {
    /// A round over the learner's own actors; `quota` 0 means actors never wait, and neither
    /// does the learner.
    pub fn new(actors: impl IntoIterator<Item = u32>, quota: u32, ahead: u32) -> Round {
        Round { quota: quota as u64, ahead: ahead as u64, version: 0, actors: actors.into_iter().collect(), sent: BTreeMap::new(), excused: BTreeSet::new(), stragglers: BTreeSet::new() }
    }

    /// The learner published `version`: a new round begins.
    pub fn published(&mut self, version: u64) {
        self.version = version;
        if self.ahead == 0 {
            self.sent.clear();
        } else {
            // One share per actor used up; what arrived beyond it starts the next round.
            self.sent.values_mut().for_each(|n| *n = n.saturating_sub(self.quota));
        }
    }

    /// A trajectory of `actor_id` acted with `version` arrived. Actors of other hosts never
    /// count; in lock-step (no shares ahead) neither do trajectories of older versions.
    pub fn arrived(&mut self, actor_id: u32, version: u64) {
        if (self.ahead > 0 || version == self.version) && self.actors.contains(&actor_id) {
            *self.sent.entry(actor_id).or_default() += 1;
        }
    }

    /// Every own actor that is neither excused nor a straggler has sent its share for the
    /// newest version.
    pub fn complete(&self) -> bool {
        self.quota == 0 || self.actors.iter().filter(|a| self.waits_for(**a)).all(|a| !self.owes(*a))
    }

    /// Whether `actor` has yet to send its share for the newest version (whether or not the
    /// round waits for it).
    pub fn owes(&self, actor: u32) -> bool {
        self.quota > 0 && !self.excused.contains(&actor) && self.sent.get(&actor).copied().unwrap_or(0) < self.quota
    }

    fn waits_for(&self, actor: u32) -> bool {
        !self.excused.contains(&actor) && !self.stragglers.contains(&actor)
    }

    /// Whether the round goes on without `actor`'s share (a straggler) or waits for it again.
    pub fn straggling(&mut self, actor: u32, straggling: bool) {
        if straggling {
            self.stragglers.insert(actor);
        } else {
            self.stragglers.remove(&actor);
        }
    }

    /// The learner's own actors.
    pub fn actors(&self) -> &[u32] {
        &self.actors
    }

    /// Whether the round waits for `actor`'s share: not while it evaluates.
    pub fn excuse(&mut self, actor: u32, excused: bool) {
        if excused {
            self.excused.insert(actor);
        } else {
            self.excused.remove(&actor);
        }
    }

    /// Whether `actor` is excused (evaluating).
    pub fn is_excused(&self, actor: u32) -> bool {
        self.excused.contains(&actor)
    }

    /// Own actors the round waits for.
    pub fn waited_for(&self) -> usize {
        self.actors.iter().filter(|a| self.waits_for(**a)).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complete_only_when_every_actor_sent_its_share_of_the_newest_version() {
        let mut r = Round::new([0, 1], 2, 0);
        assert!(!r.complete());
        // One actor overshooting its share does not complete the round.
        for _ in 0..4 {
            r.arrived(0, 0);
        }
        assert!(!r.complete());
        r.arrived(1, 0);
        assert!(!r.complete());
        r.arrived(1, 0);
        assert!(r.complete());
        // A new version starts over; stale and foreign trajectories do not count.
        r.published(5);
        assert!(!r.complete());
        r.arrived(0, 0);
        r.arrived(1, 0);
        r.arrived(100, 5);
        r.arrived(100, 5);
        assert!(!r.complete());
        r.arrived(0, 5);
        r.arrived(0, 5);
        r.arrived(1, 5);
        assert!(!r.complete());
        r.arrived(1, 5);
        assert!(r.complete());
    }

    #[test]
    fn an_evaluating_actor_is_excused_until_it_reports() {
        let mut r = Round::new([0, 1, 2], 2, 0);
        r.published(1);
        r.excuse(1, true);
        assert_eq!(r.waited_for(), 2);
        r.arrived(0, 1);
        r.arrived(0, 1);
        r.arrived(2, 1);
        assert!(!r.complete(), "actor 2 still owes its share");
        r.arrived(2, 1);
        assert!(r.complete(), "the evaluating actor 1 is not waited for");
        // Back from its evaluation, its share counts again.
        r.excuse(1, false);
        assert!(!r.complete());
        r.arrived(1, 1);
        r.arrived(1, 1);
        assert!(r.complete());
        // Every actor evaluating: nothing to wait for.
        for a in 0..3 {
            r.excuse(a, true);
        }
        r.published(2);
        assert!(r.complete() && r.waited_for() == 0);
    }

    #[test]
    fn a_straggler_is_not_waited_for_but_still_owes_its_share() {
        let mut r = Round::new([0, 1], 2, 0);
        r.published(1);
        r.arrived(1, 1);
        r.arrived(1, 1);
        assert!(!r.complete() && r.owes(0) && !r.owes(1));
        r.straggling(0, true);
        assert!(r.complete(), "the round goes on without the straggler");
        assert_eq!(r.waited_for(), 1);
        assert!(r.owes(0), "its share is still missing");
        r.straggling(0, false);
        assert!(!r.complete());
        // An evaluating actor owes nothing.
        r.excuse(0, true);
        assert!(!r.owes(0) && r.complete());
    }

    #[test]
    fn a_zero_quota_never_waits() {
        assert!(Round::new([0, 1], 0, 0).complete());
    }

    #[test]
    fn running_ahead_counts_every_version_and_carries_the_surplus_over() {
        let mut r = Round::new([0, 1], 2, 1);
        r.published(1);
        // Trajectories acted with the previous version count: the actors ran ahead.
        r.arrived(0, 0);
        r.arrived(0, 0);
        r.arrived(1, 0);
        assert!(!r.complete());
        r.arrived(1, 1);
        r.arrived(7, 1);
        assert!(r.complete());
        // Actor 0 acted its next share during the training; it counts towards the next round.
        r.arrived(0, 1);
        r.arrived(0, 1);
        r.published(2);
        assert!(!r.complete(), "actor 1 has sent nothing since");
        r.arrived(1, 1);
        r.arrived(1, 2);
        assert!(r.complete());
        r.published(3);
        assert!(!r.complete(), "every surplus used up");
    }
}
