//! `navrl-bridge`: carries one run's iceoryx2 services between hosts over Zenoh, so that actors
//! on other machines feed the learner. See the modules: [`learner_host`] (next to the
//! learner), [`actor_host`] (on each actor host), [`bench`]; [`cli`] is the command line.

mod actor_host;
mod actors;
mod bench;
mod certs;
pub mod cli;
pub mod handshakes;
mod hostile;
mod intrude;
mod learner_host;
mod link;
mod local;
mod stats;
mod wire;

use navrl::config::Config;

use cli::Command;

/// Number of f32 parameters of the run's model (the weights service's length).
pub(crate) fn weights_len(cfg: &Config) -> usize {
    let model = navrl::model::Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, tch::Device::Cpu);
    navrl::model::weights::flat_len(&model.vs)
}

/// Runs one parsed command line.
pub fn run(cli: cli::Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Learner { run_id, config, listen, stats } => learner_host::run(&learner_host::LearnerArgs { run_id, config, listen, stats }),
        Command::Actors { connect, run_id, actors, actor_id_offset, host_tag, out, configs, sets, insecure, synthetic, hostile, intrude } => {
            actor_host::run(&actor_host::ActorsArgs { connect, run_id, actors, actor_id_offset, host_tag, insecure, intrude, out, configs, sets, synthetic, hostile })
        }
        Command::Certs(a) => certs::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::BenchSource(s) => bench::source(&s.config, &s.run_id, s.domain.as_deref(), s.actor_id),
        Command::HostileSource { source: s, count } => hostile::run(&s.config, &s.run_id, s.domain.as_deref(), s.actor_id, count),
    }
}
