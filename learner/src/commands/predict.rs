//! `predict`: the system model ([`crate::predict`]) calibrated on one single-process run,
//! checked against other runs of the same world (its prediction error, printed per run), and
//! its predictions for machines this host is not: more actor cores, a GPU learner, actor hosts
//! over a link.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};

use navrl::config::{Config, ConfigLoader};
use navrl::model::{flops, InputShape};

use crate::cli::PredictArgs;
use crate::json::read_json;
use crate::predict::{error, predict, Costs, Machine, Prediction, Protocol};

/// Stages of the acting loop (environment steps include their renders).
const ACTING: [&str; 6] = ["env_step", "inference", "preprocess", "trajectory_write", "publish", "weights_load"];

/// What a run folder says about the run.
struct RunFacts {
    dir: PathBuf,
    cfg: Config,
    /// Actor processes; 0 in the single-process mode.
    actors: u32,
    train_episodes: f64,
    eval_episodes: f64,
    /// Of `eval_episodes`: the final tests' episodes per split, and the splits.
    test_episodes: f64,
    test_splits: f64,
    /// Whether its actors ran its evaluations (their profiles count some).
    eval_on_actors: bool,
    env_steps: f64,
    updates: f64,
    wall: f64,
    /// The split its summary records (runs from before it was recorded have none).
    split: Option<navrl::config::CoreSplit>,
    stages: BTreeMap<String, f64>,
}

fn number(v: &Value, key: &str, file: &Path) -> Result<f64> {
    v[key].as_f64().with_context(|| format!("{}: field `{key}` is missing or not a number", file.display()))
}

fn read_run(dir: &Path) -> Result<RunFacts> {
    let summary_path = dir.join("summary.json");
    let s = read_json(&summary_path).with_context(|| format!("{} is not a finished run folder (no summary.json)", dir.display()))?;
    let mut loader = ConfigLoader::new();
    loader.file(&dir.join("config.toml"))?;
    let cfg = loader.finish()?;
    let profile_path = dir.join("profile.json");
    let profile = read_json(&profile_path)?;
    let stages = profile["stages"]
        .as_object()
        .with_context(|| format!("{}: no `stages` table", profile_path.display()))?
        .iter()
        .map(|(k, v)| (k.clone(), v["seconds"].as_f64().unwrap_or(0.0)))
        .collect();
    let train_episodes = number(&s, "train_episodes", &summary_path)?;
    let tests = number(&s, "test_episodes", &summary_path)?;
    let splits = 1 + ["test_unseen_conditions", "test_unseen_goals"].iter().filter(|k| !s[**k].is_null()).count();
    let eval_episodes = periodic_eval_episodes(&cfg, train_episodes) + tests * splits as f64;
    let actors = actor_profiles(dir)?;
    Ok(RunFacts {
        dir: dir.to_path_buf(),
        actors: actors.len() as u32,
        train_episodes,
        eval_episodes,
        test_episodes: tests,
        test_splits: splits as f64,
        eval_on_actors: actor_evaluations(&actors)? > 0,
        env_steps: number(&s, "env_steps", &summary_path)?,
        updates: number(&s, "learner_updates", &summary_path)?,
        wall: number(&s, "wall_seconds", &summary_path)?,
        split: match s.get("split") {
            None => None,
            Some(v) => Some(serde_json::from_value(v.clone()).with_context(|| format!("{}: `split`: expected {{\"learner_threads\": N, \"shares_ahead\": N}}", summary_path.display()))?),
        },
        stages,
        cfg,
    })
}

/// Episodes the periodic evaluations of `train_episodes` training episodes take.
fn periodic_eval_episodes(cfg: &Config, train_episodes: f64) -> f64 {
    let p = &cfg.protocol;
    (train_episodes as u64 / p.eval_every.max(1)) as f64 * p.eval_episodes as f64
}

