//! The binary form of state a checkpoint holds beyond the weights (environment copies, random
//! streams, the replay buffer): little-endian integers and floats by their bits, byte strings
//! with their length, so a state read back is bit for bit the state written. Each file starts
//! with a tag and a version, so a file of another kind or an older layout is refused by name.

use rand_chacha::ChaCha8Rng;

/// What went wrong reading a state file: the field it was at and why.
#[derive(Debug, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct SnapshotError {
    pub field: String,
    pub reason: String,
}

/// Appends values to a byte buffer.
#[derive(Default)]
pub struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    /// A buffer that starts with `tag` and `version` ([`Reader::open`] checks both).
    pub fn new(tag: &[u8; 8], version: u32) -> Writer {
        let mut w = Writer { bytes: Vec::new() };
        w.bytes.extend_from_slice(tag);
        w.u32(version);
        w
    }
    pub fn u8(&mut self, x: u8) {
        self.bytes.push(x);
    }
    pub fn bool(&mut self, x: bool) {
        self.u8(x as u8);
    }
    pub fn u32(&mut self, x: u32) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    pub fn u64(&mut self, x: u64) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    pub fn u128(&mut self, x: u128) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    pub fn f32(&mut self, x: f32) {
        self.u32(x.to_bits());
    }
    pub fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    /// A length (as u64), then the bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.bytes.extend_from_slice(b);
    }
    pub fn str(&mut self, s: &str) {
        self.bytes(s.as_bytes());
    }
    /// A ChaCha8 stream exactly: its seed, stream number and position in words.
    pub fn rng(&mut self, r: &ChaCha8Rng) {
        self.bytes.extend_from_slice(&r.get_seed());
        self.u64(r.get_stream());
        self.u128(r.get_word_pos());
    }
}

