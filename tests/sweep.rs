//! Drives `sweep` and `report` on a small grid of tiny runs in a temporary folder: every run
//! completes and the sweep writes its report, `report` rebuilds it with Table I's cells and
//! decodable figures, a second sweep skips everything, a run that lost its summary is resumed
//! alone and one that is gone is trained again (with plain progress lines, stderr being no
//! terminal); failed runs are named, with the report of the others, or no report when none
//! finished. A sweep beyond the paper's world (changing appearance, held-out goals, an
//! exploration the paper did not have) gets its columns and held-out tables.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs the binary in `cwd` (relative paths in `args` are relative to it).
fn learner_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_learner")).current_dir(cwd).args(args).env("RUST_LOG", "warn").output().expect("learner runs")
}

fn learner(args: &[&str]) -> Output {
    learner_in(&root(), args)
}

fn ok_in(cwd: &Path, args: &[&str]) -> String {
    let out = learner_in(cwd, args);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?} failed:\n{text}");
    text
}

fn ok(args: &[&str]) -> String {
    ok_in(&root(), args)
}

const RUNS: [&str; 4] = [
    "concat-epsilon_categorical-tr-s1",
    "concat-epsilon_categorical-notr-s1",
    "hadamard-epsilon_categorical-tr-s1",
    "hadamard-epsilon_categorical-notr-s1",
];

