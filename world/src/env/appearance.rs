//! How a place looks from visit to visit (`env.appearance`), and which conditions and goals an
//! environment copy may draw (its [`Split`]).
//!
//! Conditions ([`Condition`]) are drawn from a condition seed. Training draws seeds from
//! [`SEEN_SEEDS`] and families outside `env.held_out_families`; the unseen-condition tests draw
//! from the disjoint [`UNSEEN_SEEDS`] and only the held-out families (every family when none is
//! held out). So no picture shown in an unseen-condition test was ever shown in training.
//!
//! The stored views of a world are laid out as `[reference: N][seen variants: N*K][unseen
//! variants: N*K]` (the variant blocks only with `variants`), so every stored picture has one
//! index, and caches keyed by it (network inputs, per-view network parts) work for all three
//! appearances. `per_visit` pictures are rendered for one visit and never stored.

use std::ops::Range;
use std::sync::Arc;

use rand::Rng;

use crate::config::{AppearanceMode, GoalCondition, WorldConfig};
use crate::map::{CameraPose, Map, ViewSource};
use crate::render::{Condition, Family, FastRenderer};

/// Condition seeds of training (and of the seen-condition tests).
pub const SEEN_SEEDS: Range<u64> = 0..1 << 32;
/// Condition seeds of the unseen-condition tests, disjoint from [`SEEN_SEEDS`].
pub const UNSEEN_SEEDS: Range<u64> = 1 << 32..1 << 33;
// Checked when compiling: no training condition is ever a test condition.
const _: () = assert!(SEEN_SEEDS.end <= UNSEEN_SEEDS.start);

/// Which conditions pictures are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Conditions {
    /// Training's: seen seeds, training families.
    Seen,
    /// Held out: unseen seeds, held-out families.
    Unseen,
}

/// Which nodes goals are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Goals {
    /// Training's: every node except the held-out goals.
    Seen,
    /// Only the held-out goals.
    Unseen,
}

/// What an environment copy draws from: training uses [`Split::TRAIN`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Split {
    pub conditions: Conditions,
    pub goals: Goals,
}

impl Split {
    pub const TRAIN: Split = Split { conditions: Conditions::Seen, goals: Goals::Seen };
    pub const UNSEEN_CONDITIONS: Split = Split { conditions: Conditions::Unseen, goals: Goals::Seen };
    pub const UNSEEN_GOALS: Split = Split { conditions: Conditions::Seen, goals: Goals::Unseen };

    /// The name reports and `summary.json` use.
    pub fn name(self) -> &'static str {
        match (self.conditions, self.goals) {
            (Conditions::Seen, Goals::Seen) => "seen",
            (Conditions::Unseen, Goals::Seen) => "unseen_conditions",
            (Conditions::Seen, Goals::Unseen) => "unseen_goals",
            (Conditions::Unseen, Goals::Unseen) => "unseen_both",
        }
    }
}

/// One picture an observation shows.
#[derive(Clone, Debug)]
pub enum Shown {
    /// A stored view of the world, by index.
    Stored(usize),
    /// A picture rendered for this visit only: its bytes, pooled by `pooled` as they were drawn
    /// (1: the whole picture; else only its pooled form exists, [`crate::pooled::pool`]'s bytes).
    Fresh { bytes: Arc<Vec<u8>>, pooled: u32 },
}

/// The condition a picture was drawn under (`None` family: the reference condition).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Drawn {
    pub family: Option<Family>,
    pub seed: u64,
}

/// A world's appearance: its mode and what it needs to draw pictures.
pub struct Appearance {
    pub mode: AppearanceMode,
    /// Conditions per node and split with `variants` (1 otherwise).
    pub variants: usize,
    pub goal_condition: GoalCondition,
    /// Families training draws from.
    pub seen_families: Vec<Family>,
    /// Families the unseen-condition tests draw from.
    pub unseen_families: Vec<Family>,
    nodes: usize,
    /// Each node's pose when its view is rendered; `None` for an image file's node.
    poses: Vec<Option<CameraPose>>,
    /// The town, built once; only `per_visit` keeps it after start.
    pub(crate) renderer: Option<FastRenderer>,
    width: u32,
    height: u32,
    /// The factor fresh pictures are pooled by as they are drawn ([`WorldConfig::pool`]).
    pool: u32,
}

impl std::fmt::Debug for Appearance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Appearance").field("mode", &self.mode).field("variants", &self.variants).field("goal_condition", &self.goal_condition).finish()
    }
}

impl Appearance {
    /// The `fixed` appearance of a map of `nodes` views.
    pub fn fixed(nodes: usize) -> Appearance {
        Appearance {
            mode: AppearanceMode::Fixed,
            variants: 1,
            goal_condition: GoalCondition::Reference,
            seen_families: Family::ALL.to_vec(),
            unseen_families: Family::ALL.to_vec(),
            nodes,
            poses: vec![None; nodes],
            renderer: None,
            width: 0,
            height: 0,
            pool: 1,
        }
    }

    /// The configured appearance of `map`, without a renderer (`per_visit` worlds get the
    /// map's town once its variants, if any, are rendered).
    pub fn new(cfg: &WorldConfig, map: &Map) -> Appearance {
        let held: Vec<Family> = cfg.env.held_out_families.iter().filter_map(|f| Family::from_name(f)).collect();
        let seen_families: Vec<Family> = Family::ALL.into_iter().filter(|f| !held.contains(f)).collect();
        let unseen_families = if held.is_empty() { Family::ALL.to_vec() } else { held };
        let poses = map.nodes.iter().map(|n| if matches!(n.view, ViewSource::Rendered) { n.pose } else { None }).collect();
        let mode = cfg.env.appearance;
        Appearance {
            mode,
            variants: if mode == AppearanceMode::Variants { cfg.env.variants as usize } else { 1 },
            goal_condition: cfg.env.goal_condition,
            seen_families,
            unseen_families,
            nodes: map.len(),
            poses,
            renderer: None,
            width: cfg.env.image_width,
            height: cfg.env.image_height,
            pool: cfg.pool.max(1),
        }
    }

