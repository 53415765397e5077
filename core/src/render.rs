//! The thumbnail renderer: a pose from a view into an RGBA pixmap, off the GPU.
//!
//! Limbs are thick round-capped strokes with a darker outline, drawn back to front by depth and
//! slightly dimmed with distance; the figure's left is blue and its right is orange (as in many
//! drawing-doll tools), the spine grey; the ten major joints are marked. The figure is fitted and
//! centred in the image. Everything here is plain data and `tiny-skia`, so it runs on any thread
//! and makes the app's thumbnails and the PNG exports alike.

use crate::db::Database;
use crate::joints::{JOINT_COUNT, Joint, STICK_BONES, Side};
use crate::skeleton::{PosedSkeleton, Skeleton, normalised_joints, unturn};
use crate::view::{Camera, View};
use glam::{Vec2, Vec3};
use tiny_skia::{Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Largest image side the renderer accepts, pixels.
pub const MAX_SIDE_PX: u32 = 8192;

/// One limb: a capsule between two points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limb {
    /// Start, metres.
    pub start: Vec3,
    /// End, metres.
    pub end: Vec3,
    /// Thickness radius, metres.
    pub radius: f32,
    /// Side, for colour.
    pub side: Side,
}

/// A figure ready to draw: limbs, an optional head ball, and the ten major joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// The limbs.
    pub limbs: Vec<Limb>,
    /// Head centre and radius, metres.
    pub head: Option<(Vec3, f32)>,
    /// The major joints, by joint index.
    pub joints: [Vec3; JOINT_COUNT],
}

impl Figure {
    /// A stick figure from the ten joints alone.
    pub fn stick(joints: &[Vec3; JOINT_COUNT]) -> Figure {
        let limbs = STICK_BONES
            .iter()
            .map(|&(a, b)| {
                let side = if a.side() == Side::Centre {
                    b.side()
                } else {
                    a.side()
                };
                let radius = if (a, b) == (Joint::Neck, Joint::Pelvis) {
                    0.07
                } else {
                    0.045
                };
                Limb {
                    start: joints[a.index()],
                    end: joints[b.index()],
                    radius,
                    side: if (a, b) == (Joint::Neck, Joint::Pelvis) {
                        Side::Centre
                    } else {
                        side
                    },
                }
            })
            .collect();
        let neck = joints[Joint::Neck.index()];
        let up = (neck - joints[Joint::Pelvis.index()]).normalize_or(Vec3::Y);
        Figure {
            limbs,
            head: Some((neck + up * 0.2, 0.1)),
            joints: *joints,
        }
    }

    /// The whole skeleton as posed.
    pub fn from_skeleton(skeleton: &Skeleton, posed: &PosedSkeleton) -> Figure {
        let mut limbs = Vec::with_capacity(skeleton.bones.len());
        let mut head = None;
        for (i, bone) in skeleton.bones.iter().enumerate() {
            let (Some(&start), Some(&end)) = (posed.bone_start.get(i), posed.bone_end.get(i))
            else {
                continue;
            };
            if skeleton.head == Some(i as u16) {
                head = Some(((start + end) * 0.5, bone.radius.max(0.05)));
                continue;
            }
            if bone.radius > 0.0 && start.distance(end) > 1e-4 {
                limbs.push(Limb {
                    start,
                    end,
                    radius: bone.radius,
                    side: bone.side,
                });
            }
        }
        Figure {
            limbs,
            head,
            joints: skeleton.major_joints(posed),
        }
    }

    /// Pose `id` of a database: its whole skeleton when it has one, facing +z, pelvis at 0.
    pub fn of_pose(db: &Database, id: u32) -> Option<Figure> {
        let pose = db.pose(id)?;
        match (db.skeleton_of(id), db.posed_skeleton(id)) {
            (Some(skeleton), Some(posed)) => {
                let mut figure = Figure::from_skeleton(skeleton, &posed);
                // Use the stored joints so that thumbnails agree exactly with the features.
                figure.joints = *pose.joints;
                Some(figure)
            }
            _ => Some(Figure::stick(pose.joints)),
        }
    }

