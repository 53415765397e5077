//! The app: [`KamaeApp`] holds the state in a few parts, and [`KamaeApp::app_ui`] draws the
//! panels ([`crate::panels`]) once a frame and applies the [`Action`]s they return.
//!
//! The search runs on its worker thread after every change of the sketch, the search settings
//! or the database ([`crate::search`]); thumbnails, database and image loading, and file writes
//! run on other threads too, so a frame never waits for them.

use crate::canvas::CanvasTransform;
use crate::frame_log::{FrameLog, FrameRecord};
use crate::library::{Library, LibraryEvent};
use crate::notices::{Notice, Notices};
use crate::panels::Action;
use crate::panels::about::AboutBox;
use crate::panels::canvas_panel::CanvasPanel;
use crate::panels::dialogs::{DialogPurpose, Dialogs};
use crate::panels::layout::{LayoutState, NarrowView, is_narrow, view_switch_ui};
use crate::panels::results::{ResultsPanel, ResultsParams};
use crate::panels::status_bar::StatusBar;
use crate::panels::template_panel::template_panel_ui;
use crate::panels::toolbar::{ToolbarParams, toolbar_ui};
use crate::panels::viewer_panel::ViewerPanel;
use crate::persist::{LoadedState, PersistedState, Persistence, Settings};
use crate::rect_quads::RectPainting;
use crate::reference::Reference;
use crate::search::{Refresh, SearchFunction, SearchMode, SearchState, default_search_function};
use crate::sketch::{SketchEdit, SketchModel};
use crate::status::{BackgroundWriter, Status, StatusFile};
use crate::{export, tokens};
use egui::{Color32, Rect, UiBuilder, Vec2};
use kamae_core::Database;
use kamae_core::search::Hit;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// How the app starts.
pub struct AppConfig {
    /// The database to search.
    pub database: Arc<Database>,
    /// Where it came from ("built-in" or a path), for the About box.
    pub database_source: String,
    /// Where the sketch and settings are kept; `None` keeps nothing.
    pub state_path: Option<PathBuf>,
    /// Where to write the machine-readable status after each search; `None` writes nothing.
    pub status_path: Option<PathBuf>,
    /// Where to append a line per frame for measuring ([`crate::frame_log`]); `None` logs
    /// nothing.
    pub frame_log_path: Option<PathBuf>,
    /// Messages to show at the start.
    pub notices: Vec<Notice>,
    /// A library to read in the background as the window opens (`kamae --db FILE`): sketching
    /// works meanwhile, and the search waits for it; `database` stands in until then, and stays
    /// if the file cannot be used.
    pub open_at_start: Option<PathBuf>,
    /// Show measured times in the UI (tests turn this off for stable snapshots).
    pub show_timings: bool,
    /// Whether a frame waits for the search's answer (tests) or never does (the product).
    pub search_mode: SearchMode,
    /// The search the worker runs ([`crate::search::run_search`]; tests inject fakes).
    pub search_function: SearchFunction,
    /// Who paints the panels' background.
    pub panel_background: PanelBackground,
    /// How the frame's rectangles are painted.
    pub rect_painting: RectPainting,
}

/// Who paints the background of the panels, which tile the whole window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PanelBackground {
    /// Each panel fills its rect, whatever the renderer clears the window to (kittest clears
    /// it to transparent).
    Painted,
    /// The window is cleared to the panels' colour ([`tokens::PANEL_BACKGROUND`], eframe's
    /// clear colour) and the panels paint no fill: the same pixels with half a frame's
    /// fragments fewer, which a software rasteriser shades one by one (BENCHMARKS.md, "The
    /// panels' fill left to the clear colour").
    Cleared,
}

impl AppConfig {
    /// A configuration with `database`, no state or status files and timings shown.
    pub fn new(database: Arc<Database>, database_source: impl Into<String>) -> AppConfig {
        AppConfig {
            database,
            database_source: database_source.into(),
            open_at_start: None,
            state_path: None,
            status_path: None,
            frame_log_path: None,
            notices: Vec::new(),
            show_timings: true,
            search_mode: SearchMode::Background,
            search_function: default_search_function(),
            panel_background: PanelBackground::Painted,
            rect_painting: RectPainting::default(),
        }
    }
}

