//! BVH export: a pose, or the motion around it, as a Biovision hierarchy file that Blender,
//! Maya, Cascadeur and game engines import.
//!
//! # The file
//! * The HIERARCHY is the pose's own skeleton. The `ROOT` (named [`ROOT_NAME`]) sits at the
//!   Acclaim root; there is one `JOINT` per Acclaim bone, named by the bone, placed at the bone's
//!   *start*; a bone without children ends in an `End Site` at its end. Offsets are in
//!   centimetres. Bones are written depth first, children in bone order.
//! * Every `JOINT` has the three rotation channels [`JOINT_CHANNELS`], the same order
//!   throughout, whatever degrees of freedom the bone has (a bone without any writes zeros).
//!   Only the `ROOT` has position channels ([`ROOT_CHANNELS`]). Importers such as Blender 3.4
//!   fail on joints with one or two rotation channels, which is exactly an Acclaim knee, elbow
//!   or clavicle.
//! * MOTION has one line per frame; the root's position is in centimetres.
//!
//! # The conversion
//! In Kamae's forward kinematics ([`crate::skeleton`]) bone `b` has the global rotation
//! `G_b = G_parent · C · M · C⁻¹` (its axis frame `C`, its channel rotation `M`) and runs from its
//! start to `start + G_b · direction · length`, with the direction in the rest pose's world
//! frame. In a BVH file a joint's world rotation is `W_j = W_parent · R_j`, and a child joint sits
//! at `p_j + W_j · offset`, the offset in the rest pose's frame, where every rotation is the
//! identity. Placing joint `j_b` at the start of bone `b` with `W_{j_b} = G_b` therefore puts
//! every child joint at the end of `b` when its offset is `b`'s `direction · length`, and asks
//! for `R_{j_b} = G_parent⁻¹ · G_b = C · M · C⁻¹` ([`crate::skeleton::Bone::local_rotation`]).
//! The root's `R` is `C_root · M_root · C_root⁻¹` turned by the export's [`Placement`], and its
//! position the placed root position. Each `R` is written as the angles `z, y, x` of
//! `R = Rz(z) · Ry(y) · Rx(x)` (BVH applies the last listed channel first), in degrees, found in
//! double precision; near `y = ±90°` any of the equivalent triples may be written, all giving
//! the same matrix.
//!
//! Bones whose translation or length channels move (none in the CMU data) cannot be written
//! with rotation channels alone: the export refuses them ([`BvhError::MovingBone`]).

use crate::db::Database;
use crate::joints::{JOINT_COUNT, Joint};
use crate::skeleton::{Dof, Skeleton, unturn};
use glam::{DMat3, Mat3, Vec3};
use std::fmt::Write as _;

/// The name of the exported `ROOT`.
pub const ROOT_NAME: &str = "root";
/// The channels of the `ROOT`, in file order.
pub const ROOT_CHANNELS: &str = "Xposition Yposition Zposition Zrotation Yrotation Xrotation";
/// The channels of every `JOINT`, in file order.
pub const JOINT_CHANNELS: &str = "Zrotation Yrotation Xrotation";
/// Centimetres in a metre: BVH offsets and root positions are written in centimetres.
const CENTIMETRES_PER_METRE: f64 = 100.0;
/// Largest translation or length channel value (metres) that still counts as not moving.
const STILL_M: f32 = 1e-6;

