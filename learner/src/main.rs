//! Thin entry point: parse, run, report the error once with its context.
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = learner::cli::parse();
    let _tracing = navrl::process::init_tracing("learner");
    match learner::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // 130, as shells report a SIGINT, so scripts can tell an interruption from a failure.
            if e.downcast_ref::<learner::commands::train::Interrupted>().is_some() {
                ExitCode::from(130)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
