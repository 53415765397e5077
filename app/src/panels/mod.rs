//! The app's panels and modals, one a file, each drawn by a `..._ui` function or method. A
//! panel changes its own state; what it asks of the rest of the app it returns as an
//! [`Action`], which [`crate::app::KamaeApp`] applies.
//!
//! * [`toolbar`]: undo, redo, clear, mirror, the reference image, the database, About.
//! * [`template_panel`]: the template figure with the next joint and "Remove".
//! * [`canvas_panel`]: the sketch canvas with its zoom buttons.
//! * [`layout`]: where the panels go by window width, the narrow layout's "Sketch |
//!   Results" switch, and keeping the sketch in view when the canvas changes size.
//! * [`results`]: the search settings, the result grid and the score plot; [`result_card`]
//!   draws one result.
//! * [`viewer_panel`]: the 3D view of a result, with its controls and exports; [`scrubber`]
//!   plays the motion around it.
//! * [`status_bar`]: timings, the database's size and the newest notice.
//! * [`about`]: the About box.
//! * [`dialogs`]: the file dialog, for what it is open for.

pub mod about;
pub mod canvas_panel;
pub mod dialogs;
pub mod layout;
pub mod result_card;
pub mod results;
pub mod scrubber;
pub mod status_bar;
pub mod template_panel;
pub mod toolbar;
pub mod viewer_panel;

use crate::sketch::SketchEdit;
use dialogs::DialogPurpose;
use kamae_core::search::Hit;
use std::path::PathBuf;

/// What a panel asks of the app.
#[must_use]
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Edit the sketch.
    Edit(SketchEdit),
    /// Open the file dialog for a purpose.
    OpenDialog(DialogPurpose),
    /// Stop showing the reference image.
    HideReference,
    /// Show the About box.
    ShowAbout,
    /// Open the 3D view of a result.
    SelectResult(Hit),
    /// Close the 3D view.
    CloseViewer,
    /// Put an image of the 3D view on the clipboard.
    CopyImage,
    /// Start reading a database file; the one in use stays until it is ready.
    OpenDatabase(PathBuf),
    /// Start reading a reference image.
    OpenReferenceImage {
        /// The image file.
        path: PathBuf,
        /// Longest side kept, pixels (the GPU's texture limit).
        max_side_px: usize,
    },
    /// Save the 3D view as a PNG file.
    SavePng(PathBuf),
    /// Save the shown pose's joints as a JSON file.
    SaveJson(PathBuf),
    /// Save the shown pose as a one-frame BVH file (refined when shown refined).
    SaveBvh(PathBuf),
    /// Save the motion around the selected pose, as captured, as a BVH file.
    SaveBvhClip(PathBuf),
    /// Make this pose (a frame of the selected pose's trial, from the scrubber) the selected
    /// result: its camera fitted to the sketch anew, refined with "Follow drawing".
    UseClipFrame(u32),
}

/// Escape closes the topmost of an open menu, a modal and the 3D view. Menus (egui popups)
/// and modals (the About box, the file dialog: `modal_open`) close themselves on Escape, so
/// the key is left to them; otherwise, with the 3D view shown, it is consumed and closes it.
pub fn escape_action(ctx: &egui::Context, modal_open: bool, viewer_shown: bool) -> Option<Action> {
    if modal_open || egui::Popup::is_any_open(ctx) || !viewer_shown {
        return None;
    }
    ctx.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::Escape))
        .then_some(Action::CloseViewer)
}

/// A button that stays down while `value` is true; framed either way, so that it reads as a
/// button without hovering.
pub fn toggle_button(ui: &mut egui::Ui, value: &mut bool, text: &str) -> egui::Response {
    let mut response = ui.add(egui::Button::new(text).selected(*value));
    if response.clicked() {
        *value = !*value;
        response.mark_changed();
    }
    response
}
