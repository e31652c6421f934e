//! The system at 2 cores: environment steps per second of 1 and 2 real actor processes against
//! a learner that only drains their trajectories (so the actors are the bottleneck), and the
//! whole system — local mode, 1 actor, 2 actors — timed to finish a fixed number of training
//! episodes, with each process's stage profile and a Chrome trace of the 2-actor run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Serialize;

use navrl::config::Config;
use navrl::model::{weights, Model};
use navrl::protocol::{self, channels, TrajectorySubscriber, WaitOutcome, WeightsPublisher};
use navrl::trajectory::TrajectoryView;

use crate::json::read_json;

use navrl::children::Children;

/// What `actors` actor processes that never wait for weights did in the measured window.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ActingRate {
    /// Environment steps per second of wall time, all actors together.
    pub steps_per_second: f64,
    /// Environment steps per second of the actors' own CPU time (user + system): what one
    /// actor does on a core it has to itself.
    pub steps_per_actor_cpu_second: f64,
    /// Cores the actors kept busy, on average over the window.
    pub actor_cores: f64,
    /// Cores the draining learner process kept busy.
    pub drain_cores: f64,
}

/// User + system clock ticks of a `/proc/PID/stat` line.
fn stat_ticks(stat: &str) -> Option<f64> {
    // The command name may hold spaces and parentheses: fields are counted after the last ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of proc(5), so 12 and 13 after the name.
    Some(fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?)
}

/// CPU seconds (user + system) process `pid` has used so far, from /proc; `None` once it is gone.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let ticks = stat_ticks(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)?;
    // SAFETY: sysconf reads a constant of the system.
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some(ticks / per_second.max(1.0))
}

/// CPU seconds of all of `pids` together.
fn cpu_seconds_of(pids: &[Option<u32>]) -> Result<f64> {
    pids.iter().map(|p| p.and_then(cpu_seconds).context("an actor process's CPU time (/proc/PID/stat) is unreadable")).sum()
}

/// Steps per second of `actors` actor processes that never wait for weights, and the CPU time
/// behind them.
pub fn actor_steps_per_second(cfg: &Config, dir: &Path, actors: u32, warmup: Duration, window: Duration) -> Result<ActingRate> {
    let mut cfg = cfg.clone();
    cfg.distributed.trajectories_per_version = 0;
    let run_dir = dir.join(format!("scaling-{actors}"));
    std::fs::create_dir_all(&run_dir)?;
    navrl::fsutil::write_atomic(&run_dir.join("config.toml"), cfg.to_toml().as_bytes())?;
    let run_id = format!("bench{}a{actors}", std::process::id());
    let iox = channels::domain(&run_id)?;
    let result = (|| -> Result<ActingRate> {
        let node = protocol::create_node("bench-drain", &iox)?;
        let model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, tch::Device::Cpu);
        let secret = protocol::secret::new_secret()?;
        let scope = protocol::secret::scope(&run_id, &secret);
        let mut sub = TrajectorySubscriber::new(&node, &channels::trajectory_channel(&cfg, &scope))?;
        let mut publisher = WeightsPublisher::new(&node, &channels::weights_channel(&cfg, &scope, weights::flat_len(&model.vs)))?;
        publisher.publish_vars(&model.vs, 1, 0, navrl::protocol::Share { trajectories: cfg.distributed.trajectories_per_version, ahead: 0 })?;
        // The learner's steady state: every view of the map announced as held, so actors send
        // hashes (with `held_views = 0`, pixels, as for views that never repeat).
        let tch_ = channels::trajectory_channel(&cfg, &scope);
        let mut held = if tch_.held_views > 0 {
            let world = navrl::env::World::from_config(&cfg.world())?;
            let mut hashes = navrl::model::NodeInputs::new(&world.views, cfg.model.downsample).hashes();
            hashes.sort_unstable();
            hashes.dedup();
            hashes.truncate(tch_.held_views);
            let mut h = protocol::HeldViewsPublisher::new(&node, &tch_)?;
            h.publish(&hashes)?;
            Some(h)
        } else {
            None
        };
        let args = vec!["--config".into(), run_dir.join("config.toml").display().to_string(), "--run-id".into(), run_id.clone()];
        let mut supervisor = Children::actors(crate::distributed::actor_program()?, args, (0..actors).collect(), protocol::secret::child_env(&secret))?;
        let started = Instant::now();
        let me = std::process::id();
        // (wall start, actors' CPU seconds, this process's CPU seconds) when the window opens.
        let (mut steps, mut t0) = (0u64, None::<(Instant, f64, f64)>);
        while started.elapsed() < warmup + window {
            if sub.wait(Duration::from_millis(100))? == WaitOutcome::Ready {
                while let Some(t) = sub.receive()? {
                    if started.elapsed() >= warmup {
                        if t0.is_none() {
                            t0 = Some((Instant::now(), cpu_seconds_of(&supervisor.pids())?, cpu_seconds(me).unwrap_or(f64::NAN)));
                        }
                        steps += t.len() as u64;
                    }
                }
            }
            // Late joiners get the weights (the history) only when the publisher connects them.
            publisher.update_connections()?;
            if let Some(h) = &held {
                h.update_connections()?;
            }
            if !supervisor.restart_dead()?.is_empty() {
                bail!("an actor process exited during the benchmark");
            }
        }
        let Some((t0, actor_cpu0, drain_cpu0)) = t0 else { bail!("no trajectories from the actors within {} s", (warmup + window).as_secs()) };
        let secs = t0.elapsed().as_secs_f64().max(1e-9);
        let actor_cpu = cpu_seconds_of(&supervisor.pids())? - actor_cpu0;
        let drain_cpu = cpu_seconds(me).unwrap_or(f64::NAN) - drain_cpu0;
        supervisor.stop(Duration::from_secs(5));
        drop((sub, publisher, held.take()));
        Ok(ActingRate {
            steps_per_second: steps as f64 / secs,
            steps_per_actor_cpu_second: steps as f64 / actor_cpu.max(1e-9),
            actor_cores: actor_cpu / secs,
            drain_cores: drain_cpu / secs,
        })
    })();
    let _ = protocol::cleanup_stale(&iox);
    let _ = channels::remove_domain(&run_id);
    result
}

