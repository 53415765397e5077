//! Joint maps: which BVH joints carry Kamae's ten joint sites, the hips and the head.
//!
//! A site "at joint `J`" is the position of BVH joint `J` (the ROOT's position for the ROOT).
//! The hips (for the facing turn) are the positions of the left and right hip joints; the head
//! is drawn as a ball on the bone from the head joint to its End Site (else its first child).
//!
//! # Built-in maps
//! Chosen in this order: the first whose every joint the file has. `--joint-map FILE` replaces
//! them.
//!
//! | site | `daz` (CMU "DAZ-friendly") | `cmu` (the usual CMU BVH conversion) | `mixamo` | `kamae` (Kamae's own exports) |
//! |---|---|---|---|---|
//! | pelvis | `abdomen` | `Hips` | `mixamorig:Hips` | `root` |
//! | neck | `neck` | `Neck` | `mixamorig:Neck` | `lowerneck` |
//! | left elbow / wrist | `lForeArm` / `lHand` | `LeftForeArm` / `LeftHand` | `mixamorig:LeftForeArm` / `mixamorig:LeftHand` | `lradius` / `lwrist` |
//! | left knee / ankle | `lShin` / `lFoot` | `LeftLeg` / `LeftFoot` | `mixamorig:LeftLeg` / `mixamorig:LeftFoot` | `ltibia` / `lfoot` |
//! | left hip | `lButtock` | `LeftUpLeg` | `mixamorig:LeftUpLeg` | `lfemur` |
//! | head | `head` | `Head` | `mixamorig:Head` | `head` |
//!
//! and the same with `r`, `Right` and `rradius`, .... The `daz` column was chosen by the
//! cross-check against the same trials in ASF/AMC (EVALUATION.md, "BVH import"): of every
//! joint, the one nearest CMU's site. The converter moved the root down to the hip joints, so
//! the pelvis is `abdomen` (6.9 cm from CMU's root, against 17 cm for `hip`).
//!
//! # Map files
//! A JSON object with the ten sites, the two hips and optionally the head and a name:
//! ```json
//! {
//!   "name": "my rig",
//!   "pelvis": "Pelvis", "neck": "Neck", "head": "Head",
//!   "left_elbow": "L_Elbow", "left_wrist": "L_Wrist",
//!   "right_elbow": "R_Elbow", "right_wrist": "R_Wrist",
//!   "left_knee": "L_Knee", "left_ankle": "L_Ankle",
//!   "right_knee": "R_Knee", "right_ankle": "R_Ankle",
//!   "left_hip": "L_Hip", "right_hip": "R_Hip"
//! }
//! ```
//! `"NAME End Site"` names the End Site of joint `NAME` (a site at the end of a leaf). Unknown
//! keys are errors; every joint named must be in the file; one joint cannot carry two of the ten
//! sites, nor both hips.

use super::{Bvh, BvhError, ErrorKind};
use kamae_core::joints::{JOINT_COUNT, Joint};
use std::path::Path;

/// A joint map: BVH joint names for the ten sites, the hips and the head.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JointMap {
    /// What the map is called in reports ("daz", or the file's `name`).
    pub name: String,
    /// The joint of each of the ten sites, by [`Joint`] index.
    pub sites: [String; JOINT_COUNT],
    /// The left and right hip joints.
    pub hips: [String; 2],
    /// The head joint, if the figure has one.
    pub head: Option<String>,
}

/// Describes site `i` for messages.
pub(crate) fn site_label(i: usize) -> &'static str {
    match Joint::from_index(i) {
        Some(Joint::Pelvis) => "the pelvis",
        Some(Joint::Neck) => "the neck",
        Some(Joint::RightElbow) => "the right elbow",
        Some(Joint::RightWrist) => "the right wrist",
        Some(Joint::LeftElbow) => "the left elbow",
        Some(Joint::LeftWrist) => "the left wrist",
        Some(Joint::RightKnee) => "the right knee",
        Some(Joint::RightAnkle) => "the right ankle",
        Some(Joint::LeftKnee) => "the left knee",
        Some(Joint::LeftAnkle) => "the left ankle",
        None => "a site",
    }
}

/// A map from names in [`Joint`] index order, then left hip, right hip, head.
fn map(name: &str, names: [&str; JOINT_COUNT + 3]) -> JointMap {
    JointMap {
        name: name.to_owned(),
        sites: std::array::from_fn(|i| names[i].to_owned()),
        hips: [
            names[JOINT_COUNT].to_owned(),
            names[JOINT_COUNT + 1].to_owned(),
        ],
        head: Some(names[JOINT_COUNT + 2].to_owned()),
    }
}

