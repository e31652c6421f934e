//! `metrics.csv`: one row per evaluation. Column names are grouped like cleanrl's
//! (`charts/…`, `losses/…`, `perf/…`). The same rows go to a TensorBoard event file in the
//! run folder: each column after the first is a scalar of that tag, at step = training
//! episodes (see [`super::tensorboard`]).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::tensorboard::EventWriter;

pub const COLUMNS: &[&str] = &[
    "train_episode",
    "charts/eval_return",
    "charts/eval_success",
    "charts/eval_length",
    "charts/policy_entropy",
    "charts/train_return",
    "charts/train_success",
    "losses/policy",
    "losses/bias_correction",
    "losses/value",
    "losses/entropy",
    "losses/kl_average",
    "losses/grad_norm",
    "losses/projected_fraction",
    "losses/drac",
    "losses/same_place",
    "perf/env_steps",
    "perf/learner_updates",
    "perf/skipped_updates",
    "perf/updates_per_second",
    "perf/policy_lag_min",
    "perf/policy_lag_mean",
    "perf/policy_lag_max",
    "perf/dropped_trajectories",
    "perf/actor_restarts",
    "perf/stragglers",
    "perf/replay_trajectories",
    "perf/replay_mb",
    "perf/rss_mb",
    "perf/wall_seconds",
];

pub struct MetricsWriter {
    path: PathBuf,
    events: EventWriter,
}

impl MetricsWriter {
    /// Creates the file with its header, or on resume keeps rows up to `keep_until` episodes.
    pub fn open(dir: &Path, resume_at: Option<u64>) -> Result<MetricsWriter> {
        let path = dir.join("metrics.csv");
        let header = COLUMNS.join(",");
        let mut text = format!("{header}\n");
        if let Some(at) = resume_at {
            if let Ok(old) = std::fs::read_to_string(&path) {
                for line in old.lines().skip(1) {
                    let ep: u64 = line.split(',').next().and_then(|x| x.parse().ok()).unwrap_or(u64::MAX);
                    // A row cut short (by an earlier program's crash mid-write) is dropped.
                    if ep <= at && line.split(',').count() == COLUMNS.len() {
                        text.push_str(line);
                        text.push('\n');
                    }
                }
            }
        }
        navrl::fsutil::write_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
        // A resumed run gets a file of its own; TensorBoard reads a folder's files in the
        // order of their names and, at the restart mark, drops the evaluations that the
        // checkpoint did not keep (as the rows of metrics.csv above are dropped).
        let mut events = EventWriter::create(dir)?;
        if let Some(at) = resume_at {
            events.session_start(at as i64 + 1)?;
        }
        Ok(MetricsWriter { path, events })
    }

    pub fn append(&mut self, row: &[f64]) -> Result<()> {
        assert_eq!(row.len(), COLUMNS.len(), "one value per metrics column");
        let line: Vec<String> = row.iter().map(|v| if v.fract() == 0.0 && v.abs() < 1e15 { format!("{}", *v as i64) } else { format!("{v:.6}") }).collect();
        let mut f = std::fs::OpenOptions::new().append(true).open(&self.path).with_context(|| format!("appending to {}", self.path.display()))?;
        let before = f.metadata().with_context(|| format!("appending to {}", self.path.display()))?.len();
        if let Err(e) = f.write_all(format!("{}\n", line.join(",")).as_bytes()).and_then(|()| f.flush()) {
            // A full disk can take part of the row: cut it back off, so the file holds whole
            // rows only (shortening a file needs no free space).
            let _ = f.set_len(before);
            return Err(e).with_context(|| format!("appending a row to {}", self.path.display()));
        }
        self.events.scalars(row[0] as i64, COLUMNS[1..].iter().copied().zip(row[1..].iter().map(|&v| v as f32)))?;
        Ok(())
    }
}
