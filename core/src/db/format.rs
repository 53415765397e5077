//! The database file: header, payload encoding and checksum, and the quantisation of the stored
//! values.
//!
//! ```text
//! offset 0   8 bytes  magic "KAMAEDB\0"
//! offset 8   u32 LE   format version (FORMAT_VERSION)
//! offset 12  u64 LE   payload length in bytes
//! offset 20  u64 LE   checksum: XXH3-64 with seed 0 of bytes 28.. (the whole payload)
//! offset 28  payload  serde + bincode 2 (fixed-int, little endian) of the stored tables
//! ```
//! The checksum is the published XXH3 64-bit hash (xxHash 0.8, `XXH3_64bits`, seed 0) of every
//! byte after the header, stored little endian, so an outside tool can check a file: in Python,
//! `xxhash.xxh3_64_intdigest(data[28:]) == int.from_bytes(data[20:28], "little")`.
//!
//! Versions: 1 had a home-grown multiply-xor checksum in the same field; 2 uses XXH3-64; 3
//! adds the joint ranges table (`ranges`) and each bone's ASF `limits`; 4 (this one) gives each
//! trial its frame time, source format, licence and attribution. A file of an older version is
//! refused with an error that names its version and the command that rebuilds it
//! ([`DbError::OlderVersion`]).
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
use crate::ranges::JointRanges;
use crate::skeleton::Skeleton;
use crate::view::ViewSet;
use serde::{Deserialize, Serialize};

/// The first eight bytes of every database file.
pub const MAGIC: [u8; 8] = *b"KAMAEDB\0";
/// The format version this build writes and the only one it reads (older files are rebuilt
/// from their mocap files; see [`DbError::OlderVersion`]).
pub const FORMAT_VERSION: u32 = 4;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 28;

/// Steps of a stored angle in a turn.
const TURN_STEPS: f32 = 65536.0;
/// Micrometres in a metre: translations are stored in micrometres.
const MICROMETRES_PER_METRE: f64 = 1e6;

/// The payload: every table the file stores, in this order.
///
/// Public, read-only through [`Database::stored`](super::Database::stored), so that tools which
/// make test files (the broken-file corpus, the fuzz seeds) encode exactly what the library
/// does instead of mirroring it; a [`Database`](super::Database) is only ever built from one
/// through validation ([`Database::from_payload`](super::Database::from_payload)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredDb {
    /// Provenance, licence and build parameters.
    pub meta: DbMeta,
    /// The view set features are made for.
    pub views: ViewSet,
    /// The skeletons, referred to by trials.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub skeletons: Vec<Skeleton>,
    /// The trials, referred to by poses.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub trials: Vec<Trial>,
    /// The trial of each pose.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub pose_trial: Vec<u16>,
    /// The frame of each pose in its trial.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub pose_frame: Vec<u32>,
    /// Facing turn of each pose in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub pose_yaw: Vec<u16>,
    /// 30 values a pose: joints in millimetres relative to the pelvis, figure facing +z.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub pose_joints_mm: Vec<i16>,
    /// Rotation channels of every pose, in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub rotations: Vec<u16>,
    /// Translation and length channels of every pose, in micrometres.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub translations: Vec<i32>,
    /// Bit `pose * views + view` says whether that feature is kept; empty keeps every feature.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub kept: Vec<u64>,
    /// The joint ranges the captures show, for the refinement ([`crate::ranges`]).
    pub ranges: JointRanges,
}

impl StoredDb {
    /// The tables' names, in file order.
    pub const TABLES: [&'static str; 12] = [
        "meta",
        "views",
        "skeletons",
        "trials",
        "pose_trial",
        "pose_frame",
        "pose_yaw",
        "pose_joints_mm",
        "rotations",
        "translations",
        "kept",
        "ranges",
    ];

