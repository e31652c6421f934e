//! The distributed mode with real processes: a learner and its actor processes over iceoryx2,
//! each test in its own run id (and so its own shared-memory domain), in temporary folders.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/random.rs"]
mod random;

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
        .arg(root().join("world/maps/example/map.toml"))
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

/// How long an interrupted learner may take to stop its actors, write its checkpoint and exit:
/// what is tested is that it exits, not how fast, and a loaded 2-core machine takes several
/// times an idle one's few seconds.
const STOP_TIMEOUT: Duration = Duration::from_secs(60);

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
    assert_eq!(s["train_episodes"].as_u64(), Some(200), "exactly the protocol's count, episodes in flight left out: {s}");
    // The work floor: the CPU time of the learner and its actors over the cores, which no run
    // can beat.
    let w = &s["work"];
    let (cpu, floor, wall) = (w["cpu_seconds"].as_f64().unwrap(), w["floor_seconds"].as_f64().unwrap(), w["wall_seconds"].as_f64().unwrap());
    assert!(cpu > 0.0 && floor > 0.0 && floor <= wall * 1.05 + 0.1, "{w}");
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
fn an_evaluating_actor_leaves_its_share_to_the_other_and_every_batch_stays_whole() {
    // Evaluations every 10 episodes keep one of the two actors evaluating much of the time.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("share");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 200).args(["--set", "protocol.eval_every=10", "--set", "protocol.eval_episodes=50"]).output().unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = json(&dir.join("summary.json"));
    let evaluations = actor_evaluations(&dir);
    assert!(evaluations >= 20, "the actors ran the 20 periodic evaluations and the final test: {evaluations}");
    // One on-policy update of 4 trajectories and 4 replay updates per iteration: 250 updates for
    // 200 one-trajectory episodes when every batch is whole. Batches of the other actor's 2
    // alone while one evaluates would make up to twice the iterations (386 updates, measured).
    let updates = s["learner_updates"].as_u64().unwrap();
    assert!(updates <= 280, "{updates} updates for 200 episodes: batches went short while actors evaluated");
    assert_eq!(metric_rows(&dir), 20, "every row written");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn actors_a_share_ahead_keep_acting_while_the_learner_trains() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("ahead");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 200).args(["--set", "distributed.shares_ahead=1", "--set", "distributed.auto_split=false"]).output().unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["train_episodes"].as_u64(), Some(200), "{s}");
    let updates = s["learner_updates"].as_u64().unwrap();
    for a in ["0", "1"] {
        let actor = &s["actors"][a];
        assert!(actor["max_version"].as_u64().unwrap() > actor["min_version"].as_u64().unwrap(), "actor {a} took new weights: {s}");
        assert!(actor["max_version"].as_u64().unwrap() <= updates, "actor {a} is ahead of the learner: {s}");
    }
    // Shares acted while the learner trained reach their on-policy update with older weights:
    // the lag is above 0. How far above depends on
    // scheduling (steps that finish several trajectories leave a backlog); it stays a small
    // part of the run.
    let lag = s["policy_lag_mean"].as_f64().unwrap();
    assert!(lag > 0.0 && lag < updates as f64 / 4.0, "mean policy lag {lag} over {updates} updates with one share ahead: {s}");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn the_auto_split_times_every_candidate_and_switches_between_them_without_losing_a_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("split");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 300)
            .args(["--set", "learner.threads=2", "--set", "distributed.split_window_s=0.05", "--set", "distributed.split_probe_every_s=0.2"])
            .output()
            .unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = json(&dir.join("summary.json"));
    let probes = s["split_probes"].as_array().unwrap();
    assert!(!probes.is_empty(), "{s}");
    let candidates = [(2, 0), (2, 1), (1, 1)];
    let pair = |v: &serde_json::Value| (v["learner_threads"].as_u64().unwrap(), v["shares_ahead"].as_u64().unwrap());
    for p in probes {
        let timed: Vec<(u64, u64)> = p["timed"].as_array().unwrap().iter().map(pair).collect();
        assert_eq!(timed, candidates, "every candidate timed, in preference order: {p}");
        for t in p["timed"].as_array().unwrap() {
            assert!(t["seconds"].as_f64().unwrap() >= 0.1 && t["updates"].as_u64().unwrap() > 0, "two windows of at least 0.05 s each, with updates: {p}");
        }
        assert!(candidates.contains(&pair(&p["chosen"])), "{p}");
    }
    // Each candidate ran, and the time in each adds up to the run's.
    let uses = s["split_uses"].as_array().unwrap();
    assert_eq!(uses.iter().map(pair).collect::<Vec<_>>(), candidates, "{s}");
    let used: f64 = uses.iter().map(|u| u["seconds"].as_f64().unwrap()).sum();
    let wall = s["wall_seconds"].as_f64().unwrap();
    assert!(used > 0.0 && used <= wall + 1.0, "{used} s in splits, {wall} s of run");
    assert!(candidates.contains(&pair(&s["split"])), "{s}");
    // Switching between lock-step and acting ahead loses nothing and runs no actor ahead of the
    // learner's weights.
    assert_eq!(s["train_episodes"].as_u64(), Some(300), "{s}");
    assert_eq!(metric_rows(&dir), 3, "every row written");
    let updates = s["learner_updates"].as_u64().unwrap();
    for a in ["0", "1"] {
        assert!(s["actors"][a]["max_version"].as_u64().unwrap() <= updates, "actor {a} is ahead of the learner: {s}");
    }
    assert!(s["policy_lag_mean"].as_f64().unwrap() > 0.0, "some shares were acted ahead: {s}");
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
    let status = wait_exit(&mut learner, STOP_TIMEOUT);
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
    assert_eq!(wait_exit(&mut learner, STOP_TIMEOUT).code(), Some(130));
    assert!(last_value(&dir, "perf/actor_restarts") >= 1.0, "the restart is counted");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

