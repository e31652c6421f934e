//! Transport between two processes: one 20-step trajectory of 256x691 pictures through the
//! run's iceoryx2 service (loan, write in place, send, receive, read) against the same bytes
//! over a Unix domain socket and in-process memcpys; and a 64-byte round trip over both.
//!
//! A trajectory carries each view as its pooled network input (64x172 bytes at the default
//! downsample 4), which the actor makes for its own forward pass before it writes the view, so
//! the sender pools its pictures once, untimed. Two references: one memcpy of the payload's
//! bytes, and one memcpy of the trajectory's full pictures (what the actor renders, and what
//! a trajectory would carry without pooling).
//!
//! The iceoryx2 path is measured twice: with every view written and read (the path for
//! environments whose views never repeat, `distributed.held_views = 0`), and with the views
//! the learner announced it holds sent as hashes (Town 02 after its first few trajectories).
//! "Read" is what the learner's replay insert does with each view: find it in a view store by
//! its bytes (hash, then compare) or by its hash.
//!
//! The bench process receives; a child (`learner bench-peer …`, this same binary) sends. The
//! two share CLOCK_MONOTONIC, so the sender's clock readings travel with the data (in the
//! trajectory's `seq` and `policy_version` fields, which the bench has no other use for).

use std::hint::black_box;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::process::{Child, Command};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use iceoryx2::prelude::*;

use navrl::model::InputShape;
use navrl::protocol::{self, HeldViewsPublisher, TrajectoryChannel, TrajectoryPublisher, TrajectoryShape, TrajectorySubscriber, WaitOutcome};
use navrl::trajectory::{StepRecord, TrajectoryMeta, TrajectoryView, ViewRef};
use navrl::viewstore::{view_hash, ViewStore};

use super::{stats, Stats};

const STEPS: usize = 20;
/// The pictures an actor renders, and the pooling that makes a trajectory's views of them.
const PICTURE: InputShape = InputShape { height: 256, width: 691, downsample: 4 };
const SHAPE: TrajectoryShape = TrajectoryShape { max_steps: STEPS, height: 64, width: 172 };
const _: () = assert!(SHAPE.height == (PICTURE.height / PICTURE.downsample) as usize && SHAPE.width == (PICTURE.width / PICTURE.downsample) as usize);
/// Pause between the sender's trials, so every trial finds the receiver waiting.
const GAP: Duration = Duration::from_millis(15);
/// Untimed first trials of each path: they warm the pages of the shared memory and the socket.
const WARMUP: usize = 5;
/// Sequence numbers from here on mark the sender's warm-up trajectories (timed ones carry a
/// CLOCK_MONOTONIC reading, far below it).
const WARMUP_SEQ: u64 = 5_000_000_000_000_000_000;

use navrl::protocol::monotonic_ns as now_ns;

/// The pictures of one trajectory: 21 states and a goal, as an actor's renderer output.
fn source_pictures() -> Vec<u8> {
    (0..(STEPS + 2) * PICTURE.pixels()).map(|i| (i * 7 % 251) as u8).collect()
}

/// The views the sender writes: the pooled source pictures.
fn source_views() -> Vec<u8> {
    let mut out = vec![0u8; (STEPS + 2) * SHAPE.view_len()];
    for (o, p) in out.chunks_exact_mut(SHAPE.view_len()).zip(source_pictures().chunks_exact(PICTURE.pixels())) {
        navrl::model::input::pool(PICTURE, p, o);
    }
    out
}

/// What the learner's replay insert does with every view it receives: find it in the view
/// store (by pixels or by hash), taking a reference, which the bench then drops again.
/// `None` when a view named by hash is not in the store.
fn read_views(t: &impl TrajectoryView, store: &mut ViewStore) -> Option<u64> {
    let mut sum = 0u64;
    for v in (0..=t.len()).map(|i| t.state(i)).chain(std::iter::once(t.goal())) {
        let id = match v {
            ViewRef::Bytes(p) => store.intern(p),
            ViewRef::Held(h) => store.acquire(h)?,
        };
        store.release(id);
        sum += id as u64;
    }
    Some(sum)
}

/// The receiver's view store, holding (and keeping) every source view, as the learner's does
/// after the first trajectories.
fn warm_store() -> ViewStore {
    let mut store = ViewStore::new(PICTURE);
    store.set_keep(HELD);
    let src = source_views();
    for v in src.chunks(SHAPE.view_len()) {
        store.intern(v);
    }
    store.keep_new();
    store
}

/// Room in the views-held list.
const HELD: usize = 64;

fn read_bytes(bytes: &[u8], view: usize) -> u64 {
    bytes.chunks(view).fold(0, |h, c| h ^ xxhash_rust::xxh3::xxh3_64(c))
}

