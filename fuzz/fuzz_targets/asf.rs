//! ASF skeletons: `parse_asf` on arbitrary bytes (as lossy UTF-8). A skeleton it accepts must
//! be valid, pose without panicking, and survive a database round trip.
#![no_main]

use kamae_builder::acclaim::parse_asf;
use kamae_core::db::{NewPose, Trial};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _run = kamae_fuzz::Run::start(data.len());
    let text = String::from_utf8_lossy(data);
    let asf = match parse_asf(&text, Path::new("fuzz.asf")) {
        Ok(asf) => asf,
        Err(e) => {
            let _ = e.to_string();
            kamae_fuzz::tally(0, 1);
            return;
        }
    };
    kamae_fuzz::tally(1, 0);
    let s = &asf.skeleton;
    assert_eq!(
        s.validate(),
        Ok(()),
        "parse_asf returned an invalid skeleton"
    );
    assert_eq!(asf.limits.len(), s.bones.len());
    let n = s.channel_count();
    for value in [0.0f32, 0.5, -3.0] {
        let posed = s.pose(&vec![value; n]);
        let _ = s.major_joints(&posed);
        let _ = s.facing_yaw(&posed);
    }
    // Whatever the parser accepts, a database can store and load back unchanged.
    let trial = Trial {
        subject: "fz".into(),
        trial: "01".into(),
        file: "fuzz.amc".into(),
        ..Trial::default()
    };
    let pose = NewPose {
        trial: 0,
        frame: 1,
        channels: vec![0.25; n],
    };
    kamae_fuzz::assert_database_round_trip(s, trial, &[pose]);
});
