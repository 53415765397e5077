//! The solver of [`super::refine`]: forward kinematics that also gives every solved channel's
//! axis in the world, and Levenberg–Marquardt steps projected onto the joint ranges.

use super::{BoneChange, CapturedPose, RefineOptions, RefinedPose};
use crate::align::{Similarity, fit_similarity};
use crate::joints::{JOINT_COUNT, STICK_BONES};
use crate::query::{Sketch, sketch_scale};
use crate::ranges::Range;
use crate::skeleton::{Axis, JointSite, Skeleton, normalised_joints, unturn};
use crate::view::{Camera, View};
use glam::{DVec2, DVec3, DVec4, Mat3, Quat, Vec2, Vec3};

/// Tries of a larger damping before an iteration gives up.
const MAX_DAMPING_TRIES: u32 = 8;
/// The damping the solver starts with, relative to the normal matrix's diagonal.
const INITIAL_DAMPING: f64 = 1e-3;
/// An iteration that improves the objective by less than this share stops the solver. At 1 %
/// a refinement takes 3.55 iterations on average instead of 3.95 at 0.1 %, and the evaluation
/// is the same within one query in every cell (EVALUATION.md, "Choosing the parameters").
const MIN_RELATIVE_IMPROVEMENT: f32 = 1e-2;
/// Bisection steps that pull a bone back to the largest change: 2⁻¹² of its step.
const PULL_BACK_STEPS: u32 = 12;

/// The placed joints, normalised as in the view fit: `(p − origin) / scale`.
struct Targets {
    joints: Vec<usize>,
    points: Vec<Vec2>,
    origin: Vec2,
    scale: f32,
}

impl Targets {
    fn of(sketch: &Sketch) -> Option<Targets> {
        let scale = sketch_scale(sketch).filter(|s| s.is_finite() && *s > 0.0)?;
        let placed: Vec<(usize, Vec2)> = sketch
            .iter()
            .enumerate()
            .filter_map(|(j, p)| p.filter(|p| p.is_finite()).map(|p| (j, p)))
            .collect();
        let (_, first) = *placed.first()?;
        let points: Vec<Vec2> = placed.iter().map(|(_, p)| (*p - first) / scale).collect();
        points.iter().all(|p| p.is_finite()).then(|| Targets {
            joints: placed.iter().map(|(j, _)| *j).collect(),
            points,
            origin: first,
            scale,
        })
    }

    /// The best similarity from the projected joints onto the targets, and the residuals.
    fn fit(&self, projected: &[Vec2; JOINT_COUNT]) -> Option<(Similarity, Vec<Vec2>)> {
        let pairs: Vec<(Vec2, Vec2)> = self
            .joints
            .iter()
            .zip(&self.points)
            .map(|(&j, &b)| (projected[j], b))
            .collect();
        let similarity = fit_similarity(&pairs)?;
        let residuals: Vec<Vec2> = pairs
            .iter()
            .map(|&(a, b)| similarity.apply(a) - b)
            .collect();
        residuals
            .iter()
            .all(|r| r.is_finite())
            .then_some((similarity, residuals))
    }

    /// A similarity in normalised units as one from [`View::project`] onto the sketch.
    fn to_sketch(&self, s: Similarity) -> Similarity {
        Similarity {
            c: s.c * self.scale,
            s: s.s * self.scale,
            t: s.t * self.scale + self.origin,
        }
    }
}

/// A drawn stick bone whose two joints are placed: the direction term turns the pose's bone
/// onto the drawn one's direction.
struct BoneTerm {
    /// The targets (indices into [`Targets::joints`]) at its two ends.
    parent: usize,
    child: usize,
    /// The drawn direction, a unit vector in normalised units.
    drawn: Vec2,
    /// `√direction_weight · |drawn bone|`: the residual is the drawn bone turned onto the
    /// pose's direction, less the drawn bone, so it is in the units of the 2D error.
    weight: f32,
    /// The unknowns that move either end, in increasing order, each with its place among
    /// the unknowns that move the parent's end and the child's end, where it moves them.
    unknowns: Vec<(usize, Option<u16>, Option<u16>)>,
}

/// One solved channel.
#[derive(Clone, Copy, Debug)]
struct Unknown {
    /// Index in the pose's channel list.
    channel: usize,
    /// Its bone, or `None` for the root's orientation.
    bone: Option<usize>,
    /// Its place among its bone's rotations, the first applied first.
    slot: usize,
}

/// A solved bone or the root: its unknowns are `unknowns` (consecutive).
struct Group<'a> {
    bone: Option<usize>,
    unknowns: std::ops::Range<usize>,
    range: Option<&'a Range>,
    /// The inverse of its captured rotation (`C · M · C⁻¹`), for its change.
    captured_inverse: Mat3,
}

/// A posed skeleton with the world axis of every rotational channel.
struct Kinematics {
    root: Vec3,
    root_axes: [Vec3; 3],
    start: Vec<Vec3>,
    end: Vec<Vec3>,
    axes: Vec<[Vec3; 3]>,
}

/// A bone's (or the root's) rotation `C · M · C⁻¹` in its parent's frame, with each rotational
/// channel's axis there: `C · R_n ⋯ R_{j+1} · e_j` for rotation `j` (first applied first).
#[derive(Clone, Copy, Debug)]
struct LocalRotation {
    matrix: Mat3,
    axes: [Vec3; 3],
}

impl LocalRotation {
    const IDENTITY: LocalRotation = LocalRotation {
        matrix: Mat3::IDENTITY,
        axes: [Vec3::ZERO; 3],
    };

    /// The rotation of `angles` about `axes` in the frame `c`. `M` is built as
    /// [`Bone::local_rotation_in`](crate::skeleton::Bone::local_rotation_in) builds it, product
    /// by product, so that the ranges (measured with that one) judge the same matrix.
    fn of(c: Mat3, axes: &[Axis], angles: &[f32]) -> LocalRotation {
        let n = axes.len().min(angles.len()).min(3);
        let mut rotations = [Mat3::IDENTITY; 3];
        let mut m = Mat3::IDENTITY;
        for j in 0..n {
            rotations[j] = axes[j].rotation(angles[j]);
            m = rotations[j] * m;
        }
        let mut world_axes = [Vec3::ZERO; 3];
        for j in 0..n {
            let mut axis = axes[j].unit();
            for rotation in &rotations[j + 1..n] {
                axis = *rotation * axis;
            }
            world_axes[j] = c * axis;
        }
        LocalRotation {
            matrix: c * m * c.transpose(),
            axes: world_axes,
        }
    }
}

/// The local rotation of the root and of every bone at one set of channel values: what the
/// kinematics composes. The solver keeps it beside the channels, so that a step computes only
/// the rotations of the bones it moves ([`Problem::constrain`]), each once.
#[derive(Clone, Debug)]
struct LocalRotations {
    root: LocalRotation,
    /// By bone index; the identity for a bone no joint's path needs.
    bones: Vec<LocalRotation>,
}

impl LocalRotations {
    /// The rotation of `bone`, or the root's for `None`.
    fn of_group(&self, bone: Option<usize>) -> Option<&LocalRotation> {
        match bone {
            None => Some(&self.root),
            Some(b) => self.bones.get(b),
        }
    }

    /// [`of_group`](Self::of_group), to write a new rotation into.
    fn of_group_mut(&mut self, bone: Option<usize>) -> Option<&mut LocalRotation> {
        match bone {
            None => Some(&mut self.root),
            Some(b) => self.bones.get_mut(b),
        }
    }

