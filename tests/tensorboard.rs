//! A tiny training run writes a TensorBoard event file beside metrics.csv with the same
//! scalars at the same steps, and a resumed run adds a second file that starts with a
//! restart mark; read back with the crate's own reader.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use learner::train::tensorboard::{read_dir, Event, Payload, FILE_VERSION};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn train(out: &Path, extra: &[&str]) {
    let tiny = root().join("tests/fixtures/configs/tiny.toml");
    let map = root().join("world/maps/example/map.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["train", "--local", "--quiet", "--out", out.to_str().unwrap(), "--config", tiny.to_str().unwrap(), "--map", map.to_str().unwrap()])
        .args(extra)
        .env("RUST_LOG", "warn")
        .output()
        .expect("learner runs");
    assert!(o.status.success(), "training failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

/// One evaluation: its step and a value per tag.
type Row<T> = (i64, BTreeMap<String, T>);

/// metrics.csv's header and its rows.
fn csv_rows(dir: &Path) -> (Vec<String>, Vec<Row<f64>>) {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<f64> = l.split(',').map(|c| c.parse().unwrap_or_else(|_| panic!("`{c}` in metrics.csv"))).collect();
            (cells[0] as i64, header[1..].iter().cloned().zip(cells[1..].iter().copied()).collect())
        })
        .collect();
    (header, rows)
}

/// The scalar events of `events` as (step, tag → value).
fn scalar_steps(events: &[Event]) -> Vec<Row<f32>> {
    events
        .iter()
        .filter_map(|e| match &e.payload {
            Payload::Scalars(v) => Some((e.step, v.iter().map(|s| (s.tag.clone(), s.value)).collect())),
            _ => None,
        })
        .collect()
}

fn assert_same(csv: &[Row<f64>], tb: &[Row<f32>], header: &[String]) {
    assert_eq!(csv.iter().map(|r| r.0).collect::<Vec<_>>(), tb.iter().map(|r| r.0).collect::<Vec<_>>(), "the same steps");
    for ((step, want), (_, got)) in csv.iter().zip(tb) {
        assert_eq!(got.len(), header.len() - 1, "step {step}: one scalar per metrics column");
        for tag in &header[1..] {
            let (w, g) = (want[tag], f64::from(*got.get(tag).unwrap_or_else(|| panic!("step {step}: no `{tag}` scalar"))));
            assert!((w.is_nan() && g.is_nan()) || (w - g).abs() <= 1e-6 + 1e-6 * w.abs(), "step {step} `{tag}`: metrics.csv {w}, event file {g}");
        }
    }
}

#[test]
fn a_run_writes_its_metrics_as_tensorboard_scalars_and_a_resume_adds_a_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
    train(&dir, &["--set", "protocol.train_episodes=200"]);
    let (header, csv) = csv_rows(&dir);
    assert!(header.iter().any(|h| h.starts_with("charts/")) && header.iter().any(|h| h.starts_with("losses/")) && header.iter().any(|h| h.starts_with("perf/")));
    let files = read_dir(&dir).unwrap();
    assert_eq!(files.len(), 1, "one event file: {files:?}");
    let name = files[0].0.file_name().unwrap().to_string_lossy().into_owned();
    assert!(name.starts_with("events.out.tfevents.") && name.ends_with(".navrl"), "{name}");
    let events = &files[0].1;
    assert_eq!(events[0].payload, Payload::FileVersion(FILE_VERSION.into()), "the file version comes first");
    assert!(events.iter().all(|e| e.wall_time >= started - 1.0), "wall times are the run's");
    let tb = scalar_steps(events);
    assert_eq!(tb.iter().map(|r| r.0).collect::<Vec<_>>(), [100, 200], "x = training episodes at each evaluation");
    assert_same(&csv, &tb, &header);
    assert!(tb[1].1["perf/env_steps"] > tb[0].1["perf/env_steps"] && tb[1].1["perf/learner_updates"] > 0.0);

    // Resumed from the final checkpoint (at the episode count the run ended on, 200 or a
    // little past it): a second file, a restart mark right after that count, then the rest.
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let ended = summary["train_episodes"].as_i64().unwrap();
    train(&dir, &["--resume", "--set", "protocol.train_episodes=300"]);
    let files = read_dir(&dir).unwrap();
    assert_eq!(files.len(), 2, "a resumed run adds a file: {:?}", files.iter().map(|f| &f.0).collect::<Vec<_>>());
    let second = &files[1].1;
    assert_eq!(second[0].payload, Payload::FileVersion(FILE_VERSION.into()));
    assert_eq!((second[1].step, &second[1].payload), (ended + 1, &Payload::SessionStart));
    let (header, csv) = csv_rows(&dir);
    let all: Vec<_> = files.iter().flat_map(|(_, e)| scalar_steps(e)).collect();
    assert_same(&csv, &all, &header);
}
