//! The sketch canvas: tap to place the next joint, drag a placed joint to move it, pinch or
//! wheel to zoom and pan, with an optional reference image underneath and the selected result
//! laid over the sketch.
//!
//! Input is pen, touch and mouse alike: a tap (press and release) places a joint; a press on a
//! placed joint that moves drags it; a press on empty canvas that moves places the next joint
//! there and drags it. Two fingers pinch and pan; so do the wheel (pan) and Ctrl + wheel (zoom);
//! the secondary and middle mouse buttons pan too. Nothing depends on hover, and the canvas sits
//! in no scroll area, so a drag never scrolls.

use crate::sketch::SketchModel;
use crate::tokens;
use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2, pos2, vec2};
use kamae_core::joints::{STICK_BONES, Side};
use kamae_core::{JOINT_COUNT, Joint};

/// How canvas space maps to the screen: `screen = rect centre + pan + zoom · canvas`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanvasTransform {
    /// Logical pixels per canvas unit.
    pub zoom: f32,
    /// Offset of the canvas origin from the canvas rect's centre, logical pixels.
    pub pan: Vec2,
}

impl Default for CanvasTransform {
    fn default() -> Self {
        CanvasTransform {
            zoom: 1.0,
            pan: Vec2::ZERO,
        }
    }
}

impl CanvasTransform {
    /// Smallest zoom.
    pub const MIN_ZOOM: f32 = 0.2;
    /// Largest zoom.
    pub const MAX_ZOOM: f32 = 8.0;

    /// Screen position of a canvas-space point.
    pub fn to_screen(&self, rect: Rect, p: glam::Vec2) -> Pos2 {
        rect.center() + self.pan + vec2(p.x, p.y) * self.zoom
    }

    /// Canvas-space point under a screen position.
    pub fn to_canvas(&self, rect: Rect, pos: Pos2) -> glam::Vec2 {
        let v = (pos - rect.center() - self.pan) / self.zoom;
        glam::Vec2::new(v.x, v.y)
    }

    /// Zooms by `factor` keeping the canvas point under `anchor` still.
    pub fn zoom_about(&mut self, rect: Rect, anchor: Pos2, factor: f32) {
        if !(factor.is_finite() && factor > 0.0) {
            return;
        }
        let before = self.to_canvas(rect, anchor);
        self.zoom = (self.zoom * factor).clamp(Self::MIN_ZOOM, Self::MAX_ZOOM);
        let after = self.to_screen(rect, before);
        self.pan += anchor - after;
    }
}

/// What the pointer is doing on the canvas.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum CanvasGesture {
    /// Nothing.
    #[default]
    Idle,
    /// Dragging a joint.
    Joint(Joint),
    /// Two-finger pinch, or a pan with the secondary or middle button.
    Navigate,
}

/// A reference image shown under the sketch.
pub struct ReferenceImage {
    /// The uploaded texture.
    pub texture: egui::TextureHandle,
    /// Size in canvas units (the image is centred on the canvas origin).
    pub size: Vec2,
    /// Where it came from, for the UI.
    pub path: std::path::PathBuf,
}

impl ReferenceImage {
    /// Canvas units the longer side of a reference image spans.
    pub const LONG_SIDE_UNITS: f32 = 640.0;

    /// A reference image of `pixel_size`, scaled to [`Self::LONG_SIDE_UNITS`].
    pub fn new(texture: egui::TextureHandle, path: std::path::PathBuf) -> ReferenceImage {
        let [w, h] = texture.size();
        let (w, h) = (w.max(1) as f32, h.max(1) as f32);
        let scale = Self::LONG_SIDE_UNITS / w.max(h);
        ReferenceImage {
            texture,
            size: vec2(w * scale, h * scale),
            path,
        }
    }
}

/// Everything the canvas shows and edits.
pub struct CanvasParams<'a> {
    /// The sketch being edited.
    pub model: &'a mut SketchModel,
    /// Zoom and pan.
    pub transform: &'a mut CanvasTransform,
    /// The gesture in progress (kept between frames).
    pub gesture: &'a mut CanvasGesture,
    /// The reference image and its opacity.
    pub reference: Option<(&'a ReferenceImage, f32)>,
    /// The selected result's ten joints laid over the sketch, canvas space.
    pub overlay: Option<[glam::Vec2; JOINT_COUNT]>,
}

