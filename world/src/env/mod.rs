//! The topological navigation environment, Gymnasium-like: `reset` gives the first observation,
//! `step` gives observation, reward, `terminated` and `truncated`.
//!
//! A [`World`] (map, views, distances, appearance) is loaded once and shared by every
//! environment copy. What a copy shows depends on the world's [`appearance`] and on the copy's
//! [`Split`]: training's conditions and goals, or the held-out ones of a test.

pub mod appearance;
pub mod batch;
pub mod chance;
pub mod episodes;
mod state;
pub mod views;

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{SuccessKind, WorldConfig};
use crate::map::graph::Distances;
use crate::map::{Action, Map, MapError, Target};
pub use appearance::{Appearance, Conditions, Drawn, Goals, Shown, Split};
pub use views::ViewSet;

/// When an episode that reached its goal counts as a success.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SuccessRule {
    /// In fewer than this many actions (the paper's rule; 10 is Town 02's diameter).
    BelowActions(u32),
    /// In at most the pair's shortest path plus this many actions.
    ShortestPlus(u32),
}

impl SuccessRule {
    pub fn from_config(cfg: &WorldConfig) -> SuccessRule {
        match cfg.protocol.success {
            SuccessKind::BelowActions => SuccessRule::BelowActions(cfg.protocol.success_below_actions),
            SuccessKind::ShortestPlus => SuccessRule::ShortestPlus(cfg.protocol.success_slack),
        }
    }

    /// Whether reaching the goal after `actions` actions, on a pair `shortest` actions apart, succeeds.
    pub fn success(self, actions: u32, shortest: u32) -> bool {
        match self {
            SuccessRule::BelowActions(n) => actions < n,
            SuccessRule::ShortestPlus(k) => actions <= shortest + k,
        }
    }

    /// How the README and reports state the rule.
    pub fn describe(self) -> String {
        match self {
            SuccessRule::BelowActions(n) => format!("goal in fewer than {n} actions"),
            SuccessRule::ShortestPlus(k) => format!("goal within shortest path + {k} actions"),
        }
    }
}

/// Rewards and limits of an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSettings {
    pub step_reward: f32,
    pub offroad_reward: f32,
    pub goal_reward: f32,
    pub max_episode_steps: u32,
    pub success: SuccessRule,
}

impl EnvSettings {
    pub fn from_config(cfg: &WorldConfig) -> Self {
        EnvSettings {
            step_reward: cfg.env.step_reward,
            offroad_reward: cfg.env.offroad_reward,
            goal_reward: cfg.env.goal_reward,
            max_episode_steps: cfg.env.max_episode_steps,
            success: SuccessRule::from_config(cfg),
        }
    }
}

/// Everything immutable about an environment, shared by its copies.
#[derive(Debug)]
pub struct World {
    pub map: Map,
    /// Every stored picture (see [`appearance`] for the layout); the first `map.len()` are the
    /// nodes' reference views.
    pub views: ViewSet,
    pub distances: Distances,
    /// Every distinct, reachable (start, goal) pair.
    pub pairs: Vec<(u32, u32)>,
    pub appearance: Appearance,
    /// Nodes that are never a goal in training.
    pub held_out_goals: Vec<bool>,
    /// The pairs each [`Goals`] draws from.
    seen_goal_pairs: Vec<(u32, u32)>,
    unseen_goal_pairs: Vec<(u32, u32)>,
}

impl World {
    /// A `fixed` world with every node a possible goal.
    pub fn new(map: Map, views: ViewSet) -> Result<World, MapError> {
        let n = map.len();
        World::with(map, views, Appearance::fixed(n), vec![false; n])
    }

    fn with(map: Map, views: ViewSet, appearance: Appearance, held_out_goals: Vec<bool>) -> Result<World, MapError> {
        let distances = Distances::of(&map);
        let pairs = distances.reachable_pairs();
        if pairs.is_empty() {
            return Err(MapError::NoReachablePair { file: map.source.clone() });
        }
        let (unseen_goal_pairs, seen_goal_pairs) = pairs.iter().partition(|p| held_out_goals[p.1 as usize]);
        Ok(World { map, views, distances, pairs, appearance, held_out_goals, seen_goal_pairs, unseen_goal_pairs })
    }

