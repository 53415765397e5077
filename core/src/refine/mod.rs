//! Refinement: bend a found pose into the pose that was drawn.
//!
//! The search returns stored poses as they were captured, and a drawing is rarely exactly one of
//! them. For a result, this module finds joint angles of the result's own skeleton that put its
//! placed joints, seen from the result's fitted camera, on the sketch, while staying as close to
//! the captured pose as that allows: the library is the prior, not the ceiling.
//!
//! # The problem
//! * **Unknowns**: the rotational channels of every bone on a path from the root to a placed
//!   joint's site, and the root's orientation. Bones whose captured values never move
//!   ([`Range::Fixed`], CMU's clavicles) keep them; so does a bone whose captured values lie
//!   outside its own range (which a database's own pose never does). Bone lengths never change:
//!   this is forward kinematics, not moving points.
//! * **Objective**: the mean squared 2D distance of the placed joints to the sketch (in units of
//!   the sketch's scale, [`sketch_scale`]), after the best similarity (the camera's in-plane
//!   turn, scale and shift, refitted in closed form at every step); plus, for every drawn stick
//!   bone whose two joints are placed, [`RefineOptions::direction_weight`] times the squared
//!   distance from the drawn bone to the drawn bone turned onto the pose's direction (a drawn
//!   bone's direction survives its wrong length, which its end's position does not); plus
//!   [`RefineOptions::depth_weight`] times the placed joints' squared change of depth; plus
//!   [`RefineOptions::pull_weight`] times the squared change of every solved channel (radians)
//!   from its captured value.
//! * **Ranges** ([`crate::ranges`]): a hinge stays within its range, a ball joint's bone stays
//!   in a direction cell the captures visited and within that cell's twists, and no bone turns
//!   more than [`RefineOptions::max_change_deg`] from its captured rotation.
//! * **Frame**: the refined joints are in the captured pose's frame (its stored facing turn
//!   removed, its pelvis at the origin), so the fitted camera still applies; a refined pose is
//!   never turned again by its own facing.
//!
//! # The method
//! Levenberg–Marquardt with analytic Jacobians (`solver`): a rotation of channel `j` of a bone
//! moves every point `x` below it by `ω_j × (x − start)`, with `ω_j` the channel's axis in the
//! world (the parent's rotation, the bone's axis frame `C` and the channels applied after `j`,
//! applied to the channel's own axis). A step that leaves a range is projected back: a hinge is
//! clamped, a bone past the largest change is pulled back along its step, and a ball joint that
//! leaves the seen cells keeps its previous value. Each step's damped normal equations are
//! solved by a Cholesky factorisation that keeps the skeleton's sparsity: two channels are
//! coupled only when one bone lies on the other's path to a placed joint, so with children
//! eliminated before parents only each row's envelope is factored. Iterations are capped
//! ([`RefineOptions::max_iterations`]); the result is deterministic, never NaN, and never worse
//! than the captured pose by the objective.
//!
//! The captured pose's reading of depth is kept, because the solver starts from it and the pull
//! holds it: ten diverse results stay ten different readings of one drawing.

mod solver;

use crate::align::Similarity;
use crate::columns::AFFINE_MIN_JOINTS;
use crate::db::Database;
use crate::fit::FittedHit;
use crate::joints::JOINT_COUNT;
use crate::query::{Sketch, sides_swapped, sketch_scale};
use crate::ranges::Range;
use crate::skeleton::Skeleton;
use crate::view::View;
use glam::Vec3;

/// Settings of the refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// Weight of the pull of every solved channel toward its captured value, per squared
    /// radian, against the mean squared 2D error in units of the sketch's scale.
    pub pull_weight: f32,
    /// No bone (nor the root) turns more than this from its captured rotation, degrees.
    pub max_change_deg: f32,
    /// Weight of keeping each placed joint's depth along the camera's axis where the captured
    /// pose has it, against its 2D error (both in units of the sketch's scale): the drawing
    /// says nothing about depth, so the captured reading of it should stay.
    pub depth_weight: f32,
    /// Weight of turning each drawn stick bone whose two joints are placed onto its drawn
    /// direction, against the 2D error of its joints: a drawn bone's direction survives the
    /// drawing's errors of length, which its joints' positions do not.
    pub direction_weight: f32,
    /// Solver iterations at most.
    pub max_iterations: u32,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            pull_weight: 0.02,
            max_change_deg: 45.0,
            depth_weight: 1.0,
            direction_weight: 1.0,
            max_iterations: 3,
        }
    }
}