    /// The byte offset in the payload where each table of [`TABLES`](Self::TABLES) ends: the
    /// boundaries a truncated copy of the file is most likely to be cut at.
    pub fn table_ends(&self) -> [usize; 12] {
        let lengths = [
            encoded_len(&self.meta),
            encoded_len(&self.views),
            encoded_len(&self.skeletons),
            encoded_len(&self.trials),
            encoded_len(&self.pose_trial),
            encoded_len(&self.pose_frame),
            encoded_len(&self.pose_yaw),
            encoded_len(&self.pose_joints_mm),
            encoded_len(&self.rotations),
            encoded_len(&self.translations),
            encoded_len(&self.kept),
            encoded_len(&self.ranges),
        ];
        let mut end = 0;
        lengths.map(|len| {
            end += len;
            end
        })
    }
}

/// The encoded length of one table.
fn encoded_len<T: Serialize>(table: &T) -> usize {
    encode_part(table).len()
}

/// Any part of a payload (a table, a bone, a field) encoded as the payload encodes it: for
/// tools that need the byte offset of a field inside a file.
pub fn encode_part<T: Serialize + ?Sized>(part: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(part, bincode_config()).unwrap_or_default()
}

/// The payload bytes of `stored`: its tables, encoded.
pub fn encode_payload(stored: &StoredDb) -> Vec<u8> {
    encode_part(stored)
}

/// A whole file around `payload`: magic, this build's version, the payload's length and
/// checksum, then the payload.
pub fn file_bytes(payload: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&payload_checksum(payload).to_le_bytes());
    bytes.extend_from_slice(payload);
    bytes
}

/// The file bytes of a payload: header, then the encoded tables.
pub(super) fn encode(stored: &StoredDb) -> Vec<u8> {
    file_bytes(&encode_payload(stored))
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
    if (1..FORMAT_VERSION).contains(&version) {
        return Err(DbError::OlderVersion { found: version });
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
    let actual = payload_checksum(payload);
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

/// The payload's checksum, as the header's bytes 20..28 store it: XXH3-64 with seed 0 (see the
/// module docs for how an outside tool checks it).
pub fn payload_checksum(payload: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(payload)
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
    fn checksum_is_xxh3_64_with_seed_0() {
        // Reference values of XXH3_64bits (seed 0) from xxHash's own test vectors and from
        // Python's `xxhash.xxh3_64_intdigest`.
        assert_eq!(payload_checksum(b""), 0x2d06_8005_38d3_94c2);
        assert_eq!(payload_checksum(b"a"), 0xe6c6_32b6_1e96_4e1f);
        assert_eq!(
            xxhash_rust::xxh3::xxh3_64_with_seed(b"kamae", 0),
            payload_checksum(b"kamae")
        );
        let db = synthetic::random_database(3, 1);
        let bytes = db.to_bytes();
        let stored = u64::from_le_bytes(bytes[20..28].try_into().unwrap());
        assert_eq!(stored, payload_checksum(&bytes[HEADER_LEN..]));
    }

    #[test]
    fn an_older_version_names_itself_and_the_rebuild_command() {
        let mut bytes = synthetic::random_database(3, 1).to_bytes();
        bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
        let error = Database::from_bytes(&bytes).unwrap_err();
        assert!(
            matches!(error, DbError::OlderVersion { found: 1 }),
            "{error:?}"
        );
        let message = error.to_string();
        assert!(message.contains("format version 1"), "{message}");
        assert!(message.contains("kamae-builder build"), "{message}");
        bytes[8..12].copy_from_slice(&0u32.to_le_bytes());
        assert!(matches!(
            Database::from_bytes(&bytes),
            Err(DbError::UnsupportedVersion { found: 0 })
        ));
    }

    #[test]
    fn the_public_encoding_is_the_files() {
        let db = synthetic::random_database(4, 2);
        let bytes = db.to_bytes();
        let payload = encode_payload(db.stored());
        assert_eq!(file_bytes(&payload), bytes);
        assert_eq!(db.stored().table_ends().last(), Some(&payload.len()));
    }

    #[test]
    fn huge_length_fields_fail_without_allocating() {
        // A payload whose first table length claims 2^60 entries.
        let mut payload = vec![0u8; 64];
        payload[..8].copy_from_slice(&(1u64 << 60).to_le_bytes());
        assert!(Database::from_payload(&payload).is_err());
    }
}
