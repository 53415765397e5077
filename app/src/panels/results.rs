//! The results panel on the right: the search settings, the grid of matching poses (each a
//! [`ResultCard`]) with thumbnails rendered off the UI thread, and the score distribution.

use super::result_card::{AS_CAPTURED, ResultCard, refinement_note};
use super::{Action, toggle_button};
use crate::persist::SearchSettings;
use crate::search::SearchState;
use crate::thumbs::{Pace, ThumbKey, Thumbnails};
use crate::tokens;
use egui::{Align, Layout, RichText, Stroke, vec2};
use kamae_core::Database;
use kamae_core::search::Hit;
use std::sync::Arc;

/// What the results panel shows besides its own state.
pub struct ResultsParams<'a> {
    /// The database searched.
    pub db: &'a Arc<Database>,
    /// The last search.
    pub search: &'a SearchState,
    /// The search settings, edited by the panel's controls.
    pub settings: &'a mut SearchSettings,
    /// Joints placed (two are needed to search).
    pub joints_placed: usize,
    /// The result shown in the 3D view, if any.
    pub selected_pose: Option<u32>,
    /// Show the search's time.
    pub show_timings: bool,
}

/// The results panel's state: the thumbnails of the database in use.
#[derive(Default)]
pub struct ResultsPanel {
    thumbnails: Option<Thumbnails>,
    /// Where the first result's card was drawn in the last frame, for the status file (an
    /// end-to-end script taps it); `None` when it was not on screen.
    pub first_card_rect: Option<egui::Rect>,
}

impl ResultsPanel {
    /// Renders thumbnails of `db` from now on (the first frame, and after another database
    /// replaced the one in use).
    pub fn show_database(&mut self, db: &Arc<Database>, ctx: &egui::Context) {
        self.thumbnails = Some(Thumbnails::new(Arc::clone(db), ctx.clone()));
    }

    /// Whether thumbnails are being rendered for a database yet.
    pub fn has_database(&self) -> bool {
        self.thumbnails.is_some()
    }

    /// Takes in the thumbnails rendered since the last frame; `pace` says whether a joint is
    /// being moved.
    pub fn begin_frame(&mut self, ctx: &egui::Context, pace: Pace) {
        if let Some(thumbnails) = &mut self.thumbnails {
            thumbnails.begin_frame(ctx, pace, std::time::Instant::now());
        }
    }

    /// Lets go of the thumbnails not drawn this frame.
    pub fn end_frame(&mut self, ctx: &egui::Context) {
        if let Some(thumbnails) = &mut self.thumbnails {
            thumbnails.end_frame(ctx);
        }
    }

    /// Thumbnails asked for and not ready yet.
    pub fn thumbnails_pending(&self) -> usize {
        self.thumbnails.as_ref().map_or(0, Thumbnails::pending)
    }

    /// Result cards drawn in this frame without their thumbnail (for the frame log).
    pub fn thumbnails_missing_drawn(&self) -> usize {
        self.thumbnails
            .as_ref()
            .map_or(0, Thumbnails::missing_drawn)
    }

    /// Result cards drawn this frame with no image at all (neither their thumbnail nor the
    /// last one of the same pose).
    pub fn thumbnails_blank_drawn(&self) -> usize {
        self.thumbnails.as_ref().map_or(0, Thumbnails::blank_drawn)
    }

    /// Thumbnail textures uploaded at the start of this frame.
    pub fn thumbnails_uploaded(&self) -> usize {
        self.thumbnails.as_ref().map_or(0, Thumbnails::uploaded)
    }

