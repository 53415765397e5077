//! Integration tests of kamae-builder.
//!
//! # Real data
//! The tests below read the staged CMU subset (`shared/cmu`: ASF/AMC files and `MANIFEST.tsv`).
//! They find it through `KAMAE_CMU_DIR`, else in the `shared/cmu` folder beside the repository.
//! When it is missing they say so loudly on stderr and pass, except under `CI=true`, where a
//! missing data set is a failure (CI must test the real thing).
//!
//! `parse_throughput` (ignored) measures the AMC reader; run it in release:
//! `cargo test --release -p kamae-builder --test builder -- --ignored --nocapture`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use glam::Vec3;
use kamae_builder::acclaim::{Asf, Motion, read_amc, read_asf};
use kamae_core::joints::Joint;
use kamae_core::skeleton::{PosedSkeleton, Skeleton, unturn};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The CMU folder, or `None` (after a loud message) when it is absent outside CI.
fn cmu_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("KAMAE_CMU_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/cmu"),
    };
    if dir.join("MANIFEST.tsv").is_file() {
        return Some(dir);
    }
    let message = format!(
        "\n\n********************************************************************************\n\
         *** CMU data not found at {} (no MANIFEST.tsv).\n\
         *** Set KAMAE_CMU_DIR to the folder of the staged CMU subset.\n\
         *** The real-data tests are SKIPPED.\n\
         ********************************************************************************\n",
        dir.display()
    );
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{message}*** CI=true: the real data must be there.");
    }
    eprintln!("{message}");
    None
}

/// One row of `MANIFEST.tsv`.
#[derive(Clone, Debug)]
struct Row {
    subject: String,
    /// `None` on ASF rows.
    trial: Option<String>,
    file: PathBuf,
    bytes: u64,
    frames: Option<usize>,
}

fn manifest(dir: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(dir.join("MANIFEST.tsv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (subject, trial, file, bytes, frames) = (
        column("subject"),
        column("trial"),
        column("file"),
        column("bytes"),
        column("frames"),
    );
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let cells: Vec<&str> = line.split('\t').collect();
            Row {
                subject: cells[subject].to_owned(),
                trial: Some(cells[trial].to_owned()).filter(|t| !t.is_empty()),
                file: dir.join(cells[file]),
                bytes: cells[bytes].parse().unwrap(),
                frames: Some(cells[frames])
                    .filter(|f| !f.is_empty())
                    .map(|f| f.parse().unwrap()),
            }
        })
        .collect()
}

/// Every subject's skeleton.
fn skeletons(rows: &[Row]) -> BTreeMap<String, Asf> {
    rows.par_iter()
        .filter(|r| r.trial.is_none())
        .map(|r| {
            (
                r.subject.clone(),
                read_asf(&r.file).unwrap_or_else(|e| panic!("{e}")),
            )
        })
        .collect()
}

/// A staged trial ("07_01") with its skeleton.
fn trial(dir: &Path, id: &str) -> (Asf, Motion) {
    let (subject, _) = id.split_once('_').unwrap();
    let folder = dir.join("subjects").join(subject);
    let asf = read_asf(&folder.join(format!("{subject}.asf"))).unwrap_or_else(|e| panic!("{e}"));
    let motion =
        read_amc(&folder.join(format!("{id}.amc")), &asf).unwrap_or_else(|e| panic!("{e}"));
    (asf, motion)
}

/// Flat-ground walking trials among the staged ones (by `index.txt`: "walk", "slow walk").
const WALKS: [&str; 16] = [
    "02_01", "02_02", "05_01", "07_01", "07_02", "07_04", "07_05", "07_06", "07_07", "07_08",
    "07_09", "07_10", "07_11", "08_01", "16_15", "35_01",
];

