//! `navrl`: the library that the actor and learner binaries share — configuration, maps and
//! the navigation environment, the procedural renderer, the network and exploration policies.

pub mod acting;
pub mod children;
pub mod config;
pub mod env;
pub mod eval;
pub mod fsutil;
pub mod map;
pub mod model;
pub mod policy;
pub mod process;
pub mod profile;
pub mod protocol;
pub mod render;
pub mod trajectory;
pub mod viewstore;
