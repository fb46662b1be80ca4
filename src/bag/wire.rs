//! Protobuf wire format, just what the hand-written encoders of the per-frame messages need
//! (`scene::encode_road_users` and its siblings, `write::encode_track_frame`): each is
//! tested against prost's encoding or decoding of the same message.

/// Appends `v` as a varint.
pub fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Bytes of `v` as a varint.
pub fn varint_len(v: u64) -> usize {
    (64 - (v | 1).leading_zeros() as usize).div_ceil(7)
}

/// Appends the key of field `field` with wire type `wire_type`.
pub fn key(out: &mut Vec<u8>, field: u32, wire_type: u32) {
    varint(out, u64::from(field << 3 | wire_type));
}

/// A double, left out when zero as proto3 does.
pub fn double(out: &mut Vec<u8>, field: u32, v: f64) {
    if v != 0.0 {
        key(out, field, 1);
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// An unsigned integer, left out when zero as proto3 does.
pub fn uint(out: &mut Vec<u8>, field: u32, v: u64) {
    if v != 0 {
        key(out, field, 0);
        varint(out, v);
    }
}

/// A length-delimited field (bytes, string or message).
pub fn bytes(out: &mut Vec<u8>, field: u32, data: &[u8]) {
    key(out, field, 2);
    varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

/// A packed repeated uint32 field of `values`, left out when empty as proto3 does.
pub fn packed_uint32(out: &mut Vec<u8>, field: u32, values: impl Iterator<Item = u32> + Clone) {
    let len: usize = values.clone().map(|v| varint_len(v.into())).sum();
    if len == 0 {
        return;
    }
    key(out, field, 2);
    varint(out, len as u64);
    for v in values {
        varint(out, v.into());
    }
}

/// A packed repeated double field of `values` (`count` of them), left out when empty.
pub fn packed_double(
    out: &mut Vec<u8>,
    field: u32,
    count: usize,
    values: impl Iterator<Item = f64>,
) {
    if count == 0 {
        return;
    }
    key(out, field, 2);
    varint(out, 8 * count as u64);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_lengths_are_those_written() {
        for v in [0u64, 1, 127, 128, 16_383, 16_384, u32::MAX.into(), u64::MAX] {
            let mut out = Vec::new();
            varint(&mut out, v);
            assert_eq!(varint_len(v), out.len(), "{v}");
        }
    }
}