/// Why a BVH file cannot be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BvhError {
    /// The database has no pose with this id.
    #[error("no pose {id}: the database has {count} poses")]
    NoPose {
        /// The id asked for.
        id: u32,
        /// Poses in the database.
        count: usize,
    },
    /// The pose's trial names no skeleton.
    #[error("pose {0} has no skeleton to export")]
    NoSkeleton(u32),
    /// Channel values that do not fit the skeleton.
    #[error("frame {frame} has {found} channel values; the skeleton has {expected}")]
    ChannelCount {
        /// Frame index in the export.
        frame: usize,
        /// The skeleton's channel count.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// A channel value that is not a finite number.
    #[error("frame {frame}, channel {channel} is not a finite number")]
    NotFinite {
        /// Frame index in the export.
        frame: usize,
        /// Channel index.
        channel: usize,
    },
    /// A bone's translation or length channel moves: BVH joints here carry rotations only.
    #[error(
        "bone {bone} moves its {dof:?} channel by {value} m in frame {frame}; BVH export writes rotations only below the root"
    )]
    MovingBone {
        /// The bone's name.
        bone: String,
        /// The channel.
        dof: Dof,
        /// Its value, metres.
        value: f32,
        /// Frame index in the export.
        frame: usize,
    },
    /// Nothing to export.
    #[error("no frames to export")]
    NoFrames,
    /// A clip length that is not a number of seconds from 0 up.
    #[error("a clip of {0} s either side: expected a number of seconds from 0 up")]
    BadClipSeconds(f32),
    /// A frame time that is not a positive number.
    #[error("frame time {0} s is not a positive number")]
    BadFrameTime(f32),
}

/// Where an exported figure goes: the world point `origin` is moved to 0, then everything is
/// turned by `turn` (a rotation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The rotation applied after the move.
    pub turn: Mat3,
    /// The point that goes to the origin, metres.
    pub origin: Vec3,
}

impl Placement {
    /// Leaves the figure where its channels put it.
    pub const AS_CAPTURED: Placement = Placement {
        turn: Mat3::IDENTITY,
        origin: Vec3::ZERO,
    };

    /// The app's placement of a figure posed by `channels`: its pelvis at the origin, turned by
    /// `unturn(yaw)` ([`crate::skeleton::unturn`]) so that a figure of facing `yaw` faces +z.
    pub fn pelvis_facing_front(skeleton: &Skeleton, channels: &[f32], yaw: f32) -> Placement {
        let posed = skeleton.pose(channels);
        let pelvis = skeleton.major_joints(&posed)[Joint::Pelvis.index()];
        Placement {
            turn: unturn(yaw),
            origin: pelvis,
        }
    }

    /// A world point placed.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.turn * (p - self.origin)
    }
}

/// Which end of a BVH joint's bone (as importers draw it) a joint site is at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointEnd {
    /// The joint's own position (Blender's `head`).
    Head,
    /// The joint's End Site (Blender's `tail` of a leaf).
    Tail,
}

/// Where one of the ten joint sites is in an exported file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SiteJoint {
    /// The BVH joint's name (the `ROOT` is [`ROOT_NAME`]).
    pub joint: String,
    /// At its position or at its End Site.
    pub end: JointEnd,
}

/// A BVH file and what checking it needs.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhExport {
    /// The file's text.
    pub text: String,
    /// The ten joints of every frame from Kamae's forward kinematics, metres, placed as the
    /// file places them: the reference an importer's result is checked against.
    pub joints: Vec<[Vec3; JOINT_COUNT]>,
    /// Seconds between frames (`Frame Time`).
    pub frame_time_s: f32,
    /// The BVH joint at each joint site, by joint index.
    pub sites: [SiteJoint; JOINT_COUNT],
    /// The database poses of the frames, when they came from a database.
    pub pose_ids: Vec<u32>,
}

