//! `navrl-bridge learner`: runs next to the learner (which starts it when `remote.listen` is
//! set) and joins the learner's own iceoryx2 domain as one more participant. Trajectories from
//! actor hosts go into the learner's inbox exactly as a local actor's would; every new weights
//! version the learner publishes goes out to the actor hosts. It also serves the run's
//! config.toml, so that an actor host needs only the endpoint.
//!
//! Nothing here waits on an actor host: with none connected the bridge idles and the learner
//! trains on its local actors; a host that (re)joins is sent the newest weights at once.
//!
//! Evaluations (`distributed.eval_on_actors`): the learner addresses some to actor hosts'
//! actors; this bridge relays each to the host whose ids hold that actor
//! (`eval-requests/<tag>`, which only that host may subscribe to) and puts the host's reports
//! (`eval-reports/<tag>`) into the learner's report service, refusing a report for an actor
//! id outside the host's announced range. A request or report lost on the link is the
//! learner's to issue again (its evaluation timeout).
//!
//! What an actor host may do is fenced twice: Zenoh's access control (TLS or user/password,
//! see [`crate::link::access_control`]) lets it write only its own tag's keys, and this bridge
//! accepts from `trajectories/<tag>` only actor ids that host announced in its liveliness
//! token, never ids of the learner's local actors or of another host. Refusals are counted per
//! host in bridge.json.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use zenoh::bytes::ZBytes;
use std::collections::BTreeMap;

use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, SampleKind};
use zenoh::Wait;

use navrl::config::{check_remote_files, ConfigLoader, LinkMode, Side};
use navrl::protocol::{self, channels, EvalReportPublisher, EvalRequestSubscriber};

use crate::link::{self, check_endpoints, key, Announcement, LinkError, Role, Security};
use crate::local::{LearnerPorts, LocalError};
use crate::stats::Stats;

/// Weights are sent again after this long without a new version, in case a host missed them.
const RESEND_IDLE: Duration = Duration::from_secs(5);

/// Puts weights from a thread of its own. Puts block while a host's link is congested (Zenoh
/// closes a link blocked for 5 s); meanwhile trajectories from the other hosts keep flowing,
/// and only the newest weights waiting are sent once the put returns.
struct WeightsSender {
    tx: Option<std::sync::mpsc::Sender<ZBytes>>,
    thread: Option<std::thread::JoinHandle<Result<(), LinkError>>>,
}

impl WeightsSender {
    fn start(publisher: zenoh::pubsub::Publisher<'static>) -> WeightsSender {
        let (tx, rx) = std::sync::mpsc::channel::<ZBytes>();
        let thread = std::thread::spawn(move || {
            while let Ok(mut w) = rx.recv() {
                while let Ok(newer) = rx.try_recv() {
                    w = newer;
                }
                // A link in trouble is Zenoh's to repair; the next version (or the resend when a
                // host rejoins) makes up for this one.
                if let Err(e) = publisher.put(w).wait() {
                    tracing::warn!("{}", LinkError::Io { op: "put", key: publisher.key_expr().to_string(), reason: e.to_string() });
                }
            }
            Ok(())
        });
        WeightsSender { tx: Some(tx), thread: Some(thread) }
    }

