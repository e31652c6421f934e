//! Exploration policies. Each returns the action and the exact behaviour distribution μ(·|s)
//! it was drawn from, which the learner's importance weights need.

use std::collections::VecDeque;

use rand::Rng;

use crate::config::{Exploration, ExplorationConfig};
use crate::map::NUM_ACTIONS;

pub type Probs = [f32; NUM_ACTIONS];

/// An action and the distribution it was sampled from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Behaviour {
    pub action: usize,
    pub mu: Probs,
}

/// Index of the largest probability (the first on ties).
pub fn argmax(p: &Probs) -> usize {
    let mut best = 0;
    for i in 1..NUM_ACTIONS {
        if p[i] > p[best] {
            best = i;
        }
    }
    best
}

/// Samples an index from `p` (which sums to 1 up to rounding).
pub fn sample(p: &Probs, rng: &mut impl Rng) -> usize {
    let u: f32 = rng.random::<f32>() * p.iter().sum::<f32>();
    let mut acc = 0.0;
    for (i, &x) in p.iter().enumerate() {
        acc += x;
        if u < acc {
            return i;
        }
    }
    // Rounding can leave u just past the last bucket; give it to the last non-zero action.
    p.iter().rposition(|&x| x > 0.0).unwrap_or(NUM_ACTIONS - 1)
}

/// μ = ε/N + (1−ε)·q for a mixture of the uniform distribution and q.
fn mix(eps: f32, q: &Probs) -> Probs {
    let mut mu = [0.0; NUM_ACTIONS];
    for i in 0..NUM_ACTIONS {
        mu[i] = eps / NUM_ACTIONS as f32 + (1.0 - eps) * q[i];
    }
    mu
}

/// With probability ε a uniform action, else argmax π.
pub fn epsilon_greedy(pi: &Probs, eps: f32, rng: &mut impl Rng) -> Behaviour {
    let greedy = argmax(pi);
    let mut onehot = [0.0; NUM_ACTIONS];
    onehot[greedy] = 1.0;
    let action = if rng.random::<f32>() < eps { rng.random_range(0..NUM_ACTIONS) } else { greedy };
    Behaviour { action, mu: mix(eps, &onehot) }
}

/// A sample of π.
pub fn categorical(pi: &Probs, rng: &mut impl Rng) -> Behaviour {
    Behaviour { action: sample(pi, rng), mu: *pi }
}

/// The paper's ε-categorical (Algorithm 1): with probability ε a uniform action, else a sample
/// of π — the actor's own distribution, where the paper's Eq. 8 writes Q(s,a)/ΣQ.
pub fn epsilon_categorical(pi: &Probs, eps: f32, rng: &mut impl Rng) -> Behaviour {
    let action = if rng.random::<f32>() < eps { rng.random_range(0..NUM_ACTIONS) } else { sample(pi, rng) };
    Behaviour { action, mu: mix(eps, pi) }
}

/// The configured exploration, with ε-greedy's linear decay over training episodes and the
/// adaptive ε's window of recent outcomes.
#[derive(Clone, Debug)]
pub struct ExplorationPolicy {
    cfg: ExplorationConfig,
    /// Outcomes of this actor's last `adaptive_window` training episodes, oldest first.
    recent: VecDeque<bool>,
    successes: usize,
}

impl ExplorationPolicy {
    pub fn new(cfg: ExplorationConfig) -> Self {
        ExplorationPolicy { cfg, recent: VecDeque::new(), successes: 0 }
    }

    /// Notes a finished training episode (the adaptive ε follows these).
    pub fn record_episode(&mut self, success: bool) {
        self.recent.push_back(success);
        self.successes += success as usize;
        if self.recent.len() > self.cfg.adaptive_window.max(1) as usize {
            self.successes -= self.recent.pop_front().expect("longer than the window") as usize;
        }
    }

    /// Writes the window of recent outcomes (all the state the policy has).
    pub fn save_state(&self, w: &mut crate::snapshot::Writer) {
        w.u64(self.recent.len() as u64);
        for &s in &self.recent {
            w.bool(s);
        }
    }

    /// Restores what [`save_state`](Self::save_state) wrote.
    pub fn load_state(&mut self, r: &mut crate::snapshot::Reader) -> Result<(), crate::snapshot::SnapshotError> {
        let n = r.len("exploration window")?;
        let recent = (0..n).map(|_| r.bool("exploration outcome")).collect::<Result<VecDeque<bool>, _>>()?;
        self.successes = recent.iter().filter(|&&s| s).count();
        self.recent = recent;
        Ok(())
    }

    /// Success rate of the recorded window; 0 before any episode.
    pub fn recent_success(&self) -> f64 {
        if self.recent.is_empty() {
            0.0
        } else {
            self.successes as f64 / self.recent.len() as f64
        }
    }

    /// ε after `episodes` training episodes (the kind's own ε; 0 for categorical).
    pub fn epsilon(&self, episodes: u64) -> f32 {
        let c = &self.cfg;
        match c.exploration {
            Exploration::EpsilonGreedy => {
                let frac = if c.eps_decay_episodes == 0 { 1.0 } else { (episodes as f64 / c.eps_decay_episodes as f64).min(1.0) };
                (c.eps_start + (c.eps_end - c.eps_start) * frac) as f32
            }
            Exploration::Categorical => 0.0,
            Exploration::EpsilonCategorical => c.epsilon as f32,
            Exploration::Adaptive => adaptive_epsilon(c.adaptive_eps_min, c.adaptive_eps_max, self.recent_success()) as f32,
        }
    }