    /// Every rotation at `channels`, of the bones `needed` says (all when it is empty).
    fn of(
        skeleton: &Skeleton,
        frames: &Frames,
        starts: &[usize],
        needed: &[bool],
        channels: &[f32],
    ) -> LocalRotations {
        LocalRotations {
            root: root_local(skeleton, frames, channels),
            bones: (0..skeleton.bones.len())
                .map(|b| {
                    if needed.get(b).copied().unwrap_or(true) {
                        bone_local(skeleton, frames, starts, b, channels)
                    } else {
                        LocalRotation::IDENTITY
                    }
                })
                .collect(),
        }
    }
}

/// Bone `b`'s local rotation at `channels`.
fn bone_local(
    skeleton: &Skeleton,
    frames: &Frames,
    starts: &[usize],
    b: usize,
    channels: &[f32],
) -> LocalRotation {
    let Some(bone) = skeleton.bones.get(b) else {
        return LocalRotation::IDENTITY;
    };
    let values = starts
        .get(b)
        .and_then(|&s| channels.get(s..s + bone.dofs.len()))
        .unwrap_or(&[]);
    let (axes, angles, n) = rotations_of(bone.dofs.iter().copied(), values);
    let c = frames.bones.get(b).copied().unwrap_or(Mat3::IDENTITY);
    LocalRotation::of(c, &axes[..n], &angles[..n])
}

/// The root's local rotation at `channels`.
fn root_local(skeleton: &Skeleton, frames: &Frames, channels: &[f32]) -> LocalRotation {
    let values = channels.get(..skeleton.root.order.len()).unwrap_or(&[]);
    let (axes, angles, n) = rotations_of(skeleton.root.order.iter().copied(), values);
    LocalRotation::of(frames.root, &axes[..n], &angles[..n])
}

/// The constant axis frames `C` of a skeleton's root and bones. Each costs three sines and
/// cosines, and the solver poses the same bones dozens of times.
struct Frames {
    root: Mat3,
    bones: Vec<Mat3>,
}

impl Frames {
    /// The frames of the root and of the bones `needed` says (all when it is empty); the
    /// others are left as the identity, which nothing reads.
    fn of(skeleton: &Skeleton, needed: &[bool]) -> Frames {
        Frames {
            root: skeleton.root.axis.rotation(skeleton.root.orientation),
            bones: skeleton
                .bones
                .iter()
                .enumerate()
                .map(|(b, bone)| {
                    if needed.get(b).copied().unwrap_or(true) {
                        bone.axis_order.rotation(bone.axis)
                    } else {
                        Mat3::IDENTITY
                    }
                })
                .collect(),
        }
    }
}

/// The rotational channels of a list of channel kinds and values, at most three.
fn rotations_of(
    dofs: impl Iterator<Item = crate::skeleton::Dof>,
    values: &[f32],
) -> ([Axis; 3], [f32; 3], usize) {
    let mut axes = [Axis::X; 3];
    let mut angles = [0.0f32; 3];
    let mut count = 0;
    for (dof, &v) in dofs.zip(values) {
        if let Some(axis) = dof.rotation_axis()
            && count < 3
        {
            axes[count] = axis;
            angles[count] = v;
            count += 1;
        }
    }
    (axes, angles, count)
}

/// Forward kinematics by [`Skeleton::pose`]'s convention, with the channels' world axes, of the
/// bones `needed` says (all when it is empty; the others keep their start as their end), from
/// the local rotations at `channels` ([`LocalRotations::of`]).
fn kinematics(
    skeleton: &Skeleton,
    starts: &[usize],
    needed: &[bool],
    channels: &[f32],
    locals: &LocalRotations,
) -> Kinematics {
    let root_values = channels.get(..skeleton.root.order.len()).unwrap_or(&[]);
    let mut translation = Vec3::ZERO;
    for (dof, &v) in skeleton.root.order.iter().zip(root_values) {
        match dof {
            crate::skeleton::Dof::Tx => translation.x = v,
            crate::skeleton::Dof::Ty => translation.y = v,
            crate::skeleton::Dof::Tz => translation.z = v,
            _ => {}
        }
    }
    let root_global = locals.root.matrix;
    let root = skeleton.root.position + translation;
    let count = skeleton.bones.len();
    let mut kin = Kinematics {
        root,
        root_axes: locals.root.axes,
        start: Vec::with_capacity(count),
        end: Vec::with_capacity(count),
        axes: Vec::with_capacity(count),
    };
    let mut global: Vec<Mat3> = Vec::with_capacity(count);
    for (i, bone) in skeleton.bones.iter().enumerate() {
        if !needed.get(i).copied().unwrap_or(true) {
            kin.start.push(root);
            kin.end.push(root);
            kin.axes.push([Vec3::ZERO; 3]);
            global.push(root_global);
            continue;
        }
        let values = starts
            .get(i)
            .and_then(|&s| channels.get(s..s + bone.dofs.len()))
            .unwrap_or(&[]);
        let mut length = bone.length;
        let mut offset = Vec3::ZERO;
        for (dof, &v) in bone.dofs.iter().zip(values) {
            match dof {
                crate::skeleton::Dof::Length => length += v,
                crate::skeleton::Dof::Tx => offset.x += v,
                crate::skeleton::Dof::Ty => offset.y += v,
                crate::skeleton::Dof::Tz => offset.z += v,
                _ => {}
            }
        }
        let local = locals.bones.get(i).unwrap_or(&LocalRotation::IDENTITY);
        let (parent_global, start) = match bone.parent {
            Some(p) if (p as usize) < i => (global[p as usize], kin.end[p as usize]),
            _ => (root_global, root),
        };
        let g = parent_global * local.matrix;
        kin.end.push(start + g * (bone.direction * length + offset));
        kin.start.push(start);
        kin.axes.push(local.axes.map(|a| parent_global * a));
        global.push(g);
    }
    kin
}

/// For each bone, the major joints whose path from the root it lies on, a bit per joint index
/// (as [`Skeleton::joint_path`] gives them one joint at a time).
fn joint_paths(skeleton: &Skeleton) -> Vec<u16> {
    const _: () = assert!(JOINT_COUNT <= 16);
    let count = skeleton.bones.len();
    let mut paths = vec![0u16; count];
    for (j, site) in skeleton.major.iter().enumerate() {
        let JointSite::BoneEnd(b) = site else {
            continue;
        };
        let mut next = Some(usize::from(*b));
        while let Some(b) = next.filter(|&b| b < count && paths[b] & (1 << j) == 0) {
            paths[b] |= 1 << j;
            next = skeleton.bones[b].parent.map(usize::from);
        }
    }
    paths
}

/// The direction terms of the drawn stick bones whose two joints are placed; none when
/// `direction_weight` is not positive.
fn bone_terms(
    targets: &Targets,
    target_unknowns: &[Vec<usize>],
    direction_weight: f32,
) -> Vec<BoneTerm> {
    if !(direction_weight > 0.0 && direction_weight.is_finite()) {
        return Vec::new();
    }
    let target_of =
        |joint: crate::joints::Joint| targets.joints.iter().position(|&j| j == joint.index());
    STICK_BONES
        .iter()
        .filter_map(|&(p, c)| {
            let (parent, child) = (target_of(p)?, target_of(c)?);
            let (drawn, length) =
                direction_and_length(targets.points[child] - targets.points[parent])?;
            let (of_parent, of_child) = (&target_unknowns[parent], &target_unknowns[child]);
            let place = |list: &[usize], u: usize| {
                list.binary_search(&u)
                    .ok()
                    .and_then(|i| u16::try_from(i).ok())
            };
            let mut unknowns: Vec<(usize, Option<u16>, Option<u16>)> = of_parent
                .iter()
                .chain(of_child)
                .map(|&u| (u, place(of_parent, u), place(of_child, u)))
                .collect();
            unknowns.sort_unstable_by_key(|&(u, _, _)| u);
            unknowns.dedup_by_key(|&mut (u, _, _)| u);
            Some(BoneTerm {
                parent,
                child,
                drawn,
                weight: direction_weight.sqrt() * length,
                unknowns,
            })
        })
        .collect()
}

