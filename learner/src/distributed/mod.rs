//! The distributed mode: this process is the learner and the launcher. It opens the run's
//! shared-memory services, starts the actor processes (restarting any that die), takes in
//! their trajectories while blocked on the "ready" event, trains through the same
//! [`Trainer`] as the single-process mode, and broadcasts the weights.

pub mod bridge;
pub mod chooser;
pub mod evals;
pub mod pending;
pub mod round;
pub mod stragglers;

use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use navrl::config::Config;
use navrl::env::{Split, World};
use navrl::model::weights;
use navrl::trajectory::TrajectoryView;
use navrl::protocol::secret;
use navrl::protocol::validate::{ActorIds, ContentLimits};
use navrl::protocol::{
    self, channels, ContentChecks, EvalReportSubscriber, EvalRequestPublisher, HeldViewsPublisher, ReceiveError, TrajectorySubscriber, WaitOutcome,
    WeightsPublisher,
};

use crate::train::{FinalTests, Summary, Trainer};
use evals::{Evals, Job, RowQueue, Work};
use round::Round;
use stragglers::Watch;
use navrl::children::{sibling_program, Children};

/// How a distributed run ended.
pub enum Ended {
    Finished(Box<Summary>),
    /// SIGINT or SIGTERM: a final checkpoint was written.
    Interrupted,
}

pub struct DistributedArgs<'a> {
    pub run_dir: &'a Path,
    pub run_id: &'a str,
    pub actors: u32,
    pub resume: bool,
    pub quiet: bool,
}

/// The actor binary: `NAVRL_ACTOR_BIN`, else `actor` next to the learner.
pub fn actor_program() -> Result<std::path::PathBuf> {
    Ok(sibling_program("actor", "NAVRL_ACTOR_BIN")?)
}

