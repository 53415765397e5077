//! The About box: what Kamae is, the motion-capture data's attribution, the keyboard shortcuts,
//! and the database in use (its metadata and how it was built).

use crate::tokens;
use egui::{Align, Layout, RichText};
use kamae_core::Database;
use kamae_core::display::thousands;

/// The attribution the CMU motion-capture database asks for.
pub const CMU_ATTRIBUTION: &str = "The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217.";

/// The keyboard shortcuts, as listed in the About box: keys, then what they do.
pub const SHORTCUTS: [(&str, &str); 7] = [
    (
        "Tab / Shift+Tab",
        "Select the next / previous joint (after a tap on the canvas)",
    ),
    (
        "Arrow keys",
        "Move the selected joint by 1 point; with Shift, by 10",
    ),
    ("Delete / Backspace", "Remove the selected joint"),
    ("Ctrl+Z", "Undo"),
    ("Ctrl+Shift+Z / Ctrl+Y", "Redo"),
    ("Escape", "Close the open menu, dialog or the 3D view"),
    ("Ctrl + wheel / wheel", "Zoom / pan the canvas"),
];

/// Most build notes listed.
const MAX_NOTES_SHOWN: usize = 40;

/// The About box's state.
#[derive(Clone, Copy, Debug, Default)]
pub struct AboutBox {
    /// Whether it is shown.
    pub open: bool,
}

impl AboutBox {
    /// The About box, when open, for `db` (which came from `source`).
    pub fn ui(&mut self, ctx: &egui::Context, db: &Database, source: &str) {
        if !self.open {
            return;
        }
        let meta = db.meta();
        let modal = egui::Modal::new(egui::Id::unique("about")).show(ctx, |ui| {
            ui.set_width(
                tokens::ABOUT_WIDTH_PX
                    .min(ctx.content_rect().width() - tokens::MODAL_WINDOW_MARGIN_PX),
            );
            ui.heading("About Kamae");
            ui.label(
                "Kamae is a pose finder for artists: sketch a stick figure with a pen, and it finds \
                 real human poses from motion capture that match it, each seen from the angle you \
                 drew. It compares which of the ten major joints is left of or above which, after \
                 \"A 3D pose retrieval system using joint-order relationships\" (Ihara, \
                 Kanamori, Sasaki, Tokunaga).",
            );
            ui.add_space(tokens::PARAGRAPH_SPACE_PX);
            ui.label(RichText::new(CMU_ATTRIBUTION).strong());
            ui.add_space(tokens::PARAGRAPH_SPACE_PX);
            ui.separator();
            let table_height = (ctx.content_rect().height() - tokens::ABOUT_TEXT_HEIGHT_PX)
                .clamp(
                    tokens::ABOUT_TABLE_MIN_HEIGHT_PX,
                    tokens::ABOUT_TABLE_MAX_HEIGHT_PX,
                );
            let mut rows: Vec<(String, String)> = vec![
                ("Title".into(), meta.title.clone()),
                ("Source".into(), source.to_owned()),
                ("Provenance".into(), meta.provenance.clone()),
                ("Licence".into(), meta.licence.clone()),
            ];
            // Every source's attribution (the database's and any trial's own), each once; CMU's
            // is shown above in bold.
            for line in meta.attributions(db.trials()) {
                if line != CMU_ATTRIBUTION {
                    rows.push(("Attribution".into(), line.to_owned()));
                }
            }
            rows.extend([
                ("Poses".into(), thousands(db.pose_count() as u64)),
                ("Features".into(), thousands(db.feature_count() as u64)),
                (
                    "Views".into(),
                    format!("{} ({})", db.views().len(), db.views().name),
                ),
                (
                    "Sampling".into(),
                    format!("every {} frames", meta.build.stride),
                ),
                (
                    "Dedup".into(),
                    meta.build
                        .dedup_threshold
                        .map_or_else(|| "none".to_owned(), |t| format!("threshold {t}")),
                ),
                ("Built by".into(), meta.build.builder.clone()),
            ]);
            rows.extend(
                meta.build
                    .notes
                    .iter()
                    .take(MAX_NOTES_SHOWN)
                    .map(|n| (n.key.clone(), n.value.clone())),
            );
            // A fixed height: the modal then keeps one size, and its buttons stay put.
            egui::ScrollArea::vertical()
                .min_scrolled_height(table_height)
                .max_height(table_height)
                .auto_shrink([false, false])
                .show(ui, |ui| {
                    ui.label(RichText::new("Keyboard").strong());
                    let keys: Vec<(String, String)> = SHORTCUTS
                        .iter()
                        .map(|&(k, v)| (k.to_owned(), v.to_owned()))
                        .collect();
                    about_rows_ui(ui, &keys);
                    ui.label(RichText::new("Database in use").strong());
                    about_rows_ui(ui, &rows);
                });
            ui.add_space(tokens::GAP_PX);
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| ui.button("Close").clicked())
                .inner
        });
        if modal.inner || modal.should_close() {
            self.open = false;
        }
    }
}

/// Key/value rows: each key small above its value.
fn about_rows_ui(ui: &mut egui::Ui, rows: &[(String, String)]) {
    ui.spacing_mut().item_spacing.y = tokens::ABOUT_KEY_SPACE_PX;
    for (key, value) in rows {
        ui.label(RichText::new(key).weak().size(tokens::ABOUT_KEY_TEXT_PX));
        ui.add(egui::Label::new(value.as_str()).wrap());
        ui.add_space(tokens::PARAGRAPH_SPACE_PX);
    }
}
