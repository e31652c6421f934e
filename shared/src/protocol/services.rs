//! The services of a run and the node that opens them. Each service has exactly one
//! function that both the actor and the learner call with the same channel value, so every
//! setting is explicit and identical on both sides: iceoryx2 refuses to open a service whose
//! settings differ from its creator's, and defaults could differ through a config file.
//!
//! Names carry the run id: `navrl/{run_id}/trajectories`, `navrl/{run_id}/trajectories-ready`
//! (event, wakes the learner), `navrl/{run_id}/weights` and `navrl/{run_id}/weights-ready`
//! (event, wakes actors waiting for newer weights), and `navrl/{run_id}/views-held` (the content
//! hashes of the views the learner keeps, which actors then send as a hash only), and
//! `navrl/{run_id}/eval-requests` and `navrl/{run_id}/eval-reports` (evaluations the learner
//! hands to its local actors, and their results).

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState, NodeView};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{
    ipc, AttributeVerifier, BackpressureStrategy, CallbackProgression, NodeName, PortFactory, ServiceName, SignalHandlingMode,
    ZeroCopySend,
};
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::error::OpenError;
use super::messages::{EvalEpisode, EvalReportHeader, EvalRequestHeader, HeldViewsHeader, TrajectoryHeader, TrajectoryShape, WeightsHeader, LAYOUT_VERSION};

/// The node type all ports of this module live on (inter-process, single-threaded ports).
pub type IpcNode = Node<ipc::Service>;
/// Trajectories: many actors publish, the learner subscribes.
pub type TrajectoryService = publish_subscribe::PortFactory<ipc::Service, [u8], TrajectoryHeader>;
/// Event service next to the trajectories: actors notify after each send.
pub type ReadyService = event::PortFactory<ipc::Service>;
/// The views-held list: the learner publishes, every actor subscribes.
pub type HeldViewsService = publish_subscribe::PortFactory<ipc::Service, [u64], HeldViewsHeader>;
/// Weights: the learner publishes, every actor subscribes.
pub type WeightsService = publish_subscribe::PortFactory<ipc::Service, [f32], WeightsHeader>;

/// Evaluation requests: the learner publishes, every local actor subscribes (and runs those
/// addressed to it).
pub type EvalRequestService = publish_subscribe::PortFactory<ipc::Service, [f32], EvalRequestHeader>;
/// Evaluation reports: actors publish, the learner subscribes.
pub type EvalReportService = publish_subscribe::PortFactory<ipc::Service, [EvalEpisode], EvalReportHeader>;

/// Settings of the evaluation channels; actor and learner must pass equal values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EvalChannel {
    pub run_id: String,
    pub max_actors: usize,
    /// Number of f32 parameters of a request's weights.
    pub weights_len: usize,
    /// Most episodes one evaluation runs (a report's records).
    pub max_episodes: usize,
    /// Requests a subscriber buffers: the learner never has more than this many outstanding
    /// (every actor receives every request and skips those addressed to others).
    pub queue: usize,
}

/// Settings of the trajectory channel; actor and learner must pass equal values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrajectoryChannel {
    pub run_id: String,
    /// Most actor processes (publishers) at once.
    pub max_actors: usize,
    /// The learner's inbox per actor (iceoryx2 keeps one queue per publisher): trajectories
    /// buffered before that actor's oldest is overwritten.
    pub inbox: usize,
    /// Received trajectories the learner may hold at once before dropping them.
    pub learner_holds: usize,
    /// Most views the learner announces as held (the views-held list); 0: none, every view
    /// is sent in full.
    pub held_views: usize,
    pub shape: TrajectoryShape,
}

/// Settings of the weights channel; actor and learner must pass equal values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WeightsChannel {
    pub run_id: String,
    pub max_actors: usize,
    /// Number of f32 parameters.
    pub len: usize,
}

/// Creates a node with signal handling disabled: the application owns SIGINT/SIGTERM.
/// Pass `Config::global_config()` unless you need an isolated iceoryx2 domain (tests).
pub fn create_node(name: &str, config: &Config) -> Result<IpcNode, OpenError> {
    let node_name = NodeName::new(name)
        .map_err(|e| OpenError::InvalidSetting { name: name.to_owned(), reason: format!("{e:?}") })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|source| OpenError::Node { name: name.to_owned(), source })
}

/// Removes the files of nodes whose process died (SIGKILL, crash) in the domain of `config`,
/// and their ports in every service; returns how many dead nodes were cleaned. Call it once at
/// start (creating a node also tries, but skips nodes another process is cleaning).
pub fn cleanup_stale(config: &Config) -> Result<usize, OpenError> {
    let mut removed = 0;
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(dead) = state {
            let id = *dead.id();
            match dead.try_remove_stale_resources() {
                Ok(()) => removed += 1,
                Err(e) => tracing::warn!("cannot remove stale resources of dead node {id:?}: {e:?}"),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(OpenError::Cleanup)?;
    Ok(removed)
}

pub(crate) fn service_name(run_id: &str, suffix: &str) -> Result<ServiceName, OpenError> {
    let name = format!("navrl/{run_id}/{suffix}");
    let valid = !run_id.is_empty() && run_id.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b));
    if !valid {
        return Err(OpenError::InvalidSetting { name, reason: "run id must be non-empty [A-Za-z0-9._-]".into() });
    }
    ServiceName::new(&name).map_err(|e| OpenError::InvalidSetting { reason: format!("{e:?}"), name })
}

