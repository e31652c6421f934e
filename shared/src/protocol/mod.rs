//! Shared-memory transport between actor processes and the learner, on iceoryx2 0.10.
//!
//! The services of a run (see `services.rs`): actors publish trajectories and notify a "ready"
//! event; the learner blocks on that event, reads each trajectory in place and broadcasts
//! weights back, plus the list of views it keeps (actors send those as a hash only). Both
//! sides open every service through the same function and channel value.
//!
//! Layout: a trajectory is one fixed-length `[u8]` sample per (max_steps, height, width):
//! view slots (hash, bytes sent or not), `max_steps` step records, the goal view, then
//! `max_steps + 1` state views, with a [`TrajectoryHeader`] saying how many are valid (see
//! `messages.rs`). Actors fill a loan in
//! place step by step; the learner reads it without copying. Weights are an `[f32]` sample.
//!
//! Overflow: every service uses safe overflow and publishers never block. When the learner's
//! inbox is full the oldest trajectory is overwritten; the loss shows as gaps in per-actor
//! sequence numbers ([`TrajectorySubscriber::dropped`]). A dead or stalled learner therefore
//! never stalls an actor, and an actor that falls behind on weights only sees the newest.
//!
//! Evaluations: at each evaluation point the learner may hand one whole evaluation (its
//! weights, seed salt, split, episodes) to one local actor over `eval-requests`; the actor runs
//! it with [`crate::eval::evaluate`] and answers on `eval-reports` with one record per episode.
//!
//! Layout mismatches are caught twice: when opening (header type names carry the layout
//! version, the shape is a service attribute) and on every received header ([`check_layout`]).

mod actor_side;
mod error;
mod learner_side;
mod messages;
mod services;
pub mod secret;
pub mod validate;

pub use actor_side::{EvalReportPublisher, EvalRequest, EvalRequestSubscriber, LoanedTrajectory, TrajectoryPublisher, ViewCounts, WeightsSample, WeightsSubscriber};
pub use error::{LayoutError, OpenError, ReceiveError, SendError};
pub use learner_side::{ContentChecks, EvalReport, EvalReportSubscriber, EvalRequestPublisher, HeldViewsPublisher, ReceivedTrajectory, TrajectorySubscriber, WaitOutcome, WeightsPublisher};
pub use messages::{
    check_eval_report_layout, check_eval_request_layout, check_held_views_layout, check_layout, split_code, split_of, EvalEpisode, EvalReportHeader,
    EvalRequestHeader, EvalSpec, EVAL_REPORT_MAGIC, EVAL_REQUEST_MAGIC, check_weights_layout, monotonic_ns, trajectory_payload_len, HeldViewsHeader, TrajectoryHeader,
    Share, TrajectoryShape, ViewSlot, WeightsHeader, HELD_VIEWS_MAGIC, LAYOUT_VERSION, TRAJECTORY_MAGIC, VIEW_HASHED, VIEW_PIXELS, WEIGHTS_MAGIC,
};
pub use services::{
    eval_report_service, eval_request_service, EvalChannel, EvalReportService, EvalRequestService, broadcast_publisher, cleanup_stale, create_node, held_views_service, trajectory_ready_service, trajectory_service, weights_ready_service, weights_service,
    HeldViewsService, IpcNode, ReadyService, TrajectoryChannel, TrajectoryService, WeightsChannel, WeightsService,
};

pub mod channels;
mod sink;
pub use sink::IpcSink;
