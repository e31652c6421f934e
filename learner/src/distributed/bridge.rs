//! The learner-side bridge process (`navrl-bridge learner`), started next to the actors when
//! `remote.listen` names Zenoh endpoints, so that actors on other hosts join the run. It is a
//! child like the actors: SIGTERM when the learner dies (`PR_SET_PDEATHSIG`), restarted if it
//! dies, stopped with the actors at the end. Nothing in the learner waits on it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use navrl::config::Config;

pub struct Bridge {
    cmd: Command,
    child: Child,
    pub restarts: u64,
}

fn program() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("NAVRL_BRIDGE_BIN") {
        return Ok(p.into());
    }
    let p = std::env::current_exe().context("locating the learner binary")?.with_file_name("navrl-bridge");
    anyhow::ensure!(p.exists(), "{}: navrl-bridge not found next to the learner (build it with `cargo build --release --bins`, or set NAVRL_BRIDGE_BIN)", p.display());
    Ok(p)
}

impl Bridge {
    /// Starts the bridge when `remote.listen` is set; `None` otherwise.
    pub fn start(cfg: &Config, run_dir: &Path, run_id: &str) -> Result<Option<Bridge>> {
        if cfg.remote.listen.is_empty() {
            return Ok(None);
        }
        let mut cmd = Command::new(program()?);
        cmd.arg("learner").args(["--run-id", run_id]).arg("--config").arg(run_dir.join("config.toml"));
        cmd.arg("--stats").arg(run_dir.join("bridge.json"));
        for e in &cfg.remote.listen {
            cmd.args(["--listen", e]);
        }
        cmd.stdin(Stdio::null());
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().context("starting navrl-bridge")?;
        tracing::info!(listen = ?cfg.remote.listen, "bridge for actor hosts started");
        Ok(Some(Bridge { cmd, child, restarts: 0 }))
    }

    /// Restarts the bridge if it exited (actor hosts reconnect on their own).
    pub fn restart_if_dead(&mut self) -> Result<()> {
        if let Some(status) = self.child.try_wait().context("polling the bridge")? {
            tracing::warn!(%status, "bridge exited; restarting it");
            self.child = self.cmd.spawn().context("restarting navrl-bridge")?;
            self.restarts += 1;
        }
        Ok(())
    }

    /// SIGTERM (the bridge tells the actor hosts that the run ended), SIGKILL after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        // SAFETY: a signal to our own child.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let deadline = Instant::now() + grace;
        while matches!(self.child.try_wait(), Ok(None)) {
            if Instant::now() >= deadline {
                tracing::warn!("bridge did not stop in time; killing it");
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.wait();
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            self.stop(Duration::from_secs(3));
        }
    }
}
