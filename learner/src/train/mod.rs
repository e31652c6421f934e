//! The learner side of training, shared by the single-process mode and the distributed
//! learner: take in trajectories, run one on-policy plus `replay_ratio` replay updates per
//! iteration, evaluate on the paper's schedule, write metrics and checkpoints.

pub mod checkpoint;
pub mod metrics;
mod state;
pub mod tensorboard;
pub mod work;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson};
use serde::Serialize;
use tch::Device;

use navrl::config::Config;
use navrl::env::{EnvSettings, Split, World};
use navrl::eval::{evaluate, EvalResult, EvalSettings, EvalSummary};
use navrl::trajectory::TrajectoryView;

use crate::acer::{Acer, UpdateStats};
use crate::replay::Replay;
use checkpoint::Progress;
use metrics::MetricsWriter;

/// Sums of update statistics between two evaluations.
#[derive(Default)]
struct Accum {
    n: f64,
    policy: f64,
    bias: f64,
    value: f64,
    entropy: f64,
    kl: f64,
    grad_norm: f64,
    projected: f64,
    /// The `[augment]` terms' sums and the updates that computed them.
    drac: (f64, f64),
    same_place: (f64, f64),
}

impl Accum {
    fn add(&mut self, s: &UpdateStats) {
        if s.skipped {
            return;
        }
        self.n += 1.0;
        self.policy += s.loss_policy;
        self.bias += s.loss_bias;
        self.value += s.loss_value;
        self.entropy += s.entropy;
        self.kl += s.kl_avg;
        self.grad_norm += s.grad_norm;
        self.projected += s.projected;
        if let Some(x) = s.loss_drac {
            self.drac = (self.drac.0 + x, self.drac.1 + 1.0);
        }
        if let Some(x) = s.loss_same_place {
            self.same_place = (self.same_place.0 + x, self.same_place.1 + 1.0);
        }
    }
    fn mean(&self, x: f64) -> f64 {
        if self.n > 0.0 {
            x / self.n
        } else {
            f64::NAN
        }
    }
    /// The mean of a term over the updates that computed it; NaN where none did (the lever is off).
    fn mean_of(x: (f64, f64)) -> f64 {
        if x.1 > 0.0 {
            x.0 / x.1
        } else {
            f64::NAN
        }
    }
}

/// The latest evaluation, for the progress display.
#[derive(Clone, Copy, Debug, Default)]
pub struct EvalSnapshot {
    pub success: f64,
    pub mean_return: f64,
}

/// Counters of the distributed transport, set by its driver (zero in local mode).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TransportStats {
    /// Trajectories lost to a full learner inbox.
    pub dropped: u64,
    pub actor_restarts: u64,
    /// Times an actor became a straggler (distributed.straggler_timeout_s).
    pub stragglers: u64,
    /// Trajectories refused because they named a view by hash that the learner does not keep.
    pub unknown_views: u64,
}

/// What arrived from one actor.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ActorStats {
    pub trajectories: u64,
    pub min_version: u64,
    pub max_version: u64,
}

#[derive(Serialize)]
pub struct Summary {
    pub test_success_rate: f64,
    /// A uniformly random policy's success on the same test episodes and rule
    /// (`navrl::env::chance`): what `test_success_rate` is to be read against.
    pub test_chance_success_rate: f64,
    pub test_mean_return: f64,
    pub test_mean_length: f64,
    pub test_episodes: usize,
    pub train_episodes: u64,
    pub env_steps: u64,
    pub learner_updates: u64,
    pub skipped_updates: u64,
    pub wall_seconds: f64,
    pub best_eval_success: f64,
    pub fusion: String,
    pub exploration: String,
    pub trust_region: bool,
    pub seed: u64,
    pub map: String,
    /// Per actor id: trajectories received and the policy versions they acted with.
    pub actors: std::collections::BTreeMap<u32, ActorStats>,
    pub transport: TransportStats,
    /// Trajectories refused before they could reach the replay (distributed mode), by reason
    /// and by actor id (see `navrl::protocol::validate`).
    pub refused: navrl::protocol::validate::RefusalCounts,
    /// Mean policy lag over the whole run: the learner's version at a trajectory's on-policy
    /// update minus the version it was acted with.
    pub policy_lag_mean: f64,
    /// The replay buffer's memory at the end (pixels, inputs and step records), MB.
    pub replay_memory_mb: f64,
    /// The learner process's peak resident memory (VmHWM), MB; 0 where /proc is missing.
    pub peak_rss_mb: f64,
    /// Trajectories that arrived after `train_episodes` were done, left out of training.
    pub trajectories_after_end: u64,
    /// `env.appearance` of the run.
    pub appearance: String,
    /// How success was judged.
    pub success_rule: String,
    /// The test on held-out conditions (a world whose pictures vary), beside the main test on
    /// training's conditions and goals.
    pub test_unseen_conditions: Option<SplitResult>,
    /// The test on held-out goals (when `env.held_out_goals` holds some out).
    pub test_unseen_goals: Option<SplitResult>,
    /// Map-file ids of the nodes never a goal in training.
    pub held_out_goals: Vec<u32>,
    /// The CPU seconds of all the run's processes over the cores, beside the wall time, since
    /// this process started ([`work`]).
    pub work: work::WorkFloor,
    /// The learner's threads and the actors' shares ahead the run used longest (the
    /// single-process mode's: `learner.threads` and 0).
    pub split: navrl::config::CoreSplit,
    /// Seconds in each split the distributed mode used (`distributed.auto_split` switches).
    pub split_uses: Vec<crate::distributed::chooser::Use>,
    /// The distributed mode's probes of the candidate splits, with what each cost per update.
    pub split_probes: Vec<crate::distributed::chooser::Probe>,
    /// What training and each test drew: condition families, seed range, goals (training's
    /// only in the single-process mode; the actors' profiles hold theirs).
    pub draws: std::collections::BTreeMap<String, serde_json::Value>,
}

