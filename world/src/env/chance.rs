//! Chance: what a policy that ignores its observations scores on an evaluation's episodes.
//!
//! A uniformly random policy over the three actions plays exactly the episodes an evaluation
//! seeded `seed` plays on a split (the same copies, so the same (start, goal) pairs) under the
//! same success rule. It never looks, so no picture is drawn or rendered and no network runs:
//! the figure costs a few thousand map look-ups and, for a seed, is the same on every machine.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::episodes::eval_envs;
use super::{EnvSettings, NavEnv, Split, World};
use crate::map::Action;

/// Mixed into the evaluation's seed for the behaviour's own stream, so that its actions are
/// not correlated with the draws of the episodes' pairs.
const BEHAVIOUR_SALT: u64 = 0x6368_616e_6365;

/// The figures of a policy played on an evaluation's episodes without observations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Played {
    pub episodes: usize,
    pub success_rate: f64,
    pub mean_return: f64,
}

/// The seed of the behaviour's stream in an evaluation seeded `seed`.
pub fn behaviour_seed(seed: u64) -> u64 {
    seed ^ BEHAVIOUR_SALT
}

/// Plays `episodes` episodes of the evaluation seeded `seed` on `split`, each action chosen by
/// `behave` from the copy's state and one stream seeded [`behaviour_seed`], drawn episode by
/// episode in order.
pub fn play_unobserved(world: &Arc<World>, settings: EnvSettings, seed: u64, episodes: u32, split: Split, mut behave: impl FnMut(&NavEnv, &mut ChaCha8Rng) -> Action) -> Played {
    let mut rng = ChaCha8Rng::seed_from_u64(behaviour_seed(seed));
    let (mut successes, mut total) = (0usize, 0.0f64);
    for mut e in eval_envs(world, settings, seed, episodes, split) {
        e.reset_unobserved();
        loop {
            let a = behave(&e, &mut rng);
            let t = e.step_unobserved(a);
            total += t.reward as f64;
            if t.terminated || t.truncated {
                successes += t.success as usize;
                break;
            }
        }
    }
    let n = (episodes as f64).max(1.0);
    Played { episodes: episodes as usize, success_rate: successes as f64 / n, mean_return: total / n }
}

/// One action of the uniformly random policy.
pub fn random_action(rng: &mut ChaCha8Rng) -> Action {
    Action::ALL[rng.random_range(0..Action::ALL.len())]
}

/// The uniformly random policy's figures on the evaluation seeded `seed` on `split`.
pub fn random_policy(world: &Arc<World>, settings: EnvSettings, seed: u64, episodes: u32, split: Split) -> Played {
    play_unobserved(world, settings, seed, episodes, split, |_, rng| random_action(rng))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WorldConfig;
    use crate::env::episodes::{episode_seed, eval_seed, test_salt};
    use crate::map::Target;

    fn town02(held_out_goals: f64) -> (Arc<World>, EnvSettings) {
        let mut cfg = WorldConfig::default_config();
        cfg.set("env.image_height=32").unwrap();
        cfg.set("env.image_width=64").unwrap();
        cfg.set(&format!("env.held_out_goals={held_out_goals}")).unwrap();
        (Arc::new(World::from_config(&cfg).unwrap()), EnvSettings::from_config(&cfg))
    }

    #[test]
    fn chance_is_a_rate_and_the_same_for_a_seed() {
        let (world, settings) = town02(0.25);
        let seed = eval_seed(1, test_salt());
        for split in [Split::TRAIN, Split::UNSEEN_GOALS] {
            let a = random_policy(&world, settings, seed, 200, split);
            assert!((0.0..=1.0).contains(&a.success_rate), "{a:?}");
            assert_eq!(a.episodes, 200);
            assert_eq!(random_policy(&world, settings, seed, 200, split), a, "the same seed, the same figure");
        }
        let others: Vec<f64> = (0..5).map(|s| random_policy(&world, settings, eval_seed(s, 7), 200, Split::TRAIN).success_rate).collect();
        assert!(others.windows(2).any(|w| w[0] != w[1]), "other seeds play other episodes: {others:?}");
    }

    #[test]
    fn chance_equals_the_random_policy_stepped_through_the_observed_environment() {
        // The same episodes stepped with `reset(None)` and `step`, which draw every picture,
        // with the actions of the same stream: the unobserved path changes nothing but cost.
        let (world, settings) = town02(0.25);
        let seed = eval_seed(4, test_salt());
        for split in [Split::TRAIN, Split::UNSEEN_GOALS] {
            let mut rng = ChaCha8Rng::seed_from_u64(behaviour_seed(seed));
            let (mut successes, mut total, mut goals) = (0usize, 0.0f64, Vec::new());
            for i in 0..150u64 {
                let mut e = NavEnv::with_split(world.clone(), settings, episode_seed(seed, i), split);
                let o = e.reset(None);
                goals.push(o.goal);
                loop {
                    let a = Action::ALL[rng.random_range(0..3)];
                    let st = e.step(a);
                    total += st.reward as f64;
                    if st.terminated || st.truncated {
                        successes += st.success as usize;
                        break;
                    }
                }
            }
            let p = random_policy(&world, settings, seed, 150, split);
            assert_eq!(p.success_rate, successes as f64 / 150.0, "{split:?}");
            assert_eq!(p.mean_return, total / 150.0, "{split:?}");
            if split == Split::UNSEEN_GOALS {
                assert!(goals.iter().all(|&g| world.held_out_goals[g]), "the random policy meets the held-out goals");
            }
        }
    }

    #[test]
    fn on_town02_chance_is_far_below_a_policy_that_knows_the_way() {
        let (world, settings) = town02(0.0);
        let seed = eval_seed(1, test_salt());
        let chance = random_policy(&world, settings, seed, 500, Split::TRAIN);
        // A shortest-path driver on the same episodes and rule succeeds every time: Town 02's
        // diameter is 10 actions and the paper's rule asks for fewer than 10.
        let w = world.clone();
        let oracle = play_unobserved(&world, settings, seed, 500, Split::TRAIN, move |e, _| {
            let left = w.distances.get(e.node(), e.goal()).expect("a reachable pair");
            *Action::ALL
                .iter()
                .find(|&&a| matches!(w.map.next(e.node(), a), Target::Node(n) if n == e.goal() || w.distances.get(n, e.goal()) == Some(left - 1)))
                .expect("a step along a shortest route")
        });
        assert!(oracle.success_rate > 0.95, "{oracle:?}");
        assert!(chance.success_rate > 0.0 && chance.success_rate < 0.3, "{chance:?}");
    }
}
