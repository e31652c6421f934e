//! Reads event files back: for the tests of the writer and of training runs, and for any tool
//! that wants a run's curves without TensorBoard.

use std::path::{Path, PathBuf};

use super::proto::{self, DecodeError};
use super::record::{self, RecordError};
use super::Event;

/// Why an event file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file or folder could not be read.
    #[error("reading {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// The TFRecord framing is broken (truncated or a checksum does not match).
    #[error("{}: {source}", path.display())]
    Record { path: PathBuf, source: RecordError },
    /// A record is not an `Event` message.
    #[error("{}: record at byte {offset}: {source}", path.display())]
    Event { path: PathBuf, offset: usize, source: DecodeError },
}

/// Every event of one file, in order.
pub fn read_file(path: &Path) -> Result<Vec<Event>, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io { path: path.into(), source })?;
    let records = record::records(&bytes).map_err(|source| ReadError::Record { path: path.into(), source })?;
    records.into_iter().map(|(offset, data)| proto::decode(data).map_err(|source| ReadError::Event { path: path.into(), offset, source })).collect()
}

/// The event files of `dir` (names containing `tfevents`, as TensorBoard finds them), sorted
/// by name (which starts with their creation time), each with its events.
pub fn read_dir(dir: &Path) -> Result<Vec<(PathBuf, Vec<Event>)>, ReadError> {
    let io = |source| ReadError::Io { path: dir.into(), source };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .map(|e| e.map(|e| e.path()).map_err(io))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .filter(|p| p.is_file() && p.file_name().is_some_and(|n| n.to_string_lossy().contains("tfevents")))
        .collect();
    files.sort();
    files.into_iter().map(|p| read_file(&p).map(|events| (p, events))).collect()
}

#[cfg(test)]
mod tests {
    use super::super::{EventWriter, Payload, Scalar, FILE_VERSION};
    use super::*;

    #[test]
    fn a_written_file_reads_back() {
        let tmp = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(tmp.path()).unwrap();
        let name = w.path().file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with("events.out.tfevents.") && name.ends_with(&format!(".{}.navrl", std::process::id())), "{name}");
        w.scalars(100, [("charts/eval_return", 0.25), ("perf/env_steps", 4096.0)]).unwrap();
        w.session_start(101).unwrap();
        w.scalars(200, [("charts/eval_return", 0.5)]).unwrap();
        let files = read_dir(tmp.path()).unwrap();
        assert_eq!(files.len(), 1);
        let events = &files[0].1;
        assert_eq!(events[0].payload, Payload::FileVersion(FILE_VERSION.into()));
        assert_eq!(events[1].step, 100);
        assert_eq!(events[1].payload, Payload::Scalars(vec![Scalar { tag: "charts/eval_return".into(), value: 0.25 }, Scalar { tag: "perf/env_steps".into(), value: 4096.0 }]));
        assert_eq!((events[2].step, &events[2].payload), (101, &Payload::SessionStart));
        assert_eq!(events[3].step, 200);
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
        assert!(events.iter().all(|e| (now - e.wall_time).abs() < 60.0), "wall times are now");
        // A second file in the same folder is its own file, and a cut file is refused by name.
        let bytes = std::fs::read(&files[0].0).unwrap();
        let cut = tmp.path().join("events.out.tfevents.0.cut");
        std::fs::write(&cut, &bytes[..bytes.len() - 3]).unwrap();
        let e = read_dir(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("events.out.tfevents.0.cut") && e.contains("ends inside"), "{e}");
    }
}
