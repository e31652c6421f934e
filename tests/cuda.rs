//! The learner on a CUDA device against the CPU: the network's forward pass, the ACER loss's
//! gradients, whole ACER updates (the GPU takes the optimiser's tensor-form RMSProp, the CPU the
//! fused one) and a real `learner train --local` run with `learner.device = "cuda"`.
//!
//! Every test is ignored by default (no GPU on the machines that run `./test.sh`); on a machine
//! with an NVIDIA GPU and a CUDA libtorch run them with `scripts/gpu-check.sh`, or by hand:
//! `cargo test --release -p learner --test cuda -- --ignored`. Without a CUDA device each test
//! fails at once with "no CUDA device: ..." rather than passing.
//!
//! The comparisons need full fp32 on the GPU: cuDNN's convolutions use TF32 by default on
//! Ampere and newer, which rounds operands to 10 mantissa bits (errors about 1e-3). Each test
//! therefore sets `NVIDIA_TF32_OVERRIDE=0` before CUDA starts, unless it is already set;
//! `scripts/gpu-check.sh` also exports it for these tests.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Once;

use learner::acer::losses::{acer_loss, LossInputs, LossSettings};
use learner::acer::Acer;
use learner::replay::Replay;
use navrl::config::{Config, Fusion};
use navrl::model::{weights, Model, ViewBatch, ViewBatchBuilder};
use navrl::trajectory::{StepRecord, Trajectory, TrajectoryMeta};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

/// Relative tolerance of the forward pass and of the loss values.
const FORWARD_RTOL: f64 = 1e-4;
/// Relative tolerance of the gradients (sums over every position of a conv layer).
const GRAD_RTOL: f64 = 1e-3;
/// Weights after an update: the difference of the two updates, as a fraction of the largest
/// step either device took. RMSProp's first steps are about lr * sign(g), so a wrong optimiser
/// on either side shows as a difference of the order of the step itself.
const STEP_RTOL: f64 = 1e-2;

static TF32_OFF: Once = Once::new();

/// The CUDA device, after checking that there is one (with full fp32 convolutions).
fn cuda() -> Device {
    TF32_OFF.call_once(|| {
        if std::env::var_os("NVIDIA_TF32_OVERRIDE").is_none() {
            std::env::set_var("NVIDIA_TF32_OVERRIDE", "0");
        }
    });
    assert!(
        tch::Cuda::is_available(),
        "no CUDA device: tch::Cuda::is_available() is false (a CPU libtorch such as .libtorch/, no NVIDIA GPU, or no driver). \
         These tests need a GPU and a CUDA libtorch: run scripts/gpu-check.sh on a GPU machine"
    );
    Device::Cuda(0)
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.detach().to_device(Device::Cpu).to_kind(Kind::Float).contiguous().view(-1)).expect("f32 tensor")
}

/// Largest absolute difference and largest absolute value of `want`.
fn max_diff(want: &[f32], got: &[f32]) -> (f64, f64) {
    assert_eq!(want.len(), got.len(), "same number of values");
    let diff = want.iter().zip(got).map(|(a, b)| (*a as f64 - *b as f64).abs()).fold(0.0, f64::max);
    let scale = want.iter().map(|a| (*a as f64).abs()).fold(0.0, f64::max);
    (diff, scale)
}

/// `got` (from CUDA) equals `want` (from the CPU) up to `rtol` times the largest `|want|`.
fn assert_close(what: &str, want: &Tensor, got: &Tensor, rtol: f64) {
    assert_eq!(want.size(), got.size(), "{what}: shapes differ");
    let (w, g) = (to_vec(want), to_vec(got));
    assert!(g.iter().all(|v| v.is_finite()), "{what}: CUDA gave non-finite values");
    let (diff, scale) = max_diff(&w, &g);
    eprintln!("{what}: max |cpu - cuda| = {diff:.3e}, max |cpu| = {scale:.3e}");
    assert!(
        diff <= rtol * scale.max(1e-6),
        "{what}: CUDA differs from the CPU by {diff:.3e}, more than {rtol:e} x {scale:.3e} (with TF32 on, cuDNN rounds to 10 bits: is NVIDIA_TF32_OVERRIDE=0 set?)"
    );
}

fn assert_close_scalar(what: &str, want: f64, got: f64, rtol: f64, atol: f64) {
    eprintln!("{what}: cpu {want:.6e}, cuda {got:.6e}");
    assert!(got.is_finite(), "{what}: CUDA gave {got}");
    assert!((want - got).abs() <= rtol * want.abs().max(got.abs()) + atol, "{what}: cpu {want:e} vs cuda {got:e}, beyond {rtol:e} relative");
}

