//! Counters a bridge keeps and writes as JSON (`bridge.json`), for operators, tests and the
//! benchmark: what crossed the link, per actor id.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

/// Trajectories of one actor that crossed the link, and the policy versions they carried.
#[derive(Clone, Debug, Serialize)]
pub struct ActorCount {
    pub trajectories: u64,
    pub min_version: u64,
    pub max_version: u64,
}

/// Trajectories the learner's host refused from one actor host (by the tag of its key), by reason.
#[derive(Clone, Debug, Default, Serialize)]
pub struct HostRefusals {
    /// Not a trajectory of this run (layout, shape or length).
    pub malformed: u64,
    /// From a host with no valid announcement (liveliness token) of its actor ids.
    pub unannounced: u64,
    /// With an actor id outside the range the host announced.
    pub outside_range: u64,
}

#[derive(Debug, Serialize)]
pub struct Stats {
    /// "learner" or "actors".
    pub role: &'static str,
    pub run_id: String,
    /// Trajectories that crossed the link (received on the learner's host, sent on an actor host).
    pub trajectories: u64,
    /// Their bytes on the link (header + valid parts).
    pub trajectory_bytes: u64,
    /// Weights samples that crossed the link (sent by the learner's host, received by an actor host).
    pub weights: u64,
    pub weights_bytes: u64,
    /// Newest weights version that crossed.
    pub weights_version: u64,
    /// Messages refused (foreign layout, wrong length).
    pub refused: u64,
    /// Sends that failed on the link (Zenoh reconnects; the trajectory is lost).
    pub link_errors: u64,
    /// Actor hosts seen joining and leaving (learner's host only).
    pub hosts_joined: u64,
    pub hosts_left: u64,
    /// Learner's host only: refused trajectories per actor host tag (they are also in `refused`).
    pub refused_by_host: BTreeMap<String, HostRefusals>,
    /// Learner's host only: announcements refused (malformed, or ids overlapping the local
    /// actors' or another host's).
    pub refused_announcements: u64,
    /// Learner's host only: connections refused in the TLS or authentication handshake (a
    /// certificate from another CA, a wrong password; see `handshakes.rs`).
    pub refused_handshakes: u64,
    /// Learner's host only: samples that arrived on keys only the learner host writes
    /// (weights, end), i.e. got past access control; they are dropped.
    pub foreign_writes: u64,
    /// Learner's host only: the actor hosts now joined, with their first actor id and count.
    pub hosts: BTreeMap<String, (u32, u32)>,
    /// Actor processes restarted (actor host only).
    pub actor_restarts: u64,
    /// Evaluation requests relayed to actor hosts (learner's host) or to this host's actors
    /// (actor host), and their reports relayed back.
    pub eval_requests: u64,
    pub eval_reports: u64,
    /// Learner's host only: reports refused (malformed, or for an actor id outside the host's).
    pub refused_eval_reports: u64,
    pub seconds: f64,
    pub by_actor: BTreeMap<u32, ActorCount>,
    #[serde(skip)]
    started: Option<Instant>,
    #[serde(skip)]
    path: Option<PathBuf>,
}

impl Stats {
    pub fn new(role: &'static str, run_id: &str, path: Option<PathBuf>) -> Stats {
        Stats {
            role,
            run_id: run_id.to_owned(),
            trajectories: 0,
            trajectory_bytes: 0,
            weights: 0,
            eval_requests: 0,
            eval_reports: 0,
            refused_eval_reports: 0,
            weights_bytes: 0,
            weights_version: 0,
            refused: 0,
            link_errors: 0,
            hosts_joined: 0,
            hosts_left: 0,
            refused_by_host: BTreeMap::new(),
            refused_announcements: 0,
            refused_handshakes: 0,
            foreign_writes: 0,
            hosts: BTreeMap::new(),
            actor_restarts: 0,
            seconds: 0.0,
            by_actor: BTreeMap::new(),
            started: Some(Instant::now()),
            path,
        }
    }

    pub fn trajectory(&mut self, actor_id: u32, version: u64, bytes: usize) {
        self.trajectories += 1;
        self.trajectory_bytes += bytes as u64;
        let a = self.by_actor.entry(actor_id).or_insert(ActorCount { trajectories: 0, min_version: u64::MAX, max_version: 0 });
        a.trajectories += 1;
        a.min_version = a.min_version.min(version);
        a.max_version = a.max_version.max(version);
    }

    /// Counts a refused trajectory from host `tag`; returns the total refused, for sparse logging.
    pub fn refuse(&mut self, tag: &str, reason: impl FnOnce(&mut HostRefusals) -> &mut u64) -> u64 {
        self.refused += 1;
        *reason(self.refused_by_host.entry(tag.to_owned()).or_default()) += 1;
        self.refused
    }

    pub fn weights(&mut self, version: u64, bytes: usize) {
        self.weights += 1;
        self.weights_bytes += bytes as u64;
        self.weights_version = version;
    }

    /// Writes the file, if any (atomically: a reader never sees half of it).
    pub fn write(&mut self) {
        if self.role == "learner" {
            self.refused_handshakes = crate::handshakes::refused();
        }
        self.seconds = self.started.map(|t| t.elapsed().as_secs_f64()).unwrap_or_default();
        let Some(path) = self.path.clone() else { return };
        if let Err(e) = write(&path, self) {
            tracing::warn!("cannot write {}: {e:#}", path.display());
        }
    }
}

fn write(path: &Path, s: &Stats) -> anyhow::Result<()> {
    let text = serde_json::to_vec_pretty(s)?;
    navrl::fsutil::write_atomic(path, &text)?;
    Ok(())
}
