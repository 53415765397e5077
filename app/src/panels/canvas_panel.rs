//! The canvas panel: the sketch canvas ([`crate::canvas`]) with zoom buttons over its
//! bottom-right corner, for pens without a wheel or pinch.

use crate::canvas::{
    CanvasGesture, CanvasInput, CanvasParams, CanvasTransform, ReferenceImage, canvas_ui,
};
use crate::sketch::SketchModel;
use crate::tokens;
use egui::{Pos2, Rect, RichText, Stroke, UiBuilder, vec2};
use kamae_core::JOINT_COUNT;

/// How much one tap of a zoom button zooms.
pub const ZOOM_STEP: f32 = 1.25;

/// A zoom button's meaning.
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ZoomAction {
    /// Zoom out by [`ZOOM_STEP`] about the canvas's centre.
    Out,
    /// Zoom in by [`ZOOM_STEP`] about the canvas's centre.
    In,
    /// Back to zoom 1, no pan.
    Reset,
}

impl ZoomAction {
    /// The buttons, left to right: symbol, accessible name, meaning and width.
    const BUTTONS: [(&'static str, &'static str, ZoomAction, f32); 3] = [
        ("−", "Zoom out", ZoomAction::Out, tokens::MIN_TARGET_PX),
        ("+", "Zoom in", ZoomAction::In, tokens::MIN_TARGET_PX),
        (
            "1:1",
            "Reset zoom",
            ZoomAction::Reset,
            tokens::MIN_TARGET_PX + tokens::ZOOM_RESET_EXTRA_WIDTH_PX,
        ),
    ];

    /// Applies the zoom to `transform` of the canvas at `canvas`.
    pub fn apply(self, transform: &mut CanvasTransform, canvas: Rect) {
        let centre = canvas.center();
        match self {
            ZoomAction::Out => transform.zoom_about(canvas, centre, 1.0 / ZOOM_STEP),
            ZoomAction::In => transform.zoom_about(canvas, centre, ZOOM_STEP),
            ZoomAction::Reset => *transform = CanvasTransform::default(),
        }
    }
}

/// The canvas's state between frames: its zoom and pan, the gesture in progress, and where it
/// was drawn last.
#[derive(Clone, Copy, Debug)]
pub struct CanvasPanel {
    /// Zoom and pan.
    pub transform: CanvasTransform,
    /// The gesture in progress and the touches down.
    pub input: CanvasInput,
    /// The canvas rect of the last frame, logical pixels.
    pub rect: Rect,
    /// The canvas widget's id, once drawn (for its keyboard focus).
    pub id: Option<egui::Id>,
}

impl CanvasPanel {
    /// A canvas at `transform`, not drawn yet.
    pub fn new(transform: CanvasTransform) -> CanvasPanel {
        CanvasPanel {
            transform,
            input: CanvasInput::default(),
            rect: Rect::NOTHING,
            id: None,
        }
    }

    /// True while the canvas has egui's keyboard focus (after a press on it).
    pub fn has_focus(&self, ctx: &egui::Context) -> bool {
        self.id.is_some_and(|id| ctx.memory(|m| m.has_focus(id)))
    }

    /// Where a canvas-space point is on screen (last frame's layout).
    pub fn to_screen(&self, p: glam::Vec2) -> Pos2 {
        self.transform.to_screen(self.rect, p)
    }

    /// True while a joint is being dragged.
    pub fn dragging_joint(&self) -> bool {
        matches!(self.input.gesture, CanvasGesture::Joint(_))
    }

    /// The canvas in `rect`, editing `model`, over `reference` (with its opacity) and under
    /// `overlay` (the selected result's joints, canvas space).
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        rect: Rect,
        model: &mut SketchModel,
        reference: Option<(&ReferenceImage, f32)>,
        overlay: Option<[glam::Vec2; JOINT_COUNT]>,
    ) {
        let outcome = ui
            .scope_builder(UiBuilder::new().max_rect(rect), |ui| {
                canvas_ui(
                    ui,
                    CanvasParams {
                        model,
                        transform: &mut self.transform,
                        input: &mut self.input,
                        reference,
                        overlay,
                    },
                )
            })
            .inner;
        self.rect = outcome.rect;
        self.id = Some(outcome.id);
        if let Some(zoom) = zoom_buttons_ui(ui, outcome.rect) {
            zoom.apply(&mut self.transform, outcome.rect);
        }
    }
}

/// Zoom buttons over the canvas's bottom-right corner; returns the one tapped.
fn zoom_buttons_ui(ui: &mut egui::Ui, canvas: Rect) -> Option<ZoomAction> {
    let gap = tokens::GAP_PX;
    let total: f32 = ZoomAction::BUTTONS.iter().map(|b| b.3 + gap).sum();
    let mut x = canvas.right() - total;
    let y = canvas.bottom() - gap - tokens::MIN_TARGET_PX;
    let mut tapped = None;
    for (text, name, zoom, width) in ZoomAction::BUTTONS {
        let rect = Rect::from_min_size(egui::pos2(x, y), vec2(width, tokens::MIN_TARGET_PX));
        x += width + gap;
        let button = egui::Button::new(RichText::new(text).size(tokens::ZOOM_BUTTON_TEXT_PX))
            .fill(tokens::OVERLAY_BUTTON_FILL)
            .stroke(Stroke::new(tokens::HAIRLINE_PX, tokens::PANEL));
        let response = ui
            .put(rect, button)
            .accessible_name(name)
            .on_hover_text(name);
        if response.clicked() {
            tapped = Some(zoom);
        }
    }
    tapped
}
