//! The 3D view of a selected result: the pose's whole skeleton as capsules, drawn back to front,
//! orbited by dragging and zoomed by pinch or wheel, starting at the view that matched the
//! sketch. The framing is fixed per pose (a sphere around the figure), so orbiting never makes
//! the figure jump. Exports use the same framing at any size. With "Follow drawing" the pose is
//! the refined one (its refined channels and joints, in the captured frame, so the fitted view
//! still applies), and follows each new refinement of it.
//!
//! The scrubber ([`crate::panels::scrubber`]) can show another frame of the pose's trial instead
//! ([`Viewer::show_frame`]): as captured, in place (pelvis at the origin) and turned by the
//! pose's own facing turn, so the figure turns as the motion turns; the framing stays the
//! pose's, so playing never makes the view jump.

use crate::canvas::round_segment;
use crate::tokens;
use egui::{Color32, Pos2, Rect, Sense, Stroke, vec2};
use glam::{Vec2, Vec3};
use kamae_core::align::{Similarity, overlay_on_sketch};
use kamae_core::fit::MAX_ELEVATION_DEG;
use kamae_core::refine::{RefinedPose, Refinement};
use kamae_core::render::{Figure, Framing, RenderStyle, render_framed};
use kamae_core::view::View;
use kamae_core::{Database, JOINT_COUNT, Sketch};

/// The state of the 3D view.
#[derive(Clone, Debug, PartialEq)]
pub struct Viewer {
    /// The pose shown.
    pub pose: u32,
    /// The view index that matched the sketch.
    pub matched_view: u16,
    /// The view that matched, where the orbit starts and "Reset view" returns.
    pub start: View,
    /// The current view.
    pub view: View,
    /// 1 fits the figure's bounding sphere.
    pub zoom: f32,
    /// The figure drawn.
    pub figure: Figure,
    /// The ten major joints (metres, y up, pelvis at the origin): the refined ones when the
    /// pose is shown refined.
    pub joints: [Vec3; JOINT_COUNT],
    /// The result's refinement, with "Follow drawing" on and the result among the refined
    /// ones; the pose is drawn refined when it has no `not_refined` reason.
    pub refinement: Option<Refinement>,
    /// Whether the pose matched the sketch with its sides swapped (mirrored matching): the
    /// sketch is laid over it that way round.
    pub mirrored: bool,
    /// The frame of the pose's trial drawn instead of the pose ([`Viewer::show_frame`]), as
    /// captured; `None` draws the pose.
    pub frame_shown: Option<u32>,
    /// Whether the camera goes to the next fitted view that comes ([`Viewer::take_fit`]): set
    /// for a frame taken into use, which had no fit of its own yet.
    pub awaiting_fit: bool,
    centre: Vec3,
    radius: f32,
}

impl Viewer {
    /// Smallest zoom.
    pub const MIN_ZOOM: f32 = 0.3;
    /// Largest zoom.
    pub const MAX_ZOOM: f32 = 6.0;
    /// Degrees of orbit per logical pixel dragged.
    pub const DEGREES_PER_PX: f32 = 0.5;
    /// Logical pixels of wheel scroll that zoom by a factor of e.
    pub const WHEEL_PX_PER_E_ZOOM: f32 = 200.0;
    /// Radius given to each major joint when the figure's bounding sphere is found, metres.
    const JOINT_RADIUS_M: f32 = 0.03;
    /// Smallest radius of the bounding sphere, metres: a degenerate figure still frames.
    const MIN_RADIUS_M: f32 = 0.1;

    /// The viewer for pose `pose`, starting at `fitted` (the re-ranking's fitted view) when
    /// given, else at view index `view` of the database's view set; drawn as `refinement`
    /// made it when given and refined.
    pub fn new(
        db: &Database,
        pose: u32,
        view: u16,
        fitted: Option<View>,
        refinement: Option<&Refinement>,
    ) -> Option<Viewer> {
        // A hit whose view the database lacks has no 3D view, rather than a front view that
        // would not be the one the result was found from.
        let start = match fitted {
            Some(fitted) => fitted,
            None => db.views().get(usize::from(view))?,
        };
        let shape = Shape::new(db, pose, refinement)?;
        Some(Viewer {
            pose,
            mirrored: false,
            matched_view: view,
            start,
            view: start,
            zoom: 1.0,
            figure: shape.figure,
            joints: shape.joints,
            refinement: refinement.cloned(),
            frame_shown: None,
            awaiting_fit: false,
            centre: shape.centre,
            radius: shape.radius,
        })
    }

