//! Joint ranges: the rotations of each bone that real captures have shown, so that the
//! refinement never bends a figure into a pose nobody took.
//!
//! The ASF `limits`, read as boxes of Euler angles, do not serve: the CMU captures break them
//! (in every 6th frame of the 201 staged trials, 48% of poses have a bone of the ten joints
//! outside its limits, the humerus by up to 120°), and pooled over subjects the humeri, femurs
//! and lower back span the whole circle in every channel. So the ranges come from the captures
//! themselves, pooled by bone name over every skeleton of a database:
//! * a **hinge** (one rotational channel: CMU's knees and elbows) keeps
//!   `[min(ASF lower, captured min), max(ASF upper, captured max)]` of its channel;
//! * a **ball** (two or three rotational channels: hips, shoulders, spine, clavicles) keeps the
//!   set of directions of the bone in its parent's frame that the captures visited, on a grid
//!   of [`CELL_DEG`] cells over the sphere, each with the range of twist about the bone seen
//!   in it ([`direction_cell_and_twist`]);
//! * a bone whose captured values never move is **fixed** (CMU's clavicles).
//!
//! The direction of a bone in its parent's frame is `L · d`, with `L = C · M · C⁻¹` its local
//! rotation ([`Bone::local_rotation`]) and `d` its rest direction. The twist is the angle of the
//! twist part of the swing–twist decomposition of `L` about `d` (`L = swing · twist`, the swing
//! taking `d` to `L · d` by the shortest arc), in `(−π, π]`.
//!
//! A range is a fact about the database, so [`Database`](crate::db::Database) computes it from
//! its own quantised channels when it is built, and the file stores it: a pose of the database
//! always lies inside its ranges, and the refinement starts from there.

use crate::skeleton::{Bone, Skeleton};
use glam::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The size of a direction cell: polar angle (from +y) and azimuth steps, degrees.
pub const CELL_DEG: f32 = 10.0;
/// Cells along the polar angle, 0 to 180°.
pub const POLAR_CELLS: u16 = 18;
/// Cells along the azimuth, −180 to 180°.
pub const AZIMUTH_CELLS: u16 = 36;
/// A channel that moves less than this (radians) over all captures counts as never moving:
/// well below one quantisation step of a stored angle (0.0055°, about 1e-4 rad).
const NEVER_MOVES_RAD: f32 = 1e-6;

/// The joint ranges of a database, one per bone name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointRanges {
    /// The bones' ranges, sorted by name, each name once.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub bones: Vec<BoneRange>,
}

/// The range of one bone name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoneRange {
    /// The bone's name ("lhumerus").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub name: String,
    /// What the captures allow.
    pub range: Range,
}

/// What the captures allow one bone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Range {
    /// The captured values never move: the bone keeps them.
    Fixed,
    /// One rotational channel, kept within `[min, max]` radians.
    Hinge {
        /// Lower bound, radians.
        min: f32,
        /// Upper bound, radians.
        max: f32,
    },
    /// Two or three rotational channels: the directions and twists seen.
    Ball {
        /// The seen cells, sorted by cell, each once.
        #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
        cells: Vec<TwistCell>,
    },
}

/// A direction cell a ball joint's bone was seen in, with the twists seen there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwistCell {
    /// `polar · AZIMUTH_CELLS + azimuth` (see [`direction_cell_and_twist`]).
    pub cell: u16,
    /// Smallest twist seen, radians.
    pub twist_min: f32,
    /// Largest twist seen, radians.
    pub twist_max: f32,
}

/// The direction cell of a bone whose local rotation is `local` and rest direction `rest`, and
/// its twist about `rest` (radians, in `(−π, π]`). See the [module docs](self).
pub fn direction_cell_and_twist(local: Mat3, rest: Vec3) -> (u16, f32) {
    let rest = rest.normalize_or(Vec3::Y);
    let direction = (local * rest).normalize_or(rest);
    let polar = direction.y.clamp(-1.0, 1.0).acos().to_degrees();
    let azimuth = direction.x.atan2(direction.z).to_degrees();
    let polar_cell = ((polar / CELL_DEG) as u16).min(POLAR_CELLS - 1);
    let azimuth_cell = (((azimuth + 180.0) / CELL_DEG) as u16).min(AZIMUTH_CELLS - 1);
    let q = Quat::from_mat3(&local);
    let along = Vec3::new(q.x, q.y, q.z).dot(rest);
    let twist = 2.0 * along.atan2(q.w);
    // Wrap 2·atan2 from (−2π, 2π] to (−π, π].
    let twist = if twist > std::f32::consts::PI {
        twist - std::f32::consts::TAU
    } else if twist <= -std::f32::consts::PI {
        twist + std::f32::consts::TAU
    } else {
        twist
    };
    (polar_cell * AZIMUTH_CELLS + azimuth_cell, twist)
}

