//! Test helpers: a private iceoryx2 domain per test (its file prefix carries the run id, so
//! parallel tests never see each other's nodes and residue is easy to find), trajectory
//! fixtures, and child processes.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::config::Config;
use iceoryx2::prelude::{ipc, FileName, SemanticString};
use navrl::protocol::{TrajectoryChannel, TrajectoryShape};
use navrl::trajectory::{EpisodeEnd, StepRecord, TrajectoryMeta};

pub const CHILD_ROLE: &str = "NAVRL_IPC_CHILD";
pub const CHILD_RUN: &str = "NAVRL_IPC_RUN";

/// An isolated domain for one test.
pub struct Domain {
    pub run_id: String,
    pub config: Config,
}

impl Domain {
    pub fn new() -> Domain {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let nanos = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().subsec_nanos();
        let run_id = format!("t{}-{}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed), nanos);
        Domain::open(&run_id)
    }

    /// The domain of `run_id`, as a child process rebuilds it.
    pub fn open(run_id: &str) -> Domain {
        let mut config = Config::default();
        config.global.prefix = FileName::new(format!("nrl_{run_id}_").as_bytes()).unwrap();
        Domain { run_id: run_id.to_owned(), config }
    }

    pub fn channel(&self, inbox: usize) -> TrajectoryChannel {
        TrajectoryChannel { run_id: self.run_id.clone(), max_actors: 4, inbox, learner_holds: 3, held_views: 0, shape: SHAPE }
    }

    /// Files and directories whose name contains the run id.
    pub fn residue(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        for root in ["/dev/shm", "/tmp/iceoryx2"] {
            collect(Path::new(root), &self.run_id, &mut found);
        }
        found
    }

    /// Call after every node is dropped: removes the domain's one permanent file (the
    /// 16-byte node counter iceoryx2 keeps per domain) and asserts nothing else is left.
    pub fn finish(self) {
        // SAFETY: no other process uses this test's private domain any more.
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) }.unwrap();
        let left = self.residue();
        assert!(left.is_empty(), "residue of run {}: {left:?}", self.run_id);
    }
}

fn collect(dir: &Path, needle: &str, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().contains(needle) {
            found.push(path.clone());
        }
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect(&path, needle, found);
        }
    }
}

pub const SHAPE: TrajectoryShape = TrajectoryShape { max_steps: 4, height: 6, width: 7 };

/// Distinct, reproducible pixels for view `t` of trajectory `k` (`t == usize::MAX`: goal).
pub fn view(k: u64, t: usize) -> Vec<u8> {
    (0..SHAPE.height * SHAPE.width).map(|i| (k as usize * 31 + t.wrapping_mul(7) + i * 3) as u8).collect()
}

pub const GOAL: usize = usize::MAX;

pub fn step(k: u64, t: usize, terminated: bool) -> StepRecord {
    let f = (k * 10 + t as u64) as f32;
    StepRecord { mu: [f, f + 0.25, f + 0.5], reward: -f, action: (t % 3) as u8, terminated: terminated as u8, _pad: [0; 2] }
}

pub fn meta(actor_id: u32, seq: u64) -> TrajectoryMeta {
    TrajectoryMeta {
        actor_id,
        policy_version: 100 + seq,
        seq,
        episode: EpisodeEnd { ended: 1, success: 0, _pad: [0; 2], length: seq as u32, episode_return: 0.5 },
    }
}

/// A command that reruns this test binary as a helper process: the ignored test `name`, told
/// its role and run id through the environment.
pub fn child(name: &str, role: &str, run_id: &str) -> Command {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", name, "--ignored", "--nocapture", "--test-threads=1"])
        .env(CHILD_ROLE, role)
        .env(CHILD_RUN, run_id);
    cmd
}

/// The run id when this process was started by [`child`] with `role`.
pub fn child_run(role: &str) -> Option<String> {
    (std::env::var(CHILD_ROLE).ok()? == role).then(|| std::env::var(CHILD_RUN).ok()).flatten()
}
