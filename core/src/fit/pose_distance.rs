//! How far apart two poses are, and the diversity rule that keeps near-identical results
//! (the same moment of a trial, or the same pose by joint distance) from filling the list.

use super::{FittedHit, RerankOptions};
use crate::db::Database;
use crate::joints::{JOINT_COUNT, Joint};
use glam::Vec3;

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
    pose[Joint::Neck.index()].length().max(1e-3)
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

/// A growing set of poses no two of which are near-identical by the diversity rule: the same
/// pose, the same moment of a trial (frames closer than `min_frame_gap`), or closer than
/// `min_pose_distance`. [`diversify`] grows it in fit order; the fill
/// ([`super::affine_pool::affine_fill`]) in residual order, before any pose is fitted, to pick
/// poses that can become results of their own.
pub(super) struct Distinct<'a> {
    db: &'a Database,
    min_frame_gap: u32,
    min_pose_distance: f32,
    kept: Vec<u32>,
    /// The frames kept of each trial (by the trial's address in the database).
    frames_of_trial: std::collections::HashMap<usize, Vec<u32>>,
}

impl<'a> Distinct<'a> {
    /// An empty set with `options`' diversity rule.
    pub(super) fn new(db: &'a Database, options: &RerankOptions) -> Distinct<'a> {
        Distinct {
            db,
            min_frame_gap: options.min_frame_gap,
            min_pose_distance: options.min_pose_distance,
            kept: Vec::new(),
            frames_of_trial: std::collections::HashMap::new(),
        }
    }

    /// Adds `pose` when it is not near-identical to any pose of the set (the set's pose first
    /// in the distance); returns whether it was added. A pose the database does not have is
    /// never added.
    pub(super) fn admit(&mut self, pose: u32) -> bool {
        let Some(p) = self.db.pose(pose) else {
            return false;
        };
        // A trial is known by its place in the database.
        let trial = std::ptr::from_ref(p.trial) as usize;
        if let Some(frames) = self.frames_of_trial.get(&trial)
            && frames
                .iter()
                .any(|&f| f.abs_diff(p.frame) < self.min_frame_gap)
        {
            return false;
        }
        if self.kept.contains(&pose) {
            return false;
        }
        if self.min_pose_distance > 0.0
            && self.kept.iter().any(|&k| {
                self.db.pose(k).is_some_and(|other| {
                    pose_distance_below(other.joints, p.joints, self.min_pose_distance)
                })
            })
        {
            return false;
        }
        self.kept.push(pose);
        self.frames_of_trial.entry(trial).or_default().push(p.frame);
        true
    }
}

/// The best `options.k` of fitted candidates (best first) such that no two are near-identical.
pub(super) fn diversify(
    db: &Database,
    fitted: Vec<FittedHit>,
    options: &RerankOptions,
) -> Vec<FittedHit> {
    diversify_onto(
        db,
        Vec::with_capacity(options.k.min(fitted.len())),
        fitted,
        options,
    )
}

/// [`diversify`] after the results `kept`: appends candidates of `fitted` (best first) that
/// are near-identical to none of `kept` or of those appended before them, up to `options.k`
/// results in all.
pub(super) fn diversify_onto(
    db: &Database,
    mut kept: Vec<FittedHit>,
    fitted: Vec<FittedHit>,
    options: &RerankOptions,
) -> Vec<FittedHit> {
    let mut set = Distinct::new(db, options);
    for result in &kept {
        set.admit(result.hit.pose);
    }
    for candidate in fitted {
        if kept.len() >= options.k {
            break;
        }
        // (The same pose can come from both readings of a mirrored search.)
        if set.admit(candidate.hit.pose) {
            kept.push(candidate);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_database;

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
