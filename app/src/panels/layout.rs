//! Where the panels go by window width, the "Sketch | Results" switch of the narrow layout, and
//! keeping the whole sketch in view when the canvas changes size.
//!
//! From [`tokens::NARROW_LAYOUT_BELOW_PX`] up, the template, the canvas and the results sit
//! side by side, and the 3D view shares the central area with the canvas. Below it, the
//! template and the canvas take the whole width (so the canvas keeps at least
//! [`tokens::NARROW_CANVAS_MIN_SHARE`] of it), and the results and the 3D view are a second
//! view, chosen with the switch under the toolbar.

use crate::canvas::CanvasTransform;
use crate::panels::canvas_panel::CanvasPanel;
use crate::sketch::SketchModel;
use crate::tokens;
use egui::{Rect, Vec2, vec2};
use kamae_core::Joint;

/// True when a window `width` logical pixels wide takes the narrow layout.
pub fn is_narrow(width: f32) -> bool {
    width < tokens::NARROW_LAYOUT_BELOW_PX
}

/// What the central area shows in the narrow layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NarrowView {
    /// The template and the canvas.
    #[default]
    Sketch,
    /// The results, and the 3D view when a result is shown.
    Results,
}

/// A fit made to keep the sketch in view, undone when the canvas gets its old size back.
#[derive(Clone, Copy, Debug)]
struct AutoFit {
    /// The artist's zoom and pan before the fit.
    before: CanvasTransform,
    /// The zoom and pan the fit set.
    fitted: CanvasTransform,
    /// The canvas's size before the fit, logical pixels.
    size_before: Vec2,
}

/// The layout's state between frames.
#[derive(Clone, Debug, Default)]
pub struct LayoutState {
    /// The view shown in the narrow layout.
    pub narrow_view: NarrowView,
    /// The canvas rect laid out last, logical pixels.
    last_canvas: Option<Rect>,
    /// The fit in force, if the canvas was re-fitted.
    fit: Option<AutoFit>,
    /// The panels laid out this frame, by name, with their outer rects.
    panels: Vec<(&'static str, Rect)>,
}

impl LayoutState {
    /// The panels laid out in the last frame ("toolbar", "template", "results", "central"…),
    /// with their outer rects in logical pixels: for layout tests.
    pub fn panels(&self) -> &[(&'static str, Rect)] {
        &self.panels
    }

    /// Forgets the last frame's panels (at the start of a frame).
    pub fn begin_frame(&mut self) {
        self.panels.clear();
    }

    /// Records that the panel `name` was laid out at `rect`.
    pub fn record_panel(&mut self, name: &'static str, rect: Rect) {
        self.panels.push((name, rect));
    }

    /// Called before the canvas is drawn at `rect`: when the canvas changed size (the 3D view
    /// opened, the window was resized) and a placed joint would fall outside it, zooms out and
    /// centres the sketch so that the whole of it shows; when the canvas gets back the size it
    /// had before, and the artist has not zoomed or panned since, restores their view.
    pub fn keep_sketch_visible(
        &mut self,
        canvas: &mut CanvasPanel,
        rect: Rect,
        model: &SketchModel,
    ) {
        let last = self.last_canvas.replace(rect);
        let Some(last) = last else {
            return;
        };
        let resized = (last.size() - rect.size()).length() >= 0.5;
        // Never mid-gesture: the joint under the finger would jump away from it.
        if !resized || !rect.is_positive() || model.in_gesture() {
            return;
        }
        let untouched_fit = self.fit.filter(|fit| fit.fitted == canvas.transform);
        if let Some(fit) = untouched_fit
            && (fit.size_before - rect.size()).length() < 0.5
        {
            canvas.transform = fit.before;
            self.fit = None;
            return;
        }
        let points = Joint::ALL.into_iter().filter_map(|j| model.position(j));
        let Some(fitted) = fit_transform(canvas.transform, rect, points) else {
            return;
        };
        // A fit of a fit keeps the artist's own view and the size it belonged to.
        let (before, size_before) = match untouched_fit {
            Some(fit) => (fit.before, fit.size_before),
            None => (canvas.transform, last.size()),
        };
        self.fit = Some(AutoFit {
            before,
            fitted,
            size_before,
        });
        canvas.transform = fitted;
    }
}

/// The zoom and pan that show all of `points` (canvas space) inside `rect` with
/// [`tokens::SKETCH_FIT_MARGIN_PX`] to spare, zooming out from `current` only as far as
/// needed and centring them; `None` when they all show already (or there are none).
pub fn fit_transform(
    current: CanvasTransform,
    rect: Rect,
    points: impl IntoIterator<Item = glam::Vec2>,
) -> Option<CanvasTransform> {
    let points: Vec<glam::Vec2> = points.into_iter().collect();
    let inner =
        rect.shrink(tokens::SKETCH_FIT_MARGIN_PX.min(rect.width().min(rect.height()) / 4.0));
    if points
        .iter()
        .all(|&p| inner.contains(current.to_screen(rect, p)))
    {
        return None;
    }
    let first = *points.first()?;
    let (min, max) = points
        .iter()
        .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let extent = max - min;
    let zoom_for = |room: f32, span: f32| {
        if span > 0.0 {
            room / span
        } else {
            f32::INFINITY
        }
    };
    let zoom = current
        .zoom
        .min(zoom_for(inner.width(), extent.x))
        .min(zoom_for(inner.height(), extent.y))
        .clamp(CanvasTransform::MIN_ZOOM, CanvasTransform::MAX_ZOOM);
    let centre = (min + max) / 2.0;
    Some(CanvasTransform {
        zoom,
        pan: -vec2(centre.x, centre.y) * zoom,
    })
}

/// The "Sketch | Results" switch: two buttons side by side, the shown view's held down.
pub fn view_switch_ui(ui: &mut egui::Ui, view: &mut NarrowView) {
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = 0.0;
        let size = vec2(
            tokens::VIEW_SWITCH_SEGMENT_WIDTH_PX,
            tokens::VIEW_SWITCH_HEIGHT_PX,
        );
        for (text, choice) in [
            ("Sketch", NarrowView::Sketch),
            ("Results", NarrowView::Results),
        ] {
            let button = egui::Button::new(text)
                .selected(*view == choice)
                .min_size(size);
            if ui.add(button).clicked() {
                *view = choice;
            }
        }
    });
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use egui::pos2;

