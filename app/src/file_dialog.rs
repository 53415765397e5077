//! A file dialog drawn with egui alone: it needs no portal service or native toolkit, so it works
//! the same on a bare Linux desktop, Windows and macOS. A folder browser with a path field,
//! filtered by extension, with rows tall enough for a finger.

use crate::tokens;
use egui::{Align, Layout, vec2};
use std::path::{Path, PathBuf};

/// Most entries listed from one folder.
pub const MAX_ENTRIES: usize = 5000;

/// Opening an existing file, or saving a new one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DialogMode {
    /// Choose an existing file.
    Open,
    /// Choose a name to write to.
    Save,
}

/// One row of the listing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    /// File or folder name.
    pub name: String,
    /// Full path.
    pub path: PathBuf,
    /// True for folders.
    pub is_dir: bool,
}

/// What the dialog did this frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DialogOutcome {
    /// Still open.
    Open,
    /// Closed without a choice.
    Cancelled,
    /// A file was chosen.
    Chosen(PathBuf),
}

/// The dialog's state.
#[derive(Clone, Debug)]
pub struct FileDialog {
    /// Title, e.g. "Open reference image".
    pub title: String,
    /// Open or save.
    pub mode: DialogMode,
    /// Extensions shown (lower case, without the dot); empty shows every file.
    pub extensions: Vec<String>,
    /// The folder shown.
    pub dir: PathBuf,
    /// The editable path field.
    pub path_text: String,
    /// The chosen file name (save mode: typed; open mode: tapped).
    pub file_name: String,
    /// The folder's listing, folders first.
    pub entries: Vec<Entry>,
    /// Show files of any type and hidden ones.
    pub show_all: bool,
    /// The last problem, shown in the dialog.
    pub error: Option<String>,
}

impl FileDialog {
    /// A dialog in `mode` starting in `start` (or the home folder when it is not a folder).
    pub fn new(
        title: impl Into<String>,
        mode: DialogMode,
        extensions: &[&str],
        start: Option<&Path>,
    ) -> FileDialog {
        let dir = start
            .filter(|d| d.is_dir())
            .map(Path::to_path_buf)
            .or_else(std::env::home_dir)
            .or_else(|| std::env::current_dir().ok())
            .unwrap_or_else(|| PathBuf::from("."));
        let mut dialog = FileDialog {
            title: title.into(),
            mode,
            extensions: extensions.iter().map(|e| e.to_lowercase()).collect(),
            dir: dir.clone(),
            path_text: String::new(),
            file_name: String::new(),
            entries: Vec::new(),
            show_all: false,
            error: None,
        };
        dialog.navigate(&dir);
        dialog
    }

    /// The same dialog with a file name filled in (save mode).
    pub fn with_file_name(mut self, name: impl Into<String>) -> FileDialog {
        self.file_name = name.into();
        self
    }

