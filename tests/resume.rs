//! Exact resume and full-disk-safe checkpoints, with the real binary in temporary folders: a
//! run SIGKILLed between two checkpoints and resumed writes the metrics of the same run
//! uninterrupted, on a fixed and on a `per_visit` world; a checkpoint of another configuration
//! is refused by file and field; a checkpoint that a full disk cuts short leaves the previous
//! one in place and training goes on.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The tiny configuration with evaluations between the checkpoints, so that a kill after a
/// checkpoint loses rows the resumed run must write again.
fn args(map: &str, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "--config".into(),
        root().join("tests/fixtures/configs/tiny.toml").display().to_string(),
        "--map".into(),
        root().join(map).display().to_string(),
    ];
    for kv in ["protocol.train_episodes=300", "protocol.checkpoint_every=100", "protocol.eval_every=50", "protocol.eval_episodes=20", "protocol.test_episodes=40"] {
        v.extend(["--set".to_string(), kv.to_string()]);
    }
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

fn learner(out: &Path, args: &[String]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_learner"));
    cmd.args(["train", "--local", "--quiet", "--out", out.to_str().unwrap()]).args(args).env("RUST_LOG", "warn");
    cmd
}

fn ok(mut cmd: Command) -> String {
    let out = cmd.output().expect("learner runs");
    assert!(out.status.success(), "training failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn rows(dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(dir.join("metrics.csv")).unwrap_or_default().lines().skip(1).filter_map(|l| l.split(',').next()?.parse().ok()).collect()
}

fn latest(dir: &Path) -> Option<String> {
    Some(std::fs::read_to_string(dir.join("checkpoints/latest")).ok()?.trim().to_string())
}

/// The metrics without the columns that measure time or the process's memory.
fn strip_varying(metrics: &str) -> Vec<String> {
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let varying = ["perf/wall_seconds", "perf/updates_per_second", "perf/rss_mb"];
    let timed: Vec<usize> = header.iter().enumerate().filter(|(_, h)| varying.contains(h)).map(|(i, _)| i).collect();
    assert_eq!(timed.len(), varying.len(), "the timed and memory columns exist");
    metrics.lines().map(|l| l.split(',').enumerate().filter(|(i, _)| !timed.contains(i)).map(|(_, v)| v).collect::<Vec<_>>().join(",")).collect()
}

/// summary.json without its timing and memory fields.
fn summary(dir: &Path) -> serde_json::Value {
    let mut s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for k in ["wall_seconds", "peak_rss_mb", "work"] {
        s.as_object_mut().unwrap().remove(k).expect("summary field");
    }
    s
}

/// A delay drawn from the clock, printed so that a failure can be looked into.
fn random_delay(max_ms: u64) -> Duration {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos() as u64;
    let ms = nanos % max_ms;
    eprintln!("killing {ms} ms after the evaluation row past the first checkpoint");
    Duration::from_millis(ms)
}

/// Runs `args` uninterrupted in one folder, and in another SIGKILLed at a random moment after
/// the first checkpoint, then resumed; both must write the same metrics and summary.
fn killed_and_resumed_matches_uninterrupted(map: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let args = args(map, extra);
    ok(learner(&a, &args));

    let mut child: Child = learner(&b, &args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    wait_for("the first checkpoint", Duration::from_secs(300), || latest(&b).is_some());
    // After the first evaluation past the checkpoint, so that the kill always falls between
    // two checkpoints with rows the checkpoint does not hold, then at a random moment.
    wait_for("a row past the first checkpoint", Duration::from_secs(300), || rows(&b).iter().any(|&r| r > 100));
    std::thread::sleep(random_delay(400));
    assert!(child.try_wait().unwrap().is_none(), "the run ended before it was killed; make it longer");
    child.kill().unwrap();
    child.wait().unwrap();
    let at = latest(&b).expect("a checkpoint");
    let point: u64 = at.trim_start_matches("ep").parse().unwrap();
    let lost: Vec<u64> = rows(&b).into_iter().filter(|&r| r > point).collect();
    eprintln!("killed with {at} the latest checkpoint and rows {lost:?} past it");
    assert!(!b.join("summary.json").exists() && point < 300, "killed mid-run");
    let ck = b.join("checkpoints").join(&at);
    for f in ["trainer.bin", "actor.bin", "replay.bin"] {
        assert!(ck.join(f).is_file(), "{at} holds {f}");
    }
    if point > 100 {
        assert!(!b.join("checkpoints/ep0000100/replay.bin").exists(), "only the latest checkpoint keeps the replay");
    }

    let mut resume = Command::new(env!("CARGO_BIN_EXE_learner"));
    resume.args(["train", "--local", "--quiet", "--resume", "--out", b.to_str().unwrap()]).env("RUST_LOG", "warn");
    ok(resume);
    let metrics = |d: &Path| strip_varying(&std::fs::read_to_string(d.join("metrics.csv")).unwrap());
    assert_eq!(rows(&a), (1..=6).map(|i| i * 50).collect::<Vec<_>>());
    assert_eq!(metrics(&a), metrics(&b), "the resumed run's metrics are the uninterrupted run's");
    assert_eq!(summary(&a), summary(&b), "and so are its final tests, counters and draws");
}

#[test]
fn a_run_killed_between_checkpoints_and_resumed_writes_the_metrics_of_the_uninterrupted_run() {
    killed_and_resumed_matches_uninterrupted("world/maps/example/map.toml", &[]);
}

#[test]
fn a_per_visit_run_killed_between_checkpoints_and_resumed_writes_the_metrics_of_the_uninterrupted_run() {
    killed_and_resumed_matches_uninterrupted("world/maps/example/two_blocks_planner.txt", &["--set", "env.appearance=per_visit"]);
}

#[test]
fn a_checkpoint_of_another_configuration_is_refused_by_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let args = args("world/maps/example/map.toml", &["--set", "protocol.train_episodes=100"]);
    ok(learner(&dir, &args));
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    for (kv, file, want) in [
        ("actor.envs=2", "actor.bin", "environment copies: saved with 4, but actor.envs is 2"),
        ("learner.replay_capacity=10", "replay.bin", "trajectories: "),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_learner"))
            .args(["train", "--local", "--quiet", "--resume", "--out", dir.to_str().unwrap(), "--set", "protocol.train_episodes=200", "--set", kv])
            .env("RUST_LOG", "warn")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{kv}: {err}");
        assert!(err.contains(&format!("checkpoints/ep0000100/{file}: {want}")), "{kv}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(std::fs::read_to_string(dir.join("metrics.csv")).unwrap(), metrics, "{kv}: metrics.csv untouched");
    }
}

/// Runs a training in a mount namespace of its own, its run folder on a small tmpfs that a
/// filler file fills once the first checkpoint is written; the filler is removed once the run
/// has warned that a checkpoint could not be written. Writes what it saw into `out`: the
/// checkpoint folder's listing and `latest` at the failure, the exit status and the run folder.
const FULL_DISK: &str = r#"
mount -t tmpfs -o size=16m tmpfs "$DISK" || { echo "cannot mount a tmpfs in a user namespace" >&2; exit 97; }
"$LEARNER" "$@" --out "$DISK/run" 2> "$OUT/log" &
pid=$!
i=0
until [ -f "$DISK/run/checkpoints/latest" ]; do
  i=$((i+1)); if [ $i -gt 6000 ]; then kill $pid; echo "no first checkpoint" >&2; exit 98; fi; sleep 0.05
done
dd if=/dev/zero of="$DISK/filler" bs=4096 2>/dev/null
# Room for metrics rows and event records, none for a checkpoint.
truncate -s -64K "$DISK/filler"
i=0
until grep -q "could not write the checkpoint" "$OUT/log"; do
  i=$((i+1)); if [ $i -gt 6000 ] || ! kill -0 $pid 2>/dev/null; then kill $pid 2>/dev/null; echo "no checkpoint failed" >&2; exit 99; fi; sleep 0.05
done
ls -a "$DISK/run/checkpoints" > "$OUT/listing"
cat "$DISK/run/checkpoints/latest" > "$OUT/latest"
rm "$DISK/filler"
wait $pid
echo $? > "$OUT/rc"
cp -a "$DISK/run" "$OUT/run"
"#;

#[test]
fn a_checkpoint_a_full_disk_cuts_short_leaves_the_previous_one_and_training_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let (disk, out) = (tmp.path().join("disk"), tmp.path().join("out"));
    std::fs::create_dir_all(&disk).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let mut cmd = Command::new("unshare");
    // A user and mount namespace of its own: root there may mount a tmpfs, as any user may.
    cmd.args(["--user", "--map-root-user", "--mount", "sh", "-c", FULL_DISK, "sh", "train", "--local", "--quiet"])
        .args(args("world/maps/example/map.toml", &["--set", "protocol.train_episodes=300"]))
        .env("DISK", &disk)
        .env("OUT", &out)
        .env("LEARNER", env!("CARGO_BIN_EXE_learner"))
        .env("RUST_LOG", "warn");
    let res = cmd.output().unwrap_or_else(|e| panic!("this test needs unshare(1) (util-linux) to make a small disk: {e}"));
    let said = String::from_utf8_lossy(&res.stderr);
    let log = std::fs::read_to_string(out.join("log")).unwrap_or_default();
    assert!(res.status.success(), "the namespace script failed ({:?}): {said}\nlearner log:\n{log}\n(user namespaces must be allowed: unshare --user --map-root-user --mount)", res.status.code());
    eprintln!("{log}");
    // The checkpoint of 200 could not be written: said once, with the path and the OS error.
    let warning = log.lines().find(|l| l.contains("could not write the checkpoint")).unwrap();
    assert!(warning.contains("episode 200") && warning.contains("checkpoints/.ep0000200.partial/") && warning.contains("No space left on device"), "{warning}");
    assert!(warning.contains("tries again at episode 300"), "{warning}");
    // At that moment: the previous checkpoint is the latest, and nothing partial is left.
    assert_eq!(std::fs::read_to_string(out.join("latest")).unwrap().trim(), "ep0000100");
    let listing = std::fs::read_to_string(out.join("listing")).unwrap();
    assert!(!listing.contains("partial") && listing.contains("ep0000100"), "{listing}");
    // Training went on, the space came back, the next checkpoints were written, exit 0.
    assert_eq!(std::fs::read_to_string(out.join("rc")).unwrap().trim(), "0", "{log}");
    let run = out.join("run");
    assert_eq!(rows(&run), vec![50, 100, 150, 200, 250, 300], "no row lost");
    assert!(run.join("summary.json").is_file() && run.join("checkpoints/ep0000300").is_dir());
    assert!(!run.join("checkpoints/ep0000200").exists());
    // The checkpoint that stood in for the failed one loads and evaluates.
    let e = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["eval", "--checkpoint", run.join("checkpoints/ep0000100").to_str().unwrap(), "--episodes", "5", "--out", tmp.path().join("eval").to_str().unwrap()])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
}

