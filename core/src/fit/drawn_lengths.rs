//! The fit error with the drawing's bone lengths left free: what orders the results.
//!
//! An artist's stick figure gets the proportions wrong: a forearm a sixth too long, a shin too
//! short. The view fit ([`super::fit_view`]) measures the distance from each drawn joint to the
//! pose's projected joint, so a wrong length moves every joint below it, and a pose whose own
//! proportions happen to match the drawing's errors can fit better than the pose that was
//! drawn. The evaluation's protocol draws every stick bone up to 15 % longer or shorter, and
//! there the drawn pose itself fits within the hit threshold for only 0.83 of the sketches with
//! ten joints (EVALUATION.md, "2D ceiling").
//!
//! So the results are ordered by a second error: with the fitted camera kept, every stick bone
//! of the projected pose may be drawn at its own length, `s_b` times its projected length, and
//! the figure as a whole may shift. The lengths and the shift that best explain the placed
//! joints come from one small linear least-squares problem (eleven unknowns: the shift and the
//! nine bones), with `prior · (s_b − 1)²` on each bone in the sketch's squared units, so that a
//! bone changes its length only where the drawing asks for it. The error is the mean distance
//! left, in units of the sketch's scale, as [`super::ViewFit::error`] is. The bones' directions
//! must still match: a wrong pose cannot be stretched onto the drawing.
//!
//! Measured on `eval`'s sketches (EVALUATION.md, "Ordering by the drawn lengths"): the pose that
//! was drawn comes first far more often, and the first result's 2D fit is a little worse.

use super::ViewFit;
use super::view_fit::Placed;
use crate::joints::{JOINT_COUNT, Joint, STICK_BONES};
use glam::Vec3;

/// Unknowns: the shift (x, y), then one length factor per stick bone.
const UNKNOWNS: usize = 2 + STICK_BONES.len();

/// The bones on the stick tree's path from the neck to each joint, as bit masks over
/// [`STICK_BONES`] (which lists parents before children).
const BONE_PATHS: [u16; JOINT_COUNT] = {
    let mut paths = [0u16; JOINT_COUNT];
    let mut b = 0;
    while b < STICK_BONES.len() {
        let (parent, child) = STICK_BONES[b];
        paths[child.index()] = paths[parent.index()] | 1 << b;
        b += 1;
    }
    paths
};

