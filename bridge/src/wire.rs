//! What crosses the Zenoh link, byte for byte: a trajectory is its 72-byte
//! [`TrajectoryHeader`] followed by only the *valid* parts of its payload (the view slots in
//! use, the `steps` step records, the goal view, the `steps + 1` state views); the receiving
//! host puts each part back at its fixed offset in a full-length loan. A weights sample is its
//! 56-byte [`WeightsHeader`] followed by the f32 parameters. An evaluation request is its
//! 64-byte [`EvalRequestHeader`] followed by the f32 weights it evaluates; an evaluation report
//! its 112-byte [`EvalReportHeader`] followed by one 20-byte [`EvalEpisode`] per episode.
//!
//! Actors on an actor host never leave out pixels: the learner's views-held list is not
//! relayed, so every view crosses the link in full.
//!
//! Headers travel as the exact bytes the sender had in shared memory, so the learner's layout
//! check, policy versions and lag see remote trajectories as they see local ones. Bytes are the
//! hosts' native order (both little-endian in practice); a host of the other order would fail
//! the magic check and be refused, never misread.

use core::mem::size_of;

use navrl::protocol::{
    check_eval_report_layout, check_eval_request_layout, check_layout, check_weights_layout, EvalEpisode, EvalReportHeader, EvalRequestHeader, EvalSpec, LayoutError,
    TrajectoryHeader, TrajectoryShape, WeightsHeader,
};

/// Why a message from the link was refused.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// Shorter than its header, or its length disagrees with what the header announces.
    #[error("{what}: {found} bytes, expected {expected}")]
    Length { what: &'static str, found: usize, expected: usize },
    /// The header fails the same layout check the learner applies to local trajectories.
    #[error("{what}: {source}")]
    Layout {
        what: &'static str,
        #[source]
        source: LayoutError,
    },
    /// A trajectory of another shape than this run's (max_steps, height, width).
    #[error("trajectory of shape {found:?}, this run's is {expected:?} (max_steps, height, width)")]
    Shape { found: (u32, u32, u32), expected: (u32, u32, u32) },
}

/// Raw bytes of a `repr(C)` header without padding.
fn header_bytes<H: Copy>(h: &H) -> &[u8] {
    // SAFETY: every header type here is repr(C) with explicit padding fields (their sizes are
    // asserted in `navrl::protocol`), so every byte is initialised.
    unsafe { core::slice::from_raw_parts((h as *const H).cast::<u8>(), size_of::<H>()) }
}

fn read_header<H: Copy>(bytes: &[u8], what: &'static str) -> Result<H, WireError> {
    if bytes.len() < size_of::<H>() {
        return Err(WireError::Length { what, found: bytes.len(), expected: size_of::<H>() });
    }
    // SAFETY: length checked; both headers are made of integers and floats only, valid for
    // any bit pattern; read_unaligned because a network buffer has no alignment guarantee.
    Ok(unsafe { bytes.as_ptr().cast::<H>().read_unaligned() })
}

/// The byte ranges of the valid parts of a payload with `steps` steps, in wire order.
fn valid_parts(shape: &TrajectoryShape, steps: usize) -> [core::ops::Range<usize>; 3] {
    shape.valid_ranges(steps)
}

/// Wire length of a trajectory with `steps` steps.
pub fn trajectory_wire_len(shape: &TrajectoryShape, steps: usize) -> usize {
    size_of::<TrajectoryHeader>() + valid_parts(shape, steps).iter().map(|r| r.len()).sum::<usize>()
}

/// Encodes a trajectory read from shared memory (its header already passed `check_layout`
/// on the sending host, which the receiver repeats).
pub fn encode_trajectory(header: &TrajectoryHeader, payload: &[u8], shape: &TrajectoryShape) -> Result<Vec<u8>, WireError> {
    check(header, shape)?;
    let expected = shape.payload_len().unwrap_or_default();
    if payload.len() != expected {
        return Err(WireError::Length { what: "trajectory payload", found: payload.len(), expected });
    }
    let steps = header.steps as usize;
    let mut out = Vec::with_capacity(trajectory_wire_len(shape, steps));
    out.extend_from_slice(header_bytes(header));
    for r in valid_parts(shape, steps) {
        out.extend_from_slice(&payload[r]);
    }
    Ok(out)
}

