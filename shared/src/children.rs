//! Child processes that live as long as their parent: the learner's actors and bridge, an actor
//! host's actors. Each child asks the kernel for SIGTERM when its parent dies (Linux
//! `PR_SET_PDEATHSIG`), so a parent killed outright leaves nothing behind; one that exits while
//! the parent runs is restarted; all are stopped (SIGTERM, then SIGKILL after a grace period)
//! at the end or when the set is dropped.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Why a child could not be found, started or watched.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    /// The program is neither named by its environment variable nor next to this binary.
    #[error("{path}: not found next to this program (build it with `cargo build --release --bins`, or set {env})")]
    NotFound { path: PathBuf, env: &'static str },
    /// The path of the running binary, next to which the program is looked for, is unknown.
    #[error("locating this program's own binary: {source}")]
    OwnPath { source: std::io::Error },
    /// The operating system refused to start it.
    #[error("starting {label} {id}: {program}: {source}")]
    Spawn { label: &'static str, id: String, program: PathBuf, source: std::io::Error },
    /// Asking whether a child exited failed.
    #[error("polling {label}: {source}")]
    Poll { label: &'static str, source: std::io::Error },
}

/// The program `name` next to the running binary, or the path in the environment variable `env`.
pub fn sibling_program(name: &str, env: &'static str) -> Result<PathBuf, ChildError> {
    if let Some(p) = std::env::var_os(env) {
        return Ok(p.into());
    }
    let me = std::env::current_exe().map_err(|source| ChildError::OwnPath { source })?;
    let p = me.with_file_name(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(ChildError::NotFound { path: p, env })
    }
}

/// A set of children of one program: with ids, child k runs `program args… --actor-id ids[k]`;
/// without, one child runs `program args…`.
pub struct Children {
    label: &'static str,
    program: PathBuf,
    args: Vec<String>,
    ids: Option<Vec<u32>>,
    /// Variables added to each child's environment (the run's secret: never on a command line).
    env: Vec<(String, String)>,
    /// The signal the kernel sends a child when the thread that started it dies.
    death_signal: libc::c_int,
    children: Vec<Option<Child>>,
    /// Children restarted because they exited.
    pub restarts: u64,
}

impl Children {
    /// Actor processes, one per id, each with `env` added to its environment.
    pub fn actors(program: PathBuf, args: Vec<String>, ids: Vec<u32>, env: Vec<(String, String)>) -> Result<Children, ChildError> {
        Self::start("actor", program, args, Some(ids), env)
    }

    /// One child labelled `label` in logs and errors, with `env` added to its environment.
    pub fn one(label: &'static str, program: PathBuf, args: Vec<String>, env: Vec<(String, String)>) -> Result<Children, ChildError> {
        Self::start(label, program, args, None, env)
    }

    /// Like [`Children::one`], but a child whose parent dies gets
    /// [`crate::process::PARENT_DIED`] instead of SIGTERM, so it can tell the parent's death
    /// from being stopped. The parent's thread that starts it must live as long as the child
    /// should: the kernel sends the signal when that thread ends.
    pub fn one_told_of_death(label: &'static str, program: PathBuf, args: Vec<String>, env: Vec<(String, String)>) -> Result<Children, ChildError> {
        Self::start_with(label, program, args, None, env, crate::process::PARENT_DIED)
    }

    fn start(label: &'static str, program: PathBuf, args: Vec<String>, ids: Option<Vec<u32>>, env: Vec<(String, String)>) -> Result<Children, ChildError> {
        Self::start_with(label, program, args, ids, env, libc::SIGTERM)
    }

    fn start_with(label: &'static str, program: PathBuf, args: Vec<String>, ids: Option<Vec<u32>>, env: Vec<(String, String)>, death_signal: libc::c_int) -> Result<Children, ChildError> {
        let n = ids.as_ref().map_or(1, |i| i.len());
        let mut s = Children { label, program, args, ids, env, death_signal, children: Vec::new(), restarts: 0 };
        for k in 0..n {
            let child = s.spawn(k)?;
            s.children.push(Some(child));
        }
        Ok(s)
    }

    fn id(&self, k: usize) -> String {
        self.ids.as_ref().map(|i| i[k].to_string()).unwrap_or_default()
    }

    fn spawn(&self, k: usize) -> Result<Child, ChildError> {
        let mut c = Command::new(&self.program);
        c.args(&self.args).stdin(Stdio::null()).envs(self.env.iter().map(|(k, v)| (k, v)));
        if let Some(ids) = &self.ids {
            c.arg("--actor-id").arg(ids[k].to_string());
        }
        #[cfg(target_os = "linux")]
        {
            use std::os::unix::process::CommandExt;
            let death_signal = self.death_signal;
            // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
            unsafe {
                c.pre_exec(move || {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, death_signal) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        c.spawn().map_err(|source| ChildError::Spawn { label: self.label, id: self.id(k), program: self.program.clone(), source })
    }

    /// Process ids of the running children, in start order.
    pub fn pids(&self) -> Vec<Option<u32>> {
        self.children.iter().map(|c| c.as_ref().map(|c| c.id())).collect()
    }

    /// Restarts every child that has exited; returns the positions restarted.
    pub fn restart_dead(&mut self) -> Result<Vec<usize>, ChildError> {
        let mut restarted = Vec::new();
        for k in 0..self.children.len() {
            let exited = match self.children[k].as_mut() {
                Some(c) => c.try_wait().map_err(|source| ChildError::Poll { label: self.label, source })?,
                None => None,
            };
            if let Some(status) = exited {
                tracing::warn!(child = self.label, id = self.id(k), %status, "exited; restarting it");
                self.children[k] = Some(self.spawn(k)?);
                self.restarts += 1;
                restarted.push(k);
            }
        }
        Ok(restarted)
    }

    /// SIGKILLs child `k` (a stopped process too) and starts a new one in its place; counted
    /// in [`Children::restarts`] like a child that exited.
    pub fn replace(&mut self, k: usize) -> Result<(), ChildError> {
        if let Some(mut c) = self.children[k].take() {
            tracing::warn!(child = self.label, id = self.id(k), pid = c.id(), "not answering; killing it and starting another");
            let _ = c.kill();
            let _ = c.wait();
        }
        self.children[k] = Some(self.spawn(k)?);
        self.restarts += 1;
        Ok(())
    }

    /// SIGTERM to every child, then SIGKILL to any still running after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        for c in self.children.iter().flatten() {
            // SAFETY: a signal to our own child's pid.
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
                            tracing::warn!(pid = c.id(), "child did not stop in time; killing it");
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

impl Drop for Children {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_get_the_extra_environment_and_not_on_their_command_line() {
        let env = vec![("NAVRL_TEST_CHILD_ENV".to_string(), "s3cret".to_string())];
        let mut s = Children::one("env", "sh".into(), vec!["-c".into(), "test -n \"$NAVRL_TEST_CHILD_ENV\" && exec sleep 30".into()], env).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        assert!(s.restart_dead().unwrap().is_empty(), "the child saw the variable and kept running");
        let pid = s.pids()[0].unwrap();
        let read = |f: &str| String::from_utf8_lossy(&std::fs::read(format!("/proc/{pid}/{f}")).unwrap()).into_owned();
        assert!(read("environ").contains("NAVRL_TEST_CHILD_ENV=s3cret"));
        assert!(!read("cmdline").contains("s3cret"));
        s.stop(Duration::from_secs(5));
    }

    #[test]
    fn a_child_that_exits_is_restarted_and_stop_ends_all() {
        let mut s = Children::one("sleeper", "sh".into(), vec!["-c".into(), "exit 3".into()], vec![]).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(s.restart_dead().unwrap(), vec![0]);
        assert_eq!(s.restarts, 1);
        let mut t = Children::one("sleeper", "sleep".into(), vec!["30".into()], vec![]).unwrap();
        let started = Instant::now();
        t.stop(Duration::from_secs(5));
        assert!(started.elapsed() < Duration::from_secs(4), "SIGTERM ends sleep at once");
        assert_eq!(t.pids(), vec![None]);
    }

    #[test]
    fn a_stopped_child_is_replaced_by_a_new_one() {
        let mut s = Children::one("sleeper", "sleep".into(), vec!["30".into()], vec![]).unwrap();
        let old = s.pids()[0].unwrap();
        // SAFETY: a signal to our own child's pid.
        unsafe {
            libc::kill(old as libc::pid_t, libc::SIGSTOP);
        }
        s.replace(0).unwrap();
        let new = s.pids()[0].unwrap();
        assert_ne!(old, new);
        assert_eq!(s.restarts, 1);
        // The old process is gone (reaped), the new one runs.
        assert!(!std::path::Path::new(&format!("/proc/{old}")).exists() || std::fs::read_to_string(format!("/proc/{old}/cmdline")).unwrap_or_default().is_empty());
        assert!(s.restart_dead().unwrap().is_empty());
        s.stop(Duration::from_secs(5));
    }

    #[test]
    fn a_child_told_of_death_gets_sigusr2_when_its_parent_thread_dies_and_sigterm_when_stopped() {
        let dir = std::env::temp_dir().join(format!("navrl-children-death-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // The shell writes which signal ended it; `wait` lets the trap run at once.
        let script = |f: &std::path::Path| {
            let f = f.display();
            format!("trap 'echo usr2 > {f}; exit 0' USR2; trap 'echo term > {f}; exit 0' TERM; sleep 30 & wait")
        };
        let (died, stopped) = (dir.join("died"), dir.join("stopped"));
        let s = script(&died);
        // The kernel signals when the thread that started the child ends: a thread of its own.
        let pid = std::thread::spawn(move || {
            let c = Children::one_told_of_death("death", "sh".into(), vec!["-c".into(), s], vec![]).unwrap();
            std::thread::sleep(Duration::from_millis(300));
            let pid = c.pids()[0].unwrap();
            // Dropping would stop it with SIGTERM: leave it to the kernel.
            std::mem::forget(c);
            pid
        })
        .join()
        .unwrap();
        let mut c = Children::one_told_of_death("death", "sh".into(), vec!["-c".into(), script(&stopped)], vec![]).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        c.stop(Duration::from_secs(5));
        let deadline = Instant::now() + Duration::from_secs(10);
        while !died.exists() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
        }
        let read = |f: &std::path::Path| std::fs::read_to_string(f).unwrap_or_default().trim().to_owned();
        assert_eq!(read(&died), "usr2", "child {pid} of a thread that ended");
        assert_eq!(read(&stopped), "term");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
