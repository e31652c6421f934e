//! `sweep`: every setting of the grid as a full run of the protocol, each a child process
//! `learner train --local --quiet --out DIR/runs/<name>`, P at a time, with one progress
//! display for the whole sweep.
//!
//! Resumable from the folders alone: a run with `summary.json` is skipped, one with a
//! checkpoint is continued with `--resume`, anything else starts again. A failed child is
//! reported with the end of its log and the sweep carries on; it exits non-zero at the end.
//!
//! It ends by writing the report of its folder (TABLE.md, table.csv, REPORT.md, figures/), the
//! same as `report DIR`, unless no run finished. Without a terminal the progress bar gives way
//! to a plain progress line every `--progress-every` seconds.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{HumanDuration, ProgressBar, ProgressStyle};
use navrl::config::ConfigLoader;

use crate::cli::{ConfigArgs, SweepArgs};
use crate::report::runs::RunSummary;
use crate::sweep::grid::{state_of, Grid, Job, RunState};

/// Lines of a failed child's log shown in the sweep's output.
const LOG_TAIL: usize = 15;
const POLL: Duration = Duration::from_millis(200);

struct Running {
    job: Job,
    child: Child,
    started: Instant,
    log: PathBuf,
}

/// Training arguments of one job: the sweep's config layers, then the setting's keys (which
/// win), and the map from the grid when it lists maps.
fn child_args(config: &ConfigArgs, job: &Job, threads: usize) -> Vec<String> {
    let mut a = Vec::new();
    for f in &config.configs {
        a.extend(["--config".to_string(), f.display().to_string()]);
    }
    // Before the sweep's own --set, so that an explicit learner.threads there wins.
    a.extend(["--set".to_string(), format!("learner.threads={threads}")]);
    for s in config.sets.iter().chain(&job.sets) {
        a.extend(["--set".to_string(), s.clone()]);
    }
    if let Some(m) = job.map.as_ref().or(config.map.as_ref()) {
        a.extend(["--map".to_string(), m.clone()]);
    }
    a
}

/// Resolves one job's configuration in this process as its child will (the layers of
/// [`child_args`]), so a bad key fails before anything runs.
fn check_job(config: &ConfigArgs, job: &Job, threads: usize) -> Result<navrl::config::Config> {
    let mut l = ConfigLoader::new();
    for f in &config.configs {
        l.file(f)?;
    }
    l.set(&format!("learner.threads={threads}"))?;
    for s in config.sets.iter().chain(&job.sets) {
        l.set(s)?;
    }
    if let Some(m) = job.map.as_ref().or(config.map.as_ref()) {
        l.set(&format!("env.map={}", toml::Value::String(m.clone())))?;
    }
    l.finish().with_context(|| format!("run {}", job.name))
}

/// A map file as an absolute path, so that the runs' saved configs still find it from another
/// working directory (`report` and `eval` load the map again); built-in maps and generated
/// towns name no file and stay as they are.
fn absolute_map(spec: String) -> String {
    if spec.starts_with("builtin:") || navrl::map::generate::is_spec(&spec) {
        return spec;
    }
    std::path::absolute(&spec).map_or(spec, |p| p.display().to_string())
}

