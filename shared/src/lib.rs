//! `navrl`: the agent's library that the actor and learner binaries share — configuration, the
//! network and exploration policies, acting, evaluation and the transport. The world it acts in
//! (maps, renderer, environment) is the `navworld` crate (`world/`), re-exported here.

pub mod acting;
pub mod children;
pub mod config;
pub mod eval;
pub mod fsutil;
pub mod model;
pub mod policy;
pub mod process;
pub mod profile;
pub mod protocol;
pub mod trajectory;
pub mod viewstore;

pub use navworld::{env, map, render, snapshot, stage};
