//! Topological road maps: nodes are places where a lane arrives at an intersection, and each of
//! the three relative turns leads to another node or off the road.
//!
//! Maps come from CARLA planner files ([`planner`]), from the project's own TOML format
//! ([`dataset`], which also describes image datasets captured elsewhere), from the built-in
//! Town 02 ([`builtin`]), or from the seeded town generator ([`generate`]).

pub mod builtin;
pub mod dataset;
pub mod error;
pub mod generate;
pub mod geometry;
pub mod graph;
pub mod picture;
pub mod planner;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use error::MapError;
pub use geometry::{CameraPose, RoadGeometry, RoadSegment, Vec2};

/// Number of actions at every node.
pub const NUM_ACTIONS: usize = 3;

/// A relative turn at a junction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Action {
    Left = 0,
    Straight = 1,
    Right = 2,
}

impl Action {
    pub const ALL: [Action; NUM_ACTIONS] = [Action::Left, Action::Straight, Action::Right];

    pub fn index(self) -> usize {
        self as usize
    }
    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }
    pub fn name(self) -> &'static str {
        match self {
            Action::Left => "left",
            Action::Straight => "straight",
            Action::Right => "right",
        }
    }
    pub fn from_name(s: &str) -> Option<Action> {
        Action::ALL.into_iter().find(|a| a.name() == s)
    }
}

/// Where an action leads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// Index (not id) of the next node.
    Node(usize),
    Offroad,
}

/// Where a node's view comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum ViewSource {
    /// An image file, converted to grayscale and resized on load.
    Image(PathBuf),
    /// Rendered from the map's road geometry at the node's pose.
    Rendered,
}

#[derive(Clone, Debug, PartialEq)]
pub struct MapNode {
    /// The id the map file uses; nodes are addressed by index everywhere else.
    pub id: u32,
    pub name: Option<String>,
    pub pose: Option<CameraPose>,
    pub view: ViewSource,
    pub next: [Target; NUM_ACTIONS],
}

/// A validated map: at least two nodes, unique ids, targets resolved to indices.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    pub name: String,
    /// The file it was read from, or `builtin:<name>`; used in error messages.
    pub source: String,
    pub nodes: Vec<MapNode>,
    pub geometry: Option<RoadGeometry>,
}

impl Map {
    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
    pub fn next(&self, node: usize, action: Action) -> Target {
        self.nodes[node].next[action.index()]
    }
    /// Index of the node with map-file id `id`.
    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.nodes.iter().position(|n| n.id == id)
    }

    /// Loads `builtin:town02`, a generated town (`generate:NxM[:seed=S]`, see [`generate`]) or
    /// a file: `.toml` is the project's map format, any other extension a CARLA planner file.
    pub fn load(spec: &str) -> Result<Map, MapError> {
        if let Some(name) = spec.strip_prefix("builtin:") {
            return builtin::load(name);
        }
        if generate::is_spec(spec) {
            return generate::generate(&generate::TownSpec::parse(spec)?);
        }
        let path = Path::new(spec);
        if path.extension().is_some_and(|e| e == "toml") {
            dataset::load(path)
        } else {
            planner::load(path)
        }
    }

    /// Checks ids and targets and builds the map; shared by every loader so all of them reject
    /// the same mistakes with the same messages.
    pub(crate) fn from_parts(
        name: String,
        source: String,
        raw: Vec<RawNode>,
        geometry: Option<RoadGeometry>,
    ) -> Result<Map, MapError> {
        if raw.len() < 2 {
            return Err(MapError::TooFewNodes { file: source, count: raw.len() });
        }
        let mut index: HashMap<u32, usize> = HashMap::with_capacity(raw.len());
        for (i, n) in raw.iter().enumerate() {
            if index.insert(n.id, i).is_some() {
                return Err(MapError::DuplicateNode { file: source, id: n.id });
            }
        }
        let mut nodes = Vec::with_capacity(raw.len());
        for n in raw {
            let mut next = [Target::Offroad; NUM_ACTIONS];
            for (a, t) in n.next.iter().enumerate() {
                next[a] = match t {
                    RawTarget::Offroad => Target::Offroad,
                    RawTarget::Node(id) => match index.get(id) {
                        Some(&i) => Target::Node(i),
                        None => {
                            return Err(MapError::UnknownTarget {
                                file: source,
                                node: n.id,
                                action: Action::ALL[a].name(),
                                target: *id,
                            })
                        }
                    },
                };
            }
            if matches!(n.view, ViewSource::Rendered) && (geometry.is_none() || n.pose.is_none()) {
                return Err(MapError::NoView { file: source, node: n.id });
            }
            nodes.push(MapNode { id: n.id, name: n.name, pose: n.pose, view: n.view, next });
        }
        Ok(Map { name, source, nodes, geometry })
    }
}

/// A node as a loader reads it, before ids are resolved.
#[derive(Clone, Debug)]
pub(crate) struct RawNode {
    pub id: u32,
    pub name: Option<String>,
    pub pose: Option<CameraPose>,
    pub view: ViewSource,
    pub next: [RawTarget; NUM_ACTIONS],
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum RawTarget {
    Node(u32),
    Offroad,
}

#[cfg(test)]
mod tests;
