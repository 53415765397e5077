//! The sketch canvas: tap to place the next joint, drag a placed joint to move it, pinch or
//! wheel to zoom and pan, with an optional reference image underneath and the selected result
//! laid over the sketch.
//!
//! Input is pen, touch and mouse alike, read from the pointer and touch events egui delivers,
//! in order, rather than from the per-frame pointer state, so every press and release counts
//! however short the press (both in one frame included) and however quickly taps follow. A tap
//! (press and release within egui's `max_click_dist`) farther than
//! [`tokens::JOINT_HIT_RADIUS_PX`] from every placed joint places the next joint where the
//! press began; a tap on a placed joint selects it; a press on a placed joint that moves drags
//! it; a press on empty canvas that moves places the next joint there and drags it. Only
//! events over the canvas count, and only where no window, menu, modal or widget (the zoom
//! buttons) lies above it. A touch that starts while another pointer or touch is down (a
//! second finger of a pinch, a palm) cancels the tap in progress and is never one itself.
//! Two fingers pinch and pan; so do the wheel (pan) and Ctrl + wheel (zoom); the secondary and
//! middle mouse buttons pan too. With a mouse or a hovering pen, the joint a press would grab
//! is highlighted and the cursor shows a grab hand; nothing else depends on hover, and the
//! canvas sits in no scroll area, so a drag never scrolls.
//!
//! A press on the canvas gives it egui's keyboard focus. While it has focus, the keys of
//! [`KeyAction`] choose, nudge and remove joints, and Tab and the arrows stay with the canvas
//! (egui's focus lock filter) rather than moving focus; Escape still releases the focus, so
//! egui's Tab navigation works again from there.

use crate::discs;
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
    /// The primary button (pen, finger or mouse) is down and has not moved far enough to drag:
    /// released now, it is a tap.
    Pressed {
        /// Where the press began, canvas space.
        origin: glam::Vec2,
        /// Where the press began, on screen.
        origin_screen: Pos2,
        /// The placed joint the press began on, if any.
        joint: Option<Joint>,
    },
    /// Dragging a joint.
    Joint(Joint),
    /// Two-finger pinch, or a pan with the secondary or middle button.
    Navigate,
    /// A press that does nothing until it ends: it began outside the canvas or under a widget
    /// over it, or it moved on empty canvas with every joint placed.
    Inert,
}

/// The canvas's input state kept between frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CanvasInput {
    /// The gesture in progress.
    pub gesture: CanvasGesture,
    /// Touches down now (from `Event::Touch`), on any device.
    pub touches_down: u32,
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
    /// The gesture in progress and the touches down (kept between frames).
    pub input: &'a mut CanvasInput,
    /// The reference image and its opacity.
    pub reference: Option<(&'a ReferenceImage, f32)>,
    /// The selected result's ten joints laid over the sketch, canvas space.
    pub overlay: Option<[glam::Vec2; JOINT_COUNT]>,
}

/// What a key does while the canvas has keyboard focus.
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyAction {
    /// Tab: select the next placed joint, in input order.
    SelectNext,
    /// Shift+Tab: select the previous placed joint.
    SelectPrevious,
    /// An arrow key: move the selected joint by this many logical points on screen.
    Nudge(Vec2),
    /// Delete or Backspace: remove the selected joint.
    RemoveSelected,
}

