//! The Zenoh side: one session per bridge with explicit endpoints and no scouting, how it is
//! secured ([`Security`]), and the key expressions of a run. Every key the bridge declares lies
//! under `navrl/<run id>/`:
//!
//! | key | declared by | what |
//! | --- | --- | --- |
//! | `navrl/<id>/trajectories/<host>` | actor host `<host>` publishes, learner host subscribes (`trajectories/*`) | trajectories ([`crate::wire`]) |
//! | `navrl/<id>/weights` | learner host publishes, actor hosts subscribe | weights |
//! | `navrl/<id>/config` | learner host's queryable | the run's resolved config.toml |
//! | `navrl/<id>/learner` | learner host's liveliness token | the run is on (lets `--run-id` be omitted) |
//! | `navrl/<id>/actors/<host>/<first id>/<count>` | actor hosts' liveliness tokens | an actor host joined (with its actor ids) or left |
//! | `navrl/<id>/end` | learner host publishes once | the run finished: actor hosts stop |
//!
//! An actor host without `--run-id` asks for the liveliness tokens `navrl/*/learner`: a query,
//! not a declaration. With TLS or user/password, the learner host's access control
//! ([`access_control`]) lets each actor host write only the two keys with its own tag, and read
//! only weights, config, the learner's token and the end.

use std::str::FromStr;

use navrl::config::{LinkMode, LinkProtocol};
use zenoh::config::EndPoint;
use zenoh::{Config, Session, Wait};

/// Failures of the Zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// An endpoint given by flag or config is not one this bridge can use.
    #[error("{flag} `{endpoint}`: {reason} (expected tls/HOST:PORT or tcp/HOST:PORT, e.g. tls/0.0.0.0:7447)")]
    Endpoint { flag: &'static str, endpoint: String, reason: String },
    /// Neither the flag nor the config gave an endpoint.
    #[error("no endpoint: pass {flag} tls/HOST:PORT (or set {key} in a --config file)")]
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

/// Checks endpoints the way Zenoh will read them, and that they are TCP or TLS (the
/// transports this build carries).
pub fn check_endpoints(flag: &'static str, endpoints: &[String]) -> Result<(), LinkError> {
    for e in endpoints {
        let bad = |reason: String| LinkError::Endpoint { flag, endpoint: e.clone(), reason };
        let parsed = EndPoint::from_str(e).map_err(|err| bad(err.to_string()))?;
        let protocol = parsed.protocol().as_str();
        if protocol != "tcp" && protocol != "tls" {
            return Err(bad(format!("protocol `{protocol}` is not built in; only tls and tcp")));
        }
        if navrl::config::link_endpoint(e).is_none() {
            return Err(bad("not HOST:PORT with a port 1..=65535".into()));
        }
    }
    Ok(())
}

/// How a host authenticates on the link, from its `[remote]` keys (checked by
/// `navrl::config::check_remote_files`).
#[derive(Clone, Debug)]
pub enum Security {
    /// Mutual TLS: this host's certificate and key, and the run's CA for the other side's.
    Tls { ca: String, cert: String, key: String },
    /// The learner's host, user/password: Zenoh checks connecting hosts against this file's
    /// `user:password` lines.
    PasswordListen { dictionary: String },
    /// An actor host, user/password: the pair it presents.
    PasswordConnect { user: String, password: String },
    /// No authentication at all.
    Insecure,
}

impl Security {
    /// The security of `r` on one side; `password` is what the actor host's password file holds.
    pub fn of(r: &navrl::config::RemoteConfig, listen: bool, user: &str, password: Option<String>) -> Security {
        match r.mode() {
            LinkMode::Tls => Security::Tls { ca: r.tls_ca.clone(), cert: r.tls_cert.clone(), key: r.tls_key.clone() },
            LinkMode::Password if listen => Security::PasswordListen { dictionary: r.password_file.clone() },
            LinkMode::Password => Security::PasswordConnect { user: user.to_owned(), password: password.unwrap_or_default() },
            LinkMode::Insecure => Security::Insecure,
        }
    }

    /// Which subjects access control can tell apart: certificate common names or user names.
    fn subject_field(&self) -> Option<&'static str> {
        match self {
            Security::Tls { .. } => Some("cert_common_names"),
            Security::PasswordListen { .. } | Security::PasswordConnect { .. } => Some("usernames"),
            Security::Insecure => None,
        }
    }

    /// Warns, at start, when the link is open to anyone who reaches it.
    pub fn warn_if_insecure(&self, endpoints: &[String]) {
        if matches!(self, Security::Insecure) {
            tracing::warn!(endpoints = ?endpoints, "remote.insecure: the link has NO authentication and NO encryption: anyone who reaches these endpoints can read the weights and send trajectories (docs/security.md)");
        } else if matches!(self, Security::PasswordListen { .. } | Security::PasswordConnect { .. }) {
            tracing::info!("user/password mode: hosts are authenticated, the link is not encrypted (docs/security.md)");
        }
    }
}

