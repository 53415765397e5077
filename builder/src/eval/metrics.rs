//! What a query scores: the 3D and 2D errors of a result, the hit counts of a cell, and the
//! oracles (the best any ranking could do on a database).

use super::methods::{Method, retrieve};
use super::simulate::{QueryPose, query_sketch};
use super::{HIT_THRESHOLD, JITTERS, JOINT_COUNTS, KS};
use glam::Vec3;
use kamae_core::align::{overlay_error, procrustes_3d};
use kamae_core::db::Database;
use kamae_core::fit::{MAX_ELEVATION_DEG, fit_view};
use kamae_core::joints::{JOINT_COUNT, Joint};
use kamae_core::query::Sketch;
use kamae_core::view::View;
use rayon::prelude::*;
use std::time::Instant;

/// 3D error between a result's joints and the query's: mean joint distance after the best
/// similarity, in units of the query's torso.
pub fn error_3d(result: &[Vec3; JOINT_COUNT], query: &[Vec3; JOINT_COUNT]) -> f32 {
    let torso = query[Joint::Neck.index()]
        .distance(query[Joint::Pelvis.index()])
        .max(1e-4);
    procrustes_3d(result, query).map_or(f32::INFINITY, |e| e / torso)
}

/// 2D error of a result drawn from `view` against the sketch, in units of the sketch's torso.
pub fn error_2d(result: &[Vec3; JOINT_COUNT], view: &View, sketch: &Sketch) -> f32 {
    let camera = view.camera();
    let points = result.map(|j| camera.project(j));
    let unit = kamae_core::query::sketch_scale(sketch).unwrap_or(1.0);
    overlay_error(&points, sketch, unit).unwrap_or(f32::INFINITY)
}

/// Hit counts of one cell of the table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cell {
    /// Queries run.
    pub queries: usize,
    /// 3D hits at each k of [`KS`].
    pub hits_3d: [usize; 3],
    /// 2D hits at each k of [`KS`].
    pub hits_2d: [usize; 3],
    /// Queries whose pose has an oracle match.
    pub oracle: usize,
    /// Queries for which some stored pose, from some view, is within the threshold of the
    /// sketch in 2D ([`oracle_2d_hit`]): the ceiling of every method's 2D hit rate.
    pub oracle_2d: usize,
    /// Queries whose own 3D pose, at its best-fitting view, is within the threshold of the
    /// sketch in 2D: the ceiling of the 2D hit rate that bone changes and jitter leave.
    pub ceiling_2d: usize,
    /// Total retrieval time, microseconds.
    pub total_micros: f64,
    /// What the refinement did, for methods that refine.
    pub refine: RefineTally,
}

/// What the refinement did over the results of a cell.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RefineTally {
    /// Results the method refined or tried to.
    pub results: usize,
    /// Of those, refined (not left as captured for a reason).
    pub refined: usize,
    /// Solved bones, over every result.
    pub bones: usize,
    /// Solved bones inside the database's ranges.
    pub bones_in_range: usize,
    /// Results whose captured pose has every bone of the ten joints' paths inside its ASF
    /// limits.
    pub captured_inside_asf_limits: usize,
    /// The change of every solved bone, degrees.
    pub changes_deg: Vec<f32>,
    /// Total refinement time, microseconds.
    pub micros: f64,
}

impl RefineTally {
    fn add(&mut self, stats: &super::methods::RefinedStats) {
        self.results += 1;
        self.refined += usize::from(stats.refined);
        self.bones += stats.bone_changes_deg.len();
        self.bones_in_range += stats.bones_in_range;
        self.captured_inside_asf_limits += usize::from(stats.captured_inside_asf_limits);
        self.changes_deg.extend(&stats.bone_changes_deg);
        self.micros += stats.micros;
    }

    fn merge(&mut self, other: &RefineTally) {
        self.results += other.results;
        self.refined += other.refined;
        self.bones += other.bones;
        self.bones_in_range += other.bones_in_range;
        self.captured_inside_asf_limits += other.captured_inside_asf_limits;
        self.changes_deg.extend(&other.changes_deg);
        self.micros += other.micros;
    }
}

