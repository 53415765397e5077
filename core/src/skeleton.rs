//! Skeletons and forward kinematics by the Acclaim (ASF/AMC) convention.
//!
//! A [`Skeleton`] is a tree of [`Bone`]s under a root. A pose is a flat list of *channel values*:
//! the root's channels in its `order`, then each bone's degrees of freedom in bone order.
//! Rotations are in radians and translations in metres (the parser converts file units).
//!
//! # Convention
//! Rotations are about fixed axes and the first one listed is applied first: `axis 10 20 30 XYZ`
//! means `C = Rz(30) · Ry(20) · Rx(10)`, and `dof rx ry rz` with values `a b c` gives
//! `M = Rz(c) · Ry(b) · Rx(a)`. A bone's global rotation is `parent_global · C · M · C⁻¹` and its
//! end is its start plus `global · direction · length`, with `direction` given in the rest pose's
//! world frame. The root's global rotation is `C_root · M_root · C_root⁻¹` and its position is
//! its rest `position` plus its translation channels.
//!
//! A bone's own translation channels (`Tx`, `Ty`, `Tz`; CMU bones have none, BVH joints with
//! position channels do) move its end by `global · t`, with `t` the vector of those values in
//! the bone's rotated frame: the end is `start + global · (direction · length + t)`, and the
//! bones below it move with it. A length channel (`l`) adds to `length` first.

use crate::joints::{JOINT_COUNT, Joint, Side};
use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// One degree of freedom (one channel).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Dof {
    /// Rotation about x, radians.
    Rx,
    /// Rotation about y, radians.
    Ry,
    /// Rotation about z, radians.
    Rz,
    /// Translation along x, metres.
    Tx,
    /// Translation along y, metres.
    Ty,
    /// Translation along z, metres.
    Tz,
    /// Change of bone length (Acclaim `l`), metres; unused by CMU data.
    Length,
}

impl Dof {
    /// True for the rotational channels.
    pub fn is_rotation(self) -> bool {
        matches!(self, Dof::Rx | Dof::Ry | Dof::Rz)
    }

    /// The axis of a rotational channel; `None` for translations and length.
    pub fn rotation_axis(self) -> Option<Axis> {
        match self {
            Dof::Rx => Some(Axis::X),
            Dof::Ry => Some(Axis::Y),
            Dof::Rz => Some(Axis::Z),
            _ => None,
        }
    }
}

/// The order of three fixed-axis rotations, e.g. `XYZ` (X applied first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct AxisOrder(pub [Axis; 3]);

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl AxisOrder {
    /// `XYZ`, the usual order.
    pub const XYZ: AxisOrder = AxisOrder([Axis::X, Axis::Y, Axis::Z]);

    /// The rotation of angles `radians[k]` about axis `self.0[k]`, the first applied first.
    pub fn rotation(self, radians: [f32; 3]) -> Mat3 {
        let mut m = Mat3::IDENTITY;
        for (axis, angle) in self.0.into_iter().zip(radians) {
            m = axis.rotation(angle) * m;
        }
        m
    }
}

impl Axis {
    /// The unit vector along this axis.
    pub fn unit(self) -> Vec3 {
        match self {
            Axis::X => Vec3::X,
            Axis::Y => Vec3::Y,
            Axis::Z => Vec3::Z,
        }
    }

    /// Rotation by `radians` about this axis.
    pub fn rotation(self, radians: f32) -> Mat3 {
        match self {
            Axis::X => Mat3::from_rotation_x(radians),
            Axis::Y => Mat3::from_rotation_y(radians),
            Axis::Z => Mat3::from_rotation_z(radians),
        }
    }
}

/// The root of a skeleton.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Root {
    /// The root's channels, in the order of the AMC values.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub order: Vec<Dof>,
    /// Order of the `orientation` angles.
    pub axis: AxisOrder,
    /// Rest position, metres.
    pub position: Vec3,
    /// Rest orientation angles, radians.
    pub orientation: [f32; 3],
}

/// One bone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bone {
    /// Name from the ASF file ("lhumerus").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub name: String,
    /// Parent bone index, or `None` when attached to the root.
    pub parent: Option<u16>,
    /// Unit direction in the rest pose's world frame.
    pub direction: Vec3,
    /// Length, metres.
    pub length: f32,
    /// The bone's local axes as angles, radians, in `axis_order`.
    pub axis: [f32; 3],
    /// Order of the `axis` angles.
    pub axis_order: AxisOrder,
    /// Degrees of freedom, in the order of the AMC values.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub dofs: Vec<Dof>,
    /// Which side of the figure the bone is on (for colouring).
    pub side: Side,
    /// Drawing radius, metres: the limb's thickness in thumbnails; 0 hides the bone.
    pub radius: f32,
    /// The ASF `limits`, one `[lower, upper]` per degree of freedom in `dofs` order (radians,
    /// metres); empty when the file gives none. Kept for the joint ranges
    /// ([`crate::ranges`]), which widen a hinge's captured range by them, and for reports.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub limits: Vec<[f32; 2]>,
}