/// The `profile-actor-N.json` of a distributed run's actor processes (one each); none in the
/// single-process mode.
fn actor_profiles(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    Ok(entries.flatten().filter(|e| e.file_name().to_string_lossy().starts_with("profile-actor-")).map(|e| e.path()).collect())
}

/// Evaluations the actors of a distributed run ran (`measures.evaluations` of their
/// profiles; runs from before evaluation on the actors have none).
fn actor_evaluations(profiles: &[PathBuf]) -> Result<u64> {
    let mut n = 0;
    for p in profiles {
        n += read_json(p)?["measures"]["evaluations"].as_u64().unwrap_or(0);
    }
    Ok(n)
}

impl RunFacts {
    fn seconds(&self, names: &[&str]) -> f64 {
        names.iter().map(|n| self.stages.get(*n).copied().unwrap_or(0.0)).sum()
    }

    /// The learner threads and shares ahead the run used: as its summary records them, or for
    /// a run whose summary does not, as its configuration gives them by today's rule.
    fn split(&self) -> navrl::config::CoreSplit {
        self.split.unwrap_or_else(|| self.cfg.core_split(self.actors == 0))
    }

    /// The learner's libtorch threads in that split, 0 (libtorch's default) as one per core of
    /// this host, which has `cores`.
    fn learner_threads(&self, cores: f64) -> u32 {
        match self.split().learner_threads {
            0 => cores.max(1.0) as u32,
            n => n,
        }
    }

    fn protocol(&self) -> Protocol {
        Protocol { train_episodes: self.train_episodes, eval_episodes: self.eval_episodes, test_episodes: self.test_episodes * self.test_splits, test_splits: self.test_splits }
    }

    /// The machine this run ran on: this host's cores, the run's own settings.
    fn machine(&self, cores: f64) -> Machine {
        Machine {
            cores,
            actors: self.actors,
            remote_cores: 0.0,
            link_bytes_per_s: 0.0,
            learner_threads: self.learner_threads(cores),
            shares_ahead: self.split().shares_ahead,
            gpu_flops: None,
            onpolicy_batch: onpolicy_batch(&self.cfg, self.actors),
            eval_on_actors: self.eval_on_actors,
        }
    }
}

/// Trajectories per on-policy update with `actors` actor processes (0: single-process), as the
/// distributed learner sets it.
fn onpolicy_batch(cfg: &Config, actors: u32) -> f64 {
    let b = cfg.learner.batch_trajectories as f64;
    let quota = cfg.distributed.trajectories_per_version as f64;
    if actors == 0 || quota == 0.0 { b } else { b.min(quota * actors as f64) }
}

/// FLOPs of a mean update: the on-policy and replay batches' rows in the protocol's mix, every
/// state view distinct where views change per visit and at most one per node otherwise.
fn update_flops(cfg: &Config, steps_per_episode: f64, nodes: f64) -> f64 {
    let l = &cfg.learner;
    let steps_per_trajectory = steps_per_episode.min(l.rollout_len as f64).max(1.0);
    let per_visit = cfg.env.appearance == navrl::config::AppearanceMode::PerVisit;
    let rows_of = |trajectories: f64| trajectories * steps_per_trajectory;
    let one = |trajectories: f64| {
        let rows = rows_of(trajectories);
        let states = if per_visit { rows } else { rows.min(nodes) };
        let goals = trajectories.min(nodes);
        flops::forward_flops(&cfg.model, cfg.env.image_height, cfg.env.image_width, states as u64, goals as u64, rows as u64) as f64
    };
    let passes = 3.0 + cfg.learner.trust_region as u8 as f64;
    let r = l.replay_ratio as f64;
    passes * (one(l.batch_trajectories as f64) + r * one(l.replay_batch_trajectories as f64)) / (1.0 + r)
}

