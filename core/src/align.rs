//! 2D similarity fits: lay a result's projected joints over the sketch.
//!
//! The best similarity transform (rotation, uniform scale, translation; no reflection) in the
//! least-squares sense has a closed form: with centred points `a` (source) and `b` (target) as
//! complex numbers, `s·e^{iθ} = Σ conj(a)·b / Σ |a|²`.

use crate::joints::JOINT_COUNT;
use crate::query::Sketch;
use glam::Vec2;

/// `p ↦ [c -s; s c]·p + t`, i.e. scale `|(c, s)|` and rotation `atan2(s, c)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Scale times the cosine of the rotation.
    pub c: f32,
    /// Scale times the sine of the rotation.
    pub s: f32,
    /// Translation.
    pub t: Vec2,
}

impl Similarity {
    /// The identity.
    pub const IDENTITY: Similarity = Similarity {
        c: 1.0,
        s: 0.0,
        t: Vec2::ZERO,
    };

    /// Applies the transform.
    #[inline]
    pub fn apply(&self, p: Vec2) -> Vec2 {
        Vec2::new(self.c * p.x - self.s * p.y, self.s * p.x + self.c * p.y) + self.t
    }

    /// The uniform scale.
    pub fn scale(&self) -> f32 {
        self.c.hypot(self.s)
    }

    /// The rotation, radians (in the coordinates' own orientation).
    pub fn rotation(&self) -> f32 {
        self.s.atan2(self.c)
    }
}

/// The least-squares similarity taking `source[i]` to `target[i]` over the pairs given. `None`
/// when fewer than two pairs, or the source points all coincide.
pub fn fit_similarity(pairs: &[(Vec2, Vec2)]) -> Option<Similarity> {
    if pairs.len() < 2 {
        return None;
    }
    let n = pairs.len() as f32;
    let ca = pairs.iter().map(|p| p.0).sum::<Vec2>() / n;
    let cb = pairs.iter().map(|p| p.1).sum::<Vec2>() / n;
    let (mut re, mut im, mut norm) = (0.0f32, 0.0f32, 0.0f32);
    for &(a, b) in pairs {
        let (a, b) = (a - ca, b - cb);
        // conj(a) * b
        re += a.x * b.x + a.y * b.y;
        im += a.x * b.y - a.y * b.x;
        norm += a.length_squared();
    }
    if norm.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater)
        || !re.is_finite()
        || !im.is_finite()
    {
        return None;
    }
    let (c, s) = (re / norm, im / norm);
    let rotated_ca = Vec2::new(c * ca.x - s * ca.y, s * ca.x + c * ca.y);
    Some(Similarity {
        c,
        s,
        t: cb - rotated_ca,
    })
}

/// Fits the placed joints of `sketch` with `points` and returns all ten points mapped onto the
/// sketch, with the fit. With fewer than two placed joints, the points are only translated (by
/// the one placed joint) or left as they are.
pub fn overlay_on_sketch(
    points: &[Vec2; JOINT_COUNT],
    sketch: &Sketch,
) -> ([Vec2; JOINT_COUNT], Similarity) {
    let pairs: Vec<(Vec2, Vec2)> = (0..JOINT_COUNT)
        .filter_map(|j| sketch[j].filter(|p| p.is_finite()).map(|s| (points[j], s)))
        .collect();
    let fit = fit_similarity(&pairs).unwrap_or(match pairs.first() {
        Some(&(a, b)) => Similarity {
            t: b - a,
            ..Similarity::IDENTITY
        },
        None => Similarity::IDENTITY,
    });
    (points.map(|p| fit.apply(p)), fit)
}

/// Mean distance between the placed joints of `sketch` and `points` after
/// [`overlay_on_sketch`], divided by `unit` (e.g. the sketch's torso length).
pub fn overlay_error(points: &[Vec2; JOINT_COUNT], sketch: &Sketch, unit: f32) -> Option<f32> {
    let (mapped, _) = overlay_on_sketch(points, sketch);
    let (sum, n) = (0..JOINT_COUNT)
        .filter_map(|j| {
            sketch[j]
                .filter(|p| p.is_finite())
                .map(|s| s.distance(mapped[j]))
        })
        .fold((0.0, 0), |(s, n), d| (s + d, n + 1));
    (n > 0 && unit > 0.0).then(|| sum / n as f32 / unit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_similarity() {
        let truth = Similarity {
            c: 2.0 * 0.6,
            s: 2.0 * 0.8,
            t: Vec2::new(5.0, -3.0),
        };
        let src = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 2.0),
            Vec2::new(-1.0, 1.0),
        ];
        let pairs: Vec<_> = src.iter().map(|&a| (a, truth.apply(a))).collect();
        let fit = fit_similarity(&pairs).unwrap();
        assert!((fit.c - truth.c).abs() < 1e-5 && (fit.s - truth.s).abs() < 1e-5);
        assert!((fit.t - truth.t).length() < 1e-4);
        assert!((fit.scale() - 2.0).abs() < 1e-5);
    }

    #[test]
    fn never_reflects() {
        // Target is a mirror image: the best similarity cannot match it exactly.
        let src = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
        ];
        let pairs: Vec<_> = src.iter().map(|&a| (a, Vec2::new(-a.x, a.y))).collect();
        let fit = fit_similarity(&pairs).unwrap();
        let err: f32 = pairs.iter().map(|&(a, b)| fit.apply(a).distance(b)).sum();
        assert!(err > 0.1);
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert!(fit_similarity(&[]).is_none());
        assert!(fit_similarity(&[(Vec2::ZERO, Vec2::ONE)]).is_none());
        assert!(fit_similarity(&[(Vec2::ONE, Vec2::ZERO), (Vec2::ONE, Vec2::X)]).is_none());
    }

    #[test]
    fn overlay_error_is_zero_for_a_scaled_copy() {
        let points: [Vec2; JOINT_COUNT] =
            std::array::from_fn(|i| Vec2::new(i as f32, (i * i) as f32 * 0.1));
        let sketch: Sketch = std::array::from_fn(|i| Some(points[i] * 3.0 + Vec2::new(10.0, 20.0)));
        let err = overlay_error(&points, &sketch, 1.0).unwrap();
        assert!(err < 1e-3, "{err}");
    }
}