fn check(h: &TrajectoryHeader, shape: &TrajectoryShape) -> Result<(), WireError> {
    check_layout(h).map_err(|source| WireError::Layout { what: "trajectory", source })?;
    let c = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    let expected = (c(shape.max_steps), c(shape.height), c(shape.width));
    let found = (h.max_steps, h.height, h.width);
    if found != expected {
        return Err(WireError::Shape { found, expected });
    }
    Ok(())
}

/// Reads and checks a trajectory's header from the link; returns it with the message so that
/// [`expand_trajectory`] can fill a loan.
pub fn decode_trajectory_header(msg: &[u8], shape: &TrajectoryShape) -> Result<TrajectoryHeader, WireError> {
    let h: TrajectoryHeader = read_header(msg, "trajectory")?;
    check(&h, shape)?;
    let expected = trajectory_wire_len(shape, h.steps as usize);
    if msg.len() != expected {
        return Err(WireError::Length { what: "trajectory", found: msg.len(), expected });
    }
    Ok(h)
}

/// Copies the valid parts of a checked message (see [`decode_trajectory_header`]) to their
/// offsets in a full-length payload; the rest of `payload` is left as it was (never read).
pub fn expand_trajectory(msg: &[u8], h: &TrajectoryHeader, shape: &TrajectoryShape, payload: &mut [u8]) {
    let mut at = size_of::<TrajectoryHeader>();
    for r in valid_parts(shape, h.steps as usize) {
        let n = r.len();
        payload[r].copy_from_slice(&msg[at..at + n]);
        at += n;
    }
}

/// A header's bytes followed by a body's: weights (f32) or evaluation records.
fn header_and_body<H: Copy, T: Copy>(header: &H, body: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(size_of::<H>() + size_of_val(body));
    out.extend_from_slice(header_bytes(header));
    // SAFETY: used for f32 and `EvalEpisode` (repr(C), explicit padding), so every byte is
    // initialised; a u8 view has no alignment requirement.
    out.extend_from_slice(unsafe { core::slice::from_raw_parts(body.as_ptr().cast::<u8>(), size_of_val(body)) });
    out
}

/// Encodes a weights sample read from shared memory.
pub fn encode_weights(header: &WeightsHeader, flat: &[f32]) -> Vec<u8> {
    header_and_body(header, flat)
}

/// Reads and checks a weights message; returns the header and the parameter bytes.
pub fn decode_weights(msg: &[u8]) -> Result<(WeightsHeader, &[u8]), WireError> {
    let h: WeightsHeader = read_header(msg, "weights")?;
    let body = &msg[size_of::<WeightsHeader>()..];
    if !body.len().is_multiple_of(size_of::<f32>()) {
        return Err(WireError::Length { what: "weights", found: msg.len(), expected: size_of::<WeightsHeader>() + h.len as usize * 4 });
    }
    check_weights_layout(&h, body.len() / size_of::<f32>()).map_err(|source| WireError::Layout { what: "weights", source })?;
    Ok((h, body))
}

/// Encodes an evaluation request: its header as the learner sent it, then its weights.
pub fn encode_eval_request(header: &EvalRequestHeader, weights: &[f32]) -> Vec<u8> {
    header_and_body(header, weights)
}

/// Reads and checks an evaluation request of `weights_len` parameters: its spec and weights.
pub fn decode_eval_request(msg: &[u8], weights_len: usize) -> Result<(EvalSpec, Vec<f32>), WireError> {
    let h: EvalRequestHeader = read_header(msg, "evaluation request")?;
    let body = &msg[size_of::<EvalRequestHeader>()..];
    let expected = size_of::<EvalRequestHeader>() + weights_len * size_of::<f32>();
    if msg.len() != expected {
        return Err(WireError::Length { what: "evaluation request", found: msg.len(), expected });
    }
    let layout = |source| WireError::Layout { what: "evaluation request", source };
    check_eval_request_layout(&h, weights_len).map_err(layout)?;
    let spec = h.spec().ok_or(LayoutError::Value { field: "split", value: h.split as u32 }).map_err(layout)?;
    let weights = body.chunks_exact(4).map(|c| f32::from_ne_bytes(c.try_into().expect("4 bytes"))).collect();
    Ok((spec, weights))
}