/// How a bridge joins the link.
pub enum Role<'a> {
    /// The learner's host: listens, connects to nobody; with access control for these actor
    /// host tags on run `run_id` (none in insecure mode).
    Listen { endpoints: &'a [String], run_id: &'a str, hosts: &'a [String] },
    /// An actor host: connects (and reconnects) to the learner's host, listens nowhere.
    Connect(&'a [String]),
}

/// Every endpoint's protocol must match the mode (the config's validation already says so;
/// flags given to the bridge directly are checked here).
fn check_mode(endpoints: &[String], security: &Security) -> Result<(), LinkError> {
    for e in endpoints {
        let tls = navrl::config::link_endpoint(e) == Some(LinkProtocol::Tls);
        if tls != matches!(security, Security::Tls { .. }) {
            let reason = if tls { "a tls/ endpoint needs remote.tls_ca, remote.tls_cert and remote.tls_key (./launch.sh certs --out DIR)" } else { "a tcp/ endpoint while remote.tls_* are set: use tls/" };
            return Err(LinkError::Open(format!("`{e}`: {reason}")));
        }
    }
    Ok(())
}

/// The learner host's access-control rules (Zenoh's `access_control`): every actor host may
/// read the run's weights, config, learner token and end; host `<tag>` may also put on
/// `trajectories/<tag>` and declare the liveliness token `actors/<tag>/**`; nothing else
/// (default deny). The learner host itself may send anything of the run, but never another
/// host's trajectories.
pub fn access_control(run_id: &str, hosts: &[String], subject_field: &str) -> serde_json::Value {
    use serde_json::json;
    let k = |what: &str| key(run_id, what);
    let all = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply", "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"];
    let mut rules = vec![
        json!({"id": "read", "flows": ["ingress"], "permission": "allow",
               "messages": ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"],
               "key_exprs": [k("weights"), k("end"), k("config"), k("learner"), "navrl/*/learner"]}),
        json!({"id": "send", "flows": ["egress"], "permission": "allow", "messages": all, "key_exprs": [k("**"), "navrl/*/learner"]}),
        json!({"id": "no-relay", "flows": ["egress"], "permission": "deny", "messages": ["put", "delete"], "key_exprs": [k("trajectories/**"), k("eval-reports/**")]}),
    ];
    let mut subjects = Vec::new();
    let mut policies = vec![json!({"id": "every-host", "rules": ["read", "send", "no-relay"], "subjects": hosts.iter().map(|h| format!("host-{h}")).collect::<Vec<_>>()})];
    for h in hosts {
        rules.push(json!({"id": format!("own-{h}"), "flows": ["ingress"], "permission": "allow", "messages": ["put"], "key_exprs": [k(&format!("trajectories/{h}")), k(&format!("eval-reports/{h}"))]}));
        rules.push(json!({"id": format!("token-{h}"), "flows": ["ingress"], "permission": "allow", "messages": ["liveliness_token"], "key_exprs": [k(&format!("actors/{h}/**"))]}));
        rules.push(json!({"id": format!("evals-{h}"), "flows": ["ingress"], "permission": "allow", "messages": ["declare_subscriber"], "key_exprs": [k(&format!("eval-requests/{h}"))]}));
        subjects.push(json!({"id": format!("host-{h}"), subject_field: [h]}));
        policies.push(json!({"id": format!("own-{h}"), "rules": [format!("own-{h}"), format!("token-{h}"), format!("evals-{h}")], "subjects": [format!("host-{h}")]}));
    }
    json!({"enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies})
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialise")
}

/// Opens a peer session with only the given endpoints and no multicast scouting, so the
/// session meets only the hosts named on the command line (and, by gossip, hosts those know).
pub fn open(role: Role, security: &Security) -> Result<Session, LinkError> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: &str| c.insert_json5(key, value).map_err(|e| LinkError::Open(format!("setting {key}: {e}")));
    let text = |v: &str| serde_json::to_string(v).expect("strings serialise");
    set(&mut c, "mode", r#""peer""#)?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    match role {
        Role::Listen { endpoints, run_id, hosts } => {
            check_mode(endpoints, security)?;
            set(&mut c, "listen/endpoints", &json_list(endpoints))?;
            set(&mut c, "connect/endpoints", "[]")?;
            if let Some(field) = security.subject_field() {
                set(&mut c, "access_control", &access_control(run_id, hosts, field).to_string())?;
            }
        }
        Role::Connect(endpoints) => {
            check_mode(endpoints, security)?;
            set(&mut c, "listen/endpoints", "[]")?;
            set(&mut c, "connect/endpoints", &json_list(endpoints))?;
            // Start even while the learner's host is unreachable and keep retrying (also after
            // a disconnect): the bridge waits for the run itself, with its own timeout.
            set(&mut c, "connect/timeout_ms", "-1")?;
            set(&mut c, "connect/exit_on_failure", "false")?;
            set(&mut c, "open/return_conditions/connect_scouted", "false")?;
            set(&mut c, "connect/retry", "{ period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2 }")?;
        }
    }
    match security {
        Security::Tls { ca, cert, key } => {
            // One CA for both directions: the listener checks clients (mTLS), the connecting
            // side checks the server's certificate and its name against the endpoint's host.
            set(&mut c, "transport/link/tls/root_ca_certificate", &text(ca))?;
            set(&mut c, "transport/link/tls/listen_certificate", &text(cert))?;
            set(&mut c, "transport/link/tls/listen_private_key", &text(key))?;
            set(&mut c, "transport/link/tls/connect_certificate", &text(cert))?;
            set(&mut c, "transport/link/tls/connect_private_key", &text(key))?;
            set(&mut c, "transport/link/tls/enable_mtls", "true")?;
            set(&mut c, "transport/link/tls/verify_name_on_connect", "true")?;
        }
        Security::PasswordListen { dictionary } => set(&mut c, "transport/auth/usrpwd/dictionary_file", &text(dictionary))?,
        Security::PasswordConnect { user, password } => {
            set(&mut c, "transport/auth/usrpwd/user", &text(user))?;
            set(&mut c, "transport/auth/usrpwd/password", &text(password))?;
        }
        Security::Insecure => {}
    }
    zenoh::open(c).wait().map_err(|e| LinkError::Open(e.to_string()))
}

/// The key of `what` for run `run_id`.
pub fn key(run_id: &str, what: &str) -> String {
    format!("navrl/{run_id}/{what}")
}

/// An actor host's liveliness token: its tag and the actor ids it announces
/// (`first..first + count`), which are the only ids the learner host accepts from it.
/// The key of an actor host's token, `actors/<tag>/<first>/<count>`, with a last part
/// `evaluates` when its actors run the learner's evaluations.
pub fn host_token(run_id: &str, tag: &str, first: u32, count: u32, evaluates: bool) -> String {
    let tail = if evaluates { "/evaluates" } else { "" };
    key(run_id, &format!("actors/{tag}/{first}/{count}{tail}"))
}

/// An actor host's announcement, read back from its token's key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Announcement {
    pub tag: String,
    pub first: u32,
    pub count: u32,
    /// Its actors run evaluations (real actors; not the bench's or the tests' sources).
    pub evaluates: bool,
}

impl Announcement {
    /// Reads `navrl/<id>/actors/<tag>/<first>/<count>[/evaluates]`; `None` for anything else
    /// (which only a host outside access control could declare).
    pub fn parse(key: &str) -> Option<Announcement> {
        let mut parts = key.split('/');
        let (Some("navrl"), Some(_), Some("actors"), Some(tag), Some(first), Some(count), last, None) =
            (parts.next(), parts.next(), parts.next(), parts.next(), parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return None;
        };
        let evaluates = match last {
            None => false,
            Some("evaluates") => true,
            Some(_) => return None,
        };
        let (first, count) = (first.parse::<u32>().ok()?, count.parse::<u32>().ok()?);
        (navrl::config::host_tag(tag) && count > 0 && first.checked_add(count).is_some()).then(|| Announcement { tag: tag.to_owned(), first, count, evaluates })
    }

    /// Whether `id` is one of this host's actor ids.
    pub fn holds(&self, id: u32) -> bool {
        (self.first..self.first + self.count).contains(&id)
    }

    /// Whether two hosts' id ranges share an id.
    pub fn overlaps(&self, first: u32, count: u32) -> bool {
        self.first < first.saturating_add(count) && first < self.first + self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_host_token_reads_back_and_malformed_ones_are_refused() {
        let a = Announcement::parse(&host_token("r1", "lab-2", 100, 3, false)).unwrap();
        assert_eq!(a, Announcement { tag: "lab-2".into(), first: 100, count: 3, evaluates: false });
        assert!(Announcement::parse(&host_token("r1", "lab-2", 100, 3, true)).unwrap().evaluates);
        assert!(a.holds(100) && a.holds(102) && !a.holds(103) && !a.holds(99));
        assert!(a.overlaps(102, 5) && a.overlaps(0, 101) && !a.overlaps(103, 1) && !a.overlaps(0, 100));
        for bad in ["navrl/r1/actors/lab-2", "navrl/r1/actors/lab-2/100", "navrl/r1/actors/lab 2/1/1", "navrl/r1/actors/h/1/0", "navrl/r1/actors/h/4294967295/2", "navrl/r1/actors/h/1/2/3", "navrl/r1/actors/h/1/2/evaluates/4", "navrl/r1/weights/h/1/2"] {
            assert_eq!(Announcement::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn access_control_gives_each_host_its_own_keys_only() {
        let acl = access_control("r1", &["a".into(), "b".into()], "cert_common_names");
        let rule = |id: &str| acl["rules"].as_array().unwrap().iter().find(|r| r["id"] == id).unwrap().clone();
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(rule("own-a")["key_exprs"], serde_json::json!(["navrl/r1/trajectories/a", "navrl/r1/eval-reports/a"]));
        assert_eq!(rule("evals-b")["key_exprs"], serde_json::json!(["navrl/r1/eval-requests/b"]));
        assert_eq!(rule("token-b")["key_exprs"], serde_json::json!(["navrl/r1/actors/b/**"]));
        let read = rule("read");
        assert!(!read["messages"].as_array().unwrap().iter().any(|m| m == "put" || m == "liveliness_token"), "reading rights never include writes: {read}");
        let subjects = acl["subjects"].as_array().unwrap();
        assert_eq!(subjects[1], serde_json::json!({"id": "host-b", "cert_common_names": ["b"]}));
        // Zenoh accepts it as its own configuration.
        let mut c = Config::default();
        c.insert_json5("access_control", &acl.to_string()).unwrap();
    }
}
