//! The few protocol-buffer messages of an event file, encoded and decoded by hand:
//!
//! ```text
//! Event      { double wall_time = 1; int64 step = 2; string file_version = 3;
//!              Summary summary = 5; SessionLog session_log = 6; }
//! Summary    { repeated Value value = 1; }
//! Value      { string tag = 1; float simple_value = 2; }
//! SessionLog { Status status = 1; }   // START = 1
//! ```
//!
//! Decoding skips fields it does not know, as protobuf readers do.

use super::{Event, Payload, Scalar};

/// Wire types of the protobuf encoding.
const VARINT: u8 = 0;
const FIXED64: u8 = 1;
const LEN: u8 = 2;
const FIXED32: u8 = 5;

const SESSION_START: u64 = 1;

fn key(out: &mut Vec<u8>, field: u8, wire: u8) {
    out.push((field << 3) | wire);
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(out: &mut Vec<u8>, field: u8, data: &[u8]) {
    key(out, field, LEN);
    varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

/// The protobuf bytes of `e`.
pub fn encode(e: &Event) -> Vec<u8> {
    let mut out = Vec::new();
    key(&mut out, 1, FIXED64);
    out.extend_from_slice(&e.wall_time.to_le_bytes());
    if e.step != 0 {
        key(&mut out, 2, VARINT);
        varint(&mut out, e.step as u64);
    }
    match &e.payload {
        Payload::FileVersion(v) => bytes_field(&mut out, 3, v.as_bytes()),
        Payload::Scalars(values) => {
            let mut summary = Vec::new();
            for s in values {
                let mut value = Vec::new();
                bytes_field(&mut value, 1, s.tag.as_bytes());
                key(&mut value, 2, FIXED32);
                value.extend_from_slice(&s.value.to_le_bytes());
                bytes_field(&mut summary, 1, &value);
            }
            bytes_field(&mut out, 5, &summary);
        }
        Payload::SessionStart => {
            let mut log = Vec::new();
            key(&mut log, 1, VARINT);
            varint(&mut log, SESSION_START);
            bytes_field(&mut out, 6, &log);
        }
        Payload::Other => {}
    }
    out
}

/// Why bytes are not an `Event` message.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    /// The message ends inside a field.
    #[error("the message ends inside a field")]
    Truncated,
    /// A wire type protobuf does not define (or a deprecated group).
    #[error("field {field}: wire type {wire} is not supported")]
    WireType { field: u64, wire: u8 },
    /// A tag that is not UTF-8.
    #[error("a string field is not UTF-8")]
    NotUtf8,
}

/// One field: its number and its value, by wire type.
enum Field<'a> {
    Varint(u64),
    Fixed64([u8; 8]),
    Len(&'a [u8]),
    Fixed32([u8; 4]),
}

struct Fields<'a> {
    rest: &'a [u8],
}

impl<'a> Fields<'a> {
    fn varint(&mut self) -> Result<u64, DecodeError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.rest.split_first().ok_or(DecodeError::Truncated)?;
            self.rest = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(DecodeError::Truncated)
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if n > self.rest.len() {
            return Err(DecodeError::Truncated);
        }
        let (head, rest) = self.rest.split_at(n);
        self.rest = rest;
        Ok(head)
    }

    fn next_field(&mut self) -> Option<Result<(u64, Field<'a>), DecodeError>> {
        if self.rest.is_empty() {
            return None;
        }
        Some(self.varint().and_then(|k| {
            let (field, wire) = (k >> 3, (k & 7) as u8);
            let value = match wire {
                VARINT => Field::Varint(self.varint()?),
                FIXED64 => Field::Fixed64(self.take(8)?.try_into().expect("8 bytes")),
                LEN => {
                    let n = usize::try_from(self.varint()?).map_err(|_| DecodeError::Truncated)?;
                    Field::Len(self.take(n)?)
                }
                FIXED32 => Field::Fixed32(self.take(4)?.try_into().expect("4 bytes")),
                _ => return Err(DecodeError::WireType { field, wire }),
            };
            Ok((field, value))
        }))
    }
}

fn fields(data: &[u8]) -> Fields<'_> {
    Fields { rest: data }
}

fn text(b: &[u8]) -> Result<String, DecodeError> {
    String::from_utf8(b.to_vec()).map_err(|_| DecodeError::NotUtf8)
}