/// The sketch and the canvas it is drawn on.
pub struct SketchState {
    /// The joints placed, the next joint and the undo history.
    pub model: SketchModel,
    /// The canvas's zoom, pan, gesture and last rect.
    pub canvas: CanvasPanel,
}

/// The Kamae app.
pub struct KamaeApp {
    /// The database searched, where it came from, and a load replacing it.
    pub library: Library,
    /// The sketch and its canvas.
    pub sketch: SketchState,
    /// Everything the artist can set, kept between runs.
    pub settings: Settings,
    /// The last search's results.
    pub search: SearchState,
    /// The results panel and its thumbnails.
    pub results: ResultsPanel,
    /// The 3D view of the selected result.
    pub viewer: ViewerPanel,
    /// The reference image under the sketch.
    pub reference: Reference,
    /// The status bar: notices and frame timings.
    pub status: StatusBar,
    /// Which view the narrow layout shows, and a fit keeping the sketch in view.
    pub layout: LayoutState,
    /// The state file.
    persistence: Persistence,
    /// The status file for end-to-end tests.
    status_file: StatusFile,
    /// The per-frame measurements, when asked for.
    frame_log: FrameLog,
    /// Writes the state and status files off the UI thread.
    writer: BackgroundWriter,
    /// The file dialog, when open.
    dialogs: Dialogs,
    /// The About box.
    about: AboutBox,
    /// Whether the first frame has run.
    started: bool,
    panel_background: PanelBackground,
    /// How the frame's rectangles are painted.
    rect_painting: RectPainting,
    /// The revisions this frame's panels are drawn with, for the status file.
    painted: PaintedRevisions,
    /// Whether an answer of the search was taken in this frame.
    answered: bool,
}

/// The revisions ([`SearchState::revision`]) a frame was drawn with.
#[derive(Clone, Copy, Debug, Default)]
struct PaintedRevisions {
    /// Of the sketch, the settings and the database.
    sketch: u64,
    /// Of the results.
    results: u64,
}

impl KamaeApp {
    /// The app, with the sketch and settings restored from the state file if there is one.
    pub fn new(config: AppConfig) -> KamaeApp {
        let mut start_notices = config.notices;
        let mut model = SketchModel::new();
        let mut settings = Settings::default();
        let mut persistence = Persistence::new(config.state_path);
        match persistence.load() {
            LoadedState::Loaded(state) => {
                model = SketchModel::from_joints(state.sketch());
                settings = state.settings();
                persistence.mark_saved(PersistedState::new(model.joints(), &settings));
            }
            LoadedState::Missing => {}
            LoadedState::Unusable(why) => start_notices.push(Notice::error(format!(
                "The saved sketch could not be restored ({why}); starting clean."
            ))),
        }
        let mut notices = Notices::new(start_notices);
        let transform = CanvasTransform {
            zoom: settings.canvas_zoom,
            pan: Vec2::from(settings.canvas_pan),
        };
        if notices.is_empty() && model.is_empty() {
            notices.push(Notice::info(
                "Tap the canvas to place the neck, then the pelvis, arms and legs.",
            ));
        }
        let mut library = Library::new(config.database, config.database_source);
        if let Some(path) = config.open_at_start {
            match library.open_at_start(path.clone()) {
                Ok(()) => notices.replace_all(Notice::info(format!(
                    "Opening {}… Sketch away: the search starts once it is read.",
                    path.display()
                ))),
                Err(e) => notices.push(Notice::error(format!(
                    "Could not start reading {} ({e}); using the built-in database.",
                    path.display()
                ))),
            }
        }
        KamaeApp {
            library,
            sketch: SketchState {
                model,
                canvas: CanvasPanel::new(transform),
            },
            settings,
            search: SearchState::new(config.search_mode, config.search_function),
            results: ResultsPanel::default(),
            viewer: ViewerPanel::default(),
            reference: Reference::default(),
            status: StatusBar::new(notices, config.show_timings),
            layout: LayoutState::default(),
            persistence,
            status_file: StatusFile::new(config.status_path),
            frame_log: FrameLog::new(config.frame_log_path.as_deref()),
            writer: BackgroundWriter::new(),
            dialogs: Dialogs::default(),
            about: AboutBox::default(),
            started: false,
            panel_background: config.panel_background,
            rect_painting: config.rect_painting,
            painted: PaintedRevisions::default(),
            answered: false,
        }
    }