/// The best 3D similarity (rotation, uniform scale, translation; no reflection) taking `source`
/// onto `target`, by Horn's quaternion method; returns the mean distance between the mapped
/// source and the target. `None` with fewer than 2 points or a degenerate source.
pub fn procrustes_3d(source: &[glam::Vec3], target: &[glam::Vec3]) -> Option<f32> {
    use glam::{DVec3, Mat3, Quat};
    let n = source.len().min(target.len());
    if n < 2 {
        return None;
    }
    let to_d = |v: &glam::Vec3| DVec3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z));
    let ca = source[..n].iter().map(to_d).sum::<DVec3>() / n as f64;
    let cb = target[..n].iter().map(to_d).sum::<DVec3>() / n as f64;
    // Cross-covariance S = Σ a bᵀ over centred points.
    let mut s = [[0.0f64; 3]; 3];
    let mut norm_a = 0.0;
    for (a, b) in source[..n].iter().zip(&target[..n]) {
        let (a, b) = (to_d(a) - ca, to_d(b) - cb);
        let (a, b) = (a.to_array(), b.to_array());
        for r in 0..3 {
            for c in 0..3 {
                s[r][c] += a[r] * b[c];
            }
        }
        norm_a += a.iter().map(|x| x * x).sum::<f64>();
    }
    if norm_a.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let mut m = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = jacobi_eigen_4(&mut m);
    let best = (0..4).max_by(|&i, &j| values[i].total_cmp(&values[j]))?;
    let q = [
        vectors[0][best],
        vectors[1][best],
        vectors[2][best],
        vectors[3][best],
    ];
    let rotation = Mat3::from_quat(
        Quat::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32).normalize(),
    );
    // Umeyama's scale for the chosen rotation: trace(Rᵀ S)... = λ_max / Σ|a|².
    let scale = (values[best] / norm_a) as f32;
    let (ca, cb) = (ca.as_vec3(), cb.as_vec3());
    let total: f32 = source[..n]
        .iter()
        .zip(&target[..n])
        .map(|(a, b)| (rotation * (*a - ca) * scale + cb).distance(*b))
        .sum();
    let mean = total / n as f32;
    mean.is_finite().then_some(mean)
}

/// Eigen-decomposition of a symmetric 4×4 matrix by cyclic Jacobi rotations; returns the
/// eigenvalues and the eigenvectors as columns.
fn jacobi_eigen_4(a: &mut [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..30 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off < 1e-22 {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (row_p, row_q) = (a[p], a[q]);
                for k in 0..4 {
                    a[p][k] = c * row_p[k] - s * row_q[k];
                    a[q][k] = s * row_p[k] + c * row_q[k];
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

#[cfg(test)]
mod procrustes_tests {
    use super::*;
    use glam::{Mat3, Vec3};

    #[test]
    fn a_rotated_scaled_moved_copy_has_zero_error() {
        let pts: Vec<Vec3> = (0..10)
            .map(|i| {
                Vec3::new(
                    i as f32 * 0.1,
                    ((i * 7) % 5) as f32 * 0.2,
                    ((i * 3) % 4) as f32 * 0.15,
                )
            })
            .collect();
        let r = Mat3::from_euler(glam::EulerRot::YXZ, 1.1, -0.4, 0.7);
        let moved: Vec<Vec3> = pts
            .iter()
            .map(|&p| r * p * 2.5 + Vec3::new(3.0, -1.0, 2.0))
            .collect();
        let err = procrustes_3d(&pts, &moved).unwrap();
        assert!(err < 1e-4, "{err}");
        // And it does not reflect: a mirrored copy keeps an error.
        let mirrored: Vec<Vec3> = pts.iter().map(|&p| Vec3::new(-p.x, p.y, p.z)).collect();
        assert!(procrustes_3d(&pts, &mirrored).unwrap() > 1e-2);
    }
}
