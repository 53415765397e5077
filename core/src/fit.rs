//! A continuous fit of the view: re-ranking bit-score candidates by how well they really match
//! the sketch.
//!
//! The bit search compares against a fixed set of views, and a sketch drawn from any other
//! camera rarely matches one exactly. For each candidate, this module finds the scaled
//! orthographic camera that best explains the placed joints: the camera direction (azimuth,
//! elevation) by a short pattern search, and for each direction the in-plane rotation (roll),
//! scale and translation in closed form ([`fit_similarity`]). The residual, as the mean distance
//! between sketch and fitted joints in units of the sketch's scale, ranks the candidates; the
//! fitted view is where the app opens the 3D figure.

use crate::align::{Similarity, fit_similarity};
use crate::db::Database;
use crate::joints::JOINT_COUNT;
use crate::query::{Sketch, sketch_scale};
use crate::search::Hit;
use crate::view::View;
use glam::{Vec2, Vec3};

/// A fitted view of one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewFit {
    /// The fitted camera, with roll.
    pub view: View,
    /// Mean distance between the sketch's placed joints and the fitted projection, divided by
    /// the sketch's scale (torso length, or bounding-box diagonal).
    pub error: f32,
    /// Maps the fitted view's projection (as [`View::project`] gives it) onto the sketch.
    pub overlay: Similarity,
}

/// Settings of the re-ranking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RerankOptions {
    /// How many bit-score candidates to screen with a quick fit at their own best view (the
    /// roll, scale and shift of that view in closed form, no search over directions).
    pub screened: usize,
    /// How many of the best screened candidates get the full fit.
    pub candidates: usize,
    /// Results to return.
    pub k: usize,
    /// Two results closer than this (mean 3D joint distance in torso lengths, after turning
    /// about the vertical and scaling) collapse into the better one; 0 keeps all.
    pub min_pose_distance: f32,
    /// Results from the same trial within this many frames collapse into the better one.
    pub min_frame_gap: u32,
}

impl Default for RerankOptions {
    fn default() -> Self {
        RerankOptions {
            screened: 2000,
            candidates: 100,
            k: 20,
            min_pose_distance: 0.1,
            min_frame_gap: 30,
        }
    }
}

/// One re-ranked result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FittedHit {
    /// The bit-search hit it came from.
    pub hit: Hit,
    /// Its fitted view.
    pub fit: ViewFit,
}

/// The placed joints, normalised: `sketch = (placed - origin) / scale`, so that the fit works at
/// unit scale whatever the sketch's units (pixels, or 1e30 from a hostile script).
struct Placed {
    joints: [usize; JOINT_COUNT],
    sketch: [Vec2; JOINT_COUNT],
    count: usize,
    origin: Vec2,
    scale: f32,
}

fn placed_of(sketch: &Sketch) -> Option<Placed> {
    let scale = sketch_scale(sketch)?;
    let origin = sketch.iter().flatten().find(|p| p.is_finite()).copied()?;
    let mut placed = Placed {
        joints: [0; JOINT_COUNT],
        sketch: [Vec2::ZERO; JOINT_COUNT],
        count: 0,
        origin,
        scale,
    };
    for (j, s) in sketch.iter().enumerate() {
        if let Some(p) = s.filter(|p| p.is_finite()) {
            placed.joints[placed.count] = j;
            placed.sketch[placed.count] = (p - origin) / scale;
            placed.count += 1;
        }
    }
    (placed.count >= 2 && placed.sketch[..placed.count].iter().all(|p| p.is_finite()))
        .then_some(placed)
}

/// Residual (sum of squared distances) and fit of one camera direction.
fn evaluate(
    joints: &[Vec3; JOINT_COUNT],
    placed: &Placed,
    azimuth_deg: f32,
    elevation_deg: f32,
) -> Option<(f32, Similarity)> {
    let camera = View::new(azimuth_deg, elevation_deg).camera();
    let mut pairs = [(Vec2::ZERO, Vec2::ZERO); JOINT_COUNT];
    for k in 0..placed.count {
        pairs[k] = (camera.project(joints[placed.joints[k]]), placed.sketch[k]);
    }
    let pairs = &pairs[..placed.count];
    let fit = fit_similarity(pairs)?;
    let residual = pairs
        .iter()
        .map(|&(a, b)| fit.apply(a).distance_squared(b))
        .sum::<f32>();
    residual.is_finite().then_some((residual, fit))
}