impl Bone {
    /// The bone's rotation in its parent's frame, `C · M · C⁻¹`, from its own channel values
    /// (in `dofs` order; translation and length values are skipped).
    pub fn local_rotation(&self, values: &[f32]) -> Mat3 {
        self.local_rotation_in(self.axis_order.rotation(self.axis), values)
    }

    /// [`local_rotation`](Self::local_rotation) with the bone's axis frame `C`
    /// (`axis_order.rotation(axis)`) already computed, for callers that pose one bone many
    /// times.
    pub(crate) fn local_rotation_in(&self, c: Mat3, values: &[f32]) -> Mat3 {
        let mut axes = [Axis::X; 3];
        let mut angles = [0.0f32; 3];
        let mut count = 0;
        for (&dof, &v) in self.dofs.iter().zip(values) {
            if dof.is_rotation() && count < 3 {
                axes[count] = axis_of(dof);
                angles[count] = v;
                count += 1;
            }
        }
        c * fixed_axis_rotation(&axes[..count], &angles[..count]) * c.transpose()
    }

    /// How many of the bone's channels are rotations (at most three count).
    pub fn rotation_count(&self) -> usize {
        self.dofs.iter().filter(|d| d.is_rotation()).count().min(3)
    }
}

/// Where one of the ten major joints sits on a skeleton.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum JointSite {
    /// The root position.
    Root,
    /// The end of bone `n`.
    BoneEnd(u16),
}

/// A skeleton: bones in an order where parents come before children.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// Name ("01" for CMU subject 01).
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub name: String,
    /// The root.
    pub root: Root,
    /// The bones, parents first.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub bones: Vec<Bone>,
    /// Where each major joint is, by joint index.
    pub major: [JointSite; JOINT_COUNT],
    /// The left and right hip bones (whose ends are the hip joints), used to find which way the
    /// figure faces; `None` to leave poses unturned.
    pub hips: Option<[u16; 2]>,
    /// The head bone, drawn as a ball around its middle.
    pub head: Option<u16>,
}

/// Errors in the shape of a skeleton.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SkeletonError {
    /// A bone's parent comes after it or does not exist.
    #[error("bone {bone} ({name}) has parent {parent}, which does not come before it")]
    BadParent {
        /// Bone index.
        bone: usize,
        /// Bone name.
        name: String,
        /// Parent index.
        parent: u16,
    },
    /// A joint site or hip refers to a missing bone.
    #[error("{what} refers to bone {bone}, but the skeleton has {count} bones")]
    MissingBone {
        /// What refers to it.
        what: String,
        /// The bone index.
        bone: u16,
        /// Number of bones.
        count: usize,
    },
    /// A number is not finite.
    #[error("{what} is not a finite number")]
    NotFinite {
        /// Which value.
        what: String,
    },
    /// Too many bones for 16-bit indices.
    #[error("{0} bones is more than a skeleton may have")]
    TooManyBones(usize),
}

/// World positions of one posed skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct PosedSkeleton {
    /// Root position.
    pub root: Vec3,
    /// Start of each bone.
    pub bone_start: Vec<Vec3>,
    /// End of each bone.
    pub bone_end: Vec<Vec3>,
}

impl Skeleton {
    /// Number of channel values one pose of this skeleton has.
    pub fn channel_count(&self) -> usize {
        self.root.order.len() + self.bones.iter().map(|b| b.dofs.len()).sum::<usize>()
    }