/// A metrics row's columns that do not come from its evaluation, taken at the evaluation
/// point (the distributed mode writes the row once the evaluation's report is in).
#[derive(Clone, Debug, PartialEq)]
pub struct RowStats {
    /// The training-episode count the row stands for.
    pub at: u64,
    /// Every column after the evaluation's four, in metrics order.
    tail: Vec<f64>,
}

impl RowStats {
    /// A row with made-up columns, for tests of what orders rows.
    pub fn for_test(at: u64) -> RowStats {
        RowStats { at, tail: Vec::new() }
    }

    /// A row from its point and its columns beyond the evaluation (a checkpoint's `evals.bin`).
    pub fn from_parts(at: u64, tail: Vec<f64>) -> RowStats {
        RowStats { at, tail }
    }

    /// The row's columns beyond its evaluation, in metrics order.
    pub fn tail(&self) -> &[f64] {
        &self.tail
    }
}

/// The final tests' results: training's split, and the held-out splits the world has.
pub struct FinalTests {
    pub seen: EvalSummary,
    pub unseen_conditions: Option<EvalSummary>,
    pub unseen_goals: Option<EvalSummary>,
}

/// The result of one test split.
#[derive(Clone, Debug, Serialize)]
pub struct SplitResult {
    pub success_rate: f64,
    /// A uniformly random policy's success on the same episodes and rule.
    pub chance_success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
    pub episodes: usize,
}

/// This process's peak resident set size in MB, from /proc/self/status.
pub fn peak_rss_mb() -> f64 {
    status_mb("VmHWM:")
}

/// Hands the free pages of glibc's heap back to the system. Batches of ever-changing shapes
/// (their count of distinct views varies) leave freed blocks that glibc keeps: on a `per_visit`
/// world the learner's heap held 1.7 GB of which about 0.1 GB was in use by episode 800, and
/// `malloc_trim` gave 1.5 GB of it back. Called at each evaluation, it keeps the resident memory
/// near what is in use; it changes no allocation's contents, so no result.
fn release_free_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free pages of the allocator's own heaps to the kernel.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// This process's resident set size now, in MB (`perf/rss_mb`).
pub fn rss_mb() -> f64 {
    status_mb("VmRSS:")
}

/// A `kB` line of /proc/self/status in MB; 0 where /proc is missing.
fn status_mb(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with(field)).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok()))
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}

