//! Command line of `navrl-bridge`; its `actors` subcommand is what `./launch.sh --role actors`
//! runs.

use std::path::PathBuf;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::{actor_host, bench, certs, intrude};

#[derive(Debug, Parser)]
#[command(name = "navrl-bridge", version, about = "Relays a run's trajectories and weights between hosts over Zenoh")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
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
    #[command(override_usage = "./launch.sh --role actors [OPTIONS]\n       navrl-bridge actors [OPTIONS]")]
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
        /// Tests only: run `navrl-bridge hostile-source` processes instead of actors.
        #[arg(long, hide = true, conflicts_with = "synthetic")]
        hostile: bool,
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
pub struct SourceArgs {
    /// The run's resolved configuration.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The run whose services to join.
    #[arg(long)]
    pub run_id: String,
    /// The actor id to send as.
    #[arg(long)]
    pub actor_id: u32,
    /// The iceoryx2 domain to join (default: the run id).
    #[arg(long)]
    pub domain: Option<String>,
}

/// The parser `navrl-bridge` runs on its command line.
pub fn command() -> clap::Command {
    Cli::command()
}

/// Parses this process's arguments with [`command`], exiting with clap's message on bad input.
pub fn parse() -> Cli {
    Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_flag_a_user_can_see_has_help() {
        let mut cmd = command();
        cmd.build();
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            for arg in sub.get_arguments().filter(|a| !a.is_hide_set()) {
                let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
                assert!(!help.trim().is_empty(), "navrl-bridge {} {}: no help text", sub.get_name(), arg.get_id());
            }
        }
    }

    #[test]
    fn the_actors_usage_names_the_launch_command() {
        let mut cmd = command();
        let help = cmd.find_subcommand_mut("actors").unwrap().render_help().to_string();
        assert!(help.contains("./launch.sh --role actors [OPTIONS]"), "{help}");
        for flag in ["--connect", "--run-id", "--actors", "--actor-id-offset", "--host-tag", "--out", "--config", "--set"] {
            assert!(help.contains(flag), "{flag} listed:\n{help}");
        }
    }
}
