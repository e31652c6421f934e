//! The learner: ACER updates over trajectories from actors, the paper's evaluation protocol,
//! and the commands around them (`train`, `render-map`, `town`, `sweep`, `report`, `eval`,
//! `bench`, `predict`).

pub mod cli;
pub mod acer;
pub mod bench;
pub mod commands;
pub mod distributed;
pub mod json;
pub mod optim;
pub mod predict;
pub mod replay;
pub mod report;
pub mod sweep;
pub mod train;
pub mod trained;

use anyhow::Result;

/// Runs one parsed command line.
pub fn run(cli: cli::Cli) -> Result<()> {
    train::work::mark_start();
    match cli.command {
        cli::Command::Train(args) => commands::train::run(&args),
        cli::Command::RenderMap(args) => commands::render_map::run(&args),
        cli::Command::Town(args) => commands::town::run(&args),
        cli::Command::Sweep(args) => commands::sweep::run(&args),
        cli::Command::Report(args) => commands::report::run(&args),
        cli::Command::Eval(args) => commands::eval::run(&args),
        cli::Command::Curves(args) => commands::curves::run(&args),
        cli::Command::Bench(args) => bench::run(&args),
        cli::Command::Predict(args) => commands::predict::run(&args),
        cli::Command::BenchPeer { what, address, trials } => bench::transport::peer(&what, &address, trials),
    }
}
