//! The bridge's ports on its host's iceoryx2 services, opened through the same functions and
//! channel values as the learner and the actors (`navrl::protocol`), so settings always match.
//!
//! On the learner's host the bridge is one more participant: a trajectory publisher (one of
//! `distributed.max_actors` slots) with a notifier, and a weights subscriber. On an actor host
//! it stands in for the learner: the trajectory subscriber with the listener, and the weights
//! publisher. It uses raw iceoryx2 ports rather than `navrl::protocol`'s typed ones because it
//! moves bytes: it never reads a trajectory, only copies its header and valid parts.

use core::mem::MaybeUninit;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{ipc, BackpressureStrategy, PortFactory};

use navrl::protocol::{
    broadcast_publisher, trajectory_ready_service, trajectory_service, weights_service, IpcNode, OpenError, TrajectoryChannel,
    TrajectoryHeader, TrajectoryShape, WeightsChannel, WeightsHeader,
};

use crate::wire::{self, WireError};

/// Failures of the local (shared-memory) side.
#[derive(Debug, thiserror::Error)]
pub enum LocalError {
    /// Opening a service or creating a port failed.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Creating a port on an opened service failed.
    #[error("{service}: cannot create the bridge's {port}: {reason}")]
    Port { service: String, port: &'static str, reason: String },
    /// A loan, send, receive or notification failed.
    #[error("{service}: {op} failed: {reason}")]
    Io { service: String, op: &'static str, reason: String },
    /// A message from the link was refused.
    #[error(transparent)]
    Wire(#[from] WireError),
}

fn io(service: &str, op: &'static str, e: impl core::fmt::Debug) -> LocalError {
    LocalError::Io { service: service.to_owned(), op, reason: format!("{e:?}") }
}

/// Views a loan's payload as bytes.
fn init_bytes<T>(payload: &mut [MaybeUninit<T>]) -> &mut [u8] {
    // SAFETY: shared memory from the OS is zero-filled on first touch and only ever rewritten
    // with whole values, so its bytes are initialised; any byte is a valid u8, and the caller
    // overwrites every byte that will be read (see `wire::expand_trajectory`).
    unsafe { core::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<u8>(), size_of_val(payload)) }
}

/// The learner host's side: remote trajectories in, local weights out.
pub struct LearnerPorts {
    trajectories: Publisher<ipc::Service, [u8], TrajectoryHeader>,
    ready: Notifier<ipc::Service>,
    weights: Subscriber<ipc::Service, [f32], WeightsHeader>,
    shape: TrajectoryShape,
    payload_len: usize,
    name: String,
}

impl LearnerPorts {
    pub fn new(node: &IpcNode, tch: &TrajectoryChannel, wch: &WeightsChannel) -> Result<Self, LocalError> {
        let service = trajectory_service(node, tch)?;
        let name = service.name().to_string();
        let payload_len = tch.shape.payload_len().unwrap_or_default();
        let trajectories = service
            .publisher_builder()
            .initial_max_slice_len(payload_len)
            .max_loaned_samples(1)
            // Like an actor: never block on a slow or dead learner (its inbox overwrites).
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| LocalError::Port { service: name.clone(), port: "trajectory publisher", reason: format!("{e:?} (distributed.max_actors too small?)") })?;
        let ready_service = trajectory_ready_service(node, tch)?;
        let ready = ready_service
            .notifier_builder()
            .create()
            .map_err(|e| LocalError::Port { service: ready_service.name().to_string(), port: "notifier", reason: format!("{e:?}") })?;
        let ws = weights_service(node, wch)?;
        let weights = ws
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| LocalError::Port { service: ws.name().to_string(), port: "weights subscriber", reason: format!("{e:?}") })?;
        Ok(LearnerPorts { trajectories, ready, weights, shape: tch.shape, payload_len, name })
    }

    /// Checks a trajectory from the link (layout, shape, length) without publishing it.
    pub fn check_trajectory(&self, msg: &[u8]) -> Result<TrajectoryHeader, WireError> {
        wire::decode_trajectory_header(msg, &self.shape)
    }