    /// Sets the last frame's CPU time (eframe's `frame.info().cpu_usage`), milliseconds.
    pub fn set_frame_cpu_ms(&mut self, ms: Option<f32>) {
        let dragging = self.sketch.canvas.dragging_joint();
        self.status.record_frame(ms, dragging);
    }

    /// Writes the state file now (on exit).
    pub fn save_state_now(&mut self) {
        let state = self.persisted_state();
        if let Err(e) = self.persistence.save_now(state) {
            self.notice(Notice::error(format!("Could not save the sketch: {e}")));
        }
    }

    /// Does what a panel asked (tests ask directly, as a panel would).
    pub fn apply(&mut self, ctx: &egui::Context, action: Action) {
        match action {
            Action::Edit(edit) => self.sketch.model.apply(edit),
            Action::OpenDialog(purpose) => self.open_dialog(purpose),
            Action::HideReference => {
                self.reference.hide();
                self.settings.reference_image = None;
            }
            Action::ShowAbout => self.about.open = true,
            Action::SelectResult(hit) => self.select_hit(hit),
            Action::CloseViewer => self.viewer.shown = None,
            Action::CopyImage => self.copy_image(ctx),
            Action::OpenDatabase(path) => match self.library.open(path.clone()) {
                Ok(()) => {
                    let opening = Notice::info(format!("Opening {}…", path.display()));
                    self.status.notices.replace_all(opening);
                }
                Err(e) => self.notice(Notice::error(format!("Could not start loading: {e}"))),
            },
            Action::OpenReferenceImage { path, max_side_px } => {
                self.settings.reference_image = Some(path.clone());
                self.open_reference_image(path, max_side_px);
            }
            Action::SavePng(path) => self.save_png(&path),
            Action::SaveJson(path) => self.save_json(&path),
            Action::SaveBvh(path) => self.save_bvh(&path, false),
            Action::SaveBvhClip(path) => self.save_bvh(&path, true),
            Action::UseClipFrame(pose) => self.use_frame(pose),
        }
    }

    fn notice(&mut self, notice: Notice) {
        self.status.notices.push(notice);
    }

    fn open_reference_image(&mut self, path: PathBuf, max_side_px: usize) {
        if let Err(e) = self.reference.open(path, max_side_px) {
            self.notice(Notice::error(format!("Could not start loading: {e}")));
        }
    }

    fn open_dialog(&mut self, purpose: DialogPurpose) {
        let db = self.library.database();
        // The exports of one pose are named by the pose drawn; a clip by the pose it is around.
        let file_name = match (purpose, self.viewer.pose_drawn(), self.viewer.pose()) {
            (DialogPurpose::SavePng, Some(drawn), _) => {
                Some(export::export_file_name(db, drawn, "png"))
            }
            (DialogPurpose::SaveJson, Some(drawn), _) => {
                Some(export::export_file_name(db, drawn, "json"))
            }
            (DialogPurpose::SaveBvh, Some(drawn), _) => {
                Some(export::export_file_name(db, drawn, "bvh"))
            }
            (DialogPurpose::SaveBvhClip, _, Some(pose)) => {
                Some(export::clip_file_name(db, pose, self.settings.clip_seconds))
            }
            _ => None,
        };
        self.dialogs
            .open(purpose, self.settings.last_folder.as_deref(), file_name);
    }

    /// Opens the 3D view of a result.
    fn select_hit(&mut self, hit: Hit) {
        let fitted = self.search.fitted_view(hit.pose);
        let mirrored = self.search.is_mirrored(hit.pose);
        let refinement = self.search.refinement(hit.pose);
        self.viewer
            .show(self.library.database(), hit, fitted, mirrored, refinement);
    }

    /// Makes `pose`, a frame of the shown pose's trial, the selected result: from the results'
    /// fit and refinement of it when the search ranks it, else pinned
    /// ([`SearchState::pin`]), so the next answer fits its camera and refines it.
    fn use_frame(&mut self, pose: u32) {
        let fitted = self.search.fitted_view(pose);
        let refinement = self.search.refinement(pose);
        self.viewer
            .use_frame(self.library.database(), pose, fitted, refinement);
    }

