//! Simulated artists: the query poses taken from the source trials and the sketches drawn of
//! them, as the [protocol](super) says.

#[cfg(doc)]
use super::BONE_CHANGE;
use super::{JITTERS, SKETCH_TORSO_PX};
use glam::{Vec2, Vec3};
use kamae_core::joints::{INPUT_ORDER, JOINT_COUNT, Joint, STICK_BONES};
use kamae_core::query::Sketch;
use kamae_core::skeleton::{Skeleton, normalised_joints};
use kamae_core::synthetic::SplitMix64;
use kamae_core::view::View;

/// One pose of a source trial, ready to be drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct QueryPose {
    /// Index of the trial in the database the query is meant for.
    pub trial: u16,
    /// AMC frame number.
    pub frame: u32,
    /// Ten joints, metres, pelvis at the origin, facing +z.
    pub joints: [Vec3; JOINT_COUNT],
}

/// How a simulated artist drew one query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drawing {
    /// The camera.
    pub view: View,
    /// Jitter, fraction of the torso length.
    pub jitter: f32,
    /// Joints placed (first n of the input order).
    pub placed: usize,
    /// Largest relative change of a drawn bone's length ([`BONE_CHANGE`] in the protocol).
    pub bone_change: f32,
}

/// Draws a pose as the protocol says; `rng` supplies the bone changes and the jitter.
pub fn simulate_sketch(
    joints: &[Vec3; JOINT_COUNT],
    drawing: &Drawing,
    rng: &mut SplitMix64,
) -> Sketch {
    // Change bone lengths along the stick tree, rooted at the neck; STICK_BONES lists parents
    // before children, so each child follows its already-moved parent.
    let mut drawn = *joints;
    for &(parent, child) in &STICK_BONES {
        let factor = 1.0 + rng.range(-drawing.bone_change, drawing.bone_change);
        let bone = joints[child.index()] - joints[parent.index()];
        drawn[child.index()] = drawn[parent.index()] + bone * factor;
    }
    let camera = drawing.view.camera();
    let mut points: [Vec2; JOINT_COUNT] = drawn.map(|j| camera.project(j));
    let torso = points[Joint::Neck.index()]
        .distance(points[Joint::Pelvis.index()])
        .max(1e-4);
    let scale = SKETCH_TORSO_PX / torso;
    for p in &mut points {
        *p = *p * scale + Vec2::new(400.0, 300.0);
    }
    let sigma = drawing.jitter * SKETCH_TORSO_PX;
    let mut sketch: Sketch = [None; JOINT_COUNT];
    for joint in INPUT_ORDER.iter().take(drawing.placed) {
        let noise = Vec2::new(gaussian(rng), gaussian(rng)) * sigma;
        sketch[joint.index()] = Some(points[joint.index()] + noise);
    }
    sketch
}

fn gaussian(rng: &mut SplitMix64) -> f32 {
    // Box-Muller.
    let u1 = rng.next_f32().max(1e-7);
    let u2 = rng.next_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A random camera by the protocol.
pub fn random_view(rng: &mut SplitMix64) -> View {
    View {
        azimuth_deg: rng.range(0.0, 360.0),
        elevation_deg: rng.range(-30.0, 30.0),
        roll_deg: rng.range(-10.0, 10.0),
    }
}

/// The camera and sketch of query `q` in the cell of jitter `JITTERS[ji]` and `placed` joints:
/// the same camera and bone changes for every joint count of a query, and the same sketch for
/// every method.
pub fn query_sketch(
    pose: &QueryPose,
    q: usize,
    ji: usize,
    placed: usize,
    seed: u64,
    bone_change: f32,
) -> (View, Sketch) {
    let mut rng =
        SplitMix64::new(seed ^ (q as u64).wrapping_mul(0x9e37_79b9) ^ ((ji as u64) << 40));
    let view = random_view(&mut rng);
    let jitter = JITTERS.get(ji).copied().unwrap_or(0.0);
    let sketch = simulate_sketch(
        &pose.joints,
        &Drawing {
            view,
            jitter,
            placed,
            bone_change,
        },
        &mut rng,
    );
    (view, sketch)
}

/// Samples `count` query poses uniformly over every frame of `trials` (trial index in the
/// database, skeleton, frames of channel values).
pub fn sample_query_poses(
    sources: &[(u16, &Skeleton, &crate::acclaim::Motion)],
    count: usize,
    seed: u64,
) -> Vec<QueryPose> {
    let total: u64 = sources.iter().map(|(_, _, m)| m.len() as u64).sum();
    if total == 0 {
        return Vec::new();
    }
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .filter_map(|_| {
            let mut pick = rng.below(total);
            for &(trial, skeleton, motion) in sources {
                let n = motion.len() as u64;
                if pick < n {
                    let frame = motion.frame_numbers().get(pick as usize).copied()?;
                    let channels = motion.frame(pick as usize)?;
                    let posed = skeleton.pose(channels);
                    let yaw = skeleton.facing_yaw(&posed);
                    return Some(QueryPose {
                        trial,
                        frame,
                        joints: normalised_joints(skeleton, &posed, yaw),
                    });
                }
                pick -= n;
            }
            None
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::BONE_CHANGE;
    use kamae_core::synthetic::random_database;

    #[test]
    fn sketches_are_scaled_to_the_torso_and_partial_input_keeps_the_first_joints() {
        let db = random_database(3, 2);
        let pose = db
            .pose(1)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        let mut rng = SplitMix64::new(9);
        let view = View::new(0.0, 0.0);
        // Front view without jitter: 2D bone lengths are the 3D ones scaled, times the change.
        let sketch = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.0,
                placed: 10,
                bone_change: BONE_CHANGE,
            },
            &mut rng,
        );
        let s: [Vec2; JOINT_COUNT] = std::array::from_fn(|j| sketch[j].unwrap_or_default());
        assert_eq!(
            s[Joint::Neck.index()]
                .distance(s[Joint::Pelvis.index()])
                .round(),
            SKETCH_TORSO_PX
        );
        let partial = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.05,
                placed: 6,
                bone_change: BONE_CHANGE,
            },
            &mut rng,
        );
        assert_eq!(partial.iter().flatten().count(), 6);
        assert!(partial[Joint::LeftKnee.index()].is_none());
    }
}