/// Encodes an evaluation report: its header as the actor sent it, then its records.
pub fn encode_eval_report(header: &EvalReportHeader, records: &[EvalEpisode]) -> Vec<u8> {
    header_and_body(header, records)
}

/// Reads and checks an evaluation report of at most `max_episodes` records: its header and
/// records, every record's outcome a known one.
pub fn decode_eval_report(msg: &[u8], max_episodes: usize) -> Result<(EvalReportHeader, Vec<EvalEpisode>), WireError> {
    let h: EvalReportHeader = read_header(msg, "evaluation report")?;
    let n = h.episodes as usize;
    if n > max_episodes {
        return Err(WireError::Length { what: "evaluation report's records", found: n, expected: max_episodes });
    }
    let expected = size_of::<EvalReportHeader>() + n * size_of::<EvalEpisode>();
    if msg.len() != expected {
        return Err(WireError::Length { what: "evaluation report", found: msg.len(), expected });
    }
    let layout = |source| WireError::Layout { what: "evaluation report", source };
    check_eval_report_layout(&h, n).map_err(layout)?;
    let body = &msg[size_of::<EvalReportHeader>()..];
    let records: Vec<EvalEpisode> = body.chunks_exact(size_of::<EvalEpisode>()).map(|c| read_header::<EvalEpisode>(c, "evaluation record")).collect::<Result<_, _>>()?;
    if let Some(bad) = records.iter().find(|e| e.score().is_none()) {
        return Err(layout(LayoutError::Value { field: "outcome", value: bad.outcome as u32 }));
    }
    Ok((h, records))
}

#[cfg(test)]
mod tests {
    use super::*;
    use navrl::protocol::{LAYOUT_VERSION, TRAJECTORY_MAGIC, WEIGHTS_MAGIC};
    use navrl::trajectory::StepRecord;

    fn shape() -> TrajectoryShape {
        TrajectoryShape { max_steps: 5, height: 3, width: 4 }
    }

    fn header(steps: u32) -> TrajectoryHeader {
        let s = shape();
        TrajectoryHeader {
            magic: TRAJECTORY_MAGIC,
            layout_version: LAYOUT_VERSION,
            step_record_size: size_of::<StepRecord>() as u32,
            header_size: size_of::<TrajectoryHeader>() as u32,
            actor_id: 101,
            max_steps: s.max_steps as u32,
            steps,
            height: s.height as u32,
            width: s.width as u32,
            policy_version: 42,
            seq: 7,
            ..Default::default()
        }
    }

    #[test]
    fn a_trajectory_crosses_with_its_valid_bytes_identical() {
        let s = shape();
        let len = s.payload_len().unwrap();
        let payload: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
        let h = header(2);
        let msg = encode_trajectory(&h, &payload, &s).unwrap();
        assert_eq!(msg.len(), trajectory_wire_len(&s, 2));
        assert!(msg.len() < size_of::<TrajectoryHeader>() + len, "only the valid parts travel");
        let got = decode_trajectory_header(&msg, &s).unwrap();
        assert_eq!(got, h);
        let mut out = vec![0u8; len];
        expand_trajectory(&msg, &got, &s, &mut out);
        for r in valid_parts(&s, 2) {
            assert_eq!(out[r.clone()], payload[r]);
        }
    }

    #[test]
    fn a_truncated_or_foreign_trajectory_is_refused() {
        let s = shape();
        let payload = vec![0u8; s.payload_len().unwrap()];
        let msg = encode_trajectory(&header(3), &payload, &s).unwrap();
        assert!(matches!(decode_trajectory_header(&msg[..msg.len() - 1], &s), Err(WireError::Length { .. })));
        assert!(matches!(decode_trajectory_header(&msg[..10], &s), Err(WireError::Length { .. })));
        let other = TrajectoryShape { max_steps: 5, height: 4, width: 4 };
        assert!(matches!(decode_trajectory_header(&msg, &other), Err(WireError::Shape { .. })));
        let mut bad = msg.clone();
        bad[0] ^= 0xff;
        assert!(matches!(decode_trajectory_header(&bad, &s), Err(WireError::Layout { .. })));
        assert!(encode_trajectory(&header(0), &payload, &s).is_err(), "zero steps is not a trajectory");
    }

