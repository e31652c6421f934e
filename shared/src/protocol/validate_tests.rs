use proptest::prelude::*;

use super::*;
use crate::protocol::messages::{TrajectoryShape, LAYOUT_VERSION, TRAJECTORY_MAGIC};
use crate::trajectory::{EpisodeEnd, TrajectoryMeta};

const LIMITS: ContentLimits = ContentLimits { max_abs_reward: 100.0, max_episode_steps: 20 };

fn step(action: u8, reward: f32, terminated: u8) -> StepRecord {
    StepRecord { mu: [0.2, 0.5, 0.3], reward, action, terminated, _pad: [0; 2] }
}

fn slots(n: usize) -> Vec<ViewSlot> {
    (0..n).map(|i| ViewSlot { hash: i as u64, flags: if i % 2 == 0 { VIEW_HASHED } else { VIEW_PIXELS | VIEW_HASHED }, _pad: 0 }).collect()
}

fn header(steps: usize, episode: EpisodeEnd) -> TrajectoryHeader {
    let shape = TrajectoryShape { max_steps: 20, height: 4, width: 4 };
    TrajectoryHeader::new(&shape, steps, &TrajectoryMeta { actor_id: 3, policy_version: 1, seq: 0, episode })
}

/// A three-step trajectory that reached the goal: valid in every respect.
fn goal_reached() -> (TrajectoryHeader, Vec<StepRecord>) {
    let steps = vec![step(1, -0.01, 0), step(0, -0.01, 0), step(2, 10.0, 1)];
    let e = EpisodeEnd { ended: 1, success: 1, _pad: [0; 2], length: 3, episode_return: 9.98 };
    (header(3, e), steps)
}

fn check(h: &TrajectoryHeader, steps: &[StepRecord]) -> Result<(), Refusal> {
    check_content(h, steps, &slots(steps.len() + 2), &LIMITS)
}

#[test]
fn honest_trajectories_pass() {
    let (h, steps) = goal_reached();
    assert_eq!(check(&h, &steps), Ok(()));
    // Cut mid-episode: no statistics yet.
    let mid = vec![step(1, -0.01, 0); 20];
    assert_eq!(check(&header(20, EpisodeEnd::default()), &mid), Ok(()));
    // Truncated at the episode limit after 20 actions over two trajectories: ended, no success.
    let e = EpisodeEnd { ended: 1, success: 0, _pad: [0; 2], length: 20, episode_return: -0.2 };
    assert_eq!(check(&header(4, e), &mid[..4]), Ok(()));
    // Off the road.
    let e = EpisodeEnd { ended: 1, success: 0, _pad: [0; 2], length: 2, episode_return: -5.01 };
    assert_eq!(check(&header(2, e), &[step(1, -0.01, 0), step(0, -5.0, 1)]), Ok(()));
    assert!(h.layout_version == LAYOUT_VERSION && h.magic == TRAJECTORY_MAGIC);
}

#[test]
fn each_malformed_record_is_refused_for_its_reason() {
    let (h, good) = goal_reached();
    let with = |f: &dyn Fn(&mut StepRecord)| {
        let mut s = good.clone();
        f(&mut s[1]);
        check(&h, &s)
    };
    assert_eq!(with(&|s| s.action = 7), Err(Refusal::Action));
    assert_eq!(with(&|s| s.action = 3), Err(Refusal::Action));
    assert_eq!(with(&|s| s.mu[2] = f32::NAN), Err(Refusal::MuInvalid));
    assert_eq!(with(&|s| s.mu[0] = f32::INFINITY), Err(Refusal::MuInvalid));
    assert_eq!(with(&|s| s.mu = [-0.5, 1.0, 0.5]), Err(Refusal::MuInvalid));
    assert_eq!(with(&|s| s.mu = [0.0, 0.0, 0.0]), Err(Refusal::MuSum));
    assert_eq!(with(&|s| s.mu = [0.5, 0.5, 0.5]), Err(Refusal::MuSum));
    assert_eq!(with(&|s| s.mu = [0.2, 0.8, 0.0 + 0.0005]), Ok(()), "within the tolerance");
    assert_eq!(with(&|s| { s.mu = [0.0, 0.5, 0.5]; s.action = 0 }), Err(Refusal::MuTaken));
    assert_eq!(with(&|s| s.reward = 1e30), Err(Refusal::Reward));
    assert_eq!(with(&|s| s.reward = f32::NAN), Err(Refusal::Reward));
    assert_eq!(with(&|s| s.reward = -100.5), Err(Refusal::Reward));
    assert_eq!(with(&|s| s.terminated = 2), Err(Refusal::Flag));
    assert_eq!(with(&|s| s.terminated = 1), Err(Refusal::TerminalNotLast));
}