    fn copy_image(&mut self, ctx: &egui::Context) {
        let (w, h) = self.viewer.export_size(self.settings.export_side_px);
        match self.viewer.shown.as_ref().map(|v| v.render(w, h)) {
            Some(Ok(image)) => {
                ctx.copy_image(image);
                self.notice(Notice::info(format!("Copied a {w}×{h} image of the pose.")));
            }
            Some(Err(e)) => self.notice(Notice::error(format!("Could not render: {e}"))),
            None => {}
        }
    }

    fn save_png(&mut self, path: &Path) {
        let (w, h) = self.viewer.export_size(self.settings.export_side_px);
        let png = match self.viewer.shown.as_ref() {
            Some(v) => v.render_png(w, h),
            None => Err("no pose is selected".to_owned()),
        };
        match png.and_then(|bytes| export::write_file(path, &bytes)) {
            Ok(()) => self.notice(Notice::info(format!("Saved {} ({w}×{h}).", path.display()))),
            Err(e) => self.notice(Notice::error(format!("Could not save the PNG: {e}"))),
        }
    }

    fn save_json(&mut self, path: &Path) {
        // The pose as shown: refined, with "Follow drawing".
        let db = self.library.database();
        let offset_s = self.viewer.scrubber.offset_s();
        let json = self
            .viewer
            .shown
            .as_ref()
            .and_then(|v| match v.frame_shown {
                Some(frame) => export::frame_json(db, v.pose, frame, offset_s, &v.joints),
                None => export::pose_json(db, v.pose, v.refined()),
            })
            .ok_or_else(|| "no pose is selected".to_owned())
            .and_then(|v| serde_json::to_vec_pretty(&v).map_err(|e| e.to_string()));
        match json.and_then(|bytes| export::write_file(path, &bytes)) {
            Ok(()) => self.notice(Notice::info(format!("Saved {}.", path.display()))),
            Err(e) => self.notice(Notice::error(format!("Could not save the joints: {e}"))),
        }
    }

    /// Saves the pose as shown as a one-frame BVH file, or with `clip` the motion around the
    /// selected pose ([`crate::persist::Settings::clip_seconds`] either side), as captured.
    fn save_bvh(&mut self, path: &Path, clip: bool) {
        let db = self.library.database();
        let export = match self.viewer.shown.as_ref() {
            None => Err("no pose is selected".to_owned()),
            Some(v) if clip => kamae_core::bvh::export_clip(db, v.pose, self.settings.clip_seconds)
                .map_err(|e| format!("{}: {e}", path.display())),
            Some(v) => export::pose_bvh(db, v).map_err(|e| format!("{}: {e}", path.display())),
        };
        let written = export.and_then(|bvh| {
            export::write_file(path, bvh.text.as_bytes()).map(|()| bvh.joints.len())
        });
        match written {
            Ok(frames) if clip => self.notice(Notice::info(format!(
                "Saved {} ({frames} {}, as captured).",
                path.display(),
                if frames == 1 { "frame" } else { "frames" }
            ))),
            Ok(_) => self.notice(Notice::info(format!("Saved {}.", path.display()))),
            Err(e) => self.notice(Notice::error(format!("Could not save the BVH file: {e}"))),
        }
    }

    fn persisted_state(&self) -> PersistedState {
        let mut settings = self.settings.clone();
        let transform = self.sketch.canvas.transform;
        settings.canvas_zoom = transform.zoom;
        settings.canvas_pan = [transform.pan.x, transform.pan.y];
        settings.reference_image = self.reference.wanted_path().or(settings.reference_image);
        PersistedState::new(self.sketch.model.joints(), &settings)
    }

    /// Asks the search worker for the newest sketch if the sketch, the settings or the database
    /// changed, and asks for a frame when an answer was taken in or the "Searching…" hint is due.
    fn refresh_search(&mut self, ctx: &egui::Context) {
        if self.library.search_waits() {
            // The library opened at start-up is still being read (`poll_loads` asks for the
            // frames that notice when it is done).
            return;
        }
        self.search.pin(self.viewer.pinned());
        self.search
            .set_dragging(self.sketch.canvas.dragging_joint());
        let refresh = self.search.refresh(
            ctx,
            self.library.database(),
            &self.sketch.model,
            &self.settings.search,
            self.library.generation(),
        );
        if let Refresh::Submitted {
            sketch_changed,
            answered,
        } = refresh
        {
            if sketch_changed {
                // Sketching moves on: informational notices have been read.
                self.status.notices.drop_info();
            }
            if answered {
                // Taken in after the panels were drawn: show it.
                self.answered = true;
                ctx.request_repaint();
            }
        }
        // One frame when the hint is due; the worker's answer wakes the next.
        if let Some(waited) = self.search.searching_for()
            && waited < tokens::SEARCHING_HINT_DELAY
        {
            ctx.request_repaint_after(tokens::SEARCHING_HINT_DELAY - waited);
        }
    }

