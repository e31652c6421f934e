//! `navrl-bridge certs` (`./launch.sh certs`): what mutual TLS needs, as PEM files in one
//! folder: the run's CA, the learner host's key pair (server names from `--learner-host`), one
//! key pair per actor host whose certificate's common name is its host tag (access control on
//! the learner's host tells hosts apart by it), and config layers that point at them:
//! `learner-host.toml` and `actor-host-<tag>.toml`.
//!
//! Certificates carry one extended key usage each (server for the learner host, client for
//! actor hosts), so an actor host's key cannot pose as the learner's host, nor the reverse.
//! Private keys are written mode 0600; every file goes to a temporary name first and is
//! renamed, so nothing is ever half-written. An existing CA is reused to sign new hosts, and
//! replaced only with `--force`.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose};

/// The CA certificate and key, as written in the folder.
pub const CA_CERT: &str = "ca.pem";
pub const CA_KEY: &str = "ca.key";
const LEARNER: &str = "learner-host";
const ACTOR_PREFIX: &str = "actor-host-";

#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// Folder for the PEM files and config layers (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// A name or IP address actor hosts reach the learner's host by: its certificate is valid
    /// for these only (repeatable; default: localhost, 127.0.0.1 and this host's name).
    #[arg(long = "learner-host", value_name = "NAME_OR_IP")]
    learner_hosts: Vec<String>,
    /// An actor host's tag: its certificate's common name (repeatable; default: actor-1).
    #[arg(long = "actor-host", value_name = "TAG", value_parser = crate::actor_host::parse_host_tag)]
    actor_hosts: Vec<String>,
    /// Days the host certificates stay valid (the CA: ten times as long).
    #[arg(long, value_name = "N", default_value_t = 365, value_parser = clap::value_parser!(u32).range(1..=3650))]
    days: u32,
    /// Replace an existing CA (every host then needs new certificates).
    #[arg(long)]
    force: bool,
}

impl CertsArgs {
    /// The benchmark's certificates: one actor host `bench`, the learner host on 127.0.0.1.
    pub fn for_bench(out: &Path) -> CertsArgs {
        CertsArgs { out: out.to_owned(), learner_hosts: vec!["127.0.0.1".into()], actor_hosts: vec!["bench".into()], days: 1, force: true }
    }
}

/// Why the certificates could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CertsError {
    /// Generating a key or signing a certificate failed.
    #[error("{what}: {source}")]
    Generate {
        what: String,
        #[source]
        source: rcgen::Error,
    },
    /// A file could not be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The folder already has a CA.
    #[error("{}: a CA exists; pass --force to replace it (every host then needs new certificates), or leave it out to sign new hosts with it", path.display())]
    CaExists { path: PathBuf },
    /// A certificate file that does not parse, or has no common name.
    #[error("{}: {reason}", path.display())]
    BadCertificate { path: PathBuf, reason: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CertsError + '_ {
    move |source| CertsError::Io { path: path.to_owned(), source }
}

fn generate(what: impl Into<String>) -> impl FnOnce(rcgen::Error) -> CertsError {
    let what = what.into();
    move |source| CertsError::Generate { what, source }
}

/// Writes `bytes` to `path` with `mode`, through a temporary name in the same folder.
fn write_file(path: &Path, bytes: &[u8], mode: u32) -> Result<(), CertsError> {
    let name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(mode).open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io(path))
}

/// The common name of the first certificate in a PEM file.
pub fn common_name(path: &Path) -> Result<String, CertsError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let bad = |reason: String| CertsError::BadCertificate { path: path.to_owned(), reason };
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes).map_err(|e| bad(format!("not a PEM certificate: {e}")))?;
    let cert = pem.parse_x509().map_err(|e| bad(format!("not an X.509 certificate: {e}")))?;
    let cn = cert.subject().iter_common_name().next().and_then(|c| c.as_str().ok()).map(str::to_owned);
    cn.ok_or_else(|| bad("the certificate has no common name".into()))
}

fn validity(p: &mut CertificateParams, days: u32) {
    let now = SystemTime::now();
    // A little slack before now, for hosts whose clocks lag.
    p.not_before = (now - Duration::from_secs(3600)).into();
    p.not_after = (now + Duration::from_secs(days as u64 * 86_400)).into();
}

