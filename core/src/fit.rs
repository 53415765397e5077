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
    /// How many bit-score candidates to fit.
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

struct Placed {
    joints: [usize; JOINT_COUNT],
    sketch: [Vec2; JOINT_COUNT],
    count: usize,
    scale: f32,
}

fn placed_of(sketch: &Sketch) -> Option<Placed> {
    let scale = sketch_scale(sketch)?;
    let mut placed = Placed {
        joints: [0; JOINT_COUNT],
        sketch: [Vec2::ZERO; JOINT_COUNT],
        count: 0,
        scale,
    };
    for (j, s) in sketch.iter().enumerate() {
        if let Some(p) = s.filter(|p| p.is_finite()) {
            placed.joints[placed.count] = j;
            placed.sketch[placed.count] = p;
            placed.count += 1;
        }
    }
    (placed.count >= 2).then_some(placed)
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

fn fit_placed(joints: &[Vec3; JOINT_COUNT], placed: &Placed, start: View) -> Option<ViewFit> {
    // Start from the better of the given view and a coarse ring of directions, so that a bit
    // match from the wrong side of the figure does not trap the search.
    let mut best = (start.azimuth_deg, start.elevation_deg.clamp(-89.0, 89.0));
    let mut best_value = evaluate(joints, placed, best.0, best.1)?;
    for el in [-30.0f32, 0.0, 30.0] {
        for k in 0..8 {
            let az = k as f32 * 45.0;
            if let Some(v) = evaluate(joints, placed, az, el)
                && v.0 < best_value.0
            {
                best = (az, el);
                best_value = v;
            }
        }
    }
    // Pattern search: try the four neighbours, move to the best, halve the step when none helps.
    let mut step = 16.0f32;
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
    let overlay = fit_similarity(&pairs[..placed.count]).unwrap_or(similarity);
    let error = pairs[..placed.count]
        .iter()
        .map(|&(a, b)| overlay.apply(a).distance(b))
        .sum::<f32>()
        / placed.count as f32
        / placed.scale;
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
    let mut fitted: Vec<FittedHit> = hits
        .iter()
        .take(options.candidates)
        .filter_map(|&hit| {
            let pose = db.pose(hit.pose)?;
            let start = db
                .views()
                .views
                .get(hit.view as usize)
                .copied()
                .unwrap_or_default();
            let fit = fit_placed(pose.joints, &placed, start)?;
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
        let result = db.search(
            &query,
            &crate::SearchOptions {
                k: 100,
                ..Default::default()
            },
        );
        let ranked = rerank(&db, &sketch, &result.hits, &RerankOptions::default());
        if result.hits.iter().any(|h| h.pose == 123) {
            assert_eq!(ranked[0].hit.pose, 123);
            assert!(ranked[0].fit.error < 0.01);
        }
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