impl Range {
    /// Whether a bone at these channel values (its own, in `dofs` order) lies in the range.
    /// A fixed bone is checked by the caller, who never moves it.
    pub fn allows(&self, bone: &Bone, values: &[f32]) -> bool {
        match self {
            Range::Fixed => true,
            Range::Hinge { min, max } => bone
                .dofs
                .iter()
                .zip(values)
                .find(|(d, _)| d.is_rotation())
                .is_none_or(|(_, v)| (*min..=*max).contains(v)),
            Range::Ball { .. } => self.allows_rotation(bone.local_rotation(values), bone.direction),
        }
    }

    /// Whether a ball joint whose bone has rest direction `rest` lies in the range at local
    /// rotation `local` (its `C · M · C⁻¹`); true for the other kinds, which a rotation alone
    /// does not decide.
    pub fn allows_rotation(&self, local: Mat3, rest: Vec3) -> bool {
        let Range::Ball { cells } = self else {
            return true;
        };
        let (cell, twist) = direction_cell_and_twist(local, rest);
        cells
            .binary_search_by_key(&cell, |c| c.cell)
            .ok()
            .and_then(|i| cells.get(i))
            .is_some_and(|c| (c.twist_min..=c.twist_max).contains(&twist))
    }
}

impl JointRanges {
    /// The range of bone `name`, if the captures had it.
    pub fn get(&self, name: &str) -> Option<&Range> {
        self.bones
            .binary_search_by(|b| b.name.as_str().cmp(name))
            .ok()
            .and_then(|i| self.bones.get(i))
            .map(|b| &b.range)
    }

    /// The range of every bone of `skeleton`, by bone index.
    pub fn of_skeleton(&self, skeleton: &Skeleton) -> Vec<Option<&Range>> {
        skeleton.bones.iter().map(|b| self.get(&b.name)).collect()
    }

    /// [`of_skeleton`](Self::of_skeleton) as places in [`bones`](Self::bones), for a caller
    /// that looks the same skeleton up many times ([`of_places`](Self::of_places)).
    pub fn places_of_skeleton(&self, skeleton: &Skeleton) -> Vec<Option<u32>> {
        skeleton
            .bones
            .iter()
            .map(|b| {
                self.bones
                    .binary_search_by(|r| r.name.as_str().cmp(&b.name))
                    .ok()
                    .and_then(|i| u32::try_from(i).ok())
            })
            .collect()
    }

    /// The ranges at `places` ([`places_of_skeleton`](Self::places_of_skeleton)), by bone
    /// index.
    pub fn of_places(&self, places: &[Option<u32>]) -> Vec<Option<&Range>> {
        places
            .iter()
            .map(|place| {
                place
                    .and_then(|i| self.bones.get(i as usize))
                    .map(|b| &b.range)
            })
            .collect()
    }

    /// Checks the invariants the lookups rely on: names sorted and unique, cells sorted and
    /// unique and on the grid, bounds finite and ordered. The message names the first bone
    /// that breaks one.
    pub fn validate(&self) -> Result<(), String> {
        for pair in self.bones.windows(2) {
            if let [a, b] = pair
                && a.name >= b.name
            {
                return Err(format!(
                    "bone ranges are not sorted by name: {:?} before {:?}",
                    a.name, b.name
                ));
            }
        }
        for bone in &self.bones {
            let bad = |what: &str| Err(format!("the range of bone {:?} {what}", bone.name));
            match &bone.range {
                Range::Fixed => {}
                Range::Hinge { min, max } => {
                    if !(min.is_finite() && max.is_finite() && min <= max) {
                        return bad("has bounds that are not finite and ordered");
                    }
                }
                Range::Ball { cells } => {
                    if cells.windows(2).any(|w| w[0].cell >= w[1].cell) {
                        return bad("has cells that are not sorted");
                    }
                    if cells.iter().any(|c| c.cell >= POLAR_CELLS * AZIMUTH_CELLS) {
                        return bad("has a cell off the grid");
                    }
                    if cells.iter().any(|c| {
                        !(c.twist_min.is_finite()
                            && c.twist_max.is_finite()
                            && c.twist_min <= c.twist_max)
                    }) {
                        return bad("has a twist range that is not finite and ordered");
                    }
                }
            }
        }
        Ok(())
    }
}

