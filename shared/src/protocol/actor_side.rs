//! The actor's ports: a trajectory publisher whose loans are filled in place, one environment
//! step at a time (leaving out the bytes of views the learner announced it holds), and a
//! weights subscriber that yields only the newest weights.
//!
//! An iceoryx2 0.10 loan (`SampleMutUninit`) holds a reference-counted handle to the
//! publisher's shared state, not a borrow of the `Publisher`, so a [`LoanedTrajectory`] is an
//! owned value: keep one per environment copy for as long as its rollout lasts. The publisher
//! allows `envs` loans at once.

use core::mem::MaybeUninit;
use std::cell::{Cell, RefCell};
use std::collections::HashSet;
use std::rc::Rc;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ipc, BackpressureStrategy, PortFactory};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use super::error::{LayoutError, OpenError, ReceiveError, SendError};
use super::messages::{
    check_eval_request_layout, EvalEpisode, EvalReportHeader, EvalRequestHeader, EvalSpec, check_held_views_layout, check_weights_layout, monotonic_ns, HeldViewsHeader, TrajectoryHeader, TrajectoryShape, ViewSlot,
    WeightsHeader, VIEW_HASHED, VIEW_PIXELS,
};
use super::services::{
    eval_report_service, eval_request_service, EvalChannel, held_views_service, trajectory_ready_service, trajectory_service, weights_ready_service, weights_service, IpcNode, TrajectoryChannel,
    TrajectoryService, WeightsChannel,
};
use crate::trajectory::{StepRecord, TrajectoryMeta};

/// Publishes one actor's trajectories and wakes the learner after each.
pub struct TrajectoryPublisher {
    service: TrajectoryService,
    publisher: Publisher<ipc::Service, [u8], TrajectoryHeader>,
    notifier: Rc<Notifier<ipc::Service>>,
    name: Rc<str>,
    shape: TrajectoryShape,
    payload_len: usize,
    actor_id: u32,
    /// The learner's views-held list (`None`: `held_views` is 0, every view goes in full).
    held_sub: Option<Subscriber<ipc::Service, [u64], HeldViewsHeader>>,
    held: RefCell<Rc<HashSet<u64>>>,
    counts: Rc<ViewCounts>,
}

/// Views written by this publisher's trajectories: in full, or as a hash only.
#[derive(Debug, Default)]
pub struct ViewCounts {
    pub full: Cell<u64>,
    pub hashed: Cell<u64>,
}

impl TrajectoryPublisher {
    /// Opens (or creates) the trajectory services of `channel`; `envs` is the number of
    /// environment copies, i.e. how many loans may be held at once.
    pub fn new(node: &IpcNode, channel: &TrajectoryChannel, actor_id: u32, envs: usize) -> Result<Self, OpenError> {
        let service = trajectory_service(node, channel)?;
        let name: Rc<str> = service.name().as_str().into();
        let payload_len = channel.shape.payload_len().unwrap_or_default();
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(payload_len)
            .max_loaned_samples(envs.max(1))
            // Safe overflow never blocks; DiscardData makes sure nothing blocks even if the
            // overflow setting were ever changed (a dead learner must not stall an actor).
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| OpenError::Publisher { service: name.to_string(), source })?;
        let ready = trajectory_ready_service(node, channel)?;
        let notifier = ready
            .notifier_builder()
            .create()
            .map_err(|source| OpenError::Notifier { service: ready.name().to_string(), source })?;
        let held_sub = if channel.held_views > 0 {
            let held = held_views_service(node, channel)?;
            let sub = held
                .subscriber_builder()
                .buffer_size(1)
                .create()
                .map_err(|source| OpenError::Subscriber { service: held.name().to_string(), source })?;
            Some(sub)
        } else {
            None
        };
        Ok(TrajectoryPublisher {
            service,
            publisher,
            notifier: Rc::new(notifier),
            name,
            shape: channel.shape,
            payload_len,
            actor_id,
            held_sub,
            held: RefCell::new(Rc::new(HashSet::new())),
            counts: Rc::new(ViewCounts::default()),
        })
    }

    /// Takes the learner's newest views-held list, if one arrived. A list that cannot be read
    /// is skipped with a warning: the previous one stays valid, since the learner never lets
    /// go of a view it announced.
    fn refresh_held(&self) {
        let Some(sub) = &self.held_sub else { return };
        loop {
            match sub.receive() {
                Ok(Some(list)) => match check_held_views_layout(list.user_header(), list.payload().len()) {
                    Ok(()) => *self.held.borrow_mut() = Rc::new(list.payload().iter().copied().collect()),
                    Err(e) => tracing::warn!("ignoring a views-held list on \"{}/views-held\": {e}", self.name),
                },
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("cannot receive the views-held list of \"{}\": {e}", self.name);
                    break;
                }
            }
        }
    }

    /// Views the learner announced it holds, as this publisher last saw them.
    pub fn held_views(&self) -> usize {
        self.held.borrow().len()
    }

    /// Views written so far: in full and as a hash only.
    pub fn view_counts(&self) -> (u64, u64) {
        (self.counts.full.get(), self.counts.hashed.get())
    }

    /// Loans an empty trajectory to be filled in place. Fails when `envs` loans are held.
    pub fn loan(&self) -> Result<LoanedTrajectory, SendError> {
        self.refresh_held();
        let sample = self
            .publisher
            .loan_slice_uninit(self.payload_len)
            .map_err(|source| SendError::Loan { service: self.name.to_string(), source })?;
        Ok(LoanedTrajectory {
            sample,
            notifier: self.notifier.clone(),
            name: self.name.clone(),
            shape: self.shape,
            actor_id: self.actor_id,
            steps: 0,
            states: 0,
            goal: false,
            held: self.held.borrow().clone(),
            counts: self.counts.clone(),
        })
    }

    /// Wakes the learner for trajectories sent with [`LoanedTrajectory::send_quiet`].
    pub fn notify(&self) -> Result<(), SendError> {
        self.notifier.notify().map(|_| ()).map_err(|source| SendError::Notify { service: self.name.to_string(), source })
    }

    /// Whether a learner's subscriber exists; until then sent trajectories reach nobody.
    pub fn learner_connected(&self) -> bool {
        self.service.dynamic_config().number_of_subscribers() > 0
    }
}