    /// Pose `id`'s skeleton with other channel values (radians, metres, in its channel order),
    /// such as a refined pose's ([`crate::refine::RefinedPose::channels`]): in the same frame
    /// as [`Figure::of_pose`] (the stored facing turn removed, pelvis at 0), so the pose's
    /// fitted view still applies. `None` without the pose or its skeleton, or when `channels`
    /// do not fit the skeleton.
    pub fn of_channels(db: &Database, id: u32, channels: &[f32]) -> Option<Figure> {
        let skeleton = db.skeleton_of(id)?;
        if channels.len() != skeleton.channel_count() {
            return None;
        }
        let yaw = db.pose(id)?.yaw;
        let posed = skeleton.pose(channels);
        // The placement of `Database::posed_skeleton`: the captured facing turn, never the
        // new pose's own, so that a refined pose is not turned again.
        let turn = unturn(yaw);
        let origin = posed.root;
        let place = |p: Vec3| turn * (p - origin);
        let placed = PosedSkeleton {
            root: Vec3::ZERO,
            bone_start: posed.bone_start.iter().map(|&p| place(p)).collect(),
            bone_end: posed.bone_end.iter().map(|&p| place(p)).collect(),
        };
        let mut figure = Figure::from_skeleton(skeleton, &placed);
        // The joints as the database and the refinement compute them (pelvis at 0).
        figure.joints = normalised_joints(skeleton, &posed, yaw);
        Some(figure)
    }

    fn points(&self) -> impl Iterator<Item = (Vec3, f32)> + '_ {
        self.limbs
            .iter()
            .flat_map(|l| [(l.start, l.radius), (l.end, l.radius)])
            .chain(self.head)
            .chain(self.joints.iter().map(|&j| (j, 0.03)))
    }
}

/// Colours and proportions of a rendering.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderStyle {
    /// Background, straight RGBA.
    pub background: [u8; 4],
    /// The figure's left side.
    pub left: [u8; 4],
    /// The figure's right side.
    pub right: [u8; 4],
    /// The spine and head.
    pub centre: [u8; 4],
    /// Limb outlines.
    pub outline: [u8; 4],
    /// Joint markers.
    pub joint: [u8; 4],
    /// Empty border around the figure, as a fraction of the smaller image side.
    pub margin_fraction: f32,
    /// Whether to mark the ten major joints.
    pub joint_markers: bool,
}

impl Default for RenderStyle {
    fn default() -> Self {
        RenderStyle {
            background: [246, 244, 240, 255],
            left: [66, 133, 220, 255],
            right: [236, 128, 52, 255],
            centre: [150, 150, 158, 255],
            outline: [40, 40, 48, 255],
            joint: [255, 255, 255, 255],
            margin_fraction: 0.08,
            joint_markers: true,
        }
    }
}

/// How world points land on the image: `pixel = offset + scale · screen(point)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Framing {
    /// The view's camera.
    pub camera: Camera,
    /// Pixels per metre.
    pub scale: f32,
    /// Pixel position of the screen origin.
    pub offset: Vec2,
}

impl Framing {
    /// The framing that fits and centres `figure` in `width_px` × `height_px`.
    pub fn fit(
        figure: &Figure,
        view: &View,
        width_px: u32,
        height_px: u32,
        margin_fraction: f32,
    ) -> Framing {
        let camera = view.camera();
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for (p, r) in figure.points() {
            let s = camera.project(p);
            lo = lo.min(s - Vec2::splat(r));
            hi = hi.max(s + Vec2::splat(r));
        }
        let size = Vec2::new(width_px as f32, height_px as f32);
        if !(lo.is_finite() && hi.is_finite()) {
            return Framing {
                camera,
                scale: 1.0,
                offset: size * 0.5,
            };
        }
        let margin = size.min_element() * margin_fraction.clamp(0.0, 0.45);
        let extent = (hi - lo).max(Vec2::splat(1e-3));
        let scale = ((size - Vec2::splat(2.0 * margin)) / extent)
            .min_element()
            .max(1e-3);
        let offset = size * 0.5 - (lo + hi) * 0.5 * scale;
        Framing {
            camera,
            scale,
            offset,
        }
    }

    /// Pixel position of a world point.
    pub fn to_pixels(&self, p: Vec3) -> Vec2 {
        self.offset + self.camera.project(p) * self.scale
    }
}

