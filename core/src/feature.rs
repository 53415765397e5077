//! The 90-bit joint-order feature.
//!
//! Pairs `(i, j)` of joint indices with `i < j` are numbered `p = 0..45` in lexicographic order.
//! Bit `2p` is 1 when `x_i > x_j` and bit `2p + 1` is 1 when `y_i > y_j` (strict), in screen
//! coordinates (y down). Bits 0 to 63 live in [`Feature::lo`], bits 64 to 89 in the low bits of
//! [`Feature::hi`]. That layout is the contract between the database and every query.

use crate::joints::JOINT_COUNT;
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// Number of joint pairs.
pub const PAIR_COUNT: usize = JOINT_COUNT * (JOINT_COUNT - 1) / 2;
/// Number of bits in a feature, and the best possible score.
pub const BIT_COUNT: usize = 2 * PAIR_COUNT;
/// Mask of the bits of [`Feature::hi`] that are in use.
pub const HI_MASK: u32 = (1 << (BIT_COUNT - 64)) - 1;

/// The joint pairs in bit order.
pub const PAIRS: [(u8, u8); PAIR_COUNT] = {
    let mut pairs = [(0u8, 0u8); PAIR_COUNT];
    let mut p = 0;
    let mut i = 0;
    while i < JOINT_COUNT {
        let mut j = i + 1;
        while j < JOINT_COUNT {
            pairs[p] = (i as u8, j as u8);
            p += 1;
            j += 1;
        }
        i += 1;
    }
    pairs
};

/// The pair number of joints `i` and `j` (in either order), or `None` when `i == j`.
pub fn pair_index(i: usize, j: usize) -> Option<usize> {
    let (a, b) = if i < j { (i, j) } else { (j, i) };
    if a == b || b >= JOINT_COUNT {
        return None;
    }
    // Pairs before row a: sum_{r<a} (n-1-r); then offset within the row.
    Some(a * (2 * JOINT_COUNT - a - 1) / 2 + (b - a - 1))
}

/// The low 32 bits of `v` moved to the even bit positions (bit `k` to bit `2k`).
#[inline(always)]
fn spread_bits(v: u64) -> u64 {
    let mut x = v & 0xffff_ffff;
    x = (x | x << 16) & 0x0000_ffff_0000_ffff;
    x = (x | x << 8) & 0x00ff_00ff_00ff_00ff;
    x = (x | x << 4) & 0x0f0f_0f0f_0f0f_0f0f;
    x = (x | x << 2) & 0x3333_3333_3333_3333;
    (x | x << 1) & 0x5555_5555_5555_5555
}

/// 90 bits of joint order, or a mask over them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Feature {
    /// Bits 0 to 63.
    pub lo: u64,
    /// Bits 64 to 89 (the top 6 bits are always 0).
    pub hi: u32,
}

impl Feature {
    /// All 90 bits set.
    pub const ALL: Feature = Feature {
        lo: u64::MAX,
        hi: HI_MASK,
    };

    /// Bit `bit` (0..90).
    #[inline]
    pub fn bit(self, bit: usize) -> bool {
        if bit < 64 {
            self.lo >> bit & 1 == 1
        } else {
            self.hi >> (bit - 64) & 1 == 1
        }
    }

    /// Sets bit `bit` (0..90) to `value`.
    #[inline]
    pub fn set_bit(&mut self, bit: usize, value: bool) {
        if bit < 64 {
            self.lo = (self.lo & !(1 << bit)) | (u64::from(value) << bit);
        } else if bit < BIT_COUNT {
            let b = bit - 64;
            self.hi = (self.hi & !(1 << b)) | (u32::from(value) << b);
        }
    }

    /// The number of set bits.
    #[inline]
    pub fn count_ones(self) -> u32 {
        self.lo.count_ones() + self.hi.count_ones()
    }

    /// The number of bits inside `mask` where `self` and `other` agree.
    #[inline]
    pub fn agreement(self, other: Feature, mask: Feature) -> u32 {
        (!(self.lo ^ other.lo) & mask.lo).count_ones()
            + (!(self.hi ^ other.hi) & mask.hi & HI_MASK).count_ones()
    }