/// A CPU model (seeded) and a CUDA model holding the same weights.
fn model_pair(cfg: &Config) -> (Model, Model) {
    tch::manual_seed(11);
    let (h, w) = (cfg.env.image_height, cfg.env.image_width);
    let cpu = Model::new(&cfg.model, h, w, Device::Cpu);
    let mut gpu = Model::new(&cfg.model, h, w, cuda());
    gpu.vs.copy(&cpu.vs).expect("same architecture");
    assert_eq!(weights::to_flat(&cpu.vs), weights::to_flat(&gpu.vs), "the CUDA model holds the CPU weights");
    (cpu, gpu)
}

/// The same batch on both devices: `samples` (state, goal) pairs over a few distinct views
/// with random network inputs in [0, 1), as the replay buffer's views are.
fn batch_pair(model: &Model, samples: usize, seed: u64) -> (ViewBatch, ViewBatch) {
    let shape = model.net.input_shape();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let views: Vec<Vec<f32>> = (0..7).map(|_| (0..shape.input_len()).map(|_| rng.random::<f32>()).collect()).collect();
    let picks: Vec<(u64, u64)> = (0..samples).map(|_| (rng.random_range(0..5u64), rng.random_range(5..7u64))).collect();
    let build = |device: Device| {
        let mut b = ViewBatchBuilder::new(shape, true);
        for &(s, g) in &picks {
            b.push(s, &views[s as usize], g, &views[g as usize]);
        }
        b.build(device)
    };
    (build(Device::Cpu), build(cuda()))
}

#[test]
#[ignore = "needs a CUDA device: run by scripts/gpu-check.sh"]
fn the_forward_pass_on_cuda_matches_the_cpu() {
    cuda();
    let mut cases: Vec<(String, Config)> = Vec::new();
    for fusion in Fusion::ALL {
        let mut c = Config::default_config();
        c.model.fusion = fusion;
        cases.push((format!("{} (256x691 views, downsample 4)", fusion.name()), c));
    }
    let mut c = Config::default_config();
    c.model.gate_on_feature_map = true;
    cases.push(("gated_attention on the feature map".into(), c));
    let mut c = Config::default_config();
    c.model.share_encoder = true;
    cases.push(("one shared encoder".into(), c));
    let mut c = Config::default_config();
    c.model.downsample = 1;
    cases.push(("default network at the full 256x691 input (downsample 1)".into(), c));

    for (name, cfg) in &cases {
        let (cpu, gpu) = model_pair(cfg);
        let (b_cpu, b_gpu) = batch_pair(&cpu, 24, 3);
        let (o_cpu, o_gpu) = tch::no_grad(|| (cpu.net.forward(&b_cpu), gpu.net.forward(&b_gpu)));
        assert!(o_gpu.q.device().is_cuda(), "{name}: the CUDA model's output is on the GPU");
        assert_close(&format!("{name}: Q"), &o_cpu.q, &o_gpu.q, FORWARD_RTOL);
        assert_close(&format!("{name}: pi logits"), &o_cpu.logits, &o_gpu.logits, FORWARD_RTOL);
        assert_close(&format!("{name}: pi"), &o_cpu.probs(), &o_gpu.probs(), FORWARD_RTOL);
    }
}

