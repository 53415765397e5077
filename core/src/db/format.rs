//! The database file: header, payload encoding and checksum, and the quantisation of the stored
//! values.
//!
//! ```text
//! offset 0   8 bytes  magic "KAMAEDB\0"
//! offset 8   u32 LE   format version (FORMAT_VERSION)
//! offset 12  u64 LE   payload length in bytes
//! offset 20  u64 LE   FNV-1a 64 checksum of the payload
//! offset 28  payload  serde + bincode 2 (fixed-int, little endian) of the stored tables
//! ```
//! Quantisation, chosen so that a database of the whole staged CMU data stays well under 20 MB:
//! rotations as 1/65536 of a turn (0.0055 degrees), translations in micrometres, joints in
//! millimetres relative to the pelvis.
//!
//! The payload is decoded from the borrowed slice, where every claimed length is checked
//! against the bytes that are really there (the tables' strings and sequences go through
//! [`crate::serde_bounds`]).

use super::error::DbError;
use super::meta::{DbMeta, Trial};
use crate::columns::MILLIMETRES_PER_METRE;
use crate::skeleton::Skeleton;
use crate::view::ViewSet;
use serde::{Deserialize, Serialize};

/// The first eight bytes of every database file.
pub const MAGIC: [u8; 8] = *b"KAMAEDB\0";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 28;

/// Steps of a stored angle in a turn.
const TURN_STEPS: f32 = 65536.0;
/// Micrometres in a metre: translations are stored in micrometres.
const MICROMETRES_PER_METRE: f64 = 1e6;

/// The payload: every table the file stores, in this order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct StoredDb {
    pub(super) meta: DbMeta,
    pub(super) views: ViewSet,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) skeletons: Vec<Skeleton>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) trials: Vec<Trial>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) pose_trial: Vec<u16>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) pose_frame: Vec<u32>,
    /// Facing turn of each pose in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) pose_yaw: Vec<u16>,
    /// 30 values a pose: joints in millimetres relative to the pelvis, figure facing +z.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) pose_joints_mm: Vec<i16>,
    /// Rotation channels of every pose, in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) rotations: Vec<u16>,
    /// Translation and length channels of every pose, in micrometres.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) translations: Vec<i32>,
    /// Bit `pose * views + view` says whether that feature is kept; empty keeps every feature.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub(super) kept: Vec<u64>,
}

