//! Thin entry point: parse, run, report the error once with its context.
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = actor::Args::parse();
    navrl::process::init_tracing();
    match actor::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("actor {}: error: {e:#}", args.actor_id);
            ExitCode::FAILURE
        }
    }
}
