//! Fusion math on known inputs, the deduplicated input path against the plain one, and the
//! flat weight buffer.

use tch::{Device, Kind, Tensor};

use super::batch::ViewBatchBuilder;
use super::fusion;
use super::*;
use crate::config::{Config, Fusion};

fn t(v: &[f32], shape: &[i64]) -> Tensor {
    Tensor::from_slice(v).view(shape)
}

fn vals(x: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(x.flatten(0, -1)).unwrap()
}

fn close(a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
    }
}

#[test]
fn fusion_functions_on_known_inputs() {
    let s = t(&[1.0, -2.0, 3.0], &[1, 3]);
    let g = t(&[0.0, 2.0, -1.0], &[1, 3]);
    close(&vals(&fusion::hadamard(&s, &g)), &[0.0, -4.0, -3.0]);
    // sigmoid(0) = 0.5, sigmoid(2) = 0.880797, sigmoid(-1) = 0.268941
    close(&vals(&fusion::gated_attention(&s, &g)), &[0.5, -1.761594, 0.806824]);
    close(&vals(&fusion::concat(&s, &g)), &[1.0, -2.0, 3.0, 0.0, 2.0, -1.0]);
    close(&vals(&fusion::film(&s, &g, &t(&[1.0, 1.0, 1.0], &[1, 3]))), &[1.0, -3.0, -2.0]);
    // One sample, two channels of 1x2 maps, gates sigmoid(0)=0.5 and sigmoid(2)=0.880797.
    let f = t(&[1.0, 2.0, 3.0, 4.0], &[1, 2, 1, 2]);
    close(&vals(&fusion::gate_channels(&f, &t(&[0.0, 2.0], &[1, 2]))), &[0.5, 1.0, 2.642391, 3.523188]);
}

fn small_cfg(fusion: Fusion, gate_map: bool) -> crate::config::ModelConfig {
    let mut m = Config::default_config().model;
    m.fusion = fusion;
    m.gate_on_feature_map = gate_map;
    m.downsample = 2;
    m.conv_channels = vec![4, 8];
    m.conv_kernels = vec![4, 3];
    m.conv_strides = vec![2, 1];
    m.embedding_size = 16;
    m.hidden_size = 16;
    m
}

/// Network inputs (downsample 2) of `n` distinct 24x32 views.
fn views(n: usize) -> Vec<Vec<f32>> {
    let shape = InputShape::new(24, 32, 2);
    (0..n)
        .map(|i| {
            let px: Vec<u8> = (0..24 * 32).map(|p| ((p * (i + 3) + i * 17) % 251) as u8).collect();
            let mut out = vec![0.0; shape.input_len()];
            input::preprocess(shape, &px, &mut out);
            out
        })
        .collect()
}

/// (loss, gradient per variable) for a batch where views repeat.
fn loss_and_grads(model: &Model, dedup: bool) -> (f64, Vec<Vec<f32>>) {
    let v = views(4);
    let samples = [(0usize, 1usize), (2, 1), (0, 3), (0, 1), (3, 2), (2, 1)];
    let mut b = ViewBatchBuilder::new(InputShape::new(24, 32, 2), dedup);
    for &(s, g) in &samples {
        b.push(s as u64, &v[s], g as u64, &v[g]);
    }
    let batch = b.build(Device::Cpu);
    if dedup {
        assert!(batch.state_views.size()[0] == 3 && batch.goal_views.size()[0] == 3, "only distinct views are encoded");
    } else {
        assert_eq!(batch.state_views.size()[0], 6);
    }
    let out = model.net.forward(&batch);
    let loss = out.q.pow_tensor_scalar(2).sum(Kind::Float) + out.logits.log_softmax(-1, Kind::Float).sum(Kind::Float) * 0.3;
    let mut vars: Vec<(String, Tensor)> = model.vs.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    for (_, v) in &vars {
        let mut g = v.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    }
    loss.backward();
    (loss.double_value(&[]), vars.iter().map(|(_, v)| vals(&v.grad())).collect())
}

