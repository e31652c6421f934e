//! The actor processes of an actor host: started with ids `offset..offset + n` in the host's
//! own iceoryx2 domain, restarted when one dies, stopped at the end. Each asks the kernel for
//! SIGTERM when the bridge dies (`PR_SET_PDEATHSIG`), so a killed bridge leaves no actor behind.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

pub struct ActorSet {
    program: PathBuf,
    args: Vec<String>,
    ids: Vec<u32>,
    children: Vec<Option<Child>>,
    pub restarts: u64,
}

/// The actor binary: `NAVRL_ACTOR_BIN`, else `actor` next to this binary.
pub fn actor_program() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("NAVRL_ACTOR_BIN") {
        return Ok(p.into());
    }
    let p = std::env::current_exe().context("locating navrl-bridge")?.with_file_name("actor");
    anyhow::ensure!(p.exists(), "{}: actor binary not found next to navrl-bridge (build with `cargo build --release --bins`, or set NAVRL_ACTOR_BIN)", p.display());
    Ok(p)
}

impl ActorSet {
    /// `args` come before `--actor-id ID`.
    pub fn start(program: PathBuf, args: Vec<String>, ids: Vec<u32>) -> Result<ActorSet> {
        let mut s = ActorSet { program, args, ids: ids.clone(), children: Vec::new(), restarts: 0 };
        for id in ids {
            let child = s.spawn(id)?;
            s.children.push(Some(child));
        }
        Ok(s)
    }

    fn spawn(&self, id: u32) -> Result<Child> {
        let mut c = Command::new(&self.program);
        c.args(&self.args).arg("--actor-id").arg(id.to_string()).stdin(Stdio::null());
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            c.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        c.spawn().with_context(|| format!("starting actor {id}: {}", self.program.display()))
    }

    /// Restarts every actor that exited.
    pub fn restart_dead(&mut self) -> Result<()> {
        for i in 0..self.children.len() {
            let exited = match self.children[i].as_mut() {
                Some(c) => c.try_wait().context("polling an actor")?,
                None => None,
            };
            if let Some(status) = exited {
                let id = self.ids[i];
                tracing::warn!(actor = id, %status, "actor exited; restarting it");
                self.children[i] = Some(self.spawn(id)?);
                self.restarts += 1;
            }
        }
        Ok(())
    }

    /// SIGTERM to every actor, SIGKILL to those still running after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        for c in self.children.iter().flatten() {
            // SAFETY: a signal to our own child.
            unsafe {
                libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + grace;
        for slot in &mut self.children {
            if let Some(c) = slot.as_mut() {
                while matches!(c.try_wait(), Ok(None)) {
                    if Instant::now() >= deadline {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            *slot = None;
        }
    }
}

impl Drop for ActorSet {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}