/// What the captures of one bone name have shown so far.
#[derive(Default)]
struct Seen {
    /// Rotational channels of the first skeleton with this bone; a bone with another count
    /// elsewhere is treated as a ball (which any rotation can be checked against).
    rotations: Option<usize>,
    mixed: bool,
    /// The first captured values, and whether any later one differs.
    first: Option<Vec<f32>>,
    moves: bool,
    /// Hinge: the union of captured and ASF bounds.
    hinge: Option<(f32, f32)>,
    /// Ball: twist bounds per cell.
    cells: BTreeMap<u16, (f32, f32)>,
}

/// Gathers joint ranges from captured poses.
#[derive(Default)]
pub struct RangeBuilder {
    seen: BTreeMap<String, Seen>,
}

impl RangeBuilder {
    /// An empty builder.
    pub fn new() -> RangeBuilder {
        RangeBuilder::default()
    }

    /// Adds one captured pose of `skeleton` (its whole channel list). `starts` is
    /// [`Skeleton::bone_channel_starts`], passed in so that it is computed once per skeleton.
    pub fn add_pose(&mut self, skeleton: &Skeleton, starts: &[usize], channels: &[f32]) {
        for (bone, &start) in skeleton.bones.iter().zip(starts) {
            let rotations = bone.rotation_count();
            if rotations == 0 {
                continue;
            }
            let Some(values) = channels.get(start..start + bone.dofs.len()) else {
                continue;
            };
            let seen = self.seen.entry(bone.name.clone()).or_default();
            match seen.rotations {
                None => seen.rotations = Some(rotations),
                Some(r) if r != rotations => seen.mixed = true,
                Some(_) => {}
            }
            match &seen.first {
                None => seen.first = Some(values.to_vec()),
                Some(first) => {
                    if first.len() != values.len()
                        || first
                            .iter()
                            .zip(values)
                            .any(|(a, b)| (a - b).abs() > NEVER_MOVES_RAD)
                    {
                        seen.moves = true;
                    }
                }
            }
            if rotations == 1 {
                let limits = bone
                    .dofs
                    .iter()
                    .zip(&bone.limits)
                    .find(|(d, _)| d.is_rotation())
                    .map(|(_, l)| *l);
                if let Some((_, &v)) = bone.dofs.iter().zip(values).find(|(d, _)| d.is_rotation()) {
                    let (mut lo, mut hi) = seen.hinge.unwrap_or((v, v));
                    lo = lo.min(v);
                    hi = hi.max(v);
                    if let Some([a, b]) = limits.filter(|l| l[0] <= l[1]) {
                        lo = lo.min(a);
                        hi = hi.max(b);
                    }
                    seen.hinge = Some((lo, hi));
                }
            }
            let (cell, twist) =
                direction_cell_and_twist(bone.local_rotation(values), bone.direction);
            let bounds = seen.cells.entry(cell).or_insert((twist, twist));
            bounds.0 = bounds.0.min(twist);
            bounds.1 = bounds.1.max(twist);
        }
    }

