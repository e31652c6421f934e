//! The trainer's own state in a checkpoint (`trainer.bin`): its random stream (replay draws),
//! the sums of the metrics row in progress, the lag statistics and the per-actor tallies, so
//! that a resumed run's rows and draws are those the run would have had uninterrupted; and the
//! refusal counts of `summary.json`, so a resumed run reports every refusal of the whole run.

use navrl::protocol::validate::Refusal;
use navrl::snapshot::{Reader, SnapshotError, Writer};

use super::{ActorStats, Trainer};

/// The tag and layout version of `trainer.bin`.
pub const TAG: &[u8; 8] = b"NAVRLTRN";
/// Version 2 added the refusal counts; version 1 files still load (with none).
pub const VERSION: u32 = 2;

impl Trainer {
    /// The trainer's state as `trainer.bin` holds it.
    pub(super) fn state_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(TAG, VERSION);
        w.rng(&self.rng);
        w.u64(self.pending as u64);
        let a = &self.accum;
        for x in [a.n, a.policy, a.bias, a.value, a.entropy, a.kl, a.grad_norm, a.projected, a.drac.0, a.drac.1, a.same_place.0, a.same_place.1] {
            w.f64(x);
        }
        w.u64(self.train_returns.len() as u64);
        for (&r, &s) in self.train_returns.iter().zip(&self.train_successes) {
            w.f32(r);
            w.bool(s);
        }
        for x in [self.lag_sum, self.lag_n, self.lag_total.0, self.lag_total.1] {
            w.f64(x);
        }
        w.u64(self.lag_max);
        w.u64(self.lag_min);
        w.u64(self.last_row.0);
        w.f64(self.last_row.1);
        w.f64(self.best_eval_success);
        w.u64(self.transport.dropped);
        w.u64(self.transport.actor_restarts);
        w.u64(self.transport.unknown_views);
        w.u64(self.transport.stragglers);
        w.u64(self.actors.len() as u64);
        for (&id, s) in &self.actors {
            w.u32(id);
            w.u64(s.trajectories);
            w.u64(s.min_version);
            w.u64(s.max_version);
        }
        w.u64(self.after_end);
        w.u64(self.acer.nonfinite_total);
        w.u32(self.acer.nonfinite_streak());
        let by_actor = &self.refused.by_actor;
        w.u64(by_actor.values().map(|m| m.len() as u64).sum());
        for (&actor, reasons) in by_actor {
            for (&reason, &n) in reasons {
                w.u32(actor);
                w.str(reason);
                w.u64(n);
            }
        }
        w.bytes
    }

    /// Restores what [`state_bytes`](Self::state_bytes) wrote.
    pub(super) fn load_state(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let (mut r, version) = Reader::open_versions(bytes, TAG, 1..=VERSION)?;
        self.rng = r.rng("trainer random stream")?;
        self.pending = r.len("trajectories awaiting their on-policy update")?;
        let mut sums = [0.0; 12];
        for x in &mut sums {
            *x = r.f64("update statistics")?;
        }
        let [n, policy, bias, value, entropy, kl, grad_norm, projected, drac_sum, drac_n, place_sum, place_n] = sums;
        self.accum = super::Accum { n, policy, bias, value, entropy, kl, grad_norm, projected, drac: (drac_sum, drac_n), same_place: (place_sum, place_n) };
        let episodes = r.len("training episodes of the row")?;
        let (mut returns, mut successes) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
        for _ in 0..episodes {
            returns.push(r.f32("training episode return")?);
            successes.push(r.bool("training episode success")?);
        }
        (self.train_returns, self.train_successes) = (returns, successes);
        self.lag_sum = r.f64("policy lag sum")?;
        self.lag_n = r.f64("policy lag count")?;
        self.lag_total = (r.f64("run policy lag sum")?, r.f64("run policy lag count")?);
        self.lag_max = r.u64("policy lag max")?;
        self.lag_min = r.u64("policy lag min")?;
        self.last_row = (r.u64("updates at the last row")?, r.f64("wall seconds at the last row")?);
        self.best_eval_success = r.f64("best evaluation success")?;
        self.transport.dropped = r.u64("dropped trajectories")?;
        self.transport.actor_restarts = r.u64("actor restarts")?;
        self.transport.unknown_views = r.u64("unknown views")?;
        self.transport.stragglers = r.u64("stragglers")?;
        self.actors.clear();
        for _ in 0..r.len("actors")? {
            let id = r.u32("actor id")?;
            let s = ActorStats { trajectories: r.u64("actor trajectories")?, min_version: r.u64("actor min version")?, max_version: r.u64("actor max version")? };
            self.actors.insert(id, s);
        }
        self.after_end = r.u64("trajectories after the end")?;
        self.acer.nonfinite_total = r.u64("non-finite updates")?;
        self.acer.set_nonfinite_streak(r.u32("non-finite updates in a row")?);
        self.refused = Default::default();
        if version >= 2 {
            for _ in 0..r.len("refusal counts")? {
                let actor = r.u32("refused actor id")?;
                let name = r.str("refusal reason")?;
                let reason = Refusal::ALL.into_iter().find(|x| x.key() == name).ok_or_else(|| SnapshotError {
                    field: "refusal reason".into(),
                    reason: format!("expected one of {}, found {name:?}", Refusal::ALL.map(|x| x.key()).join(", ")),
                })?;
                let n = r.u64("refusals of one reason")?;
                let c = &mut self.refused;
                c.total += n;
                *c.by_reason.entry(reason.key()).or_default() += n;
                *c.by_actor.entry(actor).or_default().entry(reason.key()).or_default() += n;
            }
        }
        r.finish()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use navrl::config::Config;
    use navrl::protocol::validate::Refused;
    use navrl::env::World;

    use super::*;

    fn trainer(dir: &std::path::Path) -> Trainer {
        let mut c = Config::default_config();
        (c.env.image_height, c.env.image_width) = (16, 24);
        c.model.downsample = 1;
        (c.model.conv_channels, c.model.conv_kernels, c.model.conv_strides) = (vec![4], vec![4], vec![2]);
        (c.model.embedding_size, c.model.hidden_size) = (8, 8);
        let world = Arc::new(World::from_config(&c.world()).unwrap());
        Trainer::new(c, world, dir, false, tch::Device::Cpu).unwrap()
    }

    #[test]
    fn refusal_counts_and_tallies_come_back_from_trainer_bin() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = trainer(dir.path());
        for (actor_id, reason, n) in [(200, Refusal::Action, 3), (200, Refusal::Sequence, 2), (7, Refusal::Layout, 1)] {
            for _ in 0..n {
                t.refused.add(Refused { actor_id, reason });
            }
        }
        t.transport.stragglers = 4;
        t.after_end = 9;
        let bytes = t.state_bytes();
        let mut back = trainer(dir.path());
        back.load_state(&bytes).unwrap();
        assert_eq!((back.refused.total, back.refused.by_reason.clone(), back.refused.by_actor.clone()), (t.refused.total, t.refused.by_reason.clone(), t.refused.by_actor.clone()));
        assert_eq!((back.transport.stragglers, back.after_end), (4, 9));
        assert_eq!(back.state_bytes(), bytes, "a loaded state writes the same bytes");
    }

    #[test]
    fn a_version_1_file_loads_with_no_refusals_and_a_bad_reason_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let t = trainer(dir.path());
        let v2 = t.state_bytes();
        // Version 1 is version 2 without the trailing refusal list (an empty one: 8 bytes).
        let mut v1 = v2[..v2.len() - 8].to_vec();
        v1[8..12].copy_from_slice(&1u32.to_le_bytes());
        let mut back = trainer(dir.path());
        back.refused.add(Refused { actor_id: 1, reason: Refusal::Action });
        back.load_state(&v1).unwrap();
        assert_eq!(back.refused.total, 0);

        let mut w = Writer::new(TAG, VERSION);
        w.u64(1);
        w.u32(3);
        w.str("no_such_rule");
        w.u64(1);
        let mut bad = v2[..v2.len() - 8].to_vec();
        bad.extend_from_slice(&w.bytes[12..]);
        let e = back.load_state(&bad).unwrap_err().to_string();
        assert!(e.contains("refusal reason") && e.contains("no_such_rule"), "{e}");
    }
}
