//! The learner: ACER updates over trajectories from actors, the paper's evaluation protocol,
//! and the commands around them (`train`, `render-map`, `sweep`, `report`, `eval`).

pub mod cli;
pub mod acer;
pub mod commands;
pub mod distributed;
pub mod optim;
pub mod replay;
pub mod report;
pub mod sweep;
pub mod train;
pub mod trained;

use anyhow::Result;

/// Runs one parsed command line.
pub fn run(cli: cli::Cli) -> Result<()> {
    match cli.command {
        cli::Command::Train(args) => commands::train::run(&args),
        cli::Command::RenderMap(args) => commands::render_map::run(&args),
        cli::Command::Sweep(args) => commands::sweep::run(&args),
        cli::Command::Report(args) => commands::report::run(&args),
        cli::Command::Eval(args) => commands::eval::run(&args),
    }
}

/// Logs to stderr, `RUST_LOG` overriding the default `info`.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
}