#[test]
#[ignore = "needs a CUDA device: run by scripts/gpu-check.sh"]
fn the_acer_loss_and_its_gradients_on_cuda_match_the_cpu() {
    cuda();
    let cfg = Config::default_config();
    let (cpu, gpu) = model_pair(&cfg);
    let n = 32usize;
    let (b_cpu, b_gpu) = batch_pair(&cpu, n, 5);
    // Behaviour distributions, actions, Retrace targets and an average policy: constants.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut dist = || {
        let p: Vec<f32> = (0..3).map(|_| 0.2 + rng.random::<f32>()).collect();
        let s: f32 = p.iter().sum();
        p.into_iter().map(|v| v / s).collect::<Vec<f32>>()
    };
    let mu: Vec<f32> = (0..n).flat_map(|_| dist()).collect();
    let avg: Vec<f32> = (0..n).flat_map(|_| dist()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let actions: Vec<i64> = (0..n).map(|_| rng.random_range(0..3)).collect();
    let q_ret: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let settings = LossSettings {
        truncation_c: cfg.learner.truncation_c,
        q_coef: cfg.learner.q_coef,
        ent_coef: cfg.learner.ent_coef,
        trust_region_delta: Some(cfg.learner.trust_region_delta),
    };

    let run = |m: &Model, b: &ViewBatch, device: Device| {
        let out = m.net.forward(b);
        let actions = Tensor::from_slice(&actions).to_device(device);
        let mu = Tensor::from_slice(&mu).view([n as i64, 3]).to_device(device);
        let q_ret = Tensor::from_slice(&q_ret).to_device(device);
        let avg = Tensor::from_slice(&avg).view([n as i64, 3]).to_device(device);
        let inputs = LossInputs { logits: &out.logits, q: &out.q, actions: &actions, mu: &mu, q_ret: &q_ret, avg_probs: Some(&avg) };
        let loss = acer_loss(&inputs, &settings);
        loss.total.backward();
        loss
    };
    let l_cpu = run(&cpu, &b_cpu, Device::Cpu);
    let l_gpu = run(&gpu, &b_gpu, cuda());
    assert_close_scalar("total loss", l_cpu.total.double_value(&[]), l_gpu.total.double_value(&[]), FORWARD_RTOL, 1e-6);
    assert_close_scalar("policy term", l_cpu.policy, l_gpu.policy, FORWARD_RTOL, 1e-6);
    assert_close_scalar("bias correction", l_cpu.bias_correction, l_gpu.bias_correction, FORWARD_RTOL, 1e-6);
    assert_close_scalar("value loss", l_cpu.value, l_gpu.value, FORWARD_RTOL, 1e-6);
    assert_close_scalar("entropy", l_cpu.entropy, l_gpu.entropy, FORWARD_RTOL, 1e-6);
    assert_close_scalar("KL to the average policy", l_cpu.kl.unwrap(), l_gpu.kl.unwrap(), FORWARD_RTOL, 1e-6);
    assert_close_scalar("fraction projected", l_cpu.projected.unwrap(), l_gpu.projected.unwrap(), 0.0, 1.0 / n as f64 + 1e-9);

    let grads_gpu: std::collections::HashMap<String, Tensor> = gpu.vs.variables().into_iter().collect();
    let mut vars: Vec<(String, Tensor)> = cpu.vs.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    let mut nonzero = 0;
    for (name, v) in &vars {
        let (g_cpu, g_gpu) = (v.grad(), grads_gpu[name].grad());
        assert!(g_cpu.defined() && g_gpu.defined(), "{name}: both devices have a gradient");
        nonzero += (g_cpu.abs().max().double_value(&[]) > 0.0) as usize;
        assert_close(&format!("gradient of {name}"), &g_cpu, &g_gpu, GRAD_RTOL);
    }
    assert!(nonzero * 2 > vars.len(), "most parameters got a non-zero gradient ({nonzero} of {})", vars.len());
}

/// A trajectory of `len` steps over views drawn from `pool`; terminated at its end (at the
/// goal) or cut (then the learner bootstraps from its last state).
fn trajectory(pool: &[Vec<u8>], rng: &mut ChaCha8Rng, len: usize, terminated: bool) -> Trajectory {
    let steps = (0..len)
        .map(|i| {
            let mut mu = [0.2 + rng.random::<f32>(), 0.2 + rng.random::<f32>(), 0.2 + rng.random::<f32>()];
            let s: f32 = mu.iter().sum();
            mu.iter_mut().for_each(|m| *m /= s);
            let last = terminated && i == len - 1;
            StepRecord { mu, reward: if last { 10.0 } else { -0.01 }, action: rng.random_range(0..3), terminated: last as u8, _pad: [0; 2] }
        })
        .collect();
    let mut views = Vec::new();
    for _ in 0..=len {
        views.extend_from_slice(&pool[rng.random_range(0..pool.len() - 1)]);
    }
    views.extend_from_slice(pool.last().unwrap());
    Trajectory { meta: TrajectoryMeta::default(), steps, views, view_len: pool[0].len() }
}

