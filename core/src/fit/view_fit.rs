//! The view fit: the scaled orthographic camera (direction, roll, scale, shift) that best lays
//! one pose's joints over the sketch.
//!
//! The direction comes from a short pattern search over azimuth and elevation, started from the
//! better of the bit search's stored view and the direction of the best affine camera; for each
//! direction the roll, scale and shift are the closed-form similarity fit
//! ([`fit_similarity`]), whose residual [`Moments`] turns into a few dot products.

use crate::align::{Similarity, fit_similarity};
use crate::joints::JOINT_COUNT;
use crate::query::{Sketch, sketch_scale};
use crate::view::View;
use glam::{Vec2, Vec3};

/// The steepest camera the fit considers, degrees above or below level: at ±90 the azimuth
/// and the roll turn the picture the same way, and the pattern search would wander between
/// them. The start is clamped to it too (the bit search's views lie well inside it).
pub const MAX_ELEVATION_DEG: f32 = 89.5;

/// The affine start is tried only when the placed joints' second moments `C` have `|det C|`
/// above this times `(trace C)³`: its `f32` inverse must be well conditioned, and the bit
/// search's stored view is always there to start from instead. Looser joints than this
/// (nearly coplanar) would give a start in a direction the sketch does not determine.
const AFFINE_START_MIN_RELATIVE_DETERMINANT: f32 = 1e-6;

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

/// The placed joints, normalised: `sketch = (placed - origin) / scale`, so that the fit works at
/// unit scale whatever the sketch's units (pixels, or 1e30 from a hostile script).
pub(super) struct Placed {
    pub(super) joints: [usize; JOINT_COUNT],
    pub(super) sketch: [Vec2; JOINT_COUNT],
    pub(super) count: usize,
    pub(super) origin: Vec2,
    pub(super) scale: f32,
}

