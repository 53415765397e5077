//! The 3D view panel beside the canvas: the selected result's source and how far it was bent
//! into the drawing, the 3D view ([`crate::viewer`]) with the sketch over it if asked, and its
//! controls: reset, the overlays, and the exports (PNG, clipboard, joints as JSON, BVH), which
//! use the pose as shown (refined, with "Follow drawing"; the frame the scrubber shows, as
//! captured, when it is away from the match). Under the 3D view the scrubber
//! ([`super::scrubber`]) plays the motion around the pose; the Export menu also offers that
//! motion as a BVH clip, as captured.

use super::result_card::{AS_CAPTURED, refinement_note};
use super::scrubber::Scrubber;
use super::{Action, toggle_button};
use crate::persist::Settings;
use crate::sketch::SketchModel;
use crate::tokens;
use crate::viewer::{Viewer, viewer_ui};
use egui::{Align, Layout, RichText, Vec2};
use kamae_core::refine::Refinement;
use kamae_core::search::Hit;
use kamae_core::{Database, JOINT_COUNT, Sketch, View};

/// The long sides offered for exported images, pixels.
pub const EXPORT_SIDES_PX: [u32; 4] = [512, 1024, 2048, 4096];

/// Shortest long side of an exported image, pixels.
pub const MIN_EXPORT_SIDE_PX: u32 = 16;

/// The seconds either side of the pose offered for the scrubber and BVH clips.
pub const CLIP_SECONDS_OFFERED: [f32; 3] = [1.0, 2.0, 4.0];

/// What the Export menu says of a clip.
pub const CLIP_AS_CAPTURED_NOTE: &str =
    "A clip is exported as captured: the motion of the source trial, not bent to the drawing.";

/// The 3D view panel's state.
#[derive(Clone, Debug)]
pub struct ViewerPanel {
    /// The result shown, if any.
    pub shown: Option<Viewer>,
    /// The scrubber over the motion around the pose shown.
    pub scrubber: Scrubber,
    /// The 3D view's size when last drawn, logical pixels (exports keep its aspect).
    size: Vec2,
}

impl Default for ViewerPanel {
    fn default() -> Self {
        ViewerPanel {
            shown: None,
            scrubber: Scrubber::default(),
            size: tokens::VIEWER_INITIAL_SIZE,
        }
    }
}

impl ViewerPanel {
    /// Shows `hit` of `db`, from `fitted` (its fitted view) when given; `mirrored` when it
    /// matched the sketch with its sides swapped; as `refinement` made it when given. The
    /// result already shown keeps its camera and takes `refinement`.
    pub fn show(
        &mut self,
        db: &Database,
        hit: Hit,
        fitted: Option<View>,
        mirrored: bool,
        refinement: Option<&Refinement>,
    ) {
        if let Some(viewer) = self.shown.as_mut().filter(|v| v.pose == hit.pose) {
            viewer.set_refinement(db, refinement);
            return;
        }
        self.shown = Viewer::new(db, hit.pose, hit.view, fitted, refinement);
        self.scrubber = Scrubber::default();
        if let Some(viewer) = self.shown.as_mut() {
            viewer.mirrored = mirrored;
        }
    }

    /// Makes `pose` (a frame of the shown pose's trial) the pose shown, as a result the search
    /// does not rank: seen from the shown pose's matched view, matched the same way round, as
    /// captured, until the next answer fits its camera to the sketch (the camera goes there)
    /// and, with "Follow drawing", bends it ([`crate::search::SearchState::pin`]). `fitted`
    /// and `refinement` are the results' fit and refinement of it, when the search ranks it.
    pub fn use_frame(
        &mut self,
        db: &Database,
        pose: u32,
        fitted: Option<View>,
        refinement: Option<&Refinement>,
    ) {
        let Some(old) = self.shown.as_ref() else {
            return;
        };
        let (view, start, mirrored) = (old.matched_view, old.start, old.mirrored);
        let Some(mut viewer) =
            Viewer::new(db, pose, view, Some(fitted.unwrap_or(start)), refinement)
        else {
            return;
        };
        viewer.mirrored = mirrored;
        viewer.awaiting_fit = fitted.is_none();
        self.shown = Some(viewer);
        self.scrubber = Scrubber::default();
    }