impl Cell {
    /// A rate.
    pub fn rate(&self, hits: usize) -> f64 {
        if self.queries == 0 {
            0.0
        } else {
            hits as f64 / self.queries as f64
        }
    }

    /// Mean time per query, microseconds.
    pub fn micros_per_query(&self) -> f64 {
        if self.queries == 0 {
            0.0
        } else {
            self.total_micros / self.queries as f64
        }
    }
}

/// Whether pose `p` of `db` can be found: it has at least one feature. A deduplicated database
/// keeps every pose's joints but drops the features of most.
pub fn searchable(db: &Database, p: u32) -> bool {
    !db.index().pose_features(p as usize).is_empty()
}

/// How many poses of `db` can be found ([`searchable`]).
pub fn searchable_count(db: &Database) -> usize {
    (0..db.pose_count() as u32)
        .filter(|&p| searchable(db, p))
        .count()
}

/// Whether some searchable pose of `db` is within the hit threshold of `query` in 3D.
pub fn oracle_hit(db: &Database, query: &[Vec3; JOINT_COUNT]) -> bool {
    (0..db.pose_count() as u32).into_par_iter().any(|p| {
        searchable(db, p)
            && db
                .pose(p)
                .is_some_and(|pose| error_3d(pose.joints, query) < HIT_THRESHOLD)
    })
}

/// What one query scored.
struct QueryOutcome {
    /// Some stored pose is within the threshold in 3D.
    oracle: bool,
    /// Some stored pose, from some view, is within the threshold of the sketch in 2D.
    oracle_2d: bool,
    /// The query's own pose, at its best-fitting view, is within the threshold in 2D.
    ceiling_2d: bool,
    /// A 3D hit within each k of [`KS`].
    hits_3d: [bool; 3],
    /// A 2D hit within each k of [`KS`].
    hits_2d: [bool; 3],
    /// Retrieval time, microseconds.
    micros: f64,
    /// What the refinement did to its results.
    refine: RefineTally,
}

impl Cell {
    /// Counts one query's outcome.
    fn add(&mut self, outcome: &QueryOutcome) {
        self.queries += 1;
        self.oracle += usize::from(outcome.oracle);
        self.oracle_2d += usize::from(outcome.oracle_2d);
        self.ceiling_2d += usize::from(outcome.ceiling_2d);
        for i in 0..3 {
            self.hits_3d[i] += usize::from(outcome.hits_3d[i]);
            self.hits_2d[i] += usize::from(outcome.hits_2d[i]);
        }
        self.total_micros += outcome.micros;
        self.refine.merge(&outcome.refine);
    }
}

/// The 2D oracle of each cell, by (index in [`JITTERS`], joints placed): one entry per query.
pub type Oracle2d = std::collections::HashMap<(usize, usize), Vec<bool>>;

/// Azimuths (at elevation 0) the 2D oracle starts each pose's fit from, besides the affine
/// camera's direction that [`fit_view`] always tries.
const ORACLE_START_AZIMUTHS_DEG: [f32; 4] = [0.0, 90.0, 180.0, 270.0];
/// A fit within this many thresholds gets its view refined on the 2D error itself.
const ORACLE_REFINE_FACTOR: f32 = 1.4;