    fn write_status(&mut self, ctx: &egui::Context, searched: bool) {
        if !self.status_file.is_enabled() {
            return;
        }
        let r = self.sketch.canvas.rect;
        let joints_pt = self.sketch.model.joints().map(|joint| {
            joint
                .map(|p| self.sketch.canvas.to_screen(p))
                .map(|p| [p.x, p.y])
        });
        let status = Status {
            joints_placed: self.sketch.model.placed_count(),
            results_shown: self.search.result().hits.len(),
            search_micros: self.search.elapsed().as_micros() as u64,
            frame_cpu_ms: self.status.frame_cpu_ms,
            drag_frame_cpu_ms_max: self.status.drag_cpu_ms_max,
            poses: self.library.database().pose_count(),
            canvas_rect: [r.left(), r.top(), r.right(), r.bottom()],
            pixels_per_point: ctx.pixels_per_point(),
            searches: self.search.count(),
            joints_pt,
            sketch_revision: self.search.revision(),
            painted_revision: self.painted.sketch,
            painted_results_revision: self.painted.results,
            first_result_rect: self
                .results
                .first_card_rect
                .map(|r| [r.left(), r.top(), r.right(), r.bottom()]),
            viewer_pose: self.viewer.pose(),
        };
        self.status_file.report(status, searched, &self.writer);
    }

    fn begin_frame(&mut self, ctx: &egui::Context) {
        if !self.started {
            self.started = true;
            if ctx.global_style().spacing.interact_size.y < tokens::MIN_TARGET_PX {
                // Not styled at creation: style now, and lay out again with the style.
                tokens::apply_style(ctx);
                ctx.request_repaint();
            }
            if self.panel_background == PanelBackground::Cleared {
                ctx.all_styles_mut(|style| style.visuals.panel_fill = Color32::TRANSPARENT);
            }
            if let Some(path) = self.settings.reference_image.clone() {
                let side = ctx.input(|i| i.max_texture_side);
                self.open_reference_image(path, side);
            }
        }
        if !self.results.has_database() {
            self.results.show_database(self.library.database(), ctx);
        }
        let pace = if self.in_gesture() {
            crate::thumbs::Pace::Gesture
        } else {
            crate::thumbs::Pace::Settled
        };
        self.results.begin_frame(ctx, pace);
        self.poll_loads(ctx);
        // The canvas takes the keyboard focus on a press, and leaves Ctrl+Z to the app.
        let keys_free = !ctx.egui_wants_keyboard_input() || self.sketch.canvas.has_focus(ctx);
        if keys_free
            && !self.dialogs.is_open()
            && let Some(edit) = undo_redo_keys(ctx)
        {
            self.sketch.model.apply(edit);
        }
        let modal_open = self.about.open || self.dialogs.is_open();
        let escape = crate::panels::escape_action(ctx, modal_open, self.viewer.shown.is_some());
        self.apply_some(ctx, escape);
        // The panels are drawn with the newest answer and what it was asked for.
        self.search.sync(
            &self.sketch.model,
            &self.settings.search,
            self.library.generation(),
        );
        self.answered = self.search.poll();
        self.follow_drawing();
        self.painted = PaintedRevisions {
            sketch: self.search.revision(),
            results: self.search.results_revision(),
        };
    }

    /// The 3D view shows its pose as the answer shown fits and refines it (a new sketch bends
    /// it again, and "Follow drawing" off shows it as captured), whether or not the search
    /// still ranks it: an unranked pose has its own fit and refinement in the answer
    /// ([`crate::search::SearchState::pin`]).
    fn follow_drawing(&mut self) {
        let Some(pose) = self.viewer.pose() else {
            return;
        };
        let db = self.library.database();
        if self.search.position(pose).is_some() {
            let refinement = self.search.refinement(pose);
            self.viewer
                .follow(db, refinement, self.search.fitted_view(pose));
        } else if let Some(pinned) = self.search.pinned_answer(pose) {
            self.viewer
                .follow(db, pinned.refinement.as_ref(), Some(pinned.view));
        }
    }

