//! The actor processes of an actor host: [`navrl::children::Children`] with ids
//! `offset..offset + n`, in the host's own iceoryx2 domain.

use std::path::PathBuf;

use anyhow::Result;

pub use navrl::children::Children as ActorSet;

/// The actor binary: `NAVRL_ACTOR_BIN`, else `actor` next to this binary.
pub fn actor_program() -> Result<PathBuf> {
    Ok(navrl::children::sibling_program("actor", "NAVRL_ACTOR_BIN")?)
}

/// Starts one actor per id; `args` come before `--actor-id ID`; `secret` names the services of
/// the domain they join (see `navrl::protocol::secret`).
pub fn start(program: PathBuf, args: Vec<String>, ids: Vec<u32>, secret: &str) -> Result<ActorSet> {
    Ok(ActorSet::actors(program, args, ids, navrl::protocol::secret::child_env(secret))?)
}
