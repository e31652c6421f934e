//! `train --local`: environment copies, actor and learner in this one process, through the
//! same [`Trainer`] the distributed learner uses (Sample Factory's serial mode).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use tch::Device;

use navrl::acting::{Actor, ActorSettings, LocalSink, OwnedBuffer};
use navrl::config::{Config, ConfigLoader, DeviceKind};
use navrl::env::{EnvSettings, World};
use navrl::model::Model;
use navrl::policy::ExplorationPolicy;

use crate::cli::TrainArgs;
use crate::distributed::{train_distributed, DistributedArgs, Ended};
use crate::train::{checkpoint, Trainer};

/// The run was stopped by SIGINT or SIGTERM after writing its final checkpoint.
#[derive(Debug, thiserror::Error)]
#[error("interrupted; the final checkpoint is in {}; continue with the same command plus `--resume --out {}`", checkpoints.display(), run_dir.display())]
pub struct Interrupted {
    pub run_dir: PathBuf,
    pub checkpoints: PathBuf,
}

/// Writes the resolved configuration into the run folder; a resume writes it once its
/// checkpoint is known to fit it, so that a refused resume leaves the folder as it was.
pub fn write_config(run_dir: &Path, cfg: &Config) -> Result<()> {
    let path = run_dir.join("config.toml");
    navrl::fsutil::write_atomic(&path, cfg.to_toml().as_bytes()).with_context(|| format!("writing {}", path.display()))
}

pub fn device_of(cfg: &Config) -> Device {
    match cfg.learner.device {
        DeviceKind::Cpu => Device::Cpu,
        DeviceKind::Cuda => Device::Cuda(0),
    }
}

/// The resolved configuration: the command line's layers, over the run folder's saved
/// configuration on `--resume`, with `--actors N` last.
fn resolve(args: &TrainArgs) -> Result<Config> {
    let mut l = ConfigLoader::new();
    if args.resume {
        let dir = args.out.as_ref().expect("clap requires --out with --resume");
        l.file(&dir.join("config.toml")).with_context(|| format!("{}: --resume needs the run folder of an earlier run", dir.display()))?;
    }
    args.config.layer(&mut l)?;
    if let Some(n) = args.actors {
        l.set(&format!("distributed.actors={n}"))?;
    }
    Ok(l.finish()?)
}

/// A run id from the clock and the process id: unique per start on one machine.
fn fresh_run_id() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    format!("{:x}-{:x}", (nanos as u64) & 0xffff_ffff_ffff, std::process::id())
}

fn default_run_dir(cfg: &Config) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    Path::new(&cfg.run.out_root).join(format!(
        "{secs}-{}-{}-{}-s{}",
        cfg.model.fusion.name(),
        cfg.exploration.exploration.name(),
        if cfg.learner.trust_region { "tr" } else { "notr" },
        cfg.run.seed
    ))
}

pub fn run(args: &TrainArgs) -> Result<()> {
    let cfg = resolve(args)?;
    let run_dir = args.out.clone().unwrap_or_else(|| default_run_dir(&cfg));
    if !args.resume && run_dir.join("config.toml").exists() {
        bail!("{}: already holds a run; pass --resume to continue it, or choose another --out", run_dir.display());
    }
    let threads = cfg.core_split(args.local).learner_threads;
    if threads > 0 {
        tch::set_num_threads(threads as i32);
    }
    // Everything that can fail on bad input happens before the run folder is created.
    let world = Arc::new(World::from_config(&cfg.world())?);
    tracing::info!("{}", world.summary());
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    if !args.resume {
        write_config(&run_dir, &cfg)?;
    }
    let summary = if args.local {
        tracing::info!(run_dir = %run_dir.display(), "training in one process (local mode)");
        train_local(&cfg, world, &run_dir, args.resume, args.quiet)?
    } else {
        let run_id = args.run_id.clone().unwrap_or_else(fresh_run_id);
        tracing::info!(run_dir = %run_dir.display(), run_id, actors = cfg.distributed.actors, "training with actor processes (distributed mode)");
        let a = DistributedArgs { run_dir: &run_dir, run_id: &run_id, actors: cfg.distributed.actors, resume: args.resume, quiet: args.quiet };
        match train_distributed(&cfg, world, a)? {
            Ended::Finished(s) => *s,
            Ended::Interrupted => {
                let checkpoints = checkpoint::latest(&run_dir).unwrap_or_else(|| run_dir.join("checkpoints"));
                return Err(Interrupted { run_dir, checkpoints }.into());
            }
        }
    };
    println!(
        "test success {:.1}% (return {:.2}) after {} training episodes, {} updates, {:.0} s. {}",
        summary.test_success_rate * 100.0,
        summary.test_mean_return,
        summary.train_episodes,
        summary.learner_updates,
        summary.wall_seconds,
        where_things_are(&run_dir)
    );
    Ok(())
}

