//! Reproducible synthetic skeletons, poses and databases for tests and benchmarks.
//!
//! Nothing here is real motion capture: the poses are random joint angles of a simple stick
//! skeleton, which is enough to exercise the search, the format and the renderer.

use crate::db::{BuildParams, Database, DbMeta, NewPose, Trial};
use crate::feature::Feature;
use crate::joints::{INPUT_ORDER, JOINT_COUNT, Side};
use crate::query::Sketch;
use crate::search::FeatureIndex;
use crate::skeleton::{AxisOrder, Bone, Dof, JointSite, Root, Skeleton};
use crate::view::{View, ViewSet};
use glam::Vec3;

/// SplitMix64: a tiny, fast, well-distributed generator; the same seed gives the same stream on
/// every platform.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n.max(1))) >> 64) as u64
    }
}

fn bone(
    name: &str,
    parent: Option<u16>,
    direction: Vec3,
    length: f32,
    dofs: &[Dof],
    side: Side,
) -> Bone {
    Bone {
        name: name.to_owned(),
        parent,
        direction: direction.normalize(),
        length,
        axis: [0.0; 3],
        axis_order: AxisOrder::XYZ,
        dofs: dofs.to_vec(),
        side,
        radius: 0.045,
        limits: Vec::new(),
    }
}

/// A stick skeleton whose bone ends are the ten major joints, facing +z in its rest pose
/// (the figure's left towards +x).
pub fn stick_skeleton() -> Skeleton {
    use Dof::{Rx, Ry, Rz};
    let bones = vec![
        bone("spine", None, Vec3::Y, 0.5, &[Rx, Ry, Rz], Side::Centre), // 0: neck
        bone(
            "rhumerus",
            Some(0),
            -Vec3::X,
            0.3,
            &[Rx, Ry, Rz],
            Side::Right,
        ), // 1: right elbow
        bone("rradius", Some(1), -Vec3::X, 0.26, &[Rx, Rz], Side::Right), // 2: right wrist
        bone("lhumerus", Some(0), Vec3::X, 0.3, &[Rx, Ry, Rz], Side::Left), // 3: left elbow
        bone("lradius", Some(3), Vec3::X, 0.26, &[Rx, Rz], Side::Left), // 4: left wrist
        bone("rhipjoint", None, -Vec3::X, 0.1, &[], Side::Right),       // 5: right hip
        bone(
            "rfemur",
            Some(5),
            -Vec3::Y,
            0.43,
            &[Rx, Ry, Rz],
            Side::Right,
        ), // 6: right knee
        bone("rtibia", Some(6), -Vec3::Y, 0.42, &[Rx], Side::Right),    // 7: right ankle
        bone("lhipjoint", None, Vec3::X, 0.1, &[], Side::Left),         // 8: left hip
        bone("lfemur", Some(8), -Vec3::Y, 0.43, &[Rx, Ry, Rz], Side::Left), // 9: left knee
        bone("ltibia", Some(9), -Vec3::Y, 0.42, &[Rx], Side::Left),     // 10: left ankle
        bone("head", Some(0), Vec3::Y, 0.22, &[Rx, Ry, Rz], Side::Centre), // 11: head
    ];
    let major = [
        JointSite::Root,
        JointSite::BoneEnd(0),
        JointSite::BoneEnd(1),
        JointSite::BoneEnd(2),
        JointSite::BoneEnd(3),
        JointSite::BoneEnd(4),
        JointSite::BoneEnd(6),
        JointSite::BoneEnd(7),
        JointSite::BoneEnd(9),
        JointSite::BoneEnd(10),
    ];
    debug_assert_eq!(major.len(), JOINT_COUNT);
    Skeleton {
        name: "stick".into(),
        root: Root {
            order: vec![Dof::Tx, Dof::Ty, Dof::Tz, Dof::Rx, Dof::Ry, Dof::Rz],
            axis: AxisOrder::XYZ,
            position: Vec3::ZERO,
            orientation: [0.0; 3],
        },
        bones,
        major,
        hips: Some([8, 5]),
        head: Some(11),
    }
}

/// Random channel values for the stick skeleton: any facing, moderate body tilt, wide limb
/// angles.
pub fn random_channels(skeleton: &Skeleton, rng: &mut SplitMix64) -> Vec<f32> {
    let mut channels = Vec::with_capacity(skeleton.channel_count());
    let deg = |d: f32| d.to_radians();
    for (k, dof) in skeleton.root.order.iter().enumerate() {
        channels.push(match (dof, k) {
            (Dof::Ry, _) => rng.range(-deg(180.0), deg(180.0)),
            (Dof::Rx | Dof::Rz, _) => rng.range(-deg(25.0), deg(25.0)),
            _ => rng.range(-1.0, 1.0),
        });
    }
    for bone in &skeleton.bones {
        for _ in &bone.dofs {
            channels.push(rng.range(-deg(80.0), deg(80.0)));
        }
    }
    channels
}

