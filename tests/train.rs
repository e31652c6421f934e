//! Trains tiny configurations with the real binary in temporary folders: the run folder, the
//! learning signal, determinism, and resuming.

use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "support/random.rs"]
mod random;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tiny_args() -> Vec<String> {
    vec![
        "--config".into(),
        root().join("tests/fixtures/configs/tiny.toml").display().to_string(),
        "--map".into(),
        root().join("world/maps/example/map.toml").display().to_string(),
    ]
}

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_learner"));
    cmd.args(["train", "--local", "--quiet", "--out", out.to_str().unwrap()]).args(tiny_args()).args(extra).env("RUST_LOG", "warn");
    let out = cmd.output().expect("learner runs");
    assert!(out.status.success(), "training failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_tiny_run_learns_and_writes_a_complete_run_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = train(&dir, &["--set", "protocol.train_episodes=600", "--set", "protocol.checkpoint_every=300"]);
    let s = summary(&dir);
    // The end line says where everything is.
    let said = String::from_utf8_lossy(&out.stdout);
    let last = said.lines().last().unwrap_or_default();
    let d = dir.display();
    for want in [format!("Run folder: {d};"), format!("summary: {d}/summary.json;"), format!("latest checkpoint: {d}/checkpoints/ep{:07};", s["train_episodes"].as_u64().unwrap()), format!("`tensorboard --logdir {d}`"), format!("`./launch.sh report {d}`")] {
        assert!(last.contains(&want), "{want} in the end line: {last}");
    }
    let random = random::random_policy_success(&root());
    let trained = s["test_success_rate"].as_f64().unwrap();
    eprintln!("random policy success {random:.3}, trained {trained:.3}");
    assert!(trained >= random + 0.4, "test success {trained} is not clearly above a random policy's {random}");
    // The chance figure beside it: the random policy on these very test episodes.
    let chance = s["test_chance_success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&chance), "{chance}");
    assert_eq!(chance, random::random_policy_on_the_test(&random::run_config(&dir), navrl::env::Split::TRAIN));
    assert!(trained >= chance + 0.4, "test success {trained} is not clearly above chance {chance}");
    for key in ["test_mean_return", "env_steps", "learner_updates", "wall_seconds"] {
        assert!(s[key].as_f64().unwrap() > 0.0 || key == "test_mean_return", "{key} in summary.json");
    }
    assert_eq!(s["train_episodes"].as_u64().unwrap(), 600, "exactly the protocol's episodes");

    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let rows: Vec<&str> = metrics.lines().collect();
    assert!(rows[0].starts_with("train_episode,charts/eval_return,charts/eval_success"));
    let episodes: Vec<u64> = rows[1..].iter().map(|r| r.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(episodes, vec![100, 200, 300, 400, 500, 600], "one row per evaluation");
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(config.contains("train_episodes = 600") && config.contains("example/map.toml"), "the resolved config is kept");
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    let ck = dir.join("checkpoints").join(latest.trim());
    for f in ["model.safetensors", "average.safetensors", "optimizer.safetensors", "progress.json"] {
        assert!(ck.join(f).is_file(), "checkpoint has {f}");
    }
    assert!(dir.join("checkpoints/ep0000300").is_dir(), "a periodic checkpoint");
}

/// The metrics without the columns that measure time.
fn strip_varying(metrics: &str) -> Vec<String> {
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    // Times and the process's resident memory differ between two runs of the same seed.
    let varying = ["perf/wall_seconds", "perf/updates_per_second", "perf/rss_mb"];
    let timed: Vec<usize> = header.iter().enumerate().filter(|(_, h)| varying.contains(h)).map(|(i, _)| i).collect();
    assert_eq!(timed.len(), varying.len(), "the timed and memory columns exist");
    metrics.lines().map(|l| l.split(',').enumerate().filter(|(i, _)| !timed.contains(i)).map(|(_, v)| v).collect::<Vec<_>>().join(",")).collect()
}

#[test]
fn the_same_seed_gives_the_same_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("c"));
    let args = ["--set", "protocol.train_episodes=200"];
    train(&a, &args);
    train(&b, &args);
    train(&c, &["--set", "protocol.train_episodes=200", "--set", "run.seed=2"]);
    let read = |d: &Path| strip_varying(&std::fs::read_to_string(d.join("metrics.csv")).unwrap());
    assert_eq!(read(&a), read(&b));
    assert_ne!(read(&a), read(&c), "another seed gives another run");
    assert_eq!(summary(&a)["test_success_rate"], summary(&b)["test_success_rate"]);
    assert_eq!(summary(&a)["test_chance_success_rate"], summary(&b)["test_chance_success_rate"], "chance is the same for a seed");
}