/// A trajectory being written straight into shared memory: push state 0, then alternately a
/// step and the state it led to; set the goal view at any time; then [`send`](Self::send).
/// Dropping it unsent returns the memory.
pub struct LoanedTrajectory {
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<u8>], TrajectoryHeader>,
    notifier: Rc<Notifier<ipc::Service>>,
    name: Rc<str>,
    shape: TrajectoryShape,
    actor_id: u32,
    steps: usize,
    states: usize,
    goal: bool,
    /// The views-held list when the loan was taken.
    held: Rc<HashSet<u64>>,
    counts: Rc<ViewCounts>,
}

impl LoanedTrajectory {
    /// The whole payload as bytes.
    fn bytes(&mut self) -> &mut [u8] {
        let payload = self.sample.payload_mut();
        // SAFETY: the payload is shared memory obtained from the OS (zero-filled on first
        // touch) and possibly rewritten by earlier samples: its bytes are always initialised,
        // and every byte value is a valid u8. iceoryx2 types it as MaybeUninit only because
        // arbitrary payload types may have invalid bit patterns.
        unsafe { core::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<u8>(), payload.len()) }
    }

    fn check_view(&self, what: &'static str, len: usize) -> Result<(), SendError> {
        let expected = self.shape.view_len();
        if len == expected {
            Ok(())
        } else {
            Err(SendError::Length { service: self.name.to_string(), what, found: len, expected })
        }
    }

    fn out_of_order(&self, what: &'static str) -> SendError {
        SendError::OutOfOrder {
            service: self.name.to_string(),
            what,
            steps: self.steps,
            states: self.states,
            max_steps: self.shape.max_steps,
        }
    }

    fn write_slot(&mut self, i: usize, slot: ViewSlot) {
        let at = self.shape.slot_offset(i);
        let bytes = &mut self.bytes()[at..at + size_of::<ViewSlot>()];
        // SAFETY: `bytes` is exactly one slot long; the write is unaligned-safe.
        unsafe { bytes.as_mut_ptr().cast::<ViewSlot>().write_unaligned(slot) };
    }

    /// Writes view slot `i` and, unless the learner holds the view, its bytes at `at`.
    fn put_view(&mut self, i: usize, at: usize, view: &[u8], hash: Option<u64>) {
        let held = hash.is_some_and(|h| self.held.contains(&h));
        let flags = if hash.is_some() { VIEW_HASHED } else { 0 } | if held { 0 } else { VIEW_PIXELS };
        self.write_slot(i, ViewSlot { hash: hash.unwrap_or(0), flags, _pad: 0 });
        if held {
            self.counts.hashed.set(self.counts.hashed.get() + 1);
        } else {
            self.bytes()[at..at + view.len()].copy_from_slice(view);
            self.counts.full.set(self.counts.full.get() + 1);
        }
    }

    /// Sets the goal view. `hash` is its content hash (xxh3-64 of the view's bytes, as
    /// [`crate::viewstore::view_hash`]), when the caller knows it: a view the learner holds
    /// is then sent as the hash only.
    pub fn set_goal_view(&mut self, view: &[u8], hash: Option<u64>) -> Result<(), SendError> {
        self.check_view("goal view", view.len())?;
        let at = self.shape.goal_offset();
        self.put_view(0, at, view, hash);
        self.goal = true;
        Ok(())
    }

    /// Adds the next state view (state 0 first, then one after each step); `hash` as for
    /// [`set_goal_view`](Self::set_goal_view).
    pub fn push_state_view(&mut self, view: &[u8], hash: Option<u64>) -> Result<(), SendError> {
        self.check_view("state view", view.len())?;
        if self.states != self.steps || self.states > self.shape.max_steps {
            return Err(self.out_of_order("state view"));
        }
        let at = self.shape.state_offset(self.states);
        self.put_view(1 + self.states, at, view, hash);
        self.states += 1;
        Ok(())
    }

    /// Lets `render` write the next state view directly into its slot (`h*w` bytes), so a
    /// renderer can draw into shared memory without any copy. Always sent in full.
    pub fn push_state_view_with(&mut self, render: impl FnOnce(&mut [u8])) -> Result<(), SendError> {
        if self.states != self.steps || self.states > self.shape.max_steps {
            return Err(self.out_of_order("state view"));
        }
        let at = self.shape.state_offset(self.states);
        let n = self.shape.view_len();
        render(&mut self.bytes()[at..at + n]);
        self.write_slot(1 + self.states, ViewSlot { hash: 0, flags: VIEW_PIXELS, _pad: 0 });
        self.counts.full.set(self.counts.full.get() + 1);
        self.states += 1;
        Ok(())
    }

    /// Stores the next step record; the state it led to is pushed next.
    pub fn push_step(&mut self, step: StepRecord) -> Result<(), SendError> {
        if self.states != self.steps + 1 || self.steps >= self.shape.max_steps {
            return Err(self.out_of_order("step"));
        }
        let at = self.shape.records_offset() + self.steps * size_of::<StepRecord>();
        let slot = &mut self.bytes()[at..at + size_of::<StepRecord>()];
        // SAFETY: `slot` is exactly one record long; the write is unaligned-safe.
        unsafe { slot.as_mut_ptr().cast::<StepRecord>().write_unaligned(step) };
        self.steps += 1;
        Ok(())
    }

    /// Steps stored so far.
    pub fn len(&self) -> usize {
        self.steps
    }
    pub fn is_empty(&self) -> bool {
        self.steps == 0
    }
    /// No room for another step.
    pub fn is_full(&self) -> bool {
        self.steps == self.shape.max_steps
    }

    /// Fills the header, sends and wakes the learner. Returns how many learners received it
    /// (0: none connected, the trajectory is gone).
    pub fn send(self, meta: TrajectoryMeta) -> Result<usize, SendError> {
        let notifier = self.notifier.clone();
        let name = self.name.clone();
        let delivered = self.send_quiet(meta)?;
        notifier.notify().map_err(|source| SendError::Notify { service: name.to_string(), source })?;
        Ok(delivered)
    }

    /// [`send`](Self::send) without waking the learner: it finds the trajectory at its next
    /// wake-up ([`TrajectoryPublisher::notify`], another actor's, or its wait timeout).
    pub fn send_quiet(mut self, meta: TrajectoryMeta) -> Result<usize, SendError> {
        let service = || self.name.to_string();
        if meta.actor_id != self.actor_id {
            return Err(SendError::WrongActor { service: service(), meta: meta.actor_id, publisher: self.actor_id });
        }
        if self.steps == 0 || self.states != self.steps + 1 || !self.goal {
            return Err(SendError::Incomplete { service: service(), steps: self.steps, states: self.states, goal: self.goal });
        }
        *self.sample.user_header_mut() = TrajectoryHeader::new(&self.shape, self.steps, &meta);
        let name = self.name.clone();
        // SAFETY: see `bytes()`: shared-memory bytes are always initialised u8 values; the
        // slots beyond `steps` are stale but never read.
        let sample = unsafe { self.sample.assume_init() };
        sample.send().map_err(|source| SendError::Send { service: name.to_string(), source })
    }
}

