//! A parsed BVH as a Kamae [`Skeleton`] and [`Motion`] (metres, radians), with the same forward
//! kinematics.
//!
//! # BVH forward kinematics
//! Joint `J` with parent `P` sits at `p_J = p_P + W_P · o_J` and turns by `W_J = W_P · R_J`,
//! where `o_J` is its `OFFSET` (or, for each axis it has a position channel for, that
//! channel's value: a position channel gives the joint's position in its parent's frame) and
//! `R_J = R_1 · R_2 · R_3` for its rotation channels in the order listed (the last listed is
//! applied first). The ROOT sits at its position channels (its `OFFSET` for the axes without
//! one) and turns by `R_root`.
//!
//! # The bone mapping
//! A Kamae bone turns at its *start*, a BVH joint at its own position. So every non-root joint
//! `J` with parent `P` becomes a bone `b_J` from `p_P` to `p_J`: `direction · length` is `o_J`
//! (in metres), its parent is `b_P` (none when `P` is the ROOT), `axis` is zero (so `C` is the
//! identity) and its `dofs` are `P`'s rotation channels in *reversed* order (BVH lists the last
//! applied first, Kamae the first applied first). Then `b_J`'s global rotation is `W_P` and its
//! end is `p_J`. A bone whose `P` is the ROOT has no rotation channels: the Kamae root carries
//! the ROOT's (positions, then rotations reversed). Siblings share their parent's channels, so
//! a pose's channel vector repeats them: once per child of `P`. An End Site of `J` becomes a
//! bone from `p_J` to it with `J`'s rotations; a joint with neither children nor an End Site
//! needs no bone (its rotation moves nothing). `J`'s position channels become `b_J`'s
//! `Tx Ty Tz`, holding `value − OFFSET` so that the bone's end is where the channel puts it
//! ([`Skeleton::pose`]'s bone translation).
//!
//! The joint map's site at joint `J` is the end of `b_J`; at the ROOT it is the root. The hips
//! are `b_{left hip}` and `b_{right hip}`; the head bone is the bone from the head joint to its
//! End Site (else its first child).
//!
//! # Units and up axis
//! Lengths are scaled by [`Units::metres_per_unit`]. A z-up file is turned into Kamae's y-up
//! frame by `A = Rx(−90°)`, `(x, y, z) ↦ (x, z, −y)`: offsets are turned by `A`, every bone's
//! and the root's axis frame `C` is `A` (so `C · M · C⁻¹ = A · R · A⁻¹`), and position
//! channels go to the Kamae axis `A` sends them to (`Yposition` to `Tz`, negated). Both are
//! detected ([`detect_units`]) unless given: the up axis is the one of `y` and `z` along which
//! the rest pose's spine (pelvis to neck) is longer, and the unit the one that makes the rest
//! pose's height closest to 1.7 m.
//!
//! # Sides and drawing radii
//! From the map's limbs, the bones on the tree path from one site to the next: pelvis to neck
//! 0.07 m (centre); neck to head 0.04, the head bone 0.09; neck to elbow 0.05 for the bone that
//! ends at the elbow and 0.04 for those before it (collar bones); elbow to wrist 0.04; pelvis to
//! knee 0.05 for the bone ending at the knee, 0.04 before it; knee to ankle 0.04; below the
//! ankle, while the chain does not branch, 0.025 (the foot). Where a limb's path first climbs
//! from the neck or pelvis to the joint it branches from (DAZ's pelvis site `abdomen` sits above
//! the legs' `hip`), those bones are torso: 0.07, centre. Arm and leg bones are on their
//! side. A bone of zero length, or one that lies exactly on a bone already drawn (same start
//! joint, same offset), is not drawn; every other bone (fingers, eyes, ...) stays in the
//! skeleton with radius 0, not drawn.

use super::map::{JointMap, choose_map};
use super::parse::{Bvh, Channel};
use super::{BvhError, ErrorKind, Motion};
use glam::Vec3;
use kamae_core::joints::{JOINT_COUNT, Joint, Side};
use kamae_core::skeleton::{AxisOrder, Bone, Dof, JointSite, Root, Skeleton};
use std::path::Path;

/// The length unit of a BVH file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// Metres.
    Metres,
    /// Centimetres (Mixamo, DAZ, Kamae's exports).
    Centimetres,
    /// Inches.
    Inches,
    /// The CMU ASF unit, an inch / 0.45 (about 5.64 cm), which the usual CMU BVH conversion
    /// keeps.
    Cmu,
}

impl Units {
    /// Every unit, in the order detection considers them.
    pub const ALL: [Units; 4] = [Units::Metres, Units::Centimetres, Units::Inches, Units::Cmu];

    /// Metres per file unit.
    pub fn metres_per_unit(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Inches => 0.0254,
            Units::Cmu => 0.0254 / 0.45,
        }
    }

    /// The name on the command line (`m`, `cm`, `in`, `cmu`).
    pub fn name(self) -> &'static str {
        match self {
            Units::Metres => "m",
            Units::Centimetres => "cm",
            Units::Inches => "in",
            Units::Cmu => "cmu",
        }
    }

    /// The unit named `text` (`m`, `cm`, `in`, `cmu`).
    pub fn from_name(text: &str) -> Option<Units> {
        Units::ALL.into_iter().find(|u| u.name() == text)
    }
}

