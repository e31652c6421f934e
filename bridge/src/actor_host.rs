//! `navrl-bridge actors`: an actor host. It finds the run on the learner's host (its id, its
//! config), creates the run's services in a domain of its own (`<run id>-<host tag>`) where it
//! stands in for the learner, starts the actor processes there, and relays: local trajectories
//! out over Zenoh, weights from Zenoh in. The actors are the ordinary `actor` binary and talk
//! to local iceoryx2 only.
//!
//! The host's domain differs from the learner's even on one machine (shared memory does not
//! stop at network namespaces), so what reaches the learner from here always went through the
//! link. When the link drops the actors keep their last weights (and, with a per-version quota,
//! wait); Zenoh reconnects on its own and the flow resumes. The run's "end" message stops the
//! host. Evaluations the learner addresses to this host's actors arrive on
//! `eval-requests/<tag>` and are published to them here; their reports go back on
//! `eval-reports/<tag>`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use zenoh::handlers::RingChannel;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, SampleKind};
use zenoh::{Session, Wait};

use navrl::config::{check_remote_files, Config, ConfigLoader, LinkMode, Side};
use navrl::protocol::{self, channels, EvalReportSubscriber, EvalRequestPublisher};

use crate::actors::{self, actor_program, ActorSet};
use crate::link::{self, check_endpoints, key, LinkError, Role, Security};
use crate::local::ActorHostPorts;
use crate::stats::Stats;

/// Trajectories forwarded between two looks at weights, signals and actors.
const DRAIN_BATCH: usize = 32;

pub struct ActorsArgs {
    pub connect: Vec<String>,
    pub run_id: Option<String>,
    pub actors: Option<u32>,
    pub actor_id_offset: Option<u32>,
    /// `None`: the certificate's common name (TLS), the user name, else the host name.
    pub host_tag: Option<String>,
    /// `--insecure`: `remote.insecure = true`.
    pub insecure: bool,
    /// Test only: instead of running actors, try what access control must refuse, posing as
    /// the host with this tag (see [`crate::intrude`]).
    pub intrude: Option<(String, u32)>,
    pub out: Option<PathBuf>,
    /// This host's own settings (`[remote]`), layered like the learner's `--config`/`--set`.
    pub configs: Vec<PathBuf>,
    pub sets: Vec<String>,
    /// Benchmark only: synthetic sources instead of actors.
    pub synthetic: bool,
    /// Tests only: hostile sources instead of actors (see [`crate::hostile`]).
    pub hostile: bool,
}

/// Why the actor host could not join a run.
#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    /// No learner answered within the timeout.
    #[error("no run found at {endpoints:?} within {seconds} s (is the learner started with `./launch.sh --role learner --listen ...`? With TLS: is this host's certificate signed by the run's CA and its tag in the learner host's remote.actor_hosts, and is the endpoint's host one of the learner certificate's names? With a password: is it right? RUST_LOG=zenoh_transport=debug,zenoh_link_tls=debug shows the handshake; remote.connect_timeout_s)")]
    NoRun { endpoints: Vec<String>, seconds: u32 },
    /// Several runs answered and no `--run-id` chose one.
    #[error("several runs at {endpoints:?}: {ids:?}; choose one with --run-id")]
    SeveralRuns { endpoints: Vec<String>, ids: Vec<String> },
    /// The learner's host did not send its config in time.
    #[error("run {run_id}: no config from the learner's host within {seconds} s")]
    NoConfig { run_id: String, seconds: u32 },
    /// The learner's host did not send weights in time.
    #[error("run {run_id}: no weights from the learner's host within {seconds} s")]
    NoWeights { run_id: String, seconds: u32 },
}

/// Host tags name this host's domain and liveliness token: letters, digits and `-`.
pub fn parse_host_tag(s: &str) -> Result<String, String> {
    if navrl::config::host_tag(s) {
        Ok(s.to_owned())
    } else {
        Err(format!("`{s}`: a host tag is 1 to 24 letters, digits or `-`"))
    }
}

/// The default host tag: the host name, cut to what a tag may hold.
pub fn default_host_tag() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let tag: String = name.trim().chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-').take(24).collect();
    if tag.is_empty() { "host".into() } else { tag }
}

/// Run ids of the learners reachable through `session`.
fn runs(session: &Session) -> Vec<String> {
    let Ok(replies) = session.liveliness().get("navrl/*/learner").timeout(Duration::from_millis(500)).wait() else { return Vec::new() };
    let mut ids: Vec<String> = Vec::new();
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result() {
            if let Some(id) = s.key_expr().as_str().split('/').nth(1) {
                ids.push(id.to_owned());
            }
        }
    }
    ids.sort();
    ids.dedup();
    ids
}

