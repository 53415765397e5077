//! The pose database and its file format.
//!
//! # What is stored
//! For each pose: its trial (subject, trial, description, skeleton), its AMC frame number, its
//! channel values (every joint angle, so the whole skeleton can be drawn and exported), the turn
//! that makes it face +z, and its ten major joints. Features are *not* stored: they are derived
//! at load time from the stored joints, which keeps the file small (about 190 bytes a pose).
//!
//! # Format
//! ```text
//! offset 0   8 bytes  magic "KAMAEDB\0"
//! offset 8   u32 LE   format version (FORMAT_VERSION)
//! offset 12  u64 LE   payload length in bytes
//! offset 20  u64 LE   FNV-1a 64 checksum of the payload
//! offset 28  payload  serde + bincode 2 (fixed-int, little endian) of the stored tables
//! ```
//! Quantisation, chosen so that a database of the whole staged CMU data stays well under 20 MB:
//! rotations as 1/65536 of a turn (0.0055 degrees), translations in micrometres, joints in
//! millimetres relative to the pelvis. [`Database::new`] quantises first and derives everything
//! from the quantised values, so a database saved and loaded back is equal to the one built.
//!
//! Loading validates everything (magic, version, lengths, checksum, indices, finite numbers)
//! and never allocates by an unchecked length field: the payload is decoded from the borrowed
//! slice, where every claimed length is checked against the bytes that are really there.

pub use crate::columns::JointColumns;
use crate::columns::MILLIMETRES_PER_METRE;
use crate::feature::Feature;
use crate::joints::JOINT_COUNT;
use crate::query::{Query, QueryOptions, Sketch};
use crate::search::{FeatureIndex, SearchOptions, SearchResult};
use crate::skeleton::{Dof, PosedSkeleton, Skeleton, SkeletonError, normalised_joints, unturn};
use crate::view::{Camera, ViewSet};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The first eight bytes of every database file.
pub const MAGIC: [u8; 8] = *b"KAMAEDB\0";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 28;
/// The most views a database may have. Features are derived at load time (poses x views), so
/// without this bound a small file naming many views could demand gigabytes; 4,096 views is
/// about a 6-degree grid over the whole sphere, far denser than retrieval needs.
pub const MAX_VIEWS: usize = 4096;
/// The most features (poses x views) a database may derive: 2^25, 28 times the default
/// database's 1.2 million (the whole CMU library at the paper's 24 views would have about 17
/// million) and about 1.3 GB at the peak of loading (some 38 bytes a feature).
pub const MAX_FEATURES: u64 = 1 << 25;

const TURN_STEPS: f32 = 65536.0;
const MICROMETRES_PER_METRE: f64 = 1e6;

/// Where the data came from and under what terms.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DbMeta {
    /// A title for the About box ("CMU Graphics Lab Motion Capture, 201 trials").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub title: String,
    /// Provenance: the source of the data, how it was gathered.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub provenance: String,
    /// Licence / usage terms of the data.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub licence: String,
    /// The attribution line the data's owners require.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub attribution: String,
    /// How the database was built.
    pub build: BuildParams,
}

/// How a database was built.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Every `stride`-th frame was sampled.
    pub stride: u32,
    /// The paper's greedy dedup threshold, if it was used.
    pub dedup_threshold: Option<u32>,
    /// The tool and version that built it ("kamae-builder 0.1.0").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub builder: String,
    /// Further facts (frames read, trials skipped, ...).
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub notes: Vec<Note>,
}

/// A key/value fact about a build.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Note {
    /// What the fact is about ("frames read").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub key: String,
    /// The fact ("295883").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub value: String,
}

/// One motion-capture trial.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Trial {
    /// Subject id as in the CMU naming ("01", "118").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub subject: String,
    /// Trial id ("01").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub trial: String,
    /// Description from the index file, or empty.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub description: String,
    /// Index of the subject's skeleton.
    pub skeleton: u16,
    /// Frames in the source file.
    pub frame_count: u32,
    /// Source file name relative to the input folder.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub file: String,
}

