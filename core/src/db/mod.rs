//! The pose database.
//!
//! # What is stored
//! For each pose: its trial (subject, trial, description, skeleton), its AMC frame number, its
//! channel values (every joint angle, so the whole skeleton can be drawn and exported), the turn
//! that makes it face +z, and its ten major joints. Features are *not* stored: they are derived
//! at load time from the stored joints, which keeps the file small (about 190 bytes a pose).
//! [`Database::new`] quantises first and derives everything from the quantised values, so a
//! database saved and loaded back is equal to the one built.
//!
//! Loading validates everything (magic, version, lengths, checksum, indices, finite numbers)
//! and never allocates by an unchecked length field.
//!
//! # Where things are
//! * `format`: the file's header, the payload's tables and their encoding, the checksum and
//!   the quantisation ([`MAGIC`], [`FORMAT_VERSION`], [`HEADER_LEN`]).
//! * `validate`: the checks the decoded tables pass ([`MAX_VIEWS`], [`MAX_FEATURES`]).
//! * `error`: [`DbError`] and [`FileError`].
//! * `meta`: [`DbMeta`], [`BuildParams`], [`Note`] and [`Trial`].
//! * here: [`Database`], built from [`NewPose`]s or read from a file, and its accessors.

mod error;
mod format;
mod meta;
mod validate;

pub use error::{DbError, FileError};
pub use format::{
    FORMAT_VERSION, HEADER_LEN, MAGIC, StoredDb, encode_part, encode_payload, file_bytes,
    payload_checksum,
};
pub use meta::{BuildParams, DEFAULT_AMC_FRAME_TIME_S, DbMeta, Note, SourceFormat, Trial};
pub use validate::{MAX_FEATURES, MAX_VIEWS};

use crate::columns::{JointColumns, MILLIMETRES_PER_METRE};
use crate::joints::JOINT_COUNT;
use crate::kernels::FeatureKernel;
use crate::query::{Query, QueryOptions, Sketch};
use crate::ranges::{JointRanges, Range, RangeBuilder};
use crate::search::{FeatureIndex, SearchOptions, SearchResult};
use crate::skeleton::{Dof, PosedSkeleton, Skeleton, normalised_joints, unturn};
use crate::view::{Camera, ViewSet};
use format::{
    dequantise_micrometres, dequantise_turn, kept_bit, quantise_micrometres, quantise_mm,
    quantise_turn,
};
use glam::Vec3;
use std::path::Path;
use validate::{channel_offsets, validate};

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

/// Consecutive stored poses of one trial around a pose ([`Database::clip_around`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    /// Pose ids in frame order, one stride apart.
    pub ids: Vec<u32>,
    /// Where the pose the clip was made around is in `ids`.
    pub centre: usize,
    /// Seconds between two poses of the clip: the stride times the trial's frame time.
    pub frame_time_s: f32,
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
    /// Each skeleton's bones' places in the joint ranges, looked up by name once.
    range_places: Vec<Vec<Option<u32>>>,
}

/// The joint ranges of the stored (quantised) channels of every pose, so that every pose of
/// the database lies inside them.
fn ranges_of(
    stored: &StoredDb,
    channel_kinds: &[Vec<Dof>],
    rotation_start: &[u32],
    translation_start: &[u32],
) -> JointRanges {
    let starts: Vec<Vec<usize>> = stored
        .skeletons
        .iter()
        .map(|s| s.bone_channel_starts())
        .collect();
    let mut builder = RangeBuilder::new();
    for p in 0..stored.pose_trial.len() {
        let Some(skeleton_index) = stored
            .trials
            .get(stored.pose_trial[p] as usize)
            .map(|t| t.skeleton as usize)
        else {
            continue;
        };
        let channels = decode_channels(stored, channel_kinds, rotation_start, translation_start, p);
        builder.add_pose(
            &stored.skeletons[skeleton_index],
            &starts[skeleton_index],
            &channels,
        );
    }
    builder.finish()
}

/// Poses per parallel task when the features are derived at load.
const FEATURE_POSES_PER_TASK: usize = 1024;

