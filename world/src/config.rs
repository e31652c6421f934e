//! The world's configuration sections (`[env]`, `[render]`, `[protocol]` of a run's TOML) and
//! [`WorldConfig`], what a world is built from. The agent's `Config` holds these same sections
//! beside its own; the defaults are the ones `configs/default.toml` declares.

use serde::{Deserialize, Serialize};

/// The built-in defaults of every run, the agent's sections included.
pub const DEFAULT_TOML: &str = include_str!("../../configs/default.toml");

/// Everything a [`crate::env::World`] is built from.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldConfig {
    /// The run's master seed (`run.seed`): it draws the held-out goals.
    pub seed: u64,
    pub env: EnvConfig,
    pub render: RenderConfig,
    pub protocol: ProtocolConfig,
}

/// Why a world configuration could not be read or changed.
#[derive(Debug, thiserror::Error)]
pub enum WorldConfigError {
    /// A `section.key=value` setting is not of that form.
    #[error("{arg}: expected section.key=value")]
    BadSet { arg: String },
    /// A key the world's sections do not have.
    #[error("`{key}`: unknown key (the world's sections are run.seed, env, render, protocol)")]
    UnknownKey { key: String },
    /// A value the section cannot hold.
    #[error("`{key}`: {message}")]
    Invalid { key: String, message: String },
}

#[derive(Deserialize)]
struct Sections {
    run: toml::Table,
    env: EnvConfig,
    render: RenderConfig,
    protocol: ProtocolConfig,
}

impl WorldConfig {
    /// The defaults of `configs/default.toml`.
    pub fn default_config() -> WorldConfig {
        let s: Sections = toml::from_str(DEFAULT_TOML).expect("configs/default.toml is valid (tested)");
        let seed = s.run.get("seed").and_then(|v| v.as_integer()).expect("run.seed is an integer") as u64;
        WorldConfig { seed, env: s.env, render: s.render, protocol: s.protocol }
    }

    /// Sets one `section.key=value` (`env.appearance=per_visit`, `run.seed=3`); a value that is
    /// not TOML is taken as a string. The key must exist and the value must fit its type.
    pub fn set(&mut self, arg: &str) -> Result<(), WorldConfigError> {
        let (key, value) = arg.split_once('=').ok_or_else(|| WorldConfigError::BadSet { arg: arg.into() })?;
        let (key, value) = (key.trim(), value.trim());
        let (section, field) = key.split_once('.').ok_or_else(|| WorldConfigError::BadSet { arg: arg.into() })?;
        let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(value.into())),
            Err(_) => toml::Value::String(value.into()),
        };
        let unknown = || WorldConfigError::UnknownKey { key: key.to_string() };
        let invalid = |e: toml::de::Error| WorldConfigError::Invalid { key: key.to_string(), message: e.message().to_string() };
        fn apply<T: Serialize + for<'de> Deserialize<'de>>(
            t: &T,
            field: &str,
            v: toml::Value,
        ) -> Result<Option<T>, toml::de::Error> {
            let mut table = toml::Table::try_from(t).expect("a section always serialises");
            let Some(old) = table.get(field) else { return Ok(None) };
            // An integer where a float is expected is the float, as the run's loader takes it.
            let v = match (old, v) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (_, v) => v,
            };
            table.insert(field.to_string(), v);
            T::deserialize(table).map(Some)
        }
        match section {
            "run" if field == "seed" => match parsed {
                toml::Value::Integer(i) if i >= 0 => self.seed = i as u64,
                _ => return Err(WorldConfigError::Invalid { key: key.into(), message: "expected a non-negative integer".into() }),
            },
            "env" => self.env = apply(&self.env, field, parsed).map_err(invalid)?.ok_or_else(unknown)?,
            "render" => self.render = apply(&self.render, field, parsed).map_err(invalid)?.ok_or_else(unknown)?,
            "protocol" => self.protocol = apply(&self.protocol, field, parsed).map_err(invalid)?.ok_or_else(unknown)?,
            _ => return Err(unknown()),
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// `builtin:town02`, `generate:NxM[:seed=S]` (a generated town), a `.toml` map or a CARLA
    /// planner file.
    pub map: String,
    pub image_height: u32,
    pub image_width: u32,
    pub step_reward: f32,
    pub offroad_reward: f32,
    pub goal_reward: f32,
    /// Actions after which an episode is truncated.
    pub max_episode_steps: u32,
    /// How a place looks from visit to visit.
    pub appearance: AppearanceMode,
    /// Conditions per node with `variants`.
    pub variants: u32,
    /// The goal's picture.
    pub goal_condition: GoalCondition,
    /// Condition families never shown in training.
    pub held_out_families: Vec<String>,
    /// Fraction of the nodes never a goal in training.
    pub held_out_goals: f64,
}

/// How a place looks from visit to visit (`env.appearance`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AppearanceMode {
    /// One picture per node.
    Fixed,
    /// `env.variants` conditions per node, rendered at start; each visit draws one.
    Variants,
    /// A fresh condition rendered at every step.
    PerVisit,
}

impl AppearanceMode {
    pub fn name(self) -> &'static str {
        match self {
            AppearanceMode::Fixed => "fixed",
            AppearanceMode::Variants => "variants",
            AppearanceMode::PerVisit => "per_visit",
        }
    }
}

/// The goal's picture (`env.goal_condition`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalCondition {
    /// The fixed world's view of the goal node.
    Reference,
    /// A condition drawn like the states'.
    Random,
}

/// How success is judged (`protocol.success`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuccessKind {
    /// The goal in fewer than `success_below_actions` actions (the paper's rule).
    BelowActions,
    /// The goal in at most shortest path + `success_slack` actions.
    ShortestPlus,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderConfig {
    pub seed: u64,
    pub fov_deg: f32,
    pub camera_height_m: f32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolConfig {
    pub train_episodes: u64,
    pub eval_every: u64,
    pub eval_episodes: u32,
    pub test_episodes: u32,
    /// How success is judged.
    pub success: SuccessKind,
    pub success_below_actions: u32,
    /// Extra actions over the shortest path with `shortest_plus`.
    pub success_slack: u32,
    pub eval_greedy: bool,
    /// Threads an evaluation steps its environments on (0: one per core).
    pub eval_threads: u32,
    pub checkpoint_every: u64,
}

impl ProtocolConfig {
    /// `eval_threads` resolved: 0 is one per core.
    pub fn eval_threads(&self) -> usize {
        match self.eval_threads {
            0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            n => n as usize,
        }
    }
}

