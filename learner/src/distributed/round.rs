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
//!
//! The share is set per version and travels in the weights header: the on-policy batch split
//! over the actors the round waits for at the publication, so that while one actor evaluates
//! (or straggles) the others act its share and the learner still trains on a whole batch. A
//! batch of fewer trajectories would cost a whole iteration of updates for them: on Town 02,
//! with one of two actors evaluating half the time, 44-55% more updates for the same episodes.
//! An actor back from its evaluation mid-version is waited for from the next version on: it
//! acts meanwhile, but the others have already sent the batch.

use std::collections::{BTreeMap, BTreeSet};

use navrl::protocol::Share;

/// Trajectories per local actor acted with the newest published version.
#[derive(Debug)]
pub struct Round {
    /// `distributed.trajectories_per_version`: every actor's share when all are waited for.
    quota: u64,
    /// The on-policy batch the shares add up to.
    batch: u64,
    /// The newest version's share.
    share: u64,
    /// Shares an actor may run ahead; 0 counts only the newest version's trajectories.
    ahead: u64,
    version: u64,
    actors: Vec<u32>,
    sent: BTreeMap<u32, u64>,
    /// Actors the round does not wait for (they are evaluating).
    excused: BTreeSet<u32>,
    /// Actors the round does not wait for (silent past the straggler timeout).
    stragglers: BTreeSet<u32>,
    /// Actors back from an evaluation during the newest version: waited for from the next.
    rejoining: BTreeSet<u32>,
}

impl Round {
    /// A round over the learner's own actors, each sending `quota` trajectories per version
    /// while all are waited for; `batch` is the on-policy batch (at most `quota` × actors).
    /// `quota` 0 means actors never wait, and neither does the learner.
    pub fn new(actors: impl IntoIterator<Item = u32>, quota: u32, ahead: u32, batch: u32) -> Round {
        let actors: Vec<u32> = actors.into_iter().collect();
        debug_assert!(batch as usize <= quota as usize * actors.len(), "a batch of {batch} is more than the actors' shares");
        Round {
            quota: quota as u64,
            batch: batch as u64,
            share: quota as u64,
            ahead: ahead as u64,
            version: 0,
            actors,
            sent: BTreeMap::new(),
            excused: BTreeSet::new(),
            stragglers: BTreeSet::new(),
            rejoining: BTreeSet::new(),
        }
    }

    /// The learner publishes `version`: a new round begins. Returns each actor's share of it,
    /// for the weights header: the batch split over the actors waited for now, never less than
    /// `quota` (0 when actors never wait), and the shares it may act ahead.
    pub fn published(&mut self, version: u64) -> Share {
        let closing = self.share;
        self.version = version;
        self.rejoining.clear();
        self.share = self.fair_share();
        if self.ahead == 0 {
            self.sent.clear();
        } else {
            // One share per actor used up; what arrived beyond it starts the next round.
            self.sent.values_mut().for_each(|n| *n = n.saturating_sub(closing));
        }
        self.header_share()
    }

    fn header_share(&self) -> Share {
        Share { trajectories: self.share as u32, ahead: self.ahead as u32 }
    }

    /// Shares an actor may act ahead from the next publication on (the split of the cores
    /// changed). Lowered to 0, the trajectories of older versions still arriving stop counting
    /// at that publication; raised, the newest version's count carries on.
    pub fn set_ahead(&mut self, ahead: u32) {
        self.ahead = ahead as u64;
    }

    /// The newest version's share per actor.
    pub fn share(&self) -> u32 {
        self.share as u32
    }

    /// A larger share for the newest version when actors the round waited for at the
    /// publication have since begun an evaluation or straggle (the learner republishes the
    /// weights with it), else `None`: without it the others' shares would leave the batch short.
    pub fn reshare(&mut self) -> Option<Share> {
        let fair = self.fair_share();
        (fair > self.share).then(|| {
            self.share = fair;
            self.header_share()
        })
    }