pub fn train_distributed(cfg: &Config, world: Arc<World>, a: DistributedArgs) -> Result<Ended> {
    let stop = navrl::process::stop_flag().context("installing signal handlers")?;
    let span = tracing::info_span!("learner", run = a.run_id);
    let _enter = span.enter();
    let device = crate::commands::train::device_of(cfg);
    tch::manual_seed(cfg.run.seed as i64);
    let mut trainer = Trainer::new(cfg.clone(), world, a.run_dir, a.resume, device)?;
    if a.resume {
        crate::commands::train::write_config(a.run_dir, cfg)?;
    }
    trainer.open_metrics()?;
    let quota = cfg.distributed.trajectories_per_version;
    // Actors wait for new weights after their share each; the learner must not wait for more
    // than they send. The batch stays whole while actors evaluate (round.rs).
    let onpolicy_batch = cfg.learner.batch_trajectories.min(quota * a.actors);
    if quota > 0 {
        trainer.set_onpolicy_batch(onpolicy_batch as usize);
    }

    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let cleaned = channels::cleanup_dead_runs();
    if !cleaned.is_empty() {
        tracing::info!(runs = ?cleaned, "removed shared-memory residue of runs that were killed");
    }
    let iox = channels::domain(a.run_id)?;
    protocol::cleanup_stale(&iox)?;
    let node = protocol::create_node("navrl-learner", &iox)?;
    channels::restrict_domain(a.run_id).context("restricting the run's shared-memory files to this user")?;
    // The services' names carry a secret only this process and its children know.
    let secret = secret::new_secret()?;
    let scope = secret::scope(a.run_id, &secret);
    let tch_ = channels::trajectory_channel(cfg, &scope);
    let mut subscriber = TrajectorySubscriber::new(&node, &tch_)?;
    // Nothing reaches the replay unchecked: own actors, and actor hosts through the bridge
    // (which admits each host only to the actor ids it announced).
    subscriber.check_content(ContentChecks {
        limits: ContentLimits { max_abs_reward: cfg.distributed.max_abs_reward, max_episode_steps: cfg.env.max_episode_steps },
        actors: ActorIds { own: 0..a.actors, remote: !cfg.remote.listen.is_empty() },
    });
    // Views kept for the whole run and announced, so that actors send them as hashes only.
    let mut held = if tch_.held_views > 0 {
        trainer.views_mut().set_keep(tch_.held_views);
        Some(HeldViewsPublisher::new(&node, &tch_)?)
    } else {
        None
    };
    let weights_len = weights::flat_len(&trainer.acer.model.vs);
    let mut publisher = WeightsPublisher::new(&node, &channels::weights_channel(cfg, &scope, weights_len))?;
    // The split of the cores: measured and switched at publications (chooser.rs).
    let candidates = cfg.split_candidates();
    let candidate_count = candidates.len();
    let mut chooser = chooser::SplitChooser::new(
        candidates,
        Duration::from_secs_f64(f64::from(cfg.distributed.split_window_s)),
        (cfg.distributed.split_probe_every_s > 0.0).then(|| Duration::from_secs_f64(f64::from(cfg.distributed.split_probe_every_s))),
        Instant::now(),
    );
    // libtorch's own thread count, for a split that asks for it (0).
    let default_threads = tch::get_num_threads();
    let first = chooser.current();
    use_threads(first, default_threads);
    let first_share = protocol::Share { trajectories: quota, ahead: first.shares_ahead };
    publisher.publish_vars(&trainer.acer.model.vs, trainer.acer.version, trainer.progress.episodes, first_share)?;
    // Evaluations on the actors: the local ones, and actor hosts' actors heard from lately.
    let mut on_actors = if cfg.distributed.eval_on_actors {
        let ch = channels::eval_channel(cfg, &scope, weights_len);
        Some(OnActors {
            requests: EvalRequestPublisher::new(&node, &ch)?,
            reports: EvalReportSubscriber::new(&node, &ch)?,
            evals: Evals::new(0..a.actors, cfg.env.max_episode_steps, ch.queue),
            rows: RowQueue::default(),
            tests: std::collections::BTreeMap::new(),
        })
    } else {
        None
    };
    // A resumed run's evaluations that were still out at its checkpoint, with their points' weights.
    let restored = trainer.take_restored_evals();
    match on_actors.as_mut() {
        Some(o) => restored.into_iter().for_each(|p| o.track(p.row, p.work)),
        None => {
            for p in restored {
                let w = &p.work;
                let r = trainer.evaluate_weights(&w.weights, trainer.eval_settings(w.episodes, w.salt, w.split))?;
                trainer.write_row(p.row, &r.summary())?;
            }
        }
    }

    let args = vec!["--config".into(), a.run_dir.join("config.toml").display().to_string(), "--run-id".into(), a.run_id.to_string()];
    let mut supervisor = Children::actors(actor_program()?, args, (0..a.actors).collect(), secret::child_env(&secret))?;
    write_pids(a.run_dir, &supervisor)?;
    tracing::info!(actors = a.actors, "actors started");
    // Actor hosts over Zenoh (remote.listen): they only add trajectories, nothing waits on them.
    let mut bridge = bridge::start(cfg, a.run_dir, a.run_id, &secret)?;

    let total = cfg.protocol.train_episodes;
    let bar = crate::commands::train::progress_bar(total, a.quiet);
    let mut last_connections = Instant::now();
    let mut updates_since_publish = 0u32;
    let mut last_arrival = Instant::now();
    tracing::info!(learner_threads = first.learner_threads, shares_ahead = first.shares_ahead, candidates = candidate_count, "split of the cores (distributed.auto_split)");
    let mut round = Round::new(0..a.actors, quota, first.shares_ahead, onpolicy_batch);
    // Whether something slowed the round since the last publication whatever the split: an
    // actor evaluating or straggling, an evaluation point or a checkpoint (chooser.rs).
    let mut disturbed = false;
    let mut points = (trainer.progress.next_eval, trainer.progress.next_checkpoint);
    round.published(trainer.acer.version);
    let mut watch = Watch::new(cfg.distributed.straggler_timeout_s, cfg.distributed.hung_actor_timeout_s);
    // Actor hosts' actors by when their last trajectory came: those heard within the straggler
    // timeout may be given evaluations.
    let mut remote_heard: std::collections::BTreeMap<u32, Instant> = Default::default();
    let remote_silence = Duration::from_secs_f64(f64::from(cfg.distributed.straggler_timeout_s).max(1.0));
    while !trainer.done() && !stop.load(Ordering::Relaxed) {
        if subscriber.wait(Duration::from_millis(200))? == WaitOutcome::Ready {
            last_arrival = Instant::now();
            loop {
                match navrl::stage!("receive", subscriber.receive()) {
                    Ok(Some(t)) => {
                        let m = t.meta();
                        round.arrived(m.actor_id, m.policy_version);
                        if m.actor_id >= a.actors {
                            remote_heard.insert(m.actor_id, Instant::now());
                        } else if let Some(o) = on_actors.as_mut() {
                            o.evals.heard(m.actor_id);
                        }
                        watch.heard(m.actor_id, &mut round);
                        trainer.ingest(&t);
                    }
                    Ok(None) => break,
                    Err(ReceiveError::Refused { refused, layout, .. }) => {
                        if let Some(l) = layout {
                            tracing::debug!(actor = refused.actor_id, "layout: {l}");
                        }
                        trainer.refused.add_and_log(refused);
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            trainer.transport.dropped = subscriber.dropped();
            if let Some(h) = held.as_mut() {
                if trainer.views_mut().keep_new() > 0 {
                    h.publish(trainer.replay().store.kept())?;
                }
            }
        }
        // A batch short of a dead actor's share trains after a pause instead of waiting forever.
        let stalled = trainer.pending() > 0 && last_arrival.elapsed() > Duration::from_millis(500);
        let mut publish = false;
        if (trainer.ready() && round.complete()) || stalled {
            // Every full batch held (steps that overshoot a share leave a backlog), then one
            // publication: the actors wait for it.
            while trainer.ready() || (stalled && trainer.pending() > 0) {
                let before = trainer.acer.version;
                trainer.train_iteration()?;
                updates_since_publish += (trainer.acer.version - before) as u32;
            }
            publish = updates_since_publish >= cfg.distributed.publish_every;
        }
        // The evaluations due at this point are issued before the weights are published, so
        // that the new version's share already leaves the evaluating actors out.
        match on_actors.as_mut() {
            Some(o) => {
                for row in trainer.periodic_deferred() {
                    let work = o.work(&trainer, row.at, cfg.protocol.eval_episodes, Split::TRAIN);
                    o.track(row, work);
                }
                // After the rows just taken are among those held: the checkpoint keeps them.
                trainer.checkpoint_due_with(|| o.pending_bytes())?;
                for k in o.step(&mut trainer, &mut round, a.actors)? {
                    watch.heard(k, &mut round);
                }
            }
            None => trainer.periodic()?,
        }
        let now_points = (trainer.progress.next_eval, trainer.progress.next_checkpoint);
        disturbed |= round.waited_for() < a.actors as usize || now_points != points;
        points = now_points;
        // Without a new version, an evaluation issued mid-version (its point came with a
        // trajectory, not with a training) publishes the same weights again with the larger share.
        let share = if publish {
            let disturbed = std::mem::take(&mut disturbed);
            if let Some(s) = chooser.at_publication(Instant::now(), trainer.acer.version, trainer.progress.episodes, disturbed) {
                tracing::debug!(learner_threads = s.learner_threads, shares_ahead = s.shares_ahead, "split of the cores");
                use_threads(s, default_threads);
                round.set_ahead(s.shares_ahead);
            }
            Some(round.published(trainer.acer.version))
        } else {
            round.reshare()
        };
        if let Some(share) = share {
            navrl::stage!("publish_weights", publisher.publish_vars(&trainer.acer.model.vs, trainer.acer.version, trainer.progress.episodes, share))?;
            updates_since_publish = 0;
        }
        // A terminal's Ctrl-C reaches the actors too: they exit, and must not be restarted.
        if !stop.load(Ordering::Relaxed) {
            let mut restarted: Vec<u32> = supervisor.restart_dead()?.into_iter().map(|k| k as u32).collect();
            restarted.iter().for_each(|&k| watch.restarted(k, &mut round));
            for k in watch.check(Instant::now(), &mut round) {
                supervisor.replace(k as usize)?;
                watch.replaced(k, &mut round);
                restarted.push(k);
            }
            if !restarted.is_empty() {
                trainer.transport.actor_restarts = supervisor.restarts;
                write_pids(a.run_dir, &supervisor)?;
                if let Some(o) = on_actors.as_mut() {
                    restarted.iter().for_each(|&k| o.evals.restarted(k));
                }
            }
            trainer.transport.stragglers = watch.stragglers;
            if let Some(o) = on_actors.as_mut() {
                (0..a.actors).for_each(|k| o.evals.avoid(k, watch.is_straggling(k)));
            }
        }
        if let Some(b) = bridge.as_mut().filter(|_| !stop.load(Ordering::Relaxed)) {
            b.restart_dead()?;
        }
        if last_connections.elapsed() > Duration::from_millis(500) {
            // An idle publisher must connect late joiners (restarted actors) itself.
            publisher.update_connections()?;
            if let Some(h) = &held {
                h.update_connections()?;
            }
            if let Some(o) = on_actors.as_mut() {
                o.requests.update_connections()?;
                o.evals.set_remote(remote_heard.iter().filter(|(_, t)| t.elapsed() < remote_silence).map(|(&id, _)| id));
            }
            last_connections = Instant::now();
        }
        bar.set_position(trainer.progress.episodes.min(total));
        if let Some(e) = trainer.last_eval {
            bar.set_message(format!("eval success {:.0}%  return {:.2}  updates {}  actors {}", e.success * 100.0, e.mean_return, trainer.progress.updates, a.actors));
        }
    }
    // The final tests on the actors, and every evaluation still out, before the actors stop.
    let mut tests = None;
    if let Some(o) = on_actors.as_mut().filter(|_| !stop.load(Ordering::Relaxed)) {
        for split in trainer.final_test_splits() {
            let work = o.work(&trainer, navrl::env::episodes::test_salt(), cfg.protocol.test_episodes, split);
            o.evals.add(Job::Test(protocol::split_code(split)), work);
        }
        while !o.evals.is_empty() && !stop.load(Ordering::Relaxed) {
            o.step(&mut trainer, &mut round, a.actors)?;
            let restarted = supervisor.restart_dead()?;
            if !restarted.is_empty() {
                restarted.iter().for_each(|&k| o.evals.restarted(k as u32));
                trainer.transport.actor_restarts = supervisor.restarts;
                write_pids(a.run_dir, &supervisor)?;
            }
            if last_connections.elapsed() > Duration::from_millis(500) {
                o.requests.update_connections()?;
                last_connections = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut take = |split: Split| o.tests.remove(&protocol::split_code(split));
        if !stop.load(Ordering::Relaxed) {
            let seen = take(Split::TRAIN).context("the final test on training's split has no result")?;
            tests = Some(FinalTests { seen, unseen_conditions: take(Split::UNSEEN_CONDITIONS), unseen_goals: take(Split::UNSEEN_GOALS) });
        }
    }
    bar.finish_and_clear();
    if let Some(mut b) = bridge.take() {
        b.stop(Duration::from_secs(5));
    }
    supervisor.stop(Duration::from_secs(5));
    let evals = on_actors.as_ref().and_then(OnActors::pending_bytes);
    drop((subscriber, publisher, held, on_actors, node));
    protocol::cleanup_stale(&iox)?;
    channels::remove_domain(a.run_id)?;
    if trainer.refused.total > 0 {
        tracing::warn!(total = trainer.refused.total, by_reason = ?trainer.refused.by_reason, "trajectories were refused (summary.json: refused)");
    }
    if stop.load(Ordering::Relaxed) {
        let dir = trainer.checkpoint(evals)?;
        tracing::info!(checkpoint = %dir.display(), "interrupted; final checkpoint written");
        return Ok(Ended::Interrupted);
    }
    trainer.set_splits(&chooser, Instant::now());
    let summary = match tests {
        Some(t) => trainer.finish_with(t)?,
        None => trainer.finish()?,
    };
    Ok(Ended::Finished(Box::new(summary)))
}

/// The learner's side of evaluations on the actors: the ports, what is out, the rows waiting
/// for their evaluation, and the final tests' results by split code.
struct OnActors {
    requests: EvalRequestPublisher,
    reports: EvalReportSubscriber,
    evals: Evals,
    rows: RowQueue,
    tests: std::collections::BTreeMap<u8, navrl::eval::EvalSummary>,
}

impl OnActors {
    /// A metrics row to be written once `work`, its evaluation, is in.
    fn track(&mut self, row: crate::train::RowStats, work: Work) {
        self.evals.add(Job::Row(row.at), work.clone());
        self.rows.push(row, work);
    }

    /// `evals.bin`'s bytes: every row not written yet, with its evaluation's work; `None`
    /// when there is none.
    fn pending_bytes(&self) -> Option<Vec<u8>> {
        let rows: Vec<pending::PendingRow> = self.rows.rows().map(|(row, work)| pending::PendingRow { row: row.clone(), work: work.clone() }).collect();
        (!rows.is_empty()).then(|| pending::encode(&rows))
    }

    /// An evaluation of the trainer's weights as they are now, with the settings the learner
    /// itself would use.
    fn work(&self, trainer: &Trainer, salt: u64, episodes: u32, split: Split) -> Work {
        Work {
            salt,
            episodes,
            split,
            greedy: trainer.cfg.protocol.eval_greedy,
            weights_version: trainer.acer.version,
            at_episodes: trainer.progress.episodes,
            weights: Arc::new(weights::to_flat(&trainer.acer.model.vs)),
        }
    }

    /// Takes in reports, issues what waits, re-issues what is overdue, runs what no actor
    /// answered, writes the rows that are complete in order, and tells the round which actors
    /// are evaluating. Returns the actors that reported.
    fn step(&mut self, trainer: &mut Trainer, round: &mut Round, actors: u32) -> Result<Vec<u32>> {
        let mut reported = Vec::new();
        loop {
            match self.reports.receive() {
                Ok(Some(r)) => {
                    reported.push(r.header.actor_id);
                    if r.header.episodes == 0 {
                        // Declined (an actor host whose actors run no evaluations): elsewhere, at once.
                        self.evals.declined(r.header.request_id, r.header.actor_id);
                        continue;
                    }
                    let Some(job) = self.evals.reported(r.header.request_id) else { continue };
                    let summary = r.summary().context("an evaluation report with an unknown outcome")?;
                    tracing::debug!(?job, actor = r.header.actor_id, "evaluation reported");
                    self.done(job, summary);
                }
                Ok(None) => break,
                Err(e) => tracing::warn!("{e}"),
            }
        }
        self.evals.expire(Instant::now());
        for (job, w) in self.evals.given_up() {
            tracing::warn!(?job, "no actor answered the evaluation; the learner runs it");
            let r = trainer.evaluate_weights(&w.weights, trainer.eval_settings(w.episodes, w.salt, w.split))?;
            self.done(job, r.summary());
        }
        self.evals.issue(&mut self.requests)?;
        for (row, r) in self.rows.ready() {
            trainer.write_row(row, &r)?;
        }
        for k in 0..actors {
            round.excuse(k, self.evals.busy(k));
        }
        Ok(reported)
    }

    fn done(&mut self, job: Job, r: navrl::eval::EvalSummary) {
        match job {
            Job::Row(at) => self.rows.done(at, r),
            Job::Test(code) => {
                self.tests.insert(code, r);
            }
        }
    }
}

/// Sets the learner's libtorch threads to the split's (0: libtorch's own count, `default`).
fn use_threads(split: navrl::config::CoreSplit, default: i32) {
    let n = if split.learner_threads == 0 { default } else { split.learner_threads as i32 };
    if tch::get_num_threads() != n {
        tch::set_num_threads(n);
    }
}

/// `actors.json`: the process id of each actor, for operators and tests.
fn write_pids(run_dir: &Path, s: &Children) -> Result<()> {
    let text = serde_json::to_vec(&s.pids())?;
    navrl::fsutil::write_atomic(&run_dir.join("actors.json"), &text)?;
    Ok(())
}