    /// Whether a file name passes the extension filter.
    pub fn accepts(&self, name: &str) -> bool {
        if self.extensions.is_empty() || self.show_all {
            return true;
        }
        Path::new(name)
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| self.extensions.iter().any(|x| x.eq_ignore_ascii_case(e)))
    }

    /// Shows `dir`; an unreadable folder leaves the listing as it was, with an error.
    pub fn navigate(&mut self, dir: &Path) {
        match list_dir(dir) {
            Ok(mut entries) => {
                entries.retain(|e| {
                    (self.show_all || !e.name.starts_with('.'))
                        && (e.is_dir || self.accepts(&e.name))
                });
                self.entries = entries;
                self.dir = dir.to_path_buf();
                self.path_text = dir.display().to_string();
                self.error = None;
                if self.mode == DialogMode::Open {
                    self.file_name.clear();
                }
            }
            Err(e) => self.error = Some(format!("{}: {e}", dir.display())),
        }
    }

    /// The path a confirm would choose, if any.
    pub fn chosen_path(&self) -> Option<PathBuf> {
        let name = self.file_name.trim();
        if name.is_empty() {
            return None;
        }
        let mut path = self.dir.join(name);
        match self.mode {
            DialogMode::Open => path.is_file().then_some(path),
            DialogMode::Save => {
                if !self.accepts(name)
                    && let Some(ext) = self.extensions.first()
                {
                    path.set_extension(ext);
                }
                Some(path)
            }
        }
    }

    /// Handles a typed path: a folder is shown, a file is chosen (open) or named (save).
    pub fn go_to_typed_path(&mut self) -> Option<PathBuf> {
        let typed = PathBuf::from(self.path_text.trim());
        if typed.is_dir() {
            self.navigate(&typed);
            return None;
        }
        match (typed.parent(), typed.file_name()) {
            (Some(parent), Some(name)) if parent.is_dir() => {
                self.navigate(parent);
                self.file_name = name.to_string_lossy().into_owned();
                if self.mode == DialogMode::Open {
                    return self.chosen_path();
                }
                None
            }
            _ => {
                self.error = Some(format!("{}: no such folder", typed.display()));
                None
            }
        }
    }

    /// The dialog, as a modal window. Returns what happened.
    pub fn ui(&mut self, ctx: &egui::Context) -> DialogOutcome {
        let mut outcome = DialogOutcome::Open;
        let modal = egui::Modal::new(egui::Id::unique("kamae-file-dialog")).show(ctx, |ui| {
            ui.set_width(
                tokens::FILE_DIALOG_WIDTH_PX
                    .min(ctx.content_rect().width() - tokens::MODAL_WINDOW_MARGIN_PX),
            );
            ui.heading(&self.title);
            ui.horizontal(|ui| {
                if ui.button("Up").clicked()
                    && let Some(parent) = self.dir.parent().map(Path::to_path_buf)
                {
                    self.navigate(&parent);
                }
                if ui.button("Home").clicked()
                    && let Some(home) = std::env::home_dir()
                {
                    self.navigate(&home);
                }
                if ui.selectable_label(self.show_all, "All files").clicked() {
                    self.show_all = !self.show_all;
                    let dir = self.dir.clone();
                    self.navigate(&dir);
                }
            });
            ui.horizontal(|ui| {
                let field = egui::TextEdit::singleline(&mut self.path_text)
                    .desired_width(ui.available_width() - tokens::FILE_DIALOG_GO_WIDTH_PX)
                    .min_size(vec2(0.0, tokens::MIN_TARGET_PX))
                    .align(egui::Align2::LEFT_CENTER);
                let response = ui.add(field).accessible_name("Folder or file path");
                let entered =
                    response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if (ui.button("Go").clicked() || entered)
                    && let Some(path) = self.go_to_typed_path()
                {
                    outcome = DialogOutcome::Chosen(path);
                }
            });
            let row_height = tokens::MIN_TARGET_PX;
            let list_height = (ctx.content_rect().height() * tokens::FILE_LIST_HEIGHT_SHARE).clamp(
                tokens::FILE_LIST_MIN_HEIGHT_PX,
                tokens::FILE_LIST_MAX_HEIGHT_PX,
            );
            egui::Frame::group(ui.style()).show(ui, |ui| {
                ui.set_min_height(list_height);
                let mut go_to: Option<PathBuf> = None;
                let mut chosen: Option<PathBuf> = None;
                egui::ScrollArea::vertical()
                    .max_height(list_height)
                    .auto_shrink([false, false])
                    .show_rows(ui, row_height, self.entries.len(), |ui, range| {
                        for entry in &self.entries[range] {
                            let label = if entry.is_dir {
                                format!("[folder]  {}", entry.name)
                            } else {
                                entry.name.clone()
                            };
                            let selected = !entry.is_dir && entry.name == self.file_name;
                            let response = ui.add_sized(
                                vec2(ui.available_width(), row_height),
                                egui::Button::selectable(selected, label)
                                    .frame_when_inactive(false),
                            );
                            if response.clicked() {
                                if entry.is_dir {
                                    go_to = Some(entry.path.clone());
                                } else {
                                    self.file_name = entry.name.clone();
                                }
                            }
                            if response.double_clicked() && !entry.is_dir {
                                chosen = Some(entry.path.clone());
                            }
                        }
                    });
                if self.entries.is_empty() {
                    ui.label("No matching files in this folder.");
                }
                if let Some(dir) = go_to {
                    self.navigate(&dir);
                }
                if let Some(path) = chosen {
                    outcome = DialogOutcome::Chosen(path);
                }
            });
            if self.mode == DialogMode::Save {
                ui.horizontal(|ui| {
                    ui.label("File name");
                    let field = egui::TextEdit::singleline(&mut self.file_name)
                        .desired_width(ui.available_width())
                        .min_size(vec2(0.0, tokens::MIN_TARGET_PX))
                        .align(egui::Align2::LEFT_CENTER);
                    ui.add(field).accessible_name("File name");
                });
            }
            if let Some(error) = &self.error {
                ui.colored_label(tokens::WARNING, error);
            }
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                let chosen = self.chosen_path();
                let confirm = match (self.mode, &chosen) {
                    (DialogMode::Open, _) => "Open",
                    (DialogMode::Save, Some(p)) if p.exists() => "Replace",
                    (DialogMode::Save, _) => "Save",
                };
                if ui
                    .add_enabled(chosen.is_some(), egui::Button::new(confirm))
                    .clicked()
                    && let Some(path) = chosen
                {
                    outcome = DialogOutcome::Chosen(path);
                }
                if ui.button("Cancel").clicked() {
                    outcome = DialogOutcome::Cancelled;
                }
                let filter = if self.extensions.is_empty() || self.show_all {
                    "All files".to_owned()
                } else {
                    self.extensions
                        .iter()
                        .map(|e| format!(".{e}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                };
                ui.with_layout(Layout::left_to_right(Align::Center), |ui| {
                    ui.weak(filter);
                });
            });
        });
        if modal.should_close() && outcome == DialogOutcome::Open {
            outcome = DialogOutcome::Cancelled;
        }
        outcome
    }
}

