//! `curves DIR...`: the learning curves of every test split (training's conditions and goals,
//! unseen conditions, unseen goals), from a run's checkpoints.
//!
//! Training's periodic evaluations measure training's split only. The held-out splits' curves
//! come afterwards (or while the run goes on): each checkpoint `checkpoints/epNNNNNNN` is played
//! on every split the run's final test plays, with the test's episodes and seed, so every point
//! of a curve is the same episodes and the last point is the run's own final test. The random
//! policy's success on those episodes is the same at every point and is written beside each.
//! Rows go to `<run>/curves.csv` after each checkpoint, so an interrupted command keeps what it
//! measured and a second one measures only the checkpoints that are new.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};

use navrl::config::ConfigLoader;
use navrl::env::{EnvSettings, World};
use navrl::eval::{evaluate, EvalSettings};

use crate::cli::CurvesArgs;
use crate::report::curves::{format, read, CurveRow};
use crate::report::runs::run_folders;
use crate::trained::{split_name, test_settings, test_splits, TrainedAgent};

/// The run's checkpoints that hold weights, by protocol point.
fn checkpoints(run: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let root = run.join("checkpoints");
    if !root.is_dir() {
        return Ok(Vec::new());
    }
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(&root)
        .with_context(|| format!("listing {}", root.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let point = p.file_name()?.to_str()?.strip_prefix("ep")?.parse::<u64>().ok()?;
            p.join("model.safetensors").is_file().then_some((point, p))
        })
        .collect();
    v.sort();
    Ok(v)
}

pub fn run(args: &CurvesArgs) -> Result<()> {
    let mut runs = Vec::new();
    for d in &args.dirs {
        if !d.is_dir() {
            bail!("{}: no such run or sweep folder", d.display());
        }
        runs.extend(run_folders(d)?);
    }
    for run in &runs {
        one_run(run, args)?;
    }
    Ok(())
}

fn one_run(run: &Path, args: &CurvesArgs) -> Result<()> {
    let cks = checkpoints(run)?;
    if cks.is_empty() {
        println!("{}: no checkpoints yet", run.display());
        return Ok(());
    }
    let mut l = ConfigLoader::new();
    l.file(&run.join("config.toml"))?;
    let cfg = l.finish()?;
    let threads = args.threads.unwrap_or(cfg.learner.threads);
    if threads > 0 {
        tch::set_num_threads(threads as i32);
    }
    let world = Arc::new(World::from_config(&cfg.world()).with_context(|| format!("loading map {} for {}", cfg.env.map, run.display()))?);
    let env = EnvSettings::from_config(&cfg.world());
    let base = test_settings(&cfg, args.episodes);
    let splits = test_splits(&world);
    let chance: Vec<f64> = splits.iter().map(|&s| navrl::env::chance::random_policy(&world, env, base.seed, base.episodes, s).success_rate).collect();

    // Rows measured before with the same number of episodes are kept; the rest are measured.
    let mut rows: BTreeMap<(u64, usize), CurveRow> = BTreeMap::new();
    for r in read(run)? {
        if let Some(k) = splits.iter().position(|&s| split_name(s) == r.split) {
            if r.episodes == base.episodes {
                rows.insert((r.episode, k), r);
            }
        }
    }
    let path = run.join("curves.csv");
    for (point, ck) in &cks {
        if (0..splits.len()).all(|k| rows.contains_key(&(*point, k))) {
            continue;
        }
        let agent = TrainedAgent::load(ck)?;
        let mut said = Vec::new();
        for (k, &split) in splits.iter().enumerate() {
            let settings = EvalSettings { split, ..base };
            let r = evaluate(&agent.model.net, &world, env, settings, agent.device);
            said.push(format!("{} {:.0}% (chance {:.0}%)", split_name(split), 100.0 * r.success_rate, 100.0 * chance[k]));
            rows.insert(
                (*point, k),
                CurveRow { episode: *point, split: split_name(split).to_string(), episodes: base.episodes, success_rate: r.success_rate, chance_success_rate: chance[k], mean_return: r.mean_return, mean_length: r.mean_length },
            );
        }
        let all: Vec<CurveRow> = rows.values().cloned().collect();
        navrl::fsutil::write_atomic(&path, format(&all).as_bytes()).with_context(|| format!("writing {}", path.display()))?;
        println!("{} episode {point}: {}", run.display(), said.join(" · "));
    }
    Ok(())
}
