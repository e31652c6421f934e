//! Errors of the transport, one enum per operation. Every message names the iceoryx2 service
//! involved, because several runs (run ids) and services share one machine and the first thing
//! to know when something fails is which channel it was.

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError as IoxReceiveError, SendError as IoxSendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

/// Failure to create a node or to create/open a service or one of its ports.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// A run id or node name that cannot be part of an iceoryx2 name, or an unusable shape
    /// or weights length.
    #[error("invalid setting for {name:?}: {reason}")]
    InvalidSetting { name: String, reason: String },
    /// iceoryx2 could not create the node (shared-memory or /tmp/iceoryx2 trouble).
    #[error("cannot create iceoryx2 node {name:?}: {source}")]
    Node { name: String, source: NodeCreationFailure },
    /// Listing nodes to remove dead ones failed.
    #[error("cannot list iceoryx2 nodes for cleanup: {0}")]
    Cleanup(NodeListFailure),
    /// The service exists with other payload or header types: the other side is a binary of
    /// another protocol version (the header type name carries the layout version).
    #[error("service \"{service}\" exists with incompatible message types (a binary of another protocol version?)")]
    IncompatibleTypes { service: String },
    /// The service exists with another trajectory shape or weights length than ours.
    #[error("service \"{service}\" was created with another layout; ours is \"{ours}\" (same config on both sides?)")]
    IncompatibleLayout { service: String, ours: String },
    /// Creating or opening a publish-subscribe service failed for another reason, e.g. settings
    /// that differ from the creator's.
    #[error("cannot open or create service \"{service}\": {source}")]
    PubSub { service: String, source: PublishSubscribeOpenOrCreateError },
    /// Creating or opening an event service failed.
    #[error("cannot open or create event service \"{service}\": {source}")]
    Event { service: String, source: EventOpenOrCreateError },
    /// The service has no room for another publisher, or it could not be created.
    #[error("cannot create a publisher on \"{service}\": {source}")]
    Publisher { service: String, source: PublisherCreateError },
    /// The service has no room for another subscriber, or it could not be created.
    #[error("cannot create a subscriber on \"{service}\": {source}")]
    Subscriber { service: String, source: SubscriberCreateError },
    /// The event service has no room for another notifier.
    #[error("cannot create a notifier on \"{service}\": {source}")]
    Notifier { service: String, source: NotifierCreateError },
    /// The event service has no room for another listener.
    #[error("cannot create a listener on \"{service}\": {source}")]
    Listener { service: String, source: ListenerCreateError },
}

