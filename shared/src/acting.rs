//! The acting loop both the actor process and the single-process mode run: several environment
//! copies stepped together with one batched forward pass, the configured exploration, and
//! experience cut into [`Trajectory`]s of at most `rollout_len` steps.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind};

use crate::env::{EnvSettings, NavEnv, Observation, Outcome, World};
use crate::map::Action;
use crate::model::batch::ViewBatchBuilder;
use crate::model::{weights, Model};
use crate::policy::{ExplorationPolicy, Probs};
use crate::trajectory::{EpisodeEnd, StepRecord, Trajectory, TrajectoryMeta};

/// Settings of one actor.
#[derive(Clone, Debug)]
pub struct ActorSettings {
    pub actor_id: u32,
    pub envs: u32,
    pub rollout_len: u32,
    pub success_below_actions: u32,
    pub seed: u64,
}

struct Slot {
    env: NavEnv,
    obs: Observation,
    steps: Vec<StepRecord>,
    pixels: Vec<u8>,
    episode_return: f32,
}

pub struct Actor {
    settings: ActorSettings,
    world: Arc<World>,
    slots: Vec<Slot>,
    policy: ExplorationPolicy,
    model: Model,
    version: u64,
    seq: u64,
    rng: ChaCha8Rng,
    device: Device,
}

impl Actor {
    pub fn new(world: Arc<World>, env: EnvSettings, settings: ActorSettings, policy: ExplorationPolicy, model: Model, device: Device) -> Actor {
        let mut slots = Vec::with_capacity(settings.envs as usize);
        for i in 0..settings.envs as u64 {
            // Distinct, reproducible streams per actor and environment copy.
            let mut e = NavEnv::new(world.clone(), env, settings.seed ^ ((settings.actor_id as u64) << 32) ^ ((i + 1) * 0x9E37_79B9));
            let obs = e.reset(None);
            let mut pixels = Vec::new();
            pixels.extend_from_slice(obs.state_view());
            slots.push(Slot { env: e, obs, steps: Vec::new(), pixels, episode_return: 0.0 });
        }
        let rng = ChaCha8Rng::seed_from_u64(settings.seed.wrapping_add(0xA5A5 + settings.actor_id as u64));
        Actor { settings, world, slots, policy, model, version: 0, seq: 0, rng, device }
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    /// Takes new weights between steps.
    pub fn set_weights(&mut self, flat: &[f32], version: u64) -> Result<(), weights::FlatError> {
        weights::load_flat(&self.model.vs, flat)?;
        self.version = version;
        Ok(())
    }

    /// π(·|s,g) for each environment's current observation.
    fn policy_probs(&self) -> Vec<Probs> {
        let v = &self.world.views;
        let mut b = ViewBatchBuilder::new(v.height, v.width, true);
        for s in &self.slots {
            b.push(s.obs.node as u64, s.obs.state_view(), s.obs.goal as u64, s.obs.goal_view());
        }
        let probs = tch::no_grad(|| self.model.net.forward(&b.build(self.device)).probs().to_kind(Kind::Float).to_device(Device::Cpu));
        let flat = Vec::<f32>::try_from(probs.flatten(0, -1)).expect("probabilities are f32");
        flat.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
    }

    /// One step of every environment; returns the trajectories that this step completed.
    /// `episodes` (training episodes so far) drives ε schedules.
    pub fn step(&mut self, episodes: u64) -> Vec<Trajectory> {
        let probs = self.policy_probs();
        let mut done = Vec::new();
        let n = self.world.views.pixels_per_view();
        for (i, pi) in probs.iter().enumerate() {
            let b = self.policy.act(pi, episodes, &mut self.rng);
            let slot = &mut self.slots[i];
            let step = slot.env.step(Action::from_index(b.action).expect("policies return 0..3"));
            slot.episode_return += step.reward;
            slot.steps.push(StepRecord { mu: b.mu, reward: step.reward, action: b.action as u8, terminated: step.terminated as u8, _pad: [0; 2] });
            slot.pixels.extend_from_slice(step.obs.state_view());
            let ended = step.terminated || step.truncated;
            if ended || slot.steps.len() >= self.settings.rollout_len as usize {
                slot.pixels.extend_from_slice(step.obs.goal_view());
                let episode = if ended {
                    EpisodeEnd {
                        ended: 1,
                        success: (step.outcome == Outcome::Goal && slot.env.steps() < self.settings.success_below_actions) as u8,
                        _pad: [0; 2],
                        length: slot.env.steps(),
                        episode_return: slot.episode_return,
                    }
                } else {
                    EpisodeEnd::default()
                };
                let meta = TrajectoryMeta { actor_id: self.settings.actor_id, policy_version: self.version, seq: self.seq, episode };
                self.seq += 1;
                done.push(Trajectory { meta, steps: std::mem::take(&mut slot.steps), pixels: std::mem::take(&mut slot.pixels), pixels_per_view: n });
                slot.obs = if ended {
                    slot.episode_return = 0.0;
                    slot.env.reset(None)
                } else {
                    step.obs
                };
                slot.pixels.extend_from_slice(slot.obs.state_view());
            } else {
                slot.obs = step.obs;
            }
        }
        done
    }
}
