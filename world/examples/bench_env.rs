//! Steps per second of N environment copies driven directly from Rust on a few threads, as
//! the Python package's vector environment steps them (the same [`Batch`], with the same
//! observation buffers) but without Python: the baseline `python/bench.py` compares against.
//!
//! `cargo run -p world --release --example bench_env -- --envs 8 --threads 2 --seconds 2
//!  [--downsample 4] [--set env.appearance=per_visit ...]`; prints one JSON line.

use std::sync::Arc;
use std::time::{Duration, Instant};

use navworld::config::WorldConfig;
use navworld::env::batch::{Batch, ObsWriter, Slots, StepInfo};
use navworld::env::{EnvSettings, NavEnv, World};
use navworld::map::Action;

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut envs, mut threads, mut seconds, mut downsample) = (8usize, 1usize, 2.0f64, 4u32);
    let mut cfg = WorldConfig::default_config();
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--envs" => envs = value().parse().expect("--envs: an integer"),
            "--threads" => threads = value().parse().expect("--threads: an integer"),
            "--seconds" => seconds = value().parse().expect("--seconds: a number"),
            "--downsample" => downsample = value().parse().expect("--downsample: an integer"),
            "--set" => cfg.set(&value()).unwrap_or_else(|e| panic!("{e}")),
            other => panic!("unknown argument {other}"),
        }
    }
    cfg.validate().unwrap_or_else(|(k, m)| panic!("{k}: {m}"));
    let cfg = cfg.for_downsample(downsample);
    let world = Arc::new(World::from_config(&cfg).expect("the world loads"));
    let settings = EnvSettings::from_config(&cfg);
    let writer = ObsWriter::new(&world, downsample);
    let k = writer.len();
    let mut b = Batch::new((0..envs as u64).map(|i| NavEnv::new(world.clone(), settings, i)).collect(), writer, threads);
    let (mut views, mut goals) = (vec![0u8; envs * k], vec![0u8; envs * k]);
    let (mut rewards, mut term, mut trunc, mut info) = (vec![0.0; envs], vec![false; envs], vec![false; envs], vec![StepInfo::default(); envs]);
    macro_rules! slots {
        () => {
            Slots { views: &mut views, goals: &mut goals, rewards: &mut rewards, terminated: &mut term, truncated: &mut trunc, info: &mut info }
        };
    }
    b.reset(&vec![None; envs], slots!());
    // A fixed pseudo-random action stream (xorshift): the same work on every run.
    let mut x = 0x9e3779b97f4a7c15u64;
    let mut actions = vec![Action::Straight; envs];
    let (start, mut steps) = (Instant::now(), 0u64);
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        for a in actions.iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *a = Action::ALL[(x % 3) as usize];
        }
        b.step(&actions, slots!());
        steps += envs as u64;
    }
    let secs = start.elapsed().as_secs_f64();
    println!("{{\"envs\": {envs}, \"threads\": {threads}, \"steps\": {steps}, \"seconds\": {secs:.3}, \"steps_per_s\": {:.1}}}", steps as f64 / secs);
}
