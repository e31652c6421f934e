//! `navrl-bridge hostile-source` (hidden, for tests): an actor stand-in that joins a run like an
//! actor and sends trajectories that break each rule of `navrl::protocol::validate`, `count` of
//! each, then idles until SIGTERM (so a supervisor that restarts dead actors does not make it
//! send them again). Everything else about each trajectory is valid, so each one is refused for
//! exactly the reason it was built to break, and the learner's counts can be compared with
//! [`PLAN`].

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Result;

use navrl::config::ConfigLoader;
use navrl::protocol::validate::Refusal;
use navrl::protocol::{self, channels, TrajectoryHeader, TrajectoryPublisher, ViewSlot};
use navrl::trajectory::{EpisodeEnd, StepRecord, TrajectoryMeta};

/// The actor id the hostile source claims for its `UnknownActor` trajectories.
pub const FOREIGN_ACTOR: u32 = 9999;

/// What is sent, in order: each reason the learner knows is broken `count` times.
pub const PLAN: [Refusal; Refusal::ALL.len()] = Refusal::ALL;

fn good_step() -> StepRecord {
    StepRecord { mu: [0.25, 0.5, 0.25], reward: -0.01, action: 1, terminated: 0, _pad: [0; 2] }
}

/// Two steps that break `reason` (or none, for the reasons carried by the metadata).
fn steps_breaking(reason: Refusal) -> Vec<StepRecord> {
    let mut s = vec![good_step(), good_step()];
    match reason {
        Refusal::Action => s[0].action = 7,
        Refusal::MuInvalid => s[1].mu[2] = f32::NAN,
        Refusal::MuSum => s[0].mu = [0.5, 0.5, 0.5],
        Refusal::MuTaken => s[0].mu = [0.5, 0.0, 0.5],
        Refusal::Reward => s[1].reward = 1e30,
        Refusal::Flag => s[0].terminated = 2,
        Refusal::TerminalNotLast => s[0].terminated = 1,
        _ => {}
    }
    s
}

/// The hostile source's command: this binary's hidden `hostile-source`, then `args`.
pub fn source_command(args: Vec<String>) -> Result<(std::path::PathBuf, Vec<String>)> {
    let me = std::env::current_exe()?;
    Ok((me, std::iter::once("hostile-source".to_string()).chain(args).collect()))
}