/// A pose to add to a new database.
#[derive(Clone, Debug, PartialEq)]
pub struct NewPose {
    /// Index of the pose's trial.
    pub trial: u16,
    /// Frame number as in the AMC file.
    pub frame: u32,
    /// Channel values in the skeleton's channel order (radians, metres).
    pub channels: Vec<f32>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct StoredDb {
    meta: DbMeta,
    views: ViewSet,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    skeletons: Vec<Skeleton>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    trials: Vec<Trial>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pose_trial: Vec<u16>,
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pose_frame: Vec<u32>,
    /// Facing turn of each pose in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pose_yaw: Vec<u16>,
    /// 30 values a pose: joints in millimetres relative to the pelvis, figure facing +z.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pose_joints_mm: Vec<i16>,
    /// Rotation channels of every pose, in 1/65536 of a turn.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    rotations: Vec<u16>,
    /// Translation and length channels of every pose, in micrometres.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    translations: Vec<i32>,
    /// Bit `pose * views + view` says whether that feature is kept; empty keeps every feature.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    kept: Vec<u64>,
}

/// Errors from reading a database.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// Fewer bytes than the header.
    #[error("file is {len} bytes, shorter than the {HEADER_LEN}-byte header")]
    TooShort {
        /// Bytes present.
        len: usize,
    },
    /// The magic is wrong.
    #[error("not a Kamae database: bytes 0..8 are {found:02x?}, expected \"KAMAEDB\\0\"")]
    BadMagic {
        /// The first bytes found.
        found: Vec<u8>,
    },
    /// A newer format than this build reads.
    #[error(
        "format version {found} (byte offset 8) is newer than this build of Kamae reads (up to {FORMAT_VERSION}); update Kamae"
    )]
    NewerVersion {
        /// The version found.
        found: u32,
    },
    /// An old or invalid version.
    #[error(
        "format version {found} (byte offset 8) is not one this build reads (expected {FORMAT_VERSION})"
    )]
    UnsupportedVersion {
        /// The version found.
        found: u32,
    },
    /// The payload length in the header disagrees with the file.
    #[error(
        "header (byte offset 12) declares a payload of {declared} bytes but {actual} bytes follow the header"
    )]
    LengthMismatch {
        /// Declared length.
        declared: u64,
        /// Bytes present after the header.
        actual: u64,
    },
    /// The checksum disagrees: the payload is corrupt.
    #[error(
        "payload checksum is {actual:016x} but the header (byte offset 20) says {expected:016x}: the file is corrupt"
    )]
    Checksum {
        /// From the header.
        expected: u64,
        /// Of the payload.
        actual: u64,
    },
    /// The payload does not decode.
    #[error("payload does not decode (starting at byte offset {HEADER_LEN}): {0}")]
    Decode(String),
    /// Trailing bytes after the decoded payload.
    #[error("{0} unexpected bytes after the payload's last table")]
    TrailingBytes(usize),
    /// The decoded tables are inconsistent.
    #[error("invalid database: {0}")]
    Invalid(String),
    /// A skeleton is malformed.
    #[error("invalid skeleton {index}: {source}")]
    Skeleton {
        /// Skeleton index.
        index: usize,
        /// What is wrong.
        source: SkeletonError,
    },
}

/// An error reading or writing a database file, with its path.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    // The cause is part of the message and deliberately not a `source`, so that error chains
    // do not print it twice.
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        error: std::io::Error,
    },
    /// The file's content is not a valid database.
    #[error("{path}: {error}")]
    Db {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: DbError,
    },
}

/// A pose as stored, with the derived ten joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRef<'a> {
    /// Pose index.
    pub id: u32,
    /// Its trial.
    pub trial: &'a Trial,
    /// Frame number in the AMC file.
    pub frame: u32,
    /// Ten major joints, metres, pelvis at the origin, figure facing +z.
    pub joints: &'a [Vec3; JOINT_COUNT],
    /// The turn about y (radians) that was removed to make the figure face +z.
    pub yaw: f32,
}

