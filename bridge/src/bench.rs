//! `navrl-bridge bench`: the same actor processes, first on local iceoryx2 (the ordinary
//! distributed mode), then behind an actor-host bridge, a Zenoh link on this machine and a
//! learner-host bridge: plain TCP (`--insecure`), then mutual TLS with certificates made by
//! [`crate::certs`], in each round, so the two links compare on the same machine and load. In both cases this process stands in for the learner: it publishes
//! weights once and counts what arrives, so the numbers are the transport's and the actors',
//! not training's. Actors never wait for new weights here (`trajectories_per_version = 0`).
//!
//! Bytes are counted as they cross the link: header + valid parts ([`crate::wire`]); the
//! local figure uses the same measure so the two compare.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Serialize;

use navrl::config::{Config, ConfigLoader};
use navrl::model::{weights, Model};
use navrl::protocol::{self, channels, TrajectorySubscriber, WaitOutcome, WeightsPublisher};
use navrl::trajectory::TrajectoryView;

use crate::actors::{self, actor_program};

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Config layers over configs/default.toml (repeatable): the view size sets the trajectory size.
    #[arg(long = "config", value_name = "FILE")]
    configs: Vec<PathBuf>,
    /// Override one key (repeatable), e.g. --set env.map=world/maps/example/map.toml.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    sets: Vec<String>,
    /// Actor processes in each phase.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=16))]
    actors: u32,
    /// Seconds measured per phase, after the first trajectory arrived.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    seconds: f64,
    /// Rounds, each measuring both paths one after the other (the machine's load varies: the
    /// table shows each path's median round by trajectories/s).
    #[arg(long, value_name = "R", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20))]
    rounds: u32,
    /// TCP port of the link on 127.0.0.1 (TLS uses the next one).
    #[arg(long, value_name = "PORT", default_value_t = 17447)]
    port: u16,
    /// Write the results as JSON here.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// What sends: `actors` (the real actor processes: environment, rendering, inference) or
    /// `synthetic` (full-length trajectories as fast as possible: the transport's ceiling).
    #[arg(long, value_enum, default_value_t = Source::Actors)]
    source: Source,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    Actors,
    Synthetic,
}

/// The synthetic source's command: this binary's hidden `bench-source`, then `args`.
pub fn source_command(args: Vec<String>) -> Result<(PathBuf, Vec<String>)> {
    let me = std::env::current_exe().context("locating navrl-bridge")?;
    Ok((me, std::iter::once("bench-source".to_string()).chain(args).collect()))
}

/// `navrl-bridge bench-source`: sends full-length trajectories of constant bytes through the
/// ordinary actor-side publisher until SIGTERM.
pub fn source(config: &std::path::Path, run_id: &str, domain: Option<&str>, actor_id: u32) -> Result<()> {
    use navrl::protocol::TrajectoryPublisher;
    use navrl::trajectory::{StepRecord, TrajectoryMeta};
    let stop = navrl::process::stop_flag()?;
    let mut l = ConfigLoader::new();
    l.file(config)?;
    let cfg = l.finish()?;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = protocol::create_node(&format!("navrl-bench-source-{actor_id}"), &channels::domain(domain.unwrap_or(run_id))?)?;
    let tch_ = channels::trajectory_channel(&cfg, &protocol::secret::scope(run_id, &protocol::secret::secret_from_env()?));
    let publisher = TrajectoryPublisher::new(&node, &tch_, actor_id, 1)?;
    let view = vec![128u8; tch_.shape.view_len()];
    let n = navrl::map::NUM_ACTIONS;
    let record = StepRecord { mu: [1.0 / n as f32; navrl::map::NUM_ACTIONS], reward: -0.01, action: 0, terminated: 0, _pad: [0; 2] };
    let mut seq = 0;
    while !stop.load(Ordering::Relaxed) {
        let mut t = publisher.loan()?;
        t.set_goal_view(&view, None)?;
        t.push_state_view(&view, None)?;
        while !t.is_full() {
            t.push_step(record)?;
            t.push_state_view(&view, None)?;
        }
        t.send(TrajectoryMeta { actor_id, policy_version: 7, seq, episode: Default::default() })?;
        seq += 1;
    }
    Ok(())
}

#[derive(Clone, Debug, Serialize)]
struct Phase {
    path: &'static str,
    trajectories: u64,
    seconds: f64,
    trajectories_per_s: f64,
    /// Link bytes (header + valid parts) per second.
    bytes_per_s: f64,
    /// Mean link bytes per trajectory.
    mean_trajectory_bytes: f64,
    /// Newest trajectories' policy version minus the published one (0: weights arrived).
    version_seen: u64,
}

#[derive(Debug, Serialize)]
struct Report {
    source: Source,
    actors: u32,
    image: (u32, u32),
    rollout_len: u32,
    /// Each path's median round.
    phases: Vec<Phase>,
    /// Every round of both paths, in the order measured.
    rounds: Vec<Phase>,
    /// Remote (TCP) trajectories/s over local trajectories/s (medians).
    remote_over_local: f64,
    /// TLS over TCP, trajectories/s and link bytes/s (medians).
    tls_over_tcp: f64,
    tls_over_tcp_bytes: f64,
}