/// One iceoryx2 path's costs, seconds.
pub struct IoxPath {
    /// Whole cost: loan + write in place + send + receive + read.
    pub whole: Stats,
    /// From send to the receiver holding the sample.
    pub transport: Stats,
    /// Loan and write every view (or its hash) in place.
    pub fill: Stats,
    /// The receiver finding every view in its view store.
    pub read: Stats,
}

pub struct TransportResult {
    pub payload_bytes: usize,
    /// Every view's pixels written and read.
    pub iox: IoxPath,
    /// Views the learner holds sent as hashes.
    pub held: IoxPath,
    /// The same bytes over a Unix socket: first write to last byte in the receiver's buffer.
    pub uds_transport: Stats,
    /// Unix socket whole cost: write + transfer + read.
    pub uds_whole: Stats,
    pub memcpy: Stats,
    /// One memcpy of the trajectory's full pictures.
    pub memcpy_pictures: Stats,
    pub picture_bytes: usize,
    pub iox_rtt_64: Stats,
    pub uds_rtt_64: Stats,
}

fn channel(run_id: &str) -> TrajectoryChannel {
    TrajectoryChannel { run_id: run_id.into(), max_actors: 1, inbox: 4, learner_holds: 1, held_views: HELD, shape: SHAPE }
}

fn spawn_peer(args: &[&str]) -> Result<Child> {
    let me = std::env::current_exe().context("locating the learner binary")?;
    Command::new(me).arg("bench-peer").args(args).spawn().context("starting the bench peer process")
}

fn domain(run_id: &str) -> Result<iceoryx2::config::Config> {
    Ok(navrl::protocol::channels::domain(run_id)?)
}

