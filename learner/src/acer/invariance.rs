//! The invariance regulariser of DrAC (Raileanu et al. 2021) for ACER: the policy and the action
//! values on a transformed view are pulled toward those on the clean view, which are held fixed.
//!
//! `G = mean_i KL(π(·|s_i) ‖ π(·|aug(s_i))) + mean_{i,a} (Q(aug(s_i), a) − Q(s_i, a))²`, with the
//! clean side detached: the clean view's outputs are the targets, so the term teaches the
//! network to ignore the transform without dragging the clean policy toward a blurred one.

use tch::{Kind, Tensor};

/// The regulariser's value (a scalar tensor that carries gradients into the transformed side)
/// and its two parts.
pub struct Invariance {
    pub total: Tensor,
    pub kl: f64,
    pub q: f64,
}

/// `clean_*` and `aug_*` are `[N, A]` logits and action values of the same samples on the clean
/// and on the transformed views.
pub fn invariance(clean_logits: &Tensor, clean_q: &Tensor, aug_logits: &Tensor, aug_q: &Tensor) -> Invariance {
    let p = clean_logits.detach().softmax(-1, Kind::Float);
    let log_p = clean_logits.detach().log_softmax(-1, Kind::Float);
    let log_p_aug = aug_logits.log_softmax(-1, Kind::Float);
    let kl = (&p * (log_p - log_p_aug)).sum_dim_intlist(-1, false, Kind::Float).mean(Kind::Float);
    let q = (aug_q - clean_q.detach()).square().mean(Kind::Float);
    let (kl_v, q_v) = (kl.double_value(&[]), q.double_value(&[]));
    Invariance { total: kl + q, kl: kl_v, q: q_v }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::acer::losses_tests::vals;

    /// f32 math on three-element rows: each value and gradient is a handful of operations on
    /// numbers of order 1, so its rounding error is a few ulps (~1e-7); 1e-5 relative leaves a
    /// wide margin without hiding a wrong formula (the smallest figure checked is 1/12).
    fn close(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= 1e-5 * w.abs().max(1e-3), "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn value_and_gradients_by_hand() {
        // Clean policy (1/2, 1/4, 1/4), transformed policy uniform.
        let clean_logits = Tensor::from_slice(&[2f32.ln(), 0.0, 0.0]).view([1, 3]).set_requires_grad(true);
        let aug_logits = Tensor::from_slice(&[0.0f32, 0.0, 0.0]).view([1, 3]).set_requires_grad(true);
        let clean_q = Tensor::from_slice(&[1.0f32, 2.0, 3.0]).view([1, 3]).set_requires_grad(true);
        let aug_q = Tensor::from_slice(&[1.5f32, 2.0, 2.0]).view([1, 3]).set_requires_grad(true);
        let r = invariance(&clean_logits, &clean_q, &aug_logits, &aug_q);
        // KL = 1/2 ln(3/2) + 2 · 1/4 ln(3/4) = 1/2 ln(9/8).
        let kl = 0.5 * (9.0f64 / 8.0).ln();
        // Squared differences 0.25, 0, 1 over three actions.
        let q = 1.25 / 3.0;
        close(&[r.kl, r.q, r.total.double_value(&[])], &[kl, q, kl + q]);
        r.total.backward();
        // ∂KL/∂aug_logits = softmax(aug) − p = (1/3 − 1/2, 1/3 − 1/4, 1/3 − 1/4).
        close(&vals(&aug_logits.grad()), &[-1.0 / 6.0, 1.0 / 12.0, 1.0 / 12.0]);
        // ∂/∂aug_q = 2 (aug_q − clean_q) / 3.
        close(&vals(&aug_q.grad()), &[1.0 / 3.0, 0.0, -2.0 / 3.0]);
        // The clean side is the target: no gradient reaches it.
        for t in [&clean_logits, &clean_q] {
            let g = t.grad();
            assert!(!g.defined() || vals(&g).iter().all(|&x| x == 0.0), "the clean side gets no gradient");
        }
    }

    #[test]
    fn equal_views_cost_nothing_and_the_mean_runs_over_samples() {
        let l = Tensor::from_slice(&[0.3f32, -1.0, 2.0, 0.0, 0.5, 0.5]).view([2, 3]);
        let q = Tensor::from_slice(&[1.0f32, 0.0, -1.0, 4.0, 4.0, 4.0]).view([2, 3]);
        let r = invariance(&l, &q, &l, &q);
        assert!(r.kl.abs() < 1e-7 && r.q == 0.0, "{} {}", r.kl, r.q);
        // Doubling one sample's Q gap: (0 + 0 + 0 + 1 + 1 + 1) / 6.
        let r = invariance(&l, &q, &l, &(&q + Tensor::from_slice(&[0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0]).view([2, 3])));
        close(&[r.q], &[0.5]);
    }
}
