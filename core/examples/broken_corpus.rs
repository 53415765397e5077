//! Writes the corpus of broken database files that `tests/tests/broken_db.rs` loads, and the
//! synthetic seeds of the database fuzz target:
//! `cargo run -p kamae-core --example broken_corpus -- tests/corpus/broken-db fuzz/seeds/database`.
//!
//! Run it in the same commit as any change of the format (`db::FORMAT_VERSION`), together with
//! a rebuild of `assets/default.kamae`.
//!
//! Every file is a small valid database (3 stick-figure poses, 24 views, a kept-feature bitset,
//! one build note) with one defect: at the header (empty, truncated at every header field, bad
//! magic, other versions, wrong lengths and checksums), truncated at every boundary of the
//! payload's top-level tables (as a cut copy leaves it, and with the header fixed up so that
//! the cut reaches the decoder), or damaged inside the payload *with a correct checksum* so that
//! it reaches the decoder and the validator (length fields of 2^60, NaN and infinite numbers,
//! indices that point at nothing, tables of the wrong length, bad enum tags, invalid UTF-8).
//!
//! Next to the files it writes `MANIFEST.tsv`: for each file the [`DbError`] variant it must
//! fail with, a fragment of the message, and what is broken. The generator is deterministic:
//! re-running it gives the same bytes unless the format changed.
//!
//! The payload is the encoding of the database's `StoredDb`; this example damages it through
//! the library's own public encoding (`db::encode_payload`, `db::encode_part`, `db::file_bytes`),
//! so it never copies the format's structs or checksum, and it checks that the encoding
//! re-encodes a real database's payload byte for byte and that its checksum agrees with the
//! library's, so a change to the format fails here rather than making a silently wrong corpus.
//!
//! [`DbError`]: kamae_core::db::DbError

use kamae_core::db::{
    BuildParams, DbMeta, FORMAT_VERSION, HEADER_LEN, NewPose, Note, StoredDb, Trial, encode_part,
    encode_payload, file_bytes,
};
use kamae_core::skeleton::JointSite;
use kamae_core::synthetic::{SplitMix64, random_channels, stick_skeleton};
use kamae_core::{Database, ViewSet};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The encoding of any part of the payload, as the library writes it.
fn encode<T: Serialize + ?Sized>(value: &T) -> Result<Vec<u8>, String> {
    Ok(encode_part(value))
}

/// A file around `payload` with a correct header (the library's own header and checksum).
fn file(payload: &[u8]) -> Vec<u8> {
    file_bytes(payload)
}

/// The base database: small, with every table non-empty.
fn base() -> Result<Database, String> {
    let skeleton = stick_skeleton();
    let mut rng = SplitMix64::new(2024);
    let poses: Vec<NewPose> = (0..3)
        .map(|i| NewPose {
            trial: 0,
            frame: 1 + 10 * i,
            channels: random_channels(&skeleton, &mut rng),
        })
        .collect();
    let views = ViewSet::paper();
    let kept: Vec<bool> = (0..poses.len() * views.len()).map(|i| i % 5 != 3).collect();
    let meta = DbMeta {
        title: "Broken-file corpus base".into(),
        provenance: "kamae-core example broken_corpus".into(),
        licence: "Generated; no restrictions.".into(),
        attribution: String::new(),
        build: BuildParams {
            stride: 10,
            dedup_threshold: Some(85),
            builder: "broken_corpus".into(),
            notes: vec![Note {
                key: "purpose".into(),
                value: "tests".into(),
            }],
        },
    };
    let trial = Trial {
        subject: "99".into(),
        trial: "01".into(),
        description: "stick figure".into(),
        skeleton: 0,
        frame_count: 30,
        file: "99/99_01.amc".into(),

        ..Trial::default()
    };
    Database::new(
        meta,
        views,
        vec![skeleton],
        vec![trial],
        &poses,
        Some(&kept),
    )
    .map_err(|e| e.to_string())
}

/// One file of the corpus and what loading it must say.
struct Case {
    name: String,
    bytes: Vec<u8>,
    variant: &'static str,
    message: String,
    what: String,
}

struct Corpus {
    cases: Vec<Case>,
}