    fn poll_loads(&mut self, ctx: &egui::Context) {
        match self.library.poll(ctx) {
            Some(LibraryEvent::Opened { path, poses }) => {
                self.status.notices.replace_all(Notice::info(format!(
                    "Opened {} ({poses} poses).",
                    path.display()
                )));
                self.results.show_database(self.library.database(), ctx);
                self.viewer.shown = None;
            }
            Some(LibraryEvent::Failed { error }) => {
                self.status.notices.replace_all(Notice::error(format!(
                    "Could not open the database: {error}. Still using {}.",
                    self.library.database().meta().title
                )));
            }
            None => {}
        }
        if let Some(error) = self.reference.poll(ctx) {
            self.settings.reference_image = self.reference.path().map(Path::to_path_buf);
            self.notice(Notice::error(format!("Could not open the image: {error}")));
        }
    }

    fn end_frame(&mut self, ctx: &egui::Context, shown: SketchShown) {
        // The canvas edits the sketch after the template and the results are drawn: show the
        // edit and its search in the next frame, without waiting for more input.
        if SketchShown::of(&self.sketch.model) != shown {
            ctx.request_repaint();
        }
        self.refresh_search(ctx);
        self.results.end_frame(ctx);
        self.write_status(ctx, self.answered);
        // Save a while after the last change, never mid-gesture.
        if self.persistence.is_enabled() && !self.sketch.model.in_gesture() {
            let state = self.persisted_state();
            if let Some(delay) = self.persistence.save_when_settled(state, &self.writer) {
                ctx.request_repaint_after(delay);
            }
        }
    }

    /// Whether a press or a drag on the canvas is in progress.
    fn in_gesture(&self) -> bool {
        self.sketch.model.in_gesture() || self.sketch.canvas.dragging_joint()
    }

    /// [`app_ui`](Self::app_ui), timed and written to the frame log when there is one;
    /// `prev_cpu_ms` is eframe's CPU time of the previous frame, milliseconds.
    pub fn logged_app_ui(&mut self, ui: &mut egui::Ui, prev_cpu_ms: Option<f32>) {
        if !self.frame_log.is_enabled() {
            self.app_ui(ui);
            return;
        }
        let t_ms = self.frame_log.now_ms();
        let started = std::time::Instant::now();
        let gesture_at_start = self.in_gesture();
        let release_seen = ui.ctx().input(|i| {
            i.events.iter().any(|e| {
                matches!(
                    e,
                    egui::Event::PointerButton {
                        button: egui::PointerButton::Primary,
                        pressed: false,
                        ..
                    }
                )
            })
        });
        let thread_at_start = crate::frame_log::ThreadTimes::of_current_thread();
        self.app_ui(ui);
        let thread_at_end = crate::frame_log::ThreadTimes::of_current_thread();
        let record = FrameRecord {
            t_ms,
            ui_ms: started.elapsed().as_secs_f64() * 1000.0,
            prev_cpu_ms,
            gesture: gesture_at_start || self.in_gesture(),
            painted_sketch_rev: self.painted.sketch,
            painted_results_rev: self.painted.results,
            sketch_rev_end: self.search.revision(),
            thumbs_missing: self.results.thumbnails_missing_drawn(),
            thumbs_uploaded: self.results.thumbnails_uploaded(),
            thumbs_blank: self.results.thumbnails_blank_drawn(),
            release_seen,
            search_us: self.search.elapsed().as_micros() as u64,
            thread_at_start,
            thread_at_end,
        };
        self.frame_log.record(&record);
    }

    /// Draws the whole app into `ui` (the root of the window) and handles its input.
    pub fn app_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.begin_frame(&ctx);
        let shown = SketchShown::of(&self.sketch.model);

