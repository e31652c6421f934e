//! The short fault schedule (`scripts/chaos.py --short`, docs/reliability.md): one distributed
//! run on the tiny configuration with 2 local actors and an actor host in network namespaces,
//! through an actor SIGKILLed, an actor SIGSTOPped for 30 s, the link cut, a burst of malformed
//! trajectories, a full disk at a checkpoint and the learner SIGKILLed and resumed. The script
//! checks its counts against the rules and exits non-zero when one is broken; this test also
//! reads its tables and run folder.

use std::path::Path;
use std::process::Command;

#[test]
fn a_run_under_the_short_fault_schedule_completes_and_loses_only_what_the_rules_allow() {
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_navrl-bridge")).parent().unwrap().to_path_buf();
    for b in ["learner", "actor"] {
        assert!(bin_dir.join(b).exists(), "{}/{b} missing: build the binaries first (./test.sh does: cargo build --release --bins)", bin_dir.display());
    }
    let tmp = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let table = tmp.path().join("table.md");
    let out = Command::new("python3")
        .arg(root.join("scripts/chaos.py"))
        .args(["--short", "--seed", "3", "--keep"])
        .arg(tmp.path().join("work"))
        .arg("--table")
        .arg(&table)
        .env("NAVRL_BIN_DIR", &bin_dir)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "scripts/chaos.py --short failed:\n{text}");
    let t = std::fs::read_to_string(&table).unwrap();
    for fault in ["actor_kill", "actor_stop", "malformed_burst", "learner_kill"] {
        let row = t.lines().find(|l| l.contains(&format!("| {fault} |"))).unwrap_or_else(|| panic!("no row for {fault}:\n{t}"));
        assert!(!row.contains("not injected"), "{fault} was injected everywhere: {row}");
    }
    // The run folder after all its lives: the protocol's count exactly, the test written.
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(tmp.path().join("work/faults-run/summary.json")).unwrap()).unwrap();
    assert_eq!(s["train_episodes"], 12000, "{s}");
    assert_eq!(s["test_episodes"], 100, "{s}");
    assert!(s["transport"]["actor_restarts"].as_u64().unwrap() >= 1, "{s}");
    assert!(s["transport"]["stragglers"].as_u64().unwrap() >= 1, "{s}");
}