impl KeyAction {
    /// The keys pressed this frame that the canvas handles, in order; they are consumed, so
    /// nothing else acts on them.
    pub fn read(ctx: &egui::Context) -> Vec<KeyAction> {
        use egui::{Key, Modifiers};
        let step = tokens::NUDGE_STEP_PX;
        let big = tokens::NUDGE_BIG_STEP_PX;
        let arrows = [
            (Key::ArrowLeft, vec2(-1.0, 0.0)),
            (Key::ArrowRight, vec2(1.0, 0.0)),
            (Key::ArrowUp, vec2(0.0, -1.0)),
            (Key::ArrowDown, vec2(0.0, 1.0)),
        ];
        ctx.input_mut(|i| {
            let mut actions = Vec::new();
            // Shift first: a pattern without Shift also matches a press with it.
            while i.consume_key(Modifiers::SHIFT, Key::Tab) {
                actions.push(KeyAction::SelectPrevious);
            }
            while i.consume_key(Modifiers::NONE, Key::Tab) {
                actions.push(KeyAction::SelectNext);
            }
            for (key, direction) in arrows {
                while i.consume_key(Modifiers::SHIFT, key) {
                    actions.push(KeyAction::Nudge(direction * big));
                }
                while i.consume_key(Modifiers::NONE, key) {
                    actions.push(KeyAction::Nudge(direction * step));
                }
            }
            for key in [Key::Delete, Key::Backspace] {
                while i.consume_key(Modifiers::NONE, key) {
                    actions.push(KeyAction::RemoveSelected);
                }
            }
            actions
        })
    }

    /// Applies the key to `model`, shown through `transform`, at time `now` (seconds).
    pub fn apply(self, model: &mut SketchModel, transform: &CanvasTransform, now: f64) {
        match self {
            KeyAction::SelectNext => {
                model.select_step(true);
            }
            KeyAction::SelectPrevious => {
                model.select_step(false);
            }
            KeyAction::Nudge(points) => {
                if let Some(joint) = model.selected() {
                    let by = points / transform.zoom;
                    model.nudge(joint, glam::Vec2::new(by.x, by.y), now);
                }
            }
            KeyAction::RemoveSelected => model.apply(crate::sketch::SketchEdit::RemoveSelected),
        }
    }
}

/// What happened on the canvas this frame.
#[derive(Clone, Copy, Debug)]
pub struct CanvasOutcome {
    /// The canvas rect on screen.
    pub rect: Rect,
    /// The canvas widget's id (it holds egui's keyboard focus while the canvas has it).
    pub id: egui::Id,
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
        input,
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
        id: response.id,
        view_changed: false,
    };

    // Taps, joint drags and the end of pans, from the events in the order they came, so that a
    // press and release within one frame count like a slow tap.
    let reach = tokens::JOINT_HIT_RADIUS_PX / transform.zoom;
    let events = ui.input(|i| i.events.clone());
    let max_click_dist = ui.ctx().options(|o| o.input_options.max_click_dist);
    let covered = CoveredAreas::new(ui, response.interact_rect);
    for event in &events {
        handle_event(
            event,
            &mut EventTarget {
                model,
                transform: *transform,
                rect,
                input,
                covered: &covered,
                reach,
                max_click_dist,
            },
        );
    }
    // A press on the canvas gives it the keyboard: the keys below act on the sketch.
    if events.iter().any(|e| {
        matches!(*e, egui::Event::PointerButton { pos, button: egui::PointerButton::Primary, pressed: true, .. } if covered.lets_through(pos))
    }) {
        response.request_focus();
    }
    if response.has_focus() {
        ui.memory_mut(|m| {
            m.set_focus_lock_filter(
                response.id,
                egui::EventFilter {
                    tab: true,
                    horizontal_arrows: true,
                    vertical_arrows: true,
                    // Escape releases the focus, so the keyboard is never trapped here.
                    escape: false,
                },
            );
        });
        let now = ui.input(|i| i.time);
        for key in KeyAction::read(ui.ctx()) {
            key.apply(model, transform, now);
        }
    }
    let gesture = &mut input.gesture;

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
        transform.pan += response.drag_delta();
    }
    outcome.view_changed = *transform != before_view;

    // Hover (mouse and hovering pens): the joint a press would grab highlights, and the cursor
    // shows that it can be grabbed.
    let hovered = match *gesture {
        CanvasGesture::Joint(joint) => {
            ui.ctx().set_cursor_icon(egui::CursorIcon::Grabbing);
            Some(joint)
        }
        CanvasGesture::Idle => hover
            .filter(|&pos| covered.lets_through(pos))
            .and_then(|pos| model.joint_near(transform.to_canvas(rect, pos), reach))
            .inspect(|_| ui.ctx().set_cursor_icon(egui::CursorIcon::Grab)),
        _ => None,
    };
    if !ui.is_rect_visible(rect) {
        return outcome;
    }

    paint_canvas(ui, rect, model, transform, reference, overlay, hovered);
    outcome
}