/// What happened on the canvas this frame.
#[derive(Clone, Copy, Debug)]
pub struct CanvasOutcome {
    /// The canvas rect on screen.
    pub rect: Rect,
    /// Whether the zoom or pan changed.
    pub view_changed: bool,
}

/// Where the sketch's head ring is centred, as a share of the spine (pelvis to neck) past the
/// neck.
const HEAD_CENTRE_ALONG_SPINE: f32 = 0.24;

/// The sketch's head ring's radius, as a share of the spine's length.
const HEAD_RADIUS_PER_SPINE: f32 = 0.14;

/// Short labels drawn next to the joints on the canvas.
pub fn short_label(joint: Joint) -> &'static str {
    match joint {
        Joint::Pelvis => "pelvis",
        Joint::Neck => "neck",
        Joint::RightElbow => "R elbow",
        Joint::RightWrist => "R wrist",
        Joint::LeftElbow => "L elbow",
        Joint::LeftWrist => "L wrist",
        Joint::RightKnee => "R knee",
        Joint::RightAnkle => "R ankle",
        Joint::LeftKnee => "L knee",
        Joint::LeftAnkle => "L ankle",
    }
}

/// Colour of a stick bone by the side of the figure it is on.
pub fn bone_colour(a: Joint, b: Joint) -> Color32 {
    let side = if a.side() == Side::Centre {
        b.side()
    } else {
        a.side()
    };
    if a.side() == Side::Centre && b.side() == Side::Centre {
        tokens::CENTRE_SIDE
    } else {
        tokens::side_colour(side)
    }
}

/// Draws a thick segment with round caps.
pub fn round_segment(painter: &egui::Painter, a: Pos2, b: Pos2, width: f32, colour: Color32) {
    painter.line_segment([a, b], Stroke::new(width, colour));
    painter.circle_filled(a, width * 0.5, colour);
    painter.circle_filled(b, width * 0.5, colour);
}

/// The sketch canvas. Fills the available space.
pub fn canvas_ui(ui: &mut egui::Ui, params: CanvasParams<'_>) -> CanvasOutcome {
    let CanvasParams {
        model,
        transform,
        gesture,
        reference,
        overlay,
    } = params;
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
    let response = response.accessible_name(match model.next_joint() {
        Some(j) => format!(
            "Sketch canvas: tap to place the {}",
            j.label().to_lowercase()
        ),
        None => "Sketch canvas: all joints placed, drag one to move it".to_owned(),
    });
    let mut outcome = CanvasOutcome {
        rect,
        view_changed: false,
    };

    // Zoom and pan: two fingers, the wheel (pan), Ctrl + wheel (zoom), secondary/middle drag.
    let (multi_touch, zoom_delta, scroll_delta, hover) = ui.input(|i| {
        (
            i.multi_touch(),
            i.zoom_delta(),
            i.smooth_scroll_delta(),
            i.pointer.hover_pos(),
        )
    });
    let before_view = *transform;
    if let Some(touch) = multi_touch.filter(|_| response.contains_pointer() || response.dragged()) {
        if let CanvasGesture::Joint(_) = gesture {
            model.end_gesture();
        }
        *gesture = CanvasGesture::Navigate;
        transform.zoom_about(rect, touch.center_pos, touch.zoom_delta);
        transform.pan += touch.translation_delta;
    } else if response.contains_pointer() {
        if let Some(anchor) = hover
            && zoom_delta != 1.0
        {
            transform.zoom_about(rect, anchor, zoom_delta);
        }
        transform.pan += scroll_delta;
    }
    if (response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle))
        && !response.drag_started()
    {
        *gesture = CanvasGesture::Navigate;
        transform.pan += response.drag_delta();
    }
    outcome.view_changed = *transform != before_view;

    // Placing and moving joints with the primary button (pen, finger or mouse).
    let reach = tokens::JOINT_HIT_RADIUS_PX / transform.zoom;
    if response.clicked()
        && *gesture == CanvasGesture::Idle
        && let Some(pos) = response.interact_pointer_pos()
    {
        let p = transform.to_canvas(rect, pos);
        match model.joint_near(p, reach) {
            Some(joint) => model.select(joint),
            None => {
                model.place_next(p);
            }
        }
    }
    if response.drag_started_by(egui::PointerButton::Primary) && multi_touch.is_none() {
        let origin = ui.input(|i| i.pointer.press_origin());
        if let Some(origin) = origin {
            let p = transform.to_canvas(rect, origin);
            model.begin_gesture();
            let joint = match model.joint_near(p, reach) {
                Some(joint) => Some(joint),
                None => model.place_next(p),
            };
            match joint {
                Some(joint) => {
                    model.select(joint);
                    *gesture = CanvasGesture::Joint(joint);
                }
                None => model.end_gesture(),
            }
        }
    }
    if let CanvasGesture::Joint(joint) = *gesture {
        if response.dragged_by(egui::PointerButton::Primary) {
            if let Some(pos) = response.interact_pointer_pos() {
                model.drag_to(joint, transform.to_canvas(rect, pos));
            }
        } else {
            model.end_gesture();
            *gesture = CanvasGesture::Idle;
        }
    }
    if *gesture == CanvasGesture::Navigate && !response.dragged() && multi_touch.is_none() {
        *gesture = CanvasGesture::Idle;
    }
    if !ui.is_rect_visible(rect) {
        return outcome;
    }

    paint_canvas(ui, rect, model, transform, reference, overlay);
    outcome
}