fn fetch_config(session: &Session, run_id: &str) -> Option<String> {
    let replies = session.get(key(run_id, "config")).timeout(Duration::from_secs(2)).wait().ok()?;
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result() {
            if let Ok(text) = s.payload().try_to_string() {
                return Some(text.into_owned());
            }
        }
    }
    None
}

/// Retries `f` until it gives a value, the deadline passes or a signal arrives.
fn retry<T>(deadline: Instant, stop: &AtomicBool, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    while Instant::now() < deadline && !stop.load(Ordering::Relaxed) {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    None
}

fn local_config(a: &ActorsArgs) -> Result<Config> {
    let mut l = ConfigLoader::new();
    for f in &a.configs {
        l.file(f)?;
    }
    for s in &a.sets {
        l.set(s)?;
    }
    if !a.connect.is_empty() {
        l.set(&format!("remote.connect={}", serde_json::to_string(&a.connect)?))?;
    }
    if a.insecure {
        l.set("remote.insecure=true")?;
    }
    Ok(l.finish()?)
}

/// This host's tag: what access control on the learner's host knows it by (its certificate's
/// common name, or its user name), so a `--host-tag` must agree with it.
fn host_tag(a: &ActorsArgs, r: &navrl::config::RemoteConfig) -> Result<String> {
    let (tag, source) = match r.mode() {
        LinkMode::Tls => (crate::certs::common_name(std::path::Path::new(&r.tls_cert))?, "the common name of remote.tls_cert"),
        LinkMode::Password if !r.user.is_empty() => (r.user.clone(), "remote.user"),
        _ => return Ok(a.host_tag.clone().unwrap_or_else(default_host_tag)),
    };
    parse_host_tag(&tag).map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
    if let Some(t) = a.host_tag.as_ref().filter(|t| **t != tag) {
        bail!("--host-tag {t}: this host is `{tag}` ({source}), the name the learner's host lets in; drop --host-tag or make it {tag}");
    }
    Ok(tag)
}

pub fn run(a: &ActorsArgs) -> Result<()> {
    let stop = navrl::process::stop_flag().context("installing signal handlers")?;
    check_endpoints("--connect", &a.connect)?;
    let local = local_config(a)?;
    let connect = local.remote.connect.clone();
    if connect.is_empty() {
        return Err(LinkError::NoEndpoint { flag: "--connect", key: "remote.connect" }.into());
    }
    let secrets = check_remote_files(&local.remote, Side::Connect)?;
    let host_tag = host_tag(a, &local.remote)?;
    let security = Security::of(&local.remote, false, &host_tag, secrets.password);
    security.warn_if_insecure(&connect);
    let n = a.actors.unwrap_or(local.remote.actors);
    let offset = a.actor_id_offset.unwrap_or(local.remote.actor_id_offset);
    anyhow::ensure!(offset.checked_add(n).is_some(), "--actor-id-offset {offset} with {n} actors: ids beyond {}", u32::MAX);
    let wait_s = local.remote.connect_timeout_s;
    let session = link::open(Role::Connect(&connect), &security)?;
    tracing::info!(connect = ?connect, "looking for the run on the learner's host");
    let deadline = Instant::now() + Duration::from_secs(wait_s as u64);

    let run_id = match &a.run_id {
        Some(id) => id.clone(),
        None => {
            let ids = retry(deadline, &stop, || Some(runs(&session)).filter(|v| !v.is_empty()));
            match ids {
                None if stop.load(Ordering::Relaxed) => return Ok(()),
                None => return Err(JoinError::NoRun { endpoints: connect, seconds: wait_s }.into()),
                Some(ids) if ids.len() > 1 => return Err(JoinError::SeveralRuns { endpoints: connect, ids }.into()),
                Some(mut ids) => ids.remove(0),
            }
        }
    };
    let Some(text) = retry(deadline, &stop, || fetch_config(&session, &run_id)) else {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        return Err(JoinError::NoConfig { run_id, seconds: wait_s }.into());
    };
    let cfg = ConfigLoader::new().text(&text, "the learner host's config")?.finish()?;
    anyhow::ensure!(n <= cfg.distributed.max_actors, "--actors {n}: the run accepts at most distributed.max_actors = {} per host", cfg.distributed.max_actors);
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(&local.run.out_root).join(format!("remote-{run_id}-{}", host_tag)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let config_path = out.join("config.toml");
    navrl::fsutil::write_atomic(&config_path, text.as_bytes())?;
    let weights_len = crate::weights_len(&cfg);

    // This host's own domain: see the module doc.
    let domain = format!("{run_id}-{}", host_tag);
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let iox = channels::domain(&domain)?;
    protocol::cleanup_stale(&iox)?;
    let node = protocol::create_node("navrl-bridge", &iox)?;
    channels::restrict_domain(&domain).context("restricting this host's shared-memory files to this user")?;
    // This host's domain gets a secret of its own, for its services and its actors.
    let secret = protocol::secret::new_secret()?;
    let scope = protocol::secret::scope(&run_id, &secret);
    let ports = ActorHostPorts::new(&node, &channels::trajectory_channel(&cfg, &scope), &channels::weights_channel(&cfg, &scope, weights_len))?;

    // The bench's and the tests' sources run no evaluations: the host says so (its token), and
    // the learner's host declines requests for its actors at once.
    let evaluates = cfg.distributed.eval_on_actors && !a.synthetic && !a.hostile;
    let eval_ch = channels::eval_channel(&cfg, &scope, weights_len);
    let mut evals = if evaluates {
        Some((EvalRequestPublisher::new(&node, &eval_ch)?, EvalReportSubscriber::new(&node, &eval_ch)?))
    } else {
        None
    };

    let kt = key(&run_id, &format!("trajectories/{host_tag}"));
    let (kw, ke, kl) = (key(&run_id, "weights"), key(&run_id, "end"), key(&run_id, "learner"));
    let kh = link::host_token(&run_id, &host_tag, offset, n, evaluates);
    let derr = |what: &'static str, k: &str| {
        let k = k.to_owned();
        move |e: zenoh::Error| LinkError::Declare { what, key: k, reason: e.to_string() }
    };
    let trajectories = session.declare_publisher(&kt).congestion_control(CongestionControl::Block).wait().map_err(derr("publisher", &kt))?;
    // Only the newest weights matter. Weights and the end come from the learner's host only,
    // never from this session itself.
    let weights = session.declare_subscriber(&kw).with(RingChannel::new(1)).allowed_origin(Locality::Remote).wait().map_err(derr("subscriber", &kw))?;
    let end = session.declare_subscriber(&ke).allowed_origin(Locality::Remote).wait().map_err(derr("subscriber", &ke))?;
    let learner = session.liveliness().declare_subscriber(&kl).wait().map_err(derr("liveliness subscriber", &kl))?;
    let (kq, kr) = (key(&run_id, &format!("eval-requests/{host_tag}")), key(&run_id, &format!("eval-reports/{host_tag}")));
    let eval_requests = session.declare_subscriber(&kq).allowed_origin(Locality::Remote).wait().map_err(derr("subscriber", &kq))?;
    let eval_reports = session.declare_publisher(&kr).congestion_control(CongestionControl::Block).wait().map_err(derr("publisher", &kr))?;
    // Declared last: the learner's host answers it with the weights, to subscribers that exist.
    let token = session.liveliness().declare_token(&kh).wait().map_err(derr("liveliness token", &kh))?;

    let mut stats = Stats::new("actors", &run_id, Some(out.join("bridge.json")));
    let mut actors: Option<ActorSet> = None;
    // Everything from here on runs in a closure so that the domain is removed on every exit.
    let mut relay = || -> Result<bool> {
        let Some(first) = retry(deadline, &stop, || weights.try_recv().ok().flatten()) else {
            if stop.load(Ordering::Relaxed) {
                return Ok(false);
            }
            return Err(JoinError::NoWeights { run_id: run_id.clone(), seconds: wait_s }.into());
        };
        let msg = first.payload().to_bytes();
        let mut version = ports.publish_weights(&msg)?;
        stats.weights(version, msg.len());
        if let Some(target) = &a.intrude {
            let _posing = crate::intrude::attempt(&session, &run_id, &host_tag, target, &msg, &channels::trajectory_channel(&cfg, &run_id).shape)?;
            while !stop.load(Ordering::Relaxed) {
                if let Ok(Some(_)) = end.try_recv() {
                    return Ok(true);
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            return Ok(false);
        }

        let args = vec!["--config".into(), config_path.display().to_string(), "--run-id".into(), run_id.clone(), "--domain".into(), domain.clone()];
        let ids: Vec<u32> = (offset..offset + n).collect();
        let (program, args) = if a.synthetic {
            crate::bench::source_command(args)?
        } else if a.hostile {
            crate::hostile::source_command(args)?
        } else {
            (actor_program()?, args)
        };
        let set = actors.insert(actors::start(program, args, ids.clone(), &secret)?);
        tracing::info!(run = run_id, host = host_tag, actors = ?ids, dir = %out.display(), "actor host joined the run");

        let mut last_tick = Instant::now();
        let mut refused_logged = 0;
        let mut link_logged = 0;
        while !stop.load(Ordering::Relaxed) {
            if ports.wait(Duration::from_millis(5))? {
                // A bounded batch: actors faster than the link must not starve the weights,
                // the end message and the stop flag (the inbox overwrites the oldest).
                for _ in 0..DRAIN_BATCH {
                    match ports.next_trajectory() {
                        Ok(Some((h, msg))) => {
                            let len = msg.len();
                            // A link in trouble is Zenoh's to repair: count, log sparingly, go on.
                            match trajectories.put(msg).wait() {
                                Ok(()) => stats.trajectory(h.actor_id, h.policy_version, len),
                                Err(e) => {
                                    stats.link_errors += 1;
                                    if stats.link_errors.is_power_of_two() && stats.link_errors > link_logged {
                                        link_logged = stats.link_errors;
                                        tracing::warn!(count = stats.link_errors, "{}", LinkError::Io { op: "put", key: kt.clone(), reason: e.to_string() });
                                    }
                                }
                            }
                        }
                        Ok(None) => break,
                        Err(crate::local::LocalError::Wire(e)) => {
                            stats.refused += 1;
                            if stats.refused.is_power_of_two() && stats.refused > refused_logged {
                                refused_logged = stats.refused;
                                tracing::error!(count = stats.refused, "refused a local trajectory: {e}");
                            }
                        }
                        Err(e) => return Err(e.into()),
                    }
                }
            }
            if let Ok(Some(w)) = weights.try_recv() {
                let msg = w.payload().to_bytes();
                match crate::wire::decode_weights(&msg) {
                    Ok((h, _)) if h.version != version => {
                        version = ports.publish_weights(&msg)?;
                        stats.weights(version, msg.len());
                    }
                    Ok(_) => {}
                    Err(e) => {
                        stats.refused += 1;
                        tracing::error!("refused weights from the learner's host: {e}");
                    }
                }
            }
            if let Some((requests, reports)) = evals.as_mut() {
                while let Ok(Some(q)) = eval_requests.try_recv() {
                    match crate::wire::decode_eval_request(&q.payload().to_bytes(), weights_len) {
                        Ok((spec, w)) => {
                            requests.publish(&spec, &w)?;
                            stats.eval_requests += 1;
                        }
                        Err(e) => {
                            stats.refused += 1;
                            tracing::error!("refused an evaluation request from the learner's host: {e}");
                        }
                    }
                }
                loop {
                    match reports.receive() {
                        Ok(Some(r)) => match eval_reports.put(crate::wire::encode_eval_report(&r.header, &r.episodes)).wait() {
                            Ok(()) => stats.eval_reports += 1,
                            // Lost: the learner issues the evaluation again after its timeout.
                            Err(e) => tracing::warn!("{}", LinkError::Io { op: "put", key: kr.clone(), reason: e.to_string() }),
                        },
                        Ok(None) => break,
                        Err(e) => tracing::warn!("{e}"),
                    }
                }
            }
            if let Ok(Some(_)) = end.try_recv() {
                tracing::info!("the run ended on the learner's host; stopping");
                return Ok(true);
            }
            while let Ok(Some(s)) = learner.try_recv() {
                match s.kind() {
                    SampleKind::Put => tracing::info!("learner's host reachable again"),
                    SampleKind::Delete => tracing::warn!("learner's host unreachable; actors keep their weights, Zenoh reconnects"),
                }
            }
            if last_tick.elapsed() > Duration::from_millis(500) {
                ports.update_connections()?;
                if let Some((requests, _)) = &evals {
                    requests.update_connections()?;
                }
                if !stop.load(Ordering::Relaxed) {
                    set.restart_dead()?;
                    stats.actor_restarts = set.restarts;
                }
                stats.write();
                last_tick = Instant::now();
            }
        }
        Ok(false)
    };
    let outcome = relay();
    if let Some(mut set) = actors.take() {
        set.stop(Duration::from_secs(5));
    }
    stats.write();
    tracing::info!(trajectories = stats.trajectories, weights = stats.weights, "actor host stopped");
    // Close first: it undeclares everything, so no sample arrives for a dropped channel.
    let _ = session.close().wait();
    drop((trajectories, weights, end, learner, token, eval_requests, eval_reports, evals));
    drop((ports, node));
    protocol::cleanup_stale(&iox)?;
    channels::remove_domain(&domain)?;
    match outcome {
        Ok(true) => Ok(()),
        Ok(false) if stop.load(Ordering::Relaxed) => Ok(()),
        Ok(false) => bail!("stopped unexpectedly"),
        Err(e) => Err(e),
    }
}