/// Where, over the canvas, input belongs to something else: a window, menu or modal above the
/// canvas's layer, or a widget drawn over it (the zoom buttons).
struct CoveredAreas {
    /// The canvas's layer.
    layer: egui::LayerId,
    /// The canvas's own interaction rect.
    canvas: Rect,
    /// The interactive widgets of the last pass other than the canvas (and what contains it).
    widgets: Vec<Rect>,
    /// The context, to ask for the layer at a position.
    ctx: egui::Context,
}

impl CoveredAreas {
    fn new(ui: &egui::Ui, canvas: Rect) -> CoveredAreas {
        // Widgets from the last pass: this pass's zoom buttons are laid out after the canvas.
        // The canvas's own rect (and any container as large) is not a widget over it.
        let mut widgets = ui.ctx().interactive_rects_last_pass();
        widgets.retain(|w| w.intersects(canvas) && !w.expand(1.0).contains_rect(canvas));
        CoveredAreas {
            layer: ui.layer_id(),
            canvas,
            widgets,
            ctx: ui.ctx().clone(),
        }
    }

    /// True if input at `pos` is the canvas's: inside it, and nothing lies above it there.
    fn lets_through(&self, pos: Pos2) -> bool {
        self.canvas.contains(pos)
            && self.ctx.layer_id_at(pos).is_none_or(|l| l == self.layer)
            && !self.widgets.iter().any(|w| w.contains(pos))
    }
}

/// What one input event acts on.
struct EventTarget<'a, 'b> {
    model: &'a mut SketchModel,
    transform: CanvasTransform,
    rect: Rect,
    input: &'a mut CanvasInput,
    covered: &'b CoveredAreas,
    /// How near a placed joint a press must begin to grab it, canvas units.
    reach: f32,
    /// How far a press may move and still be a tap, logical pixels.
    max_click_dist: f32,
}

/// Applies one pointer or touch event to the sketch and the gesture in progress.
///
/// Touch screens send both `Event::Touch` and, for the first touch, pointer events that mimic a
/// mouse (egui-winit and eframe's web backend do); taps come from the pointer events and the
/// touch events count the fingers, so that a second finger or a palm cancels the tap.
fn handle_event(event: &egui::Event, target: &mut EventTarget<'_, '_>) {
    use egui::{Event, PointerButton, TouchPhase};
    let EventTarget {
        model,
        transform,
        rect,
        input,
        covered,
        reach,
        max_click_dist,
    } = target;
    match *event {
        Event::Touch { phase, .. } => match phase {
            TouchPhase::Start => {
                // Another pointer or touch is down: this is a pinch or a palm, never a tap.
                if input.touches_down > 0 || input.gesture != CanvasGesture::Idle {
                    if let CanvasGesture::Joint(_) = input.gesture {
                        model.end_gesture();
                    }
                    input.gesture = CanvasGesture::Navigate;
                }
                input.touches_down += 1;
            }
            TouchPhase::Move => {}
            TouchPhase::End | TouchPhase::Cancel => {
                input.touches_down = input.touches_down.saturating_sub(1);
            }
        },
        Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed: true,
            ..
        } => {
            input.gesture = if input.touches_down > 1 {
                CanvasGesture::Navigate
            } else if !covered.lets_through(pos) {
                CanvasGesture::Inert
            } else {
                let origin = transform.to_canvas(*rect, pos);
                CanvasGesture::Pressed {
                    origin,
                    origin_screen: pos,
                    joint: model.joint_near(origin, *reach),
                }
            };
        }
        Event::PointerButton {
            pos,
            button: PointerButton::Secondary | PointerButton::Middle,
            pressed: true,
            ..
        } if input.gesture == CanvasGesture::Idle && covered.lets_through(pos) => {
            input.gesture = CanvasGesture::Navigate;
        }
        Event::PointerMoved(pos) => match input.gesture {
            CanvasGesture::Pressed {
                origin,
                origin_screen,
                joint,
            } if pos.distance(origin_screen) > *max_click_dist => {
                // A press that moves drags the joint it began on, or places the next joint
                // where it began and drags that.
                model.begin_gesture();
                match joint.or_else(|| model.place_next(origin)) {
                    Some(joint) => {
                        model.select(joint);
                        model.drag_to(joint, transform.to_canvas(*rect, pos));
                        input.gesture = CanvasGesture::Joint(joint);
                    }
                    None => {
                        model.end_gesture();
                        input.gesture = CanvasGesture::Inert;
                    }
                }
            }
            CanvasGesture::Joint(joint) => model.drag_to(joint, transform.to_canvas(*rect, pos)),
            _ => {}
        },
        Event::PointerButton {
            button,
            pressed: false,
            ..
        } => match input.gesture {
            CanvasGesture::Pressed { origin, joint, .. } if button == PointerButton::Primary => {
                match joint {
                    Some(joint) => model.select(joint),
                    None => {
                        model.place_next(origin);
                    }
                }
                input.gesture = CanvasGesture::Idle;
            }
            CanvasGesture::Joint(_) if button == PointerButton::Primary => {
                model.end_gesture();
                input.gesture = CanvasGesture::Idle;
            }
            CanvasGesture::Inert if button == PointerButton::Primary => {
                input.gesture = CanvasGesture::Idle;
            }
            CanvasGesture::Navigate => input.gesture = CanvasGesture::Idle,
            _ => {}
        },
        Event::PointerGone => {
            // The pointer left the window mid-press: no tap; a drag ends where it got to.
            if let CanvasGesture::Joint(_) = input.gesture {
                model.end_gesture();
            }
            if input.touches_down == 0 {
                input.gesture = CanvasGesture::Idle;
            }
        }
        _ => {}
    }
}

