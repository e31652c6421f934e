//! The single-process mode's actor in a checkpoint: every environment copy mid-episode, the
//! trajectories it is writing, the exploration's random stream and window, the sequence
//! number. Restored into an actor built from the same configuration, it acts on exactly as the
//! saved one would have.

use super::{fresh_input, Actor, OwnedBuffer};
use crate::snapshot::{Reader, SnapshotError, Writer};
use crate::trajectory::StepRecord;

impl Actor<OwnedBuffer> {
    /// Writes the actor's state. The weights are the learner's (the caller saves those), and
    /// the per-view parts are dropped: a resumed actor starts without them, and computing them
    /// again here too keeps both runs' batches of views, hence their floats, the same.
    pub fn save_state(&mut self, w: &mut Writer) {
        self.parts.clear();
        w.u32(self.settings.actor_id);
        w.u32(self.slots.len() as u32);
        w.u32(self.settings.rollout_len);
        w.u64(self.version);
        w.u64(self.seq);
        w.rng(&self.rng);
        self.policy.save_state(w);
        for s in &self.slots {
            s.env.save_state(w);
            w.u32(s.steps);
            w.f32(s.episode_return);
            w.bool(s.buffer.is_some());
            if let Some(b) = &s.buffer {
                w.u64(b.steps.len() as u64);
                for st in &b.steps {
                    for m in st.mu {
                        w.f32(m);
                    }
                    w.f32(st.reward);
                    w.u8(st.action);
                    w.u8(st.terminated);
                }
                w.bytes(&b.states);
                w.bytes(&b.goal);
            }
        }
    }

    /// Restores what [`save_state`](Self::save_state) wrote into an actor of the same
    /// configuration; a state of another (environment copies, rollout length, map, picture
    /// size) is refused naming the setting.
    pub fn load_state(&mut self, r: &mut Reader) -> Result<(), SnapshotError> {
        let check = |field: &str, got: u32, want: u32, key: &str| {
            if got == want {
                Ok(())
            } else {
                Err(Reader::mismatch(field, format!("saved with {got}, but {key} is {want}; resume with the run's own {key}")))
            }
        };
        check("actor id", r.u32("actor id")?, self.settings.actor_id, "the actor id")?;
        check("environment copies", r.u32("environment copies")?, self.slots.len() as u32, "actor.envs")?;
        check("rollout length", r.u32("rollout length")?, self.settings.rollout_len, "learner.rollout_len")?;
        self.version = r.u64("weights version")?;
        self.seq = r.u64("trajectory sequence number")?;
        self.rng = r.rng("exploration random stream")?;
        self.policy.load_state(r)?;
        let view_len = self.inputs.shape().input_len();
        for i in 0..self.slots.len() {
            let slot = &mut self.slots[i];
            slot.env.load_state(r)?;
            slot.steps = r.u32("trajectory steps")?;
            slot.episode_return = r.f32("episode return")?;
            slot.buffer = if r.bool("trajectory being written")? {
                let n = r.len("trajectory step records")?;
                let mut steps = Vec::with_capacity(n);
                for _ in 0..n {
                    let mu = [r.f32("step mu")?, r.f32("step mu")?, r.f32("step mu")?];
                    steps.push(StepRecord { mu, reward: r.f32("step reward")?, action: r.u8("step action")?, terminated: r.u8("step terminated")?, _pad: [0; 2] });
                }
                let states = r.bytes("trajectory views")?.to_vec();
                let goal = r.bytes("trajectory goal view")?.to_vec();
                if goal.len() != view_len || states.len() != (n + 1) * view_len {
                    return Err(Reader::mismatch(
                        "trajectory views",
                        format!("{} bytes of views for {n} steps, but this network's views have {view_len} bytes (another model.downsample or picture size?)", states.len()),
                    ));
                }
                Some(OwnedBuffer { steps, states, goal })
            } else {
                None
            };
            slot.obs = slot.env.current();
            slot.state_input = fresh_input(&self.inputs, &slot.obs.state, slot.obs.state_view());
            slot.goal_input = fresh_input(&self.inputs, &slot.obs.goal_shown, slot.obs.goal_view());
        }
        self.parts.clear();
        Ok(())
    }
}