/// The actor's end of the weights broadcast.
pub struct WeightsSubscriber {
    subscriber: Subscriber<ipc::Service, [f32], WeightsHeader>,
    listener: Listener<ipc::Service>,
    name: String,
}

impl WeightsSubscriber {
    pub fn new(node: &IpcNode, channel: &WeightsChannel) -> Result<Self, OpenError> {
        let service = weights_service(node, channel)?;
        let name = service.name().to_string();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|source| OpenError::Subscriber { service: name.clone(), source })?;
        let ready = weights_ready_service(node, channel)?;
        let listener = ready
            .listener_builder()
            .create()
            .map_err(|source| OpenError::Listener { service: ready.name().to_string(), source })?;
        Ok(WeightsSubscriber { subscriber, listener, name })
    }

    /// Blocks (in the kernel) until weights newer than the last received may be waiting, or
    /// `timeout` passes, or a signal arrives; then call [`latest`](Self::latest). Spurious
    /// returns are harmless: the caller checks `latest` and its own stop flag.
    pub fn wait(&mut self, timeout: Duration) -> Result<(), ReceiveError> {
        if self.subscriber.has_samples().map_err(|source| ReceiveError::Connections { service: self.name.clone(), source })? {
            return Ok(());
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {
                // Forget further wake-ups of the same publication.
                let _ = self.listener.try_wait(|_| {});
                Ok(())
            }
            Err(source) => Err(ReceiveError::Wait { service: self.name.clone(), source }),
        }
    }

    /// The newest weights that arrived since the last call (older ones are skipped), or
    /// `None`. At most one returned sample may be held while calling this again. Weights of
    /// another layout or with a value that is not finite are refused (`ReceiveError::Layout`,
    /// `ReceiveError::NonFiniteWeights`); they are consumed, so the next call goes on.
    pub fn latest(&mut self) -> Result<Option<WeightsSample>, ReceiveError> {
        let receive_err = |source| ReceiveError::Receive { service: self.name.clone(), source };
        let mut newest = None;
        // Drop the previous candidate before receiving the next, so that only one sample is
        // borrowed here (the caller may hold another).
        while self.subscriber.has_samples().map_err(|source| ReceiveError::Connections { service: self.name.clone(), source })? {
            drop(newest.take());
            newest = self.subscriber.receive().map_err(receive_err)?;
        }
        let Some(sample) = newest else { return Ok(None) };
        check_weights_layout(sample.user_header(), sample.payload().len())
            .map_err(|source| ReceiveError::Layout { service: self.name.clone(), source })?;
        if let Some(index) = super::validate::first_non_finite(sample.payload()) {
            return Err(ReceiveError::NonFiniteWeights { service: self.name.clone(), version: sample.user_header().version, index });
        }
        Ok(Some(WeightsSample { sample }))
    }
}