/// The end line's second half: the run folder, its summary, its latest checkpoint, its curves
/// and its figures (or how to draw them).
fn where_things_are(run_dir: &Path) -> String {
    let d = run_dir.display();
    let latest = checkpoint::latest(run_dir).map_or_else(|| "none".to_string(), |p| p.display().to_string());
    let figures = run_dir.join("figures");
    let figures = if figures.is_dir() { figures.display().to_string() } else { format!("`./launch.sh report {d}` draws them") };
    format!(
        "Run folder: {d}; summary: {}; latest checkpoint: {latest}; curves: metrics.csv and TensorBoard events (`tensorboard --logdir {d}`); figures: {figures}",
        run_dir.join("summary.json").display()
    )
}

/// The one progress display of a training run: episodes, rate, ETA, latest evaluation.
pub fn progress_bar(total: u64, quiet: bool) -> ProgressBar {
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} episodes  {per_sec}  ETA {eta}  {msg}").expect("valid template").progress_chars("=> "));
    bar
}

pub fn train_local(cfg: &Config, world: Arc<World>, run_dir: &Path, resume: bool, quiet: bool) -> Result<crate::train::Summary> {
    let device = device_of(cfg);
    tch::manual_seed(cfg.run.seed as i64);
    let mut trainer = Trainer::new(cfg.clone(), world.clone(), run_dir, resume, device)?;
    let actor_model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, device);
    let settings = ActorSettings {
        actor_id: 0,
        envs: cfg.actor.envs,
        rollout_len: cfg.learner.rollout_len,
        seed: cfg.run.seed ^ trainer.progress.episodes,
    };
    let mut actor: Actor<OwnedBuffer> = Actor::new(world, EnvSettings::from_config(&cfg.world()), settings, ExplorationPolicy::new(cfg.exploration.clone()), actor_model, device);
    actor.copy_weights(&trainer.acer.model.vs, trainer.acer.version);
    if let Some((path, bytes)) = trainer.take_restored_actor() {
        let restored = navrl::snapshot::Reader::open(&bytes, ACTOR_TAG, ACTOR_VERSION).and_then(|mut r| {
            actor.load_state(&mut r)?;
            r.finish()
        });
        restored.with_context(|| format!("{}", path.display()))?;
    } else if resume {
        tracing::warn!("the checkpoint holds no actor state (actor.bin): the environment copies start new episodes, so the run continues, not exactly");
    }
    if resume {
        write_config(run_dir, cfg)?;
    }
    trainer.open_metrics()?;

    let total = cfg.protocol.train_episodes;
    let bar = progress_bar(total, quiet);
    bar.set_position(trainer.progress.episodes.min(total));
    let started = Instant::now();
    let mut sink = LocalSink::default();
    while !trainer.done() {
        let Ok(_) = actor.step(trainer.progress.episodes, &mut sink);
        for t in sink.done.drain(..) {
            trainer.ingest(&t);
        }
        if trainer.ready() {
            trainer.train_iteration()?;
            navrl::stage!("weights_load", actor.copy_weights(&trainer.acer.model.vs, trainer.acer.version));
        }
        if trainer.checkpoint_is_due() {
            trainer.set_actor_state(actor_state(&mut actor));
        }
        trainer.periodic()?;
        bar.set_position(trainer.progress.episodes.min(total));
        if let Some(e) = trainer.last_eval {
            bar.set_message(format!("eval success {:.0}%  return {:.2}  updates {}", e.success * 100.0, e.mean_return, trainer.progress.updates));
        }
    }
    bar.finish_and_clear();
    tracing::info!(seconds = format!("{:.1}", started.elapsed().as_secs_f64()), "training done; running the test episodes");
    trainer.train_draws = Some(actor.draws());
    trainer.set_actor_state(actor_state(&mut actor));
    trainer.finish()
}

/// The tag and layout version of `actor.bin`.
const ACTOR_TAG: &[u8; 8] = b"NAVRLACT";
const ACTOR_VERSION: u32 = 1;

/// The actor's state as a checkpoint's `actor.bin` holds it.
fn actor_state(actor: &mut Actor<OwnedBuffer>) -> Vec<u8> {
    let mut w = navrl::snapshot::Writer::new(ACTOR_TAG, ACTOR_VERSION);
    actor.save_state(&mut w);
    w.bytes
}