#[test]
fn resume_continues_from_the_last_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    train(&dir, &["--set", "protocol.train_episodes=200"]);
    let first = summary(&dir);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_learner"));
    let out = cmd
        .args(["train", "--local", "--quiet", "--resume", "--out", dir.to_str().unwrap(), "--set", "protocol.train_episodes=300"])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let second = summary(&dir);
    assert!(second["train_episodes"].as_u64().unwrap() >= 300);
    assert!(second["learner_updates"].as_u64().unwrap() > first["learner_updates"].as_u64().unwrap(), "updates continue counting");
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let episodes: Vec<&str> = metrics.lines().skip(1).map(|r| r.split(',').next().unwrap()).collect();
    assert_eq!(episodes, vec!["100", "200", "300"]);

    // Without --resume an existing run folder is refused.
    let out = Command::new(env!("CARGO_BIN_EXE_learner")).args(["train", "--local", "--out", dir.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("already holds a run; pass --resume"));
}

#[test]
fn without_a_terminal_progress_comes_as_plain_lines_at_each_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    // Not --quiet: the bar gives way to log lines by itself when stderr is a pipe.
    let out = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["train", "--local", "--out", dir.to_str().unwrap(), "--set", "protocol.train_episodes=200"])
        .args(tiny_args())
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains('\u{1b}'), "no terminal escapes in a pipe:\n{err:?}");
    let evals: Vec<&str> = err.lines().filter(|l| l.contains(" INFO evaluation episode=")).collect();
    assert_eq!(evals.len(), 2, "one line per evaluation:\n{err}");
    assert!(evals[0].contains("episode=100 eval_success=") && evals[1].contains("episode=200 "), "{evals:?}");
}

/// A single-process run of the tiny configuration on the planner map (two blocks), into `dir`.
fn tiny_on_planner(dir: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_learner"));
    cmd.args(["train", "--local", "--quiet", "--out", dir.to_str().unwrap()])
        .arg("--config")
        .arg(root().join("tests/fixtures/configs/tiny.toml"))
        .arg("--map")
        .arg(root().join("world/maps/example/two_blocks_planner.txt"))
        .env("RUST_LOG", "warn");
    cmd
}

