//! Command-line interface of the learner binary (what `./launch.sh` runs). Usage lines and
//! help name the commands as `./launch.sh` takes them.

use std::path::PathBuf;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use navrl::config::{Config, ConfigError, ConfigLoader};

#[derive(Debug, Parser)]
#[command(name = "learner", bin_name = "./launch.sh", version, about = "ACER learner for multi-goal visual navigation (and the tools around it)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train an agent with the paper's protocol (what `./launch.sh` does without a command).
    #[command(override_usage = "./launch.sh [train] [OPTIONS]\n       ./launch.sh --role learner [--listen ENDPOINT]... [OPTIONS]")]
    Train(TrainArgs),
    /// Write every node's view as PNG, an overview picture and the map in the TOML map format.
    RenderMap(RenderMapArgs),
    /// Write a generated town (--map generate:NxM[:seed=S]) as a CARLA planner file.
    Town(TownArgs),
    /// Train the grid of settings (fusion x exploration x trust region x seeds) as child runs,
    /// then write their report (what `report` writes).
    Sweep(SweepArgs),
    /// Rebuild Table I, figures and REPORT.md from a sweep folder or a run folder (no training).
    Report(ReportArgs),
    /// Evaluate a trained agent (run folder or checkpoint) on the test protocol, on any map.
    Eval(EvalArgs),
    /// Learning curves of every test split (seen, unseen conditions, unseen goals) from a run's
    /// checkpoints, into its curves.csv (the report plots them).
    Curves(CurvesArgs),
    /// Measure transport, learner speed, scaling and the whole system; print ratios and write
    /// bench.json.
    Bench(BenchArgs),
    /// Predict the protocol's wall time from a single-process run's stage costs: checked
    /// against other runs (the error printed), and for more actor cores, a GPU, actor hosts.
    Predict(PredictArgs),
    /// The other side of a transport benchmark (started by `bench`).
    #[command(hide = true)]
    BenchPeer { what: String, address: String, trials: usize },
}

/// The parser `main` runs: [`Cli`]'s, with the list of the other commands and of the
/// multi-host roles under `train --help` (what `./launch.sh --help` shows).
pub fn command() -> clap::Command {
    let cmd = Cli::command();
    let mut text = String::from("Commands (each takes --help):\n");
    for sub in cmd.get_subcommands().filter(|c| !c.is_hide_set() && c.get_name() != "train") {
        let about = sub.get_about().map(|a| a.to_string()).unwrap_or_default();
        text.push_str(&format!("  ./launch.sh {:<11} {about}\n", sub.get_name()));
    }
    text.push_str(
        "\nActors on other machines, over Zenoh:\n  \
         ./launch.sh --role learner --listen tcp/0.0.0.0:7447 [training flags]\n      \
         this learner and its local actors, open to actor hosts (--listen repeatable; without it, remote.listen)\n  \
         ./launch.sh --role actors --connect tcp/HOST:7447 [--actors N] [--actor-id-offset K] [--run-id ID]\n      \
         actors on this host for the learner at HOST (all flags: ./launch.sh --role actors --help)",
    );
    cmd.mut_subcommand("train", |t| t.after_help(text))
}

/// Parses this process's arguments with [`command`], exiting with clap's message on bad input.
pub fn parse() -> Cli {
    Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit())
}

/// Where the configuration comes from; shared by every command.
#[derive(Debug, Args, Clone, Default)]
pub struct ConfigArgs {
    /// A TOML config layered over configs/default.toml (repeatable; later files win).
    #[arg(long = "config", value_name = "FILE")]
    pub configs: Vec<PathBuf>,
    /// Override one key, e.g. --set learner.trust_region=false (repeatable, applied last).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub sets: Vec<String>,
    /// The map: builtin:town02 (default), a .toml map file, a CARLA planner file, or a generated
    /// town, generate:NxM[:seed=S].
    #[arg(long, value_name = "FILE")]
    pub map: Option<String>,
}