/// Costs of the world of a single-process run.
fn calibrate(run: &RunFacts, nodes: f64, cores: f64) -> Result<Costs> {
    if run.actors > 0 {
        bail!("{}: the calibration run must be a single-process run (--local); this one had {} actor processes", run.dir.display(), run.actors);
    }
    let e = run.train_episodes.max(1.0);
    let acting = run.seconds(&ACTING);
    let update = run.seconds(&navrl::profile::UPDATE_STAGES) + run.seconds(&["replay_sample"]);
    let eval = run.stages.get("evaluation").copied().unwrap_or(0.0);
    let shape = InputShape::new(run.cfg.env.image_height, run.cfg.env.image_width, run.cfg.model.downsample);
    let steps_per_episode = run.env_steps / e;
    // Actor hosts send every view in full: a trajectory per episode at most rollout_len steps.
    let trajectories = (steps_per_episode / run.cfg.learner.rollout_len as f64).ceil().max(1.0);
    let bytes_per_episode = (steps_per_episode + 2.0 * trajectories) * shape.input_len() as f64 + steps_per_episode * 20.0 + trajectories * 72.0;
    Ok(Costs {
        acting_per_episode: acting / e,
        updates_per_episode: run.updates / e,
        onpolicy_batch: onpolicy_batch(&run.cfg, 0),
        seconds_per_update: update / run.updates.max(1.0),
        learner_threads: run.learner_threads(cores),
        eval_per_episode: eval / run.eval_episodes.max(1.0),
        other_per_episode: (run.wall - acting - update - eval).max(0.0) / e,
        bytes_per_episode,
        flops_per_update: update_flops(&run.cfg, steps_per_episode, nodes),
    })
}

fn mode_of(run: &RunFacts) -> String {
    if run.actors == 0 {
        format!("single-process, {} learner threads", run.cfg.learner.threads)
    } else {
        let s = run.split();
        format!("{} actors, shares_ahead {}, {} learner threads", run.actors, s.shares_ahead, s.learner_threads)
    }
}