    /// The factor fresh pictures are pooled by as they are drawn (1: whole pictures).
    pub fn pool(&self) -> u32 {
        self.pool
    }

    fn families(&self, c: Conditions) -> &[Family] {
        match c {
            Conditions::Seen => &self.seen_families,
            Conditions::Unseen => &self.unseen_families,
        }
    }

    fn seeds(c: Conditions) -> Range<u64> {
        match c {
            Conditions::Seen => SEEN_SEEDS,
            Conditions::Unseen => UNSEEN_SEEDS,
        }
    }

    /// Condition `k` of node `node`'s variants in `c` (a fixed seed per node and variant).
    pub fn variant_condition(&self, node: usize, k: usize, c: Conditions) -> Condition {
        let seed = Self::seeds(c).start + (node * self.variants + k) as u64;
        Condition::draw(seed, self.families(c))
    }

    /// Stored views beyond the reference ones: the variants of both splits, in layout order,
    /// as (node, condition) pairs to render (image nodes repeat their image).
    pub fn variant_plan(&self) -> Vec<(usize, Option<Condition>)> {
        if self.mode != AppearanceMode::Variants {
            return Vec::new();
        }
        let mut plan = Vec::with_capacity(2 * self.nodes * self.variants);
        for c in [Conditions::Seen, Conditions::Unseen] {
            for n in 0..self.nodes {
                for k in 0..self.variants {
                    plan.push((n, self.poses[n].map(|_| self.variant_condition(n, k, c))));
                }
            }
        }
        plan
    }

    /// The stored view indices of `node`'s training-condition variants; `None` where the
    /// world stores none (`fixed`, `per_visit`) or the node keeps its image in every condition.
    pub fn training_variants(&self, node: usize) -> Option<Vec<usize>> {
        (self.mode == AppearanceMode::Variants && self.poses[node].is_some()).then(|| (0..self.variants).map(|k| self.variant_index(node, k, Conditions::Seen)).collect())
    }

    /// Index of a stored variant view.
    fn variant_index(&self, node: usize, k: usize, c: Conditions) -> usize {
        let block = match c {
            Conditions::Seen => 0,
            Conditions::Unseen => 1,
        };
        self.nodes + block * self.nodes * self.variants + node * self.variants + k
    }

    /// The picture of `node` at one visit under the conditions of `c`.
    pub fn show(&self, node: usize, c: Conditions, rng: &mut impl Rng) -> (Shown, Drawn) {
        let reference = (Shown::Stored(node), Drawn { family: None, seed: 0 });
        match self.mode {
            AppearanceMode::Fixed => reference,
            AppearanceMode::Variants => {
                let k = rng.random_range(0..self.variants);
                if self.poses[node].is_none() {
                    return (Shown::Stored(self.variant_index(node, k, c)), Drawn { family: None, seed: 0 });
                }
                let cond = self.variant_condition(node, k, c);
                (Shown::Stored(self.variant_index(node, k, c)), Drawn { family: cond.family, seed: cond.seed })
            }
            AppearanceMode::PerVisit => {
                let seed = rng.random_range(Self::seeds(c));
                let (Some(pose), Some(renderer)) = (self.poses[node], self.renderer.as_ref()) else {
                    return reference;
                };
                let cond = Condition::draw(seed, self.families(c));
                let (w, h, k) = (self.width, self.height, self.pool);
                let mut bytes = vec![0u8; ((w / k) * (h / k)) as usize];
                crate::stage!("render", renderer.render_pooled(&pose, &cond, k, &mut bytes));
                (Shown::Fresh { bytes: Arc::new(bytes), pooled: k }, Drawn { family: cond.family, seed })
            }
        }
    }

    /// The goal's picture: the reference view, or one drawn like a state's.
    pub fn show_goal(&self, node: usize, c: Conditions, rng: &mut impl Rng) -> (Shown, Drawn) {
        match self.goal_condition {
            GoalCondition::Reference => (Shown::Stored(node), Drawn { family: None, seed: 0 }),
            GoalCondition::Random => self.show(node, c, rng),
        }
    }
}

/// The nodes never a goal in training: `round(fraction * nodes)` of them (at least one when the
/// fraction is positive, and never all but one), drawn from `seed`.
pub fn held_out_goals(nodes: usize, fraction: f64, seed: u64) -> Vec<bool> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut out = vec![false; nodes];
    if fraction <= 0.0 || nodes < 3 {
        return out;
    }
    let count = ((fraction * nodes as f64).round() as usize).clamp(1, nodes - 2);
    let mut order: Vec<usize> = (0..nodes).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x601D_5EED));
    for &n in &order[..count] {
        out[n] = true;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_out_goals_are_drawn_once_per_seed() {
        let a = held_out_goals(32, 0.25, 1);
        assert_eq!(a.iter().filter(|&&h| h).count(), 8);
        assert_eq!(a, held_out_goals(32, 0.25, 1));
        assert_ne!(a, held_out_goals(32, 0.25, 2));
        assert_eq!(held_out_goals(32, 0.0, 1).iter().filter(|&&h| h).count(), 0);
        assert_eq!(held_out_goals(32, 0.001, 1).iter().filter(|&&h| h).count(), 1, "a positive fraction holds out at least one");
        assert_eq!(held_out_goals(4, 0.99, 1).iter().filter(|&&h| h).count(), 2, "two nodes are left to train on");
    }
}
