//! N environment copies stepped together on a few threads, each writing its observation into
//! caller-owned buffers: what the Python package's vector environment runs with the GIL
//! released, and what its benchmark drives from Rust for comparison.
//!
//! Episodes restart the way Gymnasium 1.x's `AutoresetMode.NEXT_STEP` does: the step that
//! ends an episode returns its last observation; the copy's next step ignores its action and
//! returns the first observation of a new episode, with reward 0 and neither flag set.

use std::sync::Arc;

use super::{NavEnv, Observation, Outcome, Shown, Step, World};
use crate::map::Action;
use crate::pooled::{pool, pool_views, InputShape};

/// Views as an observation shows them: whole (`downsample` 1) or pooled, with every stored
/// picture pooled once up front so that only fresh pictures are pooled per step.
#[derive(Clone, Debug)]
pub struct ObsWriter {
    pub shape: InputShape,
    /// Pooled stored views, by view index; empty when `downsample` is 1.
    stored: Arc<Vec<u8>>,
}

impl ObsWriter {
    pub fn new(world: &World, downsample: u32) -> ObsWriter {
        let shape = InputShape::new(world.views.height, world.views.width, downsample);
        let stored = if downsample > 1 { pool_views(shape, &world.views) } else { Vec::new() };
        ObsWriter { shape, stored: Arc::new(stored) }
    }

    /// Bytes of one observed view: `shape.input_len()`.
    pub fn len(&self) -> usize {
        self.shape.input_len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the picture `shown` (whose bytes are `pixels`) into `out`.
    pub fn write(&self, shown: &Shown, pixels: &[u8], out: &mut [u8]) {
        match *shown {
            Shown::Stored(i) if self.shape.downsample > 1 => out.copy_from_slice(&self.stored[i * self.len()..][..self.len()]),
            Shown::Fresh { pooled, .. } if pooled == self.shape.downsample => out.copy_from_slice(pixels),
            Shown::Fresh { pooled, .. } => {
                assert_eq!(pooled, 1, "a world drawing pictures pooled by {pooled} observed pooled by {}", self.shape.downsample);
                pool(self.shape, pixels, out)
            }
            Shown::Stored(_) if self.shape.downsample == 1 => out.copy_from_slice(pixels),
            Shown::Stored(_) => pool(self.shape, pixels, out),
        }
    }

    /// Writes an observation's state and goal views.
    pub fn write_obs(&self, o: &Observation, view: &mut [u8], goal: &mut [u8]) {
        self.write(&o.state, o.state_view(), view);
        self.write(&o.goal_shown, o.goal_view(), goal);
    }
}

/// What a step or reset tells besides the pixels (Gymnasium's `info`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepInfo {
    pub node: u32,
    pub goal: u32,
    /// Actions on the shortest route of the episode's pair.
    pub shortest: u32,
    /// Actions taken in the episode so far.
    pub steps: u32,
    /// How the step ended: [`OUTCOME_RESET`] for the first observation of an episode, else
    /// [`outcome_code`] of the step's [`Outcome`].
    pub outcome: u8,
    /// The goal was reached within the success rule.
    pub success: bool,
}

/// The outcome code of an observation that starts an episode.
pub const OUTCOME_RESET: u8 = 0;

/// 1 moved, 2 off the road, 3 at the goal.
pub fn outcome_code(o: Outcome) -> u8 {
    match o {
        Outcome::Moved => 1,
        Outcome::Offroad => 2,
        Outcome::Goal => 3,
    }
}

impl StepInfo {
    pub fn of_reset(env: &NavEnv, o: &Observation) -> StepInfo {
        StepInfo { node: o.node as u32, goal: o.goal as u32, shortest: env.shortest(), steps: 0, outcome: OUTCOME_RESET, success: false }
    }
    pub fn of_step(env: &NavEnv, s: &Step) -> StepInfo {
        StepInfo {
            node: s.obs.node as u32,
            goal: s.obs.goal as u32,
            shortest: env.shortest(),
            steps: env.steps(),
            outcome: outcome_code(s.outcome),
            success: s.success,
        }
    }
}

/// Where a batch step writes, one entry (or one view's bytes) per copy.
pub struct Slots<'a> {
    pub views: &'a mut [u8],
    pub goals: &'a mut [u8],
    pub rewards: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    pub info: &'a mut [StepInfo],
}

/// One copy's share of [`Slots`].
struct Slot<'a> {
    view: &'a mut [u8],
    goal: &'a mut [u8],
    reward: &'a mut f64,
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    info: &'a mut StepInfo,
}

/// N copies, stepped `threads` at a time.
pub struct Batch {
    envs: Vec<NavEnv>,
    /// The copy's last step ended its episode: its next step starts a new one.
    ended: Vec<bool>,
    writer: ObsWriter,
    threads: usize,
}

