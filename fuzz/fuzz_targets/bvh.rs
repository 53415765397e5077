//! BVH files: `import` (parse, joint map, units, conversion) on arbitrary bytes (as lossy UTF-8),
//! with the built-in maps and with a fixed map file's names. A motion it accepts must pose
//! without panicking, its skeleton must validate, and it must survive a database round trip.
#![no_main]

use kamae_builder::bvh::{ImportOptions, JointMap, SkipFirstFrame, Units, import, parse_bvh};
use kamae_core::db::{NewPose, SourceFormat, Trial};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _run = kamae_fuzz::Run::start(data.len());
    let text = String::from_utf8_lossy(data);
    let path = Path::new("fuzz.bvh");
    // The parser alone: whatever it accepts is consistent.
    if let Ok(bvh) = parse_bvh(&text, path) {
        assert_eq!(bvh.values.len(), bvh.frame_count() * bvh.channel_count);
        assert!(bvh.values.iter().all(|v| v.is_finite()));
        assert!(bvh.frame_time > 0.0);
        for (i, j) in bvh.joints.iter().enumerate() {
            assert!(j.parent.is_none_or(|p| p < i), "a parent after its child");
        }
    }
    let fixed = JointMap::from_json(
        r#"{"pelvis": "hip", "neck": "neck", "left_elbow": "le", "left_wrist": "lw",
            "right_elbow": "re", "right_wrist": "rw", "left_knee": "lk", "left_ankle": "la",
            "right_knee": "rk", "right_ankle": "ra", "left_hip": "lh", "right_hip": "rh",
            "head": "head"}"#,
    )
    .ok();
    // One tally per run: (imports accepted, imports rejected).
    let (mut accepted, mut rejected) = (0, 0);
    for options in [
        ImportOptions::default(),
        ImportOptions {
            units: Some(Units::Centimetres),
            skip_first_frame: SkipFirstFrame::Yes,
            joint_map: fixed,
            ..ImportOptions::default()
        },
    ] {
        let converted = match import(&text, path, &options) {
            Ok(c) => c,
            Err(e) => {
                let _ = e.to_string();
                rejected += 1;
                continue;
            }
        };
        accepted += 1;
        let s = &converted.skeleton;
        assert_eq!(s.validate(), Ok(()), "import returned an invalid skeleton");
        assert_eq!(converted.motion.channel_count(), s.channel_count());
        for (_, values) in converted.motion.frames().take(4) {
            assert!(values.iter().all(|v| v.is_finite()));
            let posed = s.pose(values);
            let _ = s.major_joints(&posed);
            let _ = s.facing_yaw(&posed);
        }
        let trial = Trial {
            subject: "fz".into(),
            trial: "01".into(),
            file: "fuzz.bvh".into(),
            frame_time_s: converted.frame_time as f32,
            source: SourceFormat::Bvh,
            ..Trial::default()
        };
        let poses: Vec<NewPose> = converted
            .motion
            .frames()
            .take(3)
            .map(|(frame, values)| NewPose {
                trial: 0,
                frame,
                channels: values.to_vec(),
            })
            .collect();
        kamae_fuzz::assert_database_round_trip(s, trial, &poses);
    }
    kamae_fuzz::tally(accepted, rejected);
});