/// Writes `frames` (channel values of `skeleton`) as a BVH file, placed by `placement`.
pub fn write_bvh(
    skeleton: &Skeleton,
    frames: &[Vec<f32>],
    frame_time_s: f32,
    placement: &Placement,
) -> Result<BvhExport, BvhError> {
    if frames.is_empty() {
        return Err(BvhError::NoFrames);
    }
    if !(frame_time_s.is_finite() && frame_time_s > 0.0) {
        return Err(BvhError::BadFrameTime(frame_time_s));
    }
    let expected = skeleton.channel_count();
    for (frame, values) in frames.iter().enumerate() {
        if values.len() != expected {
            return Err(BvhError::ChannelCount {
                frame,
                expected,
                found: values.len(),
            });
        }
        if let Some(channel) = values.iter().position(|v| !v.is_finite()) {
            return Err(BvhError::NotFinite { frame, channel });
        }
    }
    let starts = skeleton.bone_channel_starts();
    check_still_bones(skeleton, &starts, frames)?;

    let names = joint_names(skeleton);
    let children = children_of(skeleton);
    let order = depth_first(&children);
    let mut text = String::with_capacity(4096 + frames.len() * (order.len() + 2) * 36);
    write_hierarchy(&mut text, skeleton, &names, &children);

    let _ = writeln!(text, "MOTION");
    let _ = writeln!(text, "Frames: {}", frames.len());
    let _ = writeln!(text, "Frame Time: {:.8}", frame_time_s);
    let mut joints = Vec::with_capacity(frames.len());
    for values in frames {
        let (root_rotation, root_position) = skeleton.root_transform(values);
        let position = placement.apply(root_position).as_dvec3() * CENTIMETRES_PER_METRE;
        let mut line = String::with_capacity((order.len() + 2) * 36);
        for v in position.to_array() {
            push_number(&mut line, v);
        }
        for v in zyx_degrees((placement.turn * root_rotation).as_dmat3()) {
            push_number(&mut line, v);
        }
        for &b in &order {
            let bone = &skeleton.bones[b];
            let own = values.get(starts[b]..).unwrap_or(&[]);
            for v in zyx_degrees(bone.local_rotation(own).as_dmat3()) {
                push_number(&mut line, v);
            }
        }
        let _ = writeln!(text, "{}", line.trim_end());
        let posed = skeleton.pose(values);
        joints.push(skeleton.major_joints(&posed).map(|j| placement.apply(j)));
    }
    Ok(BvhExport {
        text,
        joints,
        frame_time_s,
        sites: site_joints(skeleton, &names, &children),
        pose_ids: Vec::new(),
    })
}

/// Pose `id` of `db` as a one-frame file, with its stored channels or with `channels` (a
/// refined pose's, in the skeleton's channel order), placed as the app shows it: pelvis at the
/// origin, turned by the stored pose's facing turn to face +z.
pub fn export_pose(
    db: &Database,
    id: u32,
    channels: Option<&[f32]>,
) -> Result<BvhExport, BvhError> {
    let (skeleton, yaw, stored) = pose_parts(db, id)?;
    let values = channels.map_or(stored, <[f32]>::to_vec);
    let placement = Placement::pelvis_facing_front(skeleton, &values, yaw);
    let mut export = write_bvh(skeleton, &[values], db_frame_time(db, id), &placement)?;
    export.pose_ids = vec![id];
    Ok(export)
}

/// The stored poses of pose `id`'s trial from `seconds` before it to `seconds` after it, as
/// captured ([`Database::clip_around`]), at the database's sampling: the frame time is the
/// stride times the trial's frame time. The motion is kept relative to pose `id`'s pelvis and
/// facing, so the middle frame is placed as [`export_pose`] places it.
pub fn export_clip(db: &Database, id: u32, seconds: f32) -> Result<BvhExport, BvhError> {
    let (skeleton, yaw, centre) = pose_parts(db, id)?;
    let Some(clip) = db.clip_around(id, seconds) else {
        return Err(BvhError::BadClipSeconds(seconds));
    };
    let frames: Vec<Vec<f32>> = clip
        .ids
        .iter()
        .map(|&p| db.channels(p).ok_or(BvhError::NoSkeleton(p)))
        .collect::<Result<_, _>>()?;
    let placement = Placement::pelvis_facing_front(skeleton, &centre, yaw);
    let mut export = write_bvh(skeleton, &frames, clip.frame_time_s, &placement)?;
    export.pose_ids = clip.ids;
    Ok(export)
}

