//! BVH import: the built-in joint maps on hand-made fixtures, a build from BVH and ASF/AMC
//! together, and the cross-check on real data.
//!
//! # Real data
//! `cross_check_against_the_same_trials_in_asf_amc` reads `10_01` and `10_03` from the staged
//! CMU subset (`KAMAE_CMU_DIR`, else `shared/cmu` beside the repository) and from the BVH
//! conversion (`KAMAE_BVH_DIR`, else `shared/bvh` beside the repository). When either is
//! missing it says so loudly on stderr and passes, except under `CI=true`, where it fails.
//!
//! Print the tables of EVALUATION.md ("BVH import"):
//! `cargo test -p kamae-builder --test builder -- --nocapture bvh::cross_check` and, for the
//! candidate sites, `cargo test -p kamae-builder --test builder -- --ignored --nocapture
//! bvh::candidate`.

use glam::{DMat3, DQuat, DVec3};
use kamae_builder::acclaim::{read_amc, read_asf};
use kamae_builder::build::{BuildOptions, build_database};
use kamae_builder::bvh::{self, Converted, ImportOptions, JointMap, SkipFirstFrame, Units, UpAxis};
use kamae_core::db::SourceFormat;
use kamae_core::joints::{JOINT_COUNT, Joint, STICK_BONES};
use kamae_core::skeleton::{JointSite, Skeleton};
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bvh")
}

