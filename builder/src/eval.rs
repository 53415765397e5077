//! Retrieval quality, measured the way an artist draws: `kamae-builder eval`.
//!
//! # The protocol
//! * A query starts from a pose of a source trial at **any** frame (not only the sampled ones),
//!   turned to face +z like the database's poses.
//! * It is drawn from a random camera: azimuth uniform over 360 degrees, elevation uniform in
//!   ±30, roll uniform in ±10.
//! * Each bone of the stick figure is lengthened or shortened by a factor uniform in
//!   [0.85, 1.15] (children move with their parent joint), then the figure is projected and
//!   scaled to about 200 pixels of torso.
//! * Each joint is jittered by a Gaussian offset with a standard deviation of 0, 2 or 5 % of the
//!   sketch's torso length per axis.
//! * Partial input keeps the first 4, 6, 8 or 10 joints of the app's input order.
//!
//! A **3D hit at k**: one of the top k distinct poses is within 0.1 of the query's 3D pose (mean
//! distance over the ten joints after the best rotation, uniform scale and translation, no
//! reflection; the query's neck-pelvis length is the unit). A **2D hit at k**: one of the top k,
//! drawn from its returned view and laid over the sketch by the best similarity transform, is
//! within 0.1 of the sketch (mean over the placed joints, the sketch's torso as the unit). The
//! **3D oracle** is the share of queries for which some searchable stored pose is within 0.1 in
//! 3D; the **2D oracle** the share for which some searchable stored pose, from some view, is
//! within 0.1 of the sketch in 2D ([`oracle_2d_hit`]). No ranking can pass either. The **2D
//! ceiling** is the share for which the query's own pose, at its fitted view, is.
//!
//! *In-database* queries come from the trials the database was built from; *held-out* queries
//! come from trials left out of a database built without them.

use glam::{Vec2, Vec3};
use kamae_core::align::{overlay_error, procrustes_3d};
use kamae_core::db::{Database, NewPose};
use kamae_core::fit::{RerankOptions, fit_view, search_and_rerank};
use kamae_core::joints::{INPUT_ORDER, JOINT_COUNT, Joint, STICK_BONES};
use kamae_core::query::{Query, QueryOptions, Sketch};
use kamae_core::search::SearchOptions;
use kamae_core::skeleton::{Skeleton, unturn};
use kamae_core::synthetic::SplitMix64;
use kamae_core::view::View;
use rayon::prelude::*;
use std::time::Instant;

/// The threshold of a hit, in torso lengths.
pub const HIT_THRESHOLD: f32 = 0.1;
/// The k of the reported Hit@k.
pub const KS: [usize; 3] = [1, 10, 20];
/// Jitter levels, as fractions of the torso length.
pub const JITTERS: [f32; 3] = [0.0, 0.02, 0.05];
/// Joint counts of partial input.
pub const JOINT_COUNTS: [usize; 4] = [4, 6, 8, 10];
/// Largest relative change of a drawn bone's length.
pub const BONE_CHANGE: f32 = 0.15;
/// Torso length of a simulated sketch, pixels.
pub const SKETCH_TORSO_PX: f32 = 200.0;

/// One pose of a source trial, ready to be drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct QueryPose {
    /// Index of the trial in the database the query is meant for.
    pub trial: u16,
    /// AMC frame number.
    pub frame: u32,
    /// Ten joints, metres, pelvis at the origin, facing +z.
    pub joints: [Vec3; JOINT_COUNT],
}

/// Ten joints of one frame of a skeleton, normalised like the database's poses.
pub fn normalised_joints(skeleton: &Skeleton, channels: &[f32]) -> [Vec3; JOINT_COUNT] {
    let posed = skeleton.pose(channels);
    let yaw = skeleton.facing_yaw(&posed);
    let joints = skeleton.major_joints(&posed);
    let pelvis = joints[Joint::Pelvis.index()];
    let turn = unturn(yaw);
    joints.map(|j| turn * (j - pelvis))
}

/// How a simulated artist drew one query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drawing {
    /// The camera.
    pub view: View,
    /// Jitter, fraction of the torso length.
    pub jitter: f32,
    /// Joints placed (first n of the input order).
    pub placed: usize,
}