/// Weights in shared memory; read them with [`as_slice`](Self::as_slice) and drop the sample.
pub struct WeightsSample {
    sample: Sample<ipc::Service, [f32], WeightsHeader>,
}

impl WeightsSample {
    pub fn version(&self) -> u64 {
        self.sample.user_header().version
    }
    pub fn episodes(&self) -> u64 {
        self.sample.user_header().episodes
    }
    /// What to act with these weights before waiting for the next.
    pub fn share(&self) -> super::Share {
        let h = self.sample.user_header();
        super::Share { trajectories: h.share, ahead: h.ahead }
    }
    /// Nanoseconds since the learner published these weights (same host's CLOCK_MONOTONIC;
    /// across hosts the bridge republishes them, so it is the time since that republication).
    pub fn age_ns(&self) -> u64 {
        monotonic_ns().saturating_sub(self.sample.user_header().published_at_ns)
    }
    pub fn as_slice(&self) -> &[f32] {
        self.sample.payload()
    }
}

/// An actor's end of the evaluation requests: it takes those addressed to it. The learner
/// host's bridge takes every request (to relay those of actor hosts' actors).
pub struct EvalRequestSubscriber {
    subscriber: Subscriber<ipc::Service, [f32], EvalRequestHeader>,
    name: String,
    /// `None`: every request.
    actor_id: Option<u32>,
}

impl EvalRequestSubscriber {
    pub fn new(node: &IpcNode, channel: &EvalChannel, actor_id: u32) -> Result<Self, OpenError> {
        Self::open(node, channel, Some(actor_id))
    }

    /// A subscriber that takes the requests of every actor (the learner host's bridge).
    pub fn every_actor(node: &IpcNode, channel: &EvalChannel) -> Result<Self, OpenError> {
        Self::open(node, channel, None)
    }