fn default_learner_hosts() -> Vec<String> {
    let mut v = vec!["localhost".to_string(), "127.0.0.1".to_string()];
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default().trim().to_owned();
    if !name.is_empty() && name != "localhost" {
        v.push(name);
    }
    v
}

/// What one call wrote, for the summary it prints.
#[derive(Debug)]
pub struct Written {
    pub dir: PathBuf,
    pub new_ca: bool,
    pub learner_hosts: Option<Vec<String>>,
    pub actor_hosts: Vec<String>,
    /// Every actor host with a certificate in the folder (the learner host's actor_hosts).
    pub all_actor_hosts: Vec<String>,
}

fn key_pem(key: &KeyPair, path: &Path) -> Result<(), CertsError> {
    write_file(path, key.serialize_pem().as_bytes(), 0o600)
}

fn toml_str(p: &Path) -> String {
    toml::Value::String(p.display().to_string()).to_string()
}

fn layer(dir: &Path, name: &str, extra: &str) -> String {
    format!(
        "# Written by ./launch.sh certs: mutual TLS for the Zenoh link (docs/security.md).\n[remote]\ntls_ca = {}\ntls_cert = {}\ntls_key = {}\n{extra}",
        toml_str(&dir.join(CA_CERT)),
        toml_str(&dir.join(format!("{name}.pem"))),
        toml_str(&dir.join(format!("{name}.key")))
    )
}

/// Makes (or extends) the folder; see the module doc.
pub fn make(a: &CertsArgs) -> Result<Written, CertsError> {
    std::fs::create_dir_all(&a.out).map_err(io(&a.out))?;
    let dir = std::fs::canonicalize(&a.out).map_err(io(&a.out))?;
    let (ca_cert_path, ca_key_path) = (dir.join(CA_CERT), dir.join(CA_KEY));
    let existing = ca_cert_path.exists() || ca_key_path.exists();
    if existing && a.force {
        // Hosts signed by the old CA would no longer be trusted: their files go too.
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))?.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with(ACTOR_PREFIX) || name.starts_with(LEARNER) {
                std::fs::remove_file(entry.path()).map_err(io(&entry.path()))?;
            }
        }
    }
    let new_ca = !existing || a.force;
    let (ca_params, ca_key) = if new_ca {
        let key = KeyPair::generate().map_err(generate("CA key"))?;
        let mut p = CertificateParams::new(Vec::<String>::new()).map_err(generate("CA"))?;
        p.distinguished_name.push(DnType::CommonName, "navrl run CA");
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
        validity(&mut p, a.days * 10);
        let cert = p.self_signed(&key).map_err(generate("CA certificate"))?;
        // The key first: a CA certificate without its key could sign nothing.
        key_pem(&key, &ca_key_path)?;
        write_file(&ca_cert_path, cert.pem().as_bytes(), 0o644)?;
        (Some(p), key)
    } else if !ca_cert_path.exists() || !ca_key_path.exists() {
        return Err(CertsError::CaExists { path: if ca_cert_path.exists() { ca_cert_path } else { ca_key_path } });
    } else {
        let key_text = std::fs::read_to_string(&ca_key_path).map_err(io(&ca_key_path))?;
        (None, KeyPair::from_pem(&key_text).map_err(generate(format!("{}", ca_key_path.display())))?)
    };
    let ca_text = std::fs::read_to_string(&ca_cert_path).map_err(io(&ca_cert_path))?;
    let issuer = match ca_params {
        Some(p) => Issuer::new(p, &ca_key),
        None => Issuer::from_ca_cert_pem(&ca_text, &ca_key).map_err(generate(format!("{}", ca_cert_path.display())))?,
    };

    let sign = |name: &str, sans: Vec<String>, cn: &str, usage: ExtendedKeyUsagePurpose| -> Result<(), CertsError> {
        let key = KeyPair::generate().map_err(generate(format!("{name} key")))?;
        let mut p = CertificateParams::new(sans).map_err(generate(name.to_owned()))?;
        p.distinguished_name.push(DnType::CommonName, cn);
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![usage];
        validity(&mut p, a.days);
        let cert = p.signed_by(&key, &issuer).map_err(generate(format!("{name} certificate")))?;
        key_pem(&key, &dir.join(format!("{name}.key")))?;
        write_file(&dir.join(format!("{name}.pem")), cert.pem().as_bytes(), 0o644)
    };

    let learner_hosts = if new_ca || !a.learner_hosts.is_empty() || !dir.join(format!("{LEARNER}.pem")).exists() {
        let names = if a.learner_hosts.is_empty() { default_learner_hosts() } else { a.learner_hosts.clone() };
        sign(LEARNER, names.clone(), "navrl learner host", ExtendedKeyUsagePurpose::ServerAuth)?;
        Some(names)
    } else {
        None
    };
    let actor_hosts = if a.actor_hosts.is_empty() && new_ca { vec!["actor-1".to_string()] } else { a.actor_hosts.clone() };
    for tag in &actor_hosts {
        sign(&format!("{ACTOR_PREFIX}{tag}"), vec![tag.clone()], tag, ExtendedKeyUsagePurpose::ClientAuth)?;
        write_file(&dir.join(format!("{ACTOR_PREFIX}{tag}.toml")), layer(&dir, &format!("{ACTOR_PREFIX}{tag}"), "").as_bytes(), 0o644)?;
    }
    let mut all_actor_hosts = Vec::new();
    for entry in std::fs::read_dir(&dir).map_err(io(&dir))?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(tag) = name.strip_prefix(ACTOR_PREFIX).and_then(|n| n.strip_suffix(".pem")) {
            all_actor_hosts.push(tag.to_owned());
        }
    }
    all_actor_hosts.sort();
    let list = toml::Value::Array(all_actor_hosts.iter().map(|t| toml::Value::String(t.clone())).collect()).to_string();
    write_file(&dir.join(format!("{LEARNER}.toml")), layer(&dir, LEARNER, &format!("actor_hosts = {list}\n")).as_bytes(), 0o644)?;
    Ok(Written { dir, new_ca, learner_hosts, actor_hosts, all_actor_hosts })
}

