//! The learner's ports: a trajectory subscriber that blocks on the "ready" event until data
//! arrives, handing out trajectories that are read in place from shared memory, the weights
//! publisher, and the publisher of the views-held list.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{ipc, PortFactory};
use iceoryx2::sample::Sample;

use super::error::{LayoutError, OpenError, ReceiveError, SendError};
use super::messages::{
    Share,
    check_eval_report_layout, check_layout, EvalEpisode, EvalReportHeader, EvalRequestHeader, EvalSpec, HeldViewsHeader, TrajectoryHeader, TrajectoryShape, ViewSlot, WeightsHeader, PAYLOAD_ALIGN, VIEW_HASHED, VIEW_PIXELS,
};
use super::validate::{check_content, ActorIds, ContentLimits, Refusal, Refused, SequenceCheck};
use super::services::{
    eval_report_service, eval_request_service, EvalChannel, broadcast_publisher, held_views_service, trajectory_ready_service, trajectory_service, weights_ready_service, weights_service, IpcNode, TrajectoryChannel,
    WeightsChannel,
};
use crate::trajectory::{StepRecord, TrajectoryMeta, TrajectoryView, ViewRef};

/// Why [`TrajectorySubscriber::wait`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitOutcome {
    /// At least one trajectory is waiting to be received.
    Ready,
    /// The timeout passed without a trajectory.
    TimedOut,
    /// A signal interrupted the wait (the application's SIGINT/SIGTERM handler ran).
    Interrupted,
}

/// What a learner checks beyond the layout (see `validate.rs`): the run's limits and actor ids.
#[derive(Clone, Debug, PartialEq)]
pub struct ContentChecks {
    pub limits: ContentLimits,
    pub actors: ActorIds,
}

/// Receives all actors' trajectories.
pub struct TrajectorySubscriber {
    subscriber: Subscriber<ipc::Service, [u8], TrajectoryHeader>,
    listener: Listener<ipc::Service>,
    name: String,
    shape: TrajectoryShape,
    seq: SequenceCheck,
    checks: Option<ContentChecks>,
}

impl TrajectorySubscriber {
    pub fn new(node: &IpcNode, channel: &TrajectoryChannel) -> Result<Self, OpenError> {
        let service = trajectory_service(node, channel)?;
        let name = service.name().to_string();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(channel.inbox)
            .create()
            .map_err(|source| OpenError::Subscriber { service: name.clone(), source })?;
        let ready = trajectory_ready_service(node, channel)?;
        let listener = ready
            .listener_builder()
            .create()
            .map_err(|source| OpenError::Listener { service: ready.name().to_string(), source })?;
        Ok(TrajectorySubscriber { subscriber, listener, name, shape: channel.shape, seq: SequenceCheck::default(), checks: None })
    }

    /// From now on, refuse trajectories whose content breaks the run's rules (`validate.rs`):
    /// what a learner must do before anything reaches its replay. Without it only the layout
    /// is checked (transport tests and benches send arbitrary bytes).
    pub fn check_content(&mut self, checks: ContentChecks) {
        self.checks = Some(checks);
    }

    fn has_samples(&self) -> Result<bool, ReceiveError> {
        // Also connects to publishers that joined since the last call.
        self.subscriber.has_samples().map_err(|source| ReceiveError::Connections { service: self.name.clone(), source })
    }

