#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::*;
use crate::skeleton::{Axis, AxisOrder};
use crate::synthetic::{self, SplitMix64};
use glam::DVec3;

/// A BVH joint as the test's own reader sees it.
struct TestJoint {
    name: String,
    parent: Option<usize>,
    offset: DVec3,
    channels: Vec<String>,
    end_site: Option<DVec3>,
}

/// A deliberately plain BVH reader, written from the format's usual description and not from
/// the writer: `R = R(c1) · R(c2) · R(c3)` for channels listed `c1 c2 c3`, positions in the
/// parent's frame, a position channel replacing its offset component.
fn read_bvh(text: &str) -> (Vec<TestJoint>, Vec<Vec<f64>>, f64) {
    let mut tokens = text.split_whitespace().peekable();
    let mut joints: Vec<TestJoint> = Vec::new();
    let mut open: Vec<Option<usize>> = Vec::new();
    let mut pending_end = false;
    assert_eq!(tokens.next(), Some("HIERARCHY"));
    loop {
        let Some(token) = tokens.next() else {
            panic!("no MOTION")
        };
        match token {
            "ROOT" | "JOINT" => {
                let name = tokens.next().unwrap().to_owned();
                let parent = open.iter().rev().flatten().next().copied();
                joints.push(TestJoint {
                    name,
                    parent,
                    offset: DVec3::ZERO,
                    channels: Vec::new(),
                    end_site: None,
                });
                assert_eq!(tokens.next(), Some("{"));
                open.push(Some(joints.len() - 1));
            }
            "End" => {
                assert_eq!(tokens.next(), Some("Site"));
                assert_eq!(tokens.next(), Some("{"));
                pending_end = true;
                open.push(None);
            }
            "OFFSET" => {
                let v: Vec<f64> = (0..3)
                    .map(|_| tokens.next().unwrap().parse().unwrap())
                    .collect();
                let v = DVec3::new(v[0], v[1], v[2]);
                let owner = open.iter().rev().flatten().next().copied().unwrap();
                if pending_end {
                    joints[owner].end_site = Some(v);
                } else {
                    joints[owner].offset = v;
                }
            }
            "CHANNELS" => {
                let n: usize = tokens.next().unwrap().parse().unwrap();
                let owner = open.last().copied().flatten().unwrap();
                joints[owner].channels = (0..n).map(|_| tokens.next().unwrap().into()).collect();
            }
            "}" => {
                if open.pop().unwrap().is_none() {
                    pending_end = false;
                }
            }
            "MOTION" => break,
            other => panic!("unexpected token {other}"),
        }
    }
    assert!(open.is_empty());
    assert_eq!(tokens.next(), Some("Frames:"));
    let frames: usize = tokens.next().unwrap().parse().unwrap();
    assert_eq!(tokens.next(), Some("Frame"));
    assert_eq!(tokens.next(), Some("Time:"));
    let frame_time: f64 = tokens.next().unwrap().parse().unwrap();
    let per_frame: usize = joints.iter().map(|j| j.channels.len()).sum();
    let values: Vec<f64> = tokens.map(|t| t.parse().unwrap()).collect();
    assert_eq!(values.len(), frames * per_frame);
    (
        joints,
        values.chunks(per_frame).map(<[f64]>::to_vec).collect(),
        frame_time,
    )
}

/// World positions (metres) of every joint and End Site of one frame.
fn bvh_positions(joints: &[TestJoint], values: &[f64]) -> (Vec<DVec3>, Vec<Option<DVec3>>) {
    let mut world_rotation: Vec<DMat3> = Vec::new();
    let mut position: Vec<DVec3> = Vec::new();
    let mut ends = Vec::new();
    let mut next = values.iter().copied();
    for joint in joints {
        let mut offset = joint.offset;
        let mut local = DMat3::IDENTITY;
        for channel in &joint.channels {
            let v = next.next().unwrap();
            match channel.as_str() {
                "Xposition" => offset.x = v,
                "Yposition" => offset.y = v,
                "Zposition" => offset.z = v,
                "Xrotation" => local *= DMat3::from_rotation_x(v.to_radians()),
                "Yrotation" => local *= DMat3::from_rotation_y(v.to_radians()),
                "Zrotation" => local *= DMat3::from_rotation_z(v.to_radians()),
                other => panic!("channel {other}"),
            }
        }
        let (parent_rotation, parent_position) = match joint.parent {
            Some(p) => (world_rotation[p], position[p]),
            None => (DMat3::IDENTITY, DVec3::ZERO),
        };
        let here = parent_position + parent_rotation * offset / 100.0;
        let rotation = parent_rotation * local;
        ends.push(joint.end_site.map(|e| here + rotation * e / 100.0));
        world_rotation.push(rotation);
        position.push(here);
    }
    (position, ends)
}

