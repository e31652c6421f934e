//! The channel settings of a run, derived from its configuration in one place so that the
//! learner and every actor open the services with identical values.

use std::time::Duration;
use super::{EvalChannel, TrajectoryChannel, TrajectoryShape, WeightsChannel};
use crate::config::Config;

/// Loans an actor may hold at once beyond its environment copies' rollouts.
const LEARNER_HOLDS: usize = 4;

pub fn trajectory_channel(cfg: &Config, run_id: &str) -> TrajectoryChannel {
    TrajectoryChannel {
        run_id: run_id.to_string(),
        max_actors: cfg.distributed.max_actors as usize,
        inbox: cfg.distributed.inbox as usize,
        learner_holds: LEARNER_HOLDS,
        held_views: cfg.distributed.held_views as usize,
        shape: trajectory_shape(cfg),
    }
}

/// A trajectory's layout: its views are the pooled network inputs
/// ([`crate::model::input::pool`]), `image / model.downsample` on each side.
pub fn trajectory_shape(cfg: &Config) -> TrajectoryShape {
    let input = crate::model::InputShape::new(cfg.env.image_height, cfg.env.image_width, cfg.model.downsample);
    TrajectoryShape { max_steps: cfg.learner.rollout_len as usize, height: input.net_height(), width: input.net_width() }
}

pub fn weights_channel(cfg: &Config, run_id: &str, weights_len: usize) -> WeightsChannel {
    WeightsChannel { run_id: run_id.to_string(), max_actors: cfg.distributed.max_actors as usize, len: weights_len }
}

/// Evaluation requests outstanding at once (and buffered by each actor).
pub const EVAL_QUEUE: usize = 8;

/// The evaluation channels: requests carry `weights_len` parameters, reports up to the
/// protocol's longest evaluation.
pub fn eval_channel(cfg: &Config, run_id: &str, weights_len: usize) -> EvalChannel {
    EvalChannel {
        run_id: run_id.to_string(),
        max_actors: cfg.distributed.max_actors as usize,
        weights_len,
        max_episodes: cfg.protocol.eval_episodes.max(cfg.protocol.test_episodes).max(1) as usize,
        queue: EVAL_QUEUE,
    }
}

/// How long a process of the run waits for another one creating a service or port it opens.
pub const CREATION_TIMEOUT: Duration = Duration::from_secs(10);

/// Prefix of every shared-memory file of a run's iceoryx2 domain.
fn prefix(run_id: &str) -> String {
    format!("nrl_{run_id}_")
}

/// The run's own iceoryx2 domain: its files carry the run id, so two runs never meet, a
/// finished run can remove everything it made, and a killed run's residue can be found.
pub fn domain(run_id: &str) -> Result<iceoryx2::config::Config, super::OpenError> {
    use iceoryx2::prelude::{FileName, SemanticString};
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(prefix(run_id).as_bytes())
        .map_err(|e| super::OpenError::InvalidSetting { name: prefix(run_id), reason: format!("{e:?}") })?;
    // How long opening a service waits for another process that is creating it. iceoryx2's
    // 1 s is too short on a loaded machine: with a load average of 10 on 2 cores an actor failed
    // to open `eval-reports` (HangsInCreation) while its sibling was still creating it.
    config.global.creation_timeout = CREATION_TIMEOUT;
    Ok(config)
}

/// Takes group and other users' permission bits off every shared-memory file of the run's
/// domain. iceoryx2 creates a run's files for their owner only, except the domain's management
/// segment, which it opens to everyone (mode 666); call this after creating the domain's first
/// node, so that no other user can open anything of the run. Returns the files changed.
pub fn restrict_domain(run_id: &str) -> std::io::Result<Vec<std::path::PathBuf>> {
    use std::os::unix::fs::PermissionsExt;
    let mut changed = Vec::new();
    for e in std::fs::read_dir("/dev/shm")?.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix(run_id)) {
            continue;
        }
        let mode = e.metadata()?.permissions().mode();
        if mode & 0o077 != 0 {
            std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(mode & 0o700))?;
            changed.push(e.path());
        }
    }
    Ok(changed)
}