    /// Loads the configured map, its views and its appearance.
    pub fn from_config(cfg: &WorldConfig) -> Result<World, MapError> {
        let map = Map::load(&cfg.env.map)?;
        let settings = views::render_settings(cfg);
        let mut views = ViewSet::load(&map, cfg.env.image_height, cfg.env.image_width, &settings)?;
        let mut appearance = Appearance::new(cfg, &map);
        // One town for every changing picture: the variants rendered now, or per_visit's at
        // every step (the fixed world's views are rendered above).
        let changing = appearance.mode != crate::config::AppearanceMode::Fixed;
        let renderer = map.geometry.as_ref().filter(|_| changing).map(|g| {
            crate::render::FastRenderer::new(g, &settings).with_ground(cfg.render.ground).with_resolution(cfg.render.resolution)
        });
        let rendered = map.nodes.iter().filter(|n| matches!(n.view, crate::map::ViewSource::Rendered)).count();
        if changing && rendered < map.len() {
            tracing::warn!(
                "env.appearance = {}: {} of the {} nodes of {} have image files, which look the same in every condition",
                appearance.mode.name(),
                map.len() - rendered,
                map.len(),
                map.source
            );
        }
        let plan = appearance.variant_plan();
        if !plan.is_empty() {
            views = views.with_variants(&plan, |node, cond| {
                let r = renderer.as_ref().expect("a condition is planned only for rendered nodes");
                r.render(&map.nodes[node].pose.expect("rendered nodes have poses"), cond)
            });
        }
        if appearance.mode == crate::config::AppearanceMode::PerVisit {
            appearance.renderer = renderer;
        }
        let held = appearance::held_out_goals(map.len(), cfg.env.held_out_goals, cfg.seed);
        World::with(map, views, appearance, held)
    }

    /// The pairs episodes of `goals` draw from; all pairs when none is held out.
    pub fn pairs_for(&self, goals: Goals) -> &[(u32, u32)] {
        match goals {
            Goals::Seen => &self.seen_goal_pairs,
            Goals::Unseen if self.unseen_goal_pairs.is_empty() => &self.pairs,
            Goals::Unseen => &self.unseen_goal_pairs,
        }
    }

    /// Whether some goals are held out of training.
    pub fn holds_out_goals(&self) -> bool {
        !self.unseen_goal_pairs.is_empty()
    }

    /// One line for the log when a map loads.
    pub fn summary(&self) -> String {
        let left_out = self.distances.unreachable_pairs();
        let valid: usize = self.map.nodes.iter().map(|n| n.next.iter().filter(|t| matches!(t, Target::Node(_))).count()).sum();
        format!(
            "map {} ({}): {} nodes, {} of {} node-action pairs lead to a node, {} (start, goal) pairs, {} left out as unreachable",
            self.map.name,
            self.map.source,
            self.map.len(),
            valid,
            self.map.len() * crate::map::NUM_ACTIONS,
            self.pairs.len(),
            left_out
        )
    }
}

/// What one observation shows: the current view and the goal view (u8, `height x width`, or
/// pooled where [`Shown::Fresh`] says so). The node indices are there for logging and route
/// drawing; the agent sees only pixels.
#[derive(Clone, Debug)]
pub struct Observation {
    pub node: usize,
    pub goal: usize,
    pub state: Shown,
    pub goal_shown: Shown,
    world: Arc<World>,
}