/// The stick skeleton with every bone's axis frame, the root's orientation and its rest
/// position made arbitrary, so that `C · M · C⁻¹` is nothing like `M`.
fn tilted_skeleton(rng: &mut SplitMix64) -> Skeleton {
    let mut s = synthetic::stick_skeleton();
    let orders = [
        AxisOrder::XYZ,
        AxisOrder([Axis::Z, Axis::Y, Axis::X]),
        AxisOrder([Axis::Y, Axis::X, Axis::Z]),
    ];
    for (i, bone) in s.bones.iter_mut().enumerate() {
        bone.axis = [
            rng.range(-3.0, 3.0),
            rng.range(-1.5, 1.5),
            rng.range(-3.0, 3.0),
        ];
        bone.axis_order = orders[i % 3];
    }
    s.root.orientation = [
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    ];
    s.root.axis = orders[1];
    s.root.position = Vec3::new(0.3, 0.9, -0.2);
    s
}

#[test]
fn an_independent_reader_puts_every_joint_where_kamae_does() {
    let mut rng = SplitMix64::new(7);
    for _ in 0..20 {
        let skeleton = tilted_skeleton(&mut rng);
        let frames: Vec<Vec<f32>> = (0..3)
            .map(|_| synthetic::random_channels(&skeleton, &mut rng))
            .collect();
        let placement = Placement {
            turn: Mat3::from_rotation_y(rng.range(-3.0, 3.0)),
            origin: Vec3::new(0.1, 0.2, 0.3),
        };
        let export = write_bvh(&skeleton, &frames, 0.05, &placement).unwrap();
        let (joints, values, frame_time) = read_bvh(&export.text);
        assert!((frame_time - 0.05).abs() < 1e-9);
        assert_eq!(joints.len(), skeleton.bones.len() + 1);
        for (f, frame) in frames.iter().enumerate() {
            let (heads, ends) = bvh_positions(&joints, &values[f]);
            // Every bone's start and end, not only the ten sites.
            let posed = skeleton.pose(frame);
            for (b, bone) in skeleton.bones.iter().enumerate() {
                let j = joints.iter().position(|j| j.name == bone.name).unwrap();
                let start = placement.apply(posed.bone_start[b]).as_dvec3();
                assert!(
                    heads[j].distance(start) < 1e-5,
                    "frame {f}, bone {}: {} against {start}",
                    bone.name,
                    heads[j]
                );
                if let Some(end) = ends[j] {
                    let expected = placement.apply(posed.bone_end[b]).as_dvec3();
                    assert!(end.distance(expected) < 1e-5, "end of {}", bone.name);
                }
            }
            // The ten sites, through the site table.
            for (k, site) in export.sites.iter().enumerate() {
                let j = joints.iter().position(|j| j.name == site.joint).unwrap();
                let at = match site.end {
                    JointEnd::Head => heads[j],
                    JointEnd::Tail => ends[j].unwrap(),
                };
                let expected = export.joints[f][k].as_dvec3();
                assert!(
                    at.distance(expected) < 1e-5,
                    "site {k}: {at} against {expected}"
                );
            }
        }
    }
}

#[test]
fn every_joint_has_three_rotations_and_only_the_root_moves() {
    let skeleton = synthetic::stick_skeleton();
    let values = vec![0.0; skeleton.channel_count()];
    let export = write_bvh(&skeleton, &[values], 1.0 / 120.0, &Placement::AS_CAPTURED).unwrap();
    let (joints, motion, _) = read_bvh(&export.text);
    assert_eq!(joints[0].name, ROOT_NAME);
    assert_eq!(joints[0].channels.join(" "), ROOT_CHANNELS);
    for joint in &joints[1..] {
        assert_eq!(joint.channels.join(" "), JOINT_CHANNELS, "{}", joint.name);
    }
    // The rest pose writes zeros, never "-0.000000".
    assert!(motion[0].iter().all(|&v| v == 0.0));
    assert!(!export.text.contains("-0.000000"));
    // Leaves end in End Sites; the radius is a leaf, the humerus is not.
    let radius = joints.iter().find(|j| j.name == "rradius").unwrap();
    assert!(radius.end_site.is_some());
    let humerus = joints.iter().find(|j| j.name == "rhumerus").unwrap();
    assert!(humerus.end_site.is_none());
    // Offsets in centimetres: the humerus joint sits at the spine's end, 50 cm up.
    assert!((humerus.offset - DVec3::new(0.0, 50.0, 0.0)).length() < 1e-9);
}

