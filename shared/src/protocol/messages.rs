//! The message formats both sides share: the iceoryx2 user headers and the byte layout of a
//! trajectory payload.
//!
//! A trajectory sample is a `[u8]` payload with a [`TrajectoryHeader`] as user header. For a
//! given [`TrajectoryShape`] the payload always has the same length and fixed offsets:
//!
//! ```text
//! [ViewSlot; max_steps + 2] | [StepRecord; max_steps] | goal view (h*w) | state view 0 | ... | state view max_steps
//! ```
//!
//! A view is the pooled network input ([`crate::model::input::pool`]): `height x width` of a
//! [`TrajectoryShape`] are the picture's sides divided by `model.downsample`.
//!
//! Fixed offsets let an actor fill a loan in place, one environment step at a time, without
//! knowing in advance where the episode ends. Only `steps` records and `steps + 1` state views
//! are valid; the rest is whatever the chunk held before and is never read.
//!
//! View slot 0 describes the goal view, slot `1 + t` state view `t`: the view's content hash
//! and whether its bytes were written. An actor leaves out the bytes of a view the learner
//! has announced it holds (the "views-held" list, [`HeldViewsHeader`]), so a map with few
//! distinct views costs a few bytes per step instead of a whole image.
//!
//! A weights sample is an `[f32]` payload (the flat parameters) with a [`WeightsHeader`].
//!
//! An evaluation request is an `[f32]` payload (the flat weights to evaluate, laid out as the
//! weights sample's) with an [`EvalRequestHeader`] naming the actor that is to run it; its
//! report is an `[EvalEpisode]` payload (one record per episode, in episode order) with an
//! [`EvalReportHeader`]. Evaluation episodes travel only as these records, never as
//! trajectories, so they cannot reach the replay.

use core::mem::{align_of, size_of};

use iceoryx2::prelude::ZeroCopySend;

use super::error::LayoutError;
use crate::map::NUM_ACTIONS;
use crate::trajectory::{EpisodeEnd, StepRecord, TrajectoryMeta};

/// Bump whenever a header, `StepRecord` or the payload layout changes. It is checked in every
/// header and, via the header type names below, by iceoryx2 when a service is opened.
pub const LAYOUT_VERSION: u32 = 5;
/// "NVTR": first field of every trajectory header.
pub const TRAJECTORY_MAGIC: u32 = u32::from_le_bytes(*b"NVTR");
/// "NVWT": first field of every weights header.
pub const WEIGHTS_MAGIC: u32 = u32::from_le_bytes(*b"NVWT");
/// "NVEQ": first field of every evaluation request header.
pub const EVAL_REQUEST_MAGIC: u32 = u32::from_le_bytes(*b"NVEQ");
/// "NVER": first field of every evaluation report header.
pub const EVAL_REPORT_MAGIC: u32 = u32::from_le_bytes(*b"NVER");
/// "NVHV": first field of every views-held header.
pub const HELD_VIEWS_MAGIC: u32 = u32::from_le_bytes(*b"NVHV");

/// `ViewSlot::flags`: the view's bytes follow in its view slot.
pub const VIEW_PIXELS: u32 = 1;
/// `ViewSlot::flags`: `hash` is the view's content hash (xxh3-64 of its bytes).
pub const VIEW_HASHED: u32 = 2;

/// What the payload says about one view: bytes written, hash known, or both. A slot with
/// `VIEW_HASHED` but not `VIEW_PIXELS` refers to a view the learner announced it holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct ViewSlot {
    pub hash: u64,
    pub flags: u32,
    pub _pad: u32,
}
const _: () = assert!(size_of::<ViewSlot>() == 16);

// Step records are read back as `&[StepRecord]` straight from shared memory. That is sound only
// because the struct has no padding (every byte is written when a record is stored) and every
// bit pattern of its f32/u8 fields is a valid value.
const _: () = assert!(size_of::<StepRecord>() == 4 * NUM_ACTIONS + 8);

