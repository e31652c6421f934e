//! ACER's losses for discrete actions (Wang et al. 2016; see `../shared/docs/acer.md`):
//! truncated importance-weighted policy gradient with bias correction, value loss toward the
//! Retrace target, entropy bonus, and optionally the trust-region projection.

use tch::{Kind, Tensor};

use super::trust_region;

/// Hyperparameters of one loss evaluation.
#[derive(Clone, Copy, Debug)]
pub struct LossSettings {
    pub truncation_c: f64,
    pub q_coef: f64,
    pub ent_coef: f64,
    /// `Some(δ)` applies the trust region (then `avg_probs` must be given).
    pub trust_region_delta: Option<f64>,
}

/// Everything a loss needs for N samples.
pub struct LossInputs<'a> {
    /// `[N, A]`, requires grad.
    pub logits: &'a Tensor,
    /// `[N, A]`, requires grad.
    pub q: &'a Tensor,
    /// `[N]` i64.
    pub actions: &'a Tensor,
    /// `[N, A]` behaviour distributions.
    pub mu: &'a Tensor,
    /// `[N]` Retrace targets (constants).
    pub q_ret: &'a Tensor,
    /// `[N, A]` average-policy probabilities, for the trust region and the KL metric.
    pub avg_probs: Option<&'a Tensor>,
}

/// The scalar to backpropagate and its parts for logging.
pub struct Loss {
    pub total: Tensor,
    pub policy: f64,
    pub bias_correction: f64,
    pub value: f64,
    pub entropy: f64,
    /// Mean KL(π_avg ‖ π), when an average policy is given.
    pub kl: Option<f64>,
    /// Fraction of samples whose trust-region constraint was active.
    pub projected: Option<f64>,
}

/// Per-sample policy objective to ascend, summed over samples: the truncated term, the bias
/// correction and the entropy bonus, as a function of the policy's probabilities `f` (with
/// `log_f` its log; every weight a constant). Also returns the mean of each term.
fn policy_objective(f: &Tensor, log_f: &Tensor, q: &Tensor, actions: &Tensor, mu: &Tensor, q_ret: &Tensor, s: &LossSettings) -> (Tensor, [f64; 3]) {
    let f_d = f.detach();
    let q_d = q.detach();
    let v_d = (&f_d * &q_d).sum_dim_intlist(-1, false, Kind::Float);
    let rho = &f_d / mu.clamp_min(1e-8);
    let a = actions.unsqueeze(-1);
    let rho_a = rho.gather(-1, &a, false).squeeze_dim(-1);
    let log_f_a = log_f.gather(-1, &a, false).squeeze_dim(-1);
    let truncated = rho_a.clamp_max(s.truncation_c) * (q_ret - &v_d) * log_f_a;
    // Bias correction over all actions: weight max(0, 1 − c/ρ(a))·f(a), a constant.
    let bc_w: Tensor = (rho.clamp_min(1e-8).reciprocal() * (-s.truncation_c) + 1.0).clamp_min(0.0) * &f_d;
    let bc = (bc_w * (&q_d - v_d.unsqueeze(-1)) * log_f).sum_dim_intlist(-1, false, Kind::Float);
    let entropy = -(f * log_f).sum_dim_intlist(-1, false, Kind::Float);
    let obj = (&truncated + &bc + &entropy * s.ent_coef).sum(Kind::Float);
    let means = [truncated.mean(Kind::Float).double_value(&[]), bc.mean(Kind::Float).double_value(&[]), entropy.mean(Kind::Float).double_value(&[])];
    (obj, means)
}

pub fn acer_loss(inp: &LossInputs, s: &LossSettings) -> Loss {
    let n = inp.logits.size()[0] as f64;
    let a = inp.actions.unsqueeze(-1);
    let q_a = inp.q.gather(-1, &a, false).squeeze_dim(-1);
    let value = ((inp.q_ret - &q_a).pow_tensor_scalar(2) * 0.5).mean(Kind::Float);
    let kl = inp.avg_probs.map(|avg| trust_region::kl(avg, &inp.logits.log_softmax(-1, Kind::Float)).double_value(&[]));

    let (policy_term, means, projected) = match s.trust_region_delta {
        None => {
            let log_f = inp.logits.log_softmax(-1, Kind::Float);
            let (obj, means) = policy_objective(&log_f.exp(), &log_f, inp.q, inp.actions, inp.mu, inp.q_ret, s);
            (-obj / n, means, None)
        }
        Some(delta) => {
            let avg = inp.avg_probs.expect("the trust region needs the average policy's probabilities");
            // The statistics φ are the probabilities, as in ACER's own code: g = ∂objective/∂f per
            // sample, projected against k = ∂KL(f_avg ‖ f)/∂f = −f_avg/f.
            let f = inp.logits.softmax(-1, Kind::Float);
            let f_leaf = f.detach().set_requires_grad(true);
            let (obj, means) = policy_objective(&f_leaf, &f_leaf.clamp_min(1e-8).log(), inp.q, inp.actions, inp.mu, inp.q_ret, s);
            let g = Tensor::run_backward(&[&obj], &[&f_leaf], false, false).remove(0);
            let k = trust_region::kl_grad_probs(&f_leaf.detach(), avg);
            let z = trust_region::project(&g, &k, delta);
            let active = (&z - &g).abs().sum_dim_intlist(-1, false, Kind::Float).gt(0.0).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
            // d/dθ of −(1/N) Σ z·f(θ) is the vector-Jacobian product of the projected step.
            ((z.detach() * f).sum(Kind::Float) * (-1.0 / n), means, Some(active))
        }
    };
    let total = policy_term + &value * s.q_coef;
    Loss {
        total,
        policy: -means[0],
        bias_correction: -means[1],
        value: value.double_value(&[]),
        entropy: means[2],
        kl,
        projected,
    }
}