/// One finished training run of the whole-system benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct SystemRun {
    pub mode: String,
    pub wall_seconds: f64,
    pub train_episodes: u64,
    pub learner_updates: u64,
    pub test_success_rate: f64,
    pub policy_lag_mean: f64,
    pub replay_memory_mb: f64,
    pub peak_rss_mb: f64,
    pub run_dir: PathBuf,
    /// The learner's mean time per update (batch, forward, loss, backward, optimiser, average
    /// network), ms.
    pub update_ms: f64,
    /// From a weights publication to an actor acting with them, ms: the worst actor's median
    /// and 90th percentile (NaN in local mode).
    pub weights_pickup_ms_median: f64,
    pub weights_pickup_ms_p90: f64,
    /// Views the actors sent in full and as hashes, summed over actors.
    pub views_sent_full: u64,
    pub views_sent_as_hash: u64,
    /// Stage -> (seconds, share of wall), per process (`learner`, `actor-0`, …).
    pub profile: BTreeMap<String, BTreeMap<String, (f64, f64)>>,
}

fn read_profile(path: &Path) -> Result<BTreeMap<String, (f64, f64)>> {
    let v = read_json(path)?;
    let mut out = BTreeMap::new();
    if let Some(stages) = v["stages"].as_object() {
        for (k, s) in stages {
            out.insert(k.clone(), (s["seconds"].as_f64().unwrap_or(0.0), s["share_of_wall"].as_f64().unwrap_or(0.0)));
        }
    }
    Ok(out)
}

/// Trains with `learner train` as a child process: `actors` None is the local mode.
/// The run's folder is `<dir>/<tag>-<mode>` and its log `<dir>/<tag>-<mode>.log`.
pub fn timed_run(cfg_args: &[String], dir: &Path, tag: &str, actors: Option<u32>, episodes: u64, trace: bool) -> Result<SystemRun> {
    let me = std::env::current_exe().context("locating the learner binary")?;
    timed_run_of(&me, cfg_args, dir, tag, actors, episodes, trace)
}

