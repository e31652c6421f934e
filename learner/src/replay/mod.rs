//! The replay buffer: trajectories with view ids into one [`ViewStore`], so each distinct view
//! is held once. Capacity is in trajectories; when full the oldest is dropped (and counted).

mod state;

use std::collections::VecDeque;

use rand::Rng;

use navrl::trajectory::{StepRecord, TrajectoryView, ViewRef};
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

/// A trajectory named a view by its hash that the learner does not keep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the trajectory names view {hash:#018x} by hash, but the learner does not keep that view")]
pub struct UnknownView {
    pub hash: u64,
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

    /// Stores a trajectory (dropping the oldest when full); returns its position. A trajectory
    /// that names a view by hash which the store does not keep is refused and changes nothing.
    pub fn insert(&mut self, t: &impl TrajectoryView) -> Result<usize, UnknownView> {
        let views = || (0..=t.len()).map(|i| t.state(i)).chain(std::iter::once(t.goal()));
        if let Some(hash) = views().find_map(|v| match v {
            ViewRef::Held(h) if !self.store.holds(h) => Some(h),
            _ => None,
        }) {
            return Err(UnknownView { hash });
        }
        if self.items.len() == self.capacity {
            if let Some(old) = self.items.pop_front() {
                for &id in old.states.iter().chain(std::iter::once(&old.goal)) {
                    self.store.release(id);
                }
                self.steps -= old.steps.len();
                self.dropped += 1;
            }
        }
        let mut intern = |v: ViewRef| match v {
            ViewRef::Bytes(p) => self.store.intern(p),
            // Kept views are never freed, so the check above still holds.
            ViewRef::Held(h) => self.store.acquire(h).expect("checked: a kept view"),
        };
        let states = (0..=t.len()).map(|i| intern(t.state(i))).collect();
        let goal = intern(t.goal());
        self.steps += t.len();
        self.items.push_back(ReplayTrajectory {
            steps: t.steps().to_vec(),
            states,
            goal,
            bootstrap: t.bootstraps(),
            policy_version: t.meta().policy_version,
            actor_id: t.meta().actor_id,
        });
        Ok(self.items.len() - 1)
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

    /// `take` trajectories starting `back` from the newest end: `window(n, n)` is `newest(n)`.
    pub fn window(&self, back: usize, take: usize) -> Vec<&ReplayTrajectory> {
        let start = self.items.len().saturating_sub(back);
        self.items.iter().skip(start).take(take).collect()
    }

    /// `n` trajectories drawn uniformly (with replacement).
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Vec<&ReplayTrajectory> {
        (0..n).map(|_| &self.items[rng.random_range(0..self.items.len())]).collect()
    }

    /// Most bytes the stored views can take with trajectories of at most `rollout_len` steps,
    /// however rarely views repeat: every trajectory's `rollout_len + 1` states and its goal,
    /// one pooled view each (the store reuses freed slots, so it never holds more).
    pub fn view_bytes_bound(&self, rollout_len: usize) -> usize {
        self.capacity * (rollout_len + 2) * self.store.shape().input_len()
    }

    /// Approximate bytes held: views plus step records.
    pub fn memory_bytes(&self) -> usize {
        self.store.bytes() + self.steps * (std::mem::size_of::<StepRecord>() + 4) + self.items.len() * std::mem::size_of::<ReplayTrajectory>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navrl::trajectory::{Trajectory, TrajectoryMeta};
    use navrl::viewstore::view_hash;

    /// A trajectory whose views in `held` (state indices; `usize::MAX` for the goal) come as
    /// hashes only, as an actor sends views the learner announced.
    struct PartlyHeld(Trajectory, Vec<usize>);

    impl TrajectoryView for PartlyHeld {
        fn meta(&self) -> TrajectoryMeta {
            self.0.meta
        }
        fn steps(&self) -> &[StepRecord] {
            &self.0.steps
        }
        fn state(&self, t: usize) -> ViewRef<'_> {
            let p = self.0.state_view(t);
            if self.1.contains(&t) { ViewRef::Held(view_hash(p)) } else { ViewRef::Bytes(p) }
        }
        fn goal(&self) -> ViewRef<'_> {
            let p = self.0.goal_view();
            if self.1.contains(&usize::MAX) { ViewRef::Held(view_hash(p)) } else { ViewRef::Bytes(p) }
        }
    }