/// The pose database: stored poses plus the feature index derived from them.
#[derive(Clone, Debug, PartialEq)]
pub struct Database {
    stored: StoredDb,
    joints: Vec<[Vec3; JOINT_COUNT]>,
    columns: JointColumns,
    rotation_start: Vec<u32>,
    translation_start: Vec<u32>,
    index: FeatureIndex,
}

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

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_fixed_int_encoding()
        .with_little_endian()
}

fn quantise_turn(radians: f32) -> u16 {
    let turns = radians / std::f32::consts::TAU;
    let steps = (turns - turns.floor()) * TURN_STEPS;
    (steps.round() as u32 % 65536) as u16
}

fn dequantise_turn(steps: u16) -> f32 {
    // Map to (-half turn, half turn] so that small angles stay small.
    let signed = steps as i16;
    f32::from(signed) / TURN_STEPS * std::f32::consts::TAU
}

fn quantise_micrometres(metres: f32) -> i32 {
    (f64::from(metres) * MICROMETRES_PER_METRE)
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

fn quantise_mm(metres: f32) -> i16 {
    (metres * MILLIMETRES_PER_METRE)
        .round()
        .clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16
}

fn kept_bit(kept: &[u64], bit: usize) -> bool {
    kept.is_empty() || kept.get(bit / 64).is_some_and(|w| w >> (bit % 64) & 1 == 1)
}

/// The features of ten joints seen from each camera, in view order.
pub fn joint_features(
    joints: &[Vec3; JOINT_COUNT],
    cameras: &[Camera],
) -> impl Iterator<Item = Feature> {
    cameras.iter().map(move |cam| {
        let projected: [Vec2; JOINT_COUNT] = std::array::from_fn(|j| cam.project(joints[j]));
        Feature::from_points(&projected)
    })
}

impl Database {
    /// Builds a database from poses, quantising them exactly as the file stores them.
    ///
    /// `kept`, when given, holds one flag per (pose, view) in pose-major order: which features
    /// to index (the paper's dedup keeps only some). Poses keep their ids either way.
    pub fn new(
        meta: DbMeta,
        views: ViewSet,
        skeletons: Vec<Skeleton>,
        trials: Vec<Trial>,
        poses: &[NewPose],
        kept: Option<&[bool]>,
    ) -> Result<Database, DbError> {
        for (index, s) in skeletons.iter().enumerate() {
            s.validate()
                .map_err(|source| DbError::Skeleton { index, source })?;
        }
        let channel_kinds: Vec<Vec<Dof>> =
            skeletons.iter().map(|s| s.channels().collect()).collect();
        let mut stored = StoredDb {
            meta,
            views,
            skeletons,
            trials,
            pose_trial: Vec::with_capacity(poses.len()),
            pose_frame: Vec::with_capacity(poses.len()),
            pose_yaw: Vec::with_capacity(poses.len()),
            pose_joints_mm: Vec::with_capacity(poses.len() * 3 * JOINT_COUNT),
            rotations: Vec::new(),
            translations: Vec::new(),
            kept: Vec::new(),
        };
        // Quantise channels first; everything else derives from the quantised values.
        for (i, pose) in poses.iter().enumerate() {
            let trial = stored.trials.get(pose.trial as usize).ok_or_else(|| {
                DbError::Invalid(format!(
                    "pose {i} names trial {} of {}",
                    pose.trial,
                    stored.trials.len()
                ))
            })?;
            let kinds = channel_kinds.get(trial.skeleton as usize).ok_or_else(|| {
                DbError::Invalid(format!("trial {} names a missing skeleton", pose.trial))
            })?;
            if pose.channels.len() != kinds.len() {
                return Err(DbError::Invalid(format!(
                    "pose {i} has {} channel values; its skeleton has {} channels",
                    pose.channels.len(),
                    kinds.len()
                )));
            }
            if let Some(bad) = pose.channels.iter().position(|v| !v.is_finite()) {
                return Err(DbError::Invalid(format!(
                    "pose {i} channel {bad} is not finite"
                )));
            }
            for (&kind, &v) in kinds.iter().zip(&pose.channels) {
                if kind.is_rotation() {
                    stored.rotations.push(quantise_turn(v));
                } else {
                    stored.translations.push(quantise_micrometres(v));
                }
            }
            stored.pose_trial.push(pose.trial);
            stored.pose_frame.push(pose.frame);
        }
        let (rotation_start, translation_start) = channel_offsets(&stored, &channel_kinds)?;
        // Joints and facing from the quantised channels.
        let derived: Vec<([Vec3; JOINT_COUNT], f32)> = {
            use rayon::prelude::*;
            (0..poses.len())
                .into_par_iter()
                .map(|p| {
                    let skeleton = &stored.skeletons
                        [stored.trials[stored.pose_trial[p] as usize].skeleton as usize];
                    let channels = decode_channels(
                        &stored,
                        &channel_kinds,
                        &rotation_start,
                        &translation_start,
                        p,
                    );
                    let posed = skeleton.pose(&channels);
                    let yaw = skeleton.facing_yaw(&posed);
                    (normalised_joints(skeleton, &posed, yaw), yaw)
                })
                .collect()
        };
        for (joints, yaw) in &derived {
            stored.pose_yaw.push(quantise_turn(*yaw));
            for j in joints {
                stored.pose_joints_mm.extend([
                    quantise_mm(j.x),
                    quantise_mm(j.y),
                    quantise_mm(j.z),
                ]);
            }
        }
        if let Some(kept) = kept {
            let expected = poses.len() * stored.views.len();
            if kept.len() != expected {
                return Err(DbError::Invalid(format!(
                    "kept flags: {} given, {expected} expected",
                    kept.len()
                )));
            }
            stored.kept = vec![0u64; expected.div_ceil(64)];
            for (bit, _) in kept.iter().enumerate().filter(|(_, k)| **k) {
                stored.kept[bit / 64] |= 1 << (bit % 64);
            }
        }
        Database::from_stored(stored)
    }

    fn from_stored(stored: StoredDb) -> Result<Database, DbError> {
        validate(&stored)?;
        let channel_kinds: Vec<Vec<Dof>> = stored
            .skeletons
            .iter()
            .map(|s| s.channels().collect())
            .collect();
        let (rotation_start, translation_start) = channel_offsets(&stored, &channel_kinds)?;
        let joints: Vec<[Vec3; JOINT_COUNT]> = stored
            .pose_joints_mm
            .chunks_exact(3 * JOINT_COUNT)
            .map(|c| {
                std::array::from_fn(|j| {
                    Vec3::new(
                        f32::from(c[3 * j]),
                        f32::from(c[3 * j + 1]),
                        f32::from(c[3 * j + 2]),
                    ) / MILLIMETRES_PER_METRE
                })
            })
            .collect();
        let cameras: Vec<Camera> = stored.views.views.iter().map(|v| v.camera()).collect();
        let view_count = cameras.len();
        let per_pose: Vec<Vec<(u16, Feature)>> = {
            use rayon::prelude::*;
            joints
                .par_iter()
                .enumerate()
                .map(|(p, j)| {
                    joint_features(j, &cameras)
                        .enumerate()
                        .filter(|(v, _)| kept_bit(&stored.kept, p * view_count + v))
                        .map(|(v, f)| (v as u16, f))
                        .collect()
                })
                .collect()
        };
        let index = FeatureIndex::from_poses(per_pose.iter().map(|p| p.as_slice()))
            .map_err(|e| DbError::Invalid(e.to_string()))?;
        let columns = JointColumns::of(&joints);
        Ok(Database {
            stored,
            joints,
            columns,
            rotation_start,
            translation_start,
            index,
        })
    }

    /// Reads a database from bytes, validating everything.
    pub fn from_bytes(bytes: &[u8]) -> Result<Database, DbError> {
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
        Self::from_payload(payload)
    }

    /// Decodes a payload without the header checks (used by [`from_bytes`](Self::from_bytes),
    /// and by the fuzzers to reach the decoder past the checksum).
    pub fn from_payload(payload: &[u8]) -> Result<Database, DbError> {
        let (stored, used): (StoredDb, usize) =
            bincode::serde::borrow_decode_from_slice(payload, bincode_config())
                .map_err(|e| DbError::Decode(e.to_string()))?;
        if used != payload.len() {
            return Err(DbError::TrailingBytes(payload.len() - used));
        }
        Database::from_stored(stored)
    }

    /// Reads and validates a database file.
    ///
    /// The header is checked before the rest is read, so that opening a large file that is not
    /// a database (a video, a disk image) fails at once instead of reading it all into memory.
    pub fn load(path: &Path) -> Result<Database, FileError> {
        use std::io::Read;
        let io = |error| FileError::Io {
            path: path.to_path_buf(),
            error,
        };
        let db = |error| FileError::Db {
            path: path.to_path_buf(),
            error,
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let mut bytes = Vec::with_capacity(HEADER_LEN);
        (&mut file)
            .take(HEADER_LEN as u64)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        let payload_len = file
            .metadata()
            .map_err(io)?
            .len()
            .saturating_sub(HEADER_LEN as u64);
        // The header alone fails with the error the whole file would give, except for the
        // length, which is checked against the file's size here.
        match Database::from_bytes(&bytes) {
            Err(DbError::LengthMismatch { declared, .. }) if declared != payload_len => {
                return Err(db(DbError::LengthMismatch {
                    declared,
                    actual: payload_len,
                }));
            }
            Err(
                e @ (DbError::TooShort { .. }
                | DbError::BadMagic { .. }
                | DbError::NewerVersion { .. }
                | DbError::UnsupportedVersion { .. }),
            ) => return Err(db(e)),
            _ => {}
        }
        file.read_to_end(&mut bytes).map_err(io)?;
        Database::from_bytes(&bytes).map_err(db)
    }

    /// The file bytes of this database.
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload =
            bincode::serde::encode_to_vec(&self.stored, bincode_config()).unwrap_or_default();
        let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&fnv1a64(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        bytes
    }

    /// Writes the database to `path` atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), FileError> {
        crate::fsutil::write_atomically(path, &self.to_bytes()).map_err(|error| FileError::Io {
            path: path.to_path_buf(),
            error,
        })
    }

    /// Provenance, licence and build parameters.
    pub fn meta(&self) -> &DbMeta {
        &self.stored.meta
    }

    /// The view set features were made for.
    pub fn views(&self) -> &ViewSet {
        &self.stored.views
    }

    /// The skeletons.
    pub fn skeletons(&self) -> &[Skeleton] {
        &self.stored.skeletons
    }

    /// The trials.
    pub fn trials(&self) -> &[Trial] {
        &self.stored.trials
    }

    /// Number of poses.
    pub fn pose_count(&self) -> usize {
        self.joints.len()
    }

    /// Every pose's ten joints, column by column, for scans over all poses.
    pub fn joint_columns(&self) -> &JointColumns {
        &self.columns
    }

    /// Number of features (indexed (pose, view) pairs).
    pub fn feature_count(&self) -> usize {
        self.index.len()
    }

    /// The feature index.
    pub fn index(&self) -> &FeatureIndex {
        &self.index
    }

    /// Pose `id`.
    pub fn pose(&self, id: u32) -> Option<PoseRef<'_>> {
        let p = id as usize;
        let joints = self.joints.get(p)?;
        let trial = self
            .stored
            .trials
            .get(*self.stored.pose_trial.get(p)? as usize)?;
        Some(PoseRef {
            id,
            trial,
            frame: self.stored.pose_frame[p],
            joints,
            yaw: dequantise_turn(self.stored.pose_yaw[p]),
        })
    }

    /// The skeleton of pose `id`.
    pub fn skeleton_of(&self, id: u32) -> Option<&Skeleton> {
        let pose = self.pose(id)?;
        self.stored.skeletons.get(pose.trial.skeleton as usize)
    }

    /// Channel values of pose `id` (radians, metres), in its skeleton's channel order.
    pub fn channels(&self, id: u32) -> Option<Vec<f32>> {
        let skeleton = self.skeleton_of(id)?;
        let kinds: Vec<Dof> = skeleton.channels().collect();
        let p = id as usize;
        let mut rot = self.stored.rotations[self.rotation_start[p] as usize..].iter();
        let mut trans = self.stored.translations[self.translation_start[p] as usize..].iter();
        kinds
            .iter()
            .map(|k| {
                if k.is_rotation() {
                    rot.next().map(|&r| dequantise_turn(r))
                } else {
                    trans
                        .next()
                        .map(|&t| (f64::from(t) / MICROMETRES_PER_METRE) as f32)
                }
            })
            .collect()
    }

    /// The whole skeleton of pose `id` posed, turned to face +z with the pelvis at the origin:
    /// the same frame as [`PoseRef::joints`].
    pub fn posed_skeleton(&self, id: u32) -> Option<PosedSkeleton> {
        let skeleton = self.skeleton_of(id)?;
        let pose = self.pose(id)?;
        let channels = self.channels(id)?;
        let posed = skeleton.pose(&channels);
        let turn = unturn(pose.yaw);
        let origin = posed.root;
        let place = |p: Vec3| turn * (p - origin);
        Some(PosedSkeleton {
            root: Vec3::ZERO,
            bone_start: posed.bone_start.iter().map(|&p| place(p)).collect(),
            bone_end: posed.bone_end.iter().map(|&p| place(p)).collect(),
        })
    }

    /// Searches the database for a sketch.
    pub fn search_sketch(
        &self,
        sketch: &Sketch,
        query_options: &QueryOptions,
        options: &SearchOptions,
    ) -> SearchResult {
        self.index
            .search(&Query::from_sketch(sketch, query_options), options)
    }

    /// Searches the database for a query.
    pub fn search(&self, query: &Query, options: &SearchOptions) -> SearchResult {
        self.index.search(query, options)
    }
}