// SAFETY: `EpisodeEnd` is `#[repr(C)]` and made of u8/u32/f32 only: no pointers, no heap,
// valid for any bit pattern, so it may live in shared memory.
unsafe impl ZeroCopySend for EpisodeEnd {}

/// User header of a trajectory sample. The type name carries the layout version, so iceoryx2
/// refuses to connect binaries of different versions (`OpenError::IncompatibleTypes`).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::TrajectoryHeader/v5")]
pub struct TrajectoryHeader {
    pub magic: u32,
    pub layout_version: u32,
    pub step_record_size: u32,
    pub header_size: u32,
    pub actor_id: u32,
    pub max_steps: u32,
    /// Valid step records; `steps + 1` state views are valid.
    pub steps: u32,
    pub height: u32,
    pub width: u32,
    pub _pad: u32,
    pub policy_version: u64,
    /// Per-actor sequence number; gaps mean the learner's inbox overflowed.
    pub seq: u64,
    pub episode: EpisodeEnd,
    /// Explicit tail padding, so that no byte of the header is left unwritten.
    pub _pad2: u32,
}

/// What each of the learner's own actors may act with one weights version: `trajectories`
/// (its share of the round; 0: never waits), and `ahead` shares more while the learner trains.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Share {
    pub trajectories: u32,
    pub ahead: u32,
}

impl Share {
    /// Trajectories an actor may send with one version before it waits (0: never waits).
    pub fn allowance(&self) -> u64 {
        self.trajectories as u64 * (1 + self.ahead as u64)
    }
}

/// User header of a weights sample; the type name carries the layout version.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::WeightsHeader/v5")]
pub struct WeightsHeader {
    pub magic: u32,
    pub layout_version: u32,
    pub header_size: u32,
    /// Trajectories each of the learner's own actors acts with this version before it waits
    /// for the next (its share of the round, learner/src/distributed/round.rs); 0: actors never
    /// wait.
    pub share: u32,
    /// Shares beyond this version's an actor may act with it while the learner trains (0:
    /// lock-step); the learner's split of the cores sets it per publication.
    pub ahead: u32,
    pub _pad: u32,
    /// Number of f32 parameters in the payload.
    pub len: u64,
    /// Version of the weights (the learner's update count).
    pub version: u64,
    /// The learner's training-episode count, so actors can drive ε schedules.
    pub episodes: u64,
    /// CLOCK_MONOTONIC (the same clock in every process of a host) when the learner sent it,
    /// nanoseconds: actors measure how long weights take to reach them.
    pub published_at_ns: u64,
}

/// User header of the views-held list: the payload is `len` content hashes (`[u64]`), every
/// view the learner keeps for the rest of the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::HeldViewsHeader/v5")]
pub struct HeldViewsHeader {
    pub magic: u32,
    pub layout_version: u32,
    pub len: u64,
}

/// User header of an evaluation request: the learner asks actor `actor_id` to run one whole
/// evaluation of the weights in the payload (`len` f32 values).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::EvalRequestHeader/v5")]
pub struct EvalRequestHeader {
    pub magic: u32,
    pub layout_version: u32,
    pub header_size: u32,
    /// The actor that is to run it; every other actor ignores the request.
    pub actor_id: u32,
    /// The learner's id of the request, echoed by the report.
    pub request_id: u64,
    /// Salt of the evaluation's seed: `eval_seed(run.seed, salt)`.
    pub salt: u64,
    /// Version of the weights (the learner's update count when it took them).
    pub weights_version: u64,
    /// The training-episode count the evaluation stands for (its metrics row).
    pub at_episodes: u64,
    /// Number of f32 parameters in the payload.
    pub len: u64,
    pub episodes: u32,
    /// [`split_code`] of the conditions and goals the episodes draw from.
    pub split: u8,
    /// 1: act greedily (argmax π); 0: sample.
    pub greedy: u8,
    pub _pad: [u8; 2],
}