impl JointMap {
    /// The DAZ-style names of the CMU "DAZ-friendly" conversion (`hip`, `lShldr`, `lShin`, ...).
    pub fn daz() -> JointMap {
        map(
            "daz",
            [
                "abdomen", "neck", "rForeArm", "rHand", "lForeArm", "lHand", "rShin", "rFoot",
                "lShin", "lFoot", "lButtock", "rButtock", "head",
            ],
        )
    }

    /// The usual CMU BVH conversion (`Hips`, `LeftUpLeg`, `LeftLeg`, `LeftForeArm`, ...).
    pub fn cmu() -> JointMap {
        map(
            "cmu",
            [
                "Hips",
                "Neck",
                "RightForeArm",
                "RightHand",
                "LeftForeArm",
                "LeftHand",
                "RightLeg",
                "RightFoot",
                "LeftLeg",
                "LeftFoot",
                "LeftUpLeg",
                "RightUpLeg",
                "Head",
            ],
        )
    }

    /// Mixamo's `mixamorig:` names.
    pub fn mixamo() -> JointMap {
        let mut m = JointMap::cmu();
        m.name = "mixamo".into();
        let prefix = |s: &mut String| *s = format!("mixamorig:{s}");
        m.sites.iter_mut().for_each(prefix);
        m.hips.iter_mut().for_each(prefix);
        m.head.iter_mut().for_each(prefix);
        m
    }

    /// Kamae's own BVH exports: one joint per Acclaim bone, at the bone's start.
    pub fn kamae() -> JointMap {
        map(
            "kamae",
            [
                "root",
                "lowerneck",
                "rradius",
                "rwrist",
                "lradius",
                "lwrist",
                "rtibia",
                "rfoot",
                "ltibia",
                "lfoot",
                "lfemur",
                "rfemur",
                "head",
            ],
        )
    }

    /// The built-in maps, in the order they are tried.
    pub fn built_in() -> [JointMap; 4] {
        [
            JointMap::daz(),
            JointMap::cmu(),
            JointMap::mixamo(),
            JointMap::kamae(),
        ]
    }

    /// Every joint the map names, with what it is for.
    pub fn entries(&self) -> impl Iterator<Item = (&'static str, &str)> + '_ {
        (0..JOINT_COUNT)
            .map(|i| (site_label(i), self.sites[i].as_str()))
            .chain([
                ("the left hip", self.hips[0].as_str()),
                ("the right hip", self.hips[1].as_str()),
            ])
            .chain(self.head.as_deref().map(|h| ("the head", h)))
    }

    /// Checks that no joint carries two of the ten sites, nor both hips.
    pub fn check(&self) -> Result<(), ErrorKind> {
        for i in 0..JOINT_COUNT {
            for k in i + 1..JOINT_COUNT {
                if self.sites[i] == self.sites[k] {
                    return Err(ErrorKind::MappedTwice {
                        joint: self.sites[i].clone(),
                        first: site_label(i),
                        second: site_label(k),
                    });
                }
            }
        }
        if self.hips[0] == self.hips[1] {
            return Err(ErrorKind::MappedTwice {
                joint: self.hips[0].clone(),
                first: "the left hip",
                second: "the right hip",
            });
        }
        Ok(())
    }

    /// The names the map needs that `bvh` lacks.
    pub fn missing_in(&self, bvh: &Bvh) -> Vec<String> {
        self.entries()
            .filter(|(_, name)| bvh.site(name).is_none())
            .map(|(_, name)| name.to_owned())
            .collect()
    }

    /// Reads a map file (see the [module docs](self)).
    pub fn read(path: &Path) -> Result<JointMap, BvhError> {
        let text = super::read_text(path)?;
        JointMap::from_json(&text).map_err(|(line, kind)| BvhError::new(path, line, kind))
    }

    /// A map from the text of a map file; errors carry the line when there is one.
    pub fn from_json(text: &str) -> Result<JointMap, (Option<usize>, ErrorKind)> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            name: Option<String>,
            pelvis: Option<String>,
            neck: Option<String>,
            right_elbow: Option<String>,
            right_wrist: Option<String>,
            left_elbow: Option<String>,
            left_wrist: Option<String>,
            right_knee: Option<String>,
            right_ankle: Option<String>,
            left_knee: Option<String>,
            left_ankle: Option<String>,
            left_hip: Option<String>,
            right_hip: Option<String>,
            head: Option<String>,
        }
        let file: File = serde_json::from_str(text)
            .map_err(|e| (Some(e.line()), ErrorKind::BadMapFile(e.to_string())))?;
        let need =
            |v: Option<String>, key: &'static str| v.ok_or((None, ErrorKind::MissingMapEntry(key)));
        let map = JointMap {
            name: file.name.unwrap_or_else(|| "from file".into()),
            sites: [
                need(file.pelvis, "pelvis")?,
                need(file.neck, "neck")?,
                need(file.right_elbow, "right_elbow")?,
                need(file.right_wrist, "right_wrist")?,
                need(file.left_elbow, "left_elbow")?,
                need(file.left_wrist, "left_wrist")?,
                need(file.right_knee, "right_knee")?,
                need(file.right_ankle, "right_ankle")?,
                need(file.left_knee, "left_knee")?,
                need(file.left_ankle, "left_ankle")?,
            ],
            hips: [
                need(file.left_hip, "left_hip")?,
                need(file.right_hip, "right_hip")?,
            ],
            head: file.head,
        };
        map.check().map_err(|k| (None, k))?;
        Ok(map)
    }
}