/// Draws a pose as the protocol says; `rng` supplies the bone changes and the jitter.
pub fn simulate_sketch(
    joints: &[Vec3; JOINT_COUNT],
    drawing: &Drawing,
    rng: &mut SplitMix64,
) -> Sketch {
    // Change bone lengths along the stick tree, rooted at the neck; STICK_BONES lists parents
    // before children, so each child follows its already-moved parent.
    let mut drawn = *joints;
    for &(parent, child) in &STICK_BONES {
        let factor = 1.0 + rng.range(-BONE_CHANGE, BONE_CHANGE);
        let bone = joints[child.index()] - joints[parent.index()];
        drawn[child.index()] = drawn[parent.index()] + bone * factor;
    }
    let camera = drawing.view.camera();
    let mut points: [Vec2; JOINT_COUNT] = drawn.map(|j| camera.project(j));
    let torso = points[Joint::Neck.index()]
        .distance(points[Joint::Pelvis.index()])
        .max(1e-4);
    let scale = SKETCH_TORSO_PX / torso;
    for p in &mut points {
        *p = *p * scale + Vec2::new(400.0, 300.0);
    }
    let sigma = drawing.jitter * SKETCH_TORSO_PX;
    let mut sketch: Sketch = [None; JOINT_COUNT];
    for joint in INPUT_ORDER.iter().take(drawing.placed) {
        let noise = Vec2::new(gaussian(rng), gaussian(rng)) * sigma;
        sketch[joint.index()] = Some(points[joint.index()] + noise);
    }
    sketch
}

