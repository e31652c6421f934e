//! The learner's own speed, with no transport: updates per second on Town 02 replay batches
//! with the deduplicated input path against the plain one, with 1 and 2 libtorch threads, and
//! the achieved FLOP/s of an update against libtorch's own matrix multiply and against the
//! network's conv stack alone, and each of its layers, at the batch's shapes (what libtorch's
//! convolution kernels reach); and the update's own convolutions alone, which bound what the
//! update can reach with these kernels.

use std::collections::HashSet;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

use navrl::acting::{Actor, ActorSettings, LocalSink, OwnedBuffer};
use navrl::config::Config;
use navrl::env::{EnvSettings, World};
use navrl::model::{flops, Model};
use navrl::policy::ExplorationPolicy;

use super::{stats, Stats};
use crate::acer::Acer;
use crate::replay::{Replay, ReplayTrajectory};

pub struct ComputeResult {
    /// Seconds per replay update, deduplicated inputs, at each thread count.
    pub dedup: Vec<(i32, Stats)>,
    /// Seconds per replay update, every sample encoded on its own.
    pub plain: Vec<(i32, Stats)>,
    /// Mean rows and distinct views of the benchmark's batches.
    pub rows: f64,
    pub distinct_views: f64,
    /// FLOPs of one update (forward, backward as twice the forward, average-network forward).
    pub update_flops: f64,
    /// FLOP/s of a 1024x1024 f32 matrix multiply, per thread count.
    pub matmul: Vec<(i32, f64)>,
    /// FLOP/s of one encoder's conv stack, forward and backward, over as many views as a batch
    /// has distinct views, per thread count.
    pub conv_stack: Vec<(i32, f64)>,
    /// FLOP/s of each conv layer alone, forward and backward (the first without an input
    /// gradient, as in the update), per thread count.
    pub conv_layers: Vec<(i32, Vec<f64>)>,
    /// FLOPs of the convolutions in one update (counted as in `update_flops`).
    pub update_conv_flops: f64,
    /// Seconds the convolutions of one update take alone, at the update's own shapes, per
    /// thread count: see [`update_convs_seconds`].
    pub update_convs: Vec<(i32, f64)>,
}

/// The rate measured at `threads` libtorch threads (NaN if that count was not run).
pub fn at_threads(rates: &[(i32, f64)], threads: i32) -> f64 {
    rates.iter().find(|m| m.0 == threads).map_or(f64::NAN, |m| m.1)
}

/// A fresh encoder under `path` and `views` random network inputs of the config's view shape.
fn encoder_and_inputs(cfg: &Config, path: &tch::nn::Path, views: i64) -> (navrl::model::encoder::Encoder, Tensor) {
    let (h, w) = (cfg.env.image_height, cfg.env.image_width);
    let enc = navrl::model::encoder::Encoder::new(path, &cfg.model, h, w);
    let shape = navrl::model::InputShape::new(h, w, cfg.model.downsample);
    (enc, Tensor::rand([views, 1, shape.net_height() as i64, shape.net_width() as i64], (Kind::Float, Device::Cpu)))
}

/// One encoder's conv stack (fresh weights) forward and backward over `views` random inputs:
/// its FLOP/s, counting the backward as twice the forward as the update's count does. The
/// median of `reps` passes after one warm-up.
fn conv_stack_flops_per_s(cfg: &Config, views: i64, reps: usize) -> f64 {
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let (enc, x) = encoder_and_inputs(cfg, &vs.root(), views);
    let pass = || {
        let y = enc.features(&x);
        y.sum(Kind::Float).backward();
    };
    let (conv_macs, _) = flops::encoder_macs(&cfg.model, cfg.env.image_height, cfg.env.image_width);
    3.0 * 2.0 * (conv_macs * views as u64) as f64 / median_seconds(reps, pass)
}

/// The convolutions one update runs, alone and at the update's own shapes: the state encoder's
/// conv stack over `state_views` views and the goal encoder's over `goal_views`, forward and
/// backward, and (trust region) both forward again for the average network. Median seconds of
/// `reps` passes. Whatever the rest of an update costs, it cannot take less than this.
fn update_convs_seconds(cfg: &Config, state_views: i64, goal_views: i64, reps: usize) -> f64 {
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let (state, xs) = encoder_and_inputs(cfg, &(vs.root() / "state"), state_views.max(1));
    let (goal, xg) = encoder_and_inputs(cfg, &(vs.root() / "goal"), goal_views.max(1));
    let pass = || {
        (state.features(&xs).sum(Kind::Float) + goal.features(&xg).sum(Kind::Float)).backward();
        if cfg.learner.trust_region {
            let _ = tch::no_grad(|| std::hint::black_box((state.features(&xs), goal.features(&xg))));
        }
    };
    median_seconds(reps, pass)
}

/// The median seconds of `reps` calls of `pass`, after one untimed warm-up call.
fn median_seconds(reps: usize, pass: impl Fn()) -> f64 {
    pass();
    let t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            pass();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    stats(&t).median
}

/// Each conv layer of one encoder alone (fresh weights, random inputs of its shape for `views`
/// views), forward and backward: its FLOP/s, counting the work each backward does (the weight
/// gradient, and the input gradient for every layer but the first). Median of `reps` passes.
fn conv_layer_flops_per_s(cfg: &Config, views: i64, reps: usize) -> Vec<f64> {
    let opts = (Kind::Float, Device::Cpu);
    let layers = flops::conv_layers(&cfg.model, cfg.env.image_height, cfg.env.image_width);
    layers
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let [cin, c, k, s, h, w] = [l.in_channels, l.out_channels, l.kernel, l.stride, l.input.0, l.input.1].map(|v| v as i64);
            let x = Tensor::rand([views, cin, h, w], opts).set_requires_grad(i > 0);
            let weight = (Tensor::randn([c, cin, k, k], opts) * 0.1).set_requires_grad(true);
            let bias = Tensor::zeros([c], opts).set_requires_grad(true);
            let pass = || x.conv2d(&weight, Some(&bias), [s, s], [0, 0], [1, 1], 1).relu().sum(Kind::Float).backward();
            let seconds = median_seconds(reps, pass);
            let passes = if i > 0 { 3.0 } else { 2.0 };
            passes * 2.0 * (l.macs() * views as u64) as f64 / seconds
        })
        .collect()
}