    /// Blocks (in the kernel, on the event's socket) until a trajectory is available or
    /// `timeout` passes. Returns at once when trajectories are already waiting, so a wake-up
    /// consumed earlier never hides data.
    pub fn wait(&mut self, timeout: Duration) -> Result<WaitOutcome, ReceiveError> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.has_samples()? {
                // Forget pending wake-ups: the samples they announce are about to be read.
                self.listener.try_wait(|_| {}).map_err(|source| ReceiveError::Wait { service: self.name.clone(), source })?;
                return Ok(WaitOutcome::Ready);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(WaitOutcome::TimedOut);
            }
            // A wake-up can be stale (its sample was already received), hence the loop.
            match self.listener.timed_wait(|_| {}, left) {
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Ok(WaitOutcome::Interrupted),
                Err(source) => return Err(ReceiveError::Wait { service: self.name.clone(), source }),
            }
        }
    }

    /// Consumes the wake-ups that arrived since the last wait and says how many there were
    /// (how often actors woke this learner; [`wait`](Self::wait) consumes them too).
    pub fn take_wakeups(&mut self) -> Result<u64, ReceiveError> {
        self.listener.try_wait(|_| {}).map_err(|source| ReceiveError::Wait { service: self.name.clone(), source })
    }

    /// The oldest waiting trajectory, if any. A sample with a foreign layout is dropped and
    /// reported as `ReceiveError::Refused` with the layout error, one whose content breaks the checks of
    /// [`check_content`](Self::check_content) as `ReceiveError::Refused`; the next call goes on
    /// with the following one.
    pub fn receive(&mut self) -> Result<Option<ReceivedTrajectory>, ReceiveError> {
        let sample = self.subscriber.receive().map_err(|source| ReceiveError::Receive { service: self.name.clone(), source })?;
        let Some(sample) = sample else { return Ok(None) };
        let h = *sample.user_header();
        let refused = |reason, layout| ReceiveError::Refused { service: self.name.clone(), refused: Refused { actor_id: h.actor_id, reason }, layout };
        let steps = self.validate(&sample).map_err(|l| refused(Refusal::Layout, Some(l)))?;
        let t = ReceivedTrajectory { sample, shape: self.shape, steps };
        let refuse = |reason| refused(reason, None);
        if let Some(c) = &self.checks {
            c.actors.check(h.actor_id).map_err(refuse)?;
            check_content(&h, t.steps(), t.slots(), &c.limits).map_err(refuse)?;
        }
        // Sequence numbers are per actor: a jump means the inbox overwrote trajectories, 0 that
        // the actor restarted. Checked last, so that a refused trajectory does not move them.
        match self.seq.accept(h.actor_id, h.seq) {
            Err(reason) if self.checks.is_some() => return Err(refuse(reason)),
            _ => {}
        }
        Ok(Some(t))
    }

    /// Trajectories lost to inbox overflow so far, from gaps in the per-actor sequence numbers
    /// (iceoryx2 does not count overwritten samples).
    pub fn dropped(&self) -> u64 {
        self.seq.gaps
    }

    fn validate(&self, sample: &Sample<ipc::Service, [u8], TrajectoryHeader>) -> Result<usize, LayoutError> {
        let h = sample.user_header();
        check_layout(h)?;
        let expected = self.shape.as_u32();
        let found = (h.max_steps, h.height, h.width);
        if found != expected {
            return Err(LayoutError::Shape { found, expected });
        }
        let payload = sample.payload();
        let expected = self.shape.payload_len().unwrap_or_default();
        if payload.len() != expected {
            return Err(LayoutError::PayloadLen { found: payload.len(), expected });
        }
        if payload.as_ptr().align_offset(PAYLOAD_ALIGN) != 0 {
            return Err(LayoutError::Misaligned { align: PAYLOAD_ALIGN });
        }
        // The goal and the `steps + 1` valid states: each needs its bytes or its hash.
        for (slot, v) in view_slots(payload, steps_plus_goal(h.steps as usize)).iter().enumerate() {
            if v.flags & (VIEW_PIXELS | VIEW_HASHED) == 0 {
                return Err(LayoutError::EmptyView { slot, flags: v.flags });
            }
        }
        Ok(h.steps as usize)
    }
}

/// View slots in use for `steps` steps: the goal and `steps + 1` states.
fn steps_plus_goal(steps: usize) -> usize {
    steps + 2
}

/// The first `n` view slots of a validated payload.
fn view_slots(payload: &[u8], n: usize) -> &[ViewSlot] {
    assert!(n * size_of::<ViewSlot>() <= payload.len() && payload.as_ptr().align_offset(PAYLOAD_ALIGN) == 0);
    // SAFETY: checked just above: in bounds and aligned; ViewSlot is plain data without
    // implicit padding, valid for any bytes. The sample outlives the returned borrow.
    unsafe { core::slice::from_raw_parts(payload.as_ptr().cast::<ViewSlot>(), n) }
}

/// A trajectory in shared memory, validated on receipt; reading it copies nothing. Drop it
/// soon: the learner may hold only `learner_holds` at once.
pub struct ReceivedTrajectory {
    sample: Sample<ipc::Service, [u8], TrajectoryHeader>,
    shape: TrajectoryShape,
    steps: usize,
}

impl ReceivedTrajectory {
    pub fn header(&self) -> &TrajectoryHeader {
        self.sample.user_header()
    }

    /// The view slots in use: the goal's, then the `steps + 1` states'.
    pub fn slots(&self) -> &[ViewSlot] {
        view_slots(self.sample.payload(), steps_plus_goal(self.steps))
    }
}

impl TrajectoryView for ReceivedTrajectory {
    fn meta(&self) -> TrajectoryMeta {
        self.sample.user_header().meta()
    }
    fn steps(&self) -> &[StepRecord] {
        let records = &self.sample.payload()[self.shape.records_offset()..];
        // SAFETY: `validate` checked that the payload has the full layout length (so `steps`
        // records fit), that `steps <= max_steps` and that the payload is aligned to 8; the
        // records start at a multiple of 16 bytes, so they are aligned for StepRecord, which
        // has no padding and is valid for any bytes. The sample keeps the chunk alive and
        // iceoryx2 does not let the publisher reuse it before the sample is dropped.
        unsafe { core::slice::from_raw_parts(records.as_ptr().cast::<StepRecord>(), self.steps) }
    }
    fn state(&self, t: usize) -> ViewRef<'_> {
        assert!(t <= self.steps, "state {t} of a trajectory with {} steps", self.steps);
        self.view(1 + t, self.shape.state_offset(t))
    }
    fn goal(&self) -> ViewRef<'_> {
        self.view(0, self.shape.goal_offset())
    }
}