pub fn run(trials: usize, dir: &Path) -> Result<TransportResult> {
    let run_id = format!("bench{}", std::process::id());
    let iox = domain(&run_id)?;
    let result = (|| -> Result<TransportResult> {
        let node = protocol::create_node("bench-receiver", &iox)?;
        let mut sub = TrajectorySubscriber::new(&node, &channel(&run_id))?;
        let mut held_pub = HeldViewsPublisher::new(&node, &channel(&run_id))?;
        let mut store = warm_store();
        let plain = iox_path(&mut sub, &mut store, &run_id, "trajectories", trials, &mut || Ok(()))?;
        // Announce every source view; the peer sends them as hashes from then on. Its
        // subscriber joins later: an idle publisher hands late joiners the list itself.
        held_pub.publish(store.kept())?;
        let held = iox_path(&mut sub, &mut store, &run_id, "trajectories-held", trials, &mut || Ok(held_pub.update_connections()?))?;
        drop(held_pub);
        let payload_bytes = SHAPE.payload_len().unwrap_or(0);

        // The same bytes over a Unix socket, written straight from the source views.
        let sock = dir.join(format!("bench-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&sock);
        let listener = UnixListener::bind(&sock).with_context(|| format!("binding {}", sock.display()))?;
        let mut peer = spawn_peer(&["uds", sock.to_str().unwrap_or_default(), &trials.to_string()])?;
        let (mut stream, _) = listener.accept()?;
        let total = (STEPS + 2) * SHAPE.view_len() + STEPS * std::mem::size_of::<StepRecord>();
        let mut buf = vec![0u8; total];
        let (mut uds_whole, mut uds_transport) = (Vec::new(), Vec::new());
        for i in 0..trials + WARMUP {
            let mut t0 = [0u8; 8];
            stream.read_exact(&mut t0)?;
            stream.read_exact(&mut buf)?;
            let received = now_ns();
            black_box(read_bytes(&buf[..(STEPS + 2) * SHAPE.view_len()], SHAPE.view_len()));
            let read = now_ns();
            if i >= WARMUP {
                let t0 = u64::from_ne_bytes(t0);
                uds_transport.push((received - t0) as f64 * 1e-9);
                uds_whole.push((read - t0) as f64 * 1e-9);
            }
        }
        let _ = peer.wait();
        drop(listener);
        let _ = std::fs::remove_file(&sock);

        // One memcpy of the payload's bytes, warm destination.
        let src = source_views();
        let len = payload_bytes.min(src.len());
        let mut dst = vec![0u8; len];
        let mut memcpy = Vec::new();
        for i in 0..trials + WARMUP {
            let t0 = now_ns();
            dst.copy_from_slice(&src[..len]);
            black_box(&dst);
            if i >= WARMUP {
                memcpy.push((now_ns() - t0) as f64 * 1e-9);
            }
        }
        let pictures = source_pictures();
        let mut dst = vec![0u8; pictures.len()];
        let mut memcpy_pictures = Vec::new();
        for i in 0..trials + WARMUP {
            let t0 = now_ns();
            dst.copy_from_slice(&pictures);
            black_box(&dst);
            if i >= WARMUP {
                memcpy_pictures.push((now_ns() - t0) as f64 * 1e-9);
            }
        }

        let (iox_rtt, uds_rtt) = round_trips(&node, &run_id, dir, trials * 20)?;
        Ok(TransportResult {
            payload_bytes,
            iox: plain,
            held,
            uds_transport: stats(&uds_transport),
            uds_whole: stats(&uds_whole),
            memcpy: stats(&memcpy),
            memcpy_pictures: stats(&memcpy_pictures),
            picture_bytes: pictures.len(),
            iox_rtt_64: stats(&iox_rtt),
            uds_rtt_64: stats(&uds_rtt),
        })
    })();
    let _ = protocol::cleanup_stale(&iox);
    let _ = navrl::protocol::channels::remove_domain(&run_id);
    result
}

/// Receives `trials` timed trajectories from a peer sending `what` and splits their costs.
/// `idle` runs while the receiver waits.
fn iox_path(
    sub: &mut TrajectorySubscriber,
    store: &mut ViewStore,
    run_id: &str,
    what: &str,
    trials: usize,
    idle: &mut dyn FnMut() -> Result<()>,
) -> Result<IoxPath> {
    let mut peer = spawn_peer(&[what, run_id, &trials.to_string()])?;
    let (mut whole, mut transport, mut fill, mut read_t) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut last = std::time::Instant::now();
    while whole.len() < trials {
        let waiting = std::time::Instant::now();
        while sub.wait(Duration::from_millis(20))? != WaitOutcome::Ready {
            idle()?;
            if waiting.elapsed() > Duration::from_secs(10) {
                bail!("the bench peer ({what}) sent no trajectory within 10 s");
            }
        }
        while let Some(t) = sub.receive()? {
            let received = now_ns();
            let found = black_box(read_views(&t, store));
            let read = now_ns();
            anyhow::ensure!(found.is_some(), "the peer ({what}) named a view the receiver does not hold");
            let m = t.meta();
            if m.seq >= WARMUP_SEQ {
                continue;
            }
            whole.push((read - m.seq) as f64 * 1e-9);
            transport.push((received - m.policy_version) as f64 * 1e-9);
            fill.push((m.policy_version - m.seq) as f64 * 1e-9);
            read_t.push((read - received) as f64 * 1e-9);
            last = std::time::Instant::now();
        }
        if last.elapsed() > Duration::from_secs(10) {
            bail!("bench peer ({what}) stalled");
        }
    }
    let _ = peer.wait();
    Ok(IoxPath { whole: stats(&whole), transport: stats(&transport), fill: stats(&fill), read: stats(&read_t) })
}

type Ping = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8; 64], ()>;

fn ping_service(node: &protocol::IpcNode, run_id: &str, which: &str) -> Result<Ping> {
    let name = ServiceName::new(&format!("navrl/{run_id}/bench-{which}")).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    node.service_builder(&name).publish_subscribe::<[u8; 64]>().open_or_create().map_err(|e| anyhow::anyhow!("opening {which}: {e:?}"))
}

/// Median-friendly samples of 64-byte round trips, iceoryx2 (busy polling on both sides, as a
/// latency-bound caller would) and Unix socket (blocking reads).
fn round_trips(node: &protocol::IpcNode, run_id: &str, dir: &Path, n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let ping = ping_service(node, run_id, "ping")?;
    let pong = ping_service(node, run_id, "pong")?;
    let publisher = ping.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let subscriber = pong.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut peer = spawn_peer(&["ping", run_id, &n.to_string()])?;
    // Wait until the echo side is connected.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while ping.dynamic_config().number_of_subscribers() == 0 || pong.dynamic_config().number_of_publishers() == 0 {
        anyhow::ensure!(std::time::Instant::now() < deadline, "the ping peer did not connect");
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut iox = Vec::with_capacity(n);
    for i in 0..n + 100 {
        let t0 = now_ns();
        publisher.send_copy([i as u8; 64]).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        loop {
            if let Some(s) = subscriber.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                black_box(s.payload()[0]);
                break;
            }
            std::hint::spin_loop();
        }
        if i >= 100 {
            iox.push((now_ns() - t0) as f64 * 1e-9);
        }
    }
    let _ = peer.wait();

    let sock = dir.join(format!("bench-rtt-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock)?;
    let mut peer = spawn_peer(&["uds-ping", sock.to_str().unwrap_or_default(), &n.to_string()])?;
    let (mut s, _) = listener.accept()?;
    let mut uds = Vec::with_capacity(n);
    let mut b = [0u8; 64];
    for i in 0..n + 100 {
        let t0 = now_ns();
        s.write_all(&[i as u8; 64])?;
        s.read_exact(&mut b)?;
        if i >= 100 {
            uds.push((now_ns() - t0) as f64 * 1e-9);
        }
    }
    let _ = peer.wait();
    let _ = std::fs::remove_file(&sock);
    Ok((iox, uds))
}

/// The sending side, run as `learner bench-peer WHAT ADDRESS TRIALS`.
pub fn peer(what: &str, address: &str, trials: usize) -> Result<()> {
    let src = source_views();
    let n = SHAPE.view_len();
    let view = |i: usize| &src[i * n..(i + 1) * n];
    let record = StepRecord { mu: [0.2, 0.3, 0.5], reward: -0.01, action: 1, terminated: 0, _pad: [0; 2] };
    match what {
        "trajectories" | "trajectories-held" => {
            let iox = domain(address)?;
            let node = protocol::create_node("bench-sender", &iox)?;
            let publisher = TrajectoryPublisher::new(&node, &channel(address), 0, 1)?;
            let deadline = std::time::Instant::now() + Duration::from_secs(10);
            while !publisher.learner_connected() {
                anyhow::ensure!(std::time::Instant::now() < deadline, "no receiver");
                std::thread::sleep(Duration::from_millis(1));
            }
            // The actor knows each view's hash (computed once per map node); the plain path
            // sends none, so every view goes in full.
            let hashes: Vec<Option<u64>> = (0..STEPS + 2).map(|i| (what == "trajectories-held").then(|| view_hash(view(i)))).collect();
            if what == "trajectories-held" {
                // A loan takes in the newest views-held list.
                loop {
                    drop(publisher.loan()?);
                    if publisher.held_views() >= STEPS + 2 {
                        break;
                    }
                    anyhow::ensure!(std::time::Instant::now() < deadline, "the views-held list did not arrive");
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
            for i in 0..trials + WARMUP {
                std::thread::sleep(GAP);
                let t0 = now_ns();
                let mut t = publisher.loan()?;
                t.set_goal_view(view(STEPS + 1), hashes[STEPS + 1])?;
                t.push_state_view(view(0), hashes[0])?;
                for s in 0..STEPS {
                    t.push_step(record)?;
                    t.push_state_view(view(s + 1), hashes[s + 1])?;
                }
                // Warm-up trials are marked by a seq the receiver skips.
                let seq = if i < WARMUP { WARMUP_SEQ + i as u64 } else { t0 };
                let sent = now_ns();
                t.send(TrajectoryMeta { actor_id: 0, seq, policy_version: sent, ..Default::default() })?;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        "uds" => {
            let mut s = UnixStream::connect(address).with_context(|| format!("connecting to {address}"))?;
            let records: Vec<u8> = (0..STEPS).flat_map(|_| bytes_of(&record).to_vec()).collect();
            for _ in 0..trials + WARMUP {
                std::thread::sleep(GAP);
                let t0 = now_ns();
                s.write_all(&t0.to_ne_bytes())?;
                // Straight from the source views: no intermediate buffer, as with the loan.
                s.write_all(view(STEPS + 1))?;
                for i in 0..=STEPS {
                    s.write_all(view(i))?;
                }
                s.write_all(&records)?;
            }
        }
        "ping" => {
            let iox = domain(address)?;
            let node = protocol::create_node("bench-echo", &iox)?;
            let ping = ping_service(&node, address, "ping")?;
            let pong = ping_service(&node, address, "pong")?;
            let subscriber = ping.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let publisher = pong.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let mut echoed = 0;
            let deadline = std::time::Instant::now() + Duration::from_secs(60);
            while echoed < trials + 100 && std::time::Instant::now() < deadline {
                if let Some(s) = subscriber.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                    publisher.send_copy(*s.payload()).map_err(|e| anyhow::anyhow!("{e:?}"))?;
                    echoed += 1;
                } else {
                    std::hint::spin_loop();
                }
            }
        }
        "uds-ping" => {
            let mut s = UnixStream::connect(address)?;
            let mut b = [0u8; 64];
            for _ in 0..trials + 100 {
                s.read_exact(&mut b)?;
                s.write_all(&b)?;
            }
        }
        other => bail!("bench-peer: unknown WHAT '{other}'"),
    }
    Ok(())
}

fn bytes_of(r: &StepRecord) -> &[u8] {
    // SAFETY: StepRecord is repr(C) plain data without padding bytes left uninitialised (its
    // padding is an explicit field).
    unsafe { std::slice::from_raw_parts(r as *const StepRecord as *const u8, std::mem::size_of::<StepRecord>()) }
}
