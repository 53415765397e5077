//! The toolbar along the top: undo, redo, clear and mirror the sketch; open, fade and hide a
//! reference image; open another database; the About box.

use super::Action;
use super::dialogs::DialogPurpose;
use crate::sketch::{SketchEdit, SketchModel};
use crate::tokens;
use egui::{Align, Layout, RichText};

/// What the toolbar shows and edits.
pub struct ToolbarParams<'a> {
    /// The sketch, for what can be undone, redone, cleared or mirrored.
    pub model: &'a SketchModel,
    /// Whether a reference image is shown (its opacity slider and "Hide image" appear).
    pub reference_shown: bool,
    /// The reference image's opacity, 0 to 1.
    pub reference_opacity: &'a mut f32,
    /// Whether a database is loading ("Database…" waits for it).
    pub database_loading: bool,
}

/// The toolbar; returns what was asked.
pub fn toolbar_ui(ui: &mut egui::Ui, params: ToolbarParams<'_>) -> Option<Action> {
    let ToolbarParams {
        model,
        reference_shown,
        reference_opacity,
        database_loading,
    } = params;
    let mut action = None;
    ui.horizontal(|ui| {
        ui.label(RichText::new("Kamae").heading().strong().color(tokens::INK));
        ui.add_space(tokens::TOOLBAR_TITLE_SPACE_PX);
        let edits = [
            ("Undo", model.can_undo(), Some("Ctrl+Z"), SketchEdit::Undo),
            (
                "Redo",
                model.can_redo(),
                Some("Ctrl+Shift+Z or Ctrl+Y"),
                SketchEdit::Redo,
            ),
            ("Clear", !model.is_empty(), None, SketchEdit::Clear),
            ("Mirror", !model.is_empty(), None, SketchEdit::Mirror),
        ];
        for (text, enabled, shortcut, edit) in edits {
            let mut response = ui.add_enabled(enabled, egui::Button::new(text));
            if let Some(shortcut) = shortcut {
                response = response.on_hover_text(shortcut);
            }
            if response.clicked() {
                action = Some(Action::Edit(edit));
            }
        }
        ui.separator();
        if ui.button("Image…").clicked() {
            action = Some(Action::OpenDialog(DialogPurpose::OpenImage));
        }
        if reference_shown {
            ui.add(
                egui::Slider::new(reference_opacity, 0.0..=1.0)
                    .text("Opacity")
                    .fixed_decimals(2),
            );
            if ui.button("Hide image").clicked() {
                action = Some(Action::HideReference);
            }
        }
        ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
            if ui.button("About").clicked() {
                action = Some(Action::ShowAbout);
            }
            if ui
                .add_enabled(!database_loading, egui::Button::new("Database…"))
                .clicked()
            {
                action = Some(Action::OpenDialog(DialogPurpose::OpenDatabase));
            }
        });
    });
    action
}
