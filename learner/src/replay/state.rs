//! The replay buffer in a checkpoint (`replay.bin`, under `learner.checkpoint_replay`): its
//! view store, each distinct view once as in memory, then every trajectory's step records and
//! view ids, and the counters.

use navrl::snapshot::{Reader, SnapshotError, Writer};
use navrl::trajectory::StepRecord;

use super::{Replay, ReplayTrajectory};

/// The tag and layout version of `replay.bin`.
pub const TAG: &[u8; 8] = b"NAVRLRPL";
pub const VERSION: u32 = 1;

impl Replay {
    /// The buffer as `replay.bin` holds it.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(TAG, VERSION);
        self.store.save_state(&mut w);
        w.u64(self.items.len() as u64);
        for t in &self.items {
            w.u64(t.steps.len() as u64);
            for s in &t.steps {
                for m in s.mu {
                    w.f32(m);
                }
                w.f32(s.reward);
                w.u8(s.action);
                w.u8(s.terminated);
            }
            for &id in &t.states {
                w.u32(id);
            }
            w.u32(t.goal);
            w.bool(t.bootstrap);
            w.u64(t.policy_version);
            w.u32(t.actor_id);
        }
        w.u64(self.dropped);
        w.bytes
    }

    /// Restores [`to_bytes`](Self::to_bytes)' form into this empty buffer.
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::open(bytes, TAG, VERSION)?;
        self.store.load_state(&mut r)?;
        let n = r.len("trajectories")?;
        if n > self.capacity {
            return Err(Reader::mismatch("trajectories", format!("{n} saved, more than learner.replay_capacity = {} holds; resume with the run's own capacity", self.capacity)));
        }
        let slots = self.store.slots();
        let id = |r: &mut Reader, field: &str| -> Result<u32, SnapshotError> {
            let id = r.u32(field)?;
            if (id as usize) < slots && self.store.references(id) > 0 {
                Ok(id)
            } else {
                Err(Reader::mismatch(field, format!("view {id}, which the saved store does not hold")))
            }
        };
        let (mut items, mut steps) = (std::collections::VecDeque::with_capacity(self.capacity), 0);
        for _ in 0..n {
            let len = r.len("trajectory steps")?;
            let mut records = Vec::with_capacity(len);
            for _ in 0..len {
                let mu = [r.f32("step mu")?, r.f32("step mu")?, r.f32("step mu")?];
                records.push(StepRecord { mu, reward: r.f32("step reward")?, action: r.u8("step action")?, terminated: r.u8("step terminated")?, _pad: [0; 2] });
            }
            let states = (0..=len).map(|_| id(&mut r, "trajectory view")).collect::<Result<Vec<u32>, _>>()?;
            let goal = id(&mut r, "trajectory goal view")?;
            steps += len;
            items.push_back(ReplayTrajectory { steps: records, states, goal, bootstrap: r.bool("trajectory bootstraps")?, policy_version: r.u64("trajectory policy version")?, actor_id: r.u32("trajectory actor id")? });
        }
        self.dropped = r.u64("dropped trajectories")?;
        r.finish()?;
        (self.items, self.steps) = (items, steps);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navrl::model::InputShape;
    use navrl::trajectory::{Trajectory, TrajectoryMeta};
    use rand::SeedableRng;

    fn traj(views: &[u8], goal: u8, version: u64) -> Trajectory {
        let steps = (0..views.len() - 1).map(|i| StepRecord { mu: [0.2, 0.3, 0.5], reward: i as f32 * 0.25 - 1.0, action: (i % 3) as u8, terminated: 0, _pad: [0; 2] }).collect();
        let mut bytes: Vec<u8> = views.iter().flat_map(|&v| [v, v]).collect();
        bytes.extend([goal, goal]);
        Trajectory { meta: TrajectoryMeta { policy_version: version, ..Default::default() }, steps, views: bytes, view_len: 2 }
    }

    #[test]
    fn a_restored_replay_samples_and_stores_as_the_saved_one() {
        let shape = InputShape::new(1, 2, 1);
        let mut a = Replay::new(3, shape);
        for i in 0..5u8 {
            a.insert(&traj(&[i, i + 1, 7], 9, i as u64)).unwrap();
        }
        let bytes = a.to_bytes();
        let mut b = Replay::new(3, shape);
        b.load_bytes(&bytes).unwrap();
        assert_eq!((a.len(), a.steps(), a.dropped(), a.memory_bytes()), (b.len(), b.steps(), b.dropped(), b.memory_bytes()));
        assert_eq!(b.to_bytes(), bytes, "the same state, byte for byte");
        let (mut ra, mut rb) = (rand_chacha::ChaCha8Rng::seed_from_u64(1), rand_chacha::ChaCha8Rng::seed_from_u64(1));
        let key = |v: Vec<&ReplayTrajectory>| v.iter().map(|t| (t.steps.clone(), t.states.clone(), t.goal, t.policy_version)).collect::<Vec<_>>();
        assert_eq!(key(a.sample(6, &mut ra)), key(b.sample(6, &mut rb)));
        a.insert(&traj(&[20, 21], 22, 9)).unwrap();
        b.insert(&traj(&[20, 21], 22, 9)).unwrap();
        assert_eq!(a.to_bytes(), b.to_bytes(), "and goes on the same");
        let mut small = Replay::new(2, shape);
        let err = small.load_bytes(&bytes).unwrap_err().to_string();
        assert!(err.contains("learner.replay_capacity = 2"), "{err}");
        let mut cut = Replay::new(3, shape);
        assert!(cut.load_bytes(&bytes[..bytes.len() - 3]).unwrap_err().to_string().contains("the file ends"));
    }
}