    /// The ranges seen.
    pub fn finish(self) -> JointRanges {
        let bones = self
            .seen
            .into_iter()
            .map(|(name, seen)| {
                let range = if !seen.moves {
                    Range::Fixed
                } else if let (Some(1), false, Some((min, max))) =
                    (seen.rotations, seen.mixed, seen.hinge)
                {
                    Range::Hinge { min, max }
                } else {
                    Range::Ball {
                        cells: seen
                            .cells
                            .into_iter()
                            .map(|(cell, (twist_min, twist_max))| TwistCell {
                                cell,
                                twist_min,
                                twist_max,
                            })
                            .collect(),
                    }
                };
                BoneRange { name, range }
            })
            .collect();
        JointRanges { bones }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::skeleton::{AxisOrder, Dof};
    use crate::synthetic::stick_skeleton;

    #[test]
    fn twist_is_the_turn_about_the_rest_direction() {
        // A pure turn about the bone itself: direction unchanged, twist = the angle.
        let rest = Vec3::new(0.0, -1.0, 0.0);
        let (cell, twist) = direction_cell_and_twist(Mat3::from_rotation_y(0.5), rest);
        let (rest_cell, _) = direction_cell_and_twist(Mat3::IDENTITY, rest);
        assert_eq!(cell, rest_cell);
        assert!((twist + 0.5).abs() < 1e-5, "{twist}");
        // A pure swing: no twist, another cell.
        let (cell, twist) = direction_cell_and_twist(Mat3::from_rotation_x(1.0), rest);
        assert_ne!(cell, rest_cell);
        assert!(twist.abs() < 1e-5, "{twist}");
    }

    #[test]
    fn every_captured_pose_lies_in_the_ranges_made_from_it() {
        let skeleton = stick_skeleton();
        let starts = skeleton.bone_channel_starts();
        let mut builder = RangeBuilder::new();
        let mut poses = Vec::new();
        let mut seed = 7u32;
        for _ in 0..200 {
            let channels: Vec<f32> = skeleton
                .channels()
                .map(|d| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    let unit = (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
                    if d.is_rotation() { unit * 2.0 } else { unit }
                })
                .collect();
            builder.add_pose(&skeleton, &starts, &channels);
            poses.push(channels);
        }
        let ranges = builder.finish();
        ranges.validate().unwrap();
        let per_bone = ranges.of_skeleton(&skeleton);
        for channels in &poses {
            for ((bone, range), &start) in skeleton.bones.iter().zip(&per_bone).zip(&starts) {
                let Some(range) = range else { continue };
                let values = &channels[start..start + bone.dofs.len()];
                assert!(range.allows(bone, values), "{}", bone.name);
            }
        }
        // A turn far outside what was seen is refused for some ball joint.
        let wild: Vec<f32> = skeleton
            .channels()
            .map(|d| if d.is_rotation() { 3.0 } else { 0.0 })
            .collect();
        let refused = skeleton
            .bones
            .iter()
            .zip(&per_bone)
            .zip(&starts)
            .filter(|((_, r), _)| matches!(r, Some(Range::Ball { .. })))
            .any(|((bone, range), &start)| {
                !range
                    .unwrap()
                    .allows(bone, &wild[start..start + bone.dofs.len()])
            });
        assert!(refused);
    }

    #[test]
    fn a_hinge_keeps_the_union_of_captures_and_asf_limits_and_still_bones_are_fixed() {
        let bone = |name: &str, dofs: Vec<Dof>, limits: Vec<[f32; 2]>| Bone {
            name: name.into(),
            parent: None,
            direction: Vec3::X,
            length: 1.0,
            axis: [0.0; 3],
            axis_order: AxisOrder::XYZ,
            dofs,
            side: crate::joints::Side::Centre,
            radius: 0.05,
            limits,
        };
        let mut skeleton = stick_skeleton();
        skeleton.bones = vec![
            bone("knee", vec![Dof::Rx], vec![[-0.1, 2.0]]),
            bone("clavicle", vec![Dof::Ry, Dof::Rz], vec![]),
        ];
        skeleton.major = [crate::skeleton::JointSite::Root; crate::joints::JOINT_COUNT];
        skeleton.hips = None;
        skeleton.head = None;
        let starts = skeleton.bone_channel_starts();
        let root = vec![0.0; skeleton.root.order.len()];
        let mut builder = RangeBuilder::new();
        for knee in [0.5f32, 2.5] {
            let mut channels = root.clone();
            channels.extend([knee, 0.2, 0.3]);
            builder.add_pose(&skeleton, &starts, &channels);
        }
        let ranges = builder.finish();
        assert_eq!(ranges.get("clavicle"), Some(&Range::Fixed));
        assert_eq!(
            ranges.get("knee"),
            Some(&Range::Hinge {
                min: -0.1,
                max: 2.5
            })
        );
        assert!(
            ranges
                .get("knee")
                .unwrap()
                .allows(&skeleton.bones[0], &[-0.05])
        );
        assert!(
            !ranges
                .get("knee")
                .unwrap()
                .allows(&skeleton.bones[0], &[2.6])
        );
    }

    #[test]
    fn validation_names_the_bone_that_breaks_an_invariant() {
        let ranges = JointRanges {
            bones: vec![BoneRange {
                name: "lfemur".into(),
                range: Range::Hinge { min: 1.0, max: 0.0 },
            }],
        };
        let message = ranges.validate().unwrap_err();
        assert!(message.contains("lfemur"), "{message}");
    }
}