/// A bone's unit direction and its length, or `None` when it is too short (or NaN) to
/// have a direction: the drawn bones, the residuals and the rows all judge by this one test, so
/// a bone without a residual never has rows.
fn direction_and_length(bone: Vec2) -> Option<(Vec2, f32)> {
    let length = bone.length();
    (length > 1e-6).then(|| (bone / length, length))
}

/// For each target, the bone term it hosts: one whose unknowns are exactly the target's (the
/// child's, or the parent's where the parent's path holds the child's), at most one a target.
fn host_bone_terms(terms: &[BoneTerm], target_unknowns: &[Vec<usize>]) -> Vec<Option<usize>> {
    let mut hosted = vec![None; target_unknowns.len()];
    for (t, term) in terms.iter().enumerate() {
        let same = |k: usize| {
            target_unknowns[k].len() == term.unknowns.len()
                && target_unknowns[k]
                    .iter()
                    .zip(&term.unknowns)
                    .all(|(&a, &(b, _, _))| a == b)
        };
        let host = [term.child, term.parent]
            .into_iter()
            .find(|&k| same(k) && hosted[k].is_none());
        if let Some(k) = host {
            hosted[k] = Some(t);
        }
    }
    hosted
}

/// The angle of a rotation matrix, degrees.
fn rotation_angle_deg(m: Mat3) -> f32 {
    let q = Quat::from_mat3(&m);
    (2.0 * Vec3::new(q.x, q.y, q.z).length().atan2(q.w.abs())).to_degrees()
}

/// The problem of one pose and one sketch.
struct Problem<'a> {
    pose: &'a CapturedPose<'a>,
    options: &'a RefineOptions,
    starts: Vec<usize>,
    frames: Frames,
    camera: Camera,
    turn: Mat3,
    targets: Targets,
    unknowns: Vec<Unknown>,
    groups: Vec<Group<'a>>,
    /// The captured depth of each target along the camera's axis, metres.
    captured_depths: Vec<f32>,
    /// The bones on a target's path: the only ones the kinematics needs.
    needed: Vec<bool>,
    /// The unknowns that move each target, in increasing order.
    target_unknowns: Vec<Vec<usize>>,
    /// The drawn bones the direction term turns the pose's onto (none at weight 0).
    bone_terms: Vec<BoneTerm>,
    /// For each target, the bone term whose rows go with its own (same unknowns).
    hosted_terms: Vec<Option<usize>>,
    /// `cos` of the largest change.
    cos_max_change: f32,
}

/// The normal equations' matrix (`m × m`, row-major) and right-hand side, with the rows of one
/// target's Jacobian: buffers kept from one iteration to the next.
#[derive(Default)]
struct NormalEquations {
    h: Vec<f64>,
    g: Vec<f64>,
    /// Every target's Jacobian rows (the 2D residual and the weighted depth), one after the
    /// other, over the unknowns that move it.
    rows: Vec<DVec3>,
    /// Where each target's rows start in `rows`.
    row_starts: Vec<usize>,
    /// The scalar rows of one bone term's Jacobian.
    directions: Vec<f64>,
    /// One target's rows with its hosted bone term's scalar row as the fourth component.
    rows4: Vec<DVec4>,
}

/// The state at one set of channel values.
struct Evaluated {
    residuals: Vec<Vec2>,
    /// `√depth_weight · scale · (depth − captured depth)` of each target.
    depth_residuals: Vec<f32>,
    /// Each bone term's residual, and the pose's bone through the similarity (whose direction
    /// the residual compares).
    direction_residuals: Vec<(Vec2, Vec2)>,
    similarity: Similarity,
    cost: f32,
    kinematics: Kinematics,
    locals: LocalRotations,
}

impl<'a> Problem<'a> {
    fn new(
        pose: &'a CapturedPose<'a>,
        view: View,
        sketch: &Sketch,
        options: &'a RefineOptions,
    ) -> Option<(Problem<'a>, Kinematics, LocalRotations)> {
        let skeleton = pose.skeleton;
        let targets = Targets::of(sketch)?;
        let starts = skeleton.bone_channel_starts();
        // Which joints' paths each bone lies on, a bit per joint. Every joint's path is posed,
        // placed or not: the final state's kinematics gives all ten joints.
        let paths = joint_paths(skeleton);
        let needed: Vec<bool> = paths.iter().map(|&on| on != 0).collect();
        // A bit per target (placed joint) instead.
        let target_bits = |on: u16| {
            targets
                .joints
                .iter()
                .enumerate()
                .fold(0u16, |bits, (k, &j)| bits | (((on >> j) & 1) << k))
        };
        let on_targets: Vec<u16> = paths.iter().map(|&on| target_bits(on)).collect();
        let frames = Frames::of(skeleton, &needed);
        // The captured rotations: the ranges judge them, the changes start from them, and the
        // solve starts from their kinematics.
        let locals = LocalRotations::of(skeleton, &frames, &starts, &needed, pose.channels);
        // Children before parents, and the root last: the order in which `StepSolver`
        // eliminates them without fill.
        let mut unknowns = Vec::new();
        let mut groups = Vec::new();
        for (b, bone) in skeleton.bones.iter().enumerate().rev() {
            if on_targets[b] == 0 || bone.rotation_count() == 0 {
                continue;
            }
            let range = pose.ranges.get(b).copied().flatten();
            let start = starts[b];
            let values = pose.channels.get(start..start + bone.dofs.len())?;
            let local = locals
                .of_group(Some(b))
                .map_or(Mat3::IDENTITY, |l| l.matrix);
            let inside = match range {
                Some(Range::Fixed) => continue,
                Some(r @ Range::Ball { .. }) => r.allows_rotation(local, bone.direction),
                Some(r) => r.allows(bone, values),
                None => true,
            };
            if !inside {
                continue;
            }
            let first = unknowns.len();
            let mut slot = 0;
            for (k, dof) in bone.dofs.iter().enumerate() {
                if dof.is_rotation() && slot < 3 {
                    unknowns.push(Unknown {
                        channel: start + k,
                        bone: Some(b),
                        slot,
                    });
                    slot += 1;
                }
            }
            groups.push(Group {
                bone: Some(b),
                unknowns: first..unknowns.len(),
                range,
                captured_inverse: local.transpose(),
            });
        }
        // The root's orientation, last: the root moves every target.
        let first = unknowns.len();
        let mut slot = 0;
        for (channel, dof) in skeleton.root.order.iter().enumerate() {
            if dof.is_rotation() && slot < 3 {
                unknowns.push(Unknown {
                    channel,
                    bone: None,
                    slot,
                });
                slot += 1;
            }
        }
        if unknowns.len() > first {
            groups.push(Group {
                bone: None,
                unknowns: first..unknowns.len(),
                range: None,
                captured_inverse: locals.root.matrix.transpose(),
            });
        }
        // The root's orientation moves every target; a bone the targets below it.
        let moves = |u: &Unknown| u.bone.map_or(u16::MAX, |b| on_targets[b]);
        let target_unknowns = (0..targets.joints.len())
            .map(|k| {
                (0..unknowns.len())
                    .filter(|&u| (moves(&unknowns[u]) >> k) & 1 == 1)
                    .collect()
            })
            .collect::<Vec<Vec<usize>>>();
        let bone_terms = bone_terms(&targets, &target_unknowns, options.direction_weight);
        let hosted_terms = host_bone_terms(&bone_terms, &target_unknowns);
        let mut problem = Problem {
            pose,
            options,
            starts,
            frames,
            camera: view.camera(),
            turn: unturn(pose.yaw),
            targets,
            unknowns,
            groups,
            captured_depths: Vec::new(),
            needed,
            target_unknowns,
            bone_terms,
            hosted_terms,
            cos_max_change: options.max_change_deg.to_radians().cos(),
        };
        let captured = kinematics(
            skeleton,
            &problem.starts,
            &problem.needed,
            pose.channels,
            &locals,
        );
        problem.captured_depths = problem.depths(&captured);
        Some((problem, captured, locals))
    }

