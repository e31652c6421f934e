//! The Zenoh side: one session per bridge with explicit endpoints and no scouting, and the
//! key expressions of a run. Every key the bridge declares lies under `navrl/<run id>/`:
//!
//! | key | declared by | what |
//! | --- | --- | --- |
//! | `navrl/<id>/trajectories` | actor hosts publish, learner host subscribes | trajectories ([`crate::wire`]) |
//! | `navrl/<id>/weights` | learner host publishes, actor hosts subscribe | weights |
//! | `navrl/<id>/config` | learner host's queryable | the run's resolved config.toml |
//! | `navrl/<id>/learner` | learner host's liveliness token | the run is on (lets `--run-id` be omitted) |
//! | `navrl/<id>/actors/<host>` | actor hosts' liveliness tokens | an actor host joined or left |
//! | `navrl/<id>/end` | learner host publishes once | the run finished: actor hosts stop |
//!
//! An actor host without `--run-id` asks for the liveliness tokens `navrl/*/learner`: a query,
//! not a declaration.

use std::str::FromStr;

use zenoh::config::EndPoint;
use zenoh::{Config, Session, Wait};

/// Failures of the Zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// An endpoint given by flag or config is not one this bridge can use.
    #[error("{flag} `{endpoint}`: {reason} (expected tcp/HOST:PORT, e.g. tcp/0.0.0.0:7447)")]
    Endpoint { flag: &'static str, endpoint: String, reason: String },
    /// Neither the flag nor the config gave an endpoint.
    #[error("no endpoint: pass {flag} tcp/HOST:PORT (or set {key} in a --config file)")]
    NoEndpoint { flag: &'static str, key: &'static str },
    /// Zenoh refused the configuration or could not open the session (port in use, ...).
    #[error("zenoh session: {0}")]
    Open(String),
    /// Declaring a publisher, subscriber, queryable or token failed.
    #[error("zenoh: declaring {what} on `{key}`: {reason}")]
    Declare { what: &'static str, key: String, reason: String },
    /// Sending on the link failed.
    #[error("zenoh: {op} on `{key}`: {reason}")]
    Io { op: &'static str, key: String, reason: String },
}

/// Checks endpoints the way Zenoh will read them, and that they are TCP (the only transport
/// this build carries).
pub fn check_endpoints(flag: &'static str, endpoints: &[String]) -> Result<(), LinkError> {
    for e in endpoints {
        let bad = |reason: String| LinkError::Endpoint { flag, endpoint: e.clone(), reason };
        let parsed = EndPoint::from_str(e).map_err(|err| bad(err.to_string()))?;
        if parsed.protocol().as_str() != "tcp" {
            return Err(bad(format!("protocol `{}` is not built in; only tcp", parsed.protocol().as_str())));
        }
        if !navrl::config::tcp_endpoint(e) {
            return Err(bad("not HOST:PORT with a port 1..=65535".into()));
        }
    }
    Ok(())
}

/// How a bridge joins the link.
pub enum Role<'a> {
    /// The learner's host: listens, connects to nobody.
    Listen(&'a [String]),
    /// An actor host: connects (and reconnects) to the learner's host, listens nowhere.
    Connect(&'a [String]),
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialise")
}

/// Opens a peer session with only the given endpoints and no multicast scouting, so the
/// session meets only the hosts named on the command line (and, by gossip, hosts those know).
pub fn open(role: Role) -> Result<Session, LinkError> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: &str| c.insert_json5(key, value).map_err(|e| LinkError::Open(format!("setting {key}: {e}")));
    set(&mut c, "mode", r#""peer""#)?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    match role {
        Role::Listen(eps) => {
            set(&mut c, "listen/endpoints", &json_list(eps))?;
            set(&mut c, "connect/endpoints", "[]")?;
        }
        Role::Connect(eps) => {
            set(&mut c, "listen/endpoints", "[]")?;
            set(&mut c, "connect/endpoints", &json_list(eps))?;
            // Start even while the learner's host is unreachable and keep retrying (also after
            // a disconnect): the bridge waits for the run itself, with its own timeout.
            set(&mut c, "connect/timeout_ms", "-1")?;
            set(&mut c, "connect/exit_on_failure", "false")?;
            set(&mut c, "open/return_conditions/connect_scouted", "false")?;
            set(&mut c, "connect/retry", "{ period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2 }")?;
        }
    }
    zenoh::open(c).wait().map_err(|e| LinkError::Open(e.to_string()))
}

/// The key of `what` for run `run_id`.
pub fn key(run_id: &str, what: &str) -> String {
    format!("navrl/{run_id}/{what}")
}
