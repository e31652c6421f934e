//! TFRecord framing: `u64` length (little-endian), the masked CRC-32C of those 8 bytes, the
//! data, the masked CRC-32C of the data.

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78) lookup table.
const TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0x82F6_3B78 } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-32C of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8))
}

/// TFRecord's masked CRC: rotated and offset, so that a CRC of data holding CRCs stays strong.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `data` framed as one record.
pub fn frame(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

/// Why a record could not be taken from a byte string.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RecordError {
    /// The bytes end inside a record's header or body.
    #[error("record at byte {offset}: the file ends inside it")]
    Truncated { offset: usize },
    /// The length's checksum does not match.
    #[error("record at byte {offset}: the length's checksum does not match")]
    LengthCrc { offset: usize },
    /// The data's checksum does not match.
    #[error("record at byte {offset}: the data's checksum does not match")]
    DataCrc { offset: usize },
}

/// The records of `bytes` in order, each with the offset it starts at.
pub fn records(bytes: &[u8]) -> Result<Vec<(usize, &[u8])>, RecordError> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let head = bytes.get(at..at + 12).ok_or(RecordError::Truncated { offset: at })?;
        let (len, crc) = head.split_at(8);
        if masked_crc32c(len) != u32::from_le_bytes(crc.try_into().expect("4 bytes")) {
            return Err(RecordError::LengthCrc { offset: at });
        }
        let n = usize::try_from(u64::from_le_bytes(len.try_into().expect("8 bytes"))).map_err(|_| RecordError::Truncated { offset: at })?;
        let end = (at + 12).checked_add(n).and_then(|e| e.checked_add(4)).filter(|&e| e <= bytes.len()).ok_or(RecordError::Truncated { offset: at })?;
        let data = &bytes[at + 12..end - 4];
        if masked_crc32c(data) != u32::from_le_bytes(bytes[end - 4..end].try_into().expect("4 bytes")) {
            return Err(RecordError::DataCrc { offset: at });
        }
        out.push((at, data));
        at = end;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_published_check_values() {
        // The check value of CRC-32C (RFC 3720, B.4 and the CRC catalogue).
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        // RFC 3720 B.4: 32 bytes of zeros.
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
    }

    #[test]
    fn a_frame_is_length_masked_crcs_and_data() {
        // By hand: crc32c("123456789") = 0xE3069283, rotated right by 15 = 0x2507C60D, plus
        // 0xA282EAD8 = 0xC78AB0E5; the length's masked CRC comes from a bitwise CRC-32C.
        assert_eq!(masked_crc32c(b"123456789"), 0xC78A_B0E5);
        let want: Vec<u8> = [&[9, 0, 0, 0, 0, 0, 0, 0][..], &[0x37, 0xf9, 0x71, 0x39], b"123456789", &[0xe5, 0xb0, 0x8a, 0xc7]].concat();
        assert_eq!(frame(b"123456789"), want);
    }

    #[test]
    fn records_round_trip_and_damage_is_named() {
        let mut bytes = frame(b"first");
        bytes.extend(frame(b""));
        bytes.extend(frame(b"third"));
        let r = records(&bytes).unwrap();
        assert_eq!(r.iter().map(|(_, d)| *d).collect::<Vec<_>>(), [&b"first"[..], b"", b"third"]);
        assert_eq!(r[1].0, 21);
        assert_eq!(records(&bytes[..bytes.len() - 1]), Err(RecordError::Truncated { offset: 37 }));
        let mut bad = bytes.clone();
        bad[14] ^= 1;
        assert_eq!(records(&bad), Err(RecordError::DataCrc { offset: 0 }));
        bad = bytes.clone();
        bad[0] ^= 1;
        assert_eq!(records(&bad), Err(RecordError::LengthCrc { offset: 0 }));
    }
}