fn import_fixture(name: &str) -> Converted {
    let path = fixtures().join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    bvh::import(&text, &path, &ImportOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Each built-in map is chosen for a small file in its naming, finds the ten sites where the
/// file puts those joints, and the figure stands about as tall as the file says.
#[test]
fn each_built_in_map_reads_a_fixture_in_its_naming() {
    for (file, map, units) in [
        ("daz.bvh", "daz", Units::Centimetres),
        ("cmu.bvh", "cmu", Units::Cmu),
        ("mixamo.bvh", "mixamo", Units::Centimetres),
        ("kamae.bvh", "kamae", Units::Centimetres),
    ] {
        let c = import_fixture(file);
        assert_eq!(c.map_name, map, "{file}");
        assert_eq!(c.units, units, "{file}");
        assert_eq!(c.up, UpAxis::Y, "{file}");
        let m = JointMap::built_in()
            .into_iter()
            .find(|m| m.name == map)
            .unwrap();
        let s = &c.skeleton;
        let posed = s.pose(c.motion.frame(0).unwrap());
        let joints = s.major_joints(&posed);
        // Every site is the end of the bone named after its joint (or the root).
        for (k, name) in m.sites.iter().enumerate() {
            let at = match s.major[k] {
                JointSite::Root => posed.root,
                JointSite::BoneEnd(b) => {
                    assert_eq!(&s.bones[b as usize].name, name, "{file}");
                    posed.bone_end[b as usize]
                }
            };
            assert_eq!(at, joints[k]);
        }
        // Standing in the rest pose: neck above pelvis above knees above ankles, left on +x.
        let y = |j: Joint| joints[j.index()].y;
        assert!(y(Joint::Neck) > y(Joint::Pelvis) && y(Joint::Pelvis) > y(Joint::LeftKnee));
        assert!(y(Joint::LeftKnee) > y(Joint::LeftAnkle), "{file}");
        assert!(joints[Joint::LeftElbow.index()].x > joints[Joint::RightElbow.index()].x);
        let tall = y(Joint::Neck) - y(Joint::LeftAnkle);
        assert!((1.1..1.7).contains(&tall), "{file}: neck to ankle {tall} m");
        // Drawn: spine, arms, legs, feet and head; not drawn: the fingers.
        let drawn = s.bones.iter().filter(|b| b.radius > 0.0).count();
        assert!(drawn >= 13, "{file}: {drawn} bones drawn");
        let finger = s
            .bones
            .iter()
            .find(|b| b.name.contains("Index") || b.name == "lhand");
        assert_eq!(finger.map(|b| b.radius), Some(0.0), "{file}");
        assert!(s.head.is_some() && s.hips.is_some(), "{file}");
        // The root turns by 2 or 4 degrees about y in the first frame kept.
        let yaw = s.facing_yaw(&posed).to_degrees();
        assert!((1.9..4.1).contains(&yaw), "{file}: faces {yaw} degrees");
    }
}

/// A folder of BVH files and one of ASF/AMC build into one database; the BVH trial keeps its
/// skeleton and channels, and the report says which file lost its T-pose frame.
#[test]
fn bvh_and_asf_amc_build_together() {
    let amc = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/build");
    let mut options = BuildOptions::new(vec![amc, fixtures()]);
    options.stride = 1;
    let (db, report) = build_database(&options).unwrap();
    let bvh_trials: Vec<_> = db
        .trials()
        .iter()
        .filter(|t| t.file.ends_with(".bvh"))
        .collect();
    assert_eq!(bvh_trials.len(), 4, "{:?}", db.trials());
    assert!(db.trials().iter().any(|t| t.file.ends_with(".amc")));
    assert_eq!(report.lost_first_frame, ["daz.bvh".to_owned()], "{report}");
    assert!(report.to_string().contains("daz.bvh"), "{report}");
    // Frame time, format and the texts of daz.json beside daz.bvh.
    let daz = bvh_trials.iter().find(|t| t.file == "daz.bvh").unwrap();
    assert_eq!(daz.source, SourceFormat::Bvh);
    assert!((daz.frame_time_s - 0.033_333_3).abs() < 1e-7);
    assert_eq!(daz.description, "a hand-made figure raising its arms");
    assert_eq!(
        (daz.licence.as_str(), daz.attribution.as_str()),
        ("CC0 1.0", "Kamae's test fixtures")
    );
    assert!(
        db.meta()
            .build
            .notes
            .iter()
            .any(|n| n.key == "source of daz.bvh")
    );
    // A BVH pose keeps its skeleton and channels, and its frames are numbered as in the file:
    // daz.bvh's first frame (the T-pose) is gone.
    let first = (0..db.pose_count() as u32)
        .find(|&p| db.pose(p).unwrap().trial.file == "daz.bvh")
        .unwrap();
    let pose = db.pose(first).unwrap();
    assert_eq!(pose.frame, 2);
    let channels = db.channels(first).unwrap();
    let skeleton = &db.skeletons()[daz.skeleton as usize];
    assert_eq!(channels.len(), skeleton.channel_count());
}

// ---------------------------------------------------------------------------------------------
// The cross-check on real data.

/// The staged CMU folder and the BVH folder, or `None` (after a loud message) outside CI.
fn real_data() -> Option<(PathBuf, PathBuf)> {
    let beside = |name: &str| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(name)
    };
    let cmu = std::env::var_os("KAMAE_CMU_DIR").map_or_else(|| beside("shared/cmu"), PathBuf::from);
    let bvh = std::env::var_os("KAMAE_BVH_DIR").map_or_else(|| beside("shared/bvh"), PathBuf::from);
    let ok = cmu.join("subjects/10/10.asf").is_file() && bvh.join("cmu-daz/10_01.bvh").is_file();
    if ok {
        return Some((cmu, bvh));
    }
    let message = format!(
        "\n\n********************************************************************************\n\
         *** Real data not found: {} and {}.\n\
         *** Set KAMAE_CMU_DIR and KAMAE_BVH_DIR to the staged CMU subset and the BVH folder.\n\
         *** The BVH cross-check is SKIPPED.\n\
         ********************************************************************************\n",
        cmu.join("subjects/10/10.asf").display(),
        bvh.join("cmu-daz/10_01.bvh").display()
    );
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{message}*** CI=true: the real data must be there.");
    }
    eprintln!("{message}");
    None
}

/// Points by name.
type Named = Vec<(String, DVec3)>;

/// A trial in both formats: per AMC frame, CMU's posed figure and the BVH's (BVH frame n + 1 is
/// AMC frame n: the BVH has a leading T-pose, kept here so the numbering lines up).
struct Pair {
    cmu: Skeleton,
    cmu_frames: Vec<Vec<f32>>,
    bvh: Converted,
}

fn pair(cmu_dir: &Path, bvh_dir: &Path, trial: &str, map: Option<JointMap>) -> Pair {
    let asf = read_asf(&cmu_dir.join("subjects/10/10.asf")).unwrap();
    let amc = read_amc(&cmu_dir.join(format!("subjects/10/{trial}.amc")), &asf).unwrap();
    let path = bvh_dir.join(format!("cmu-daz/{trial}.bvh"));
    let text = std::fs::read_to_string(&path).unwrap();
    let options = ImportOptions {
        skip_first_frame: SkipFirstFrame::No,
        joint_map: map,
        ..ImportOptions::default()
    };
    let bvh = bvh::import(&text, &path, &options).unwrap();
    assert_eq!(bvh.motion.len(), amc.len() + 1, "{trial}");
    Pair {
        cmu: asf.skeleton,
        cmu_frames: amc.frames().map(|(_, v)| v.to_vec()).collect(),
        bvh,
    }
}

