//! Which episodes an evaluation plays: the seeds the protocol derives from a run's seed and
//! the environment copies, one per episode, that an evaluation steps. The agent's evaluation
//! and the Python package's `evaluate` both draw from here, so that a policy evaluated from
//! Python meets exactly the (start, goal) pairs and pictures the Rust agent's evaluation meets.

use std::sync::Arc;

use super::{EnvSettings, NavEnv, Split, World};

/// The seed of an evaluation of a run seeded `run_seed`: `salt` is the training-episode count
/// of a periodic evaluation (100, 200, ...) or [`test_salt`] for the final test episodes.
pub fn eval_seed(run_seed: u64, salt: u64) -> u64 {
    run_seed.wrapping_mul(7919).wrapping_add(salt)
}

/// The salt of the final test episodes (`protocol.test_episodes` on each split): far from any
/// training-episode count, so the test never replays a periodic evaluation's episodes.
pub fn test_salt() -> u64 {
    u64::MAX / 2
}

/// The environment seed of episode `i` of an evaluation seeded `seed`.
pub fn episode_seed(seed: u64, i: u64) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(i)
}

/// One fresh copy per episode of an evaluation seeded `seed`, on `split`; each is to be
/// started with `reset(None)`, which draws its (start, goal) pair from its own seed.
pub fn eval_envs(world: &Arc<World>, settings: EnvSettings, seed: u64, episodes: u32, split: Split) -> Vec<NavEnv> {
    (0..episodes as u64).map(|i| NavEnv::with_split(world.clone(), settings, episode_seed(seed, i), split)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WorldConfig;

    #[test]
    fn seeds_follow_the_protocol() {
        assert_eq!(eval_seed(1, 100), 7919 + 100);
        assert_eq!(eval_seed(3, 0), 3 * 7919);
        // Wrapping, never overflowing, for any run seed.
        assert_eq!(eval_seed(u64::MAX, 1), u64::MAX.wrapping_mul(7919).wrapping_add(1));
        assert_eq!(test_salt(), u64::MAX / 2);
        assert_eq!(episode_seed(2, 5), 2 * 1_000_003 + 5);
    }

    #[test]
    fn eval_envs_draw_the_pairs_of_their_episode_seeds() {
        let mut cfg = WorldConfig::default_config();
        cfg.set("env.image_height=32").unwrap();
        cfg.set("env.image_width=64").unwrap();
        cfg.set("env.held_out_goals=0.25").unwrap();
        let world = Arc::new(World::from_config(&cfg).unwrap());
        let settings = EnvSettings::from_config(&cfg);
        let seed = eval_seed(cfg.seed, test_salt());
        for split in [Split::TRAIN, Split::UNSEEN_GOALS] {
            let mut envs = eval_envs(&world, settings, seed, 20, split);
            assert_eq!(envs.len(), 20);
            let pairs: Vec<(usize, usize)> = envs.iter_mut().map(|e| e.reset(None)).map(|o| (o.node, o.goal)).collect();
            for (i, &p) in pairs.iter().enumerate() {
                let mut e = NavEnv::with_split(world.clone(), settings, seed.wrapping_mul(1_000_003).wrapping_add(i as u64), split);
                let o = e.reset(None);
                assert_eq!((o.node, o.goal), p, "episode {i}");
            }
            let distinct: std::collections::BTreeSet<_> = pairs.iter().collect();
            assert!(distinct.len() > 5, "episodes draw different pairs: {pairs:?}");
            if split == Split::UNSEEN_GOALS {
                assert!(pairs.iter().all(|p| world.held_out_goals[p.1]), "unseen-goal episodes end at held-out goals");
            }
        }
    }
}