pub fn run(config: &std::path::Path, run_id: &str, domain: Option<&str>, actor_id: u32, count: u32) -> Result<()> {
    let stop = navrl::process::stop_flag()?;
    let mut l = ConfigLoader::new();
    l.file(config)?;
    let cfg = l.finish()?;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = protocol::create_node(&format!("navrl-hostile-{actor_id}"), &channels::domain(domain.unwrap_or(run_id))?)?;
    let tch_ = channels::trajectory_channel(&cfg, &protocol::secret::scope(run_id, &protocol::secret::secret_from_env()?));
    let own = TrajectoryPublisher::new(&node, &tch_, actor_id, 1)?;
    let foreign = TrajectoryPublisher::new(&node, &tch_, FOREIGN_ACTOR, 1)?;
    let raw = protocol::trajectory_service(&node, &tch_)?;
    let len = tch_.shape.payload_len().expect("a valid shape");
    let raw = raw.publisher_builder().initial_max_slice_len(len).create()?;
    let view = vec![100u8; tch_.shape.view_len()];
    // Connected before the first send, or iceoryx2 delivers to nobody.
    while !own.learner_connected() && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut seq = 10u64;
    for reason in PLAN {
        for _ in 0..count {
            if matches!(reason, Refusal::Layout | Refusal::ViewSlot) {
                let meta = TrajectoryMeta { actor_id, policy_version: 0, seq, episode: EpisodeEnd::default() };
                let payload = raw_payload(&tch_.shape, reason);
                let mut s = raw.loan_slice_uninit(len)?;
                *s.user_header_mut() = TrajectoryHeader::new(&tch_.shape, 1, &meta);
                s.write_from_fn(|i| payload[i]).send()?;
                seq += 1;
                continue;
            }
            let publisher = if reason == Refusal::UnknownActor { &foreign } else { &own };
            let mut t = publisher.loan()?;
            t.set_goal_view(&view, None)?;
            t.push_state_view(&view, None)?;
            for s in steps_breaking(reason) {
                t.push_step(s)?;
                t.push_state_view(&view, None)?;
            }
            let episode = match reason {
                // Says the episode ended with success although nothing terminated.
                Refusal::Episode => EpisodeEnd { ended: 1, success: 1, _pad: [0; 2], length: 2, episode_return: -0.02 },
                _ => EpisodeEnd::default(),
            };
            // Below the last accepted number, and not 0 (which would mean a restart).
            let this_seq = if reason == Refusal::Sequence { 1 } else { seq };
            let id = if reason == Refusal::UnknownActor { FOREIGN_ACTOR } else { actor_id };
            t.send(TrajectoryMeta { actor_id: id, policy_version: 0, seq: this_seq, episode })?;
            seq += 1;
        }
        // One honest trajectory after each kind: the learner accepts it, so the sequence
        // numbers it has seen rise past 1 before the backwards ones arrive.
        let mut t = own.loan()?;
        t.set_goal_view(&view, None)?;
        t.push_state_view(&view, None)?;
        t.push_step(good_step())?;
        t.push_state_view(&view, None)?;
        t.send(TrajectoryMeta { actor_id, policy_version: 0, seq, episode: EpisodeEnd::default() })?;
        seq += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::info!(sent = PLAN.len() as u32 * count, "hostile trajectories sent; idling");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}

/// A one-step payload written byte by byte, as only a foreign program would: for `Layout`
/// all zeros (no view slot says what it holds), for `ViewSlot` a valid step whose view slots
/// carry a flag bit the layout does not know, at the layout's own offsets.
fn raw_payload(shape: &protocol::TrajectoryShape, reason: Refusal) -> Vec<u8> {
    let mut p = vec![0u8; shape.payload_len().expect("a valid shape")];
    if reason == Refusal::ViewSlot {
        let slot = ViewSlot { hash: 0, flags: 0x10 | protocol::VIEW_PIXELS, _pad: 0 };
        for i in 0..3 {
            p[shape.slot_offset(i)..][..size_of::<ViewSlot>()].copy_from_slice(&as_bytes(&slot));
        }
        let at = shape.records_offset();
        p[at..][..size_of::<StepRecord>()].copy_from_slice(&as_bytes(&good_step()));
    }
    p
}

fn as_bytes<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: T is one of the layout's plain-data structs without padding (ViewSlot, StepRecord).
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reason_of_the_plan_is_distinct_and_the_steps_break_it() {
        let mut seen = std::collections::HashSet::new();
        assert!(PLAN.iter().all(|r| seen.insert(*r)));
        let limits = navrl::protocol::validate::ContentLimits { max_abs_reward: 100.0, max_episode_steps: 20 };
        let shape = protocol::TrajectoryShape { max_steps: 4, height: 2, width: 2 };
        let slots = vec![ViewSlot { hash: 0, flags: protocol::VIEW_PIXELS, _pad: 0 }; 4];
        for reason in PLAN {
            let steps = steps_breaking(reason);
            let h = TrajectoryHeader::new(&shape, 2, &TrajectoryMeta { actor_id: 1, policy_version: 0, seq: 5, episode: EpisodeEnd::default() });
            let r = navrl::protocol::validate::check_content(&h, &steps, &slots, &limits);
            let by_records = [Refusal::Action, Refusal::MuInvalid, Refusal::MuSum, Refusal::MuTaken, Refusal::Reward, Refusal::Flag, Refusal::TerminalNotLast];
            if by_records.contains(&reason) {
                assert_eq!(r, Err(reason));
            } else {
                assert_eq!(r, Ok(()), "{reason}: the steps themselves are valid");
            }
        }
    }
}
