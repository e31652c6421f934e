//! `navworld`: the navigation world on its own, without the agent or libtorch — maps (Town 02,
//! CARLA planner files, image datasets, generated towns), the procedural renderer and its
//! appearance conditions, the environment with its test splits, and the pooled view the
//! network sees. The agent (`navrl`, in `shared/`) and the Python package build on it.

pub mod config;
pub mod env;
pub mod hash;
pub mod map;
pub mod pooled;
pub mod profile;
pub mod render;
pub mod snapshot;
