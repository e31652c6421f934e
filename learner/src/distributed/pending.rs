//! The evaluations on the actors still out when a checkpoint is written (`evals.bin`): each
//! metrics row waiting for its evaluation, with the row's other columns and the weights of its
//! evaluation point. A resumed run issues them again from these, so each row still measures
//! the policy after its own point's update (an evaluation is a function of its weights and
//! seed, so one that had finished before the learner died gives the same figures again).

use std::sync::Arc;

use navrl::env::Split;
use navrl::protocol::{split_code, split_of};
use navrl::snapshot::{Reader, SnapshotError, Writer};

use super::evals::Work;
use crate::train::RowStats;

/// The tag and layout version of `evals.bin`.
pub const TAG: &[u8; 8] = b"NAVRLEVL";
pub const VERSION: u32 = 1;

/// One metrics row whose evaluation was not written.
#[derive(Clone, Debug)]
pub struct PendingRow {
    pub row: RowStats,
    pub work: Work,
}

/// `evals.bin`'s bytes, rows in the order given (oldest point first).
pub fn encode(rows: &[PendingRow]) -> Vec<u8> {
    let mut w = Writer::new(TAG, VERSION);
    w.u64(rows.len() as u64);
    for p in rows {
        w.u64(p.row.at);
        w.u64(p.row.tail().len() as u64);
        p.row.tail().iter().for_each(|&x| w.f64(x));
        let k = &p.work;
        w.u64(k.salt);
        w.u32(k.episodes);
        w.u8(split_code(k.split));
        w.bool(k.greedy);
        w.u64(k.weights_version);
        w.u64(k.at_episodes);
        w.u64(k.weights.len() as u64);
        k.weights.iter().for_each(|&x| w.f32(x));
    }
    w.bytes
}

/// Columns of a metrics row beyond its point and its evaluation's four.
pub fn row_columns() -> usize {
    crate::train::metrics::COLUMNS.len() - 5
}

/// Reads `evals.bin`; `weights_len` is this run's network's parameter count and
/// `columns` the count of a row's columns beyond its evaluation, both checked.
pub fn decode(bytes: &[u8], weights_len: usize, columns: usize) -> Result<Vec<PendingRow>, SnapshotError> {
    let mut r = Reader::open(bytes, TAG, VERSION)?;
    let n = r.len("rows")?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let at = r.u64("row point")?;
        let cols = r.len("row columns")?;
        if cols != columns {
            return Err(Reader::mismatch("row columns", format!("row {at} has {cols} columns beyond its evaluation, this version writes {columns}")));
        }
        let tail = (0..cols).map(|_| r.f64("row column")).collect::<Result<Vec<_>, _>>()?;
        let salt = r.u64("salt")?;
        let episodes = r.u32("episodes")?;
        let code = r.u8("split")?;
        let split: Split = split_of(code).ok_or_else(|| Reader::mismatch("split", format!("unknown split code {code}")))?;
        let greedy = r.bool("greedy")?;
        let weights_version = r.u64("weights version")?;
        let at_episodes = r.u64("training episodes")?;
        let len = r.len("weights")?;
        if len != weights_len {
            return Err(Reader::mismatch("weights", format!("row {at}'s weights have {len} parameters, this run's network {weights_len}")));
        }
        let weights = (0..len).map(|_| r.f32("weights")).collect::<Result<Vec<_>, _>>()?;
        let work = Work { salt, episodes, split, greedy, weights_version, at_episodes, weights: Arc::new(weights) };
        out.push(PendingRow { row: RowStats::from_parts(at, tail), work });
    }
    r.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(at: u64, w: Vec<f32>) -> PendingRow {
        let work = Work { salt: at, episodes: 7, split: Split::TRAIN, greedy: true, weights_version: at / 2, at_episodes: at + 1, weights: Arc::new(w) };
        PendingRow { row: RowStats::from_parts(at, vec![0.5, -1.25, 3.0]), work }
    }

    #[test]
    fn pending_rows_come_back_as_they_were_written_and_a_wrong_shape_is_refused() {
        let rows = [row(100, vec![1.0, -2.5, f32::MIN_POSITIVE]), row(150, vec![0.0, 7.0, -0.0])];
        let bytes = encode(&rows);
        let back = decode(&bytes, 3, 3).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in rows.iter().zip(&back) {
            assert_eq!((a.row.at, a.row.tail()), (b.row.at, b.row.tail()));
            let (x, y) = (&a.work, &b.work);
            assert_eq!((x.salt, x.episodes, x.split, x.greedy, x.weights_version, x.at_episodes), (y.salt, y.episodes, y.split, y.greedy, y.weights_version, y.at_episodes));
            assert_eq!(x.weights.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.weights.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        }
        assert!(decode(&encode(&[]), 3, 3).unwrap().is_empty());
        let e = decode(&bytes, 4, 3).unwrap_err().to_string();
        assert!(e.contains("weights") && e.contains("4"), "{e}");
        let e = decode(&bytes, 3, 2).unwrap_err().to_string();
        assert!(e.contains("row columns"), "{e}");
        assert!(decode(&bytes[..bytes.len() - 1], 3, 3).is_err(), "a file cut short");
    }
}
