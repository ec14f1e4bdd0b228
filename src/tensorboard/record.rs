//! TensorBoard's record framing (TFRecord): each record is its length (u64, little
//! endian), the masked CRC-32C of those 8 bytes, the data, and the masked CRC-32C of
//! the data (both u32, little endian).

/// The CRC-32C of `bytes`, masked as TFRecord masks it (so that a CRC of data that
/// holds CRCs is still well spread).
pub fn masked_crc32c(bytes: &[u8]) -> u32 {
    crc32c::crc32c(bytes)
        .rotate_right(15)
        .wrapping_add(0xa282_ead8)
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

/// The records of a file's bytes, as far as they read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Records {
    /// The data of each whole record with good CRCs, in order.
    pub records: Vec<Vec<u8>>,
    /// Why reading stopped before the end: a record cut short (a write interrupted) or
    /// a CRC that does not match (damage), with its byte offset; `None` = read to the end.
    pub stopped: Option<String>,
}

/// Split `bytes` into records, checking both CRCs of each.
pub fn read_records(bytes: &[u8]) -> Records {
    let mut out = Records::default();
    let mut at = 0usize;
    while at < bytes.len() {
        let rest = &bytes[at..];
        let Some(head) = rest.get(..12) else {
            out.stopped = Some(format!("record at byte {at} is cut short in its header"));
            break;
        };
        let (len_bytes, len_crc) = head.split_at(8);
        if u32::from_le_bytes([len_crc[0], len_crc[1], len_crc[2], len_crc[3]])
            != masked_crc32c(len_bytes)
        {
            out.stopped = Some(format!(
                "record at byte {at}: its length's CRC does not match"
            ));
            break;
        }
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(len_bytes);
        let len = u64::from_le_bytes(len8);
        let end = usize::try_from(len).ok().and_then(|n| n.checked_add(16));
        let Some(record) = end.and_then(|end| rest.get(..end)) else {
            out.stopped = Some(format!("record at byte {at} is cut short in its data"));
            break;
        };
        let data = &record[12..record.len() - 4];
        let crc = &record[record.len() - 4..];
        if u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) != masked_crc32c(data) {
            out.stopped = Some(format!(
                "record at byte {at}: its data's CRC does not match"
            ));
            break;
        }
        out.records.push(data.to_vec());
        at += record.len();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masked_crc_of_known_bytes() {
        // CRC-32C("123456789") = 0xE3069283 (the check value of the Castagnoli
        // polynomial); masked: rotate right by 15, add 0xa282ead8.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(
            masked_crc32c(b"123456789"),
            0xE306_9283u32.rotate_right(15).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn records_read_back_and_damage_stops_the_reader() {
        let mut file = frame(b"first");
        file.extend(frame(b""));
        file.extend(frame(b"third record"));
        let read = read_records(&file);
        assert_eq!(read.stopped, None);
        assert_eq!(
            read.records,
            vec![b"first".to_vec(), Vec::new(), b"third record".to_vec()]
        );

        // What the reader keeps of a damaged file, and the reason it gives for stopping.
        let damaged = |at: usize, mask: u8| {
            let mut bad = file.clone();
            bad[at] ^= mask;
            read_records(&bad)
        };
        let stops = |read: &Records, kept: usize, why: &str| {
            assert_eq!(read.records.len(), kept);
            assert!(
                read.stopped.as_deref().is_some_and(|s| s.contains(why)),
                "{:?}",
                read.stopped
            );
        };
        // A cut tail keeps the whole records before it.
        stops(&read_records(&file[..file.len() - 3]), 2, "cut short");
        // A flipped data byte fails its CRC.
        stops(&damaged(12, 1), 0, "data's CRC");
        // So does a flipped length byte, before its length is trusted.
        stops(&damaged(0, 0x40), 0, "length's CRC");
    }
}
