//! The acting loop both the actor process and the single-process mode run: several environment
//! copies stepped together with one batched forward pass, the configured exploration, and
//! experience cut into trajectories of at most `rollout_len` steps.
//!
//! Trajectories are written step by step into a [`TrajectoryBuffer`] that a [`TrajectorySink`]
//! hands out: owned memory in the single-process mode ([`LocalSink`]), a loaned shared-memory
//! sample in the distributed one, so each view is written once, where the learner reads it.
//! A trajectory carries each view as its pooled bytes ([`crate::model::input::pool`]), which
//! the actor makes anyway for its own forward pass and which is all the learner stores: a
//! sixteenth of the pixels at the default downsample, and no pooling on the learner's side.

mod state;

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind};

use crate::env::{DrawLog, EnvSettings, NavEnv, Observation, Shown, World};
use crate::map::Action;
use crate::model::cache::{PartCache, PartKey};
use crate::model::{NodeInputs, ViewInput};
use crate::model::{weights, Model};
use crate::policy::{ExplorationPolicy, Probs};
use crate::trajectory::{EpisodeEnd, StepRecord, Trajectory, TrajectoryMeta};

/// Settings of one actor.
#[derive(Clone, Debug)]
pub struct ActorSettings {
    pub actor_id: u32,
    pub envs: u32,
    pub rollout_len: u32,
    pub seed: u64,
}

/// A trajectory being written. Each view is a pooled network input, with its content hash
/// ([`crate::viewstore::view_hash`] of those bytes), which a buffer may send instead of a view
/// the receiver already holds.
pub trait TrajectoryBuffer {
    type Error;
    fn set_goal_view(&mut self, view: &[u8], hash: u64) -> Result<(), Self::Error>;
    /// State views in order: the first before any step, then one after each step.
    fn push_state_view(&mut self, view: &[u8], hash: u64) -> Result<(), Self::Error>;
    fn push_step(&mut self, step: StepRecord) -> Result<(), Self::Error>;
}

/// Where finished trajectories go.
pub trait TrajectorySink {
    type Error;
    type Buffer: TrajectoryBuffer<Error = Self::Error>;
    fn begin(&mut self) -> Result<Self::Buffer, Self::Error>;
    fn finish(&mut self, buffer: Self::Buffer, meta: TrajectoryMeta) -> Result<(), Self::Error>;
}

/// Owned trajectories, for the single-process mode and tests.
#[derive(Debug, Default)]
pub struct LocalSink {
    pub done: Vec<Trajectory>,
}

#[derive(Debug, Default)]
pub struct OwnedBuffer {
    steps: Vec<StepRecord>,
    states: Vec<u8>,
    goal: Vec<u8>,
}

impl TrajectoryBuffer for OwnedBuffer {
    type Error = std::convert::Infallible;
    fn set_goal_view(&mut self, view: &[u8], _hash: u64) -> Result<(), Self::Error> {
        self.goal = view.to_vec();
        Ok(())
    }
    fn push_state_view(&mut self, view: &[u8], _hash: u64) -> Result<(), Self::Error> {
        self.states.extend_from_slice(view);
        Ok(())
    }
    fn push_step(&mut self, step: StepRecord) -> Result<(), Self::Error> {
        self.steps.push(step);
        Ok(())
    }
}

impl TrajectorySink for LocalSink {
    type Error = std::convert::Infallible;
    type Buffer = OwnedBuffer;
    fn begin(&mut self) -> Result<OwnedBuffer, Self::Error> {
        Ok(OwnedBuffer::default())
    }
    fn finish(&mut self, b: OwnedBuffer, meta: TrajectoryMeta) -> Result<(), Self::Error> {
        let view_len = b.goal.len();
        let mut views = b.states;
        views.extend_from_slice(&b.goal);
        self.done.push(Trajectory { meta, steps: b.steps, views, view_len });
        Ok(())
    }
}

struct Slot<B> {
    env: NavEnv,
    obs: Observation,
    /// Network inputs of the observation's fresh pictures (`per_visit`), made once per picture.
    state_input: Option<ViewInput>,
    goal_input: Option<ViewInput>,
    buffer: Option<B>,
    steps: u32,
    episode_return: f32,
}

