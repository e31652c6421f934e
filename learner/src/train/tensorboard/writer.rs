//! [`EventWriter`]: one event file in a run folder, named as TensorBoard's own writers name
//! theirs (`events.out.tfevents.<secs>.<hostname>.<pid>.navrl`), each record written straight
//! to the file so that a running TensorBoard sees it at once.

use std::fs::File;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use super::{proto, record, Event, Payload, Scalar, FILE_VERSION};

/// Why an event file could not be created.
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    /// The file could not be created (or already exists) in the folder.
    #[error("creating {}: {source}", path.display())]
    Create { path: PathBuf, source: std::io::Error },
    /// The file-version record could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Why an event could not be written.
#[derive(Debug, thiserror::Error)]
#[error("writing {}: {source}", path.display())]
pub struct WriteError {
    path: PathBuf,
    source: std::io::Error,
}

pub struct EventWriter {
    path: PathBuf,
    file: File,
}

fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The host name, with anything but letters, digits, `-`, `_` and `.` replaced, for a file name.
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `buf.len()` bytes into the buffer it is given.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let name = if ok { String::from_utf8_lossy(&buf[..buf.iter().position(|&b| b == 0).unwrap_or(buf.len())]).into_owned() } else { String::new() };
    let name: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
    if name.is_empty() {
        "localhost".into()
    } else {
        name
    }
}

impl EventWriter {
    /// A new event file in `dir` (which exists), starting with the file-version event.
    pub fn create(dir: &Path) -> Result<EventWriter, CreateError> {
        let secs = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let path = dir.join(format!("events.out.tfevents.{secs}.{}.{}.navrl", hostname(), std::process::id()));
        let file = File::options().write(true).create_new(true).open(&path).map_err(|source| CreateError::Create { path: path.clone(), source })?;
        let mut w = EventWriter { path, file };
        w.write(&Event { wall_time: now(), step: 0, payload: Payload::FileVersion(FILE_VERSION.into()) })?;
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one event as one record. A record a full disk cuts short is cut off again, so
    /// the file holds whole records only.
    pub fn write(&mut self, e: &Event) -> Result<(), WriteError> {
        let err = |source| WriteError { path: self.path.clone(), source };
        let before = self.file.metadata().map_err(err)?.len();
        if let Err(source) = self.file.write_all(&record::frame(&proto::encode(e))) {
            // The file is written at its cursor, which goes back to the end of the last record.
            let _ = self.file.set_len(before).and_then(|()| self.file.seek(std::io::SeekFrom::Start(before)));
            return Err(err(source));
        }
        Ok(())
    }

    /// Appends the scalars of one step, stamped with the current time.
    pub fn scalars<'a>(&mut self, step: i64, values: impl IntoIterator<Item = (&'a str, f32)>) -> Result<(), WriteError> {
        let values = values.into_iter().map(|(tag, value)| Scalar { tag: tag.into(), value }).collect();
        self.write(&Event { wall_time: now(), step, payload: Payload::Scalars(values) })
    }

    /// Marks a restart at `step`: TensorBoard forgets the events at or after it from the
    /// files before this one.
    pub fn session_start(&mut self, step: i64) -> Result<(), WriteError> {
        self.write(&Event { wall_time: now(), step, payload: Payload::SessionStart })
    }
}