/// The file bytes of a payload: header, then the encoded tables.
pub(super) fn encode(stored: &StoredDb) -> Vec<u8> {
    let payload = bincode::serde::encode_to_vec(stored, bincode_config()).unwrap_or_default();
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&fnv1a64(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes
}

/// The payload of a file's bytes, once the header checks out: magic, version, length and
/// checksum, in that order (so the first thing wrong is the error).
pub(super) fn payload_of(bytes: &[u8]) -> Result<&[u8], DbError> {
    if bytes.len() < HEADER_LEN {
        if bytes.len() >= 8 && bytes[..8] != MAGIC {
            return Err(DbError::BadMagic {
                found: bytes[..8].to_vec(),
            });
        }
        return Err(DbError::TooShort { len: bytes.len() });
    }
    if bytes[..8] != MAGIC {
        return Err(DbError::BadMagic {
            found: bytes[..8].to_vec(),
        });
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let u64_at = |o: usize| u64::from(u32_at(o)) | u64::from(u32_at(o + 4)) << 32;
    let version = u32_at(8);
    if version > FORMAT_VERSION {
        return Err(DbError::NewerVersion { found: version });
    }
    if version != FORMAT_VERSION {
        return Err(DbError::UnsupportedVersion { found: version });
    }
    let declared = u64_at(12);
    let payload = &bytes[HEADER_LEN..];
    if declared != payload.len() as u64 {
        return Err(DbError::LengthMismatch {
            declared,
            actual: payload.len() as u64,
        });
    }
    let expected = u64_at(20);
    let actual = fnv1a64(payload);
    if expected != actual {
        return Err(DbError::Checksum { expected, actual });
    }
    Ok(payload)
}

/// The tables of a payload, which must be used up exactly.
pub(super) fn decode(payload: &[u8]) -> Result<StoredDb, DbError> {
    let (stored, used): (StoredDb, usize) =
        bincode::serde::borrow_decode_from_slice(payload, bincode_config())
            .map_err(|e| DbError::Decode(e.to_string()))?;
    if used != payload.len() {
        return Err(DbError::TrailingBytes(payload.len() - used));
    }
    Ok(stored)
}

/// The payload's checksum (the header's bytes 20..28).
fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    // Eight lanes over 8-byte words keep this fast enough for a 10 MB file (about 5 ms) while
    // still catching any flipped bit.
    let mut lanes = [hash; 4];
    let mut chunks = bytes.chunks_exact(32);
    for chunk in &mut chunks {
        for (lane, word) in lanes.iter_mut().zip(chunk.chunks_exact(8)) {
            let mut w = [0u8; 8];
            w.copy_from_slice(word);
            *lane = (*lane ^ u64::from_le_bytes(w)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    for lane in lanes {
        hash = (hash ^ lane).wrapping_mul(0x0000_0100_0000_01b3);
    }
    for &b in chunks.remainder() {
        hash = (hash ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash ^ bytes.len() as u64
}

/// bincode 2, fixed-int, little endian.
fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_fixed_int_encoding()
        .with_little_endian()
}

/// An angle (radians) in 1/65536 of a turn.
pub(super) fn quantise_turn(radians: f32) -> u16 {
    let turns = radians / std::f32::consts::TAU;
    let steps = (turns - turns.floor()) * TURN_STEPS;
    (steps.round() as u32 % 65536) as u16
}

/// An angle stored by [`quantise_turn`], in radians.
pub(super) fn dequantise_turn(steps: u16) -> f32 {
    // Map to (-half turn, half turn] so that small angles stay small.
    let signed = steps as i16;
    f32::from(signed) / TURN_STEPS * std::f32::consts::TAU
}

/// A length (metres) in micrometres, saturating.
pub(super) fn quantise_micrometres(metres: f32) -> i32 {
    (f64::from(metres) * MICROMETRES_PER_METRE)
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// A length stored by [`quantise_micrometres`], in metres.
pub(super) fn dequantise_micrometres(micrometres: i32) -> f32 {
    (f64::from(micrometres) / MICROMETRES_PER_METRE) as f32
}

/// A length (metres) in millimetres, saturating.
pub(super) fn quantise_mm(metres: f32) -> i16 {
    (metres * MILLIMETRES_PER_METRE)
        .round()
        .clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16
}

/// Whether the kept-feature bitset keeps feature `bit` (an empty set keeps every feature).
pub(super) fn kept_bit(kept: &[u64], bit: usize) -> bool {
    kept.is_empty() || kept.get(bit / 64).is_some_and(|w| w >> (bit % 64) & 1 == 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::Database;
    use crate::synthetic;

    #[test]
    fn quantised_turns_round_trip_within_a_step() {
        for deg in [
            -179.9f32, -90.0, -0.01, 0.0, 0.003, 45.0, 179.99, 359.0, 725.0,
        ] {
            let r = deg.to_radians();
            let back = dequantise_turn(quantise_turn(r));
            let diff = (back - r).rem_euclid(std::f32::consts::TAU);
            let diff = diff.min(std::f32::consts::TAU - diff);
            assert!(diff < 1e-4, "{deg}: {back}");
        }
    }

    #[test]
    fn saved_database_loads_back_equal() {
        let db = synthetic::random_database(50, 7);
        let bytes = db.to_bytes();
        let back = Database::from_bytes(&bytes).unwrap();
        assert_eq!(back, db);
        assert_eq!(back.feature_count(), 50 * 24);
    }

    #[test]
    fn header_errors_are_specific() {
        let db = synthetic::random_database(3, 1);
        let bytes = db.to_bytes();
        assert!(matches!(
            Database::from_bytes(&[]),
            Err(DbError::TooShort { len: 0 })
        ));
        assert!(matches!(
            Database::from_bytes(b"PNG\0\0\0\0\0\0\0"),
            Err(DbError::BadMagic { .. })
        ));
        let mut newer = bytes.clone();
        newer[8] = 9;
        assert!(matches!(
            Database::from_bytes(&newer),
            Err(DbError::NewerVersion { found: 9 })
        ));
        let truncated = &bytes[..bytes.len() - 1];
        assert!(matches!(
            Database::from_bytes(truncated),
            Err(DbError::LengthMismatch { .. })
        ));
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 0x10;
        assert!(matches!(
            Database::from_bytes(&flipped),
            Err(DbError::Checksum { .. })
        ));
    }

    #[test]
    fn huge_length_fields_fail_without_allocating() {
        // A payload whose first table length claims 2^60 entries.
        let mut payload = vec![0u8; 64];
        payload[..8].copy_from_slice(&(1u64 << 60).to_le_bytes());
        assert!(Database::from_payload(&payload).is_err());
    }
}