    fn open(node: &IpcNode, channel: &EvalChannel, actor_id: Option<u32>) -> Result<Self, OpenError> {
        let service = eval_request_service(node, channel)?;
        let name = service.name().to_string();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(channel.queue)
            .create()
            .map_err(|source| OpenError::Subscriber { service: name.clone(), source })?;
        Ok(EvalRequestSubscriber { subscriber, name, actor_id })
    }

    /// The oldest waiting request addressed to this actor (requests for other actors are
    /// skipped), or `None`. A request of a foreign layout, or with weights that are not
    /// finite, is consumed and refused (`ReceiveError::Layout`, `ReceiveError::NonFiniteWeights`).
    pub fn next(&mut self) -> Result<Option<EvalRequest>, ReceiveError> {
        loop {
            let sample = self.subscriber.receive().map_err(|source| ReceiveError::Receive { service: self.name.clone(), source })?;
            let Some(sample) = sample else { return Ok(None) };
            let h = *sample.user_header();
            if self.actor_id.is_some_and(|id| h.actor_id != id) {
                continue;
            }
            let layout = |source| ReceiveError::Layout { service: self.name.clone(), source };
            check_eval_request_layout(&h, sample.payload().len()).map_err(layout)?;
            let spec = h.spec().ok_or(LayoutError::Value { field: "split", value: h.split as u32 }).map_err(layout)?;
            if let Some(index) = super::validate::first_non_finite(sample.payload()) {
                return Err(ReceiveError::NonFiniteWeights { service: self.name.clone(), version: h.weights_version, index });
            }
            return Ok(Some(EvalRequest { sample, spec }));
        }
    }
}

/// An evaluation request in shared memory: its spec and its weights, read in place.
pub struct EvalRequest {
    sample: Sample<ipc::Service, [f32], EvalRequestHeader>,
    pub spec: EvalSpec,
}

impl EvalRequest {
    pub fn weights(&self) -> &[f32] {
        self.sample.payload()
    }

    /// The request's header as it was sent (the bridges relay it unchanged).
    pub fn header(&self) -> &EvalRequestHeader {
        self.sample.user_header()
    }
}

/// An actor's end of the evaluation reports.
pub struct EvalReportPublisher {
    publisher: Publisher<ipc::Service, [EvalEpisode], EvalReportHeader>,
    name: String,
    actor_id: u32,
    max: usize,
}

impl EvalReportPublisher {
    pub fn new(node: &IpcNode, channel: &EvalChannel, actor_id: u32) -> Result<Self, OpenError> {
        let service = eval_report_service(node, channel)?;
        let name = service.name().to_string();
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(channel.max_episodes)
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| OpenError::Publisher { service: name.clone(), source })?;
        Ok(EvalReportPublisher { publisher, name, actor_id, max: channel.max_episodes })
    }

    /// Reports the result of request `request_id`: one record per episode, in episode order.
    /// Returns how many learners received it.
    pub fn publish(&mut self, request_id: u64, r: &crate::eval::EvalResult) -> Result<usize, SendError> {
        if r.episodes.len() > self.max {
            return Err(SendError::Length { service: self.name.clone(), what: "evaluation report", found: r.episodes.len(), expected: self.max });
        }
        let records: Vec<EvalEpisode> = r.episodes.iter().map(|e| EvalEpisode::from_score(&e.score())).collect();
        let mut sample = self.publisher.loan_slice_uninit(records.len()).map_err(|source| SendError::Loan { service: self.name.clone(), source })?;
        *sample.user_header_mut() = EvalReportHeader::new(request_id, self.actor_id, records.len(), r.entropy_sum, r.steps, &r.draws);
        let sample = sample.write_from_slice(&records);
        sample.send().map_err(|source| SendError::Send { service: self.name.clone(), source })
    }

    /// Sends a report another actor made (the learner host's bridge relays an actor host's
    /// reports), its header unchanged.
    pub fn relay(&mut self, header: &EvalReportHeader, records: &[EvalEpisode]) -> Result<usize, SendError> {
        if records.len() > self.max {
            return Err(SendError::Length { service: self.name.clone(), what: "evaluation report", found: records.len(), expected: self.max });
        }
        let mut sample = self.publisher.loan_slice_uninit(records.len()).map_err(|source| SendError::Loan { service: self.name.clone(), source })?;
        *sample.user_header_mut() = *header;
        let sample = sample.write_from_slice(records);
        sample.send().map_err(|source| SendError::Send { service: self.name.clone(), source })
    }
}