/// The link paths measured in each round, after local iceoryx2.
const LINKS: [(&str, &str); 2] = [("bridge + Zenoh TCP (127.0.0.1)", "tcp"), ("bridge + Zenoh TLS (127.0.0.1)", "tls")];

struct Children(Vec<Child>);

impl Drop for Children {
    /// Stops the children one after the other, in order (the actor host before the learner
    /// side, so that it stops its actors and removes its domain while the link is still up).
    fn drop(&mut self) {
        for c in &mut self.0 {
            // SAFETY: a signal to our own child.
            unsafe {
                libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
            }
            let deadline = Instant::now() + Duration::from_secs(10);
            while matches!(c.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn_self(args: &[String]) -> Result<Child> {
    let me = std::env::current_exe().context("locating navrl-bridge")?;
    let mut c = Command::new(me);
    c.args(args).stdin(Stdio::null()).env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()));
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
    unsafe {
        c.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    Ok(c.spawn()?)
}

/// Stands in for the learner in the run's domain, counts trajectories for `seconds` after the
/// first one; `start` launches whatever produces them once the services exist.
fn measure(path: &'static str, cfg: &Config, run_id: &str, seconds: f64, start: impl FnOnce() -> Result<Box<dyn std::any::Any>>) -> Result<Phase> {
    let stop = navrl::process::stop_flag()?;
    let iox = channels::domain(run_id)?;
    protocol::cleanup_stale(&iox)?;
    let node = protocol::create_node("navrl-bench", &iox)?;
    let scope = protocol::secret::scope(run_id, &protocol::secret::secret_from_env()?);
    let tch_ = channels::trajectory_channel(cfg, &scope);
    let mut sub = TrajectorySubscriber::new(&node, &tch_)?;
    let model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, tch::Device::Cpu);
    let flat = weights::to_flat(&model.vs);
    let mut publisher = WeightsPublisher::new(&node, &channels::weights_channel(cfg, &scope, flat.len()))?;
    const VERSION: u64 = 7;
    publisher.publish(&flat, VERSION, 0, navrl::protocol::Share { trajectories: cfg.distributed.trajectories_per_version, ahead: 0 })?;
    let producers = start()?;
    let (mut n, mut bytes, mut version_seen) = (0u64, 0u64, 0u64);
    let mut t0: Option<Instant> = None;
    let first_deadline = Instant::now() + Duration::from_secs(120);
    let mut last_conn = Instant::now();
    loop {
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted");
        }
        if t0.is_some_and(|t| t.elapsed().as_secs_f64() >= seconds) {
            break;
        }
        if t0.is_none() && Instant::now() > first_deadline {
            bail!("{path}: no trajectory within 120 s");
        }
        if sub.wait(Duration::from_millis(50))? == WaitOutcome::Ready {
            while let Some(t) = sub.receive()? {
                if t0.is_none() {
                    // The clock starts at the first arrival: start-up is not throughput.
                    t0 = Some(Instant::now());
                    continue;
                }
                n += 1;
                bytes += crate::wire::trajectory_wire_len(&tch_.shape, t.steps().len()) as u64;
                version_seen = version_seen.max(t.meta().policy_version);
            }
        }
        if last_conn.elapsed() > Duration::from_millis(200) {
            publisher.update_connections()?;
            last_conn = Instant::now();
        }
    }
    let secs = t0.map(|t| t.elapsed().as_secs_f64()).unwrap_or(seconds);
    drop(producers);
    drop((sub, publisher, node));
    protocol::cleanup_stale(&iox)?;
    channels::remove_domain(run_id)?;
    Ok(Phase {
        path,
        trajectories: n,
        seconds: secs,
        trajectories_per_s: n as f64 / secs,
        bytes_per_s: bytes as f64 / secs,
        mean_trajectory_bytes: if n > 0 { bytes as f64 / n as f64 } else { 0.0 },
        version_seen: VERSION.saturating_sub(version_seen),
    })
}

fn ratio(x: f64, over: f64) -> f64 {
    if over > 0.0 { x / over } else { 0.0 }
}

pub fn run(a: &BenchArgs) -> Result<()> {
    let mut l = ConfigLoader::new();
    for f in &a.configs {
        l.file(f)?;
    }
    for s in &a.sets {
        l.set(s)?;
    }
    l.set("distributed.trajectories_per_version=0")?;
    let cfg = l.finish()?;
    let dir = std::env::temp_dir().join(format!("navrl-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let config_path = dir.join("config.toml");
    navrl::fsutil::write_atomic(&config_path, cfg.to_toml().as_bytes())?;
    // The learner side's config per link: the run's, with the link's [remote] keys.
    let certs_dir = dir.join("certs");
    crate::certs::make(&crate::certs::CertsArgs::for_bench(&certs_dir))?;
    let mut link_configs = Vec::new();
    for (_, proto) in LINKS {
        let mut l = ConfigLoader::new();
        l.text(&cfg.to_toml(), "bench config")?;
        if proto == "tls" {
            l.file(&certs_dir.join("learner-host.toml"))?;
        } else {
            l.set("remote.insecure=true")?;
        }
        let path = dir.join(format!("config-{proto}.toml"));
        navrl::fsutil::write_atomic(&path, l.finish()?.to_toml().as_bytes())?;
        link_configs.push(path.display().to_string());
    }
    let config_s = config_path.display().to_string();
    let pid = std::process::id();
    // One secret for every run of the bench, in this process's environment before any thread
    // starts: the sources and the learner-side bridge it spawns inherit it.
    std::env::set_var(protocol::secret::RUN_SECRET_ENV, protocol::secret::new_secret()?);
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);

    let ids: Vec<u32> = (0..a.actors).collect();
    let synthetic = a.source == Source::Synthetic;
    let mut rounds = Vec::new();
    for round in 0..a.rounds {
        let local_id = format!("bench-l{pid}-{round}");
        let local = measure("local iceoryx2", &cfg, &local_id, a.seconds, || {
            let args = vec!["--config".into(), config_s.clone(), "--run-id".into(), local_id.clone()];
            let (program, args) = if synthetic { source_command(args)? } else { (actor_program()?, args) };
            Ok(Box::new(actors::start(program, args, ids.clone(), &protocol::secret::secret_from_env()?)?))
        })?;
        eprintln!("bench: round {round}: local {:.1} trajectories/s", local.trajectories_per_s);
        rounds.push(local);

        for (i, (path, proto)) in LINKS.into_iter().enumerate() {
            let remote_id = format!("bench-r{proto}{pid}-{round}");
            let endpoint = format!("{proto}/127.0.0.1:{}", a.port + i as u16);
            let remote = measure(path, &cfg, &remote_id, a.seconds, || {
                let learner = spawn_self(&["learner".into(), "--run-id".into(), remote_id.clone(), "--config".into(), link_configs[i].clone(), "--listen".into(), endpoint.clone()])?;
                let mut args: Vec<String> = vec![
                    "actors".into(),
                    "--connect".into(),
                    endpoint.clone(),
                    "--run-id".into(),
                    remote_id.clone(),
                    "--actors".into(),
                    a.actors.to_string(),
                    "--out".into(),
                    dir.join("actors").display().to_string(),
                ];
                if proto == "tls" {
                    args.extend(["--config".into(), certs_dir.join("actor-host-bench.toml").display().to_string()]);
                } else {
                    args.extend(["--insecure".into(), "--host-tag".into(), "bench".into()]);
                }
                if synthetic {
                    args.push("--synthetic".into());
                }
                let actors = spawn_self(&args)?;
                Ok(Box::new(Children(vec![actors, learner])))
            })?;
            eprintln!("bench: round {round}: {proto} {:.1} trajectories/s", remote.trajectories_per_s);
            rounds.push(remote);
        }
    }
    let median = |path_index: usize| -> Phase {
        let mut of: Vec<&Phase> = rounds.iter().skip(path_index).step_by(1 + LINKS.len()).collect();
        of.sort_by(|x, y| x.trajectories_per_s.total_cmp(&y.trajectories_per_s));
        of[of.len() / 2].clone()
    };
    let (local, remote, tls) = (median(0), median(1), median(2));
    let _ = std::fs::remove_dir_all(&dir);

    let report = Report {
        source: a.source,
        actors: a.actors,
        image: (cfg.env.image_height, cfg.env.image_width),
        rollout_len: cfg.learner.rollout_len,
        remote_over_local: ratio(remote.trajectories_per_s, local.trajectories_per_s),
        tls_over_tcp: ratio(tls.trajectories_per_s, remote.trajectories_per_s),
        tls_over_tcp_bytes: ratio(tls.bytes_per_s, remote.bytes_per_s),
        phases: vec![local, remote, tls],
        rounds,
    };
    println!("{} {}, {}x{} views, rollouts of up to {} steps, {:.0} s per path and round, {} round(s)", a.actors, if synthetic { "synthetic sources (full-length trajectories)" } else { "actors" }, report.image.0, report.image.1, report.rollout_len, a.seconds, a.rounds);
    println!("{:<32} {:>12} {:>14} {:>14} {:>10}", "path", "traj/s", "MB/s", "KB/traj", "weights");
    for p in &report.phases {
        println!(
            "{:<32} {:>12.1} {:>14.2} {:>14.1} {:>10}",
            p.path,
            p.trajectories_per_s,
            p.bytes_per_s / 1e6,
            p.mean_trajectory_bytes / 1e3,
            if p.version_seen == 0 { "crossed" } else { "MISSING" }
        );
    }
    println!("remote (TCP) / local: {:.2}", report.remote_over_local);
    println!("TLS / TCP: {:.2} (trajectories/s), {:.2} (MB/s)", report.tls_over_tcp, report.tls_over_tcp_bytes);
    if let Some(out) = &a.out {
        navrl::fsutil::write_atomic(out, &serde_json::to_vec_pretty(&report)?)?;
    }
    Ok(())
}
