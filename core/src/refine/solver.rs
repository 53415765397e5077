//! The solver of [`super::refine`]: forward kinematics that also gives every solved channel's
//! axis in the world, and Levenberg–Marquardt steps projected onto the joint ranges.

use super::{BoneChange, CapturedPose, RefineOptions, RefinedPose};
use crate::align::{Similarity, fit_similarity};
use crate::joints::JOINT_COUNT;
use crate::query::{Sketch, sketch_scale};
use crate::ranges::Range;
use crate::skeleton::{Axis, JointSite, Skeleton, normalised_joints, unturn};
use crate::view::{Camera, View};
use glam::{Mat3, Quat, Vec2, Vec3};

/// Tries of a larger damping before an iteration gives up.
const MAX_DAMPING_TRIES: u32 = 8;
/// The damping the solver starts with, relative to the normal matrix's diagonal.
const INITIAL_DAMPING: f64 = 1e-3;
/// An iteration that improves the objective by less than this share stops the solver.
const MIN_RELATIVE_IMPROVEMENT: f32 = 1e-3;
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

/// `C · M · C⁻¹` of rotations `angles` about `axes` (first applied first) in the frame `c`, and
/// each rotation's axis in the parent's frame: `C · R_n ⋯ R_{j+1} · e_j` for rotation `j`.
fn rotation_with_axes(c: Mat3, axes: &[Axis], angles: &[f32]) -> (Mat3, [Vec3; 3]) {
    let mut world_axes = [Vec3::ZERO; 3];
    let mut after = Mat3::IDENTITY;
    for j in (0..axes.len().min(3)).rev() {
        world_axes[j] = c * (after * axes[j].unit());
        after *= axes[j].rotation(angles[j]);
    }
    // `after` is now R_n ⋯ R_1 = M.
    (c * after * c.transpose(), world_axes)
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

/// The root's rotation `C · M · C⁻¹` from its channel values.
fn root_rotation(skeleton: &Skeleton, channels: &[f32]) -> Mat3 {
    let values = channels.get(..skeleton.root.order.len()).unwrap_or(&[]);
    let (axes, angles, n) = rotations_of(skeleton.root.order.iter().copied(), values);
    let c = skeleton.root.axis.rotation(skeleton.root.orientation);
    rotation_with_axes(c, &axes[..n], &angles[..n]).0
}

/// Forward kinematics by [`Skeleton::pose`]'s convention, with the channels' world axes, of the
/// bones `needed` says (all when it is empty; the others keep their start as their end).
fn kinematics(
    skeleton: &Skeleton,
    starts: &[usize],
    needed: &[bool],
    channels: &[f32],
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
    let (axes, angles, n) = rotations_of(skeleton.root.order.iter().copied(), root_values);
    let root_c = skeleton.root.axis.rotation(skeleton.root.orientation);
    let (root_global, root_axes) = rotation_with_axes(root_c, &axes[..n], &angles[..n]);
    let root = skeleton.root.position + translation;
    let count = skeleton.bones.len();
    let mut kin = Kinematics {
        root,
        root_axes,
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
        let (axes, angles, n) = rotations_of(bone.dofs.iter().copied(), values);
        let c = bone.axis_order.rotation(bone.axis);
        let (local, local_axes) = rotation_with_axes(c, &axes[..n], &angles[..n]);
        let (parent_global, start) = match bone.parent {
            Some(p) if (p as usize) < i => (global[p as usize], kin.end[p as usize]),
            _ => (root_global, root),
        };
        let g = parent_global * local;
        kin.end.push(start + g * (bone.direction * length + offset));
        kin.start.push(start);
        kin.axes.push(local_axes.map(|a| parent_global * a));
        global.push(g);
    }
    kin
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
    /// `cos` of the largest change.
    cos_max_change: f32,
}

/// The state at one set of channel values.
struct Evaluated {
    residuals: Vec<Vec2>,
    /// `√depth_weight · scale · (depth − captured depth)` of each target.
    depth_residuals: Vec<f32>,
    similarity: Similarity,
    cost: f32,
    kinematics: Kinematics,
}

impl<'a> Problem<'a> {
    fn new(
        pose: &'a CapturedPose<'a>,
        view: View,
        sketch: &Sketch,
        options: &'a RefineOptions,
    ) -> Option<(Problem<'a>, Kinematics)> {
        let skeleton = pose.skeleton;
        let targets = Targets::of(sketch)?;
        let starts = skeleton.bone_channel_starts();
        // The bones on the path of each target's site.
        let bone_count = skeleton.bones.len();
        // Every joint's path, placed or not: the final state's kinematics gives all ten joints.
        let all_chains: Vec<Vec<bool>> = (0..JOINT_COUNT).map(|j| skeleton.joint_path(j)).collect();
        let chains: Vec<&Vec<bool>> = targets.joints.iter().map(|&j| &all_chains[j]).collect();
        let mut unknowns = Vec::new();
        let mut groups = Vec::new();
        // The root's orientation.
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
                captured_inverse: root_rotation(skeleton, pose.channels).transpose(),
            });
        }
        for (b, bone) in skeleton.bones.iter().enumerate() {
            if !chains.iter().any(|chain| chain[b]) || bone.rotation_count() == 0 {
                continue;
            }
            let range = pose.ranges.get(b).copied().flatten();
            let start = starts[b];
            let values = pose.channels.get(start..start + bone.dofs.len())?;
            let local = bone.local_rotation(values);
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
        let needed: Vec<bool> = (0..bone_count)
            .map(|b| all_chains.iter().any(|chain| chain[b]))
            .collect();
        let affects: Vec<Vec<bool>> = unknowns
            .iter()
            .map(|u| {
                chains
                    .iter()
                    .map(|chain| u.bone.is_none_or(|b| chain[b]))
                    .collect()
            })
            .collect();
        let target_unknowns = (0..targets.joints.len())
            .map(|k| (0..unknowns.len()).filter(|&u| affects[u][k]).collect())
            .collect();
        let mut problem = Problem {
            pose,
            options,
            starts,
            camera: view.camera(),
            turn: unturn(pose.yaw),
            targets,
            unknowns,
            groups,
            captured_depths: Vec::new(),
            needed,
            target_unknowns,
            cos_max_change: options.max_change_deg.to_radians().cos(),
        };
        let captured = kinematics(skeleton, &problem.starts, &problem.needed, pose.channels);
        problem.captured_depths = problem.depths(&captured);
        Some((problem, captured))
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

    fn evaluate(&self, channels: &[f32]) -> Option<Evaluated> {
        let kinematics = kinematics(self.pose.skeleton, &self.starts, &self.needed, channels);
        self.evaluate_kinematics(kinematics, channels)
    }

    /// [`evaluate`](Self::evaluate) with the kinematics of `channels` already computed.
    fn evaluate_kinematics(&self, kinematics: Kinematics, channels: &[f32]) -> Option<Evaluated> {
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
        let data = (residuals.iter().map(|r| r.length_squared()).sum::<f32>()
            + depth_residuals.iter().map(|r| r * r).sum::<f32>())
            / residuals.len() as f32;
        let cost = data + self.pull(channels);
        cost.is_finite().then_some(Evaluated {
            residuals,
            depth_residuals,
            similarity,
            cost,
            kinematics,
        })
    }

    /// The normal equations `H = JᵀJ / n + w·I`, `g = Jᵀr / n + w·(θ − θ₀)` at `at`, summed
    /// target by target over the unknowns that move it (a wrist does not depend on a knee).
    fn normal_equations(&self, channels: &[f32], at: &Evaluated) -> (Vec<f64>, Vec<f64>) {
        let m = self.unknowns.len();
        let n = self.targets.joints.len();
        let kin = &at.kinematics;
        let (c, s) = (at.similarity.c, at.similarity.s);
        let depth_factor = self.options.depth_weight.sqrt() * at.similarity.scale();
        let inv_n = 1.0 / n as f64;
        let mut h = vec![0.0f64; m * m];
        let mut g = vec![0.0f64; m];
        // The target's three rows (2D residual and depth) for each unknown that moves it.
        let mut rows: Vec<[f64; 3]> = Vec::with_capacity(m);
        for (k, &joint) in self.targets.joints.iter().enumerate() {
            let site = self.site(kin, joint);
            let list = &self.target_unknowns[k];
            rows.clear();
            for &u in list {
                let unknown = &self.unknowns[u];
                let (axis, pivot) = match unknown.bone {
                    None => (kin.root_axes[unknown.slot], kin.root),
                    Some(b) => (kin.axes[b][unknown.slot], kin.start[b]),
                };
                let moved = self.turn * axis.cross(site - pivot);
                let d = self.camera.project(moved);
                rows.push([
                    f64::from(c * d.x - s * d.y),
                    f64::from(s * d.x + c * d.y),
                    f64::from(depth_factor * self.camera.depth(moved)),
                ]);
            }
            let r = at.residuals[k];
            let residual = [
                f64::from(r.x),
                f64::from(r.y),
                f64::from(at.depth_residuals[k]),
            ];
            for (i, &a) in list.iter().enumerate() {
                let ja = rows[i];
                g[a] += (ja[0] * residual[0] + ja[1] * residual[1] + ja[2] * residual[2]) * inv_n;
                for (jb, &b) in rows[i..].iter().zip(&list[i..]) {
                    h[a * m + b] += (ja[0] * jb[0] + ja[1] * jb[1] + ja[2] * jb[2]) * inv_n;
                }
            }
        }
        let w = f64::from(self.options.pull_weight);
        for a in 0..m {
            for b in 0..a {
                h[a * m + b] = h[b * m + a];
            }
            h[a * m + a] += w;
            let u = self.unknowns[a].channel;
            g[a] += w * f64::from(channels[u] - self.pose.channels[u]);
        }
        (h, g)
    }

    /// The change of a group's rotation from its captured one, degrees.
    fn change_deg(&self, group: &Group<'_>, channels: &[f32]) -> f32 {
        rotation_angle_deg(group.captured_inverse * self.rotation_of(group, channels))
    }

    /// A group's rotation at `channels` (`C · M · C⁻¹` of its bone, or the root's).
    fn rotation_of(&self, group: &Group<'_>, channels: &[f32]) -> Mat3 {
        let skeleton = self.pose.skeleton;
        match group.bone {
            None => root_rotation(skeleton, channels),
            Some(b) => {
                let bone = &skeleton.bones[b];
                bone.local_rotation(&channels[self.starts[b]..self.starts[b] + bone.dofs.len()])
            }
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
    /// [`super`]): `previous` is the last accepted state, which lies inside them.
    fn constrain(&self, previous: &[f32], next: &mut [f32]) {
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
            let mut rotation = self.rotation_of(group, next);
            if self.beyond_largest_change(group, rotation) {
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
                rotation = self.rotation_of(group, next);
            }
            if let (Some(range @ Range::Ball { .. }), Some(b)) = (group.range, group.bone)
                && !range.allows_rotation(rotation, self.pose.skeleton.bones[b].direction)
            {
                for ch in channels() {
                    next[ch] = previous[ch];
                }
            }
        }
    }
}

/// Solves `(H + μ·(diag H + ε)) δ = −g` by Cholesky; `None` when not positive definite.
fn damped_step(h: &[f64], g: &[f64], damping: f64) -> Option<Vec<f64>> {
    let m = g.len();
    let mut l = h.to_vec();
    for a in 0..m {
        l[a * m + a] += damping * (h[a * m + a] + 1e-9);
    }
    for j in 0..m {
        let mut d = l[j * m + j];
        for k in 0..j {
            d -= l[j * m + k] * l[j * m + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        l[j * m + j] = d;
        for i in j + 1..m {
            let mut v = l[i * m + j];
            for k in 0..j {
                v -= l[i * m + k] * l[j * m + k];
            }
            l[i * m + j] = v / d;
        }
    }
    let mut y = vec![0.0f64; m];
    for i in 0..m {
        let mut v = -g[i];
        for k in 0..i {
            v -= l[i * m + k] * y[k];
        }
        y[i] = v / l[i * m + i];
    }
    for i in (0..m).rev() {
        let mut v = y[i];
        for k in i + 1..m {
            v -= l[k * m + i] * y[k];
        }
        y[i] = v / l[i * m + i];
    }
    y.iter().all(|v| v.is_finite()).then_some(y)
}

/// The refined pose, or `None` when nothing the sketch places can move.
pub(super) fn solve(
    pose: &CapturedPose<'_>,
    view: View,
    sketch: &Sketch,
    options: &RefineOptions,
) -> Option<RefinedPose> {
    let (problem, captured) = Problem::new(pose, view, sketch, options)?;
    if problem.unknowns.is_empty() {
        return None;
    }
    let mut current = pose.channels.to_vec();
    let mut state = problem.evaluate_kinematics(captured, &current)?;
    let mut damping = INITIAL_DAMPING;
    let mut iterations = 0;
    for _ in 0..options.max_iterations {
        iterations += 1;
        let (h, g) = problem.normal_equations(&current, &state);
        let mut improvement = None;
        for _ in 0..MAX_DAMPING_TRIES {
            let Some(delta) = damped_step(&h, &g, damping) else {
                damping *= 10.0;
                continue;
            };
            let mut trial = current.clone();
            for (u, d) in problem.unknowns.iter().zip(&delta) {
                trial[u.channel] += *d as f32;
            }
            problem.constrain(&current, &mut trial);
            if let Some(next) = problem.evaluate(&trial)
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
        .map(|g| problem.change_deg(g, &current))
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

    /// The analytic Jacobian agrees with central differences of the forward kinematics.
    #[test]
    fn channel_axes_match_finite_differences() {
        let skeleton = stick_skeleton();
        let starts = skeleton.bone_channel_starts();
        let channels: Vec<f32> = (0..skeleton.channel_count())
            .map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.09)
            .collect();
        let kin = kinematics(&skeleton, &starts, &[], &channels);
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
                let p = kinematics(&skeleton, &starts, &[], &plus);
                let m = kinematics(&skeleton, &starts, &[], &minus);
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

    #[test]
    fn the_damped_step_solves_a_small_system() {
        let h = [4.0, 1.0, 1.0, 3.0];
        let g = [1.0, 2.0];
        let x = damped_step(&h, &g, 0.0).unwrap();
        // H x = -g.
        assert!((4.0 * x[0] + x[1] + 1.0).abs() < 1e-12);
        assert!((x[0] + 3.0 * x[1] + 2.0).abs() < 1e-12);
        assert!(damped_step(&[-1.0], &[1.0], 0.0).is_none());
    }
}
