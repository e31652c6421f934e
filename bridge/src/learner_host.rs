//! `navrl-bridge learner`: runs next to the learner (which starts it when `remote.listen` is
//! set) and joins the learner's own iceoryx2 domain as one more participant. Trajectories from
//! actor hosts go into the learner's inbox exactly as a local actor's would; every new weights
//! version the learner publishes goes out to the actor hosts. It also serves the run's
//! config.toml, so that an actor host needs only the endpoint.
//!
//! Nothing here waits on an actor host: with none connected the bridge idles and the learner
//! trains on its local actors; a host that (re)joins is sent the newest weights at once.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use zenoh::bytes::ZBytes;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Wait;

use navrl::config::ConfigLoader;
use navrl::protocol::{self, channels};

use crate::link::{self, check_endpoints, key, LinkError, Role};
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

pub fn run(a: &LearnerArgs) -> Result<()> {
    let stop = navrl::process::stop_flag().context("installing signal handlers")?;
    let text = std::fs::read_to_string(&a.config).with_context(|| format!("--config {}: cannot read the run's config", a.config.display()))?;
    let cfg = ConfigLoader::new().text(&text, &a.config.display().to_string())?.finish()?;
    let listen = if a.listen.is_empty() { cfg.remote.listen.clone() } else { a.listen.clone() };
    if listen.is_empty() {
        return Err(LinkError::NoEndpoint { flag: "--listen", key: "remote.listen" }.into());
    }
    check_endpoints("--listen", &listen)?;
    let weights_len = crate::weights_len(&cfg);

    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let iox = channels::domain(&a.run_id)?;
    let node = protocol::create_node("navrl-bridge", &iox)?;
    // The learner passed the run's secret: the services' names carry it.
    let scope = protocol::secret::scope(&a.run_id, &protocol::secret::secret_from_env()?);
    let ports = LearnerPorts::new(&node, &channels::trajectory_channel(&cfg, &scope), &channels::weights_channel(&cfg, &scope, weights_len))?;

    let session = link::open(Role::Listen(&listen))?;
    let (kt, kw, kc, kl, ke, ka) = (
        key(&a.run_id, "trajectories"),
        key(&a.run_id, "weights"),
        key(&a.run_id, "config"),
        key(&a.run_id, "learner"),
        key(&a.run_id, "end"),
        key(&a.run_id, "actors/*"),
    );
    // A bounded queue: when the learner's host falls behind, Zenoh's reliable TCP flow control
    // slows the actor hosts' bridges, whose own iceoryx2 inboxes then overwrite the oldest.
    // (A channel of our own rather than Zenoh's FifoChannel: dropping its receiver at shutdown
    // releases a callback blocked on a full queue quietly, so the session can close.)
    let (traj_tx, traj_rx) = std::sync::mpsc::sync_channel::<zenoh::sample::Sample>(16);
    let trajectories = session
        .declare_subscriber(&kt)
        .callback(move |s| {
            let _ = traj_tx.send(s);
        })
        .wait()
        .map_err(declare_err("subscriber", &kt))?;
    let mut weights = WeightsSender::start(session.declare_publisher(kw.clone()).congestion_control(CongestionControl::Block).wait().map_err(declare_err("publisher", &kw))?);
    let config = session.declare_queryable(&kc).wait().map_err(declare_err("queryable", &kc))?;
    let hosts = session.liveliness().declare_subscriber(&ka).history(true).wait().map_err(declare_err("liveliness subscriber", &ka))?;
    let _token = session.liveliness().declare_token(&kl).wait().map_err(declare_err("liveliness token", &kl))?;
    tracing::info!(run = a.run_id, listen = ?listen, "bridge listening for actor hosts");

    let mut stats = Stats::new("learner", &a.run_id, a.stats.clone());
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
        while let Ok(Some(s)) = hosts.try_recv() {
            let host = s.key_expr().as_str().rsplit('/').next().unwrap_or_default().to_owned();
            match s.kind() {
                SampleKind::Put => {
                    stats.hosts_joined += 1;
                    tracing::info!(host, "actor host joined");
                    resend = true;
                }
                SampleKind::Delete => {
                    stats.hosts_left += 1;
                    tracing::warn!(host, "actor host left (training goes on with the others)");
                }
            }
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
            let msg = s.payload().to_bytes();
            match ports.publish_trajectory(&msg) {
                Ok(h) => stats.trajectory(h.actor_id, h.policy_version, msg.len()),
                Err(LocalError::Wire(e)) => {
                    stats.refused += 1;
                    // One line per power of two: a misconfigured host must not flood the log.
                    if stats.refused.is_power_of_two() && stats.refused > refused_logged {
                        refused_logged = stats.refused;
                        tracing::error!(count = stats.refused, "refused a trajectory from an actor host: {e}");
                    }
                }
                Err(e) => return Err(e.into()),
            }
            next = if batch < 32 { traj_rx.try_recv().ok() } else { None };
        }
        if last_write.elapsed() > Duration::from_secs(1) {
            stats.write();
            last_write = Instant::now();
        }
    }
    // No more trajectories: this unblocks Zenoh's receiving side if the queue was full.
    drop(traj_rx);
    // The learner stops its bridge only when the run is over: tell the actor hosts.
    if let Err(e) = session.put(&ke, "end").congestion_control(CongestionControl::Block).wait() {
        tracing::warn!("cannot tell the actor hosts that the run ended: {e}");
    }
    // Give the message a moment to leave before the session closes.
    std::thread::sleep(Duration::from_millis(200));
    stats.write();
    tracing::info!(trajectories = stats.trajectories, weights = stats.weights, "bridge stopped");
    // Close first: it undeclares everything, so no sample arrives for a dropped channel.
    let _ = session.close().wait();
    drop((trajectories, config, hosts, _token));
    weights.stop();
    drop((ports, node));
    Ok(())
}