    #[test]
    fn weights_cross_with_header_and_parameters() {
        let flat = [1.0f32, -2.5, 3.25];
        let h = WeightsHeader {
            magic: WEIGHTS_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<WeightsHeader>() as u32,
            share: 4,
            ahead: 1,
            _pad: 0,
            len: 3,
            version: 9,
            episodes: 11,
            published_at_ns: 123,
        };
        let msg = encode_weights(&h, &flat);
        let (got, body) = decode_weights(&msg).unwrap();
        assert_eq!(got, h);
        let back: Vec<f32> = body.chunks(4).map(|c| f32::from_ne_bytes(c.try_into().unwrap())).collect();
        assert_eq!(back, flat);
        assert!(decode_weights(&msg[..msg.len() - 4]).is_err());
        assert!(decode_weights(&msg[..msg.len() - 1]).is_err());
    }

    #[test]
    fn evaluation_requests_and_reports_cross_unchanged_and_broken_ones_are_refused() {
        use navrl::protocol::{EVAL_REPORT_MAGIC, EVAL_REQUEST_MAGIC};
        let h = EvalRequestHeader {
            magic: EVAL_REQUEST_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<EvalRequestHeader>() as u32,
            actor_id: 7,
            request_id: 3,
            salt: 100,
            weights_version: 9,
            at_episodes: 100,
            len: 3,
            episodes: 2,
            split: navrl::protocol::split_code(navrl::env::Split::TRAIN),
            greedy: 1,
            _pad: [0; 2],
        };
        let flat = [1.0f32, -2.5, 3.25];
        let msg = encode_eval_request(&h, &flat);
        let (spec, w) = decode_eval_request(&msg, 3).unwrap();
        assert_eq!((spec.actor_id, spec.request_id, spec.salt, spec.episodes, spec.greedy, spec.at_episodes), (7, 3, 100, 2, true, 100));
        assert_eq!(w, flat);
        assert!(decode_eval_request(&msg, 4).is_err(), "another network's size");
        assert!(decode_eval_request(&msg[..msg.len() - 4], 3).is_err());
        let mut bad = msg.clone();
        bad[0] ^= 0xff;
        assert!(matches!(decode_eval_request(&bad, 3), Err(WireError::Layout { .. })));

        let r = EvalReportHeader {
            magic: EVAL_REPORT_MAGIC,
            layout_version: LAYOUT_VERSION,
            header_size: size_of::<EvalReportHeader>() as u32,
            actor_id: 7,
            request_id: 3,
            entropy_sum: 1.5,
            steps: 9,
            episodes: 2,
            ..Default::default()
        };
        let records = [
            EvalEpisode { episode_return: 9.97, length: 3, start: 1, goal: 4, success: 1, outcome: 2, _pad: [0; 2] },
            EvalEpisode { episode_return: -5.06, length: 6, start: 2, goal: 0, success: 0, outcome: 1, _pad: [0; 2] },
        ];
        let msg = encode_eval_report(&r, &records);
        let (got, back) = decode_eval_report(&msg, 50).unwrap();
        assert_eq!((got, back.as_slice()), (r, &records[..]));
        assert!(decode_eval_report(&msg, 1).is_err(), "more records than the run's longest evaluation");
        assert!(decode_eval_report(&msg[..msg.len() - 1], 50).is_err());
        let mut bad = msg.clone();
        let at = size_of::<EvalReportHeader>() + 17;
        bad[at] = 9;
        assert!(matches!(decode_eval_report(&bad, 50), Err(WireError::Layout { .. })), "an unknown outcome");
    }

    /// The decoders against random and mutated bytes: they never panic, never allocate (a
    /// refused or accepted message is only borrowed, and an accepted one is no longer than the
    /// run's shape allows), and whatever they accept is well-formed: it passes the layout and
    /// shape checks and survives expand + encode unchanged.
    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn accepted_trajectory_is_well_formed(msg: &[u8]) {
            let s = shape();
            if let Ok(h) = decode_trajectory_header(msg, &s) {
                check(&h, &s).unwrap();
                assert!(h.steps >= 1 && h.steps as usize <= s.max_steps);
                assert!(msg.len() <= size_of::<TrajectoryHeader>() + s.payload_len().unwrap(), "bounded by the run's shape");
                let mut payload = vec![0u8; s.payload_len().unwrap()];
                expand_trajectory(msg, &h, &s, &mut payload);
                assert_eq!(encode_trajectory(&h, &payload, &s).unwrap(), msg, "what is accepted is exactly what a sender would encode");
            }
        }

