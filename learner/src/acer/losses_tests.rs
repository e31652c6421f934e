//! The ACER losses against an independent f64 reference and finite differences.

use tch::{Kind, Tensor};

use super::losses::*;

pub(super) fn vals(x: &Tensor) -> Vec<f64> {
    Vec::<f32>::try_from(x.flatten(0, -1).to_kind(Kind::Float)).unwrap().into_iter().map(f64::from).collect()
}

fn softmax(l: &[f64]) -> Vec<f64> {
    let m = l.iter().cloned().fold(f64::MIN, f64::max);
    let e: Vec<f64> = l.iter().map(|x| (x - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|x| x / s).collect()
}

const C: f64 = 1.5;
const ENT: f64 = 0.1;
const LOGITS: [f64; 6] = [0.2, -0.4, 1.0, -1.0, 0.5, 0.1];
const Q: [f64; 6] = [1.0, 2.0, -1.0, 0.5, 0.0, 3.0];
const MU: [f64; 6] = [0.1, 0.3, 0.6, 0.8, 0.1, 0.1];
const ACTIONS: [i64; 2] = [2, 1];
const QRET: [f64; 2] = [1.5, -0.5];

/// Reference objective of sample i at logits `l`, with ρ, f, V frozen at the base logits.
fn reference_objective(i: usize, l: &[f64]) -> f64 {
    reference_objective_probs(i, &softmax(l))
}

/// g by central differences of the reference, per sample.
fn reference_g() -> Vec<f64> {
    let mut g = vec![0.0; 6];
    for i in 0..2 {
        for j in 0..3 {
            let mut p = LOGITS[3 * i..3 * i + 3].to_vec();
            let mut m = p.clone();
            p[j] += 1e-5;
            m[j] -= 1e-5;
            g[3 * i + j] = (reference_objective(i, &p) - reference_objective(i, &m)) / 2e-5;
        }
    }
    g
}

fn t(v: &[f64], shape: &[i64]) -> Tensor {
    Tensor::from_slice(v).view(shape).to_kind(Kind::Float)
}

/// A tiny network: logits = X·W with W [2, 3]. Returns dLoss/dW.
fn grad_w(delta: Option<f64>, avg: &Tensor) -> (Vec<f64>, Loss) {
    // X = identity, so logits = W and W's gradient is the logits' gradient.
    let x = Tensor::eye(2, (Kind::Float, tch::Device::Cpu));
    let w = t(&LOGITS, &[2, 3]).set_requires_grad(true);
    let logits = x.matmul(&w);
    let q = t(&Q, &[2, 3]);
    let actions = Tensor::from_slice(&ACTIONS);
    let inp = LossInputs { logits: &logits, q: &q, actions: &actions, mu: &t(&MU, &[2, 3]), q_ret: &t(&QRET, &[2]), avg_probs: Some(avg) };
    let s = LossSettings { truncation_c: C, q_coef: 0.5, ent_coef: ENT, trust_region_delta: delta };
    let loss = acer_loss(&inp, &s);
    loss.total.backward();
    (vals(&w.grad()), loss)
}

#[test]
fn policy_gradient_matches_the_reference_by_finite_differences() {
    let g = reference_g();
    let avg = t(&LOGITS, &[2, 3]).softmax(-1, Kind::Float);
    for delta in [None, Some(1e9)] {
        let (dw, _) = grad_w(delta, &avg);
        for j in 0..6 {
            // The loss is −(1/N)·Σ objective (N = 2); q is a constant here.
            assert!((dw[j] + g[j] / 2.0).abs() < 1e-3, "delta {delta:?}: {dw:?} vs {g:?}");
        }
    }
}

/// The reference objective of sample i as a function of free probabilities `f`.
fn reference_objective_probs(i: usize, f: &[f64]) -> f64 {
    let base = softmax(&LOGITS[3 * i..3 * i + 3]);
    let q = &Q[3 * i..3 * i + 3];
    let v: f64 = (0..3).map(|b| base[b] * q[b]).sum();
    let a = ACTIONS[i] as usize;
    let rho: Vec<f64> = (0..3).map(|b| base[b] / MU[3 * i + b]).collect();
    let mut obj = rho[a].min(C) * (QRET[i] - v) * f[a].ln();
    for b in 0..3 {
        obj += (1.0 - C / rho[b]).max(0.0) * base[b] * (q[b] - v) * f[b].ln();
    }
    obj - ENT * (0..3).map(|b| f[b] * f[b].ln()).sum::<f64>()
}

#[test]
fn active_trust_region_projects_the_step() {
    // Sample 1's average policy puts its mass where g/f is most negative, so kᵀg > δ and the
    // constraint binds; for sample 0 every g/f is positive, so kᵀg < 0 and it cannot bind.
    let avg = t(&[0.9, 0.05, 0.05, 0.05, 0.9, 0.05], &[2, 3]);
    let delta = 0.01;
    let (dw, loss) = grad_w(Some(delta), &avg);
    assert_eq!(loss.projected, Some(0.5), "one of the two samples hits the constraint");
    let a = vals(&avg);
    for i in 0..2 {
        let f = softmax(&LOGITS[3 * i..3 * i + 3]);
        // g = ∂objective/∂f by central differences, k = −f_avg/f.
        let g: Vec<f64> = (0..3)
            .map(|j| {
                let (mut p, mut m) = (f.clone(), f.clone());
                p[j] += 1e-6;
                m[j] -= 1e-6;
                (reference_objective_probs(i, &p) - reference_objective_probs(i, &m)) / 2e-6
            })
            .collect();
        let k: Vec<f64> = (0..3).map(|j| -a[3 * i + j] / f[j]).collect();
        let kg: f64 = k.iter().zip(&g).map(|(x, y)| x * y).sum();
        let kk: f64 = k.iter().map(|x| x * x).sum();
        assert_eq!(kg > delta, i == 1, "sample {i}: kᵀg = {kg}");
        let scale = ((kg - delta) / kk).max(0.0);
        let z: Vec<f64> = (0..3).map(|j| g[j] - scale * k[j]).collect();
        let kz: f64 = k.iter().zip(&z).map(|(x, y)| x * y).sum();
        if i == 1 {
            assert!((kz - delta).abs() < 1e-9, "the projected step changes KL by δ to first order");
        }
        // logits = W, so dLoss/dW = −(1/N)·Jᵀz with J = diag(f) − f·fᵀ the softmax Jacobian.
        let fz: f64 = f.iter().zip(&z).map(|(x, y)| x * y).sum();
        for j in 0..3 {
            let want = -(f[j] * (z[j] - fz)) / 2.0;
            assert!((dw[3 * i + j] - want).abs() < 1e-3, "sample {i}: {dw:?}, want {want} at {j}");
        }
    }
    assert!(loss.kl.unwrap() > 0.1);
}

#[test]
fn value_loss_and_its_gradient() {
    let logits = t(&LOGITS, &[2, 3]);
    let q = t(&Q, &[2, 3]).set_requires_grad(true);
    let actions = Tensor::from_slice(&ACTIONS);
    let inp = LossInputs { logits: &logits, q: &q, actions: &actions, mu: &t(&MU, &[2, 3]), q_ret: &t(&QRET, &[2]), avg_probs: None };
    let s = LossSettings { truncation_c: C, q_coef: 0.5, ent_coef: ENT, trust_region_delta: None };
    let loss = acer_loss(&inp, &s);
    // L_q = mean ½(Q_ret − Q(a))²: sample 0: ½(1.5 − (−1))² = 3.125; sample 1: ½(−0.5 − 0)² = 0.125.
    assert!((loss.value - 1.625).abs() < 1e-6);
    loss.total.backward();
    // dTotal/dQ(a) = q_coef · (Q(a) − Q_ret)/N: (0.5·(−2.5)/2, 0.5·0.5/2); the policy part has no Q gradient.
    let gq = vals(&q.grad());
    let want = [0.0, 0.0, -0.625, 0.0, 0.125, 0.0];
    for (a, b) in gq.iter().zip(want) {
        assert!((a - b).abs() < 1e-6, "{gq:?}");
    }
}
