//! `distributed.auto_split`: the split of the cores (learner threads, shares ahead) chosen from
//! the run's own measured costs.
//!
//! Which split is quickest depends on what a run's steps cost, and that changes within a run:
//! early episodes are long and acting is most of the work, later the learner's updates are; a
//! GPU learner, a remote actor host or a costlier world moves it again. So the learner measures
//! rather than predicts. A probe times every candidate
//! ([`navrl::config::Config::split_candidates`]) in turn at the learner's publications, each
//! for `distributed.split_window_s` of rounds, in an order and then in its reverse, so that a
//! drift in the machine's speed weighs on every candidate alike. It keeps the quickest in wall
//! seconds per learner update, or an earlier candidate within [`PREFER_WITHIN`] of it: earlier
//! candidates have the lower policy lag, and a probe's noise should not buy lag for nothing.
//! Every `distributed.split_probe_every_s` the probe runs again.
//!
//! Per update, because every trajectory gets one on-policy update and each on-policy batch
//! brings a fixed number of replay updates: a run's updates are its acting and its learning
//! together, and the window's update count is exact at a publication, where a count of the
//! steps taken in would be off by whatever the actors had acted ahead.
//!
//! The first round after a switch is not timed: actors that ran ahead still deliver what they
//! acted before it, and the learner's threads change between two iterations. Nor is a round
//! that something else slowed whatever the split: an actor evaluating or straggling (the others
//! act its share), an evaluation point, a checkpoint. Such a round is left out of the window;
//! a candidate still being timed after [`PATIENCE`] windows' time counts such rounds too.
//!
//! Time and update counts are passed in, so that the choice is a function of them and tested as
//! one.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use navrl::config::CoreSplit;
use serde::Serialize;

/// An earlier candidate is kept while its cost per update is within this fraction of the
/// quickest candidate's.
pub const PREFER_WITHIN: f64 = 0.03;

/// A candidate counts disturbed rounds too once it has been timed for this many windows' time
/// (evaluations may never pause on a busy run).
pub const PATIENCE: u32 = 10;

/// What one candidate was timed for in a probe (both its windows together).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Timed {
    #[serde(flatten)]
    pub split: CoreSplit,
    /// Wall seconds of its windows.
    pub seconds: f64,
    /// Learner updates during them.
    pub updates: u64,
}

impl Timed {
    /// Wall seconds per update; `None` when there was none.
    pub fn cost(&self) -> Option<f64> {
        (self.updates > 0).then(|| self.seconds / self.updates as f64)
    }
}

/// One probe of the candidates, for `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Probe {
    /// Seconds since the run's learner started, when the probe ended.
    pub at_s: f64,
    /// The learner's training-episode count then.
    pub at_episodes: u64,
    /// Each candidate, in preference order.
    pub timed: Vec<Timed>,
    pub chosen: CoreSplit,
}

/// How long the run used one split.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Use {
    #[serde(flatten)]
    pub split: CoreSplit,
    pub seconds: f64,
}

/// The candidate to keep: the first of `timed` (preference order) whose cost per update is
/// within `prefer_within` of the lowest; `None` when no candidate made an update.
pub fn choose(timed: &[Timed], prefer_within: f64) -> Option<CoreSplit> {
    let best = timed.iter().filter_map(Timed::cost).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return None;
    }
    timed.iter().find(|t| t.cost().is_some_and(|c| c <= best * (1.0 + prefer_within))).map(|t| t.split)
}

enum Phase {
    /// Keeping the chosen split until the next probe (`None`: no further probe).
    Holding { until: Option<Instant> },
    /// Timing `order[pos]`: `counted`, its rounds so far (seconds, updates), once `settled`;
    /// `since`: when its timing began, for [`PATIENCE`].
    Probing { order: Vec<usize>, pos: usize, settled: bool, counted: (f64, u64), since: Instant, timed: Vec<Timed> },
}

/// The split of the cores, switched at the learner's publications.
pub struct SplitChooser {
    candidates: Vec<CoreSplit>,
    window: Duration,
    every: Option<Duration>,
    current: usize,
    since: Instant,
    started: Instant,
    /// The last publication: when, and the update count then.
    last: (Instant, u64),
    phase: Phase,
    used: BTreeMap<usize, f64>,
    probes: Vec<Probe>,
}

impl SplitChooser {
    /// Starts with the first candidate; with more than one, the first probe begins at once (its
    /// first round, the run's start, settles). `every`: `None` probes once.
    pub fn new(candidates: Vec<CoreSplit>, window: Duration, every: Option<Duration>, now: Instant) -> SplitChooser {
        assert!(!candidates.is_empty(), "a config always has a split");
        let phase = if candidates.len() > 1 { Self::probing(0, candidates.len(), false, now) } else { Phase::Holding { until: None } };
        SplitChooser { candidates, window, every, current: 0, since: now, started: now, last: (now, 0), phase, used: BTreeMap::new(), probes: Vec::new() }
    }