fn channel_offsets(stored: &StoredDb, kinds: &[Vec<Dof>]) -> Result<(Vec<u32>, Vec<u32>), DbError> {
    let mut rotation_start = Vec::with_capacity(stored.pose_trial.len() + 1);
    let mut translation_start = Vec::with_capacity(stored.pose_trial.len() + 1);
    let (mut r, mut t) = (0u64, 0u64);
    let per_skeleton: Vec<(u64, u64)> = kinds
        .iter()
        .map(|k| {
            let rot = k.iter().filter(|d| d.is_rotation()).count() as u64;
            (rot, k.len() as u64 - rot)
        })
        .collect();
    for (p, &trial) in stored.pose_trial.iter().enumerate() {
        let skeleton = stored
            .trials
            .get(trial as usize)
            .map(|t| t.skeleton as usize)
            .ok_or_else(|| {
                DbError::Invalid(format!(
                    "pose {p} names trial {trial}, but there are {} trials",
                    stored.trials.len()
                ))
            })?;
        let &(rc, tc) = per_skeleton.get(skeleton).ok_or_else(|| {
            DbError::Invalid(format!(
                "trial {trial} names skeleton {skeleton}, but there are {}",
                kinds.len()
            ))
        })?;
        rotation_start.push(
            u32::try_from(r).map_err(|_| DbError::Invalid("too many channel values".into()))?,
        );
        translation_start.push(
            u32::try_from(t).map_err(|_| DbError::Invalid("too many channel values".into()))?,
        );
        r += rc;
        t += tc;
    }
    if r != stored.rotations.len() as u64 || (t != stored.translations.len() as u64) {
        // While building, the arrays are filled exactly; a loaded file must agree too.
        return Err(DbError::Invalid(format!(
            "poses need {r} rotation and {t} translation values; the file has {} and {}",
            stored.rotations.len(),
            stored.translations.len()
        )));
    }
    Ok((rotation_start, translation_start))
}