#[test]
fn episode_statistics_must_agree_with_the_steps() {
    let (h, steps) = goal_reached();
    let with = |f: &dyn Fn(&mut EpisodeEnd)| {
        let mut h = h;
        f(&mut h.episode);
        check(&h, &steps)
    };
    assert_eq!(with(&|e| e.ended = 2), Err(Refusal::Flag));
    assert_eq!(with(&|e| e.success = 5), Err(Refusal::Flag));
    assert_eq!(with(&|e| e.ended = 0), Err(Refusal::Episode), "terminated without an episode end");
    assert_eq!(with(&|e| e.length = 2), Err(Refusal::Episode), "shorter than its own steps");
    assert_eq!(with(&|e| e.length = 21), Err(Refusal::Episode), "longer than max_episode_steps");
    assert_eq!(with(&|e| e.episode_return = f32::NAN), Err(Refusal::Episode));
    assert_eq!(with(&|e| e.episode_return = 301.0), Err(Refusal::Episode), "3 steps of at most 100 each");
    // Success claimed by a trajectory that did not terminate.
    let mut open = steps.clone();
    open[2].terminated = 0;
    assert_eq!(check(&h, &open), Err(Refusal::Episode));
    // Statistics on a trajectory that did not end an episode.
    let mid = vec![step(1, -0.01, 0); 2];
    let e = EpisodeEnd { ended: 0, success: 0, _pad: [0; 2], length: 4, episode_return: 0.0 };
    assert_eq!(check(&header(2, e), &mid), Err(Refusal::Episode));
}

#[test]
fn view_slots_and_counts_must_be_well_formed() {
    let (h, steps) = goal_reached();
    let mut s = slots(5);
    s[4].flags = 0;
    assert_eq!(check_content(&h, &steps, &s, &LIMITS), Err(Refusal::ViewSlot));
    s[4].flags = 0x10 | VIEW_PIXELS;
    assert_eq!(check_content(&h, &steps, &s, &LIMITS), Err(Refusal::ViewSlot));
    assert_eq!(check_content(&h, &steps, &slots(4), &LIMITS), Err(Refusal::Layout), "one slot short");
    assert_eq!(check_content(&h, &steps[..2], &slots(4), &LIMITS), Err(Refusal::Layout), "header says 3 steps");
    assert_eq!(check_content(&header(1, EpisodeEnd::default()), &[], &slots(2), &LIMITS), Err(Refusal::Layout));
}

#[test]
fn sequence_numbers_rise_per_actor_and_zero_is_a_restart() {
    let mut s = SequenceCheck::default();
    assert_eq!(s.accept(1, 0), Ok(()));
    assert_eq!(s.accept(1, 1), Ok(()));
    assert_eq!(s.accept(2, 5), Ok(()), "first sight of an actor");
    assert_eq!(s.accept(1, 4), Ok(()));
    assert_eq!(s.gaps, 2, "2 and 3 were overwritten");
    assert_eq!(s.accept(1, 4), Err(Refusal::Sequence), "a repeat");
    assert_eq!(s.accept(1, 2), Err(Refusal::Sequence), "backwards");
    assert_eq!(s.accept(1, 0), Ok(()));
    assert_eq!(s.restarts, 1);
    assert_eq!(s.accept(1, 1), Ok(()));
    assert_eq!(s.gaps, 2, "refusals and restarts add no gaps");
}

#[test]
fn actor_ids_outside_the_run_are_refused_unless_a_bridge_admits_them() {
    let local = ActorIds { own: 0..2, remote: false };
    assert_eq!(local.check(1), Ok(()));
    assert_eq!(local.check(2), Err(Refusal::UnknownActor));
    assert_eq!(local.check(100), Err(Refusal::UnknownActor));
    assert_eq!(ActorIds { own: 0..2, remote: true }.check(100), Ok(()));
}