/// The canvas's grid, lines `step` apart through `origin` across `rect`, as one mesh of flat
/// quads on pixel bounds: two triangles a line, where egui's feathered line segments are ten.
/// The lines span the canvas, so they need none of a segment's anti-aliased ends, and on pixel
/// bounds their sides need no anti-aliasing either.
fn grid_mesh(
    rect: Rect,
    origin: Pos2,
    step: f32,
    width: f32,
    colour: Color32,
    pixels_per_point: f32,
) -> egui::Mesh {
    use egui::emath::GuiRounding as _;
    let mut mesh = egui::Mesh::default();
    if step <= 0.0 || !rect.is_positive() {
        return mesh;
    }
    // A line's sides on pixel bounds, at least a pixel apart.
    let span = |centre: f32| {
        let low = (centre - width * 0.5).round_to_pixels(pixels_per_point);
        let high = (centre + width * 0.5).round_to_pixels(pixels_per_point);
        (low, high.max(low + 1.0 / pixels_per_point))
    };
    let mut x = origin.x - ((origin.x - rect.left()) / step).floor() * step;
    while x < rect.right() {
        let (left, right) = span(x);
        mesh.add_colored_rect(
            Rect::from_x_y_ranges(left..=right, rect.y_range()).intersect(rect),
            colour,
        );
        x += step;
    }
    let mut y = origin.y - ((origin.y - rect.top()) / step).floor() * step;
    while y < rect.bottom() {
        let (top, bottom) = span(y);
        mesh.add_colored_rect(
            Rect::from_x_y_ranges(rect.x_range(), top..=bottom).intersect(rect),
            colour,
        );
        y += step;
    }
    mesh
}

