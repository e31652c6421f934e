//! Checkpoints: a folder per checkpoint (weights, average weights, optimiser state, counters),
//! written under a temporary name and renamed, then `checkpoints/latest` pointed at it, so a
//! crash at any moment leaves the previous checkpoint intact.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::acer::Acer;

/// Counters that continue across a resume.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Progress {
    pub episodes: u64,
    pub env_steps: u64,
    pub updates: u64,
    pub skipped_updates: u64,
    pub version: u64,
    pub next_eval: u64,
    pub next_checkpoint: u64,
    pub wall_seconds: f64,
}

/// Writes a checkpoint named `ep{point:07}`: the protocol point it stands for.
pub fn save(run_dir: &Path, acer: &Acer, progress: &Progress, point: u64) -> Result<PathBuf> {
    let root = run_dir.join("checkpoints");
    std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
    let name = format!("ep{point:07}");
    let tmp = root.join(format!(".{name}.partial"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)?;
    acer.model.vs.save(tmp.join("model.safetensors")).context("saving model weights")?;
    if let Some(avg) = &acer.avg {
        avg.vs.save(tmp.join("average.safetensors")).context("saving average weights")?;
    }
    let state = acer.optim.state();
    let refs: Vec<(&str, &Tensor)> = state.iter().map(|(n, t)| (n.as_str(), t)).collect();
    Tensor::write_safetensors(&refs, tmp.join("optimizer.safetensors")).context("saving optimiser state")?;
    std::fs::write(tmp.join("progress.json"), serde_json::to_vec_pretty(progress)?)?;
    let dest = root.join(&name);
    let _ = std::fs::remove_dir_all(&dest);
    std::fs::rename(&tmp, &dest).with_context(|| format!("renaming into {}", dest.display()))?;
    navrl::fsutil::write_atomic(&root.join("latest"), name.as_bytes())?;
    Ok(dest)
}

/// The folder of the checkpoint that `checkpoints/latest` names, if there is one.
pub fn latest(run_dir: &Path) -> Option<PathBuf> {
    let root = run_dir.join("checkpoints");
    let name = std::fs::read_to_string(root.join("latest")).ok()?;
    Some(root.join(name.trim())).filter(|d| d.is_dir())
}

/// Loads the checkpoint that `checkpoints/latest` names into `acer`.
pub fn load_latest(run_dir: &Path, acer: &mut Acer) -> Result<Progress> {
    let root = run_dir.join("checkpoints");
    let latest = root.join("latest");
    let name = std::fs::read_to_string(&latest).with_context(|| format!("{}: no checkpoint to resume from", latest.display()))?;
    let dir = root.join(name.trim());
    acer.model.vs.load(dir.join("model.safetensors")).with_context(|| format!("{}: loading model weights", dir.display()))?;
    if let Some(avg) = &mut acer.avg {
        let p = dir.join("average.safetensors");
        if p.exists() {
            avg.vs.load(&p).with_context(|| format!("{}: loading average weights", dir.display()))?;
        } else {
            avg.vs.copy(&acer.model.vs)?;
        }
    }
    let state = Tensor::read_safetensors(dir.join("optimizer.safetensors")).with_context(|| format!("{}: loading optimiser state", dir.display()))?;
    if let Err(e) = acer.optim.load_state(&state) {
        bail!("{}: {e}", dir.display());
    }
    let progress: Progress = serde_json::from_slice(&std::fs::read(dir.join("progress.json"))?).with_context(|| format!("{}: progress.json", dir.display()))?;
    acer.version = progress.version;
    Ok(progress)
}