    pub fn act(&self, pi: &Probs, episodes: u64, rng: &mut impl Rng) -> Behaviour {
        let eps = self.epsilon(episodes);
        match self.cfg.exploration {
            Exploration::EpsilonGreedy => epsilon_greedy(pi, eps, rng),
            Exploration::Categorical => categorical(pi, rng),
            Exploration::EpsilonCategorical | Exploration::Adaptive => epsilon_categorical(pi, eps, rng),
        }
    }
}

/// The adaptive rule: ε falls linearly from `max` (no success) to `min` (every episode a
/// success) with the recent success rate, so exploration stays high until the policy works and
/// comes back when it stops working (new goals, new conditions).
pub fn adaptive_epsilon(min: f64, max: f64, success_rate: f64) -> f64 {
    min + (max - min) * (1.0 - success_rate.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::config::Config;

    /// Draws n actions and checks each frequency against μ within 4 standard deviations.
    fn check_frequencies(f: impl Fn(&mut ChaCha8Rng) -> Behaviour) {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 40_000;
        let mu = f(&mut rng).mu;
        let mut counts = [0usize; NUM_ACTIONS];
        for _ in 0..n {
            let b = f(&mut rng);
            assert_eq!(b.mu, mu);
            counts[b.action] += 1;
        }
        for i in 0..NUM_ACTIONS {
            let p = mu[i] as f64;
            let freq = counts[i] as f64 / n as f64;
            let sd = (p * (1.0 - p) / n as f64).sqrt();
            assert!((freq - p).abs() <= 4.0 * sd + 1e-9, "action {i}: frequency {freq}, mu {p}");
        }
        assert!((mu.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    const PI: Probs = [0.2, 0.7, 0.1];

    #[test]
    fn behaviour_distributions_match_empirical_frequencies() {
        check_frequencies(|r| epsilon_greedy(&PI, 0.3, r));
        check_frequencies(|r| categorical(&PI, r));
        check_frequencies(|r| epsilon_categorical(&PI, 0.3, r));
    }

    #[test]
    fn mixtures_are_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let b = epsilon_greedy(&PI, 0.3, &mut rng);
        assert_eq!(b.mu, [0.1, 0.1 + 0.7, 0.1]);
        let b = epsilon_categorical(&PI, 0.3, &mut rng);
        let want = [0.1 + 0.7 * 0.2, 0.1 + 0.7 * 0.7, 0.1 + 0.7 * 0.1];
        for (m, w) in b.mu.iter().zip(want) {
            assert!((m - w).abs() < 1e-6);
        }
        assert_eq!(argmax(&[0.3, 0.3, 0.3]), 0);
        assert_eq!(sample(&[0.0, 0.0, 1.0], &mut rng), 2);
    }

    #[test]
    fn epsilon_greedy_decays_linearly() {
        let mut cfg = Config::default_config().exploration;
        cfg.exploration = Exploration::EpsilonGreedy;
        cfg.eps_start = 1.0;
        cfg.eps_end = 0.1;
        cfg.eps_decay_episodes = 100;
        let p = ExplorationPolicy::new(cfg);
        assert_eq!(p.epsilon(0), 1.0);
        assert!((p.epsilon(50) - 0.55).abs() < 1e-6);
        assert!((p.epsilon(100) - 0.1).abs() < 1e-6);
        assert!((p.epsilon(10_000) - 0.1).abs() < 1e-6);
    }

    #[test]
    fn adaptive_epsilon_follows_the_recent_success_rate() {
        assert!((adaptive_epsilon(0.02, 0.5, 0.0) - 0.5).abs() < 1e-12);
        assert!((adaptive_epsilon(0.02, 0.5, 1.0) - 0.02).abs() < 1e-12);
        assert!((adaptive_epsilon(0.02, 0.5, 0.25) - (0.02 + 0.48 * 0.75)).abs() < 1e-12);
        assert!((adaptive_epsilon(0.1, 0.3, 7.0) - 0.1).abs() < 1e-12, "rates are clamped");

        let mut c = Config::default_config().exploration;
        c.exploration = Exploration::Adaptive;
        c.adaptive_window = 4;
        let mut p = ExplorationPolicy::new(c);
        assert!((p.epsilon(0) - 0.5).abs() < 1e-6, "no episode yet: the max");
        for s in [true, true, false, true] {
            p.record_episode(s);
        }
        assert!((p.recent_success() - 0.75).abs() < 1e-12);
        assert!((p.epsilon(0) as f64 - (0.02 + 0.48 * 0.25)).abs() < 1e-6);
        // Two failures push the two oldest successes out of the window of 4: 1 of 4 left.
        p.record_episode(false);
        p.record_episode(false);
        assert!((p.recent_success() - 0.25).abs() < 1e-12, "{}", p.recent_success());
        // The behaviour is ε-categorical with that ε.
        let pi = [0.7, 0.2, 0.1];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let eps = p.epsilon(0);
        assert_eq!(p.act(&pi, 0, &mut rng).mu, mix(eps, &pi));
    }
}