/// A replay buffer of real Town 02 trajectories from an untrained actor.
fn filled_replay(cfg: &Config, world: &Arc<World>, acer: &Acer, trajectories: usize) -> Replay {
    let mut replay = Replay::new(cfg.learner.replay_capacity as usize, acer.model.net.input_shape());
    let settings = ActorSettings { actor_id: 0, envs: cfg.actor.envs, rollout_len: cfg.learner.rollout_len, seed: cfg.run.seed };
    let model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, Device::Cpu);
    let mut actor: Actor<OwnedBuffer> = Actor::new(world.clone(), EnvSettings::from_config(&cfg.world()), settings, ExplorationPolicy::new(cfg.exploration.clone()), model, Device::Cpu);
    let mut sink = LocalSink::default();
    while replay.len() < trajectories {
        let Ok(_) = actor.step(0, &mut sink);
        for t in sink.done.drain(..) {
            replay.insert(&t).expect("local trajectories carry every view's pixels");
        }
    }
    replay
}

fn batch_shape(batch: &[&ReplayTrajectory]) -> (u64, u64, u64) {
    let mut states: HashSet<u32> = HashSet::new();
    let mut goals: HashSet<u32> = HashSet::new();
    let mut rows = 0;
    for t in batch {
        let n = t.steps.len() + t.bootstrap as usize;
        states.extend(&t.states[..n]);
        goals.insert(t.goal);
        rows += n as u64;
    }
    (states.len() as u64, goals.len() as u64, rows)
}

pub fn run(cfg: &Config, trials: usize, threads: &[i32]) -> Result<ComputeResult> {
    let world = Arc::new(World::from_config(&cfg.world())?);
    tch::manual_seed(cfg.run.seed as i64);
    let mut plain_cfg = cfg.clone();
    plain_cfg.learner.dedup_views = false;
    let mut dedup_acer = Acer::new(cfg, Device::Cpu);
    let mut plain_acer = Acer::new(&plain_cfg, Device::Cpu);
    let replay = filled_replay(cfg, &world, &dedup_acer, 400);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.run.seed);
    let n = cfg.learner.replay_batch_trajectories as usize;
    let batches: Vec<Vec<&ReplayTrajectory>> = (0..trials + 2).map(|_| replay.sample(n, &mut rng)).collect();
    let shapes: Vec<(u64, u64, u64)> = batches.iter().map(|b| batch_shape(b)).collect();
    let m = shapes.len() as f64;
    let rows = shapes.iter().map(|s| s.2 as f64).sum::<f64>() / m;
    let distinct_views = shapes.iter().map(|s| (s.0 + s.1) as f64).sum::<f64>() / m;
    let passes = 3 + cfg.learner.trust_region as u64;
    let (conv_macs, _) = flops::encoder_macs(&cfg.model, cfg.env.image_height, cfg.env.image_width);
    let update_conv_flops = shapes.iter().map(|&(s, g, _)| (passes * 2 * conv_macs * (s + g)) as f64).sum::<f64>() / m;
    let state_views = (shapes.iter().map(|s| s.0 as f64).sum::<f64>() / m).round() as i64;
    let goal_views = (shapes.iter().map(|s| s.1 as f64).sum::<f64>() / m).round() as i64;
    let update_flops = shapes.iter().map(|&(s, g, r)| (passes * flops::forward_flops(&cfg.model, cfg.env.image_height, cfg.env.image_width, s, g, r)) as f64).sum::<f64>() / m;

    let (mut dedup, mut plain, mut matmul, mut conv_stack, mut conv_layers, mut update_convs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &th in threads {
        tch::set_num_threads(th);
        let (mut d, mut p) = (Vec::new(), Vec::new());
        // Alternate the two paths so machine noise hits both alike; the first two warm up.
        for (i, b) in batches.iter().enumerate() {
            let t0 = Instant::now();
            dedup_acer.update(b, &replay.store)?;
            let t1 = Instant::now();
            plain_acer.update(b, &replay.store)?;
            if i >= 2 {
                d.push((t1 - t0).as_secs_f64());
                p.push(t1.elapsed().as_secs_f64());
            }
        }
        dedup.push((th, stats(&d)));
        plain.push((th, stats(&p)));
        let a = Tensor::randn([1024, 1024], (Kind::Float, Device::Cpu));
        let _ = a.matmul(&a);
        let t0 = Instant::now();
        let reps = 20;
        for _ in 0..reps {
            let _ = std::hint::black_box(a.matmul(&a));
        }
        matmul.push((th, reps as f64 * 2.0 * 1024f64.powi(3) / t0.elapsed().as_secs_f64()));
        let views = distinct_views.round().max(1.0) as i64;
        conv_stack.push((th, conv_stack_flops_per_s(cfg, views, trials.max(5))));
        conv_layers.push((th, conv_layer_flops_per_s(cfg, views, trials.max(5))));
        update_convs.push((th, update_convs_seconds(cfg, state_views, goal_views, trials.max(5))));
    }
    Ok(ComputeResult { dedup, plain, rows, distinct_views, update_flops, matmul, conv_stack, conv_layers, update_conv_flops, update_convs })
}