impl ReceivedTrajectory {
    fn view(&self, slot: usize, at: usize) -> ViewRef<'_> {
        let payload = self.sample.payload();
        let v = self.slots()[slot];
        if v.flags & VIEW_PIXELS != 0 {
            ViewRef::Bytes(&payload[at..at + self.shape.view_len()])
        } else {
            ViewRef::Held(v.hash)
        }
    }
}

/// The learner's announcement of the views it keeps (see `services::held_views_service`).
pub struct HeldViewsPublisher {
    publisher: Publisher<ipc::Service, [u64], HeldViewsHeader>,
    name: String,
    max: usize,
}

impl HeldViewsPublisher {
    pub fn new(node: &IpcNode, channel: &TrajectoryChannel) -> Result<Self, OpenError> {
        let service = held_views_service(node, channel)?;
        let name = service.name().to_string();
        let publisher = broadcast_publisher(&service, channel.held_views)?;
        Ok(HeldViewsPublisher { publisher, name, max: channel.held_views })
    }

    /// Announces `hashes` (every view kept so far). Returns how many actors received it.
    pub fn publish(&mut self, hashes: &[u64]) -> Result<usize, SendError> {
        if hashes.len() > self.max {
            return Err(SendError::Length { service: self.name.clone(), what: "views-held list", found: hashes.len(), expected: self.max });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(hashes.len())
            .map_err(|source| SendError::Loan { service: self.name.clone(), source })?;
        *sample.user_header_mut() = HeldViewsHeader::new(hashes.len());
        sample.write_from_slice(hashes).send().map_err(|source| SendError::Send { service: self.name.clone(), source })
    }

    /// Connects actors that joined since the last publish and hands them the newest list.
    pub fn update_connections(&self) -> Result<(), SendError> {
        self.publisher.update_connections().map_err(|source| SendError::Connections { service: self.name.clone(), source })
    }
}

/// The learner's end of the weights broadcast.
pub struct WeightsPublisher {
    publisher: Publisher<ipc::Service, [f32], WeightsHeader>,
    notifier: Notifier<ipc::Service>,
    name: String,
    len: usize,
}

impl WeightsPublisher {
    pub fn new(node: &IpcNode, channel: &WeightsChannel) -> Result<Self, OpenError> {
        let service = weights_service(node, channel)?;
        let name = service.name().to_string();
        let publisher = broadcast_publisher(&service, channel.len)?;
        let ready = weights_ready_service(node, channel)?;
        let notifier = ready
            .notifier_builder()
            .create()
            .map_err(|source| OpenError::Notifier { service: ready.name().to_string(), source })?;
        Ok(WeightsPublisher { publisher, notifier, name, len: channel.len })
    }

    /// Copies `flat` once, straight into a loaned sample, and sends it; each actor acts
    /// `share.allowance()` trajectories with it before it waits for the next version. Returns how
    /// many actors were connected to receive it.
    pub fn publish(&mut self, flat: &[f32], version: u64, episodes: u64, share: Share) -> Result<usize, SendError> {
        self.publish_with(flat.len(), version, episodes, share, |out| out.copy_from_slice(flat))
    }

    /// Writes the variables of `vs` straight into a loaned sample (one pass over the weights,
    /// no staging buffer) and sends it, like [`publish`](Self::publish).
    pub fn publish_vars(&mut self, vs: &tch::nn::VarStore, version: u64, episodes: u64, share: Share) -> Result<usize, SendError> {
        let len = crate::model::weights::flat_len(vs);
        self.publish_with(len, version, episodes, share, |out| crate::model::weights::write_flat(vs, out).expect("length checked"))
    }

    /// Loans a sample, has `fill` write all `len` values (checked against the layout first),
    /// sends it and wakes the actors.
    fn publish_with(&mut self, len: usize, version: u64, episodes: u64, share: Share, fill: impl FnOnce(&mut [f32])) -> Result<usize, SendError> {
        if len != self.len {
            return Err(SendError::Length { service: self.name.clone(), what: "weights", found: len, expected: self.len });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(self.len)
            .map_err(|source| SendError::Loan { service: self.name.clone(), source })?;
        *sample.user_header_mut() = WeightsHeader::new(self.len, version, episodes, share);
        let payload = sample.payload_mut();
        // SAFETY: shared memory from the OS is always initialised (zero-filled on first touch,
        // or an earlier sample), and every bit pattern is a valid f32; `fill` overwrites all of it.
        fill(unsafe { core::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<f32>(), payload.len()) });
        // SAFETY: every value was written just above.
        let sample = unsafe { sample.assume_init() };
        let delivered = sample.send().map_err(|source| SendError::Send { service: self.name.clone(), source })?;
        self.notifier.notify().map_err(|source| SendError::Notify { service: self.name.clone(), source })?;
        Ok(delivered)
    }

