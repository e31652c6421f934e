//! One ACER update on a batch of trajectories: forward pass over the distinct views, Retrace
//! targets, the losses, backward, clipping, the optimiser step and the average-network update.

use tch::{Device, Kind, Tensor};

use navrl::config::{Config, LearnerConfig};
use navrl::model::batch::ViewBatchBuilder;
use navrl::model::{weights, Model};
use navrl::viewstore::ViewStore;

use super::losses::{acer_loss, LossInputs, LossSettings};
use super::retrace::retrace;
use crate::optim::Optim;
use crate::replay::ReplayTrajectory;

/// Why training cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum AcerError {
    /// Too many updates in a row had a NaN or Inf loss or gradient.
    #[error("{count} updates in a row had a NaN or infinite loss or gradient (learner.max_nonfinite_updates = {limit}); lower learner.lr or check the rewards")]
    NonFinite { count: u32, limit: u32 },
}

/// What one update did, for metrics.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateStats {
    pub skipped: bool,
    pub samples: usize,
    pub distinct_views: usize,
    pub loss_total: f64,
    pub loss_policy: f64,
    pub loss_bias: f64,
    pub loss_value: f64,
    pub entropy: f64,
    pub kl_avg: f64,
    pub projected: f64,
    pub grad_norm: f64,
}

pub struct Acer {
    cfg: LearnerConfig,
    pub model: Model,
    /// The average policy network (trust region only).
    pub avg: Option<Model>,
    pub optim: Optim,
    device: Device,
    dedup: bool,
    /// Incremented on every applied update; actors report the version they acted with.
    pub version: u64,
    pub nonfinite_total: u64,
    nonfinite_streak: u32,
}

impl Acer {
    pub fn new(cfg: &Config, device: Device) -> Acer {
        let (h, w) = (cfg.env.image_height, cfg.env.image_width);
        let model = Model::new(&cfg.model, h, w, device);
        let avg = cfg.learner.trust_region.then(|| {
            let mut m = Model::new(&cfg.model, h, w, device);
            m.vs.copy(&model.vs).expect("same architecture");
            m.vs.freeze();
            m
        });
        let optim = Optim::new(&model.vs, &cfg.learner);
        Acer { cfg: cfg.learner.clone(), model, avg, optim, device, dedup: cfg.learner.dedup_views, version: 0, nonfinite_total: 0, nonfinite_streak: 0 }
    }

    /// Skipped updates in a row so far (a checkpoint carries it on).
    pub fn nonfinite_streak(&self) -> u32 {
        self.nonfinite_streak
    }

    pub fn set_nonfinite_streak(&mut self, n: u32) {
        self.nonfinite_streak = n;
    }

