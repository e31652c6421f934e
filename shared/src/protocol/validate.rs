//! What the learner checks in every trajectory before it can reach the replay: the step
//! records, the episode statistics, the view slots and the per-actor sequence numbers. The
//! header's layout (magic, version, sizes, shape) is checked first by [`check_layout`]; this
//! module checks the content, which shared memory and the Zenoh link deliver as raw bytes
//! from a process the learner cannot vouch for (a buggy actor, or a hostile one).
//!
//! [`check_content`] is pure (header, records and slots in; a [`Refusal`] or nothing out) and
//! is what the fuzz tests drive; [`SequenceCheck`] adds the one rule that needs memory across
//! trajectories. A refused trajectory is never inserted and never stops the learner: the
//! caller counts it ([`RefusalCounts`]) per reason and per actor.
//!
//! [`check_layout`]: super::check_layout

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use super::messages::{TrajectoryHeader, ViewSlot, VIEW_HASHED, VIEW_PIXELS};
use crate::map::NUM_ACTIONS;
use crate::trajectory::StepRecord;

/// How far the behaviour distribution μ may sum from 1. A softmax in f32 mixed with ε-uniform
/// sums to 1 within a few 1e-7; 1e-3 leaves room for any honest arithmetic and none for a μ
/// that is not a distribution.
pub const MU_SUM_TOLERANCE: f32 = 1e-3;

/// Least probability μ may give the action that was taken. An honest sampler draws an action
/// this unlikely about once in a million steps; below it the importance weight π/μ can overflow
/// f32, and one such step is cheaper to lose than to train on.
pub const MIN_MU_TAKEN: f32 = 1e-6;

/// Why a trajectory was refused. The `key` names are those of `summary.json`'s `refused`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Refusal {
    /// The header does not follow this binary's layout (magic, version, sizes, shape, steps).
    Layout,
    /// A step's action is not one of the map's actions (0, 1, 2).
    Action,
    /// A μ entry is NaN, infinite or negative.
    MuInvalid,
    /// μ does not sum to 1 within [`MU_SUM_TOLERANCE`].
    MuSum,
    /// μ gives the action that was taken less than [`MIN_MU_TAKEN`]: the importance weight
    /// would be infinite or overflow.
    MuTaken,
    /// A reward is not finite, or larger in magnitude than `distributed.max_abs_reward`.
    Reward,
    /// A flag byte (terminated, episode ended, episode success) is neither 0 nor 1.
    Flag,
    /// A step other than the last says the episode terminated.
    TerminalNotLast,
    /// The episode statistics contradict the steps (length, return, success, end).
    Episode,
    /// A view slot in use has unknown flag bits, or neither bytes nor a hash.
    ViewSlot,
    /// The sequence number is not above the actor's last one (and not 0, a restart).
    Sequence,
    /// The actor id is not one of this run's actors.
    UnknownActor,
}

impl Refusal {
    /// Every reason, in the order reports list them.
    pub const ALL: [Refusal; 12] = [
        Refusal::Layout,
        Refusal::Action,
        Refusal::MuInvalid,
        Refusal::MuSum,
        Refusal::MuTaken,
        Refusal::Reward,
        Refusal::Flag,
        Refusal::TerminalNotLast,
        Refusal::Episode,
        Refusal::ViewSlot,
        Refusal::Sequence,
        Refusal::UnknownActor,
    ];

    /// The name used in `summary.json` and the log.
    pub fn key(self) -> &'static str {
        match self {
            Refusal::Layout => "layout",
            Refusal::Action => "action",
            Refusal::MuInvalid => "mu_invalid",
            Refusal::MuSum => "mu_sum",
            Refusal::MuTaken => "mu_taken",
            Refusal::Reward => "reward",
            Refusal::Flag => "flag",
            Refusal::TerminalNotLast => "terminal_not_last",
            Refusal::Episode => "episode",
            Refusal::ViewSlot => "view_slot",
            Refusal::Sequence => "sequence",
            Refusal::UnknownActor => "unknown_actor",
        }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

/// The run's limits a trajectory must respect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContentLimits {
    /// Largest |reward| of one step (`distributed.max_abs_reward`).
    pub max_abs_reward: f32,
    /// Longest episode (`env.max_episode_steps`): an episode's reported length cannot exceed it.
    pub max_episode_steps: u32,
}

fn flag(b: u8) -> bool {
    b <= 1
}

/// Checks one step record: action, μ and reward.
fn check_step(s: &StepRecord, limits: &ContentLimits) -> Result<(), Refusal> {
    if usize::from(s.action) >= NUM_ACTIONS {
        return Err(Refusal::Action);
    }
    if s.mu.iter().any(|&p| !p.is_finite() || p < 0.0) {
        return Err(Refusal::MuInvalid);
    }
    if (s.mu.iter().sum::<f32>() - 1.0).abs() > MU_SUM_TOLERANCE {
        return Err(Refusal::MuSum);
    }
    if s.mu[usize::from(s.action)] < MIN_MU_TAKEN {
        return Err(Refusal::MuTaken);
    }
    if !s.reward.is_finite() || s.reward.abs() > limits.max_abs_reward {
        return Err(Refusal::Reward);
    }
    if !flag(s.terminated) {
        return Err(Refusal::Flag);
    }
    Ok(())
}