#[test]
fn deduplicated_views_give_the_same_loss_and_gradients_as_the_plain_path() {
    for (fusion, gate_map) in [(Fusion::GatedAttention, false), (Fusion::GatedAttention, true), (Fusion::Concat, false), (Fusion::Hadamard, false), (Fusion::Film, false)] {
        tch::manual_seed(3);
        let model = Model::new(&small_cfg(fusion, gate_map), 24, 32, Device::Cpu);
        let (l1, g1) = loss_and_grads(&model, false);
        let (l2, g2) = loss_and_grads(&model, true);
        assert!((l1 - l2).abs() < 1e-4 * l1.abs().max(1.0), "{fusion:?}: loss {l1} vs {l2}");
        for (a, b) in g1.iter().zip(&g2) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-4 * (1.0 + x.abs()), "{fusion:?}: gradient {x} vs {y}");
            }
        }
    }
}

#[test]
fn share_encoder_builds_one_stream() {
    let mut cfg = small_cfg(Fusion::Hadamard, false);
    let two = Model::new(&cfg, 24, 32, Device::Cpu);
    cfg.share_encoder = true;
    let one = Model::new(&cfg, 24, 32, Device::Cpu);
    assert!(two.vs.variables().keys().any(|k| k.starts_with("goal_encoder")));
    assert!(!one.vs.variables().keys().any(|k| k.starts_with("goal_encoder")));
}

#[test]
fn flat_weights_round_trip_and_ema_moves() {
    let cfg = small_cfg(Fusion::GatedAttention, false);
    tch::manual_seed(1);
    let a = Model::new(&cfg, 24, 32, Device::Cpu);
    tch::manual_seed(2);
    let b = Model::new(&cfg, 24, 32, Device::Cpu);
    let fa = weights::to_flat(&a.vs);
    let fb = weights::to_flat(&b.vs);
    assert_eq!(fa.len(), weights::flat_len(&a.vs));
    assert_ne!(fa, fb);
    weights::load_flat(&b.vs, &fa).unwrap();
    assert_eq!(weights::to_flat(&b.vs), fa);
    assert!(weights::load_flat(&b.vs, &fa[1..]).is_err());
    assert!(weights::write_flat(&b.vs, &mut vec![0.0; fa.len() + 1]).is_err());
    // The flat layout is the variables' values in name order, each in its own row-major order.
    let mut vars: Vec<_> = a.vs.variables().into_iter().collect();
    vars.sort_by(|x, y| x.0.cmp(&y.0));
    let by_tensor: Vec<f32> = vars.iter().flat_map(|(_, t)| Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()).collect();
    assert_eq!(by_tensor, fa);
    let d = Model::new(&cfg, 24, 32, Device::Cpu);
    weights::copy_vars(&d.vs, &a.vs);
    assert_eq!(weights::to_flat(&d.vs), fa);

    // avg = 0.9·avg + 0.1·src, checked on every value.
    let c = Model::new(&cfg, 24, 32, Device::Cpu);
    weights::load_flat(&c.vs, &fb).unwrap();
    weights::ema_update(&c.vs, &a.vs, 0.9);
    let fc = weights::to_flat(&c.vs);
    for ((x, y), z) in fa.iter().zip(&fb).zip(&fc) {
        assert!((0.9 * y + 0.1 * x - z).abs() < 1e-6);
    }
}

#[test]
fn outputs_have_one_row_per_sample() {
    let model = Model::new(&small_cfg(Fusion::Concat, false), 24, 32, Device::Cpu);
    let v = views(2);
    let mut b = ViewBatchBuilder::new(InputShape::new(24, 32, 2), true);
    for _ in 0..5 {
        b.push(0, &v[0], 1, &v[1]);
    }
    let out = model.net.forward(&b.build(Device::Cpu));
    assert_eq!(out.q.size(), vec![5, 3]);
    let p = out.probs();
    close(&vals(&p.sum_dim_intlist(-1, false, Kind::Float)), &[1.0; 5]);
}

/// π from `net.forward` on the plain path, for comparison.
fn forward_probs(model: &Model, v: &[Vec<f32>], pairs: &[(usize, usize)]) -> Vec<f32> {
    let mut b = ViewBatchBuilder::new(InputShape::new(24, 32, 2), false);
    for &(s, g) in pairs {
        b.push(s as u64, &v[s], g as u64, &v[g]);
    }
    tch::no_grad(|| vals(&model.net.forward(&b.build(Device::Cpu)).probs()))
}