pub fn run(args: &SweepArgs) -> Result<()> {
    let config = ConfigArgs { map: args.config.map.clone().map(absolute_map), ..args.config.clone() };
    let base = config.resolve()?;
    let mut grid = match &args.grid {
        Some(p) => Grid::load(p)?,
        None => Grid::paper(3),
    };
    if let Some(n) = args.seeds {
        grid.seeds = (1..=n).collect();
    }
    let jobs: Vec<Job> = grid.jobs().into_iter().map(|j| Job { map: j.map.map(absolute_map), ..j }).collect();
    let parallel = args.parallel as usize;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / parallel).max(1);
    // What the runs get: the sweep's share of the cores, unless an explicit --set says otherwise.
    let mut run_threads = threads;
    for j in &jobs {
        run_threads = check_job(&config, j, threads)?.learner.threads as usize;
    }
    let out = args.out.clone().unwrap_or_else(|| Path::new(&base.run.out_root).join("sweep"));
    let (runs_dir, logs_dir) = (out.join("runs"), out.join("logs"));
    for d in [&runs_dir, &logs_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let header = "# The sweep's base configuration. Each run overrides model.fusion, exploration.exploration,\n\
                  # learner.trust_region and run.seed (see grid.toml), and learner.threads; runs/*/config.toml\n\
                  # holds each run's own.\n";
    navrl::fsutil::write_atomic(&out.join("config.toml"), format!("{header}{}", base.to_toml()).as_bytes())?;
    navrl::fsutil::write_atomic(&out.join("grid.toml"), grid.to_toml().as_bytes())?;

    let exe = std::env::current_exe().context("locating the learner binary to run the children")?;

    let mut queue: VecDeque<(Job, RunState)> = VecDeque::new();
    let mut done_before = 0usize;
    let mut previous_walls = Vec::new();
    for job in jobs.iter().cloned() {
        let dir = runs_dir.join(&job.name);
        match state_of(&dir) {
            RunState::Done => {
                done_before += 1;
                if let Some(s) = read_summary(&dir) {
                    previous_walls.push(s.wall_seconds);
                }
            }
            state => queue.push_back((job, state)),
        }
    }
    let to_resume = queue.iter().filter(|(_, s)| *s == RunState::Resume).count();
    let total = jobs.len();
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(total as u64) };
    bar.set_length(total as u64);
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} runs  {msg}").expect("valid template").progress_chars("=> "));
    bar.set_position(done_before as u64);
    let say = |line: String| {
        if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    say(format!(
        "sweep {}: {total} runs; {done_before} already finished (skipped), {to_resume} to resume, {} to start; {parallel} at a time with {run_threads} learner thread{} each",
        out.display(),
        queue.len() - to_resume,
        if run_threads == 1 { "" } else { "s" }
    ));

    let mut running: Vec<Running> = Vec::new();
    let mut walls: Vec<f64> = Vec::new();
    let mut failed: Vec<String> = Vec::new();
    let mut finished = done_before;
    // Runs take minutes to hours; a log file gets the bar's line at a steady rate instead.
    let heartbeat = !args.quiet && bar.is_hidden();
    let mut last_beat = Instant::now();
    loop {
        while running.len() < parallel {
            let Some((job, state)) = queue.pop_front() else { break };
            let dir = runs_dir.join(&job.name);
            let log = logs_dir.join(format!("{}.log", job.name));
            match spawn(&exe, &config, &job, state, &dir, &log, threads) {
                Ok(child) => {
                    say(format!("{} {}", if state == RunState::Resume { "resume" } else { "start " }, job.name));
                    running.push(Running { job, child, started: Instant::now(), log });
                }
                Err(e) => {
                    say(format!("FAILED {}: {e:#}", job.name));
                    failed.push(job.name);
                    finished += 1;
                }
            }
        }
        if running.is_empty() {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            let status = match running[i].child.try_wait() {
                Ok(None) => {
                    i += 1;
                    continue;
                }
                Ok(Some(status)) => Ok(status),
                Err(e) => Err(e),
            };
            let r = running.swap_remove(i);
            finished += 1;
            let seconds = r.started.elapsed().as_secs_f64();
            let summary = read_summary(&runs_dir.join(&r.job.name));
            match (status, summary) {
                (Ok(st), Some(s)) if st.success() => {
                    walls.push(seconds);
                    say(format!("done   {}: test success {:.1}% in {:.1} s ({finished}/{total})", r.job.name, 100.0 * s.test_success_rate, seconds));
                }
                (status, _) => {
                    let why = match status {
                        Ok(st) if st.success() => "exited without writing summary.json".to_string(),
                        Ok(st) => format!("{st}"),
                        Err(e) => format!("lost track of the process: {e}"),
                    };
                    say(format!("FAILED {} ({why}); the end of {}:\n{}", r.job.name, r.log.display(), tail(&r.log, LOG_TAIL)));
                    failed.push(r.job.name);
                }
            }
        }
        bar.set_position(finished as u64);
        let message = progress_message(&walls, &previous_walls, &running, queue.len(), parallel, failed.len());
        if heartbeat && last_beat.elapsed() >= Duration::from_secs(args.progress_every) {
            say(format!("progress {finished}/{total} runs  {message}"));
            last_beat = Instant::now();
        }
        bar.set_message(message);
        std::thread::sleep(POLL);
    }
    bar.finish_and_clear();
    if !failed.is_empty() && failed.len() == total {
        let all = if total == 1 { "the sweep's one run".to_string() } else { format!("all {total} runs") };
        bail!("{all} failed ({}), so there is no report to write; the logs are in {}", failed.join(", "), logs_dir.display());
    }
    let report = crate::commands::report::write(&out).with_context(|| format!("writing the report of {}", out.display()))?;
    let figures = format!("{} ({} files)", out.join("figures").display(), report.figures);
    if !failed.is_empty() {
        bail!(
            "{} of {total} runs failed: {}; their logs are in {}. The report of the {} finished run{} is {} (figures: {figures}); the same `./launch.sh sweep` command again retries the failed runs",
            failed.len(),
            failed.join(", "),
            logs_dir.display(),
            report.finished,
            if report.finished == 1 { "" } else { "s" },
            out.join("REPORT.md").display()
        );
    }
    println!("sweep done: {total} runs in {}; report: {} (Table I: TABLE.md, table.csv); figures: {figures}", out.display(), out.join("REPORT.md").display());
    Ok(())
}

