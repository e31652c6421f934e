//! `navrl-bridge`: carries one run's iceoryx2 services between hosts over Zenoh, so that actors
//! on other machines feed the learner. Thin entry point; see the modules:
//! [`learner_host`] (next to the learner), [`actor_host`] (on each actor host), [`bench`].

mod actor_host;
mod actors;
mod bench;
mod certs;
mod hostile;
mod intrude;
mod learner_host;
mod link;
mod local;
mod stats;
mod wire;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use navrl::config::Config;

#[derive(Debug, Parser)]
#[command(name = "navrl-bridge", version, about = "Relays a run's trajectories and weights between hosts over Zenoh")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// On the learner's host (the learner starts it when remote.listen is set): relay the run's
    /// services to actor hosts.
    Learner {
        /// The run id whose services to relay.
        #[arg(long, value_name = "ID")]
        run_id: String,
        /// The run's resolved configuration (RUN_DIR/config.toml); it is also served to actor hosts.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Zenoh endpoint to listen on, e.g. tls/0.0.0.0:7447 (repeatable; default: remote.listen).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Write the bridge's counters here as JSON (e.g. RUN_DIR/bridge.json).
        #[arg(long, value_name = "FILE")]
        stats: Option<PathBuf>,
    },
    /// On an actor host: join the run at the learner's host and run actors for it.
    Actors {
        /// Zenoh endpoint of the learner's host, e.g. tls/10.0.0.1:7447 (repeatable; default: remote.connect).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// The run to join (default: the one run the learner's host offers).
        #[arg(long, value_name = "ID")]
        run_id: Option<String>,
        /// Actor processes on this host (default: remote.actors).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
        actors: Option<u32>,
        /// First actor id of this host (default: remote.actor_id_offset); give each host its own range.
        #[arg(long, value_name = "K")]
        actor_id_offset: Option<u32>,
        /// Names this host's shared-memory domain and its presence on the link (default: its
        /// certificate's common name with TLS, its user name with a password, else the host name).
        #[arg(long, value_name = "TAG", value_parser = actor_host::parse_host_tag)]
        host_tag: Option<String>,
        /// Folder for the fetched config.toml and bridge.json (default: <run.out_root>/remote-<run id>-<tag>).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// This host's settings ([remote] section), layered over configs/default.toml (repeatable).
        #[arg(long = "config", value_name = "FILE")]
        configs: Vec<PathBuf>,
        /// Override one key of this host's settings, e.g. --set remote.actors=4 (repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
        /// Plain tcp/ endpoints with no authentication (remote.insecure = true): only on a
        /// network you trust.
        #[arg(long)]
        insecure: bool,
        /// Benchmark only: run `navrl-bridge bench-source` processes instead of actors.
        #[arg(long, hide = true)]
        synthetic: bool,
        /// Test only: try, as host TAG with its actor id ID, what access control must refuse.
        #[arg(long, hide = true, value_name = "TAG/ID", value_parser = intrude::parse_target)]
        intrude: Option<(String, u32)>,
    },
    /// Writes a CA and TLS key pairs for the learner's host and each actor host (PEM), with
    /// config layers that point at them (docs/security.md).
    Certs(certs::CertsArgs),
    /// Trajectories/s and bytes/s of actors through the bridge over a Zenoh TCP link on this
    /// machine, against the same actors on local iceoryx2.
    Bench(bench::BenchArgs),
    /// Benchmark only: an actor stand-in that sends full-length trajectories of constant bytes
    /// as fast as it can (takes the `actor` binary's flags).
    #[command(hide = true)]
    BenchSource(SourceArgs),
    /// Tests only: an actor stand-in that sends trajectories breaking each rule the learner
    /// checks, `--count` of each, then idles (takes the `actor` binary's flags).
    #[command(hide = true)]
    HostileSource {
        #[command(flatten)]
        source: SourceArgs,
        /// Trajectories sent for each rule broken.
        #[arg(long, default_value_t = 3)]
        count: u32,
    },
}

/// The `actor` binary's flags, taken by the actor stand-ins.
#[derive(Debug, clap::Args)]
struct SourceArgs {
    /// The run's resolved configuration.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The run whose services to join.
    #[arg(long)]
    run_id: String,
    /// The actor id to send as.
    #[arg(long)]
    actor_id: u32,
    /// The iceoryx2 domain to join (default: the run id).
    #[arg(long)]
    domain: Option<String>,
}

/// Number of f32 parameters of the run's model (the weights service's length).
pub(crate) fn weights_len(cfg: &Config) -> usize {
    let model = navrl::model::Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, tch::Device::Cpu);
    navrl::model::weights::flat_len(&model.vs)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let _tracing = navrl::process::init_tracing("bridge");
    let result = match cli.command {
        Command::Learner { run_id, config, listen, stats } => {
            learner_host::run(&learner_host::LearnerArgs { run_id, config, listen, stats })
        }
        Command::Actors { connect, run_id, actors, actor_id_offset, host_tag, out, configs, sets, insecure, synthetic, intrude } => {
            actor_host::run(&actor_host::ActorsArgs { connect, run_id, actors, actor_id_offset, host_tag, insecure, intrude, out, configs, sets, synthetic })
        }
        Command::Certs(a) => certs::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::BenchSource(s) => bench::source(&s.config, &s.run_id, s.domain.as_deref(), s.actor_id),
        Command::HostileSource { source: s, count } => hostile::run(&s.config, &s.run_id, s.domain.as_deref(), s.actor_id, count),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("navrl-bridge: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