pub struct Trainer {
    pub cfg: Config,
    world: Arc<World>,
    pub acer: Acer,
    replay: Replay,
    rng: ChaCha8Rng,
    pub progress: Progress,
    /// Trajectories received since the last on-policy update.
    pending: usize,
    onpolicy_batch: usize,
    /// The split of the cores the run used longest, each split's time and the probes
    /// (`summary.json` records them).
    split: navrl::config::CoreSplit,
    split_uses: Vec<crate::distributed::chooser::Use>,
    split_probes: Vec<crate::distributed::chooser::Probe>,
    accum: Accum,
    train_returns: Vec<f32>,
    train_successes: Vec<bool>,
    lag_sum: f64,
    lag_n: f64,
    lag_max: u64,
    lag_min: u64,
    /// Updates and wall time at the previous evaluation row, for the update rate.
    last_row: (u64, f64),
    /// Opened by [`open_metrics`](Self::open_metrics).
    metrics: Option<MetricsWriter>,
    /// The checkpoint's episode count on resume: metrics.csv keeps the rows up to it.
    resume_at: Option<u64>,
    run_dir: PathBuf,
    started: Instant,
    wall_offset: f64,
    pub last_eval: Option<EvalSnapshot>,
    best_eval_success: f64,
    pub transport: TransportStats,
    pub refused: navrl::protocol::validate::RefusalCounts,
    actors: std::collections::BTreeMap<u32, ActorStats>,
    lag_total: (f64, f64),
    device: Device,
    /// What the training environments drew, when the trainer can see them (single process).
    pub train_draws: Option<navrl::env::DrawLog>,
    /// Trajectories that arrived after the protocol's episodes were done.
    after_end: u64,
    /// The resumed checkpoint's evaluations still out, until the distributed mode takes them.
    restored_evals: Vec<crate::distributed::pending::PendingRow>,
    /// The single-process mode's actor state, for the next checkpoint to hold.
    actor_state: Option<Vec<u8>>,
    /// The resumed checkpoint's actor state (`actor.bin`) and its path, for the caller's actor.
    restored_actor: Option<(PathBuf, Vec<u8>)>,
}

impl Trainer {
    /// A trainer writing into `run_dir` (which exists and holds config.toml); `resume` loads
    /// the latest checkpoint.
    pub fn new(cfg: Config, world: Arc<World>, run_dir: &Path, resume: bool, device: Device) -> Result<Trainer> {
        let mut acer = Acer::new(&cfg, device);
        let loaded = if resume { Some(checkpoint::load_latest(run_dir, &mut acer)?) } else { None };
        let progress = match &loaded {
            Some(l) => l.progress,
            None => Progress { next_eval: cfg.protocol.eval_every, next_checkpoint: cfg.protocol.checkpoint_every, ..Default::default() },
        };
        // A resumed run goes on with the transforms and pairs of the updates it has not made.
        acer.draws_from(progress.updates + progress.skipped_updates);
        if cfg.augment.same_place_weight > 0.0 {
            let pictures = crate::acer::same_place::PlacePictures::of(&world).with_context(|| {
                format!("augment.same_place_weight = {}: {} has fewer than two training goals with two training pictures each", cfg.augment.same_place_weight, cfg.env.map)
            })?;
            let inputs = navrl::model::NodeInputs::new(&world.views, cfg.model.downsample);
            acer.set_places(crate::acer::Places { pictures, inputs });
        }
        let replay = Replay::new(cfg.learner.replay_capacity as usize, acer.model.net.input_shape());
        let rng = ChaCha8Rng::seed_from_u64(cfg.run.seed ^ 0x5EED ^ progress.episodes);
        let mut trainer = Trainer {
            world,
            acer,
            replay,
            rng,
            wall_offset: progress.wall_seconds,
            progress,
            pending: 0,
            onpolicy_batch: cfg.learner.batch_trajectories as usize,
            split: cfg.core_split(true),
            split_uses: Vec::new(),
            split_probes: Vec::new(),
            accum: Accum::default(),
            train_returns: Vec::new(),
            train_successes: Vec::new(),
            lag_sum: 0.0,
            lag_n: 0.0,
            lag_max: 0,
            lag_min: u64::MAX,
            last_row: (progress.updates, progress.wall_seconds),
            run_dir: run_dir.to_path_buf(),
            started: Instant::now(),
            last_eval: None,
            best_eval_success: 0.0,
            transport: TransportStats::default(),
            refused: Default::default(),
            actors: Default::default(),
            lag_total: (0.0, 0.0),
            device,
            train_draws: None,
            after_end: 0,
            restored_evals: Vec::new(),
            actor_state: None,
            restored_actor: None,
            metrics: None,
            resume_at: None,
            cfg,
        };
        trainer.resume_at = resume.then_some(progress.episodes);
        if let Some(l) = &loaded {
            trainer.restore(l)?;
        }
        Ok(trainer)
    }

    /// Opens metrics.csv (on resume: cut back to the checkpoint's rows) and the TensorBoard
    /// file. Called once the caller's own state is restored too, so that a checkpoint that
    /// does not fit the configuration leaves the run folder as it was.
    pub fn open_metrics(&mut self) -> Result<()> {
        self.metrics = Some(MetricsWriter::open(&self.run_dir, self.resume_at)?);
        Ok(())
    }

