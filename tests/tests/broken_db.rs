//! The committed corpus of broken database files (`tests/corpus/broken-db`, written by
//! `cargo run -p kamae-core --example broken_corpus -- tests/corpus/broken-db`): each file must
//! fail to load with its own error (variant and message, as `MANIFEST.tsv` says), and loading
//! it must allocate no more than twice the file's size (plus a small constant for the error
//! message), however large the lengths the file claims.
//!
//! Why twice and not once: a file that decodes in full before a check fails (a NaN, a bad index)
//! holds its tables in memory, and those are wider than their encoding (a bone is about 90 bytes
//! in memory and 65 in the file) and grow by doubling, since the decoder no longer trusts the
//! claimed lengths to size them (`db::bounded_vec`). What matters is that no *claimed* length
//! drives allocation: the files whose length fields say 2^60 allocate no more than any other.

// Test helpers: a missing fixture is a failed test.
#![allow(clippy::expect_used)]

use crate::alloc_count::peak_bytes_single_threaded;
use kamae_core::Database;
use kamae_core::db::DbError;
use kamae_core::synthetic::random_database;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Allocation every load may make whatever the file: the error's message and small tables.
const SLACK_BYTES: usize = 1024;
/// Bytes of allocation allowed per byte of file.
const BYTES_PER_FILE_BYTE: usize = 2;

fn within_budget(peak: usize, file_len: usize) -> bool {
    peak <= BYTES_PER_FILE_BYTE * file_len + SLACK_BYTES
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus/broken-db")
}

struct Row {
    file: String,
    variant: String,
    message: String,
    what: String,
}

fn manifest() -> Vec<Row> {
    let text = std::fs::read_to_string(corpus_dir().join("MANIFEST.tsv")).expect("MANIFEST.tsv");
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| {
            let cols: Vec<&str> = l.split('\t').collect();
            assert_eq!(cols.len(), 4, "MANIFEST.tsv row `{l}`");
            Row {
                file: cols[0].into(),
                variant: cols[1].into(),
                message: cols[2].into(),
                what: cols[3].into(),
            }
        })
        .collect()
}

/// The name of a `DbError`'s variant, from its `Debug` form.
fn variant(e: &DbError) -> String {
    let debug = format!("{e:?}");
    debug
        .split(|c: char| !c.is_alphanumeric())
        .next()
        .unwrap_or_default()
        .to_owned()
}

#[test]
fn every_broken_file_gets_its_own_error_without_allocating_beyond_its_size() {
    let rows = manifest();
    assert!(rows.len() >= 60, "{} files in the manifest", rows.len());
    let listed: BTreeSet<&str> = rows.iter().map(|r| r.file.as_str()).collect();
    let present: BTreeSet<String> = std::fs::read_dir(corpus_dir())
        .expect("corpus folder")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".kamae"))
        .collect();
    let present: BTreeSet<&str> = present.iter().map(String::as_str).collect();
    assert_eq!(listed, present, "MANIFEST.tsv and the files disagree");

    let mut failures = Vec::new();
    let mut messages = BTreeSet::new();
    for row in &rows {
        let bytes = std::fs::read(corpus_dir().join(&row.file)).expect("read corpus file");
        let (result, peak) = peak_bytes_single_threaded(|| {
            let r = Database::from_bytes(&bytes);
            // Formatting the message is part of reporting the error: count it too.
            r.map(|db| db.pose_count())
                .map_err(|e| (variant(&e), e.to_string()))
        });
        match (&result, row.variant.as_str()) {
            (Ok(_), "Ok") => continue,
            (Ok(poses), _) => failures.push(format!(
                "{}: loaded ({poses} poses), expected {} ({})",
                row.file, row.variant, row.what
            )),
            (Err((got, message)), _) => {
                if *got != row.variant || !message.contains(&row.message) {
                    failures.push(format!(
                        "{}: expected {} containing `{}`, got {got}: {message} ({})",
                        row.file, row.variant, row.message, row.what
                    ));
                }
                if !within_budget(peak, bytes.len()) {
                    failures.push(format!(
                        "{}: loading allocated {peak} bytes at its peak, over twice the file's {} bytes ({})",
                        row.file,
                        bytes.len(),
                        row.what
                    ));
                }
                messages.insert(message.clone());
            }
        }
        eprintln!(
            "{:48} {:>6} B file, peak {:>6} B: {:?}",
            row.file,
            bytes.len(),
            peak,
            result
        );
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
    // Errors say what is wrong in their own words: at least 60 distinct messages (cuts at
    // different table boundaries may share the decoder's "unexpected end" wording).
    assert!(
        messages.len() >= 60,
        "only {} distinct messages",
        messages.len()
    );
}

#[test]
fn a_large_damaged_database_allocates_at_most_twice_its_size() {
    // 400 poses: here the pose tables, not the skeleton, make up most of the file.
    let good = random_database(400, 5).to_bytes();
    let payload = &good[kamae_core::db::HEADER_LEN..];
    let mut worst = (0.0f64, 0usize);
    for cut in (1..20).map(|i| payload.len() * i / 20) {
        let mut bytes = good[..kamae_core::db::HEADER_LEN].to_vec();
        bytes[12..20].copy_from_slice(&(cut as u64).to_le_bytes());
        // A correct header for the cut payload, so that the cut reaches the decoder: the length
        // set by hand, the checksum as the loader reports having computed it.
        bytes.extend_from_slice(&payload[..cut]);
        let checksum = match Database::from_bytes(&bytes) {
            Err(DbError::Checksum { actual, .. }) => actual,
            other => panic!("cut at {cut}: expected a checksum error first, got {other:?}"),
        };
        bytes[20..28].copy_from_slice(&checksum.to_le_bytes());
        let (result, peak) =
            peak_bytes_single_threaded(|| Database::from_bytes(&bytes).map(|_| ()));
        assert!(
            matches!(result, Err(DbError::Decode(_))),
            "cut at {cut}: {result:?}"
        );
        assert!(
            within_budget(peak, bytes.len()),
            "cut at {cut}: {peak} bytes allocated for a {}-byte file",
            bytes.len()
        );
        let ratio = peak as f64 / bytes.len() as f64;
        if ratio > worst.0 {
            worst = (ratio, cut);
        }
    }
    eprintln!("worst peak/size ratio {:.2} (cut at {})", worst.0, worst.1);
}