    /// The refined pose shown, when the pose is shown refined (never while another frame of
    /// its trial is shown: that is drawn as captured).
    pub fn refined(&self) -> Option<&RefinedPose> {
        if self.frame_shown.is_some() {
            return None;
        }
        self.refinement
            .as_ref()
            .filter(|r| r.not_refined.is_none())
            .map(|r| &r.pose)
    }

    /// Shows the pose as `refinement` (a newer answer's) makes it, or as captured for `None`;
    /// the camera stays where it is. While another frame is shown the refinement is kept for
    /// when the pose is shown again.
    pub fn set_refinement(&mut self, db: &Database, refinement: Option<&Refinement>) {
        if self.refinement.as_ref() == refinement {
            return;
        }
        if self.frame_shown.is_none() {
            let Some(shape) = Shape::new(db, self.pose, refinement) else {
                return;
            };
            self.set_shape(shape);
        }
        self.refinement = refinement.cloned();
    }

    /// Draws pose `frame` of the pose's trial instead of the pose, as captured, in place and
    /// turned by the pose's facing turn (`render::Figure::of_channels`), in the pose's
    /// framing; `None` (or the pose itself) draws the pose again, as its refinement makes it.
    /// A frame without channels for the pose's skeleton leaves the view as it is.
    pub fn show_frame(&mut self, db: &Database, frame: Option<u32>) {
        let frame = frame.filter(|&f| f != self.pose);
        if frame == self.frame_shown {
            return;
        }
        match frame {
            Some(f) => {
                let Some(shape) = Shape::of_frame(db, self.pose, f) else {
                    return;
                };
                // The framing stays the pose's: playing never rescales the view.
                self.figure = shape.figure;
                self.joints = shape.joints;
            }
            None => {
                let Some(shape) = Shape::new(db, self.pose, self.refinement.as_ref()) else {
                    return;
                };
                self.set_shape(shape);
            }
        }
        self.frame_shown = frame;
    }

    /// Takes `fitted`, the newest fit of the pose's camera to the sketch, as the matched view;
    /// the camera goes there too while [`Viewer::awaiting_fit`], else stays where the artist
    /// turned it.
    pub fn take_fit(&mut self, fitted: View) {
        self.start = fitted;
        if self.awaiting_fit {
            self.awaiting_fit = false;
            self.view = fitted;
        }
    }

    fn set_shape(&mut self, shape: Shape) {
        self.figure = shape.figure;
        self.joints = shape.joints;
        self.centre = shape.centre;
        self.radius = shape.radius;
    }
}

/// What the viewer draws of a pose, and the sphere it is framed by.
struct Shape {
    figure: Figure,
    joints: [Vec3; JOINT_COUNT],
    centre: Vec3,
    radius: f32,
}

impl Shape {
    fn new(db: &Database, pose: u32, refinement: Option<&Refinement>) -> Option<Shape> {
        let refined = refinement.filter(|r| r.not_refined.is_none());
        let (figure, joints) = match refined {
            Some(r) => (
                Figure::of_channels(db, pose, &r.pose.channels)?,
                r.pose.joints,
            ),
            None => (Figure::of_pose(db, pose)?, *db.pose(pose)?.joints),
        };
        Some(Shape::framed(figure, joints))
    }

    /// Pose `frame`'s captured channels on pose `pose`'s skeleton, placed as `pose` is (pelvis
    /// at 0, `pose`'s facing turn removed).
    fn of_frame(db: &Database, pose: u32, frame: u32) -> Option<Shape> {
        let channels = db.channels(frame)?;
        let figure = Figure::of_channels(db, pose, &channels)?;
        let joints = figure.joints;
        Some(Shape::framed(figure, joints))
    }

