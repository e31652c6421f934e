//! Prints one environment stream step by step — node, goal, reward, flags, outcome and the
//! xxh3 of the observed views' bytes — for a seed and a list of actions, so that another
//! implementation driving the same world (the Python package's tests) can be compared byte for
//! byte. A step after an episode ended starts the next episode instead (`reset` lines).
//!
//! `cargo run -p world --release --example trace -- --seed 5 --actions 0,1,2 [--split train]
//!  [--downsample 4] [--set env.appearance=per_visit ...]`

use std::sync::Arc;

use navworld::config::WorldConfig;
use navworld::env::batch::{outcome_code, ObsWriter};
use navworld::env::{EnvSettings, NavEnv, Observation, Split, World};
use navworld::hash::view_hash;
use navworld::map::Action;

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut seed, mut actions, mut split, mut downsample) = (0u64, Vec::new(), Split::TRAIN, 1u32);
    let mut cfg = WorldConfig::default_config();
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--seed" => seed = value().parse().expect("--seed: an integer"),
            "--actions" => actions = value().split(',').filter(|s| !s.is_empty()).map(|s| Action::from_index(s.parse().expect("an action index")).expect("0, 1 or 2")).collect(),
            "--downsample" => downsample = value().parse().expect("--downsample: an integer"),
            "--split" => {
                split = match value().as_str() {
                    "train" => Split::TRAIN,
                    "unseen_conditions" => Split::UNSEEN_CONDITIONS,
                    "unseen_goals" => Split::UNSEEN_GOALS,
                    s => panic!("--split: unknown split {s}"),
                }
            }
            "--set" => cfg.set(&value()).unwrap_or_else(|e| panic!("{e}")),
            other => panic!("unknown argument {other}"),
        }
    }
    cfg.validate().unwrap_or_else(|(k, m)| panic!("{k}: {m}"));
    let cfg = cfg.for_downsample(downsample);
    let world = Arc::new(World::from_config(&cfg).expect("the world loads"));
    let writer = ObsWriter::new(&world, downsample);
    let mut env = NavEnv::with_split(world, EnvSettings::from_config(&cfg), seed, split);
    let (mut view, mut goal) = (vec![0u8; writer.len()], vec![0u8; writer.len()]);
    let mut hashes = |o: &Observation| {
        writer.write_obs(o, &mut view, &mut goal);
        (view_hash(&view), view_hash(&goal))
    };
    let o = env.reset(Some(seed));
    let (v, g) = hashes(&o);
    println!("reset {} {} {} {v:016x} {g:016x}", o.node, o.goal, env.shortest());
    let mut done = false;
    for a in actions {
        if done {
            let o = env.reset(None);
            let (v, g) = hashes(&o);
            println!("reset {} {} {} {v:016x} {g:016x}", o.node, o.goal, env.shortest());
            done = false;
            continue;
        }
        let s = env.step(a);
        let (v, g) = hashes(&s.obs);
        println!("step {} {} {} {} {} {} {} {v:016x} {g:016x}", s.obs.node, s.obs.goal, s.reward, s.terminated as u8, s.truncated as u8, outcome_code(s.outcome), s.success as u8);
        done = s.terminated || s.truncated;
    }
}