/// User header of an evaluation report; the payload holds `episodes` [`EvalEpisode`] records.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::EvalReportHeader/v5")]
pub struct EvalReportHeader {
    pub magic: u32,
    pub layout_version: u32,
    pub header_size: u32,
    pub actor_id: u32,
    pub request_id: u64,
    /// Policy entropy summed over every step of every episode, nats.
    pub entropy_sum: f64,
    /// Steps taken by all episodes together.
    pub steps: u64,
    /// What the episodes drew: pictures per condition family, in `Family::ALL` order, then
    /// pictures of the reference condition.
    pub families: [u64; 6],
    /// Smallest and largest condition seed drawn, when `has_seeds` is 1.
    pub seed_lo: u64,
    pub seed_hi: u64,
    pub episodes: u32,
    pub has_seeds: u8,
    pub _pad: [u8; 3],
}

/// One evaluated episode of a report.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::EvalEpisode/v5")]
pub struct EvalEpisode {
    pub episode_return: f32,
    /// Actions taken (the nodes visited, plus one for a final step off the road).
    pub length: u32,
    /// Node indices of the start and the goal.
    pub start: u32,
    pub goal: u32,
    pub success: u8,
    /// 0: out of actions, 1: off the road, 2: at the goal.
    pub outcome: u8,
    pub _pad: [u8; 2],
}

const _: () = assert!(size_of::<EvalRequestHeader>() == 64 && size_of::<EvalReportHeader>() == 112 && size_of::<EvalEpisode>() == 20);

/// The byte an evaluation request carries for a split: bit 0 unseen conditions, bit 1 unseen goals.
pub fn split_code(split: crate::env::Split) -> u8 {
    use crate::env::appearance::{Conditions, Goals};
    (split.conditions == Conditions::Unseen) as u8 | ((split.goals == Goals::Unseen) as u8) << 1
}

/// The split of [`split_code`]'s byte; `None` for a byte no split has.
pub fn split_of(code: u8) -> Option<crate::env::Split> {
    use crate::env::appearance::{Conditions, Goals};
    (code < 4).then(|| crate::env::Split {
        conditions: if code & 1 != 0 { Conditions::Unseen } else { Conditions::Seen },
        goals: if code & 2 != 0 { Goals::Unseen } else { Goals::Seen },
    })
}

impl EvalRequestHeader {
    pub(crate) fn new(spec: &EvalSpec, len: usize) -> Self {
        EvalRequestHeader {
            magic: EVAL_REQUEST_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<Self>() as u32,
            actor_id: spec.actor_id,
            request_id: spec.request_id,
            salt: spec.salt,
            weights_version: spec.weights_version,
            at_episodes: spec.at_episodes,
            len: len as u64,
            episodes: spec.episodes,
            split: split_code(spec.split),
            greedy: spec.greedy as u8,
            _pad: [0; 2],
        }
    }

    /// The request as its parts; `None` when the split byte names no split.
    pub fn spec(&self) -> Option<EvalSpec> {
        Some(EvalSpec {
            request_id: self.request_id,
            actor_id: self.actor_id,
            salt: self.salt,
            episodes: self.episodes,
            split: split_of(self.split)?,
            greedy: self.greedy != 0,
            weights_version: self.weights_version,
            at_episodes: self.at_episodes,
        })
    }
}

/// What an evaluation request asks, besides its weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalSpec {
    pub request_id: u64,
    /// The actor that is to run it.
    pub actor_id: u32,
    pub salt: u64,
    pub episodes: u32,
    pub split: crate::env::Split,
    pub greedy: bool,
    pub weights_version: u64,
    pub at_episodes: u64,
}

fn outcome_code(o: crate::env::Outcome) -> u8 {
    use crate::env::Outcome;
    match o {
        Outcome::Moved => 0,
        Outcome::Offroad => 1,
        Outcome::Goal => 2,
    }
}

fn outcome_of(code: u8) -> Option<crate::env::Outcome> {
    use crate::env::Outcome;
    [Outcome::Moved, Outcome::Offroad, Outcome::Goal].get(code as usize).copied()
}