/// [`timed_run`] with the learner binary `exe`.
pub fn timed_run_of(exe: &Path, cfg_args: &[String], dir: &Path, tag: &str, actors: Option<u32>, episodes: u64, trace: bool) -> Result<SystemRun> {
    let mode = match actors {
        None => "local".to_string(),
        Some(n) => format!("{n}-actor"),
    };
    let name = format!("{tag}-{mode}");
    let run_dir = dir.join(&name);
    if run_dir.exists() {
        std::fs::remove_dir_all(&run_dir).with_context(|| format!("clearing {}", run_dir.display()))?;
    }
    let mut c = Command::new(exe);
    c.arg("train").arg("--quiet").arg("--out").arg(&run_dir).args(cfg_args).arg("--set").arg(format!("protocol.train_episodes={episodes}"));
    match actors {
        None => c.arg("--local"),
        Some(n) => c.arg("--actors").arg(n.to_string()),
    };
    if trace {
        c.env("NAVRL_TRACE_DIR", dir.join("trace"));
    }
    let log_path = dir.join(format!("{name}.log"));
    let log = std::fs::File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    let status = c.stderr(log).stdout(std::process::Stdio::null()).status().with_context(|| format!("starting the training run ({})", exe.display()))?;
    if !status.success() {
        bail!("the {mode} training run failed ({status}); see {}", log_path.display());
    }
    let s = read_json(&run_dir.join("summary.json"))?;
    let mut profile = BTreeMap::new();
    profile.insert("learner".to_string(), read_profile(&run_dir.join("profile.json"))?);
    let (mut pickup_median, mut pickup_p90, mut full, mut hashed) = (f64::NAN, f64::NAN, 0, 0);
    for e in std::fs::read_dir(&run_dir)?.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(id) = name.strip_prefix("profile-actor-").and_then(|n| n.strip_suffix(".json")) {
            profile.insert(format!("actor-{id}"), read_profile(&e.path())?);
            let m = read_json(&e.path())?["measures"].clone();
            let worst = |a: f64, b: Option<f64>| b.map_or(a, |b| if a.is_nan() { b } else { a.max(b) });
            pickup_median = worst(pickup_median, m["weights_pickup_ms"]["median"].as_f64());
            pickup_p90 = worst(pickup_p90, m["weights_pickup_ms"]["p90"].as_f64());
            full += m["views_sent_full"].as_u64().unwrap_or(0);
            hashed += m["views_sent_as_hash"].as_u64().unwrap_or(0);
        }
    }
    let updates = s["learner_updates"].as_u64().unwrap_or(0);
    let update_seconds: f64 = navrl::profile::UPDATE_STAGES
        .iter()
        .filter_map(|k| profile["learner"].get(*k).map(|v| v.0))
        .sum();
    Ok(SystemRun {
        mode,
        wall_seconds: s["wall_seconds"].as_f64().unwrap_or(f64::NAN),
        train_episodes: s["train_episodes"].as_u64().unwrap_or(0),
        learner_updates: s["learner_updates"].as_u64().unwrap_or(0),
        test_success_rate: s["test_success_rate"].as_f64().unwrap_or(f64::NAN),
        policy_lag_mean: s["policy_lag_mean"].as_f64().unwrap_or(0.0),
        replay_memory_mb: s["replay_memory_mb"].as_f64().unwrap_or(f64::NAN),
        peak_rss_mb: s["peak_rss_mb"].as_f64().unwrap_or(f64::NAN),
        run_dir,
        update_ms: update_seconds * 1e3 / updates.max(1) as f64,
        weights_pickup_ms_median: pickup_median,
        weights_pickup_ms_p90: pickup_p90,
        views_sent_full: full,
        views_sent_as_hash: hashed,
        profile,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_ticks_are_read_past_a_command_name_with_spaces_and_parentheses() {
        // pid (comm) state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt utime stime …
        let line = "4242 (a (b) c) S 1 4242 4242 0 -1 4194560 100 0 0 0 250 17 0 0 20 0 3 0 55 1000 10";
        assert_eq!(stat_ticks(line), Some(267.0));
        assert_eq!(stat_ticks("4242 (cut short) S 1 2"), None);
        // This process has used some CPU, and the count only grows.
        let a = cpu_seconds(std::process::id()).unwrap();
        let spin = Instant::now();
        while spin.elapsed() < Duration::from_millis(60) {}
        assert!(cpu_seconds(std::process::id()).unwrap() >= a);
    }
}
