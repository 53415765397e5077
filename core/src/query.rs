//! Queries: a partial sketch turned into a code and a mask.
//!
//! A sketch holds however many joints the artist has placed (0 to 10) in screen coordinates
//! (x right, y down, any unit). The query's code is the sketch's [`Feature`] and its mask keeps
//! the bits whose two joints are both placed. A score counts agreeing bits inside the mask only.
//!
//! The *near-tie tolerance* (the paper's future work) also masks out a bit when its two joints
//! differ along that axis by less than `tolerance` times the sketch's scale (the torso length,
//! neck to pelvis; when either is missing, the diagonal of the placed joints' bounding box).
//! Tolerance 0 is the paper exactly.

use crate::feature::{Feature, PAIRS};
use crate::joints::{JOINT_COUNT, Joint};
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// Joints placed by the user, by joint index; `None` where not (yet) placed.
pub type Sketch = [Option<Vec2>; JOINT_COUNT];

/// Settings that shape a query.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct QueryOptions {
    /// Near-tie tolerance as a fraction of the sketch's scale; 0 is the paper's method.
    pub tolerance: f32,
}

impl Default for QueryOptions {
    fn default() -> Self {
        QueryOptions { tolerance: 0.0 }
    }
}

/// A search query: which bits to compare, and what they should be.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Query {
    /// The expected bits (only those inside `mask` matter).
    pub code: Feature,
    /// The bits that take part in scoring.
    pub mask: Feature,
}

/// The sketch with its sides' labels swapped: the point placed as the right elbow becomes the
/// left elbow and so on, every point where it was. Matching this as well as the sketch finds
/// poses whose shape fits the drawing whichever side of the figure the artist meant (a figure
/// seen from behind is easily labelled the wrong way round).
pub fn sides_swapped(sketch: &Sketch) -> Sketch {
    let mut swapped = [None; JOINT_COUNT];
    for joint in Joint::ALL {
        swapped[joint.mirrored().index()] = sketch[joint.index()];
    }
    swapped
}

/// The scale of a sketch used by the tolerance: the torso length (neck to pelvis), or the
/// diagonal of the placed joints' bounding box when either is missing. `None` when fewer than two
/// distinct joints are placed.
pub fn sketch_scale(sketch: &Sketch) -> Option<f32> {
    if let (Some(neck), Some(pelvis)) = (sketch[Joint::Neck.index()], sketch[Joint::Pelvis.index()])
    {
        // hypot, not sqrt of a sum of squares: coordinates near f32's range must not overflow.
        let torso = (neck - pelvis).x.hypot((neck - pelvis).y);
        if torso.is_finite() && torso > 0.0 {
            return Some(torso);
        }
    }
    let mut placed = sketch.iter().flatten().filter(|p| p.is_finite());
    let first = *placed.next()?;
    let (lo, hi) = placed.fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let diagonal = (hi - lo).x.hypot((hi - lo).y);
    (diagonal.is_finite() && diagonal > 0.0).then_some(diagonal)
}

impl Query {
    /// The query for a sketch. Joints with non-finite coordinates count as not placed.
    pub fn from_sketch(sketch: &Sketch, options: &QueryOptions) -> Query {
        let placed: [Option<Vec2>; JOINT_COUNT] =
            std::array::from_fn(|i| sketch[i].filter(|p| p.is_finite()));
        let tolerance = if options.tolerance > 0.0 && options.tolerance.is_finite() {
            sketch_scale(&placed).map_or(0.0, |s| s * options.tolerance)
        } else {
            0.0
        };
        let mut query = Query::default();
        for (p, &(i, j)) in PAIRS.iter().enumerate() {
            let (Some(a), Some(b)) = (placed[i as usize], placed[j as usize]) else {
                continue;
            };
            // A difference of exactly `tolerance` is not a near tie; anything smaller is.
            let d = (a - b).abs();
            query.mask.set_bit(2 * p, d.x >= tolerance);
            query.mask.set_bit(2 * p + 1, d.y >= tolerance);
            query.code.set_bit(2 * p, a.x > b.x);
            query.code.set_bit(2 * p + 1, a.y > b.y);
        }
        query.code.lo &= query.mask.lo;
        query.code.hi &= query.mask.hi;
        query
    }

    /// The query that scores every bit of `feature`: a full sketch with no tolerance.
    pub fn exact(feature: Feature) -> Query {
        Query {
            code: feature,
            mask: Feature::ALL,
        }
    }

    /// The best possible score: the number of bits in the mask.
    pub fn max_score(&self) -> u32 {
        self.mask.count_ones()
    }