    /// The batch split over the actors waited for now, never less than `quota`.
    fn fair_share(&self) -> u64 {
        let waited = self.waited_for() as u64;
        if self.quota == 0 || waited == 0 {
            self.quota
        } else {
            self.quota.max(self.batch.div_ceil(waited))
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
        self.quota > 0 && !self.excused.contains(&actor) && self.sent.get(&actor).copied().unwrap_or(0) < self.share
    }

    fn waits_for(&self, actor: u32) -> bool {
        !self.excused.contains(&actor) && !self.stragglers.contains(&actor) && !self.rejoining.contains(&actor)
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

    /// Whether the round waits for `actor`'s share: not while it evaluates, and from the next
    /// version on once it is back.
    pub fn excuse(&mut self, actor: u32, excused: bool) {
        if excused {
            self.excused.insert(actor);
            self.rejoining.remove(&actor);
        } else if self.excused.remove(&actor) {
            self.rejoining.insert(actor);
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
        let mut r = Round::new([0, 1], 2, 0, 4);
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
        let mut r = Round::new([0, 1, 2], 2, 0, 6);
        r.published(1);
        r.excuse(1, true);
        assert_eq!(r.waited_for(), 2);
        r.arrived(0, 1);
        r.arrived(0, 1);
        r.arrived(2, 1);
        assert!(!r.complete(), "actor 2 still owes its share");
        r.arrived(2, 1);
        assert!(r.complete(), "the evaluating actor 1 is not waited for");
        // Back from its evaluation mid-version: the others sent the batch, so it is waited for
        // from the next version on.
        r.excuse(1, false);
        assert!(r.complete() && r.waited_for() == 2);
        r.published(2);
        assert!(r.waited_for() == 3 && !r.complete());
        for a in 0..3 {
            r.arrived(a, 2);
            r.arrived(a, 2);
        }
        assert!(r.complete());
        // Every actor evaluating: nothing to wait for.
        for a in 0..3 {
            r.excuse(a, true);
        }
        r.published(3);
        assert!(r.complete() && r.waited_for() == 0);
    }

    #[test]
    fn the_share_of_an_evaluating_actor_goes_to_the_others() {
        let mut r = Round::new([0, 1], 2, 0, 4);
        assert_eq!(r.published(1).trajectories, 2, "everyone waited for: the configured share");
        r.excuse(1, true);
        assert_eq!(r.published(2).trajectories, 4, "one of two evaluating: the other acts the whole batch");
        r.arrived(0, 2);
        r.arrived(0, 2);
        assert!(!r.complete(), "2 of the batch's 4");
        r.arrived(0, 2);
        r.arrived(0, 2);
        assert!(r.complete());
        r.excuse(1, false);
        assert_eq!(r.published(3).trajectories, 2, "both back");
        // Three actors, a batch of 4: shares never below the configured 2.
        let mut r = Round::new([0, 1, 2], 2, 0, 4);
        r.excuse(2, true);
        assert_eq!(r.published(1).trajectories, 2);
        r.excuse(1, true);
        assert_eq!(r.published(2).trajectories, 4);
        // A straggler's share goes to the others too; a zero quota stays zero.
        let mut r = Round::new([0, 1], 2, 0, 4);
        r.straggling(0, true);
        assert_eq!(r.published(1).trajectories, 4);
        let mut r = Round::new([0, 1], 0, 0, 0);
        r.excuse(0, true);
        assert_eq!(r.published(1).trajectories, 0);
    }

    #[test]
    fn an_actor_excused_mid_version_leaves_its_share_to_the_others_at_once() {
        let mut r = Round::new([0, 1], 2, 0, 4);
        r.published(1);
        assert_eq!(r.reshare().map(|s| s.trajectories), None, "nothing changed");
        r.arrived(0, 1);
        r.arrived(0, 1);
        r.arrived(1, 1);
        r.excuse(1, true);
        assert!(r.complete(), "actor 0 sent its share of 2");
        assert_eq!(r.reshare().map(|s| s.trajectories), Some(4), "but the batch is 4: actor 0 acts 2 more");
        assert!(!r.complete() && r.owes(0));
        assert_eq!(r.reshare().map(|s| s.trajectories), None, "once");
        r.arrived(0, 1);
        r.arrived(0, 1);
        assert!(r.complete());
        // Back mid-version, the share does not shrink: it is not waited for until the next.
        r.excuse(1, false);
        assert_eq!((r.reshare(), r.share()), (None, 4));
        assert_eq!(r.published(2).trajectories, 2);
    }

    #[test]
    fn running_ahead_uses_up_the_share_of_the_version_that_closes() {
        let mut r = Round::new([0, 1], 2, 1, 4);
        r.excuse(1, true);
        assert_eq!(r.published(1).trajectories, 4);
        for _ in 0..6 {
            r.arrived(0, 1);
        }
        assert!(r.complete());
        r.excuse(1, false);
        assert_eq!(r.published(2).trajectories, 2);
        // Actor 0 acted 2 beyond the closing share of 4; actor 1 owes its 2.
        assert!(!r.owes(0) && r.owes(1) && !r.complete());
        r.arrived(1, 2);
        r.arrived(1, 2);
        assert!(r.complete());
    }

    #[test]
    fn a_straggler_is_not_waited_for_but_still_owes_its_share() {
        let mut r = Round::new([0, 1], 2, 0, 4);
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
        assert!(Round::new([0, 1], 0, 0, 0).complete());
    }

    #[test]
    fn running_ahead_counts_every_version_and_carries_the_surplus_over() {
        let mut r = Round::new([0, 1], 2, 1, 4);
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

    #[test]
    fn the_shares_ahead_change_at_a_publication_and_travel_in_its_header() {
        let mut r = Round::new([0, 1], 2, 0, 4);
        assert_eq!(r.published(1), Share { trajectories: 2, ahead: 0 });
        r.set_ahead(1);
        assert_eq!(r.published(2), Share { trajectories: 2, ahead: 1 });
        // Running ahead: version 2's trajectories and the surplus acted beyond them count.
        for _ in 0..3 {
            r.arrived(0, 2);
        }
        r.arrived(1, 1);
        r.arrived(1, 2);
        assert!(r.complete());
        // Back to lock-step: what was acted ahead with version 2 no longer counts for version 3.
        r.set_ahead(0);
        assert_eq!(r.published(3), Share { trajectories: 2, ahead: 0 });
        r.arrived(0, 2);
        r.arrived(1, 2);
        assert!(!r.complete() && r.owes(0) && r.owes(1));
        for a in 0..2 {
            r.arrived(a, 3);
            r.arrived(a, 3);
        }
        assert!(r.complete());
        // An actor excused meanwhile: the larger share keeps the shares ahead.
        r.set_ahead(2);
        r.published(4);
        r.excuse(1, true);
        assert_eq!(r.reshare(), Some(Share { trajectories: 4, ahead: 2 }));
    }
}
