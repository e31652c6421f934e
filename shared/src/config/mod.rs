//! Configuration: TOML, every key declared once in `configs/default.toml` (embedded here), files
//! and `--set` overrides layered on top, then validated into [`Config`].

mod load;
pub mod reference;
mod remote_files;
mod validate;

use serde::{Deserialize, Serialize};

pub use load::{ConfigError, ConfigLoader};
pub use remote_files::{check_remote_files, RemoteFileError, RemoteSecrets, Side};
pub use validate::{host_tag, link_endpoint, tcp_endpoint, LinkProtocol};
// The world's sections are the world crate's own (the Python package reads them too).
pub use navworld::config::{AppearanceMode, EnvConfig, GoalCondition, ProtocolConfig, RenderConfig, SuccessKind, WorldConfig};

/// The built-in defaults; the single place where default values are written.
pub const DEFAULT_TOML: &str = include_str!("../../../configs/default.toml");

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub render: RenderConfig,
    pub model: ModelConfig,
    pub exploration: ExplorationConfig,
    pub learner: LearnerConfig,
    pub augment: AugmentConfig,
    pub actor: ActorConfig,
    pub distributed: DistributedConfig,
    pub protocol: ProtocolConfig,
    pub remote: RemoteConfig,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Master seed of a run.
    pub seed: u64,
    /// Parent folder of run folders when `--out` is not given.
    pub out_root: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fusion {
    Concat,
    Hadamard,
    GatedAttention,
    Film,
}