/// The placed joints of a sketch, normalised; `None` for fewer than two finite joints.
pub(super) fn placed_of(sketch: &Sketch) -> Option<Placed> {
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

/// The sums over the placed joints that make any camera direction's residual a handful of
/// operations instead of a projection of every joint.
///
/// With the 3D joints `x_k` and the sketch points `s_k` both centred, a camera with screen axes
/// `u`, `v` projects `x_k` to `a_k = (u·x_k, v·x_k)`, and the best similarity (rotation, scale,
/// shift) from the `a_k` to the `s_k` leaves the residual
/// `Σ|s_k|² − (re² + im²) / norm`, with `re = Σ a_k·s_k = u·b_x + v·b_y`,
/// `im = Σ a_k × s_k = u·b_y − v·b_x` and `norm = Σ|a_k|² = uᵀCu + vᵀCv`, where
/// `b_x = Σ x_k s_kx`, `b_y = Σ x_k s_ky` and `C = Σ x_k x_kᵀ` depend on the pose and the sketch
/// only. So a candidate costs one pass over its joints, and each direction the pattern search
/// tries costs two `sin_cos` and a few dot products.
pub(super) struct Moments {
    /// `Σ x_k x_kᵀ` (symmetric).
    pub(super) xx: glam::Mat3,
    /// `Σ x_k s_kx`.
    pub(super) bx: Vec3,
    /// `Σ x_k s_ky`.
    pub(super) by: Vec3,
    /// `Σ |s_k|²`.
    pub(super) ss: f32,
}

impl Moments {
    /// The sums for one pose; the sketch comes centred once per query.
    pub(super) fn of(joints: &[Vec3; JOINT_COUNT], centred: &CentredSketch) -> Moments {
        let n = centred.count;
        let cx = (0..n).map(|k| joints[centred.joints[k]]).sum::<Vec3>() / n as f32;
        let mut m = Moments {
            xx: glam::Mat3::ZERO,
            bx: Vec3::ZERO,
            by: Vec3::ZERO,
            ss: centred.ss,
        };
        for k in 0..n {
            let x = joints[centred.joints[k]] - cx;
            let s = centred.sketch[k];
            m.xx += glam::Mat3::from_cols(x * x.x, x * x.y, x * x.z);
            m.bx += x * s.x;
            m.by += x * s.y;
        }
        m
    }

    /// The residual (sum of squared distances, at least 0) of the best similarity fit through
    /// a camera with screen axes `u`, `v`; `None` when the projection collapses to a point.
    #[inline]
    fn residual(&self, u: Vec3, v: Vec3) -> Option<f32> {
        let re = u.dot(self.bx) + v.dot(self.by);
        let im = u.dot(self.by) - v.dot(self.bx);
        let norm = u.dot(self.xx * u) + v.dot(self.xx * v);
        similarity_residual(self.ss, re, im, norm)
    }

    /// [`Moments::residual`] of the unrolled camera at a direction.
    #[inline]
    fn residual_at(&self, azimuth_deg: f32, elevation_deg: f32) -> Option<f32> {
        let (u, v) = screen_axes(azimuth_deg, elevation_deg);
        self.residual(u, v)
    }
}

/// What the best similarity fit leaves of a centred sketch (`ss` = `Σ|s|²`) given the sums of
/// [`Moments`]: `ss − (re² + im²) / norm`, at least 0; `None` when the projection collapses
/// to a point (`norm` not clearly positive) or the result is not finite.
#[inline]
fn similarity_residual(ss: f32, re: f32, im: f32, norm: f32) -> Option<f32> {
    // Written so that NaN also fails the test.
    if norm.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let residual = (ss - (re * re + im * im) / norm).max(0.0);
    residual.is_finite().then_some(residual)
}

/// The placed joints with the sketch centred, for the screening's residual at one known camera:
/// with `Σ s_k = 0`, the similarity fit's sums need no centring of the projected points
/// (`re = Σ a_k·s_k`, `im = Σ a_k × s_k`, `norm = Σ|a_k|² − |Σ a_k|²/n`), so one pass over the
/// joints gives the residual (see [`Moments`] for the formula).
pub(super) struct CentredSketch {
    pub(super) joints: [usize; JOINT_COUNT],
    pub(super) sketch: [Vec2; JOINT_COUNT],
    pub(super) count: usize,
    pub(super) ss: f32,
}

impl CentredSketch {
    /// The centred sketch of the placed joints.
    pub(super) fn of(placed: &Placed) -> CentredSketch {
        let n = placed.count;
        let mean = placed.sketch[..n].iter().copied().sum::<Vec2>() / n as f32;
        let mut centred = CentredSketch {
            joints: placed.joints,
            sketch: [Vec2::ZERO; JOINT_COUNT],
            count: n,
            ss: 0.0,
        };
        for k in 0..n {
            centred.sketch[k] = placed.sketch[k] - mean;
            centred.ss += centred.sketch[k].length_squared();
        }
        centred
    }

    /// The residual of the best similarity fit of `joints` seen through screen axes `u`, `v`.
    #[inline]
    pub(super) fn residual(&self, joints: &[Vec3; JOINT_COUNT], u: Vec3, v: Vec3) -> Option<f32> {
        let (mut sum, mut aa, mut re, mut im) = (Vec2::ZERO, 0.0f32, 0.0f32, 0.0f32);
        for k in 0..self.count {
            let x = joints[self.joints[k]];
            let a = Vec2::new(x.dot(u), x.dot(v));
            let s = self.sketch[k];
            sum += a;
            aa += a.length_squared();
            re += a.dot(s);
            im += a.perp_dot(s);
        }
        let norm = aa - sum.length_squared() / self.count as f32;
        similarity_residual(self.ss, re, im, norm)
    }
}

/// A camera direction with its sines and cosines, for the pattern search.
#[derive(Clone, Copy)]
struct Direction {
    azimuth_deg: f32,
    elevation_deg: f32,
    sin_az: f32,
    cos_az: f32,
    sin_el: f32,
    cos_el: f32,
}

impl Direction {
    fn new(azimuth_deg: f32, elevation_deg: f32) -> Direction {
        let (sin_az, cos_az) = azimuth_deg.to_radians().sin_cos();
        let (sin_el, cos_el) = elevation_deg.to_radians().sin_cos();
        Direction {
            azimuth_deg,
            elevation_deg,
            sin_az,
            cos_az,
            sin_el,
            cos_el,
        }
    }

    /// This direction moved by `daz_deg` in azimuth or `del_deg` in elevation (one of them 0,
    /// the other ± the step whose sine and cosine `turn` is). The elevation is clamped to
    /// ±[`MAX_ELEVATION_DEG`]; a clamped move is computed afresh.
    #[inline]
    fn moved(self, daz_deg: f32, del_deg: f32, (sin_t, cos_t): (f32, f32)) -> Direction {
        let sign = |d: f32| if d < 0.0 { -sin_t } else { sin_t };
        if daz_deg != 0.0 {
            let s = sign(daz_deg);
            return Direction {
                azimuth_deg: self.azimuth_deg + daz_deg,
                sin_az: self.sin_az * cos_t + self.cos_az * s,
                cos_az: self.cos_az * cos_t - self.sin_az * s,
                ..self
            };
        }
        let elevation_deg = self.elevation_deg + del_deg;
        if !(-MAX_ELEVATION_DEG..=MAX_ELEVATION_DEG).contains(&elevation_deg) {
            return Direction::new(
                self.azimuth_deg,
                elevation_deg.clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
            );
        }
        let s = sign(del_deg);
        Direction {
            elevation_deg,
            sin_el: self.sin_el * cos_t + self.cos_el * s,
            cos_el: self.cos_el * cos_t - self.sin_el * s,
            ..self
        }
    }

    /// Screen x (right), as [`screen_axes`] gives it.
    #[inline]
    fn screen_x(&self) -> Vec3 {
        Vec3::new(self.cos_az, 0.0, -self.sin_az)
    }

    /// Screen y (down), as [`screen_axes`] gives it: −(right × −toward camera).
    #[inline]
    fn screen_y(&self) -> Vec3 {
        Vec3::new(
            self.sin_el * self.sin_az,
            -self.cos_el,
            self.sin_el * self.cos_az,
        )
    }
}

/// The screen axes (x right, y down) of the camera at a direction with no roll: what
/// [`View::camera`] gives, without the roll's `sin_cos`.
#[inline]
pub(super) fn screen_axes(azimuth_deg: f32, elevation_deg: f32) -> (Vec3, Vec3) {
    let direction = Direction::new(azimuth_deg, elevation_deg);
    (direction.screen_x(), direction.screen_y())
}

/// Fits the camera for one pose's joints (metres, facing +z), starting from `start`.
/// `None` when fewer than two joints are placed or the sketch is degenerate.
pub fn fit_view(joints: &[Vec3; JOINT_COUNT], sketch: &Sketch, start: View) -> Option<ViewFit> {
    let placed = placed_of(sketch)?;
    fit_placed(joints, &placed, &CentredSketch::of(&placed), start)
}

/// The camera direction of the best affine camera (`sketch ≈ A · joint + t`, solved by linear
/// least squares), made orthonormal: a near-closed-form start for the search. `None` when the
/// placed joints are too few or nearly coplanar for the affine solve.
fn affine_start(moments: &Moments, placed: &Placed) -> Option<(f32, f32)> {
    if placed.count < 4 {
        return None;
    }
    let (xx, bx, by) = (moments.xx, moments.bx, moments.by);
    let det = xx.determinant();
    let scale = xx.x_axis.x + xx.y_axis.y + xx.z_axis.z;
    // Written so that NaN also fails the test.
    if det
        .abs()
        .partial_cmp(&(AFFINE_START_MIN_RELATIVE_DETERMINANT * scale * scale * scale))
        != Some(std::cmp::Ordering::Greater)
    {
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

/// [`fit_view`] of placed joints already normalised and centred.
pub(super) fn fit_placed(
    joints: &[Vec3; JOINT_COUNT],
    placed: &Placed,
    centred: &CentredSketch,
    start: View,
) -> Option<ViewFit> {
    let moments = Moments::of(joints, centred);
    // Start from the better of the bit search's view and the affine camera's direction.
    let mut best = (
        start.azimuth_deg,
        start
            .elevation_deg
            .clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
    );
    let mut best_value = moments.residual_at(best.0, best.1)?;
    if let Some(affine) = affine_start(&moments, placed)
        && let Some(v) = moments.residual_at(
            affine.0,
            affine.1.clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
        )
        && v < best_value
    {
        best = (
            affine.0,
            affine.1.clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
        );
        best_value = v;
    }
    // Pattern search: try the four neighbours, move to the best, halve the step when none helps;
    // from 2 degrees down to 0.5 (both start directions are usually within a few degrees, and a
    // larger start or a finer end changed no hit of the evaluation).
    // Neighbours' sines and cosines come from the current ones by the angle-addition formulas
    // (one `sin_cos` per step size rather than two per neighbour).
    let mut at = Direction::new(best.0, best.1);
    let mut step = 2.0f32;
    while step > 0.4 {
        let turn = step.to_radians().sin_cos();
        let mut moved = false;
        for (daz, del) in [(1.0f32, 0.0f32), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            let candidate = at.moved(daz * step, del * step, turn);
            if let Some(v) = moments.residual(candidate.screen_x(), candidate.screen_y())
                && v < best_value
            {
                at = candidate;
                best_value = v;
                moved = true;
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    let best = (at.azimuth_deg, at.elevation_deg);
    // The roll is the rotation of the best similarity at the found direction.
    let unrolled = View::new(best.0, best.1).camera();
    let mut pairs = [(Vec2::ZERO, Vec2::ZERO); JOINT_COUNT];
    for k in 0..placed.count {
        pairs[k] = (unrolled.project(joints[placed.joints[k]]), placed.sketch[k]);
    }
    let similarity = fit_similarity(&pairs[..placed.count])?;
    let roll_deg = similarity.rotation().to_degrees();
    let view = View {
        azimuth_deg: best.0.rem_euclid(360.0),
        elevation_deg: best.1,
        roll_deg,
    };
    // Express the overlay for the rolled view: projection with roll, then scale and shift only.
    let camera = view.camera();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::test_sketch::traced_in_pixels;
    use crate::synthetic::random_database;

    #[test]
    fn recovers_an_off_grid_view_with_roll() {
        let db = random_database(5, 3);
        let truth = View {
            azimuth_deg: 67.0,
            elevation_deg: 17.0,
            roll_deg: 8.0,
        };
        let sketch = traced_in_pixels(&db, 2, &truth);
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
    fn the_moments_give_the_residual_of_the_explicit_fit() {
        let db = random_database(20, 4);
        let mut rng = crate::synthetic::SplitMix64::new(11);
        for pose in 0..20u32 {
            let joints = *db
                .pose(pose)
                .map(|p| p.joints)
                .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-40.0, 40.0));
            let mut sketch = traced_in_pixels(&db, (pose + 1) % 20, &drawn);
            // Some joints left out, so the sums run over a subset.
            sketch[(pose as usize) % JOINT_COUNT] = None;
            let placed = placed_of(&sketch).unwrap();
            let moments = Moments::of(&joints, &CentredSketch::of(&placed));
            for _ in 0..10 {
                let (az, el) = (rng.range(-180.0, 540.0), rng.range(-89.0, 89.0));
                let camera = View::new(az, el).camera();
                let (u, v) = screen_axes(az, el);
                assert!(
                    (u - camera.screen_x).length() < 1e-5 && (v - camera.screen_y).length() < 1e-5
                );
                let pairs: Vec<(Vec2, Vec2)> = (0..placed.count)
                    .map(|k| (camera.project(joints[placed.joints[k]]), placed.sketch[k]))
                    .collect();
                let fit = fit_similarity(&pairs).unwrap();
                let explicit: f32 = pairs
                    .iter()
                    .map(|&(a, b)| fit.apply(a).distance_squared(b))
                    .sum();
                let fast = moments.residual(u, v).unwrap();
                assert!(
                    (fast - explicit).abs() < 1e-4 * (1.0 + explicit),
                    "{fast} vs {explicit}"
                );
                let screened = CentredSketch::of(&placed).residual(&joints, u, v).unwrap();
                assert!(
                    (screened - explicit).abs() < 1e-4 * (1.0 + explicit),
                    "{screened} vs {explicit}"
                );
            }
        }
    }
}
