//! RMSProp (PyTorch's form) and Adam over a VarStore's variables, with gradient-norm clipping
//! and a refusal of non-finite gradients. Written here rather than taken from tch so the
//! optimiser state can be checkpointed with the weights and `--resume` continues exactly.

use tch::nn::VarStore;
use tch::Tensor;

use navrl::config::{LearnerConfig, Optimizer};

pub struct Optim {
    kind: Optimizer,
    lr: f64,
    alpha: f64,
    eps: f64,
    params: Vec<(String, Tensor)>,
    /// RMSProp: square average. Adam: second moment.
    sq: Vec<Tensor>,
    /// Adam: first moment.
    m: Vec<Tensor>,
    /// Scratch space, one per parameter (not state: never checkpointed).
    buf: Vec<Tensor>,
    steps: i64,
}

/// RMSProp in one pass over the values of a CPU f32 parameter: the tensor form needs seven
/// passes over arrays larger than the caches. Returns false (and does nothing) for tensors it
/// cannot address as plain slices (GPU, other kinds, strided).
fn rmsprop_fused(p: &Tensor, g: &Tensor, sq: &Tensor, clip: f64, lr: f64, alpha: f64, eps: f64) -> bool {
    let plain = |t: &Tensor| t.device() == tch::Device::Cpu && t.kind() == tch::Kind::Float && t.is_contiguous();
    let n = p.numel();
    if !(plain(p) && plain(g) && plain(sq) && g.numel() == n && sq.numel() == n) {
        return false;
    }
    // SAFETY: three distinct contiguous CPU f32 tensors of n values each (checked above), not
    // used by anything else while the optimiser steps (inside no_grad, on this thread).
    let (p, g, sq) = unsafe {
        (
            std::slice::from_raw_parts_mut(p.data_ptr() as *mut f32, n),
            std::slice::from_raw_parts(g.data_ptr() as *const f32, n),
            std::slice::from_raw_parts_mut(sq.data_ptr() as *mut f32, n),
        )
    };
    let (clip, lr, a, eps) = (clip as f32, lr as f32, alpha as f32, eps as f32);
    for ((p, g), s) in p.iter_mut().zip(g).zip(sq.iter_mut()) {
        let gi = *g * clip;
        *s = a * *s + (1.0 - a) * gi * gi;
        *p -= lr * gi / (s.sqrt() + eps);
    }
    true
}

/// The gradient had a NaN or an infinity; no step was taken.
#[derive(Debug, Clone, Copy)]
pub struct NonFiniteGradient;

const ADAM_BETA1: f64 = 0.9;
const ADAM_BETA2: f64 = 0.999;
const ADAM_EPS: f64 = 1e-8;

impl Optim {
    pub fn new(vs: &VarStore, cfg: &LearnerConfig) -> Optim {
        let mut params: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let zeros = |p: &Vec<(String, Tensor)>| p.iter().map(|(_, t)| t.zeros_like()).collect::<Vec<_>>();
        Optim { kind: cfg.optimizer, lr: cfg.lr, alpha: cfg.rmsprop_alpha, eps: cfg.rmsprop_eps, sq: zeros(&params), m: zeros(&params), buf: zeros(&params), params, steps: 0 }
    }

    /// The variables it steps, in the order [`Optim::step_grads`] takes their gradients.
    pub fn variables(&self) -> Vec<&Tensor> {
        self.params.iter().map(|(_, p)| p).collect()
    }

