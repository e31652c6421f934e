//! A model of the whole system: the protocol's wall time predicted from measured stage costs.
//!
//! One single-process run of a world gives its costs ([`Costs`]): seconds of acting per
//! training episode, of learning per update, of evaluation per evaluated episode, and the rest.
//! A [`Machine`] says where the work runs: the cores of the learner's host, the actor processes
//! on it, actor cores on other hosts with the link's bandwidth, the learner's threads or a GPU,
//! and whether actors may act while the learner trains (`distributed.shares_ahead`).
//!
//! The rules, each a measured property of this system:
//! - The single-process mode runs acting, learning and evaluation one after the other.
//! - Actor processes act in parallel, one core each at most, and remote actors add their cores
//!   up to what the link can carry (bytes per episode / bandwidth).
//! - In lock-step (`shares_ahead = 0`) actors wait while the learner trains, and so they do too
//!   when the learner's libtorch threads take every core (its OpenMP workers spin between
//!   operations, so idle-priority actors get no core): acting and learning add up.
//! - Otherwise acting overlaps learning: the slower of the two sets the pace, and never faster
//!   than the host's cores can do both (acting's CPU seconds plus the learner's, one core per
//!   libtorch thread, over the cores).
//! - Evaluation runs in the learner, as measured, unless it runs on the actors
//!   (`distributed.eval_on_actors`): then the periodic evaluations are actor work beside the
//!   acting (on the local and the remote actor cores, while the learner trains), and only the
//!   final tests come after training, one split per actor at a time.
//! - The rest (checkpoints, replay inserts) runs in the learner, as measured.
//! - An update at another count of libtorch threads than the calibration's costs what the
//!   measured speed of that count says ([`thread_speed`]).
//! - A GPU learner's update takes its FLOPs at the GPU's FLOP/s (a lower bound: these layers
//!   are small, and launches and copies are not counted), and frees the CPU cores for actors
//!   but one, which drives the GPU.

/// Costs measured on one single-process run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Costs {
    /// Acting seconds per training episode (environment steps and renders, inference,
    /// trajectory writing).
    pub acting_per_episode: f64,
    /// Updates per training episode, and seconds per update at the run's learner threads.
    /// An iteration (1 on-policy + replay updates) takes `onpolicy_batch` trajectories.
    pub updates_per_episode: f64,
    pub onpolicy_batch: f64,
    pub seconds_per_update: f64,
    /// The libtorch threads `seconds_per_update` was measured at.
    pub learner_threads: u32,
    /// Seconds per evaluated episode (periodic evaluations and the tests alike).
    pub eval_per_episode: f64,
    /// Everything else, seconds per training episode.
    pub other_per_episode: f64,
    /// Bytes a trajectory of an episode carries across a link, per training episode.
    pub bytes_per_episode: f64,
    /// FLOPs of one update (forward, backward, average network).
    pub flops_per_update: f64,
}

/// Where the work runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Machine {
    /// Cores of the learner's host.
    pub cores: f64,
    /// Actor processes on the learner's host; 0 is the single-process mode.
    pub actors: u32,
    /// Actor cores on other hosts, and the link's bandwidth to them, bytes/s.
    pub remote_cores: f64,
    pub link_bytes_per_s: f64,
    /// libtorch threads of a CPU learner.
    pub learner_threads: u32,
    /// `distributed.shares_ahead`.
    pub shares_ahead: u32,
    /// A GPU learner's FLOP/s; `None` for the CPU learner the costs were measured with.
    pub gpu_flops: Option<f64>,
    /// Trajectories per on-policy update: `learner.batch_trajectories`, or fewer where the
    /// actors' shares are fewer (`trajectories_per_version` x actors), which means more
    /// iterations, so more updates, per episode.
    pub onpolicy_batch: f64,
    /// Evaluations run on the actor processes (`distributed.eval_on_actors`, with actors).
    pub eval_on_actors: bool,
}

/// What a protocol of some length costs, seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Prediction {
    pub acting: f64,
    pub learning: f64,
    pub evaluation: f64,
    pub other: f64,
    pub total: f64,
}

/// The protocol's shape: training episodes and evaluated episodes (periodic and tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Protocol {
    pub train_episodes: f64,
    pub eval_episodes: f64,
    /// Of `eval_episodes`: the final tests, in `test_splits` splits of equal size.
    pub test_episodes: f64,
    pub test_splits: f64,
}

/// How many times faster one update runs on `threads` libtorch threads than on one. Measured
/// on the `per_visit` protocol (docs/performance.md): 6190 updates took 344 s on one thread in
/// a distributed run and 183 s on two in the single-process run beside it, 1.88x. More than
/// two threads were never measured on these 2-core machines, so the model gives them no
/// further gain rather than a guessed one.
pub fn thread_speed(threads: u32) -> f64 {
    if threads >= 2 { 1.88 } else { 1.0 }
}