/// As [`FULL_DISK`], but the filler takes every byte and stays until the run has stopped; then
/// it is removed and the run resumed on the same disk.
const FULL_DISK_TO_THE_END: &str = r#"
mount -t tmpfs -o size=16m tmpfs "$DISK" || { echo "cannot mount a tmpfs in a user namespace" >&2; exit 97; }
"$LEARNER" "$@" --out "$DISK/run" 2> "$OUT/log" &
pid=$!
i=0
until [ -f "$DISK/run/checkpoints/latest" ]; do
  i=$((i+1)); if [ $i -gt 6000 ]; then kill $pid; echo "no first checkpoint" >&2; exit 98; fi; sleep 0.05
done
dd if=/dev/zero of="$DISK/filler" bs=4096 2>/dev/null
wait $pid
echo $? > "$OUT/rc"
cat "$DISK/run/checkpoints/latest" > "$OUT/latest"
cp "$DISK/run/metrics.csv" "$OUT/metrics-at-stop.csv"
rm "$DISK/filler"
"$LEARNER" train --local --quiet --resume --out "$DISK/run" 2> "$OUT/log-resume"
echo $? > "$OUT/rc-resume"
cp -a "$DISK/run" "$OUT/run"
"#;

#[test]
fn a_disk_too_full_for_the_results_stops_the_run_cleanly_and_it_resumes_once_space_is_back() {
    let tmp = tempfile::tempdir().unwrap();
    let (disk, out) = (tmp.path().join("disk"), tmp.path().join("out"));
    std::fs::create_dir_all(&disk).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let res = Command::new("unshare")
        .args(["--user", "--map-root-user", "--mount", "sh", "-c", FULL_DISK_TO_THE_END, "sh", "train", "--local", "--quiet"])
        .args(args("world/maps/example/map.toml", &[]))
        .env("DISK", &disk)
        .env("OUT", &out)
        .env("LEARNER", env!("CARGO_BIN_EXE_learner"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap_or_else(|e| panic!("this test needs unshare(1) (util-linux) to make a small disk: {e}"));
    let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap_or_default();
    let log = read("log");
    assert!(res.status.success(), "the namespace script failed ({:?}): {}\nlearner log:\n{log}\n(user namespaces must be allowed: unshare --user --map-root-user --mount)", res.status.code(), String::from_utf8_lossy(&res.stderr));
    eprintln!("{log}");
    // A write of the results failed: status 1, one error naming a file and the OS error.
    assert_eq!(read("rc").trim(), "1", "{log}");
    let error = log.lines().find(|l| l.starts_with("error: ")).unwrap_or_else(|| panic!("an error line: {log}"));
    assert!(error.contains("No space left on device") && error.contains("/disk/run/"), "{error}");
    assert!(!log.contains("panicked"), "{log}");
    // Whole rows only, and the checkpoint before the disk filled is the latest.
    let at_stop = read("metrics-at-stop.csv");
    let columns = at_stop.lines().next().map_or(0, |h| h.split(',').count());
    assert!(columns > 1 && at_stop.lines().all(|l| l.split(',').count() == columns), "{at_stop}");
    assert_eq!(read("latest").trim(), "ep0000100");
    // Once space is back the run resumes and completes.
    assert_eq!(read("rc-resume").trim(), "0", "{}", read("log-resume"));
    let run = out.join("run");
    assert_eq!(rows(&run), vec![50, 100, 150, 200, 250, 300]);
    assert!(run.join("summary.json").is_file());
}