    /// The channels in pose order: the root's, then every bone's.
    pub fn channels(&self) -> impl Iterator<Item = Dof> + '_ {
        self.root
            .order
            .iter()
            .copied()
            .chain(self.bones.iter().flat_map(|b| b.dofs.iter().copied()))
    }

    /// Where each bone's channel values start in a pose's channel list (the root's channels
    /// come first), by bone index.
    pub fn bone_channel_starts(&self) -> Vec<usize> {
        let mut start = self.root.order.len();
        self.bones
            .iter()
            .map(|b| {
                let here = start;
                start += b.dofs.len();
                here
            })
            .collect()
    }

    /// The bones on the path from the root to major joint `joint`'s site, as a flag per bone
    /// index (none for a joint at the root, or for an index out of range).
    pub fn joint_path(&self, joint: usize) -> Vec<bool> {
        let count = self.bones.len();
        let mut on = vec![false; count];
        let mut next = match self.major.get(joint) {
            Some(JointSite::BoneEnd(b)) => Some(usize::from(*b)),
            _ => None,
        };
        while let Some(b) = next.filter(|&b| b < count && !on[b]) {
            on[b] = true;
            next = self.bones[b].parent.map(usize::from);
        }
        on
    }

    /// Checks that parents precede children, indices are in range and numbers are finite.
    pub fn validate(&self) -> Result<(), SkeletonError> {
        if self.bones.len() > u16::MAX as usize {
            return Err(SkeletonError::TooManyBones(self.bones.len()));
        }
        let finite = |v: &[f32], what: &dyn Fn() -> String| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(SkeletonError::NotFinite { what: what() })
            }
        };
        finite(&self.root.position.to_array(), &|| "root position".into())?;
        finite(&self.root.orientation, &|| "root orientation".into())?;
        for (i, bone) in self.bones.iter().enumerate() {
            if let Some(parent) = bone.parent
                && parent as usize >= i
            {
                return Err(SkeletonError::BadParent {
                    bone: i,
                    name: bone.name.clone(),
                    parent,
                });
            }
            finite(&bone.direction.to_array(), &|| {
                format!("direction of bone {}", bone.name)
            })?;
            finite(&[bone.length], &|| format!("length of bone {}", bone.name))?;
            finite(&bone.axis, &|| format!("axis of bone {}", bone.name))?;
            finite(&[bone.radius], &|| format!("radius of bone {}", bone.name))?;
            finite(bone.limits.as_flattened(), &|| {
                format!("limits of bone {}", bone.name)
            })?;
        }
        let count = self.bones.len();
        for (j, site) in self.major.iter().enumerate() {
            if let JointSite::BoneEnd(b) = *site
                && b as usize >= count
            {
                let what = format!("joint {}", Joint::ALL[j].name());
                return Err(SkeletonError::MissingBone {
                    what,
                    bone: b,
                    count,
                });
            }
        }
        if let Some(head) = self.head
            && head as usize >= count
        {
            return Err(SkeletonError::MissingBone {
                what: "head".into(),
                bone: head,
                count,
            });
        }
        if let Some(hips) = self.hips {
            for b in hips {
                if b as usize >= count {
                    return Err(SkeletonError::MissingBone {
                        what: "hips".into(),
                        bone: b,
                        count,
                    });
                }
            }
        }
        Ok(())
    }

    /// The root's global rotation `C_root · M_root · C_root⁻¹` and its position (rest position
    /// plus translation channels) for a pose's channel values; missing values count as 0.
    pub fn root_transform(&self, channels: &[f32]) -> (Mat3, Vec3) {
        let mut values = channels.iter().copied();
        let mut translation = Vec3::ZERO;
        let mut rotation = [0.0f32; 3];
        let mut rotation_axes = [Axis::X; 3];
        let mut rotation_count = 0;
        for &dof in &self.root.order {
            let v = values.next().unwrap_or(0.0);
            match dof {
                Dof::Tx => translation.x = v,
                Dof::Ty => translation.y = v,
                Dof::Tz => translation.z = v,
                Dof::Rx | Dof::Ry | Dof::Rz if rotation_count < 3 => {
                    rotation[rotation_count] = v;
                    rotation_axes[rotation_count] = axis_of(dof);
                    rotation_count += 1;
                }
                _ => {}
            }
        }
        let root_c = self.root.axis.rotation(self.root.orientation);
        let root_m = fixed_axis_rotation(
            &rotation_axes[..rotation_count],
            &rotation[..rotation_count],
        );
        (
            root_c * root_m * root_c.transpose(),
            self.root.position + translation,
        )
    }

    /// Forward kinematics of one pose. Missing trailing channel values count as 0.
    pub fn pose(&self, channels: &[f32]) -> PosedSkeleton {
        let (root_global, root) = self.root_transform(channels);
        let mut values = channels.iter().copied().skip(self.root.order.len());
        let mut next = move || values.next().unwrap_or(0.0);

        let n = self.bones.len();
        let mut global = Vec::with_capacity(n);
        let mut bone_start = Vec::with_capacity(n);
        let mut bone_end = Vec::with_capacity(n);
        for (i, bone) in self.bones.iter().enumerate() {
            let mut axes = [Axis::X; 3];
            let mut angles = [0.0f32; 3];
            let mut count = 0;
            let mut length = bone.length;
            let mut offset = Vec3::ZERO;
            for &dof in &bone.dofs {
                let v = next();
                match dof {
                    Dof::Rx | Dof::Ry | Dof::Rz if count < 3 => {
                        axes[count] = axis_of(dof);
                        angles[count] = v;
                        count += 1;
                    }
                    Dof::Length => length += v,
                    Dof::Tx => offset.x += v,
                    Dof::Ty => offset.y += v,
                    Dof::Tz => offset.z += v,
                    _ => {}
                }
            }
            let c = bone.axis_order.rotation(bone.axis);
            let m = fixed_axis_rotation(&axes[..count], &angles[..count]);
            let (parent_global, start) = match bone.parent {
                Some(p) if (p as usize) < i => (global[p as usize], bone_end[p as usize]),
                _ => (root_global, root),
            };
            let g: Mat3 = parent_global * c * m * c.transpose();
            let end = start + g * (bone.direction * length + offset);
            global.push(g);
            bone_start.push(start);
            bone_end.push(end);
        }
        PosedSkeleton {
            root,
            bone_start,
            bone_end,
        }
    }

    /// The ten major joints of a posed skeleton, by joint index.
    pub fn major_joints(&self, posed: &PosedSkeleton) -> [Vec3; JOINT_COUNT] {
        std::array::from_fn(|j| match self.major[j] {
            JointSite::Root => posed.root,
            JointSite::BoneEnd(b) => posed
                .bone_end
                .get(b as usize)
                .copied()
                .unwrap_or(posed.root),
        })
    }

    /// The turn about y (radians) that makes a posed figure face +z, from its hips; 0 without
    /// hips or when the hips are level with each other in plan view.
    pub fn facing_yaw(&self, posed: &PosedSkeleton) -> f32 {
        let Some([left, right]) = self.hips else {
            return 0.0;
        };
        let (Some(l), Some(r)) = (
            posed.bone_end.get(left as usize),
            posed.bone_end.get(right as usize),
        ) else {
            return 0.0;
        };
        // The figure faces `across × up`, where `across` points to its left.
        let across = *l - *r;
        let forward = across.cross(Vec3::Y);
        if forward.x.hypot(forward.z) < 1e-6 {
            return 0.0;
        }
        forward.x.atan2(forward.z)
    }
}