/// Why a rendering failed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RenderError {
    /// Zero or oversized dimensions.
    #[error("image size {width}x{height} is outside 1..={MAX_SIDE_PX} pixels per side")]
    BadSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Png(String),
}

fn paint(rgba: [u8; 4], brightness: f32) -> Paint<'static> {
    let mut paint = Paint::default();
    let f = |c: u8| (f32::from(c) * brightness).round().clamp(0.0, 255.0) as u8;
    paint.set_color_rgba8(f(rgba[0]), f(rgba[1]), f(rgba[2]), rgba[3]);
    paint.anti_alias = true;
    paint
}

enum Drawable {
    Limb(Limb),
    Head(Vec3, f32),
    Joint(Vec3),
}

/// Renders `figure` from `view`, fitted and centred in `width_px` × `height_px`. The pixmap holds
/// premultiplied RGBA.
pub fn render_figure(
    figure: &Figure,
    view: &View,
    width_px: u32,
    height_px: u32,
    style: &RenderStyle,
) -> Result<Pixmap, RenderError> {
    let framing = Framing::fit(figure, view, width_px, height_px, style.margin_fraction);
    render_framed(figure, &framing, width_px, height_px, style)
}

/// The part of a stroke from `a` to `b` of `width` pixels that can touch an image of `size`,
/// with the width capped at twice the image's longer side (wider covers it all anyway); `None`
/// when nothing of it can show or a number is not finite. tiny-skia panics on huge coordinates
/// and stroke widths (found by fuzzing with a damaged database's bone radius of 1.5e37), and a
/// figure fitted to the image never needs them.
fn safe_segment(a: Vec2, b: Vec2, width: f32, size: Vec2) -> Option<(Vec2, Vec2, f32)> {
    if !(a.is_finite() && b.is_finite() && width.is_finite()) {
        return None;
    }
    let width = width.min(2.0 * size.max_element() + 2.0);
    let pad = width * 0.5 + 2.0;
    let (lo, hi) = (Vec2::splat(-pad), size + Vec2::splat(pad));
    // Liang-Barsky clipping of the segment to [lo, hi].
    let d = b - a;
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then(|| (a + d * t0, a + d * t1, width))
}

/// A disc at `c` of radius `r` pixels, with the radius capped as in [`safe_segment`]; `None`
/// when it cannot touch an image of `size` or a number is not finite.
fn safe_disc(c: Vec2, r: f32, size: Vec2) -> Option<(Vec2, f32)> {
    if !(c.is_finite() && r.is_finite()) {
        return None;
    }
    let r = r.min(size.max_element() + 1.0);
    let pad = Vec2::splat(r + 2.0);
    (c.cmpge(-pad).all() && c.cmple(size + pad).all()).then_some((c, r))
}

