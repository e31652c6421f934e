//! Maps compiled into the binaries, so a fresh clone trains with no data files.
//!
//! `town02.toml` was converted from CARLA's own planner file (committed beside it, MIT licence)
//! by [`super::planner`]; a test checks that the conversion still gives exactly this map.

use std::path::Path;

use super::{dataset, Map, MapError};

pub const TOWN02_TOML: &str = include_str!("../../maps/town02/town02.toml");
pub const TOWN02_PLANNER: &str = include_str!("../../maps/town02/Town02_planner.txt");

/// Loads a built-in map by name.
pub fn load(name: &str) -> Result<Map, MapError> {
    match name {
        "town02" => dataset::parse(TOWN02_TOML, "builtin:town02", Path::new("."), "town02"),
        other => Err(MapError::UnknownBuiltin { name: other.to_string() }),
    }
}