/// The feature index of every pose's joints seen from every view of `stored`, keeping the
/// features its `kept` bits keep. Derived on all cores straight into the index's arrays: this
/// is most of a load's work (7 million features for the whole staged library at every frame).
fn feature_index(
    joints: &[[Vec3; JOINT_COUNT]],
    stored: &StoredDb,
) -> Result<FeatureIndex, DbError> {
    use rayon::prelude::*;
    let cameras: Vec<Camera> = stored.views.views.iter().map(|v| v.camera()).collect();
    let views = cameras.len();
    let mut lo = vec![0u64; joints.len() * views];
    let mut hi = vec![0u32; joints.len() * views];
    let chunk = FEATURE_POSES_PER_TASK * views.max(1);
    let kernel = FeatureKernel::detect();
    lo.par_chunks_mut(chunk)
        .zip(hi.par_chunks_mut(chunk))
        .zip(joints.par_chunks(FEATURE_POSES_PER_TASK))
        .for_each(|((lo, hi), joints)| kernel.derive(joints, &cameras, lo, hi));
    let mut view: Vec<u16> = (0..joints.len()).flat_map(|_| 0..views as u16).collect();
    let mut pose_start: Vec<u32> = Vec::with_capacity(joints.len() + 1);
    if stored.kept.is_empty() {
        // Every feature kept: pose p's features start at p * views.
        for p in 0..=joints.len() {
            let start = u32::try_from(p * views)
                .map_err(|_| DbError::Invalid(format!("{} features is too many", p * views)))?;
            pose_start.push(start);
        }
    } else {
        // Keep the kept ones, in order, in place.
        let mut write = 0;
        pose_start.push(0);
        for p in 0..joints.len() {
            for v in 0..views {
                let read = p * views + v;
                if kept_bit(&stored.kept, read) {
                    lo[write] = lo[read];
                    hi[write] = hi[read];
                    view[write] = view[read];
                    write += 1;
                }
            }
            let end = u32::try_from(write)
                .map_err(|_| DbError::Invalid(format!("{write} features is too many")))?;
            pose_start.push(end);
        }
        lo.truncate(write);
        hi.truncate(write);
        view.truncate(write);
    }
    FeatureIndex::from_parts(lo, hi, view, pose_start).map_err(|e| DbError::Invalid(e.to_string()))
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
            ranges: JointRanges::default(),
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
        stored.ranges = ranges_of(&stored, &channel_kinds, &rotation_start, &translation_start);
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
        let index = feature_index(&joints, &stored)?;
        // The search's group bounds are built beside the columns, off the first search's clock.
        let whiten = crate::kernels::FeatureKernel::detect().whiten_run();
        let (columns, ()) = rayon::join(
            || JointColumns::of(&joints, whiten),
            || index.prepare_bounds(),
        );
        let range_places = stored
            .skeletons
            .iter()
            .map(|s| stored.ranges.places_of_skeleton(s))
            .collect();
        Ok(Database {
            stored,
            joints,
            columns,
            rotation_start,
            translation_start,
            index,
            range_places,
        })
    }

    /// Reads a database from bytes, validating everything.
    pub fn from_bytes(bytes: &[u8]) -> Result<Database, DbError> {
        Database::from_stored(format::decode(format::payload_of(bytes)?)?)
    }

    /// Decodes a payload without the header checks (used by [`from_bytes`](Self::from_bytes),
    /// and by the fuzzers to reach the decoder past the checksum).
    pub fn from_payload(payload: &[u8]) -> Result<Database, DbError> {
        Database::from_stored(format::decode(payload)?)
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
                | DbError::OlderVersion { .. }
                | DbError::UnsupportedVersion { .. }),
            ) => return Err(db(e)),
            _ => {}
        }
        file.read_to_end(&mut bytes).map_err(io)?;
        Database::from_bytes(&bytes).map_err(db)
    }

    /// The payload's tables as the file stores them (for tools that make test files).
    pub fn stored(&self) -> &StoredDb {
        &self.stored
    }

    /// The file bytes of this database.
    pub fn to_bytes(&self) -> Vec<u8> {
        format::encode(&self.stored)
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

    /// The stored poses of pose `id`'s trial from `seconds` before it to `seconds` after it,
    /// in frame order: the motion around a match at the database's sampling (every `stride`-th
    /// source frame). The clip stops early at a gap that is not one stride (which no builder
    /// makes). `None` without the pose, or for a negative or non-finite `seconds`.
    pub fn clip_around(&self, id: u32, seconds: f32) -> Option<Clip> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return None;
        }
        let pose = self.pose(id)?;
        let stride = self.stored.meta.build.stride.max(1);
        let frame_time_s = pose.trial.frame_time_s * stride as f32;
        // Steps of one stride that fit in `seconds`, with slack for the rounding of an f32
        // frame time (2 s are 40 steps of 1/120 s x 6, not 39.99999).
        let steps = (f64::from(seconds) / f64::from(frame_time_s) + 1e-3).floor();
        let steps = steps.min(f64::from(u32::MAX)) as u32;
        let trial_of = |p: u32| self.stored.pose_trial.get(p as usize).copied();
        let frame_of = |p: u32| self.stored.pose_frame.get(p as usize).copied();
        let trial = trial_of(id)?;
        let next_to = |from: u32, forward: bool| -> Option<u32> {
            let to = if forward {
                from.checked_add(1)?
            } else {
                from.checked_sub(1)?
            };
            let (a, b) = (frame_of(from)?, frame_of(to)?);
            let gap = if forward {
                b.checked_sub(a)?
            } else {
                a.checked_sub(b)?
            };
            (trial_of(to)? == trial && gap == stride).then_some(to)
        };
        let mut before = Vec::new();
        let mut at = id;
        while (before.len() as u32) < steps {
            let Some(p) = next_to(at, false) else { break };
            before.push(p);
            at = p;
        }
        let mut ids: Vec<u32> = before.into_iter().rev().collect();
        let centre = ids.len();
        ids.push(id);
        let mut at = id;
        while ((ids.len() - centre - 1) as u32) < steps {
            let Some(p) = next_to(at, true) else { break };
            ids.push(p);
            at = p;
        }
        Some(Clip {
            ids,
            centre,
            frame_time_s,
        })
    }

    /// The joint ranges its captures show ([`crate::ranges`]).
    pub fn ranges(&self) -> &JointRanges {
        &self.stored.ranges
    }

    /// The range of every bone of pose `id`'s skeleton, by bone index (as
    /// [`JointRanges::of_skeleton`] gives them, without looking the names up again).
    pub fn bone_ranges(&self, id: u32) -> Option<Vec<Option<&Range>>> {
        let pose = self.pose(id)?;
        let places = self.range_places.get(pose.trial.skeleton as usize)?;
        Some(self.stored.ranges.of_places(places))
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
                    trans.next().map(|&t| dequantise_micrometres(t))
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

    /// The histogram of every feature's score for a sketch, exactly, with no top k: what a
    /// search with the histogram counts, for a caller that ran the search without it (the
    /// app's worker, after the results). It is counted in parts and given up (`None`) as soon
    /// as `stop` says so between two of them
    /// ([`crate::search::FeatureIndex::histogram_unless`]).
    pub fn score_histogram_unless(
        &self,
        sketch: &Sketch,
        query_options: &QueryOptions,
        stop: &dyn Fn() -> bool,
    ) -> Option<[u32; crate::search::HISTOGRAM_BINS]> {
        self.index
            .histogram_unless(&Query::from_sketch(sketch, query_options), stop)
    }

    /// Searches the database for a query.
    pub fn search(&self, query: &Query, options: &SearchOptions) -> SearchResult {
        self.index.search(query, options)
    }
}

