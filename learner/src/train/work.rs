//! The work floor of a run (`summary.json`'s `work`): the CPU seconds of all its processes (this
//! one and every child it waited for: actors, restarted ones included, and bridges) divided by
//! the cores, beside the wall time. A run can finish no sooner than its floor; the wall time
//! over the floor says how much of the machine stood idle (waits, imbalance between processes).
//! Both count from this process's start, so a resumed run's figures are those of its resume.

use std::sync::OnceLock;
use std::time::Instant;

use serde::Serialize;

static START: OnceLock<Instant> = OnceLock::new();

/// Marks this process's start; the wall time of [`WorkFloor::measure`] counts from here (or
/// from its own first call, if this never ran).
pub fn mark_start() {
    START.get_or_init(Instant::now);
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WorkFloor {
    /// User and system CPU seconds of this process and of its waited-for children.
    pub cpu_seconds: f64,
    /// The cores this process may run on.
    pub cores: usize,
    /// `cpu_seconds / cores`: the least wall time the work could have taken.
    pub floor_seconds: f64,
    /// Wall seconds since this process started.
    pub wall_seconds: f64,
    /// `wall_seconds / floor_seconds`.
    pub wall_over_floor: f64,
}

impl WorkFloor {
    pub fn new(cpu_seconds: f64, cores: usize, wall_seconds: f64) -> WorkFloor {
        let floor_seconds = cpu_seconds / cores.max(1) as f64;
        let wall_over_floor = if floor_seconds > 0.0 { wall_seconds / floor_seconds } else { 0.0 };
        WorkFloor { cpu_seconds, cores: cores.max(1), floor_seconds, wall_seconds, wall_over_floor }
    }

    /// Now: call after the children have exited and been waited for.
    pub fn measure() -> WorkFloor {
        let wall = START.get_or_init(Instant::now).elapsed().as_secs_f64();
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        WorkFloor::new(cpu_seconds(libc::RUSAGE_SELF) + cpu_seconds(libc::RUSAGE_CHILDREN), cores, wall)
    }
}

fn cpu_seconds(who: libc::c_int) -> f64 {
    // SAFETY: getrusage writes only the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(who, &mut u) } != 0 {
        return 0.0;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(u.ru_utime) + secs(u.ru_stime)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_is_the_cpu_time_shared_out_over_the_cores() {
        let w = WorkFloor::new(300.0, 2, 165.0);
        assert_eq!((w.floor_seconds, w.wall_over_floor), (150.0, 1.1));
        assert_eq!(WorkFloor::new(0.0, 0, 3.0), WorkFloor { cpu_seconds: 0.0, cores: 1, floor_seconds: 0.0, wall_seconds: 3.0, wall_over_floor: 0.0 });
    }

    #[test]
    fn a_childs_cpu_time_counts_once_it_was_waited_for() {
        let before = WorkFloor::measure();
        // A child that burns about 0.2 s of CPU.
        let status = std::process::Command::new("sh").arg("-c").arg("i=0; while [ $i -lt 200000 ]; do i=$((i+1)); done").status().unwrap();
        assert!(status.success());
        let after = WorkFloor::measure();
        // Other tests of this binary run in this process too and only add CPU time; the floor
        // against the wall is checked where the process is a whole run (tests/distributed.rs).
        assert!(after.cpu_seconds > before.cpu_seconds + 0.01, "{before:?} -> {after:?}");
    }
}