/// The frame time a one-pose export states: one stride of its trial.
fn db_frame_time(db: &Database, id: u32) -> f32 {
    db.clip_around(id, 0.0)
        .map_or(crate::db::DEFAULT_AMC_FRAME_TIME_S, |c| c.frame_time_s)
}

fn pose_parts(db: &Database, id: u32) -> Result<(&Skeleton, f32, Vec<f32>), BvhError> {
    let Some(pose) = db.pose(id) else {
        return Err(BvhError::NoPose {
            id,
            count: db.pose_count(),
        });
    };
    let (Some(skeleton), Some(channels)) = (db.skeleton_of(id), db.channels(id)) else {
        return Err(BvhError::NoSkeleton(id));
    };
    Ok((skeleton, pose.yaw, channels))
}

/// Refuses frames in which a bone's translation or length channel is not zero.
fn check_still_bones(
    skeleton: &Skeleton,
    starts: &[usize],
    frames: &[Vec<f32>],
) -> Result<(), BvhError> {
    for (frame, values) in frames.iter().enumerate() {
        for (b, bone) in skeleton.bones.iter().enumerate() {
            for (k, &dof) in bone.dofs.iter().enumerate() {
                let value = values.get(starts[b] + k).copied().unwrap_or(0.0);
                if !dof.is_rotation() && value.abs() > STILL_M {
                    return Err(BvhError::MovingBone {
                        bone: bone.name.clone(),
                        dof,
                        value,
                        frame,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Each bone's joint name: its own name with anything but letters, digits, `_`, `-`, `.` and
/// `:` made `_`, made unique (and different from the root's) with a `_2`, `_3`, ... suffix.
fn joint_names(skeleton: &Skeleton) -> Vec<String> {
    let mut taken = std::collections::HashSet::from([ROOT_NAME.to_owned()]);
    skeleton
        .bones
        .iter()
        .enumerate()
        .map(|(i, bone)| {
            let clean: String = bone
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || "_-.:".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let base = if clean.is_empty() {
                format!("bone{i}")
            } else {
                clean
            };
            let mut name = base.clone();
            let mut n = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}_{n}");
                n += 1;
            }
            name
        })
        .collect()
}

/// The children of the root (index 0) and of each bone (index `b + 1`), in bone order.
fn children_of(skeleton: &Skeleton) -> Vec<Vec<usize>> {
    let mut children = vec![Vec::new(); skeleton.bones.len() + 1];
    for (b, bone) in skeleton.bones.iter().enumerate() {
        // A parent that does not come before its bone is invalid (`Skeleton::validate`); such a
        // bone hangs from the root, as forward kinematics treats it.
        let parent = match bone.parent {
            Some(p) if (p as usize) < b => p as usize + 1,
            _ => 0,
        };
        children[parent].push(b);
    }
    children
}

/// The bones in the file's depth-first order.
fn depth_first(children: &[Vec<usize>]) -> Vec<usize> {
    let mut order = Vec::with_capacity(children.len().saturating_sub(1));
    let mut stack: Vec<usize> = children[0].iter().rev().copied().collect();
    while let Some(b) = stack.pop() {
        order.push(b);
        stack.extend(children[b + 1].iter().rev());
    }
    order
}

fn write_hierarchy(
    text: &mut String,
    skeleton: &Skeleton,
    names: &[String],
    children: &[Vec<usize>],
) {
    let _ = writeln!(text, "HIERARCHY");
    let _ = writeln!(text, "ROOT {ROOT_NAME}");
    let _ = writeln!(text, "{{");
    let _ = writeln!(text, "\tOFFSET 0.000000 0.000000 0.000000");
    let _ = writeln!(text, "\tCHANNELS 6 {ROOT_CHANNELS}");
    // Explicit stack instead of recursion: a deep chain cannot overflow the call stack.
    enum Step {
        Open { bone: usize, offset: Vec3 },
        Close { depth: usize },
    }
    let mut stack: Vec<(Step, usize)> = children[0]
        .iter()
        .rev()
        .map(|&b| {
            (
                Step::Open {
                    bone: b,
                    offset: Vec3::ZERO,
                },
                1,
            )
        })
        .collect();
    while let Some((step, depth)) = stack.pop() {
        let indent = "\t".repeat(depth);
        match step {
            Step::Open { bone, offset } => {
                let _ = writeln!(text, "{indent}JOINT {}", names[bone]);
                let _ = writeln!(text, "{indent}{{");
                let _ = writeln!(text, "{indent}\t{}", offset_line(offset));
                let _ = writeln!(text, "{indent}\tCHANNELS 3 {JOINT_CHANNELS}");
                let b = &skeleton.bones[bone];
                let end = b.direction * b.length;
                stack.push((Step::Close { depth }, depth));
                if children[bone + 1].is_empty() {
                    let _ = writeln!(text, "{indent}\tEnd Site");
                    let _ = writeln!(text, "{indent}\t{{");
                    let _ = writeln!(text, "{indent}\t\t{}", offset_line(end));
                    let _ = writeln!(text, "{indent}\t}}");
                }
                for &c in children[bone + 1].iter().rev() {
                    stack.push((
                        Step::Open {
                            bone: c,
                            offset: end,
                        },
                        depth + 1,
                    ));
                }
            }
            Step::Close { depth } => {
                let _ = writeln!(text, "{}}}", "\t".repeat(depth));
            }
        }
    }
    let _ = writeln!(text, "}}");
}

fn offset_line(offset_m: Vec3) -> String {
    let cm = offset_m.as_dvec3() * CENTIMETRES_PER_METRE;
    let mut line = String::from("OFFSET");
    for v in cm.to_array() {
        line.push(' ');
        push_number(&mut line, v);
        line.pop();
    }
    line
}

/// Appends `value` with six decimals and a space; `-0.000000` is written `0.000000`.
fn push_number(out: &mut String, value: f64) {
    let rounded = (value * 1e6).round() / 1e6;
    let value = if rounded == 0.0 { 0.0 } else { rounded };
    let _ = write!(out, "{value:.6} ");
}

/// The angles `[z, y, x]` in degrees with `m = Rz(z) · Ry(y) · Rx(x)`.
fn zyx_degrees(m: DMat3) -> [f64; 3] {
    // Row r, column c of the matrix.
    let at = |r: usize, c: usize| m.col(c)[r];
    let sin_y = (-at(2, 0)).clamp(-1.0, 1.0);
    let y = sin_y.asin();
    let (z, x) = if sin_y.abs() < 1.0 - 1e-12 {
        (at(1, 0).atan2(at(0, 0)), at(2, 1).atan2(at(2, 2)))
    } else if sin_y > 0.0 {
        // y = 90°: only x - z is determined; take z = 0.
        (0.0, at(0, 1).atan2(at(1, 1)))
    } else {
        // y = -90°: only x + z is determined; take z = 0.
        (0.0, (-at(0, 1)).atan2(at(1, 1)))
    };
    [z.to_degrees(), y.to_degrees(), x.to_degrees()]
}

/// The BVH joint at each joint site: the root's position, or the first child joint at a bone's
/// end, or a leaf bone's End Site.
fn site_joints(
    skeleton: &Skeleton,
    names: &[String],
    children: &[Vec<usize>],
) -> [SiteJoint; JOINT_COUNT] {
    std::array::from_fn(|j| match skeleton.major[j] {
        crate::skeleton::JointSite::BoneEnd(b) if (b as usize) < names.len() => {
            let b = b as usize;
            match children[b + 1].first() {
                Some(&c) => SiteJoint {
                    joint: names[c].clone(),
                    end: JointEnd::Head,
                },
                None => SiteJoint {
                    joint: names[b].clone(),
                    end: JointEnd::Tail,
                },
            }
        }
        _ => SiteJoint {
            joint: ROOT_NAME.to_owned(),
            end: JointEnd::Head,
        },
    })
}

#[cfg(test)]
mod tests;
