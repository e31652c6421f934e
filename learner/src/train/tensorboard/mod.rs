//! TensorBoard event files: the scalars of `metrics.csv` in the format `tensorboard --logdir`
//! reads, so training curves show while a run goes on.
//!
//! An event file is a sequence of TFRecords (see [`record`]), each holding one `Event`
//! protocol buffer (see [`proto`]): first the file version `brain.Event:2`, then one event per
//! evaluation with a `Summary` of `simple_value` scalars. Written here rather than through a
//! crate: the crates that exist generate their protobuf code with `protoc` at build time (a
//! system tool this project does not otherwise need), and the part TensorBoard needs for
//! scalars is small.

pub mod proto;
pub mod reader;
pub mod record;
pub mod writer;

pub use reader::{read_dir, read_file, ReadError};
pub use writer::{CreateError, EventWriter, WriteError};

/// The version string TensorBoard expects in a file's first event.
pub const FILE_VERSION: &str = "brain.Event:2";

/// One event of an event file.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Seconds since the Unix epoch when the event was written.
    pub wall_time: f64,
    /// The x of every scalar in the event (training episodes, for this project's runs).
    pub step: i64,
    pub payload: Payload,
}

/// What an event carries; the kinds this project writes, and `Other` for the rest.
#[derive(Clone, Debug, PartialEq)]
pub enum Payload {
    /// The file's first event.
    FileVersion(String),
    /// Scalars at `step`.
    Scalars(Vec<Scalar>),
    /// A `SessionLog` START: TensorBoard drops the events at or after this step read before
    /// it, which is how a resumed run forgets evaluations its checkpoint did not keep.
    SessionStart,
    /// An event with none of the fields above (written by another program).
    Other,
}

/// One named value (`Summary.Value` with `simple_value`).
#[derive(Clone, Debug, PartialEq)]
pub struct Scalar {
    pub tag: String,
    pub value: f32,
}
