//! Thin entry point: parse, run, report the error once with its context.
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = learner::cli::Cli::parse();
    learner::init_tracing();
    match learner::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
