//! The replay buffer: trajectories with view ids into one [`ViewStore`], so each distinct view
//! is held once. Capacity is in trajectories; when full the oldest is dropped (and counted).

use std::collections::VecDeque;

use rand::Rng;

use navrl::trajectory::{StepRecord, TrajectoryView};
use navrl::model::InputShape;
use navrl::viewstore::ViewStore;

#[derive(Clone, Debug)]
pub struct ReplayTrajectory {
    pub steps: Vec<StepRecord>,
    /// View ids of the `len + 1` states.
    pub states: Vec<u32>,
    pub goal: u32,
    pub bootstrap: bool,
    pub policy_version: u64,
    pub actor_id: u32,
}

pub struct Replay {
    capacity: usize,
    pub store: ViewStore,
    items: VecDeque<ReplayTrajectory>,
    dropped: u64,
    steps: usize,
}

impl Replay {
    pub fn new(capacity: usize, shape: InputShape) -> Replay {
        Replay { capacity, store: ViewStore::new(shape), items: VecDeque::with_capacity(capacity), dropped: 0, steps: 0 }
    }

    /// Stores a trajectory (dropping the oldest when full); returns its position.
    pub fn insert(&mut self, t: &impl TrajectoryView) -> usize {
        if self.items.len() == self.capacity {
            if let Some(old) = self.items.pop_front() {
                for &id in old.states.iter().chain(std::iter::once(&old.goal)) {
                    self.store.release(id);
                }
                self.steps -= old.steps.len();
                self.dropped += 1;
            }
        }
        let states = (0..=t.len()).map(|i| self.store.intern(t.state_view(i))).collect();
        let goal = self.store.intern(t.goal_view());
        self.steps += t.len();
        self.items.push_back(ReplayTrajectory {
            steps: t.steps().to_vec(),
            states,
            goal,
            bootstrap: t.bootstraps(),
            policy_version: t.meta().policy_version,
            actor_id: t.meta().actor_id,
        });
        self.items.len() - 1
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    pub fn steps(&self) -> usize {
        self.steps
    }
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The newest `n` trajectories.
    pub fn newest(&self, n: usize) -> Vec<&ReplayTrajectory> {
        self.items.iter().skip(self.items.len().saturating_sub(n)).collect()
    }

    /// `n` trajectories drawn uniformly (with replacement).
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Vec<&ReplayTrajectory> {
        (0..n).map(|_| &self.items[rng.random_range(0..self.items.len())]).collect()
    }

    /// Approximate bytes held: pixels plus step records.
    pub fn memory_bytes(&self) -> usize {
        self.store.bytes() + self.steps * (std::mem::size_of::<StepRecord>() + 4) + self.items.len() * std::mem::size_of::<ReplayTrajectory>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navrl::trajectory::{Trajectory, TrajectoryMeta};

    fn traj(views: &[u8], goal: u8, terminated: bool) -> Trajectory {
        let steps = (0..views.len() - 1)
            .map(|i| StepRecord { mu: [1.0 / 3.0; 3], reward: 0.0, action: 0, terminated: (terminated && i == views.len() - 2) as u8, _pad: [0; 2] })
            .collect();
        let mut pixels: Vec<u8> = views.iter().flat_map(|&v| [v, v]).collect();
        pixels.extend([goal, goal]);
        Trajectory { meta: TrajectoryMeta::default(), steps, pixels, pixels_per_view: 2 }
    }

    #[test]
    fn views_are_shared_and_memory_is_bounded_by_capacity() {
        let mut r = Replay::new(2, InputShape::new(1, 2, 1));
        r.insert(&traj(&[1, 2, 3], 9, true));
        r.insert(&traj(&[2, 3, 1], 9, false));
        assert_eq!(r.store.live(), 4, "views 1, 2, 3 and goal 9 stored once");
        assert!(!r.newest(2)[0].bootstrap && r.newest(2)[1].bootstrap);
        for i in 0..50u8 {
            r.insert(&traj(&[10 + i, 11 + i], 200, false));
        }
        assert_eq!((r.len(), r.dropped(), r.steps()), (2, 50, 2));
        assert_eq!(r.store.live(), 4, "released views are freed: 2 trajectories of 2 states plus the shared goal, one view shared");
        assert!(r.store.bytes() <= 8 * 2 * (1 + 4), "freed slots are reused, got {} bytes", r.store.bytes());
    }
}