#[test]
fn opening_a_huge_file_that_is_not_a_database_reads_only_its_header() {
    // A 4 GiB sparse file (no disk space used): a video or disk image chosen by mistake. The
    // loader must refuse it from its header, without reading 4 GiB into memory.
    let dir = std::env::temp_dir().join(format!("kamae-tests-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let size = 4u64 << 30;
    let not_db = dir.join("movie.mp4");
    let wrong_length = dir.join("claims-little.kamae");
    let make = |path: &Path, head: &[u8]| {
        std::fs::write(path, head).expect("write head");
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .expect("open");
        file.set_len(size).expect("sparse file");
    };
    make(&not_db, b"\0\0\0\x20ftypisom");
    let mut header = random_database(2, 1).to_bytes()[..kamae_core::db::HEADER_LEN].to_vec();
    header[12..20].copy_from_slice(&100u64.to_le_bytes());
    make(&wrong_length, &header);

    let (result, peak) = peak_bytes_single_threaded(|| Database::load(&not_db).map(|_| ()));
    let message = result.expect_err("not a database").to_string();
    assert!(
        message.contains("movie.mp4") && message.contains("not a Kamae database"),
        "{message}"
    );
    assert!(
        peak < 64 << 10,
        "{peak} bytes allocated to refuse a 4 GiB file"
    );

    let (result, peak) = peak_bytes_single_threaded(|| Database::load(&wrong_length).map(|_| ()));
    let message = result.expect_err("wrong length").to_string();
    let expected = format!(
        "declares a payload of 100 bytes but {} bytes follow",
        size - 28
    );
    assert!(message.contains(&expected), "{message}");
    assert!(
        peak < 64 << 10,
        "{peak} bytes allocated to refuse a 4 GiB file"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Not a pass/fail check: measures how much a small but valid file can make the loader
/// allocate, since the features (one per pose and view) are derived at load time and the format
/// allows up to `MAX_VIEWS` = 4,096 views. See RELIABILITY.md (the broken-database corpus).
#[test]
#[ignore = "a measurement; run with --ignored --nocapture"]
fn many_views_amplify_a_small_file() {
    use kamae_core::ViewSet;
    use kamae_core::db::{DbMeta, NewPose, Trial};
    use kamae_core::synthetic::{SplitMix64, random_channels, stick_skeleton};
    let skeleton = stick_skeleton();
    let mut rng = SplitMix64::new(3);
    for (azimuths, poses) in [(8u32, 256usize), (360, 256), (4096, 256)] {
        let views = ViewSet::grid(azimuths, &[0.0]);
        let new: Vec<NewPose> = (0..poses)
            .map(|i| NewPose {
                trial: 0,
                frame: i as u32,
                channels: random_channels(&skeleton, &mut rng),
            })
            .collect();
        let trial = Trial {
            subject: "1".into(),
            trial: "1".into(),
            ..Trial::default()
        };
        let db = Database::new(
            DbMeta::default(),
            views,
            vec![skeleton.clone()],
            vec![trial],
            &new,
            None,
        )
        .expect("valid");
        let bytes = db.to_bytes();
        drop(db);
        let (result, peak) =
            peak_bytes_single_threaded(|| Database::from_bytes(&bytes).map(|d| d.feature_count()));
        let features = result.expect("loads");
        eprintln!(
            "{azimuths:>5} views x {poses} poses: file {:>7} B, {features:>9} features, peak {:>10} B while loading ({:.0}x the file)",
            bytes.len(),
            peak,
            peak as f64 / bytes.len() as f64
        );
    }
}

/// The limits that bound a loaded index hold for new databases too: the builder cannot write a
/// file that no loader would open.
#[test]
fn a_database_beyond_the_view_limit_cannot_be_made() {
    use kamae_core::ViewSet;
    use kamae_core::db::{DbMeta, MAX_VIEWS, NewPose, Trial};
    use kamae_core::synthetic::{SplitMix64, random_channels, stick_skeleton};
    let skeleton = stick_skeleton();
    let mut rng = SplitMix64::new(5);
    let poses = [NewPose {
        trial: 0,
        frame: 1,
        channels: random_channels(&skeleton, &mut rng),
    }];
    let trial = Trial {
        subject: "1".into(),
        trial: "1".into(),
        ..Trial::default()
    };
    let make = |azimuths: u32| {
        Database::new(
            DbMeta::default(),
            ViewSet::grid(azimuths, &[0.0]),
            vec![skeleton.clone()],
            vec![trial.clone()],
            &poses,
            None,
        )
    };
    let at_limit = make(MAX_VIEWS as u32).expect("4,096 views are allowed");
    assert_eq!(at_limit.feature_count(), MAX_VIEWS);
    match make(MAX_VIEWS as u32 + 1) {
        Err(DbError::Invalid(message)) => assert!(
            message.contains("4097 views is more than a database may have"),
            "{message}"
        ),
        other => panic!(
            "expected Invalid, got {:?}",
            other.map(|d| d.feature_count())
        ),
    }
}
