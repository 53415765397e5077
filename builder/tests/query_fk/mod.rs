//! `query`'s refined channels rebuild its `joints3d` by the forward kinematics its protocol
//! documents (`builder/src/query.rs`), computed here from the ASF files with a reader and an FK
//! of this test's own: neither `kamae_core::skeleton` nor `kamae_builder::acclaim` is used, so
//! a mistake in either (or in the documentation) shows as a disagreement.

use super::cmu_dir;
use glam::{DMat3, DVec3};
use kamae_builder::query::{Request, answer};
use kamae_core::{Database, JOINT_COUNT, Joint, View};
use std::collections::BTreeMap;
use std::path::Path;

/// One bone as the ASF gives it, in metres and radians.
struct AsfBone {
    direction: DVec3,
    length_m: f64,
    /// `C`: the bone's axis frame.
    axis: DMat3,
    /// The rotation axes of its `dof`, in order (translations are skipped: CMU bones have none).
    dofs: Vec<char>,
    parent: Option<String>,
}

/// An ASF skeleton as this test reads it.
struct AsfSkeleton {
    root_order: Vec<String>,
    root_axis: DMat3,
    root_position_m: DVec3,
    bones: BTreeMap<String, AsfBone>,
    /// Bones in an order where parents come first.
    order: Vec<String>,
}

/// The rotation of angles `angles[k]` (radians) about axes `axes[k]`, the first applied first.
fn fixed_axes(axes: &[char], angles: &[f64]) -> DMat3 {
    let mut m = DMat3::IDENTITY;
    for (axis, &a) in axes.iter().zip(angles) {
        let r = match axis {
            'x' => DMat3::from_rotation_x(a),
            'y' => DMat3::from_rotation_y(a),
            _ => DMat3::from_rotation_z(a),
        };
        m = r * m;
    }
    m
}

fn numbers(words: &[&str]) -> Vec<f64> {
    words.iter().filter_map(|w| w.parse().ok()).collect()
}

/// Reads an ASF file: `:units` (length, angle), `:root`, `:bonedata` and `:hierarchy`.
fn read_asf(path: &Path) -> AsfSkeleton {
    let text = std::fs::read_to_string(path).unwrap();
    let (mut length_unit, mut degrees) = (1.0f64, true);
    let mut section = String::new();
    let mut root_order = Vec::new();
    let (mut root_axis_order, mut root_orientation, mut root_position) =
        (String::from("XYZ"), vec![0.0; 3], vec![0.0; 3]);
    let mut raw: Vec<BTreeMap<String, Vec<String>>> = Vec::new();
    let mut parents: BTreeMap<String, String> = BTreeMap::new();
    let mut hierarchy_order: Vec<String> = Vec::new();
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some(&first) = words.first() else {
            continue;
        };
        if first.starts_with('#') {
            continue;
        }
        if first.starts_with(':') {
            section = first.to_owned();
            continue;
        }
        match section.as_str() {
            ":units" => match first {
                "length" => length_unit = words[1].parse().unwrap(),
                "angle" => degrees = words[1].eq_ignore_ascii_case("deg"),
                _ => {}
            },
            ":root" => match first {
                "order" => root_order = words[1..].iter().map(|w| w.to_lowercase()).collect(),
                "axis" => root_axis_order = words[1].to_owned(),
                "position" => root_position = numbers(&words[1..]),
                "orientation" => root_orientation = numbers(&words[1..]),
                _ => {}
            },
            ":bonedata" => match first {
                "begin" => raw.push(BTreeMap::new()),
                "end" => {}
                key => {
                    if let Some(bone) = raw.last_mut()
                        && !key.starts_with('(')
                    {
                        bone.insert(
                            key.to_owned(),
                            words[1..].iter().map(|w| w.to_string()).collect(),
                        );
                    }
                }
            },
            ":hierarchy" if first != "begin" && first != "end" => {
                for child in &words[1..] {
                    parents.insert(child.to_string(), first.to_owned());
                    hierarchy_order.push(child.to_string());
                }
            }
            _ => {}
        }
    }
    let angle = |v: f64| if degrees { v.to_radians() } else { v };
    let metres = |v: f64| v * 0.0254 / length_unit;
    let axes_of = |order: &str| -> Vec<char> { order.to_lowercase().chars().collect() };
    let mut bones = BTreeMap::new();
    for bone in raw {
        let name = bone["name"][0].clone();
        let direction = numbers(
            &bone["direction"]
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
        );
        let axis_words = &bone["axis"];
        let axis_angles: Vec<f64> = axis_words[..3]
            .iter()
            .map(|w| angle(w.parse().unwrap()))
            .collect();
        let dofs = bone
            .get("dof")
            .map(|d| d.iter().map(|w| w.chars().nth(1).unwrap()).collect())
            .unwrap_or_default();
        bones.insert(
            name.clone(),
            AsfBone {
                direction: DVec3::from_slice(&direction).normalize(),
                length_m: metres(bone["length"][0].parse().unwrap()),
                axis: fixed_axes(&axes_of(&axis_words[3]), &axis_angles),
                dofs,
                parent: parents.get(&name).filter(|p| *p != "root").cloned(),
            },
        );
    }
    let root_angles: Vec<f64> = root_orientation.iter().map(|&v| angle(v)).collect();
    AsfSkeleton {
        root_order,
        root_axis: fixed_axes(&axes_of(&root_axis_order), &root_angles),
        root_position_m: DVec3::from_slice(
            &root_position.iter().map(|&v| metres(v)).collect::<Vec<_>>(),
        ),
        bones,
        order: hierarchy_order,
    }
}

