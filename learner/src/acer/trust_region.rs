//! ACER's efficient trust region: per sample, the policy-statistics gradient g is projected so
//! that its first-order change of KL(π_avg ‖ π) stays within δ.

use tch::{Kind, Tensor};

/// z = g − max(0, (kᵀg − δ)/‖k‖²)·k, row by row. `g`, `k`: `[N, A]`.
pub fn project(g: &Tensor, k: &Tensor, delta: f64) -> Tensor {
    let kg = (k * g).sum_dim_intlist(-1, true, Kind::Float);
    let kk = (k * k).sum_dim_intlist(-1, true, Kind::Float).clamp_min(1e-12);
    let scale = ((kg - delta) / kk).clamp_min(0.0);
    g - scale * k
}

/// ∂KL(π_avg ‖ π)/∂π = −π_avg/π, with the probabilities as the statistics.
pub fn kl_grad_probs(probs: &Tensor, avg_probs: &Tensor) -> Tensor {
    -(avg_probs / probs.clamp_min(1e-8))
}

/// Mean KL(π_avg ‖ π) over rows.
pub fn kl(avg_probs: &Tensor, log_probs: &Tensor) -> Tensor {
    (avg_probs * (avg_probs.clamp_min(1e-12).log() - log_probs)).sum_dim_intlist(-1, false, Kind::Float).mean(Kind::Float)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(x: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(x.flatten(0, -1)).unwrap()
    }

    #[test]
    fn inactive_constraint_leaves_g_alone_and_active_one_projects() {
        // Row 0: k·g = 1·0.5 = 0.5 ≤ δ = 1 → unchanged.
        // Row 1: g = (3, 1), k = (1, 1): k·g = 4, ‖k‖² = 2, scale = (4 − 1)/2 = 1.5 → z = (1.5, −0.5),
        //        and then k·z = 1 = δ exactly.
        let g = Tensor::from_slice(&[0.5f32, 2.0, 3.0, 1.0]).view([2, 2]);
        let k = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 1.0]).view([2, 2]);
        let z = project(&g, &k, 1.0);
        assert_eq!(vals(&z), vec![0.5, 2.0, 1.5, -0.5]);
        let kz = vals(&(&k * &z).sum_dim_intlist(-1, false, Kind::Float));
        assert!((kz[1] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn zero_k_means_no_projection() {
        let g = Tensor::from_slice(&[5.0f32, -5.0]).view([1, 2]);
        let z = project(&g, &Tensor::zeros([1, 2], (Kind::Float, tch::Device::Cpu)), 1.0);
        assert_eq!(vals(&z), vec![5.0, -5.0]);
    }

    #[test]
    fn kl_gradient_matches_autograd() {
        let probs = Tensor::from_slice(&[0.3f32, 0.1, 0.6]).view([1, 3]).set_requires_grad(true);
        let avg = Tensor::from_slice(&[0.5f32, 0.2, 0.3]).view([1, 3]);
        kl(&avg, &probs.log()).backward();
        let analytic = kl_grad_probs(&probs, &avg);
        for (a, b) in vals(&probs.grad()).iter().zip(vals(&analytic)) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}