/// A database of `poses` random stick-figure poses with the paper's 24 views, one trial.
pub fn random_database(poses: usize, seed: u64) -> Database {
    let skeleton = stick_skeleton();
    let mut rng = SplitMix64::new(seed);
    let new_poses: Vec<NewPose> = (0..poses)
        .map(|i| NewPose {
            trial: 0,
            // Independent random poses: frame numbers far apart, so that the diversity rule
            // (neighbouring frames of one trial collapse) treats them as the unrelated poses they are.
            frame: i as u32 * 1000 + 1,
            channels: random_channels(&skeleton, &mut rng),
        })
        .collect();
    let trial = Trial {
        subject: "synthetic".into(),
        trial: "01".into(),
        description: "random stick-figure poses".into(),
        skeleton: 0,
        frame_count: (poses as u32).saturating_mul(1000),
        file: String::new(),
        ..Trial::default()
    };
    let meta = DbMeta {
        title: "Synthetic poses".into(),
        provenance: "Random joint angles of a stick skeleton (kamae_core::synthetic).".into(),
        licence: "Generated; no restrictions.".into(),
        attribution: String::new(),
        build: BuildParams {
            stride: 1,
            dedup_threshold: None,
            builder: "kamae-core synthetic".into(),
            notes: vec![],
        },
    };
    // The inputs are valid by construction; an error here would be a bug in this module.
    match Database::new(
        meta,
        ViewSet::paper(),
        vec![skeleton],
        vec![trial],
        &new_poses,
        None,
    ) {
        Ok(db) => db,
        Err(e) => unreachable!("synthetic database is invalid: {e}"),
    }
}

/// The sketch a user would draw if they traced pose `pose` of `db` from `view` exactly, with the
/// first `placed` joints of the app's input order ([`INPUT_ORDER`]), in the view's own units
/// (metres on screen). No joint is placed for a pose the database does not have.
pub fn traced_sketch(db: &Database, pose: u32, view: &View, placed: usize) -> Sketch {
    let mut sketch: Sketch = [None; JOINT_COUNT];
    let Some(p) = db.pose(pose) else {
        return sketch;
    };
    let camera = view.camera();
    for joint in INPUT_ORDER.iter().take(placed) {
        sketch[joint.index()] = Some(camera.project(p.joints[joint.index()]));
    }
    sketch
}

/// The speed benchmarks' two queries (`benches/search.rs`, `examples/bench_codes.rs` and the
/// studies beside it, so that their numbers compare): a random full sketch (seed 7) and the
/// same sketch with only the first six joints of the input order (neck, pelvis and both arms),
/// as the app builds them; 90 and 30 bits.
pub fn benchmark_queries() -> [(&'static str, crate::query::Query); 2] {
    use crate::query::{Query, QueryOptions};
    let mut rng = SplitMix64::new(7);
    let full: Sketch = std::array::from_fn(|_| {
        Some(glam::Vec2::new(
            rng.range(0.0, 400.0),
            rng.range(0.0, 600.0),
        ))
    });
    let mut six: Sketch = [None; JOINT_COUNT];
    for joint in &INPUT_ORDER[..6] {
        six[joint.index()] = full[joint.index()];
    }
    let options = QueryOptions::default();
    [
        ("full", Query::from_sketch(&full, &options)),
        ("6-joint", Query::from_sketch(&six, &options)),
    ]
}

/// An index of `features` random features in poses of `views_per_pose` (for speed tests, where
/// building real poses would take longer than the measurement).
pub fn random_index(features: usize, views_per_pose: usize, seed: u64) -> FeatureIndex {
    let mut rng = SplitMix64::new(seed);
    let views_per_pose = views_per_pose.max(1);
    let mut index = FeatureIndex::default();
    let mut remaining = features;
    while remaining > 0 {
        let n = remaining.min(views_per_pose);
        let pose: Vec<(u16, Feature)> = (0..n)
            .map(|v| {
                (
                    v as u16,
                    Feature {
                        lo: rng.next_u64(),
                        hi: rng.next_u64() as u32,
                    },
                )
            })
            .collect();
        if index.push_pose(pose).is_err() {
            break;
        }
        remaining -= n;
    }
    index
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Joint;

    #[test]
    fn stick_skeleton_rests_facing_plus_z_with_left_at_plus_x() {
        let s = stick_skeleton();
        s.validate().unwrap();
        let posed = s.pose(&[]);
        let j = s.major_joints(&posed);
        assert!(j[Joint::LeftElbow.index()].x > 0.0 && j[Joint::RightElbow.index()].x < 0.0);
        assert!(j[Joint::Neck.index()].y > 0.4);
        assert!(s.facing_yaw(&posed).abs() < 1e-6);
    }

    #[test]
    fn generator_is_reproducible() {
        let a: Vec<u64> = (0..5)
            .scan(SplitMix64::new(3), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..5)
            .scan(SplitMix64::new(3), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        let mut r = SplitMix64::new(1);
        assert!((0..1000).all(|_| r.below(7) < 7));
    }
}
