//! The learner-side bridge process (`navrl-bridge learner`), started next to the actors when
//! `remote.listen` names Zenoh endpoints, so that actors on other hosts join the run. It is a
//! child like the actors ([`Children`]), restarted if it dies and stopped with the actors at
//! the end (SIGTERM: it tells the actor hosts that the run ended); when the learner dies it gets
//! SIGUSR2 instead and leaves the hosts waiting for the run to resume.
//! Nothing in the learner waits on it.

use std::path::Path;

use anyhow::Result;
use navrl::children::{sibling_program, Children};
use navrl::config::Config;

/// Starts the bridge when `remote.listen` is set; `None` otherwise.
/// `secret` is the run's (see `navrl::protocol::secret`): the bridge opens the same services.
pub fn start(cfg: &Config, run_dir: &Path, run_id: &str, secret: &str) -> Result<Option<Children>> {
    if cfg.remote.listen.is_empty() {
        return Ok(None);
    }
    // Here rather than in the bridge: a bad certificate path stops the run before it starts,
    // instead of a bridge that fails and is restarted.
    navrl::config::check_remote_files(&cfg.remote, navrl::config::Side::Listen)?;
    let mut args: Vec<String> = vec!["learner".into(), "--run-id".into(), run_id.into()];
    args.extend(["--config".into(), run_dir.join("config.toml").display().to_string()]);
    args.extend(["--stats".into(), run_dir.join("bridge.json").display().to_string()]);
    for e in &cfg.remote.listen {
        args.extend(["--listen".into(), e.clone()]);
    }
    let bridge = Children::one_told_of_death("bridge", sibling_program("navrl-bridge", "NAVRL_BRIDGE_BIN")?, args, navrl::protocol::secret::child_env(secret))?;
    tracing::info!(listen = ?cfg.remote.listen, "bridge for actor hosts started");
    Ok(Some(bridge))
}