    /// The shape of `figure` and `joints`, with the sphere around them.
    fn framed(figure: Figure, joints: [Vec3; JOINT_COUNT]) -> Shape {
        let points: Vec<(Vec3, f32)> = figure
            .limbs
            .iter()
            .flat_map(|l| [(l.start, l.radius), (l.end, l.radius)])
            .chain(figure.head)
            .chain(joints.iter().map(|&j| (j, Viewer::JOINT_RADIUS_M)))
            .collect();
        let (lo, hi) = points.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &(p, r)| (lo.min(p - Vec3::splat(r)), hi.max(p + Vec3::splat(r))),
        );
        let centre = if lo.is_finite() && hi.is_finite() {
            (lo + hi) * 0.5
        } else {
            Vec3::ZERO
        };
        let radius = points
            .iter()
            .map(|&(p, r)| p.distance(centre) + r)
            .fold(0.0f32, f32::max)
            .max(Viewer::MIN_RADIUS_M);
        Shape {
            figure,
            joints,
            centre,
            radius,
        }
    }
}

impl Viewer {
    /// Back to the matched view at zoom 1.
    pub fn reset(&mut self) {
        self.view = self.start;
        self.zoom = 1.0;
    }

    /// Turns the camera by a drag of `delta` logical pixels.
    pub fn orbit(&mut self, delta: egui::Vec2) {
        let az = self.view.azimuth_deg - delta.x * Self::DEGREES_PER_PX;
        self.view.azimuth_deg = az.rem_euclid(360.0);
        self.view.elevation_deg = (self.view.elevation_deg + delta.y * Self::DEGREES_PER_PX)
            .clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG);
    }

    /// The framing of the current view in a `width` × `height` image (pixels).
    pub fn framing(&self, width: f32, height: f32) -> Framing {
        let camera = self.view.camera();
        let scale = self.zoom * 0.5 * width.min(height) * tokens::VIEWER_FIGURE_SHARE / self.radius;
        let offset = Vec2::new(width, height) * 0.5 - camera.project(self.centre) * scale;
        Framing {
            camera,
            scale,
            offset,
        }
    }

    /// The pose's ten joints projected by the current view (screen space, metres).
    pub fn projected_joints(&self) -> [Vec2; JOINT_COUNT] {
        let camera = self.view.camera();
        self.joints.map(|j| camera.project(j))
    }

    /// Renders the current view with tiny-skia at `width` × `height` pixels.
    pub fn render(&self, width: u32, height: u32) -> Result<egui::ColorImage, String> {
        let framing = self.framing(width as f32, height as f32);
        let pixmap = render_framed(
            &self.figure,
            &framing,
            width,
            height,
            &RenderStyle::default(),
        )
        .map_err(|e| e.to_string())?;
        Ok(egui::ColorImage::from_rgba_premultiplied(
            [pixmap.width() as usize, pixmap.height() as usize],
            pixmap.data(),
        ))
    }

    /// Renders the current view as PNG bytes at `width` × `height` pixels.
    pub fn render_png(&self, width: u32, height: u32) -> Result<Vec<u8>, String> {
        let framing = self.framing(width as f32, height as f32);
        let pixmap = render_framed(
            &self.figure,
            &framing,
            width,
            height,
            &RenderStyle::default(),
        )
        .map_err(|e| e.to_string())?;
        pixmap.encode_png().map_err(|e| e.to_string())
    }
}

/// The inverse of a similarity transform (`None` when it is degenerate).
pub fn inverse(s: &Similarity) -> Option<Similarity> {
    let d = s.c * s.c + s.s * s.s;
    if d.is_nan() || d <= 1e-12 {
        return None;
    }
    let (c, si) = (s.c / d, -s.s / d);
    let t = -Vec2::new(c * s.t.x - si * s.t.y, si * s.t.x + c * s.t.y);
    Some(Similarity { c, s: si, t })
}