/// Which axis of a BVH file points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpAxis {
    /// y up, as Kamae (and most BVH files).
    Y,
    /// z up.
    Z,
}

/// Whether to drop a leading T-pose frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SkipFirstFrame {
    /// Always drop frame 0.
    Yes,
    /// Never.
    No,
    /// When [`leading_t_pose`] says frame 0 is one.
    #[default]
    Auto,
}

/// How to import BVH files: each `None` is detected per file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportOptions {
    /// The length unit.
    pub units: Option<Units>,
    /// The up axis.
    pub up: Option<UpAxis>,
    /// The leading T-pose frame.
    pub skip_first_frame: SkipFirstFrame,
    /// The joint map (else a built-in one chosen by the names).
    pub joint_map: Option<JointMap>,
}

/// A BVH file as Kamae's skeleton and motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Converted {
    /// The skeleton (named by the caller).
    pub skeleton: Skeleton,
    /// The frames kept, numbered from 1 as in the file (frame 1 is the first motion line), in
    /// [`Skeleton::channels`] order, metres and radians.
    pub motion: Motion,
    /// Frames in the file.
    pub frames_in_file: usize,
    /// Seconds per frame (`Frame Time`).
    pub frame_time: f64,
    /// The units used.
    pub units: Units,
    /// The up axis used.
    pub up: UpAxis,
    /// Whether frame 1 (a T-pose) was dropped.
    pub skipped_first_frame: bool,
    /// The joint map's name.
    pub map_name: String,
}

/// Largest accepted bone length, metres (as for ASF).
const MAX_BONE_METRES: f64 = 10.0;
/// The height a figure's rest pose is assumed to have when its units are detected, metres.
const TYPICAL_HEIGHT_M: f64 = 1.7;
/// Detected heights outside this range (metres) are refused.
const HEIGHT_RANGE_M: (f64, f64) = (0.5, 3.0);
/// A jump of a rotation channel from frame 0 to frame 1 beyond this marks a T-pose, degrees.
const T_POSE_JUMP_DEG: f64 = 20.0;

/// Where a Kamae channel's value comes from: `(file[index] − minus) · factor`.
#[derive(Clone, Copy, Debug)]
struct Source {
    index: usize,
    minus: f64,
    factor: f64,
}

/// The rest positions of the joints (file units, file frame), by joint index.
fn rest_positions(bvh: &Bvh) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(bvh.joints.len());
    for j in &bvh.joints {
        let base = j
            .parent
            .and_then(|p| out.get(p).copied())
            .unwrap_or([0.0; 3]);
        out.push(std::array::from_fn(|k| base[k] + j.offset[k]));
    }
    out
}

