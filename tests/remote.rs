//! Actors on another host, over Zenoh: `scripts/netns-test.sh` puts the learner and an actor
//! host in two network namespaces joined by a veth pair (loopback where namespaces are not
//! allowed), over mutual TLS with certificates of `navrl-bridge certs` (user/password in the
//! password scenario), and these tests check its run folders: remote actor ids delivered trajectories, through the
//! learner-side bridge, with advancing policy versions (so weights crossed back); hosts without
//! the run's certificate or password are refused, and a host with a valid certificate gets no
//! further than its own keys and ids.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// One scenario at a time: each runs a learner and three actors on a small machine.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

fn run_script(extra: &[&str]) -> (tempfile::TempDir, String) {
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_navrl-bridge")).parent().unwrap().to_path_buf();
    for b in ["learner", "actor"] {
        assert!(bin_dir.join(b).exists(), "{}/{b} missing: build the binaries first (./test.sh does: cargo build --release --bins)", bin_dir.display());
    }
    let mut episodes: Option<u64> = None;
    // A scenario the local actor outran (exit 3: the run ended before the remote host was back)
    // runs again with four times the episodes; the machine's speed, not the code, decided it.
    for _ in 0..3 {
        let tmp = tempfile::tempdir().unwrap();
        let mut c = Command::new("bash");
        c.arg(root().join("scripts/netns-test.sh")).args(extra).arg("--keep").arg(tmp.path());
        if let Some(n) = episodes {
            c.arg("--episodes").arg(n.to_string());
        }
        let out = c.env("NAVRL_BIN_DIR", &bin_dir).env("RUST_LOG", "warn").output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        if out.status.code() == Some(3) {
            let ran: u64 = text.split("finished its ").nth(1).and_then(|t| t.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("exit 3 without the episode count:\n{text}"));
            eprintln!("{}", text.lines().find(|l| l.contains("too short")).unwrap_or(""));
            episodes = Some(4 * ran);
            continue;
        }
        let logs = ["learner.log", "actors.log"].iter().map(|f| std::fs::read_to_string(tmp.path().join(f)).unwrap_or_default()).collect::<Vec<_>>().join("\n");
        assert!(out.status.success(), "netns-test.sh failed:\n{text}\n--- logs ---\n{logs}");
        return (tmp, text);
    }
    panic!("netns-test.sh: the local actor finished every run before the remote host was back, up to {episodes:?} episodes");
}

fn check_crossed(dir: &Path) {
    let s = json(&dir.join("learner/summary.json"));
    let b = json(&dir.join("learner/bridge.json"));
    for id in ["100", "101"] {
        let a = &s["actors"][id];
        assert!(a["trajectories"].as_u64().unwrap() > 3, "remote actor {id} fed the learner: {s}");
        assert!(a["max_version"].as_u64().unwrap() > a["min_version"].as_u64().unwrap(), "remote actor {id} got new weights: {s}");
        // Every remote trajectory the learner counted came through the bridge: the actor host
        // has a domain of its own, so shared memory cannot carry them.
        // (The learner may stop before taking in the last few the bridge passed on.)
        let (got, bridged) = (a["trajectories"].as_u64().unwrap(), b["by_actor"][id]["trajectories"].as_u64().unwrap());
        assert!(got <= bridged, "actor {id}: the learner counted {got}, the bridge carried only {bridged}: {s} {b}");
    }
    assert!(s["actors"]["0"]["trajectories"].as_u64().unwrap() > 0, "the local actor trained too");
    let h = json(&dir.join("actors/bridge.json"));
    assert!(h["weights"].as_u64().unwrap() > 1 && h["trajectories"].as_u64().unwrap() > 0, "actor host counters: {h}");
}

#[test]
fn remote_actors_feed_the_learner_across_two_network_namespaces() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&[]);
    assert!(text.contains("PASS") && text.contains("mutual TLS"), "{text}");
    if text.contains("falling back to 127.0.0.1") {
        eprintln!("network namespaces are not allowed here: the test ran on loopback");
    }
    check_crossed(tmp.path());
}

