//! Exports: a pose's joints as JSON, the pose as shown or the motion around it as BVH
//! ([`kamae_core::bvh`]), and files written atomically.

use crate::viewer::Viewer;
use kamae_core::bvh::{BvhError, BvhExport};
use kamae_core::refine::RefinedPose;
use kamae_core::{Database, JOINT_COUNT, Joint};
use serde_json::{Map, Value, json};
use std::path::Path;

/// A pose's ten major joints as JSON: joint names as keys, `[x, y, z]` in metres, y up, the
/// pelvis at the origin and the figure facing +z; with the pose's source. With `refined` (the
/// pose as shown with "Follow drawing") the joints are the refined ones, in the same frame,
/// and `"refined"` says how far the pose was bent.
pub fn pose_json(db: &Database, pose: u32, refined: Option<&RefinedPose>) -> Option<Value> {
    let p = db.pose(pose)?;
    let shown = refined.map_or(p.joints, |r| &r.joints);
    Some(json!({
        "pose": pose,
        "subject": p.trial.subject,
        "trial": p.trial.trial,
        "description": p.trial.description,
        "frame": p.frame,
        "units": "metres",
        "axes": "y up, figure facing +z, its left towards +x, pelvis at the origin",
        "database": db.meta().title,
        "refined": refined.map(|r| json!({
            "max_change_deg": r.max_change_deg,
            "mean_change_deg": r.mean_change_deg,
            "fit_error": r.fit_error,
        })),
        "joints": joints_json(shown),
    }))
}

/// Ten joints as a JSON object: joint names as keys, `[x, y, z]` rounded to 0.1 mm.
fn joints_json(joints: &[glam::Vec3; JOINT_COUNT]) -> Value {
    let round = |x: f32| (f64::from(x) * 1e4).round() / 1e4;
    let named: Map<String, Value> = Joint::ALL
        .iter()
        .map(|joint| {
            let v = joints[joint.index()];
            (
                joint.name().to_owned(),
                json!([round(v.x), round(v.y), round(v.z)]),
            )
        })
        .collect();
    Value::Object(named)
}

/// The joints of `frame`, a frame of pose `around`'s trial, as the scrubber shows it: as
/// [`pose_json`] writes a pose, with `joints` (the frame's captured joints, pelvis at the
/// origin and turned by `around`'s facing turn, so that the frame faces as it does in the
/// motion around `around`) and `"clip"` naming the pose and the time from it.
pub fn frame_json(
    db: &Database,
    around: u32,
    frame: u32,
    offset_s: f32,
    joints: &[glam::Vec3; JOINT_COUNT],
) -> Option<Value> {
    let mut value = pose_json(db, frame, None)?;
    value["joints"] = joints_json(joints);
    value["axes"] = json!(format!(
        "y up, pelvis at the origin, turned as pose {around} is to face +z"
    ));
    value["clip"] = json!({
        "around_pose": around,
        "offset_s": (f64::from(offset_s) * 1e4).round() / 1e4,
        "as_captured": true,
    });
    Some(value)
}

/// The 3D view's pose as a one-frame BVH file, placed as it is shown (pelvis at the origin,
/// facing +z): the refined pose when it is shown refined, the frame the scrubber shows as
/// captured (turned as the pose is, as the 3D view draws it), else the captured pose.
pub fn pose_bvh(db: &Database, viewer: &Viewer) -> Result<BvhExport, BvhError> {
    let channels = match viewer.frame_shown {
        Some(frame) => Some(db.channels(frame).ok_or(BvhError::NoSkeleton(frame))?),
        None => viewer.refined().map(|r| r.channels.clone()),
    };
    kamae_core::bvh::export_pose(db, viewer.pose, channels.as_deref())
}

/// A file name for a BVH clip of `seconds` either side of a pose:
/// `kamae-<subject>_<trial>-f<frame>-clip<seconds>s.bvh`.
pub fn clip_file_name(db: &Database, pose: u32, seconds: f32) -> String {
    let name = export_file_name(db, pose, "bvh");
    let stem = name.strip_suffix(".bvh").unwrap_or(&name);
    format!("{stem}-clip{seconds}s.bvh")
}

/// Writes `bytes` to `path` atomically (a temporary file, then a rename).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), String> {
    // What an earlier export of this path left when the app died mid-write goes first.
    let _ = kamae_core::fsutil::remove_stale_temp_files(path);
    kamae_core::fsutil::write_atomically(path, bytes)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// A file name for exports of a pose: `kamae-<subject>_<trial>-f<frame>.<ext>`.
pub fn export_file_name(db: &Database, pose: u32, ext: &str) -> String {
    let clean = |s: &str| -> String {
        s.chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
            .collect()
    };
    match db.pose(pose) {
        Some(p) => format!(
            "kamae-{}_{}-f{}.{ext}",
            clean(&p.trial.subject),
            clean(&p.trial.trial),
            p.frame
        ),
        None => format!("kamae-pose{pose}.{ext}"),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn pose_json_has_every_joint_by_name() {
        let db = kamae_core::synthetic::random_database(3, 1);
        let v = pose_json(&db, 2, None).unwrap();
        let joints = v["joints"].as_object().unwrap();
        assert_eq!(joints.len(), 10);
        for joint in Joint::ALL {
            let xyz = joints[joint.name()].as_array().unwrap();
            assert_eq!(xyz.len(), 3);
        }
        assert_eq!(v["joints"]["pelvis"], json!([0.0, 0.0, 0.0]));
        assert!(v["refined"].is_null());
        assert!(pose_json(&db, 99, None).is_none());
        // A refined pose's joints replace the stored ones.
        let stored = *db.pose(2).unwrap().joints;
        let mut joints = stored;
        joints[Joint::LeftWrist.index()].x += 0.25;
        let refined = RefinedPose {
            channels: db.channels(2).unwrap(),
            joints,
            fit_error: 0.01,
            overlay: kamae_core::align::Similarity {
                c: 1.0,
                s: 0.0,
                t: glam::Vec2::ZERO,
            },
            max_change_deg: 14.0,
            mean_change_deg: 3.0,
            changes: Vec::new(),
            iterations: 2,
        };
        let v = pose_json(&db, 2, Some(&refined)).unwrap();
        let x = |v: &Value| v["joints"]["left_wrist"][0].as_f64().unwrap();
        let round = |x: f32| (f64::from(x) * 1e4).round() / 1e4;
        assert_eq!(x(&v), round(joints[Joint::LeftWrist.index()].x));
        assert_eq!(v["refined"]["max_change_deg"], json!(14.0));
        assert!(export_file_name(&db, 0, "png").ends_with(".png"));
        assert_eq!(
            clip_file_name(&db, 0, 2.0),
            export_file_name(&db, 0, "bvh").replace(".bvh", "-clip2s.bvh")
        );
        // A frame as the scrubber shows it: its own source, the joints drawn.
        let v = frame_json(&db, 2, 1, -0.35, &joints).unwrap();
        assert_eq!(v["pose"], json!(1));
        assert_eq!(v["frame"], json!(db.pose(1).unwrap().frame));
        assert_eq!(x(&v), round(joints[Joint::LeftWrist.index()].x));
        assert_eq!(v["clip"]["around_pose"], json!(2));
        assert_eq!(v["clip"]["offset_s"], json!(-0.35));
        assert!(v["refined"].is_null());
    }
}