/// Removes the domain's one permanent file; call after every node of the run is gone.
pub fn remove_domain(run_id: &str) -> Result<(), super::OpenError> {
    let config = domain(run_id)?;
    // SAFETY: called by the learner after its actors stopped and its own node was dropped, so
    // no process of this run uses the domain any more.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<iceoryx2::prelude::ipc::Service>(&config) };
    remove_domain_files(run_id, &config);
    Ok(())
}

/// Removes every file of the run's domain still on the machine: in /dev/shm and under
/// iceoryx2's root folder (nodes, services), with the folders that held only such files. An
/// actor killed while it was creating its node leaves files that iceoryx2's dead-node clean-up
/// does not list. Only for a domain none of whose processes is alive.
fn remove_domain_files(run_id: &str, config: &iceoryx2::config::Config) -> usize {
    use iceoryx2::prelude::SemanticString;
    fn sweep(dir: &std::path::Path, prefix: &str, depth: usize) -> usize {
        let mut removed = 0;
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = e.path();
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                if depth > 0 {
                    let n = sweep(&path, prefix, depth - 1);
                    // A node's own folder (the innermost level) emptied here was the run's; the
                    // folders above it are every run's.
                    if depth == 1 && n > 0 && std::fs::remove_dir(&path).is_ok() {
                        removed += 1;
                    }
                    removed += n;
                }
            } else if e.file_name().to_string_lossy().starts_with(prefix) && std::fs::remove_file(&path).is_ok() {
                removed += 1;
            }
        }
        removed
    }
    let prefix = prefix(run_id);
    let root = std::path::PathBuf::from(String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned());
    let removed = sweep(std::path::Path::new("/dev/shm"), &prefix, 0) + sweep(&root, &prefix, 3);
    if removed > 0 {
        tracing::debug!(run = run_id, removed, "removed files of the run's domain");
    }
    removed
}

/// Cleans the domains of runs that were killed outright: the resources of their dead nodes,
/// then the domain file of any domain without a live node. Returns the run ids cleaned.
pub fn cleanup_dead_runs() -> Vec<String> {
    /// Run ids of the files named nrl_<id>_… under `dir`, of files at least `age` old.
    fn run_ids(dir: &std::path::Path, depth: usize, age: Duration, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(id) = name.strip_prefix("nrl_").and_then(|rest| rest.split('_').next()) {
                let old = e.metadata().and_then(|m| m.modified()).is_ok_and(|t| t.elapsed().is_ok_and(|d| d >= age));
                if old {
                    out.push(id.to_string());
                }
            } else if depth > 0 && e.file_type().is_ok_and(|t| t.is_dir()) {
                run_ids(&e.path(), depth - 1, age, out);
            }
        }
    }
    let mut ids = Vec::new();
    run_ids(std::path::Path::new("/dev/shm"), 0, Duration::ZERO, &mut ids);
    {
        // Node files alone (a run whose domain file is gone): only old ones, since a run that
        // is starting has files before it has a live node.
        use iceoryx2::prelude::SemanticString;
        let root = String::from_utf8_lossy(iceoryx2::config::Config::default().global.root_path().as_bytes()).into_owned();
        run_ids(std::path::Path::new(&root), 3, Duration::from_secs(60), &mut ids);
    }
    ids.sort();
    ids.dedup();
    let mut cleaned = Vec::new();
    for id in ids {
        let Ok(config) = domain(&id) else { continue };
        let _ = super::cleanup_stale(&config);
        let mut alive = false;
        let _ = iceoryx2::node::Node::<iceoryx2::prelude::ipc::Service>::list(&config, |state| {
            if matches!(state, iceoryx2::node::NodeState::Alive(_)) {
                alive = true;
            }
            iceoryx2::prelude::CallbackProgression::Continue
        });
        if !alive {
            let _ = remove_domain(&id);
            cleaned.push(id);
        }
    }
    cleaned
}