#[test]
fn a_disconnected_actor_host_does_not_stop_training_and_resumes_when_back() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&["--disconnect"]);
    assert!(text.contains("trajectories resumed"), "{text}");
    let b = json(&tmp.path().join("learner/bridge.json"));
    let before: u64 = std::fs::read_to_string(tmp.path().join("before-reconnect")).unwrap().trim().parse().unwrap();
    assert!(b["trajectories"].as_u64().unwrap() > before, "trajectories after the reconnect: {b}");
    assert!(b["hosts_joined"].as_u64().unwrap() >= 2 && b["hosts_left"].as_u64().unwrap() >= 1, "{b}");
}

#[test]
fn a_network_outage_longer_than_the_lease_is_survived_and_the_same_host_reconnects() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&["--flap"]);
    if text.contains("needs network namespaces") {
        eprintln!("network namespaces are not allowed here: the link flap was skipped (loopback run only)");
        return;
    }
    assert!(text.contains("trajectories resumed after the link came back"), "{text}");
    let b = json(&tmp.path().join("learner/bridge.json"));
    assert!(b["hosts_left"].as_u64().unwrap() >= 1 && b["hosts_joined"].as_u64().unwrap() >= 2, "{b}");
    let h = json(&tmp.path().join("actors/bridge.json"));
    assert_eq!(h["actor_restarts"].as_u64().unwrap(), 0, "the actor host rode out the outage without restarts: {h}");
}

#[test]
fn hosts_without_the_runs_certificate_or_beyond_their_rights_are_refused_and_the_run_goes_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&["--intruders"]);
    assert!(text.contains("host rogue was refused"), "{text}");
    check_crossed(tmp.path());
    let b = json(&tmp.path().join("learner/bridge.json"));
    // Refused by access control: nothing of it reaches the learner host's bridge at all.
    assert_eq!(b["foreign_writes"], 0, "weights or end from a host got past access control: {b}");
    for (id, a) in b["by_actor"].as_object().unwrap() {
        assert!(a["max_version"].as_u64().unwrap() < 0xBAD0_0000, "actor {id}: a trajectory posing as host nt got in: {b}");
    }
    assert!(b["refused_by_host"].get("nt").is_none() && b["refused_announcements"] == 0, "host nt kept its announcement: {b}");
    // Refused by the bridge's id check, and counted: the host's own key, another host's id.
    assert_eq!(b["refused_by_host"]["intruder"]["outside_range"], 20, "{b}");
    let intruder = std::fs::read_to_string(tmp.path().join("intruder.log")).unwrap();
    assert!(intruder.contains("intrude: sent"), "{intruder}");
    // The rogue host trusted the learner's host but its certificate was not the run CA's: the
    // handshake failed, so it never found the run.
    let rogue = std::fs::read_to_string(tmp.path().join("rogue.log")).unwrap();
    assert!(rogue.contains("no run found"), "{rogue}");
    assert!(!tmp.path().join("rogue/bridge.json").exists());
}

#[test]
fn user_password_mode_lets_the_right_host_in_and_refuses_a_wrong_password() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&["--password"]);
    assert!(text.contains("user/password") && text.contains("host wrong-password was refused"), "{text}");
    check_crossed(tmp.path());
    let log = std::fs::read_to_string(tmp.path().join("wrong-password.log")).unwrap();
    assert!(log.contains("no run found"), "{log}");
}

#[test]
fn a_hostile_actor_host_is_refused_rule_by_rule_and_training_goes_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (tmp, text) = run_script(&["--hostile"]);
    assert!(text.contains("PASS"), "{text}");
    let s = json(&tmp.path().join("learner/summary.json"));
    // What the hostile actor sent across the link, three of each, refused for its reason.
    let hostile = &s["refused"]["by_actor"]["200"];
    for reason in ["action", "mu_invalid", "mu_sum", "mu_taken", "reward", "flag", "terminal_not_last", "episode", "view_slot", "sequence", "layout"] {
        assert_eq!(hostile[reason].as_u64(), Some(3), "{reason}: {}", s["refused"]);
    }
    check_crossed(tmp.path());
}