pub struct Actor<B> {
    settings: ActorSettings,
    slots: Vec<Slot<B>>,
    policy: ExplorationPolicy,
    model: Model,
    /// Network inputs of the world's stored views, computed once.
    inputs: NodeInputs,
    /// The streams' parts per stored view under the current weights.
    parts: PartCache,
    /// Content hash of each stored view's pooled bytes, computed once.
    hashes: Vec<u64>,
    version: u64,
    seq: u64,
    rng: ChaCha8Rng,
    device: Device,
}

/// The network input of a fresh picture; `None` for a stored one.
pub(crate) fn fresh_input(inputs: &NodeInputs, shown: &Shown, pixels: &[u8]) -> Option<ViewInput> {
    match shown {
        Shown::Stored(_) => None,
        Shown::Fresh { pooled: 1, .. } => Some(ViewInput::of(inputs.shape(), pixels)),
        Shown::Fresh { pooled, .. } => {
            assert_eq!(*pooled, inputs.shape().downsample, "the world draws its pictures pooled by the network's downsample (Config::world)");
            Some(ViewInput::of_pooled(pixels.to_vec()))
        }
    }
}

/// Where a shown picture's network input is: a stored view's row of [`NodeInputs`], or the
/// fresh picture's own input, made when it was shown ([`fresh_input`]).
pub(crate) enum InputOf<'a> {
    Stored(usize),
    Fresh(&'a ViewInput),
}

pub(crate) fn input_of<'a>(shown: &Shown, fresh: &'a Option<ViewInput>) -> InputOf<'a> {
    match (shown, fresh) {
        (Shown::Stored(i), _) => InputOf::Stored(*i),
        (Shown::Fresh { .. }, Some(x)) => InputOf::Fresh(x),
        (Shown::Fresh { .. }, None) => unreachable!("fresh pictures get their input when shown"),
    }
}

pub(crate) fn key<'a>(shown: &Shown, fresh: &'a Option<ViewInput>) -> PartKey<'a> {
    match input_of(shown, fresh) {
        InputOf::Stored(i) => PartKey::Stored(i),
        InputOf::Fresh(x) => PartKey::Fresh(&x.values),
    }
}

/// The bytes a trajectory carries for a view, and their content hash.
fn carried<'a>(inputs: &'a NodeInputs, hashes: &[u64], shown: &Shown, fresh: &'a Option<ViewInput>) -> (&'a [u8], u64) {
    match input_of(shown, fresh) {
        InputOf::Stored(i) => (inputs.pooled(i), hashes[i]),
        InputOf::Fresh(x) => (&x.pooled, crate::viewstore::view_hash(&x.pooled)),
    }
}

