//! The run's secret: 128 random bits that are part of every service name of the run
//! (`navrl/<run id>.<secret>/…`), so that knowing the run id, which is on every actor's command
//! line and in every file name under /dev/shm, is not enough to join the run's services.
//!
//! The process that creates the services (the learner, or an actor host's bridge for its own
//! domain) draws the secret and hands it to its children in their environment
//! ([`RUN_SECRET_ENV`]), never on a command line. What it protects against, and what not:
//! - Other users of the machine: iceoryx2 creates a run's files for their owner only, but for
//!   the domain's management segment, which the creator restricts at once
//!   (`channels::restrict_domain`); so they cannot open anything of it in the first place.
//! - Processes of the same user that only see `ps` or the run folder: without the secret they
//!   open a service of another name, which no actor and no learner uses.
//! - Not: a process of the same user that reads the actors' environment (/proc/PID/environ) or
//!   the learner's memory. Unix gives no boundary between processes of one user; run code you
//!   do not trust as another user.

use std::io::Read;

/// The environment variable that carries the secret from a parent to its children.
pub const RUN_SECRET_ENV: &str = "NAVRL_RUN_SECRET";

/// Hex digits of a secret (128 bits).
const SECRET_HEX_LEN: usize = 32;

/// Why the secret could not be drawn or read.
#[derive(Debug, thiserror::Error)]
pub enum SecretError {
    /// The operating system's random source could not be read.
    #[error("reading /dev/urandom for the run's secret: {0}")]
    Random(std::io::Error),
    /// The variable is not set: the process was not started by a learner or bridge.
    #[error("{RUN_SECRET_ENV} is not set: this process is started by the learner (or an actor host's bridge), which passes the run's secret")]
    Missing,
    /// The variable does not hold 32 lowercase hex digits.
    #[error("{RUN_SECRET_ENV} must be {SECRET_HEX_LEN} lowercase hex digits, got {len} characters")]
    Malformed { len: usize },
}

/// Draws a fresh secret from the kernel's random source.
pub fn new_secret() -> Result<String, SecretError> {
    let mut bytes = [0u8; SECRET_HEX_LEN / 2];
    std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut bytes)).map_err(SecretError::Random)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Checks that `s` is a secret as [`new_secret`] makes them.
pub fn check_secret(s: &str) -> Result<(), SecretError> {
    let ok = s.len() == SECRET_HEX_LEN && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
    if ok {
        Ok(())
    } else {
        Err(SecretError::Malformed { len: s.len() })
    }
}

/// The secret this process was given by its parent.
pub fn secret_from_env() -> Result<String, SecretError> {
    let s = std::env::var(RUN_SECRET_ENV).map_err(|_| SecretError::Missing)?;
    check_secret(&s)?;
    Ok(s)
}

/// The environment a parent gives its children: the secret.
pub fn child_env(secret: &str) -> Vec<(String, String)> {
    vec![(RUN_SECRET_ENV.to_string(), secret.to_string())]
}

/// The name part that scopes a run's services: `<run id>.<secret>`. Channels take it where
/// they take a run id.
pub fn scope(run_id: &str, secret: &str) -> String {
    format!("{run_id}.{secret}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_fresh_well_formed_and_scope_service_names() {
        let (a, b) = (new_secret().unwrap(), new_secret().unwrap());
        assert_ne!(a, b);
        check_secret(&a).unwrap();
        assert!(matches!(check_secret("abc"), Err(SecretError::Malformed { len: 3 })));
        assert!(check_secret(&a.to_uppercase()).is_err() || a.bytes().all(|c| c.is_ascii_digit()));
        assert!(check_secret(&"g".repeat(32)).is_err());
        let name = crate::protocol::services::service_name(&scope("run-1", &a), "trajectories").unwrap();
        assert_eq!(name.to_string(), format!("navrl/run-1.{a}/trajectories"));
    }
}