/// Each bone's end under `channels` (degrees and metres, by bone name as `query` writes them).
fn bone_ends(
    skeleton: &AsfSkeleton,
    channels: &BTreeMap<String, Vec<f64>>,
) -> (DVec3, BTreeMap<String, DVec3>) {
    let root_values = &channels["root"];
    let mut translation = DVec3::ZERO;
    let (mut axes, mut angles) = (Vec::new(), Vec::new());
    for (dof, &v) in skeleton.root_order.iter().zip(root_values) {
        match dof.as_str() {
            "tx" => translation.x = v,
            "ty" => translation.y = v,
            "tz" => translation.z = v,
            r => {
                axes.push(r.chars().nth(1).unwrap());
                angles.push(v.to_radians());
            }
        }
    }
    let c = skeleton.root_axis;
    let root_global = c * fixed_axes(&axes, &angles) * c.transpose();
    let root = skeleton.root_position_m + translation;
    let mut global: BTreeMap<String, DMat3> = BTreeMap::new();
    let mut ends: BTreeMap<String, DVec3> = BTreeMap::new();
    for name in &skeleton.order {
        let bone = &skeleton.bones[name];
        let (parent_global, start) = match &bone.parent {
            Some(p) => (global[p], ends[p]),
            None => (root_global, root),
        };
        let values: Vec<f64> = channels
            .get(name)
            .map(|v| v.iter().map(|d| d.to_radians()).collect())
            .unwrap_or_default();
        let m = fixed_axes(&bone.dofs, &values);
        let g = parent_global * bone.axis * m * bone.axis.transpose();
        ends.insert(name.clone(), start + g * (bone.direction * bone.length_m));
        global.insert(name.clone(), g);
    }
    (root, ends)
}

/// The ten joint sites the protocol names, by joint index.
fn joints(root: DVec3, ends: &BTreeMap<String, DVec3>) -> [DVec3; JOINT_COUNT] {
    std::array::from_fn(|j| match Joint::ALL[j] {
        Joint::Pelvis => root,
        Joint::Neck => ends["thorax"],
        Joint::LeftElbow => ends["lhumerus"],
        Joint::RightElbow => ends["rhumerus"],
        Joint::LeftWrist => ends["lradius"],
        Joint::RightWrist => ends["rradius"],
        Joint::LeftKnee => ends["lfemur"],
        Joint::RightKnee => ends["rfemur"],
        Joint::LeftAnkle => ends["ltibia"],
        Joint::RightAnkle => ends["rtibia"],
    })
}

#[test]
fn refined_channels_rebuild_joints3d_by_the_documented_forward_kinematics() {
    let Some(cmu) = cmu_dir() else { return };
    let db_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/default.kamae");
    let db = Database::load(&db_path).unwrap();
    // Ten poses from each of five subjects, drawn bent from an angle so that refinement moves
    // them: every joint shifted by a fixed share of the torso, different per joint.
    let mut subjects: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for id in (0..db.pose_count() as u32).step_by(97) {
        let subject = db.pose(id).unwrap().trial.subject.clone();
        let chosen = subjects.entry(subject).or_default();
        if chosen.len() < 10 {
            chosen.push(id);
        }
    }
    let subjects: Vec<(String, Vec<u32>)> = subjects
        .into_iter()
        .filter(|(_, ids)| ids.len() == 10)
        .take(5)
        .collect();
    assert_eq!(subjects.len(), 5);
    let mut checked = 0;
    let mut moved = 0;
    let mut skeletons: BTreeMap<String, AsfSkeleton> = BTreeMap::new();
    for (i, id) in subjects.iter().flat_map(|(_, ids)| ids).enumerate() {
        let view = View::new(i as f32 * 37.0, 15.0);
        let camera = view.camera();
        let pose = db.pose(*id).unwrap();
        let sketch = std::array::from_fn(|j| {
            let offset = glam::Vec2::new((j as f32 * 1.7).sin(), (j as f32 * 2.3).cos()) * 0.04;
            Some((camera.project(pose.joints[j]) + offset) * 300.0)
        });
        let request = Request {
            sketch,
            k: 1,
            tolerance: 0.0,
            rerank: true,
            mirrored: false,
            refine: true,
        };
        let answer = serde_json::to_value(answer(&db, &request)).unwrap();
        let result = &answer["results"][0];
        let subject = result["source"]["subject"].as_str().unwrap().to_owned();
        let skeleton = skeletons
            .entry(subject.clone())
            .or_insert_with(|| read_asf(&cmu.join(format!("subjects/{subject}/{subject}.asf"))));
        let refined = &result["refined"];
        let channels: BTreeMap<String, Vec<f64>> = refined["channels"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| {
                let values = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap());
                (k.clone(), values.collect())
            })
            .collect();
        let facing = refined["facing_deg"].as_f64().unwrap().to_radians();
        let (root, ends) = bone_ends(skeleton, &channels);
        let rebuilt = joints(root, &ends);
        let turn = DMat3::from_rotation_y(-facing);
        for (j, joint) in Joint::ALL.iter().enumerate() {
            let expected = turn * (rebuilt[j] - rebuilt[Joint::Pelvis.index()]);
            let given: Vec<f64> = refined["joints3d"][joint.name()]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let error_mm = (expected - DVec3::from_slice(&given)).length() * 1000.0;
            assert!(
                error_mm < 1.0,
                "pose {id} (subject {subject}) {}: {error_mm:.3} mm apart",
                joint.name()
            );
        }
        moved += usize::from(refined["max_change_deg"].as_f64().unwrap() > 1.0);
        checked += 1;
    }
    assert_eq!(checked, 50);
    // The refinement really moved the poses, so the channels are not the captured ones.
    assert!(
        moved >= 40,
        "only {moved} of 50 poses were bent by more than 1 degree"
    );
}
