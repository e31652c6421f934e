//! Retrace targets (Munos et al. 2016) as ACER computes them, backwards over one trajectory,
//! with no gradient: plain numbers in, plain numbers out.

/// Q_ret for every step of one trajectory.
///
/// `bootstrap` is V(x_k) of the state after the last step, and is ignored when the last step
/// is terminal (`done`): Q_ret starts at 0 there. For t = k−1 … 0:
/// Q_ret ← r_t + γ(1−d_t)Q_ret (the target of step t), then Q_ret ← ρ̄_t(Q_ret − Q(x_t,a_t)) + V(x_t).
pub fn retrace(rewards: &[f32], done: &[bool], q_taken: &[f32], values: &[f32], rho_bar: &[f32], bootstrap: f32, gamma: f32) -> Vec<f32> {
    let k = rewards.len();
    assert!(done.len() == k && q_taken.len() == k && values.len() == k && rho_bar.len() == k, "retrace needs equal lengths");
    let mut out = vec![0.0; k];
    let mut q_ret = if done.last().copied().unwrap_or(false) { 0.0 } else { bootstrap };
    for t in (0..k).rev() {
        q_ret = rewards[t] + gamma * if done[t] { 0.0 } else { q_ret };
        out[t] = q_ret;
        q_ret = rho_bar[t] * (q_ret - q_taken[t]) + values[t];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terminal_trajectory_worked_by_hand() {
        // Three steps, the last terminal (bootstrap 100 must be ignored), γ = 0.9.
        // t=2: Q_ret = 10                              → target 10
        //      Q_ret = 0.5·(10 − 4) + 3 = 6
        // t=1: Q_ret = −1 + 0.9·6 = 4.4                → target 4.4
        //      Q_ret = 1.0·(4.4 − 2) + 1 = 3.4
        // t=0: Q_ret = 0.5 + 0.9·3.4 = 3.56            → target 3.56
        let t = retrace(&[0.5, -1.0, 10.0], &[false, false, true], &[1.0, 2.0, 4.0], &[0.0, 1.0, 3.0], &[0.2, 1.0, 0.5], 100.0, 0.9);
        let want = [3.56, 4.4, 10.0];
        for (a, b) in t.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{t:?}");
        }
    }

    #[test]
    fn cut_trajectory_bootstraps() {
        // Two steps, not terminal, bootstrap V = 2, γ = 0.5, ρ̄ = 1 (on-policy).
        // t=1: 1 + 0.5·2 = 2                → target 2; Q_ret = (2 − 1.5) + 0.7 = 1.2
        // t=0: −0.5 + 0.5·1.2 = 0.1         → target 0.1
        let t = retrace(&[-0.5, 1.0], &[false, false], &[0.3, 1.5], &[0.2, 0.7], &[1.0, 1.0], 2.0, 0.5);
        assert!((t[0] - 0.1).abs() < 1e-6 && (t[1] - 2.0).abs() < 1e-6, "{t:?}");
    }

    #[test]
    fn zero_trace_cuts_to_the_value() {
        // ρ̄ = 0 at step 1: step 0's target only sees V(x_1), not what came after.
        let t = retrace(&[0.0, 5.0], &[false, true], &[0.0, 9.0], &[0.0, 3.0], &[1.0, 0.0], 0.0, 1.0);
        assert_eq!(t, vec![3.0, 5.0]);
    }
}