    fn canvas() -> Rect {
        Rect::from_min_size(pos2(100.0, 50.0), vec2(600.0, 800.0))
    }

    #[test]
    fn a_sketch_that_shows_is_left_alone() {
        let points = [
            glam::Vec2::new(-100.0, -200.0),
            glam::Vec2::new(100.0, 200.0),
        ];
        assert!(fit_transform(CanvasTransform::default(), canvas(), points).is_none());
        assert!(fit_transform(CanvasTransform::default(), canvas(), []).is_none());
    }

    #[test]
    fn a_sketch_cut_off_is_zoomed_out_and_centred_inside_the_margin() {
        let points = [
            glam::Vec2::new(-500.0, -100.0),
            glam::Vec2::new(300.0, 500.0),
            glam::Vec2::new(0.0, 0.0),
        ];
        let current = CanvasTransform {
            zoom: 1.5,
            pan: vec2(80.0, 0.0),
        };
        let fitted = fit_transform(current, canvas(), points).unwrap();
        assert!(fitted.zoom < current.zoom);
        let inner = canvas().shrink(tokens::SKETCH_FIT_MARGIN_PX - 0.01);
        for p in points {
            let on_screen = fitted.to_screen(canvas(), p);
            assert!(inner.contains(on_screen), "{p} at {on_screen:?}");
        }
        assert!(fit_transform(fitted, canvas(), points).is_none());
    }

    #[test]
    fn the_switch_threshold_is_the_token() {
        assert!(is_narrow(800.0));
        assert!(is_narrow(tokens::NARROW_LAYOUT_BELOW_PX - 1.0));
        assert!(!is_narrow(tokens::NARROW_LAYOUT_BELOW_PX));
        assert!(!is_narrow(1280.0));
    }
}
