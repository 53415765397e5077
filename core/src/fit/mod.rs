//! A continuous fit of the view: re-ranking bit-score candidates by how well they really match
//! the sketch.
//!
//! The bit search compares against a fixed set of views, and a sketch drawn from any other
//! camera rarely matches one exactly. For each candidate, this module finds the scaled
//! orthographic camera that best explains the placed joints: the camera direction (azimuth,
//! elevation) by a short pattern search, and for each direction the in-plane rotation (roll),
//! scale and translation in closed form
//! ([`fit_similarity`](crate::align::fit_similarity)). The residual is the mean distance
//! between sketch and fitted joints in units of the sketch's scale; the fitted view is where
//! the app opens the 3D figure. The candidates are ordered by that distance once each drawn
//! bone may have its own length (`drawn_lengths`): artists get proportions wrong, and a pose
//! that happens to share a drawing's wrong proportions should not beat the pose drawn.
//!
//! The candidates come from two places. The bit search ranks poses by their best stored view,
//! so it misses a pose drawn from between the views; [`affine_pool`] ranks *every* pose by how
//! well any affine camera (a 2×3 projection, which includes every orthographic view) explains
//! the sketch, in closed form and with no view at all, using columns of joints laid out for
//! vector arithmetic ([`crate::columns::JointColumns`], the kernel in [`crate::kernels`]). The two
//! pools together find the drawn pose far more often than either (EVALUATION.md).
//!
//! # Where things are
//! * `view_fit`: [`fit_view`], the camera of one pose.
//! * `affine_pool`: [`affine_pool`] and [`affine_residuals`], every pose ranked by its best
//!   affine camera.
//! * `drawn_lengths`: the fit error with the drawing's bone lengths free, which orders the
//!   results ([`RerankOptions::bone_length_prior`]).
//! * `pose_distance`: [`pose_distance`] and the diversity rule.
//! * `rerank`: [`rerank`] and [`search_and_rerank`], which put the others together.
//! * here: the settings ([`RerankOptions`]) and the results ([`FittedHit`]).

mod affine_pool;
mod drawn_lengths;
mod pose_distance;
mod rerank;
mod view_fit;

pub use affine_pool::{affine_pool, affine_pool_with_kernel, affine_residuals};
pub use pose_distance::pose_distance;
pub use rerank::{rerank, search_and_rerank};
pub use view_fit::{MAX_ELEVATION_DEG, ViewFit, fit_view};

use crate::search::Hit;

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
    /// How the results are ordered. `Some(prior)`: by the fit error left once each stick bone
    /// of the drawing may have its own length, with `prior` times the square of its relative
    /// change as its cost (in the sketch's squared units; `drawn_lengths`), because artists
    /// get proportions wrong. `None`: by the plain fit error ([`ViewFit::error`]).
    pub bone_length_prior: Option<f32>,
}

/// The weight on a drawn bone's change of length in the product's ordering
/// ([`RerankOptions::bone_length_prior`]), chosen by `kamae-builder eval` (EVALUATION.md,
/// "Ordering by the drawn lengths").
pub const BONE_LENGTH_PRIOR: f32 = 3.0;

/// The product's configuration, chosen by `kamae-builder eval` (EVALUATION.md): the bit
/// search's best 50 poses screened and fitted, plus the 100 best of all poses by the affine
/// residual, then diversity, ordered by the fit with the drawn bones' lengths free; 20
/// results.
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
            bone_length_prior: Some(BONE_LENGTH_PRIOR),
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
    /// The error the results are ordered by: `fit.error`, or with
    /// [`RerankOptions::bone_length_prior`] the fit error left once the drawing's bone lengths
    /// are refitted (never more than a little above `fit.error`, and often far below it).
    pub rank_error: f32,
}

/// Sketches for the fit's tests, in the canvas pixels an artist's drawing has.
#[cfg(test)]
mod test_sketch {
    use crate::db::Database;
    use crate::joints::JOINT_COUNT;
    use crate::query::Sketch;
    use crate::view::View;
    use glam::Vec2;

    /// [`crate::synthetic::traced_sketch`] of every joint, in pixels: 240 a metre, the origin
    /// at (400, 300).
    pub(super) fn traced_in_pixels(db: &Database, pose: u32, view: &View) -> Sketch {
        crate::synthetic::traced_sketch(db, pose, view, JOINT_COUNT)
            .map(|point| point.map(|p| p * 240.0 + Vec2::new(400.0, 300.0)))
    }
}