fn last_value(dir: &Path, column: &str) -> f64 {
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == column).unwrap_or_else(|| panic!("no column {column}"));
    csv.lines().last().unwrap().split(',').nth(col).unwrap().parse().unwrap()
}

fn stopped(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| s.contains(") T "))
}

#[test]
fn a_hung_actor_is_a_straggler_then_replaced_and_training_goes_on_meanwhile() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("hung");
    let start = starting();
    let mut learner = learner_cmd(&dir, &id, 1_000_000)
        .args(["--set", "distributed.straggler_timeout_s=1", "--set", "distributed.hung_actor_timeout_s=20"])
        .args(["--set", "protocol.eval_every=20", "--set", "protocol.eval_episodes=10"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("actors to start", Duration::from_secs(60), || actor_pids(&dir).len() == 2);
    drop(start);
    wait_for("the first rows", Duration::from_secs(120), || metric_rows(&dir) >= 2);
    let victim = actor_pids(&dir)[0];
    signal(victim, libc::SIGSTOP);
    let rows = metric_rows(&dir);
    // Rows (training and evaluations) go on while the victim is stopped and not yet replaced:
    // an evaluation it held is issued again once it is overdue (10 s at least).
    wait_for("rows while an actor is stopped", Duration::from_secs(60), || {
        assert!(actor_pids(&dir).contains(&victim) || metric_rows(&dir) >= rows + 2, "replaced before the other actor's rows came");
        metric_rows(&dir) >= rows + 2
    });
    if actor_pids(&dir).contains(&victim) {
        assert!(stopped(victim), "the victim is still stopped while the rows come");
    }
    wait_for("the hung actor's replacement", Duration::from_secs(90), || {
        let p = actor_pids(&dir);
        p.len() == 2 && !p.contains(&victim)
    });
    assert!(!alive(victim), "the hung actor was killed");
    let rows = metric_rows(&dir);
    wait_for("training to go on", Duration::from_secs(120), || metric_rows(&dir) >= rows + 2);
    assert!(learner.try_wait().unwrap().is_none(), "the learner keeps running");
    signal(learner.id(), libc::SIGINT);
    assert_eq!(wait_exit(&mut learner, STOP_TIMEOUT).code(), Some(130));
    assert!(last_value(&dir, "perf/stragglers") >= 1.0, "the straggler is counted");
    assert!(last_value(&dir, "perf/actor_restarts") >= 1.0, "the replacement is counted");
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
    // A process of the same user can read the secret from an actor's environment (the threat
    // model says so); with it, the other layout is what refuses it.
    let secret = run_secret(actor_pids(&dir)[0]);
    // The actor binary of the same build as the learner (cargo puts both in one folder).
    let actor = Path::new(env!("CARGO_BIN_EXE_learner")).with_file_name("actor");
    let out = Command::new(actor)
        .args(["--config", other.to_str().unwrap(), "--run-id", &id, "--actor-id", "7"])
        .env(navrl::protocol::secret::RUN_SECRET_ENV, &secret)
        .output()
        .unwrap();
    signal(learner.id(), libc::SIGINT);
    wait_exit(&mut learner, STOP_TIMEOUT);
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
    // The actors may still be starting (loading libtorch, building the world), which on a
    // loaded 2-core machine takes seconds of its own before they can act on the SIGTERM.
    wait_for("the actors to stop", Duration::from_secs(30), || actors.iter().all(|&p| !alive(p)));
    assert!(!residue(&id).is_empty(), "a killed run leaves residue (else this test shows nothing)");
    drop(killing);
    let dir2 = tmp.path().join("next");
    let out = learner_cmd(&dir2, &run_id("next"), 100).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(residue(&id).is_empty(), "the next start removed the killed run's residue: {:?}", residue(&id));
}

/// The run's secret, from the environment of one of its processes.
fn run_secret(pid: u32) -> String {
    let env = std::fs::read(format!("/proc/{pid}/environ")).unwrap();
    let key = format!("{}=", navrl::protocol::secret::RUN_SECRET_ENV);
    env.split(|&b| b == 0)
        .find_map(|kv| String::from_utf8_lossy(kv).strip_prefix(&key).map(str::to_owned))
        .unwrap_or_else(|| panic!("process {pid} has no {key}"))
}

fn cmdline(pid: u32) -> String {
    String::from_utf8_lossy(&std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default()).replace('\0', " ")
}

/// A would-be actor that read the run id off `ps`: it opens the services it can name in the
/// run's own shared-memory domain and checks whether the learner is on the other end.
fn reaches_the_learner(dir: &Path, scope: &str, run_id: &str) -> bool {
    use navrl::protocol::{self, channels, TrajectoryPublisher};
    let mut l = navrl::config::ConfigLoader::new();
    l.file(&dir.join("config.toml")).unwrap();
    let cfg = l.finish().unwrap();
    let node = protocol::create_node("intruder", &channels::domain(run_id).unwrap()).unwrap();
    let publisher = TrajectoryPublisher::new(&node, &channels::trajectory_channel(&cfg, scope), 77, 1).unwrap();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(2) {
        if publisher.learner_connected() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn the_run_id_from_ps_does_not_open_the_runs_services() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("sec");
    let mut learner = spawn_learner(&dir, &id);
    let actors = actor_pids(&dir);
    // What `ps` shows: the run id is there, the secret is not.
    let secret = run_secret(actors[0]);
    for pid in actors.iter().copied().chain([learner.id()]) {
        let line = cmdline(pid);
        assert!(line.contains(&id) || pid == learner.id(), "{line}");
        assert!(!line.contains(&secret), "the secret is on the command line of {pid}: {line}");
    }
    assert_eq!(run_secret(actors[1]), secret, "both actors got the run's secret");
    // With the run id alone, a process names services nobody else uses.
    assert!(!reaches_the_learner(&dir, &id, &id), "the run id alone reached the learner");
    // The same process with the secret does reach it (so the check above can fail).
    assert!(reaches_the_learner(&dir, &navrl::protocol::secret::scope(&id, &secret), &id));
    // Other users cannot open the run's files at all: none has a group or other permission bit.
    use std::os::unix::fs::PermissionsExt;
    let files = residue(&id);
    assert!(!files.is_empty(), "the running run has files in /dev/shm");
    for f in files.iter().filter(|f| f.is_file()) {
        let mode = std::fs::metadata(f).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{} is open to group or others: {mode:o}", f.display());
    }
    signal(learner.id(), libc::SIGINT);
    assert_eq!(wait_exit(&mut learner, STOP_TIMEOUT).code(), Some(130));
}

#[test]
fn a_hostile_actor_is_refused_counted_and_training_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("hos");
    // Actor 1 is the hostile stand-in; actor 0 is a real actor.
    let bin = Path::new(env!("CARGO_BIN_EXE_learner")).parent().unwrap().to_path_buf();
    let wrapper = tmp.path().join("actor-or-hostile.sh");
    let script = format!(
        "#!/bin/sh\ncase \" $* \" in *\" --actor-id 1 \"*) exec '{}' hostile-source \"$@\" --count 3 ;; *) exec '{}' \"$@\" ;; esac\n",
        bin.join("navrl-bridge").display(),
        bin.join("actor").display()
    );
    std::fs::write(&wrapper, script).unwrap();
    std::fs::set_permissions(&wrapper, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 900)
            .args(["--set", "distributed.trajectories_per_version=0"])
            .env("NAVRL_ACTOR_BIN", &wrapper)
            .output()
            .unwrap()
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let refused = &s["refused"];
    // Every kind the hostile source sends, three times each, is refused for its reason.
    let hostile = &refused["by_actor"]["1"];
    for reason in ["action", "mu_invalid", "mu_sum", "mu_taken", "reward", "flag", "terminal_not_last", "episode", "view_slot", "sequence", "layout"] {
        assert_eq!(hostile[reason].as_u64(), Some(3), "{reason}: {refused}");
    }
    assert_eq!(refused["by_actor"]["9999"]["unknown_actor"].as_u64(), Some(3), "{refused}");
    assert_eq!(refused["total"].as_u64(), Some(36), "{refused}");
    // Its honest trajectories (one after each kind) were taken in; none of the refused were.
    assert_eq!(s["actors"]["1"]["trajectories"].as_u64(), Some(12), "{s}");
    assert!(stderr.contains("actor 1 keeps sending bad trajectories"), "the log names the offender: {stderr}");
    // The real actor alone still trains an agent well above chance (a tiny distributed run
    // with one actor reached 0.46 to 0.7 here against a random policy's 0.06).
    let random = random::random_policy_success(&root());
    let trained = s["test_success_rate"].as_f64().unwrap();
    assert!(trained >= random + 0.3, "test success {trained} is not clearly above a random policy's {random}");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn bench_protocol_pairs_time_both_modes_each_in_its_own_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let status = {
        let _start = starting();
        Command::new(env!("CARGO_BIN_EXE_learner"))
            .args(["bench", "protocol", "--pairs", "2", "--out", out.to_str().unwrap()])
            .arg("--config")
            .arg(root().join("tests/fixtures/configs/tiny.toml"))
            .arg("--map")
            .arg(root().join("world/maps/example/map.toml"))
            .args(["--set", "protocol.train_episodes=12", "--set", "protocol.eval_every=6", "--set", "protocol.eval_episodes=4", "--set", "protocol.test_episodes=4"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .status()
            .unwrap()
    };
    assert!(status.success());
    // Every run of every pair keeps its own folder, with exactly the protocol's episodes.
    for pair in ["pair1", "pair2"] {
        for mode in ["local", "2-actor"] {
            let run = out.join(format!("{pair}-{mode}"));
            let s: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
            assert_eq!(s["train_episodes"].as_u64(), Some(12), "{}: {s}", run.display());
        }
    }
    let b: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("bench.json")).unwrap()).unwrap();
    assert!(b.get("protocol").is_none(), "with --pairs there is no lone distributed run");
    let ratios: Vec<f64> = b["protocol_pairs"]["ratios"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    assert_eq!(ratios.len(), 2);
    let runs = b["protocol_pairs"]["runs"].as_array().unwrap();
    // Alternating order: the single-process run first, then the distributed one first.
    let modes: Vec<&str> = runs.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["local", "2-actor", "2-actor", "local"]);
    let wall = |i: usize| runs[i]["wall_seconds"].as_f64().unwrap();
    assert!((ratios[0] - wall(0) / wall(1)).abs() < 1e-9 && (ratios[1] - wall(3) / wall(2)).abs() < 1e-9, "{ratios:?}");
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// The first column of every metrics row: the points the rows stand for.
fn row_points(dir: &Path) -> Vec<u64> {
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect()
}

/// Evaluations the actors of a finished run ran for the learner (their profiles).
fn actor_evaluations(dir: &Path) -> u64 {
    ["0", "1"].iter().map(|a| json(&dir.join(format!("profile-actor-{a}.json")))["measures"]["evaluations"].as_u64().unwrap()).sum()
}

#[test]
fn evaluations_on_the_actors_give_the_learners_own_results_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("evl");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 200)
            .args(["--set", "protocol.eval_episodes=20", "--set", "protocol.test_episodes=30", "--set", "env.held_out_goals=0.2"])
            .output()
            .unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = json(&dir.join("summary.json"));
    // Evaluation episodes are neither counted nor trained on: they never travel as trajectories.
    assert_eq!(s["train_episodes"].as_u64(), Some(200), "{s}");
    assert_eq!(row_points(&dir), [100, 200], "one row per evaluation point, in order");
    assert!(s["test_unseen_goals"].is_object(), "the world holds a goal out: two final test splits: {s}");
    // Two periodic evaluations and two final test splits, all on the actors.
    assert_eq!(actor_evaluations(&dir), 4);
    // The single-process evaluation of the final checkpoint (the weights the final tests ran
    // with), on the same seeds: the same bits.
    for (split, key) in [("seen", None), ("unseen_goals", Some("test_unseen_goals"))] {
        let eval_dir = tmp.path().join(format!("eval-{split}"));
        // One libtorch thread, as the actors evaluate (distributed.actor_threads = 1): a thread
        // count can change libtorch's rounding.
        let status = Command::new(env!("CARGO_BIN_EXE_learner"))
            .args(["eval", "--checkpoint", dir.to_str().unwrap(), "--split", split, "--threads", "1", "--out", eval_dir.to_str().unwrap()])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        let e = json(&eval_dir.join("eval.json"));
        let (success, ret, len) = match key {
            None => (&s["test_success_rate"], &s["test_mean_return"], &s["test_mean_length"]),
            Some(k) => (&s[k]["success_rate"], &s[k]["mean_return"], &s[k]["mean_length"]),
        };
        assert_eq!(e["episodes"].as_u64(), Some(30));
        assert_eq!((&e["success_rate"], &e["mean_return"], &e["mean_length"]), (success, ret, len), "{split}: actors {s} vs learner {e}");
    }
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn an_actor_killed_mid_evaluation_has_its_evaluation_run_elsewhere_and_rows_stay_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let log = tmp.path().join("learner.log");
    let id = run_id("kev");
    let start = starting();
    // Evaluations long beside training (50 episodes every 20). The learner logs each request
    // it issues, with its actor; that actor is killed as the line appears, so the kill lands
    // in its evaluation however fast or loaded the machine is.
    let mut learner = learner_cmd(&dir, &id, 400)
        .args(["--set", "protocol.eval_every=20", "--set", "protocol.eval_episodes=50", "--set", "protocol.test_episodes=20"])
        .env("RUST_LOG", "warn,learner::distributed::evals=debug")
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    wait_for("actors to start", Duration::from_secs(60), || actor_pids(&dir).len() == 2);
    drop(start);
    let text = || std::fs::read_to_string(&log).unwrap_or_default();
    let reissued = || text().contains("the actor evaluating died; issuing the evaluation again");
    let (mut kills, mut seen) = (0, 0);
    let began = Instant::now();
    while !reissued() && kills < 5 && learner.try_wait().unwrap().is_none() {
        assert!(began.elapsed() < Duration::from_secs(300), "no evaluation was issued in 5 minutes");
        let log_now = text();
        let issued: Vec<&str> = log_now.lines().filter(|l| l.contains("evaluation issued")).collect();
        if let Some(line) = issued.get(seen) {
            seen += 1;
            let actor: usize = line.split("actor=").nth(1).and_then(|r| r.split(' ').next()).and_then(|a| a.parse().ok()).unwrap_or_else(|| panic!("no actor in {line}"));
            let pids: Vec<Option<u32>> = std::fs::read(dir.join("actors.json")).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
            if let Some(Some(victim)) = pids.get(actor) {
                signal(*victim, libc::SIGKILL);
                kills += 1;
            }
            // Give the supervisor time to see the death before the next request.
            std::thread::sleep(Duration::from_millis(500));
        } else {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    assert!(reissued(), "no kill landed in an evaluation in {kills} kills: the test shows nothing");
    let status = wait_exit(&mut learner, Duration::from_secs(300));
    assert!(status.success(), "{}", std::fs::read_to_string(&log).unwrap());
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["train_episodes"].as_u64(), Some(400), "{s}");
    let want: Vec<u64> = (1..=20).map(|k| k * 20).collect();
    assert_eq!(row_points(&dir), want, "every point's row, once, in order");
    assert!(residue(&id).is_empty(), "shared-memory residue: {:?}", residue(&id));
}

#[test]
fn evaluations_in_the_learner_stay_available() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("evn");
    let out = {
        let _start = starting();
        learner_cmd(&dir, &id, 100).args(["--set", "distributed.eval_on_actors=false", "--set", "protocol.test_episodes=20"]).output().unwrap()
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(json(&dir.join("summary.json"))["train_episodes"].as_u64(), Some(100));
    assert_eq!(row_points(&dir), [100]);
    assert_eq!(actor_evaluations(&dir), 0, "the learner evaluated itself");
}

#[test]
fn a_learner_killed_while_evaluations_are_out_resumes_them_with_the_weights_of_their_points() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let id = run_id("kpe");
    let extra = ["--set", "protocol.eval_every=50", "--set", "protocol.checkpoint_every=100", "--set", "protocol.test_episodes=20"];
    let start = starting();
    let mut learner = learner_cmd(&dir, &id, 300).args(extra).stderr(Stdio::null()).spawn().unwrap();
    wait_for("actors to start", Duration::from_secs(60), || actor_pids(&dir).len() == 2);
    drop(start);
    // The row of 100 is taken as the checkpoint of 100 is written, so that evaluation is always
    // out at the checkpoint; the kill comes at once, mostly before its report.
    let latest = dir.join("checkpoints/latest");
    wait_for("the checkpoint of 100", Duration::from_secs(300), || std::fs::read_to_string(&latest).is_ok_and(|s| s.trim() == "ep0000100"));
    let killing = STARTS.write().unwrap_or_else(|e| e.into_inner());
    signal(learner.id(), libc::SIGKILL);
    let _ = learner.wait();
    let evals = dir.join("checkpoints/ep0000100/evals.bin");
    assert!(evals.is_file(), "the checkpoint holds the evaluations still out");
    let weights = std::fs::metadata(dir.join("checkpoints/ep0000100/model.safetensors")).unwrap().len();
    assert!(std::fs::metadata(&evals).unwrap().len() > weights / 2, "with the weights of their points");
    drop(killing);
    let out = learner_cmd(&dir, &run_id("kpr"), 300).args(extra).arg("--resume").env("RUST_LOG", "info").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("evaluations still out at the checkpoint are issued again"), "{err}");
    assert_eq!(row_points(&dir), [50, 100, 150, 200, 250, 300], "every point's row, once, in order");
    assert_eq!(json(&dir.join("summary.json"))["train_episodes"].as_u64(), Some(300));
}
