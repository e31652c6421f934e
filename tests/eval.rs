//! `learner report` on one run folder and `learner eval` on its checkpoints, `learner predict`
//! on its profile, with the real binary in a temporary folder; and bad paths.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn learner(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_learner")).args(args).env("RUST_LOG", "warn").output().expect("learner runs")
}

fn ok(args: &[&str]) -> String {
    let out = learner(args);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?} failed:\n{text}");
    text
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

#[test]
fn a_trained_run_is_reported_and_evaluated() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let tiny = root().join("tests/fixtures/configs/tiny.toml");
    let map = root().join("world/maps/example/map.toml");
    let r = run.to_str().unwrap();
    ok(&["train", "--local", "--quiet", "--out", r, "--config", tiny.to_str().unwrap(), "--map", map.to_str().unwrap(), "--set", "protocol.train_episodes=200"]);

    ok(&["report", r]);
    let table = std::fs::read_to_string(run.join("TABLE.md")).unwrap();
    // The default setting: gated attention, ε-categorical, TRPO (paper: 99).
    let row = table.lines().find(|l| l.starts_with("| gated attention |")).unwrap();
    assert!(row.contains("(n=1) · paper 99"), "{row}");
    assert_eq!(row.matches("(n=1)").count(), 1, "{row}");
    let report = std::fs::read_to_string(run.join("REPORT.md")).unwrap();
    assert!(report.contains("figures/return_gated_attention.png") && report.contains("figures/route_1.png"), "{report}");
    assert!(report.contains("Only gated attention was run"), "{report}");
    image::open(run.join("figures/best_success.png")).unwrap();

    // Evaluating the final checkpoint on the training map replays the run's own test.
    let ev = tmp.path().join("eval");
    let said = ok(&["eval", "--checkpoint", r, "--out", ev.to_str().unwrap()]);
    assert!(said.contains("success ") && said.contains("over 100 episodes"), "{said}");
    let e = json(&ev.join("eval.json"));
    let s = json(&run.join("summary.json"));
    assert_eq!(e["episodes"], 100);
    assert_eq!(e["success_rate"], s["test_success_rate"], "same episodes, same weights, same result");
    assert_eq!(e["chance_success_rate"], s["test_chance_success_rate"], "the same episodes, the same chance");
    assert!(said.contains("(chance "), "{said}");
    assert_eq!(e["mean_return"].as_f64().map(|x| (x * 1e4).round()), s["test_mean_return"].as_f64().map(|x| (x * 1e4).round()));
    assert!(e["mean_length"].as_f64().unwrap() > 0.0);
    assert_eq!(e["per_episode"].as_array().unwrap().len(), 100);
    for i in 1..=8 {
        let p = ev.join(format!("routes/route_{i:03}.png"));
        image::open(&p).unwrap_or_else(|err| panic!("{}: {err}", p.display()));
    }

    // A checkpoint folder, another map (rendered at the run's 32x86 views) and fewer episodes.
    let latest = std::fs::read_to_string(run.join("checkpoints/latest")).unwrap();
    let ck = run.join("checkpoints").join(latest.trim());
    let ev2 = tmp.path().join("eval-town02");
    ok(&["eval", "--checkpoint", ck.to_str().unwrap(), "--map", "builtin:town02", "--episodes", "10", "--out", ev2.to_str().unwrap()]);
    let e = json(&ev2.join("eval.json"));
    assert_eq!((e["episodes"].as_u64(), e["map"].as_str(), e["image_width"].as_u64()), (Some(10), Some("builtin:town02"), Some(86)));
    assert!(ev2.join("routes/route_010.png").is_file() || ev2.join("routes/route_008.png").is_file());

    // The same agent in a world whose pictures change at every visit, on held-out conditions.
    let planner = root().join("world/maps/example/two_blocks_planner.txt");
    let ev3 = tmp.path().join("eval-per-visit");
    let said = ok(&["eval", "--checkpoint", r, "--map", planner.to_str().unwrap(), "--set", "env.appearance=per_visit", "--split", "unseen_conditions", "--episodes", "10", "--out", ev3.to_str().unwrap()]);
    assert!(said.contains("(per_visit, unseen_conditions)"), "{said}");
    let e = json(&ev3.join("eval.json"));
    assert_eq!((e["appearance"].as_str(), e["split"].as_str(), e["episodes"].as_u64()), (Some("per_visit"), Some("unseen_conditions"), Some(10)));
    // The network is the run's: its keys cannot be changed, and nothing is written.
    let ev4 = tmp.path().join("eval-refused");
    let out = learner(&["eval", "--checkpoint", r, "--set", "model.fusion=concat", "--out", ev4.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--set model.fusion=concat") && err.contains("the network is the run's"), "{err}");
    assert!(!ev4.exists());
    // A run that held no goals out has no unseen goals to test on: refused, nothing written.
    let out = learner(&["eval", "--checkpoint", r, "--split", "unseen_goals", "--out", ev4.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--split unseen_goals") && err.contains("holds no goals out of training") && !err.contains("panicked"), "{err}");
    assert!(!ev4.exists());
}

#[test]
fn bad_checkpoints_are_errors_that_name_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("eval");
    let cases = [(tmp.path().join("no_such_run"), "no such run folder or checkpoint"), (tmp.path().to_path_buf(), "neither a run folder")];
    for (path, want) in cases {
        let o = learner(&["eval", "--checkpoint", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(&format!("{}: {want}", path.display())), "{stderr}");
        assert!(!stderr.contains("panicked"));
        assert!(!out.exists(), "nothing is written");
    }
    // A run folder whose checkpoint list names a missing folder.
    let run = tmp.path().join("run");
    std::fs::create_dir_all(run.join("checkpoints")).unwrap();
    std::fs::write(run.join("config.toml"), "").unwrap();
    std::fs::write(run.join("checkpoints/latest"), "ep0000100").unwrap();
    let o = learner(&["eval", "--checkpoint", run.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("which has no model.safetensors"));
    assert!(!out.exists());
    let o = learner(&["report", tmp.path().join("no_such_run").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("neither a sweep folder"));
}

#[test]
fn predict_reproduces_its_calibration_run_and_refuses_what_it_cannot_read() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let (r, tiny, map) = (run.to_str().unwrap(), root().join("tests/fixtures/configs/tiny.toml"), root().join("world/maps/example/map.toml"));
    ok(&["train", "--local", "--quiet", "--out", r, "--config", tiny.to_str().unwrap(), "--map", map.to_str().unwrap(), "--set", "protocol.train_episodes=100"]);
    let out = tmp.path().join("predict.json");
    let text = ok(&["predict", "--calibrate", r, "--check", r, "--out", out.to_str().unwrap()]);
    for want in ["calibration:", "mean absolute error", "GPU learner", "hosts of 4 actor cores"] {
        assert!(text.contains(want), "{want}:\n{text}");
    }
    // The calibration run is its own stages added up: predicted as measured.
    let v = json(&out);
    let err = v["checks"][0]["error"].as_f64().unwrap();
    assert!(err.abs() < 0.01, "{v}");
    let costs = &v["costs"];
    assert!(costs["acting_per_episode_s"].as_f64().unwrap() > 0.0 && costs["seconds_per_update"].as_f64().unwrap() > 0.0, "{v}");
    // More actor cores never predict a slower protocol.
    let totals: Vec<f64> = v["predictions"].as_array().unwrap().iter().map(|p| p["total_s"].as_f64().unwrap()).collect();
    assert!(totals[2] >= totals[3] && totals[3] >= totals[4], "{totals:?}");
    // The summary records the split the run used, and predict refuses one it cannot read.
    let summary_path = run.join("summary.json");
    let mut summary = json(&summary_path);
    assert_eq!(summary["split"]["shares_ahead"].as_u64(), Some(0), "single-process: lock-step");
    assert!(summary["split"]["learner_threads"].as_u64().is_some(), "{}", summary["split"]);
    summary["split"] = serde_json::json!("two threads");
    std::fs::write(&summary_path, serde_json::to_vec(&summary).unwrap()).unwrap();
    let o = learner(&["predict", "--calibrate", r]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("{}: `split`", summary_path.display())) && !stderr.contains("panicked"), "{stderr}");

    let missing = tmp.path().join("nothing");
    let o = learner(&["predict", "--calibrate", missing.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("{} is not a finished run folder", missing.display())) && !stderr.contains("panicked"), "{stderr}");
}

/// `curves` plays every checkpoint on every split of the run's final test: its last point is
/// the run's own test on each split, a second call measures nothing new, and the report draws
/// the splits. A folder that is not a run is refused by name.
#[test]
fn curves_follow_every_split_and_end_at_the_runs_own_test() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let r = run.to_str().unwrap();
    let tiny = root().join("tests/fixtures/configs/tiny.toml");
    let planner = root().join("world/maps/example/two_blocks_planner.txt");
    #[rustfmt::skip]
    ok(&[
        "train", "--local", "--quiet", "--out", r, "--config", tiny.to_str().unwrap(), "--map", planner.to_str().unwrap(),
        "--set", "env.appearance=variants", "--set", "env.variants=2", "--set", "env.goal_condition=random",
        "--set", "env.held_out_goals=0.25", "--set", "protocol.train_episodes=200", "--set", "protocol.test_episodes=20",
    ]);
    let checkpoints = std::fs::read_dir(run.join("checkpoints")).unwrap().filter_map(|e| e.ok()).filter(|e| e.path().join("model.safetensors").is_file()).count();
    assert!(checkpoints >= 2, "periodic checkpoints and the final one: {checkpoints}");

    let said = ok(&["curves", r]);
    assert_eq!(said.lines().filter(|l| l.contains(" episode ")).count(), checkpoints, "a line per checkpoint:\n{said}");
    let text = std::fs::read_to_string(run.join("curves.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3 * checkpoints, "three splits at every checkpoint:\n{text}");
    let last: u64 = rows.iter().map(|f| f[0].parse::<u64>().unwrap()).max().unwrap();
    let s = json(&run.join("summary.json"));
    for (split, success, chance) in [
        ("seen", &s["test_success_rate"], &s["test_chance_success_rate"]),
        ("unseen_conditions", &s["test_unseen_conditions"]["success_rate"], &s["test_unseen_conditions"]["chance_success_rate"]),
        ("unseen_goals", &s["test_unseen_goals"]["success_rate"], &s["test_unseen_goals"]["chance_success_rate"]),
    ] {
        let row = rows.iter().find(|f| f[0].parse::<u64>().unwrap() == last && f[1] == split).unwrap_or_else(|| panic!("{split} at {last}:\n{text}"));
        assert_eq!(row[2], "20", "the test's episode count");
        assert_eq!(row[3].parse::<f64>().ok(), success.as_f64(), "{split}: the last checkpoint is the run's own test");
        assert_eq!(row[4].parse::<f64>().ok(), chance.as_f64(), "{split}: the same episodes, the same chance");
        // Chance is the same at every checkpoint: the episodes are the test's each time.
        assert!(rows.iter().filter(|f| f[1] == split).all(|f| f[4] == row[4]), "{split}:\n{text}");
    }

    let again = ok(&["curves", r]);
    assert!(!again.contains(" episode "), "nothing new to measure:\n{again}");
    assert_eq!(std::fs::read_to_string(run.join("curves.csv")).unwrap(), text);

    ok(&["report", r]);
    let report = std::fs::read_to_string(run.join("REPORT.md")).unwrap();
    assert!(report.contains("## Test success by split") && report.contains("figures/splits_gated_attention-epsilon_categorical-tr.png"), "{report}");
    image::open(run.join("figures/splits_gated_attention-epsilon_categorical-tr.png")).unwrap();

    let nowhere = tmp.path().join("nowhere");
    let out = learner(&["curves", nowhere.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("nowhere: no such run or sweep folder") && !err.contains("panicked"), "{err}");
}