    /// Clips to `max_norm` and steps on `grads`, one per [`Optim::variables`] entry (undefined:
    /// no gradient), as `Tensor::run_backward` gives them; returns the norm before clipping.
    /// It may overwrite them. Fresh gradients save the zeroing pass and the accumulating pass
    /// over every gradient that a backward into the variables' own gradients costs.
    ///
    /// Nothing is allocated: RMSProp on the CPU is one fused pass ([`rmsprop_fused`]), and
    /// otherwise every operation works in place on the gradient, the state or one scratch
    /// buffer per parameter. This matters because the encoders' linear layers hold over a
    /// million values: a fresh multi-MB tensor per operation cost page faults on every update.
    pub fn step_grads(&mut self, max_norm: f64, grads: &mut [Tensor]) -> Result<f64, NonFiniteGradient> {
        assert_eq!(grads.len(), self.params.len(), "one gradient per variable");
        let sq_sum: f64 = tch::no_grad(|| {
            grads
                .iter()
                .filter(|g| g.defined())
                .map(|g| {
                    let f = g.view(-1);
                    f.vdot(&f).double_value(&[])
                })
                .sum()
        });
        let norm = sq_sum.sqrt();
        if !norm.is_finite() {
            return Err(NonFiniteGradient);
        }
        let clip = (max_norm / (norm + 1e-6)).min(1.0);
        self.steps += 1;
        tch::no_grad(|| {
            for (i, g) in grads.iter_mut().enumerate() {
                if !g.defined() {
                    continue;
                }
                let p = &mut self.params[i].1;
                if self.kind == Optimizer::Rmsprop && rmsprop_fused(p, g, &self.sq[i], clip, self.lr, self.alpha, self.eps) {
                    continue;
                }
                if clip < 1.0 {
                    let _ = g.g_mul_scalar_(clip);
                }
                let buf = &mut self.buf[i];
                match self.kind {
                    Optimizer::Rmsprop => {
                        // sq <- alpha sq + (1 - alpha) g^2;  p <- p - lr g / (sqrt(sq) + eps)
                        let sq = &mut self.sq[i];
                        let _ = g.mul_out(buf, g);
                        let _ = sq.lerp_(buf, 1.0 - self.alpha);
                        let _ = sq.sqrt_out(buf);
                        let _ = buf.g_add_scalar_(self.eps);
                        let _ = g.g_mul_scalar_(-self.lr);
                        let _ = p.addcdiv_(g, buf);
                    }
                    Optimizer::Adam => {
                        // m <- b1 m + (1 - b1) g;  v <- b2 v + (1 - b2) g^2;
                        // p <- p - lr (m / bc1) / (sqrt(v / bc2) + eps)
                        let (m, v) = (&mut self.m[i], &mut self.sq[i]);
                        let bc1 = 1.0 - ADAM_BETA1.powi(self.steps as i32);
                        let bc2 = 1.0 - ADAM_BETA2.powi(self.steps as i32);
                        let _ = m.lerp_(g, 1.0 - ADAM_BETA1);
                        let _ = g.mul_out(buf, g);
                        let _ = v.lerp_(buf, 1.0 - ADAM_BETA2);
                        let _ = v.sqrt_out(buf);
                        let _ = buf.g_mul_scalar_(1.0 / bc2.sqrt());
                        let _ = buf.g_add_scalar_(ADAM_EPS);
                        // p += m / (-(bc1 / lr) buf)
                        let _ = buf.g_mul_scalar_(-bc1 / self.lr);
                        let _ = p.addcdiv_(m, buf);
                    }
                }
            }
        });
        Ok(norm)
    }

