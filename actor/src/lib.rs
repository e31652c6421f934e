//! The actor process: environment copies with the latest weights the learner broadcast,
//! acting with the configured exploration, writing each trajectory in place into shared memory.
//! Between steps it runs the evaluations the learner addresses to it (`eval-requests`), each
//! whole, with the request's weights in a network of its own, and reports the episodes.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;

use navrl::acting::{Actor, ActorSettings};
use navrl::config::ConfigLoader;
use navrl::env::{EnvSettings, World};
use navrl::model::{weights, Model};
use navrl::policy::ExplorationPolicy;
use navrl::protocol::{self, channels, EvalReportPublisher, EvalRequestSubscriber, IpcSink, LoanedTrajectory, TrajectoryPublisher, WeightsSubscriber};

#[derive(Debug, Parser)]
#[command(name = "actor", version, about = "Actor process of the distributed mode (started by the learner)")]
pub struct Args {
    /// The run's resolved configuration (RUN_DIR/config.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The run id that names the run's shared-memory services.
    #[arg(long)]
    pub run_id: String,
    #[arg(long)]
    pub actor_id: u32,
    /// The iceoryx2 domain to join (default: the run id). An actor host's bridge passes its
    /// own, so that its actors never meet the learner's host's through shared memory.
    #[arg(long, value_name = "ID")]
    pub domain: Option<String>,
}

/// Runs until SIGINT/SIGTERM (or the learner's death, which the kernel turns into SIGTERM).
pub fn run(args: &Args) -> Result<()> {
    let stop = navrl::process::stop_flag().context("installing signal handlers")?;
    let mut loader = ConfigLoader::new();
    loader.file(&args.config)?;
    let cfg = loader.finish()?;
    let span = tracing::info_span!("actor", id = args.actor_id);
    let _enter = span.enter();
    tch::set_num_threads(cfg.distributed.actor_threads.max(1) as i32);
    if cfg.distributed.idle_priority_actors {
        if let Err(e) = navrl::process::set_idle_priority() {
            tracing::warn!("cannot switch to SCHED_IDLE (distributed.idle_priority_actors): {e}");
        }
    }
    tch::manual_seed(cfg.run.seed as i64 + 1000 + args.actor_id as i64);
    let world = Arc::new(World::from_config(&cfg.world())?);
    // A learner that died during the start-up (SIGTERM through PR_SET_PDEATHSIG) is noticed
    // between its phases, not only once acting begins.
    if stop.load(Ordering::Relaxed) {
        return Ok(());
    }
    let world_map = world.map.clone();
    let device = tch::Device::Cpu;
    let model = Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, device);
    let weights_len = weights::flat_len(&model.vs);

    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = protocol::create_node(&format!("navrl-actor-{}", args.actor_id), &channels::domain(args.domain.as_deref().unwrap_or(&args.run_id))?)?;
    // The services' names carry the run's secret, which the parent passed in the environment.
    let scope = protocol::secret::scope(&args.run_id, &protocol::secret::secret_from_env()?);
    let tch_ = channels::trajectory_channel(&cfg, &scope);
    let publisher = TrajectoryPublisher::new(&node, &tch_, args.actor_id, cfg.actor.envs as usize)?;
    let mut weights_sub = WeightsSubscriber::new(&node, &channels::weights_channel(&cfg, &scope, weights_len))?;

    let settings = ActorSettings {
        actor_id: args.actor_id,
        envs: cfg.actor.envs,
        rollout_len: cfg.learner.rollout_len,
        // A restarted actor continues with fresh streams: mix in the start time.
        seed: cfg.run.seed ^ ((args.actor_id as u64 + 1) << 40) ^ std::process::id() as u64,
    };
    // Evaluations come from the learner, or on an actor host (its own domain) from the host's
    // bridge, which relays them from the learner's host.
    let mut evals = if cfg.distributed.eval_on_actors {
        let ch = channels::eval_channel(&cfg, &scope, weights_len);
        Some(EvalServer {
            requests: EvalRequestSubscriber::new(&node, &ch, args.actor_id)?,
            reports: EvalReportPublisher::new(&node, &ch, args.actor_id)?,
            model: None,
            world: world.clone(),
            served: 0,
        })
    } else {
        None
    };
    let mut actor: Actor<LoanedTrajectory> =
        Actor::new(world, EnvSettings::from_config(&cfg.world()), settings, ExplorationPolicy::new(cfg.exploration.clone()), model, device);

    // Wait for the learner's first weights: acting with random weights would waste the data.
    let deadline = Instant::now() + Duration::from_secs(cfg.distributed.connect_timeout_s as u64);
    let mut refused_weights = 0u64;
    let (mut episodes, mut quota) = loop {
        if let Some(w) = checked_latest(&mut weights_sub, &mut refused_weights)? {
            actor.set_weights(w.as_slice(), w.version())?;
            break (w.episodes(), w.share());
        }
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("no weights from the learner of run {} within {} s (distributed.connect_timeout_s)", args.run_id, cfg.distributed.connect_timeout_s);
        }
        weights_sub.wait(Duration::from_millis(50))?;
    };
    tracing::info!(version = actor.version(), "acting");
    let started = Instant::now();
    let mut sink = IpcSink::new(&publisher);
    // The share of each version is the learner's (the weights header): it grows while another
    // actor evaluates, so that the learner's on-policy batch stays whole. With shares ahead the
    // actor keeps acting on its weights while the learner trains on the share before
    // (round.rs); it waits once it is that far ahead. The learner's split of the cores sets
    // the shares ahead per publication (distributed.auto_split).
    let mut sent_at_version = 0;
    let mut shares_announced = 0;
    let mut pickup = Pickups::default();
    while !stop.load(Ordering::Relaxed) {
        // Evaluations run between steps, to completion; the training weights stay as they are.
        if let Some(e) = evals.as_mut() {
            e.serve(&cfg)?;
        }
        // New weights are taken between steps, never mid-step.
        if let Some(w) = checked_latest(&mut weights_sub, &mut refused_weights)? {
            if w.version() != actor.version() {
                navrl::stage!("weights_load", actor.set_weights(w.as_slice(), w.version()))?;
                pickup.record(w.age_ns());
                episodes = w.episodes();
                quota = w.share();
                sent_at_version = sink.sent;
                shares_announced = 0;
            } else if w.share() != quota {
                // The same weights with a larger share: another actor began an evaluation.
                quota = w.share();
                shares_announced = (sink.sent - sent_at_version).checked_div(quota.trajectories as u64).unwrap_or(0);
            }
        }
        // Everything this version may act is sent (never, when actors do not wait: quota 0).
        if quota.trajectories > 0 && sink.sent - sent_at_version >= quota.allowance() {
            // Ahead of the learner: wait for the next version rather than act on stale weights.
            // Blocked in the kernel on the weights event, not polling: the learner's threads
            // get the core.
            navrl::stage!("wait_for_weights", weights_sub.wait(Duration::from_millis(100)))?;
            continue;
        }
        actor.step(episodes, &mut sink)?;
        // One wake-up per share: the learner trains only once every actor's share is in.
        let shares = (sink.sent - sent_at_version).checked_div(quota.trajectories as u64).unwrap_or(0);
        if quota.trajectories == 0 || shares > shares_announced {
            sink.notify()?;
            shares_announced = shares;
        }
    }
    let (full, hashed) = publisher.view_counts();
    tracing::info!(sent = sink.sent, unheard = sink.unheard, views_full = full, views_as_hash = hashed, refused_weights, "stopping");
    // The run folder holds the config; the learner's bench and report read this table.
    if let Some(dir) = args.config.parent() {
        let path = dir.join(format!("profile-actor-{}.json", args.actor_id));
        let measures = serde_json::json!({
            "weights_pickup_ms": pickup.summary(),
            "views_sent_full": full,
            "views_sent_as_hash": hashed,
            "weights_refused": refused_weights,
            "evaluations": evals.as_ref().map_or(0, |e| e.served),
            "draws": actor.draws().to_json(&world_map),
        });
        if let Err(e) = navrl::profile::write_with(&path, started.elapsed().as_secs_f64(), measures) {
            tracing::warn!("cannot write {}: {e}", path.display());
        }
    }
    Ok(())
}