    /// Queues weights; fails if the sending thread stopped on an error (which it returns).
    fn send(&mut self, w: ZBytes) -> Result<(), LinkError> {
        if self.tx.as_ref().is_some_and(|tx| tx.send(w).is_ok()) {
            return Ok(());
        }
        self.tx = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => Err(e),
            _ => Err(LinkError::Io { op: "put", key: "weights".into(), reason: "the sending thread stopped".into() }),
        }
    }

    fn stop(mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

pub struct LearnerArgs {
    pub run_id: String,
    pub config: PathBuf,
    pub listen: Vec<String>,
    pub stats: Option<PathBuf>,
}

fn declare_err<'a>(what: &'static str, key: &'a str) -> impl FnOnce(zenoh::Error) -> LinkError + 'a {
    move |e| LinkError::Declare { what, key: key.to_owned(), reason: e.to_string() }
}

/// The actor hosts' announcements, and the ids no host may claim (the learner's own actors).
struct Hosts {
    local_actors: u32,
    by_tag: BTreeMap<String, Announcement>,
}

impl Hosts {
    /// Takes a host's token (put: joined, delete: left) into account.
    fn update(&mut self, s: &zenoh::sample::Sample, stats: &mut Stats, resend: &mut bool) {
        let k = s.key_expr().as_str();
        let Some(a) = Announcement::parse(k) else {
            stats.refused_announcements += 1;
            tracing::error!(key = k, "refused an actor host's announcement: expected navrl/<id>/actors/<tag>/<first id>/<count>");
            return;
        };
        match s.kind() {
            SampleKind::Put => {
                let clash = if a.overlaps(0, self.local_actors) {
                    Some(format!("the learner's local actors 0..{}", self.local_actors))
                } else {
                    self.by_tag.values().find(|o| o.tag != a.tag && o.overlaps(a.first, a.count)).map(|o| format!("host {} ({}..{})", o.tag, o.first, o.first + o.count))
                };
                if let Some(clash) = clash {
                    stats.refused_announcements += 1;
                    tracing::error!(host = a.tag, "refused actor host {}: its actor ids {}..{} overlap {clash}; give each host its own --actor-id-offset", a.tag, a.first, a.first + a.count);
                    return;
                }
                stats.hosts_joined += 1;
                stats.hosts.insert(a.tag.clone(), (a.first, a.count));
                tracing::info!(host = a.tag, actors = ?(a.first..a.first + a.count), "actor host joined");
                self.by_tag.insert(a.tag.clone(), a);
                *resend = true;
            }
            SampleKind::Delete => {
                if self.by_tag.get(&a.tag) == Some(&a) {
                    self.by_tag.remove(&a.tag);
                    stats.hosts.remove(&a.tag);
                    stats.hosts_left += 1;
                    tracing::warn!(host = a.tag, "actor host left (training goes on with the others)");
                }
            }
        }
    }
}

/// A subscriber to `key` whose samples wait in a bounded queue: when the learner's host falls
/// behind, Zenoh's reliable TCP flow control slows the actor hosts' bridges, whose own iceoryx2
/// inboxes then overwrite the oldest. (A channel of our own rather than Zenoh's FifoChannel:
/// dropping its receiver at shutdown releases a callback blocked on a full queue quietly, so
/// the session can close.)
fn queued_subscriber(session: &zenoh::Session, key: &str) -> Result<(zenoh::pubsub::Subscriber<()>, std::sync::mpsc::Receiver<zenoh::sample::Sample>), LinkError> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<zenoh::sample::Sample>(16);
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |s| {
            let _ = tx.send(s);
        })
        .wait()
        .map_err(declare_err("subscriber", key))?;
    Ok((subscriber, rx))
}

/// Relays the learner's requests for actor hosts' actors to their hosts, and the hosts'
/// reports to the learner. Failures on the link are logged and left to the learner's timeout.
#[allow(clippy::too_many_arguments)]
fn relay_evaluations(
    session: &zenoh::Session,
    run_id: &str,
    hosts: &Hosts,
    requests: &mut EvalRequestSubscriber,
    relayed: &mut EvalReportPublisher,
    reports: &std::sync::mpsc::Receiver<zenoh::sample::Sample>,
    max_episodes: usize,
    stats: &mut Stats,
) {
    loop {
        let r = match requests.next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => {
                tracing::warn!("{e}");
                continue;
            }
        };
        // Requests for the learner's own actors are theirs to take.
        if r.spec.actor_id < hosts.local_actors {
            continue;
        }
        let host = hosts.by_tag.values().find(|h| h.holds(r.spec.actor_id));
        let Some(host) = host.filter(|h| h.evaluates) else {
            // No host of this id runs evaluations (it left, or its actors are not real ones).
            let declined = navrl::protocol::EvalReportHeader::declined(r.spec.request_id, r.spec.actor_id);
            if let Err(e) = relayed.relay(&declined, &[]) {
                tracing::warn!("{e}");
            }
            continue;
        };
        let msg = crate::wire::encode_eval_request(r.header(), r.weights());
        let k = key(run_id, &format!("eval-requests/{}", host.tag));
        stats.eval_requests += 1;
        tracing::debug!(actor = r.spec.actor_id, request = r.spec.request_id, host = host.tag, "evaluation request relayed");
        // A request is megabytes of weights: a thread of its own, so that a congested link
        // never holds up the trajectories.
        let session = session.clone();
        std::thread::spawn(move || {
            if let Err(e) = session.put(&k, msg).congestion_control(CongestionControl::Block).wait() {
                tracing::warn!("{}", LinkError::Io { op: "put", key: k, reason: e.to_string() });
            }
        });
    }
    while let Ok(s) = reports.try_recv() {
        let tag = s.key_expr().as_str().rsplit('/').next().unwrap_or_default().to_owned();
        let msg = s.payload().to_bytes();
        let checked = crate::wire::decode_eval_report(&msg, max_episodes).map_err(|e| e.to_string()).and_then(|(h, records)| match hosts.by_tag.get(&tag) {
            Some(host) if host.holds(h.actor_id) => Ok((h, records)),
            Some(host) => Err(format!("actor id {} is outside the host's {}..{}", h.actor_id, host.first, host.first + host.count)),
            None => Err("the host announced no actor ids".into()),
        });
        match checked {
            Ok((h, records)) => match relayed.relay(&h, &records) {
                Ok(_) => stats.eval_reports += 1,
                Err(e) => tracing::warn!("{e}"),
            },
            Err(why) => {
                stats.refused_eval_reports += 1;
                tracing::error!(host = tag, "refused an evaluation report from an actor host: {why}");
            }
        }
    }
}