impl EvalEpisode {
    pub fn from_score(s: &crate::eval::EpisodeScore) -> Self {
        EvalEpisode {
            episode_return: s.episode_return,
            length: s.length,
            start: s.start as u32,
            goal: s.goal as u32,
            success: s.success as u8,
            outcome: outcome_code(s.outcome),
            _pad: [0; 2],
        }
    }

    /// The score; `None` for an outcome byte no outcome has.
    pub fn score(&self) -> Option<crate::eval::EpisodeScore> {
        Some(crate::eval::EpisodeScore {
            start: self.start as usize,
            goal: self.goal as usize,
            length: self.length,
            outcome: outcome_of(self.outcome)?,
            episode_return: self.episode_return,
            success: self.success != 0,
        })
    }
}

impl EvalReportHeader {
    /// A report of no episodes on a request that asked for some: `actor_id` cannot run it
    /// (an actor host without evaluations), and the learner issues it elsewhere at once.
    pub fn declined(request_id: u64, actor_id: u32) -> Self {
        Self::new(request_id, actor_id, 0, 0.0, 0, &Default::default())
    }

    /// The header of a report on `request_id` by `actor_id`; the draws' goals travel in the
    /// episodes' records.
    pub fn new(request_id: u64, actor_id: u32, episodes: usize, entropy_sum: f64, steps: u64, draws: &crate::env::DrawLog) -> Self {
        let mut families = [0u64; 6];
        for (name, n) in &draws.families {
            let k = crate::render::Family::from_name(name).and_then(|f| crate::render::Family::ALL.iter().position(|&g| g == f)).unwrap_or(5);
            families[k] += n;
        }
        let (seed_lo, seed_hi) = draws.seeds.unwrap_or((0, 0));
        EvalReportHeader {
            magic: EVAL_REPORT_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<Self>() as u32,
            actor_id,
            request_id,
            entropy_sum,
            steps,
            families,
            seed_lo,
            seed_hi,
            episodes: episodes as u32,
            has_seeds: draws.seeds.is_some() as u8,
            _pad: [0; 3],
        }
    }

    /// The draws of the report's episodes (goals from their records).
    pub fn draws(&self, episodes: &[EvalEpisode]) -> crate::env::DrawLog {
        let mut d = crate::env::DrawLog::default();
        let names = crate::render::Family::ALL.iter().map(|f| f.name()).chain(["reference"]);
        for (name, &n) in names.zip(&self.families) {
            if n > 0 {
                d.families.insert(name.to_string(), n);
            }
        }
        d.seeds = (self.has_seeds != 0).then_some((self.seed_lo, self.seed_hi));
        d.goals = episodes.iter().map(|e| e.goal as usize).collect();
        d
    }
}

/// Checks an evaluation request's header: magic, version, header size, payload length.
pub fn check_eval_request_layout(h: &EvalRequestHeader, payload_len: usize) -> Result<(), LayoutError> {
    expect(h.magic, EVAL_REQUEST_MAGIC, |found, expected| LayoutError::Magic { found, expected })?;
    expect(h.layout_version, LAYOUT_VERSION, |found, expected| LayoutError::Version { found, expected })?;
    expect(h.header_size, size_of::<EvalRequestHeader>() as u32, |found, expected| LayoutError::HeaderSize { found, expected })?;
    if h.len != payload_len as u64 {
        return Err(LayoutError::PayloadLen { found: payload_len, expected: usize::try_from(h.len).unwrap_or(usize::MAX) });
    }
    Ok(())
}

/// Checks an evaluation report's header: magic, version, header size, one record per episode.
pub fn check_eval_report_layout(h: &EvalReportHeader, payload_len: usize) -> Result<(), LayoutError> {
    expect(h.magic, EVAL_REPORT_MAGIC, |found, expected| LayoutError::Magic { found, expected })?;
    expect(h.layout_version, LAYOUT_VERSION, |found, expected| LayoutError::Version { found, expected })?;
    expect(h.header_size, size_of::<EvalReportHeader>() as u32, |found, expected| LayoutError::HeaderSize { found, expected })?;
    if h.episodes as usize != payload_len {
        return Err(LayoutError::PayloadLen { found: payload_len, expected: h.episodes as usize });
    }
    Ok(())
}