fn decode_channels(
    stored: &StoredDb,
    kinds: &[Vec<Dof>],
    rotation_start: &[u32],
    translation_start: &[u32],
    p: usize,
) -> Vec<f32> {
    let skeleton = stored.trials[stored.pose_trial[p] as usize].skeleton as usize;
    let mut r = rotation_start[p] as usize;
    let mut t = translation_start[p] as usize;
    kinds[skeleton]
        .iter()
        .map(|k| {
            if k.is_rotation() {
                r += 1;
                dequantise_turn(stored.rotations[r - 1])
            } else {
                t += 1;
                (f64::from(stored.translations[t - 1]) / MICROMETRES_PER_METRE) as f32
            }
        })
        .collect()
}

fn validate(s: &StoredDb) -> Result<(), DbError> {
    let invalid = |m: String| Err(DbError::Invalid(m));
    if s.views.views.is_empty() {
        return invalid("the view set is empty".into());
    }
    if s.views.views.len() > MAX_VIEWS {
        return invalid(format!(
            "{} views is more than a database may have (at most {MAX_VIEWS})",
            s.views.len()
        ));
    }
    for (i, v) in s.views.views.iter().enumerate() {
        if !(v.azimuth_deg.is_finite() && v.elevation_deg.is_finite() && v.roll_deg.is_finite()) {
            return invalid(format!("view {i} has a non-finite angle"));
        }
    }
    if s.skeletons.len() > u16::MAX as usize + 1 {
        return invalid(format!("{} skeletons is too many", s.skeletons.len()));
    }
    for (index, skeleton) in s.skeletons.iter().enumerate() {
        skeleton
            .validate()
            .map_err(|source| DbError::Skeleton { index, source })?;
    }
    for (i, t) in s.trials.iter().enumerate() {
        if t.skeleton as usize >= s.skeletons.len() {
            return invalid(format!(
                "trial {i} ({}_{}) names skeleton {}, but there are {}",
                t.subject,
                t.trial,
                t.skeleton,
                s.skeletons.len()
            ));
        }
    }
    let n = s.pose_trial.len();
    // Before the tables' agreement: this bound is what keeps a small file from demanding a
    // huge index, whatever else is wrong with it.
    let features = n as u64 * s.views.len() as u64;
    if features > MAX_FEATURES {
        return invalid(format!(
            "{n} poses x {} views = {features} features is more than a database may have \
             (at most {MAX_FEATURES})",
            s.views.len()
        ));
    }
    if s.pose_frame.len() != n
        || s.pose_yaw.len() != n
        || s.pose_joints_mm.len() != n * 3 * JOINT_COUNT
    {
        return invalid(format!(
            "pose tables disagree: {n} trials, {} frames, {} yaws, {} joint values (expected {})",
            s.pose_frame.len(),
            s.pose_yaw.len(),
            s.pose_joints_mm.len(),
            n * 3 * JOINT_COUNT
        ));
    }
    if !s.kept.is_empty() && s.kept.len() as u64 != features.div_ceil(64) {
        return invalid(format!(
            "kept-feature bitset has {} words; {} poses x {} views need {}",
            s.kept.len(),
            n,
            s.views.len(),
            features.div_ceil(64)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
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

    #[test]
    fn kept_flags_select_features() {
        let db = synthetic::random_database(4, 3);
        let stored = db.stored.clone();
        let poses: Vec<NewPose> = (0..4)
            .map(|p| NewPose {
                trial: stored.pose_trial[p],
                frame: stored.pose_frame[p],
                channels: db.channels(p as u32).unwrap_or_default(),
            })
            .collect();
        let kept: Vec<bool> = (0..4 * 24).map(|i| i % 3 == 0).collect();
        let small = Database::new(
            stored.meta,
            stored.views,
            stored.skeletons,
            stored.trials,
            &poses,
            Some(&kept),
        )
        .unwrap();
        assert_eq!(small.feature_count(), 32);
        assert_eq!(small.pose_count(), 4);
        let back = Database::from_bytes(&small.to_bytes()).unwrap();
        assert_eq!(back, small);
    }
}
