//! The paper's evaluation: episodes with fresh random (start, goal) pairs, acting greedily
//! (argmax π) unless told to sample, never training. All episodes run together, one batched
//! forward pass per step.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind};

use crate::acting::{fresh_input, input_of, InputOf};
use crate::env::{DrawLog, EnvSettings, NavEnv, Outcome, Shown, Split, Step, World};
use crate::env::episodes::episode_seed;
use crate::map::Action;
use crate::model::batch::ViewBatchBuilder;
use crate::model::{NodeInputs, ViewInput};
use crate::model::Network;
use crate::policy::{argmax, sample, Probs};

/// One evaluated episode, enough to draw its route.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    pub start: usize,
    pub goal: usize,
    /// Nodes visited after each action (the start not included).
    pub path: Vec<usize>,
    pub outcome: Outcome,
    pub episode_return: f32,
    pub success: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct EvalResult {
    pub episodes: Vec<EpisodeRecord>,
    pub success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
    /// Mean policy entropy over every step taken, nats.
    pub mean_entropy: f64,
    /// What the episodes drew (conditions, goals).
    pub draws: DrawLog,
    /// Policy entropy summed over every step taken, nats, and the steps: `mean_entropy`'s parts.
    pub entropy_sum: f64,
    pub steps: u64,
}

/// One evaluated episode without its route: what a metrics row and `summary.json` need, and
/// what an actor reports of an evaluation it ran for the learner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeScore {
    pub start: usize,
    pub goal: usize,
    /// Actions taken: the nodes visited, plus one for a final step off the road.
    pub length: u32,
    pub outcome: Outcome,
    pub episode_return: f32,
    pub success: bool,
}

/// An evaluation's figures, computed the one way both modes use ([`summarize`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EvalSummary {
    pub episodes: usize,
    pub success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
    /// Mean policy entropy over every step taken, nats.
    pub mean_entropy: f64,
    pub draws: DrawLog,
}

/// The figures of an evaluation from its episodes in episode order (the sums run in that
/// order, so the same episodes give the same bits wherever they ran).
pub fn summarize(scores: &[EpisodeScore], entropy_sum: f64, steps: u64, draws: DrawLog) -> EvalSummary {
    let n = scores.len().max(1) as f64;
    EvalSummary {
        episodes: scores.len(),
        success_rate: scores.iter().filter(|r| r.success).count() as f64 / n,
        mean_return: scores.iter().map(|r| r.episode_return as f64).sum::<f64>() / n,
        mean_length: scores.iter().map(|r| r.length as f64).sum::<f64>() / n,
        mean_entropy: entropy_sum / steps.max(1) as f64,
        draws,
    }
}

impl EpisodeRecord {
    pub fn score(&self) -> EpisodeScore {
        let length = self.path.len() as u32 + (self.outcome == Outcome::Offroad) as u32;
        EpisodeScore { start: self.start, goal: self.goal, length, outcome: self.outcome, episode_return: self.episode_return, success: self.success }
    }
}

impl EvalResult {
    /// The episodes' scores, in episode order.
    pub fn scores(&self) -> Vec<EpisodeScore> {
        self.episodes.iter().map(EpisodeRecord::score).collect()
    }

    pub fn summary(&self) -> EvalSummary {
        EvalSummary {
            episodes: self.episodes.len(),
            success_rate: self.success_rate,
            mean_return: self.mean_return,
            mean_length: self.mean_length,
            mean_entropy: self.mean_entropy,
            draws: self.draws.clone(),
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub struct EvalSettings {
    pub episodes: u32,
    pub greedy: bool,
    pub seed: u64,
    /// The conditions and goals the episodes draw from.
    pub split: Split,
    /// Threads the environment steps run on (the results do not depend on it): where views
    /// change per visit a step is a render, which dominates an evaluation.
    pub threads: usize,
}

/// The network input of a shown picture: the stored view's, or the fresh picture's own.
fn values<'a>(inputs: &'a NodeInputs, shown: &Shown, fresh: &'a Option<ViewInput>) -> &'a [f32] {
    match input_of(shown, fresh) {
        InputOf::Stored(v) => inputs.get(v),
        InputOf::Fresh(x) => &x.values,
    }
}

/// Steps every environment that has an action, `threads` at a time, with each new observation's
/// network input when its picture is fresh; in environment order.
fn step_all(envs: &mut [NavEnv], actions: &[Option<Action>], inputs: &NodeInputs, threads: usize) -> Vec<(usize, (Step, Option<ViewInput>))> {
    let one = |e: &mut NavEnv, a: Action| {
        let st = e.step(a);
        let fresh = fresh_input(inputs, &st.obs.state, st.obs.state_view());
        (st, fresh)
    };
    let mut work: Vec<(usize, &mut NavEnv, Action)> = envs.iter_mut().enumerate().filter_map(|(i, e)| actions[i].map(|a| (i, e, a))).collect();
    if threads <= 1 || work.len() <= 1 {
        return work.into_iter().map(|(i, e, a)| (i, one(e, a))).collect();
    }
    let per = work.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = work
            .chunks_mut(per)
            .map(|chunk| scope.spawn(move || chunk.iter_mut().map(|(i, e, a)| (*i, one(e, *a))).collect::<Vec<_>>()))
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("an environment step panicked")).collect()
    })
}

