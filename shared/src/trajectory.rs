//! What an actor sends: a piece of one episode, at most `rollout_len` steps, cut at the episode
//! end. Trajectories never span two episodes, so the goal view is stored once.

use crate::map::NUM_ACTIONS;

/// One environment step as the learner needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct StepRecord {
    /// Behaviour distribution μ(·|s) the action was drawn from.
    pub mu: [f32; NUM_ACTIONS],
    pub reward: f32,
    pub action: u8,
    /// The episode ended here for good (goal or off the road).
    pub terminated: u8,
    pub _pad: [u8; 2],
}

/// Episode statistics, set on the trajectory that ends an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct EpisodeEnd {
    pub ended: u8,
    pub success: u8,
    pub _pad: [u8; 2],
    pub length: u32,
    pub episode_return: f32,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrajectoryMeta {
    pub actor_id: u32,
    /// Version of the weights the actor acted with.
    pub policy_version: u64,
    /// Per-actor sequence number.
    pub seq: u64,
    pub episode: EpisodeEnd,
}

/// A trajectory with its views: `steps.len() + 1` state views (the last is the state after
/// the last step, for bootstrapping) followed by the goal view, each as the pooled network
/// input ([`crate::model::input::pool`]) of `view_len` bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub meta: TrajectoryMeta,
    pub steps: Vec<StepRecord>,
    pub views: Vec<u8>,
    pub view_len: usize,
}

/// One view of a trajectory: its bytes (the pooled network input), or, for a view the learner
/// announced it holds, only its content hash (xxh3-64 of those bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewRef<'a> {
    Bytes(&'a [u8]),
    Held(u64),
}

impl<'a> ViewRef<'a> {
    /// The view's bytes, when they were sent.
    pub fn bytes(self) -> Option<&'a [u8]> {
        match self {
            ViewRef::Bytes(p) => Some(p),
            ViewRef::Held(_) => None,
        }
    }
}

/// Read access to a trajectory wherever its bytes live: an owned [`Trajectory`] in the
/// single-process mode, a shared-memory sample in the distributed one.
pub trait TrajectoryView {
    fn meta(&self) -> TrajectoryMeta;
    fn steps(&self) -> &[StepRecord];
    /// State view `t`, `0 ..= steps().len()`.
    fn state(&self, t: usize) -> ViewRef<'_>;
    fn goal(&self) -> ViewRef<'_>;

    fn len(&self) -> usize {
        self.steps().len()
    }
    fn is_empty(&self) -> bool {
        self.steps().is_empty()
    }
    /// The learner bootstraps from the last state unless the last step terminated.
    fn bootstraps(&self) -> bool {
        self.steps().last().is_some_and(|s| s.terminated == 0)
    }
}

impl Trajectory {
    /// State view `t`, `0 ..= steps.len()`.
    pub fn state_view(&self, t: usize) -> &[u8] {
        let n = self.view_len;
        &self.views[t * n..(t + 1) * n]
    }
    pub fn goal_view(&self) -> &[u8] {
        let n = self.view_len;
        &self.views[(self.steps.len() + 1) * n..(self.steps.len() + 2) * n]
    }
}

impl TrajectoryView for Trajectory {
    fn meta(&self) -> TrajectoryMeta {
        self.meta
    }
    fn steps(&self) -> &[StepRecord] {
        &self.steps
    }
    fn state(&self, t: usize) -> ViewRef<'_> {
        ViewRef::Bytes(self.state_view(t))
    }
    fn goal(&self) -> ViewRef<'_> {
        ViewRef::Bytes(self.goal_view())
    }
}