/// The up axis (`up`, else from the map's spine), and the units from the rest pose's height
/// along it; an error holding the height (file units) when no unit makes it 0.5 to 3 m.
pub fn detect_units(bvh: &Bvh, map: &JointMap, up: Option<UpAxis>) -> (UpAxis, Result<Units, f64>) {
    let rest = rest_positions(bvh);
    let at = |name: &str| match bvh.site(name) {
        Some((j, site)) => {
            let p = rest.get(j).copied().unwrap_or([0.0; 3]);
            let e = bvh
                .joints
                .get(j)
                .and_then(|x| x.end_site)
                .filter(|_| site)
                .unwrap_or([0.0; 3]);
            std::array::from_fn(|k| p[k] + e[k])
        }
        None => [0.0; 3],
    };
    let (pelvis, neck) = (
        at(&map.sites[Joint::Pelvis.index()]),
        at(&map.sites[Joint::Neck.index()]),
    );
    let spine: [f64; 3] = std::array::from_fn(|k| neck[k] - pelvis[k]);
    let up = up.unwrap_or(if spine[2].abs() > spine[1].abs() {
        UpAxis::Z
    } else {
        UpAxis::Y
    });
    let axis = if up == UpAxis::Z { 2 } else { 1 };
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (j, p) in bvh.joints.iter().zip(&rest) {
        let mut points = vec![p[axis]];
        if let Some(e) = j.end_site {
            points.push(p[axis] + e[axis]);
        }
        for v in points {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let height = (hi - lo).max(0.0);
    let best = Units::ALL.into_iter().min_by(|a, b| {
        let d = |u: Units| (height * u.metres_per_unit() / TYPICAL_HEIGHT_M).ln().abs();
        d(*a).total_cmp(&d(*b))
    });
    let units = best
        .filter(|u| {
            let m = height * u.metres_per_unit();
            (HEIGHT_RANGE_M.0..=HEIGHT_RANGE_M.1).contains(&m)
        })
        .ok_or(height);
    (up, units)
}

/// Whether frame 0 is a leading T-pose: its ROOT rotation values are exactly zero and some
/// rotation channel turns by more than 20° (modulo a turn) between frame 0 and frame 1.
pub fn leading_t_pose(bvh: &Bvh) -> bool {
    let (Some(first), Some(second), Some(root)) = (bvh.frame(0), bvh.frame(1), bvh.joints.first())
    else {
        return false;
    };
    let root_still = root
        .channels
        .iter()
        .enumerate()
        .filter(|(_, c)| c.is_rotation())
        .all(|(k, _)| first.get(root.first_value + k) == Some(&0.0));
    let jump = bvh
        .joints
        .iter()
        .flat_map(|j| {
            j.channels
                .iter()
                .enumerate()
                .filter(|(_, c)| c.is_rotation())
                .map(move |(k, _)| j.first_value + k)
        })
        .any(|i| {
            let (Some(&a), Some(&b)) = (first.get(i), second.get(i)) else {
                return false;
            };
            let d = (f64::from(b) - f64::from(a)).rem_euclid(360.0);
            d.min(360.0 - d) > T_POSE_JUMP_DEG
        });
    root_still && jump
}

/// The Kamae axis, sign of a file axis under the up-axis turn.
fn turned_axis(up: UpAxis, axis: usize) -> (usize, f64) {
    match (up, axis) {
        (UpAxis::Y, a) => (a, 1.0),
        (UpAxis::Z, 0) => (0, 1.0),
        (UpAxis::Z, 1) => (2, -1.0),
        (UpAxis::Z, _) => (1, 1.0),
    }
}

/// A file-frame vector in Kamae's frame.
fn turned(up: UpAxis, v: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (k, &x) in v.iter().enumerate() {
        let (a, s) = turned_axis(up, k);
        out[a] = s * x;
    }
    out
}

fn translation_dof(axis: usize) -> Dof {
    match axis {
        0 => Dof::Tx,
        1 => Dof::Ty,
        _ => Dof::Tz,
    }
}

fn rotation_dof(c: Channel) -> Dof {
    match c.axis() {
        0 => Dof::Rx,
        1 => Dof::Ry,
        _ => Dof::Rz,
    }
}

/// The rotation channels of joint `j` as Kamae dofs (reversed) and their sources.
fn rotation_channels(bvh: &Bvh, j: usize) -> Vec<(Dof, Source)> {
    let Some(joint) = bvh.joints.get(j) else {
        return Vec::new();
    };
    joint
        .channels
        .iter()
        .enumerate()
        .rev()
        .filter(|(_, c)| c.is_rotation())
        .map(|(k, &c)| {
            (
                rotation_dof(c),
                Source {
                    index: joint.first_value + k,
                    minus: 0.0,
                    factor: std::f64::consts::PI / 180.0,
                },
            )
        })
        .collect()
}

/// The position channels of joint `j` as Kamae translation dofs and their sources (value minus
/// the offset, scaled and turned).
fn position_channels(bvh: &Bvh, j: usize, up: UpAxis, scale: f64) -> Vec<(Dof, Source)> {
    let Some(joint) = bvh.joints.get(j) else {
        return Vec::new();
    };
    joint
        .channels
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.is_rotation())
        .map(|(k, &c)| {
            let (axis, sign) = turned_axis(up, c.axis());
            (
                translation_dof(axis),
                Source {
                    index: joint.first_value + k,
                    minus: joint.offset[c.axis()],
                    factor: sign * scale,
                },
            )
        })
        .collect()
}

/// The skeleton under construction.
struct Building {
    bones: Vec<Bone>,
    sources: Vec<Source>,
    /// The bone `b_J` of each joint (none for the ROOT).
    joint_bone: Vec<Option<u16>>,
    /// The End Site bone of each joint.
    site_bone: Vec<Option<u16>>,
    /// Each bone's start joint and offset (file units), to find bones drawn twice.
    geometry: Vec<(Option<usize>, [f64; 3])>,
}

/// Converts `bvh` with `map` (already checked against it by [`choose_map`]) in `units` and
/// `up`, dropping frame 0 when `skip_first` says so. `path` names the file in errors.
pub fn convert(
    bvh: &Bvh,
    map: &JointMap,
    units: Units,
    up: UpAxis,
    skip_first: bool,
    path: &Path,
) -> Result<Converted, BvhError> {
    let err = |line, kind| BvhError::new(path, line, kind);
    let scale = units.metres_per_unit();
    let axis = match up {
        UpAxis::Y => [0.0; 3],
        UpAxis::Z => [-std::f32::consts::FRAC_PI_2, 0.0, 0.0],
    };
    let Some(root_joint) = bvh.joints.first() else {
        return Err(err(None, ErrorKind::Missing("ROOT")));
    };
    // The root: positions, then rotations reversed.
    let mut sources = Vec::new();
    let mut order = Vec::new();
    for (dof, s) in position_channels(bvh, 0, up, scale)
        .into_iter()
        .chain(rotation_channels(bvh, 0))
    {
        order.push(dof);
        sources.push(s);
    }
    let root_position = turned(up, root_joint.offset.map(|v| v * scale));
    let root = Root {
        order,
        axis: AxisOrder::XYZ,
        position: Vec3::from_array(root_position.map(|v| v as f32)),
        orientation: axis,
    };
    let n = bvh.joints.len();
    let mut b = Building {
        bones: Vec::new(),
        sources,
        joint_bone: vec![None; n],
        site_bone: vec![None; n],
        geometry: Vec::new(),
    };
    let children = bvh.children();
    for (j, joint) in bvh.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            let parent_bone = b.joint_bone.get(p).copied().flatten();
            let mut dofs = if parent_bone.is_some() {
                rotation_channels(bvh, p)
            } else {
                Vec::new()
            };
            dofs.extend(position_channels(bvh, j, up, scale));
            let index = b.push_bone(
                &joint.name,
                parent_bone,
                joint.offset,
                dofs,
                (up, scale, axis),
                (Some(p), joint.line),
                path,
            )?;
            b.joint_bone[j] = Some(index);
        }
        if let Some(site) = joint.end_site {
            let parent_bone = b.joint_bone[j];
            let dofs = if parent_bone.is_some() {
                rotation_channels(bvh, j)
            } else {
                Vec::new()
            };
            let index = b.push_bone(
                &format!("{} End Site", joint.name),
                parent_bone,
                site,
                dofs,
                (up, scale, axis),
                (Some(j), joint.line),
                path,
            )?;
            b.site_bone[j] = Some(index);
        }
    }
    let joint = |name: &str| bvh.joint_index(name);
    let site_of = |name: &str| match bvh.site(name) {
        Some((0, false)) => Ok(JointSite::Root),
        Some((j, site)) => if site { &b.site_bone } else { &b.joint_bone }
            .get(j)
            .copied()
            .flatten()
            .map(JointSite::BoneEnd)
            .ok_or(ErrorKind::Missing("a bone for a mapped joint")),
        None => Err(ErrorKind::UnknownMappedJoint {
            map: map.name.clone(),
            site: "a site",
            joint: name.to_owned(),
        }),
    };
    let mut major = [JointSite::Root; JOINT_COUNT];
    for (slot, name) in major.iter_mut().zip(&map.sites) {
        *slot = site_of(name).map_err(|k| err(None, k))?;
    }
    let hip_bone = |name: &str| match site_of(name) {
        Ok(JointSite::BoneEnd(i)) => Some(i),
        _ => None,
    };
    let hips = match (hip_bone(&map.hips[0]), hip_bone(&map.hips[1])) {
        (Some(l), Some(r)) => Some([l, r]),
        _ => None,
    };
    let head_joint = map.head.as_deref().and_then(joint);
    let head = head_joint.and_then(|h| {
        b.site_bone[h].or_else(|| {
            children
                .get(h)
                .and_then(|c| c.first())
                .and_then(|&c| b.joint_bone[c])
        })
    });
    b.draw_limbs(bvh, map, &children, head, head_joint);
    let skeleton = Skeleton {
        name: String::new(),
        root,
        bones: b.bones,
        major,
        hips,
        head,
    };
    skeleton
        .validate()
        .map_err(|e| err(None, ErrorKind::InvalidSkeleton(e)))?;
    // The motion.
    let first = usize::from(skip_first && bvh.frame_count() > 0);
    let kept = bvh.frame_count() - first;
    if kept == 0 {
        return Err(err(Some(bvh.first_frame_line), ErrorKind::NoFrames));
    }
    let mut values = Vec::with_capacity(kept * b.sources.len());
    for f in first..bvh.frame_count() {
        let frame = bvh.frame(f).unwrap_or_default();
        values.extend(b.sources.iter().map(|s| {
            let v = frame.get(s.index).copied().map_or(0.0, f64::from);
            ((v - s.minus) * s.factor) as f32
        }));
    }
    let numbers: Vec<u32> = (first..bvh.frame_count())
        .map(|f| u32::try_from(f + 1).unwrap_or(u32::MAX))
        .collect();
    let channel_count = b.sources.len();
    let Some(motion) = Motion::new(channel_count, numbers, values) else {
        return Err(err(None, ErrorKind::Missing("a consistent motion")));
    };
    Ok(Converted {
        skeleton,
        motion,
        frames_in_file: bvh.frame_count(),
        frame_time: bvh.frame_time,
        units,
        up,
        skipped_first_frame: first == 1,
        map_name: map.name.clone(),
    })
}