    /// Restores the trainer's state and the replay from a loaded checkpoint; a checkpoint
    /// without them (an earlier layout) continues from its weights and counters alone.
    fn restore(&mut self, l: &checkpoint::Loaded) -> Result<()> {
        let at = |f: &str| l.dir.join(f).display().to_string();
        match l.file(checkpoint::TRAINER)? {
            Some(b) => self.load_state(&b).with_context(|| at(checkpoint::TRAINER))?,
            None => tracing::warn!("{} has no {}: the run continues from the weights and counters, not exactly", l.dir.display(), checkpoint::TRAINER),
        }
        let started = Instant::now();
        match l.file(checkpoint::REPLAY)? {
            Some(b) => {
                self.replay.load_bytes(&b).with_context(|| at(checkpoint::REPLAY))?;
                tracing::info!(trajectories = self.replay.len(), mb = format!("{:.1}", b.len() as f64 / 1e6), seconds = format!("{:.2}", started.elapsed().as_secs_f64()), "loaded the replay buffer");
            }
            None => {
                tracing::warn!("{} holds no replay buffer (written with learner.checkpoint_replay = false): the resumed run starts with an empty one", l.dir.display());
                self.pending = 0;
            }
        }
        self.restored_actor = l.file(checkpoint::ACTOR)?.map(|b| (l.dir.join(checkpoint::ACTOR), b));
        if let Some(b) = l.file(checkpoint::EVALS)? {
            let len = navrl::model::weights::flat_len(&self.acer.model.vs);
            let rows = crate::distributed::pending::decode(&b, len, crate::distributed::pending::row_columns()).with_context(|| at(checkpoint::EVALS))?;
            // Their rows are written again, with the same figures, even where one reached
            // metrics.csv before the learner died.
            if let Some(first) = rows.first() {
                self.resume_at = self.resume_at.map(|r| r.min(first.row.at.saturating_sub(1)));
                tracing::info!(points = ?rows.iter().map(|p| p.row.at).collect::<Vec<_>>(), "evaluations still out at the checkpoint are issued again with the weights of their points");
            }
            self.restored_evals = rows;
        }
        Ok(())
    }

    /// The resumed checkpoint's evaluations still out (`evals.bin`), once.
    pub fn take_restored_evals(&mut self) -> Vec<crate::distributed::pending::PendingRow> {
        std::mem::take(&mut self.restored_evals)
    }

    /// The resumed checkpoint's actor state (`actor.bin`) and its path, once.
    pub fn take_restored_actor(&mut self) -> Option<(PathBuf, Vec<u8>)> {
        self.restored_actor.take()
    }

    /// Gives the next checkpoint the single-process mode's actor state to hold.
    pub fn set_actor_state(&mut self, bytes: Vec<u8>) {
        self.actor_state = Some(bytes);
    }

    /// Whether the next [`periodic`](Self::periodic) writes a checkpoint.
    pub fn checkpoint_is_due(&self) -> bool {
        self.progress.episodes >= self.progress.next_checkpoint
    }

    pub fn done(&self) -> bool {
        self.progress.episodes >= self.cfg.protocol.train_episodes
    }

    pub fn wall_seconds(&self) -> f64 {
        self.wall_offset + self.started.elapsed().as_secs_f64()
    }

    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    /// The view store, for the distributed mode's views-held list.
    pub fn views_mut(&mut self) -> &mut navrl::viewstore::ViewStore {
        &mut self.replay.store
    }

    /// Takes in one trajectory. Once `protocol.train_episodes` episodes have ended, the
    /// protocol's count is met exactly: trajectories still in flight (episodes the actors were
    /// in the middle of) are neither counted nor trained on, only tallied.
    pub fn ingest(&mut self, t: &impl TrajectoryView) {
        let meta = t.meta();
        if self.done() {
            self.after_end += 1;
            return;
        }
        tracing::debug!(actor = meta.actor_id, seq = meta.seq, version = meta.policy_version, steps = t.len(), "received trajectory");
        if let Err(e) = navrl::stage!("replay_insert", self.replay.insert(t)) {
            // Cannot happen with this binary's actors (they name only views the learner
            // announced, which it never lets go of); counted and logged should it ever.
            self.transport.unknown_views += 1;
            tracing::error!(actor = meta.actor_id, seq = meta.seq, "refused a trajectory: {e}");
            return;
        }
        let a = self.actors.entry(meta.actor_id).or_insert(ActorStats { trajectories: 0, min_version: u64::MAX, max_version: 0 });
        a.trajectories += 1;
        a.min_version = a.min_version.min(meta.policy_version);
        a.max_version = a.max_version.max(meta.policy_version);
        self.progress.env_steps += t.len() as u64;
        if meta.episode.ended != 0 {
            self.progress.episodes += 1;
            self.train_returns.push(meta.episode.episode_return);
            self.train_successes.push(meta.episode.success != 0);
        }
        self.pending += 1;
    }