/// The layout as a service attribute: opening a service created with another shape or length
/// fails with `OpenError::IncompatibleLayout` instead of garbling data.
fn layout_attribute(service: &str, value: &str) -> Result<AttributeVerifier, OpenError> {
    let bad = |reason: String| OpenError::InvalidSetting { name: service.to_owned(), reason };
    let key = AttributeKey::try_from("navrl.layout").map_err(|e| bad(format!("{e:?}")))?;
    let value = AttributeValue::try_from(value).map_err(|e| bad(format!("{e:?}")))?;
    AttributeVerifier::new().require(&key, &value).map_err(|e| bad(format!("{e:?}")))
}

fn map_pubsub(service: &ServiceName, ours: &str, source: PublishSubscribeOpenOrCreateError) -> OpenError {
    let service = service.to_string();
    match source {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes) => {
            OpenError::IncompatibleTypes { service }
        }
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleAttributes) => {
            OpenError::IncompatibleLayout { service, ours: ours.to_owned() }
        }
        source => OpenError::PubSub { service, source },
    }
}

/// Creates or opens `navrl/{run_id}/trajectories`.
///
/// Safe overflow is on: when the learner's inbox is full the oldest trajectory is overwritten
/// (off-policy learning copes with lost data; a blocked actor would stall all its
/// environments). Memory: each actor's pool (one per publisher) holds `inbox + learner_holds + envs` chunks of
/// `shape.payload_len()` bytes (tmpfs backs only the pages written).
///
/// No `payload_alignment` here: iceoryx2 0.10 pads every slice *element* to it, so 4 would
/// quadruple the chunks; the header's size and alignment already align the payload (see
/// `messages`).
pub fn trajectory_service(node: &IpcNode, ch: &TrajectoryChannel) -> Result<TrajectoryService, OpenError> {
    let name = service_name(&ch.run_id, "trajectories")?;
    if ch.shape.payload_len().is_none() {
        return Err(OpenError::InvalidSetting { name: name.to_string(), reason: format!("unusable shape {:?}", ch.shape) });
    }
    let s = &ch.shape;
    let ours = format!(
        "v{LAYOUT_VERSION} rec={} hdr={} max_steps={} h={} w={}",
        size_of::<crate::trajectory::StepRecord>(),
        size_of::<TrajectoryHeader>(),
        s.max_steps,
        s.height,
        s.width
    );
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<TrajectoryHeader>()
        .max_publishers(ch.max_actors)
        .max_subscribers(1)
        .max_nodes(ch.max_actors + 2)
        .subscriber_max_buffer_size(ch.inbox)
        .subscriber_max_borrowed_samples(ch.learner_holds)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&layout_attribute(name.as_str(), &ours)?)
        .map_err(|e| map_pubsub(&name, &ours, e))
}

/// Creates or opens `navrl/{run_id}/views-held`, a [broadcast](broadcast_service) (each list
/// contains the previous one: the learner never lets go of a view it announced).
pub fn held_views_service(node: &IpcNode, ch: &TrajectoryChannel) -> Result<HeldViewsService, OpenError> {
    let name = service_name(&ch.run_id, "views-held")?;
    if ch.held_views == 0 {
        return Err(OpenError::InvalidSetting { name: name.to_string(), reason: "held_views is 0: no views-held list".into() });
    }
    let ours = format!("v{LAYOUT_VERSION} hdr={} max={}", size_of::<HeldViewsHeader>(), ch.held_views);
    broadcast_service(node, &name, &ours, ch.max_actors, 1)
}

/// A service one learner publishes and every actor reads the newest sample of: history 1 so
/// late joiners get the newest, buffer 1 with safe overflow so a slow reader only ever sees
/// the newest, `borrowed` samples a reader may hold at once.
fn broadcast_service<T, H>(
    node: &IpcNode,
    name: &ServiceName,
    ours: &str,
    max_actors: usize,
    borrowed: usize,
) -> Result<publish_subscribe::PortFactory<ipc::Service, [T], H>, OpenError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
    H: core::fmt::Debug + ZeroCopySend + 'static,
{
    node.service_builder(name)
        .publish_subscribe::<[T]>()
        .user_header::<H>()
        .max_publishers(1)
        .max_subscribers(max_actors + 2)
        .max_nodes(max_actors + 2)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(borrowed)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&layout_attribute(name.as_str(), ours)?)
        .map_err(|e| map_pubsub(name, ours, e))
}