pub fn run(a: &CertsArgs) -> anyhow::Result<()> {
    let w = make(a)?;
    let d = w.dir.display();
    println!("{} {d}/{CA_CERT} (CA key: {d}/{CA_KEY}; keep it off the hosts, it signs new ones)", if w.new_ca { "wrote the CA" } else { "signed with the CA" });
    if let Some(names) = &w.learner_hosts {
        println!("learner host: {d}/{LEARNER}.pem, .key (valid for {})", names.join(", "));
    }
    for t in &w.actor_hosts {
        println!("actor host {t}: {d}/{ACTOR_PREFIX}{t}.pem, .key");
    }
    println!("\non the learner's host (with {d}/{CA_CERT}, {LEARNER}.pem and {LEARNER}.key):");
    println!("  ./launch.sh --role learner --listen tls/0.0.0.0:7447 --config {d}/{LEARNER}.toml");
    println!("on each actor host TAG of {:?} (with {d}/{CA_CERT}, {ACTOR_PREFIX}TAG.pem and .key):", w.all_actor_hosts);
    println!("  ./launch.sh --role actors --connect tls/LEARNER_HOST:7447 --config {d}/{ACTOR_PREFIX}TAG.toml");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;
    use x509_parser::prelude::*;

    fn args(out: &Path, actors: &[&str], force: bool) -> CertsArgs {
        CertsArgs { out: out.to_owned(), learner_hosts: vec!["10.0.0.1".into(), "learner.lab".into()], actor_hosts: actors.iter().map(|s| s.to_string()).collect(), days: 30, force }
    }

    fn cert(path: &Path) -> Vec<u8> {
        let bytes = std::fs::read(path).unwrap();
        x509_parser::pem::parse_x509_pem(&bytes).unwrap().1.contents
    }

    #[test]
    fn the_files_parse_name_the_hosts_and_are_signed_by_the_ca() {
        let tmp = tempfile::tempdir().unwrap();
        let w = make(&args(tmp.path(), &["lab-a", "lab-b"], false)).unwrap();
        assert!(w.new_ca);
        let d = &w.dir;
        let ca_der = cert(&d.join(CA_CERT));
        let (_, ca) = X509Certificate::from_der(&ca_der).unwrap();
        assert!(ca.is_ca());
        for (name, cn) in [("actor-host-lab-a", "lab-a"), ("actor-host-lab-b", "lab-b"), ("learner-host", "navrl learner host")] {
            let der = cert(&d.join(format!("{name}.pem")));
            let (_, c) = X509Certificate::from_der(&der).unwrap();
            assert_eq!(common_name(&d.join(format!("{name}.pem"))).unwrap(), cn);
            c.verify_signature(Some(ca.public_key())).unwrap_or_else(|e| panic!("{name} is signed by the CA: {e}"));
            assert_eq!(c.issuer(), ca.subject());
            let mode = std::fs::metadata(d.join(format!("{name}.key"))).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{name}.key is private");
            let key = std::fs::read_to_string(d.join(format!("{name}.key"))).unwrap();
            KeyPair::from_pem(&key).unwrap();
        }
        let learner_der = cert(&d.join("learner-host.pem"));
        let (_, learner) = X509Certificate::from_der(&learner_der).unwrap();
        let sans = &learner.subject_alternative_name().unwrap().unwrap().value.general_names;
        assert!(sans.iter().any(|n| matches!(n, GeneralName::DNSName("learner.lab"))), "{sans:?}");
        assert!(sans.iter().any(|n| matches!(n, GeneralName::IPAddress(&[10, 0, 0, 1]))), "an IP address, as rustls checks it: {sans:?}");
        let eku = learner.extended_key_usage().unwrap().unwrap().value;
        assert!(eku.server_auth && !eku.client_auth);
        let actor_der = cert(&d.join("actor-host-lab-a.pem"));
        let (_, actor) = X509Certificate::from_der(&actor_der).unwrap();
        let eku = actor.extended_key_usage().unwrap().unwrap().value;
        assert!(eku.client_auth && !eku.server_auth, "an actor host's key cannot serve as the learner's host");
        assert_eq!(std::fs::metadata(d.join(CA_KEY)).unwrap().permissions().mode() & 0o777, 0o600);
        // The config layers load and point at the files.
        let mut l = navrl::config::ConfigLoader::new();
        l.file(&d.join("learner-host.toml")).unwrap();
        l.set(r#"remote.listen=["tls/0.0.0.0:7447"]"#).unwrap();
        let r = l.finish().unwrap().remote;
        assert_eq!(r.actor_hosts, ["lab-a", "lab-b"]);
        navrl::config::check_remote_files(&r, navrl::config::Side::Listen).unwrap();
        let leftovers: Vec<_> = std::fs::read_dir(d).unwrap().flatten().filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
        assert!(leftovers.is_empty(), "no temporary file left: {leftovers:?}");
    }

    #[test]
    fn an_existing_ca_is_kept_and_signs_new_hosts_unless_forced() {
        let tmp = tempfile::tempdir().unwrap();
        make(&args(tmp.path(), &["lab-a"], false)).unwrap();
        let ca_before = std::fs::read(tmp.path().join(CA_CERT)).unwrap();
        let w = make(&CertsArgs { learner_hosts: vec![], ..args(tmp.path(), &["lab-c"], false) }).unwrap();
        assert!(!w.new_ca && w.learner_hosts.is_none());
        assert_eq!(std::fs::read(tmp.path().join(CA_CERT)).unwrap(), ca_before, "the CA is not overwritten");
        assert_eq!(w.all_actor_hosts, ["lab-a", "lab-c"]);
        let ca_der = cert(&tmp.path().join(CA_CERT));
        let (_, ca) = X509Certificate::from_der(&ca_der).unwrap();
        let der = cert(&tmp.path().join("actor-host-lab-c.pem"));
        X509Certificate::from_der(&der).unwrap().1.verify_signature(Some(ca.public_key())).unwrap();
        let w = make(&args(tmp.path(), &["lab-d"], true)).unwrap();
        assert!(w.new_ca);
        assert_ne!(std::fs::read(tmp.path().join(CA_CERT)).unwrap(), ca_before);
        assert_eq!(w.all_actor_hosts, ["lab-d"], "hosts of the replaced CA are gone");
        // A CA certificate without its key is refused, not replaced.
        std::fs::remove_file(tmp.path().join(CA_KEY)).unwrap();
        assert!(matches!(make(&args(tmp.path(), &["lab-e"], false)), Err(CertsError::CaExists { .. })));
    }
}