impl Corpus {
    fn add(
        &mut self,
        name: &str,
        bytes: Vec<u8>,
        variant: &'static str,
        message: &str,
        what: &str,
    ) {
        self.cases.push(Case {
            name: format!("{name}.kamae"),
            bytes,
            variant,
            message: message.to_owned(),
            what: what.to_owned(),
        });
    }

    /// A file whose payload is `stored` (re-encoded) with a correct header.
    fn add_stored(
        &mut self,
        name: &str,
        stored: &StoredDb,
        variant: &'static str,
        message: &str,
        what: &str,
    ) -> Result<(), String> {
        let payload = encode_payload(stored);
        self.add(name, file(&payload), variant, message, what);
        Ok(())
    }
}

/// `payload` with the u64 at `offset` replaced, as a file with a correct header.
fn with_u64(payload: &[u8], offset: usize, value: u64) -> Vec<u8> {
    let mut p = payload.to_vec();
    p[offset..offset + 8].copy_from_slice(&value.to_le_bytes());
    file(&p)
}

fn build(corpus: &mut Corpus) -> Result<(), String> {
    let db = base()?;
    let good = db.to_bytes();
    let payload = &good[HEADER_LEN..];
    let stored = db.stored().clone();
    if encode_payload(&stored) != payload || file(payload) != good {
        return Err("the library's public encoding no longer gives the file's bytes".into());
    }
    let n = payload.len() as u64;
    let ends = stored.table_ends().to_vec();
    if ends.last() != Some(&payload.len()) {
        return Err("table boundaries do not add up to the payload".into());
    }

    corpus.add(
        "valid-control",
        good.clone(),
        "Ok",
        "",
        "the undamaged base file: it loads",
    );

    // --- The header.
    corpus.add(
        "empty",
        vec![],
        "TooShort",
        "file is 0 bytes",
        "an empty file",
    );
    for (cut, after) in [
        (8, "magic"),
        (12, "version"),
        (20, "length"),
        (27, "checksum-minus-one"),
    ] {
        corpus.add(
            &format!("header-cut-after-{after}"),
            good[..cut].to_vec(),
            "TooShort",
            &format!("file is {cut} bytes, shorter than the 28-byte header"),
            &format!("the file cut to its first {cut} bytes, inside the header"),
        );
    }
    corpus.add(
        "header-only",
        good[..HEADER_LEN].to_vec(),
        "LengthMismatch",
        &format!("declares a payload of {n} bytes but 0 bytes follow"),
        "the header alone, still declaring the whole payload",
    );
    corpus.add(
        "header-only-empty-payload",
        file(&[]),
        "Decode",
        "payload does not decode",
        "a correct header for an empty payload",
    );
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR".to_vec();
    png.resize(64, 0);
    corpus.add(
        "bad-magic-png",
        png,
        "BadMagic",
        "not a Kamae database: bytes 0..8 are [89, 50, 4e, 47",
        "a PNG file",
    );
    corpus.add(
        "bad-magic-text",
        b"# this is an ASF file, not a database\n:version 1.10\n".to_vec(),
        "BadMagic",
        "not a Kamae database",
        "a text file",
    );
    corpus.add(
        "bad-magic-short",
        b"KAMAEDB?\x01".to_vec(),
        "BadMagic",
        "not a Kamae database",
        "9 bytes with the wrong magic (shorter than a header: the magic is still reported)",
    );
    let mut b = good.clone();
    b[0] = b'k';
    corpus.add(
        "bad-magic-one-letter",
        b,
        "BadMagic",
        "not a Kamae database",
        "a valid file with its first byte changed",
    );
    let next = FORMAT_VERSION + 1;
    let previous = FORMAT_VERSION - 1;
    for (name, version, variant, message) in [
        (
            "version-next-newer".to_owned(),
            next,
            "NewerVersion",
            format!("format version {next} (byte offset 8) is newer"),
        ),
        (
            "version-max-newer".to_owned(),
            u32::MAX,
            "NewerVersion",
            "format version 4294967295 (byte offset 8) is newer".to_owned(),
        ),
        (
            "version-previous-older".to_owned(),
            previous,
            "OlderVersion",
            format!(
                "format version {previous} (byte offset 8) is older than this build of Kamae reads (version {FORMAT_VERSION}); rebuild it from its mocap files with `kamae-builder build"
            ),
        ),
        (
            "version-0".to_owned(),
            0,
            "UnsupportedVersion",
            "format version 0 (byte offset 8) is not one this build reads".to_owned(),
        ),
    ] {
        let mut b = good.clone();
        b[8..12].copy_from_slice(&version.to_le_bytes());
        corpus.add(
            &name,
            b,
            variant,
            &message,
            &format!("format version {version} in the header"),
        );
    }
    for (name, declared, what) in [
        (
            "header-length-2p60",
            1u64 << 60,
            "a payload length of 2^60 in the header",
        ),
        (
            "header-length-max",
            u64::MAX,
            "a payload length of 2^64-1 in the header",
        ),
        (
            "header-length-short-by-one",
            n - 1,
            "a payload length one byte short",
        ),
        (
            "header-length-zero",
            0,
            "a payload length of 0 before a whole payload",
        ),
    ] {
        let mut b = good.clone();
        b[12..20].copy_from_slice(&declared.to_le_bytes());
        corpus.add(
            name,
            b,
            "LengthMismatch",
            &format!("declares a payload of {declared} bytes but {n} bytes follow"),
            what,
        );
    }
    let mut b = good.clone();
    b.extend_from_slice(b"junk");
    corpus.add(
        "appended-junk",
        b,
        "LengthMismatch",
        &format!("declares a payload of {n} bytes but {} bytes follow", n + 4),
        "four bytes appended after a valid file",
    );
    let mut b = good.clone();
    b[20] ^= 1;
    corpus.add(
        "checksum-field-wrong",
        b,
        "Checksum",
        "the file is corrupt",
        "one bit of the checksum field flipped",
    );
    let mut b = good.clone();
    let mid = HEADER_LEN + ends[7] - 3;
    b[mid] ^= 0x40;
    corpus.add(
        "payload-bit-flipped",
        b,
        "Checksum",
        "the file is corrupt",
        "one bit of a stored joint flipped, header unchanged",
    );

    // --- Truncation at every table boundary: as a cut copy leaves it (the header disagrees) and
    // with the header fixed (the decoder runs out of bytes).
    for (i, &end) in ends.iter().enumerate() {
        let cuts: Vec<(usize, String)> = if end == payload.len() {
            vec![(end - 1, format!("{}-minus-one-byte", StoredDb::TABLES[i]))]
        } else {
            vec![(end, format!("after-{}", StoredDb::TABLES[i]))]
        };
        for (cut, label) in cuts {
            corpus.add(
                &format!("cut-{:02}-{label}", i + 1),
                good[..HEADER_LEN + cut].to_vec(),
                "LengthMismatch",
                &format!("declares a payload of {n} bytes but {cut} bytes follow"),
                &format!(
                    "cut after {cut} payload bytes (the end of table `{}`)",
                    StoredDb::TABLES[i]
                ),
            );
            corpus.add(
                &format!("cut-{:02}-{label}-header-fixed", i + 1),
                file(&payload[..cut]),
                "Decode",
                "payload does not decode",
                &format!(
                    "the payload cut after {cut} bytes (table `{}`), header recomputed \
                     so that the cut reaches the decoder",
                    StoredDb::TABLES[i]
                ),
            );
        }
    }
    // Cuts in the middle of a table.
    for (i, label) in [(1, "views"), (2, "skeletons"), (7, "pose_joints_mm")] {
        let cut = (ends[i - 1] + ends[i]) / 2;
        corpus.add(
            &format!("cut-inside-{label}-header-fixed"),
            file(&payload[..cut]),
            "Decode",
            "payload does not decode",
            &format!(
                "the payload cut in the middle of table `{label}` (byte {cut}), header recomputed"
            ),
        );
    }
    let mut long = payload.to_vec();
    long.extend_from_slice(&[0, 0, 0]);
    corpus.add(
        "payload-trailing-bytes",
        file(&long),
        "TrailingBytes",
        "3 unexpected bytes after the payload's last table",
        "three zero bytes after the last table, header recomputed",
    );

    // --- Length fields of 2^60 (and 2^64-1) inside the payload, checksum correct.
    let title_len = 0;
    let views_len = ends[0] + 8 + stored.views.name.len();
    let skeletons_len = ends[1];
    let skeleton_name_len = ends[1] + 8;
    let bones_len = skeleton_name_len
        + 8
        + stored.skeletons[0].name.len()
        + encode(&stored.skeletons[0].root)?.len();
    let trials_len = ends[2];
    let joints_len = ends[6];
    let kept_len = ends[9];
    for (name, offset, value, table) in [
        (
            "len-2p60-title",
            title_len,
            1u64 << 60,
            "meta.title (a string)",
        ),
        ("len-2p60-views", views_len, 1 << 60, "views.views"),
        ("len-2p60-skeletons", skeletons_len, 1 << 60, "skeletons"),
        (
            "len-2p60-skeleton-name",
            skeleton_name_len,
            1 << 60,
            "skeletons[0].name (a string)",
        ),
        ("len-2p60-bones", bones_len, 1 << 60, "skeletons[0].bones"),
        ("len-max-trials", trials_len, u64::MAX, "trials (2^64-1)"),
        (
            "len-2p60-pose-joints",
            joints_len,
            1 << 60,
            "pose_joints_mm",
        ),
        ("len-2p60-kept", kept_len, 1 << 60, "kept"),
    ] {
        let b = with_u64(payload, offset, value);
        // Check the offset really is that length field: it must hold the true length now.
        let true_len = u64::from_le_bytes(
            payload[offset..offset + 8]
                .try_into()
                .map_err(|_| "offset")?,
        );
        let expected_len = match name {
            "len-2p60-title" => stored.meta.title.len(),
            "len-2p60-views" => stored.views.views.len(),
            "len-2p60-skeletons" => stored.skeletons.len(),
            "len-2p60-skeleton-name" => stored.skeletons[0].name.len(),
            "len-2p60-bones" => stored.skeletons[0].bones.len(),
            "len-max-trials" => stored.trials.len(),
            "len-2p60-pose-joints" => stored.pose_joints_mm.len(),
            _ => stored.kept.len(),
        } as u64;
        if true_len != expected_len {
            return Err(format!(
                "{name}: byte {offset} is not the length field of {table}"
            ));
        }
        corpus.add(
            name,
            b,
            "Decode",
            "payload does not decode",
            &format!("the length field of {table} set to {value}, checksum correct"),
        );
    }

    // --- Bad tags and text, checksum correct.
    let dof_offset = {
        // The first bone with a degree of freedom: its first `dofs` entry (a u32 variant index).
        let skeleton = &stored.skeletons[0];
        let mut offset = bones_len + 8;
        let mut found = None;
        for bone in &skeleton.bones {
            let len = encode(bone)?.len();
            if !bone.dofs.is_empty() {
                // name, parent, direction, length, axis, axis_order, dofs length: then the dofs.
                let before = 8
                    + bone.name.len()
                    + encode(&bone.parent)?.len()
                    + 12
                    + 4
                    + 12
                    + encode(&bone.axis_order)?.len()
                    + 8;
                found = Some(offset + before);
                break;
            }
            offset += len;
        }
        found.ok_or("no bone has a degree of freedom")?
    };
    let mut p = payload.to_vec();
    if u32::from_le_bytes(
        p[dof_offset..dof_offset + 4]
            .try_into()
            .map_err(|_| "dof")?,
    ) > 6
    {
        return Err("the computed offset is not a degree of freedom".into());
    }
    p[dof_offset..dof_offset + 4].copy_from_slice(&99u32.to_le_bytes());
    corpus.add(
        "bad-enum-dof",
        file(&p),
        "Decode",
        "payload does not decode",
        "a degree of freedom with variant index 99 (there are 7), checksum correct",
    );
    let parent_offset = bones_len + 8 + 8 + stored.skeletons[0].bones[0].name.len();
    let mut p = payload.to_vec();
    if p[parent_offset] > 1 {
        return Err("the computed offset is not an Option tag".into());
    }
    p[parent_offset] = 2;
    corpus.add(
        "bad-option-tag",
        file(&p),
        "Decode",
        "payload does not decode",
        "the first bone's `parent` Option with tag 2 (only 0 and 1 exist), checksum correct",
    );
    let mut p = payload.to_vec();
    p[8] = 0xff;
    corpus.add(
        "bad-utf8-title",
        file(&p),
        "Decode",
        "payload does not decode",
        "the title's first byte 0xff (not UTF-8), checksum correct",
    );

    // --- Decodes, but the tables are invalid: checksum correct.
    let mut s = stored.clone();
    s.views.views[0].azimuth_deg = f32::NAN;
    corpus.add_stored(
        "nan-view-azimuth",
        &s,
        "Invalid",
        "view 0 has a non-finite angle",
        "view 0's azimuth is NaN",
    )?;
    let mut s = stored.clone();
    s.views.views[23].roll_deg = f32::INFINITY;
    corpus.add_stored(
        "inf-view-roll",
        &s,
        "Invalid",
        "view 23 has a non-finite angle",
        "view 23's roll is +inf",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].root.position.y = f32::NAN;
    corpus.add_stored(
        "nan-root-position",
        &s,
        "Skeleton",
        "invalid skeleton 0: root position is not a finite number",
        "the skeleton's root position has a NaN",
    )?;
    let bone3 = stored.skeletons[0].bones[3].name.clone();
    let mut s = stored.clone();
    s.skeletons[0].bones[3].direction.x = f32::NAN;
    corpus.add_stored(
        "nan-bone-direction",
        &s,
        "Skeleton",
        &format!("invalid skeleton 0: direction of bone {bone3} is not a finite number"),
        "bone 3's direction has a NaN",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].bones[3].length = f32::NEG_INFINITY;
    corpus.add_stored(
        "inf-bone-length",
        &s,
        "Skeleton",
        &format!("invalid skeleton 0: length of bone {bone3} is not a finite number"),
        "bone 3's length is -inf",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].bones[3].axis[1] = f32::NAN;
    corpus.add_stored(
        "nan-bone-axis",
        &s,
        "Skeleton",
        &format!("invalid skeleton 0: axis of bone {bone3} is not a finite number"),
        "bone 3's axis has a NaN",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].bones[3].radius = f32::NAN;
    corpus.add_stored(
        "nan-bone-radius",
        &s,
        "Skeleton",
        &format!("invalid skeleton 0: radius of bone {bone3} is not a finite number"),
        "bone 3's drawing radius is NaN",
    )?;
    let mut s = stored.clone();
    let bone2 = s.skeletons[0].bones[2].name.clone();
    s.skeletons[0].bones[2].parent = Some(5);
    corpus.add_stored(
        "bone-parent-after-child",
        &s,
        "Skeleton",
        &format!(
            "invalid skeleton 0: bone 2 ({bone2}) has parent 5, which does not come before it"
        ),
        "bone 2 names bone 5 as its parent",
    )?;
    let bones = stored.skeletons[0].bones.len();
    let mut s = stored.clone();
    s.skeletons[0].major[1] = JointSite::BoneEnd(500);
    corpus.add_stored(
        "joint-site-missing-bone",
        &s,
        "Skeleton",
        &format!(
            "invalid skeleton 0: joint neck refers to bone 500, but the skeleton has {bones} bones"
        ),
        "the neck sits on bone 500 of a skeleton that has fewer",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].hips = Some([0, 999]);
    corpus.add_stored(
        "hips-missing-bone",
        &s,
        "Skeleton",
        &format!("invalid skeleton 0: hips refers to bone 999, but the skeleton has {bones} bones"),
        "a hip bone index past the bones",
    )?;
    let mut s = stored.clone();
    s.skeletons[0].head = Some(u16::MAX);
    corpus.add_stored(
        "head-missing-bone",
        &s,
        "Skeleton",
        &format!(
            "invalid skeleton 0: head refers to bone 65535, but the skeleton has {bones} bones"
        ),
        "the head bone index is 65535",
    )?;
    let mut s = stored.clone();
    s.trials[0].skeleton = 7;
    corpus.add_stored(
        "trial-missing-skeleton",
        &s,
        "Invalid",
        "trial 0 (99_01) names skeleton 7, but there are 1",
        "the trial points at skeleton 7; there is one",
    )?;
    for (name, frame_time_s, what) in [
        (
            "trial-frame-time-zero",
            0.0f32,
            "a trial whose frame time is 0 s",
        ),
        (
            "trial-frame-time-nan",
            f32::NAN,
            "a trial whose frame time is NaN",
        ),
    ] {
        let mut s = stored.clone();
        s.trials[0].frame_time_s = frame_time_s;
        corpus.add_stored(
            name,
            &s,
            "Invalid",
            &format!("trial 0 (99_01) has frame time {frame_time_s} s, expected a positive number"),
            what,
        )?;
    }
    let mut s = stored.clone();
    s.skeletons.clear();
    corpus.add_stored(
        "no-skeletons",
        &s,
        "Invalid",
        "trial 0 (99_01) names skeleton 0, but there are 0",
        "no skeletons at all, one trial",
    )?;
    let mut s = stored.clone();
    s.pose_trial[1] = 9;
    corpus.add_stored(
        "pose-missing-trial",
        &s,
        "Invalid",
        "pose 1 names trial 9, but there are 1 trials",
        "pose 1 points at trial 9; there is one",
    )?;
    let mut s = stored.clone();
    s.trials.clear();
    corpus.add_stored(
        "no-trials",
        &s,
        "Invalid",
        "pose 0 names trial 0, but there are 0 trials",
        "poses but no trials",
    )?;
    let mut s = stored.clone();
    s.pose_frame.pop();
    corpus.add_stored(
        "pose-tables-disagree-frames",
        &s,
        "Invalid",
        "pose tables disagree: 3 trials, 2 frames, 3 yaws, 90 joint values (expected 90)",
        "one frame number missing",
    )?;
    let mut s = stored.clone();
    s.pose_joints_mm.truncate(60);
    corpus.add_stored(
        "pose-tables-disagree-joints",
        &s,
        "Invalid",
        "pose tables disagree: 3 trials, 3 frames, 3 yaws, 60 joint values (expected 90)",
        "the third pose's joints missing",
    )?;
    let mut s = stored.clone();
    s.pose_yaw.push(0);
    corpus.add_stored(
        "pose-tables-disagree-yaws",
        &s,
        "Invalid",
        "pose tables disagree: 3 trials, 3 frames, 4 yaws",
        "a yaw too many",
    )?;
    let rotations = stored.rotations.len();
    let translations = stored.translations.len();
    let mut s = stored.clone();
    s.rotations.pop();
    let need = format!("poses need {rotations} rotation and {translations} translation values");
    let message = format!("{need}; the file has {} and {translations}", rotations - 1);
    corpus.add_stored(
        "rotations-short",
        &s,
        "Invalid",
        &message,
        "one rotation channel value missing",
    )?;
    let mut s = stored.clone();
    s.translations.extend([1, 2]);
    let message = format!("{need}; the file has {rotations} and {}", translations + 2);
    corpus.add_stored(
        "translations-long",
        &s,
        "Invalid",
        &message,
        "two translation values too many",
    )?;
    let words = stored.kept.len();
    let mut s = stored.clone();
    s.kept.push(u64::MAX);
    corpus.add_stored(
        "kept-bitset-too-long",
        &s,
        "Invalid",
        &format!(
            "kept-feature bitset has {} words; 3 poses x 24 views need {words}",
            words + 1
        ),
        "the kept-feature bitset has a word too many",
    )?;
    let mut s = stored.clone();
    s.kept.truncate(1);
    corpus.add_stored(
        "kept-bitset-too-short",
        &s,
        "Invalid",
        &format!("kept-feature bitset has 1 words; 3 poses x 24 views need {words}"),
        "the kept-feature bitset lacks the features of the last poses",
    )?;
    let mut s = stored.clone();
    s.ranges.bones.reverse();
    let (first, second) = (&s.ranges.bones[0].name, &s.ranges.bones[1].name);
    let message = format!("bone ranges are not sorted by name: {first:?} before {second:?}");
    corpus.add_stored(
        "ranges-unsorted",
        &s,
        "Invalid",
        &message,
        "the joint ranges out of name order (lookups would miss bones)",
    )?;
    let mut s = stored.clone();
    if let Some(bone) = s
        .ranges
        .bones
        .iter_mut()
        .find(|b| matches!(b.range, kamae_core::ranges::Range::Hinge { .. }))
    {
        let name = bone.name.clone();
        bone.range = kamae_core::ranges::Range::Hinge {
            min: 1.0,
            max: f32::NAN,
        };
        corpus.add_stored(
            "ranges-hinge-nan",
            &s,
            "Invalid",
            &format!("the range of bone {name:?} has bounds that are not finite and ordered"),
            "a hinge range with a NaN bound",
        )?;
    }
    let mut s = stored.clone();
    s.views.views.clear();
    s.kept.clear();
    corpus.add_stored(
        "views-empty",
        &s,
        "Invalid",
        "the view set is empty",
        "no views",
    )?;
    // Valid-looking sizes that would make the derived index enormous: caught before anything
    // is derived, so the file (tens of kilobytes) cannot demand gigabytes.
    let mut s = stored.clone();
    let one = s.views.views[0];
    s.views.views = vec![one; kamae_core::db::MAX_VIEWS + 1];
    s.kept.clear();
    corpus.add_stored(
        "views-too-many",
        &s,
        "Invalid",
        "4097 views is more than a database may have (at most 4096)",
        "4,097 views, one more than the format allows",
    )?;
    let mut s = stored.clone();
    s.views.views = vec![one; kamae_core::db::MAX_VIEWS];
    s.kept.clear();
    s.pose_trial = vec![0; 8_193];
    corpus.add_stored(
        "features-too-many",
        &s,
        "Invalid",
        "8193 poses x 4096 views = 33558528 features is more than a database may have",
        "8,193 poses (only in the pose-trial table) x 4,096 views: over 2^25 features",
    )?;
    Ok(())
}

