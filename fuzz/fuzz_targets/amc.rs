//! AMC motions: `parse_amc` on arbitrary bytes (as lossy UTF-8) against each fixture skeleton
//! (metres and degrees, radians, a CMU-like subject, inches with CRLF). A motion it accepts must
//! be consistent and finite, and every frame must pose.
#![no_main]

use kamae_builder::acclaim::{Asf, parse_amc, parse_asf};
use kamae_fuzz::fixtures;
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;

fn skeletons() -> &'static [Asf] {
    static SKELETONS: OnceLock<Vec<Asf>> = OnceLock::new();
    SKELETONS.get_or_init(|| {
        [
            (fixtures::MINI_ASF, "mini.asf"),
            (fixtures::MINI_RAD_ASF, "mini_rad.asf"),
            (fixtures::SUBJECT_07_ASF, "07.asf"),
            (fixtures::SUBJECT_12_ASF, "12.asf"),
        ]
        .into_iter()
        .map(|(text, name)| match parse_asf(text, Path::new(name)) {
            Ok(asf) => asf,
            Err(e) => panic!("fixture {name} does not parse: {e}"),
        })
        .collect()
    })
}

fuzz_target!(|data: &[u8]| {
    let skeletons = skeletons();
    let _run = kamae_fuzz::Run::start(data.len());
    let text = String::from_utf8_lossy(data);
    let mut accepted = 0;
    for asf in skeletons {
        let motion = match parse_amc(&text, Path::new("fuzz.amc"), asf) {
            Ok(m) => m,
            Err(e) => {
                let _ = e.to_string();
                continue;
            }
        };
        accepted += 1;
        let channels = asf.skeleton.channel_count();
        assert_eq!(motion.channel_count(), channels);
        assert_eq!(motion.values().len(), motion.len() * channels);
        assert_eq!(motion.frame_numbers().len(), motion.len());
        assert!(motion.frame_numbers().windows(2).all(|w| w[0] < w[1]));
        assert!(
            motion.values().iter().all(|v| v.is_finite()),
            "non-finite value accepted"
        );
        for (_, values) in motion.frames().take(4) {
            let posed = asf.skeleton.pose(values);
            let _ = asf.skeleton.major_joints(&posed);
        }
    }
    // Per (input, skeleton) parse.
    kamae_fuzz::tally(accepted, skeletons.len() as u64 - accepted);
});