#[test]
#[ignore = "needs a CUDA device: run by scripts/gpu-check.sh"]
fn acer_updates_on_cuda_match_the_cpu() {
    cuda();
    let mut cfg = Config::default_config();
    // RMSProp's first steps move every weight by about 10 lr: at the default lr the policy is
    // nearly deterministic after one update, and the second update would compare saturated
    // softmaxes. A small lr keeps both updates well conditioned; the code path is the same.
    cfg.learner.lr = 1e-5;
    tch::manual_seed(13);
    let mut on_cpu = Acer::new(&cfg, Device::Cpu);
    let mut on_gpu = Acer::new(&cfg, cuda());
    on_gpu.model.vs.copy(&on_cpu.model.vs).expect("same architecture");
    on_gpu.avg.as_mut().expect("trust region is on by default").vs.copy(&on_cpu.avg.as_ref().unwrap().vs).expect("same architecture");
    let before = weights::to_flat(&on_cpu.model.vs);
    assert_eq!(weights::to_flat(&on_gpu.model.vs), before);

    let mut rng = ChaCha8Rng::seed_from_u64(21);
    // Pooled views, as trajectories carry them.
    let view_len = on_cpu.model.net.input_shape().input_len();
    let pool: Vec<Vec<u8>> = (0..8).map(|_| (0..view_len).map(|_| rng.random::<u8>()).collect()).collect();
    let mut replay = Replay::new(64, on_cpu.model.net.input_shape());
    for i in 0..8 {
        // The position (or Result) insert returns is not needed: the count below checks.
        let _ = replay.insert(&trajectory(&pool, &mut rng, 3 + i % 4, i % 3 == 0));
    }
    assert_eq!(replay.len(), 8, "every trajectory is stored");

    // Two updates, so that the second uses the optimiser state the first left.
    for (k, batch) in [replay.newest(4), replay.window(8, 4)].into_iter().enumerate() {
        let s_cpu = on_cpu.update(&batch, &replay.store).expect("a finite CPU update");
        let s_gpu = on_gpu.update(&batch, &replay.store).expect("a finite CUDA update");
        assert!(!s_cpu.skipped && !s_gpu.skipped, "update {k}: neither is skipped");
        assert_eq!((s_cpu.samples, s_cpu.distinct_views), (s_gpu.samples, s_gpu.distinct_views), "update {k}: the same batch");
        let u = format!("update {k}");
        assert_close_scalar(&format!("{u}: total loss"), s_cpu.loss_total, s_gpu.loss_total, FORWARD_RTOL, 1e-6);
        assert_close_scalar(&format!("{u}: value loss"), s_cpu.loss_value, s_gpu.loss_value, FORWARD_RTOL, 1e-6);
        assert_close_scalar(&format!("{u}: policy term"), s_cpu.loss_policy, s_gpu.loss_policy, FORWARD_RTOL, 1e-6);
        assert_close_scalar(&format!("{u}: entropy"), s_cpu.entropy, s_gpu.entropy, FORWARD_RTOL, 1e-6);
        assert_close_scalar(&format!("{u}: KL to the average policy"), s_cpu.kl_avg, s_gpu.kl_avg, FORWARD_RTOL, 1e-6);
        assert_close_scalar(&format!("{u}: gradient norm"), s_cpu.grad_norm, s_gpu.grad_norm, GRAD_RTOL, 1e-9);
    }
    assert_eq!((on_cpu.version, on_gpu.version), (2, 2));

    // The weights moved the same way on both devices, and so did the average network.
    for (what, b_cpu, b_gpu) in [
        ("network", &on_cpu.model.vs, &on_gpu.model.vs),
        ("average network", &on_cpu.avg.as_ref().unwrap().vs, &on_gpu.avg.as_ref().unwrap().vs),
    ] {
        let (a, b) = (weights::to_flat(b_cpu), weights::to_flat(b_gpu));
        let d_cpu: Vec<f32> = a.iter().zip(&before).map(|(x, o)| x - o).collect();
        let d_gpu: Vec<f32> = b.iter().zip(&before).map(|(x, o)| x - o).collect();
        let (diff, step) = max_diff(&d_cpu, &d_gpu);
        eprintln!("{what} after 2 updates: largest step {step:.3e}, max |cpu - cuda| {diff:.3e}");
        assert!(step > 0.0, "{what}: the updates moved the weights");
        assert!(diff <= STEP_RTOL * step, "{what}: the CUDA updates differ from the CPU ones by {diff:.3e}, more than {STEP_RTOL} x the largest step {step:.3e}");
    }
}

#[test]
#[ignore = "needs a CUDA device: run by scripts/gpu-check.sh"]
fn the_learner_binary_trains_on_cuda() {
    cuda();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["train", "--local", "--quiet", "--out", dir.to_str().unwrap()])
        .args(["--config", root().join("tests/fixtures/configs/tiny.toml").to_str().unwrap()])
        .args(["--map", root().join("world/maps/example/map.toml").to_str().unwrap()])
        .args(["--set", "learner.device=\"cuda\"", "--set", "protocol.train_episodes=200"])
        .env("RUST_LOG", "warn")
        .output()
        .expect("learner runs");
    assert!(out.status.success(), "training on CUDA failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let config = std::fs::read_to_string(dir.join("config.toml")).expect("config.toml written");
    assert!(config.contains("device = \"cuda\""), "the run's resolved config says cuda:\n{config}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json written")).expect("summary.json is JSON");
    eprintln!("CUDA tiny run: {s}");
    let rate = s["test_success_rate"].as_f64().expect("test_success_rate");
    assert!((0.0..=1.0).contains(&rate), "test success rate {rate}");
    assert!(s["train_episodes"].as_u64().unwrap() >= 200, "all training episodes ran");
    assert!(s["learner_updates"].as_u64().unwrap() > 0, "the learner updated");
    assert_eq!(s["skipped_updates"].as_u64(), Some(0), "no update had a non-finite loss or gradient");
    assert!(s["test_mean_return"].as_f64().is_some_and(f64::is_finite), "finite test return");
}