/// The mean distance, in units of the sketch's scale, from the `placed` joints of a sketch (as
/// the view fit normalised them) to the joints of the pose `joints` seen through `fit`, once
/// each stick bone's drawn length and the figure's position are refitted with weight `prior`
/// on each bone's relative change (see the module's docs). `None` when the numbers are not
/// finite, where the caller keeps the plain fit error.
pub(super) fn free_length_error(
    joints: &[Vec3; JOINT_COUNT],
    fit: &ViewFit,
    placed: &Placed,
    prior: f32,
) -> Option<f32> {
    if !(prior.is_finite() && prior > 0.0) {
        return None;
    }
    // Everything in the placed joints' units (the sketch's scale), relative to the projected
    // neck: values of order one whatever the sketch's coordinates.
    let camera = fit.view.camera();
    let projected =
        joints.map(|j| (fit.overlay.apply(camera.project(j)) - placed.origin) / placed.scale);
    let origin = projected[Joint::Neck.index()];
    let bones: [[f32; 2]; STICK_BONES.len()] = STICK_BONES.map(|(parent, child)| {
        let (c, p) = (projected[child.index()], projected[parent.index()]);
        [0, 1].map(|axis| c[axis] - p[axis])
    });
    let paths = BONE_PATHS;
    // The normal equations. A placed joint's position is the shift plus the length factors of
    // the bones on its path times their projected vectors, so each joint adds to the entries
    // of the shift and of the (at most three) bones on its path only.
    let mut normal = [[0f32; UNKNOWNS]; UNKNOWNS];
    let mut rhs = [0f32; UNKNOWNS];
    let mut targets = [None; JOINT_COUNT];
    let count = placed.count.min(JOINT_COUNT);
    for (&j, &point) in placed.joints[..count].iter().zip(&placed.sketch[..count]) {
        let target = [point.x - origin.x, point.y - origin.y];
        targets[j] = Some(target);
        rhs[0] += target[0];
        rhs[1] += target[1];
        let on_path = |b: usize| paths[j] >> b & 1 == 1;
        for (b, bone) in bones.iter().enumerate().filter(|&(b, _)| on_path(b)) {
            let s = 2 + b;
            normal[0][s] += bone[0];
            normal[1][s] += bone[1];
            rhs[s] += bone[0] * target[0] + bone[1] * target[1];
            for (c, other) in bones.iter().enumerate().filter(|&(c, _)| on_path(c)) {
                normal[s][2 + c] += bone[0] * other[0] + bone[1] * other[1];
            }
        }
    }
    if count == 0 {
        return None;
    }
    normal[0][0] = count as f32;
    normal[1][1] = count as f32;
    let (shift_x, shift_y) = (normal[0], normal[1]);
    for (s, row) in normal.iter_mut().enumerate().skip(2) {
        row[0] = shift_x[s];
        row[1] = shift_y[s];
    }
    for b in 0..STICK_BONES.len() {
        normal[2 + b][2 + b] += prior;
        rhs[2 + b] += prior;
    }
    let solution = cholesky_solve(normal, rhs)?;
    let mut sum = 0f32;
    for (j, target) in targets.iter().enumerate() {
        let Some(target) = target else {
            continue;
        };
        let mut model = [solution[0], solution[1]];
        for (b, bone) in bones.iter().enumerate() {
            if paths[j] >> b & 1 == 1 {
                model[0] += solution[2 + b] * bone[0];
                model[1] += solution[2 + b] * bone[1];
            }
        }
        let (dx, dy) = (target[0] - model[0], target[1] - model[1]);
        // Values of order one (units of the sketch's scale): nothing for `hypot` to guard.
        sum += (dx * dx + dy * dy).sqrt();
    }
    let error = sum / count as f32;
    error.is_finite().then_some(error)
}