/// The map for `bvh`: `given` when there is one (every joint it names must be in the file),
/// else the first built-in map whose joints the file all has.
pub fn choose_map(bvh: &Bvh, given: Option<&JointMap>) -> Result<JointMap, ErrorKind> {
    if let Some(map) = given {
        map.check()?;
        if let Some((site, joint)) = map.entries().find(|(_, name)| bvh.site(name).is_none()) {
            return Err(ErrorKind::UnknownMappedJoint {
                map: map.name.clone(),
                site,
                joint: joint.to_owned(),
            });
        }
        return Ok(map.clone());
    }
    let mut lacks = Vec::new();
    for map in JointMap::built_in() {
        let missing = map.missing_in(bvh);
        if missing.is_empty() {
            return Ok(map);
        }
        let shown: Vec<&str> = missing.iter().take(3).map(String::as_str).collect();
        lacks.push(format!(
            "`{}` lacks {}{}",
            map.name,
            shown.join(", "),
            if missing.len() > 3 { ", ..." } else { "" }
        ));
    }
    Err(ErrorKind::NoJointMap(lacks.join("; ")))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn built_in_maps_are_consistent() {
        for m in JointMap::built_in() {
            m.check().unwrap();
        }
        assert_eq!(JointMap::mixamo().sites[0], "mixamorig:Hips");
    }

    #[test]
    fn map_files_parse_and_their_errors_say_what_is_wrong() {
        let text = r#"{
  "name": "my rig",
  "pelvis": "Pelvis", "neck": "Neck", "head": "Head",
  "left_elbow": "L_Elbow", "left_wrist": "L_Wrist",
  "right_elbow": "R_Elbow", "right_wrist": "R_Wrist",
  "left_knee": "L_Knee", "left_ankle": "L_Ankle",
  "right_knee": "R_Knee", "right_ankle": "R_Ankle",
  "left_hip": "L_Hip", "right_hip": "R_Hip"
}"#;
        let m = JointMap::from_json(text).unwrap();
        assert_eq!(m.name, "my rig");
        assert_eq!(m.sites[Joint::LeftKnee.index()], "L_Knee");
        assert_eq!(m.hips, ["L_Hip".to_owned(), "R_Hip".to_owned()]);
        let (_, e) =
            JointMap::from_json(&text.replace(r#""left_knee": "L_Knee", "#, "")).unwrap_err();
        assert!(matches!(e, ErrorKind::MissingMapEntry("left_knee")), "{e}");
        let (_, e) = JointMap::from_json(&text.replace("L_Ankle", "L_Knee")).unwrap_err();
        assert!(matches!(e, ErrorKind::MappedTwice { .. }), "{e}");
        assert!(
            e.to_string().contains("the left knee") && e.to_string().contains("the left ankle")
        );
        let (line, e) = JointMap::from_json(&text.replace("\"head\"", "\"heads\"")).unwrap_err();
        assert_eq!(line, Some(3));
        assert!(matches!(e, ErrorKind::BadMapFile(_)), "{e}");
        let (line, _) = JointMap::from_json("{\n\"pelvis\": 3}").unwrap_err();
        assert_eq!(line, Some(2));
    }
}