/// The channel values of pose `p` from the stored tables (`kinds`: each skeleton's channels).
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
                dequantise_micrometres(stored.translations[t - 1])
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature::Feature;
    use crate::synthetic;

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
    /// The ranges looked up once per skeleton are the ones looked up by name.
    #[test]
    fn bone_ranges_are_the_lookups_by_name() {
        let db = synthetic::random_database(6, 4);
        for id in 0..db.pose_count() as u32 {
            let skeleton = db.skeleton_of(id).unwrap();
            let by_name = db.ranges().of_skeleton(skeleton);
            assert_eq!(db.bone_ranges(id).unwrap(), by_name);
            assert!(by_name.iter().any(Option::is_some));
            assert!(by_name.iter().any(Option::is_none));
        }
        assert!(db.bone_ranges(db.pose_count() as u32).is_none());
    }

    /// `feature_index` builds, on all cores and in place, exactly the index of pushing each
    /// pose's kept features one by one.
    #[test]
    fn the_parallel_feature_index_is_the_pose_by_pose_one() {
        let db = synthetic::random_database(2500, 9);
        let mut stored = db.stored.clone();
        for kept in [
            Vec::new(),
            (0..2500u64 * 24 / 64 + 1)
                .map(|i| i.wrapping_mul(0x9e37_79b9_7f4a_7c15))
                .collect(),
        ] {
            stored.kept = kept;
            let views = stored.views.len();
            let cameras: Vec<Camera> = stored.views.views.iter().map(|v| v.camera()).collect();
            let per_pose: Vec<Vec<(u16, Feature)>> = db
                .joints
                .iter()
                .enumerate()
                .map(|(p, j)| {
                    crate::kernels::joint_features(j, &cameras)
                        .enumerate()
                        .filter(|(v, _)| kept_bit(&stored.kept, p * views + v))
                        .map(|(v, f)| (v as u16, f))
                        .collect()
                })
                .collect();
            let one_by_one =
                FeatureIndex::from_poses(per_pose.iter().map(|p| p.as_slice())).unwrap();
            assert_eq!(feature_index(&db.joints, &stored).unwrap(), one_by_one);
        }
    }

    /// Eight poses: trial 0 at frames 1, 3, 5, 7, 9 (stride 2) and trial 1 at frames 1, 3, 7.
    fn clip_database() -> Database {
        let db = synthetic::random_database(8, 5);
        let mut stored = db.stored.clone();
        stored.meta.build.stride = 2;
        stored.trials[0].frame_time_s = 0.01;
        let mut second = stored.trials[0].clone();
        second.trial = "02".into();
        stored.trials.push(second);
        let placement = [
            (0, 1),
            (0, 3),
            (0, 5),
            (0, 7),
            (0, 9),
            (1, 1),
            (1, 3),
            (1, 7),
        ];
        let poses: Vec<NewPose> = placement
            .iter()
            .enumerate()
            .map(|(p, &(trial, frame))| NewPose {
                trial,
                frame,
                channels: db.channels(p as u32).unwrap(),
            })
            .collect();
        Database::new(
            stored.meta,
            stored.views,
            stored.skeletons,
            stored.trials,
            &poses,
            None,
        )
        .unwrap()
    }

    #[test]
    fn clips_stay_in_their_trial_and_window() {
        let db = clip_database();
        let clip = db.clip_around(2, 0.04).unwrap();
        assert_eq!(clip.ids, [0, 1, 2, 3, 4]);
        assert_eq!(clip.centre, 2);
        assert!((clip.frame_time_s - 0.02).abs() < 1e-7);
        // 0.03 s is one stride of 0.02 s and a half: one pose either side.
        assert_eq!(db.clip_around(2, 0.03).unwrap().ids, [1, 2, 3]);
        assert_eq!(db.clip_around(2, 0.0).unwrap().ids, [2]);
        // At the ends of a trial, and never into the next trial.
        let end = db.clip_around(4, 1.0).unwrap();
        assert_eq!((end.ids.as_slice(), end.centre), (&[0, 1, 2, 3, 4][..], 4));
        // A gap of two strides (frames 3 to 7) ends the clip.
        assert_eq!(db.clip_around(6, 1.0).unwrap().ids, [5, 6]);
        assert_eq!(db.clip_around(7, 1.0).unwrap().ids, [7]);
        assert!(db.clip_around(8, 1.0).is_none());
        assert!(db.clip_around(2, -1.0).is_none());
        assert!(db.clip_around(2, f32::NAN).is_none());
    }
}