/// Draws the viewer's figure into `rect`.
fn paint_figure(painter: &egui::Painter, rect: Rect, viewer: &Viewer) {
    let framing = viewer.framing(rect.width(), rect.height());
    let to_screen = |p: Vec3| {
        let q = framing.to_pixels(p);
        rect.min + vec2(q.x, q.y)
    };
    let camera = framing.camera;
    enum Item {
        Limb(Vec3, Vec3, f32, kamae_core::joints::Side),
        Head(Vec3, f32),
    }
    let mut items: Vec<(f32, Item)> = viewer
        .figure
        .limbs
        .iter()
        .map(|l| {
            (
                (camera.depth(l.start) + camera.depth(l.end)) * 0.5,
                Item::Limb(l.start, l.end, l.radius, l.side),
            )
        })
        .collect();
    if let Some((c, r)) = viewer.figure.head {
        items.push((camera.depth(c), Item::Head(c, r)));
    }
    items.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (lo, hi) = items
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (d, _)| {
            (lo.min(*d), hi.max(*d))
        });
    let span = (hi - lo).max(1e-3);
    let outline_px = (framing.scale * tokens::VIEWER_OUTLINE_M)
        .clamp(tokens::VIEWER_OUTLINE_MIN_PX, tokens::VIEWER_OUTLINE_MAX_PX);
    for (depth, item) in &items {
        let nearness = ((depth - lo) / span).clamp(0.0, 1.0);
        let brightness =
            tokens::VIEWER_FAR_BRIGHTNESS + tokens::VIEWER_DEPTH_BRIGHTNESS_RANGE * nearness;
        match *item {
            Item::Limb(a, b, radius, side) => {
                let (a, b) = (to_screen(a), to_screen(b));
                let width = (2.0 * radius * framing.scale).max(tokens::VIEWER_MIN_MARK_PX);
                round_segment(painter, a, b, width + 2.0 * outline_px, tokens::INK);
                let colour = tokens::side_colour(side);
                round_segment(painter, a, b, width, scale_colour(colour, brightness));
            }
            Item::Head(c, r) => {
                let c = to_screen(c);
                let r = (r * framing.scale).max(tokens::VIEWER_MIN_MARK_PX);
                painter.circle_filled(c, r + outline_px, tokens::INK);
                painter.circle_filled(c, r, scale_colour(tokens::CENTRE_SIDE, brightness));
            }
        }
    }
}

fn scale_colour(c: Color32, k: f32) -> Color32 {
    let f = |v: u8| (f32::from(v) * k).round().clamp(0.0, 255.0) as u8;
    Color32::from_rgb(f(c.r()), f(c.g()), f(c.b()))
}

/// Draws the sketch over the figure, fitted to the figure's projected joints.
fn paint_sketch_overlay(painter: &egui::Painter, rect: Rect, viewer: &Viewer, sketch: &Sketch) {
    let projected = viewer.projected_joints();
    let (_, fit) = overlay_on_sketch(&projected, sketch);
    let Some(back) = inverse(&fit) else {
        return;
    };
    let framing = viewer.framing(rect.width(), rect.height());
    let to_screen = |p: Vec2| {
        let q = framing.offset + back.apply(p) * framing.scale;
        rect.min + vec2(q.x, q.y)
    };
    for &(a, b) in &kamae_core::joints::STICK_BONES {
        if let (Some(pa), Some(pb)) = (sketch[a.index()], sketch[b.index()]) {
            round_segment(
                painter,
                to_screen(pa),
                to_screen(pb),
                tokens::SKETCH_OVERLAY_BONE_WIDTH_PX,
                tokens::SKETCH_OVERLAY_INK,
            );
        }
    }
    for p in sketch.iter().flatten() {
        crate::discs::ringed_dot(
            painter,
            to_screen(*p),
            tokens::SKETCH_OVERLAY_JOINT_RADIUS_PX,
            tokens::PLACED_JOINT,
            Stroke::new(tokens::SKETCH_OVERLAY_JOINT_OUTLINE_PX, tokens::HALO),
        );
    }
}