/// Why a pose was left as captured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NotRefined {
    /// Too few joints are placed to fix a camera and a pose.
    #[error("{placed} joints placed; refinement needs {needed}")]
    TooFewJoints {
        /// Joints placed.
        placed: usize,
        /// Joints needed ([`AFFINE_MIN_JOINTS`]).
        needed: usize,
    },
    /// The placed joints lie on one point or one line.
    #[error("the placed joints lie on one line")]
    DegenerateSketch,
    /// The pose's channels do not fit its skeleton, or are not finite.
    #[error("the pose's channels do not fit its skeleton")]
    BadPose,
    /// Nothing the placed joints depend on may move.
    #[error("no joint the sketch places can move")]
    NothingToSolve,
}

/// A pose after refinement (or as captured, when it was not refined).
#[derive(Clone, Debug, PartialEq)]
pub struct RefinedPose {
    /// Every channel value (radians, metres), in the skeleton's channel order.
    pub channels: Vec<f32>,
    /// The ten joints in the captured pose's frame (pelvis at the origin, the captured facing
    /// turn removed), metres.
    pub joints: [Vec3; JOINT_COUNT],
    /// Mean distance of the placed joints to the sketch through the fitted view and the best
    /// similarity, in units of the sketch's scale (as [`crate::fit::ViewFit::error`]).
    pub fit_error: f32,
    /// Maps [`View::project`] of [`joints`](Self::joints) onto the sketch.
    pub overlay: Similarity,
    /// The largest change of a solved bone (or the root): the angle of
    /// `M_captured⁻¹ · M_refined`, degrees.
    pub max_change_deg: f32,
    /// The mean change over the solved bones and the root, degrees.
    pub mean_change_deg: f32,
    /// The change of every solved bone (and the root), in the solver's order: bones children
    /// first, the root last.
    pub changes: Vec<BoneChange>,
    /// Solver iterations taken.
    pub iterations: u32,
}

/// How far one solved bone turned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneChange {
    /// The bone's index, or `None` for the root's orientation.
    pub bone: Option<u16>,
    /// The angle of `M_captured⁻¹ · M_refined`, degrees.
    pub change_deg: f32,
}

/// The outcome of refining one pose: always a pose to show, and why it was not refined when
/// it was not.
#[derive(Clone, Debug, PartialEq)]
pub struct Refinement {
    /// The refined pose, or the captured one with [`not_refined`](Self::not_refined) set.
    pub pose: RefinedPose,
    /// Why the pose was left as captured; `None` when it was refined.
    pub not_refined: Option<NotRefined>,
}

/// One stored pose, with what the refinement needs of it.
#[derive(Clone, Copy, Debug)]
pub struct CapturedPose<'a> {
    /// Its skeleton.
    pub skeleton: &'a Skeleton,
    /// Its channel values (radians, metres).
    pub channels: &'a [f32],
    /// The facing turn the database removed (radians, [`Skeleton::facing_yaw`]).
    pub yaw: f32,
    /// The range of each bone, by bone index ([`crate::ranges::JointRanges::of_skeleton`]);
    /// `None` for a bone with none (then only the largest change bounds it).
    pub ranges: &'a [Option<&'a Range>],
}

/// Refines `pose` so that its joints, seen through `view` (the fitted camera), lie on the
/// placed joints of `sketch`. See the [module docs](self).
pub fn refine(
    pose: &CapturedPose<'_>,
    view: View,
    sketch: &Sketch,
    options: &RefineOptions,
) -> Refinement {
    let unrefined = |reason| Refinement {
        pose: solver::captured(pose, view, sketch),
        not_refined: Some(reason),
    };
    if pose.channels.len() != pose.skeleton.channel_count()
        || pose.channels.iter().any(|v| !v.is_finite())
        || !pose.yaw.is_finite()
    {
        return unrefined(NotRefined::BadPose);
    }
    let placed = sketch.iter().flatten().filter(|p| p.is_finite()).count();
    if placed < AFFINE_MIN_JOINTS {
        return unrefined(NotRefined::TooFewJoints {
            placed,
            needed: AFFINE_MIN_JOINTS,
        });
    }
    if is_degenerate(sketch) {
        return unrefined(NotRefined::DegenerateSketch);
    }
    match solver::solve(pose, view, sketch, options) {
        Some(refined) => Refinement {
            pose: refined,
            not_refined: None,
        },
        None => unrefined(NotRefined::NothingToSolve),
    }
}

