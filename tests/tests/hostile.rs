//! Property tests that feed arbitrary and damaged bytes to every parser and loader: the database
//! loader (with and without a correct header), the ASF and AMC parsers, and the `query` JSON
//! line protocol. None may panic; whatever they accept must be consistent. (The fuzz targets in
//! `fuzz/` do the same at much greater length; these keep the property in the ordinary tests.)

// Test helpers: a missing fixture is a failed test.
#![allow(clippy::expect_used)]

use kamae_builder::acclaim::{Asf, parse_amc, parse_asf};
use kamae_builder::query::{MAX_K, answer_line, parse_request, serve};
use kamae_core::Database;
use kamae_core::db::{DbError, HEADER_LEN};
use proptest::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const MINI_ASF: &str = include_str!("../../builder/tests/fixtures/mini.asf");
const DAZ_BVH: &str = include_str!("../../builder/tests/fixtures/bvh/daz.bvh");
const CMU_BVH: &str = include_str!("../../builder/tests/fixtures/bvh/cmu.bvh");
const MIXAMO_BVH: &str = include_str!("../../builder/tests/fixtures/bvh/mixamo.bvh");
const KAMAE_BVH: &str = include_str!("../../builder/tests/fixtures/bvh/kamae.bvh");
const MINI_AMC: &str = include_str!("../../builder/tests/fixtures/mini.amc");
const SUBJECT_07_ASF: &str = include_str!("../../builder/tests/fixtures/build/subjects/07/07.asf");
const SUBJECT_07_AMC: &str =
    include_str!("../../builder/tests/fixtures/build/subjects/07/07_02.amc");

fn mini() -> &'static Asf {
    static ASF: OnceLock<Asf> = OnceLock::new();
    ASF.get_or_init(|| parse_asf(MINI_ASF, Path::new("mini.asf")).expect("mini.asf parses"))
}

fn subject_07() -> &'static Asf {
    static ASF: OnceLock<Asf> = OnceLock::new();
    ASF.get_or_init(|| parse_asf(SUBJECT_07_ASF, Path::new("07.asf")).expect("07.asf parses"))
}

fn small_db_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| kamae_core::synthetic::random_database(4, 21).to_bytes())
}

fn query_db() -> &'static Database {
    static DB: OnceLock<Database> = OnceLock::new();
    DB.get_or_init(|| kamae_core::synthetic::random_database(30, 8))
}

/// `payload` behind a header with the right length and checksum (the checksum as the loader
/// reports computing it), so that it reaches the decoder.
fn with_correct_header(payload: &[u8]) -> Vec<u8> {
    let mut bytes = small_db_bytes()[..HEADER_LEN].to_vec();
    bytes[12..20].copy_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(payload);
    // (When the old checksum happens to fit, there is nothing to fix.)
    if let Err(DbError::Checksum { actual, .. }) = Database::from_bytes(&bytes) {
        bytes[20..28].copy_from_slice(&actual.to_le_bytes());
    }
    bytes
}

/// A loaded database must save back to the very bytes it came from.
fn check_loaded(bytes: &[u8]) {
    if let Ok(db) = Database::from_bytes(bytes) {
        assert_eq!(db.to_bytes(), bytes, "loaded but saves differently");
        for id in 0..db.pose_count() as u32 {
            assert!(db.pose(id).is_some() && db.channels(id).is_some());
        }
    }
}

/// Applies byte edits (offset, new value) to `bytes`, offsets taken modulo the length.
fn damaged(bytes: &[u8], edits: &[(usize, u8)]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    if !out.is_empty() {
        let len = out.len();
        for &(at, v) in edits {
            out[at % len] = v;
        }
    }
    out
}

/// Applies line edits to `text`: each (line, choice, junk) deletes, duplicates, truncates or
/// replaces a line.
fn mangled(text: &str, edits: &[(usize, u8, String)]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for (at, choice, junk) in edits {
        if lines.is_empty() {
            lines.push(junk.clone());
            continue;
        }
        let i = at % lines.len();
        match choice % 5 {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                let cut = lines[i]
                    .char_indices()
                    .map(|(c, _)| c)
                    .nth(at % 7)
                    .unwrap_or(0);
                lines[i].truncate(cut);
            }
            3 => lines[i] = junk.clone(),
            _ => {
                let mut words: Vec<String> = lines[i].split(' ').map(str::to_owned).collect();
                let w = at % words.len().max(1);
                if let Some(word) = words.get_mut(w) {
                    *word = junk.clone();
                }
                lines[i] = words.join(" ");
            }
        }
    }
    lines.join("\n")
}

/// Tokens that parsers must take in their stride.
fn junk() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        Just("nan".to_owned()),
        Just("-inf".to_owned()),
        Just("1e39".to_owned()),
        Just("1e-400".to_owned()),
        Just("99999999999999999999999".to_owned()),
        Just("-0".to_owned()),
        Just("end".to_owned()),
        Just("begin".to_owned()),
        Just(":root".to_owned()),
        Just(":bonedata".to_owned()),
        Just("dof rx ry rz rx".to_owned()),
        Just("root".to_owned()),
        Just("4294967296".to_owned()),
        Just("\u{feff}".to_owned()),
        "[ -~]{0,12}",
        any::<String>(),
    ]
}