#[test]
fn refusals_are_counted_by_reason_and_actor() {
    let mut c = RefusalCounts::default();
    assert_eq!(c.add(Refused { actor_id: 4, reason: Refusal::Action }), 1);
    assert_eq!(c.add(Refused { actor_id: 4, reason: Refusal::Reward }), 2);
    assert_eq!(c.add(Refused { actor_id: 9, reason: Refusal::Action }), 1);
    assert_eq!(c.total, 3);
    assert_eq!(c.by_reason["action"], 2);
    assert_eq!(c.by_actor[&4]["reward"], 1);
    let json = serde_json::to_value(&c).unwrap();
    assert_eq!(json["by_actor"]["4"]["action"], 1);
    let keys: std::collections::HashSet<_> = Refusal::ALL.iter().map(|r| r.key()).collect();
    assert_eq!(keys.len(), Refusal::ALL.len(), "keys are distinct");
}

/// What the learner relies on for every trajectory it accepts: `gather` by action stays in
/// bounds, log μ(a) and the importance weights π/μ are finite, rewards and returns are finite,
/// flags are booleans and only the last step can end the episode.
fn learner_can_use(h: &TrajectoryHeader, steps: &[StepRecord]) -> bool {
    let n = steps.len();
    steps.iter().enumerate().all(|(t, s)| {
        (s.action as usize) < NUM_ACTIONS
            && s.mu.iter().all(|p| p.is_finite() && *p >= 0.0)
            && (1.0 / s.mu[s.action as usize]).is_finite()
            && s.mu[s.action as usize].ln().is_finite()
            && s.reward.is_finite()
            && s.reward.abs() <= LIMITS.max_abs_reward
            && s.terminated <= 1
            && (s.terminated == 0 || t + 1 == n)
    }) && h.episode.episode_return.is_finite()
        && h.episode.ended <= 1
        && h.episode.success <= 1
}

fn any_step() -> impl Strategy<Value = StepRecord> {
    (prop::array::uniform3(any::<u32>()), any::<u32>(), any::<u8>(), any::<u8>()).prop_map(|(mu, r, action, terminated)| StepRecord {
        mu: mu.map(f32::from_bits),
        reward: f32::from_bits(r),
        action,
        terminated,
        _pad: [0; 2],
    })
}

fn plausible_step() -> impl Strategy<Value = StepRecord> {
    (0.0f32..1.0, 0.0f32..1.0, 0u8..4, prop_oneof![Just(-0.01f32), Just(10.0), Just(-5.0), -200.0f32..200.0], 0u8..3).prop_map(|(a, b, action, reward, terminated)| {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        StepRecord { mu: [lo, hi - lo, 1.0 - hi], reward, action, terminated, _pad: [0; 2] }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Arbitrary bit patterns never panic the check, and what it accepts the learner can use.
    #[test]
    fn arbitrary_records_are_refused_or_usable(
        steps in prop::collection::vec(prop_oneof![any_step(), plausible_step()], 1..20),
        ended in 0u8..3, success in 0u8..3, length in 0u32..30, ret in any::<u32>(),
        flags in prop::collection::vec(0u32..8, 22),
    ) {
        let e = EpisodeEnd { ended, success, _pad: [0; 2], length, episode_return: f32::from_bits(ret) };
        let h = header(steps.len(), e);
        let s: Vec<ViewSlot> = flags[..steps.len() + 2].iter().map(|&f| ViewSlot { hash: 1, flags: f, _pad: 0 }).collect();
        if check_content(&h, &steps, &s, &LIMITS).is_ok() {
            prop_assert!(learner_can_use(&h, &steps));
            prop_assert!(s.iter().all(|v| v.flags != 0 && v.flags <= 3));
        }
    }

    /// One byte flipped anywhere in an honest trajectory's records: refused, or still usable.
    #[test]
    fn mutated_records_are_refused_or_usable(at in 0usize..60, byte in any::<u8>()) {
        let (h, mut steps) = goal_reached();
        // SAFETY: StepRecord is plain data without padding, valid for any bytes.
        let bytes = unsafe { core::slice::from_raw_parts_mut(steps.as_mut_ptr().cast::<u8>(), steps.len() * size_of::<StepRecord>()) };
        bytes[at % bytes.len()] = byte;
        if check(&h, &steps).is_ok() {
            prop_assert!(learner_can_use(&h, &steps));
        }
    }
}
