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
//!
//! The candidates come from two places. The bit search ranks poses by their best stored view,
//! so it misses a pose drawn from between the views; [`affine_pool`] ranks *every* pose by how
//! well any affine camera (a 2×3 projection, which includes every orthographic view) explains
//! the sketch, in closed form and with no view at all, using columns of joints laid out for
//! vector arithmetic ([`crate::columns::JointColumns`], the kernel in [`crate::kernels`]). The two
//! pools together find the drawn pose far more often than either (EVALUATION.md).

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
    /// Also match the sketch with its sides' labels swapped ([`crate::query::sides_swapped`])
    /// and merge both readings' results by fit error: for artists who do not mind (or are not
    /// sure) which side of the figure is which. Costs a second search and fit. Honoured by
    /// [`search_and_rerank`]; [`rerank`] fits the sketch as given.
    pub mirrored: bool,
    /// Poses to fit in full besides the bit search's: the best of all poses by the residual of
    /// the best affine camera (view-independent, in closed form; see [`affine_pool`]). 0 is
    /// off. Honoured by [`search_and_rerank`].
    pub affine: usize,
}

/// The product's configuration, chosen by `kamae-builder eval` (EVALUATION.md): the bit
/// search's best 50 poses screened and fitted, plus the 100 best of all poses by the affine
/// residual, then diversity; 20 results.
impl Default for RerankOptions {
    fn default() -> Self {
        RerankOptions {
            screened: 50,
            candidates: 50,
            k: 20,
            min_pose_distance: 0.1,
            min_frame_gap: 30,
            mirrored: false,
            affine: 100,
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
    /// Whether it matched the sketch with its sides swapped (see [`RerankOptions::mirrored`]):
    /// then the pose's left joints lie on the sketch's right ones, and its overlay is for
    /// [`crate::query::sides_swapped`] of the sketch.
    pub mirrored: bool,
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
struct Moments {
    /// `Σ x_k x_kᵀ` (symmetric).
    xx: glam::Mat3,
    /// `Σ x_k s_kx`.
    bx: Vec3,
    /// `Σ x_k s_ky`.
    by: Vec3,
    /// `Σ |s_k|²`.
    ss: f32,
}

impl Moments {
    /// The sums for one pose; the sketch comes centred once per query.
    fn of(joints: &[Vec3; JOINT_COUNT], centred: &CentredSketch) -> Moments {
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
struct CentredSketch {
    joints: [usize; JOINT_COUNT],
    sketch: [Vec2; JOINT_COUNT],
    count: usize,
    ss: f32,
}

impl CentredSketch {
    fn of(placed: &Placed) -> CentredSketch {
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
    fn residual(&self, joints: &[Vec3; JOINT_COUNT], u: Vec3, v: Vec3) -> Option<f32> {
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
    /// ±89.5 degrees; a clamped move is computed afresh.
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
        if !(-89.5..=89.5).contains(&elevation_deg) {
            return Direction::new(self.azimuth_deg, elevation_deg.clamp(-89.5, 89.5));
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
fn screen_axes(azimuth_deg: f32, elevation_deg: f32) -> (Vec3, Vec3) {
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

fn fit_placed(
    joints: &[Vec3; JOINT_COUNT],
    placed: &Placed,
    centred: &CentredSketch,
    start: View,
) -> Option<ViewFit> {
    let moments = Moments::of(joints, centred);
    // Start from the better of the bit search's view and the affine camera's direction.
    let mut best = (start.azimuth_deg, start.elevation_deg.clamp(-89.0, 89.0));
    let mut best_value = moments.residual_at(best.0, best.1)?;
    if let Some(affine) = affine_start(&moments, placed)
        && let Some(v) = moments.residual_at(affine.0, affine.1.clamp(-89.5, 89.5))
        && v < best_value
    {
        best = (affine.0, affine.1.clamp(-89.5, 89.5));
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

/// Distance between two normalised poses for the diversity rule: mean joint distance after the
/// best turn about the vertical axis, in units of the first pose's torso.
pub fn pose_distance(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> f32 {
    let (torso, turn) = facing_turn(a, b);
    a.iter()
        .zip(b)
        .map(|(p, q)| turn(*p).distance(*q))
        .sum::<f32>()
        / JOINT_COUNT as f32
        / torso
}

/// Whether [`pose_distance`]`(a, b) < bound`, stopping as soon as the sum is past the bound
/// (most pairs of poses are far apart, so most calls stop after a few joints).
fn pose_distance_below(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT], bound: f32) -> bool {
    let limit = bound * JOINT_COUNT as f32 * torso_of(a);
    // A turn about the vertical leaves heights alone, so the joints' height differences alone
    // bound the distance from below: most pairs are ruled out by them, before the turn.
    let heights: f32 = a.iter().zip(b).map(|(p, q)| (p.y - q.y).abs()).sum();
    if heights >= limit {
        return false;
    }
    let (_, turn) = facing_turn(a, b);
    let mut sum = 0.0;
    for (p, q) in a.iter().zip(b) {
        sum += turn(*p).distance(*q);
        if sum >= limit {
            return false;
        }
    }
    // NaN fails too.
    sum < limit
}

/// A normalised pose's torso length (the pelvis is at the origin), at least 1 mm.
fn torso_of(pose: &[Vec3; JOINT_COUNT]) -> f32 {
    pose[crate::Joint::Neck.index()].length().max(1e-3)
}

/// The first pose's torso length and the best turn about the vertical taking it onto the second
/// (both poses have the pelvis at the origin): in closed form over the xz plane, the turn's
/// cosine and sine being the normalised sums below.
fn facing_turn(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> (f32, impl Fn(Vec3) -> Vec3) {
    let torso = torso_of(a);
    let (mut re, mut im) = (0.0f32, 0.0f32);
    for (p, q) in a.iter().zip(b) {
        re += p.x * q.x + p.z * q.z;
        im += p.z * q.x - p.x * q.z;
    }
    let length = re.hypot(im);
    let (cos, sin) = if length > 0.0 {
        (re / length, im / length)
    } else {
        (1.0, 0.0)
    };
    // `Mat3::from_rotation_y` of the angle atan2(im, re).
    (torso, move |p: Vec3| {
        Vec3::new(p.x * cos + p.z * sin, p.y, p.z * cos - p.x * sin)
    })
}

/// Screened candidates per parallel task: a task costs a few microseconds to hand over, and
/// screening a candidate about 0.1 µs.
const PARALLEL_MIN_SCREENED: usize = 512;
/// Fitted candidates per parallel task (a full fit costs a few microseconds).
const PARALLEL_MIN_FITTED: usize = 16;
/// Affine-pool poses per parallel task when scoring their stored views (a few hundred
/// nanoseconds a pose).
const PARALLEL_MIN_SCORED: usize = 16;

/// Re-ranks bit-search hits by fitted view error, best first, keeping results diverse.
pub fn rerank(
    db: &Database,
    sketch: &Sketch,
    hits: &[Hit],
    options: &RerankOptions,
) -> Vec<FittedHit> {
    let fitted = fit_candidates(db, sketch, hits, &[], options, false);
    diversify(db, fitted, options)
}

pub use crate::columns::AFFINE_MIN_JOINTS;

/// The `n` poses (not among `exclude`) whose ten joints fit the sketch best through an affine
/// camera (`sketch ≈ A · joint + t`, any 2×3 `A`): the residual `Σ|s|² − Σ_c b_cᵀ C⁻¹ b_c` of
/// [`Moments`] in closed form, with no view at all. An orthographic camera is an affine one, so
/// this residual never exceeds the view fit's: a pose drawn from any angle ranks near the top
/// whatever the stored views. Each comes back as a [`Hit`] at its best-scoring stored view under
/// `query`. Empty for fewer than [`AFFINE_MIN_JOINTS`] placed joints.
pub fn affine_pool(
    db: &Database,
    sketch: &Sketch,
    query: &crate::Query,
    n: usize,
    exclude: &[Hit],
) -> Vec<Hit> {
    affine_pool_with_kernel(db, sketch, query, n, exclude, crate::Kernel::detect())
}

/// The affine kernel's view of a sketch: the columns of its placed joints.
fn affine_sketch<'a>(
    columns: &'a crate::columns::JointColumns,
    centred: &CentredSketch,
) -> crate::kernels::AffineSketch<'a> {
    let mut placed_columns: [[&[i16]; 3]; JOINT_COUNT] = [[&[]; 3]; JOINT_COUNT];
    for (slot, &index) in placed_columns
        .iter_mut()
        .zip(&centred.joints[..centred.count])
    {
        // Placed joints are valid indices by construction (`placed_of`).
        if let Some(joint) = crate::Joint::from_index(index) {
            *slot = [0, 1, 2].map(|axis| columns.column(joint, axis));
        }
    }
    crate::kernels::AffineSketch {
        columns: placed_columns,
        whitened: columns.whitened_runs(&centred.joints[..centred.count]),
        sketch: centred.sketch,
        count: centred.count,
        ss: centred.ss,
    }
}

thread_local! {
    /// The residual buffer of this thread's last [`affine_pool`].
    static RESIDUALS: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
}

/// Every pose's affine residual (see [`affine_pool`]) for a sketch, in pose order: the sum of
/// squared distances left by the best affine camera, in units of the sketch's scale squared.
/// Never more than the residual of any view's similarity fit, so a bound on it is a necessary
/// condition for a fit. `None` for fewer than [`AFFINE_MIN_JOINTS`] placed joints or a
/// degenerate sketch.
pub fn affine_residuals(db: &Database, sketch: &Sketch) -> Option<Vec<f32>> {
    let placed = affine_placed(sketch)?;
    let mut residuals = Vec::new();
    affine_residuals_into(
        db,
        &CentredSketch::of(&placed),
        crate::Kernel::detect(),
        &mut residuals,
    );
    Some(residuals)
}

/// The placed joints of a sketch the affine residual can rank: at least
/// [`AFFINE_MIN_JOINTS`] of them.
fn affine_placed(sketch: &Sketch) -> Option<Placed> {
    placed_of(sketch).filter(|p| p.count >= AFFINE_MIN_JOINTS)
}

/// Fills `residuals` with every pose's affine residual in pose order, the two halves on the two
/// cores.
fn affine_residuals_into(
    db: &Database,
    centred: &CentredSketch,
    kernel: crate::Kernel,
    residuals: &mut Vec<f32>,
) {
    let columns = db.joint_columns();
    let lanes = crate::columns::JointColumns::LANES;
    let runs = columns.padded() / lanes;
    let affine = affine_sketch(columns, centred);
    residuals.clear();
    residuals.resize(runs * lanes, 0.0);
    if runs >= 512 {
        let (a, b) = residuals.split_at_mut(runs / 2 * lanes);
        rayon::join(
            || kernel.affine_residuals(&affine, 0, a),
            || kernel.affine_residuals(&affine, runs / 2 * lanes, b),
        );
    } else {
        kernel.affine_residuals(&affine, 0, residuals);
    }
    residuals.truncate(columns.poses());
}

/// [`affine_pool`] with a given kernel for the residuals (for benchmarks; one this CPU cannot
/// run falls back to the portable one).
pub fn affine_pool_with_kernel(
    db: &Database,
    sketch: &Sketch,
    query: &crate::Query,
    n: usize,
    exclude: &[Hit],
    kernel: crate::Kernel,
) -> Vec<Hit> {
    if n == 0 {
        return Vec::new();
    }
    let Some(placed) = affine_placed(sketch) else {
        return Vec::new();
    };
    // The buffer is kept per thread: at 200 KB a fresh one per query would be fresh pages
    // from the kernel every time.
    let mut residuals = RESIDUALS.with(|r| r.take());
    affine_residuals_into(db, &CentredSketch::of(&placed), kernel, &mut residuals);
    for hit in exclude {
        if let Some(r) = residuals.get_mut(hit.pose as usize) {
            *r = f32::INFINITY;
        }
    }
    // A bar that about 2n poses pass, from every 16th residual, so that only those few are
    // collected and ordered (a selection over all of them costs as much as the scan).
    let bar = {
        let mut sample: Vec<f32> = residuals
            .iter()
            .step_by(16)
            .copied()
            .filter(|r| r.is_finite())
            .collect();
        let rank = (2 * n).div_ceil(16) + 4;
        if sample.len() > rank {
            *sample.select_nth_unstable_by(rank, f32::total_cmp).1
        } else {
            f32::INFINITY
        }
    };
    let collect = |bar: f32| -> Vec<(f32, u32)> {
        const CHUNK: usize = 64;
        let mut passed = Vec::with_capacity(4 * n);
        for (c, chunk) in residuals.chunks(CHUNK).enumerate() {
            // Most chunks hold no pose under the bar: a branch-free count (which vectorises)
            // rules them out before any pose is looked at.
            if chunk.iter().map(|&r| u32::from(r <= bar)).sum::<u32>() == 0 {
                continue;
            }
            for (i, &r) in chunk.iter().enumerate() {
                if r <= bar && r.is_finite() {
                    passed.push((r, (c * CHUNK + i) as u32));
                }
            }
        }
        passed
    };
    let mut ranked = collect(bar);
    if ranked.len() < n && bar.is_finite() {
        // The sample misjudged the spread (or many of the best were excluded): take them all.
        ranked = collect(f32::INFINITY);
    }
    if ranked.len() > n {
        ranked.select_nth_unstable_by(n, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        ranked.truncate(n);
    }
    RESIDUALS.with(|r| r.set(residuals));
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let index = db.index();
    // Each pose's stored views scored on both cores.
    use rayon::prelude::*;
    ranked
        .into_par_iter()
        .with_min_len(PARALLEL_MIN_SCORED)
        .filter_map(|(_, p)| {
            let features = index.pose_features(p as usize);
            let (score, feature) = features
                .clone()
                .filter_map(|i| Some((query.score(index.feature(i)?), i)))
                .min_by_key(|&(score, i)| (std::cmp::Reverse(score), i))?;
            Some(Hit {
                pose: p,
                feature: feature as u32,
                view: index.view_of(feature)?,
                score,
            })
        })
        .collect()
}

/// The screening and the full fit of [`rerank`], best first (equal errors in the bit ranking's
/// order), before diversity.
fn fit_candidates(
    db: &Database,
    sketch: &Sketch,
    hits: &[Hit],
    extra: &[Hit],
    options: &RerankOptions,
    mirrored: bool,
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
    // The stored views' screen axes, once per query rather than once per candidate.
    let axes: Vec<(Vec3, Vec3)> = db
        .views()
        .views
        .iter()
        .map(|v| screen_axes(v.azimuth_deg, v.elevation_deg))
        .collect();
    let centred = CentredSketch::of(&placed);
    // Screening: the bit score ranks poorly when the sketch's camera lies between the stored
    // views, so a larger pool is ordered by a quick fit at each candidate's own best view.
    // Both stages run on both cores for large pools (the order of the results does not depend
    // on the split: `collect` keeps the input order).
    use rayon::prelude::*;
    let screened = &hits[..hits.len().min(options.screened.max(options.candidates))];
    let mut pool: Vec<(f32, Hit)> = screened
        .par_iter()
        .with_min_len(PARALLEL_MIN_SCREENED)
        .filter_map(|&hit| {
            let pose = db.pose(hit.pose)?;
            let &(u, v) = axes.get(usize::from(hit.view))?;
            let residual = centred.residual(pose.joints, u, v)?;
            Some((residual, hit))
        })
        .collect();
    if pool.len() > options.candidates {
        pool.select_nth_unstable_by(options.candidates, |a, b| a.0.total_cmp(&b.0));
        pool.truncate(options.candidates);
    }
    pool.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.feature.cmp(&b.1.feature)));
    // Extra candidates (not in `hits`) are fitted in full without screening.
    pool.extend(extra.iter().map(|&hit| (f32::INFINITY, hit)));
    let mut fitted: Vec<FittedHit> = pool
        .par_iter()
        .with_min_len(PARALLEL_MIN_FITTED)
        .filter_map(|&(_, hit)| {
            let pose = db.pose(hit.pose)?;
            let fit = fit_placed(pose.joints, &placed, &centred, view_of(&hit))?;
            Some(FittedHit { hit, fit, mirrored })
        })
        .collect();
    // Stable: equal errors keep the bit ranking's order.
    fitted.sort_by(|a, b| a.fit.error.total_cmp(&b.fit.error));
    fitted
}

/// One reading of the sketch (as drawn, or with its sides swapped) fitted: the bit search's
/// `hits` screened and fitted, and the affine pool's poses fitted, best first.
// (Running the affine pool beside the bit candidates' fits, with `rayon::join`, measured no
// faster: both halves are already parallel.)
fn fit_reading(
    db: &Database,
    sketch: &Sketch,
    query: &crate::Query,
    hits: &[Hit],
    options: &RerankOptions,
    mirrored: bool,
) -> Vec<FittedHit> {
    let extra = affine_pool(db, sketch, query, options.affine, hits);
    fit_candidates(db, sketch, hits, &extra, options, mirrored)
}

/// The best `options.k` of fitted candidates (best first) such that no two are near-identical.
fn diversify(db: &Database, fitted: Vec<FittedHit>, options: &RerankOptions) -> Vec<FittedHit> {
    let mut kept: Vec<FittedHit> = Vec::with_capacity(options.k.min(fitted.len()));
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
            // (The same pose can come from both readings of a mirrored search.)
            let same_moment = k.hit.pose == candidate.hit.pose
                || std::ptr::eq(other.trial, pose.trial)
                    && other.frame.abs_diff(pose.frame) < options.min_frame_gap;
            same_moment
                || (options.min_pose_distance > 0.0
                    && pose_distance_below(other.joints, pose.joints, options.min_pose_distance))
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
    // The whole query runs on a thread of the pool (`scope` puts it there), so that each of
    // its parallel steps (the bit search's halves, the affine residuals' halves, the fits)
    // starts on the running thread at once; called from outside the pool, each would be
    // handed over and waited for, and a worker that fell asleep in between woken
    // (BENCHMARKS.md measures the difference).
    rayon::scope(|_| search_and_rerank_in_pool(db, sketch, query_options, options, histogram))
}

/// [`search_and_rerank`]'s work, on whichever thread runs it.
fn search_and_rerank_in_pool(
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
    // One query serves both the bit search and the affine pool's best-view scores.
    let query = crate::Query::from_sketch(sketch, query_options);
    let result = db.search(&query, &search);
    let mut fitted = fit_reading(db, sketch, &query, &result.hits, options, false);
    if options.mirrored {
        let swapped = crate::query::sides_swapped(sketch);
        let query = crate::Query::from_sketch(&swapped, query_options);
        let search = crate::SearchOptions {
            histogram: false,
            ..search
        };
        let other = db.search(&query, &search);
        fitted.extend(fit_reading(
            db,
            &swapped,
            &query,
            &other.hits,
            options,
            true,
        ));
        // Stable: on equal errors the sketch as drawn comes first.
        fitted.sort_by(|a, b| a.fit.error.total_cmp(&b.fit.error));
    }
    (result, diversify(db, fitted, options))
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
    fn the_moments_give_the_residual_of_the_explicit_fit() {
        let db = random_database(20, 4);
        let mut rng = crate::synthetic::SplitMix64::new(11);
        for pose in 0..20u32 {
            let joints = *db
                .pose(pose)
                .map(|p| p.joints)
                .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-40.0, 40.0));
            let mut sketch = traced(&db, (pose + 1) % 20, &drawn);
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

    #[test]
    fn mirrored_matching_finds_a_pose_drawn_with_its_sides_swapped() {
        let db = random_database(400, 8);
        let truth = View {
            azimuth_deg: 200.0,
            elevation_deg: 10.0,
            roll_deg: 3.0,
        };
        let drawn = crate::query::sides_swapped(&traced(&db, 77, &truth));
        let options = RerankOptions {
            screened: 400,
            candidates: 400,
            ..RerankOptions::default()
        };
        let (_, plain) =
            search_and_rerank(&db, &drawn, &crate::QueryOptions::default(), &options, true);
        assert!(plain.iter().all(|h| !h.mirrored));
        assert!(
            plain[0].hit.pose != 77 || plain[0].fit.error > 0.01,
            "the swapped drawing should not fit pose 77 as drawn: {:?}",
            plain[0]
        );
        let mirrored = RerankOptions {
            mirrored: true,
            ..options
        };
        let (result, ranked) = search_and_rerank(
            &db,
            &drawn,
            &crate::QueryOptions::default(),
            &mirrored,
            true,
        );
        assert_eq!(ranked[0].hit.pose, 77);
        assert!(ranked[0].mirrored);
        assert!(ranked[0].fit.error < 0.01, "{:?}", ranked[0]);
        // Both readings are merged best first, each pose once, and the histogram is the
        // drawing's own.
        for pair in ranked.windows(2) {
            assert!(pair[0].fit.error <= pair[1].fit.error);
        }
        let mut poses: Vec<u32> = ranked.iter().map(|h| h.hit.pose).collect();
        poses.sort_unstable();
        poses.dedup();
        assert_eq!(poses.len(), ranked.len());
        assert_eq!(
            result.histogram.iter().sum::<u32>() as usize,
            db.feature_count()
        );
    }

    #[test]
    fn the_affine_residual_bounds_the_view_fit_from_below() {
        let db = random_database(37, 12);
        let mut rng = crate::synthetic::SplitMix64::new(5);
        for trial in 0..12u32 {
            let drawn = View {
                azimuth_deg: rng.range(0.0, 360.0),
                elevation_deg: rng.range(-40.0, 40.0),
                roll_deg: rng.range(-10.0, 10.0),
            };
            let mut sketch = traced(&db, trial % 37, &drawn);
            // The first joints of the input order (with whitened columns), and for odd trials
            // a set without them (the plain columns' kernel).
            for j in 0..(trial as usize % 5) {
                sketch[JOINT_COUNT - 1 - j] = None;
            }
            if trial % 2 == 1 {
                sketch[crate::Joint::RightWrist.index()] = None;
            }
            let placed = placed_of(&sketch).unwrap();
            let centred = CentredSketch::of(&placed);
            let columns = db.joint_columns();
            for run in 0..columns.padded() / crate::columns::JointColumns::LANES {
                let first = run * crate::columns::JointColumns::LANES;
                for (lane, &fast) in affine_run(&db, &centred, first).iter().enumerate() {
                    let p = first + lane;
                    // Padding lanes are cut off by `affine_pool`; their values mean nothing.
                    let Some(pose) = db.pose(p as u32) else {
                        continue;
                    };
                    // The same residual from the moments, in the scalar way.
                    let m = Moments::of(pose.joints, &centred);
                    let inverse = m.xx.inverse();
                    let slow = m.ss - m.bx.dot(inverse * m.bx) - m.by.dot(inverse * m.by);
                    assert!(
                        (fast - slow.max(0.0)).abs() < 1e-3 * (1.0 + slow.abs()),
                        "{fast} vs {slow}"
                    );
                    // An orthographic camera is an affine one: the view fit can only do worse
                    // (up to the 16-bit storage of the whitened joints: a few 1e-5 of Σ|s|²).
                    let fit = fit_placed(pose.joints, &placed, &centred, View::default()).unwrap();
                    let fitted_sum = moments_residual_at_fit(pose.joints, &placed, &fit);
                    assert!(
                        fast <= fitted_sum + 1e-4 * (1.0 + centred.ss),
                        "pose {p}: affine {fast} > fitted {fitted_sum}"
                    );
                }
            }
            // The traced pose fits exactly.
            let fast = affine_run(&db, &centred, 0);
            let traced_pose = (trial % 37) as usize;
            if traced_pose < crate::columns::JointColumns::LANES {
                assert!(
                    fast[traced_pose] < 1e-4 * (1.0 + centred.ss),
                    "{}",
                    fast[traced_pose]
                );
            }
        }
    }

    #[test]
    fn the_affine_pool_is_the_best_of_all_poses_by_the_affine_residual() {
        // Enough poses for the two-core split of the residuals.
        let db = random_database(9000, 2);
        let mut rng = crate::synthetic::SplitMix64::new(3);
        for trial in 0..4u32 {
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-30.0, 30.0));
            let mut sketch = traced(&db, trial * 1000 + 7, &drawn);
            for (j, point) in sketch.iter_mut().enumerate() {
                // Jitter, so that no residual is zero; and some joints left out.
                *point = point.map(|p| p + Vec2::new(rng.range(-9.0, 9.0), rng.range(-9.0, 9.0)));
                if j >= JOINT_COUNT - trial as usize {
                    *point = None;
                }
            }
            let residuals = affine_residuals(&db, &sketch).unwrap();
            assert_eq!(residuals.len(), db.pose_count());
            let query = crate::Query::from_sketch(&sketch, &crate::QueryOptions::default());
            let exclude: Vec<Hit> = db
                .search(&query, &crate::SearchOptions::default())
                .hits
                .into_iter()
                .take(5)
                .collect();
            let mut expected: Vec<(f32, u32)> = residuals
                .iter()
                .enumerate()
                .map(|(p, &r)| (r, p as u32))
                .filter(|&(_, p)| exclude.iter().all(|h| h.pose != p))
                .collect();
            expected.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for n in [1, 10, 100, 700] {
                let pool = affine_pool(&db, &sketch, &query, n, &exclude);
                let poses: Vec<u32> = pool.iter().map(|h| h.pose).collect();
                let best: Vec<u32> = expected.iter().take(n).map(|e| e.1).collect();
                assert_eq!(poses, best, "n = {n}");
                // Each comes at its best-scoring stored view.
                for hit in &pool {
                    let features = db.index().pose_features(hit.pose as usize);
                    assert!(features.contains(&(hit.feature as usize)));
                    let best_score = features
                        .filter_map(|i| Some(query.score(db.index().feature(i)?)))
                        .max();
                    assert_eq!(Some(hit.score), best_score);
                }
            }
        }
        // Three joints: any affine camera fits exactly, so there is no ranking.
        let mut three = traced(&db, 1, &View::default());
        for point in three.iter_mut().skip(3) {
            *point = None;
        }
        assert!(affine_residuals(&db, &three).is_none());
    }

    #[test]
    fn whitened_columns_give_the_affine_residual_for_every_input_order_prefix() {
        let db = random_database(70, 2);
        let mut rng = crate::synthetic::SplitMix64::new(8);
        let columns = db.joint_columns();
        for count in AFFINE_MIN_JOINTS..=JOINT_COUNT {
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-30.0, 30.0));
            let mut sketch = traced(&db, count as u32, &drawn);
            for (j, point) in sketch.iter_mut().enumerate() {
                *point =
                    point.map(|p| p + Vec2::new(rng.range(-20.0, 20.0), rng.range(-20.0, 20.0)));
                let placed = crate::joints::INPUT_ORDER[..count]
                    .iter()
                    .any(|p| p.index() == j);
                if !placed {
                    *point = None;
                }
            }
            let placed = placed_of(&sketch).unwrap();
            let centred = CentredSketch::of(&placed);
            let whitened = affine_sketch(columns, &centred);
            assert!(whitened.whitened.is_some(), "{count} joints");
            let mut fast = vec![0.0; columns.padded()];
            for kernel in crate::Kernel::available() {
                kernel.affine_residuals(&whitened, 0, &mut fast);
                for (p, &value) in fast.iter().enumerate().take(columns.poses()) {
                    let reference = affine_residual_f64(&db, p, &centred);
                    assert!(
                        (value - reference).abs() < 1e-4 * (1.0 + centred.ss),
                        "{kernel:?}, {count} joints, pose {p}: {value} vs {reference}"
                    );
                }
            }
        }
        // Other sets have none: the plain columns serve them.
        assert!(columns.whitened_runs(&[0, 1, 2, 4, 5]).is_none());
        assert!(columns.whitened_runs(&[0, 1, 2, 3]).is_none());
        assert!(columns.whitened_runs(&[0, 1, 2, 3, 4]).is_some());
    }

    /// The affine residual of one pose in `f64` from its joints, by the normal equations.
    fn affine_residual_f64(db: &Database, pose: usize, centred: &CentredSketch) -> f32 {
        let joints = db.pose(pose as u32).unwrap().joints;
        let n = centred.count;
        let points: Vec<glam::DVec3> = (0..n)
            .map(|k| joints[centred.joints[k]].as_dvec3())
            .collect();
        let mean = points.iter().copied().sum::<glam::DVec3>() / n as f64;
        let (mut xx, mut bx, mut by) = (glam::DMat3::ZERO, glam::DVec3::ZERO, glam::DVec3::ZERO);
        for (x, s) in points.iter().zip(&centred.sketch[..n]) {
            let x = *x - mean;
            xx += glam::DMat3::from_cols(x * x.x, x * x.y, x * x.z);
            bx += x * f64::from(s.x);
            by += x * f64::from(s.y);
        }
        let inverse = xx.inverse();
        let explained = bx.dot(inverse * bx) + by.dot(inverse * by);
        (f64::from(centred.ss) - explained).max(0.0) as f32
    }

    /// The affine residuals of poses `first..first + LANES`, on every kernel this CPU has
    /// (which must agree).
    fn affine_run(db: &Database, centred: &CentredSketch, first: usize) -> Vec<f32> {
        let affine = affine_sketch(db.joint_columns(), centred);
        let lanes = crate::columns::JointColumns::LANES;
        let mut first_answer = None;
        for kernel in crate::Kernel::available() {
            let mut out = vec![0.0; lanes];
            kernel.affine_residuals(&affine, first, &mut out);
            match &first_answer {
                None => first_answer = Some(out),
                Some(expected) => {
                    for (a, b) in out.iter().zip(expected) {
                        assert!(
                            a == b || (a - b).abs() < 1e-4 * (1.0 + b.abs()),
                            "{kernel:?}: {a} vs {b}"
                        );
                    }
                }
            }
        }
        first_answer.unwrap()
    }

    /// The sum of squared distances of a view fit (what the pattern search minimises).
    fn moments_residual_at_fit(
        joints: &[Vec3; JOINT_COUNT],
        placed: &Placed,
        fit: &ViewFit,
    ) -> f32 {
        let camera = fit.view.camera();
        (0..placed.count)
            .map(|k| {
                let a = fit.overlay.apply(camera.project(joints[placed.joints[k]]));
                let s = placed.sketch[k] * placed.scale + placed.origin;
                (a - s).length_squared() / (placed.scale * placed.scale)
            })
            .sum()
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
        // The early-stopping test agrees with the distance itself.
        let db = random_database(30, 9);
        for i in 0..30u32 {
            for j in 0..30u32 {
                let (Some(p), Some(q)) = (db.pose(i), db.pose(j)) else {
                    continue;
                };
                let d = pose_distance(p.joints, q.joints);
                for bound in [0.05f32, 0.1, 0.3, 1.0] {
                    if (d - bound).abs() > 1e-4 {
                        assert_eq!(pose_distance_below(p.joints, q.joints, bound), d < bound);
                    }
                }
            }
        }
    }
}