    /// For each unknown, the first unknown it is coupled with (itself at most): where its row
    /// of the normal equations starts.
    fn first_coupled(&self) -> Vec<usize> {
        let mut first: Vec<usize> = (0..self.unknowns.len()).collect();
        let lists = self.target_unknowns.iter().map(|list| list.as_slice());
        let bone_lists: Vec<Vec<usize>> = self
            .bone_terms
            .iter()
            .map(|t| t.unknowns.iter().map(|&(u, _, _)| u).collect())
            .collect();
        for list in lists.chain(bone_lists.iter().map(|l| l.as_slice())) {
            if let Some(&lowest) = list.first() {
                for &u in list {
                    first[u] = first[u].min(lowest);
                }
            }
        }
        first
    }

    fn site(&self, kin: &Kinematics, joint: usize) -> Vec3 {
        match self.pose.skeleton.major[joint] {
            JointSite::Root => kin.root,
            JointSite::BoneEnd(b) => kin.end.get(b as usize).copied().unwrap_or(kin.root),
        }
    }

    /// Each target's depth along the camera's axis, in the captured frame, metres.
    fn depths(&self, kin: &Kinematics) -> Vec<f32> {
        self.targets
            .joints
            .iter()
            .map(|&j| {
                self.camera
                    .depth(self.turn * (self.site(kin, j) - kin.root))
            })
            .collect()
    }

    fn pull(&self, channels: &[f32]) -> f32 {
        let captured = self.pose.channels;
        self.options.pull_weight
            * self
                .unknowns
                .iter()
                .map(|u| (channels[u.channel] - captured[u.channel]).powi(2))
                .sum::<f32>()
    }

    /// The state at `channels`, whose local rotations are `locals`.
    fn evaluate(&self, channels: &[f32], locals: LocalRotations) -> Option<Evaluated> {
        let kinematics = kinematics(
            self.pose.skeleton,
            &self.starts,
            &self.needed,
            channels,
            &locals,
        );
        self.evaluate_kinematics(kinematics, locals, channels)
    }

    /// [`evaluate`](Self::evaluate) with the kinematics of `channels` already computed.
    fn evaluate_kinematics(
        &self,
        kinematics: Kinematics,
        locals: LocalRotations,
        channels: &[f32],
    ) -> Option<Evaluated> {
        let mut projected = [Vec2::ZERO; JOINT_COUNT];
        for &j in &self.targets.joints {
            let x = self.turn * (self.site(&kinematics, j) - kinematics.root);
            projected[j] = self.camera.project(x);
        }
        let (similarity, residuals) = self.targets.fit(&projected)?;
        let depth_factor = self.options.depth_weight.sqrt() * similarity.scale();
        let depth_residuals: Vec<f32> = self
            .depths(&kinematics)
            .iter()
            .zip(&self.captured_depths)
            .map(|(d, d0)| depth_factor * (d - d0))
            .collect();
        let direction_residuals: Vec<(Vec2, Vec2)> = self
            .bone_terms
            .iter()
            .map(|t| {
                let end = |k: usize| residuals[k] + self.targets.points[k];
                let bone = end(t.child) - end(t.parent);
                let residual = direction_and_length(bone).map_or(Vec2::ZERO, |(direction, _)| {
                    t.weight * (direction - t.drawn)
                });
                (residual, bone)
            })
            .collect();
        let data = (residuals.iter().map(|r| r.length_squared()).sum::<f32>()
            + depth_residuals.iter().map(|r| r * r).sum::<f32>()
            + direction_residuals
                .iter()
                .map(|(r, _)| r.length_squared())
                .sum::<f32>())
            / residuals.len() as f32;
        let cost = data + self.pull(channels);
        cost.is_finite().then_some(Evaluated {
            residuals,
            depth_residuals,
            direction_residuals,
            similarity,
            cost,
            kinematics,
            locals,
        })
    }

    /// The normal equations `H = JᵀJ / n + w·I`, `g = Jᵀr / n + w·(θ − θ₀)` at `at`, summed
    /// target by target over the unknowns that move it (a wrist does not depend on a knee).
    fn normal_equations(&self, channels: &[f32], at: &Evaluated, out: &mut NormalEquations) {
        let m = self.unknowns.len();
        let n = self.targets.joints.len();
        let kin = &at.kinematics;
        let (c, s) = (at.similarity.c, at.similarity.s);
        let depth_factor = self.options.depth_weight.sqrt() * at.similarity.scale();
        // A joint's motion `ω × (x − pivot)` to its three rows (the 2D residual through the
        // turn, the camera and the similarity's rotation, and the weighted depth): one matrix.
        let to_rows = Mat3::from_cols(
            Vec3::new(c, s, 0.0),
            Vec3::new(-s, c, 0.0),
            Vec3::new(0.0, 0.0, depth_factor),
        ) * self.camera.matrix()
            * self.turn;
        let inv_n = 1.0 / n as f64;
        let NormalEquations {
            h,
            g,
            rows,
            row_starts,
            directions,
            rows4,
        } = out;
        h.clear();
        h.resize(m * m, 0.0);
        g.clear();
        g.resize(m, 0.0);
        rows.clear();
        row_starts.clear();
        for (k, &joint) in self.targets.joints.iter().enumerate() {
            let site = self.site(kin, joint);
            row_starts.push(rows.len());
            rows.extend(self.target_unknowns[k].iter().map(|&u| {
                let unknown = &self.unknowns[u];
                let (axis, pivot) = match unknown.bone {
                    None => (kin.root_axes[unknown.slot], kin.root),
                    Some(b) => (kin.axes[b][unknown.slot], kin.start[b]),
                };
                (to_rows * axis.cross(site - pivot)).as_dvec3()
            }));
        }
        // Each target's rows, with the scalar row of the bone term it hosts (if any) as a
        // fourth component: the term's unknowns are the target's, so its products come with
        // the target's own.
        for (k, list) in self.target_unknowns.iter().enumerate() {
            let start = row_starts[k];
            let target_rows = &rows[start..start + list.len()];
            let r = at.residuals[k];
            let mut residual = DVec4::new(
                f64::from(r.x),
                f64::from(r.y),
                f64::from(at.depth_residuals[k]),
                0.0,
            );
            directions.clear();
            if let Some(t) = self.hosted_terms[k]
                && let Some(across) = self.direction_rows(t, at, rows, row_starts, directions)
            {
                residual.w = across;
            } else {
                directions.resize(list.len(), 0.0);
            }
            rows4.clear();
            rows4.extend(
                target_rows
                    .iter()
                    .zip(directions.iter())
                    .map(|(j, &d)| j.extend(d)),
            );
            for (i, (&a, ja)) in list.iter().zip(rows4.iter()).enumerate() {
                g[a] += ja.dot(residual) * inv_n;
                let Some(h_row) = h.get_mut(a * m..(a + 1) * m) else {
                    continue;
                };
                for (&b, jb) in list[i..].iter().zip(&rows4[i..]) {
                    h_row[b] += ja.dot(*jb) * inv_n;
                }
            }
        }
        self.add_unhosted_bone_terms(at, inv_n, out);
        let NormalEquations { h, g, .. } = out;
        let w = f64::from(self.options.pull_weight);
        for a in 0..m {
            for b in 0..a {
                h[a * m + b] = h[b * m + a];
            }
            h[a * m + a] += w;
            let u = self.unknowns[a].channel;
            g[a] += w * f64::from(channels[u] - self.pose.channels[u]);
        }
    }