/// Tokens of BVH files, for mangling them.
fn bvh_junk() -> impl Strategy<Value = String> {
    prop_oneof![
        junk(),
        Just("{".to_owned()),
        Just("}".to_owned()),
        Just("End Site".to_owned()),
        Just("JOINT Hips".to_owned()),
        Just("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation".to_owned()),
        Just("OFFSET 0 0".to_owned()),
        Just("Frames: 4294967296".to_owned()),
        Just("Frame Time: 0".to_owned()),
        Just("MOTION".to_owned()),
    ]
}

/// Cases per property: 400, or `PROPTEST_CASES` (for long runs; see RELIABILITY.md).
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(400)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_the_loader(bytes in proptest::collection::vec(any::<u8>(), 0..3000)) {
        check_loaded(&bytes);
        let _ = Database::from_payload(&bytes);
        check_loaded(&with_correct_header(&bytes));
    }

    #[test]
    fn damaged_databases_with_correct_headers_never_panic_the_loader(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in any::<usize>(),
    ) {
        let payload = &small_db_bytes()[HEADER_LEN..];
        let mut p = damaged(payload, &edits);
        p.truncate(payload.len() - cut % 64.min(payload.len()));
        check_loaded(&with_correct_header(&p));
        let _ = Database::from_payload(&p);
    }

    #[test]
    fn arbitrary_text_never_panics_the_acclaim_parsers(text in any::<String>()) {
        let _ = parse_asf(&text, Path::new("x.asf"));
        let _ = parse_amc(&text, Path::new("x.amc"), mini());
    }

    #[test]
    fn mangled_asf_files_parse_to_valid_skeletons_or_fail(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), junk()), 1..5),
        which in any::<bool>(),
    ) {
        let base = if which { MINI_ASF } else { SUBJECT_07_ASF };
        let text = mangled(base, &edits);
        match parse_asf(&text, Path::new("m.asf")) {
            Ok(asf) => {
                prop_assert_eq!(asf.skeleton.validate(), Ok(()));
                let posed = asf.skeleton.pose(&vec![0.3; asf.skeleton.channel_count()]);
                let _ = asf.skeleton.major_joints(&posed);
            }
            Err(e) => prop_assert!(e.line.is_some(), "{}", e),
        }
    }

    #[test]
    fn mangled_amc_files_parse_to_finite_motions_or_fail(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), junk()), 1..5),
        which in any::<bool>(),
    ) {
        let (base, asf) = if which { (MINI_AMC, mini()) } else { (SUBJECT_07_AMC, subject_07()) };
        let text = mangled(base, &edits);
        match parse_amc(&text, Path::new("m.amc"), asf) {
            Ok(m) => {
                prop_assert_eq!(m.values().len(), m.len() * asf.skeleton.channel_count());
                prop_assert!(m.values().iter().all(|v| v.is_finite()));
                prop_assert!(m.frame_numbers().windows(2).all(|w| w[0] < w[1]));
            }
            Err(e) => prop_assert!(e.line.is_some(), "{}", e),
        }
    }

    #[test]
    fn arbitrary_text_never_panics_the_bvh_import(text in any::<String>()) {
        let _ = kamae_builder::bvh::import(&text, Path::new("x.bvh"), &Default::default());
    }

    #[test]
    fn mangled_bvh_files_import_to_valid_skeletons_and_finite_motions_or_fail(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), bvh_junk()), 1..5),
        which in 0usize..4,
    ) {
        let base = [DAZ_BVH, CMU_BVH, MIXAMO_BVH, KAMAE_BVH][which];
        let text = mangled(base, &edits);
        match kamae_builder::bvh::import(&text, Path::new("m.bvh"), &Default::default()) {
            Ok(c) => {
                let s = &c.skeleton;
                prop_assert_eq!(s.validate(), Ok(()));
                prop_assert_eq!(c.motion.channel_count(), s.channel_count());
                prop_assert!(c.motion.values().iter().all(|v| v.is_finite()));
                for (_, values) in c.motion.frames() {
                    let _ = s.major_joints(&s.pose(values));
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn arbitrary_query_lines_get_one_json_answer(line in any::<String>()) {
        if let Ok(r) = parse_request(&line) {
            prop_assert!(r.k <= MAX_K && r.tolerance.is_finite());
        }
        let mut out = Vec::new();
        let stats = serve(query_db(), line.as_bytes(), &mut out).expect("write to memory");
        let text = String::from_utf8(out).expect("answers are UTF-8");
        prop_assert_eq!(text.lines().count(), stats.answered + stats.errors);
        for answer in text.lines() {
            let v: serde_json::Value = serde_json::from_str(answer).expect("answers are JSON");
            prop_assert!(v.get("results").is_some() != v.get("error").is_some());
        }
    }

    #[test]
    fn degenerate_sketches_get_results_or_errors(
        joints in proptest::collection::vec(
            (0usize..12, prop_oneof![
                Just(0.0f64), Just(1e30), Just(-1e30), Just(1e-30), Just(3.4e38), Just(-3.5e38),
                Just(1e308), -1e6f64..1e6,
            ], prop_oneof![Just(0.0f64), Just(1e30), Just(1e-30), -1e6f64..1e6]),
            0..14,
        ),
        k in prop_oneof![Just(0u64), Just(1), Just(20), Just(10_000), Just(10_001)],
        tolerance in prop_oneof![Just(0.0f64), Just(0.5), Just(1e30), Just(-1.0)],
    ) {
        let names = kamae_core::Joint::ALL.map(kamae_core::Joint::name);
        let fields: Vec<String> = joints
            .iter()
            .map(|&(j, x, y)| {
                let name = names.get(j).copied().unwrap_or("nose");
                format!("\"{name}\": [{x:e}, {y:e}]")
            })
            .collect();
        let line = format!(
            "{{\"joints\": {{{}}}, \"k\": {k}, \"tolerance\": {tolerance:e}}}",
            fields.join(", ")
        );
        let answer = answer_line(query_db(), &line, 1).expect("a non-blank line is answered");
        let v: serde_json::Value = serde_json::from_str(&answer).expect("answers are JSON");
        if let Some(results) = v.get("results").and_then(|r| r.as_array()) {
            for r in results {
                for (name, xy) in r["joints2d"].as_object().expect("joints2d") {
                    prop_assert!(
                        xy[0].is_number() && xy[1].is_number(),
                        "joint {} laid at {} for {}", name, xy, line
                    );
                }
            }
        } else {
            prop_assert!(v["error"].is_string(), "{}", answer);
        }
    }
}

/// The figure of a database the fuzzer made (`fuzz/seeds/database/regress-render-huge-radius`):
/// a bone radius of 1.5e37 and a bone direction of 1.3e11 made tiny-skia panic while drawing
/// the thumbnail.
#[test]
fn thumbnails_of_absurd_figures_render_without_panicking() {
    use glam::Vec3;
    use kamae_core::joints::Side;
    use kamae_core::render::{Figure, Limb, RenderStyle, render_figure};
    let limb = |start: Vec3, end: Vec3, radius: f32| Limb {
        start,
        end,
        radius,
        side: Side::Left,
    };
    let normal = Vec3::new(0.1, -0.03, 0.0);
    let far = Vec3::new(-4.2e10, 2.9e10, 1.8e10);
    let cases = [
        vec![limb(Vec3::ZERO, normal, 1.5e37), limb(normal, far, 0.045)],
        vec![limb(Vec3::ZERO, Vec3::splat(3e38), 0.05)],
        vec![limb(Vec3::splat(f32::NAN), Vec3::ONE, 0.05)],
        vec![limb(Vec3::ZERO, Vec3::ONE, f32::INFINITY)],
        vec![limb(Vec3::ZERO, Vec3::ONE, f32::MAX)],
    ];
    let payload = include_bytes!("../../fuzz/seeds/database/regress-render-huge-radius.payload");
    let db = Database::from_payload(payload).expect("the fuzzer's database loads");
    for id in 0..db.pose_count() as u32 {
        let figure = Figure::of_pose(&db, id).expect("a figure");
        for view in &db.views().views {
            let r = render_figure(&figure, view, 24, 24, &RenderStyle::default());
            assert!(r.is_ok(), "pose {id}: {r:?}");
        }
    }
    for limbs in cases {
        let figure = Figure {
            limbs,
            head: Some((far, 1e36)),
            joints: [normal; kamae_core::JOINT_COUNT],
        };
        for view in kamae_core::ViewSet::paper().views {
            for size in [1, 24, 256] {
                let r = render_figure(&figure, &view, size, size, &RenderStyle::default());
                assert!(r.is_ok(), "{r:?}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_figures_render_without_panicking(
        points in proptest::collection::vec(
            (prop_oneof![Just(0.0f32), Just(1e37), Just(-3e38), Just(1e-30), -2.0f32..2.0, any::<f32>()],
             prop_oneof![Just(0.0f32), Just(1e10), -2.0f32..2.0, any::<f32>()],
             -2.0f32..2.0),
            2..12,
        ),
        radii in proptest::collection::vec(prop_oneof![Just(0.045f32), Just(1e37), Just(0.0), any::<f32>()], 1..6),
        size in prop_oneof![Just(1u32), Just(24), Just(97)],
        view in 0usize..24,
    ) {
        use glam::Vec3;
        use kamae_core::render::{Figure, Limb, RenderStyle, render_figure};
        let p: Vec<Vec3> = points.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect();
        let limbs = p
            .windows(2)
            .zip(radii.iter().cycle())
            .map(|(w, &radius)| Limb { start: w[0], end: w[1], radius, side: kamae_core::joints::Side::Right })
            .collect();
        let figure = Figure {
            limbs,
            head: Some((p[0], radii[0])),
            joints: std::array::from_fn(|j| p[j % p.len()]),
        };
        let view = kamae_core::ViewSet::paper().views[view];
        prop_assert!(render_figure(&figure, &view, size, size, &RenderStyle::default()).is_ok());
    }
}