impl Building {
    /// Adds the bone from joint `start` along `offset` (file units) with `dofs`.
    #[allow(clippy::too_many_arguments)]
    fn push_bone(
        &mut self,
        name: &str,
        parent: Option<u16>,
        offset: [f64; 3],
        dofs: Vec<(Dof, Source)>,
        (up, scale, axis): (UpAxis, f64, [f32; 3]),
        (start, line): (Option<usize>, usize),
        path: &Path,
    ) -> Result<u16, BvhError> {
        let index = u16::try_from(self.bones.len())
            .ok()
            .filter(|&i| i < u16::MAX)
            .ok_or_else(|| {
                BvhError::new(
                    path,
                    Some(line),
                    ErrorKind::TooLarge {
                        what: "the skeleton's bones",
                        count: self.bones.len() + 1,
                        max: usize::from(u16::MAX),
                    },
                )
            })?;
        let v = turned(up, offset);
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let metres = norm * scale;
        if metres > MAX_BONE_METRES {
            return Err(BvhError::new(
                path,
                Some(line),
                ErrorKind::BoneTooLong {
                    joint: name.to_owned(),
                    metres,
                    max: MAX_BONE_METRES,
                },
            ));
        }
        let direction = if norm > 0.0 {
            Vec3::from_array(v.map(|x| (x / norm) as f32))
        } else {
            Vec3::Y
        };
        let (dofs, sources): (Vec<Dof>, Vec<Source>) = dofs.into_iter().unzip();
        self.sources.extend(sources);
        self.bones.push(Bone {
            name: name.to_owned(),
            parent,
            direction,
            length: metres as f32,
            axis,
            axis_order: AxisOrder::XYZ,
            dofs,
            side: Side::Centre,
            radius: 0.0,
            limits: Vec::new(),
        });
        self.geometry.push((start, offset));
        Ok(index)
    }

