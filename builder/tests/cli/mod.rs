//! Tests of the `kamae-builder` command line and of the build (included by `builder.rs` with
//! `mod cli;`, so that the crate has one integration test binary).
//!
//! Fixtures: `tests/fixtures/build/` holds two hand-written subjects (07 in CMU-like units,
//! 12 in inches with CRLF line endings), a broken trial, a badly named one, one without its
//! skeleton and an index; none of it is CMU data. Tests that read the staged CMU data find it
//! through `KAMAE_CMU_DIR`, else in `shared/cmu` beside the repository; without it they say so
//! loudly and pass, except under `CI=true`, where they fail.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use kamae_builder::build::{BuildOptions, build_database, build_to_file};
use kamae_builder::dedup::{greedy_dedup, greedy_dedup_reference};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/build")
}

fn cmu_data() -> Option<PathBuf> {
    let dir = match std::env::var_os("KAMAE_CMU_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/cmu"),
    };
    if dir.join("subjects").is_dir() {
        return Some(dir);
    }
    let message = format!(
        "\n*** CMU data not found at {} (set KAMAE_CMU_DIR): the CLI's real-data tests are SKIPPED ***\n",
        dir.display()
    );
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{message}*** CI=true: the real data must be there.");
    }
    eprintln!("{message}");
    None
}

/// A fresh temporary folder for one test.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("kamae-builder-cli-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn builder() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kamae-builder"))
}