    /// One update on `batch`, whose view ids refer to `store`.
    pub fn update(&mut self, batch: &[&ReplayTrajectory], store: &ViewStore) -> Result<UpdateStats, AcerError> {
        let batch_span = tracing::info_span!(target: navrl::profile::TARGET, "batch").entered();
        let mut b = ViewBatchBuilder::new(store.shape(), self.dedup);
        let mut actions = Vec::new();
        let mut mu = Vec::new();
        for t in batch {
            for (i, s) in t.steps.iter().enumerate() {
                b.push_pooled(t.states[i] as u64, store.pooled(t.states[i]), t.goal as u64, store.pooled(t.goal));
                actions.push(s.action as i64);
                mu.extend_from_slice(&s.mu);
            }
        }
        let n = actions.len();
        // Bootstrap rows after the step rows, one per trajectory that was cut before its end.
        for t in batch.iter().filter(|t| t.bootstrap) {
            let last = *t.states.last().expect("states has len + 1 entries");
            b.push_pooled(last as u64, store.pooled(last), t.goal as u64, store.pooled(t.goal));
        }
        let vb = b.build(self.device);
        drop(batch_span);
        let distinct_views = (vb.state_views.size()[0] + vb.goal_views.size()[0]) as usize;
        let out = navrl::stage!("forward", self.model.net.forward(&vb));
        let n_i = n as i64;
        let logits = out.logits.narrow(0, 0, n_i);
        let q = out.q.narrow(0, 0, n_i);
        let actions_t = Tensor::from_slice(&actions).to_device(self.device);
        let mu_t = Tensor::from_slice(&mu).view([n_i, 3]).to_device(self.device);

        // Retrace on the CPU from detached values: a short backward loop per trajectory.
        let q_ret = navrl::stage!("retrace", tch::no_grad(|| {
            let f = out.logits.softmax(-1, Kind::Float);
            let v_all = (&f * &out.q).sum_dim_intlist(-1, false, Kind::Float);
            let f_steps = f.narrow(0, 0, n_i);
            let rho_a = (f_steps.gather(-1, &actions_t.unsqueeze(-1), false).squeeze_dim(-1) / mu_t.gather(-1, &actions_t.unsqueeze(-1), false).squeeze_dim(-1).clamp_min(1e-8)).clamp_max(1.0);
            let q_a = q.gather(-1, &actions_t.unsqueeze(-1), false).squeeze_dim(-1);
            let cpu = |t: &Tensor| Vec::<f32>::try_from(t.to_device(Device::Cpu).to_kind(Kind::Float)).expect("f32");
            let (v_all, rho_a, q_a) = (cpu(&v_all), cpu(&rho_a), cpu(&q_a));
            let mut targets = Vec::with_capacity(n);
            let (mut start, mut boot_row) = (0usize, n);
            for t in batch {
                let k = t.steps.len();
                let r = start..start + k;
                let rewards: Vec<f32> = t.steps.iter().map(|s| s.reward * self.cfg.reward_scale as f32).collect();
                let done: Vec<bool> = t.steps.iter().map(|s| s.terminated != 0).collect();
                let bootstrap = if t.bootstrap {
                    boot_row += 1;
                    v_all[boot_row - 1]
                } else {
                    0.0
                };
                targets.extend(retrace(&rewards, &done, &q_a[r.clone()], &v_all[r.clone()], &rho_a[r], bootstrap, self.cfg.gamma as f32));
                start += k;
            }
            Tensor::from_slice(&targets).to_device(self.device)
        }));

        let avg_probs = navrl::stage!("avg_forward", self.avg.as_ref().map(|a| tch::no_grad(|| a.net.forward(&vb).logits.narrow(0, 0, n_i).softmax(-1, Kind::Float))));
        let settings = LossSettings {
            truncation_c: self.cfg.truncation_c,
            q_coef: self.cfg.q_coef,
            ent_coef: self.cfg.ent_coef,
            trust_region_delta: self.cfg.trust_region.then_some(self.cfg.trust_region_delta),
        };
        let inputs = LossInputs { logits: &logits, q: &q, actions: &actions_t, mu: &mu_t, q_ret: &q_ret, avg_probs: avg_probs.as_ref() };
        let loss = navrl::stage!("loss", acer_loss(&inputs, &settings));
        let total = loss.total.double_value(&[]);
        let mut stats = UpdateStats {
            samples: n,
            distinct_views,
            loss_total: total,
            loss_policy: loss.policy,
            loss_bias: loss.bias_correction,
            loss_value: loss.value,
            entropy: loss.entropy,
            kl_avg: loss.kl.unwrap_or(0.0),
            projected: loss.projected.unwrap_or(0.0),
            ..Default::default()
        };
        let step = if total.is_finite() {
            // Fresh gradients, not accumulated into the variables: see `Optim::step_grads`.
            let mut grads = navrl::stage!("backward", Tensor::run_backward(&[&loss.total], &self.optim.variables(), false, false));
            navrl::stage!("optimizer", self.optim.step_grads(self.cfg.max_grad_norm, &mut grads).ok())
        } else {
            None
        };
        match step {
            Some(norm) => {
                stats.grad_norm = norm;
                self.nonfinite_streak = 0;
                if let Some(a) = &self.avg {
                    navrl::stage!("avg_update", weights::ema_update(&a.vs, &self.model.vs, self.cfg.avg_alpha));
                }
                self.version += 1;
            }
            None => {
                stats.skipped = true;
                self.nonfinite_total += 1;
                self.nonfinite_streak += 1;
                tracing::warn!(streak = self.nonfinite_streak, "skipped an update with a non-finite loss or gradient");
                if self.nonfinite_streak >= self.cfg.max_nonfinite_updates {
                    return Err(AcerError::NonFinite { count: self.nonfinite_streak, limit: self.cfg.max_nonfinite_updates });
                }
            }
        }
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::Replay;
    use navrl::trajectory::{EpisodeEnd, StepRecord, Trajectory, TrajectoryMeta};

    fn tiny_config() -> Config {
        let mut c = Config::default_config();
        (c.env.image_height, c.env.image_width) = (16, 24);
        c.model.downsample = 1;
        c.model.conv_channels = vec![4];
        c.model.conv_kernels = vec![4];
        c.model.conv_strides = vec![2];
        c.model.embedding_size = 8;
        c.model.hidden_size = 8;
        c
    }

    fn trajectory(seed: u8) -> Trajectory {
        let steps = vec![
            StepRecord { mu: [0.2, 0.5, 0.3], reward: -0.01, action: 1, terminated: 0, _pad: [0; 2] },
            StepRecord { mu: [0.4, 0.4, 0.2], reward: 9.99, action: 0, terminated: 1, _pad: [0; 2] },
        ];
        let views = (0..4 * 16 * 24).map(|i| (i as u8).wrapping_mul(seed).wrapping_add(seed)).collect();
        Trajectory { meta: TrajectoryMeta { episode: EpisodeEnd::default(), ..Default::default() }, steps, views, view_len: 16 * 24 }
    }

    #[test]
    fn an_update_moves_the_weights_and_the_average_network_follows_them() {
        tch::manual_seed(0);
        let cfg = tiny_config();
        let mut acer = Acer::new(&cfg, Device::Cpu);
        let mut replay = Replay::new(8, acer.model.net.input_shape());
        replay.insert(&trajectory(3)).unwrap();
        replay.insert(&trajectory(7)).unwrap();
        let before = weights::to_flat(&acer.model.vs);
        let avg = acer.avg.as_ref().expect("trust region is on by default");
        assert_eq!(weights::to_flat(&avg.vs), before, "the average starts as a copy");
        let stats = acer.update(&replay.newest(2), &replay.store).unwrap();
        assert!(!stats.skipped && stats.samples == 4 && acer.version == 1);
        let after = weights::to_flat(&acer.model.vs);
        let avg_after = weights::to_flat(&acer.avg.as_ref().unwrap().vs);
        assert_ne!(after, before, "the optimiser stepped");
        // θ_avg = α·θ_old + (1 − α)·θ_new, value by value.
        let a = cfg.learner.avg_alpha as f32;
        for ((o, n), m) in before.iter().zip(&after).zip(&avg_after) {
            assert!((a * o + (1.0 - a) * n - m).abs() < 1e-6);
        }
        assert!(avg_after.iter().zip(&before).any(|(m, o)| m != o), "the average network moved");
    }
}