/// Pose counts of the synthetic fuzz seeds (`synthetic-N.kamae` and `synthetic-N.payload`).
const FUZZ_SEED_POSES: [usize; 3] = [1, 2, 5];

/// Writes the database fuzz target's synthetic seeds: each a whole file and its bare payload
/// (the target loads both), from the library's own encoding.
fn write_fuzz_seeds(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for poses in FUZZ_SEED_POSES {
        let db = kamae_core::synthetic::random_database(poses, poses as u64);
        let payload = encode_payload(db.stored());
        write(
            &dir.join(format!("synthetic-{poses}.kamae")),
            &file(&payload),
        )?;
        write(&dir.join(format!("synthetic-{poses}.payload")), &payload)?;
    }
    println!("{}: {} seeds", dir.display(), 2 * FUZZ_SEED_POSES.len());
    Ok(())
}

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: broken_corpus OUTPUT_FOLDER [FUZZ_SEED_FOLDER] \
                 (e.g. tests/corpus/broken-db fuzz/seeds/database)";
    let dir = PathBuf::from(args.next().ok_or(usage)?);
    if let Some(seeds) = args.next() {
        write_fuzz_seeds(Path::new(&seeds))?;
    }
    let mut corpus = Corpus { cases: Vec::new() };
    build(&mut corpus)?;
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    // Remove the files of an earlier run, so that renamed cases leave nothing behind.
    for entry in std::fs::read_dir(&dir).map_err(|e| e.to_string())? {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.extension().is_some_and(|e| e == "kamae") {
            std::fs::remove_file(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    let mut manifest = String::from(
        "# Broken database files: FILE, the DbError variant loading must fail with (Ok: must load),\n\
         # a fragment of the error message, and what is broken. Written by\n\
         # `cargo run -p kamae-core --example broken_corpus -- tests/corpus/broken-db fuzz/seeds/database`;\n\
         # checked by tests/tests/broken_db.rs.\n\
         file\tvariant\tmessage\twhat\n",
    );
    let mut names = std::collections::BTreeSet::new();
    for case in &corpus.cases {
        if !names.insert(case.name.clone()) {
            return Err(format!("two cases are named {}", case.name));
        }
        write(&dir.join(&case.name), &case.bytes)?;
        let _ = writeln!(
            manifest,
            "{}\t{}\t{}\t{}",
            case.name, case.variant, case.message, case.what
        );
    }
    write(&dir.join("MANIFEST.tsv"), manifest.as_bytes())?;
    println!("{}: {} files", dir.display(), corpus.cases.len());
    Ok(())
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    std::fs::write(path, bytes).map_err(|e| format!("{}: {e}", path.display()))
}