    #[test]
    fn views_sent_as_hashes_resolve_to_kept_views_and_unknown_ones_are_refused() {
        let mut r = Replay::new(2, InputShape::new(1, 2, 1));
        r.store.set_keep(8);
        r.insert(&traj(&[1, 2], 9, false)).unwrap();
        assert_eq!(r.store.keep_new(), 3, "views 1, 2 and goal 9 kept");
        let ok = PartlyHeld(traj(&[2, 1, 5], 9, false), vec![0, 1, usize::MAX]);
        r.insert(&ok).unwrap();
        let newest = r.newest(1)[0].clone();
        assert_eq!(r.store.pooled(newest.states[0]), &[2, 2]);
        assert_eq!(r.store.pooled(newest.states[1]), &[1, 1]);
        assert_eq!(r.store.pooled(newest.states[2]), &[5, 5], "sent in full");
        assert_eq!(r.store.pooled(newest.goal), &[9, 9]);
        let live = r.store.live();
        let unknown = PartlyHeld(traj(&[1, 5], 9, false), vec![1]);
        assert_eq!(r.insert(&unknown), Err(UnknownView { hash: view_hash(&[5, 5]) }), "view 5 was never kept");
        assert_eq!((r.len(), r.store.live()), (2, live), "a refused trajectory changes nothing");
        // Kept views outlive every trajectory that used them.
        for i in 0..4u8 {
            r.insert(&traj(&[20 + i, 30 + i], 40, false)).unwrap();
        }
        r.insert(&PartlyHeld(traj(&[1, 2], 9, true), vec![0, 1, usize::MAX])).unwrap();
    }

    fn traj(views: &[u8], goal: u8, terminated: bool) -> Trajectory {
        let steps = (0..views.len() - 1)
            .map(|i| StepRecord { mu: [1.0 / 3.0; 3], reward: 0.0, action: 0, terminated: (terminated && i == views.len() - 2) as u8, _pad: [0; 2] })
            .collect();
        let mut bytes: Vec<u8> = views.iter().flat_map(|&v| [v, v]).collect();
        bytes.extend([goal, goal]);
        Trajectory { meta: TrajectoryMeta::default(), steps, views: bytes, view_len: 2 }
    }

    #[test]
    fn views_are_shared_and_memory_is_bounded_by_capacity() {
        let mut r = Replay::new(2, InputShape::new(1, 2, 1));
        r.insert(&traj(&[1, 2, 3], 9, true)).unwrap();
        r.insert(&traj(&[2, 3, 1], 9, false)).unwrap();
        assert_eq!(r.store.live(), 4, "views 1, 2, 3 and goal 9 stored once");
        assert!(!r.newest(2)[0].bootstrap && r.newest(2)[1].bootstrap);
        assert!(!r.window(2, 1)[0].bootstrap && r.window(2, 1).len() == 1, "the older of the two newest");
        assert!(r.window(1, 5)[0].bootstrap && r.window(1, 5).len() == 1, "never past the newest");
        for i in 0..50u8 {
            r.insert(&traj(&[10 + i, 11 + i], 200, false)).unwrap();
        }
        assert_eq!((r.len(), r.dropped(), r.steps()), (2, 50, 2));
        assert_eq!(r.store.live(), 4, "released views are freed: 2 trajectories of 2 states plus the shared goal, one view shared");
        assert!(r.store.bytes() <= 8 * 2 * (1 + 4), "freed slots are reused, got {} bytes", r.store.bytes());
    }

    #[test]
    fn views_that_never_repeat_stay_within_the_stated_bound() {
        // 64x172 pictures pooled by 4 (an actor sends their 16x43 pooled views).
        let shape = InputShape::new(64, 172, 4);
        let (capacity, len) = (10, 5);
        let mut r = Replay::new(capacity, shape);
        let mut x = 1u32;
        let mut view = || {
            // A different view every call (a simple LCG over the bytes).
            (0..shape.input_len()).map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                (x >> 16) as u8
            }).collect::<Vec<u8>>()
        };
        for _ in 0..100 {
            let mut views = Vec::new();
            for _ in 0..=len {
                views.extend(view());
            }
            views.extend(view());
            let steps = vec![StepRecord { mu: [1.0 / 3.0; 3], reward: 0.0, action: 0, terminated: 0, _pad: [0; 2] }; len];
            r.insert(&Trajectory { meta: TrajectoryMeta::default(), steps, views, view_len: shape.input_len() }).unwrap();
        }
        assert_eq!(r.store.live(), capacity * (len + 2), "nothing shared, nothing leaked");
        assert_eq!(r.store.bytes(), r.view_bytes_bound(len), "full, and exactly at the bound");
        assert_eq!(r.view_bytes_bound(len) * 16, capacity * (len + 2) * shape.pixels(), "a 16th of the pixels");
    }
}
