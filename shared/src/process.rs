//! What every process of the system sets up the same way: logging, stage timing, the optional
//! Chrome trace, and the shutdown flag.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

use crate::profile::{StageLayer, TARGET};

/// Keeps the Chrome trace open; the file is complete once this is dropped.
pub struct TracingGuard {
    _chrome: Option<tracing_chrome::FlushGuard>,
}

/// Logs to stderr (`RUST_LOG` overriding the default `info`) and times the stage spans of
/// [`crate::profile`]; with `NAVRL_TRACE_DIR` set, also writes `trace-<role>-<pid>.json` there.
pub fn init_tracing(role: &str) -> TracingGuard {
    init_tracing_with(role, tracing_subscriber::layer::Identity::new())
}

/// [`init_tracing`] with one more layer of the caller's (with its own filter), e.g. one that
/// counts a library's events.
pub fn init_tracing_with<L: Layer<tracing_subscriber::Registry> + Send + Sync + 'static>(role: &str, extra: L) -> TracingGuard {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // Colours for a terminal only: in a log file or a pipe the lines stay plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_ansi(ansi).with_target(false).with_filter(filter);
    let (chrome, guard) = match std::env::var_os("NAVRL_TRACE_DIR").map(PathBuf::from) {
        Some(dir) if std::fs::create_dir_all(&dir).is_ok() => {
            let file = dir.join(format!("trace-{role}-{}.json", std::process::id()));
            let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new().file(file).include_args(true).build();
            let layer = layer.with_filter(tracing_subscriber::filter::filter_fn(|m| m.target() == TARGET));
            (Some(layer), Some(guard))
        }
        _ => (None, None),
    };
    let _ = tracing_subscriber::registry().with(extra).with(fmt).with(StageLayer).with(chrome).try_init();
    TracingGuard { _chrome: guard }
}

/// A flag that SIGINT or SIGTERM sets; the process checks it between units of work.
pub fn stop_flag() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    Ok(stop)
}

/// The signal a child started with [`crate::children::Children::one_told_of_death`] gets
/// from the kernel when its parent dies (SIGUSR2: nothing else sends it).
pub const PARENT_DIED: libc::c_int = libc::SIGUSR2;

/// A flag that [`PARENT_DIED`] sets; it also sets `stop`. Asking `getppid` after a stop cannot
/// tell the parent's death from a stop: a multi-threaded parent killed outright can signal its
/// children while some of its threads, which keep its process id, still run.
pub fn parent_died_flag(stop: &Arc<AtomicBool>) -> std::io::Result<Arc<AtomicBool>> {
    let died = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(PARENT_DIED, died.clone())?;
    signal_hook::flag::register(PARENT_DIED, stop.clone())?;
    Ok(died)
}

/// Moves this process to the SCHED_IDLE scheduling policy (Linux): it then runs only when a
/// core would otherwise be idle.
pub fn set_idle_priority() -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: pid 0 is this process; param is a valid sched_param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}