impl ConfigArgs {
    /// Layers defaults, files, `--set` and `--map` into a validated configuration.
    pub fn resolve(&self) -> Result<Config, ConfigError> {
        let mut l = ConfigLoader::new();
        self.layer(&mut l)?;
        l.finish()
    }

    /// The same layers as flags for a child process (`learner train`, `navrl-bridge bench`): the
    /// files, the `--set`s, and the map as a last `--set env.map=…`, which is what `--map`
    /// means and which every program of the project accepts.
    pub fn to_flags(&self) -> Vec<String> {
        let mut v = Vec::new();
        for f in &self.configs {
            v.extend(["--config".to_string(), f.display().to_string()]);
        }
        for s in &self.sets {
            v.extend(["--set".to_string(), s.clone()]);
        }
        if let Some(m) = &self.map {
            v.extend(["--set".to_string(), format!("env.map={}", toml::Value::String(m.clone()))]);
        }
        v
    }

    /// Layers the files, then `--set`, then `--map` over whatever `l` already holds.
    pub fn layer(&self, l: &mut ConfigLoader) -> Result<(), ConfigError> {
        for f in &self.configs {
            l.file(f)?;
        }
        for s in &self.sets {
            l.set(s)?;
        }
        if let Some(m) = &self.map {
            let mut t = toml::Table::new();
            let mut env = toml::Table::new();
            env.insert("map".into(), toml::Value::String(m.clone()));
            t.insert("env".into(), toml::Value::Table(env));
            l.text(&t.to_string(), "--map")?;
        }
        Ok(())
    }
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Run environment, actor and learner in this one process (serial mode) instead of the
    /// distributed actor processes.
    #[arg(long)]
    pub local: bool,
    /// Actor processes to start (distributed mode; overrides distributed.actors).
    #[arg(long, value_name = "N", conflicts_with = "local")]
    pub actors: Option<u32>,
    /// Id naming the run's shared-memory services (default: a fresh random one). Two runs on
    /// one machine must use different ids.
    #[arg(long, value_name = "ID", value_parser = parse_run_id)]
    pub run_id: Option<String>,
    /// Run folder (default: <run.out_root>/<time>-<fusion>-<exploration>-<tr|notr>-s<seed>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long, requires = "out")]
    pub resume: bool,
    /// No progress bar (log lines only).
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct RenderMapArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Folder to write views/, overview.png and map.toml into.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write contact/nodeNNN.png per node: its reference view beside K views under drawn
    /// rendering conditions (the k-th, k = 1..K, drawn from seed node_id * 1000 + k, any
    /// family), three to a row at half size, each labelled with its family and seed.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub conditions: u32,
    /// Contact sheets only for these node ids, comma-separated (default: every node).
    #[arg(long, value_name = "LIST", value_delimiter = ',', requires = "conditions")]
    pub nodes: Option<Vec<u32>>,
}