        fn accepted_weights_are_well_formed(msg: &[u8]) {
            if let Ok((h, body)) = decode_weights(msg) {
                assert_eq!(body.len() as u64, h.len * 4);
                check_weights_layout(&h, body.len() / 4).unwrap();
                assert_eq!(body.as_ptr(), msg[size_of::<WeightsHeader>()..].as_ptr(), "a view into the message, not a copy");
            }
        }

        fn valid_trajectory(steps: u32, fill: u8) -> Vec<u8> {
            let s = shape();
            encode_trajectory(&header(steps), &vec![fill; s.payload_len().unwrap()], &s).unwrap()
        }

        fn valid_weights(n: usize) -> Vec<u8> {
            let h = WeightsHeader { magic: WEIGHTS_MAGIC, layout_version: LAYOUT_VERSION, header_size: size_of::<WeightsHeader>() as u32, len: n as u64, ..Default::default() };
            encode_weights(&h, &vec![0.5f32; n])
        }

        /// A valid message changed by one of: byte flips, a cut, bytes appended, a field
        /// overwritten with an arbitrary u32.
        fn mutate(mut msg: Vec<u8>, flips: Vec<(usize, u8)>, cut: Option<usize>, extra: Vec<u8>, field: Option<(usize, u32)>) -> Vec<u8> {
            for (at, x) in flips {
                let n = msg.len();
                msg[at % n] ^= x;
            }
            if let Some((at, v)) = field {
                let at = (at % (msg.len() / 4)) * 4;
                msg[at..at + 4].copy_from_slice(&v.to_ne_bytes());
            }
            if let Some(c) = cut {
                msg.truncate(c % (msg.len() + 1));
            }
            msg.extend(extra);
            msg
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

            #[test]
            fn random_bytes_are_refused_or_well_formed(msg in proptest::collection::vec(any::<u8>(), 0..2048)) {
                accepted_trajectory_is_well_formed(&msg);
                accepted_weights_are_well_formed(&msg);
            }

            #[test]
            fn a_mutated_trajectory_is_refused_or_well_formed(
                steps in 1u32..=5, fill in any::<u8>(),
                flips in proptest::collection::vec((any::<usize>(), 1u8..), 0..4),
                cut in proptest::option::of(any::<usize>()),
                extra in proptest::collection::vec(any::<u8>(), 0..64),
                field in proptest::option::of((0usize..18, any::<u32>())),
            ) {
                accepted_trajectory_is_well_formed(&mutate(valid_trajectory(steps, fill), flips, cut, extra, field));
            }

            #[test]
            fn mutated_weights_are_refused_or_well_formed(
                n in 0usize..64,
                flips in proptest::collection::vec((any::<usize>(), 1u8..), 0..4),
                cut in proptest::option::of(any::<usize>()),
                extra in proptest::collection::vec(any::<u8>(), 0..16),
                field in proptest::option::of((0usize..12, any::<u32>())),
            ) {
                accepted_weights_are_well_formed(&mutate(valid_weights(n), flips, cut, extra, field));
            }

            #[test]
            fn a_header_claiming_huge_lengths_is_refused_without_allocating(steps in any::<u32>(), len in any::<u64>()) {
                let s = shape();
                let mut h = header(1);
                h.steps = steps;
                let msg = header_bytes(&h).to_vec();
                // A header alone is shorter than any trajectory it could announce.
                prop_assert!(decode_trajectory_header(&msg, &s).is_err());
                let w = WeightsHeader { magic: WEIGHTS_MAGIC, layout_version: LAYOUT_VERSION, header_size: size_of::<WeightsHeader>() as u32, len, ..Default::default() };
                let wmsg = header_bytes(&w).to_vec();
                prop_assert!(decode_weights(&wmsg).is_err() || len == 0);
            }
        }
    }
}
