//! Errors of map loading; every variant names the file and, where there is one, the node.

use std::path::PathBuf;

/// Why a map could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The map file (or a file it names) could not be read.
    #[error("{file}: cannot read: {source}")]
    Io { file: String, #[source] source: std::io::Error },
    /// A line of a CARLA planner file is not `x1,y1 x2,y2 length`.
    #[error("{file}:{line}: {message}")]
    PlannerLine { file: String, line: usize, message: String },
    /// The TOML map file is not valid TOML or a field has the wrong type.
    #[error("{file}: {message}")]
    Format { file: String, message: String },
    /// A node-level field is wrong (bad action name, bad target, missing id…).
    #[error("{file}: node {node}: {message}")]
    Node { file: String, node: String, message: String },
    /// Two nodes share an id.
    #[error("{file}: node {id}: duplicate node id")]
    DuplicateNode { file: String, id: u32 },
    /// An action leads to a node id that the map does not have.
    #[error("{file}: node {node}: action `{action}` leads to unknown node id {target}")]
    UnknownTarget { file: String, node: u32, action: &'static str, target: u32 },
    /// A map needs at least two nodes so that start and goal can differ.
    #[error("{file}: a map needs at least 2 nodes, found {count}")]
    TooFewNodes { file: String, count: usize },
    /// A node has neither an image nor a pose on a map with road geometry.
    #[error("{file}: node {node}: no `image`, and no road geometry and pose to render a view from")]
    NoView { file: String, node: u32 },
    /// A node's image file is missing or not a readable image.
    #[error("{file}: node {node}: image {}: {message}", image.display())]
    Image { file: String, node: u32, image: PathBuf, message: String },
    /// No start node can reach any other node, so no episode can be sampled.
    #[error("{file}: no (start, goal) pair is reachable; nothing to train on")]
    NoReachablePair { file: String },
    /// A `generate:` spec is not `generate:NxM[:seed=S]` with sizes in range.
    #[error("{spec}: {message}")]
    TownSpec { spec: String, message: String },
    /// No built-in map has that name.
    #[error("builtin:{name}: no such built-in map (available: town02)")]
    UnknownBuiltin { name: String },
}
