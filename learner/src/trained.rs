//! A trained agent read back from disk: a run folder (its latest checkpoint) or one checkpoint
//! folder inside it, with the network built from the run's `config.toml`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use tch::Device;

use navrl::config::{Config, ConfigLoader, DeviceKind};
use navrl::eval::EvalSettings;
use navrl::model::Model;

use crate::train::checkpoint::Progress;

pub struct TrainedAgent {
    pub run_dir: PathBuf,
    pub checkpoint: PathBuf,
    pub config: Config,
    pub model: Model,
    /// Training episodes behind the checkpoint.
    pub episodes: u64,
    pub device: Device,
}

impl TrainedAgent {
    /// Loads `path`: a run folder (→ `checkpoints/latest`) or a checkpoint folder
    /// (`…/checkpoints/epNNNNNNN`). Errors name the path and what is missing.
    pub fn load(path: &Path) -> Result<TrainedAgent> {
        if !path.exists() {
            bail!("{}: no such run folder or checkpoint", path.display());
        }
        let (run_dir, checkpoint) = if path.join("model.safetensors").is_file() {
            let run = path.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_default();
            (run, path.to_path_buf())
        } else if path.join("checkpoints").is_dir() || path.join("config.toml").is_file() {
            let latest = path.join("checkpoints/latest");
            let name = std::fs::read_to_string(&latest).with_context(|| format!("{}: no checkpoint yet (cannot read {})", path.display(), latest.display()))?;
            let ck = path.join("checkpoints").join(name.trim());
            if !ck.join("model.safetensors").is_file() {
                bail!("{}: names checkpoint {}, which has no model.safetensors", latest.display(), ck.display());
            }
            (path.to_path_buf(), ck)
        } else {
            bail!("{}: neither a run folder (with checkpoints/) nor a checkpoint folder (with model.safetensors)", path.display());
        };
        let config_path = run_dir.join("config.toml");
        if !config_path.is_file() {
            bail!("{}: the run's configuration {} is missing, so the network's architecture is unknown", checkpoint.display(), config_path.display());
        }
        let mut l = ConfigLoader::new();
        l.file(&config_path)?;
        let config = l.finish()?;
        // A checkpoint trained on a GPU evaluates on the CPU where there is none.
        let device = if config.learner.device == DeviceKind::Cuda && tch::Cuda::is_available() { Device::Cuda(0) } else { Device::Cpu };
        let mut model = Model::new(&config.model, config.env.image_height, config.env.image_width, device);
        let weights = checkpoint.join("model.safetensors");
        model
            .vs
            .load(&weights)
            .with_context(|| format!("{}: does not fit the network of {} (another architecture?)", weights.display(), config_path.display()))?;
        let progress_path = checkpoint.join("progress.json");
        let episodes = std::fs::read(&progress_path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Progress>(&b).ok())
            .map_or(0, |p| p.episodes);
        Ok(TrainedAgent { run_dir, checkpoint, config, model, episodes, device })
    }
}

/// The settings of the run's final test (the trainer evaluates its `test_episodes` with this
/// seed), so that evaluating the final checkpoint on the training map gives the same episodes.
/// `episodes` other than the test count takes the first episodes of the same sequence.
pub fn test_settings(cfg: &Config, episodes: Option<u32>) -> EvalSettings {
    EvalSettings {
        episodes: episodes.unwrap_or(cfg.protocol.test_episodes),
        greedy: cfg.protocol.eval_greedy,
        seed: navrl::env::episodes::eval_seed(cfg.run.seed, navrl::env::episodes::test_salt()),
        split: navrl::env::Split::TRAIN,
        threads: cfg.protocol.eval_threads(),
    }
}

/// The splits a run's final test plays, in order: training's conditions and goals, then
/// unseen conditions (a world whose pictures vary) and unseen goals (when goals are held out).
pub fn test_splits(world: &navrl::env::World) -> Vec<navrl::env::Split> {
    use navrl::env::Split;
    let mut v = vec![Split::TRAIN];
    if world.appearance.mode != navrl::config::AppearanceMode::Fixed {
        v.push(Split::UNSEEN_CONDITIONS);
    }
    if world.holds_out_goals() {
        v.push(Split::UNSEEN_GOALS);
    }
    v
}

/// The test splits by the names the command line, `curves.csv` and `eval.json` use, in the
/// order of the final test.
pub const SPLITS: [(&str, navrl::env::Split); 3] =
    [("seen", navrl::env::Split::TRAIN), ("unseen_conditions", navrl::env::Split::UNSEEN_CONDITIONS), ("unseen_goals", navrl::env::Split::UNSEEN_GOALS)];

/// A split's name in [`SPLITS`].
pub fn split_name(split: navrl::env::Split) -> &'static str {
    SPLITS.iter().find(|(_, s)| *s == split).map_or("seen", |(name, _)| name)
}

/// The split of a name in [`SPLITS`].
pub fn split_named(name: &str) -> Option<navrl::env::Split> {
    SPLITS.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}
