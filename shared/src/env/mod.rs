//! The topological navigation environment, Gymnasium-like: `reset` gives the first observation,
//! `step` gives observation, reward, `terminated` and `truncated`.
//!
//! A [`World`] (map, views, distances) is loaded once and shared by every environment copy.

pub mod views;

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::Config;
use crate::map::graph::Distances;
use crate::map::{Action, Map, MapError, Target};
pub use views::ViewSet;

/// Rewards and limits of an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSettings {
    pub step_reward: f32,
    pub offroad_reward: f32,
    pub goal_reward: f32,
    pub max_episode_steps: u32,
}

impl EnvSettings {
    pub fn from_config(cfg: &Config) -> Self {
        EnvSettings {
            step_reward: cfg.env.step_reward,
            offroad_reward: cfg.env.offroad_reward,
            goal_reward: cfg.env.goal_reward,
            max_episode_steps: cfg.env.max_episode_steps,
        }
    }
}

/// Everything immutable about an environment, shared by its copies.
#[derive(Debug)]
pub struct World {
    pub map: Map,
    pub views: ViewSet,
    pub distances: Distances,
    /// The (start, goal) pairs episodes are drawn from: distinct and reachable.
    pub pairs: Vec<(u32, u32)>,
}

impl World {
    pub fn new(map: Map, views: ViewSet) -> Result<World, MapError> {
        let distances = Distances::of(&map);
        let pairs = distances.reachable_pairs();
        if pairs.is_empty() {
            return Err(MapError::NoReachablePair { file: map.source.clone() });
        }
        Ok(World { map, views, distances, pairs })
    }

    /// Loads the configured map and its views.
    pub fn from_config(cfg: &Config) -> Result<World, MapError> {
        let map = Map::load(&cfg.env.map)?;
        let views = ViewSet::load(&map, cfg.env.image_height, cfg.env.image_width, &views::render_settings(cfg))?;
        World::new(map, views)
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

/// What one observation shows: the current view and the goal view (u8, `height x width`).
/// The node indices are there for logging and route drawing; the agent sees only pixels.
#[derive(Clone, Debug)]
pub struct Observation {
    pub node: usize,
    pub goal: usize,
    world: Arc<World>,
}

impl Observation {
    pub fn state_view(&self) -> &[u8] {
        self.world.views.view(self.node)
    }
    pub fn goal_view(&self) -> &[u8] {
        self.world.views.view(self.goal)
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
}

/// One environment copy.
pub struct NavEnv {
    world: Arc<World>,
    settings: EnvSettings,
    rng: ChaCha8Rng,
    node: usize,
    goal: usize,
    steps: u32,
    done: bool,
}

impl NavEnv {
    pub fn new(world: Arc<World>, settings: EnvSettings, seed: u64) -> Self {
        NavEnv { world, settings, rng: ChaCha8Rng::seed_from_u64(seed), node: 0, goal: 1, steps: 0, done: true }
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// Starts an episode at a uniformly drawn (start, goal) pair; a seed re-seeds the draw.
    pub fn reset(&mut self, seed: Option<u64>) -> Observation {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let (s, g) = self.world.pairs[self.rng.random_range(0..self.world.pairs.len())];
        self.reset_to(s as usize, g as usize)
    }

    /// Starts an episode at a given pair (evaluation of fixed routes, tests).
    pub fn reset_to(&mut self, start: usize, goal: usize) -> Observation {
        assert!(start != goal && start < self.world.map.len() && goal < self.world.map.len(), "reset_to needs two distinct node indices");
        self.node = start;
        self.goal = goal;
        self.steps = 0;
        self.done = false;
        self.observation()
    }

    /// Takes one action. Calling it after the episode ended is a programming error.
    pub fn step(&mut self, action: Action) -> Step {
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
        Step { obs: self.observation(), reward, terminated, truncated, outcome }
    }

    /// Actions taken in the current episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    fn observation(&self) -> Observation {
        Observation { node: self.node, goal: self.goal, world: self.world.clone() }
    }
}

#[cfg(test)]
mod tests;
