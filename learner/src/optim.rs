//! RMSProp (PyTorch's form) and Adam over a VarStore's variables, with gradient-norm clipping
//! and a refusal of non-finite gradients. Written here rather than taken from tch so the
//! optimiser state can be checkpointed with the weights and `--resume` continues exactly.

use tch::nn::VarStore;
use tch::{Kind, Tensor};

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
    steps: i64,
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
        Optim { kind: cfg.optimizer, lr: cfg.lr, alpha: cfg.rmsprop_alpha, eps: cfg.rmsprop_eps, sq: zeros(&params), m: zeros(&params), params, steps: 0 }
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in &self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    /// Clips to `max_norm`, steps, zeroes the gradients; returns the norm before clipping.
    pub fn step(&mut self, max_norm: f64) -> Result<f64, NonFiniteGradient> {
        let grads: Vec<Tensor> = self.params.iter().map(|(_, p)| p.grad()).collect();
        let sq_sum: f64 = grads.iter().filter(|g| g.defined()).map(|g| g.pow_tensor_scalar(2).sum(Kind::Double).double_value(&[])).sum();
        let norm = sq_sum.sqrt();
        if !norm.is_finite() {
            self.zero_grad();
            return Err(NonFiniteGradient);
        }
        let clip = (max_norm / (norm + 1e-6)).min(1.0);
        self.steps += 1;
        tch::no_grad(|| {
            for (i, g) in grads.iter().enumerate() {
                if !g.defined() {
                    continue;
                }
                let g = g * clip;
                let p = &mut self.params[i].1;
                match self.kind {
                    Optimizer::Rmsprop => {
                        let sq = &mut self.sq[i];
                        let _ = sq.g_mul_scalar_(self.alpha);
                        let _ = sq.g_add_(&(g.pow_tensor_scalar(2) * (1.0 - self.alpha)));
                        let _ = p.g_sub_(&(g / (sq.sqrt() + self.eps) * self.lr));
                    }
                    Optimizer::Adam => {
                        let (m, v) = (&mut self.m[i], &mut self.sq[i]);
                        let _ = m.g_mul_scalar_(ADAM_BETA1);
                        let _ = m.g_add_(&(&g * (1.0 - ADAM_BETA1)));
                        let _ = v.g_mul_scalar_(ADAM_BETA2);
                        let _ = v.g_add_(&(g.pow_tensor_scalar(2) * (1.0 - ADAM_BETA2)));
                        let bc1 = 1.0 - ADAM_BETA1.powi(self.steps as i32);
                        let bc2 = 1.0 - ADAM_BETA2.powi(self.steps as i32);
                        let _ = p.g_sub_(&((&*m / bc1) / ((&*v / bc2).sqrt() + ADAM_EPS) * self.lr));
                    }
                }
            }
        });
        self.zero_grad();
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
        (&w * Tensor::from_slice(&[3.0f32, 4.0])).sum(Kind::Float).backward();
        let norm = o.step(1.0).unwrap();
        assert!((norm - 5.0).abs() < 1e-5);
        // sq = 0.1·g²; step = lr·g/sqrt(0.1·g²) = 0.1/sqrt(0.1) = 0.316228 for both entries.
        let v = Vec::<f32>::try_from(&w).unwrap();
        assert!((v[0] - (1.0 - 0.316228)).abs() < 1e-4 && (v[1] - (2.0 - 0.316228)).abs() < 1e-4, "{v:?}");
    }

    #[test]
    fn non_finite_gradients_are_refused_without_a_step() {
        let vs = VarStore::new(tch::Device::Cpu);
        let w = vs.root().var_copy("w", &Tensor::from_slice(&[1.0f32]));
        let mut o = Optim::new(&vs, &Config::default_config().learner);
        (&w * f64::NAN).sum(Kind::Float).backward();
        assert!(o.step(10.0).is_err());
        assert_eq!(Vec::<f32>::try_from(&w).unwrap(), vec![1.0]);
    }
}