/// The 3D view; fills the available space. Drag to orbit, pinch or wheel to zoom.
pub fn viewer_ui(ui: &mut egui::Ui, viewer: &mut Viewer, sketch: Option<&Sketch>) {
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::drag());
    let response = response.accessible_name("3D view: drag to orbit, pinch or wheel to zoom");
    let pinch = ui
        .input(|i| i.multi_touch())
        .filter(|t| rect.contains(t.start_pos));
    if let Some(touch) = pinch {
        viewer.zoom = (viewer.zoom * touch.zoom_delta).clamp(Viewer::MIN_ZOOM, Viewer::MAX_ZOOM);
    } else {
        // Not on the frame the drag starts: a pen that touches down away from where it last
        // was would make that frame's motion a jump.
        if response.dragged() && !response.drag_started() {
            viewer.orbit(response.drag_delta());
        }
        if response.contains_pointer() {
            let (zoom, scroll) = ui.input(|i| (i.zoom_delta(), i.smooth_scroll_delta().y));
            let wheel = (scroll / Viewer::WHEEL_PX_PER_E_ZOOM).exp();
            viewer.zoom = (viewer.zoom * zoom * wheel).clamp(Viewer::MIN_ZOOM, Viewer::MAX_ZOOM);
        }
    }
    if !ui.is_rect_visible(rect) {
        return;
    }
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, tokens::CARD_CORNER_RADIUS_PX, tokens::PAPER);
    paint_figure(&painter, rect, viewer);
    if let Some(sketch) = sketch {
        paint_sketch_overlay(&painter, rect, viewer, sketch);
    }
    let caption = format!(
        "azimuth {:.0}°, elevation {:.0}°",
        viewer.view.azimuth_deg, viewer.view.elevation_deg
    );
    painter.text(
        rect.left_bottom()
            + vec2(
                tokens::VIEWER_CAPTION_INSET_PX,
                -tokens::VIEWER_CAPTION_INSET_PX,
            ),
        egui::Align2::LEFT_BOTTOM,
        caption,
        egui::FontId::proportional(tokens::CAPTION_TEXT_PX),
        tokens::INK.gamma_multiply(tokens::VIEWER_CAPTION_STRENGTH),
    );
}

/// A point where the viewer puts a world point inside `rect` (for tests).
pub fn screen_position(viewer: &Viewer, rect: Rect, p: Vec3) -> Pos2 {
    let q = viewer.framing(rect.width(), rect.height()).to_pixels(p);
    rect.min + vec2(q.x, q.y)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn inverse_undoes_a_similarity() {
        let s = Similarity {
            c: 1.5,
            s: -0.7,
            t: Vec2::new(3.0, 4.0),
        };
        let inv = inverse(&s).unwrap();
        let p = Vec2::new(-2.0, 5.0);
        assert!((inv.apply(s.apply(p)) - p).length() < 1e-4);
        assert!(
            inverse(&Similarity {
                c: 0.0,
                s: 0.0,
                t: Vec2::ZERO
            })
            .is_none()
        );
    }

    #[test]
    fn orbit_keeps_the_figure_centred_and_exports_render() {
        let db = kamae_core::synthetic::random_database(4, 7);
        let mut viewer = Viewer::new(&db, 1, 3, None, None).unwrap();
        let rect = Rect::from_min_size(Pos2::ZERO, vec2(300.0, 400.0));
        let centre = screen_position(&viewer, rect, viewer.centre);
        viewer.orbit(vec2(90.0, 40.0));
        assert!(screen_position(&viewer, rect, viewer.centre).distance(centre) < 1e-3);
        assert_ne!(viewer.view, viewer.start);
        viewer.reset();
        assert_eq!(viewer.view, viewer.start);
        viewer.orbit(vec2(0.0, 1e4));
        assert_eq!(viewer.view.elevation_deg, MAX_ELEVATION_DEG);
        viewer.orbit(vec2(0.0, -1e5));
        assert_eq!(viewer.view.elevation_deg, -MAX_ELEVATION_DEG);
        viewer.reset();
        let png = viewer.render_png(64, 48).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(viewer.render(0, 10).is_err());
    }
}
