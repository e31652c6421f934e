//! The trainer's own state in a checkpoint (`trainer.bin`): its random stream (replay draws),
//! the sums of the metrics row in progress, the lag statistics and the per-actor tallies, so
//! that a resumed run's rows and draws are those the run would have had uninterrupted.

use navrl::snapshot::{Reader, SnapshotError, Writer};

use super::{ActorStats, Trainer};

/// The tag and layout version of `trainer.bin`.
pub const TAG: &[u8; 8] = b"NAVRLTRN";
pub const VERSION: u32 = 1;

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
        w.bytes
    }

    /// Restores what [`state_bytes`](Self::state_bytes) wrote.
    pub(super) fn load_state(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::open(bytes, TAG, VERSION)?;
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
        r.finish()
    }
}