    /// The feature of ten projected joints (indexed by [`Joint::index`](crate::Joint::index)).
    #[inline]
    pub fn from_points(points: &[Vec2; JOINT_COUNT]) -> Feature {
        // This runs for every (pose, view) when a database loads (7 million times for the
        // whole staged library), so it is written for speed: each joint is compared with all
        // ten at once (a loop the compiler turns into vector compares and a mask), giving the
        // x and the y bits of its row of pairs; rows are concatenated in pair order, and the x
        // and y bits interleaved into the layout at the end.
        let xs: [f32; JOINT_COUNT] = points.map(|p| p.x);
        let ys: [f32; JOINT_COUNT] = points.map(|p| p.y);
        let (mut x_bits, mut y_bits, mut pair) = (0u64, 0u64, 0u32);
        for i in 0..JOINT_COUNT {
            let (mut x_row, mut y_row) = (0u32, 0u32);
            for j in 0..JOINT_COUNT {
                x_row |= u32::from(xs[i] > xs[j]) << j;
                y_row |= u32::from(ys[i] > ys[j]) << j;
            }
            // Bits j > i of row i are the pairs (i, j), in order.
            x_bits |= u64::from(x_row >> (i + 1)) << pair;
            y_bits |= u64::from(y_row >> (i + 1)) << pair;
            pair += (JOINT_COUNT - 1 - i) as u32;
        }
        Feature::from_order_bits(x_bits, y_bits)
    }

    /// The feature whose pair `p`'s x bit is bit `p` of `x_bits` and whose y bit is bit `p` of
    /// `y_bits` (pairs in [`PAIRS`] order): the two interleaved into the layout.
    #[inline(always)]
    pub(crate) fn from_order_bits(x_bits: u64, y_bits: u64) -> Feature {
        let interleave = |x: u64, y: u64| spread_bits(x) | spread_bits(y) << 1;
        Feature {
            lo: interleave(x_bits & 0xffff_ffff, y_bits & 0xffff_ffff),
            hi: interleave(x_bits >> 32, y_bits >> 32) as u32,
        }
    }

    /// The feature with left and right swapped as a mirror image would swap them: joints are
    /// renamed to their mirrored counterparts and x is negated. Used for mirrored matching.
    pub fn from_points_mirrored(points: &[Vec2; JOINT_COUNT]) -> Feature {
        let mirrored: [Vec2; JOINT_COUNT] = std::array::from_fn(|i| {
            let source = crate::Joint::ALL[i].mirrored().index();
            Vec2::new(-points[source].x, points[source].y)
        });
        Feature::from_points(&mirrored)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The layout as the paper states it, pair by pair: the reference for `from_points`.
    fn from_points_pair_by_pair(points: &[Vec2; JOINT_COUNT]) -> Feature {
        let mut f = Feature::default();
        for (p, &(i, j)) in PAIRS.iter().enumerate() {
            let (a, b) = (points[i as usize], points[j as usize]);
            f.set_bit(2 * p, a.x > b.x);
            f.set_bit(2 * p + 1, a.y > b.y);
        }
        f
    }

    #[test]
    fn from_points_matches_the_pair_by_pair_layout() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..5000 {
            let points: [Vec2; JOINT_COUNT] = std::array::from_fn(|_| {
                // Few distinct values, so that ties are common; now and then NaN or infinite.
                let value = |r: u64| match r % 23 {
                    0 => f32::NAN,
                    1 => f32::INFINITY,
                    2 => f32::NEG_INFINITY,
                    _ => (r % 7) as f32 - 3.0 + if case % 2 == 0 { 0.0 } else { 0.25 },
                };
                Vec2::new(value(next()), value(next()))
            });
            assert_eq!(
                Feature::from_points(&points),
                from_points_pair_by_pair(&points),
                "{points:?}"
            );
        }
    }