/// Refines a result of the search against the sketch it was found for: its stored pose, its
/// fitted view, and the sketch with its sides swapped when the hit matched that way
/// ([`FittedHit::mirrored`]). `None` when the database does not have the pose.
pub fn refine_hit(
    db: &Database,
    hit: &FittedHit,
    sketch: &Sketch,
    options: &RefineOptions,
) -> Option<Refinement> {
    refine_stored(
        db,
        hit.hit.pose,
        hit.fit.view,
        hit.mirrored,
        sketch,
        options,
    )
}

/// Refines pose `id` of the database seen through `view` against `sketch`, or against the
/// sketch with its sides swapped when `mirrored` (as [`refine_hit`] does for a hit): for a
/// pose that is not a result of the search, such as one the artist keeps selected while the
/// drawing changes. `None` when the database does not have the pose.
pub fn refine_stored(
    db: &Database,
    id: u32,
    view: View,
    mirrored: bool,
    sketch: &Sketch,
    options: &RefineOptions,
) -> Option<Refinement> {
    let skeleton = db.skeleton_of(id)?;
    let channels = db.channels(id)?;
    let yaw = db.pose(id)?.yaw;
    let ranges = db.bone_ranges(id)?;
    let sketch = if mirrored {
        sides_swapped(sketch)
    } else {
        *sketch
    };
    let pose = CapturedPose {
        skeleton,
        channels: &channels,
        yaw,
        ranges: &ranges,
    };
    Some(refine(&pose, view, &sketch, options))
}

/// How many of a query's first results the app refines (its first ten thumbnails): more would
/// cost more than the query itself. (`kamae-builder query` with `"refine": true` bends every
/// result it returns, as it is asked to.)
pub const REFINED_RESULT_COUNT: usize = 10;

/// [`refine_hit`] for each of the first `count` hits, on the calling thread's rayon pool (two
/// cores halve it), in the hits' order; a hit whose pose the database lacks gets `None`.
pub fn refine_hits(
    db: &Database,
    hits: &[FittedHit],
    sketch: &Sketch,
    options: &RefineOptions,
    count: usize,
) -> Vec<Option<Refinement>> {
    use rayon::prelude::*;
    let first = hits.get(..count.min(hits.len())).unwrap_or(hits);
    // One hit per task: refinements differ in cost (a sketch that leaves the ranges takes more
    // steps), so halves of the list would leave one core idle.
    first
        .par_iter()
        .with_max_len(1)
        .map(|hit| {
            crate::yielding::yield_point();
            refine_hit(db, hit, sketch, options)
        })
        .collect()
}

/// True when the placed joints lie on one point or one line: the smaller spread of their
/// second moments is under a ten-thousandth of the larger.
fn is_degenerate(sketch: &Sketch) -> bool {
    let Some(scale) = sketch_scale(sketch) else {
        return true;
    };
    let points: Vec<glam::DVec2> = sketch
        .iter()
        .flatten()
        .filter(|p| p.is_finite())
        .map(|p| (*p / scale).as_dvec2())
        .collect();
    if points.len() < 2 {
        return true;
    }
    let mean = points.iter().sum::<glam::DVec2>() / points.len() as f64;
    let (mut xx, mut xy, mut yy) = (0.0f64, 0.0f64, 0.0f64);
    for p in &points {
        let d = *p - mean;
        xx += d.x * d.x;
        xy += d.x * d.y;
        yy += d.y * d.y;
    }
    let half_trace = 0.5 * (xx + yy);
    let spread = (0.25 * (xx - yy) * (xx - yy) + xy * xy).sqrt();
    let (small, large) = (half_trace - spread, half_trace + spread);
    !(large > 1e-12 && small > 1e-4 * large)
}

#[cfg(test)]
mod tests;