    /// The scalar rows of bone term `t`'s Jacobian, one per unknown of the term in its order,
    /// into `out`, and its residual across the bone; `None` (and `out` empty) where the pose's
    /// bone has no direction. `rows` holds every target's rows ([`normal_equations`]).
    ///
    /// A drawn bone's direction `b̂` moves by `(I − b̂b̂ᵀ)·δb / |b|`, and in the plane
    /// `I − b̂b̂ᵀ = n̂n̂ᵀ` with `n̂` across the bone: the term's Jacobian has rank one, so one
    /// scalar row per unknown does, `|drawn| · √w / |b| · n̂ · (δ child − δ parent)`, with the
    /// residual `n̂ · r`.
    ///
    /// [`normal_equations`]: Self::normal_equations
    fn direction_rows(
        &self,
        t: usize,
        at: &Evaluated,
        rows: &[DVec3],
        row_starts: &[usize],
        out: &mut Vec<f64>,
    ) -> Option<f64> {
        out.clear();
        let term = self.bone_terms.get(t)?;
        let &(residual, bone) = at.direction_residuals.get(t)?;
        let (direction, length) = direction_and_length(bone)?;
        let across = direction.perp().as_dvec2();
        let factor = f64::from(term.weight / length);
        let row_of = |target: usize, index: Option<u16>| {
            index
                .and_then(|i| rows.get(row_starts[target] + usize::from(i)))
                .map_or(DVec2::ZERO, |r| DVec2::new(r.x, r.y))
        };
        out.extend(term.unknowns.iter().map(|&(_, in_parent, in_child)| {
            let motion = row_of(term.child, in_child) - row_of(term.parent, in_parent);
            factor * across.dot(motion)
        }));
        Some(across.dot(residual.as_dvec2()))
    }

    /// Adds the bone terms that no target hosts to the normal equations, each on its own
    /// (a skeleton whose stick bone's ends are moved by different unknowns than either end's
    /// target; CMU's never are).
    fn add_unhosted_bone_terms(&self, at: &Evaluated, inv_n: f64, out: &mut NormalEquations) {
        let m = self.unknowns.len();
        let NormalEquations {
            h,
            g,
            rows,
            row_starts,
            directions,
            ..
        } = out;
        for (t, term) in self.bone_terms.iter().enumerate() {
            if self.hosted_terms.contains(&Some(t)) {
                continue;
            }
            let Some(r) = self.direction_rows(t, at, rows, row_starts, directions) else {
                continue;
            };
            for (i, (&(a, _, _), &ja)) in term.unknowns.iter().zip(directions.iter()).enumerate() {
                g[a] += ja * r * inv_n;
                let Some(h_row) = h.get_mut(a * m..(a + 1) * m) else {
                    continue;
                };
                for (&(b, _, _), &jb) in term.unknowns[i..].iter().zip(&directions[i..]) {
                    h_row[b] += ja * jb * inv_n;
                }
            }
        }
    }

    /// The change of a group's rotation from its captured one, degrees.
    fn change_deg(&self, group: &Group<'_>, locals: &LocalRotations) -> f32 {
        let rotation = locals
            .of_group(group.bone)
            .map_or(Mat3::IDENTITY, |l| l.matrix);
        rotation_angle_deg(group.captured_inverse * rotation)
    }

    /// A group's rotation at `channels` (`C · M · C⁻¹` of its bone, or the root's).
    fn rotation_of(&self, group: &Group<'_>, channels: &[f32]) -> Mat3 {
        self.local_of(group, channels).matrix
    }

    /// A group's local rotation at `channels`, with its channels' axes.
    fn local_of(&self, group: &Group<'_>, channels: &[f32]) -> LocalRotation {
        let skeleton = self.pose.skeleton;
        match group.bone {
            None => root_local(skeleton, &self.frames, channels),
            Some(b) => bone_local(skeleton, &self.frames, &self.starts, b, channels),
        }
    }

    /// Whether a group's rotation turned more than the largest change from its captured one:
    /// `cos θ = (trace − 1) / 2` of `M_captured⁻¹ · M`, compared without an inverse cosine.
    fn beyond_largest_change(&self, group: &Group<'_>, rotation: Mat3) -> bool {
        let turn = group.captured_inverse * rotation;
        let cos = 0.5 * (turn.x_axis.x + turn.y_axis.y + turn.z_axis.z - 1.0);
        cos < self.cos_max_change
    }

    /// Projects a step onto the ranges, group by group (see the module docs of
    /// [`super`]): `previous` is the last accepted state, which lies inside them. `locals`
    /// holds the local rotations at `previous` and comes back with those at `next`.
    fn constrain(&self, previous: &[f32], next: &mut [f32], locals: &mut LocalRotations) {
        let captured = self.pose.channels;
        for group in &self.groups {
            let channels = || {
                self.unknowns[group.unknowns.clone()]
                    .iter()
                    .map(|u| u.channel)
            };
            if let Some(Range::Hinge { min, max }) = group.range {
                for ch in channels() {
                    next[ch] = next[ch].clamp(*min, *max);
                }
            }
            let mut local = self.local_of(group, next);
            if self.beyond_largest_change(group, local.matrix) {
                let mut step = [(0usize, 0.0f32); 3];
                let count = group.unknowns.len().min(3);
                for (slot, ch) in step.iter_mut().zip(channels()) {
                    *slot = (ch, next[ch] - captured[ch]);
                }
                let (mut inside, mut outside) = (0.0f32, 1.0f32);
                for _ in 0..PULL_BACK_STEPS {
                    let mid = 0.5 * (inside + outside);
                    for &(ch, d) in &step[..count] {
                        next[ch] = captured[ch] + mid * d;
                    }
                    if self.beyond_largest_change(group, self.rotation_of(group, next)) {
                        outside = mid;
                    } else {
                        inside = mid;
                    }
                }
                for &(ch, d) in &step[..count] {
                    next[ch] = captured[ch] + inside * d;
                }
                local = self.local_of(group, next);
            }
            if let (Some(range @ Range::Ball { .. }), Some(b)) = (group.range, group.bone)
                && !range.allows_rotation(local.matrix, self.pose.skeleton.bones[b].direction)
            {
                // Back to `previous`, whose rotation `locals` still holds.
                for ch in channels() {
                    next[ch] = previous[ch];
                }
                continue;
            }
            if let Some(slot) = locals.of_group_mut(group.bone) {
                *slot = local;
            }
        }
    }
}

/// Solves the damped normal equations `(H + μ·(diag H + ε)) δ = −g` by Cholesky, factoring
/// only each row's envelope: the columns from its first nonzero to the diagonal.
///
/// Two unknowns are coupled only when one bone lies on the other's path to a placed joint, so
/// `H` has the shape of the skeleton's tree. With children before parents ([`Problem::new`]'s
/// order), nothing fills in outside the envelopes, and a leg's rows never touch an arm's. The
/// answer does not depend on the order; the work does.
struct StepSolver {
    /// The damped `H`, factored in place into `L` (row-major, lower triangle).
    factor: Vec<f64>,
    /// Each row's first nonzero column in `H` (so in `L`).
    first: Vec<usize>,
    /// `1 / L[j][j]`: a multiplication waits less than a division, and every entry of a row
    /// waits on the one before it.
    inverse_diagonal: Vec<f64>,
    /// The right-hand side, then the step.
    step: Vec<f64>,
}