fn paint_canvas(
    ui: &egui::Ui,
    rect: Rect,
    model: &SketchModel,
    transform: &CanvasTransform,
    reference: Option<(&ReferenceImage, f32)>,
    overlay: Option<[glam::Vec2; JOINT_COUNT]>,
) {
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, tokens::CARD_CORNER_RADIUS_PX, tokens::PAPER);

    // A light grid, to show zoom and pan.
    let step = tokens::GRID_STEP_UNITS * transform.zoom;
    if step >= tokens::GRID_MIN_STEP_PX {
        let origin = transform.to_screen(rect, glam::Vec2::ZERO);
        let grid = Stroke::new(tokens::GRID_STROKE_WIDTH_PX, tokens::GRID_LINE);
        let first_x = origin.x - ((origin.x - rect.left()) / step).floor() * step;
        let mut x = first_x;
        while x < rect.right() {
            painter.vline(x, rect.y_range(), grid);
            x += step;
        }
        let first_y = origin.y - ((origin.y - rect.top()) / step).floor() * step;
        let mut y = first_y;
        while y < rect.bottom() {
            painter.hline(rect.x_range(), y, grid);
            y += step;
        }
    }

    if let Some((image, opacity)) = reference {
        let half = image.size * 0.5;
        let min = transform.to_screen(rect, glam::Vec2::new(-half.x, -half.y));
        let max = transform.to_screen(rect, glam::Vec2::new(half.x, half.y));
        painter.image(
            image.texture.id(),
            Rect::from_min_max(min, max),
            Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
            Color32::WHITE.gamma_multiply(opacity.clamp(0.0, 1.0)),
        );
    }

    let zoom_width = |w: f32| {
        (w * transform.zoom.sqrt()).clamp(
            w * tokens::ZOOMED_WIDTH_MIN_FACTOR,
            w * tokens::ZOOMED_WIDTH_MAX_FACTOR,
        )
    };

    // The selected result laid over the sketch, faint, under the sketch itself.
    if let Some(points) = overlay {
        let screen = points.map(|p| transform.to_screen(rect, p));
        for &(a, b) in &STICK_BONES {
            round_segment(
                &painter,
                screen[a.index()],
                screen[b.index()],
                zoom_width(tokens::MATCH_OVERLAY_WIDTH_PX),
                bone_colour(a, b).gamma_multiply(tokens::MATCH_OVERLAY_STRENGTH),
            );
        }
    }

    let joints = model.joints();
    let screen: [Option<Pos2>; JOINT_COUNT] =
        std::array::from_fn(|i| joints[i].map(|p| transform.to_screen(rect, p)));

    // Head: a ring above the neck, in line with the spine.
    if let (Some(neck), Some(pelvis)) = (screen[Joint::Neck.index()], screen[Joint::Pelvis.index()])
    {
        let spine = neck - pelvis;
        let length = spine.length();
        if length > 1.0 {
            let centre = neck + spine * HEAD_CENTRE_ALONG_SPINE;
            painter.circle_stroke(
                centre,
                length * HEAD_RADIUS_PER_SPINE,
                Stroke::new(zoom_width(tokens::HEAD_RING_WIDTH_PX), tokens::CENTRE_SIDE),
            );
        }
    }
    for &(a, b) in &STICK_BONES {
        if let (Some(pa), Some(pb)) = (screen[a.index()], screen[b.index()]) {
            round_segment(
                &painter,
                pa,
                pb,
                zoom_width(tokens::BONE_WIDTH_PX) + tokens::BONE_HALO_EXTRA_WIDTH_PX,
                tokens::HALO,
            );
            round_segment(
                &painter,
                pa,
                pb,
                zoom_width(tokens::BONE_WIDTH_PX),
                bone_colour(a, b),
            );
        }
    }

    let next = model.next_joint();
    let selected = model.selected();
    let font = egui::FontId::proportional(tokens::CAPTION_TEXT_PX);
    for joint in Joint::ALL {
        let Some(p) = screen[joint.index()] else {
            continue;
        };
        let r = tokens::JOINT_DOT_RADIUS_PX;
        if selected == Some(joint) {
            painter.circle_stroke(
                p,
                r + tokens::SELECTED_RING_GAP_PX,
                Stroke::new(tokens::SELECTED_RING_WIDTH_PX, tokens::ACCENT),
            );
        }
        let fill = if next == Some(joint) {
            tokens::NEXT_JOINT
        } else {
            tokens::PLACED_JOINT
        };
        painter.circle(
            p,
            r,
            fill,
            Stroke::new(tokens::JOINT_DOT_OUTLINE_PX, tokens::HALO),
        );
        let galley =
            painter.layout_no_wrap(short_label(joint).to_owned(), font.clone(), tokens::INK);
        let gap = tokens::LABEL_CHIP_GAP_PX;
        let offset = match joint.side() {
            Side::Right => vec2(-r - gap - galley.size().x, -galley.size().y * 0.5),
            _ => vec2(r + gap, -galley.size().y * 0.5),
        };
        let padding = tokens::LABEL_CHIP_PADDING_PX;
        let text_rect = Rect::from_min_size(p + offset, galley.size()).expand(padding);
        painter.rect_filled(
            text_rect,
            tokens::LABEL_CHIP_CORNER_RADIUS_PX,
            tokens::LABEL_CHIP_FILL,
        );
        painter.galley(text_rect.min + Vec2::splat(padding), galley, tokens::INK);
    }

    // What a tap does now.
    let hint = match next {
        Some(j) => format!(
            "Tap to place: {}  ({} of {})",
            j.label(),
            j.input_rank(),
            JOINT_COUNT
        ),
        None => "All joints placed: drag one to adjust it".to_owned(),
    };
    let colour = if next.is_some() {
        tokens::NEXT_JOINT
    } else {
        tokens::PLACED_JOINT
    };
    let galley = painter.layout_no_wrap(
        hint,
        egui::FontId::proportional(tokens::HINT_CHIP_TEXT_PX),
        tokens::TEXT_ON_FILL,
    );
    let chip = Rect::from_min_size(
        rect.min + tokens::HINT_CHIP_OFFSET,
        galley.size() + tokens::HINT_CHIP_PADDING * 2.0,
    );
    painter.rect_filled(chip, tokens::HINT_CHIP_CORNER_RADIUS_PX, colour);
    painter.galley(
        chip.min + tokens::HINT_CHIP_PADDING,
        galley,
        tokens::TEXT_ON_FILL,
    );
}