    /// Connects actors that joined since the last publish and hands them the newest weights
    /// (the history). Call it while idle, e.g. on every wait timeout.
    pub fn update_connections(&self) -> Result<(), SendError> {
        self.publisher.update_connections().map_err(|source| SendError::Connections { service: self.name.clone(), source })
    }
}

/// The learner's end of the evaluation requests (see `services::eval_request_service`).
pub struct EvalRequestPublisher {
    publisher: Publisher<ipc::Service, [f32], EvalRequestHeader>,
    name: String,
    len: usize,
}

impl EvalRequestPublisher {
    pub fn new(node: &IpcNode, channel: &EvalChannel) -> Result<Self, OpenError> {
        let service = eval_request_service(node, channel)?;
        let name = service.name().to_string();
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(channel.weights_len)
            .max_loaned_samples(1)
            .backpressure_strategy(iceoryx2::prelude::BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| OpenError::Publisher { service: name.clone(), source })?;
        Ok(EvalRequestPublisher { publisher, name, len: channel.weights_len })
    }

    /// Sends `spec` with the flat weights `flat` (laid out as [`crate::model::weights::to_flat`]
    /// does). Returns how many actors were connected to receive it.
    pub fn publish(&mut self, spec: &EvalSpec, flat: &[f32]) -> Result<usize, SendError> {
        if flat.len() != self.len {
            return Err(SendError::Length { service: self.name.clone(), what: "evaluation weights", found: flat.len(), expected: self.len });
        }
        let mut sample = self.publisher.loan_slice_uninit(self.len).map_err(|source| SendError::Loan { service: self.name.clone(), source })?;
        *sample.user_header_mut() = EvalRequestHeader::new(spec, self.len);
        let sample = sample.write_from_slice(flat);
        sample.send().map_err(|source| SendError::Send { service: self.name.clone(), source })
    }

    /// Connects actors that joined since the last request (restarted ones).
    pub fn update_connections(&self) -> Result<(), SendError> {
        self.publisher.update_connections().map_err(|source| SendError::Connections { service: self.name.clone(), source })
    }
}

/// An evaluation's result as an actor reported it, copied out of shared memory.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalReport {
    pub header: EvalReportHeader,
    pub episodes: Vec<EvalEpisode>,
}

impl EvalReport {
    /// The evaluation's figures, computed as the learner computes its own
    /// ([`crate::eval::summarize`]); `None` when a record's outcome is unknown.
    pub fn summary(&self) -> Option<crate::eval::EvalSummary> {
        let scores: Option<Vec<_>> = self.episodes.iter().map(EvalEpisode::score).collect();
        Some(crate::eval::summarize(&scores?, self.header.entropy_sum, self.header.steps, self.header.draws(&self.episodes)))
    }
}

/// The learner's end of the evaluation reports.
pub struct EvalReportSubscriber {
    subscriber: Subscriber<ipc::Service, [EvalEpisode], EvalReportHeader>,
    name: String,
}

impl EvalReportSubscriber {
    pub fn new(node: &IpcNode, channel: &EvalChannel) -> Result<Self, OpenError> {
        let service = eval_report_service(node, channel)?;
        let name = service.name().to_string();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(channel.queue)
            .create()
            .map_err(|source| OpenError::Subscriber { service: name.clone(), source })?;
        Ok(EvalReportSubscriber { subscriber, name })
    }

    /// The oldest waiting report, if any; one of a foreign layout is dropped and returned as
    /// `ReceiveError::Layout` (the next call goes on with the following one).
    pub fn receive(&mut self) -> Result<Option<EvalReport>, ReceiveError> {
        let sample = self.subscriber.receive().map_err(|source| ReceiveError::Receive { service: self.name.clone(), source })?;
        let Some(sample) = sample else { return Ok(None) };
        let header = *sample.user_header();
        check_eval_report_layout(&header, sample.payload().len()).map_err(|source| ReceiveError::Layout { service: self.name.clone(), source })?;
        if let Some(bad) = sample.payload().iter().find(|e| e.score().is_none()) {
            let source = LayoutError::Value { field: "outcome", value: bad.outcome as u32 };
            return Err(ReceiveError::Layout { service: self.name.clone(), source });
        }
        Ok(Some(EvalReport { header, episodes: sample.payload().to_vec() }))
    }
}