const _: () = assert!(size_of::<TrajectoryHeader>() == 72 && size_of::<WeightsHeader>() == 56 && size_of::<HeldViewsHeader>() == 16);

/// CLOCK_MONOTONIC in nanoseconds: the same clock in every process of the machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec to write into; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Dimensions that fix a trajectory payload's layout. Both sides must use the same values;
/// they are also stored as a service attribute and checked when the service is opened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrajectoryShape {
    pub max_steps: usize,
    /// Sides of one view: the pooled network input's, not the picture's.
    pub height: usize,
    pub width: usize,
}

impl TrajectoryShape {
    /// Bytes of one view (state or goal).
    pub fn view_len(&self) -> usize {
        self.height * self.width
    }
    /// Offset of view slot `i` (0: goal, `1 + t`: state `t`).
    pub fn slot_offset(&self, i: usize) -> usize {
        i * size_of::<ViewSlot>()
    }
    /// Offset of the first step record.
    pub fn records_offset(&self) -> usize {
        (self.max_steps + 2) * size_of::<ViewSlot>()
    }
    pub(crate) fn goal_offset(&self) -> usize {
        self.records_offset() + self.max_steps * size_of::<StepRecord>()
    }
    pub(crate) fn state_offset(&self, t: usize) -> usize {
        self.goal_offset() + (1 + t) * self.view_len()
    }
    /// The byte ranges of a payload with `steps` steps that hold data, in payload order: the
    /// `steps + 2` view slots, the `steps` step records, the goal and `steps + 1` state views.
    pub fn valid_ranges(&self, steps: usize) -> [core::ops::Range<usize>; 3] {
        let records = self.records_offset();
        [
            0..self.slot_offset(steps + 2),
            records..records + steps * size_of::<StepRecord>(),
            self.goal_offset()..self.state_offset(steps + 1),
        ]
    }
    /// The payload length, `None` when it would overflow or a dimension is zero.
    pub fn payload_len(&self) -> Option<usize> {
        trajectory_payload_len(self.max_steps, self.height, self.width)
    }
    /// The shape as it appears in a header, for comparisons.
    pub(crate) fn as_u32(&self) -> (u32, u32, u32) {
        let c = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        (c(self.max_steps), c(self.height), c(self.width))
    }
}

/// Payload bytes of a trajectory sample: `max_steps + 2` view slots, `max_steps` records, one
/// goal view and `max_steps + 1` state views. `None` when a dimension is zero or the length
/// overflows.
pub fn trajectory_payload_len(max_steps: usize, height: usize, width: usize) -> Option<usize> {
    if max_steps == 0 || height == 0 || width == 0 {
        return None;
    }
    let view = height.checked_mul(width)?;
    let slots = max_steps.checked_add(2)?.checked_mul(size_of::<ViewSlot>())?;
    let records = max_steps.checked_mul(size_of::<StepRecord>())?;
    slots.checked_add(records)?.checked_add(view.checked_mul(max_steps.checked_add(2)?)?)
}

/// Alignment view slots (and, after them, step records) need to be read in place. iceoryx2
/// places the payload right after the user header, at a multiple of the header's alignment
/// (8): the header's size and alignment guarantee it. The receiver still checks each sample.
pub(crate) const PAYLOAD_ALIGN: usize = align_of::<ViewSlot>();
const _: () = assert!(size_of::<ViewSlot>().is_multiple_of(align_of::<StepRecord>()));
const _: () = assert!(
    align_of::<TrajectoryHeader>().is_multiple_of(PAYLOAD_ALIGN) && size_of::<TrajectoryHeader>().is_multiple_of(PAYLOAD_ALIGN)
);

