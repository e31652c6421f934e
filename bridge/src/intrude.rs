//! Test only (`navrl-bridge actors --intrude TAG/ID`, hidden): an actor host with a valid
//! certificate that, instead of running actors, tries what the learner host must refuse:
//! publishing weights and the end, announcing itself as host `TAG`, sending trajectories
//! under `TAG`'s key with `TAG`'s actor id `ID`, and sending that id under its own key
//! (outside the range it announced). `tests/remote.rs` checks that none of it got in.

use anyhow::Result;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use navrl::protocol::{TrajectoryHeader, TrajectoryShape, LAYOUT_VERSION, TRAJECTORY_MAGIC};
use navrl::trajectory::StepRecord;

use crate::link::{host_token, key};

/// Policy version the forged trajectories carry, so that a test can tell them apart.
pub const MARKER_VERSION: u64 = 0xBAD0_0000;
/// Forged trajectories of each kind.
pub const FORGED: u64 = 20;

/// `TAG/ID`: the host to pose as and one of its actor ids.
pub fn parse_target(s: &str) -> Result<(String, u32), String> {
    let (tag, id) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected TAG/ID"))?;
    let id = id.parse().map_err(|_| format!("`{s}`: ID must be a number"))?;
    crate::actor_host::parse_host_tag(tag).map(|t| (t, id))
}

fn forged_trajectory(shape: &TrajectoryShape, actor_id: u32, seq: u64) -> Result<Vec<u8>> {
    let h = TrajectoryHeader {
        magic: TRAJECTORY_MAGIC,
        layout_version: LAYOUT_VERSION,
        step_record_size: size_of::<StepRecord>() as u32,
        header_size: size_of::<TrajectoryHeader>() as u32,
        actor_id,
        max_steps: shape.max_steps as u32,
        steps: 1,
        height: shape.height as u32,
        width: shape.width as u32,
        policy_version: MARKER_VERSION,
        seq,
        ..Default::default()
    };
    Ok(crate::wire::encode_trajectory(&h, &vec![0u8; shape.payload_len().unwrap_or_default()], shape)?)
}

/// Sends every forged message once; returns the liveliness token posing as `victim`, which
/// must stay declared for the learner host to see it.
pub fn attempt(session: &Session, run_id: &str, own_tag: &str, (victim, victim_id): &(String, u32), weights: &[u8], shape: &TrajectoryShape) -> Result<zenoh::liveliness::LivelinessToken> {
    let err = |e: zenoh::Error| anyhow::anyhow!("intrude: {e}");
    let mut w = weights.to_vec();
    // The version field of the weights header (after magic, layout, header size, pad and len).
    w[24..32].copy_from_slice(&(MARKER_VERSION).to_ne_bytes());
    session.put(key(run_id, "weights"), w).wait().map_err(err)?;
    session.put(key(run_id, "end"), "end").wait().map_err(err)?;
    let token = session.liveliness().declare_token(host_token(run_id, victim, *victim_id, 1, false)).wait().map_err(err)?;
    // Blocking, as a real host publishes trajectories: a put that may be dropped on a busy link
    // would leave the learner host fewer forgeries to refuse than the test counts.
    for seq in 0..FORGED {
        for tag in [victim.as_str(), own_tag] {
            session.put(key(run_id, &format!("trajectories/{tag}")), forged_trajectory(shape, *victim_id, seq)?).congestion_control(CongestionControl::Block).wait().map_err(err)?;
        }
    }
    tracing::warn!(victim, victim_id, "intrude: sent weights, end, a token as {victim}, and {FORGED} trajectories each under {victim}'s key and under this host's own key with id {victim_id}");
    Ok(token)
}