impl Pair {
    /// AMC frames (1-based).
    fn len(&self) -> usize {
        self.cmu_frames.len()
    }

    /// CMU's ten joints at AMC frame `n` (1-based), and the BVH's at BVH frame n + 1.
    fn joints(&self, n: usize) -> ([DVec3; JOINT_COUNT], [DVec3; JOINT_COUNT]) {
        let a = self
            .cmu
            .major_joints(&self.cmu.pose(&self.cmu_frames[n - 1]));
        let s = &self.bvh.skeleton;
        let b = s.major_joints(&s.pose(self.bvh.motion.frame(n).unwrap()));
        (a.map(|v| v.as_dvec3()), b.map(|v| v.as_dvec3()))
    }

    /// Every bone end of the BVH figure at BVH frame n + 1 and CMU's, by name ("ROOT" for the
    /// root).
    fn points(&self, n: usize) -> (Named, Named) {
        let list = |s: &Skeleton, channels: &[f32]| {
            let posed = s.pose(channels);
            std::iter::once(("ROOT".to_owned(), posed.root.as_dvec3()))
                .chain(
                    s.bones
                        .iter()
                        .zip(&posed.bone_end)
                        .map(|(b, e)| (b.name.clone(), e.as_dvec3())),
                )
                .collect::<Vec<_>>()
        };
        (
            list(&self.cmu, &self.cmu_frames[n - 1]),
            list(&self.bvh.skeleton, self.bvh.motion.frame(n).unwrap()),
        )
    }
}