    /// From `first`, every other candidate in preference order, then back again.
    fn probing(first: usize, n: usize, settled: bool, now: Instant) -> Phase {
        let mut order: Vec<usize> = std::iter::once(first).chain((0..n).filter(|&k| k != first)).collect();
        let back: Vec<usize> = order.iter().rev().copied().collect();
        order.extend(back);
        Phase::Probing { order, pos: 0, settled, counted: (0.0, 0), since: now, timed: Vec::new() }
    }

    /// The split in use.
    pub fn current(&self) -> CoreSplit {
        self.candidates[self.current]
    }

    /// The learner publishes new weights at `now`, after `updates` updates since the run began,
    /// at `episodes` training episodes; `disturbed`: something slowed the round that ends here
    /// whatever the split. Returns the split to use from this publication on when it changes.
    pub fn at_publication(&mut self, now: Instant, updates: u64, episodes: u64, disturbed: bool) -> Option<CoreSplit> {
        let n = self.candidates.len();
        let (t0, u0) = std::mem::replace(&mut self.last, (now, updates));
        let round = (now.duration_since(t0).as_secs_f64(), updates.saturating_sub(u0));
        let next = match &mut self.phase {
            Phase::Holding { until } => {
                if until.is_some_and(|u| now >= u) {
                    self.phase = Self::probing(self.current, n, true, now);
                }
                return None;
            }
            Phase::Probing { order, pos, settled, counted, since, timed } => {
                let patient = now.duration_since(*since) < self.window * PATIENCE;
                if !*settled {
                    *settled = true;
                    return None;
                }
                if disturbed && patient {
                    return None;
                }
                counted.0 += round.0;
                counted.1 += round.1;
                if counted.0 < self.window.as_secs_f64() {
                    return None;
                }
                let split = self.candidates[order[*pos]];
                let (seconds, made) = std::mem::take(counted);
                match timed.iter_mut().find(|t| t.split == split) {
                    Some(t) => {
                        t.seconds += seconds;
                        t.updates += made;
                    }
                    None => timed.push(Timed { split, seconds, updates: made }),
                }
                *pos += 1;
                if *pos < order.len() {
                    let k = order[*pos];
                    // The same split on: nothing to settle.
                    *settled = k == self.current;
                    *since = now;
                    k
                } else {
                    let mut timed = std::mem::take(timed);
                    timed.sort_by_key(|t| self.candidates.iter().position(|c| *c == t.split));
                    let chosen = choose(&timed, PREFER_WITHIN).unwrap_or(self.candidates[self.current]);
                    tracing::info!(
                        chosen = ?chosen,
                        timed = %timed.iter().map(|t| format!("{} threads/{} ahead: {:.2} ms per update", t.split.learner_threads, t.split.shares_ahead, t.cost().unwrap_or(f64::NAN) * 1e3)).collect::<Vec<_>>().join(", "),
                        "split probe (distributed.auto_split)"
                    );
                    self.probes.push(Probe { at_s: now.duration_since(self.started).as_secs_f64(), at_episodes: episodes, timed, chosen });
                    self.phase = Phase::Holding { until: self.every.map(|e| now + e) };
                    self.candidates.iter().position(|c| *c == chosen).expect("chosen among the candidates")
                }
            }
        };
        self.switch(next, now)
    }

    fn switch(&mut self, k: usize, now: Instant) -> Option<CoreSplit> {
        if k == self.current {
            return None;
        }
        *self.used.entry(self.current).or_default() += now.duration_since(self.since).as_secs_f64();
        self.since = now;
        self.current = k;
        Some(self.candidates[k])
    }

    /// The probes so far.
    pub fn probes(&self) -> &[Probe] {
        &self.probes
    }

    /// Seconds in each split up to `now`, in preference order (those used at all).
    pub fn uses(&self, now: Instant) -> Vec<Use> {
        let mut used = self.used.clone();
        *used.entry(self.current).or_default() += now.duration_since(self.since).as_secs_f64();
        used.into_iter().map(|(k, seconds)| Use { split: self.candidates[k], seconds }).collect()
    }

    /// The split used longest up to `now` (the earlier candidate on a tie).
    pub fn most_used(&self, now: Instant) -> CoreSplit {
        self.uses(now).into_iter().fold(None::<Use>, |best, u| match best {
            Some(b) if b.seconds >= u.seconds => Some(b),
            _ => Some(u),
        })
        .map_or(self.current(), |u| u.split)
    }
}

#[cfg(test)]
mod tests;
