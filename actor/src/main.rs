//! Thin entry point: parse, run, report the error once with its context.
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = actor::Args::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
    match actor::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("actor {}: error: {e:#}", args.actor_id);
            ExitCode::FAILURE
        }
    }
}