    /// Named state tensors for a checkpoint.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = vec![("steps".to_string(), Tensor::from_slice(&[self.steps]))];
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("sq/{name}"), self.sq[i].shallow_clone()));
            out.push((format!("m/{name}"), self.m[i].shallow_clone()));
        }
        out
    }

    /// Restores what [`Optim::state`] gave; missing entries are an error naming them.
    pub fn load_state(&mut self, named: &[(String, Tensor)]) -> Result<(), String> {
        let find = |k: &str| named.iter().find(|(n, _)| n == k).map(|(_, t)| t).ok_or_else(|| format!("optimiser state has no `{k}`"));
        self.steps = find("steps")?.int64_value(&[0]);
        tch::no_grad(|| -> Result<(), String> {
            for (i, (name, _)) in self.params.iter().enumerate() {
                self.sq[i].copy_(find(&format!("sq/{name}"))?);
                self.m[i].copy_(find(&format!("m/{name}"))?);
            }
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navrl::config::Config;
    use tch::Kind;

    /// The gradients of `loss` for `o`'s variables, as the learner computes them.
    fn grads(loss: &Tensor, o: &Optim) -> Vec<Tensor> {
        Tensor::run_backward(&[loss], &o.variables(), false, false)
    }

    #[test]
    fn rmsprop_step_by_hand_and_clipping() {
        let vs = VarStore::new(tch::Device::Cpu);
        let w = vs.root().var_copy("w", &Tensor::from_slice(&[1.0f32, 2.0]));
        let mut cfg = Config::default_config().learner;
        cfg.lr = 0.1;
        cfg.rmsprop_alpha = 0.9;
        cfg.rmsprop_eps = 0.0;
        let mut o = Optim::new(&vs, &cfg);
        // loss = 3·w0 + 4·w1: gradient (3, 4), norm 5; clipped to norm 1 → (0.6, 0.8).
        let mut g = grads(&(&w * Tensor::from_slice(&[3.0f32, 4.0])).sum(Kind::Float), &o);
        let norm = o.step_grads(1.0, &mut g).unwrap();
        assert!((norm - 5.0).abs() < 1e-5);
        // sq = 0.1·g²; step = lr·g/sqrt(0.1·g²) = 0.1/sqrt(0.1) = 0.316228 for both entries.
        let v = Vec::<f32>::try_from(&w).unwrap();
        assert!((v[0] - (1.0 - 0.316228)).abs() < 1e-4 && (v[1] - (2.0 - 0.316228)).abs() < 1e-4, "{v:?}");
    }

    #[test]
    fn fused_rmsprop_equals_the_tensor_form() {
        tch::manual_seed(3);
        let (p0, g0, s0) = (Tensor::randn([1000], tch::kind::FLOAT_CPU), Tensor::randn([1000], tch::kind::FLOAT_CPU), Tensor::rand([1000], tch::kind::FLOAT_CPU));
        let (p, g, sq) = (p0.copy(), g0.copy(), s0.copy());
        assert!(rmsprop_fused(&p, &g, &sq, 0.5, 0.01, 0.99, 1e-5));
        let gc = &g0 * 0.5;
        let want_sq = &s0 * 0.99 + gc.square() * 0.01;
        let want_p = &p0 - &gc / (want_sq.sqrt() + 1e-5) * 0.01;
        assert!(f64::try_from((&p - want_p).abs().max()).unwrap() < 1e-6);
        assert!(f64::try_from((&sq - want_sq).abs().max()).unwrap() < 1e-6);
        assert!(g.equal(&g0), "the gradient is left as given");
        assert!(!rmsprop_fused(&p.to_kind(tch::Kind::Double), &g, &sq, 1.0, 0.01, 0.99, 1e-5), "not a plain f32 slice");
    }

    /// Three steps of a small network, on gradients accumulated in the variables (zeroed
    /// between steps) and on fresh ones: the same values bit for bit, with RMSProp (fused) and
    /// Adam (tensor form).
    #[test]
    fn fresh_gradients_step_exactly_as_accumulated_ones() {
        for kind in [Optimizer::Rmsprop, Optimizer::Adam] {
            let mut cfg = Config::default_config().learner;
            cfg.optimizer = kind;
            tch::manual_seed(11);
            let make = || {
                let vs = VarStore::new(tch::Device::Cpu);
                let l1 = tch::nn::linear(vs.root() / "l1", 6, 5, Default::default());
                let l2 = tch::nn::linear(vs.root() / "l2", 5, 2, Default::default());
                (vs, l1, l2)
            };
            let (vs_a, a1, a2) = make();
            let (mut vs_b, b1, b2) = make();
            vs_b.copy(&vs_a).unwrap();
            let (mut oa, mut ob) = (Optim::new(&vs_a, &cfg), Optim::new(&vs_b, &cfg));
            use tch::nn::Module;
            for step in 0..3 {
                let x = Tensor::randn([4, 6], tch::kind::FLOAT_CPU);
                let la = a2.forward(&a1.forward(&x).relu()).square().sum(Kind::Float);
                let lb = b2.forward(&b1.forward(&x).relu()).square().sum(Kind::Float);
                la.backward();
                let mut accumulated: Vec<Tensor> = oa.variables().iter().map(|p| p.grad()).collect();
                let na = oa.step_grads(0.5, &mut accumulated).unwrap();
                for mut g in accumulated {
                    let _ = g.zero_();
                }
                let nb = ob.step_grads(0.5, &mut grads(&lb, &ob)).unwrap();
                assert_eq!(na, nb, "{kind:?} step {step}: the norms");
                assert_eq!(navrl::model::weights::to_flat(&vs_a), navrl::model::weights::to_flat(&vs_b), "{kind:?} step {step}");
            }
        }
    }

    #[test]
    fn adam_two_steps_by_hand() {
        let vs = VarStore::new(tch::Device::Cpu);
        let w = vs.root().var_copy("w", &Tensor::from_slice(&[1.0f32, -1.0]));
        let mut cfg = Config::default_config().learner;
        cfg.optimizer = Optimizer::Adam;
        cfg.lr = 0.01;
        let mut o = Optim::new(&vs, &cfg);
        // Gradient (2, -0.5) twice: with bias correction m/bc1 = g and v/bc2 = g^2 after each
        // step, so each moves by lr * g / (|g| + 1e-8) = 0.01 * sign(g).
        for _ in 0..2 {
            let mut g = grads(&(&w * Tensor::from_slice(&[2.0f32, -0.5])).sum(Kind::Float), &o);
            o.step_grads(100.0, &mut g).unwrap();
        }
        let v = Vec::<f32>::try_from(&w).unwrap();
        assert!((v[0] - 0.98).abs() < 1e-5 && (v[1] + 0.98).abs() < 1e-5, "{v:?}");
    }

    #[test]
    fn non_finite_gradients_are_refused_without_a_step() {
        let vs = VarStore::new(tch::Device::Cpu);
        let w = vs.root().var_copy("w", &Tensor::from_slice(&[1.0f32]));
        let mut o = Optim::new(&vs, &Config::default_config().learner);
        let mut g = grads(&(&w * f64::NAN).sum(Kind::Float), &o);
        assert!(o.step_grads(10.0, &mut g).is_err());
        assert_eq!(Vec::<f32>::try_from(&w).unwrap(), vec![1.0]);
    }
}