/// Whether some searchable pose of `db`, from some view, is within the hit threshold of
/// `sketch` in 2D: the ceiling of every method's 2D hit rate on this database, which no ranking
/// can pass.
///
/// Each pose is fitted as a candidate is ([`fit_view`], from the affine camera's direction and
/// four azimuths, keeping the best), and a fit within `ORACLE_REFINE_FACTOR` thresholds is then
/// refined by a pattern search over the camera direction on [`error_2d`] itself (the fit
/// minimises the squared distances, the measure is their mean). Poses whose affine residual
/// rules a hit out are skipped: a mean distance under `t` over `n` joints means a sum of squares
/// under `(n t)²`, and the affine residual is never more than any view's sum of squares.
pub fn oracle_2d_hit(db: &Database, sketch: &Sketch) -> bool {
    let placed = sketch.iter().flatten().filter(|p| p.is_finite()).count();
    let poses: Vec<u32> = match kamae_core::fit::affine_residuals(db, sketch) {
        Some(residuals) => {
            // 1 % of margin for the 16-bit columns' rounding.
            let bound = (placed as f32 * HIT_THRESHOLD).powi(2) * 1.01;
            let mut near: Vec<(f32, u32)> = residuals
                .iter()
                .enumerate()
                .filter(|&(p, &r)| r <= bound && searchable(db, p as u32))
                .map(|(p, &r)| (r, p as u32))
                .collect();
            // The likeliest first, so that `any` can stop early.
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            near.into_iter().map(|(_, p)| p).collect()
        }
        None => (0..db.pose_count() as u32)
            .filter(|&p| searchable(db, p))
            .collect(),
    };
    poses
        .par_iter()
        .any(|&p| db.pose(p).is_some_and(|pose| fits_2d(pose.joints, sketch)))
}

/// Whether one pose, from some view, is within the hit threshold of `sketch` in 2D, searched as
/// [`oracle_2d_hit`] says.
fn fits_2d(joints: &[Vec3; JOINT_COUNT], sketch: &Sketch) -> bool {
    let best = ORACLE_START_AZIMUTHS_DEG
        .iter()
        .filter_map(|&azimuth| fit_view(joints, sketch, View::new(azimuth, 0.0)))
        .map(|fit| (error_2d(joints, &fit.view, sketch), fit.view))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((error, _)) if error < HIT_THRESHOLD => true,
        Some((error, view)) if error < ORACLE_REFINE_FACTOR * HIT_THRESHOLD => {
            refined_error_2d(joints, sketch, view) < HIT_THRESHOLD
        }
        _ => false,
    }
}