    /// True when no bit takes part: such a query returns no results.
    pub fn is_empty(&self) -> bool {
        self.max_score() == 0
    }

    /// The score of one feature: agreeing bits inside the mask.
    #[inline]
    pub fn score(&self, feature: Feature) -> u32 {
        self.code.agreement(feature, self.mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full_sketch() -> Sketch {
        std::array::from_fn(|i| Some(Vec2::new(i as f32 * 3.0, (i * i) as f32)))
    }

    #[test]
    fn full_sketch_masks_all_bits_and_scores_its_own_feature_fully() {
        let sketch = full_sketch();
        let q = Query::from_sketch(&sketch, &QueryOptions::default());
        assert_eq!(q.max_score(), 90);
        let points = std::array::from_fn(|i| sketch[i].unwrap_or_default());
        assert_eq!(q.score(Feature::from_points(&points)), 90);
    }

    #[test]
    fn mask_keeps_only_pairs_of_placed_joints() {
        let mut sketch: Sketch = [None; JOINT_COUNT];
        assert!(Query::from_sketch(&sketch, &QueryOptions::default()).is_empty());
        sketch[Joint::Neck.index()] = Some(Vec2::new(0.0, 0.0));
        assert!(Query::from_sketch(&sketch, &QueryOptions::default()).is_empty());
        sketch[Joint::Pelvis.index()] = Some(Vec2::new(1.0, 10.0));
        let q = Query::from_sketch(&sketch, &QueryOptions::default());
        assert_eq!(q.max_score(), 2);
        assert!(q.mask.bit(0) && q.mask.bit(1));
        // Pelvis (0) is right of and below the neck (1): both bits set.
        assert!(q.code.bit(0) && q.code.bit(1));
        // Four joints: 6 pairs, 12 bits.
        sketch[Joint::RightElbow.index()] = Some(Vec2::new(-3.0, 4.0));
        sketch[Joint::RightWrist.index()] = Some(Vec2::new(-5.0, 7.0));
        assert_eq!(
            Query::from_sketch(&sketch, &QueryOptions::default()).max_score(),
            12
        );
    }

    #[test]
    fn tolerance_masks_near_ties_relative_to_the_torso() {
        let mut sketch: Sketch = [None; JOINT_COUNT];
        sketch[Joint::Neck.index()] = Some(Vec2::new(0.0, 0.0));
        sketch[Joint::Pelvis.index()] = Some(Vec2::new(0.0, 100.0));
        // Ankles nearly level: 3 px apart vertically, 40 px horizontally.
        sketch[Joint::LeftAnkle.index()] = Some(Vec2::new(20.0, 200.0));
        sketch[Joint::RightAnkle.index()] = Some(Vec2::new(-20.0, 203.0));
        let strict = Query::from_sketch(&sketch, &QueryOptions { tolerance: 0.0 });
        let tolerant = Query::from_sketch(&sketch, &QueryOptions { tolerance: 0.05 });
        let p = crate::feature::pair_index(Joint::RightAnkle.index(), Joint::LeftAnkle.index())
            .unwrap_or(0);
        assert!(strict.mask.bit(2 * p + 1));
        assert!(!tolerant.mask.bit(2 * p + 1), "3 px < 5% of a 100 px torso");
        assert!(tolerant.mask.bit(2 * p), "40 px is not a tie");
        // Neck and pelvis share x exactly: masked out in x by any positive tolerance.
        assert!(!tolerant.mask.bit(0));
        assert!(tolerant.mask.bit(1));
        assert!(tolerant.max_score() < strict.max_score());
    }

    #[test]
    fn non_finite_joints_count_as_missing() {
        let mut sketch = full_sketch();
        sketch[3] = Some(Vec2::new(f32::NAN, 1.0));
        sketch[4] = Some(Vec2::new(f32::INFINITY, 1.0));
        let q = Query::from_sketch(&sketch, &QueryOptions { tolerance: 0.05 });
        assert_eq!(
            Query::from_sketch(&sketch, &QueryOptions::default()).max_score(),
            2 * 28
        );
        assert!(q.max_score() <= 2 * 28);
    }

    #[test]
    fn scale_falls_back_to_the_bounding_box() {
        let mut sketch: Sketch = [None; JOINT_COUNT];
        assert_eq!(sketch_scale(&sketch), None);
        sketch[Joint::LeftKnee.index()] = Some(Vec2::new(0.0, 0.0));
        assert_eq!(sketch_scale(&sketch), None);
        sketch[Joint::RightKnee.index()] = Some(Vec2::new(3.0, 4.0));
        assert_eq!(sketch_scale(&sketch), Some(5.0));
    }
}
