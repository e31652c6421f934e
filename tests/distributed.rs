//! The distributed mode with real processes: a learner and its actor processes over iceoryx2,
//! each test in its own run id (and so its own shared-memory domain), in temporary folders.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run_id(tag: &str) -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    format!("t{tag}-{}-{nanos:x}", std::process::id())
}

fn learner_cmd(dir: &Path, id: &str, episodes: u32) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_learner"));
    c.args(["train", "--quiet", "--actors", "2", "--run-id", id, "--out", dir.to_str().unwrap()])
        .arg("--config")
        .arg(root().join("tests/fixtures/configs/tiny.toml"))
        .arg("--map")
        .arg(root().join("shared/maps/example/map.toml"))
        .args(["--set", &format!("protocol.train_episodes={episodes}")])
        .env("RUST_LOG", "warn");
    c
}

/// Files of the run's shared-memory domain still on the machine.
/// Every learner start removes the residue of runs killed outright, whichever run they were;
/// the test that kills a learner to leave residue holds this for writing from the kill until
/// it has seen that residue, and every start holds it for reading until its clean-up is done
/// (its actors run), so that no other test's start cleans the residue before it is seen.
static STARTS: std::sync::RwLock<()> = std::sync::RwLock::new(());

fn starting() -> std::sync::RwLockReadGuard<'static, ()> {
    STARTS.read().unwrap_or_else(|e| e.into_inner())
}

/// Starts a learner that trains until stopped and waits until both its actors run.
fn spawn_learner(dir: &Path, id: &str) -> Child {
    let _start = starting();
    let learner = learner_cmd(dir, id, 1_000_000).stderr(Stdio::null()).spawn().unwrap();
    wait_for("actors to start", Duration::from_secs(60), || actor_pids(dir).len() == 2);
    learner
}

fn residue(id: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, id: &str, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().contains(id) {
                out.push(e.path());
            }
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&e.path(), id, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), id, &mut out);
    walk(Path::new("/tmp/iceoryx2"), id, &mut out);
    out
}

fn alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    let exists = unsafe { libc::kill(pid as i32, 0) == 0 };
    exists && !std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| s.contains(") Z "))
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: sending a signal to a process this test started.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