fn run(args: &[&str]) -> Output {
    let out = builder().args(args).output().unwrap();
    eprintln!(
        "kamae-builder {}\n--- stdout\n{}--- stderr\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Builds the fixtures with the binary into `out` (stride 2, the index given).
fn build_fixtures(out: &Path, extra: &[&str]) -> Output {
    let fx = fixtures();
    let index = fx.join("index.txt");
    let mut args = vec![
        "build",
        "--input",
        s(&fx),
        "--output",
        s(out),
        "--index",
        s(&index),
        "--stride",
        "2",
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn build_skips_unusable_trials_with_reasons_and_strict_refuses_them() {
    let tmp = TempDir::new("skips");
    let out = tmp.path("fx.kamae");
    // A temporary file of an interrupted run (of a process that cannot exist) is cleaned up.
    let stale = tmp.path(".fx.kamae.kamae-tmp-4000000000-7");
    std::fs::write(&stale, b"half a database").unwrap();
    let result = build_fixtures(&out, &[]);
    assert!(result.status.success());
    assert!(!stale.exists(), "the stale temporary file is removed");
    let text = stdout(&result);
    assert!(text.contains("3 read, 3 skipped"), "{text}");
    assert!(
        text.contains("74 read; 37 poses sampled (every 2nd frame)"),
        "{text}"
    );
    assert!(text.contains("888 kept of 888"), "{text}");
    assert!(text.contains("descriptions for 3 of 3 trials"), "{text}");
    assert!(text.contains("removed 1 stale temporary files"), "{text}");
    assert!(
        text.contains("30_01.amc: no skeleton 30.asf beside it"),
        "{text}"
    );
    assert!(
        text.contains("warmup.amc: not named SUBJECT_TRIAL.amc"),
        "{text}"
    );
    assert!(
        text.contains("12_02.amc: line 43: bone `ltibia` takes 1 values, found 0"),
        "{text}"
    );
    assert!(text.contains("warning: no licence text stored"), "{text}");

    let strict_out = tmp.path("strict.kamae");
    let strict = build_fixtures(&strict_out, &["--strict"]);
    assert!(!strict.status.success());
    let err = String::from_utf8_lossy(&strict.stderr);
    assert!(err.contains("--strict"), "{err}");
    assert!(err.contains("30_01.amc"), "{err}");
    assert!(
        !strict_out.exists(),
        "nothing is written when the build fails"
    );
}

#[test]
fn builds_are_byte_identical_across_runs_and_thread_counts() {
    let tmp = TempDir::new("determinism");
    let mut outputs = Vec::new();
    for (i, threads) in ["1", "2", "3", "2"].iter().enumerate() {
        let out = tmp.path(&format!("run{i}.kamae"));
        assert!(
            build_fixtures(&out, &["--threads", threads])
                .status
                .success()
        );
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(outputs.windows(2).all(|w| w[0] == w[1]));
    // The paper's dedup too: identical frames (07_01 holds still from frame 24) are dropped.
    let mut deduped = Vec::new();
    for threads in ["1", "2"] {
        let out = tmp.path(&format!("dedup{threads}.kamae"));
        let result = build_fixtures(&out, &["--threads", threads, "--dedup-threshold", "90"]);
        assert!(result.status.success());
        assert!(stdout(&result).contains("greedy dedup at 90"));
        deduped.push(std::fs::read(&out).unwrap());
    }
    assert_eq!(deduped[0], deduped[1]);
    let db = kamae_core::Database::from_bytes(&deduped[0]).unwrap();
    assert_eq!(db.pose_count(), 37, "poses keep their ids");
    assert!(db.feature_count() < 37 * 24);
    assert_eq!(db.meta().build.dedup_threshold, Some(90));
}

#[test]
fn the_manifest_check_reports_mismatches() {
    let fx = fixtures();
    let tmp = TempDir::new("manifest");
    let size = |rel: &str| std::fs::metadata(fx.join(rel)).unwrap().len();
    let manifest = format!(
        "subject\ttrial\tfile\tbytes\tframes\tsha256\n\
07\t\tsubjects/07/07.asf\t{}\t\t\n\
07\t01\tsubjects/07/07_01.amc\t{}\t36\t\n\
07\t02\tsubjects/07/07_02.amc\t{}\t21\t\n\
12\t\tsubjects/12/12.asf\t{}\t\t{}\n\
12\t01\tsubjects/12/12_01.amc\t{}\t18\t\n\
12\t02\tsubjects/12/12_02.amc\t{}\t\t\n\
40\t01\tsubjects/40/40_01.amc\t5\t\t\n",
        size("subjects/07/07.asf"),
        size("subjects/07/07_01.amc"),
        size("subjects/07/07_02.amc"),
        size("subjects/12/12.asf"),
        "0".repeat(64),
        size("subjects/12/12_01.amc") + 1,
        size("subjects/12/12_02.amc"),
    );
    let manifest_path = tmp.path("MANIFEST.tsv");
    std::fs::write(&manifest_path, manifest).unwrap();
    let out = tmp.path("m.kamae");
    let result = build_fixtures(&out, &["--manifest", s(&manifest_path)]);
    assert!(result.status.success());
    let text = stdout(&result);
    assert!(
        text.contains("manifest: 6 files checked, 4 problems"),
        "{text}"
    );
    assert!(
        text.contains("07_02.amc: has 20 frames, the manifest (line 4) says 21"),
        "{text}"
    );
    assert!(text.contains("12.asf: has SHA-256 "), "{text}");
    assert!(text.contains("the manifest (line 5) says 0000"), "{text}");
    assert!(text.contains("12_01.amc: is "), "{text}");
    assert!(text.contains("trial 40_01 (subjects/40/40_01.amc, manifest line 8): in the manifest but not in the input"), "{text}");
    let strict = build_fixtures(
        &tmp.path("strict.kamae"),
        &["--manifest", s(&manifest_path), "--strict"],
    );
    assert!(!strict.status.success());
}

#[test]
fn info_dump_and_render_work_on_a_fixture_database() {
    let tmp = TempDir::new("inspect");
    let db_path = tmp.path("fx.kamae");
    assert!(build_fixtures(&db_path, &[]).status.success());

    let info = run(&["info", s(&db_path)]);
    assert!(info.status.success());
    let text = stdout(&info);
    for expected in [
        "poses:       37",
        "features:    888",
        "trials:      3 of 2 subjects (2 skeletons)",
        "views:       paper-24 (24 views",
        "every 2nd frame; no dedup",
        "skipped: subjects/12/12_02.amc: line 43",
        "07: 2 trials, 56 frames, 28 poses",
        "12: 1 trial, 18 frames, 9 poses",
        "loaded and validated in",
    ] {
        assert!(text.contains(expected), "{expected:?} missing from\n{text}");
    }
    let bytes = std::fs::read(&db_path).unwrap();
    assert!(
        !String::from_utf8_lossy(&bytes).contains(env!("CARGO_MANIFEST_DIR")),
        "the database must not hold the paths of the machine that built it"
    );

    let dump = run(&["dump", s(&db_path)]);
    assert!(dump.status.success());
    let lines: Vec<Value> = stdout(&dump)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 37);
    assert_eq!(lines[0]["pose"], 0);
    assert_eq!(lines[0]["source"]["subject"], "07");
    assert_eq!(lines[0]["source"]["trial"], "01");
    assert_eq!(lines[0]["source"]["frame"], 1);
    assert_eq!(lines[0]["source"]["description"], "walk, then stand still");
    assert_eq!(
        lines[1]["source"]["frame"], 3,
        "stride 2: frames 1, 3, 5, ..."
    );
    assert_eq!(lines[36]["source"]["subject"], "12");
    let neck_y = lines[0]["joints"]["neck"][1].as_f64().unwrap();
    let ankle_y = lines[0]["joints"]["left_ankle"][1].as_f64().unwrap();
    assert!(
        neck_y > 0.3 && ankle_y < -0.6,
        "y is up, metres: {neck_y} {ankle_y}"
    );
    // Facing +z: the figure's left hip side is towards +x.
    assert!(
        lines[0]["joints"]["left_knee"][0].as_f64().unwrap()
            > lines[0]["joints"]["right_knee"][0].as_f64().unwrap()
    );

    let png = tmp.path("pose.png");
    let render = run(&[
        "render",
        s(&db_path),
        "--pose",
        "5",
        "--view",
        "-45,20",
        "--size",
        "96",
        "--out",
        s(&png),
    ]);
    assert!(render.status.success());
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let missing = run(&["render", s(&db_path), "--pose", "99", "--out", s(&png)]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no pose 99"));
    let bad = run(&["info", s(&png)]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not a Kamae database"));
}

#[test]
fn query_answers_every_line_and_reports_bad_ones() {
    let tmp = TempDir::new("query");
    let db_path = tmp.path("fx.kamae");
    assert!(build_fixtures(&db_path, &[]).status.success());
    let dump = run(&["dump", s(&db_path)]);
    let first: Value = serde_json::from_str(stdout(&dump).lines().nth(4).unwrap()).unwrap();
    // Pose 4 seen from the front (x right, y down: screen y is minus world y), in pixels.
    let joints: serde_json::Map<String, Value> = first["joints"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(name, p)| {
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            (
                name.clone(),
                serde_json::json!([300.0 + 200.0 * x, 300.0 - 200.0 * y]),
            )
        })
        .collect();
    let good = serde_json::json!({"joints": joints, "k": 3}).to_string();
    let partial = serde_json::json!({"joints": {"neck": [0, 0], "pelvis": [0, 100], "left_wrist": [40, 60]}, "tolerance": 0.05, "rerank": false}).to_string();
    let input = format!("{good}\n{{\"joints\": 5}}\nnot json\n{partial}\n");
    let mut child = builder()
        .args(["query", s(&db_path)])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let answers: Vec<Value> = stdout(&out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(answers.len(), 4);
    let results = answers[0]["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    assert_eq!(results[0]["score"], 90);
    // Re-ranked by default: the returned view is the fitted one, which for a sketch traced
    // from the front view is the front view up to rounding.
    let view = &results[0]["view"];
    let angle = |key: &str| view[key].as_f64().unwrap();
    let azimuth = angle("azimuth").rem_euclid(360.0);
    assert!(azimuth.min(360.0 - azimuth) < 0.5, "{view}");
    assert!(
        angle("elevation").abs() < 0.5 && angle("roll").abs() < 0.5,
        "{view}"
    );
    assert!(results[0]["fit_error"].as_f64().unwrap() < 0.01);
    assert!(answers[0]["micros"].is_u64());
    let top = &results[0];
    assert_eq!(top["source"]["subject"], "07");
    assert!(top["joints2d"]["neck"].is_array());
    assert!(
        answers[1]["error"]
            .as_str()
            .unwrap()
            .starts_with("line 2: `joints` must be an object")
    );
    assert!(
        answers[2]["error"]
            .as_str()
            .unwrap()
            .starts_with("line 3: not valid JSON")
    );
    let partial_results = answers[3]["results"].as_array().unwrap();
    // The paper's ranking ("rerank": false) fills k; re-ranking may return fewer on this tiny
    // database, where neighbouring frames collapse into one result.
    assert_eq!(partial_results.len(), 20, "k defaults to 20");
    assert!(
        partial_results
            .iter()
            .all(|r| r["score"].as_u64().unwrap() <= 6)
    );
}

#[test]
fn cli_errors_name_the_problem() {
    let tmp = TempDir::new("errors");
    let missing = run(&["info", s(&tmp.path("nothing.kamae"))]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nothing.kamae"));
    let no_folder = run(&[
        "build",
        "--input",
        s(&fixtures()),
        "--output",
        s(&tmp.path("no/such/folder/x.kamae")),
    ]);
    assert!(!no_folder.status.success());
    assert!(String::from_utf8_lossy(&no_folder.stderr).contains("does not exist"));
    let bad_views = run(&[
        "build",
        "--input",
        s(&fixtures()),
        "--output",
        s(&tmp.path("x.kamae")),
        "--views",
        "grid:8",
    ]);
    assert!(!bad_views.status.success());
    assert!(String::from_utf8_lossy(&bad_views.stderr).contains("grid:AZxEL1,EL2"));
    let empty = TempDir::new("errors-empty");
    let nothing = run(&[
        "build",
        "--input",
        s(&empty.0),
        "--output",
        s(&tmp.path("x.kamae")),
    ]);
    assert!(!nothing.status.success());
    assert!(String::from_utf8_lossy(&nothing.stderr).contains("no trials found"));
}

/// A folder with a few real CMU trials (copied, not committed) in their own layout.
fn few_cmu_trials(cmu: &Path, tmp: &TempDir) -> PathBuf {
    let input = tmp.path("cmu-few");
    for (subject, trials) in [
        ("07", &["01", "02"][..]),
        ("16", &["15"][..]),
        ("143", &["35"][..]),
    ] {
        let dir = input.join("subjects").join(subject);
        std::fs::create_dir_all(&dir).unwrap();
        let asf = format!("{subject}.asf");
        std::fs::copy(
            cmu.join("subjects").join(subject).join(&asf),
            dir.join(&asf),
        )
        .unwrap();
        for t in trials {
            let amc = format!("{subject}_{t}.amc");
            std::fs::copy(
                cmu.join("subjects").join(subject).join(&amc),
                dir.join(&amc),
            )
            .unwrap();
        }
    }
    input
}

#[test]
fn real_trials_rebuild_byte_for_byte_on_any_thread_count() {
    let Some(cmu) = cmu_data() else {
        return;
    };
    let tmp = TempDir::new("cmu-determinism");
    let input = few_cmu_trials(&cmu, &tmp);
    let mut options = BuildOptions::new(vec![input.clone()]);
    options.index = Some(cmu.join("index.txt"));
    options.manifest = Some(cmu.join("MANIFEST.tsv"));
    let mut files = Vec::new();
    for (i, threads) in [1, 2, 1, 3].iter().enumerate() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(*threads)
            .build()
            .unwrap();
        let out = tmp.path(&format!("run{i}.kamae"));
        let (report, _) = pool.install(|| build_to_file(&options, &out)).unwrap();
        assert_eq!(report.trials_read, 4);
        assert!(report.skipped.is_empty());
        let m = report.manifest.as_ref().unwrap();
        assert_eq!(m.checked, 7, "3 skeletons and 4 trials checked");
        assert!(m.mismatches.is_empty() && m.unlisted.is_empty(), "{m:?}");
        assert_eq!(
            m.missing.len(),
            229 - 7,
            "the rest of the manifest is not in this input"
        );
        files.push(std::fs::read(&out).unwrap());
    }
    assert!(
        files.windows(2).all(|w| w[0] == w[1]),
        "same bytes on every run"
    );
    let db = kamae_core::Database::from_bytes(&files[0]).unwrap();
    assert_eq!(db.meta().attribution, kamae_builder::cmu::CMU_ATTRIBUTION);
    assert!(
        db.meta()
            .licence
            .contains("may not resell this data directly")
    );
    assert_eq!(db.trials()[0].file, "subjects/07/07_01.amc");
    assert_eq!(db.trials()[3].subject, "143", "subjects in numeric order");

    // The dedup: the same bytes on any thread count, and exactly the sequential algorithm.
    options.dedup_threshold = Some(80);
    let mut deduped = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (db, _) = pool.install(|| build_database(&options)).unwrap();
        deduped.push(db.to_bytes());
    }
    assert_eq!(deduped[0], deduped[1]);
    let index = db.index();
    let features: Vec<_> = (0..index.len()).filter_map(|i| index.feature(i)).collect();
    let fast = greedy_dedup(&features, 80, &|_| {});
    assert_eq!(fast, greedy_dedup_reference(&features, 80));
    let kept = kamae_core::Database::from_bytes(&deduped[0])
        .unwrap()
        .feature_count();
    assert_eq!(kept, fast.iter().filter(|&&k| k).count());
}