/// A held-out split on a real run: the pictures of training never come from the held-out
/// condition family or seed range, the held-out goals are never training's goals, and the
/// tests draw exactly what they hold out.
#[test]
fn held_out_conditions_and_goals_never_appear_in_training() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut cmd = tiny_on_planner(&dir);
    cmd.args([
        "--set", "env.appearance=per_visit",
        "--set", "env.goal_condition=random",
        "--set", "env.held_out_families=[\"fog\", \"dusk\"]",
        "--set", "env.held_out_goals=0.25",
        "--set", "protocol.train_episodes=150",
        "--set", "protocol.test_episodes=40",
    ]);
    let out = cmd.output().expect("learner runs");
    assert!(out.status.success(), "training failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    assert_eq!(s["appearance"], "per_visit");
    let draws = &s["draws"];
    let held: Vec<u64> = s["held_out_goals"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert!(!held.is_empty());
    let goals = |split: &str| -> Vec<u64> { draws[split]["goals"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect() };
    let families = |split: &str| -> Vec<String> { draws[split]["families"].as_object().unwrap().keys().cloned().collect() };
    let seeds = |split: &str| (draws[split]["seed_min"].as_u64().unwrap(), draws[split]["seed_max"].as_u64().unwrap());
    let unseen_seeds = 1u64 << 32;

    // Training: no held-out goal, no held-out family, every seed below the unseen range.
    assert!(goals("train").iter().all(|g| !held.contains(g)), "train goals {:?} vs held out {held:?}", goals("train"));
    let train_families = families("train");
    assert!(!train_families.iter().any(|f| f == "fog" || f == "dusk"), "{train_families:?}");
    assert!(train_families.len() >= 3, "training drew its families: {train_families:?}");
    assert!(seeds("train").1 < unseen_seeds, "{:?}", seeds("train"));
    // The unseen-condition test: only held-out families, only unseen seeds, training's goals.
    assert_eq!(families("test_unseen_conditions"), vec!["dusk".to_string(), "fog".to_string()]);
    assert!(seeds("test_unseen_conditions").0 >= unseen_seeds);
    assert!(goals("test_unseen_conditions").iter().all(|g| !held.contains(g)));
    // The unseen-goal test: only held-out goals, training's conditions.
    assert!(goals("test_unseen_goals").iter().all(|g| held.contains(g)) && !goals("test_unseen_goals").is_empty());
    assert!(seeds("test_unseen_goals").1 < unseen_seeds);
    let cfg = random::run_config(&dir);
    for (key, split) in [("test_unseen_conditions", navrl::env::Split::UNSEEN_CONDITIONS), ("test_unseen_goals", navrl::env::Split::UNSEEN_GOALS)] {
        assert_eq!(s[key]["episodes"], 40, "{key}");
        // Chance on the split's own episodes, the same figure as the observed environment's.
        let chance = s[key]["chance_success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&chance), "{key}: {chance}");
        assert_eq!(chance, random::random_policy_on_the_test(&cfg, split), "{key}");
    }
}

#[test]
fn adaptive_exploration_trains_and_is_reported_as_such() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    train(&dir, &["--set", "exploration.exploration=adaptive", "--set", "protocol.train_episodes=200"]);
    let s = summary(&dir);
    assert_eq!(s["exploration"], "adaptive");
    assert!(s["learner_updates"].as_u64().unwrap() > 0);
}

/// Every `[augment]` lever on at once, on a world with two training pictures per place: the run
/// completes and logs the regulariser and the same-place objective.
#[test]
fn a_run_with_every_place_lever_on_completes_and_logs_their_losses() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut cmd = tiny_on_planner(&dir);
    cmd.args([
        "--set", "env.appearance=variants",
        "--set", "env.variants=2",
        "--set", "env.goal_condition=random",
        "--set", "env.held_out_goals=0.25",
        "--set", "augment.shift_px=2",
        "--set", "augment.brightness=0.1",
        "--set", "augment.contrast=0.2",
        "--set", "augment.gamma=0.2",
        "--set", "augment.noise_std=0.02",
        "--set", "augment.drac_weight=0.1",
        "--set", "augment.same_place_weight=0.1",
        "--set", "augment.same_place_nodes=4",
        "--set", "protocol.train_episodes=100",
        "--set", "protocol.test_episodes=20",
    ]);
    let out = cmd.output().expect("learner runs");
    assert!(out.status.success(), "training failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    assert!(s["learner_updates"].as_u64().unwrap() > 0);
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
    for name in ["losses/drac", "losses/same_place"] {
        let col = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name} in the header"));
        let v: f64 = last[col].parse().unwrap();
        assert!(v.is_finite() && v > 0.0, "{name} = {v}: the term ran and cost something");
    }
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(config.contains("[augment]") && config.contains("drac_weight = 0.1"), "the resolved config keeps the levers");
}

#[test]
fn a_bad_augment_key_is_refused_with_its_name() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    for (set, want) in [
        ("augment.contrast=1.5", "augment.contrast"),
        ("augment.drac_weight=1", "augment.drac_weight"),
        ("augment.same_place_weight=1", "env.appearance = \"variants\""),
        ("augment.apply_to=\"both_ways\"", "apply_to"),
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_learner"));
        cmd.args(["train", "--local", "--quiet", "--out", dir.to_str().unwrap()]).args(tiny_args()).args(["--set", set]).env("RUST_LOG", "warn");
        let out = cmd.output().expect("learner runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(want), "{set}: {err}");
        assert!(!err.contains("panicked"), "{set}: {err}");
        assert!(!dir.join("summary.json").exists(), "{set}: nothing written");
    }
}