    /// Enough new trajectories for an on-policy update.
    pub fn ready(&self) -> bool {
        self.pending >= self.onpolicy_batch
    }

    /// Trajectories received since the last on-policy update.
    pub fn pending(&self) -> usize {
        self.pending
    }

    /// Sets how many new trajectories make an on-policy batch (the distributed mode lowers it
    /// to what its actors send per weights version).
    pub fn set_onpolicy_batch(&mut self, n: usize) {
        self.onpolicy_batch = n.max(1);
    }

    /// The splits of the cores a distributed run used, for `summary.json`.
    pub fn set_splits(&mut self, chooser: &crate::distributed::chooser::SplitChooser, now: std::time::Instant) {
        self.split = chooser.most_used(now);
        self.split_uses = chooser.uses(now);
        self.split_probes = chooser.probes().to_vec();
    }

    /// One on-policy update on the newest trajectories, then the replay updates.
    pub fn train_iteration(&mut self) -> Result<()> {
        // The oldest `onpolicy_batch` of the pending trajectories, so that when actors run
        // ahead every trajectory still gets exactly one on-policy update and the updates per
        // episode stay those of the single-process mode.
        let pending = self.pending.min(self.replay.len());
        let take = pending.min(self.onpolicy_batch);
        self.pending = pending - take;
        let batch = self.replay.window(pending, take);
        // The lag is taken where it matters, at the trajectory's on-policy update: trajectories
        // that waited while actors ran ahead count the updates they waited through.
        for t in &batch {
            let lag = self.acer.version.saturating_sub(t.policy_version);
            self.lag_sum += lag as f64;
            self.lag_n += 1.0;
            self.lag_max = self.lag_max.max(lag);
            self.lag_min = self.lag_min.min(lag);
            self.lag_total.0 += lag as f64;
            self.lag_total.1 += 1.0;
        }
        let stats = self.acer.update(&batch, &self.replay.store)?;
        self.record(&stats);
        let l = self.cfg.learner.clone();
        if self.replay.len() >= l.replay_start as usize {
            let n = if l.replay_poisson && l.replay_ratio > 0 {
                Poisson::new(l.replay_ratio as f64).map(|p| p.sample(&mut self.rng) as u32).unwrap_or(l.replay_ratio)
            } else {
                l.replay_ratio
            };
            for _ in 0..n {
                let batch = navrl::stage!("replay_sample", self.replay.sample(l.replay_batch_trajectories as usize, &mut self.rng));
                let stats = self.acer.update(&batch, &self.replay.store)?;
                self.record(&stats);
            }
        }
        Ok(())
    }

    fn record(&mut self, s: &UpdateStats) {
        self.accum.add(s);
        if s.skipped {
            self.progress.skipped_updates += 1;
        } else {
            self.progress.updates += 1;
        }
        self.progress.version = self.acer.version;
    }

    /// The settings of an evaluation: the seed is `eval_seed(run.seed, salt)`.
    pub fn eval_settings(&self, episodes: u32, salt: u64, split: Split) -> EvalSettings {
        EvalSettings {
            episodes,
            greedy: self.cfg.protocol.eval_greedy,
            seed: navrl::env::episodes::eval_seed(self.cfg.run.seed, salt),
            split,
            threads: self.cfg.protocol.eval_threads(),
        }
    }

    /// A uniformly random policy's success on the episodes of the evaluation
    /// `evaluate_split(episodes, salt, split)` plays, under the same rule.
    pub fn chance(&self, episodes: u32, salt: u64, split: Split) -> f64 {
        let env = EnvSettings::from_config(&self.cfg.world());
        navrl::env::chance::random_policy(&self.world, env, self.eval_settings(episodes, salt, split).seed, episodes, split).success_rate
    }

    /// Evaluation on training's conditions and goals.
    pub fn evaluate(&self, episodes: u32, salt: u64) -> EvalResult {
        self.evaluate_split(episodes, salt, Split::TRAIN)
    }

    pub fn evaluate_split(&self, episodes: u32, salt: u64, split: Split) -> EvalResult {
        let env = EnvSettings::from_config(&self.cfg.world());
        navrl::stage!("evaluation", evaluate(&self.acer.model.net, &self.world, env, self.eval_settings(episodes, salt, split), self.device))
    }