impl TrajectoryHeader {
    /// The header of a trajectory of `steps` steps in `shape`'s layout.
    pub fn new(shape: &TrajectoryShape, steps: usize, meta: &TrajectoryMeta) -> Self {
        let (max_steps, height, width) = shape.as_u32();
        TrajectoryHeader {
            magic: TRAJECTORY_MAGIC,
            layout_version: LAYOUT_VERSION,
            step_record_size: size_of::<StepRecord>() as u32,
            header_size: size_of::<Self>() as u32,
            actor_id: meta.actor_id,
            max_steps,
            steps: steps as u32,
            height,
            width,
            _pad: 0,
            policy_version: meta.policy_version,
            seq: meta.seq,
            episode: meta.episode,
            _pad2: 0,
        }
    }

    pub fn meta(&self) -> TrajectoryMeta {
        TrajectoryMeta { actor_id: self.actor_id, policy_version: self.policy_version, seq: self.seq, episode: self.episode }
    }
}

impl WeightsHeader {
    pub(crate) fn new(len: usize, version: u64, episodes: u64, share: Share) -> Self {
        WeightsHeader {
            magic: WEIGHTS_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<Self>() as u32,
            share: share.trajectories,
            ahead: share.ahead,
            _pad: 0,
            len: len as u64,
            version,
            episodes,
            published_at_ns: monotonic_ns(),
        }
    }
}

impl HeldViewsHeader {
    pub(crate) fn new(len: usize) -> Self {
        HeldViewsHeader { magic: HELD_VIEWS_MAGIC, layout_version: LAYOUT_VERSION, len: len as u64 }
    }
}

fn expect(found: u32, expected: u32, err: fn(u32, u32) -> LayoutError) -> Result<(), LayoutError> {
    if found == expected {
        Ok(())
    } else {
        Err(err(found, expected))
    }
}

/// Checks that a trajectory header was written by a binary with our layout: magic, version,
/// record and header sizes, and `1 <= steps <= max_steps`.
pub fn check_layout(h: &TrajectoryHeader) -> Result<(), LayoutError> {
    expect(h.magic, TRAJECTORY_MAGIC, |found, expected| LayoutError::Magic { found, expected })?;
    expect(h.layout_version, LAYOUT_VERSION, |found, expected| LayoutError::Version { found, expected })?;
    expect(h.step_record_size, size_of::<StepRecord>() as u32, |found, expected| LayoutError::RecordSize { found, expected })?;
    expect(h.header_size, size_of::<TrajectoryHeader>() as u32, |found, expected| LayoutError::HeaderSize { found, expected })?;
    if h.steps == 0 || h.steps > h.max_steps {
        return Err(LayoutError::Steps { steps: h.steps, max_steps: h.max_steps });
    }
    Ok(())
}

/// Checks a views-held header: magic, version, and that `len` matches the payload.
pub fn check_held_views_layout(h: &HeldViewsHeader, payload_len: usize) -> Result<(), LayoutError> {
    expect(h.magic, HELD_VIEWS_MAGIC, |found, expected| LayoutError::Magic { found, expected })?;
    expect(h.layout_version, LAYOUT_VERSION, |found, expected| LayoutError::Version { found, expected })?;
    if h.len != payload_len as u64 {
        return Err(LayoutError::PayloadLen { found: payload_len, expected: usize::try_from(h.len).unwrap_or(usize::MAX) });
    }
    Ok(())
}

/// Checks a weights header: magic, version, header size, and that `len` matches the payload.
pub fn check_weights_layout(h: &WeightsHeader, payload_len: usize) -> Result<(), LayoutError> {
    expect(h.magic, WEIGHTS_MAGIC, |found, expected| LayoutError::Magic { found, expected })?;
    expect(h.layout_version, LAYOUT_VERSION, |found, expected| LayoutError::Version { found, expected })?;
    expect(h.header_size, size_of::<WeightsHeader>() as u32, |found, expected| LayoutError::HeaderSize { found, expected })?;
    if h.len != payload_len as u64 {
        return Err(LayoutError::PayloadLen { found: payload_len, expected: usize::try_from(h.len).unwrap_or(usize::MAX) });
    }
    Ok(())
}