impl Observation {
    /// The bytes of the current picture: a stored view whole, a fresh one as it was drawn.
    pub fn state_view(&self) -> &[u8] {
        self.pixels(&self.state)
    }
    /// The bytes of the goal's picture, as [`Self::state_view`]'s.
    pub fn goal_view(&self) -> &[u8] {
        self.pixels(&self.goal_shown)
    }
    fn pixels<'a>(&'a self, s: &'a Shown) -> &'a [u8] {
        match s {
            Shown::Stored(i) => self.world.views.view(*i),
            Shown::Fresh { bytes, .. } => bytes,
        }
    }
}

/// How a step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Moved,
    Offroad,
    Goal,
}

#[derive(Clone, Debug)]
pub struct Step {
    pub obs: Observation,
    pub reward: f32,
    /// The episode ended for good (goal or off the road): no bootstrap past it.
    pub terminated: bool,
    /// The step limit cut the episode.
    pub truncated: bool,
    pub outcome: Outcome,
    /// The goal was reached within the success rule.
    pub success: bool,
}

/// A step's consequences without its observation ([`NavEnv::step_unobserved`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
    pub outcome: Outcome,
    pub success: bool,
}

/// What an environment copy has drawn: condition families and seeds, and goals. The held-out
/// split is checked against these on real runs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DrawLog {
    /// Pictures per family name (`reference` for the reference condition).
    pub families: std::collections::BTreeMap<String, u64>,
    /// Smallest and largest condition seed drawn (reference pictures not counted).
    pub seeds: Option<(u64, u64)>,
    /// Goal nodes (indices) of the episodes started.
    pub goals: std::collections::BTreeSet<usize>,
}

impl DrawLog {
    fn note(&mut self, d: Drawn) {
        let name = d.family.map_or("reference", |f| f.name());
        *self.families.entry(name.to_string()).or_default() += 1;
        if d.family.is_some() {
            self.seeds = Some(self.seeds.map_or((d.seed, d.seed), |(lo, hi)| (lo.min(d.seed), hi.max(d.seed))));
        }
    }

    /// Adds another log's draws.
    pub fn merge(&mut self, o: &DrawLog) {
        for (k, v) in &o.families {
            *self.families.entry(k.clone()).or_default() += v;
        }
        if let Some((lo, hi)) = o.seeds {
            self.seeds = Some(self.seeds.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
        }
        self.goals.extend(&o.goals);
    }

    /// As `summary.json` and the actors' profiles hold it (goals as map-file ids).
    pub fn to_json(&self, map: &Map) -> serde_json::Value {
        serde_json::json!({
            "families": self.families,
            "seed_min": self.seeds.map(|s| s.0),
            "seed_max": self.seeds.map(|s| s.1),
            "goals": self.goals.iter().map(|&g| map.nodes[g].id).collect::<Vec<_>>(),
        })
    }
}

/// One environment copy.
pub struct NavEnv {
    world: Arc<World>,
    settings: EnvSettings,
    split: Split,
    rng: ChaCha8Rng,
    node: usize,
    goal: usize,
    shortest: u32,
    goal_shown: Shown,
    /// The picture the last observation showed of the current node.
    shown: Shown,
    steps: u32,
    done: bool,
    log: DrawLog,
}

impl NavEnv {
    /// A training copy ([`Split::TRAIN`]).
    pub fn new(world: Arc<World>, settings: EnvSettings, seed: u64) -> Self {
        NavEnv::with_split(world, settings, seed, Split::TRAIN)
    }