pub fn predict(c: &Costs, m: &Machine, p: &Protocol) -> Prediction {
    let updates = p.train_episodes * c.updates_per_episode * c.onpolicy_batch / m.onpolicy_batch.max(1.0);
    let learning = match m.gpu_flops {
        Some(f) => updates * c.flops_per_update / f,
        None => updates * c.seconds_per_update * thread_speed(c.learner_threads) / thread_speed(m.learner_threads),
    };
    let acting_work = p.train_episodes * c.acting_per_episode;
    let acting = if m.actors == 0 {
        acting_work
    } else {
        // A GPU learner keeps one core to drive it; a CPU learner's cores are shared in time.
        let host_cores = if m.gpu_flops.is_some() { (m.cores - 1.0).max(1.0) } else { m.cores };
        let local = (m.actors as f64).min(host_cores);
        // Remote cores add episodes per second up to what the link carries.
        let per_core = 1.0 / c.acting_per_episode.max(1e-12);
        let remote_rate = (m.remote_cores * per_core).min(if c.bytes_per_episode > 0.0 { m.link_bytes_per_s / c.bytes_per_episode } else { f64::INFINITY });
        p.train_episodes / (local * per_core + remote_rate)
    };
    let on_actors = m.eval_on_actors && m.actors > 0;
    let (acting, evaluation, local_acting_work) = if on_actors {
        // Periodic evaluations are actor work (the core-seconds measured in the learner), on
        // every actor core; the tests follow training, a split per actor at a time.
        let host_cores = if m.gpu_flops.is_some() { (m.cores - 1.0).max(1.0) } else { m.cores };
        let local = (m.actors as f64).min(host_cores);
        let tests = p.test_episodes * c.eval_per_episode;
        let periodic = (p.eval_episodes - p.test_episodes).max(0.0) * c.eval_per_episode;
        let with_evals = acting.max((acting_work + periodic) / (local + m.remote_cores));
        let rounds = (p.test_splits / (m.actors as f64 + m.remote_cores)).ceil();
        let local_share = local / (local + m.remote_cores);
        (with_evals, rounds * tests / p.test_splits.max(1.0), (acting_work + periodic) * local_share)
    } else {
        (acting, p.eval_episodes * c.eval_per_episode, acting_work.min(acting * (m.actors as f64).min(m.cores)))
    };
    let other = p.train_episodes * c.other_per_episode;
    let cpu_learner_takes_every_core = m.gpu_flops.is_none() && m.learner_threads as f64 >= m.cores;
    let train = if m.actors == 0 || m.shares_ahead == 0 || cpu_learner_takes_every_core {
        acting + learning
    } else {
        let learner_cores = if m.gpu_flops.is_some() { 1.0 } else { m.learner_threads as f64 };
        acting.max(learning).max((local_acting_work + learning * learner_cores) / m.cores)
    };
    Prediction { acting, learning, evaluation, other, total: train + evaluation + other }
}