/// Fits the camera for one pose's joints (metres, facing +z), starting from `start`.
/// `None` when fewer than two joints are placed or the sketch is degenerate.
pub fn fit_view(joints: &[Vec3; JOINT_COUNT], sketch: &Sketch, start: View) -> Option<ViewFit> {
    let placed = placed_of(sketch)?;
    fit_placed(joints, &placed, start)
}

/// The camera direction of the best affine camera (`sketch ≈ A · joint + t`, solved by linear
/// least squares), made orthonormal: a near-closed-form start for the search. `None` when the
/// placed joints are too few or nearly coplanar for the affine solve.
fn affine_start(joints: &[Vec3; JOINT_COUNT], placed: &Placed) -> Option<(f32, f32)> {
    use glam::Mat3;
    let n = placed.count;
    if n < 4 {
        return None;
    }
    let cx = (0..n).map(|k| joints[placed.joints[k]]).sum::<Vec3>() / n as f32;
    let cs = placed.sketch[..n].iter().copied().sum::<Vec2>() / n as f32;
    let (mut xx, mut bx, mut by) = (Mat3::ZERO, Vec3::ZERO, Vec3::ZERO);
    for k in 0..n {
        let x = joints[placed.joints[k]] - cx;
        let s = placed.sketch[k] - cs;
        xx += Mat3::from_cols(x * x.x, x * x.y, x * x.z);
        bx += x * s.x;
        by += x * s.y;
    }
    let det = xx.determinant();
    let scale = xx.x_axis.x + xx.y_axis.y + xx.z_axis.z;
    // Written so that NaN also fails the test.
    if det.abs().partial_cmp(&(1e-6 * scale * scale * scale)) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let inverse = xx.inverse();
    // Rows of A: a = (X Xᵀ)⁻¹ X sᵀ (X Xᵀ is symmetric).
    let (a1, a2) = (inverse * bx, inverse * by);
    // Nearest orthonormal pair: P = G^(-1/2) A with G = A Aᵀ, in closed form for 2×2.
    let (g11, g12, g22) = (a1.dot(a1), a1.dot(a2), a2.dot(a2));
    let root_det = (g11 * g22 - g12 * g12).max(0.0).sqrt();
    let t = (g11 + g22 + 2.0 * root_det).sqrt();
    if t.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // sqrt(G) = (G + √det·I) / t; its inverse by the 2×2 formula.
    let (s11, s12, s22) = ((g11 + root_det) / t, g12 / t, (g22 + root_det) / t);
    let sdet = s11 * s22 - s12 * s12;
    if sdet.abs().partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let (i11, i12, i22) = (s22 / sdet, -s12 / sdet, s11 / sdet);
    let screen_x = a1 * i11 + a2 * i12;
    let screen_y = a1 * i12 + a2 * i22;
    let toward = screen_y.cross(screen_x).normalize_or_zero();
    if toward == Vec3::ZERO {
        return None;
    }
    let elevation = toward.y.clamp(-1.0, 1.0).asin().to_degrees();
    let azimuth = toward.x.atan2(toward.z).to_degrees();
    (azimuth.is_finite() && elevation.is_finite()).then_some((azimuth, elevation))
}