    /// Runs the evaluations and checkpoints that are due.
    pub fn periodic(&mut self) -> Result<()> {
        while let Some(at) = self.eval_due() {
            let r = self.evaluate(self.cfg.protocol.eval_episodes, at).summary();
            release_free_heap();
            let row = self.take_row(at);
            self.write_row(row, &r)?;
        }
        self.checkpoint_due()
    }

    /// [`periodic`](Self::periodic) without running the evaluations: the rows of the points
    /// reached, with every column but the evaluation's taken now, for the caller to evaluate
    /// elsewhere (an evaluation point's salt is its row's `at`) and write with
    /// [`write_row`](Self::write_row) in order. The caller then writes the checkpoint that
    /// is due with [`checkpoint_due_with`](Self::checkpoint_due_with), once these rows are
    /// among the evaluations it holds.
    pub fn periodic_deferred(&mut self) -> Vec<RowStats> {
        let mut rows = Vec::new();
        while let Some(at) = self.eval_due() {
            release_free_heap();
            rows.push(self.take_row(at));
        }
        rows
    }

    /// The next evaluation point, once training reached it.
    fn eval_due(&mut self) -> Option<u64> {
        (self.progress.episodes >= self.progress.next_eval).then(|| {
            let at = self.progress.next_eval;
            self.progress.next_eval += self.cfg.protocol.eval_every;
            at
        })
    }

    fn checkpoint_due(&mut self) -> Result<()> {
        self.checkpoint_due_with(|| None)
    }

    /// Writes the checkpoint that is due, if one is; `evals` gives the bytes of the
    /// evaluations still out (`evals.bin`, the distributed mode's evaluations on the actors).
    pub fn checkpoint_due_with(&mut self, evals: impl FnOnce() -> Option<Vec<u8>>) -> Result<()> {
        if self.progress.episodes >= self.progress.next_checkpoint {
            // Episodes end in batches of environment copies, so the batch that crosses a
            // checkpoint point may end past it (301 for 300), and where depends on float
            // results that differ between CPUs. The folder is named for the point it stands
            // for; progress.json holds the exact count.
            let mut point = self.progress.next_checkpoint;
            while self.progress.next_checkpoint <= self.progress.episodes {
                point = self.progress.next_checkpoint;
                self.progress.next_checkpoint += self.cfg.protocol.checkpoint_every;
            }
            // A checkpoint that cannot be written (a full disk) costs only the episodes since
            // the previous one should the run stop before the next: training goes on, and the
            // next checkpoint point tries again.
            // The rows up to the checkpoint belong in its metrics.csv (a resume keeps them).
            if let Some(e) = self.metrics.as_mut().and_then(|m| m.write_waiting()) {
                tracing::warn!("metrics rows still wait to be written before the checkpoint of episode {point}: {e:#}");
            }
            if let Err(e) = self.checkpoint_at(point, evals()) {
                tracing::warn!("could not write the checkpoint of episode {point}: {e:#}; {} still holds the previous one, training goes on and tries again at episode {}", self.run_dir.join("checkpoints").display(), self.progress.next_checkpoint);
            }
        }
        Ok(())
    }

    /// Evaluates flat weights (a snapshot of [`navrl::model::weights::to_flat`]) instead of the
    /// current ones, in a network of their own.
    pub fn evaluate_weights(&self, flat: &[f32], settings: EvalSettings) -> Result<EvalResult> {
        let c = &self.cfg;
        let model = navrl::model::Model::new(&c.model, c.env.image_height, c.env.image_width, self.device);
        navrl::model::weights::load_flat(&model.vs, flat)?;
        let env = EnvSettings::from_config(&c.world());
        Ok(navrl::stage!("evaluation", evaluate(&model.net, &self.world, env, settings, self.device)))
    }