/// Vertical extent of a posed figure: highest minus lowest bone end (head top to toes when
/// standing).
fn height(posed: &PosedSkeleton) -> f32 {
    let ys = posed.bone_end.iter().chain(&posed.bone_start).map(|p| p.y);
    let (lo, hi) = ys.fold((f32::MAX, f32::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
    hi - lo
}

/// The ten joints and every bone end of a posed figure, relative to its root and turned to
/// face +z.
fn facing_plus_z(s: &Skeleton, posed: &PosedSkeleton) -> ([Vec3; 10], Vec<Vec3>, Vec<Vec3>) {
    let turn = unturn(s.facing_yaw(posed));
    let local = |p: Vec3| turn * (p - posed.root);
    let joints = s.major_joints(posed).map(local);
    (
        joints,
        posed.bone_start.iter().map(|&p| local(p)).collect(),
        posed.bone_end.iter().map(|&p| local(p)).collect(),
    )
}

fn bone(s: &Skeleton, name: &str) -> usize {
    s.bones.iter().position(|b| b.name == name).unwrap()
}

#[test]
fn every_staged_trial_parses_with_its_manifest_frame_count() {
    let Some(dir) = cmu_dir() else { return };
    let start = Instant::now();
    let rows = manifest(&dir);
    let asfs = skeletons(&rows);
    let trials: Vec<&Row> = rows.iter().filter(|r| r.trial.is_some()).collect();
    assert_eq!(asfs.len(), 28);
    assert_eq!(trials.len(), 201);
    let results: Vec<Result<usize, String>> = trials
        .par_iter()
        .map(|row| {
            let asf = asfs.get(&row.subject).ok_or(format!(
                "{}: no ASF for subject {}",
                row.file.display(),
                row.subject
            ))?;
            let size = std::fs::metadata(&row.file)
                .map_err(|e| e.to_string())?
                .len();
            if size != row.bytes {
                return Err(format!(
                    "{}: {size} bytes, the manifest says {}",
                    row.file.display(),
                    row.bytes
                ));
            }
            let motion = read_amc(&row.file, asf).map_err(|e| e.to_string())?;
            if Some(motion.len()) != row.frames {
                return Err(format!(
                    "{}: {} frames, the manifest says {:?}",
                    row.file.display(),
                    motion.len(),
                    row.frames
                ));
            }
            // CMU numbers frames 1..=N.
            if !motion.frame_numbers().iter().zip(1..).all(|(&n, i)| n == i) {
                return Err(format!(
                    "{}: frames are not numbered 1..={}",
                    row.file.display(),
                    motion.len()
                ));
            }
            if motion.values().len() != motion.len() * asf.skeleton.channel_count() {
                return Err(format!("{}: wrong number of values", row.file.display()));
            }
            Ok(motion.len())
        })
        .collect();
    let errors: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert!(
        errors.is_empty(),
        "{} trials failed:\n{}",
        errors.len(),
        errors
            .iter()
            .map(|e| e.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
    let frames: usize = results.iter().filter_map(|r| r.as_ref().ok()).sum();
    let expected: usize = trials.iter().filter_map(|r| r.frames).sum();
    assert_eq!(frames, expected);
    assert_eq!(frames, 295_883);
    eprintln!(
        "parsed 28 skeletons and 201 trials ({frames} frames) in {:.1?}",
        start.elapsed()
    );
}

#[test]
fn every_skeleton_has_the_cmu_bones_and_a_human_size() {
    let Some(dir) = cmu_dir() else { return };
    for (subject, asf) in skeletons(&manifest(&dir)) {
        let s = &asf.skeleton;
        // All 30 CMU bones and the 62 channels the AMC files carry.
        assert_eq!(s.bones.len(), 30, "{subject}");
        assert_eq!(s.channel_count(), 62, "{subject}");
        // The rest pose stands upright, arms out. Its extent from the end of `head` to the toes
        // leaves out the crown of the head, so it reads a little under a person's height
        // (1.40 to 1.63 m over the 28 subjects): a unit slip (inches, or the 0.45) would give
        // 0.6 m or 3.9 m.
        let h = height(&s.pose(&[]));
        assert!(
            (1.3..=2.1).contains(&h),
            "subject {subject}: rest height {h} m"
        );
    }
}

#[test]
fn walkers_stand_between_1_4_and_2_1_metres_and_keep_a_foot_on_the_ground() {
    let Some(dir) = cmu_dir() else { return };
    let report: Vec<String> = WALKS
        .par_iter()
        .map(|id| {
            let (asf, motion) = trial(&dir, id);
            let s = &asf.skeleton;
            // Standing height in the first frame (the walkers start upright).
            let h = height(&s.pose(motion.frame(0).unwrap()));
            assert!(
                (1.4..=2.1).contains(&h),
                "{id}: height {h} m in the first frame"
            );
            // In walking one foot is always down: the lower ankle stays within a few
            // centimetres of the lowest ankle height. "Lowest" is taken over the second around
            // each frame (a gait cycle), not the whole trial, because the floor of some CMU
            // sessions is tilted in the capture frame (about 6 cm over the 3 m walk of 07_xx).
            let lower: Vec<f32> = motion
                .frames()
                .map(|(_, values)| {
                    let j = s.major_joints(&s.pose(values));
                    j[Joint::LeftAnkle.index()]
                        .y
                        .min(j[Joint::RightAnkle.index()].y)
                })
                .collect();
            let n = lower.len();
            let window = 60;
            let near = (0..n)
                .filter(|&i| {
                    let around = &lower[i.saturating_sub(window)..(i + window + 1).min(n)];
                    lower[i] - around.iter().copied().fold(f32::MAX, f32::min) < 0.03
                })
                .count() as f32
                / n as f32;
            assert!(
                near >= 0.8,
                "{id}: the lower ankle is within 3 cm of the floor in only {:.0}% of frames",
                near * 100.0
            );
            format!(
                "{id}: height {h:.2} m, lower ankle within 3 cm of the floor in {:.0}% of frames",
                near * 100.0
            )
        })
        .collect();
    eprintln!("{}", report.join("\n"));
}

#[test]
fn left_is_on_the_figures_left_and_it_faces_where_it_walks() {
    let Some(dir) = cmu_dir() else { return };
    let check = |what: &str, s: &Skeleton, posed: &PosedSkeleton| {
        let (j, start, end) = facing_plus_z(s, posed);
        let x = |joint: Joint| j[joint.index()].x;
        // Facing +z with y up, the figure's left is +x.
        assert!(x(Joint::LeftWrist) > x(Joint::RightWrist), "{what}: wrists");
        assert!(x(Joint::LeftElbow) > x(Joint::RightElbow), "{what}: elbows");
        assert!(x(Joint::LeftKnee) > x(Joint::RightKnee), "{what}: knees");
        assert!(x(Joint::LeftAnkle) > x(Joint::RightAnkle), "{what}: ankles");
        assert!(
            j[Joint::Neck.index()].y > j[Joint::Pelvis.index()].y + 0.3,
            "{what}: neck above the pelvis"
        );
        // The feet point forward: from the ankle to the tip of the toes is towards +z.
        for toes in ["ltoes", "rtoes"] {
            let b = bone(s, toes);
            let ankle = start[bone(s, &format!("{}foot", &toes[..1]))];
            assert!(
                end[b].z - ankle.z > 0.05,
                "{what}: {toes} point to z {}",
                end[b].z - ankle.z
            );
        }
    };
    for (subject, asf) in skeletons(&manifest(&dir)) {
        check(
            &format!("subject {subject} at rest"),
            &asf.skeleton,
            &asf.skeleton.pose(&[]),
        );
    }
    WALKS.par_iter().for_each(|id| {
        let (asf, motion) = trial(&dir, id);
        let s = &asf.skeleton;
        check(
            &format!("{id} frame 1"),
            s,
            &s.pose(motion.frame(0).unwrap()),
        );
        // Walking goes forward: over half a second the root moves towards where the figure
        // faces (+z once turned) in nearly every frame.
        let step = 60;
        let poses: Vec<PosedSkeleton> = motion.frames().map(|(_, v)| s.pose(v)).collect();
        let ahead = poses
            .windows(step + 1)
            .filter(|w| {
                let (now, later) = (&w[0], &w[step]);
                let d = unturn(s.facing_yaw(now)) * (later.root - now.root);
                d.z > 0.0 && d.z > d.x.abs()
            })
            .count() as f32
            / (poses.len().saturating_sub(step)).max(1) as f32;
        eprintln!(
            "{id}: walks towards its front in {:.0}% of frames",
            ahead * 100.0
        );
        assert!(
            ahead >= 0.8,
            "{id}: walks towards its front in only {:.0}% of frames",
            ahead * 100.0
        );
    });
}

/// Not a test of behaviour: measures the AMC reader over the whole data set, one thread.
#[test]
#[ignore = "a measurement; run with --release --ignored --nocapture"]
fn parse_throughput() {
    let Some(dir) = cmu_dir() else { return };
    let rows = manifest(&dir);
    let asfs = skeletons(&rows);
    let trials: Vec<&Row> = rows.iter().filter(|r| r.trial.is_some()).collect();
    let texts: Vec<(String, String)> = trials
        .iter()
        .map(|r| (r.subject.clone(), std::fs::read_to_string(&r.file).unwrap()))
        .collect();
    let bytes: usize = texts.iter().map(|(_, t)| t.len()).sum();
    for round in 0..3 {
        let start = Instant::now();
        let mut frames = 0;
        for ((subject, text), row) in texts.iter().zip(&trials) {
            frames += kamae_builder::acclaim::parse_amc(text, &row.file, &asfs[subject])
                .unwrap()
                .len();
        }
        let secs = start.elapsed().as_secs_f64();
        eprintln!(
            "round {round}: {frames} frames, {:.1} MB in {secs:.3} s: {:.0} MB/s (parse only, one thread)",
            bytes as f64 / 1e6,
            bytes as f64 / 1e6 / secs
        );
    }
    let start = Instant::now();
    let frames: usize = trials
        .par_iter()
        .map(|r| read_amc(&r.file, &asfs[&r.subject]).unwrap().len())
        .sum();
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "read + parse on all threads: {frames} frames in {secs:.3} s: {:.0} MB/s",
        bytes as f64 / 1e6 / secs
    );
}

// The command line and build tests (written by the build helper) live in tests/cli/mod.rs,
// included here so that the crate keeps one integration test binary.
mod bvh;
mod cli;
mod query_fk;
