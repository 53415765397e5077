//! The status bar along the bottom: the frame's and the search's times, the database's size,
//! and the newest notice with "Dismiss". It owns the notices and the frame timings.

use crate::notices::{Notices, Severity};
use crate::tokens;
use egui::{Align, Layout, RichText};
use kamae_core::Database;
use kamae_core::display::thousands;
use std::time::Duration;

/// The status bar's state.
#[derive(Clone, Debug, Default)]
pub struct StatusBar {
    /// The notices shown, newest last.
    pub notices: Notices,
    /// The last frame's CPU time, milliseconds.
    pub frame_cpu_ms: Option<f32>,
    /// The slowest frame's CPU time while dragging a joint, milliseconds.
    pub drag_cpu_ms_max: Option<f32>,
    /// Show measured times (tests turn this off for stable snapshots).
    pub show_timings: bool,
}

impl StatusBar {
    /// A status bar showing `notices`.
    pub fn new(notices: Notices, show_timings: bool) -> StatusBar {
        StatusBar {
            notices,
            frame_cpu_ms: None,
            drag_cpu_ms_max: None,
            show_timings,
        }
    }

    /// Records the last frame's CPU time; `dragging_joint` when a joint was being dragged.
    pub fn record_frame(&mut self, ms: Option<f32>, dragging_joint: bool) {
        self.frame_cpu_ms = ms;
        if let (Some(ms), true) = (ms, dragging_joint) {
            self.drag_cpu_ms_max = Some(self.drag_cpu_ms_max.map_or(ms, |m| m.max(ms)));
        }
    }

    /// The status bar, for `db` and a last search that took `search_elapsed`.
    pub fn ui(&mut self, ui: &mut egui::Ui, db: &Database, search_elapsed: Duration) {
        ui.horizontal(|ui| {
            ui.set_min_height(tokens::MIN_TARGET_PX);
            let timing = |ms: Option<f32>| match ms {
                Some(ms) => format!("{ms:.1} ms"),
                None => "–".to_owned(),
            };
            let (frame, search, drag) = if self.show_timings {
                (
                    timing(self.frame_cpu_ms),
                    format!("{:.2} ms", search_elapsed.as_secs_f64() * 1e3),
                    timing(self.drag_cpu_ms_max),
                )
            } else {
                ("–".to_owned(), "–".to_owned(), "–".to_owned())
            };
            ui.label(format!("Frame CPU {frame}"))
                .on_hover_text("CPU time of the last frame; slowest while dragging a joint");
            ui.weak(format!("(drag max {drag})"));
            ui.separator();
            ui.label(format!("Search {search}"));
            ui.separator();
            ui.label(format!(
                "{} poses · {} features",
                thousands(db.pose_count() as u64),
                thousands(db.feature_count() as u64)
            ));
            ui.separator();
            let mut dismiss = false;
            if let Some(notice) = self.notices.newest() {
                let colour = match notice.severity {
                    Severity::Info => tokens::INK,
                    Severity::Error => tokens::WARNING,
                };
                ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                    dismiss = ui.button("Dismiss").clicked();
                    ui.with_layout(Layout::left_to_right(Align::Center), |ui| {
                        ui.add(
                            egui::Label::new(RichText::new(&notice.text).color(colour)).truncate(),
                        );
                    });
                });
            }
            if dismiss {
                self.notices.dismiss_newest();
            }
        });
    }
}