fn fit_placed(joints: &[Vec3; JOINT_COUNT], placed: &Placed, start: View) -> Option<ViewFit> {
    // Start from the better of the bit search's view and the affine camera's direction.
    let mut best = (start.azimuth_deg, start.elevation_deg.clamp(-89.0, 89.0));
    let mut best_value = evaluate(joints, placed, best.0, best.1)?;
    if let Some(affine) = affine_start(joints, placed)
        && let Some(v) = evaluate(joints, placed, affine.0, affine.1.clamp(-89.5, 89.5))
        && v.0 < best_value.0
    {
        best = (affine.0, affine.1.clamp(-89.5, 89.5));
        best_value = v;
    }
    // Pattern search: try the four neighbours, move to the best, halve the step when none helps.
    let mut step = 8.0f32;
    while step > 0.25 {
        let mut moved = false;
        for (daz, del) in [(step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)] {
            let candidate = (best.0 + daz, (best.1 + del).clamp(-89.5, 89.5));
            if let Some(v) = evaluate(joints, placed, candidate.0, candidate.1)
                && v.0 < best_value.0
            {
                best = candidate;
                best_value = v;
                moved = true;
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    let (_, similarity) = best_value;
    let roll_deg = similarity.rotation().to_degrees();
    let view = View {
        azimuth_deg: best.0.rem_euclid(360.0),
        elevation_deg: best.1,
        roll_deg,
    };
    // Express the overlay for the rolled view: projection with roll, then scale and shift only.
    let camera = view.camera();
    let mut pairs = [(Vec2::ZERO, Vec2::ZERO); JOINT_COUNT];
    for k in 0..placed.count {
        pairs[k] = (camera.project(joints[placed.joints[k]]), placed.sketch[k]);
    }
    let unit = fit_similarity(&pairs[..placed.count]).unwrap_or(similarity);
    // Already in units of the sketch's scale.
    let error = pairs[..placed.count]
        .iter()
        .map(|&(a, b)| unit.apply(a).distance(b))
        .sum::<f32>()
        / placed.count as f32;
    // Back to the sketch's own coordinates.
    let overlay = Similarity {
        c: unit.c * placed.scale,
        s: unit.s * placed.scale,
        t: unit.t * placed.scale + placed.origin,
    };
    Some(ViewFit {
        view,
        error,
        overlay,
    })
}

/// Distance between two normalised poses for the diversity rule: mean joint distance after the
/// best turn about the vertical axis, in units of the first pose's torso.
pub fn pose_distance(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> f32 {
    let torso = a[crate::Joint::Neck.index()].length().max(1e-3);
    // Optimal yaw in closed form over the xz plane (both poses have the pelvis at the origin).
    let (mut re, mut im) = (0.0f32, 0.0f32);
    for (p, q) in a.iter().zip(b) {
        re += p.x * q.x + p.z * q.z;
        im += p.z * q.x - p.x * q.z;
    }
    let yaw = im.atan2(re);
    let turn = glam::Mat3::from_rotation_y(yaw);
    a.iter()
        .zip(b)
        .map(|(p, q)| (turn * *p).distance(*q))
        .sum::<f32>()
        / JOINT_COUNT as f32
        / torso
}

/// Re-ranks bit-search hits by fitted view error, best first, keeping results diverse.
pub fn rerank(
    db: &Database,
    sketch: &Sketch,
    hits: &[Hit],
    options: &RerankOptions,
) -> Vec<FittedHit> {
    let Some(placed) = placed_of(sketch) else {
        return Vec::new();
    };
    let view_of = |hit: &Hit| {
        db.views()
            .views
            .get(hit.view as usize)
            .copied()
            .unwrap_or_default()
    };
    // Screening: the bit score ranks poorly when the sketch's camera lies between the stored
    // views, so a larger pool is ordered by a quick fit at each candidate's own best view.
    let mut pool: Vec<(f32, Hit)> = hits
        .iter()
        .take(options.screened.max(options.candidates))
        .filter_map(|&hit| {
            let pose = db.pose(hit.pose)?;
            let view = view_of(&hit);
            let (residual, _) =
                evaluate(pose.joints, &placed, view.azimuth_deg, view.elevation_deg)?;
            Some((residual, hit))
        })
        .collect();
    if pool.len() > options.candidates {
        pool.select_nth_unstable_by(options.candidates, |a, b| a.0.total_cmp(&b.0));
        pool.truncate(options.candidates);
    }
    pool.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.feature.cmp(&b.1.feature)));
    let mut fitted: Vec<FittedHit> = pool
        .iter()
        .filter_map(|&(_, hit)| {
            let pose = db.pose(hit.pose)?;
            let fit = fit_placed(pose.joints, &placed, view_of(&hit))?;
            Some(FittedHit { hit, fit })
        })
        .collect();
    // Stable: equal errors keep the bit ranking's order.
    fitted.sort_by(|a, b| a.fit.error.total_cmp(&b.fit.error));
    let mut kept: Vec<FittedHit> = Vec::with_capacity(options.k);
    for candidate in fitted {
        if kept.len() >= options.k {
            break;
        }
        let Some(pose) = db.pose(candidate.hit.pose) else {
            continue;
        };
        let near = kept.iter().any(|k| {
            let Some(other) = db.pose(k.hit.pose) else {
                return false;
            };
            let same_moment = std::ptr::eq(other.trial, pose.trial)
                && other.frame.abs_diff(pose.frame) < options.min_frame_gap;
            same_moment
                || (options.min_pose_distance > 0.0
                    && pose_distance(other.joints, pose.joints) < options.min_pose_distance)
        });
        if !near {
            kept.push(candidate);
        }
    }
    kept
}

/// The product's retrieval: the bit search for the screening pool (with the score histogram
/// when `histogram` is set, for the app's plot), then [`rerank`]. Returns the search result (its
/// `hits` are the bit-ranked pool) and the re-ranked results.
pub fn search_and_rerank(
    db: &Database,
    sketch: &Sketch,
    query_options: &crate::QueryOptions,
    options: &RerankOptions,
    histogram: bool,
) -> (crate::SearchResult, Vec<FittedHit>) {
    let search = crate::SearchOptions {
        k: options.screened.max(options.candidates).max(options.k),
        histogram,
        ..crate::SearchOptions::default()
    };
    let result = db.search_sketch(sketch, query_options, &search);
    let ranked = rerank(db, sketch, &result.hits, options);
    (result, ranked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_database;

    fn traced(db: &Database, pose: u32, view: &View) -> Sketch {
        let camera = view.camera();
        let joints = db
            .pose(pose)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        std::array::from_fn(|j| Some(camera.project(joints[j]) * 240.0 + Vec2::new(400.0, 300.0)))
    }

    #[test]
    fn recovers_an_off_grid_view_with_roll() {
        let db = random_database(5, 3);
        let truth = View {
            azimuth_deg: 67.0,
            elevation_deg: 17.0,
            roll_deg: 8.0,
        };
        let sketch = traced(&db, 2, &truth);
        let joints = *db
            .pose(2)
            .map(|p| p.joints)
            .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
        let fit = fit_view(&joints, &sketch, View::new(45.0, 0.0)).unwrap();
        assert!(fit.error < 0.01, "{fit:?}");
        // The fitted projection reproduces the sketch, whichever of the equivalent cameras won.
        let camera = fit.view.camera();
        for j in 0..JOINT_COUNT {
            let p = fit.overlay.apply(camera.project(joints[j]));
            assert!((p - sketch[j].unwrap_or_default()).length() < 3.0);
        }
    }

    #[test]
    fn the_traced_pose_ranks_first_after_reranking() {
        let db = random_database(400, 8);
        let truth = View {
            azimuth_deg: 100.0,
            elevation_deg: -12.0,
            roll_deg: -5.0,
        };
        let sketch = traced(&db, 123, &truth);
        let query = crate::Query::from_sketch(&sketch, &crate::QueryOptions::default());
        // Every pose is a candidate, so the traced one must win on fit error alone.
        let result = db.search(
            &query,
            &crate::SearchOptions {
                k: 400,
                ..Default::default()
            },
        );
        let options = RerankOptions {
            screened: 400,
            candidates: 400,
            ..RerankOptions::default()
        };
        let ranked = rerank(&db, &sketch, &result.hits, &options);
        assert_eq!(ranked[0].hit.pose, 123);
        assert!(ranked[0].fit.error < 0.01);
        for pair in ranked.windows(2) {
            assert!(pair[0].fit.error <= pair[1].fit.error);
        }
    }

    #[test]
    fn pose_distance_ignores_facing() {
        let db = random_database(2, 1);
        let a = *db
            .pose(0)
            .map(|p| p.joints)
            .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
        let turned = a.map(|p| glam::Mat3::from_rotation_y(1.2) * p);
        assert!(pose_distance(&a, &turned) < 1e-4);
        let b = *db
            .pose(1)
            .map(|p| p.joints)
            .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
        assert!(pose_distance(&a, &b) > 0.05);
    }
}