/// The scalars of a `Summary`; values without `simple_value` (images, histograms) are skipped.
fn summary(data: &[u8]) -> Result<Vec<Scalar>, DecodeError> {
    let mut out = Vec::new();
    let mut f = fields(data);
    while let Some(x) = f.next_field() {
        if let (1, Field::Len(value)) = x? {
            let (mut tag, mut simple) = (String::new(), None);
            let mut v = fields(value);
            while let Some(y) = v.next_field() {
                match y? {
                    (1, Field::Len(t)) => tag = text(t)?,
                    (2, Field::Fixed32(b)) => simple = Some(f32::from_le_bytes(b)),
                    _ => {}
                }
            }
            if let Some(value) = simple {
                out.push(Scalar { tag, value });
            }
        }
    }
    Ok(out)
}

fn session_start(data: &[u8]) -> Result<bool, DecodeError> {
    let mut f = fields(data);
    let mut start = false;
    while let Some(x) = f.next_field() {
        if let (1, Field::Varint(status)) = x? {
            start = status == SESSION_START;
        }
    }
    Ok(start)
}

/// The `Event` in `data`.
pub fn decode(data: &[u8]) -> Result<Event, DecodeError> {
    let mut e = Event { wall_time: 0.0, step: 0, payload: Payload::Other };
    let mut f = fields(data);
    while let Some(x) = f.next_field() {
        match x? {
            (1, Field::Fixed64(b)) => e.wall_time = f64::from_le_bytes(b),
            (2, Field::Varint(v)) => e.step = v as i64,
            (3, Field::Len(b)) => e.payload = Payload::FileVersion(text(b)?),
            (5, Field::Len(b)) => e.payload = Payload::Scalars(summary(b)?),
            (6, Field::Len(b)) if session_start(b)? => e.payload = Payload::SessionStart,
            _ => {}
        }
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalars(step: i64, values: &[(&str, f32)]) -> Event {
        Event { wall_time: 2.0, step, payload: Payload::Scalars(values.iter().map(|&(t, v)| Scalar { tag: t.into(), value: v }).collect()) }
    }

    #[test]
    fn events_encode_to_the_bytes_worked_out_by_hand() {
        // wall_time: key 0x09 and 1.5 as a little-endian double; file_version: key 0x1a, 13 bytes.
        let e = Event { wall_time: 1.5, step: 0, payload: Payload::FileVersion("brain.Event:2".into()) };
        let want: Vec<u8> = [&[0x09, 0, 0, 0, 0, 0, 0, 0xf8, 0x3f, 0x1a, 13][..], b"brain.Event:2"].concat();
        assert_eq!(encode(&e), want);
        // step 300 = varint ac 02; summary (key 0x2a, 12 bytes) holding one value (key 0x0a,
        // 10 bytes): tag "a/b" (0x0a 03 ...), simple_value 0.5 (key 0x15, 00 00 00 3f).
        let want = [0x09, 0, 0, 0, 0, 0, 0, 0, 0x40, 0x10, 0xac, 0x02, 0x2a, 0x0c, 0x0a, 0x0a, 0x0a, 0x03, b'a', b'/', b'b', 0x15, 0, 0, 0, 0x3f];
        assert_eq!(encode(&scalars(300, &[("a/b", 0.5)])), want);
        // session_log (key 0x32, 2 bytes): status (key 0x08) START = 1.
        let e = Event { wall_time: 2.0, step: 300, payload: Payload::SessionStart };
        assert_eq!(encode(&e), [0x09, 0, 0, 0, 0, 0, 0, 0, 0x40, 0x10, 0xac, 0x02, 0x32, 0x02, 0x08, 0x01]);
    }

    #[test]
    fn decode_inverts_encode_and_skips_unknown_fields() {
        let e = scalars(1 << 40, &[("charts/eval_return", -1.25), ("losses/value", f32::NAN), ("perf/env_steps", 123456.0)]);
        let back = decode(&encode(&e)).unwrap();
        assert_eq!(back.step, 1 << 40);
        let Payload::Scalars(v) = &back.payload else { panic!("{back:?}") };
        assert_eq!(v.len(), 3);
        assert_eq!((v[0].tag.as_str(), v[0].value), ("charts/eval_return", -1.25));
        assert!(v[1].value.is_nan());
        // An unknown varint field (7), a fixed32 (8) and a string (9) before the known ones.
        let mut with_extra = vec![0x38, 0x96, 0x01, 0x45, 1, 2, 3, 4, 0x4a, 0x02, b'h', b'i'];
        with_extra.extend(encode(&scalars(5, &[("x", 1.0)])));
        assert_eq!(decode(&with_extra).unwrap(), scalars(5, &[("x", 1.0)]));
        assert_eq!(decode(&[0x09, 1, 2]), Err(DecodeError::Truncated));
        assert_eq!(decode(&[0x0b]), Err(DecodeError::WireType { field: 1, wire: 3 }));
    }
}