    /// The panel; returns the result tapped.
    pub fn ui(&mut self, ui: &mut egui::Ui, params: ResultsParams<'_>) -> Option<Action> {
        let ResultsParams {
            db,
            search,
            settings,
            joints_placed,
            selected_pose,
            show_timings,
        } = params;
        ui.add_space(tokens::PARAGRAPH_SPACE_PX);
        ui.horizontal(|ui| {
            ui.heading("Matches");
            let shown = search.result().hits.len();
            let text = if joints_placed < 2 {
                "place two joints to search".to_owned()
            } else if show_timings {
                format!(
                    "{shown} poses · {:.2} ms",
                    search.elapsed().as_secs_f64() * 1e3
                )
            } else {
                format!("{shown} poses")
            };
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                ui.label(RichText::new(text).weak());
                // Only a search slower than a frame says so: a quick one never flickers.
                if search
                    .searching_for()
                    .is_some_and(|waited| waited >= tokens::SEARCHING_HINT_DELAY)
                {
                    ui.label(RichText::new(tokens::SEARCHING_HINT).weak());
                }
            });
        });
        search_settings_ui(ui, settings);
        egui::Panel::bottom("score-plot")
            .resizable(false)
            .frame(egui::Frame::NONE.inner_margin(tokens::CONTROL_STRIP_MARGIN))
            .show(ui, |ui| score_plot_ui(ui, search));
        self.grid_ui(ui, db, search, selected_pose)
            .map(Action::SelectResult)
    }

    /// The grid of results, best first; returns the one tapped.
    fn grid_ui(
        &mut self,
        ui: &mut egui::Ui,
        db: &Database,
        search: &SearchState,
        selected_pose: Option<u32>,
    ) -> Option<Hit> {
        let hits = &search.result().hits;
        let fitted_cdeg: Vec<Option<[i32; 3]>> = search
            .fitted_views()
            .iter()
            .map(|v| v.as_ref().map(ThumbKey::centidegrees))
            .collect();
        let refinements = search.refinements();
        // The refined channels a result is drawn with, when it was bent into the sketch.
        let refined_channels = |rank: usize| -> Option<&[f32]> {
            refinements
                .get(rank)?
                .as_ref()
                .filter(|r| r.not_refined.is_none())
                .map(|r| r.pose.channels.as_slice())
        };
        let refined_keys: Vec<Option<u64>> = (0..refinements.len())
            .map(|rank| refined_channels(rank).map(ThumbKey::fingerprint))
            .collect();
        // With "Follow drawing", every card says how it is shown: bent (and how far), why
        // not, or as captured (past the refined first results).
        let note = |rank: usize| -> Option<String> {
            if refinements.is_empty() {
                return None;
            }
            Some(match refinements.get(rank) {
                Some(Some(refinement)) => refinement_note(refinement),
                _ => AS_CAPTURED.to_owned(),
            })
        };
        let max_score = search.result().max_score;
        if hits.is_empty() {
            ui.add_space(tokens::EMPTY_RESULTS_SPACE_PX);
            ui.vertical_centered(|ui| {
                ui.label(RichText::new("Matching poses appear here as you sketch.").weak());
            });
            return None;
        }
        let ppp = ui.ctx().pixels_per_point();
        let side_px = (tokens::THUMBNAIL_SIDE_PX * ppp)
            .round()
            .max(tokens::MIN_THUMBNAIL_TEXTURE_PX) as u32;
        let gap = tokens::GAP_PX;
        let cell = vec2(
            tokens::THUMBNAIL_SIDE_PX + tokens::CARD_EXTRA_WIDTH_PX,
            tokens::THUMBNAIL_SIDE_PX + tokens::CARD_EXTRA_HEIGHT_PX,
        );
        // Leave room for the scroll bar.
        let width = ui.available_width() - tokens::SCROLL_BAR_WIDTH_PX;
        let columns = ((width + gap) / (cell.x + gap)).floor().max(1.0) as usize;
        let rows = hits.len().div_ceil(columns);
        let key = |rank: usize, hit: &Hit| ThumbKey {
            pose: hit.pose,
            view: hit.view,
            fitted_cdeg: fitted_cdeg.get(rank).copied().flatten(),
            refined: refined_keys.get(rank).copied().flatten(),
            side_px,
        };
        let thumbnails = self.thumbnails.as_mut()?;
        let mut tapped: Option<Hit> = None;
        let mut first_card_rect = None;
        // The scroll area's fades take their colour from the fills of the frames around it
        // (egui's `UiStack::bg_color`), which are transparent when the panels leave their fill
        // to the clear colour (`PanelBackground::Cleared`). So the grid's scope names the
        // panels' colour as its frame's fill without painting it: what lies beneath is that
        // colour either way, and painting it again cost a software rasteriser an eighth of a
        // frame's fragments.
        let panel_colour = egui::UiStackInfo::new(egui::UiKind::Frame)
            .with_frame(egui::Frame::NONE.fill(tokens::PANEL_BACKGROUND));
        ui.scope_builder(egui::UiBuilder::new().ui_stack_info(panel_colour), |ui| {
            egui::ScrollArea::vertical()
                .auto_shrink([false, false])
                .show_rows(ui, cell.y, rows, |ui, row_range| {
                    for row in row_range {
                        ui.horizontal(|ui| {
                            for col in 0..columns {
                                let rank = row * columns + col;
                                let Some(&hit) = hits.get(rank) else { break };
                                let key = key(rank, &hit);
                                let texture =
                                    thumbnails.get(key, refined_channels(rank)).map(|t| t.id());
                                let failed = thumbnails.error(key).is_some();
                                let card = ResultCard {
                                    db,
                                    hit,
                                    rank,
                                    max_score,
                                    texture,
                                    failed,
                                    selected: selected_pose == Some(hit.pose),
                                    note: note(rank),
                                    size: cell,
                                };
                                let response = card.ui(ui);
                                if rank == 0 {
                                    first_card_rect = Some(response.rect);
                                }
                                if response.clicked() {
                                    tapped = Some(hit);
                                }
                            }
                        });
                    }
                });
        });
        for (rank, hit) in hits.iter().enumerate() {
            thumbnails.prefetch(key(rank, hit), refined_channels(rank));
        }
        self.first_card_rect = first_card_rect;
        tapped
    }
}