    /// A copy drawing the conditions and goals of `split`.
    pub fn with_split(world: Arc<World>, settings: EnvSettings, seed: u64, split: Split) -> Self {
        NavEnv {
            world,
            settings,
            split,
            rng: ChaCha8Rng::seed_from_u64(seed),
            node: 0,
            goal: 1,
            shortest: 0,
            goal_shown: Shown::Stored(1),
            shown: Shown::Stored(0),
            steps: 0,
            done: true,
            log: DrawLog::default(),
        }
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// What this copy has drawn so far.
    pub fn log(&self) -> &DrawLog {
        &self.log
    }

    /// Starts an episode at a uniformly drawn (start, goal) pair of the split; a seed re-seeds the draw.
    pub fn reset(&mut self, seed: Option<u64>) -> Observation {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let (s, g) = self.draw_pair();
        self.reset_to(s, g)
    }

    /// Starts an episode at the pair `reset(None)` would draw, without drawing or rendering
    /// a picture: for a behaviour that does not look (a random policy), which then moves with
    /// [`NavEnv::step_unobserved`]. Returns (start, goal).
    pub fn reset_unobserved(&mut self) -> (usize, usize) {
        let (s, g) = self.draw_pair();
        self.begin(s, g);
        (s, g)
    }

    /// The (start, goal) pair of the next episode: the first draw after a seed.
    fn draw_pair(&mut self) -> (usize, usize) {
        let pairs = self.world.pairs_for(self.split.goals);
        let (s, g) = pairs[self.rng.random_range(0..pairs.len())];
        (s as usize, g as usize)
    }

    fn begin(&mut self, start: usize, goal: usize) {
        assert!(start != goal && start < self.world.map.len() && goal < self.world.map.len(), "reset_to needs two distinct node indices");
        self.node = start;
        self.goal = goal;
        self.shortest = self.world.distances.get(start, goal).unwrap_or(u32::MAX / 2);
        self.steps = 0;
        self.done = false;
    }

    /// Starts an episode at a given pair (evaluation of fixed routes, tests).
    pub fn reset_to(&mut self, start: usize, goal: usize) -> Observation {
        self.begin(start, goal);
        let world = self.world.clone();
        let (shown, drawn) = world.appearance.show_goal(goal, self.split.conditions, &mut self.rng);
        self.goal_shown = shown;
        self.log.note(drawn);
        self.log.goals.insert(goal);
        self.observation()
    }

    /// Takes one action. Calling it after the episode ended is a programming error.
    pub fn step(&mut self, action: Action) -> Step {
        let t = self.step_unobserved(action);
        Step { obs: self.observation(), reward: t.reward, terminated: t.terminated, truncated: t.truncated, outcome: t.outcome, success: t.success }
    }

    /// Takes one action without drawing or rendering the next picture: the same move,
    /// reward, ending and success rule as [`NavEnv::step`].
    pub fn step_unobserved(&mut self, action: Action) -> Transition {
        assert!(!self.done, "step() after the episode ended; call reset()");
        self.steps += 1;
        let s = self.settings;
        let (reward, terminated, outcome) = match self.world.map.next(self.node, action) {
            Target::Offroad => (s.step_reward + s.offroad_reward, true, Outcome::Offroad),
            Target::Node(n) => {
                self.node = n;
                if n == self.goal {
                    (s.step_reward + s.goal_reward, true, Outcome::Goal)
                } else {
                    (s.step_reward, false, Outcome::Moved)
                }
            }
        };
        let truncated = !terminated && self.steps >= s.max_episode_steps;
        self.done = terminated || truncated;
        let success = outcome == Outcome::Goal && s.success.success(self.steps, self.shortest);
        Transition { reward, terminated, truncated, outcome, success }
    }

    /// The node the agent stands on.
    pub fn node(&self) -> usize {
        self.node
    }

    /// The current episode's goal node.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// Actions taken in the current episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Actions on the shortest route of the current episode's pair.
    pub fn shortest(&self) -> u32 {
        self.shortest
    }

    fn observation(&mut self) -> Observation {
        let world = self.world.clone();
        let (state, drawn) = world.appearance.show(self.node, self.split.conditions, &mut self.rng);
        self.log.note(drawn);
        self.shown = state.clone();
        Observation { node: self.node, goal: self.goal, state, goal_shown: self.goal_shown.clone(), world }
    }

    /// The last observation again, drawing nothing: what a restored copy shows
    /// ([`NavEnv::load_state`]).
    pub fn current(&self) -> Observation {
        Observation { node: self.node, goal: self.goal, state: self.shown.clone(), goal_shown: self.goal_shown.clone(), world: self.world.clone() }
    }
}

#[cfg(test)]
mod tests;