/// The least [`error_2d`] a pattern search over the camera direction finds from `start`
/// (steps from 4 degrees down to 0.05; the roll is the overlay's rotation).
fn refined_error_2d(joints: &[Vec3; JOINT_COUNT], sketch: &Sketch, start: View) -> f32 {
    let (mut azimuth, mut elevation) = (start.azimuth_deg, start.elevation_deg);
    let mut best = error_2d(joints, &View::new(azimuth, elevation), sketch);
    let mut step = 4.0f32;
    while step > 0.05 {
        let mut moved = false;
        for (daz, del) in [(1.0f32, 0.0f32), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            let (a, e) = (
                azimuth + daz * step,
                // The view fit's own limit, so the oracle searches the directions the fit can reach.
                (elevation + del * step).clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
            );
            let error = error_2d(joints, &View::new(a, e), sketch);
            if error < best {
                (best, azimuth, elevation, moved) = (error, a, e, true);
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    best
}

/// [`oracle_2d_hit`] for every query of every cell, in the cells' order of [`evaluate`].
pub fn oracle_2d(db: &Database, poses: &[QueryPose], seed: u64, bone_change: f32) -> Oracle2d {
    let mut cells = Oracle2d::new();
    for ji in 0..JITTERS.len() {
        for &placed in &JOINT_COUNTS {
            let hits = poses
                .iter()
                .enumerate()
                .map(|(q, pose)| {
                    oracle_2d_hit(db, &query_sketch(pose, q, ji, placed, seed, bone_change).1)
                })
                .collect();
            cells.insert((ji, placed), hits);
        }
    }
    cells
}

/// Evaluates one method on a set of query poses: one cell per (jitter, joint count).
pub fn evaluate(
    db: &Database,
    poses: &[QueryPose],
    oracle: &[bool],
    oracle_2d: &Oracle2d,
    method: &Method,
    seed: u64,
    bone_change: f32,
) -> Vec<((f32, usize), Cell)> {
    let mut cells = Vec::new();
    for (ji, &jitter) in JITTERS.iter().enumerate() {
        for &placed in &JOINT_COUNTS {
            let per_query: Vec<QueryOutcome> = poses
                .par_iter()
                .enumerate()
                .map(|(q, pose)| {
                    let mut outcome =
                        score_query(db, pose, method, q, (ji, placed), seed, bone_change);
                    outcome.oracle = oracle.get(q).copied().unwrap_or(false);
                    outcome.oracle_2d = oracle_2d
                        .get(&(ji, placed))
                        .and_then(|o| o.get(q))
                        .copied()
                        .unwrap_or(false);
                    outcome
                })
                .collect();
            let mut cell = Cell::default();
            for outcome in &per_query {
                cell.add(outcome);
            }
            cells.push(((jitter, placed), cell));
        }
    }
    cells
}

/// Draws query `q` of the cell (`JITTERS[ji]`, `placed` joints), runs `method` on it and scores
/// its top [`KS`] results; the oracles are left for the caller, which has them.
fn score_query(
    db: &Database,
    pose: &QueryPose,
    method: &Method,
    q: usize,
    (ji, placed): (usize, usize),
    seed: u64,
    bone_change: f32,
) -> QueryOutcome {
    let max_k = KS[KS.len() - 1];
    let (view, sketch) = query_sketch(pose, q, ji, placed, seed, bone_change);
    let start = Instant::now();
    let ranked = retrieve(db, &sketch, method, max_k);
    let micros = start.elapsed().as_secs_f64() * 1e6;
    let mut hits_3d = [false; 3];
    let mut hits_2d = [false; 3];
    let mut refine = RefineTally::default();
    for stats in ranked.iter().filter_map(|r| r.refined.as_ref()) {
        refine.add(stats);
    }
    for (rank, result) in ranked.iter().enumerate() {
        let hit3 = error_3d(&result.joints, &pose.joints) < HIT_THRESHOLD;
        let hit2 = error_2d(&result.joints, &result.view, &sketch) < HIT_THRESHOLD;
        for (i, &k) in KS.iter().enumerate() {
            if rank < k {
                hits_3d[i] |= hit3;
                hits_2d[i] |= hit2;
            }
        }
    }
    let ceiling_2d = fit_view(&pose.joints, &sketch, view).is_some_and(|f| f.error < HIT_THRESHOLD);
    QueryOutcome {
        oracle: false,
        oracle_2d: false,
        ceiling_2d,
        hits_3d,
        hits_2d,
        micros,
        refine,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::BONE_CHANGE;
    use crate::eval::simulate::{Drawing, random_view, simulate_sketch};
    use kamae_core::synthetic::SplitMix64;
    use kamae_core::synthetic::random_database;

    #[test]
    fn the_2d_oracle_skips_only_poses_that_cannot_fit() {
        // The affine bound must never skip a pose that fits: compare with every pose fitted.
        let db = random_database(150, 4);
        let mut rng = SplitMix64::new(5);
        let (mut hits, mut misses) = (0, 0);
        for q in 0..40u32 {
            let pose = db
                .pose(q * 3)
                .map(|p| *p.joints)
                .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
            // Heavy jitter for some, so that both answers occur.
            let drawing = Drawing {
                view: random_view(&mut rng),
                jitter: [0.0, 0.05, 0.12, 0.2][q as usize % 4],
                placed: [10, 6, 8, 4][(q as usize / 4) % 4],
                bone_change: BONE_CHANGE,
            };
            let sketch = simulate_sketch(&pose, &drawing, &mut rng);
            let every_pose = (0..db.pose_count() as u32)
                .any(|p| db.pose(p).is_some_and(|p| fits_2d(p.joints, &sketch)));
            assert_eq!(oracle_2d_hit(&db, &sketch), every_pose, "{drawing:?}");
            if every_pose {
                hits += 1;
            } else {
                misses += 1;
            }
            if drawing.jitter == 0.0 {
                assert!(
                    every_pose,
                    "an undisturbed tracing fits its own pose: {drawing:?}"
                );
            }
        }
        assert!(hits > 0 && misses > 0, "{hits} hits, {misses} misses");
    }

    #[test]
    fn errors_are_zero_for_identical_poses_and_positive_otherwise() {
        let db = random_database(2, 5);
        let a = db
            .pose(0)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        let b = db
            .pose(1)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        assert!(error_3d(&a, &a) < 1e-4);
        assert!(error_3d(&a, &b) > HIT_THRESHOLD);
    }
}