/// Checks the content of a trajectory whose header passed `check_layout`: `steps` are its
/// valid step records and `slots` its goal and state view slots (`steps.len() + 2`).
pub fn check_content(h: &TrajectoryHeader, steps: &[StepRecord], slots: &[ViewSlot], limits: &ContentLimits) -> Result<(), Refusal> {
    if steps.is_empty() || steps.len() != h.steps as usize || slots.len() != steps.len() + 2 {
        return Err(Refusal::Layout);
    }
    for (t, s) in steps.iter().enumerate() {
        check_step(s, limits)?;
        if s.terminated == 1 && t + 1 != steps.len() {
            return Err(Refusal::TerminalNotLast);
        }
    }
    if slots.iter().any(|v| v.flags & !(VIEW_PIXELS | VIEW_HASHED) != 0 || v.flags == 0) {
        return Err(Refusal::ViewSlot);
    }
    check_episode(h, steps, limits)
}

/// The episode statistics must agree with the steps: an episode that terminated on the last
/// step ended; a trajectory that did not end an episode reports nothing; one that did reports
/// a length that covers its own steps and fits the episode limit, a finite return no larger
/// than its length allows, and success only when it terminated.
fn check_episode(h: &TrajectoryHeader, steps: &[StepRecord], limits: &ContentLimits) -> Result<(), Refusal> {
    let e = &h.episode;
    if !flag(e.ended) || !flag(e.success) {
        return Err(Refusal::Flag);
    }
    let terminated = steps.last().is_some_and(|s| s.terminated == 1);
    if e.ended == 0 {
        let empty = e.success == 0 && e.length == 0 && e.episode_return == 0.0;
        return if empty && !terminated { Ok(()) } else { Err(Refusal::Episode) };
    }
    let length_ok = e.length as usize >= steps.len() && e.length <= limits.max_episode_steps;
    let bound = e.length as f32 * limits.max_abs_reward;
    let return_ok = e.episode_return.is_finite() && e.episode_return.abs() <= bound;
    let success_ok = e.success == 0 || terminated;
    if length_ok && return_ok && success_ok {
        Ok(())
    } else {
        Err(Refusal::Episode)
    }
}

/// The first parameter of a weights payload that is not finite, if any: an actor keeps its
/// previous weights rather than act with NaN.
pub fn first_non_finite(weights: &[f32]) -> Option<usize> {
    weights.iter().position(|w| !w.is_finite())
}

/// The rules that need memory: which actor ids belong to the run, and that each actor's
/// sequence numbers rise. An actor starts at 0, so 0 after a higher number is a restart (it is
/// accepted and counted); anything else that does not rise is refused.
#[derive(Debug, Default)]
pub struct SequenceCheck {
    last: HashMap<u32, u64>,
    /// Sequence numbers skipped by accepted trajectories: the learner's inbox overwrote them.
    pub gaps: u64,
    /// Actors seen starting again at sequence 0.
    pub restarts: u64,
}

impl SequenceCheck {
    /// Checks `seq` for `actor` and, when accepted, records it.
    pub fn accept(&mut self, actor: u32, seq: u64) -> Result<(), Refusal> {
        match self.last.get(&actor) {
            Some(_) if seq == 0 => self.restarts += 1,
            Some(&last) if seq <= last => return Err(Refusal::Sequence),
            Some(&last) => self.gaps += seq - last - 1,
            None => {}
        }
        self.last.insert(actor, seq);
        Ok(())
    }
}

/// Which actor ids a learner accepts: its own actors, and ids outside that range only when a
/// bridge for actor hosts runs (the bridge admits each host to the ids it announced).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActorIds {
    pub own: std::ops::Range<u32>,
    pub remote: bool,
}

impl ActorIds {
    pub fn check(&self, actor: u32) -> Result<(), Refusal> {
        if self.own.contains(&actor) || self.remote {
            Ok(())
        } else {
            Err(Refusal::UnknownActor)
        }
    }
}

/// A refusal with the actor id the trajectory claimed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refused {
    pub actor_id: u32,
    pub reason: Refusal,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "trajectory of actor {} refused: {}", self.actor_id, self.reason)
    }
}

/// Refused trajectories by reason and by actor (`summary.json`'s `refused`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RefusalCounts {
    pub total: u64,
    pub by_reason: BTreeMap<&'static str, u64>,
    pub by_actor: BTreeMap<u32, BTreeMap<&'static str, u64>>,
}

/// Refusals from one actor after which the log names it as one that keeps sending bad data.
pub const REPEAT_OFFENDER: u64 = 10;

impl RefusalCounts {
    /// Counts `r` and says how many refusals its actor has now.
    pub fn add(&mut self, r: Refused) -> u64 {
        self.total += 1;
        *self.by_reason.entry(r.reason.key()).or_default() += 1;
        let actor = self.by_actor.entry(r.actor_id).or_default();
        *actor.entry(r.reason.key()).or_default() += 1;
        actor.values().sum()
    }

    /// Logs a refusal: the first of each (actor, reason) as a warning, and an error when an
    /// actor reaches [`REPEAT_OFFENDER`] refusals (and each further multiple of it).
    pub fn add_and_log(&mut self, r: Refused) {
        let first = self.by_actor.get(&r.actor_id).and_then(|m| m.get(r.reason.key())).is_none();
        let n = self.add(r);
        if first {
            tracing::warn!(actor = r.actor_id, reason = r.reason.key(), "{r}");
        }
        if n.is_multiple_of(REPEAT_OFFENDER) {
            let detail: Vec<String> = self.by_actor[&r.actor_id].iter().map(|(k, v)| format!("{k} {v}")).collect();
            tracing::error!(actor = r.actor_id, refused = n, "actor {} keeps sending bad trajectories ({n} refused: {})", r.actor_id, detail.join(", "));
        }
    }
}

#[cfg(test)]
#[path = "validate_tests.rs"]
mod tests;