/// Runs the evaluations addressed to this actor.
struct EvalServer {
    requests: EvalRequestSubscriber,
    reports: EvalReportPublisher,
    /// The network evaluations load their weights into, made at the first request.
    model: Option<Model>,
    world: Arc<World>,
    served: u64,
}

impl EvalServer {
    /// Runs every waiting request for this actor: the very evaluation the learner would run
    /// itself (`navrl::eval::evaluate`, same settings), then the report.
    fn serve(&mut self, cfg: &navrl::config::Config) -> Result<()> {
        loop {
            let req = match self.requests.next() {
                Ok(Some(r)) => r,
                Ok(None) => return Ok(()),
                Err(e @ (protocol::ReceiveError::Layout { .. } | protocol::ReceiveError::NonFiniteWeights { .. })) => {
                    tracing::warn!("{e}; evaluation request refused");
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let s = req.spec;
            let device = tch::Device::Cpu;
            let model = self.model.get_or_insert_with(|| Model::new(&cfg.model, cfg.env.image_height, cfg.env.image_width, device));
            weights::load_flat(&model.vs, req.weights())?;
            drop(req);
            let settings = navrl::eval::EvalSettings {
                episodes: s.episodes,
                greedy: s.greedy,
                seed: navrl::env::episodes::eval_seed(cfg.run.seed, s.salt),
                split: s.split,
                threads: cfg.protocol.eval_threads(),
            };
            let t = Instant::now();
            let r = navrl::stage!("evaluation", navrl::eval::evaluate(&model.net, &self.world, EnvSettings::from_config(&cfg.world()), settings, device));
            self.reports.publish(s.request_id, &r)?;
            self.served += 1;
            tracing::debug!(request = s.request_id, at = s.at_episodes, version = s.weights_version, seconds = t.elapsed().as_secs_f64(), "evaluation reported");
        }
    }
}

/// The newest weights, or `None` when none arrived or the newest were refused (another layout,
/// or a value that is not finite): the actor goes on with the weights it has.
fn checked_latest(sub: &mut WeightsSubscriber, refused: &mut u64) -> Result<Option<protocol::WeightsSample>> {
    match sub.latest() {
        Ok(w) => Ok(w),
        Err(e @ (protocol::ReceiveError::Layout { .. } | protocol::ReceiveError::NonFiniteWeights { .. })) => {
            *refused += 1;
            tracing::warn!("{e}; keeping the previous weights");
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

/// How long new weights took to reach this actor: from the learner's publication to the
/// actor acting with them (woken, received, loaded).
#[derive(Default)]
struct Pickups {
    ms: Vec<f64>,
}

impl Pickups {
    fn record(&mut self, age_ns: u64) {
        self.ms.push(age_ns as f64 * 1e-6);
    }

    fn summary(&self) -> serde_json::Value {
        let mut v = self.ms.clone();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize] };
        let mean = if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        serde_json::json!({"count": v.len(), "mean": mean, "median": q(0.5), "p90": q(0.9), "p99": q(0.99), "max": q(1.0)})
    }
}
