//! The panel on the left: the template figure that shows and chooses the next joint, how many
//! are placed, "Remove" for the selected joint, and how to move and zoom.

use super::Action;
use crate::sketch::{SketchEdit, SketchModel};
use crate::{template, tokens};
use egui::{RichText, vec2};
use kamae_core::JOINT_COUNT;

/// The template panel; a tap on the figure chooses the next joint in `model` directly.
pub fn template_panel_ui(ui: &mut egui::Ui, model: &mut SketchModel) -> Option<Action> {
    ui.add_space(tokens::PARAGRAPH_SPACE_PX);
    ui.heading("Joints");
    ui.label(RichText::new("Tap a joint to place it next.").weak());
    template::template_ui(ui, model);
    ui.add_space(tokens::SMALL_SPACE_PX);
    match model.next_joint() {
        Some(j) => ui.label(
            RichText::new(format!("Next: {}", j.label()))
                .color(tokens::NEXT_JOINT)
                .strong(),
        ),
        None => ui.label(
            RichText::new("All joints placed")
                .color(tokens::PLACED_JOINT)
                .strong(),
        ),
    };
    ui.label(format!("{} of {JOINT_COUNT} placed", model.placed_count()));
    let selected = model.selected();
    let label = match selected {
        Some(j) => format!("Remove {}", j.label().to_lowercase()),
        None => "Remove joint".to_owned(),
    };
    let mut action = None;
    if ui
        .add_enabled(
            selected.is_some(),
            egui::Button::new(label).min_size(vec2(ui.available_width(), 0.0)),
        )
        .clicked()
        && let Some(j) = selected
    {
        action = Some(Action::Edit(SketchEdit::Remove(j)));
    }
    ui.add_space(tokens::GAP_PX);
    ui.label(
        RichText::new(
            "Drag a placed joint to move it. Pinch, or scroll with Ctrl held, to zoom; \
             two fingers or the wheel pan.",
        )
        .weak()
        .size(tokens::HINT_TEXT_PX),
    );
    action
}