pub fn run(args: &PredictArgs) -> Result<()> {
    let cores = std::thread::available_parallelism().map(|n| n.get() as f64).unwrap_or(1.0);
    let cal = read_run(&args.calibrate)?;
    let world = navrl::map::Map::load(&cal.cfg.env.map).with_context(|| format!("loading the map of {}", cal.dir.display()))?;
    let costs = calibrate(&cal, world.len() as f64, cores)?;
    println!("calibration: {} ({} episodes, {:.1} s)", cal.dir.display(), cal.train_episodes, cal.wall);
    println!(
        "  acting {:.1} ms/episode, {:.2} updates/episode at {:.1} ms, evaluation {:.1} ms/episode, other {:.1} ms/episode, {:.0} KB/episode over a link, {:.2} GFLOP/update",
        costs.acting_per_episode * 1e3,
        costs.updates_per_episode,
        costs.seconds_per_update * 1e3,
        costs.eval_per_episode * 1e3,
        costs.other_per_episode * 1e3,
        costs.bytes_per_episode / 1e3,
        costs.flops_per_update / 1e9
    );

    let mut checks = Vec::new();
    if !args.check.is_empty() {
        println!("\n{:<48} {:<44} {:>10} {:>10} {:>8}", "run", "mode", "measured", "predicted", "error");
    }
    for dir in &args.check {
        let r = read_run(dir)?;
        let p = predict(&costs, &r.machine(cores), &r.protocol());
        let err = error(p.total, r.wall);
        println!("{:<48} {:<44} {:>9.1}s {:>9.1}s {:>+7.1}%", dir.display().to_string(), mode_of(&r), r.wall, p.total, err * 100.0);
        checks.push(json!({"run": dir, "mode": mode_of(&r), "measured_s": r.wall, "predicted_s": p.total, "error": err}));
    }
    if !checks.is_empty() {
        let mean_abs = checks.iter().map(|c| c["error"].as_f64().unwrap_or(0.0).abs()).sum::<f64>() / checks.len() as f64;
        println!("mean absolute error: {:.1}%", mean_abs * 100.0);
    }

    // The full protocol of the calibration's configuration on machines this one is not.
    let tests = cal.test_episodes * cal.test_splits;
    let full = Protocol {
        train_episodes: args.episodes as f64,
        eval_episodes: periodic_eval_episodes(&cal.cfg, args.episodes as f64) + tests,
        test_episodes: tests,
        test_splits: cal.test_splits,
    };
    let threads = cal.learner_threads(cores);
    let batch = onpolicy_batch(&cal.cfg, 0);
    // Machines with actors evaluate as the calibration's configuration says (on the actors by default).
    let base = Machine {
        cores,
        actors: 0,
        remote_cores: 0.0,
        link_bytes_per_s: 0.0,
        learner_threads: threads,
        shares_ahead: 0,
        gpu_flops: None,
        onpolicy_batch: batch,
        eval_on_actors: cal.cfg.distributed.eval_on_actors,
    };
    let gpu = args.gpu_tflops * 1e12;
    let mut rows: Vec<(String, Prediction)> = vec![
        (format!("this host ({cores} cores), single-process"), predict(&costs, &base, &full)),
        ("this host, 2 actors, lock-step".to_string(), predict(&costs, &Machine { actors: 2, ..base }, &full)),
    ];
    for n in [4u32, 8, 16] {
        let host = Machine { cores: n as f64 + threads as f64, actors: n, shares_ahead: 1, ..base };
        rows.push((format!("{} cores: {n} actors + the learner's {threads}, shares_ahead 1", n + threads), predict(&costs, &host, &full)));
    }
    let host = Machine { cores: 16.0 + threads as f64, actors: 16, shares_ahead: 1, eval_on_actors: !base.eval_on_actors, ..base };
    let where_ = if host.eval_on_actors { "on the actors" } else { "in the learner" };
    rows.push((format!("{} cores as above, evaluation {where_}", 16 + threads), predict(&costs, &host, &full)));
    for n in [4u32, 16] {
        let host = Machine { cores: n as f64 + 1.0, actors: n, shares_ahead: 1, gpu_flops: Some(gpu), ..base };
        rows.push((format!("GPU learner ({} TFLOP/s) + {n} actor cores", args.gpu_tflops), predict(&costs, &host, &full)));
    }
    for (hosts, mb) in [(2u32, args.link_mb_s), (2, 125.0), (8, 125.0)] {
        let m = Machine { actors: 2, remote_cores: hosts as f64 * 4.0, link_bytes_per_s: mb * 1e6, shares_ahead: 1, ..base };
        rows.push((format!("this host's 2 actors + {hosts} hosts of 4 actor cores, {mb:.0} MB/s link"), predict(&costs, &m, &full)));
    }
    println!("\npredicted: the full protocol ({} training, {} evaluated episodes)", full.train_episodes, full.eval_episodes);
    println!("{:<72} {:>9} {:>9} {:>9} {:>9}", "machine", "acting", "learning", "eval", "total");
    for (name, p) in &rows {
        println!("{:<72} {:>8.0}s {:>8.0}s {:>8.0}s {:>8.0}s", name, p.acting, p.learning, p.evaluation, p.total);
    }
    if let Some(out) = &args.out {
        let v = json!({
            "calibration": cal.dir, "costs": {"acting_per_episode_s": costs.acting_per_episode, "updates_per_episode": costs.updates_per_episode,
                "seconds_per_update": costs.seconds_per_update, "eval_per_episode_s": costs.eval_per_episode, "other_per_episode_s": costs.other_per_episode,
                "bytes_per_episode": costs.bytes_per_episode, "flops_per_update": costs.flops_per_update},
            "checks": checks,
            "predictions": rows.iter().map(|(n, p)| json!({"machine": n, "acting_s": p.acting, "learning_s": p.learning, "evaluation_s": p.evaluation, "total_s": p.total})).collect::<Vec<_>>(),
        });
        navrl::fsutil::write_atomic(out, serde_json::to_string_pretty(&v)?.as_bytes())?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