impl StepSolver {
    /// A solver for systems whose row `i` has no nonzero before column `first[i]` (at most
    /// `i`); `first.len()` unknowns.
    fn new(first: Vec<usize>) -> StepSolver {
        let m = first.len();
        let first = first
            .into_iter()
            .enumerate()
            .map(|(i, f)| f.min(i))
            .collect();
        StepSolver {
            factor: vec![0.0; m * m],
            first,
            inverse_diagonal: vec![0.0; m],
            step: vec![0.0; m],
        }
    }

    /// The step for `h` (`m × m`, row-major, symmetric, no nonzero before `first` in any row)
    /// and `g` at `damping`; `None` when the damped matrix is not positive definite or the step
    /// is not finite.
    fn solve(&mut self, h: &[f64], g: &[f64], damping: f64) -> Option<&[f64]> {
        let m = self.first.len();
        if h.len() != m * m || g.len() != m {
            return None;
        }
        // The damped lower envelope of H. A row's entries before its first nonzero are zero in
        // L as well.
        for i in 0..m {
            let fi = self.first[i];
            let row = &mut self.factor[i * m..(i + 1) * m];
            row[fi..=i].copy_from_slice(&h[i * m + fi..=i * m + i]);
            row[i] += damping * (h[i * m + i] + 1e-9);
        }
        // L·Lᵀ, column by column: the entries of one column are independent of each other, so
        // their sums overlap, where along a row each entry waits on the one before it. Every
        // entry is the same sum, in the same order, as row by row.
        for j in 0..m {
            let fj = self.first[j];
            let (done, rest) = self.factor.split_at_mut((j + 1) * m);
            let row_j = &mut done[j * m..];
            let d = row_j[j] - dot(&row_j[fj..j], &row_j[fj..j]);
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            row_j[j] = d.sqrt();
            let inverse = 1.0 / row_j[j];
            self.inverse_diagonal[j] = inverse;
            let row_j = &done[j * m..];
            for (below, row) in rest.chunks_exact_mut(m).enumerate() {
                let fi = self.first[j + 1 + below];
                if fi > j {
                    continue;
                }
                let from = fi.max(fj);
                row[j] = (row[j] - dot(&row[from..j], &row_j[from..j])) * inverse;
            }
        }
        // L·y = −g, then Lᵀ·x = y, both in place.
        for i in 0..m {
            let row = &self.factor[i * m..(i + 1) * m];
            let fi = self.first[i];
            let v = -g[i] - dot(&row[fi..i], &self.step[fi..i]);
            self.step[i] = v * self.inverse_diagonal[i];
        }
        for i in (0..m).rev() {
            let row = &self.factor[i * m..(i + 1) * m];
            let x = self.step[i] * self.inverse_diagonal[i];
            self.step[i] = x;
            let fi = self.first[i];
            for (y, l) in self.step[fi..i].iter_mut().zip(&row[fi..i]) {
                *y -= l * x;
            }
        }
        self.step
            .iter()
            .all(|v| v.is_finite())
            .then_some(&self.step[..])
    }
}

/// `Σ aᵢ·bᵢ`, in order.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The refined pose, or `None` when nothing the sketch places can move.
pub(super) fn solve(
    pose: &CapturedPose<'_>,
    view: View,
    sketch: &Sketch,
    options: &RefineOptions,
) -> Option<RefinedPose> {
    let (problem, captured, locals) = Problem::new(pose, view, sketch, options)?;
    if problem.unknowns.is_empty() {
        return None;
    }
    let mut current = pose.channels.to_vec();
    let mut state = problem.evaluate_kinematics(captured, locals, &current)?;
    let mut damping = INITIAL_DAMPING;
    let mut iterations = 0;
    let mut steps = StepSolver::new(problem.first_coupled());
    let mut normal = NormalEquations::default();
    for _ in 0..options.max_iterations {
        iterations += 1;
        problem.normal_equations(&current, &state, &mut normal);
        let mut improvement = None;
        for _ in 0..MAX_DAMPING_TRIES {
            let Some(delta) = steps.solve(&normal.h, &normal.g, damping) else {
                damping *= 10.0;
                continue;
            };
            let mut trial = current.clone();
            for (u, d) in problem.unknowns.iter().zip(delta) {
                trial[u.channel] += *d as f32;
            }
            let mut locals = state.locals.clone();
            problem.constrain(&current, &mut trial, &mut locals);
            if let Some(next) = problem.evaluate(&trial, locals)
                && next.cost < state.cost
            {
                improvement = Some((state.cost - next.cost) / state.cost.max(f32::MIN_POSITIVE));
                current = trial;
                state = next;
                damping = (damping / 3.0).max(1e-9);
                break;
            }
            damping *= 4.0;
        }
        if improvement.is_none_or(|i| i < MIN_RELATIVE_IMPROVEMENT) {
            break;
        }
    }
    let changes: Vec<f32> = problem
        .groups
        .iter()
        .map(|g| problem.change_deg(g, &state.locals))
        .collect();
    // The final state has every joint's path posed, and its fit to the sketch.
    let kin = &state.kinematics;
    let joints: [Vec3; JOINT_COUNT] =
        std::array::from_fn(|j| problem.turn * (problem.site(kin, j) - kin.root));
    let fit_error = state.residuals.iter().map(|r| r.length()).sum::<f32>()
        / state.residuals.len().max(1) as f32;
    let mut refined = RefinedPose {
        channels: current,
        joints,
        fit_error,
        overlay: problem.targets.to_sketch(state.similarity),
        max_change_deg: 0.0,
        mean_change_deg: 0.0,
        changes: Vec::new(),
        iterations: 0,
    };
    refined.max_change_deg = changes.iter().copied().fold(0.0, f32::max);
    refined.mean_change_deg = changes.iter().sum::<f32>() / changes.len().max(1) as f32;
    refined.changes = problem
        .groups
        .iter()
        .zip(&changes)
        .map(|(g, &change_deg)| BoneChange {
            bone: g.bone.and_then(|b| u16::try_from(b).ok()),
            change_deg,
        })
        .collect();
    refined.iterations = iterations;
    Some(refined)
}

/// A pose at `channels`, with its joints and its fit to the sketch, and no change counted.
fn measured(
    pose: &CapturedPose<'_>,
    view: View,
    sketch: &Sketch,
    channels: Vec<f32>,
) -> RefinedPose {
    let posed = pose.skeleton.pose(&channels);
    let joints = normalised_joints(pose.skeleton, &posed, pose.yaw);
    let camera = view.camera();
    let projected = joints.map(|j| camera.project(j));
    let fit = Targets::of(sketch).and_then(|t| {
        let (similarity, residuals) = t.fit(&projected)?;
        let error = residuals.iter().map(|r| r.length()).sum::<f32>() / residuals.len() as f32;
        Some((t.to_sketch(similarity), error))
    });
    let (overlay, fit_error) = fit.unwrap_or((Similarity::IDENTITY, 0.0));
    RefinedPose {
        channels,
        joints,
        fit_error,
        overlay,
        max_change_deg: 0.0,
        mean_change_deg: 0.0,
        changes: Vec::new(),
        iterations: 0,
    }
}

