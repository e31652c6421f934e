//! Thin entry point: parse, run, report the error once with its context.
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = actor::Args::parse();
    let _tracing = navrl::process::init_tracing("actor");
    match actor::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("actor {}: error: {e:#}", args.actor_id);
            ExitCode::FAILURE
        }
    }
}