/// The one publisher of a [broadcast](broadcast_service) service: one loan at a time, never
/// blocking on a slow reader, slices up to `max_len` elements.
pub fn broadcast_publisher<T, H>(
    service: &publish_subscribe::PortFactory<ipc::Service, [T], H>,
    max_len: usize,
) -> Result<Publisher<ipc::Service, [T], H>, OpenError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
    H: core::fmt::Debug + ZeroCopySend + 'static,
{
    service
        .publisher_builder()
        .initial_max_slice_len(max_len)
        .max_loaned_samples(1)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|source| OpenError::Publisher { service: service.name().to_string(), source })
}

/// Creates or opens `navrl/{run_id}/trajectories-ready`, the event the learner blocks on.
pub fn trajectory_ready_service(node: &IpcNode, ch: &TrajectoryChannel) -> Result<ReadyService, OpenError> {
    let name = service_name(&ch.run_id, "trajectories-ready")?;
    node.service_builder(&name)
        .event()
        .max_notifiers(ch.max_actors)
        .max_listeners(1)
        .max_nodes(ch.max_actors + 2)
        .event_id_max_value(1)
        .open_or_create()
        .map_err(|source| OpenError::Event { service: name.to_string(), source })
}

/// Creates or opens `navrl/{run_id}/weights-ready`, the event actors block on while they wait
/// for newer weights (instead of polling, which would steal the learner's core).
pub fn weights_ready_service(node: &IpcNode, ch: &WeightsChannel) -> Result<ReadyService, OpenError> {
    let name = service_name(&ch.run_id, "weights-ready")?;
    node.service_builder(&name)
        .event()
        .max_notifiers(2)
        .max_listeners(ch.max_actors + 2)
        .max_nodes(ch.max_actors + 2)
        .event_id_max_value(1)
        .open_or_create()
        .map_err(|source| OpenError::Event { service: name.to_string(), source })
}

/// Creates or opens `navrl/{run_id}/weights`, a [broadcast](broadcast_service) with two
/// borrowed samples so an actor may keep one while asking for the next.
pub fn weights_service(node: &IpcNode, ch: &WeightsChannel) -> Result<WeightsService, OpenError> {
    let name = service_name(&ch.run_id, "weights")?;
    if ch.len == 0 {
        return Err(OpenError::InvalidSetting { name: name.to_string(), reason: "no weights (len 0)".into() });
    }
    let ours = format!("v{LAYOUT_VERSION} hdr={} len={}", size_of::<WeightsHeader>(), ch.len);
    broadcast_service(node, &name, &ours, ch.max_actors, 2)
}

/// Creates or opens `navrl/{run_id}/eval-requests`: one publisher (the learner), a buffer of
/// `queue` requests per actor, no history (a restarted actor must not run a request meant for
/// its predecessor: the learner issues it anew).
pub fn eval_request_service(node: &IpcNode, ch: &EvalChannel) -> Result<EvalRequestService, OpenError> {
    let name = service_name(&ch.run_id, "eval-requests")?;
    if ch.weights_len == 0 || ch.queue == 0 {
        return Err(OpenError::InvalidSetting { name: name.to_string(), reason: "no weights (len 0) or no queue".into() });
    }
    let ours = format!("v{LAYOUT_VERSION} hdr={} len={} queue={}", size_of::<EvalRequestHeader>(), ch.weights_len, ch.queue);
    node.service_builder(&name)
        .publish_subscribe::<[f32]>()
        .user_header::<EvalRequestHeader>()
        .max_publishers(1)
        .max_subscribers(ch.max_actors + 2)
        .max_nodes(ch.max_actors + 2)
        .subscriber_max_buffer_size(ch.queue)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&layout_attribute(name.as_str(), &ours)?)
        .map_err(|e| map_pubsub(&name, &ours, e))
}

/// Creates or opens `navrl/{run_id}/eval-reports`: every actor publishes, the learner reads.
pub fn eval_report_service(node: &IpcNode, ch: &EvalChannel) -> Result<EvalReportService, OpenError> {
    let name = service_name(&ch.run_id, "eval-reports")?;
    if ch.max_episodes == 0 {
        return Err(OpenError::InvalidSetting { name: name.to_string(), reason: "no episodes (max_episodes 0)".into() });
    }
    let ours = format!("v{LAYOUT_VERSION} hdr={} rec={} max={}", size_of::<EvalReportHeader>(), size_of::<EvalEpisode>(), ch.max_episodes);
    node.service_builder(&name)
        .publish_subscribe::<[EvalEpisode]>()
        .user_header::<EvalReportHeader>()
        .max_publishers(ch.max_actors)
        .max_subscribers(1)
        .max_nodes(ch.max_actors + 2)
        .subscriber_max_buffer_size(ch.queue)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&layout_attribute(name.as_str(), &ours)?)
        .map_err(|e| map_pubsub(&name, &ours, e))
}