    /// The row's columns beyond its evaluation, as they are now; starts the next row's sums.
    pub fn take_row(&mut self, at: u64) -> RowStats {
        let a = std::mem::take(&mut self.accum);
        let n_train = self.train_returns.len().max(1) as f64;
        let train_return = self.train_returns.iter().map(|&x| x as f64).sum::<f64>() / n_train;
        let train_success = self.train_successes.iter().filter(|&&s| s).count() as f64 / n_train;
        self.train_returns.clear();
        self.train_successes.clear();
        let lag_mean = if self.lag_n > 0.0 { self.lag_sum / self.lag_n } else { 0.0 };
        let lag_min = if self.lag_n > 0.0 { self.lag_min as f64 } else { 0.0 };
        let wall = self.wall_seconds();
        let updates_per_second = (self.progress.updates - self.last_row.0) as f64 / (wall - self.last_row.1).max(1e-9);
        self.last_row = (self.progress.updates, wall);
        let tail = vec![
            train_return,
            train_success,
            a.mean(a.policy),
            a.mean(a.bias),
            a.mean(a.value),
            a.mean(a.entropy),
            a.mean(a.kl),
            a.mean(a.grad_norm),
            a.mean(a.projected),
            Accum::mean_of(a.drac),
            Accum::mean_of(a.same_place),
            self.progress.env_steps as f64,
            self.progress.updates as f64,
            self.progress.skipped_updates as f64,
            updates_per_second,
            lag_min,
            lag_mean,
            self.lag_max as f64,
            self.transport.dropped as f64,
            self.transport.actor_restarts as f64,
            self.transport.stragglers as f64,
            self.replay.len() as f64,
            self.replay.memory_bytes() as f64 / 1e6,
            rss_mb(),
            wall,
        ];
        (self.lag_sum, self.lag_n, self.lag_max, self.lag_min) = (0.0, 0.0, 0, u64::MAX);
        RowStats { at, tail }
    }

    /// Writes a row: its evaluation's figures and the columns taken at its point.
    pub fn write_row(&mut self, row: RowStats, r: &EvalSummary) -> Result<()> {
        let at = row.at;
        let mut values = vec![at as f64, r.mean_return, r.success_rate, r.mean_length, r.mean_entropy];
        values.extend(row.tail);
        let metrics = self.metrics.as_mut().expect("open_metrics is called before training");
        if let Some(e) = metrics.append(&values) {
            tracing::warn!("{} rows of metrics wait to be written (the one of episode {at} included): {e:#}; training goes on and writes them before the next row", metrics.waiting());
        }
        self.best_eval_success = self.best_eval_success.max(r.success_rate);
        self.last_eval = Some(EvalSnapshot { success: r.success_rate, mean_return: r.mean_return });
        tracing::info!(
            episode = at,
            eval_success = format!("{:.2}", r.success_rate),
            eval_return = format!("{:.2}", r.mean_return),
            entropy = format!("{:.3}", r.mean_entropy),
            updates = self.progress.updates,
            replay_mb = format!("{:.1}", self.replay.memory_bytes() as f64 / 1e6),
            "evaluation"
        );
        Ok(())
    }

    /// A checkpoint named for the episodes trained so far (the end of training, an interruption),
    /// holding `evals` as its `evals.bin` (see [`checkpoint_due_with`](Self::checkpoint_due_with)).
    pub fn checkpoint(&mut self, evals: Option<Vec<u8>>) -> Result<PathBuf> {
        self.checkpoint_at(self.progress.episodes, evals)
    }

    /// A checkpoint named for the protocol point `point` (`epNNNNNNN`).
    fn checkpoint_at(&mut self, point: u64, evals: Option<Vec<u8>>) -> Result<PathBuf> {
        self.progress.wall_seconds = self.wall_seconds();
        let progress = self.progress;
        let started = Instant::now();
        let trainer = self.state_bytes();
        let actor = self.actor_state.take();
        let replay = self.cfg.learner.checkpoint_replay.then(|| self.replay.to_bytes());
        let mut files: Vec<(&str, &[u8])> = vec![(checkpoint::TRAINER, trainer.as_slice())];
        if let Some(a) = &actor {
            files.push((checkpoint::ACTOR, a.as_slice()));
        }
        if let Some(r) = &replay {
            files.push((checkpoint::REPLAY, r.as_slice()));
        }
        if let Some(e) = &evals {
            files.push((checkpoint::EVALS, e.as_slice()));
        }
        let dir = navrl::stage!("checkpoint", checkpoint::save(&self.run_dir, &self.acer, &progress, point, &files))?;
        tracing::info!(
            dir = %dir.display(),
            replay_mb = format!("{:.1}", replay.as_ref().map_or(0, |r| r.len()) as f64 / 1e6),
            seconds = format!("{:.2}", started.elapsed().as_secs_f64()),
            "checkpoint written"
        );
        Ok(dir)
    }

    /// The final tests' splits: training's, then unseen conditions (a world whose pictures
    /// vary) and unseen goals (when goals are held out), each with its salt.
    pub fn final_test_splits(&self) -> Vec<Split> {
        crate::trained::test_splits(&self.world)
    }

