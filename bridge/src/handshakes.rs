//! Counts the connections the learner host's Zenoh refused: TLS handshakes that failed (a
//! certificate not signed by the run's CA, none at all) and transport handshakes that failed
//! (a wrong user or password). Zenoh 1.10 has no callback for either; it logs each one, a
//! warning from its TLS listener and a debug line from its transport's accept step, so this
//! tracing layer counts those events (whatever `RUST_LOG` shows) for `bridge.json`.

use std::sync::atomic::{AtomicU64, Ordering};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::{Context, Layer};

static REFUSED: AtomicU64 = AtomicU64::new(0);

/// Where zenoh reports a failed accept; the TLS listener's warning ends with this hint.
const TLS_TARGET: &str = "zenoh_link_tls";
const TLS_HINT: &str = "Hint: increase the system open file limit.";
const ACCEPT_TARGET: &str = "zenoh_transport::unicast::establishment::accept";

/// Refused handshakes counted so far in this process.
pub fn refused() -> u64 {
    REFUSED.load(Ordering::Relaxed)
}

struct Counter;

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

/// Whether an event of `target` at `level` saying `message` is a refused handshake.
fn is_refusal(target: &str, level: Level, message: &str) -> bool {
    (target.starts_with(TLS_TARGET) && level == Level::WARN && message.ends_with(TLS_HINT))
        || (target.starts_with(ACCEPT_TARGET) && level == Level::DEBUG)
}

impl<S: Subscriber> Layer<S> for Counter {
    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        if is_refusal(event.metadata().target(), *event.metadata().level(), &m.0) {
            REFUSED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The layer, with its own filter: only the two zenoh targets reach it.
pub fn layer<S: Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>>() -> impl Layer<S> {
    Counter.with_filter(Targets::new().with_target(TLS_TARGET, Level::WARN).with_target(ACCEPT_TARGET, Level::DEBUG))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_failed_accepts_count() {
        assert!(is_refusal("zenoh_link_tls::unicast", Level::WARN, &format!("invalid peer certificate: UnknownIssuer. {TLS_HINT}")));
        assert!(!is_refusal("zenoh_link_tls::unicast", Level::WARN, "Error getting client cert expiration: x"));
        assert!(is_refusal(ACCEPT_TARGET, Level::DEBUG, "Received invalid nonce"));
        assert!(!is_refusal("zenoh_transport::unicast::manager", Level::DEBUG, "anything"));
    }
}