#[derive(Debug, Args)]
pub struct TownArgs {
    /// The town: generate:NxM or generate:NxM:seed=S, N x M blocks with N and M in 2..=16
    /// (seed 1 when not given).
    #[arg(long, value_name = "SPEC")]
    pub map: String,
    /// The planner file to write (replaced whole if it exists).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Run ids name files in /dev/shm: letters, digits and `-` only, at most 40 characters.
fn parse_run_id(s: &str) -> Result<String, String> {
    if !s.is_empty() && s.len() <= 40 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
        Ok(s.to_string())
    } else {
        Err(format!("`{s}`: a run id is 1 to 40 letters, digits or `-`"))
    }
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Config layers and overrides passed to every run (the setting's own keys win).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// A `[sweep]` table narrowing or widening the grid (fusions, explorations, trust_region,
    /// seeds, maps); default: the paper's 3 x 3 x 2 settings.
    #[arg(long, value_name = "FILE")]
    pub grid: Option<PathBuf>,
    /// Seeds 1..=N per setting (default 3, or the grid file's); overrides the grid file.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: Option<u64>,
    /// Runs at once; each gets max(1, cores / P) learner threads.
    #[arg(long, value_name = "P", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub parallel: u32,
    /// Sweep folder: runs/<setting>-s<seed>/, logs/, config.toml, grid.toml (default: <run.out_root>/sweep).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// No progress bar (one line per run only).
    #[arg(long)]
    pub quiet: bool,
    /// Seconds between progress lines when stderr is not a terminal (a log file, a pipe).
    #[arg(long, value_name = "S", default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..))]
    pub progress_every: u64,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A sweep folder (with runs/) or a single run folder; the report is written into it.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A run folder (its latest checkpoint) or a checkpoint folder (checkpoints/epNNNNNNN).
    #[arg(long, value_name = "PATH")]
    pub checkpoint: PathBuf,
    /// The map to evaluate on (default: the run's; a file, builtin:town02 or generate:NxM[:seed=S]);
    /// views are built at the run's image size.
    #[arg(long, value_name = "FILE")]
    pub map: Option<String>,
    /// Episodes (default: the run's protocol.test_episodes, with the test's seed).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: Option<u32>,
    /// Change the world the agent is tested in, e.g. --set env.appearance=per_visit
    /// (repeatable; [env] except the image size, [render] and [protocol] keys: the network
    /// stays the run's).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub sets: Vec<String>,
    /// Which test: seen (training's conditions and goals), unseen_conditions (held-out
    /// conditions) or unseen_goals (the goals held out of training).
    #[arg(long, value_name = "SPLIT", value_parser = ["seen", "unseen_conditions", "unseen_goals"], default_value = "seen")]
    pub split: String,
    /// libtorch threads (default: the run's learner.threads). A thread count can change
    /// libtorch's rounding; evaluations on the actors run with distributed.actor_threads (1),
    /// so --threads 1 gives their bits.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: Option<u32>,
    /// Folder for eval.json and routes/ (default: <run folder>/eval).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct CurvesArgs {
    /// Run folders, or sweep folders (every run under runs/).
    #[arg(value_name = "DIR", required = true)]
    pub dirs: Vec<PathBuf>,
    /// Test episodes per split and checkpoint (default: the run's protocol.test_episodes,
    /// with the test's seed, so the last point is the run's own final test).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: Option<u32>,
    /// libtorch threads (default: the run's learner.threads, the bits of its final test).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: Option<u32>,
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Config layers and overrides for the compute, scaling and system benchmarks.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// What to measure: transport, compute, scaling, system, remote (actors across a Zenoh
    /// link, via navrl-bridge bench), render (the fast renderer beside the reference one, on
    /// the run's map and lens), protocol, or all (everything but protocol, the full
    /// 5000-episode run, which is asked for by name).
    #[arg(value_name = "WHAT", value_parser = ["transport", "compute", "scaling", "system", "remote", "render", "protocol", "all"], default_value = "all")]
    pub what: Vec<String>,
    /// Folder for bench.json, the benchmark's runs and traces (default: <run.out_root>/bench).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Repetitions of each timed operation (medians and spread are over these).
    #[arg(long, value_name = "N", default_value_t = 30, value_parser = clap::value_parser!(u64).range(5..))]
    pub trials: u64,
    /// Training episodes of each whole-system run (`system`).
    #[arg(long, value_name = "N", default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// `protocol`: instead of one distributed run, this many back-to-back pairs of the
    /// single-process and the distributed mode (2 actors), in alternating order, each pair's
    /// ratio printed; the runs are `<out>/pair<i>-local` and `<out>/pair<i>-2-actor`.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub pairs: u32,
    /// `protocol --pairs N`: pairs of this binary's single-process run against the
    /// single-process run of another learner binary (one built from an earlier commit, say),
    /// with the same config flags, in alternating order, each pair's ratio (its wall time over
    /// this one's) printed; the runs are `<out>/pair<i>-local` and `<out>/pair<i>-against-local`.
    #[arg(long, value_name = "LEARNER_BINARY")]
    pub against: Option<PathBuf>,
    /// `protocol --pairs N --against BIN`: both binaries run the distributed mode with this
    /// many actor processes instead of the single-process mode; the runs are
    /// `<out>/pair<i>-<A>-actor` and `<out>/pair<i>-against-<A>-actor`.
    #[arg(long, value_name = "A", value_parser = clap::value_parser!(u32).range(1..=64))]
    pub actors: Option<u32>,
    /// Seconds each actor-scaling measurement counts steps for (after 3 s of warm-up).
    #[arg(long, value_name = "S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub window: u64,
}

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// A finished single-process run (--local) of the world: its profile.json gives the costs.
    #[arg(long, value_name = "RUN_DIR")]
    pub calibrate: PathBuf,
    /// A finished run of the same world, any mode, to predict and compare (repeatable).
    #[arg(long, value_name = "RUN_DIR")]
    pub check: Vec<PathBuf>,
    /// Bandwidth of the link to actor hosts, MB/s (default: Zenoh TCP as `bench remote`
    /// measured it on 127.0.0.1 with 2 actors sending pooled views, docs/performance.md).
    #[arg(long, value_name = "MB_S", default_value_t = 420.0)]
    pub link_mb_s: f64,
    /// Training episodes of the predicted protocol (evaluations as the calibration run's
    /// protocol section sets them).
    #[arg(long, value_name = "N", default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// A GPU learner's FLOP/s, in TFLOP/s (default: an H100 SXM's published FP32 peak).
    #[arg(long, value_name = "TFLOPS", default_value_t = 67.0)]
    pub gpu_tflops: f64,
    /// Also write the calibration, checks and predictions as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_flag_of_every_command_has_help() {
        let mut cmd = command();
        cmd.build();
        let mut seen = 0;
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            for arg in sub.get_arguments().filter(|a| !a.is_hide_set()) {
                let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
                assert!(!help.trim().is_empty(), "./launch.sh {} {}: no help text", sub.get_name(), arg.get_id());
                seen += 1;
            }
        }
        assert!(seen > 30, "the commands' flags were walked ({seen})");
    }

    #[test]
    fn train_help_lists_its_flags_the_commands_and_the_roles() {
        let mut cmd = command();
        // Built, as parsing builds it: subcommands learn their parent's name for usage lines.
        cmd.build();
        let help = cmd.find_subcommand_mut("train").unwrap().render_long_help().to_string();
        for want in ["./launch.sh [train] [OPTIONS]", "--local", "--config", "--set", "--map", "--resume", "--out", "--actors", "--run-id", "--quiet"] {
            assert!(help.contains(want), "{want}:\n{help}");
        }
        for want in ["./launch.sh render-map", "./launch.sh town", "./launch.sh sweep", "./launch.sh report", "./launch.sh eval", "./launch.sh bench", "--role learner", "--role actors"] {
            assert!(help.contains(want), "{want}:\n{help}");
        }
        assert!(!help.contains("bench-peer"), "hidden commands stay hidden:\n{help}");
        let sweep = cmd.find_subcommand_mut("sweep").unwrap().render_help().to_string();
        assert!(sweep.contains("Usage: ./launch.sh sweep [OPTIONS]"), "{sweep}");
    }

    #[test]
    fn flags_for_a_child_resolve_to_the_same_config() {
        let dir = env!("CARGO_MANIFEST_DIR");
        let a = ConfigArgs {
            configs: vec![format!("{dir}/../tests/fixtures/configs/tiny.toml").into()],
            sets: vec!["model.fusion=hadamard".into()],
            map: Some(format!("{dir}/../world/maps/example/map.toml")),
        };
        let mut l = ConfigLoader::new();
        let flags = a.to_flags();
        for pair in flags.chunks(2) {
            match pair[0].as_str() {
                "--config" => l.file(std::path::Path::new(&pair[1])).map(|_| ()).unwrap(),
                "--set" => l.set(&pair[1]).map(|_| ()).unwrap(),
                other => panic!("unexpected flag {other}"),
            }
        }
        let child = l.finish().unwrap();
        let parent = a.resolve().unwrap();
        assert_eq!(child, parent);
        assert_eq!(child.model.fusion.name(), "hadamard");
        assert!(child.env.map.ends_with("example/map.toml"), "{}", child.env.map);
    }
}