impl Fusion {
    pub const ALL: [Fusion; 4] = [Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention, Fusion::Film];
    pub fn name(self) -> &'static str {
        match self {
            Fusion::Concat => "concat",
            Fusion::Hadamard => "hadamard",
            Fusion::GatedAttention => "gated_attention",
            Fusion::Film => "film",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub fusion: Fusion,
    pub gate_on_feature_map: bool,
    pub share_encoder: bool,
    pub downsample: u32,
    pub conv_channels: Vec<i64>,
    pub conv_kernels: Vec<i64>,
    pub conv_strides: Vec<i64>,
    pub embedding_size: i64,
    pub hidden_size: i64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exploration {
    EpsilonGreedy,
    Categorical,
    EpsilonCategorical,
    /// ε-categorical whose ε follows the actor's recent success rate.
    Adaptive,
}

impl Exploration {
    pub const ALL: [Exploration; 4] = [Exploration::EpsilonGreedy, Exploration::Categorical, Exploration::EpsilonCategorical, Exploration::Adaptive];
    pub fn name(self) -> &'static str {
        match self {
            Exploration::EpsilonGreedy => "epsilon_greedy",
            Exploration::Categorical => "categorical",
            Exploration::EpsilonCategorical => "epsilon_categorical",
            Exploration::Adaptive => "adaptive",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplorationConfig {
    pub exploration: Exploration,
    pub epsilon: f64,
    pub eps_start: f64,
    pub eps_end: f64,
    pub eps_decay_episodes: u64,
    /// adaptive: ε with no recent success.
    pub adaptive_eps_max: f64,
    /// adaptive: ε with only recent successes.
    pub adaptive_eps_min: f64,
    /// adaptive: training episodes the success rate is taken over.
    pub adaptive_window: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Optimizer {
    Rmsprop,
    Adam,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceKind {
    Cpu,
    Cuda,
}

/// Which views the transforms of `[augment]` change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AugmentTarget {
    Both,
    State,
    Goal,
}

impl AugmentTarget {
    pub fn state(self) -> bool {
        self != AugmentTarget::Goal
    }
    pub fn goal(self) -> bool {
        self != AugmentTarget::State
    }
}

/// `[augment]`: the levers for learning places rather than pictures; each key's meaning is in
/// `configs/default.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    pub shift_px: u32,
    pub brightness: f64,
    pub contrast: f64,
    pub gamma: f64,
    pub noise_std: f64,
    pub haze_min_m: f64,
    pub haze_max_m: f64,
    pub apply_to: AugmentTarget,
    pub drac_weight: f64,
    pub same_place_weight: f64,
    pub same_place_nodes: u32,
    pub same_place_temperature: f64,
}

impl AugmentConfig {
    /// Whether some transform changes the views.
    pub fn transforms(&self) -> bool {
        self.shift_px > 0 || self.brightness > 0.0 || self.contrast > 0.0 || self.gamma > 0.0 || self.noise_std > 0.0 || self.haze_min_m > 0.0
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    pub trust_region: bool,
    pub replay_ratio: u32,
    pub replay_poisson: bool,
    pub gamma: f64,
    pub reward_scale: f64,
    pub truncation_c: f64,
    pub q_coef: f64,
    pub ent_coef: f64,
    pub trust_region_delta: f64,
    pub avg_alpha: f64,
    pub optimizer: Optimizer,
    pub lr: f64,
    pub rmsprop_alpha: f64,
    pub rmsprop_eps: f64,
    pub max_grad_norm: f64,
    pub rollout_len: u32,
    pub batch_trajectories: u32,
    pub replay_batch_trajectories: u32,
    pub replay_capacity: u32,
    pub replay_start: u32,
    pub dedup_views: bool,
    pub device: DeviceKind,
    pub threads: u32,
    pub max_nonfinite_updates: u32,
    /// Checkpoints hold the replay buffer, for an exact resume; only the latest keeps it.
    pub checkpoint_replay: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorConfig {
    /// Environment copies stepped together.
    pub envs: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistributedConfig {
    /// Actor processes the learner starts.
    pub actors: u32,
    /// Most actor processes the services accept at once.
    pub max_actors: u32,
    /// The learner's inbox in trajectories (oldest overwritten when full).
    pub inbox: u32,
    /// Weights are published after every this many updates.
    pub publish_every: u32,
    /// Trajectories an actor sends per weights version before it waits (0: never waits).
    pub trajectories_per_version: u32,
    /// Shares an actor may act beyond its newest version's before it waits (0: lock-step).
    pub shares_ahead: u32,
    /// Choose the distributed mode's split of the cores (learner threads, shares ahead) from
    /// the run's own measured costs, among [`Config::split_candidates`]; false: as set.
    pub auto_split: bool,
    /// Seconds each candidate split is timed for, twice per probe (the round after a switch to
    /// it settles and is not timed).
    pub split_window_s: f32,
    /// Seconds between the end of one probe of the candidate splits and the start of the next
    /// (costs change as episodes shorten); 0: one probe, at the start.
    pub split_probe_every_s: f32,
    /// libtorch threads per actor process.
    pub actor_threads: u32,
    /// Actors run under SCHED_IDLE: only on cycles the learner leaves free.
    pub idle_priority_actors: bool,
    /// Seconds an actor waits for the first weights.
    pub connect_timeout_s: u32,
    /// Seconds the round waits for one actor's share before it goes on without it (a
    /// straggler, until it is heard from again); 0: waits for every share.
    pub straggler_timeout_s: f32,
    /// Seconds an actor the round waits for may stay silent before it is killed and replaced;
    /// 0: never replaced.
    pub hung_actor_timeout_s: f32,
    /// Most distinct views the learner keeps for the whole run and announces to the actors,
    /// which then send those views as a hash only (0: every view in full).
    pub held_views: u32,
    /// Largest |reward| of one step a received trajectory may carry; larger ones are refused.
    pub max_abs_reward: f32,
    /// Periodic evaluations and the final tests run on the local actor processes, each whole on
    /// one actor with the weights of its evaluation point, while the learner trains on; false
    /// runs them inside the learner, which stops training meanwhile (docs/distributed.md).
    pub eval_on_actors: bool,
}

/// Actors on other hosts, joined to the learner's host over Zenoh by `navrl-bridge`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteConfig {
    /// Zenoh endpoints the learner's host listens on for actor hosts; empty: no actor hosts.
    pub listen: Vec<String>,
    /// Zenoh endpoints of the learner's host that an actor host connects to.
    pub connect: Vec<String>,
    /// Actor processes an actor host starts.
    pub actors: u32,
    /// An actor host's actor ids start here, apart from the learner host's (0..).
    pub actor_id_offset: u32,
    /// Seconds an actor host waits for the learner's host (run, config, first weights).
    pub connect_timeout_s: u32,
    /// PEM file of the run's CA certificate (mutual TLS); empty: no TLS.
    pub tls_ca: String,
    /// PEM file of this host's certificate.
    pub tls_cert: String,
    /// PEM file of this host's private key.
    pub tls_key: String,
    /// Host tags the learner's host lets join (certificate common names or user names).
    pub actor_hosts: Vec<String>,
    /// An actor host's user name in user/password mode; empty: its host tag.
    pub user: String,
    /// User/password mode: the learner host's `user:password` lines, or an actor host's password.
    pub password_file: String,
    /// Plain TCP without authentication.
    pub insecure: bool,
}

/// How a host's `[remote]` keys secure the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkMode {
    /// Mutual TLS with certificates of the run's CA.
    Tls,
    /// Zenoh user/password authentication on TCP.
    Password,
    /// Plain TCP, no authentication.
    Insecure,
}

impl RemoteConfig {
    /// The mode these keys select (validation guarantees they select exactly one).
    pub fn mode(&self) -> LinkMode {
        if !self.tls_ca.is_empty() || !self.tls_cert.is_empty() || !self.tls_key.is_empty() {
            LinkMode::Tls
        } else if !self.password_file.is_empty() {
            LinkMode::Password
        } else {
            LinkMode::Insecure
        }
    }
}

/// How the distributed mode shares the cores between the learner and its actors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct CoreSplit {
    /// libtorch threads of the learner (0: libtorch's default).
    pub learner_threads: u32,
    /// Shares an actor acts ahead of its newest weights.
    pub shares_ahead: u32,
}

impl Config {
    /// The splits the distributed mode may use, most preferred first: the one it starts with,
    /// and the one it keeps when the measured costs do not tell them apart. With
    /// `distributed.auto_split`: `learner.threads` in lock-step (the lowest policy lag), then
    /// with actors `max(1, shares_ahead)` shares ahead (acting overlaps the updates), then one
    /// learner thread with those shares ahead (a core left to acting). One thread in lock-step
    /// is not a candidate: the other cores would idle while the learner trains. Actors that
    /// never wait (`trajectories_per_version = 0`) have nothing to run ahead of: the threads
    /// alone vary. Without `auto_split`, the keys as set.
    pub fn split_candidates(&self) -> Vec<CoreSplit> {
        let d = &self.distributed;
        let threads = self.learner.threads;
        if !d.auto_split {
            return vec![CoreSplit { learner_threads: threads, shares_ahead: d.shares_ahead }];
        }
        let ahead = if d.trajectories_per_version == 0 { 0 } else { d.shares_ahead.max(1) };
        let mut c = vec![CoreSplit { learner_threads: threads, shares_ahead: 0 }, CoreSplit { learner_threads: threads, shares_ahead: ahead }];
        if threads != 1 {
            c.push(CoreSplit { learner_threads: 1, shares_ahead: ahead });
        }
        c.dedup();
        c
    }

    /// The split a distributed run starts with: the first of [`Config::split_candidates`].
    pub fn distributed_split(&self) -> CoreSplit {
        self.split_candidates()[0]
    }

    /// The split a run uses: the single-process mode (`local`) takes `learner.threads` and
    /// acts in step with its updates; the distributed mode takes [`Config::distributed_split`].
    pub fn core_split(&self, local: bool) -> CoreSplit {
        if local {
            CoreSplit { learner_threads: self.learner.threads, shares_ahead: 0 }
        } else {
            self.distributed_split()
        }
    }

    /// The built-in defaults.
    pub fn default_config() -> Config {
        ConfigLoader::new().finish().expect("configs/default.toml is valid (tested)")
    }

    /// The sections the world is built from (`[env]`, `[render]`, `[protocol]`, the run's seed).
    pub fn world(&self) -> WorldConfig {
        WorldConfig { seed: self.run.seed, env: self.env.clone(), render: self.render.clone(), protocol: self.protocol.clone(), pool: 1 }
            .for_downsample(self.model.downsample)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serialises")
    }
}

#[cfg(test)]
mod tests;