/// Reads values back in the order they were written.
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader past the tag and version, which must be `tag` and `version`.
    pub fn open(bytes: &'a [u8], tag: &[u8; 8], version: u32) -> Result<Reader<'a>, SnapshotError> {
        Ok(Self::open_versions(bytes, tag, version..=version)?.0)
    }

    /// A reader past the tag and version, which must be `tag` and one of `versions` (a newer
    /// layout that still reads the older ones); returns the version found too.
    pub fn open_versions(bytes: &'a [u8], tag: &[u8; 8], versions: std::ops::RangeInclusive<u32>) -> Result<(Reader<'a>, u32), SnapshotError> {
        let mut r = Reader { bytes, at: 0 };
        let got = r.take("file tag", 8)?;
        if got != tag {
            return Err(SnapshotError { field: "file tag".into(), reason: format!("expected {:?}, found {:?}", String::from_utf8_lossy(tag), String::from_utf8_lossy(got)) });
        }
        let v = r.u32("layout version")?;
        if !versions.contains(&v) {
            let expected = if versions.start() == versions.end() { versions.start().to_string() } else { format!("{} to {}", versions.start(), versions.end()) };
            return Err(SnapshotError { field: "layout version".into(), reason: format!("expected {expected}, found {v}") });
        }
        Ok((r, v))
    }

    fn take(&mut self, field: &str, n: usize) -> Result<&'a [u8], SnapshotError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| SnapshotError {
            field: field.into(),
            reason: format!("the file ends at byte {} where {n} more bytes were expected (truncated?)", self.bytes.len()),
        })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], SnapshotError> {
        Ok(self.take(field, N)?.try_into().expect("took N bytes"))
    }
    pub fn u8(&mut self, field: &str) -> Result<u8, SnapshotError> {
        Ok(self.take(field, 1)?[0])
    }
    pub fn bool(&mut self, field: &str) -> Result<bool, SnapshotError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            x => Err(SnapshotError { field: field.into(), reason: format!("expected 0 or 1, found {x}") }),
        }
    }
    pub fn u32(&mut self, field: &str) -> Result<u32, SnapshotError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }
    pub fn u64(&mut self, field: &str) -> Result<u64, SnapshotError> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }
    pub fn u128(&mut self, field: &str) -> Result<u128, SnapshotError> {
        Ok(u128::from_le_bytes(self.array(field)?))
    }
    pub fn f32(&mut self, field: &str) -> Result<f32, SnapshotError> {
        Ok(f32::from_bits(self.u32(field)?))
    }
    pub fn f64(&mut self, field: &str) -> Result<f64, SnapshotError> {
        Ok(f64::from_bits(self.u64(field)?))
    }
    /// A count written as u64, as a usize; a count no file of this size could hold is refused.
    pub fn len(&mut self, field: &str) -> Result<usize, SnapshotError> {
        let n = self.u64(field)?;
        usize::try_from(n).ok().filter(|&n| n <= self.bytes.len()).ok_or_else(|| SnapshotError {
            field: field.into(),
            reason: format!("count {n} is more than the file's {} bytes can hold", self.bytes.len()),
        })
    }
    pub fn bytes(&mut self, field: &str) -> Result<&'a [u8], SnapshotError> {
        let n = self.u64(field)?;
        let n = usize::try_from(n).map_err(|_| SnapshotError { field: field.into(), reason: format!("length {n} too large") })?;
        self.take(field, n)
    }
    pub fn str(&mut self, field: &str) -> Result<String, SnapshotError> {
        let b = self.bytes(field)?;
        String::from_utf8(b.to_vec()).map_err(|_| SnapshotError { field: field.into(), reason: "not UTF-8".into() })
    }
    pub fn rng(&mut self, field: &str) -> Result<ChaCha8Rng, SnapshotError> {
        use rand::SeedableRng;
        let seed: [u8; 32] = self.array(field)?;
        let mut r = ChaCha8Rng::from_seed(seed);
        r.set_stream(self.u64(field)?);
        r.set_word_pos(self.u128(field)?);
        Ok(r)
    }
    /// Fails unless every byte was read: a longer file is not of this layout.
    pub fn finish(self) -> Result<(), SnapshotError> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(SnapshotError { field: "end of file".into(), reason: format!("{} bytes left over after the last field", self.bytes.len() - self.at) })
        }
    }
    /// An error at `field` for a value that does not fit.
    pub fn mismatch(field: &str, reason: impl Into<String>) -> SnapshotError {
        SnapshotError { field: field.into(), reason: reason.into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn values_and_random_streams_read_back_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        rng.set_stream(3);
        for _ in 0..13 {
            rng.random::<u32>();
        }
        let mut w = Writer::new(b"TESTSNAP", 2);
        w.u8(9);
        w.bool(true);
        w.u32(0xDEAD_BEEF);
        w.u64(u64::MAX - 1);
        w.f32(-0.0);
        w.f64(f64::NAN);
        w.bytes(&[1, 2, 3]);
        w.str("fog");
        w.rng(&rng);
        let mut r = Reader::open(&w.bytes, b"TESTSNAP", 2).unwrap();
        assert_eq!(r.u8("a").unwrap(), 9);
        assert!(r.bool("b").unwrap());
        assert_eq!(r.u32("c").unwrap(), 0xDEAD_BEEF);
        assert_eq!(r.u64("d").unwrap(), u64::MAX - 1);
        assert_eq!(r.f32("e").unwrap().to_bits(), (-0.0f32).to_bits());
        assert!(r.f64("f").unwrap().is_nan());
        assert_eq!(r.bytes("g").unwrap(), &[1, 2, 3]);
        assert_eq!(r.str("h").unwrap(), "fog");
        let mut back = r.rng("i").unwrap();
        r.finish().unwrap();
        let next: Vec<u64> = (0..5).map(|_| rng.random()).collect();
        let again: Vec<u64> = (0..5).map(|_| back.random()).collect();
        assert_eq!(next, again, "the stream continues where it was");
    }

    #[test]
    fn another_tag_a_truncated_file_and_leftovers_are_refused_by_field() {
        let mut w = Writer::new(b"TESTSNAP", 1);
        w.u64(5);
        assert!(Reader::open(&w.bytes, b"OTHERTAG", 1).unwrap_err().to_string().starts_with("file tag:"));
        assert!(Reader::open(&w.bytes, b"TESTSNAP", 2).unwrap_err().to_string().contains("expected 2, found 1"));
        let mut r = Reader::open(&w.bytes[..w.bytes.len() - 1], b"TESTSNAP", 1).unwrap();
        assert!(r.u64("episodes").unwrap_err().to_string().starts_with("episodes: the file ends"));
        w.u8(0);
        let mut r = Reader::open(&w.bytes, b"TESTSNAP", 1).unwrap();
        r.u64("x").unwrap();
        assert!(r.finish().unwrap_err().to_string().contains("1 bytes left over"));
    }
}