impl Batch {
    /// `threads` is clamped to 1..=copies; the results never depend on it. Only steps that
    /// render (`per_visit` worlds) use more than the calling thread: elsewhere a step is a few
    /// copies of stored bytes, microseconds for the whole batch, less than starting a thread.
    pub fn new(envs: Vec<NavEnv>, writer: ObsWriter, threads: usize) -> Batch {
        assert!(!envs.is_empty(), "a batch needs at least one copy");
        let n = envs.len();
        let renders = envs[0].world().appearance.mode == crate::config::AppearanceMode::PerVisit;
        let threads = if renders { threads.clamp(1, n) } else { 1 };
        Batch { envs, ended: vec![true; n], writer, threads }
    }

    /// The threads a step runs on.
    pub fn threads(&self) -> usize {
        self.threads
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    pub fn writer(&self) -> &ObsWriter {
        &self.writer
    }

    pub fn envs(&self) -> &[NavEnv] {
        &self.envs
    }

    fn split<'a>(&self, s: Slots<'a>) -> Vec<Slot<'a>> {
        let (n, k) = (self.envs.len(), self.writer.len());
        assert!(
            s.views.len() == n * k && s.goals.len() == n * k && s.rewards.len() == n && s.terminated.len() == n && s.truncated.len() == n && s.info.len() == n,
            "slots sized for {n} copies of {k}-byte views"
        );
        s.views
            .chunks_exact_mut(k)
            .zip(s.goals.chunks_exact_mut(k))
            .zip(s.rewards.iter_mut())
            .zip(s.terminated.iter_mut().zip(s.truncated.iter_mut()))
            .zip(s.info.iter_mut())
            .map(|((((view, goal), reward), (terminated, truncated)), info)| Slot { view, goal, reward, terminated, truncated, info })
            .collect()
    }

    /// Runs `f` on every (copy, ended flag, slot), on the batch's threads.
    fn each<F>(&mut self, slots: Vec<Slot<'_>>, f: F)
    where
        F: Fn(usize, &mut NavEnv, &mut bool, Slot<'_>) + Sync,
    {
        let (per, threads) = (self.envs.len().div_ceil(self.threads), self.threads);
        let work = self.envs.iter_mut().zip(self.ended.iter_mut()).zip(slots).enumerate();
        if threads == 1 {
            work.for_each(|(i, ((e, ended), slot))| f(i, e, ended, slot));
            return;
        }
        let mut groups: Vec<Vec<_>> = Vec::with_capacity(threads);
        for w in work {
            if w.0 % per == 0 {
                groups.push(Vec::with_capacity(per));
            }
            groups.last_mut().expect("pushed above").push(w);
        }
        let f = &f;
        std::thread::scope(|scope| {
            let mut groups = groups.into_iter();
            // The calling thread steps the first group: one thread fewer to start per step.
            let first = groups.next().expect("at least one copy");
            let handles: Vec<_> = groups.map(|g| scope.spawn(move || g.into_iter().for_each(|(i, ((e, ended), slot))| f(i, e, ended, slot)))).collect();
            first.into_iter().for_each(|(i, ((e, ended), slot))| f(i, e, ended, slot));
            for h in handles {
                if let Err(p) = h.join() {
                    std::panic::resume_unwind(p);
                }
            }
        });
    }

    /// Starts a new episode on every copy; `seeds[i]` re-seeds copy i's draw (None keeps its stream).
    pub fn reset(&mut self, seeds: &[Option<u64>], slots: Slots<'_>) {
        assert_eq!(seeds.len(), self.envs.len(), "one seed (or None) per copy");
        let slots = self.split(slots);
        let writer = self.writer.clone();
        self.each(slots, |i, e, ended, s| start(&writer, e, seeds[i], ended, s));
    }

    /// One step of every copy (`actions[i]` for copy i); a copy whose episode ended on its last
    /// step starts a new episode instead and ignores its action (NEXT_STEP autoreset).
    pub fn step(&mut self, actions: &[Action], slots: Slots<'_>) {
        assert_eq!(actions.len(), self.envs.len(), "one action per copy");
        let slots = self.split(slots);
        let writer = self.writer.clone();
        self.each(slots, |i, e, ended, s| {
            if *ended {
                return start(&writer, e, None, ended, s);
            }
            let st = e.step(actions[i]);
            writer.write_obs(&st.obs, s.view, s.goal);
            (*s.reward, *s.terminated, *s.truncated) = (st.reward as f64, st.terminated, st.truncated);
            *s.info = StepInfo::of_step(e, &st);
            *ended = st.terminated || st.truncated;
        });
    }
}

/// Starts a new episode on one copy and writes its first observation (reward 0, no flag set).
fn start(writer: &ObsWriter, e: &mut NavEnv, seed: Option<u64>, ended: &mut bool, s: Slot<'_>) {
    let o = e.reset(seed);
    writer.write_obs(&o, s.view, s.goal);
    (*s.reward, *s.terminated, *s.truncated) = (0.0, false, false);
    *s.info = StepInfo::of_reset(e, &o);
    *ended = false;
}

#[cfg(test)]
mod tests;