    /// Draws bone `bone` with `radius` on `side`, unless it is drawn already, has zero length
    /// or lies on a bone drawn already.
    fn draw(&mut self, bone: Option<u16>, radius: f32, side: Side) {
        let Some(i) = bone.map(usize::from) else {
            return;
        };
        let Some(b) = self.bones.get(i) else {
            return;
        };
        if b.radius > 0.0 || b.length <= 0.0 {
            return;
        }
        let here = self.geometry.get(i).copied();
        let twin = self.geometry.iter().enumerate().any(|(k, g)| {
            k != i && Some(*g) == here && self.bones.get(k).is_some_and(|o| o.radius > 0.0)
        });
        if twin {
            return;
        }
        if let Some(b) = self.bones.get_mut(i) {
            b.radius = radius;
            b.side = side;
        }
    }

    /// The bones on the tree path between joints `from` and `to`: those from `from` up to
    /// their common ancestor (nearest first), and those from there down to `to` (in order).
    fn path(&self, bvh: &Bvh, from: usize, to: usize) -> (Vec<Option<u16>>, Vec<Option<u16>>) {
        let ancestors = |mut j: usize| {
            let mut out = vec![j];
            while let Some(p) = bvh.joints.get(j).and_then(|x| x.parent) {
                out.push(p);
                j = p;
            }
            out
        };
        let up_from = ancestors(from);
        let up_to = ancestors(to);
        let bone = |j: usize| self.joint_bone.get(j).copied().flatten();
        let up = up_from
            .iter()
            .take_while(|j| !up_to.contains(j))
            .map(|&j| bone(j))
            .collect();
        let mut down: Vec<Option<u16>> = up_to
            .iter()
            .take_while(|j| !up_from.contains(j))
            .map(|&j| bone(j))
            .collect();
        down.reverse();
        (up, down)
    }

    /// Sides and radii from the map's limbs (see the module docs).
    fn draw_limbs(
        &mut self,
        bvh: &Bvh,
        map: &JointMap,
        children: &[Vec<usize>],
        head: Option<u16>,
        head_joint: Option<usize>,
    ) {
        let at = |j: Joint| bvh.site(&map.sites[j.index()]).map(|(j, _)| j);
        let site_bones = self.site_bone.clone();
        let site_bone = |j: Joint| {
            bvh.site(&map.sites[j.index()])
                .filter(|(_, site)| *site)
                .and_then(|(j, _)| site_bones.get(j).copied().flatten())
        };
        let (Some(pelvis), Some(neck)) = (at(Joint::Pelvis), at(Joint::Neck)) else {
            return;
        };
        let (up, down) = self.path(bvh, pelvis, neck);
        for bone in up.into_iter().chain(down) {
            self.draw(bone, 0.07, Side::Centre);
        }
        if let Some(h) = head_joint {
            let (up, down) = self.path(bvh, neck, h);
            for bone in up.into_iter().chain(down) {
                self.draw(bone, 0.04, Side::Centre);
            }
            self.draw(head, 0.09, Side::Centre);
        }
        let limbs = [
            (Side::Left, Joint::LeftElbow, Joint::LeftWrist, neck, false),
            (
                Side::Right,
                Joint::RightElbow,
                Joint::RightWrist,
                neck,
                false,
            ),
            (Side::Left, Joint::LeftKnee, Joint::LeftAnkle, pelvis, true),
            (
                Side::Right,
                Joint::RightKnee,
                Joint::RightAnkle,
                pelvis,
                true,
            ),
        ];
        for (side, middle, end, base, leg) in limbs {
            let (Some(m), Some(e)) = (at(middle), at(end)) else {
                continue;
            };
            // Up from the neck or pelvis to where the limb branches off: torso.
            let (torso, upper) = self.path(bvh, base, m);
            for bone in torso {
                self.draw(bone, 0.07, Side::Centre);
            }
            let last = upper.len().saturating_sub(1);
            for (k, bone) in upper.into_iter().enumerate() {
                self.draw(bone, if k == last { 0.05 } else { 0.04 }, side);
            }
            // A site at an End Site: its bone ends the limb's segment.
            let (mid_site, end_site) = (site_bone(middle), site_bone(end));
            self.draw(mid_site, 0.05, side);
            let (back, lower) = self.path(bvh, m, e);
            for bone in back.into_iter().chain(lower).chain([end_site]) {
                self.draw(bone, 0.04, side);
            }
            if leg {
                // The foot: down from the ankle while the chain does not branch.
                let mut j = e;
                for _ in 0..bvh.joints.len() {
                    let kids = children.get(j).map_or(&[][..], Vec::as_slice);
                    let site = self.site_bone.get(j).copied().flatten();
                    match (kids, site) {
                        ([only], None) => {
                            self.draw(self.joint_bone.get(*only).copied().flatten(), 0.025, side);
                            j = *only;
                        }
                        ([], Some(s)) => {
                            self.draw(Some(s), 0.025, side);
                            break;
                        }
                        _ => break,
                    }
                }
            }
        }
    }
}