#[test]
fn euler_angles_rebuild_their_matrix_even_at_gimbal_lock() {
    let mut rng = SplitMix64::new(3);
    let rebuild = |[z, y, x]: [f64; 3]| {
        DMat3::from_rotation_z(z.to_radians())
            * DMat3::from_rotation_y(y.to_radians())
            * DMat3::from_rotation_x(x.to_radians())
    };
    let mut cases: Vec<DMat3> = (0..500)
        .map(|_| {
            rebuild([
                f64::from(rng.range(-180.0, 180.0)),
                f64::from(rng.range(-90.0, 90.0)),
                f64::from(rng.range(-180.0, 180.0)),
            ])
        })
        .collect();
    cases.extend([
        rebuild([30.0, 90.0, 10.0]),
        rebuild([30.0, -90.0, 10.0]),
        DMat3::IDENTITY,
    ]);
    for m in cases {
        let back = rebuild(zyx_degrees(m));
        assert!(back.abs_diff_eq(m, 1e-9), "{m} -> {back}");
    }
}

#[test]
fn bad_frames_are_refused_with_what_is_wrong() {
    let skeleton = synthetic::stick_skeleton();
    let n = skeleton.channel_count();
    let at = Placement::AS_CAPTURED;
    assert_eq!(write_bvh(&skeleton, &[], 0.1, &at), Err(BvhError::NoFrames));
    assert_eq!(
        write_bvh(&skeleton, &[vec![0.0; n - 1]], 0.1, &at),
        Err(BvhError::ChannelCount {
            frame: 0,
            expected: n,
            found: n - 1
        })
    );
    let mut nan = vec![0.0; n];
    nan[4] = f32::NAN;
    assert_eq!(
        write_bvh(&skeleton, &[vec![0.0; n], nan], 0.1, &at),
        Err(BvhError::NotFinite {
            frame: 1,
            channel: 4
        })
    );
    for bad in [0.0, -1.0, f32::INFINITY] {
        assert_eq!(
            write_bvh(&skeleton, &[vec![0.0; n]], bad, &at),
            Err(BvhError::BadFrameTime(bad))
        );
    }
    let mut moving = synthetic::stick_skeleton();
    moving.bones[2].dofs.push(Dof::Length);
    let mut values = vec![0.0; moving.channel_count()];
    assert!(write_bvh(&moving, &[values.clone()], 0.1, &at).is_ok());
    let length_at = moving.bone_channel_starts()[2] + 2;
    values[length_at] = 0.02;
    assert!(matches!(
        write_bvh(&moving, &[values], 0.1, &at),
        Err(BvhError::MovingBone { ref bone, dof: Dof::Length, .. }) if bone == "rradius"
    ));
}

#[test]
fn joint_names_are_cleaned_and_unique() {
    let mut skeleton = synthetic::stick_skeleton();
    skeleton.bones[0].name = "root".into();
    skeleton.bones[1].name = "left arm".into();
    skeleton.bones[2].name = "left_arm".into();
    skeleton.bones[3].name = String::new();
    let names = joint_names(&skeleton);
    assert_eq!(&names[..4], ["root_2", "left_arm", "left_arm_2", "bone3"]);
}

#[test]
fn a_database_pose_is_placed_as_the_app_shows_it() {
    let db = synthetic::random_database(6, 11);
    let export = export_pose(&db, 3, None).unwrap();
    assert_eq!(export.pose_ids, [3]);
    // The stored joints are the app's: pelvis at 0, facing +z (to their millimetres).
    let stored = db.pose(3).unwrap().joints;
    for (got, want) in export.joints[0].iter().zip(stored) {
        assert!(got.distance(*want) < 1.5e-3, "{got} against {want}");
    }
    let (joints, motion, _) = read_bvh(&export.text);
    let (heads, _) = bvh_positions(&joints, &motion[0]);
    assert!(
        heads[0].length() < 1e-6,
        "the pelvis (the root) is at the origin"
    );
    // Other channels, such as a refined pose's, in the same placement by the stored facing.
    let mut bent = db.channels(3).unwrap();
    let last = bent.len() - 1;
    bent[last] += 0.5;
    let refined = export_pose(&db, 3, Some(&bent)).unwrap();
    assert_ne!(refined.text, export.text);
    assert!(matches!(
        export_pose(&db, 6, None),
        Err(BvhError::NoPose { id: 6, count: 6 })
    ));
}
