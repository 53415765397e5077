//! Exports: a pose's joints as JSON, and files written atomically.

use kamae_core::{Database, Joint};
use serde_json::{Map, Value, json};
use std::path::Path;

/// A pose's ten major joints as JSON: joint names as keys, `[x, y, z]` in metres, y up, the
/// pelvis at the origin and the figure facing +z; with the pose's source.
pub fn pose_json(db: &Database, pose: u32) -> Option<Value> {
    let p = db.pose(pose)?;
    let mut joints = Map::new();
    for joint in Joint::ALL {
        let v = p.joints[joint.index()];
        let round = |x: f32| (f64::from(x) * 1e4).round() / 1e4;
        joints.insert(
            joint.name().to_owned(),
            json!([round(v.x), round(v.y), round(v.z)]),
        );
    }
    Some(json!({
        "pose": pose,
        "subject": p.trial.subject,
        "trial": p.trial.trial,
        "description": p.trial.description,
        "frame": p.frame,
        "units": "metres",
        "axes": "y up, figure facing +z, its left towards +x, pelvis at the origin",
        "database": db.meta().title,
        "joints": Value::Object(joints),
    }))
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
        let v = pose_json(&db, 2).unwrap();
        let joints = v["joints"].as_object().unwrap();
        assert_eq!(joints.len(), 10);
        for joint in Joint::ALL {
            let xyz = joints[joint.name()].as_array().unwrap();
            assert_eq!(xyz.len(), 3);
        }
        assert_eq!(v["joints"]["pelvis"], json!([0.0, 0.0, 0.0]));
        assert!(pose_json(&db, 99).is_none());
        assert!(export_file_name(&db, 0, "png").ends_with(".png"));
    }
}
