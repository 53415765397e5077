//! The database loader: `Database::from_bytes` (header, checksum, payload) and
//! `Database::from_payload` (straight to the decoder and validator, past the checksum) on the
//! same bytes. A database that loads must be canonical (saving it gives back the same bytes) and
//! every accessor, a search and a thumbnail must work on it without panicking.
#![no_main]

use kamae_core::db::HEADER_LEN;
use kamae_core::render::{Figure, RenderStyle, render_figure};
use kamae_core::{Database, JOINT_COUNT, QueryOptions, SearchOptions, Sketch};
use libfuzzer_sys::fuzz_target;

fn exercise(db: &Database) {
    let poses = db.pose_count();
    for id in (0..poses.min(3)).chain(poses.saturating_sub(1)..poses) {
        let id = id as u32;
        let pose = db.pose(id).expect("a loaded pose has its trial");
        let channels = db.channels(id).expect("a loaded pose has its channels");
        let skeleton = db.skeleton_of(id).expect("a loaded pose has its skeleton");
        assert_eq!(channels.len(), skeleton.channel_count());
        let _ = db.posed_skeleton(id);
        let view = db.views().get(0).expect("a loaded database has a view");
        if let Some(figure) = Figure::of_pose(db, id) {
            let _ = render_figure(&figure, &view, 24, 24, &RenderStyle::default());
        }
        let camera = view.camera();
        let mut sketch: Sketch = [None; JOINT_COUNT];
        for (s, j) in sketch.iter_mut().zip(pose.joints) {
            *s = Some(camera.project(*j));
        }
        let options = SearchOptions {
            k: 5,
            ..SearchOptions::default()
        };
        let result = db.search_sketch(&sketch, &QueryOptions::default(), &options);
        assert!(result.hits.len() <= 5);
    }
}

fn check(bytes: &[u8]) -> bool {
    let db = match Database::from_bytes(bytes) {
        Ok(db) => db,
        Err(e) => {
            let _ = e.to_string();
            return false;
        }
    };
    assert_eq!(
        db.to_bytes(),
        bytes,
        "a loaded database saves to different bytes"
    );
    exercise(&db);
    true
}

fuzz_target!(|data: &[u8]| {
    let _run = kamae_fuzz::Run::start(data.len());
    let file_loaded = check(data);
    let payload_loaded = match Database::from_payload(data) {
        Err(e) => {
            let _ = e.to_string();
            false
        }
        Ok(db) => {
            let bytes = db.to_bytes();
            assert_eq!(
                &bytes[HEADER_LEN..],
                data,
                "a decoded payload encodes differently"
            );
            exercise(&db);
            true
        }
    };
    // Per loader call: two a run.
    let accepted = u64::from(file_loaded) + u64::from(payload_loaded);
    kamae_fuzz::tally(accepted, 2 - accepted);
});