fn mtime(p: &Path) -> SystemTime {
    std::fs::metadata(p).and_then(|m| m.modified()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_small_sweep_completes_reports_skips_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    std::fs::write(&grid, "[sweep]\nfusions = [\"concat\", \"hadamard\"]\nexplorations = [\"epsilon_categorical\"]\ntrust_region = [true, false]\nseeds = 1\n").unwrap();
    let out = tmp.path().join("sweep");
    // Relative to the repository root, where the sweep runs: the runs keep it as an absolute path.
    let args: Vec<&str> = vec![
        "sweep",
        "--grid",
        grid.to_str().unwrap(),
        "--config",
        "tests/fixtures/configs/tiny.toml",
        "--map",
        "world/maps/example/map.toml",
        "--set",
        "protocol.train_episodes=200",
        // An explicit thread count wins over the sweep's share of the cores, and the sweep says so.
        "--set",
        "learner.threads=3",
        "--parallel",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    let first = ok(&args);
    assert!(first.contains("4 runs; 0 already finished (skipped), 0 to resume, 4 to start; 2 at a time with 3 learner threads each"), "{first}");
    let summaries: Vec<PathBuf> = RUNS.iter().map(|r| out.join("runs").join(r).join("summary.json")).collect();
    for s in &summaries {
        assert!(s.is_file(), "{} exists; sweep said:\n{first}", s.display());
    }
    let cfg = std::fs::read_to_string(out.join("runs").join(RUNS[3]).join("config.toml")).unwrap();
    assert!(cfg.contains("fusion = \"hadamard\"") && cfg.contains("trust_region = false") && cfg.contains("train_episodes = 200") && cfg.contains("threads = 3"), "{cfg}");
    let abs_map = std::fs::canonicalize(root().join("world/maps/example/map.toml")).unwrap();
    assert!(cfg.contains(&format!("map = \"{}\"", abs_map.display())), "the map is saved as an absolute path:\n{cfg}");
    assert!(out.join("grid.toml").is_file() && out.join("config.toml").is_file());
    // The sweep ends with its report, and its last line says where it is.
    let last = first.lines().rfind(|l| l.starts_with("sweep done:")).unwrap_or_else(|| panic!("no end line:\n{first}"));
    let o = out.display();
    for want in [format!("sweep done: 4 runs in {o};"), format!("report: {o}/REPORT.md"), format!("figures: {o}/figures (")] {
        assert!(last.contains(&want), "{want} in {last}");
    }
    assert!(!first.contains("learner report"), "messages name ./launch.sh commands:\n{first}");
    for f in ["TABLE.md", "table.csv", "REPORT.md", "figures/best_success.png"] {
        assert!(out.join(f).is_file(), "the sweep wrote {f}");
        if !f.starts_with("figures") {
            std::fs::remove_file(out.join(f)).unwrap();
        }
    }

    // `report` rebuilds it, from another working directory: it finds the map again for the routes.
    let said = ok_in(tmp.path(), &["report", out.to_str().unwrap()]);
    assert!(said.contains("report of 4 runs (4 finished)"), "{said}");
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    let row = |name: &str| table.lines().find(|l| l.starts_with(&format!("| {name} |"))).unwrap_or_else(|| panic!("no {name} row in:\n{table}")).to_string();
    // Columns 5 and 6 are ε-categorical with and without TRPO; the paper's figures sit beside them.
    let concat = row("concat");
    let cells: Vec<&str> = concat.split('|').map(str::trim).filter(|c| !c.is_empty()).collect();
    assert_eq!(cells[1], "— · paper 38", "{concat}");
    // A finished cell ends with a random policy's success on the same test episodes.
    assert!(cells[5].contains("(n=1) · paper 65 · chance ") && cells[6].contains("(n=1) · paper 43 · chance "), "{concat}");
    let hadamard = row("hadamard");
    assert!(hadamard.contains("(n=1) · paper 94") && hadamard.contains("(n=1) · paper 68"), "{hadamard}");
    assert!(row("gated attention").contains("— · paper 99"));
    assert!(table.contains("Final evaluation return") && table.contains("Wall time per run"));

    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let line: Vec<&str> = csv.lines().find(|l| l.contains(",test_success_pct,hadamard,")).unwrap().split(',').collect();
    let field = |name: &str| line[header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"))];
    assert_eq!(field("epsilon_categorical_trpo_n"), "1");
    assert_eq!(field("epsilon_categorical_trpo_paper"), "94.0000");
    assert_eq!(field("epsilon_greedy_trpo_n"), "0");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summaries[2]).unwrap()).unwrap();
    let measured: f64 = field("epsilon_categorical_trpo_mean").parse().unwrap();
    assert!((measured - 100.0 * s["test_success_rate"].as_f64().unwrap()).abs() < 1e-3, "the cell is the run's test success");

    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for stem in ["return_concat", "return_hadamard", "best_return", "best_entropy", "best_success"] {
        let png = out.join(format!("figures/{stem}.png"));
        let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert!(img.width() > 400 && img.height() > 300);
        let svg = std::fs::read_to_string(out.join(format!("figures/{stem}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{stem}.svg");
        assert!(report.contains(&format!("figures/{stem}.png")) && report.contains(&format!("figures/{stem}.svg")), "REPORT.md embeds {stem}");
    }
    image::open(out.join("figures/route_1.png")).expect("a route picture decodes");
    assert!(report.contains("figures/route_1.png"));
    assert!(report.contains("## What agrees with the paper and what does not") && report.contains("The trust region (TRPO) raised test success in"), "{report}");
    assert!(report.contains("commit `") && report.contains("```toml"));

    // Everything finished: a second sweep trains nothing and touches no run.
    let before: Vec<SystemTime> = summaries.iter().map(|s| mtime(s)).collect();
    let started = std::time::Instant::now();
    let again = ok(&args);
    assert!(again.contains("4 already finished (skipped), 0 to resume, 0 to start"), "{again}");
    assert!(!again.contains("start ") && !again.contains("resume "), "{again}");
    assert!(started.elapsed().as_secs_f64() < 10.0, "skipping took {:?}", started.elapsed());
    assert_eq!(summaries.iter().map(|s| mtime(s)).collect::<Vec<_>>(), before);

    // A run without its summary (but with its checkpoints) is resumed, and only that one.
    std::fs::remove_file(&summaries[1]).unwrap();
    let third = ok(&args);
    assert!(third.contains("3 already finished (skipped), 1 to resume, 0 to start"), "{third}");
    assert!(third.contains(&format!("resume {}", RUNS[1])), "{third}");
    assert_eq!(third.matches("resume ").count(), 1, "{third}");
    assert!(summaries[1].is_file());
    for i in [0, 2, 3] {
        assert_eq!(mtime(&summaries[i]), before[i], "{} untouched", RUNS[i]);
    }

    // A run folder that is gone is trained again; not quiet and without a terminal, the sweep
    // prints a plain progress line each second meanwhile.
    std::fs::remove_dir_all(out.join("runs").join(RUNS[3])).unwrap();
    let loud: Vec<&str> = args.iter().map(|a| if *a == "--quiet" { "--progress-every=1" } else { a }).collect();
    let fourth = ok(&loud);
    assert!(fourth.contains("3 already finished (skipped), 0 to resume, 1 to start"), "{fourth}");
    assert!(fourth.contains("progress 3/4 runs  running 1  failed 0  ETA"), "{fourth}");
    assert!(summaries[3].is_file());
}

#[test]
fn a_sweep_beyond_the_papers_world_reports_its_columns_and_held_out_tests() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    std::fs::write(&grid, "[sweep]\nfusions = [\"hadamard\"]\nexplorations = [\"categorical\", \"adaptive\"]\ntrust_region = [true]\nseeds = 1\n").unwrap();
    let out = tmp.path().join("sweep");
    ok(&[
        "sweep", "--grid", grid.to_str().unwrap(),
        "--config", "tests/fixtures/configs/tiny.toml",
        "--map", "world/maps/example/two_blocks_planner.txt",
        "--set", "env.appearance=per_visit",
        "--set", "env.held_out_goals=0.25",
        "--set", "protocol.train_episodes=100",
        "--set", "protocol.eval_episodes=10",
        "--set", "protocol.test_episodes=20",
        "--parallel", "2", "--quiet", "--out", out.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    assert!(table.contains("Appearance `per_visit` · success rule: "), "{table}");
    assert!(table.contains("Test success on training's conditions and goals (%)"), "{table}");
    assert!(table.contains("| fusion | categorical TRPO | adaptive ε TRPO |\n"), "{table}");
    let row = table.lines().find(|l| l.starts_with("| hadamard |")).unwrap_or_else(|| panic!("no hadamard row in:\n{table}"));
    assert!(row.contains("(n=1) · paper 85 · chance ") && row.contains("(n=1) · paper — · chance "), "{row}");
    for title in ["Test success on unseen conditions (%)", "Test success on unseen goals (%)"] {
        let at = table.find(title).unwrap_or_else(|| panic!("no `{title}` in:\n{table}"));
        let hadamard = table[at..].lines().find(|l| l.starts_with("| hadamard |")).unwrap();
        assert_eq!(hadamard.matches("(n=1)").count(), 2, "{title}: {hadamard}");
    }
    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert!(csv.contains(",test_unseen_conditions_pct,hadamard,") && csv.contains(",test_unseen_goals_pct,hadamard,"), "{csv}");
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("Test success on unseen conditions averages") && report.contains("Test success on unseen goals averages"), "{report}");
    assert!(report.contains("figures/return_hadamard.png"), "{report}");
}

#[test]
fn bad_grid_files_fail_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    std::fs::write(&grid, "[sweep]\nfusions = [\"concat\", \"dot_product\"]\n").unwrap();
    let out = tmp.path().join("sweep");
    let o = learner(&["sweep", "--grid", grid.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("{}: unknown variant `dot_product`", grid.display())), "{stderr}");
    assert!(!out.exists(), "nothing is created");

    let o = learner(&["sweep", "--set", "learner.gamma=2", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--set learner.gamma=2"));
    assert!(!out.exists());
}

#[test]
fn failed_runs_are_named_and_the_report_covers_the_rest_or_is_not_written() {
    let tmp = tempfile::tempdir().unwrap();
    let example = root().join("world/maps/example/map.toml");
    // The configuration is valid; the map named here is not there, which only the runs find out.
    let missing = tmp.path().join("no-such-map.toml");
    let grid = |name: &str, maps: &[&Path]| {
        let p = tmp.path().join(name);
        let maps: Vec<String> = maps.iter().map(|m| format!("{:?}", m.display().to_string())).collect();
        std::fs::write(&p, format!("[sweep]\nfusions = [\"concat\"]\nexplorations = [\"epsilon_categorical\"]\ntrust_region = [true]\nseeds = 1\nmaps = [{}]\n", maps.join(", "))).unwrap();
        p
    };
    let sweep = |grid: &Path, out: &Path| {
        learner(&["sweep", "--grid", grid.to_str().unwrap(), "--config", "tests/fixtures/configs/tiny.toml", "--set", "protocol.train_episodes=100", "--quiet", "--out", out.to_str().unwrap()])
    };

    // One of two runs fails: the report of the other is written, and the sweep exits 1.
    let out = tmp.path().join("some");
    let o = sweep(&grid("some.toml", &[&example, &missing]), &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("error: 1 of 2 runs failed: no_such_map-concat-epsilon_categorical-tr-s1;"), "{stderr}");
    assert!(stderr.contains(&format!("The report of the 1 finished run is {}", out.join("REPORT.md").display())), "{stderr}");
    assert!(out.join("REPORT.md").is_file() && out.join("TABLE.md").is_file());

    // Every run fails: it says so, and writes no tables.
    let out = tmp.path().join("none");
    let o = sweep(&grid("none.toml", &[&missing]), &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("error: the sweep's one run failed (no_such_map-concat-epsilon_categorical-tr-s1), so there is no report to write"), "{stderr}");
    assert!(stderr.contains("no-such-map.toml"), "the run's log tail names the cause:\n{stderr}");
    for f in ["TABLE.md", "table.csv", "REPORT.md", "figures"] {
        assert!(!out.join(f).exists(), "{f} is not written");
    }
}