/// The captured pose, measured against the sketch.
pub(super) fn captured(pose: &CapturedPose<'_>, view: View, sketch: &Sketch) -> RefinedPose {
    measured(pose, view, sketch, pose.channels.to_vec())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::synthetic::stick_skeleton;

    /// The stick skeleton, its channel starts and axis frames, and channel values spread over
    /// `±modulus / 2 · scale` by `i · step`.
    fn stick_pose(
        step: usize,
        modulus: usize,
        scale: f32,
    ) -> (Skeleton, Vec<usize>, Frames, Vec<f32>) {
        let skeleton = stick_skeleton();
        let starts = skeleton.bone_channel_starts();
        let frames = Frames::of(&skeleton, &[]);
        let channels: Vec<f32> = (0..skeleton.channel_count())
            .map(|i| ((i * step % modulus) as f32 - (modulus / 2) as f32) * scale)
            .collect();
        (skeleton, starts, frames, channels)
    }

    /// The analytic Jacobian agrees with central differences of the forward kinematics.
    #[test]
    fn channel_axes_match_finite_differences() {
        let (skeleton, starts, frames, channels) = stick_pose(37, 11, 0.09);
        let posed_at = |channels: &[f32]| {
            let locals = LocalRotations::of(&skeleton, &frames, &starts, &[], channels);
            kinematics(&skeleton, &starts, &[], channels, &locals)
        };
        let kin = posed_at(&channels);
        let posed = skeleton.pose(&channels);
        for (a, b) in kin.end.iter().zip(&posed.bone_end) {
            assert!(a.abs_diff_eq(*b, 1e-5), "{a} {b}");
        }
        let h = 1e-3f32;
        for (b, bone) in skeleton.bones.iter().enumerate() {
            let mut slot = 0;
            for (k, dof) in bone.dofs.iter().enumerate() {
                if !dof.is_rotation() {
                    continue;
                }
                let ch = starts[b] + k;
                let mut plus = channels.clone();
                plus[ch] += h;
                let mut minus = channels.clone();
                minus[ch] -= h;
                let p = posed_at(&plus);
                let m = posed_at(&minus);
                // Every bone below (and this one's end) moves by ω × (x − start).
                for (e, end) in kin.end.iter().enumerate() {
                    let numeric = (p.end[e] - m.end[e]) / (2.0 * h);
                    let below = {
                        let mut at = Some(e);
                        let mut found = false;
                        while let Some(i) = at {
                            if i == b {
                                found = true;
                                break;
                            }
                            at = skeleton.bones[i].parent.map(usize::from);
                        }
                        found
                    };
                    let analytic = if below {
                        kin.axes[b][slot].cross(*end - kin.start[b])
                    } else {
                        Vec3::ZERO
                    };
                    assert!(
                        numeric.abs_diff_eq(analytic, 2e-3),
                        "bone {} slot {slot} end {e}: {numeric} vs {analytic}",
                        bone.name
                    );
                }
                slot += 1;
            }
        }
    }

    /// Each bone's local rotation is the skeleton's own, bit for bit: the ranges were measured
    /// with that one, and the solver judges its steps with this one.
    #[test]
    fn local_rotations_are_the_skeletons_own() {
        let (skeleton, starts, frames, channels) = stick_pose(53, 17, 0.13);
        let mut three = 0;
        for (b, bone) in skeleton.bones.iter().enumerate() {
            let values = &channels[starts[b]..starts[b] + bone.dofs.len()];
            let own = bone.local_rotation_in(frames.bones[b], values);
            let local = bone_local(&skeleton, &frames, &starts, b, &channels);
            assert_eq!(local.matrix, own, "bone {}", bone.name);
            three += usize::from(bone.rotation_count() == 3);
        }
        assert!(three > 0);
    }

    /// The joints' paths as bits are `Skeleton::joint_path`, joint by joint.
    #[test]
    fn joint_paths_are_the_skeletons_own() {
        let skeleton = stick_skeleton();
        let paths = joint_paths(&skeleton);
        for j in 0..JOINT_COUNT {
            let on: Vec<bool> = paths.iter().map(|bits| (bits >> j) & 1 == 1).collect();
            assert_eq!(on, skeleton.joint_path(j), "joint {j}");
        }
        assert!(paths.iter().any(|&bits| bits.count_ones() > 1));
    }

    /// Calls `f` with pose `id` of a small synthetic database, as the refinement takes it.
    fn with_stored_pose<T>(id: u32, f: impl FnOnce(&CapturedPose<'_>) -> T) -> T {
        let db = crate::synthetic::random_database(50, 3);
        let skeleton = db.skeleton_of(id).unwrap();
        let channels = db.channels(id).unwrap();
        let ranges = db.bone_ranges(id).unwrap();
        let pose = CapturedPose {
            skeleton,
            channels: &channels,
            yaw: db.pose(id).unwrap().yaw,
            ranges: &ranges,
        };
        f(&pose)
    }

    /// On a real problem (a stored pose against a sketch of it bent), the normal equations
    /// have no nonzero before the rows' envelopes, and the envelope solve is the dense one.
    #[test]
    fn the_envelopes_hold_every_coupling_of_a_real_problem() {
        with_stored_pose(7, |pose| {
            let (skeleton, channels, yaw) = (pose.skeleton, pose.channels.to_vec(), pose.yaw);
            let view = View::new(40.0, 15.0);
            let mut bent = channels.clone();
            for v in bent.iter_mut().skip(6).step_by(3) {
                *v += 0.2;
            }
            let joints = normalised_joints(skeleton, &skeleton.pose(&bent), yaw);
            let camera = view.camera();
            let sketch: Sketch = joints.map(|j| Some(camera.project(j) * 240.0));
            let options = RefineOptions::default();
            let (problem, captured, locals) = Problem::new(pose, view, &sketch, &options).unwrap();
            let state = problem
                .evaluate_kinematics(captured, locals, &channels)
                .unwrap();
            let mut normal = NormalEquations::default();
            problem.normal_equations(&channels, &state, &mut normal);
            let m = problem.unknowns.len();
            let first = problem.first_coupled();
            assert!(first.iter().enumerate().any(|(i, &f)| f > 0 && f < i));
            for (i, &f) in first.iter().enumerate() {
                for j in 0..f {
                    assert_eq!(normal.h[i * m + j], 0.0, "row {i} column {j}");
                }
            }
            let sparse = StepSolver::new(first)
                .solve(&normal.h, &normal.g, 1e-3)
                .unwrap()
                .to_vec();
            let dense = StepSolver::new(vec![0; m])
                .solve(&normal.h, &normal.g, 1e-3)
                .unwrap()
                .to_vec();
            let scale = dense.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!(scale > 0.0);
            for (a, b) in sparse.iter().zip(&dense) {
                assert!((a - b).abs() <= 1e-9 * scale, "{a} against {b}");
            }
        });
    }

    /// The normal equations' right-hand side is half the cost's gradient with the similarity
    /// held: the cost is summed here from its definition (the 2D error of the placed joints,
    /// their depths, the drawn bones' directions and the pull), on a sketch whose bones are
    /// drawn too long and too short, so that every term has a residual.
    #[test]
    fn the_gradient_is_the_costs_own() {
        with_stored_pose(11, |pose| {
            let (skeleton, channels, yaw) = (pose.skeleton, pose.channels.to_vec(), pose.yaw);
            let view = View::new(-70.0, 20.0);
            let mut bent = channels.clone();
            for v in bent.iter_mut().skip(6).step_by(2) {
                *v -= 0.15;
            }
            let mut joints = normalised_joints(skeleton, &skeleton.pose(&bent), yaw);
            for (k, &(parent, child)) in STICK_BONES.iter().enumerate() {
                // Bones drawn from 20 % short to 20 % long.
                let factor = 0.8 + 0.05 * k as f32;
                joints[child.index()] = joints[parent.index()]
                    + (joints[child.index()] - joints[parent.index()]) * factor;
            }
            let camera = view.camera();
            let sketch: Sketch = joints.map(|j| Some(camera.project(j) * 240.0));
            let options = RefineOptions {
                pull_weight: 0.05,
                depth_weight: 0.7,
                direction_weight: 1.3,
                ..RefineOptions::default()
            };
            let (mut problem, _, _) = Problem::new(pose, view, &sketch, &options).unwrap();
            assert_eq!(problem.bone_terms.len(), STICK_BONES.len());
            // Move away from the captured pose, so that the pull has a gradient as well.
            let mut start = channels.clone();
            for u in &problem.unknowns {
                start[u.channel] += 0.03;
            }
            let locals = LocalRotations::of(
                skeleton,
                &problem.frames,
                &problem.starts,
                &problem.needed,
                &start,
            );
            let state = problem.evaluate(&start, locals).unwrap();
            let similarity = state.similarity;
            let mut normal = NormalEquations::default();
            problem.normal_equations(&start, &state, &mut normal);
            // Every term rides with a target here; each on its own gives the same equations.
            assert!((0..problem.bone_terms.len()).all(|t| problem.hosted_terms.contains(&Some(t))));
            let mut unhosted = NormalEquations::default();
            problem.hosted_terms.iter_mut().for_each(|t| *t = None);
            problem.normal_equations(&start, &state, &mut unhosted);
            let scale = normal.h.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (a, b) in normal
                .h
                .iter()
                .zip(&unhosted.h)
                .chain(normal.g.iter().zip(&unhosted.g))
            {
                assert!((a - b).abs() <= 1e-9 * scale, "{a} against {b}");
            }
            let cost_with_similarity = |channels: &[f32]| -> f64 {
                let locals = LocalRotations::of(
                    skeleton,
                    &problem.frames,
                    &problem.starts,
                    &problem.needed,
                    channels,
                );
                let kin = kinematics(
                    skeleton,
                    &problem.starts,
                    &problem.needed,
                    channels,
                    &locals,
                );
                let targets = &problem.targets;
                let at =
                    |k: usize| problem.turn * (problem.site(&kin, targets.joints[k]) - kin.root);
                let on_sketch =
                    |k: usize| similarity.apply(problem.camera.project(at(k))).as_dvec2();
                let n = targets.joints.len();
                let mut data = 0.0f64;
                for k in 0..n {
                    data += (on_sketch(k) - targets.points[k].as_dvec2()).length_squared();
                    let depth = f64::from(problem.camera.depth(at(k)) - problem.captured_depths[k]);
                    data += f64::from(options.depth_weight)
                        * (f64::from(similarity.scale()) * depth).powi(2);
                }
                for term in &problem.bone_terms {
                    let bone = on_sketch(term.child) - on_sketch(term.parent);
                    let drawn =
                        (targets.points[term.child] - targets.points[term.parent]).as_dvec2();
                    let turned = bone.normalize() * drawn.length() - drawn;
                    data += f64::from(options.direction_weight) * turned.length_squared();
                }
                let pull: f64 = problem
                    .unknowns
                    .iter()
                    .map(|u| f64::from(channels[u.channel] - pose.channels[u.channel]).powi(2))
                    .sum();
                data / n as f64 + f64::from(options.pull_weight) * pull
            };
            assert!(
                (cost_with_similarity(&start) - f64::from(state.cost)).abs()
                    <= 1e-4 * f64::from(state.cost),
                "the cost summed here is the solver's"
            );
            let largest = normal.g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!(largest > 1e-3, "{largest}");
            let h = 2e-3f32;
            for (a, u) in problem.unknowns.iter().enumerate() {
                let mut plus = start.clone();
                plus[u.channel] += h;
                let mut minus = start.clone();
                minus[u.channel] -= h;
                let numeric = (cost_with_similarity(&plus) - cost_with_similarity(&minus))
                    / (4.0 * f64::from(h));
                assert!(
                    (numeric - normal.g[a]).abs() <= 0.01 * largest,
                    "unknown {a} (channel {}): {numeric} against {}",
                    u.channel,
                    normal.g[a]
                );
            }
        });
    }

    /// Each row's first nonzero column, read off a matrix.
    fn first_nonzeros(h: &[f64], m: usize) -> Vec<usize> {
        (0..m)
            .map(|i| (0..i).find(|&j| h[i * m + j] != 0.0).unwrap_or(i))
            .collect()
    }

    #[test]
    fn the_damped_step_solves_a_small_system() {
        let h = [4.0, 1.0, 1.0, 3.0];
        let g = [1.0, 2.0];
        let x = StepSolver::new(vec![0, 0])
            .solve(&h, &g, 0.0)
            .unwrap()
            .to_vec();
        // H x = -g.
        assert!((4.0 * x[0] + x[1] + 1.0).abs() < 1e-12);
        assert!((x[0] + 3.0 * x[1] + 2.0).abs() < 1e-12);
        assert!(
            StepSolver::new(vec![0])
                .solve(&[-1.0], &[1.0], 0.0)
                .is_none()
        );
        assert!(
            StepSolver::new(vec![0])
                .solve(&[f64::NAN], &[1.0], 0.0)
                .is_none()
        );
        assert!(StepSolver::new(vec![0]).solve(&h, &g, 0.0).is_none());
    }

    /// The envelope factorisation solves tree-shaped systems (as the skeleton couples its
    /// unknowns), with the damping added, in any order of the unknowns: children first, as
    /// the solver lists them, parents first, and mixed.
    #[test]
    fn the_sparse_step_solves_tree_shaped_systems_in_any_order() {
        // Unknown 0 and 1 are a root and a spine, 2–3 and 4–5 two limbs on the spine, 6 a limb
        // on the root; every coupling that a path from the root allows is filled.
        let parent = [None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(0)];
        let m = parent.len();
        let ancestors = |mut u: usize| {
            let mut on = vec![false; m];
            loop {
                on[u] = true;
                match parent[u] {
                    Some(p) => u = p,
                    None => return on,
                }
            }
        };
        let mut rng = crate::synthetic::SplitMix64::new(5);
        let mut h = vec![0.0f64; m * m];
        for a in 0..m {
            for b in 0..a {
                if ancestors(a)[b] {
                    let v = f64::from(rng.range(-0.5, 0.5));
                    h[a * m + b] = v;
                    h[b * m + a] = v;
                }
            }
            h[a * m + a] = 2.0 + f64::from(rng.next_f32());
        }
        let g: Vec<f64> = (0..m).map(|_| f64::from(rng.range(-0.5, 0.5))).collect();
        let damping = 0.25;
        let orders: [Vec<usize>; 3] = [
            (0..m).rev().collect(),
            (0..m).collect(),
            vec![3, 0, 5, 1, 6, 2, 4],
        ];
        for order in orders {
            // Unknown `order[p]` at place `p`.
            let hp: Vec<f64> = (0..m * m)
                .map(|k| h[order[k / m] * m + order[k % m]])
                .collect();
            let gp: Vec<f64> = order.iter().map(|&a| g[a]).collect();
            let x = StepSolver::new(first_nonzeros(&hp, m))
                .solve(&hp, &gp, damping)
                .unwrap()
                .to_vec();
            for p in 0..m {
                let lhs: f64 = (0..m)
                    .map(|q| {
                        let damped = if p == q {
                            damping * (hp[p * m + p] + 1e-9)
                        } else {
                            0.0
                        };
                        (hp[p * m + q] + damped) * x[q]
                    })
                    .sum();
                assert!(
                    (lhs + gp[p]).abs() < 1e-12,
                    "order {order:?} row {p}: {lhs}"
                );
            }
            // A row's envelope that starts too late leaves out a coupling: the step is wrong.
            let mut short = first_nonzeros(&hp, m);
            if let Some(p) = (0..m).find(|&p| short[p] < p) {
                short[p] += 1;
                let y = StepSolver::new(short)
                    .solve(&hp, &gp, damping)
                    .unwrap()
                    .to_vec();
                assert!(x.iter().zip(&y).any(|(a, b)| (a - b).abs() > 1e-9));
            }
        }
    }
}