#[test]
fn cached_parts_give_the_probabilities_of_the_full_forward_until_cleared() {
    for (fusion, gate_map) in [(Fusion::GatedAttention, false), (Fusion::GatedAttention, true), (Fusion::Concat, false), (Fusion::Film, false)] {
        let cfg = small_cfg(fusion, gate_map);
        tch::manual_seed(5);
        let model = Model::new(&cfg, 24, 32, Device::Cpu);
        let v = views(5);
        let inputs = NodeInputs::from_rows(InputShape::new(24, 32, 2), &v);
        let mut cache = cache::PartCache::new(5);
        // The second and third calls reuse parts computed by the first, mixed with new nodes.
        for pairs in [vec![(0, 1), (2, 1), (0, 3)], vec![(2, 3), (4, 1), (0, 0)], vec![(0, 1)]] {
            close(&vals(&cache.probs(&model.net, &inputs, &pairs, Device::Cpu)), &forward_probs(&model, &v, &pairs));
        }
        // New weights: stale parts would give the old network's probabilities.
        tch::manual_seed(6);
        let other = Model::new(&cfg, 24, 32, Device::Cpu);
        weights::copy_vars(&model.vs, &other.vs);
        let pairs = [(0, 1), (2, 3)];
        let stale = vals(&cache.probs(&model.net, &inputs, &pairs, Device::Cpu));
        let fresh = forward_probs(&model, &v, &pairs);
        assert!(stale.iter().zip(&fresh).any(|(a, b)| (a - b).abs() > 1e-4), "{fusion:?}: the test needs weights that change π");
        cache.clear();
        close(&vals(&cache.probs(&model.net, &inputs, &pairs, Device::Cpu)), &fresh);
    }
}

/// A batch of pooled views holds each distinct view once, in first-seen order, as its network
/// values, and every sample's row of it; without dedup, one row per sample. Values given as
/// floats land in the same places.
#[test]
fn a_pooled_batch_holds_each_view_once_as_network_values() {
    let shape = InputShape::new(4, 6, 2);
    let pooled: Vec<Vec<u8>> = (0..3u8).map(|k| (0..6u8).map(|i| k * 80 + i * 5).collect()).collect();
    let values: Vec<Vec<f32>> = pooled.iter().map(|p| p.iter().map(|&q| input::dequantize(q)).collect()).collect();
    let samples = [(2usize, 0usize), (1, 0), (2, 1), (2, 0)];
    for dedup in [true, false] {
        let mut from_pooled = ViewBatchBuilder::new(shape, dedup);
        let mut from_values = ViewBatchBuilder::new(shape, dedup);
        for &(s, g) in &samples {
            from_pooled.push_pooled(s as u64, &pooled[s], g as u64, &pooled[g]);
            from_values.push(s as u64, &values[s], g as u64, &values[g]);
        }
        let (a, b) = (from_pooled.build(Device::Cpu), from_values.build(Device::Cpu));
        let (state_rows, goal_rows, state_idx, goal_idx): (Vec<usize>, Vec<usize>, Vec<i64>, Vec<i64>) = if dedup {
            (vec![2, 1], vec![0, 1], vec![0, 1, 0, 0], vec![0, 0, 1, 0])
        } else {
            (samples.iter().map(|s| s.0).collect(), samples.iter().map(|s| s.1).collect(), vec![0, 1, 2, 3], vec![0, 1, 2, 3])
        };
        let want = |rows: &[usize]| rows.iter().flat_map(|&r| values[r].clone()).collect::<Vec<f32>>();
        for batch in [&a, &b] {
            assert_eq!(batch.state_views.size(), [state_rows.len() as i64, 1, 2, 3]);
            assert_eq!(vals(&batch.state_views), want(&state_rows), "dedup {dedup}");
            assert_eq!(vals(&batch.goal_views), want(&goal_rows), "dedup {dedup}");
            assert_eq!(Vec::<i64>::try_from(&batch.state_idx).unwrap(), state_idx);
            assert_eq!(Vec::<i64>::try_from(&batch.goal_idx).unwrap(), goal_idx);
        }
    }
    let empty = ViewBatchBuilder::new(shape, true).build(Device::Cpu);
    assert_eq!(empty.state_views.size(), [0, 1, 2, 3]);
}