    /// Puts a trajectory from the link into the learner's inbox and wakes the learner.
    /// Returns the header it carried.
    pub fn publish_trajectory(&self, msg: &[u8]) -> Result<TrajectoryHeader, LocalError> {
        let h = wire::decode_trajectory_header(msg, &self.shape)?;
        let mut sample = self.trajectories.loan_slice_uninit(self.payload_len).map_err(|e| io(&self.name, "loan", e))?;
        *sample.user_header_mut() = h;
        wire::expand_trajectory(msg, &h, &self.shape, init_bytes(sample.payload_mut()));
        // SAFETY: see `init_bytes`.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| io(&self.name, "send", e))?;
        self.ready.notify().map_err(|e| io(&self.name, "notify", e))?;
        Ok(h)
    }

    /// The newest weights published since the last call, encoded for the link.
    pub fn newest_weights(&self) -> Result<Option<(u64, Vec<u8>)>, LocalError> {
        let mut newest = None;
        while let Some(s) = self.weights.receive().map_err(|e| io(&self.name, "receive weights", e))? {
            newest = Some(s);
        }
        Ok(newest.map(|s| (s.user_header().version, wire::encode_weights(s.user_header(), s.payload()))))
    }
}

/// The actor host's side: local trajectories out, remote weights in.
pub struct ActorHostPorts {
    trajectories: Subscriber<ipc::Service, [u8], TrajectoryHeader>,
    ready: Listener<ipc::Service>,
    weights: Publisher<ipc::Service, [f32], WeightsHeader>,
    shape: TrajectoryShape,
    len: usize,
    name: String,
}

impl ActorHostPorts {
    pub fn new(node: &IpcNode, tch: &TrajectoryChannel, wch: &WeightsChannel) -> Result<Self, LocalError> {
        let service = trajectory_service(node, tch)?;
        let name = service.name().to_string();
        let trajectories = service
            .subscriber_builder()
            .buffer_size(tch.inbox)
            .create()
            .map_err(|e| LocalError::Port { service: name.clone(), port: "trajectory subscriber", reason: format!("{e:?}") })?;
        let ready_service = trajectory_ready_service(node, tch)?;
        let ready = ready_service
            .listener_builder()
            .create()
            .map_err(|e| LocalError::Port { service: ready_service.name().to_string(), port: "listener", reason: format!("{e:?}") })?;
        let weights = broadcast_publisher(&weights_service(node, wch)?, wch.len)?;
        Ok(ActorHostPorts { trajectories, ready, weights, shape: tch.shape, len: wch.len, name })
    }

    /// Waits up to `timeout` for the actors' wake-up; true when trajectories may be waiting.
    pub fn wait(&self, timeout: Duration) -> Result<bool, LocalError> {
        if self.trajectories.has_samples().map_err(|e| io(&self.name, "connect", e))? {
            return Ok(true);
        }
        match self.ready.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            // A signal: the caller's stop flag decides.
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(io(&self.name, "wait", e)),
        }
    }

    /// The oldest waiting trajectory, encoded for the link, with its header.
    pub fn next_trajectory(&self) -> Result<Option<(TrajectoryHeader, Vec<u8>)>, LocalError> {
        let Some(s) = self.trajectories.receive().map_err(|e| io(&self.name, "receive", e))? else { return Ok(None) };
        let h = *s.user_header();
        Ok(Some((h, wire::encode_trajectory(&h, s.payload(), &self.shape)?)))
    }

    /// Publishes weights from the link to the local actors (history 1: late joiners get them).
    pub fn publish_weights(&self, msg: &[u8]) -> Result<u64, LocalError> {
        let (mut h, body) = wire::decode_weights(msg)?;
        // Another host's CLOCK_MONOTONIC means nothing here: the age actors measure starts at
        // this republication.
        h.published_at_ns = navrl::protocol::monotonic_ns();
        if h.len as usize != self.len {
            return Err(LocalError::Io { service: self.name.clone(), op: "publish weights", reason: format!("{} parameters, this run's model has {}", h.len, self.len) });
        }
        let mut sample = self.weights.loan_slice_uninit(self.len).map_err(|e| io(&self.name, "loan weights", e))?;
        *sample.user_header_mut() = h;
        init_bytes(sample.payload_mut()).copy_from_slice(body);
        // SAFETY: every byte of the payload was just written.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| io(&self.name, "send weights", e))?;
        Ok(h.version)
    }

    /// Hands the newest weights to actors that joined since (an idle publisher must).
    pub fn update_connections(&self) -> Result<(), LocalError> {
        self.weights.update_connections().map_err(|e| io(&self.name, "update connections", e))
    }
}