/// Solves `a · x = b` for a symmetric positive definite `a`; `None` if it is not.
fn cholesky_solve(
    mut a: [[f32; UNKNOWNS]; UNKNOWNS],
    mut b: [f32; UNKNOWNS],
) -> Option<[f32; UNKNOWNS]> {
    // In place: the lower triangle becomes L with a = L·Lᵀ; `inverse[j]` is 1 / L[j][j], so
    // that the loops multiply rather than divide.
    let mut inverse = [0f32; UNKNOWNS];
    for j in 0..UNKNOWNS {
        let (_, rest) = a.split_at_mut(j);
        let (row_j, below) = rest.split_first_mut()?;
        let d = row_j[j] - row_j[..j].iter().map(|x| x * x).sum::<f32>();
        if !(d > 1e-9 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        row_j[j] = d;
        inverse[j] = 1.0 / d;
        for row_i in below.iter_mut() {
            let dot: f32 = row_i[..j].iter().zip(&row_j[..j]).map(|(x, y)| x * y).sum();
            row_i[j] = (row_i[j] - dot) * inverse[j];
        }
    }
    for i in 0..UNKNOWNS {
        let dot: f32 = a[i][..i].iter().zip(&b[..i]).map(|(x, y)| x * y).sum();
        b[i] = (b[i] - dot) * inverse[i];
    }
    for i in (0..UNKNOWNS).rev() {
        let mut v = b[i];
        for k in i + 1..UNKNOWNS {
            v -= a[k][i] * b[k];
        }
        b[i] = v * inverse[i];
    }
    Some(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::Similarity;
    use crate::fit::view_fit::placed_of;
    use crate::query::{Sketch, sketch_scale};
    use crate::view::View;
    use glam::Vec2;

    /// [`free_length_error`] of a whole sketch, its placed joints normalised as the view fit
    /// does it (`None` where the view fit would have nothing to fit).
    fn free_of(
        joints: &[Vec3; JOINT_COUNT],
        fit: &ViewFit,
        sketch: &Sketch,
        prior: f32,
    ) -> Option<f32> {
        free_length_error(joints, fit, &placed_of(sketch)?, prior)
    }

    /// A pose of ten joints standing in the x-y plane, arms and legs apart.
    fn pose() -> [Vec3; JOINT_COUNT] {
        let mut joints = [Vec3::ZERO; JOINT_COUNT];
        let set = |joints: &mut [Vec3; JOINT_COUNT], joint: Joint, x: f32, y: f32| {
            joints[joint.index()] = Vec3::new(x, y, 0.0);
        };
        set(&mut joints, Joint::Neck, 0.0, 0.5);
        set(&mut joints, Joint::Pelvis, 0.0, 0.0);
        set(&mut joints, Joint::RightElbow, -0.3, 0.35);
        set(&mut joints, Joint::RightWrist, -0.55, 0.2);
        set(&mut joints, Joint::LeftElbow, 0.3, 0.35);
        set(&mut joints, Joint::LeftWrist, 0.5, 0.1);
        set(&mut joints, Joint::RightKnee, -0.1, -0.45);
        set(&mut joints, Joint::RightAnkle, -0.15, -0.9);
        set(&mut joints, Joint::LeftKnee, 0.12, -0.45);
        set(&mut joints, Joint::LeftAnkle, 0.2, -0.9);
        joints
    }

    /// The front view, drawn at 100 px a metre (y down), shifted.
    fn front_fit(error: f32) -> ViewFit {
        ViewFit {
            view: View {
                azimuth_deg: 0.0,
                elevation_deg: 0.0,
                roll_deg: 0.0,
            },
            error,
            overlay: Similarity {
                c: 100.0,
                s: 0.0,
                t: Vec2::new(300.0, 200.0),
            },
        }
    }

    /// The sketch of `joints` through `fit`, with every stick bone's length times `factors`.
    fn drawn(joints: &[Vec3; JOINT_COUNT], fit: &ViewFit, factors: [f32; 9]) -> Sketch {
        let camera = fit.view.camera();
        let projected = joints.map(|j| fit.overlay.apply(camera.project(j)));
        let mut points = projected;
        for (b, &(parent, child)) in STICK_BONES.iter().enumerate() {
            let bone = projected[child.index()] - projected[parent.index()];
            points[child.index()] = points[parent.index()] + bone * factors[b];
        }
        points.map(Some)
    }

    #[test]
    fn a_drawing_with_wrong_bone_lengths_is_explained_by_them() {
        let joints = pose();
        let fit = front_fit(0.0);
        let factors = [1.1, 0.87, 1.15, 0.9, 1.05, 1.12, 0.85, 0.95, 1.08];
        let sketch = drawn(&joints, &fit, factors);
        let plain_error = plain_error(&joints, &fit, &sketch);
        let free = |prior: f32| free_of(&joints, &fit, &sketch, prior).unwrap_or(1.0);
        assert!(plain_error > 0.04, "{plain_error}");
        // The lengths cost their prior: the weaker it is, the more of the error they explain.
        assert!(
            free(3.0) < plain_error,
            "{} against {plain_error}",
            free(3.0)
        );
        assert!(free(0.3) < free(3.0), "{} against {}", free(0.3), free(3.0));
        assert!(
            free(1e-3) < 0.01 * plain_error,
            "{} against {plain_error}",
            free(1e-3)
        );
        // With a stiff prior the lengths stay; only the shift is free, which takes off little.
        let stiff = free(1e6);
        assert!(
            stiff <= plain_error * 1.0001 && stiff > 0.8 * plain_error,
            "{stiff} against {plain_error}"
        );
    }

    /// The plain fit error of `joints` through `fit` against `sketch`, as `ViewFit::error`
    /// measures it (mean distance over the sketch's scale).
    fn plain_error(joints: &[Vec3; JOINT_COUNT], fit: &ViewFit, sketch: &Sketch) -> f32 {
        let projected = joints.map(|j| fit.overlay.apply(fit.view.project(j)));
        let unit = sketch_scale(sketch).unwrap_or(1.0);
        let sum: f32 = sketch
            .iter()
            .zip(&projected)
            .filter_map(|(s, p)| Some(s.as_ref()?.distance(*p)))
            .sum();
        sum / JOINT_COUNT as f32 / unit
    }

    #[test]
    fn the_drawn_pose_wins_over_one_that_matches_its_wrong_lengths_with_turned_bones() {
        // The drawing: the pose with its limbs drawn 12 to 15 % too long or short.
        let drawn_pose = pose();
        let fit = front_fit(0.0);
        let factors = [1.0, 1.15, 0.86, 0.87, 1.14, 1.0, 1.15, 0.85, 1.13];
        let sketch = drawn(&drawn_pose, &fit, factors);
        // Another pose with exactly the drawing's proportions, but every limb bone turned by
        // 3 degrees in the picture's plane: on the drawing's points it lies closer.
        let mut other = drawn_pose;
        for (b, &(parent, child)) in STICK_BONES.iter().enumerate() {
            let bone = drawn_pose[child.index()] - drawn_pose[parent.index()];
            let turn = if b == 0 { 0.0 } else { 3f32.to_radians() };
            let (sin, cos) = turn.sin_cos();
            let turned = Vec3::new(
                bone.x * cos - bone.y * sin,
                bone.x * sin + bone.y * cos,
                0.0,
            );
            other[child.index()] = other[parent.index()] + turned * factors[b];
        }
        let plain = (
            plain_error(&drawn_pose, &fit, &sketch),
            plain_error(&other, &fit, &sketch),
        );
        assert!(plain.1 < plain.0, "plain errors {plain:?}");
        // Lengths cost their prior, so the drawn pose wins once they are cheap enough: here
        // from a prior of some 0.5 down (the product's, chosen on the evaluation's sketches,
        // trades this against the 2D fit of the first result: EVALUATION.md).
        let free = |joints, prior| free_of(joints, &fit, &sketch, prior).unwrap_or(1.0);
        for prior in [0.01, 0.1, 0.3] {
            let free = (free(&drawn_pose, prior), free(&other, prior));
            assert!(
                free.0 < free.1,
                "errors with the lengths free at {prior}: {free:?}"
            );
        }
        // A stiffer prior gives the drawn pose less, and at the plain fit's limit it loses.
        assert!(free(&drawn_pose, 0.3) < free(&drawn_pose, 3.0));
        assert!(free(&drawn_pose, 1e6) > free(&other, 1e6));
    }

    #[test]
    fn a_drawing_of_the_pose_itself_leaves_no_error() {
        let joints = pose();
        let fit = front_fit(0.0);
        let sketch = drawn(&joints, &fit, [1.0; 9]);
        let error = free_of(&joints, &fit, &sketch, 3.0).unwrap_or(1.0);
        assert!(error < 1e-5, "{error}");
    }

    #[test]
    fn a_bent_limb_is_not_stretched_onto_the_drawing() {
        // The drawing has the right forearm pointing up; lengths alone cannot turn it.
        let joints = pose();
        let fit = front_fit(0.0);
        let mut sketch = drawn(&joints, &fit, [1.0; 9]);
        let elbow = sketch[Joint::RightElbow.index()].unwrap_or_default();
        sketch[Joint::RightWrist.index()] = Some(elbow + Vec2::new(0.0, -29.0));
        let error = free_of(&joints, &fit, &sketch, 3.0).unwrap_or(0.0);
        // The wrist is some 40 px (0.8 torso lengths) off; averaged over ten joints and partly
        // shared out by the shift, the error stays well above the jitter of a good match.
        assert!(error > 0.03, "{error}");
    }

    #[test]
    fn a_sketch_without_a_scale_or_finite_numbers_gives_none() {
        let joints = pose();
        let fit = front_fit(0.0);
        let empty: Sketch = [None; JOINT_COUNT];
        assert_eq!(free_of(&joints, &fit, &empty, 3.0), None);
        let mut hostile = drawn(&joints, &fit, [1.0; 9]);
        hostile[Joint::LeftAnkle.index()] = Some(Vec2::new(f32::MAX, -f32::MAX));
        let error = free_of(&joints, &fit, &hostile, 3.0);
        assert!(error.is_none_or(f32::is_finite), "{error:?}");
        assert_eq!(free_of(&joints, &fit, &hostile, f32::NAN), None);
    }
}