fn gaussian(rng: &mut SplitMix64) -> f32 {
    // Box-Muller.
    let u1 = rng.next_f32().max(1e-7);
    let u2 = rng.next_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A random camera by the protocol.
pub fn random_view(rng: &mut SplitMix64) -> View {
    View {
        azimuth_deg: rng.range(0.0, 360.0),
        elevation_deg: rng.range(-30.0, 30.0),
        roll_deg: rng.range(-10.0, 10.0),
    }
}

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

/// How one method retrieves: search settings and optional re-ranking.
#[derive(Clone, Debug, PartialEq)]
pub struct Method {
    /// Row label.
    pub name: String,
    /// Near-tie tolerance.
    pub tolerance: f32,
    /// Re-ranking by view fit, or `None` for the bit score alone.
    pub rerank: Option<RerankOptions>,
}

/// One ranked result: pose and the view it is drawn from.
pub type Ranked = (u32, View);

/// Runs a method on one sketch, returning up to `k` results.
pub fn retrieve(db: &Database, sketch: &Sketch, method: &Method, k: usize) -> Vec<Ranked> {
    let query = Query::from_sketch(
        sketch,
        &QueryOptions {
            tolerance: method.tolerance,
        },
    );
    match &method.rerank {
        None => {
            let result = db.search(
                &query,
                &SearchOptions {
                    k,
                    histogram: false,
                    ..SearchOptions::default()
                },
            );
            result
                .hits
                .iter()
                .map(|h| {
                    (
                        h.pose,
                        db.views()
                            .views
                            .get(h.view as usize)
                            .copied()
                            .unwrap_or_default(),
                    )
                })
                .collect()
        }
        Some(options) => {
            // The product's path (the app's and `query`'s), without the histogram.
            let options = RerankOptions { k, ..*options };
            let query_options = QueryOptions {
                tolerance: method.tolerance,
            };
            search_and_rerank(db, sketch, &query_options, &options, false)
                .1
                .iter()
                .map(|f| (f.hit.pose, f.fit.view))
                .collect()
        }
    }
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

/// What one query scored: (3D oracle hit, 2D oracle hit, within the 2D ceiling, 3D hits at
/// [`KS`], 2D hits at [`KS`], microseconds).
type QueryOutcome = (bool, bool, bool, [bool; 3], [bool; 3], f64);

/// The 2D oracle of each cell, by (index in [`JITTERS`], joints placed): one entry per query.
pub type Oracle2d = std::collections::HashMap<(usize, usize), Vec<bool>>;

/// The camera and sketch of query `q` in the cell of jitter `JITTERS[ji]` and `placed` joints:
/// the same camera and bone changes for every joint count of a query, and the same sketch for
/// every method.
pub fn query_sketch(
    pose: &QueryPose,
    q: usize,
    ji: usize,
    placed: usize,
    seed: u64,
) -> (View, Sketch) {
    let mut rng =
        SplitMix64::new(seed ^ (q as u64).wrapping_mul(0x9e37_79b9) ^ ((ji as u64) << 40));
    let view = random_view(&mut rng);
    let jitter = JITTERS.get(ji).copied().unwrap_or(0.0);
    let sketch = simulate_sketch(
        &pose.joints,
        &Drawing {
            view,
            jitter,
            placed,
        },
        &mut rng,
    );
    (view, sketch)
}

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
/// four azimuths, keeping the best), and a fit within [`ORACLE_REFINE_FACTOR`] thresholds is then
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
                (elevation + del * step).clamp(-89.5, 89.5),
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
pub fn oracle_2d(db: &Database, poses: &[QueryPose], seed: u64) -> Oracle2d {
    let mut cells = Oracle2d::new();
    for ji in 0..JITTERS.len() {
        for &placed in &JOINT_COUNTS {
            let hits = poses
                .iter()
                .enumerate()
                .map(|(q, pose)| oracle_2d_hit(db, &query_sketch(pose, q, ji, placed, seed).1))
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
) -> Vec<((f32, usize), Cell)> {
    let max_k = KS[KS.len() - 1];
    let mut cells = Vec::new();
    for (ji, &jitter) in JITTERS.iter().enumerate() {
        for &placed in &JOINT_COUNTS {
            let per_query: Vec<QueryOutcome> = poses
                .par_iter()
                .enumerate()
                .map(|(q, pose)| {
                    let (view, sketch) = query_sketch(pose, q, ji, placed, seed);
                    let start = Instant::now();
                    let ranked = retrieve(db, &sketch, method, max_k);
                    let micros = start.elapsed().as_secs_f64() * 1e6;
                    let mut h3 = [false; 3];
                    let mut h2 = [false; 3];
                    for (rank, &(id, view)) in ranked.iter().enumerate() {
                        let Some(result) = db.pose(id) else { continue };
                        let hit3 = error_3d(result.joints, &pose.joints) < HIT_THRESHOLD;
                        let hit2 = error_2d(result.joints, &view, &sketch) < HIT_THRESHOLD;
                        for (i, &k) in KS.iter().enumerate() {
                            if rank < k {
                                h3[i] |= hit3;
                                h2[i] |= hit2;
                            }
                        }
                    }
                    let ceiling = fit_view(&pose.joints, &sketch, view)
                        .is_some_and(|f| f.error < HIT_THRESHOLD);
                    (
                        oracle.get(q).copied().unwrap_or(false),
                        oracle_2d
                            .get(&(ji, placed))
                            .and_then(|o| o.get(q))
                            .copied()
                            .unwrap_or(false),
                        ceiling,
                        h3,
                        h2,
                        micros,
                    )
                })
                .collect();
            let mut cell = Cell {
                queries: per_query.len(),
                ..Cell::default()
            };
            for (o, o2, ceiling, h3, h2, micros) in per_query {
                cell.oracle += usize::from(o);
                cell.oracle_2d += usize::from(o2);
                cell.ceiling_2d += usize::from(ceiling);
                for i in 0..3 {
                    cell.hits_3d[i] += usize::from(h3[i]);
                    cell.hits_2d[i] += usize::from(h2[i]);
                }
                cell.total_micros += micros;
            }
            cells.push(((jitter, placed), cell));
        }
    }
    cells
}

/// Samples `count` query poses uniformly over every frame of `trials` (trial index in the
/// database, skeleton, frames of channel values).
pub fn sample_query_poses(
    sources: &[(u16, &Skeleton, &crate::acclaim::Motion)],
    count: usize,
    seed: u64,
) -> Vec<QueryPose> {
    let total: u64 = sources.iter().map(|(_, _, m)| m.len() as u64).sum();
    if total == 0 {
        return Vec::new();
    }
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .filter_map(|_| {
            let mut pick = rng.below(total);
            for &(trial, skeleton, motion) in sources {
                let n = motion.len() as u64;
                if pick < n {
                    let frame = motion.frame_numbers().get(pick as usize).copied()?;
                    let channels = motion.frame(pick as usize)?;
                    return Some(QueryPose {
                        trial,
                        frame,
                        joints: normalised_joints(skeleton, channels),
                    });
                }
                pick -= n;
            }
            None
        })
        .collect()
}

/// A database with only the poses of trials for which `keep` is true (trial ids stay the same,
/// so query poses keep naming their trials), optionally with the paper's dedup applied.
pub fn subset_database(
    db: &Database,
    keep: &dyn Fn(u16) -> bool,
    dedup_threshold: Option<u32>,
) -> Result<Database, kamae_core::db::DbError> {
    let mut poses = Vec::new();
    for id in 0..db.pose_count() as u32 {
        let Some(pose) = db.pose(id) else { continue };
        let trial = db
            .trials()
            .iter()
            .position(|t| std::ptr::eq(t, pose.trial))
            .unwrap_or(0) as u16;
        if !keep(trial) {
            continue;
        }
        let Some(channels) = db.channels(id) else {
            continue;
        };
        poses.push(NewPose {
            trial,
            frame: pose.frame,
            channels,
        });
    }
    let mut meta = db.meta().clone();
    meta.build.dedup_threshold = dedup_threshold;
    let full = Database::new(
        meta.clone(),
        db.views().clone(),
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        None,
    )?;
    let Some(threshold) = dedup_threshold else {
        return Ok(full);
    };
    let features: Vec<kamae_core::Feature> = (0..full.feature_count())
        .filter_map(|i| full.index().feature(i))
        .collect();
    let kept = crate::dedup::greedy_dedup(&features, threshold, &|_| {});
    Database::new(
        meta,
        db.views().clone(),
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        Some(&kept),
    )
}

/// The same database with another view set.
pub fn with_views(
    db: &Database,
    views: kamae_core::ViewSet,
) -> Result<Database, kamae_core::db::DbError> {
    let mut poses = Vec::with_capacity(db.pose_count());
    for id in 0..db.pose_count() as u32 {
        let (Some(pose), Some(channels)) = (db.pose(id), db.channels(id)) else {
            continue;
        };
        let trial = db
            .trials()
            .iter()
            .position(|t| std::ptr::eq(t, pose.trial))
            .unwrap_or(0) as u16;
        poses.push(NewPose {
            trial,
            frame: pose.frame,
            channels,
        });
    }
    Database::new(
        db.meta().clone(),
        views,
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        None,
    )
}

/// Settings of a whole evaluation run.
#[derive(Clone, Debug)]
pub struct EvalConfig {
    /// Folders with the source trials (as given to `build`).
    pub inputs: Vec<std::path::PathBuf>,
    /// Query poses per setting.
    pub queries: usize,
    /// Seed of everything random.
    pub seed: u64,
    /// Every n-th trial (in sorted order) is held out for the held-out setting.
    pub held_out_every: usize,
    /// Also evaluate a denser view set (slower).
    pub dense_views: bool,
}

/// One row of the report.
#[derive(Clone, Debug)]
pub struct Row {
    /// Method label.
    pub method: String,
    /// "in-database" or "held-out".
    pub setting: &'static str,
    /// Poses and features of the database used.
    pub db_size: (usize, usize),
    /// Cells by (jitter, joints).
    pub cells: Vec<((f32, usize), Cell)>,
}

/// The methods compared, first the paper's; the flag marks those run on the paper's database
/// (dedup at 80). `RerankOptions::default()` is the product's configuration.
pub fn methods() -> Vec<(Method, bool)> {
    let product = RerankOptions::default();
    // Fitting only, with no affine pool and no diversity: the earlier steps of the method.
    let bits_only = RerankOptions {
        screened: 100,
        candidates: 100,
        affine: 0,
        ..product
    };
    let plain = RerankOptions {
        min_pose_distance: 0.0,
        min_frame_gap: 0,
        ..bits_only
    };
    let screened = RerankOptions {
        screened: 2000,
        candidates: 100,
        ..bits_only
    };
    let method = |name: &str, tolerance: f32, rerank: Option<RerankOptions>| Method {
        name: name.into(),
        tolerance,
        rerank,
    };
    vec![
        (method("paper: dedup 80, bit score", 0.0, None), true),
        (method("all poses, bit score", 0.0, None), false),
        (method("all poses, fit 100", 0.0, Some(plain)), false),
        (
            method("all poses, fit 100, diverse", 0.0, Some(bits_only)),
            false,
        ),
        (
            method(
                "all poses, screen 2000, fit 100, diverse",
                0.0,
                Some(screened),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 5000, fit 200, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 5000,
                    candidates: 200,
                    ..screened
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 2000, fit 100, affine 100, diverse",
                0.0,
                Some(RerankOptions {
                    affine: 100,
                    ..screened
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 50, fit 50, affine 100, diverse (default)",
                0.0,
                Some(product),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 20, fit 20, affine 100, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 20,
                    candidates: 20,
                    ..product
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 100, fit 50, affine 150, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 100,
                    affine: 150,
                    ..product
                }),
            ),
            false,
        ),
        (
            method("default, tolerance 0.05", 0.05, Some(product)),
            false,
        ),
        (
            method(
                "default, either side",
                0.0,
                Some(RerankOptions {
                    mirrored: true,
                    ..product
                }),
            ),
            false,
        ),
    ]
}

/// Runs the evaluation on `db` (built from `config.inputs`) and returns the rows.
pub fn run(db: &Database, config: &EvalConfig, log: &dyn Fn(&str)) -> anyhow::Result<Vec<Row>> {
    use anyhow::Context;
    let (files, _) = crate::build::discover(&config.inputs)?;
    // Source motions of the database's trials, parsed in parallel.
    let by_key: std::collections::HashMap<(String, String), &crate::build::TrialFile> = files
        .iter()
        .map(|f| ((f.subject.clone(), f.trial.clone()), f))
        .collect();
    let sources: Vec<(u16, Skeleton, crate::acclaim::Motion)> = db
        .trials()
        .par_iter()
        .enumerate()
        .map(|(i, t)| -> anyhow::Result<_> {
            let file = by_key
                .get(&(t.subject.clone(), t.trial.clone()))
                .with_context(|| {
                    format!(
                        "trial {}_{} of the database is not in the input",
                        t.subject, t.trial
                    )
                })?;
            let asf = crate::acclaim::read_asf(&file.asf)?;
            let motion = crate::acclaim::read_amc(&file.amc, &asf)?;
            Ok((i as u16, asf.skeleton, motion))
        })
        .collect::<anyhow::Result<_>>()?;
    log(&format!("read {} source trials", sources.len()));
    let every = config.held_out_every.max(2);
    let held_out = |t: u16| (t as usize) % every == every - 1;
    let refs = |filter: &dyn Fn(u16) -> bool| -> Vec<(u16, &Skeleton, &crate::acclaim::Motion)> {
        sources
            .iter()
            .filter(|(t, _, _)| filter(*t))
            .map(|(t, s, m)| (*t, s, m))
            .collect()
    };
    let in_db_poses = sample_query_poses(&refs(&|_| true), config.queries, config.seed);
    let held_poses = sample_query_poses(&refs(&held_out), config.queries, config.seed ^ 0xface);

    let start = Instant::now();
    let paper_db = subset_database(db, &|_| true, Some(80))?;
    let held_db = subset_database(db, &|t| !held_out(t), None)?;
    let held_paper_db = subset_database(db, &|t| !held_out(t), Some(80))?;
    log(&format!(
        "derived databases in {:.1} s: paper {} features; held-out {} poses",
        start.elapsed().as_secs_f64(),
        paper_db.feature_count(),
        held_db.pose_count()
    ));
    let oracle = |db: &Database, poses: &[QueryPose]| -> Vec<bool> {
        poses.iter().map(|p| oracle_hit(db, &p.joints)).collect()
    };
    let start = Instant::now();
    let oracle_full = oracle(db, &in_db_poses);
    let oracle_paper = oracle(&paper_db, &in_db_poses);
    let oracle_held = oracle(&held_db, &held_poses);
    let oracle_held_paper = oracle(&held_paper_db, &held_poses);
    log(&format!(
        "3D oracle in {:.1} s",
        start.elapsed().as_secs_f64()
    ));
    let start = Instant::now();
    let oracle_2d_full = oracle_2d(db, &in_db_poses, config.seed);
    let oracle_2d_paper = oracle_2d(&paper_db, &in_db_poses, config.seed);
    let oracle_2d_held = oracle_2d(&held_db, &held_poses, config.seed);
    let oracle_2d_held_paper = oracle_2d(&held_paper_db, &held_poses, config.seed);
    log(&format!(
        "2D oracle in {:.1} s",
        start.elapsed().as_secs_f64()
    ));

    let mut rows = Vec::new();
    for (method, paper) in methods() {
        for (setting, database, poses, oracle, oracle_2d) in [
            (
                "in-database",
                if paper { &paper_db } else { db },
                &in_db_poses,
                if paper { &oracle_paper } else { &oracle_full },
                if paper {
                    &oracle_2d_paper
                } else {
                    &oracle_2d_full
                },
            ),
            (
                "held-out",
                if paper { &held_paper_db } else { &held_db },
                &held_poses,
                if paper {
                    &oracle_held_paper
                } else {
                    &oracle_held
                },
                if paper {
                    &oracle_2d_held_paper
                } else {
                    &oracle_2d_held
                },
            ),
        ] {
            let start = Instant::now();
            let cells = evaluate(database, poses, oracle, oracle_2d, &method, config.seed);
            log(&format!(
                "{} / {setting}: {:.1} s",
                method.name,
                start.elapsed().as_secs_f64()
            ));
            rows.push(Row {
                method: method.name.clone(),
                setting,
                db_size: (searchable_count(database), database.feature_count()),
                cells,
            });
        }
    }
    if config.dense_views {
        let dense = with_views(
            db,
            kamae_core::ViewSet::grid(16, &[-45.0, -22.5, 0.0, 22.5, 45.0]),
        )?;
        let oracle_dense = oracle(&dense, &in_db_poses);
        let method = Method {
            name: "80 views (16 x 5), default re-ranking".into(),
            tolerance: 0.0,
            rerank: Some(RerankOptions::default()),
        };
        // The 2D oracle is the poses', whatever the stored views.
        let cells = evaluate(
            &dense,
            &in_db_poses,
            &oracle_dense,
            &oracle_2d_full,
            &method,
            config.seed,
        );
        rows.push(Row {
            method: method.name,
            setting: "in-database",
            db_size: (searchable_count(&dense), dense.feature_count()),
            cells,
        });
    }
    Ok(rows)
}

/// The report as Markdown: a headline table for the issue's goals, then every cell.
pub fn report(rows: &[Row], config: &EvalConfig, command: &str) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let pct = |c: &Cell, h: usize| format!("{:.3}", c.rate(h));
    let _ = writeln!(out, "# Retrieval quality\n");
    let _ = writeln!(
        out,
        "Measured by `kamae-builder eval` (protocol in `builder/src/eval.rs`): {} query poses per setting, seed {}; every {}th trial held out for the held-out setting.\n",
        config.queries, config.seed, config.held_out_every
    );
    let _ = writeln!(out, "Command:\n\n```sh\n{command}\n```\n");
    // The columns both tables share: Hit@k in 3D and 2D, oracle, ceiling, time.
    let rates = |cell: &Cell| {
        format!(
            "{} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0}",
            pct(cell, cell.hits_3d[0]),
            pct(cell, cell.hits_3d[1]),
            pct(cell, cell.hits_3d[2]),
            pct(cell, cell.hits_2d[0]),
            pct(cell, cell.hits_2d[1]),
            pct(cell, cell.hits_2d[2]),
            pct(cell, cell.oracle),
            pct(cell, cell.oracle_2d),
            pct(cell, cell.ceiling_2d),
            cell.micros_per_query()
        )
    };
    let _ = writeln!(out, "## Headline: 5% jitter\n");
    let _ = writeln!(
        out,
        "| method | setting | joints | 3D Hit@1 | 3D Hit@10 | 3D Hit@20 | 2D Hit@1 | 2D Hit@10 | 2D Hit@20 | 3D oracle | 2D oracle | 2D ceiling | us/query |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        for ((jitter, joints), cell) in &row.cells {
            if (*jitter - 0.05).abs() > 1e-6 || !(*joints == 10 || *joints == 6) {
                continue;
            }
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} |",
                row.method,
                row.setting,
                joints,
                rates(cell)
            );
        }
    }
    let _ = writeln!(out, "\n## Every cell\n");
    let _ = writeln!(
        out,
        "| method | setting | poses / features | jitter | joints | 3D @1 | 3D @10 | 3D @20 | 2D @1 | 2D @10 | 2D @20 | 3D oracle | 2D oracle | 2D ceiling | us/query |"
    );
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for row in rows {
        for ((jitter, joints), cell) in &row.cells {
            let _ = writeln!(
                out,
                "| {} | {} | {} / {} | {:.0}% | {} | {} |",
                row.method,
                row.setting,
                row.db_size.0,
                row.db_size.1,
                jitter * 100.0,
                joints,
                rates(cell)
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use kamae_core::synthetic::random_database;

    #[test]
    fn an_undisturbed_full_sketch_of_a_stored_pose_is_a_3d_and_2d_hit() {
        let db = random_database(300, 4);
        let pose = db
            .pose(42)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        let mut rng = SplitMix64::new(1);
        let view = View {
            azimuth_deg: 33.0,
            elevation_deg: 12.0,
            roll_deg: 4.0,
        };
        let sketch = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.0,
                placed: 10,
            },
            &mut rng,
        );
        let method = Method {
            name: "rerank".into(),
            tolerance: 0.0,
            rerank: Some(RerankOptions {
                screened: 300,
                candidates: 300,
                ..RerankOptions::default()
            }),
        };
        let ranked = retrieve(&db, &sketch, &method, 10);
        let found = ranked.iter().any(|&(id, view)| {
            let joints = db
                .pose(id)
                .map(|p| *p.joints)
                .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
            error_3d(&joints, &pose) < HIT_THRESHOLD
                && error_2d(&joints, &view, &sketch) < HIT_THRESHOLD
        });
        assert!(found, "{ranked:?}");
        assert!(oracle_hit(&db, &pose));
    }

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
    fn sketches_are_scaled_to_the_torso_and_partial_input_keeps_the_first_joints() {
        let db = random_database(3, 2);
        let pose = db
            .pose(1)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        let mut rng = SplitMix64::new(9);
        let view = View::new(0.0, 0.0);
        // Front view without jitter: 2D bone lengths are the 3D ones scaled, times the change.
        let sketch = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.0,
                placed: 10,
            },
            &mut rng,
        );
        let s: [Vec2; JOINT_COUNT] = std::array::from_fn(|j| sketch[j].unwrap_or_default());
        assert_eq!(
            s[Joint::Neck.index()]
                .distance(s[Joint::Pelvis.index()])
                .round(),
            SKETCH_TORSO_PX
        );
        let partial = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.05,
                placed: 6,
            },
            &mut rng,
        );
        assert_eq!(partial.iter().flatten().count(), 6);
        assert!(partial[Joint::LeftKnee.index()].is_none());
    }

    #[test]
    fn report_rows_have_as_many_columns_as_their_headers() {
        let cell = Cell {
            queries: 4,
            hits_3d: [1, 2, 3],
            hits_2d: [2, 3, 4],
            oracle: 4,
            oracle_2d: 2,
            ceiling_2d: 3,
            total_micros: 400.0,
        };
        let cells = vec![((0.05, 10), cell.clone()), ((0.0, 4), cell)];
        let rows = [Row {
            method: "m".into(),
            setting: "in-database",
            db_size: (10, 240),
            cells,
        }];
        let config = EvalConfig {
            inputs: vec![],
            queries: 4,
            seed: 1,
            held_out_every: 10,
            dense_views: false,
        };
        let text = report(&rows, &config, "kamae-builder eval x");
        let mut header_columns = 0;
        let mut checked = 0;
        for line in text.lines().filter(|l| l.starts_with('|')) {
            let columns = line.matches('|').count();
            if line.starts_with("| method") {
                header_columns = columns;
            } else {
                assert_eq!(columns, header_columns, "{line}");
                checked += 1;
            }
        }
        // Two separator lines, one headline row (5% jitter, 10 joints) and two full rows.
        assert_eq!(checked, 5);
        assert!(text.contains("| m | in-database | 10 | 0.250 | 0.500 | 0.750 | 0.500 | 0.750 | 1.000 | 1.000 | 0.500 | 0.750 | 100 |"), "{text}");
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