fn axis_of(dof: Dof) -> Axis {
    match dof {
        Dof::Ry => Axis::Y,
        Dof::Rz => Axis::Z,
        _ => Axis::X,
    }
}

/// Fixed-axis rotations applied in list order: `R_n · … · R_1`.
fn fixed_axis_rotation(axes: &[Axis], angles: &[f32]) -> Mat3 {
    let mut m = Mat3::IDENTITY;
    for (axis, &angle) in axes.iter().zip(angles) {
        m = axis.rotation(angle) * m;
    }
    m
}

/// Rotation about y by `-yaw`: applied to a posed figure with [`Skeleton::facing_yaw`] `yaw`,
/// it makes the figure face +z.
pub fn unturn(yaw: f32) -> Mat3 {
    Mat3::from_rotation_y(-yaw)
}

/// The ten major joints of a posed figure as the database stores them: relative to the pelvis
/// and turned by [`unturn`]`(yaw)` (with `yaw` its [`Skeleton::facing_yaw`]) to face +z.
pub fn normalised_joints(
    skeleton: &Skeleton,
    posed: &PosedSkeleton,
    yaw: f32,
) -> [Vec3; JOINT_COUNT] {
    let joints = skeleton.major_joints(posed);
    let pelvis = joints[Joint::Pelvis.index()];
    let turn = unturn(yaw);
    joints.map(|j| turn * (j - pelvis))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> Skeleton {
        // Root at the origin; an upper arm along +x (1 m) and a forearm along +x (1 m) that
        // can bend about z.
        let bone = |name: &str, parent, dofs: Vec<Dof>| Bone {
            name: name.into(),
            parent,
            direction: Vec3::X,
            length: 1.0,
            axis: [0.0; 3],
            axis_order: AxisOrder::XYZ,
            dofs,
            side: Side::Centre,
            radius: 0.05,
            limits: Vec::new(),
        };
        Skeleton {
            name: "arm".into(),
            root: Root {
                order: vec![Dof::Tx, Dof::Ty, Dof::Tz, Dof::Rx, Dof::Ry, Dof::Rz],
                axis: AxisOrder::XYZ,
                position: Vec3::ZERO,
                orientation: [0.0; 3],
            },
            bones: vec![
                bone("upper", None, vec![]),
                bone("fore", Some(0), vec![Dof::Rz]),
            ],
            major: [JointSite::Root; JOINT_COUNT],
            hips: None,
            head: None,
        }
    }

    #[test]
    fn elbow_at_ninety_degrees_puts_the_wrist_at_a_known_point() {
        let s = arm();
        let posed = s.pose(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2]);
        assert!(posed.bone_end[0].abs_diff_eq(Vec3::new(1.0, 0.0, 0.0), 1e-6));
        assert!(posed.bone_end[1].abs_diff_eq(Vec3::new(1.0, 1.0, 0.0), 1e-6));
    }

    #[test]
    fn root_translation_and_rotation_move_the_whole_figure() {
        let s = arm();
        // Translate by (0, 2, 0) and turn the root 90 degrees about y: +x goes to -z.
        let posed = s.pose(&[0.0, 2.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2, 0.0, 0.0]);
        assert!(posed.root.abs_diff_eq(Vec3::new(0.0, 2.0, 0.0), 1e-6));
        assert!(posed.bone_end[1].abs_diff_eq(Vec3::new(0.0, 2.0, -2.0), 1e-5));
    }

    #[test]
    fn a_bone_translation_moves_its_end_in_the_bone_frame_and_the_bones_below() {
        let mut s = arm();
        s.bones[0].dofs = vec![Dof::Rz, Dof::Tx, Dof::Ty, Dof::Tz];
        let half_pi = std::f32::consts::FRAC_PI_2;
        // The upper arm turned 90 degrees about z (+x goes to +y), translated by (0.5, 0, 0.25)
        // in its turned frame: its end is at R·(1 + 0.5, 0, 0.25) = (0, 1.5, 0.25).
        let posed = s.pose(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, half_pi, 0.5, 0.0, 0.25, 0.0]);
        assert!(posed.bone_end[0].abs_diff_eq(Vec3::new(0.0, 1.5, 0.25), 1e-6));
        // The forearm starts there and keeps the upper arm's turn.
        assert!(posed.bone_start[1].abs_diff_eq(posed.bone_end[0], 1e-6));
        assert!(posed.bone_end[1].abs_diff_eq(Vec3::new(0.0, 2.5, 0.25), 1e-6));
    }

    #[test]
    fn first_listed_rotation_is_applied_first() {
        // XYZ with x = 90 then z = 90: y -> z (by Rx) -> z (Rz keeps z).
        let m = AxisOrder::XYZ.rotation([90f32.to_radians(), 0.0, 90f32.to_radians()]);
        assert!((m * Vec3::Y).abs_diff_eq(Vec3::Z, 1e-6));
        // ZYX order of the same angles: y -> -x (by Rz) -> -x (Rx keeps x).
        let zyx = AxisOrder([Axis::Z, Axis::Y, Axis::X]);
        let m = zyx.rotation([90f32.to_radians(), 0.0, 90f32.to_radians()]);
        assert!((m * Vec3::Y).abs_diff_eq(-Vec3::X, 1e-6));
    }

    #[test]
    fn facing_yaw_turns_the_figure_to_face_plus_z() {
        let mut s = arm();
        s.bones[0].direction = Vec3::Z; // "left hip" end at +z
        s.bones.push(Bone {
            parent: None,
            direction: -Vec3::Z,
            ..s.bones[0].clone()
        });
        s.bones[1].parent = Some(0);
        s.hips = Some([0, 2]);
        let posed = s.pose(&[]);
        // Left is +z, so the figure faces -x; the yaw is -90 degrees and unturning gives +z.
        let yaw = s.facing_yaw(&posed);
        assert!((yaw + std::f32::consts::FRAC_PI_2).abs() < 1e-5, "{yaw}");
        let left = unturn(yaw) * posed.bone_end[0];
        assert!(left.abs_diff_eq(Vec3::X, 1e-5), "{left}");
    }

    #[test]
    fn validate_catches_bad_parents_and_sites() {
        let mut s = arm();
        assert!(s.validate().is_ok());
        s.bones[0].parent = Some(1);
        assert!(matches!(s.validate(), Err(SkeletonError::BadParent { .. })));
        let mut s = arm();
        s.major[3] = JointSite::BoneEnd(9);
        assert!(matches!(
            s.validate(),
            Err(SkeletonError::MissingBone { .. })
        ));
        let mut s = arm();
        s.bones[1].length = f32::NAN;
        assert!(matches!(s.validate(), Err(SkeletonError::NotFinite { .. })));
    }
}