    #[test]
    fn pairs_are_lexicographic_and_indexed_consistently() {
        assert_eq!(PAIRS[0], (0, 1));
        assert_eq!(PAIRS[8], (0, 9));
        assert_eq!(PAIRS[9], (1, 2));
        assert_eq!(PAIRS[44], (8, 9));
        for (p, &(i, j)) in PAIRS.iter().enumerate() {
            assert!(i < j);
            assert_eq!(pair_index(i.into(), j.into()), Some(p));
            assert_eq!(pair_index(j.into(), i.into()), Some(p));
        }
        assert_eq!(pair_index(3, 3), None);
    }

    /// A hand-made figure: joint k at (k, 10 - k) except pelvis (0) far right and low.
    #[test]
    fn bits_follow_the_layout_on_a_hand_made_figure() {
        let mut pts = [Vec2::ZERO; JOINT_COUNT];
        for (k, p) in pts.iter_mut().enumerate() {
            *p = Vec2::new(k as f32, 10.0 - k as f32);
        }
        pts[0] = Vec2::new(100.0, 100.0);
        let f = Feature::from_points(&pts);
        // Pair 0 is (pelvis, neck): pelvis is right of and below the neck: both bits set.
        assert!(f.bit(0) && f.bit(1));
        // Pair 9 is (neck, right_elbow): neck x=1 < 2, neck y=9 > 8.
        assert!(!f.bit(18) && f.bit(19));
        // The last pair (8, 9): x 8 < 9, y 2 > 1: bit 88 clear, bit 89 set.
        assert!(!f.bit(88) && f.bit(89));
        assert_eq!(f.hi & !HI_MASK, 0);
        // Count: pelvis pairs set both bits (18), the rest set exactly the y bit (36).
        assert_eq!(f.count_ones(), 18 + 36);
    }

    #[test]
    fn equal_coordinates_set_no_bit() {
        let f = Feature::from_points(&[Vec2::splat(3.0); JOINT_COUNT]);
        assert_eq!(f, Feature::default());
    }

    #[test]
    fn agreement_counts_only_inside_the_mask() {
        let a = Feature { lo: 0b1010, hi: 1 };
        let b = Feature { lo: 0b0110, hi: 0 };
        assert_eq!(a.agreement(b, Feature::ALL), 90 - 3);
        assert_eq!(a.agreement(b, Feature { lo: 0b1111, hi: 0 }), 2);
        assert_eq!(a.agreement(a, Feature::default()), 0);
    }

    #[test]
    fn mirrored_feature_of_a_mirrored_figure_is_the_original() {
        let pts: [Vec2; JOINT_COUNT] = std::array::from_fn(|i| {
            Vec2::new((i * 7 % 10) as f32, (i * 3 % 10) as f32 + 0.5 * i as f32)
        });
        let mirrored_figure: [Vec2; JOINT_COUNT] = std::array::from_fn(|i| {
            let s = crate::Joint::ALL[i].mirrored().index();
            Vec2::new(-pts[s].x, pts[s].y)
        });
        assert_eq!(
            Feature::from_points_mirrored(&mirrored_figure),
            Feature::from_points(&pts)
        );
    }

    fn separated_figure() -> impl Strategy<Value = [Vec2; JOINT_COUNT]> {
        // Distinct coordinates on a grid of step 1 keep every pair well separated on both axes.
        (
            Just(()),
            proptest::collection::vec(0u32..1000, 2 * JOINT_COUNT),
        )
            .prop_map(|(_, v)| {
                std::array::from_fn(|i| {
                    Vec2::new(v[2 * i] as f32 * 1.01, v[2 * i + 1] as f32 * 0.99)
                })
            })
    }

    proptest! {
        #[test]
        fn invariant_under_translation_and_positive_scale(
            pts in separated_figure(),
            dx in -1e4f32..1e4,
            dy in -1e4f32..1e4,
            scale in 0.01f32..100.0,
        ) {
            let moved: [Vec2; JOINT_COUNT] =
                std::array::from_fn(|i| pts[i] * scale + Vec2::new(dx, dy));
            // Separation of at least ~1 unit survives the transform at f32 precision only when
            // the pair is not tied; ties stay ties (equal inputs give equal outputs).
            let f = Feature::from_points(&pts);
            let g = Feature::from_points(&moved);
            prop_assert_eq!(f, g);
        }
    }
}