/// Failure while filling or sending a trajectory or publishing weights.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// No free sample: more loans than `max_loaned_samples`, or the pool is exhausted.
    #[error("cannot loan a sample on \"{service}\": {source}")]
    Loan { service: String, source: LoanError },
    /// iceoryx2 failed to deliver the sample.
    #[error("cannot send on \"{service}\": {source}")]
    Send { service: String, source: IoxSendError },
    /// The sample was delivered, but waking the learner failed; it finds the sample on its
    /// next wait timeout.
    #[error("sent on \"{service}\" but could not notify the receiver: {source}")]
    Notify { service: String, source: NotifierNotifyError },
    /// Connecting to late-joining subscribers failed.
    #[error("cannot update connections on \"{service}\": {source}")]
    Connections { service: String, source: ConnectionFailure },
    /// A view, goal or weights slice does not have the length of the channel's layout.
    #[error("{what} on \"{service}\" has length {found}, the layout needs {expected}")]
    Length { service: String, what: &'static str, found: usize, expected: usize },
    /// Steps and state views were pushed out of order (state, then step + state, ...) or
    /// beyond `max_steps`.
    #[error("on \"{service}\": {what} is out of order or beyond capacity ({steps} steps, {states} state views, max {max_steps} steps)")]
    OutOfOrder { service: String, what: &'static str, steps: usize, states: usize, max_steps: usize },
    /// `send` was called before the trajectory had ≥ 1 step, `steps + 1` state views and a goal.
    #[error("incomplete trajectory on \"{service}\": {steps} steps, {states} state views, goal set: {goal}")]
    Incomplete { service: String, steps: usize, states: usize, goal: bool },
    /// The metadata names another actor than the one this publisher was created for.
    #[error("trajectory for actor {meta} sent through the publisher of actor {publisher} on \"{service}\"")]
    WrongActor { service: String, meta: u32, publisher: u32 },
}

/// Failure while waiting for or receiving trajectories or weights.
#[derive(Debug, thiserror::Error)]
pub enum ReceiveError {
    /// A weights sample arrived whose header does not match our layout; it was dropped.
    #[error("refused a sample on \"{service}\": {source}")]
    Layout { service: String, source: LayoutError },
    /// A trajectory broke the layout (`layout` says how) or the run's rules (`validate.rs`);
    /// it was dropped.
    #[error("on \"{service}\": {refused}{}", layout_detail(.layout))]
    Refused { service: String, refused: super::validate::Refused, layout: Option<LayoutError> },
    /// A weights sample holds a value that is not finite; it was dropped and the previous
    /// weights stay in use.
    #[error("refused weights version {version} on \"{service}\": parameter {index} is not finite")]
    NonFiniteWeights { service: String, version: u64, index: usize },
    /// iceoryx2 failed to receive (too many samples held, or a broken connection).
    #[error("cannot receive on \"{service}\": {source}")]
    Receive { service: String, source: IoxReceiveError },
    /// Connecting to new publishers failed.
    #[error("cannot update connections on \"{service}\": {source}")]
    Connections { service: String, source: ConnectionFailure },
    /// Blocking on the event listener failed.
    #[error("cannot wait on \"{service}\": {source}")]
    Wait { service: String, source: ListenerWaitError },
}

fn layout_detail(layout: &Option<LayoutError>) -> String {
    layout.as_ref().map(|l| format!(" ({l})")).unwrap_or_default()
}

/// A header or payload that does not follow this binary's layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// The magic number is wrong: not a navrl message at all.
    #[error("bad magic {found:#010x}, expected {expected:#010x}")]
    Magic { found: u32, expected: u32 },
    /// The sender uses another layout version (a binary of another version).
    #[error("layout version {found}, this binary speaks {expected}")]
    Version { found: u32, expected: u32 },
    /// The sender's `StepRecord` has another size (its `NUM_ACTIONS` or fields differ).
    #[error("step record size {found} bytes, this binary uses {expected}")]
    RecordSize { found: u32, expected: u32 },
    /// The sender's header struct has another size.
    #[error("header size {found} bytes, this binary uses {expected}")]
    HeaderSize { found: u32, expected: u32 },
    /// The trajectory shape (max_steps, height, width) differs from ours.
    #[error("shape {found:?} (max_steps, height, width), expected {expected:?}")]
    Shape { found: (u32, u32, u32), expected: (u32, u32, u32) },
    /// More steps than the layout has room for, or none.
    #[error("{steps} steps, the layout allows 1..={max_steps}")]
    Steps { steps: u32, max_steps: u32 },
    /// The payload is not as long as the header says it must be.
    #[error("payload of {found} elements, the header implies {expected}")]
    PayloadLen { found: usize, expected: usize },
    /// The payload is not aligned for its view slots and step records.
    #[error("payload address is not aligned to {align} bytes")]
    Misaligned { align: usize },
    /// A field holds a value no message of this layout has (an evaluation's split or outcome).
    #[error("{field} is {value}, which this layout does not know")]
    Value { field: &'static str, value: u32 },
    /// A view slot says neither the view's bytes nor its hash were sent for that view.
    #[error("view slot {slot} carries neither bytes nor a hash (flags {flags:#x})")]
    EmptyView { slot: usize, flags: u32 },
}
