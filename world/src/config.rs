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
    /// The factor the pictures drawn at each visit (`env.appearance = "per_visit"`) are pooled
    /// by as they are drawn, when only their pooled form is ever seen: 1 keeps them whole.
    /// [`Self::for_downsample`] sets it; it is not a key of the TOML.
    pub pool: u32,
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
    /// This configuration for pictures seen averaged over `downsample` × `downsample` blocks:
    /// `render.resolution = "auto"` becomes half or full ([`crate::render::Resolution::resolve`]),
    /// and the pictures drawn at each visit are made pooled ([`Self::pool`]).
    pub fn for_downsample(mut self, downsample: u32) -> WorldConfig {
        self.render.resolution = self.render.resolution.resolve(downsample);
        self.pool = downsample.max(1);
        self
    }

    /// The defaults of `configs/default.toml`.
    pub fn default_config() -> WorldConfig {
        let s: Sections = toml::from_str(DEFAULT_TOML).expect("configs/default.toml is valid (tested)");
        let seed = s.run.get("seed").and_then(|v| v.as_integer()).expect("run.seed is an integer") as u64;
        WorldConfig { seed, env: s.env, render: s.render, protocol: s.protocol, pool: 1 }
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


/// A key that failed [`WorldConfig::validate`] (dotted, `env.variants`) and why.
pub type Invalid = (&'static str, String);

fn ensure(ok: bool, key: &'static str, message: impl Into<String>) -> Result<(), Invalid> {
    if ok {
        Ok(())
    } else {
        Err((key, message.into()))
    }
}

impl WorldConfig {
    /// Range checks of the world's keys that their types alone cannot express; the first
    /// failure names its dotted key. The agent's configuration runs these same checks on its
    /// `[env]`, `[render]` and `[protocol]` sections, and the Python package on its keyword
    /// arguments.
    pub fn validate(&self) -> Result<(), Invalid> {
        use crate::map::generate;
        use crate::render::Family;
        let e = &self.env;
        ensure(!e.map.is_empty(), "env.map", "must name a map (builtin:town02, generate:NxM[:seed=S] or a file)")?;
        if generate::is_spec(&e.map) {
            // Refused here, with the key, rather than when the environment loads the map.
            generate::TownSpec::parse(&e.map).map_err(|err| ("env.map", err.to_string()))?;
        }
        ensure((16..=4096).contains(&e.image_height), "env.image_height", format!("must be 16..=4096 pixels, got {}", e.image_height))?;
        ensure((16..=4096).contains(&e.image_width), "env.image_width", format!("must be 16..=4096 pixels, got {}", e.image_width))?;
        ensure(e.max_episode_steps >= 1, "env.max_episode_steps", "must be at least 1")?;
        for (key, v) in [("env.step_reward", e.step_reward), ("env.offroad_reward", e.offroad_reward), ("env.goal_reward", e.goal_reward)] {
            ensure(v.is_finite(), key, "must be a finite number")?;
        }
        ensure((1..=256).contains(&e.variants), "env.variants", format!("must be 1..=256 conditions per node, got {}", e.variants))?;
        for f in &e.held_out_families {
            ensure(Family::from_name(f).is_some(), "env.held_out_families", format!("`{f}` is not a condition family (expected clear, overcast, fog, rain or dusk)"))?;
        }
        ensure(e.held_out_families.len() < Family::ALL.len(), "env.held_out_families", "must leave at least one family for training")?;
        ensure((0.0..1.0).contains(&e.held_out_goals), "env.held_out_goals", format!("must be a fraction in [0, 1), got {}", e.held_out_goals))?;
        let r = &self.render;
        ensure(r.fov_deg > 1.0 && r.fov_deg < 179.0, "render.fov_deg", format!("must be between 1 and 179 degrees, got {}", r.fov_deg))?;
        let h = r.camera_height_m as f64;
        ensure(h > 0.0 && h.is_finite(), "render.camera_height_m", format!("must be a positive number, got {h}"))?;
        let p = &self.protocol;
        ensure(p.train_episodes >= 1, "protocol.train_episodes", "must be at least 1")?;
        ensure(p.eval_every >= 1, "protocol.eval_every", "must be at least 1")?;
        ensure(p.success_below_actions >= 1, "protocol.success_below_actions", "must be at least 1")?;
        ensure(p.checkpoint_every >= 1, "protocol.checkpoint_every", "must be at least 1")?;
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
    /// How drawn conditions' ground is shaded; a run folder written before the key existed
    /// was exact.
    #[serde(default)]
    pub ground: crate::render::GroundShading,
    /// At what resolution drawn conditions are shaded; a run folder written before the key
    /// existed was shaded at full resolution.
    #[serde(default)]
    pub resolution: crate::render::Resolution,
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


#[cfg(test)]
mod tests {
    use super::*;

    fn refused(sets: &[&str]) -> Invalid {
        let mut c = WorldConfig::default_config();
        for s in sets {
            c.set(s).unwrap();
        }
        c.validate().expect_err("refused")
    }

    #[test]
    fn the_defaults_and_the_harder_world_are_valid() {
        let mut c = WorldConfig::default_config();
        assert_eq!(c.validate(), Ok(()));
        for s in ["env.appearance=variants", "env.goal_condition=random", "env.held_out_families=[\"fog\"]", "env.held_out_goals=0.25", "env.map=generate:4x3:seed=2"] {
            c.set(s).unwrap();
        }
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn each_range_is_refused_with_its_key_and_the_value() {
        let cases: &[(&[&str], &str, &str)] = &[
            (&["env.map="], "env.map", "must name a map"),
            (&["env.map=generate:1x3"], "env.map", ""),
            (&["env.image_height=8"], "env.image_height", "got 8"),
            (&["env.image_width=5000"], "env.image_width", "got 5000"),
            (&["env.max_episode_steps=0"], "env.max_episode_steps", "at least 1"),
            (&["env.step_reward=nan"], "env.step_reward", "finite"),
            (&["env.offroad_reward=-inf"], "env.offroad_reward", "finite"),
            (&["env.goal_reward=inf"], "env.goal_reward", "finite"),
            (&["env.variants=0"], "env.variants", "got 0"),
            (&["env.variants=257"], "env.variants", "got 257"),
            (&["env.held_out_families=[\"snow\"]"], "env.held_out_families", "`snow` is not a condition family"),
            (&["env.held_out_families=[\"clear\",\"overcast\",\"fog\",\"rain\",\"dusk\"]"], "env.held_out_families", "at least one family"),
            (&["env.held_out_goals=1.0"], "env.held_out_goals", "got 1"),
            (&["env.held_out_goals=-0.1"], "env.held_out_goals", "got -0.1"),
            (&["render.fov_deg=180"], "render.fov_deg", "got 180"),
            (&["render.camera_height_m=0"], "render.camera_height_m", "got 0"),
            (&["protocol.train_episodes=0"], "protocol.train_episodes", "at least 1"),
            (&["protocol.eval_every=0"], "protocol.eval_every", "at least 1"),
            (&["protocol.success_below_actions=0"], "protocol.success_below_actions", "at least 1"),
            (&["protocol.checkpoint_every=0"], "protocol.checkpoint_every", "at least 1"),
        ];
        for (sets, key, part) in cases {
            let (k, m) = refused(sets);
            assert_eq!(k, *key, "{sets:?}: {m}");
            assert!(m.contains(part), "{sets:?}: `{m}` lacks `{part}`");
        }
    }
}