/// Lists a folder: folders first, then files, each sorted case-insensitively.
pub fn list_dir(dir: &Path) -> std::io::Result<Vec<Entry>> {
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir)?.take(MAX_ENTRIES) {
        let Ok(entry) = entry else { continue };
        let path = entry.path();
        // Follow links so a linked folder opens like a folder.
        let is_dir = path.is_dir();
        entries.push(Entry {
            name: entry.file_name().to_string_lossy().into_owned(),
            path,
            is_dir,
        });
    }
    entries.sort_by(|a, b| {
        b.is_dir
            .cmp(&a.is_dir)
            .then_with(|| a.name.to_lowercase().cmp(&b.name.to_lowercase()))
    });
    Ok(entries)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn lists_folders_first_and_filters_by_extension() {
        let dir = std::env::temp_dir().join(format!("kamae-dialog-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("b.PNG"), b"x").unwrap();
        std::fs::write(dir.join("a.txt"), b"x").unwrap();
        std::fs::write(dir.join(".hidden.png"), b"x").unwrap();
        let mut d = FileDialog::new("t", DialogMode::Open, &["png"], Some(&dir));
        let names: Vec<_> = d.entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["sub", "b.PNG"]);
        d.file_name = "b.PNG".to_owned();
        assert_eq!(d.chosen_path(), Some(dir.join("b.PNG")));
        d.path_text = dir.join("sub").display().to_string();
        assert_eq!(d.go_to_typed_path(), None);
        assert_eq!(d.dir, dir.join("sub"));
        d.path_text = dir.join("b.PNG").display().to_string();
        assert_eq!(d.go_to_typed_path(), Some(dir.join("b.PNG")));
        let s = FileDialog::new("t", DialogMode::Save, &["png"], Some(&dir)).with_file_name("out");
        assert_eq!(s.chosen_path(), Some(dir.join("out.png")));
        d.navigate(&dir.join("missing"));
        assert!(d.error.is_some());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