pub fn run(a: &LearnerArgs) -> Result<()> {
    let stop = navrl::process::stop_flag().context("installing signal handlers")?;
    // The learner asks the kernel for SIGUSR2 when it dies: then the run is not over.
    let learner_died = navrl::process::parent_died_flag(&stop).context("installing signal handlers")?;
    let learner_pid = std::os::unix::process::parent_id();
    let text = std::fs::read_to_string(&a.config).with_context(|| format!("--config {}: cannot read the run's config", a.config.display()))?;
    check_endpoints("--listen", &a.listen)?;
    let mut loader = ConfigLoader::new();
    loader.text(&text, &a.config.display().to_string())?;
    if !a.listen.is_empty() {
        loader.set(&format!("remote.listen={}", serde_json::to_string(&a.listen)?))?;
    }
    let cfg = loader.finish()?;
    let listen = cfg.remote.listen.clone();
    if listen.is_empty() {
        return Err(LinkError::NoEndpoint { flag: "--listen", key: "remote.listen" }.into());
    }
    let secrets = check_remote_files(&cfg.remote, Side::Listen)?;
    let security = Security::of(&cfg.remote, true, "", None);
    // The hosts access control lets in: remote.actor_hosts, else (user/password) every user.
    let allowed = if cfg.remote.actor_hosts.is_empty() && cfg.remote.mode() == LinkMode::Password { secrets.users } else { cfg.remote.actor_hosts.clone() };
    security.warn_if_insecure(&listen);
    let weights_len = crate::weights_len(&cfg);

    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let iox = channels::domain(&a.run_id)?;
    let node = protocol::create_node("navrl-bridge", &iox)?;
    // The learner passed the run's secret: the services' names carry it.
    let scope = protocol::secret::scope(&a.run_id, &protocol::secret::secret_from_env()?);
    let ports = LearnerPorts::new(&node, &channels::trajectory_channel(&cfg, &scope), &channels::weights_channel(&cfg, &scope, weights_len))?;

    let eval_ch = channels::eval_channel(&cfg, &scope, weights_len);
    let mut evals = if cfg.distributed.eval_on_actors {
        // The report publisher's own actor id is never used: relayed reports keep theirs.
        Some((EvalRequestSubscriber::every_actor(&node, &eval_ch)?, EvalReportPublisher::new(&node, &eval_ch, u32::MAX)?))
    } else {
        None
    };

    let session = link::open(Role::Listen { endpoints: &listen, run_id: &a.run_id, hosts: &allowed }, &security)?;
    let (kt, kw, kc, kl, ke, ka) = (
        key(&a.run_id, "trajectories/*"),
        key(&a.run_id, "weights"),
        key(&a.run_id, "config"),
        key(&a.run_id, "learner"),
        key(&a.run_id, "end"),
        key(&a.run_id, "actors/**"),
    );
    let kr = key(&a.run_id, "eval-reports/*");
    let (reports, report_rx) = queued_subscriber(&session, &kr)?;
    let (trajectories, traj_rx) = queued_subscriber(&session, &kt)?;
    let mut weights = WeightsSender::start(session.declare_publisher(kw.clone()).congestion_control(CongestionControl::Block).wait().map_err(declare_err("publisher", &kw))?);
    let config = session.declare_queryable(&kc).wait().map_err(declare_err("queryable", &kc))?;
    let host_tokens = session.liveliness().declare_subscriber(&ka).history(true).wait().map_err(declare_err("liveliness subscriber", &ka))?;
    // Only this host writes weights and the end: anything arriving there from a remote host
    // got past access control (or there is none), and is counted, never passed on.
    let foreign = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut guards = Vec::new();
    for k in [&kw, &ke] {
        let count = foreign.clone();
        let callback = move |_| {
            count.fetch_add(1, Ordering::Relaxed);
        };
        guards.push(session.declare_subscriber(k.as_str()).allowed_origin(Locality::Remote).callback(callback).wait().map_err(declare_err("subscriber", k))?);
    }
    let _token = session.liveliness().declare_token(&kl).wait().map_err(declare_err("liveliness token", &kl))?;
    tracing::info!(run = a.run_id, listen = ?listen, "bridge listening for actor hosts");

    let mut stats = Stats::new("learner", &a.run_id, a.stats.clone());
    let mut hosts = Hosts { local_actors: cfg.distributed.actors, by_tag: BTreeMap::new() };
    let mut last_weights: Option<(u64, ZBytes)> = None;
    let mut last_put = Instant::now();
    let mut resend = false;
    let mut last_write = Instant::now();
    let mut refused_logged = 0u64;
    while !stop.load(Ordering::Relaxed) {
        while let Ok(Some(q)) = config.try_recv() {
            if let Err(e) = q.reply(&kc, text.as_str()).wait() {
                tracing::warn!("cannot answer a config query: {e}");
            }
        }
        while let Ok(Some(s)) = host_tokens.try_recv() {
            hosts.update(&s, &mut stats, &mut resend);
        }
        if let Some((version, bytes)) = ports.newest_weights()? {
            let len = bytes.len();
            let z = ZBytes::from(bytes);
            weights.send(z.clone())?;
            stats.weights(version, len);
            last_weights = Some((version, z));
            last_put = Instant::now();
            resend = false;
        } else if resend || last_put.elapsed() > RESEND_IDLE {
            if let Some((version, z)) = &last_weights {
                weights.send(z.clone())?;
                stats.weights(*version, z.len());
            }
            last_put = Instant::now();
            resend = false;
        }
        let mut next = traj_rx.recv_timeout(Duration::from_millis(5)).ok();
        // A bounded batch, so that weights and signals are looked at even under a flood.
        let mut batch = 0;
        while let Some(s) = next {
            batch += 1;
            let tag = s.key_expr().as_str().rsplit('/').next().unwrap_or_default().to_owned();
            let msg = s.payload().to_bytes();
            if !hosts.by_tag.contains_key(&tag) {
                // Its token may still be on the way: it is declared before any trajectory.
                while let Ok(Some(s)) = host_tokens.try_recv() {
                    hosts.update(&s, &mut stats, &mut resend);
                }
            }
            let refused = match (ports.check_trajectory(&msg), hosts.by_tag.get(&tag)) {
                (Err(e), _) => Some((stats.refuse(&tag, |r| &mut r.malformed), e.to_string())),
                (Ok(_), None) => Some((stats.refuse(&tag, |r| &mut r.unannounced), "the host announced no actor ids (no liveliness token)".to_string())),
                (Ok(h), Some(a)) if !a.holds(h.actor_id) => {
                    Some((stats.refuse(&tag, |r| &mut r.outside_range), format!("actor id {} is outside the host's {}..{}", h.actor_id, a.first, a.first + a.count)))
                }
                (Ok(_), Some(_)) => match ports.publish_trajectory(&msg) {
                    Ok(h) => {
                        stats.trajectory(h.actor_id, h.policy_version, msg.len());
                        None
                    }
                    Err(LocalError::Wire(e)) => Some((stats.refuse(&tag, |r| &mut r.malformed), e.to_string())),
                    Err(e) => return Err(e.into()),
                },
            };
            if let Some((count, why)) = refused {
                // One line per power of two: a misconfigured host must not flood the log.
                if count.is_power_of_two() && count > refused_logged {
                    refused_logged = count;
                    tracing::error!(count, host = tag, "refused a trajectory from an actor host: {why}");
                }
            }
            next = if batch < 32 { traj_rx.try_recv().ok() } else { None };
        }
        if let Some((requests, relayed)) = evals.as_mut() {
            relay_evaluations(&session, &a.run_id, &hosts, requests, relayed, &report_rx, eval_ch.max_episodes, &mut stats);
        }
        if last_write.elapsed() > Duration::from_secs(1) {
            stats.foreign_writes = foreign.load(Ordering::Relaxed);
            stats.write();
            last_write = Instant::now();
        }
    }
    // No more trajectories: this unblocks Zenoh's receiving side if the queue was full.
    drop((traj_rx, report_rx));
    // The learner stops its bridge only when the run is over: tell the actor hosts. A learner
    // that died (SIGKILL) did not end the run: the hosts keep their actors and wait for it to
    // come back with --resume, as they would across a broken link.
    if learner_died.load(Ordering::Relaxed) || std::os::unix::process::parent_id() != learner_pid {
        tracing::warn!("the learner died: the actor hosts are not told the run ended, they wait for it to resume");
    } else if let Err(e) = session.put(&ke, "end").congestion_control(CongestionControl::Block).wait() {
        tracing::warn!("cannot tell the actor hosts that the run ended: {e}");
    }
    // Give the message a moment to leave before the session closes.
    std::thread::sleep(Duration::from_millis(200));
    stats.foreign_writes = foreign.load(Ordering::Relaxed);
    stats.write();
    tracing::info!(trajectories = stats.trajectories, weights = stats.weights, "bridge stopped");
    // Close first: it undeclares everything, so no sample arrives for a dropped channel.
    let _ = session.close().wait();
    drop((trajectories, reports, config, host_tokens, guards, _token, evals));
    weights.stop();
    drop((ports, node));
    Ok(())
}