/// Renders with a given framing (the app uses it to keep a figure still while orbiting).
pub fn render_framed(
    figure: &Figure,
    framing: &Framing,
    width_px: u32,
    height_px: u32,
    style: &RenderStyle,
) -> Result<Pixmap, RenderError> {
    let bad = || RenderError::BadSize {
        width: width_px,
        height: height_px,
    };
    if width_px == 0 || height_px == 0 || width_px > MAX_SIDE_PX || height_px > MAX_SIDE_PX {
        return Err(bad());
    }
    let mut pixmap = Pixmap::new(width_px, height_px).ok_or_else(bad)?;
    let [r, g, b, a] = style.background;
    pixmap.fill(Color::from_rgba8(r, g, b, a));

    let camera = framing.camera;
    let size = Vec2::new(width_px as f32, height_px as f32);
    let mut items: Vec<(f32, Drawable)> = Vec::with_capacity(figure.limbs.len() + JOINT_COUNT + 1);
    for limb in &figure.limbs {
        let depth = (camera.depth(limb.start) + camera.depth(limb.end)) * 0.5;
        items.push((depth, Drawable::Limb(*limb)));
    }
    if let Some((centre, radius)) = figure.head {
        items.push((camera.depth(centre), Drawable::Head(centre, radius)));
    }
    if style.joint_markers {
        for &j in &figure.joints {
            // Slightly in front so the marker shows on the limb that ends there.
            items.push((camera.depth(j) + 0.06, Drawable::Joint(j)));
        }
    }
    let (min_depth, max_depth) = items
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (d, _)| {
            (lo.min(*d), hi.max(*d))
        });
    let span = (max_depth - min_depth).max(1e-3);
    items.sort_by(|a, b| a.0.total_cmp(&b.0));

    let colour = |side: Side| match side {
        Side::Left => style.left,
        Side::Right => style.right,
        Side::Centre => style.centre,
    };
    let outline_px = (framing.scale * 0.008).clamp(1.0, 6.0);
    for (depth, item) in &items {
        // Far limbs a little darker: a cheap depth cue that reads well at thumbnail size.
        let brightness = 0.72 + 0.28 * ((depth - min_depth) / span).clamp(0.0, 1.0);
        match item {
            Drawable::Limb(limb) => {
                let (a, b) = (framing.to_pixels(limb.start), framing.to_pixels(limb.end));
                let width = (2.0 * limb.radius * framing.scale).max(1.0);
                let Some((a, b, width)) = safe_segment(a, b, width + 2.0 * outline_px, size) else {
                    continue;
                };
                let width = (width - 2.0 * outline_px).max(1.0);
                let mut pb = PathBuilder::new();
                pb.move_to(a.x, a.y);
                pb.line_to(b.x, b.y);
                let Some(path) = pb.finish() else { continue };
                let mut stroke = Stroke {
                    width: width + 2.0 * outline_px,
                    line_cap: LineCap::Round,
                    ..Stroke::default()
                };
                pixmap.stroke_path(
                    &path,
                    &paint(style.outline, 1.0),
                    &stroke,
                    Transform::identity(),
                    None,
                );
                stroke.width = width;
                pixmap.stroke_path(
                    &path,
                    &paint(colour(limb.side), brightness),
                    &stroke,
                    Transform::identity(),
                    None,
                );
            }
            Drawable::Head(centre, radius) => {
                let c = framing.to_pixels(*centre);
                let Some((c, r)) = safe_disc(c, (radius * framing.scale).max(1.0), size) else {
                    continue;
                };
                if let Some(path) = PathBuilder::from_circle(c.x, c.y, r + outline_px) {
                    pixmap.fill_path(
                        &path,
                        &paint(style.outline, 1.0),
                        FillRule::Winding,
                        Transform::identity(),
                        None,
                    );
                }
                if let Some(path) = PathBuilder::from_circle(c.x, c.y, r) {
                    pixmap.fill_path(
                        &path,
                        &paint(style.centre, brightness),
                        FillRule::Winding,
                        Transform::identity(),
                        None,
                    );
                }
            }
            Drawable::Joint(p) => {
                let c = framing.to_pixels(*p);
                let r = (0.022 * framing.scale).clamp(1.5, 12.0);
                let Some((c, r)) = safe_disc(c, r, size) else {
                    continue;
                };
                if let Some(path) = PathBuilder::from_circle(c.x, c.y, r + outline_px * 0.75) {
                    pixmap.fill_path(
                        &path,
                        &paint(style.outline, 1.0),
                        FillRule::Winding,
                        Transform::identity(),
                        None,
                    );
                }
                if let Some(path) = PathBuilder::from_circle(c.x, c.y, r) {
                    pixmap.fill_path(
                        &path,
                        &paint(style.joint, 1.0),
                        FillRule::Winding,
                        Transform::identity(),
                        None,
                    );
                }
            }
        }
    }
    Ok(pixmap)
}

