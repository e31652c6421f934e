//! One ACER update on a batch of trajectories: forward pass over the distinct views, Retrace
//! targets, the losses, backward, clipping, the optimiser step and the average-network update.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

use navrl::config::{AugmentConfig, Config, LearnerConfig};
use navrl::model::batch::{RowMap, ViewBatch, ViewBatchBuilder};
use navrl::model::{weights, Model, NodeInputs};
use navrl::render::RenderSettings;
use navrl::viewstore::ViewStore;

use super::augment::{self, Strengths, Transform};
use super::invariance::invariance;
use super::losses::{acer_loss, LossInputs, LossSettings};
use super::retrace::retrace;
use super::same_place::{info_nce, PlacePictures};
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
    /// The invariance regulariser before its weight; `None` with `augment.drac_weight = 0`.
    pub loss_drac: Option<f64>,
    /// The same-place objective before its weight; `None` with `augment.same_place_weight = 0`.
    pub loss_same_place: Option<f64>,
}

/// The same-place objective's pictures: which pairs it may draw and their network inputs.
pub struct Places {
    pub pictures: PlacePictures,
    /// The network inputs of the world's stored views (only training's are ever drawn).
    pub inputs: NodeInputs,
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
    augment: AugmentConfig,
    /// The camera the views were rendered with: where the haze finds each row's distance.
    render: RenderSettings,
    /// Seeds the draws of transforms and same-place pairs with the update count.
    seed: u64,
    /// Updates attempted, skipped ones included: each draws from a stream of its own.
    attempts: u64,
    places: Option<Places>,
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
        Acer {
            cfg: cfg.learner.clone(),
            model,
            avg,
            optim,
            device,
            dedup: cfg.learner.dedup_views,
            version: 0,
            nonfinite_total: 0,
            nonfinite_streak: 0,
            augment: cfg.augment.clone(),
            render: navrl::env::views::render_settings(&cfg.world()),
            seed: cfg.run.seed,
            attempts: 0,
            places: None,
        }
    }

    /// Starts the draws of transforms and same-place pairs at update `attempts` (a resume).
    pub fn draws_from(&mut self, attempts: u64) {
        self.attempts = attempts;
    }

    /// Gives the same-place objective its pictures (it is off without them).
    pub fn set_places(&mut self, places: Places) {
        self.places = Some(places);
    }

    /// The batch's network input: every step row, then a bootstrap row per cut trajectory.
    /// With `transforms`, each trajectory's views of a stream get that trajectory's transform
    /// (`augment`'s rule); its views are then kept apart from other trajectories' views of the
    /// same picture, which get transforms of their own.
    fn batch_input(&self, batch: &[&ReplayTrajectory], store: &ViewStore, transforms: Option<&mut ChaCha8Rng>) -> ViewBatch {
        let mut b = ViewBatchBuilder::new(store.shape(), self.dedup);
        let target = self.augment.apply_to;
        let (tag_state, tag_goal) = match transforms {
            Some(_) => (target.state(), target.goal()),
            None => (false, false),
        };
        // A trajectory's index in the key's high half keeps its transformed views apart.
        let key = |tag: bool, k: usize, id: u32| if tag { ((k as u64) << 32) | id as u64 } else { id as u64 };
        for (k, t) in batch.iter().enumerate() {
            for i in 0..t.steps.len() {
                b.push_pooled(key(tag_state, k, t.states[i]), store.pooled(t.states[i]), key(tag_goal, k, t.goal), store.pooled(t.goal));
            }
        }
        for (k, t) in batch.iter().enumerate().filter(|(_, t)| t.bootstrap) {
            let last = *t.states.last().expect("states has len + 1 entries");
            b.push_pooled(key(tag_state, k, last), store.pooled(last), key(tag_goal, k, t.goal), store.pooled(t.goal));
        }
        let Some(rng) = transforms else { return b.build(self.device) };
        let s = Strengths::of(&self.augment);
        // Drawn in trajectory order, state then goal, before any noise: the transforms do not
        // depend on how many distinct views the batch has.
        let drawn: Vec<(Transform, Transform)> = batch.iter().map(|_| (Transform::draw(&s, rng), Transform::draw(&s, rng))).collect();
        let shape = store.shape();
        let (h, w) = (shape.net_height(), shape.net_width());
        let distances = augment::row_distances(&self.render, shape);
        let mut state_noise = ChaCha8Rng::seed_from_u64(rand::Rng::random(rng));
        let mut goal_noise = ChaCha8Rng::seed_from_u64(rand::Rng::random(rng));
        let (mut state_scratch, mut goal_scratch) = (vec![0.0f32; shape.input_len()], vec![0.0f32; shape.input_len()]);
        let mut state_map = |key: u64, row: &mut [f32]| {
            state_scratch.copy_from_slice(row);
            drawn[(key >> 32) as usize].0.apply(h, w, &distances, &state_scratch, row, &mut state_noise);
        };
        let mut goal_map = |key: u64, row: &mut [f32]| {
            goal_scratch.copy_from_slice(row);
            drawn[(key >> 32) as usize].1.apply(h, w, &distances, &goal_scratch, row, &mut goal_noise);
        };
        b.build_mapped(self.device, tag_state.then_some(&mut state_map as RowMap), tag_goal.then_some(&mut goal_map as RowMap))
    }

    /// The same-place objective on `n` places drawn from `rng`, or `None` when it is off.
    fn same_place(&self, rng: &mut ChaCha8Rng) -> Option<Tensor> {
        let p = self.places.as_ref().filter(|_| self.augment.same_place_weight > 0.0)?;
        let pairs = p.pictures.draw(self.augment.same_place_nodes as usize, rng);
        let shape = p.inputs.shape();
        let rows: Vec<f32> = pairs.iter().flat_map(|&(a, _)| p.inputs.get(a).iter().copied()).chain(pairs.iter().flat_map(|&(_, b)| p.inputs.get(b).iter().copied())).collect();
        let views = Tensor::from_slice(&rows).view([2 * pairs.len() as i64, 1, shape.net_height() as i64, shape.net_width() as i64]).to_device(self.device);
        let z = self.model.net.goal_part(&views);
        let n = pairs.len() as i64;
        Some(info_nce(&z.narrow(0, 0, n), &z.narrow(0, n, n), self.augment.same_place_temperature))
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
        let mut actions = Vec::new();
        let mut mu = Vec::new();
        for t in batch {
            for s in &t.steps {
                actions.push(s.action as i64);
                mu.extend_from_slice(&s.mu);
            }
        }
        let n = actions.len();
        // One stream per update, from the run's seed: the same run draws the same transforms.
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15).wrapping_add(self.attempts));
        self.attempts += 1;
        let transforms = self.augment.transforms();
        let drac = self.augment.drac_weight > 0.0;
        let augmented = transforms.then(|| self.batch_input(batch, store, Some(&mut rng)));
        // DrAC: ACER's loss on the clean views, the transformed ones only in the regulariser;
        // without it, ACER's loss on the transformed views (RAD, DrQ).
        let clean = (!transforms || drac).then(|| self.batch_input(batch, store, None));
        let vb = clean.as_ref().or(augmented.as_ref()).expect("one of the two is built");
        drop(batch_span);
        let distinct_views = (vb.state_views.size()[0] + vb.goal_views.size()[0]) as usize;
        let out = navrl::stage!("forward", self.model.net.forward(vb));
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

        let avg_probs = navrl::stage!("avg_forward", self.avg.as_ref().map(|a| tch::no_grad(|| a.net.forward(vb).logits.narrow(0, 0, n_i).softmax(-1, Kind::Float))));
        let settings = LossSettings {
            truncation_c: self.cfg.truncation_c,
            q_coef: self.cfg.q_coef,
            ent_coef: self.cfg.ent_coef,
            trust_region_delta: self.cfg.trust_region.then_some(self.cfg.trust_region_delta),
        };
        let inputs = LossInputs { logits: &logits, q: &q, actions: &actions_t, mu: &mu_t, q_ret: &q_ret, avg_probs: avg_probs.as_ref() };
        let mut loss = navrl::stage!("loss", acer_loss(&inputs, &settings));
        let mut loss_drac = None;
        if let (true, Some(aug)) = (drac, augmented.as_ref()) {
            let out_aug = navrl::stage!("drac_forward", self.model.net.forward(aug));
            let g = invariance(&logits, &q, &out_aug.logits.narrow(0, 0, n_i), &out_aug.q.narrow(0, 0, n_i));
            loss_drac = Some(g.total.double_value(&[]));
            loss.total = &loss.total + g.total * self.augment.drac_weight;
        }
        let mut loss_same_place = None;
        if let Some(l) = navrl::stage!("same_place", self.same_place(&mut rng)) {
            loss_same_place = Some(l.double_value(&[]));
            loss.total = &loss.total + l * self.augment.same_place_weight;
        }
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
            loss_drac,
            loss_same_place,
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
        assert!(stats.loss_drac.is_none() && stats.loss_same_place.is_none(), "the levers are off by default");
    }

    fn rows(t: &Tensor) -> Vec<Vec<f32>> {
        let n = t.size()[0];
        (0..n).map(|i| Vec::<f32>::try_from(t.get(i).flatten(0, -1)).unwrap()).collect()
    }

    #[test]
    fn a_trajectory_shares_one_transform_and_another_draws_its_own() {
        let mut cfg = tiny_config();
        cfg.augment.shift_px = 3;
        let acer = Acer::new(&cfg, Device::Cpu);
        let mut replay = Replay::new(8, acer.model.net.input_shape());
        // The same views twice: without transforms the batch holds them once.
        replay.insert(&trajectory(5)).unwrap();
        replay.insert(&trajectory(5)).unwrap();
        let batch = replay.newest(2);
        let clean = acer.batch_input(&batch, &replay.store, None);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let aug = acer.batch_input(&batch, &replay.store, Some(&mut rng));
        let (c, a) = (rows(&clean.state_views), rows(&aug.state_views));
        assert_eq!(a.len(), 2 * c.len(), "each trajectory keeps its own transformed views");
        assert_eq!(rows(&aug.goal_views).len(), 2);
        let (h, w) = (16, 24);
        // Row order: trajectory 0's distinct views, then trajectory 1's.
        let mut offsets = Vec::new();
        for (k, mine) in a.chunks(c.len()).enumerate() {
            let fits = |dy: u32, dx: u32| {
                c.iter().zip(mine).all(|(x, y)| {
                    let mut out = vec![0.0; h * w];
                    super::super::augment::shift(h, w, 3, dy, dx, x, &mut out);
                    &out == y
                })
            };
            let found: Vec<(u32, u32)> = (0..=6).flat_map(|dy| (0..=6).map(move |dx| (dy, dx))).filter(|&(dy, dx)| fits(dy, dx)).collect();
            assert!(!found.is_empty(), "trajectory {k}: one shift explains all of its views");
            offsets.push(found);
        }
        // The drawn offsets are those of the update's stream, one per trajectory and stream.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = Strengths::of(&cfg.augment);
        let want: Vec<Transform> = (0..4).map(|_| Transform::draw(&s, &mut rng)).collect();
        assert!(offsets[0].contains(&(want[0].dy, want[0].dx)) && offsets[1].contains(&(want[2].dy, want[2].dx)), "{offsets:?} vs {want:?}");
        // The same stream, the same batch.
        let again = acer.batch_input(&batch, &replay.store, Some(&mut ChaCha8Rng::seed_from_u64(1)));
        assert_eq!(rows(&again.state_views), a);
        assert_eq!(rows(&again.goal_views), rows(&aug.goal_views));
    }

    #[test]
    fn with_apply_to_state_the_goal_views_stay_clean() {
        let mut cfg = tiny_config();
        cfg.augment.brightness = 0.3;
        cfg.augment.apply_to = navrl::config::AugmentTarget::State;
        let acer = Acer::new(&cfg, Device::Cpu);
        let mut replay = Replay::new(8, acer.model.net.input_shape());
        replay.insert(&trajectory(3)).unwrap();
        replay.insert(&trajectory(7)).unwrap();
        let batch = replay.newest(2);
        let clean = acer.batch_input(&batch, &replay.store, None);
        let aug = acer.batch_input(&batch, &replay.store, Some(&mut ChaCha8Rng::seed_from_u64(2)));
        assert_eq!(rows(&aug.goal_views), rows(&clean.goal_views));
        assert_ne!(rows(&aug.state_views), rows(&clean.state_views));
    }

    #[test]
    fn an_update_with_the_levers_on_reports_their_terms() {
        tch::manual_seed(0);
        let mut cfg = tiny_config();
        cfg.augment.shift_px = 2;
        cfg.augment.brightness = 0.1;
        cfg.augment.noise_std = 0.02;
        cfg.augment.drac_weight = 0.5;
        let mut acer = Acer::new(&cfg, Device::Cpu);
        let mut replay = Replay::new(8, acer.model.net.input_shape());
        replay.insert(&trajectory(3)).unwrap();
        replay.insert(&trajectory(7)).unwrap();
        let before = weights::to_flat(&acer.model.vs);
        let stats = acer.update(&replay.newest(2), &replay.store).unwrap();
        let drac = stats.loss_drac.expect("the regulariser ran");
        assert!(drac.is_finite() && drac > 0.0, "the transformed views move the outputs: {drac}");
        assert!(!stats.skipped && weights::to_flat(&acer.model.vs) != before);
        assert!(stats.loss_same_place.is_none(), "no pictures given");
    }
}