/// The search settings: how many results, either side, following the drawing, the tie
/// tolerance and the view fit.
fn search_settings_ui(ui: &mut egui::Ui, settings: &mut SearchSettings) {
    ui.horizontal(|ui| {
        let mut count = settings.result_count;
        ui.add(
            egui::Slider::new(
                &mut count,
                SearchSettings::MIN_RESULTS..=SearchSettings::MAX_RESULTS,
            )
            .logarithmic(true)
            .text("Results"),
        );
        settings.result_count = count;
        ui.add_enabled_ui(settings.rerank, |ui| {
            toggle_button(ui, &mut settings.mirrored, "Either side").on_hover_text(
                "Also match the drawing with its left and right swapped, for figures whose \
                 sides are unsure (such as a figure seen from behind); needs Fit view",
            );
        });
    });
    ui.horizontal(|ui| {
        ui.add(
            egui::Slider::new(&mut settings.tolerance, 0.0..=SearchSettings::MAX_TOLERANCE)
                .fixed_decimals(2)
                .text("Tie tolerance"),
        )
        .on_hover_text(
            "Ignore joint pairs closer than this fraction of the torso length along an axis \
             (0 is the paper's method)",
        );
        toggle_button(ui, &mut settings.rerank, "Fit view").on_hover_text(
            "Re-rank the matches by fitting each one's camera to the sketch, and show them \
             from the fitted angle (off: the paper's ranking at 24 fixed views)",
        );
    });
    // A row of its own: beside the others it would widen the panel past its width.
    ui.horizontal(|ui| {
        ui.add_enabled_ui(settings.rerank, |ui| {
            toggle_button(ui, &mut settings.follow_drawing, "Follow drawing").on_hover_text(
                "Bend the first ten matches into the drawn pose, within the joint ranges the \
                 captures show (off: every match as captured); needs Fit view",
            );
        });
    });
}

/// The score plot's egui id (tests read its bounds from egui_plot's memory).
pub const SCORE_PLOT_ID: &str = "score-distribution";

/// What the score plot says until a search has scored anything.
pub const EMPTY_PLOT_HINT: &str = "Scores appear once two joints are placed";

/// How many (pose, view) features scored each number of agreeing bits; the scores of the
/// results shown are in the accent colour. Until there are scores, the axis spans the score
/// range of a full sketch and a hint says when scores appear.
fn score_plot_ui(ui: &mut egui::Ui, search: &SearchState) {
    use egui_plot::{Bar, BarChart, Plot};
    let result = search.result();
    let scored = result.histogram.iter().any(|&n| n > 0);
    let max = if scored {
        result.max_score as usize
    } else {
        kamae_core::feature::BIT_COUNT
    };
    let lowest_shown = result.hits.last().map_or(u32::MAX, |h| h.score);
    ui.label(RichText::new("Score distribution").strong())
        .on_hover_text("How many (pose, view) features scored each number of agreeing bits");
    if !scored {
        ui.label(RichText::new(EMPTY_PLOT_HINT).weak());
    }
    let bars: Vec<Bar> = result.histogram[..=max.min(result.histogram.len() - 1)]
        .iter()
        .enumerate()
        .filter(|_| scored)
        .map(|(score, &n)| {
            let shown = score as u32 >= lowest_shown;
            Bar::new(score as f64, f64::from(n))
                .width(tokens::PLOT_BAR_WIDTH_SCORES)
                .fill(if shown {
                    tokens::ACCENT
                } else {
                    tokens::CENTRE_SIDE
                })
                .stroke(Stroke::NONE)
                .name(format!("score {score}"))
        })
        .collect();
    Plot::new(SCORE_PLOT_ID)
        .id(egui::Id::unique(SCORE_PLOT_ID))
        .height(tokens::PLOT_HEIGHT_PX)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .show_x(false)
        .show_y(false)
        .include_x(0.0)
        .include_x(max.max(1) as f64)
        .include_y(0.0)
        .x_axis_label("score (agreeing bits)")
        .y_axis_label("features")
        .show(ui, |plot| {
            plot.bar_chart(BarChart::new("features", bars));
        });
}