/// The rotation and translation taking `source` onto `target` best (least squares), by Horn's
/// quaternion method with a power iteration for the largest eigenvector.
fn rigid(source: &[DVec3], target: &[DVec3]) -> (DMat3, DVec3) {
    let n = source.len() as f64;
    let ca = source.iter().sum::<DVec3>() / n;
    let cb = target.iter().sum::<DVec3>() / n;
    let mut s = [[0.0f64; 3]; 3];
    for (a, b) in source.iter().zip(target) {
        let (a, b) = ((*a - ca).to_array(), (*b - cb).to_array());
        for r in 0..3 {
            for c in 0..3 {
                s[r][c] += a[r] * b[c];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let m = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    // Shift so every eigenvalue is positive; the largest stays the largest.
    let shift: f64 = m.iter().flatten().map(|x| x.abs()).sum();
    let mut q = [1.0, 0.0, 0.0, 0.0];
    for _ in 0..2000 {
        let mut next = [0.0; 4];
        for (r, slot) in next.iter_mut().enumerate() {
            *slot = (0..4).map(|c| m[r][c] * q[c]).sum::<f64>() + shift * q[r];
        }
        let norm = next.iter().map(|x| x * x).sum::<f64>().sqrt();
        q = next.map(|x| x / norm);
    }
    let rotation = DMat3::from_quat(DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize());
    (rotation, cb - rotation * ca)
}

fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    values[i]
}

/// First AMC frame after the converter's ramp from the T-pose (frames 1 to 6 are reported on
/// their own).
const STEADY_FROM: usize = 7;

/// Per-joint distance (metres) and per stick bone angle (degrees) between the two figures,
/// after one rigid alignment per trial (fitted on the ten joints of the steady frames).
struct Agreement {
    distance: [Vec<f64>; JOINT_COUNT],
    angle: [Vec<f64>; STICK_BONES.len()],
    /// CMU's pelvis-to-neck length, median over the frames.
    torso: f64,
    /// Each ramp frame (1 to 6): mean distance over the ten joints, and the wrists'.
    ramp: Vec<(usize, f64, f64)>,
    /// The alignment's rotation angle (degrees) and translation length (metres).
    alignment: (f64, f64),
}

fn agreement(p: &Pair) -> Agreement {
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    for n in STEADY_FROM..=p.len() {
        let (a, b) = p.joints(n);
        src.extend(b);
        dst.extend(a);
    }
    let (r, t) = rigid(&src, &dst);
    let mut distance: [Vec<f64>; JOINT_COUNT] = Default::default();
    let mut angle: [Vec<f64>; STICK_BONES.len()] = Default::default();
    let mut torsos = Vec::new();
    let mut ramp = Vec::new();
    for n in 1..=p.len() {
        let (a, b) = p.joints(n);
        let b = b.map(|v| r * v + t);
        if n < STEADY_FROM {
            let d: Vec<f64> = (0..JOINT_COUNT).map(|k| a[k].distance(b[k])).collect();
            let wrists = (d[Joint::LeftWrist.index()] + d[Joint::RightWrist.index()]) / 2.0;
            ramp.push((n, d.iter().sum::<f64>() / JOINT_COUNT as f64, wrists));
            continue;
        }
        for k in 0..JOINT_COUNT {
            distance[k].push(a[k].distance(b[k]));
        }
        for (k, (from, to)) in STICK_BONES.iter().enumerate() {
            let u = a[to.index()] - a[from.index()];
            let v = b[to.index()] - b[from.index()];
            angle[k].push(u.angle_between(v).to_degrees());
        }
        torsos.push(a[Joint::Neck.index()].distance(a[Joint::Pelvis.index()]));
    }
    let turn = DQuat::from_mat3(&r).to_axis_angle().1.to_degrees();
    Agreement {
        distance,
        angle,
        torso: quantile(&mut torsos, 0.5),
        ramp,
        alignment: (turn, t.length()),
    }
}

/// The cross-check's tolerances: 25% above the medians and 95th percentiles measured with the
/// DAZ map (EVALUATION.md, "BVH import"), joint by joint in centimetres, in [`Joint`] order,
/// and stick bone by stick bone in degrees, in [`STICK_BONES`] order.
const DISTANCE_CM: [(f64, f64); JOINT_COUNT] = [
    (1.25 * 6.0, 1.25 * 7.6),
    (1.25 * 3.1, 1.25 * 5.0),
    (1.25 * 7.0, 1.25 * 8.3),
    (1.25 * 8.9, 1.25 * 10.5),
    (1.25 * 8.9, 1.25 * 10.4),
    (1.25 * 10.6, 1.25 * 13.5),
    (1.25 * 4.8, 1.25 * 8.1),
    (1.25 * 4.2, 1.25 * 6.9),
    (1.25 * 3.2, 1.25 * 5.8),
    (1.25 * 4.1, 1.25 * 6.4),
];
const ANGLE_DEG: [(f64, f64); STICK_BONES.len()] = [
    (1.25 * 6.5, 1.25 * 9.0),
    (1.25 * 13.0, 1.25 * 15.2),
    (1.25 * 20.5, 1.25 * 21.2),
    (1.25 * 16.2, 1.25 * 19.8),
    (1.25 * 20.5, 1.25 * 21.5),
    (1.25 * 4.3, 1.25 * 8.4),
    (1.25 * 1.4, 1.25 * 3.2),
    (1.25 * 3.8, 1.25 * 5.9),
    (1.25 * 2.1, 1.25 * 3.6),
];

/// BVH and ASF/AMC of the same trials agree joint by joint within what was measured (+25%),
/// and the BVH's T-pose frame is found.
#[test]
fn cross_check_against_the_same_trials_in_asf_amc() {
    let Some((cmu, bvh_dir)) = real_data() else {
        return;
    };
    let mut all = Vec::new();
    for trial in ["10_01", "10_03"] {
        let p = pair(&cmu, &bvh_dir, trial, None);
        assert_eq!(p.bvh.map_name, "daz");
        assert_eq!(p.bvh.units, Units::Centimetres);
        let text = std::fs::read_to_string(bvh_dir.join(format!("cmu-daz/{trial}.bvh"))).unwrap();
        let parsed = bvh::parse_bvh(&text, Path::new(trial)).unwrap();
        assert!(
            bvh::leading_t_pose(&parsed),
            "{trial}: the T-pose frame is not found"
        );
        let a = agreement(&p);
        println!(
            "\n{trial}: {} AMC frames; alignment turns by {:.2} deg and moves by {:.1} mm; CMU torso {:.3} m",
            p.len(),
            a.alignment.0,
            a.alignment.1 * 1000.0,
            a.torso
        );
        println!("| AMC frame | mean distance of the ten joints (cm) | wrists (cm) |");
        println!("|---:|---:|---:|");
        for (n, mean, wrists) in &a.ramp {
            println!("| {n} | {:.1} | {:.1} |", mean * 100.0, wrists * 100.0);
        }
        all.push(a);
    }
    let torso = all.iter().map(|a| a.torso).sum::<f64>() / all.len() as f64;
    println!("\nframes {STEADY_FROM}+ of both trials, one rigid alignment per trial:");
    println!("| joint | median (cm) | p95 (cm) | median (torso lengths) |");
    println!("|---|---:|---:|---:|");
    let mut failures = Vec::new();
    for j in Joint::ALL {
        let mut d: Vec<f64> = all
            .iter()
            .flat_map(|a| a.distance[j.index()].clone())
            .collect();
        let (median, p95) = (
            quantile(&mut d, 0.5) * 100.0,
            quantile(&mut d, 0.95) * 100.0,
        );
        println!(
            "| {} | {median:.1} | {p95:.1} | {:.2} |",
            j.name(),
            median / 100.0 / torso
        );
        let (tm, tp) = DISTANCE_CM[j.index()];
        if median > tm || p95 > tp {
            failures.push(format!(
                "{}: {median:.2} / {p95:.2} cm over {tm} / {tp}",
                j.name()
            ));
        }
    }
    println!("\n| stick bone | median (deg) | p95 (deg) |");
    println!("|---|---:|---:|");
    for (k, (from, to)) in STICK_BONES.iter().enumerate() {
        let mut d: Vec<f64> = all.iter().flat_map(|a| a.angle[k].clone()).collect();
        let (median, p95) = (quantile(&mut d, 0.5), quantile(&mut d, 0.95));
        println!(
            "| {} to {} | {median:.1} | {p95:.1} |",
            from.name(),
            to.name()
        );
        let (tm, tp) = ANGLE_DEG[k];
        if median > tm || p95 > tp {
            failures.push(format!(
                "{}-{}: {median:.2} / {p95:.2} deg over {tm} / {tp}",
                from.name(),
                to.name()
            ));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

/// For each of the ten sites (and the hips), the median distance over the steady frames of
/// both trials from CMU's site to every candidate BVH joint, with no alignment (both files
/// share the world frame), best first; and the facing error of each pair of hip candidates.
#[test]
#[ignore = "prints the candidate table of EVALUATION.md"]
fn candidate_sites() {
    let Some((cmu, bvh_dir)) = real_data() else {
        return;
    };
    let pairs: Vec<Pair> = ["10_01", "10_03"]
        .iter()
        .map(|t| pair(&cmu, &bvh_dir, t, None))
        .collect();
    let cmu_sites = [
        ("pelvis", "ROOT"),
        ("neck", "thorax"),
        ("left elbow", "lhumerus"),
        ("left wrist", "lradius"),
        ("right elbow", "rhumerus"),
        ("right wrist", "rradius"),
        ("left knee", "lfemur"),
        ("left ankle", "ltibia"),
        ("right knee", "rfemur"),
        ("right ankle", "rtibia"),
        ("left hip", "lhipjoint"),
        ("right hip", "rhipjoint"),
    ];
    println!("| site (CMU bone end) | candidates: median distance (cm) |");
    println!("|---|---|");
    for (site, cmu_bone) in cmu_sites {
        let (_, names) = pairs[0].points(STEADY_FROM);
        let mut rows: Vec<(f64, String)> = names
            .iter()
            .filter(|(name, _)| !name.ends_with("End Site"))
            .map(|(name, _)| {
                let mut d = Vec::new();
                for p in &pairs {
                    for n in STEADY_FROM..=p.len() {
                        let (a, b) = p.points(n);
                        let at = |list: &[(String, DVec3)], x: &str| {
                            list.iter().find(|(k, _)| k == x).map(|(_, v)| *v).unwrap()
                        };
                        d.push(at(&a, cmu_bone).distance(at(&b, name)));
                    }
                }
                (quantile(&mut d, 0.5) * 100.0, name.clone())
            })
            .collect();
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        let best: Vec<String> = rows
            .iter()
            .take(4)
            .map(|(d, n)| format!("`{n}` {d:.1}"))
            .collect();
        println!("| {site} ({cmu_bone}) | {} |", best.join(", "));
    }
    for (l, r) in [("lThigh", "rThigh"), ("lButtock", "rButtock")] {
        let mut d = Vec::new();
        for p in &pairs {
            let s = &p.bvh.skeleton;
            let bone = |n: &str| s.bones.iter().position(|b| b.name == n).unwrap() as u16;
            let mut s2 = s.clone();
            s2.hips = Some([bone(l), bone(r)]);
            for n in STEADY_FROM..=p.len() {
                let yaw_a = p.cmu.facing_yaw(&p.cmu.pose(&p.cmu_frames[n - 1]));
                let yaw_b = s2.facing_yaw(&s2.pose(p.bvh.motion.frame(n).unwrap()));
                let diff = (yaw_a - yaw_b).to_degrees().rem_euclid(360.0);
                d.push(f64::from(diff.min(360.0 - diff)));
            }
        }
        let (m, p95) = (quantile(&mut d, 0.5), quantile(&mut d, 0.95));
        println!("hips {l}/{r}: facing differs by median {m:.1} deg, p95 {p95:.1} deg");
    }
}

/// Reads `export` back with `map` (the built-in maps when `None`) and returns the largest
/// distance of a joint from where the export's forward kinematics put it, and the frames read.
fn read_back(export: &kamae_core::bvh::BvhExport, map: Option<JointMap>) -> (f32, usize) {
    let options = ImportOptions {
        skip_first_frame: SkipFirstFrame::No,
        joint_map: map,
        ..ImportOptions::default()
    };
    let c = bvh::import(&export.text, Path::new("export.bvh"), &options).unwrap();
    assert_eq!(c.units, Units::Centimetres);
    assert_eq!(c.motion.len(), export.joints.len());
    assert!((c.frame_time as f32 - export.frame_time_s).abs() < 1e-6);
    let s = &c.skeleton;
    let mut worst = 0.0f32;
    for (f, expected) in export.joints.iter().enumerate() {
        let joints = s.major_joints(&s.pose(c.motion.frame(f).unwrap()));
        for k in 0..JOINT_COUNT {
            worst = worst.max(joints[k].distance(expected[k]));
        }
    }
    (worst, export.joints.len())
}

/// A joint map from an export's own list of sites (`NAME End Site` for a site at an End Site).
fn map_of(export: &kamae_core::bvh::BvhExport, hips: [&str; 2]) -> JointMap {
    let name = |k: usize| {
        let site = &export.sites[k];
        match site.end {
            kamae_core::bvh::JointEnd::Head => site.joint.clone(),
            kamae_core::bvh::JointEnd::Tail => format!("{} End Site", site.joint),
        }
    };
    JointMap {
        name: "export".into(),
        sites: std::array::from_fn(name),
        hips: hips.map(String::from),
        head: None,
    }
}

/// Kamae's own exports read back: every frame's ten joints land where the export's forward
/// kinematics put them. The build fixtures' trimmed skeletons (no `lowerneck`, `lwrist`, ...)
/// are read with a map of the export's own sites; the full CMU skeletons of the real data with
/// the built-in `kamae` map.
#[test]
fn kamae_exports_read_back_to_the_same_joints() {
    let amc = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/build");
    let mut options = BuildOptions::new(vec![amc]);
    options.stride = 2;
    let (db, _) = build_database(&options).unwrap();
    let mut worst = 0.0f32;
    let mut frames = 0;
    for id in [0, db.pose_count() as u32 / 2, db.pose_count() as u32 - 1] {
        for export in [
            kamae_core::bvh::export_pose(&db, id, None).unwrap(),
            kamae_core::bvh::export_clip(&db, id, 0.1).unwrap(),
        ] {
            let (w, n) = read_back(&export, Some(map_of(&export, ["lfemur", "rfemur"])));
            worst = worst.max(w);
            frames += n;
        }
    }
    assert!(frames > 6);
    println!(
        "fixture exports: {frames} frames, worst joint {:.2e} m",
        worst
    );
    assert!(worst < 1e-4, "worst {worst} m");
    let Some((cmu, _)) = real_data() else {
        return;
    };
    let mut options = BuildOptions::new(vec![cmu.join("subjects/10")]);
    options.stride = 40;
    let (db, _) = build_database(&options).unwrap();
    let mut worst = 0.0f32;
    for id in (0..db.pose_count() as u32).step_by(7) {
        let export = kamae_core::bvh::export_clip(&db, id, 0.5).unwrap();
        worst = worst.max(read_back(&export, None).0);
    }
    println!("CMU subject 10 exports: worst joint {:.2e} m", worst);
    assert!(worst < 1e-4, "CMU subject 10: worst {worst} m");
}
