#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::*;
use crate::db::Database;
use crate::joints::Joint;
use crate::skeleton::normalised_joints;
use crate::synthetic::{SplitMix64, random_database};
use glam::Vec2;

/// A database, and one of its poses with its skeleton, channels and ranges.
struct Fixture {
    db: Database,
    id: u32,
}

impl Fixture {
    fn new(id: u32) -> Fixture {
        Fixture {
            db: random_database(400, 11),
            id,
        }
    }

    fn with_pose<T>(&self, f: impl FnOnce(&CapturedPose<'_>) -> T) -> T {
        let skeleton = self.db.skeleton_of(self.id).unwrap();
        let channels = self.db.channels(self.id).unwrap();
        let ranges = self.db.ranges().of_skeleton(skeleton);
        let pose = CapturedPose {
            skeleton,
            channels: &channels,
            yaw: self.db.pose(self.id).unwrap().yaw,
            ranges: &ranges,
        };
        f(&pose)
    }

    /// The sketch of the pose's channels bent by `bend` (radians, added to every rotation of
    /// the named bones), seen from `view`, in pixels (240 a metre).
    fn bent_sketch(&self, view: View, bend: &[(&str, f32)]) -> Sketch {
        let skeleton = self.db.skeleton_of(self.id).unwrap();
        let mut channels = self.db.channels(self.id).unwrap();
        let starts = skeleton.bone_channel_starts();
        for (name, by) in bend {
            let b = skeleton.bones.iter().position(|b| b.name == *name).unwrap();
            for (k, dof) in skeleton.bones[b].dofs.iter().enumerate() {
                if dof.is_rotation() {
                    channels[starts[b] + k] += by;
                }
            }
        }
        let yaw = self.db.pose(self.id).unwrap().yaw;
        let joints = normalised_joints(skeleton, &skeleton.pose(&channels), yaw);
        let camera = view.camera();
        joints.map(|j| Some(camera.project(j) * 240.0 + Vec2::new(400.0, 300.0)))
    }
}

fn every_solved_bone_is_in_range(pose: &CapturedPose<'_>, refined: &RefinedPose) -> bool {
    let starts = pose.skeleton.bone_channel_starts();
    pose.skeleton
        .bones
        .iter()
        .zip(pose.ranges)
        .zip(&starts)
        .all(|((bone, range), &start)| {
            let values = &refined.channels[start..start + bone.dofs.len()];
            match range {
                Some(Range::Fixed) => values == &pose.channels[start..start + bone.dofs.len()],
                Some(r) => r.allows(bone, values),
                None => true,
            }
        })
}

#[test]
fn a_bent_arm_is_followed_and_the_ranges_hold() {
    let view = View::new(30.0, 10.0);
    let fixture = Fixture::new(17);
    let sketch = fixture.bent_sketch(view, &[("rhumerus", 0.25), ("rradius", -0.2)]);
    let options = RefineOptions::default();
    fixture.with_pose(|pose| {
        let before = solver::captured(pose, view, &sketch);
        let after = refine(pose, view, &sketch, &options);
        assert_eq!(after.not_refined, None);
        let refined = &after.pose;
        assert!(
            refined.fit_error < 0.5 * before.fit_error,
            "{} -> {}",
            before.fit_error,
            refined.fit_error
        );
        assert!(refined.max_change_deg > 1.0, "{}", refined.max_change_deg);
        assert!(refined.max_change_deg <= options.max_change_deg + 0.01);
        assert!(refined.mean_change_deg <= refined.max_change_deg);
        assert!(every_solved_bone_is_in_range(pose, refined));
        // The joints are the forward kinematics of the channels, in the captured frame.
        let again = normalised_joints(
            pose.skeleton,
            &pose.skeleton.pose(&refined.channels),
            pose.yaw,
        );
        for (a, b) in again.iter().zip(&refined.joints) {
            assert!(a.abs_diff_eq(*b, 1e-5), "{a} {b}");
        }
        assert_eq!(refined.joints[Joint::Pelvis.index()], Vec3::ZERO);
        // Its fit error is the overlay's: the mean distance to the sketch over the torso.
        let scale = crate::query::sketch_scale(&sketch).unwrap();
        let mean_px = (0..JOINT_COUNT)
            .map(|j| {
                refined
                    .overlay
                    .apply(view.camera().project(refined.joints[j]))
                    .distance(sketch[j].unwrap())
            })
            .sum::<f32>()
            / JOINT_COUNT as f32;
        assert!(
            (mean_px / scale - refined.fit_error).abs() < 1e-4,
            "{} vs {}",
            mean_px / scale,
            refined.fit_error
        );
        // The overlay lays the refined projection on the sketch.
        let camera = view.camera();
        let wrist = Joint::RightWrist.index();
        let drawn = sketch[wrist].unwrap();
        let shown = refined.overlay.apply(camera.project(refined.joints[wrist]));
        let before_shown = before.overlay.apply(camera.project(before.joints[wrist]));
        assert!(
            shown.distance(drawn) < before_shown.distance(drawn),
            "{shown} {before_shown} {drawn}"
        );
    });
}

#[test]
fn the_captured_pose_traced_exactly_stays_as_it_is() {
    let view = View::new(-50.0, 20.0);
    let fixture = Fixture::new(3);
    let sketch = fixture.bent_sketch(view, &[]);
    fixture.with_pose(|pose| {
        let after = refine(pose, view, &sketch, &RefineOptions::default());
        assert!(after.pose.fit_error < 1e-3, "{}", after.pose.fit_error);
        assert!(
            after.pose.max_change_deg < 0.5,
            "{}",
            after.pose.max_change_deg
        );
    });
}

#[test]
fn the_largest_change_bounds_every_bone() {
    let view = View::new(0.0, 0.0);
    let fixture = Fixture::new(40);
    let sketch = fixture.bent_sketch(view, &[("lhumerus", 0.8), ("lfemur", -0.7)]);
    let options = RefineOptions {
        max_change_deg: 5.0,
        pull_weight: 0.0,
        ..RefineOptions::default()
    };
    fixture.with_pose(|pose| {
        let after = refine(pose, view, &sketch, &options);
        assert_eq!(after.not_refined, None);
        assert!(
            after.pose.max_change_deg <= 5.0 + 0.01,
            "{}",
            after.pose.max_change_deg
        );
        assert!(
            after.pose.max_change_deg > 4.0,
            "{}",
            after.pose.max_change_deg
        );
    });
}

#[test]
fn degenerate_or_sparse_sketches_leave_the_pose_as_captured_with_a_reason() {
    let view = View::new(0.0, 0.0);
    let fixture = Fixture::new(5);
    let options = RefineOptions::default();
    fixture.with_pose(|pose| {
        let mut line: Sketch = [None; JOINT_COUNT];
        for (k, p) in line.iter_mut().enumerate() {
            *p = Some(Vec2::new(10.0 * k as f32, 20.0 * k as f32 + 3.0));
        }
        let after = refine(pose, view, &line, &options);
        assert_eq!(after.not_refined, Some(NotRefined::DegenerateSketch));
        assert_eq!(after.pose.channels, pose.channels);
        let mut point: Sketch = [Some(Vec2::new(5.0, 5.0)); JOINT_COUNT];
        let after = refine(pose, view, &point, &options);
        assert_eq!(after.not_refined, Some(NotRefined::DegenerateSketch));
        for p in point.iter_mut().skip(4) {
            *p = None;
        }
        let after = refine(pose, view, &point, &options);
        assert_eq!(
            after.not_refined,
            Some(NotRefined::TooFewJoints {
                placed: 4,
                needed: AFFINE_MIN_JOINTS
            })
        );
    });
}

#[test]
fn refinement_is_deterministic_and_finite_on_any_sketch() {
    let view = View::new(75.0, -30.0);
    let fixture = Fixture::new(9);
    let options = RefineOptions::default();
    let mut rng = SplitMix64::new(2);
    fixture.with_pose(|pose| {
        for round in 0..40 {
            let magnitude = [1.0f32, 1e-20, 1e20, 3e38][round % 4];
            let sketch: Sketch = std::array::from_fn(|_| {
                (rng.next_f32() < 0.8)
                    .then(|| Vec2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)) * magnitude)
            });
            let a = refine(pose, view, &sketch, &options);
            let b = refine(pose, view, &sketch, &options);
            assert_eq!(a, b);
            let p = &a.pose;
            assert!(p.channels.iter().all(|v| v.is_finite()));
            assert!(p.joints.iter().all(|j| j.is_finite()));
            assert!(p.fit_error.is_finite() && p.max_change_deg.is_finite());
            assert!(p.iterations <= options.max_iterations);
            assert!(every_solved_bone_is_in_range(pose, p));
        }
    });
}

#[test]
fn refine_hit_uses_the_database_pose_and_its_fitted_view() {
    let fixture = Fixture::new(21);
    let view = View::new(20.0, 5.0);
    let sketch = fixture.bent_sketch(view, &[("ltibia", 0.3)]);
    let hits = crate::fit::rerank(
        &fixture.db,
        &sketch,
        &[crate::search::Hit {
            pose: fixture.id,
            feature: 0,
            view: 0,
            score: 90,
        }],
        &crate::fit::RerankOptions::default(),
    );
    let hit = hits.first().expect("the pose itself is a result");
    let refined = refine_hit(&fixture.db, hit, &sketch, &RefineOptions::default()).unwrap();
    assert_eq!(refined.not_refined, None);
    assert!(refined.pose.fit_error <= hit.fit.error + 1e-4);
}