fn spawn(exe: &Path, config: &ConfigArgs, job: &Job, state: RunState, dir: &Path, log: &Path, threads: usize) -> Result<Child> {
    let mut cmd = Command::new(exe);
    cmd.args(["train", "--local", "--quiet", "--out"]).arg(dir);
    let log_file = if state == RunState::Resume {
        cmd.arg("--resume");
        std::fs::OpenOptions::new().create(true).append(true).open(log)
    } else {
        // A folder that never reached a checkpoint holds nothing worth keeping, and `train`
        // refuses a folder that already has a config.
        if dir.exists() {
            std::fs::remove_dir_all(dir).with_context(|| format!("clearing {} to restart it", dir.display()))?;
        }
        File::create(log)
    }
    .with_context(|| format!("opening {}", log.display()))?;
    let err_file = log_file.try_clone().with_context(|| format!("opening {}", log.display()))?;
    cmd.args(child_args(config, job, threads)).stdin(Stdio::null()).stdout(log_file).stderr(err_file);
    cmd.spawn().with_context(|| format!("starting {}", exe.display()))
}

fn read_summary(dir: &Path) -> Option<RunSummary> {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).ok()?).ok()
}

/// The last `n` lines of a log, indented.
fn tail(path: &Path, n: usize) -> String {
    let Ok(f) = File::open(path) else { return "    (no log)".into() };
    let lines: Vec<String> = BufReader::new(f).lines().map_while(Result::ok).collect();
    lines[lines.len().saturating_sub(n)..].iter().map(|l| format!("    {l}")).collect::<Vec<_>>().join("\n")
}

/// `running 2  failed 0  ETA 3 minutes`: the ETA from the mean wall time of finished runs
/// (this sweep's, else those finished before), shared out over the parallel slots.
fn progress_message(walls: &[f64], previous: &[f64], running: &[Running], queued: usize, parallel: usize, failed: usize) -> String {
    let source = if walls.is_empty() { previous } else { walls };
    let eta = if source.is_empty() {
        "ETA after the first run".to_string()
    } else {
        let mean = source.iter().sum::<f64>() / source.len() as f64;
        let left: f64 = running.iter().map(|r| (mean - r.started.elapsed().as_secs_f64()).max(0.0)).sum::<f64>() + queued as f64 * mean;
        format!("ETA {}", HumanDuration(Duration::from_secs_f64(left / parallel as f64)))
    };
    format!("running {}  failed {failed}  {eta}", running.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_get_the_sweeps_layers_then_their_setting() {
        let config = ConfigArgs { configs: vec!["tiny.toml".into()], sets: vec!["protocol.train_episodes=200".into()], map: Some("m.toml".into()) };
        let job = Job { name: "x".into(), sets: vec!["model.fusion=concat".into()], map: None };
        assert_eq!(
            child_args(&config, &job, 2),
            ["--config", "tiny.toml", "--set", "learner.threads=2", "--set", "protocol.train_episodes=200", "--set", "model.fusion=concat", "--map", "m.toml"]
        );
        let job = Job { map: Some("builtin:town02".into()), ..job };
        assert_eq!(child_args(&config, &job, 1).last().map(String::as_str), Some("builtin:town02"), "the grid's map wins");
    }

    #[test]
    fn only_map_files_are_made_absolute() {
        assert_eq!(absolute_map("builtin:town02".into()), "builtin:town02");
        assert_eq!(absolute_map("generate:8x8:seed=3".into()), "generate:8x8:seed=3");
        assert!(std::path::Path::new(&absolute_map("maps/m.toml".into())).is_absolute());
    }
}
