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
    if !(norm > 1e-12) || !re.is_finite() || !im.is_finite() {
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
