//! `metrics.csv`: one row per evaluation. Column names are grouped like cleanrl's
//! (`charts/…`, `losses/…`, `perf/…`). The same rows go to a TensorBoard event file in the
//! run folder: each column after the first is a scalar of that tag, at step = training
//! episodes (see [`super::tensorboard`]).
//!
//! A row that cannot be written (a full disk) does not stop the run: it waits in memory, and
//! the rows waiting are written in order before the next one, before each checkpoint and at
//! the end, where one still waiting is an error.

use std::collections::VecDeque;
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
    /// CSV lines and TensorBoard steps not written yet, oldest first.
    lines: VecDeque<String>,
    scalars: VecDeque<(i64, Vec<f32>)>,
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
        Ok(MetricsWriter { path, events, lines: VecDeque::new(), scalars: VecDeque::new() })
    }

    /// Appends a row to metrics.csv and the event file, after the rows still waiting; returns
    /// the error that keeps rows waiting, if one does (they are written at the next call).
    pub fn append(&mut self, row: &[f64]) -> Option<anyhow::Error> {
        assert_eq!(row.len(), COLUMNS.len(), "one value per metrics column");
        let line: Vec<String> = row.iter().map(|v| if v.fract() == 0.0 && v.abs() < 1e15 { format!("{}", *v as i64) } else { format!("{v:.6}") }).collect();
        self.lines.push_back(format!("{}\n", line.join(",")));
        self.scalars.push_back((row[0] as i64, row[1..].iter().map(|&v| v as f32).collect()));
        self.write_waiting()
    }

    /// Rows not written yet.
    pub fn waiting(&self) -> usize {
        self.lines.len().max(self.scalars.len())
    }

    /// Writes the rows waiting, oldest first, until one fails; returns that failure.
    pub fn write_waiting(&mut self) -> Option<anyhow::Error> {
        while let Some(line) = self.lines.front() {
            if let Err(e) = append_line(&self.path, line) {
                return Some(e);
            }
            self.lines.pop_front();
        }
        while let Some((step, values)) = self.scalars.front() {
            if let Err(e) = self.events.scalars(*step, COLUMNS[1..].iter().copied().zip(values.iter().copied())) {
                return Some(e.into());
            }
            self.scalars.pop_front();
        }
        None
    }
}

/// Appends one whole line to `path`: a full disk that takes part of it has the part cut back
/// off (shortening a file needs no free space), so the file holds whole rows only.
fn append_line(path: &Path, line: &str) -> Result<()> {
    let mut f = std::fs::OpenOptions::new().append(true).open(path).with_context(|| format!("appending to {}", path.display()))?;
    let before = f.metadata().with_context(|| format!("appending to {}", path.display()))?.len();
    if let Err(e) = f.write_all(line.as_bytes()).and_then(|()| f.flush()) {
        let _ = f.set_len(before);
        return Err(e).with_context(|| format!("appending a row to {}", path.display()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(ep: f64) -> Vec<f64> {
        let mut r = vec![0.5; COLUMNS.len()];
        r[0] = ep;
        r
    }

    fn episodes(dir: &Path) -> Vec<String> {
        std::fs::read_to_string(dir.join("metrics.csv")).unwrap().lines().skip(1).map(|l| l.split(',').next().unwrap().to_string()).collect()
    }

    /// A row that cannot be written waits and is written, in order, with the next one.
    #[test]
    fn a_row_that_cannot_be_written_waits_for_the_next() {
        let tmp = tempfile::tempdir().unwrap();
        let mut m = MetricsWriter::open(tmp.path(), None).unwrap();
        assert!(m.append(&row(100.0)).is_none());
        // metrics.csv made unwritable: a folder where the file was.
        let (file, aside) = (tmp.path().join("metrics.csv"), tmp.path().join("aside.csv"));
        std::fs::rename(&file, &aside).unwrap();
        std::fs::create_dir(&file).unwrap();
        let e = m.append(&row(200.0)).expect("the row cannot be written");
        assert!(format!("{e:#}").contains("metrics.csv"), "{e:#}");
        assert_eq!(m.waiting(), 1);
        assert!(m.append(&row(300.0)).is_some());
        assert_eq!(m.waiting(), 2);
        std::fs::remove_dir(&file).unwrap();
        std::fs::rename(&aside, &file).unwrap();
        assert_eq!(episodes(tmp.path()), ["100"]);
        assert!(m.append(&row(400.0)).is_none());
        assert_eq!(m.waiting(), 0);
        assert_eq!(episodes(tmp.path()), ["100", "200", "300", "400"]);
        // The event file has the same four steps, in order.
        use super::super::tensorboard::{reader, Payload};
        let files = reader::read_dir(tmp.path()).unwrap();
        let steps: Vec<i64> = files.iter().flat_map(|(_, ev)| ev.iter()).filter(|e| matches!(e.payload, Payload::Scalars(_))).map(|e| e.step).collect();
        assert_eq!(steps, [100, 200, 300, 400]);
    }
}
