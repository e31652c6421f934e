//! `navrl-bridge`'s entry point: parse, run, report the error once with its context.

use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = bridge::cli::parse();
    let _tracing = navrl::process::init_tracing_with("bridge", bridge::handshakes::layer());
    match bridge::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("navrl-bridge: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
