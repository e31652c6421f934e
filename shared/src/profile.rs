//! Where the time goes: every hot stage of the actor and the learner runs inside a `tracing`
//! span with target [`TARGET`]; a layer adds up the time spent inside each (from enter to
//! exit, so a span entered repeatedly is counted by its busy time), and [`snapshot`] gives the
//! table. With `NAVRL_TRACE_DIR` set, each process also writes a Chrome trace
//! (`trace-<role>-<pid>.json`, opened by chrome://tracing or ui.perfetto.dev) of the same spans.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

use serde::Serialize;
use tracing::span::{Attributes, Id};
use tracing::Subscriber;
use tracing_subscriber::layer::Context;
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::Layer;

/// The target of stage spans: `tracing::info_span!(target: navrl::profile::TARGET, "forward")`.
pub use navworld::profile::TARGET;

/// The stages of one learner update; together they are its whole time.
pub const UPDATE_STAGES: [&str; 8] = ["batch", "forward", "avg_forward", "retrace", "loss", "backward", "optimizer", "avg_update"];

/// Time spent in one stage.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct StageTime {
    /// Times the stage was entered.
    pub count: u64,
    /// Seconds spent inside it in all.
    pub seconds: f64,
}

impl StageTime {
    /// Mean milliseconds per entry.
    pub fn mean_ms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.seconds * 1e3 / self.count as f64
        }
    }
}

static TABLE: Mutex<BTreeMap<&'static str, StageTime>> = Mutex::new(BTreeMap::new());

/// The stages seen so far in this process, by span name.
pub fn snapshot() -> BTreeMap<&'static str, StageTime> {
    TABLE.lock().map(|t| t.clone()).unwrap_or_default()
}

/// Forgets the stages seen so far (benchmarks measure one phase at a time).
pub fn reset() {
    if let Ok(mut t) = TABLE.lock() {
        t.clear();
    }
}

/// Writes the table of [`snapshot`] with each stage's share of `wall_seconds` to `path`
/// (`profile.json` of a run folder) atomically.
pub fn write(path: &std::path::Path, wall_seconds: f64) -> std::io::Result<()> {
    write_with(path, wall_seconds, serde_json::Value::Null)
}

/// As [`write`], with the process's own measurements beside the stages (`"measures"`).
pub fn write_with(path: &std::path::Path, wall_seconds: f64, measures: serde_json::Value) -> std::io::Result<()> {
    #[derive(Serialize)]
    struct Stage {
        count: u64,
        seconds: f64,
        mean_ms: f64,
        share_of_wall: f64,
    }
    #[derive(Serialize)]
    struct Profile {
        wall_seconds: f64,
        stages: BTreeMap<&'static str, Stage>,
        #[serde(skip_serializing_if = "serde_json::Value::is_null")]
        measures: serde_json::Value,
    }
    let stages = snapshot()
        .into_iter()
        .map(|(k, v)| (k, Stage { count: v.count, seconds: v.seconds, mean_ms: v.mean_ms(), share_of_wall: v.seconds / wall_seconds.max(1e-9) }))
        .collect();
    let text = serde_json::to_vec_pretty(&Profile { wall_seconds, stages, measures }).map_err(std::io::Error::other)?;
    crate::fsutil::write_atomic(path, &text)
}

struct Entered(Instant);

/// The layer behind [`snapshot`].
pub struct StageLayer;

impl<S: Subscriber + for<'a> LookupSpan<'a>> Layer<S> for StageLayer {
    fn on_new_span(&self, _: &Attributes<'_>, _: &Id, _: Context<'_, S>) {}

    fn on_enter(&self, id: &Id, ctx: Context<'_, S>) {
        if let Some(span) = ctx.span(id).filter(|s| s.metadata().target() == TARGET) {
            span.extensions_mut().replace(Entered(Instant::now()));
        }
    }

    fn on_exit(&self, id: &Id, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(id) else { return };
        let Some(Entered(t0)) = span.extensions_mut().remove::<Entered>() else { return };
        let dt = t0.elapsed().as_secs_f64();
        if let Ok(mut t) = TABLE.lock() {
            let e = t.entry(span.metadata().name()).or_default();
            e.count += 1;
            e.seconds += dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn stage_spans_are_timed_and_other_spans_ignored() {
        let subscriber = tracing_subscriber::registry().with(StageLayer);
        tracing::subscriber::with_default(subscriber, || {
            for _ in 0..3 {
                crate::stage!("profile_test_sleep", std::thread::sleep(std::time::Duration::from_millis(5)));
            }
            let _other = tracing::info_span!("profile_test_not_a_stage").entered();
        });
        let t = snapshot();
        let s = t["profile_test_sleep"];
        assert_eq!(s.count, 3);
        assert!(s.seconds >= 0.015 && s.seconds < 5.0, "{s:?}");
        assert!(!t.contains_key("profile_test_not_a_stage"));
    }
}
