//! Starts the actor processes, restarts one that dies while the run goes on, and stops them
//! all at the end. Each child asks the kernel for SIGTERM when the learner dies (Linux
//! `PR_SET_PDEATHSIG`), so a learner killed outright never leaves actors running.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

/// How to start actor `id`.
#[derive(Clone, Debug)]
pub struct ActorCommand {
    pub program: PathBuf,
    /// Arguments before `--actor-id ID`.
    pub args: Vec<String>,
}

pub struct Supervisor {
    cmd: ActorCommand,
    children: Vec<Option<Child>>,
    pub restarts: u64,
}

impl Supervisor {
    pub fn start(cmd: ActorCommand, actors: u32) -> Result<Supervisor> {
        let mut s = Supervisor { cmd, children: Vec::new(), restarts: 0 };
        for id in 0..actors {
            let child = s.spawn(id)?;
            s.children.push(Some(child));
        }
        Ok(s)
    }

    fn spawn(&self, id: u32) -> Result<Child> {
        let mut c = Command::new(&self.cmd.program);
        c.args(&self.cmd.args).arg("--actor-id").arg(id.to_string()).stdin(Stdio::null());
        #[cfg(target_os = "linux")]
        {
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
        }
        c.spawn().with_context(|| format!("starting actor {id}: {}", self.cmd.program.display()))
    }

    /// Process ids of the running actors, by actor id.
    pub fn pids(&self) -> Vec<Option<u32>> {
        self.children.iter().map(|c| c.as_ref().map(|c| c.id())).collect()
    }

    /// Restarts every actor that has exited; returns the ids restarted.
    pub fn restart_dead(&mut self) -> Result<Vec<u32>> {
        let mut restarted = Vec::new();
        for id in 0..self.children.len() {
            let exited = match self.children[id].as_mut() {
                Some(c) => c.try_wait().context("polling an actor")?,
                None => None,
            };
            if let Some(status) = exited {
                tracing::warn!(actor = id, %status, "actor exited; restarting it");
                self.children[id] = Some(self.spawn(id as u32)?);
                self.restarts += 1;
                restarted.push(id as u32);
            }
        }
        Ok(restarted)
    }

    /// SIGTERM to every actor, then SIGKILL to any still running after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        for c in self.children.iter().flatten() {
            // SAFETY: sending a signal to our own child's pid.
            unsafe {
                libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + grace;
        for slot in &mut self.children {
            if let Some(c) = slot.as_mut() {
                loop {
                    match c.try_wait() {
                        Ok(Some(_)) | Err(_) => break,
                        Ok(None) if Instant::now() >= deadline => {
                            tracing::warn!(pid = c.id(), "actor did not stop in time; killing it");
                            let _ = c.kill();
                            let _ = c.wait();
                            break;
                        }
                        Ok(None) => std::thread::sleep(Duration::from_millis(20)),
                    }
                }
            }
            *slot = None;
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}