/// Reads, maps and converts one BVH text: the map (given or built-in), the units and up axis
/// (given or detected) and the leading T-pose (by `options.skip_first_frame`).
pub fn import(text: &str, path: &Path, options: &ImportOptions) -> Result<Converted, BvhError> {
    let bvh = super::parse_bvh(text, path)?;
    let map =
        choose_map(&bvh, options.joint_map.as_ref()).map_err(|k| BvhError::new(path, None, k))?;
    let (up, units) = detect_units(&bvh, &map, options.up);
    let units = match options.units {
        Some(u) => u,
        None => {
            units.map_err(|height| BvhError::new(path, None, ErrorKind::UnknownUnits { height }))?
        }
    };
    let skip = match options.skip_first_frame {
        SkipFirstFrame::Yes => true,
        SkipFirstFrame::No => false,
        SkipFirstFrame::Auto => leading_t_pose(&bvh),
    };
    convert(&bvh, &map, units, up, skip, path)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::super::parse_bvh;
    use super::*;

    /// A small figure in a made-up naming, with a joint map for it: mixed channel orders, a
    /// three-channel ROOT position in a non-standard order, position channels on `chest`,
    /// a two-channel joint, siblings, End Sites and a leaf joint without one (`tail`).
    pub(crate) const FIXTURE: &str = "HIERARCHY
ROOT pelvis
{
  OFFSET 1 2 3
  CHANNELS 6 Zrotation Xposition Xrotation Yposition Yrotation Zposition
  JOINT chest
  {
    OFFSET 0 20 1
    CHANNELS 6 Xrotation Zrotation Yrotation Yposition Xposition Zposition
    JOINT neck
    {
      OFFSET 0 25 -2
      CHANNELS 3 Yrotation Xrotation Zrotation
      JOINT head
      {
        OFFSET 0 10 0
        CHANNELS 3 Zrotation Yrotation Xrotation
        End Site
        {
          OFFSET 0 15 1
        }
      }
    }
    JOINT l_arm
    {
      OFFSET 15 20 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT l_elbow
      {
        OFFSET 28 0 -1
        CHANNELS 2 Yrotation Xrotation
        JOINT l_wrist
        {
          OFFSET 25 0 0
          CHANNELS 3 Xrotation Yrotation Zrotation
          End Site
          {
            OFFSET 8 0 0
          }
        }
      }
    }
    JOINT r_arm
    {
      OFFSET -15 20 0
      CHANNELS 3 Yrotation Zrotation Xrotation
      JOINT r_elbow
      {
        OFFSET -28 0 -1
        CHANNELS 1 Zrotation
        JOINT r_wrist
        {
          OFFSET -25 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
        }
      }
    }
  }
  JOINT l_hip
  {
    OFFSET 9 -4 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT l_knee
    {
      OFFSET 0 -42 1
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT l_ankle
      {
        OFFSET 0 -40 -2
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -5 12
        }
      }
    }
  }
  JOINT r_hip
  {
    OFFSET -9 -4 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT r_knee
    {
      OFFSET 0 -42 1
      CHANNELS 3 Xrotation Zrotation Yrotation
      JOINT r_ankle
      {
        OFFSET 0 -40 -2
        CHANNELS 3 Yrotation Zrotation Xrotation
        End Site
        {
          OFFSET 0 -5 12
        }
      }
    }
  }
  JOINT tail
  {
    OFFSET 0 -3 -10
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 0
Frame Time: 0.04
";

    pub(crate) fn fixture_map() -> JointMap {
        JointMap {
            name: "fixture".into(),
            sites: [
                "pelvis", "neck", "r_elbow", "r_wrist", "l_elbow", "l_wrist", "r_knee", "r_ankle",
                "l_knee", "l_ankle",
            ]
            .map(String::from),
            hips: ["l_hip".into(), "r_hip".into()],
            head: Some("head".into()),
        }
    }

    /// The fixture with `frames` lines of values.
    fn with_frames(text: &str, frames: &[Vec<f32>]) -> String {
        let mut out = text.replace("Frames: 0", &format!("Frames: {}", frames.len()));
        for f in frames {
            let line: Vec<String> = f.iter().map(|v| format!("{v}")).collect();
            out.push_str(&line.join(" "));
            out.push('\n');
        }
        out
    }

    type M3 = [[f64; 3]; 3];

    fn mul(a: &M3, b: &M3) -> M3 {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
    }

    fn apply(a: &M3, v: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
    }

    fn rot(axis: usize, degrees: f64) -> M3 {
        let (s, c) = degrees.to_radians().sin_cos();
        match axis {
            0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
            1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
            _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    /// Plain BVH forward kinematics, written from the format's definition: every joint's world
    /// position and every End Site's, file units, file frame.
    fn bvh_fk(bvh: &Bvh, frame: &[f32]) -> (Vec<[f64; 3]>, Vec<Option<[f64; 3]>>) {
        let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut world: Vec<M3> = Vec::new();
        let mut pos: Vec<[f64; 3]> = Vec::new();
        let mut sites = Vec::new();
        for j in &bvh.joints {
            let mut local = j.offset;
            let mut r = identity;
            for (k, c) in j.channels.iter().enumerate() {
                let v = f64::from(frame[j.first_value + k]);
                if c.is_rotation() {
                    r = mul(&r, &rot(c.axis(), v));
                } else {
                    local[c.axis()] = v;
                }
            }
            let (w, p) = match j.parent {
                None => (r, local),
                Some(p) => {
                    let d = apply(&world[p], local);
                    (
                        mul(&world[p], &r),
                        std::array::from_fn(|k| pos[p][k] + d[k]),
                    )
                }
            };
            sites.push(j.end_site.map(|e| {
                let d = apply(&w, e);
                std::array::from_fn(|k| p[k] + d[k])
            }));
            world.push(w);
            pos.push(p);
        }
        (pos, sites)
    }

    /// A deterministic pseudo-random value in `[-range, range]`.
    fn random(seed: &mut u64, range: f64) -> f32 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (((*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * range) as f32
    }

    fn check_fk_agrees(up: UpAxis, units: Units, text: &str) {
        let path = Path::new("fixture.bvh");
        let bvh0 = parse_bvh(text, path).unwrap();
        let mut seed = 13;
        let frames: Vec<Vec<f32>> = (0..50)
            .map(|_| {
                bvh0.joints
                    .iter()
                    .flat_map(|j| j.channels.iter())
                    .map(|c| {
                        if c.is_rotation() {
                            random(&mut seed, 180.0)
                        } else {
                            random(&mut seed, 60.0)
                        }
                    })
                    .collect()
            })
            .collect();
        let bvh = parse_bvh(&with_frames(text, &frames), path).unwrap();
        let map = fixture_map();
        let c = convert(&bvh, &map, units, up, false, path).unwrap();
        let s = &c.skeleton;
        assert_eq!(c.motion.len(), 50);
        let scale = units.metres_per_unit();
        let mut worst = 0.0f64;
        for (f, frame) in frames.iter().enumerate() {
            let (pos, sites) = bvh_fk(&bvh, frame);
            let posed = s.pose(c.motion.frame(f).unwrap());
            let kamae = |p: [f64; 3]| Vec3::from_array(turned(up, p).map(|v| (v * scale) as f32));
            let mut compare = |a: Vec3, b: [f64; 3]| {
                worst = worst.max(f64::from((a - kamae(b)).length()));
            };
            compare(posed.root, pos[0]);
            for (j, joint) in bvh.joints.iter().enumerate() {
                let name = &joint.name;
                if j > 0 {
                    let b = s.bones.iter().position(|b| &b.name == name).unwrap();
                    compare(posed.bone_end[b], pos[j]);
                }
                if let Some(site) = sites[j] {
                    let label = format!("{name} End Site");
                    let b = s.bones.iter().position(|b| b.name == label).unwrap();
                    compare(posed.bone_end[b], site);
                }
            }
            // The ten joints are the mapped joints' positions.
            let joints = s.major_joints(&posed);
            for (k, name) in map.sites.iter().enumerate() {
                compare(joints[k], pos[bvh.joint_index(name).unwrap()]);
            }
        }
        assert!(worst < 1e-4, "{up:?} {units:?}: worst {worst} m");
    }

    #[test]
    fn kamae_forward_kinematics_reproduce_the_bvh_exactly() {
        check_fk_agrees(UpAxis::Y, Units::Centimetres, FIXTURE);
        check_fk_agrees(UpAxis::Y, Units::Inches, FIXTURE);
        check_fk_agrees(UpAxis::Z, Units::Centimetres, FIXTURE);
        check_fk_agrees(
            UpAxis::Z,
            Units::Inches,
            &FIXTURE.replace("OFFSET 1 2 3", "OFFSET 0 0 0"),
        );
    }

    #[test]
    fn the_fixture_maps_to_bones_sites_sides_and_radii() {
        let path = Path::new("fixture.bvh");
        let bvh = parse_bvh(&with_frames(FIXTURE, &[vec![0.0; 54]]), path).unwrap();
        assert_eq!(bvh.channel_count, 54);
        let c = convert(
            &bvh,
            &fixture_map(),
            Units::Centimetres,
            UpAxis::Y,
            false,
            path,
        )
        .unwrap();
        let s = &c.skeleton;
        let bone = |name: &str| s.bones.iter().find(|b| b.name == name).unwrap();
        let index = |name: &str| s.bones.iter().position(|b| b.name == name).unwrap() as u16;
        // Every non-root joint and End Site is a bone; `tail` too (it has a parent), but no
        // End Site bone for it.
        assert_eq!(s.bones.len(), 16 + 4);
        // The root: positions then rotations reversed.
        // (Zrotation Xrotation Yrotation among them: Y is applied first.)
        assert_eq!(
            s.root.order,
            [Dof::Tx, Dof::Ty, Dof::Tz, Dof::Ry, Dof::Rx, Dof::Rz]
        );
        // chest hangs from the root: no rotations, its own positions.
        assert_eq!(bone("chest").dofs, [Dof::Ty, Dof::Tx, Dof::Tz]);
        // neck carries chest's rotations, reversed: X Z Y listed -> Y Z X applied first first.
        assert_eq!(bone("neck").dofs, [Dof::Ry, Dof::Rz, Dof::Rx]);
        assert_eq!(bone("l_arm").dofs, bone("neck").dofs);
        // r_wrist carries r_elbow's one channel.
        assert_eq!(bone("r_wrist").dofs, [Dof::Rz]);
        assert_eq!(bone("l_wrist End Site").dofs, [Dof::Rz, Dof::Ry, Dof::Rx]);
        assert!((bone("l_knee").length - 0.42012).abs() < 1e-4);
        assert_eq!(s.major[Joint::Pelvis.index()], JointSite::Root);
        assert_eq!(
            s.major[Joint::LeftKnee.index()],
            JointSite::BoneEnd(index("l_knee"))
        );
        assert_eq!(s.hips, Some([index("l_hip"), index("r_hip")]));
        assert_eq!(s.head, Some(index("head End Site")));
        // Limbs: spine, head, arms, legs and feet drawn; tail not.
        for (name, radius, side) in [
            ("chest", 0.07, Side::Centre),
            ("neck", 0.07, Side::Centre),
            ("head", 0.04, Side::Centre),
            ("head End Site", 0.09, Side::Centre),
            ("l_arm", 0.04, Side::Left),
            ("l_elbow", 0.05, Side::Left),
            ("l_wrist", 0.04, Side::Left),
            ("r_elbow", 0.05, Side::Right),
            ("l_hip", 0.04, Side::Left),
            ("l_knee", 0.05, Side::Left),
            ("l_ankle", 0.04, Side::Left),
            ("l_ankle End Site", 0.025, Side::Left),
            ("r_ankle End Site", 0.025, Side::Right),
            ("tail", 0.0, Side::Centre),
            ("l_wrist End Site", 0.0, Side::Centre),
        ] {
            let b = bone(name);
            assert_eq!((b.radius, b.side), (radius, side), "{name}");
        }
        // Left is +x: the figure faces +z.
        let posed = s.pose(c.motion.frame(0).unwrap());
        assert!(s.facing_yaw(&posed).abs() < 1e-6);
    }

    #[test]
    fn units_and_up_axis_are_detected_from_the_rest_pose() {
        let path = Path::new("fixture.bvh");
        let bvh = parse_bvh(FIXTURE, path).unwrap();
        let map = fixture_map();
        // Rest height: from the head's End Site (2 + 20 + 25 + 10 + 15 = 72) to the feet' (2 - 4
        // - 42 - 40 - 5 = -89): 161 units, i.e. 1.61 m in centimetres.
        let (up, units) = detect_units(&bvh, &map, None);
        assert_eq!((up, units.unwrap()), (UpAxis::Y, Units::Centimetres));
        let scaled = |factor: f64| {
            let mut b = bvh.clone();
            for j in &mut b.joints {
                j.offset = j.offset.map(|v| v * factor);
                j.end_site = j.end_site.map(|e| e.map(|v| v * factor));
            }
            b
        };
        assert_eq!(
            detect_units(&scaled(0.01), &map, None).1.unwrap(),
            Units::Metres
        );
        assert_eq!(
            detect_units(&scaled(1.0 / 2.54), &map, None).1.unwrap(),
            Units::Inches
        );
        assert_eq!(
            detect_units(&scaled(0.45 / 2.54), &map, None).1.unwrap(),
            Units::Cmu
        );
        let height = detect_units(&scaled(100.0), &map, None).1.unwrap_err();
        assert!((height - 16_100.0).abs() < 1e-6, "{height}");
        // Turned to z up: (x, y, z) -> (x, -z, y) in the file.
        let mut z = bvh.clone();
        for j in &mut z.joints {
            j.offset = [j.offset[0], -j.offset[2], j.offset[1]];
            j.end_site = j.end_site.map(|e| [e[0], -e[2], e[1]]);
        }
        let (up, units) = detect_units(&z, &map, None);
        assert_eq!((up, units.unwrap()), (UpAxis::Z, Units::Centimetres));
        assert_eq!(detect_units(&z, &map, Some(UpAxis::Y)).0, UpAxis::Y);
    }

    #[test]
    fn a_leading_t_pose_is_found_by_its_still_root_and_a_jump() {
        let path = Path::new("fixture.bvh");
        let zero = vec![0.0f32; 54];
        let mut moved = zero.clone();
        moved[20] = 25.0; // a rotation channel (l_arm's)
        let t_pose =
            parse_bvh(&with_frames(FIXTURE, &[zero.clone(), moved.clone()]), path).unwrap();
        assert!(leading_t_pose(&t_pose));
        let mut small = zero.clone();
        small[20] = 15.0;
        let smooth = parse_bvh(&with_frames(FIXTURE, &[zero.clone(), small]), path).unwrap();
        assert!(!leading_t_pose(&smooth));
        // A turn of 350 degrees is a 10-degree jump.
        let mut wrapped = zero.clone();
        wrapped[20] = 350.0;
        let wrapped = parse_bvh(&with_frames(FIXTURE, &[zero.clone(), wrapped]), path).unwrap();
        assert!(!leading_t_pose(&wrapped));
        // The root turned in frame 0: not a T-pose.
        let mut turned_root = zero.clone();
        turned_root[0] = 1.0;
        let turned_root = parse_bvh(&with_frames(FIXTURE, &[turned_root, moved]), path).unwrap();
        assert!(!leading_t_pose(&turned_root));
        // Importing drops it and numbers frames as the file does.
        let options = ImportOptions {
            joint_map: Some(fixture_map()),
            ..ImportOptions::default()
        };
        let mut second = zero.clone();
        second[20] = 30.0;
        let text = with_frames(FIXTURE, &[zero.clone(), second, zero.clone()]);
        let c = import(&text, path, &options).unwrap();
        assert!(c.skipped_first_frame);
        assert_eq!(c.motion.frame_numbers(), [2, 3]);
        assert_eq!(c.frames_in_file, 3);
        let no = ImportOptions {
            skip_first_frame: SkipFirstFrame::No,
            ..options.clone()
        };
        assert_eq!(import(&text, path, &no).unwrap().motion.len(), 3);
        let one = with_frames(FIXTURE, &[zero]);
        let yes = ImportOptions {
            skip_first_frame: SkipFirstFrame::Yes,
            ..options
        };
        let e = import(&one, path, &yes).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NoFrames), "{e}");
    }
}