/// Renders to PNG bytes.
pub fn render_png(
    figure: &Figure,
    view: &View,
    width_px: u32,
    height_px: u32,
    style: &RenderStyle,
) -> Result<Vec<u8>, RenderError> {
    render_figure(figure, view, width_px, height_px, style)?
        .encode_png()
        .map_err(|e| RenderError::Png(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    fn pixel(p: &Pixmap, x: u32, y: u32) -> [u8; 4] {
        let c = p
            .pixel(x, y)
            .map(|c| c.demultiply())
            .map(|c| [c.red(), c.green(), c.blue(), c.alpha()]);
        c.unwrap_or([0; 4])
    }

    #[test]
    fn a_figure_of_other_channels_is_in_the_captured_frame() {
        let db = synthetic::random_database(6, 3);
        let id = 4;
        let captured = db.channels(id).unwrap();
        let of_pose = Figure::of_pose(&db, id).unwrap();
        let same = Figure::of_channels(&db, id, &captured).unwrap();
        assert_eq!(same.limbs, of_pose.limbs);
        for (a, b) in same.joints.iter().zip(of_pose.joints.iter()) {
            // The stored joints are rounded to millimetres.
            assert!(a.distance(*b) < 1e-3, "{a} against the stored {b}");
        }
        // Bend every bone (the root's six channels stay): the figure moves, in the frame the
        // refinement gives its joints (the captured facing turn removed, pelvis at 0).
        let skeleton = db.skeleton_of(id).unwrap();
        let mut bent = captured.clone();
        for value in bent.iter_mut().skip(6) {
            *value += 0.3;
        }
        let figure = Figure::of_channels(&db, id, &bent).unwrap();
        assert_ne!(figure.limbs, of_pose.limbs);
        let yaw = db.pose(id).unwrap().yaw;
        let expected = normalised_joints(skeleton, &skeleton.pose(&bent), yaw);
        assert_eq!(figure.joints, expected);
        assert_eq!(figure.joints[Joint::Pelvis.index()], Vec3::ZERO);
        assert!(Figure::of_channels(&db, id, &bent[1..]).is_none());
        assert!(Figure::of_channels(&db, 99, &bent).is_none());
    }

    #[test]
    fn renders_a_fitted_figure_with_left_and_right_colours() {
        let skeleton = synthetic::stick_skeleton();
        let posed = skeleton.pose(&[]);
        let figure = Figure::from_skeleton(&skeleton, &posed);
        let style = RenderStyle {
            joint_markers: false,
            ..RenderStyle::default()
        };
        let p = render_figure(&figure, &View::new(0.0, 0.0), 128, 128, &style).unwrap();
        // Front view: the figure's left arm (+x) is on the image's right, drawn in blue.
        let framing = Framing::fit(
            &figure,
            &View::new(0.0, 0.0),
            128,
            128,
            style.margin_fraction,
        );
        let left_elbow = framing.to_pixels(figure.joints[Joint::LeftElbow.index()] - Vec3::X * 0.1);
        let right_elbow =
            framing.to_pixels(figure.joints[Joint::RightElbow.index()] + Vec3::X * 0.1);
        let l = pixel(&p, left_elbow.x as u32, left_elbow.y as u32);
        let r = pixel(&p, right_elbow.x as u32, right_elbow.y as u32);
        assert!(l[2] > l[0], "left should be blue: {l:?}");
        assert!(r[0] > r[2], "right should be orange: {r:?}");
        // Corners stay background.
        assert_eq!(pixel(&p, 0, 0), style.background);
    }

    #[test]
    fn nearer_limbs_are_drawn_over_farther_ones() {
        // Two crossing limbs at different depths; the near one must own the crossing pixel.
        let near = Limb {
            start: Vec3::new(-1.0, 0.0, 1.0),
            end: Vec3::new(1.0, 0.0, 1.0),
            radius: 0.1,
            side: Side::Left,
        };
        let far = Limb {
            start: Vec3::new(0.0, -1.0, -1.0),
            end: Vec3::new(0.0, 1.0, -1.0),
            radius: 0.1,
            side: Side::Right,
        };
        for limbs in [vec![near, far], vec![far, near]] {
            let figure = Figure {
                limbs,
                head: None,
                joints: [Vec3::ZERO; JOINT_COUNT],
            };
            let style = RenderStyle {
                joint_markers: false,
                ..RenderStyle::default()
            };
            let p = render_figure(&figure, &View::new(0.0, 0.0), 100, 100, &style).unwrap();
            let c = pixel(&p, 50, 50);
            assert!(c[2] > c[0], "near (blue) limb should be on top: {c:?}");
        }
    }

    #[test]
    fn bad_sizes_are_errors() {
        let figure = Figure::stick(&[Vec3::ZERO; JOINT_COUNT]);
        assert!(render_figure(&figure, &View::default(), 0, 10, &RenderStyle::default()).is_err());
        assert!(
            render_figure(
                &figure,
                &View::default(),
                10,
                MAX_SIDE_PX + 1,
                &RenderStyle::default()
            )
            .is_err()
        );
        // A degenerate figure still renders.
        assert!(render_png(&figure, &View::default(), 16, 16, &RenderStyle::default()).is_ok());
    }
}