/// Signed relative error of a prediction against a measurement.
pub fn error(predicted: f64, measured: f64) -> f64 {
    (predicted - measured) / measured
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: Costs = Costs {
        acting_per_episode: 0.08,
        updates_per_episode: 1.0,
        onpolicy_batch: 4.0,
        seconds_per_update: 0.04,
        learner_threads: 2,
        eval_per_episode: 0.02,
        other_per_episode: 0.001,
        bytes_per_episode: 100_000.0,
        flops_per_update: 4e9,
    };
    const P: Protocol = Protocol { train_episodes: 1000.0, eval_episodes: 500.0, test_episodes: 200.0, test_splits: 2.0 };
    /// The costs as measured on one learner thread, for machines of one thread.
    const C1: Costs = Costs { learner_threads: 1, ..C };
    const LOCAL: Machine =
        Machine { cores: 2.0, actors: 0, remote_cores: 0.0, link_bytes_per_s: 0.0, learner_threads: 2, shares_ahead: 0, gpu_flops: None, onpolicy_batch: 4.0, eval_on_actors: false };

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn the_single_process_mode_adds_every_stage() {
        let p = predict(&C, &LOCAL, &P);
        // 80 s acting + 40 s learning + 10 s evaluation + 1 s other.
        assert!(close(p.acting, 80.0) && close(p.learning, 40.0) && close(p.evaluation, 10.0) && close(p.other, 1.0), "{p:?}");
        assert!(close(p.total, 131.0), "{p:?}");
    }

    #[test]
    fn actors_split_the_acting_and_overlap_only_where_a_core_is_left() {
        // Two actors on two cores: 40 s of acting; lock-step adds the 40 s of learning.
        let lockstep = predict(&C, &Machine { actors: 2, ..LOCAL }, &P);
        assert!(close(lockstep.acting, 40.0) && close(lockstep.total, 40.0 + 40.0 + 11.0), "{lockstep:?}");
        // Running ahead does not help while the learner's threads hold both cores...
        assert!(close(predict(&C, &Machine { actors: 2, shares_ahead: 1, ..LOCAL }, &P).total, lockstep.total));
        // ...and overlaps once one thread leaves a core, as far as 2 cores can do 80 s of acting
        // and 40 s of learning: max(40, 40, (80 + 40) / 2) + 11.
        let ahead = predict(&C1, &Machine { actors: 2, shares_ahead: 1, learner_threads: 1, ..LOCAL }, &P);
        assert!(close(ahead.total, 71.0), "{ahead:?}");
        // With 4 cores for 2 actors and the learner, the overlap is whole: max(40, 40) + 11.
        let roomy = predict(&C1, &Machine { cores: 4.0, actors: 2, shares_ahead: 1, learner_threads: 1, ..LOCAL }, &P);
        assert!(close(roomy.total, 51.0), "{roomy:?}");
        // More actors than cores act no faster.
        assert!(close(predict(&C, &Machine { actors: 8, ..LOCAL }, &P).acting, 40.0));
        // One actor with a share of 2 halves the on-policy batch: twice the updates.
        let one = predict(&C, &Machine { actors: 1, onpolicy_batch: 2.0, ..LOCAL }, &P);
        assert!(close(one.learning, 80.0) && close(one.acting, 80.0), "{one:?}");
    }

    #[test]
    fn evaluations_on_the_actors_are_actor_work_and_only_the_tests_follow_training() {
        // 300 periodic episodes (6 s) join the 80 s of acting; 200 test episodes in 2 splits.
        // 4 actors on 6 cores, 1 learner thread, 1 share ahead: acting (80 + 6) / 4 = 21.5 s,
        // learning 40 s, cores: (86 + 40) / 6 = 21 s; the tests, one split per actor at once:
        // 100 episodes, 2 s. Total max(21.5, 40, 21) + 2 + 1.
        let m = Machine { cores: 6.0, actors: 4, shares_ahead: 1, learner_threads: 1, eval_on_actors: true, ..LOCAL };
        let p = predict(&C1, &m, &P);
        assert!(close(p.acting, 21.5) && close(p.evaluation, 2.0) && close(p.total, 43.0), "{p:?}");
        // In the learner, the 10 s of evaluation come after: 40 + 10 + 1.
        assert!(close(predict(&C1, &Machine { eval_on_actors: false, ..m }, &P).total, 51.0));
        // One actor runs both splits one after the other: 4 s of tests.
        let one = predict(&C1, &Machine { actors: 1, ..m }, &P);
        assert!(close(one.evaluation, 4.0) && close(one.acting, 86.0), "{one:?}");
        // The single-process mode keeps its evaluation whatever the flag says.
        assert!(close(predict(&C, &Machine { eval_on_actors: true, ..LOCAL }, &P).total, 131.0));
    }

    #[test]
    fn an_update_on_fewer_threads_than_the_calibration_costs_what_their_speed_says() {
        // Calibrated on 2 threads (40 s of learning): one thread takes 40 * 1.88 = 75.2 s.
        let one = predict(&C, &Machine { learner_threads: 1, ..LOCAL }, &P);
        assert!(close(one.learning, 75.2), "{one:?}");
        // Calibrated on one: two threads take 40 / 1.88; more than two gain nothing further.
        assert!(close(predict(&C1, &LOCAL, &P).learning, 40.0 / 1.88));
        assert!(close(predict(&C1, &Machine { learner_threads: 8, ..LOCAL }, &P).learning, 40.0 / 1.88));
        assert!(close(predict(&C, &Machine { learner_threads: 8, ..LOCAL }, &P).learning, 40.0));
    }

    #[test]
    fn remote_cores_add_what_the_link_carries_and_a_gpu_takes_the_flops() {
        // 6 remote cores would act 75 episodes/s; a 1 MB/s link carries 10 episodes/s.
        let m = Machine { actors: 2, remote_cores: 6.0, link_bytes_per_s: 1e6, ..LOCAL };
        // 2 local cores act 25 episodes/s, plus 10 over the link: 1000 / 35 s.
        assert!(close(predict(&C, &m, &P).acting, 1000.0 / 35.0));
        let fast_link = Machine { link_bytes_per_s: 1e12, ..m };
        assert!(close(predict(&C, &fast_link, &P).acting, 10.0), "8 cores: 100 episodes/s");
        // A GPU at 1e12 FLOP/s: 4 ms per update, one core left to the actors (of 2), overlapped:
        // max(80, 4, (80 + 4) / 2) + 11.
        let gpu = Machine { actors: 2, shares_ahead: 1, gpu_flops: Some(1e12), ..LOCAL };
        let p = predict(&C, &gpu, &P);
        assert!(close(p.learning, 4.0) && close(p.acting, 80.0) && close(p.total, 80.0 + 11.0), "{p:?}");
        assert!(close(error(110.0, 100.0), 0.1) && close(error(90.0, 100.0), -0.1));
    }
}
