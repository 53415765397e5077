//! One result in the grid: thumbnail, score, rank, source and, with "Follow drawing", how far
//! it was bent into the drawing; a tap opens its 3D view.

use crate::tokens;
use egui::{Color32, Rect, Sense, Stroke, Vec2, vec2};
use kamae_core::Database;
use kamae_core::refine::Refinement;
use kamae_core::search::Hit;

/// What a card says, with "Follow drawing" on, of a result past the refined first ones.
pub const AS_CAPTURED: &str = "as captured";

/// How a refined result is shown: "bent 14°" (its largest change, rounded), or why it was left
/// as captured ([`kamae_core::refine::NotRefined`]'s text).
pub fn refinement_note(refinement: &Refinement) -> String {
    match refinement.not_refined {
        None => format!("bent {}°", refinement.pose.max_change_deg.round() as i32),
        Some(reason) => reason.to_string(),
    }
}

/// A result card, drawn by [`ResultCard::ui`].
pub struct ResultCard<'a> {
    /// The database the result is from.
    pub db: &'a Database,
    /// The result.
    pub hit: Hit,
    /// Its place among the results, from 0.
    pub rank: usize,
    /// The highest score possible, for "score of max".
    pub max_score: u32,
    /// The thumbnail, once rendered.
    pub texture: Option<egui::TextureId>,
    /// Whether the thumbnail could not be rendered.
    pub failed: bool,
    /// Whether it is the result shown in the 3D view.
    pub selected: bool,
    /// The card's size, logical pixels.
    pub size: Vec2,
    /// How the pose is shown, with "Follow drawing" ([`refinement_note`], [`AS_CAPTURED`]).
    pub note: Option<String>,
}

impl ResultCard<'_> {
    /// Draws the card; the response is clicked when it was tapped.
    pub fn ui(self, ui: &mut egui::Ui) -> egui::Response {
        let (rect, response) = ui.allocate_exact_size(self.size, Sense::click());
        let pose = self.db.pose(self.hit.pose);
        let (description, source) = match pose {
            Some(p) => (
                if p.trial.description.is_empty() {
                    "(no description)".to_owned()
                } else {
                    p.trial.description.clone()
                },
                format!("{}_{} · frame {}", p.trial.subject, p.trial.trial, p.frame),
            ),
            None => (String::new(), format!("pose {}", self.hit.pose)),
        };
        let note = self
            .note
            .as_ref()
            .map(|n| format!("{n}, "))
            .unwrap_or_default();
        let label = format!(
            "Result {}: score {} of {}, {note}{description}, {source}",
            self.rank + 1,
            self.hit.score,
            self.max_score
        );
        let selected = self.selected;
        response
            .widget_info(|| egui::WidgetInfo::selected(egui::Role::Button, true, selected, &label));
        if !ui.is_rect_visible(rect) {
            return response;
        }
        let painter = ui.painter_at(rect);
        let (fill, stroke) = if self.selected {
            (
                tokens::CARD_FILL,
                Stroke::new(tokens::CARD_SELECTED_STROKE_PX, tokens::ACCENT),
            )
        } else if response.is_pointer_button_down_on() {
            (tokens::PANEL, Stroke::new(tokens::HAIRLINE_PX, tokens::INK))
        } else {
            (
                tokens::CARD_FILL,
                Stroke::new(tokens::HAIRLINE_PX, tokens::PANEL),
            )
        };
        painter.rect(
            rect.shrink(tokens::CARD_INSET_PX),
            tokens::CARD_CORNER_RADIUS_PX,
            fill,
            stroke,
            egui::StrokeKind::Inside,
        );
        let side = tokens::THUMBNAIL_SIDE_PX;
        let image_rect = Rect::from_min_size(
            rect.min + vec2((rect.width() - side) * 0.5, tokens::CARD_THUMBNAIL_TOP_PX),
            vec2(side, side),
        );
        match self.texture {
            Some(id) => {
                painter.image(
                    id,
                    image_rect,
                    Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
            None => {
                painter.rect_filled(
                    image_rect,
                    tokens::THUMBNAIL_CORNER_RADIUS_PX,
                    tokens::PAPER,
                );
                painter.text(
                    image_rect.center(),
                    egui::Align2::CENTER_CENTER,
                    if self.failed { "no image" } else { "…" },
                    egui::FontId::proportional(tokens::CARD_SCORE_TEXT_PX),
                    tokens::CENTRE_SIDE,
                );
            }
        }
        let mut y = image_rect.bottom() + tokens::SMALL_SPACE_PX;
        let x = rect.left() + tokens::CARD_TEXT_INSET_PX;
        let text_width = rect.width() - 2.0 * tokens::CARD_TEXT_INSET_PX;
        let score = format!("{} / {}", self.hit.score, self.max_score);
        painter.text(
            egui::pos2(x, y),
            egui::Align2::LEFT_TOP,
            score,
            egui::FontId::proportional(tokens::CARD_SCORE_TEXT_PX),
            tokens::INK,
        );
        painter.text(
            egui::pos2(rect.right() - tokens::CARD_TEXT_INSET_PX, y),
            egui::Align2::RIGHT_TOP,
            format!("#{}", self.rank + 1),
            egui::FontId::proportional(tokens::CARD_RANK_TEXT_PX),
            tokens::CENTRE_SIDE,
        );
        y += tokens::CARD_SCORE_LINE_PX;
        let secondary = tokens::INK.gamma_multiply(tokens::CARD_TEXT_STRENGTH);
        let lines = [
            (description, tokens::CARD_DESCRIPTION_TEXT_PX, secondary),
            (source, tokens::CARD_SOURCE_TEXT_PX, secondary),
        ]
        .into_iter()
        .chain(
            self.note
                .map(|n| (n, tokens::CARD_NOTE_TEXT_PX, tokens::CARD_NOTE_INK)),
        );
        for (text, size, colour) in lines {
            let mut job = egui::text::LayoutJob::simple_singleline(
                text,
                egui::FontId::proportional(size),
                colour,
            );
            job.wrap = egui::text::TextWrapping::truncate_at_width(text_width);
            let galley = painter.layout_job(job);
            painter.galley(egui::pos2(x, y), galley, tokens::INK);
            y += size + tokens::CARD_LINE_GAP_PX;
        }
        response
    }
}
