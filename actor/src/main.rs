//! The actor process of the distributed mode. Until that mode lands, actors run inside the
//! learner process (`./launch.sh --local`); this binary says so rather than pretending.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("actor: the distributed actor-learner mode is not implemented yet; run ./launch.sh --local (single process)");
    ExitCode::from(2)
}