pub fn evaluate(net: &Network, world: &Arc<World>, env: EnvSettings, s: EvalSettings, device: Device) -> EvalResult {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let mut envs: Vec<NavEnv> = Vec::new();
    let mut records: Vec<EpisodeRecord> = Vec::new();
    let mut obs = Vec::new();
    let inputs = NodeInputs::new(&world.views, net.input_shape().downsample);
    // Network inputs of fresh pictures (`per_visit`, a random goal condition), made once per
    // picture: the goal's once per episode, the state's once per step.
    let mut state_in: Vec<Option<ViewInput>> = Vec::new();
    let mut goal_in: Vec<Option<ViewInput>> = Vec::new();
    for i in 0..s.episodes as u64 {
        let mut e = NavEnv::with_split(world.clone(), env, episode_seed(s.seed, i), s.split);
        let o = e.reset(None);
        records.push(EpisodeRecord { start: o.node, goal: o.goal, path: Vec::new(), outcome: Outcome::Moved, episode_return: 0.0, success: false });
        state_in.push(fresh_input(&inputs, &o.state, o.state_view()));
        goal_in.push(fresh_input(&inputs, &o.goal_shown, o.goal_view()));
        obs.push(o);
        envs.push(e);
    }
    let mut active: Vec<usize> = (0..envs.len()).collect();
    let (mut entropy_sum, mut steps) = (0.0f64, 0usize);
    while !active.is_empty() {
        let mut b = ViewBatchBuilder::new(inputs.shape(), true);
        let mut fresh_key = u64::MAX;
        for &i in &active {
            // Stored pictures are keyed by their index; a fresh one gets a key of its own.
            let mut keyed = |shown: &Shown| -> u64 {
                match shown {
                    Shown::Stored(v) => *v as u64,
                    Shown::Fresh { .. } => {
                        fresh_key -= 1;
                        fresh_key
                    }
                }
            };
            let (sk, gk) = (keyed(&obs[i].state), keyed(&obs[i].goal_shown));
            b.push(sk, values(&inputs, &obs[i].state, &state_in[i]), gk, values(&inputs, &obs[i].goal_shown, &goal_in[i]));
        }
        let probs = tch::no_grad(|| net.forward(&b.build(device)).probs().to_kind(Kind::Float).to_device(Device::Cpu));
        let flat = Vec::<f32>::try_from(probs.flatten(0, -1)).expect("probabilities are f32");
        let mut still = Vec::with_capacity(active.len());
        // Actions in order on this thread (the sampling stream stays the same), then the
        // environment steps, which render where views change per visit, across threads.
        let mut actions = vec![None; envs.len()];
        for (k, &i) in active.iter().enumerate() {
            let pi: Probs = [flat[3 * k], flat[3 * k + 1], flat[3 * k + 2]];
            entropy_sum += -pi.iter().filter(|&&p| p > 0.0).map(|&p| (p as f64) * (p as f64).ln()).sum::<f64>();
            steps += 1;
            let a = if s.greedy { argmax(&pi) } else { sample(&pi, &mut rng) };
            actions[i] = Some(Action::from_index(a).expect("0..3"));
        }
        let stepped = step_all(&mut envs, &actions, &inputs, s.threads);
        for (i, (st, fresh)) in stepped {
            let r = &mut records[i];
            r.episode_return += st.reward;
            if st.outcome != Outcome::Offroad {
                r.path.push(st.obs.node);
            }
            if st.terminated || st.truncated {
                r.outcome = st.outcome;
                r.success = st.success;
            } else {
                still.push(i);
            }
            state_in[i] = fresh;
            obs[i] = st.obs;
        }
        active = still;
    }
    let draws = envs.iter().fold(DrawLog::default(), |mut d, e| {
        d.merge(e.log());
        d
    });
    let scores: Vec<EpisodeScore> = records.iter().map(EpisodeRecord::score).collect();
    let s = summarize(&scores, entropy_sum, steps as u64, draws);
    EvalResult {
        success_rate: s.success_rate,
        mean_return: s.mean_return,
        mean_length: s.mean_length,
        mean_entropy: s.mean_entropy,
        draws: s.draws,
        entropy_sum,
        steps: steps as u64,
        episodes: records,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigLoader;
    use crate::model::Model;

    #[test]
    fn evaluation_gives_the_same_episodes_on_any_number_of_threads() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut l = ConfigLoader::new();
        l.file(&root.join("../tests/fixtures/configs/tiny.toml")).unwrap();
        l.set(&format!("env.map={}", root.join("../world/maps/example/two_blocks_planner.txt").display())).unwrap();
        // Fresh pictures at every step and for every goal: each step renders.
        l.set("env.appearance=per_visit").unwrap();
        l.set("env.goal_condition=random").unwrap();
        let cfg = l.finish().unwrap();
        let world = Arc::new(World::from_config(&cfg.world()).unwrap());
        tch::manual_seed(3);
        let model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, Device::Cpu);
        // Sampled actions, so that the sampling stream's order matters too.
        let run = |threads| {
            let s = EvalSettings { episodes: 12, greedy: false, seed: 5, split: Split::TRAIN, threads };
            evaluate(&model.net, &world, EnvSettings::from_config(&cfg.world()), s, Device::Cpu)
        };
        let one = run(1);
        assert!(one.episodes.iter().map(|e| e.path.len()).sum::<usize>() > 12, "episodes took steps");
        assert_eq!(run(3), one);
        assert_eq!(run(32), one, "more threads than episodes");
    }
}