    /// The final test episodes, the last checkpoint and `summary.json`.
    pub fn finish(&mut self) -> Result<Summary> {
        let tests = self.cfg.protocol.test_episodes;
        let mut seen = None;
        let (mut unseen_conditions, mut unseen_goals) = (None, None);
        for split in self.final_test_splits() {
            let r = self.evaluate_split(tests, navrl::env::episodes::test_salt(), split).summary();
            match split {
                s if s == Split::UNSEEN_CONDITIONS => unseen_conditions = Some(r),
                s if s == Split::UNSEEN_GOALS => unseen_goals = Some(r),
                _ => seen = Some(r),
            }
        }
        let seen = seen.expect("training's split is always tested");
        self.finish_with(FinalTests { seen, unseen_conditions, unseen_goals })
    }

    /// The last checkpoint and `summary.json`, with the final tests run elsewhere.
    pub fn finish_with(&mut self, tests: FinalTests) -> Result<Summary> {
        let r = tests.seen;
        let chance = |split: Split| self.chance(self.cfg.protocol.test_episodes, navrl::env::episodes::test_salt(), split);
        let split = |r: EvalSummary, s: Split| {
            let result = SplitResult { success_rate: r.success_rate, chance_success_rate: chance(s), mean_return: r.mean_return, mean_length: r.mean_length, episodes: r.episodes };
            (result, r.draws)
        };
        let unseen_conditions = tests.unseen_conditions.map(|r| split(r, Split::UNSEEN_CONDITIONS));
        let unseen_goals = tests.unseen_goals.map(|r| split(r, Split::UNSEEN_GOALS));
        let test_chance_success_rate = chance(Split::TRAIN);
        let world = self.world.clone();
        let map = &world.map;
        let mut draws = std::collections::BTreeMap::new();
        if let Some(d) = &self.train_draws {
            draws.insert("train".to_string(), d.to_json(map));
        }
        draws.insert("test_seen".to_string(), r.draws.to_json(map));
        if let Some((_, d)) = &unseen_conditions {
            draws.insert("test_unseen_conditions".to_string(), d.to_json(map));
        }
        if let Some((_, d)) = &unseen_goals {
            draws.insert("test_unseen_goals".to_string(), d.to_json(map));
        }
        if let Some(m) = self.metrics.as_mut() {
            if let Some(e) = m.write_waiting() {
                return Err(e.context(format!("{} rows of metrics could not be written", m.waiting())));
            }
        }
        // As at the periodic points, a full disk costs the final checkpoint, not the results.
        if let Err(e) = self.checkpoint(None) {
            tracing::warn!("could not write the final checkpoint: {e:#}; {} still holds the previous one", self.run_dir.join("checkpoints").display());
        }
        let c = &self.cfg;
        let summary = Summary {
            test_success_rate: r.success_rate,
            test_chance_success_rate,
            test_mean_return: r.mean_return,
            test_mean_length: r.mean_length,
            test_episodes: r.episodes,
            train_episodes: self.progress.episodes,
            env_steps: self.progress.env_steps,
            learner_updates: self.progress.updates,
            skipped_updates: self.progress.skipped_updates,
            wall_seconds: self.wall_seconds(),
            best_eval_success: self.best_eval_success,
            fusion: c.model.fusion.name().into(),
            exploration: c.exploration.exploration.name().into(),
            trust_region: c.learner.trust_region,
            seed: c.run.seed,
            map: c.env.map.clone(),
            actors: self.actors.clone(),
            transport: self.transport,
            refused: self.refused.clone(),
            policy_lag_mean: if self.lag_total.1 > 0.0 { self.lag_total.0 / self.lag_total.1 } else { 0.0 },
            replay_memory_mb: self.replay.memory_bytes() as f64 / 1e6,
            peak_rss_mb: peak_rss_mb(),
            trajectories_after_end: self.after_end,
            appearance: c.env.appearance.name().into(),
            success_rule: navrl::env::SuccessRule::from_config(&c.world()).describe(),
            test_unseen_conditions: unseen_conditions.map(|x| x.0),
            test_unseen_goals: unseen_goals.map(|x| x.0),
            held_out_goals: (0..map.len()).filter(|&n| world.held_out_goals[n]).map(|n| map.nodes[n].id).collect(),
            work: work::WorkFloor::measure(),
            split: self.split,
            split_uses: self.split_uses.clone(),
            split_probes: self.split_probes.clone(),
            draws,
        };
        let path = self.run_dir.join("summary.json");
        navrl::fsutil::write_atomic(&path, &serde_json::to_vec_pretty(&summary)?).with_context(|| format!("writing {}", path.display()))?;
        let path = self.run_dir.join("profile.json");
        navrl::profile::write(&path, summary.wall_seconds).with_context(|| format!("writing {}", path.display()))?;
        Ok(summary)
    }
}