        self.layout.begin_frame();
        let toolbar = egui::Panel::top("toolbar")
            .frame(egui::Frame::side_top_panel(ui.style()).inner_margin(tokens::TOOLBAR_MARGIN))
            .show(ui, |ui| {
                toolbar_ui(
                    ui,
                    ToolbarParams {
                        model: &self.sketch.model,
                        reference_shown: self.reference.shown().is_some(),
                        reference_opacity: &mut self.settings.reference_opacity,
                        database_loading: self.library.is_loading(),
                    },
                )
            });
        self.layout.record_panel("toolbar", toolbar.response.rect);
        self.apply_some(&ctx, toolbar.inner);
        let status = egui::Panel::bottom("status")
            .frame(egui::Frame::side_top_panel(ui.style()).inner_margin(tokens::STATUS_BAR_MARGIN))
            .show(ui, |ui| {
                self.status
                    .ui(ui, self.library.database(), self.search.elapsed())
            });
        self.layout.record_panel("status", status.response.rect);
        if is_narrow(ui.max_rect().width()) {
            self.narrow_ui(ui);
        } else {
            self.wide_ui(ui);
        }

        let chosen = self.dialogs.ui(&ctx, &mut self.settings.last_folder);
        self.apply_some(&ctx, chosen);
        let db = Arc::clone(self.library.database());
        self.about.ui(&ctx, &db, self.library.source());
        self.end_frame(&ctx, shown);
        if self.rect_painting == RectPainting::Quads {
            crate::rect_quads::replace_rects(&ctx);
        }
    }

    fn apply_some(&mut self, ctx: &egui::Context, action: Option<Action>) {
        if let Some(action) = action {
            self.apply(ctx, action);
        }
    }

    /// The wide layout: template, canvas (with the 3D view beside it when a result is shown)
    /// and results side by side.
    fn wide_ui(&mut self, ui: &mut egui::Ui) {
        self.template_ui(ui);
        // Fixed widths: a splitter would be a target thinner than a finger.
        let results_width = (ui.available_width() * tokens::RESULTS_PANEL_WIDTH_SHARE).clamp(
            tokens::RESULTS_PANEL_WIDTH_PX,
            tokens::RESULTS_PANEL_MAX_WIDTH_PX,
        );
        let results = egui::Panel::right("results")
            .resizable(false)
            .exact_size(results_width)
            .show(ui, |ui| self.results_ui(ui));
        self.layout.record_panel("results", results.response.rect);
        let central = egui::CentralPanel::default()
            .frame(
                egui::Frame::central_panel(ui.style())
                    .inner_margin(tokens::CENTRAL_PANEL_MARGIN_PX),
            )
            .show(ui, |ui| self.central_ui(ui, self.viewer.shown.is_some()));
        self.layout.record_panel("central", central.response.rect);
    }

    /// The narrow layout: the "Sketch | Results" switch under the toolbar, then either the
    /// template and the canvas across the whole width, or the results with the 3D view.
    fn narrow_ui(&mut self, ui: &mut egui::Ui) {
        let switch = egui::Panel::top("view_switch")
            .frame(egui::Frame::side_top_panel(ui.style()).inner_margin(tokens::VIEW_SWITCH_MARGIN))
            .show(ui, |ui| view_switch_ui(ui, &mut self.layout.narrow_view));
        self.layout
            .record_panel("view_switch", switch.response.rect);
        let central_frame =
            egui::Frame::central_panel(ui.style()).inner_margin(tokens::CENTRAL_PANEL_MARGIN_PX);
        match self.layout.narrow_view {
            NarrowView::Sketch => {
                self.template_ui(ui);
                let central = egui::CentralPanel::default()
                    .frame(central_frame)
                    .show(ui, |ui| self.central_ui(ui, false));
                self.layout.record_panel("central", central.response.rect);
            }
            NarrowView::Results if self.viewer.shown.is_some() => {
                let area = ui.available_rect_before_wrap();
                let share = 1.0 - tokens::NARROW_VIEWER_SHARE;
                // Portrait: the 3D view above the results; landscape: beside them.
                let panel = if area.height() > area.width() {
                    egui::Panel::bottom("results").exact_size(area.height() * share)
                } else {
                    egui::Panel::right("results").exact_size(area.width() * share)
                };
                let results = panel.resizable(false).show(ui, |ui| self.results_ui(ui));
                self.layout.record_panel("results", results.response.rect);
                let central = egui::CentralPanel::default()
                    .frame(central_frame)
                    .show(ui, |ui| {
                        let rect = ui.available_rect_before_wrap();
                        self.viewer_ui(ui, rect);
                    });
                self.layout.record_panel("central", central.response.rect);
            }
            NarrowView::Results => {
                let central = egui::CentralPanel::default()
                    .frame(egui::Frame::side_top_panel(ui.style()))
                    .show(ui, |ui| self.results_ui(ui));
                self.layout.record_panel("central", central.response.rect);
            }
        }
    }

    /// The template panel along the left.
    fn template_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let template = egui::Panel::left("template")
            .resizable(false)
            .exact_size(tokens::TEMPLATE_PANEL_WIDTH_PX)
            .show(ui, |ui| template_panel_ui(ui, &mut self.sketch.model));
        self.layout.record_panel("template", template.response.rect);
        self.apply_some(&ctx, template.inner);
    }

    /// The results panel's content, and what it asked.
    fn results_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let results = self.results.ui(
            ui,
            ResultsParams {
                db: self.library.database(),
                search: &self.search,
                settings: &mut self.settings.search,
                joints_placed: self.sketch.model.placed_count(),
                selected_pose: self.viewer.pose(),
                show_timings: self.status.show_timings,
            },
        );
        self.apply_some(&ctx, results);
    }

    /// The canvas, and the 3D view beside it when `with_viewer` (and a result is shown). The
    /// canvas is re-fitted when it changed size and the sketch would not show whole.
    fn central_ui(&mut self, ui: &mut egui::Ui, with_viewer: bool) {
        let full = ui.available_rect_before_wrap();
        let (canvas_rect, viewer_rect) = if with_viewer && self.viewer.shown.is_some() {
            let split = full.left() + full.width() * tokens::CANVAS_SHARE_WITH_VIEWER;
            (
                Rect::from_min_max(
                    full.min,
                    egui::pos2(split - tokens::SPLIT_HALF_GAP_PX, full.bottom()),
                ),
                Some(Rect::from_min_max(
                    egui::pos2(split + tokens::SPLIT_HALF_GAP_PX, full.top()),
                    full.max,
                )),
            )
        } else {
            (full, None)
        };
        self.layout
            .keep_sketch_visible(&mut self.sketch.canvas, canvas_rect, &self.sketch.model);
        let overlay = if self.settings.show_match_on_sketch && self.sketch.model.placed_count() >= 2
        {
            let matched = self.viewer.sketch_as_matched(self.sketch.model.joints());
            self.viewer.match_overlay(&matched)
        } else {
            None
        };
        let reference = self
            .reference
            .shown()
            .map(|r| (r, self.settings.reference_opacity));
        self.sketch
            .canvas
            .ui(ui, canvas_rect, &mut self.sketch.model, reference, overlay);
        if let Some(rect) = viewer_rect {
            self.viewer_ui(ui, rect);
        }
    }

    /// The 3D view in `rect`.
    fn viewer_ui(&mut self, ui: &mut egui::Ui, rect: Rect) {
        let ctx = ui.ctx().clone();
        let action = ui
            .scope_builder(UiBuilder::new().max_rect(rect), |ui| {
                self.viewer.ui(
                    ui,
                    self.library.database(),
                    &mut self.settings,
                    &self.sketch.model,
                )
            })
            .inner;
        self.apply_some(&ctx, action);
    }
}

/// What of the sketch the panels show, to tell whether a frame drew it stale.
#[derive(Clone, Copy, PartialEq, Eq)]
struct SketchShown {
    revision: u64,
    selected: Option<kamae_core::Joint>,
    next: Option<kamae_core::Joint>,
}

impl SketchShown {
    fn of(model: &SketchModel) -> SketchShown {
        SketchShown {
            revision: model.revision(),
            selected: model.selected(),
            next: model.next_joint(),
        }
    }
}

/// Undo and redo from the keyboard: Ctrl+Z, and Ctrl+Shift+Z or Ctrl+Y.
fn undo_redo_keys(ctx: &egui::Context) -> Option<SketchEdit> {
    use egui::{Key, KeyboardShortcut, Modifiers};
    let redo_shift = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    let redo_y = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);
    let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
    let (r1, r2, u) = ctx.input_mut(|i| {
        let r1 = i.consume_shortcut(&redo_shift);
        let r2 = i.consume_shortcut(&redo_y);
        let u = i.consume_shortcut(&undo);
        (r1, r2, u)
    });
    if r1 || r2 {
        Some(SketchEdit::Redo)
    } else if u {
        Some(SketchEdit::Undo)
    } else {
        None
    }
}
