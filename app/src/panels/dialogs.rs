//! The file dialog ([`crate::file_dialog`]) and what it is open for: what it is titled, which
//! files it lists, and what choosing one asks of the app.

use super::Action;
use crate::file_dialog::{DialogMode, DialogOutcome, FileDialog};
use crate::library::DB_EXTENSIONS;
use crate::reference::IMAGE_EXTENSIONS;
use std::path::{Path, PathBuf};

/// What a file dialog is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DialogPurpose {
    /// Open a pose database.
    OpenDatabase,
    /// Open a reference image to sketch over.
    OpenImage,
    /// Save the 3D view as a PNG.
    SavePng,
    /// Save the shown pose's joints as JSON.
    SaveJson,
    /// Save the shown pose as a one-frame BVH file.
    SaveBvh,
    /// Save the motion around the selected pose as a BVH file.
    SaveBvhClip,
}

impl DialogPurpose {
    /// The dialog's title, mode and extensions.
    fn dialog_kind(self) -> (&'static str, DialogMode, &'static [&'static str]) {
        match self {
            DialogPurpose::OpenDatabase => {
                ("Open a pose database", DialogMode::Open, DB_EXTENSIONS)
            }
            DialogPurpose::OpenImage => {
                ("Open a reference image", DialogMode::Open, IMAGE_EXTENSIONS)
            }
            DialogPurpose::SavePng => ("Save the 3D view as PNG", DialogMode::Save, &["png"]),
            DialogPurpose::SaveJson => (
                "Save the pose's joints as JSON",
                DialogMode::Save,
                &["json"],
            ),
            DialogPurpose::SaveBvh => ("Save the pose as BVH", DialogMode::Save, &["bvh"]),
            DialogPurpose::SaveBvhClip => (
                "Save the clip as BVH (as captured)",
                DialogMode::Save,
                &["bvh"],
            ),
        }
    }
}

/// The file dialog, when one is open.
#[derive(Debug, Default)]
pub struct Dialogs {
    open: Option<(DialogPurpose, FileDialog)>,
}

impl Dialogs {
    /// Opens the dialog for `purpose` in `folder` (else the home folder), with `file_name`
    /// filled in (for saving).
    pub fn open(
        &mut self,
        purpose: DialogPurpose,
        folder: Option<&Path>,
        file_name: Option<String>,
    ) {
        let (title, mode, extensions) = purpose.dialog_kind();
        let mut dialog = FileDialog::new(title, mode, extensions, folder);
        if let Some(name) = file_name {
            dialog = dialog.with_file_name(name);
        }
        self.open = Some((purpose, dialog));
    }

    /// Whether a dialog is open.
    pub fn is_open(&self) -> bool {
        self.open.is_some()
    }

    /// The dialog, when open. A chosen file becomes the action for the dialog's purpose, and
    /// its folder `last_folder`, where the next dialog opens.
    pub fn ui(&mut self, ctx: &egui::Context, last_folder: &mut Option<PathBuf>) -> Option<Action> {
        let (purpose, dialog) = self.open.as_mut()?;
        let purpose = *purpose;
        let outcome = dialog.ui(ctx);
        let folder = dialog.dir.clone();
        let action = match outcome {
            DialogOutcome::Open => return None,
            DialogOutcome::Cancelled => None,
            DialogOutcome::Chosen(path) => {
                *last_folder = Some(folder);
                Some(match purpose {
                    DialogPurpose::OpenDatabase => Action::OpenDatabase(path),
                    DialogPurpose::OpenImage => Action::OpenReferenceImage {
                        path,
                        max_side_px: ctx.input(|i| i.max_texture_side),
                    },
                    DialogPurpose::SavePng => Action::SavePng(path),
                    DialogPurpose::SaveJson => Action::SaveJson(path),
                    DialogPurpose::SaveBvh => Action::SaveBvh(path),
                    DialogPurpose::SaveBvhClip => Action::SaveBvhClip(path),
                })
            }
        };
        self.open = None;
        action
    }
}