impl<B: TrajectoryBuffer> Actor<B> {
    pub fn new(world: Arc<World>, env: EnvSettings, settings: ActorSettings, policy: ExplorationPolicy, model: Model, device: Device) -> Actor<B> {
        let mut slots = Vec::with_capacity(settings.envs as usize);
        for i in 0..settings.envs as u64 {
            // Distinct, reproducible streams per actor and environment copy.
            let mut e = NavEnv::new(world.clone(), env, settings.seed ^ ((settings.actor_id as u64) << 32) ^ ((i + 1) * 0x9E37_79B9));
            let obs = e.reset(None);
            slots.push(Slot { env: e, obs, state_input: None, goal_input: None, buffer: None, steps: 0, episode_return: 0.0 });
        }
        let rng = ChaCha8Rng::seed_from_u64(settings.seed.wrapping_add(0xA5A5 + settings.actor_id as u64));
        let inputs = NodeInputs::new(&world.views, model.net.input_shape().downsample);
        for slot in &mut slots {
            slot.state_input = fresh_input(&inputs, &slot.obs.state, slot.obs.state_view());
            slot.goal_input = fresh_input(&inputs, &slot.obs.goal_shown, slot.obs.goal_view());
        }
        let hashes = inputs.hashes();
        let parts = PartCache::new(world.views.len());
        Actor { settings, slots, policy, model, inputs, parts, hashes, version: 0, seq: 0, rng, device }
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    /// Takes new weights between steps.
    pub fn set_weights(&mut self, flat: &[f32], version: u64) -> Result<(), weights::FlatError> {
        weights::load_flat(&self.model.vs, flat)?;
        self.parts.clear();
        self.version = version;
        Ok(())
    }

    /// Takes the weights of `src` (the same architecture), tensor to tensor: the single-process
    /// mode's actor shares the learner's memory, so it needs no flat buffer.
    pub fn copy_weights(&mut self, src: &tch::nn::VarStore, version: u64) {
        weights::copy_vars(&self.model.vs, src);
        self.parts.clear();
        self.version = version;
    }

    /// What this actor's environment copies have drawn (conditions, goals).
    pub fn draws(&self) -> DrawLog {
        let mut log = DrawLog::default();
        for s in &self.slots {
            log.merge(s.env.log());
        }
        log
    }

    /// π(·|s,g) for each environment's current observation.
    fn policy_probs(&mut self) -> Vec<Probs> {
        let pairs: Vec<(PartKey, PartKey)> =
            self.slots.iter().map(|s| (key(&s.obs.state, &s.state_input), key(&s.obs.goal_shown, &s.goal_input))).collect();
        let probs = self.parts.probs_of(&self.model.net, &self.inputs, &pairs, self.device).to_kind(Kind::Float).to_device(Device::Cpu);
        let flat = Vec::<f32>::try_from(probs.flatten(0, -1)).expect("probabilities are f32");
        flat.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
    }

    /// One step of every environment, writing into buffers from `sink`; returns how many
    /// trajectories this step completed. `episodes` (training episodes so far) drives ε schedules.
    pub fn step<S: TrajectorySink<Buffer = B, Error = B::Error>>(&mut self, episodes: u64, sink: &mut S) -> Result<usize, B::Error> {
        for i in 0..self.slots.len() {
            if self.slots[i].buffer.is_none() {
                let mut b = sink.begin()?;
                let slot = &self.slots[i];
                let (goal, goal_hash) = carried(&self.inputs, &self.hashes, &slot.obs.goal_shown, &slot.goal_input);
                b.set_goal_view(goal, goal_hash)?;
                let (state, state_hash) = carried(&self.inputs, &self.hashes, &slot.obs.state, &slot.state_input);
                b.push_state_view(state, state_hash)?;
                self.slots[i].buffer = Some(b);
            }
        }
        let probs = crate::stage!("inference", self.policy_probs());
        let mut finished = 0;
        for (i, pi) in probs.iter().enumerate() {
            let b = self.policy.act(pi, episodes, &mut self.rng);
            let step = crate::stage!("env_step", self.slots[i].env.step(Action::from_index(b.action).expect("policies return 0..3")));
            let state_input = crate::stage!("preprocess", fresh_input(&self.inputs, &step.obs.state, step.obs.state_view()));
            let (state_view, state_hash) = carried(&self.inputs, &self.hashes, &step.obs.state, &state_input);
            let slot = &mut self.slots[i];
            slot.episode_return += step.reward;
            slot.steps += 1;
            let buffer = slot.buffer.as_mut().expect("every slot got a buffer above");
            crate::stage!("trajectory_write", {
                buffer.push_step(StepRecord { mu: b.mu, reward: step.reward, action: b.action as u8, terminated: step.terminated as u8, _pad: [0; 2] })?;
                buffer.push_state_view(state_view, state_hash)?;
            });
            let ended = step.terminated || step.truncated;
            if ended || slot.steps >= self.settings.rollout_len {
                let episode = if ended {
                    EpisodeEnd {
                        ended: 1,
                        success: step.success as u8,
                        _pad: [0; 2],
                        length: slot.env.steps(),
                        episode_return: slot.episode_return,
                    }
                } else {
                    EpisodeEnd::default()
                };
                let meta = TrajectoryMeta { actor_id: self.settings.actor_id, policy_version: self.version, seq: self.seq, episode };
                self.seq += 1;
                crate::stage!("publish", sink.finish(slot.buffer.take().expect("checked above"), meta))?;
                finished += 1;
                slot.steps = 0;
                if ended {
                    slot.episode_return = 0.0;
                    self.policy.record_episode(step.success);
                    let obs = crate::stage!("env_step", slot.env.reset(None));
                    slot.state_input = fresh_input(&self.inputs, &obs.state, obs.state_view());
                    slot.goal_input = fresh_input(&self.inputs, &obs.goal_shown, obs.goal_view());
                    slot.obs = obs;
                } else {
                    slot.obs = step.obs;
                    slot.state_input = state_input;
                }
            } else {
                slot.obs = step.obs;
                slot.state_input = state_input;
            }
        }
        Ok(finished)
    }
}