    /// Shows the pose shown as `refinement` (a newer answer's refinement of it) makes it, or
    /// as captured for `None`, matched from `matched` (the newer answer's fitted view of it),
    /// which its overlay on the sketch is drawn from; the camera the artist turned stays.
    pub fn follow(
        &mut self,
        db: &Database,
        refinement: Option<&Refinement>,
        matched: Option<View>,
    ) {
        if let Some(viewer) = self.shown.as_mut() {
            if let Some(view) = matched {
                viewer.take_fit(view);
            }
            viewer.set_refinement(db, refinement);
        }
    }

    /// The pose shown, to keep fitted and refined while the drawing changes
    /// ([`crate::search::SearchState::pin`]).
    pub fn pinned(&self) -> Option<crate::search::Pinned> {
        self.shown.as_ref().map(|v| crate::search::Pinned {
            pose: v.pose,
            mirrored: v.mirrored,
            start: v.start,
        })
    }

    /// The pose shown, if any.
    pub fn pose(&self) -> Option<u32> {
        self.shown.as_ref().map(|v| v.pose)
    }

    /// The pose drawn: the frame the scrubber shows when it is away from the pose, else the
    /// pose (what the exports of one pose are named by).
    pub fn pose_drawn(&self) -> Option<u32> {
        self.shown.as_ref().map(|v| v.frame_shown.unwrap_or(v.pose))
    }

    /// The sketch the way the shown result matched it: as drawn, or with its sides swapped.
    pub fn sketch_as_matched(&self, sketch: &Sketch) -> Sketch {
        if self.shown.as_ref().is_some_and(|v| v.mirrored) {
            kamae_core::query::sides_swapped(sketch)
        } else {
            *sketch
        }
    }

    /// The shown result's joints from its matched view, fitted onto `sketch_as_matched`: a
    /// refined pose's through its refinement's overlay (the fit it was bent for), another's
    /// by a fit made here.
    pub fn match_overlay(&self, sketch_as_matched: &Sketch) -> Option<[glam::Vec2; JOINT_COUNT]> {
        let viewer = self.shown.as_ref()?;
        let camera = viewer.start.camera();
        let projected = viewer.joints.map(|j| camera.project(j));
        if let Some(refined) = viewer.refined() {
            return Some(projected.map(|p| refined.overlay.apply(p)));
        }
        let (mapped, _) = kamae_core::align::overlay_on_sketch(&projected, sketch_as_matched);
        Some(mapped)
    }

    /// How the shown pose follows the drawing ("bent 14°", why not, or "as captured"); `None`
    /// with "Follow drawing" off.
    pub fn note(&self, settings: &Settings) -> Option<String> {
        let viewer = self.shown.as_ref()?;
        if viewer.frame_shown.is_some() {
            return Some(AS_CAPTURED.to_owned());
        }
        match &viewer.refinement {
            Some(refinement) => Some(refinement_note(refinement)),
            None => (settings.search.follow_drawing && settings.search.rerank)
                .then(|| AS_CAPTURED.to_owned()),
        }
    }

    /// The export size: the 3D view's aspect, with a long side of `long_side_px`.
    pub fn export_size(&self, long_side_px: u32) -> (u32, u32) {
        let long = long_side_px.max(MIN_EXPORT_SIDE_PX) as f32;
        let (w, h) = (self.size.x.max(1.0), self.size.y.max(1.0));
        let k = long / w.max(h);
        (
            (w * k).round().max(1.0) as u32,
            (h * k).round().max(1.0) as u32,
        )
    }