fn paint_canvas(
    ui: &egui::Ui,
    rect: Rect,
    model: &SketchModel,
    transform: &CanvasTransform,
    reference: Option<(&ReferenceImage, f32)>,
    overlay: Option<[glam::Vec2; JOINT_COUNT]>,
    hovered: Option<Joint>,
) {
    let painter = ui.painter_at(rect);
    // No paper of its own: the canvas lies on the panels' colour (eframe's clear colour), which
    // a software rasteriser fills for nothing, while a fill of the canvas's 40 % of the window
    // and the template's paper cost it a third of its work a frame (BENCHMARKS.md, "Shipped:
    // the canvas and the template on the panels' colour"). Its outline and grid mark it.
    painter.rect_stroke(
        rect,
        0.0,
        egui::Stroke::new(tokens::CANVAS_OUTLINE_WIDTH_PX, tokens::PANEL),
        egui::StrokeKind::Inside,
    );

    // A light grid, to show zoom and pan.
    let step = tokens::GRID_STEP_UNITS * transform.zoom;
    if step >= tokens::GRID_MIN_STEP_PX {
        let origin = transform.to_screen(rect, glam::Vec2::ZERO);
        painter.add(grid_mesh(
            rect,
            origin,
            step,
            tokens::GRID_STROKE_WIDTH_PX,
            tokens::GRID_LINE,
            ui.ctx().pixels_per_point(),
        ));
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
            discs::ring(
                &painter,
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
    let r = tokens::JOINT_DOT_RADIUS_PX;
    // The selection's ring first, then the hover's disc and the dots, then the labels: the
    // discs share one texture, so painted one after another they are one draw call (`discs`).
    if let Some(p) = selected.and_then(|joint| screen[joint.index()]) {
        discs::ring(
            &painter,
            p,
            r + tokens::SELECTED_RING_GAP_PX,
            Stroke::new(tokens::SELECTED_RING_WIDTH_PX, tokens::ACCENT),
        );
    }
    if let Some(p) = hovered.and_then(|joint| screen[joint.index()]) {
        discs::disc(
            &painter,
            p,
            tokens::JOINT_HOVER_RADIUS_PX,
            tokens::JOINT_HOVER,
        );
    }
    for joint in Joint::ALL {
        let Some(p) = screen[joint.index()] else {
            continue;
        };
        let fill = if next == Some(joint) {
            tokens::NEXT_JOINT
        } else {
            tokens::PLACED_JOINT
        };
        discs::ringed_dot(
            &painter,
            p,
            r,
            fill,
            Stroke::new(tokens::JOINT_DOT_OUTLINE_PX, tokens::HALO),
        );
    }
    let font = egui::FontId::proportional(tokens::CAPTION_TEXT_PX);
    for joint in Joint::ALL {
        let Some(p) = screen[joint.index()] else {
            continue;
        };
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_one_pixel_aligned_quad_a_line_within_the_canvas() {
        let rect = Rect::from_min_max(pos2(238.0, 65.0), pos2(842.0, 743.0));
        let origin = pos2(540.3, 404.7);
        for pixels_per_point in [1.0, 1.5, 2.0] {
            let mesh = grid_mesh(rect, origin, 40.0, 1.0, Color32::BLACK, pixels_per_point);
            let quads: Vec<Rect> = mesh
                .indices
                .chunks(6)
                .map(|quad| {
                    Rect::from_points(
                        &quad
                            .iter()
                            .map(|&i| mesh.vertices[i as usize].pos)
                            .collect::<Vec<_>>(),
                    )
                })
                .collect();
            // Lines every 40 points through the origin: 15 columns and 17 rows here.
            let columns = quads.iter().filter(|q| q.height() == rect.height()).count();
            let rows = quads.iter().filter(|q| q.width() == rect.width()).count();
            assert_eq!((columns, rows), (15, 17), "at {pixels_per_point} px/pt");
            for quad in &quads {
                assert!(rect.contains_rect(*quad));
                // The line's sides; its ends are the canvas's.
                let sides = if quad.height() == rect.height() {
                    [quad.min.x, quad.max.x]
                } else {
                    [quad.min.y, quad.max.y]
                };
                for edge in sides {
                    let px = edge * pixels_per_point;
                    assert!((px - px.round()).abs() < 1e-3, "{edge} off the pixels");
                }
                // One point wide: a pixel, or two at two pixels a point.
                assert!(
                    (quad.width().min(quad.height()) - 1.0).abs() < 0.34,
                    "{quad:?}"
                );
            }
            // A column passes through the origin.
            assert!(quads.iter().any(|q| q.x_range().contains(origin.x)));
        }
    }
}