fn wait_for(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn actor_pids(dir: &Path) -> Vec<u32> {
    std::fs::read(dir.join("actors.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Vec<Option<u32>>>(&b).ok())
        .map(|v| v.into_iter().flatten().collect())
        .unwrap_or_default()
}

fn metric_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv")).map(|s| s.lines().count().saturating_sub(1)).unwrap_or(0)
}

fn wait_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(t.elapsed() < timeout, "the learner did not exit within {timeout:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn two_actors_feed_the_learner_and_leave_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("ok");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 200).output().unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for a in ["0", "1"] {
        let actor = &s["actors"][a];
        assert!(actor["trajectories"].as_u64().unwrap() > 10, "actor {a} sent trajectories: {s}");
        assert!(actor["max_version"].as_u64().unwrap() > actor["min_version"].as_u64().unwrap(), "actor {a} acted with advancing weights");
    }
    // The lag's size depends on scheduling (it is reported, not bounded); what must hold is that
    // no actor acted with weights newer than the learner's.
    let updates = s["learner_updates"].as_u64().unwrap();
    for a in ["0", "1"] {
        assert!(s["actors"][a]["max_version"].as_u64().unwrap() <= updates, "actor {a} is ahead of the learner: {s}");
    }
    assert!(s["policy_lag_mean"].as_f64().unwrap() >= 0.0);
    assert_eq!(s["transport"]["unknown_views"].as_u64(), Some(0), "{s}");
    // The map has a handful of distinct views: once the learner announced them, actors send
    // hashes, not pixels; and each actor timed how long new weights took to reach it.
    for a in ["0", "1"] {
        let p: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(format!("profile-actor-{a}.json"))).unwrap()).unwrap();
        let m = &p["measures"];
        let (full, hashed) = (m["views_sent_full"].as_u64().unwrap(), m["views_sent_as_hash"].as_u64().unwrap());
        assert!(hashed > 10 * full, "actor {a}: {full} views in full, {hashed} as hashes");
        assert!(m["weights_pickup_ms"]["count"].as_u64().unwrap() > 0 && m["weights_pickup_ms"]["median"].as_f64().unwrap() >= 0.0, "{m}");
    }
    assert_eq!(metric_rows(&dir), 2);
    let files = learner::train::tensorboard::read_dir(&dir).unwrap();
    let steps: Vec<i64> = files.iter().flat_map(|(_, e)| e).filter(|e| matches!(e.payload, learner::train::tensorboard::Payload::Scalars(_))).map(|e| e.step).collect();
    assert_eq!((files.len(), steps), (1, vec![100, 200]), "the distributed learner writes the TensorBoard scalars too");
    assert!(dir.join("checkpoints/latest").is_file() && dir.join("config.toml").is_file());
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn sigint_stops_every_process_with_a_checkpoint_and_no_residue() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("int");
    let mut learner = spawn_learner(&dir, &id);
    wait_for("a first evaluation", Duration::from_secs(120), || metric_rows(&dir) >= 1);
    let actors = actor_pids(&dir);
    signal(learner.id(), libc::SIGINT);
    let status = wait_exit(&mut learner, Duration::from_secs(15));
    assert_eq!(status.code(), Some(130), "an interrupted run exits with 130");
    assert!(dir.join("checkpoints/latest").is_file(), "a final checkpoint");
    for pid in actors {
        assert!(!alive(pid), "actor {pid} still running");
    }
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn a_killed_actor_is_replaced_and_training_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("kill");
    let mut learner = spawn_learner(&dir, &id);
    let victim = actor_pids(&dir)[0];
    signal(victim, libc::SIGKILL);
    wait_for("a replacement actor", Duration::from_secs(30), || {
        let p = actor_pids(&dir);
        p.len() == 2 && !p.contains(&victim)
    });
    let rows = metric_rows(&dir);
    wait_for("training to continue", Duration::from_secs(120), || metric_rows(&dir) >= rows + 2);
    assert!(learner.try_wait().unwrap().is_none(), "the learner keeps running");
    signal(learner.id(), libc::SIGINT);
    assert_eq!(wait_exit(&mut learner, Duration::from_secs(15)).code(), Some(130));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "perf/actor_restarts").unwrap();
    let last: f64 = csv.lines().last().unwrap().split(',').nth(col).unwrap().parse().unwrap();
    assert!(last >= 1.0, "the restart is counted");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn an_actor_with_another_layout_is_refused_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("lay");
    let mut learner = spawn_learner(&dir, &id);
    // Same run, but views of another width: another payload layout.
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap().replace("image_width = 86", "image_width = 90");
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, config).unwrap();
    let out = Command::new(root().join("target/release/actor"))
        .args(["--config", other.to_str().unwrap(), "--run-id", &id, "--actor-id", "7"])
        .output()
        .unwrap();
    signal(learner.id(), libc::SIGINT);
    wait_exit(&mut learner, Duration::from_secs(15));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("trajectories") && stderr.to_lowercase().contains("layout"), "{stderr}");
}

#[test]
fn a_killed_learner_takes_its_actors_down_and_the_next_start_cleans_up() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("dead");
    let mut learner = spawn_learner(&dir, &id);
    let actors = actor_pids(&dir);
    let killing = STARTS.write().unwrap_or_else(|e| e.into_inner());
    signal(learner.id(), libc::SIGKILL);
    let _ = learner.wait();
    wait_for("the actors to stop", Duration::from_secs(10), || actors.iter().all(|&p| !alive(p)));
    assert!(!residue(&id).is_empty(), "a killed run leaves residue (else this test shows nothing)");
    drop(killing);
    let dir2 = tmp.path().join("next");
    let out = learner_cmd(&dir2, &run_id("next"), 100).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(residue(&id).is_empty(), "the next start removed the killed run's residue: {:?}", residue(&id));
}