    /// The panel, when a result is shown: its source, the 3D view with the sketch over it
    /// when asked (and at least two of its joints are placed), and the controls, which edit
    /// `settings`. Returns what was asked.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        db: &Database,
        settings: &mut Settings,
        sketch: &SketchModel,
    ) -> Option<Action> {
        let pose = self.shown.as_ref()?.pose;
        let source = db.pose(pose).map(|p| {
            let description = if p.trial.description.is_empty() {
                "(no description)".to_owned()
            } else {
                p.trial.description.clone()
            };
            format!(
                "{description} · subject {} trial {} · frame {}",
                p.trial.subject, p.trial.trial, p.frame
            )
        });
        let note = self.note(settings);
        let mut action = None;
        let mut reset = false;
        ui.horizontal(|ui| {
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                if ui.button("Close view").clicked() {
                    action = Some(Action::CloseViewer);
                }
                if let Some(note) = note {
                    ui.label(RichText::new(note).color(tokens::CARD_NOTE_INK));
                }
                ui.with_layout(Layout::left_to_right(Align::Center), |ui| {
                    ui.add(
                        egui::Label::new(RichText::new(source.unwrap_or_default()).strong())
                            .truncate(),
                    );
                });
            });
        });
        egui::Panel::bottom("viewer-controls")
            .resizable(false)
            .show_separator_line(false)
            .frame(egui::Frame::NONE.inner_margin(tokens::CONTROL_STRIP_MARGIN))
            .show(ui, |ui| {
                ui.horizontal_wrapped(|ui| {
                    reset = ui.button("Reset view").clicked();
                    toggle_button(ui, &mut settings.show_sketch_in_3d, "Sketch on 3D")
                        .on_hover_text("Draw the sketch over this pose");
                    toggle_button(ui, &mut settings.show_match_on_sketch, "Match on sketch")
                        .on_hover_text("Lay this pose over the sketch");
                    if let Some(export) =
                        export_menu_ui(ui, &mut settings.export_side_px, &mut settings.clip_seconds)
                    {
                        action = Some(export);
                    }
                });
            });
        // Added after the controls, so it sits above them: right under the 3D view.
        self.scrubber.sync(db, Some(pose), settings.clip_seconds);
        egui::Panel::bottom("viewer-scrubber")
            .resizable(false)
            .show_separator_line(false)
            .frame(egui::Frame::NONE.inner_margin(tokens::CONTROL_STRIP_MARGIN))
            .show(ui, |ui| {
                if let Some(scrubbed) = self.scrubber.ui(ui, db) {
                    action = Some(scrubbed);
                }
            });
        let sketch_placed = sketch.placed_count();
        let sketch = self.sketch_as_matched(sketch.joints());
        let show_sketch = settings.show_sketch_in_3d && sketch_placed >= 2;
        if let Some(viewer) = self.shown.as_mut() {
            viewer.show_frame(db, self.scrubber.frame_away());
            self.size = ui.available_size();
            viewer_ui(ui, viewer, show_sketch.then_some(&sketch));
            if reset {
                viewer.reset();
            }
        }
        action
    }
}

/// The export menu: the image size and the three image and joint exports, then the BVH
/// exports: the pose as shown, and the clip (its seconds either side), as captured.
fn export_menu_ui(
    ui: &mut egui::Ui,
    export_side_px: &mut u32,
    clip_seconds: &mut f32,
) -> Option<Action> {
    let mut action = None;
    let keep_open = egui::containers::menu::MenuConfig::new()
        .close_behavior(egui::PopupCloseBehavior::CloseOnClickOutside);
    egui::containers::menu::MenuButton::new("Export")
        .config(keep_open)
        .ui(ui, |ui| {
            ui.set_min_width(tokens::EXPORT_MENU_MIN_WIDTH_PX);
            ui.label(RichText::new("Image size (long side)").weak());
            ui.horizontal(|ui| {
                for side in EXPORT_SIDES_PX {
                    let chosen = *export_side_px == side;
                    let button = egui::Button::selectable(chosen, side.to_string())
                        .min_size(tokens::MIN_TARGET);
                    if ui.add(button).clicked() {
                        *export_side_px = side;
                    }
                }
            });
            let exports = [
                (
                    "Save PNG…",
                    Action::OpenDialog(super::dialogs::DialogPurpose::SavePng),
                ),
                ("Copy image", Action::CopyImage),
                (
                    "Save joints as JSON…",
                    Action::OpenDialog(super::dialogs::DialogPurpose::SaveJson),
                ),
            ];
            for (text, export) in exports {
                if ui.button(text).clicked() {
                    action = Some(export);
                    ui.close();
                }
            }
            ui.separator();
            ui.label(RichText::new("BVH, for Blender, Maya and game engines").weak());
            if ui
                .button("Save pose as BVH…")
                .on_hover_text("One frame: the pose as shown, bent to the drawing when it is")
                .clicked()
            {
                action = Some(Action::OpenDialog(super::dialogs::DialogPurpose::SaveBvh));
                ui.close();
            }
            ui.label(RichText::new("Clip: seconds either side").weak());
            ui.horizontal(|ui| {
                for seconds in CLIP_SECONDS_OFFERED {
                    let chosen = *clip_seconds == seconds;
                    let button = egui::Button::selectable(chosen, format!("{seconds} s"))
                        .min_size(tokens::MIN_TARGET);
                    if ui.add(button).clicked() {
                        *clip_seconds = seconds;
                    }
                }
            });
            if ui.button("Save clip as BVH…").clicked() {
                action = Some(Action::OpenDialog(
                    super::dialogs::DialogPurpose::SaveBvhClip,
                ));
                ui.close();
            }
            ui.add(egui::Label::new(RichText::new(CLIP_AS_CAPTURED_NOTE).weak()).wrap());
        });
    action
}
