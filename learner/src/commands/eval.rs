//! `eval --checkpoint PATH`: a trained agent on the test protocol (or N episodes) on any map;
//! writes `eval.json` and route pictures, and prints one line.
//!
//! Views are built at the checkpoint's configured image size whatever the map's own images
//! are, since the network's layers are sized for it. Everything is computed before anything is
//! written, so bad input (missing checkpoint, unreadable map) leaves nothing behind.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use serde::Serialize;

use navrl::config::{Config, ConfigLoader};
use navrl::env::{EnvSettings, Outcome, Split, World};
use navrl::eval::{evaluate, EvalSettings};

use crate::cli::EvalArgs;
use crate::report::routes::{encode_png, RoutePainter};
use crate::trained::{test_settings, TrainedAgent};

/// Route pictures written: the first episodes, enough to see how the agent drives.
const ROUTES: usize = 8;

#[derive(Serialize)]
struct EpisodeJson {
    start: u32,
    goal: u32,
    /// Node ids visited after each action.
    path: Vec<u32>,
    outcome: &'static str,
    #[serde(rename = "return")]
    episode_return: f32,
    success: bool,
}

#[derive(Serialize)]
struct EvalJson {
    checkpoint: String,
    train_episodes: u64,
    map: String,
    image_height: u32,
    image_width: u32,
    episodes: usize,
    greedy: bool,
    seed: u64,
    success_rate: f64,
    /// A uniformly random policy's success on the same episodes and rule.
    chance_success_rate: f64,
    mean_return: f64,
    mean_length: f64,
    mean_entropy: f64,
    appearance: &'static str,
    split: String,
    per_episode: Vec<EpisodeJson>,
}

/// Keys `--set` may change: the world and the protocol, not the network (whose layers are
/// sized by the image size and the model keys).
fn settable(key: &str) -> bool {
    (key.starts_with("env.") || key.starts_with("render.") || key.starts_with("protocol.")) && !key.starts_with("env.image_")
}

/// The run's configuration with `sets` layered on top, validated.
fn with_sets(run: &Config, sets: &[String]) -> Result<Config> {
    if sets.is_empty() {
        return Ok(run.clone());
    }
    let mut l = ConfigLoader::new();
    l.text(&run.to_toml(), "the run's config.toml")?;
    for s in sets {
        let key = s.split_once('=').map_or(s.as_str(), |(k, _)| k.trim());
        if !settable(key) {
            anyhow::bail!("--set {s}: eval changes only [env] (not env.image_*), [render] and [protocol] keys; the network is the run's");
        }
        l.set(s)?;
    }
    Ok(l.finish()?)
}

pub fn run(args: &EvalArgs) -> Result<()> {
    let agent = TrainedAgent::load(&args.checkpoint)?;
    let mut cfg = with_sets(&agent.config, &args.sets)?;
    if let Some(map) = &args.map {
        cfg.env.map = map.clone();
    }
    match args.threads {
        Some(n) => tch::set_num_threads(n as i32),
        None if cfg.learner.threads > 0 => tch::set_num_threads(cfg.learner.threads as i32),
        None => {}
    }
    let world = Arc::new(World::from_config(&cfg.world()).with_context(|| format!("loading map {} for {}", cfg.env.map, agent.checkpoint.display()))?);
    tracing::info!("{}", world.summary());
    if args.split == "unseen_goals" && !world.holds_out_goals() {
        // Without held-out goals every goal was a training goal: the test would be the seen one.
        bail!("--split unseen_goals: {} holds no goals out of training (env.held_out_goals = {}); train with env.held_out_goals > 0, or test with --split seen", agent.checkpoint.display(), cfg.env.held_out_goals);
    }
    // clap admits only the names of SPLITS.
    let settings = EvalSettings { split: crate::trained::split_named(&args.split).unwrap_or(Split::TRAIN), ..test_settings(&cfg, args.episodes) };
    let r = evaluate(&agent.model.net, &world, EnvSettings::from_config(&cfg.world()), settings, agent.device);
    let chance = navrl::env::chance::random_policy(&world, EnvSettings::from_config(&cfg.world()), settings.seed, settings.episodes, settings.split);

    let id = |i: usize| world.map.nodes[i].id;
    let per_episode = r
        .episodes
        .iter()
        .map(|e| EpisodeJson {
            start: id(e.start),
            goal: id(e.goal),
            path: e.path.iter().map(|&i| id(i)).collect(),
            outcome: match e.outcome {
                Outcome::Goal => "goal",
                Outcome::Offroad => "offroad",
                Outcome::Moved => "out_of_actions",
            },
            episode_return: e.episode_return,
            success: e.success,
        })
        .collect();
    let json = EvalJson {
        checkpoint: agent.checkpoint.display().to_string(),
        train_episodes: agent.episodes,
        map: cfg.env.map.clone(),
        image_height: cfg.env.image_height,
        image_width: cfg.env.image_width,
        episodes: r.episodes.len(),
        greedy: settings.greedy,
        seed: settings.seed,
        success_rate: r.success_rate,
        chance_success_rate: chance.success_rate,
        mean_return: r.mean_return,
        mean_length: r.mean_length,
        mean_entropy: r.mean_entropy,
        appearance: cfg.env.appearance.name(),
        split: args.split.clone(),
        per_episode,
    };
    let mut files: Vec<(PathBuf, Vec<u8>)> = vec![("eval.json".into(), serde_json::to_vec_pretty(&json)?)];
    let painter = RoutePainter::new(&world.map);
    for (i, e) in r.episodes.iter().take(ROUTES).enumerate() {
        let img = painter.draw(e, &format!("EPISODE {}", i + 1));
        files.push((PathBuf::from(format!("routes/route_{:03}.png", i + 1)), encode_png(&img)?));
    }

    let out = args.out.clone().unwrap_or_else(|| agent.run_dir.join("eval"));
    for (rel, bytes) in &files {
        let path = out.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        navrl::fsutil::write_atomic(&path, bytes)?;
    }
    println!(
        "{} on {} ({}, {}): success {:.1}% (chance {:.1}%), return {:.2}, length {:.2} over {} episodes — {}",
        agent.checkpoint.display(),
        cfg.env.map,
        cfg.env.appearance.name(),
        args.split,
        100.0 * r.success_rate,
        100.0 * chance.success_rate,
        r.mean_return,
        r.mean_length,
        r.episodes.len(),
        out.display()
    );
    Ok(())
}
