//! The success rate of uniformly random actions on the tiny test setup, by simulation: the bar a
//! trained agent must clearly clear.

use std::path::Path;

use navrl::config::ConfigLoader;
use navrl::env::{EnvSettings, NavEnv, World};
use navrl::map::Action;
use rand::{Rng, SeedableRng};

pub fn random_policy_success(root: &Path) -> f64 {
    let mut l = ConfigLoader::new();
    l.file(&root.join("tests/fixtures/configs/tiny.toml")).unwrap();
    l.set(&format!("env.map={}", root.join("world/maps/example/map.toml").display())).unwrap();
    let cfg = l.finish().unwrap();
    let world = std::sync::Arc::new(World::from_config(&cfg.world()).unwrap());
    let mut env = NavEnv::new(world, EnvSettings::from_config(&cfg.world()), 1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let n = 4000;
    let mut ok = 0;
    for _ in 0..n {
        env.reset(None);
        loop {
            let s = env.step(Action::from_index(rng.random_range(0..3)).unwrap());
            if s.terminated || s.truncated {
                ok += s.success as usize;
                break;
            }
        }
    }
    ok as f64 / n as f64
}

/// The uniformly random policy on a run's own test episodes of `split`, stepped through the
/// observed environment (every picture drawn) with the action stream `navrl::env::chance`
/// uses: the figure `summary.json` states as the split's chance, computed another way.
#[allow(dead_code)] // not every test binary that includes this file uses it
pub fn random_policy_on_the_test(cfg: &navrl::config::Config, split: navrl::env::Split) -> f64 {
    use navrl::env::episodes::{episode_seed, eval_seed, test_salt};
    let world = std::sync::Arc::new(World::from_config(&cfg.world()).unwrap());
    let settings = EnvSettings::from_config(&cfg.world());
    let seed = eval_seed(cfg.run.seed, test_salt());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(navrl::env::chance::behaviour_seed(seed));
    let n = cfg.protocol.test_episodes as u64;
    let mut ok = 0;
    for i in 0..n {
        let mut env = NavEnv::with_split(world.clone(), settings, episode_seed(seed, i), split);
        env.reset(None);
        loop {
            let s = env.step(Action::from_index(rng.random_range(0..3)).unwrap());
            if s.terminated || s.truncated {
                ok += s.success as usize;
                break;
            }
        }
    }
    ok as f64 / n as f64
}

/// A run folder's resolved configuration.
#[allow(dead_code)] // not every test binary that includes this file uses it
pub fn run_config(dir: &Path) -> navrl::config::Config {
    let mut l = ConfigLoader::new();
    l.file(&dir.join("config.toml")).unwrap();
    l.finish().unwrap()
}
