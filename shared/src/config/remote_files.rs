//! The files the `[remote]` keys name (certificates, keys, passwords), checked on the host that
//! uses them, before any link opens: they exist, can be read and hold what they should. Not
//! part of [`super::ConfigLoader::finish`], because a run's config travels to actor hosts, where
//! the learner host's paths mean nothing.

use std::path::Path;

use super::{LinkMode, RemoteConfig};
use crate::config::host_tag;

/// Which end of the link a host is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The learner's host: listens, checks the actor hosts.
    Listen,
    /// An actor host: connects.
    Connect,
}

/// What the user/password files hold, read once here so the bridge need not parse them again.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RemoteSecrets {
    /// The users of the learner host's `password_file` (its `user:password` lines).
    pub users: Vec<String>,
    /// An actor host's password (the first line of its `password_file`).
    pub password: Option<String>,
}

/// A file named by a `[remote]` key that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RemoteFileError {
    /// The file is missing or unreadable.
    #[error("`{key}` = {path}: cannot read it: {source}")]
    Unreadable {
        key: &'static str,
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The file is readable but does not hold what the key needs.
    #[error("`{key}` = {path}: {reason}")]
    Content { key: &'static str, path: String, reason: String },
}

fn read(key: &'static str, path: &str) -> Result<String, RemoteFileError> {
    std::fs::read_to_string(Path::new(path)).map_err(|source| RemoteFileError::Unreadable { key, path: path.to_owned(), source })
}

fn content(key: &'static str, path: &str, reason: impl Into<String>) -> RemoteFileError {
    RemoteFileError::Content { key, path: path.to_owned(), reason: reason.into() }
}

/// Checks the files of `r`'s link mode for `side`, and returns what the password file holds.
pub fn check_remote_files(r: &RemoteConfig, side: Side) -> Result<RemoteSecrets, RemoteFileError> {
    let mut secrets = RemoteSecrets::default();
    match r.mode() {
        LinkMode::Insecure => {}
        LinkMode::Tls => {
            for (key, path) in [("remote.tls_ca", &r.tls_ca), ("remote.tls_cert", &r.tls_cert)] {
                if !read(key, path)?.contains("-----BEGIN CERTIFICATE-----") {
                    return Err(content(key, path, "holds no PEM certificate (-----BEGIN CERTIFICATE-----)"));
                }
            }
            let text = read("remote.tls_key", &r.tls_key)?;
            if !text.lines().any(|l| l.starts_with("-----BEGIN") && l.ends_with("PRIVATE KEY-----")) {
                return Err(content("remote.tls_key", &r.tls_key, "holds no PEM private key (-----BEGIN PRIVATE KEY-----)"));
            }
        }
        LinkMode::Password => {
            let (key, path) = ("remote.password_file", &r.password_file);
            let text = read(key, path)?;
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            match side {
                Side::Connect => {
                    let pw = lines.next().ok_or_else(|| content(key, path, "is empty; its first line is this host's password"))?;
                    secrets.password = Some(pw.to_owned());
                }
                Side::Listen => {
                    for (i, line) in lines.enumerate() {
                        let (user, pw) = line.split_once(':').ok_or_else(|| content(key, path, format!("entry {}: expected user:password", i + 1)))?;
                        let user = user.trim();
                        if !host_tag(user) {
                            return Err(content(key, path, format!("entry {}: user `{user}` is not a host tag (1 to 24 letters, digits or `-`)", i + 1)));
                        }
                        if pw.trim().is_empty() {
                            return Err(content(key, path, format!("entry {}: user `{user}` has an empty password", i + 1)));
                        }
                        secrets.users.push(user.to_owned());
                    }
                    if secrets.users.is_empty() {
                        return Err(content(key, path, "has no user:password line: no actor host could join"));
                    }
                }
            }
        }
    }
    Ok(secrets)
}
