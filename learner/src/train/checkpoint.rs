//! Checkpoints: a folder per checkpoint, written under a temporary name and renamed, then
//! `checkpoints/latest` pointed at it, so a crash or a full disk at any moment leaves the
//! previous checkpoint intact. A checkpoint holds the weights, the average weights, the
//! optimiser state and the counters (`progress.json`), the trainer's state (`trainer.bin`),
//! the single-process mode's actor (`actor.bin`: environment copies mid-episode, exploration)
//! and, under `learner.checkpoint_replay`, the replay buffer (`replay.bin`), which only the
//! latest checkpoint keeps; in the distributed mode, the evaluations still out on the actors
//! with the weights of their points (`evals.bin`).

use std::io::Write;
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

/// The trainer's state file of a checkpoint.
pub const TRAINER: &str = "trainer.bin";
/// The single-process mode's actor state file.
pub const ACTOR: &str = "actor.bin";
/// The replay buffer's file, in the latest checkpoint only.
pub const REPLAY: &str = "replay.bin";
/// The distributed mode's evaluations still out (`distributed::pending`).
pub const EVALS: &str = "evals.bin";

/// Writes `bytes` to a new file `path` and flushes it to the disk.
fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Flushes a file another library wrote to the disk: where the file system defers allocation,
/// a full disk can show only here.
fn sync(path: &Path) -> std::io::Result<()> {
    std::fs::File::open(path)?.sync_all()
}

/// Writes a checkpoint named `ep{point:07}`: the protocol point it stands for, with `files`
/// (name, contents) beside the weights. On any error the partial folder is removed and
/// `latest` still names the previous checkpoint.
pub fn save(run_dir: &Path, acer: &Acer, progress: &Progress, point: u64, files: &[(&str, &[u8])]) -> Result<PathBuf> {
    let root = run_dir.join("checkpoints");
    std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
    let name = format!("ep{point:07}");
    let tmp = root.join(format!(".{name}.partial"));
    let dest = root.join(&name);
    let written = (|| -> Result<()> {
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let at = |f: &str| tmp.join(f);
        let tensors = |file: &str, r: Result<(), tch::TchError>| -> Result<()> {
            let p = at(file);
            r.map_err(anyhow::Error::from).and_then(|()| Ok(sync(&p)?)).with_context(|| format!("writing {}", p.display()))
        };
        tensors("model.safetensors", acer.model.vs.save(at("model.safetensors")))?;
        if let Some(avg) = &acer.avg {
            tensors("average.safetensors", avg.vs.save(at("average.safetensors")))?;
        }
        let state = acer.optim.state();
        let refs: Vec<(&str, &Tensor)> = state.iter().map(|(n, t)| (n.as_str(), t)).collect();
        tensors("optimizer.safetensors", Tensor::write_safetensors(&refs, at("optimizer.safetensors")))?;
        write_synced(&at("progress.json"), &serde_json::to_vec_pretty(progress)?).with_context(|| format!("writing {}", at("progress.json").display()))?;
        for (file, bytes) in files {
            write_synced(&at(file), bytes).with_context(|| format!("writing {}", at(file).display()))?;
        }
        // A checkpoint of the same point (the final one, where training ended on a checkpoint
        // point) replaces the earlier one only once the new one is complete.
        let old = root.join(format!(".{name}.old"));
        let replacing = dest.is_dir();
        if replacing {
            let _ = std::fs::remove_dir_all(&old);
            std::fs::rename(&dest, &old).with_context(|| format!("moving {} aside", dest.display()))?;
        }
        std::fs::rename(&tmp, &dest).with_context(|| format!("renaming {} to {}", tmp.display(), dest.display()))?;
        if replacing {
            let _ = std::fs::remove_dir_all(&old);
        }
        let latest = root.join("latest");
        navrl::fsutil::write_atomic(&latest, name.as_bytes()).with_context(|| format!("pointing {} at {name}", latest.display()))?;
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    drop_older_replays(&root, &name);
    Ok(dest)
}

/// Removes `replay.bin` from every checkpoint but `keep`: resuming needs only the latest's,
/// and a replay can be hundreds of MB.
fn drop_older_replays(root: &Path, keep: &str) {
    let Ok(entries) = std::fs::read_dir(root) else { return };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("ep") && name != keep {
            let p = e.path().join(REPLAY);
            if p.exists() {
                if let Err(err) = std::fs::remove_file(&p) {
                    tracing::warn!("could not remove {}: {err}", p.display());
                }
            }
        }
    }
}

/// The folder of the checkpoint that `checkpoints/latest` names, if there is one.
pub fn latest(run_dir: &Path) -> Option<PathBuf> {
    let root = run_dir.join("checkpoints");
    let name = std::fs::read_to_string(root.join("latest")).ok()?;
    Some(root.join(name.trim())).filter(|d| d.is_dir())
}

/// A loaded checkpoint: its folder and counters.
pub struct Loaded {
    pub dir: PathBuf,
    pub progress: Progress,
}

impl Loaded {
    /// The contents of one of the checkpoint's state files, if it has it.
    pub fn file(&self, name: &str) -> Result<Option<Vec<u8>>> {
        let p = self.dir.join(name);
        match std::fs::read(&p) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
        }
    }
}

/// Loads the checkpoint that `checkpoints/latest` names into `acer`.
pub fn load_latest(run_dir: &Path, acer: &mut Acer) -> Result<Loaded> {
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
    let path = dir.join("progress.json");
    let progress: Progress = serde_json::from_slice(&std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?).with_context(|| format!("{}", path.display()))?;
    acer.version = progress.version;
    Ok(Loaded { dir, progress })
}
