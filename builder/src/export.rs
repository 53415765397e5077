//! `kamae-builder bvh`: a pose, or the motion around it, as a BVH file
//! ([`kamae_core::bvh`]), and the reference joints that check it (`--joints-json`).

use crate::query::{JointMap, Source};
use anyhow::{Context, Result};
use kamae_core::Database;
use kamae_core::bvh::{self, BvhExport, JointEnd};
use serde::Serialize;

/// The `format` field of the joints file.
pub const JOINTS_FORMAT: &str = "kamae-bvh-joints 1";

/// What to export.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BvhRequest {
    /// One frame: the pose as stored.
    Pose(u32),
    /// The pose's trial from this many seconds before it to as many after.
    Clip {
        /// The pose in the middle.
        pose: u32,
        /// Seconds either side.
        seconds: f32,
    },
}

/// Makes the BVH file a request asks for.
pub fn export(db: &Database, request: BvhRequest) -> Result<BvhExport> {
    match request {
        BvhRequest::Pose(id) => {
            bvh::export_pose(db, id, None).with_context(|| format!("cannot export pose {id}"))
        }
        BvhRequest::Clip { pose, seconds } => bvh::export_clip(db, pose, seconds)
            .with_context(|| format!("cannot export the clip around pose {pose}")),
    }
}

#[derive(Serialize)]
struct SiteJson<'a> {
    joint: &'a str,
    end: &'static str,
}

#[derive(Serialize)]
struct FrameJson {
    pose: u32,
    source: Option<Source>,
    joints: JointMap<[f64; 3]>,
}

#[derive(Serialize)]
struct JointsJson<'a> {
    format: &'static str,
    units: &'static str,
    axes: &'static str,
    frame_time_s: f32,
    sites: JointMap<SiteJson<'a>>,
    frames: Vec<FrameJson>,
}

/// The ten joints of every frame of `export`, from Kamae's forward kinematics of the stored
/// channels, in metres rounded to 0.01 mm, in the BVH file's frame (y up; the file's
/// centimetres are metres here), with the BVH joint at each site: the reference a BVH importer
/// is checked against. Pretty-printed JSON.
pub fn joints_json(db: &Database, export: &BvhExport) -> Result<String> {
    let round = |v: f32| (f64::from(v) * 1e5).round() / 1e5;
    let frames = export
        .joints
        .iter()
        .enumerate()
        .map(|(i, joints)| {
            let pose = export.pose_ids.get(i).copied().unwrap_or(u32::MAX);
            FrameJson {
                pose,
                source: Source::of(db, pose),
                joints: JointMap(joints.map(|j| [round(j.x), round(j.y), round(j.z)])),
            }
        })
        .collect();
    let sites = JointMap(export.sites.each_ref().map(|s| SiteJson {
        joint: &s.joint,
        end: match s.end {
            JointEnd::Head => "head",
            JointEnd::Tail => "tail",
        },
    }));
    let json = JointsJson {
        format: JOINTS_FORMAT,
        units: "metres",
        axes: "the BVH file's: y up, x to the figure's left and z forward for a single pose",
        frame_time_s: export.frame_time_s,
        sites,
        frames,
    };
    serde_json::to_string_pretty(&json).context("cannot encode the joints")
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use kamae_core::synthetic;

    #[test]
    fn the_joints_file_names_every_frame_and_site() {
        let db = synthetic::random_database(5, 2);
        let export = export(&db, BvhRequest::Pose(2)).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&joints_json(&db, &export).unwrap()).unwrap();
        assert_eq!(json["format"], JOINTS_FORMAT);
        assert_eq!(json["frames"].as_array().unwrap().len(), 1);
        assert_eq!(json["frames"][0]["pose"], 2);
        assert_eq!(json["sites"]["pelvis"]["joint"], "root");
        // The wrist is the end of a leaf bone: the radius's End Site.
        assert_eq!(json["sites"]["left_wrist"]["joint"], "lradius");
        assert_eq!(json["sites"]["left_wrist"]["end"], "tail");
        let pelvis = json["frames"][0]["joints"]["pelvis"].as_array().unwrap();
        assert!(pelvis.iter().all(|v| v.as_f64().unwrap().abs() < 1e-9));
        assert!(export_error(&db, BvhRequest::Pose(5)).contains("no pose 5"));
        assert!(
            export_error(
                &db,
                BvhRequest::Clip {
                    pose: 1,
                    seconds: -1.0
                }
            )
            .contains("clip around pose 1")
        );
    }

    fn export_error(db: &Database, request: BvhRequest) -> String {
        format!("{:#}", export(db, request).unwrap_err())
    }
}
