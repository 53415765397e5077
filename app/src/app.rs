//! The app: state in [`KamaeApp`], drawn by [`KamaeApp::app_ui`] once a frame.
//!
//! The search runs on the UI thread after every change of the sketch or the search settings (it
//! takes microseconds to about a millisecond); thumbnails, database and image loading, and file
//! writes run on other threads, so a frame never waits for them.

use crate::background::{FileLoad, Poll};
use crate::canvas::{CanvasGesture, CanvasParams, CanvasTransform, ReferenceImage, canvas_ui};
use crate::file_dialog::{DialogMode, DialogOutcome, FileDialog};
use crate::persist::{LoadedState, PersistedState, SearchSettings, Settings};
use crate::sketch::SketchModel;
use crate::status::{BackgroundWriter, Status};
use crate::thumbs::{ThumbKey, Thumbnails};
use crate::viewer::{Viewer, viewer_ui};
use crate::{export, reference, template, tokens};
use egui::{Align, Color32, Layout, Rect, RichText, Sense, Stroke, UiBuilder, Vec2, vec2};
use kamae_core::display::thousands;
use kamae_core::search::{Hit, SearchResult};
use kamae_core::{Database, JOINT_COUNT, QueryOptions, SearchOptions};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long after the last change the state is saved.
const SAVE_DELAY: Duration = Duration::from_millis(700);

/// How often a frame looks again at a load still running.
const LOAD_POLL_INTERVAL: Duration = Duration::from_millis(50);

/// The database file extension.
pub const DB_EXTENSIONS: &[&str] = &["kamae"];

/// How serious a notice is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// Something went as asked.
    Info,
    /// Something could not be done; the app carries on.
    Error,
}

/// A message shown in the status bar until dismissed or replaced.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notice {
    /// How serious it is.
    pub severity: Severity,
    /// The message.
    pub text: String,
}

impl Notice {
    /// An informational notice.
    pub fn info(text: impl Into<String>) -> Notice {
        Notice {
            severity: Severity::Info,
            text: text.into(),
        }
    }

    /// An error notice.
    pub fn error(text: impl Into<String>) -> Notice {
        Notice {
            severity: Severity::Error,
            text: text.into(),
        }
    }
}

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
    /// Messages to show at the start (e.g. a `--db` file that could not be opened).
    pub notices: Vec<Notice>,
    /// Show measured times in the UI (tests turn this off for stable snapshots).
    pub show_timings: bool,
}

impl AppConfig {
    /// A configuration with `database`, no state or status files and timings shown.
    pub fn new(database: Arc<Database>, database_source: impl Into<String>) -> AppConfig {
        AppConfig {
            database,
            database_source: database_source.into(),
            state_path: None,
            status_path: None,
            notices: Vec::new(),
            show_timings: true,
        }
    }
}

/// What a file dialog is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum DialogPurpose {
    OpenDatabase,
    OpenImage,
    SavePng,
    SaveJson,
}

/// The last search.
struct SearchState {
    /// The search; with re-ranking its `hits` are the re-ranked results, best first.
    result: SearchResult,
    /// The fitted view of each hit when re-ranked, aligned with `result.hits`.
    fitted_views: Vec<Option<kamae_core::View>>,
    /// For each result, whether it matched the sketch with its sides swapped.
    mirrored: Vec<bool>,
    elapsed: Duration,
    key: Option<(u64, SearchSettings, u64)>,
    count: u64,
}

/// The Kamae app.
pub struct KamaeApp {
    db: Arc<Database>,
    db_source: String,
    db_generation: u64,
    model: SketchModel,
    settings: Settings,
    transform: CanvasTransform,
    gesture: CanvasGesture,
    search: SearchState,
    thumbnails: Option<Thumbnails>,
    viewer: Option<Viewer>,
    viewer_size: Vec2,
    reference: Option<ReferenceImage>,
    reference_loading: Option<FileLoad<egui::ColorImage>>,
    db_loading: Option<FileLoad<Database>>,
    dialog: Option<(DialogPurpose, FileDialog)>,
    show_about: bool,
    notices: Vec<Notice>,
    writer: BackgroundWriter,
    state_path: Option<PathBuf>,
    status_path: Option<PathBuf>,
    saved: Option<PersistedState>,
    last_change: Option<Instant>,
    last_status: Option<Status>,
    frame_cpu_ms: Option<f32>,
    drag_cpu_ms_max: Option<f32>,
    show_timings: bool,
    canvas_rect: Rect,
    started: bool,
}

impl KamaeApp {
    /// The app, with the sketch and settings restored from the state file if there is one.
    pub fn new(config: AppConfig) -> KamaeApp {
        let mut notices = config.notices;
        let mut model = SketchModel::new();
        let mut settings = Settings::default();
        let mut saved = None;
        if let Some(path) = &config.state_path {
            match crate::persist::load_state(path) {
                LoadedState::Loaded(state) => {
                    model = SketchModel::from_joints(state.sketch());
                    settings = state.settings();
                    saved = Some(PersistedState::new(model.joints(), &settings));
                }
                LoadedState::Missing => {}
                LoadedState::Unusable(why) => notices.push(Notice::error(format!(
                    "The saved sketch could not be restored ({why}); starting clean."
                ))),
            }
        }
        let transform = CanvasTransform {
            zoom: settings.canvas_zoom,
            pan: Vec2::from(settings.canvas_pan),
        };
        if notices.is_empty() && model.is_empty() {
            notices.push(Notice::info(
                "Tap the canvas to place the neck, then the pelvis, arms and legs.",
            ));
        }
        KamaeApp {
            db: config.database,
            db_source: config.database_source,
            db_generation: 0,
            model,
            settings,
            transform,
            gesture: CanvasGesture::Idle,
            search: SearchState {
                result: SearchResult {
                    hits: Vec::new(),
                    histogram: [0; kamae_core::search::HISTOGRAM_BINS],
                    max_score: 0,
                    features_scanned: 0,
                },
                fitted_views: Vec::new(),
                mirrored: Vec::new(),
                elapsed: Duration::ZERO,
                key: None,
                count: 0,
            },
            thumbnails: None,
            viewer: None,
            viewer_size: vec2(400.0, 600.0),
            reference: None,
            reference_loading: None,
            db_loading: None,
            dialog: None,
            show_about: false,
            notices,
            writer: BackgroundWriter::new(),
            state_path: config.state_path,
            status_path: config.status_path,
            saved,
            last_change: None,
            last_status: None,
            frame_cpu_ms: None,
            drag_cpu_ms_max: None,
            show_timings: config.show_timings,
            canvas_rect: Rect::NOTHING,
            started: false,
        }
    }

    /// The sketch model.
    pub fn model(&self) -> &SketchModel {
        &self.model
    }

    /// The sketch model, to edit (tests).
    pub fn model_mut(&mut self) -> &mut SketchModel {
        &mut self.model
    }

    /// The database in use.
    pub fn database(&self) -> &Arc<Database> {
        &self.db
    }

    /// The last search's result.
    pub fn search_result(&self) -> &SearchResult {
        &self.search.result
    }

    /// The fitted view of each result when re-ranked (aligned with the result's hits).
    pub fn fitted_views(&self) -> &[Option<kamae_core::View>] {
        &self.search.fitted_views
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The settings, to change (tests).
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// The canvas's zoom and pan.
    pub fn canvas_transform(&self) -> CanvasTransform {
        self.transform
    }

    /// The reference image's file, when one is shown.
    pub fn reference_image(&self) -> Option<&std::path::Path> {
        self.reference.as_ref().map(|r| r.path.as_path())
    }

    /// The canvas rect of the last frame, logical pixels.
    pub fn canvas_rect(&self) -> Rect {
        self.canvas_rect
    }

    /// Where a canvas-space point is on screen (last frame's layout).
    pub fn canvas_to_screen(&self, p: glam::Vec2) -> egui::Pos2 {
        self.transform.to_screen(self.canvas_rect, p)
    }

    /// The pose shown in the 3D view, if any.
    pub fn viewer(&self) -> Option<&Viewer> {
        self.viewer.as_ref()
    }

    /// Notices being shown.
    pub fn notices(&self) -> &[Notice] {
        &self.notices
    }

    /// Thumbnails asked for and not ready yet.
    pub fn thumbnails_pending(&self) -> usize {
        self.thumbnails.as_ref().map_or(0, Thumbnails::pending)
    }

    /// True while a database or an image is loading in the background.
    pub fn is_loading(&self) -> bool {
        self.db_loading.is_some() || self.reference_loading.is_some()
    }

    /// Sets the last frame's CPU time (eframe's `frame.info().cpu_usage`), milliseconds.
    pub fn set_frame_cpu_ms(&mut self, ms: Option<f32>) {
        self.frame_cpu_ms = ms;
        if let (Some(ms), CanvasGesture::Joint(_)) = (ms, self.gesture) {
            self.drag_cpu_ms_max = Some(self.drag_cpu_ms_max.map_or(ms, |m| m.max(ms)));
        }
    }

    /// Opens the 3D view of a result.
    pub fn select_hit(&mut self, hit: Hit) {
        if self.viewer.as_ref().is_some_and(|v| v.pose == hit.pose) {
            return;
        }
        let at = self.result_position(hit.pose);
        let fitted = at.and_then(|i| self.search.fitted_views.get(i).copied().flatten());
        let mirrored = at
            .and_then(|i| self.search.mirrored.get(i).copied())
            .unwrap_or(false);
        self.viewer = Viewer::new(&self.db, hit.pose, hit.view, fitted);
        if let Some(viewer) = self.viewer.as_mut() {
            viewer.mirrored = mirrored;
        }
    }

    /// Whether result `pose` matched the sketch with its sides swapped.
    pub fn result_is_mirrored(&self, pose: u32) -> bool {
        self.result_position(pose)
            .and_then(|i| self.search.mirrored.get(i).copied())
            .unwrap_or(false)
    }

    /// Where result `pose` stands among the results shown.
    fn result_position(&self, pose: u32) -> Option<usize> {
        self.search.result.hits.iter().position(|h| h.pose == pose)
    }

    /// The sketch the way the open result matched it: as drawn, or with its sides swapped.
    fn sketch_as_matched(&self) -> kamae_core::Sketch {
        let sketch = *self.model.joints();
        if self.viewer.as_ref().is_some_and(|v| v.mirrored) {
            kamae_core::query::sides_swapped(&sketch)
        } else {
            sketch
        }
    }

    /// Starts loading a database file in the background; on failure the current one stays.
    pub fn open_database(&mut self, path: PathBuf) {
        let load = FileLoad::spawn("kamae-db-loader", path, |path| {
            Database::load(path).map_err(|e| e.to_string())
        });
        match load {
            Ok(load) => {
                self.notices = vec![Notice::info(format!("Opening {}…", load.path.display()))];
                self.db_loading = Some(load);
            }
            Err(e) => self.notice(Notice::error(format!("Could not start loading: {e}"))),
        }
    }

    /// Starts loading a reference image in the background.
    pub fn open_reference_image(&mut self, path: PathBuf, max_side_px: usize) {
        let load = FileLoad::spawn("kamae-image-loader", path, move |path| {
            reference::load_reference_image(path, max_side_px)
        });
        match load {
            Ok(load) => self.reference_loading = Some(load),
            Err(e) => self.notice(Notice::error(format!("Could not start loading: {e}"))),
        }
    }

    /// Writes the state file now (on exit).
    pub fn save_state_now(&mut self) {
        let Some(path) = self.state_path.clone() else {
            return;
        };
        let state = self.persisted_state();
        if let Err(e) = crate::persist::save_state(&path, &state) {
            self.notice(Notice::error(format!("Could not save the sketch: {e}")));
        } else {
            self.saved = Some(state);
        }
    }

    fn persisted_state(&self) -> PersistedState {
        let mut settings = self.settings.clone();
        settings.canvas_zoom = self.transform.zoom;
        settings.canvas_pan = [self.transform.pan.x, self.transform.pan.y];
        settings.reference_image = self.reference.as_ref().map(|r| r.path.clone()).or_else(|| {
            self.reference_loading
                .as_ref()
                .map(|load| load.path.clone())
                .or(settings.reference_image)
        });
        PersistedState::new(self.model.joints(), &settings)
    }

    fn notice(&mut self, notice: Notice) {
        self.notices.retain(|n| n.severity == Severity::Error);
        self.notices.push(notice);
        if self.notices.len() > 3 {
            self.notices.remove(0);
        }
    }

    /// Runs the search if the sketch, the settings or the database changed.
    fn refresh_search(&mut self) {
        let key = (
            self.model.revision(),
            self.settings.search,
            self.db_generation,
        );
        if self.search.key == Some(key) {
            return;
        }
        if self
            .search
            .key
            .is_some_and(|(revision, _, _)| revision != key.0)
        {
            // Sketching moves on: informational notices have been read.
            self.notices.retain(|n| n.severity == Severity::Error);
        }
        let started = Instant::now();
        let query_options = QueryOptions {
            tolerance: self.settings.search.tolerance,
        };
        let k = self.settings.search.result_count;
        let (mut result, fitted) = if self.settings.search.rerank {
            let options = kamae_core::fit::RerankOptions {
                k,
                // Diversity drops near-duplicates, so fit more candidates than results wanted.
                candidates: kamae_core::fit::RerankOptions::default()
                    .candidates
                    .max(2 * k),
                mirrored: self.settings.search.mirrored,
                ..kamae_core::fit::RerankOptions::default()
            };
            kamae_core::fit::search_and_rerank(
                &self.db,
                self.model.joints(),
                &query_options,
                &options,
                true,
            )
        } else {
            let options = SearchOptions {
                k,
                ..SearchOptions::default()
            };
            (
                self.db
                    .search_sketch(self.model.joints(), &query_options, &options),
                Vec::new(),
            )
        };
        // A sketch too degenerate to fit a camera to keeps the bit ranking.
        if fitted.is_empty() {
            result.hits.truncate(k);
            self.search.fitted_views = vec![None; result.hits.len()];
            self.search.mirrored = vec![false; result.hits.len()];
        } else {
            result.hits = fitted.iter().map(|f| f.hit).collect();
            self.search.fitted_views = fitted.iter().map(|f| Some(f.fit.view)).collect();
            self.search.mirrored = fitted.iter().map(|f| f.mirrored).collect();
        }
        self.search.elapsed = started.elapsed();
        self.search.result = result;
        self.search.key = Some(key);
        self.search.count += 1;
        self.write_status(true);
    }

    fn write_status(&mut self, searched: bool) {
        let Some(path) = self.status_path.clone() else {
            return;
        };
        let r = self.canvas_rect;
        let status = Status {
            joints_placed: self.model.placed_count(),
            results_shown: self.search.result.hits.len(),
            search_micros: self.search.elapsed.as_micros() as u64,
            frame_cpu_ms: self.frame_cpu_ms,
            drag_frame_cpu_ms_max: self.drag_cpu_ms_max,
            poses: self.db.pose_count(),
            canvas_rect: [r.left(), r.top(), r.right(), r.bottom()],
            pixels_per_point: 0.0,
            searches: self.search.count,
        };
        let changed = self.last_status.as_ref().is_none_or(|last| {
            last.joints_placed != status.joints_placed
                || last.results_shown != status.results_shown
                || last.canvas_rect != status.canvas_rect
        });
        if searched || changed {
            if let Ok(bytes) = serde_json::to_vec_pretty(&status) {
                self.writer.write(path, bytes);
            }
            self.last_status = Some(status);
        }
    }

    fn begin_frame(&mut self, ctx: &egui::Context) {
        if !self.started {
            self.started = true;
            if ctx.global_style().spacing.interact_size.y < tokens::MIN_TARGET_PX {
                // Not styled at creation: style now, and lay out again with the style.
                tokens::apply_style(ctx);
                ctx.request_repaint();
            }
            if let Some(path) = self.settings.reference_image.clone() {
                let side = ctx.input(|i| i.max_texture_side);
                self.open_reference_image(path, side);
            }
        }
        if self.thumbnails.is_none() {
            self.thumbnails = Some(Thumbnails::new(Arc::clone(&self.db), ctx.clone()));
        }
        if let Some(thumbnails) = &mut self.thumbnails {
            thumbnails.begin_frame(ctx);
        }
        self.poll_loaders(ctx);
        if !ctx.egui_wants_keyboard_input() && self.dialog.is_none() {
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
                self.model.redo();
            } else if u {
                self.model.undo();
            }
        }
    }

    fn poll_loaders(&mut self, ctx: &egui::Context) {
        if let Some(load) = &self.db_loading {
            match load.task.poll() {
                Poll::Ready(Ok(db)) => {
                    let path = load.path.clone();
                    self.db_loading = None;
                    self.notices.clear();
                    self.notice(Notice::info(format!(
                        "Opened {} ({} poses).",
                        path.display(),
                        db.pose_count()
                    )));
                    self.db = Arc::new(db);
                    self.db_source = path.display().to_string();
                    self.db_generation += 1;
                    self.thumbnails = Some(Thumbnails::new(Arc::clone(&self.db), ctx.clone()));
                    self.viewer = None;
                }
                Poll::Ready(Err(e)) => {
                    self.db_loading = None;
                    self.notices.clear();
                    self.notice(Notice::error(format!(
                        "Could not open the database: {e}. Still using {}.",
                        self.db.meta().title
                    )));
                }
                Poll::Pending => ctx.request_repaint_after(LOAD_POLL_INTERVAL),
                Poll::Lost => self.db_loading = None,
            }
        }
        if let Some(load) = &self.reference_loading {
            match load.task.poll() {
                Poll::Ready(Ok(image)) => {
                    let path = load.path.clone();
                    let texture =
                        ctx.load_texture("reference-image", image, egui::TextureOptions::LINEAR);
                    self.reference = Some(ReferenceImage::new(texture, path));
                    self.reference_loading = None;
                }
                Poll::Ready(Err(e)) => {
                    self.reference_loading = None;
                    self.settings.reference_image = self.reference.as_ref().map(|r| r.path.clone());
                    self.notice(Notice::error(format!("Could not open the image: {e}")));
                }
                Poll::Pending => ctx.request_repaint_after(LOAD_POLL_INTERVAL),
                Poll::Lost => self.reference_loading = None,
            }
        }
    }

    fn end_frame(&mut self, ctx: &egui::Context) {
        self.refresh_search();
        if let Some(thumbnails) = &mut self.thumbnails {
            thumbnails.end_frame();
        }
        self.write_status(false);
        // Save a while after the last change, never mid-gesture.
        if self.state_path.is_some() && !self.model.in_gesture() {
            let state = self.persisted_state();
            if self.saved.as_ref() != Some(&state) {
                let now = Instant::now();
                let since = *self.last_change.get_or_insert(now);
                if now.duration_since(since) >= SAVE_DELAY {
                    if let Some(path) = self.state_path.clone() {
                        self.writer.write(path, state.to_json());
                    }
                    self.saved = Some(state);
                    self.last_change = None;
                } else {
                    ctx.request_repaint_after(SAVE_DELAY);
                }
            }
        }
    }

    /// Draws the whole app into `ui` (the root of the window) and handles its input.
    pub fn app_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.begin_frame(&ctx);

        egui::Panel::top("toolbar")
            .frame(
                egui::Frame::side_top_panel(ui.style())
                    .inner_margin(egui::Margin::symmetric(10, 6)),
            )
            .show(ui, |ui| self.toolbar_ui(ui));
        egui::Panel::bottom("status")
            .frame(
                egui::Frame::side_top_panel(ui.style())
                    .inner_margin(egui::Margin::symmetric(10, 2)),
            )
            .show(ui, |ui| self.status_bar_ui(ui));
        egui::Panel::left("template")
            .resizable(false)
            .exact_size(tokens::TEMPLATE_PANEL_WIDTH_PX)
            .show(ui, |ui| self.template_panel_ui(ui));
        // Fixed widths: a splitter would be a target thinner than a finger.
        let results_width =
            (ui.available_width() * 0.33).clamp(tokens::RESULTS_PANEL_WIDTH_PX, 900.0);
        egui::Panel::right("results")
            .resizable(false)
            .exact_size(results_width)
            .show(ui, |ui| self.results_panel_ui(ui));
        egui::CentralPanel::default()
            .frame(egui::Frame::central_panel(ui.style()).inner_margin(8))
            .show(ui, |ui| self.central_ui(ui));

        self.dialog_ui(&ctx);
        if self.show_about {
            self.about_ui(&ctx);
        }
        self.end_frame(&ctx);
    }

    fn toolbar_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label(RichText::new("Kamae").heading().strong().color(tokens::INK));
            ui.add_space(12.0);
            if ui
                .add_enabled(self.model.can_undo(), egui::Button::new("Undo"))
                .on_hover_text("Ctrl+Z")
                .clicked()
            {
                self.model.undo();
            }
            if ui
                .add_enabled(self.model.can_redo(), egui::Button::new("Redo"))
                .on_hover_text("Ctrl+Shift+Z or Ctrl+Y")
                .clicked()
            {
                self.model.redo();
            }
            if ui
                .add_enabled(!self.model.is_empty(), egui::Button::new("Clear"))
                .clicked()
            {
                self.model.clear();
            }
            if ui
                .add_enabled(!self.model.is_empty(), egui::Button::new("Mirror"))
                .clicked()
            {
                self.model.mirror();
            }
            ui.separator();
            if ui.button("Image…").clicked() {
                self.dialog = Some((
                    DialogPurpose::OpenImage,
                    FileDialog::new(
                        "Open a reference image",
                        DialogMode::Open,
                        reference::IMAGE_EXTENSIONS,
                        self.settings.last_folder.as_deref(),
                    ),
                ));
            }
            if self.reference.is_some() {
                ui.add(
                    egui::Slider::new(&mut self.settings.reference_opacity, 0.0..=1.0)
                        .text("Opacity")
                        .fixed_decimals(2),
                );
                if ui.button("Hide image").clicked() {
                    self.reference = None;
                    self.settings.reference_image = None;
                }
            }
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                if ui.button("About").clicked() {
                    self.show_about = true;
                }
                if ui
                    .add_enabled(self.db_loading.is_none(), egui::Button::new("Database…"))
                    .clicked()
                {
                    self.dialog = Some((
                        DialogPurpose::OpenDatabase,
                        FileDialog::new(
                            "Open a pose database",
                            DialogMode::Open,
                            DB_EXTENSIONS,
                            self.settings.last_folder.as_deref(),
                        ),
                    ));
                }
            });
        });
    }

    fn status_bar_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.set_min_height(tokens::MIN_TARGET_PX);
            let timing = |ms: Option<f32>| match ms {
                Some(ms) => format!("{ms:.1} ms"),
                None => "–".to_owned(),
            };
            let (frame, search, drag) = if self.show_timings {
                (
                    timing(self.frame_cpu_ms),
                    format!("{:.2} ms", self.search.elapsed.as_secs_f64() * 1e3),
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
                thousands(self.db.pose_count() as u64),
                thousands(self.db.feature_count() as u64)
            ));
            ui.separator();
            let mut dismiss = false;
            if let Some(notice) = self.notices.last() {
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
                self.notices.pop();
            }
        });
    }

    fn template_panel_ui(&mut self, ui: &mut egui::Ui) {
        ui.add_space(6.0);
        ui.heading("Joints");
        ui.label(RichText::new("Tap a joint to place it next.").weak());
        template::template_ui(ui, &mut self.model);
        ui.add_space(4.0);
        match self.model.next_joint() {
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
        ui.label(format!(
            "{} of {JOINT_COUNT} placed",
            self.model.placed_count()
        ));
        let selected = self.model.selected();
        let label = match selected {
            Some(j) => format!("Remove {}", j.label().to_lowercase()),
            None => "Remove joint".to_owned(),
        };
        if ui
            .add_enabled(
                selected.is_some(),
                egui::Button::new(label).min_size(vec2(ui.available_width(), 0.0)),
            )
            .clicked()
            && let Some(j) = selected
        {
            self.model.remove(j);
        }
        ui.add_space(8.0);
        ui.label(
            RichText::new(
                "Drag a placed joint to move it. Pinch, or scroll with Ctrl held, to zoom; \
                 two fingers or the wheel pan.",
            )
            .weak()
            .size(13.0),
        );
    }

    fn results_panel_ui(&mut self, ui: &mut egui::Ui) {
        ui.add_space(6.0);
        ui.horizontal(|ui| {
            ui.heading("Matches");
            let shown = self.search.result.hits.len();
            let text = if self.model.placed_count() < 2 {
                "place two joints to search".to_owned()
            } else if self.show_timings {
                format!(
                    "{shown} poses · {:.2} ms",
                    self.search.elapsed.as_secs_f64() * 1e3
                )
            } else {
                format!("{shown} poses")
            };
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                ui.label(RichText::new(text).weak());
            });
        });
        ui.horizontal(|ui| {
            let mut count = self.settings.search.result_count;
            ui.add(
                egui::Slider::new(
                    &mut count,
                    SearchSettings::MIN_RESULTS..=SearchSettings::MAX_RESULTS,
                )
                .logarithmic(true)
                .text("Results"),
            );
            self.settings.search.result_count = count;
            ui.add_enabled_ui(self.settings.search.rerank, |ui| {
                toggle_button(ui, &mut self.settings.search.mirrored, "Either side").on_hover_text(
                    "Also match the drawing with its left and right swapped, for figures whose \
                     sides are unsure (such as a figure seen from behind); needs Fit view",
                );
            });
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(
                    &mut self.settings.search.tolerance,
                    0.0..=SearchSettings::MAX_TOLERANCE,
                )
                .fixed_decimals(2)
                .text("Tie tolerance"),
            )
            .on_hover_text(
                "Ignore joint pairs closer than this fraction of the torso length along an axis \
                 (0 is the paper's method)",
            );
            toggle_button(ui, &mut self.settings.search.rerank, "Fit view").on_hover_text(
                "Re-rank the matches by fitting each one's camera to the sketch, and show them \
                 from the fitted angle (off: the paper's ranking at 24 fixed views)",
            );
        });
        egui::Panel::bottom("score-plot")
            .resizable(false)
            .frame(egui::Frame::NONE.inner_margin(egui::Margin::symmetric(0, 6)))
            .show(ui, |ui| self.score_plot_ui(ui));
        self.results_grid_ui(ui);
    }

    fn score_plot_ui(&mut self, ui: &mut egui::Ui) {
        use egui_plot::{Bar, BarChart, Plot};
        let result = &self.search.result;
        let max = result.max_score as usize;
        let lowest_shown = result.hits.last().map_or(u32::MAX, |h| h.score);
        ui.label(RichText::new("Score distribution").strong())
            .on_hover_text("How many (pose, view) features scored each number of agreeing bits");
        let bars: Vec<Bar> = result.histogram[..=max.min(result.histogram.len() - 1)]
            .iter()
            .enumerate()
            .map(|(score, &n)| {
                let shown = score as u32 >= lowest_shown;
                Bar::new(score as f64, f64::from(n))
                    .width(0.9)
                    .fill(if shown {
                        tokens::ACCENT
                    } else {
                        tokens::CENTRE_SIDE
                    })
                    .stroke(Stroke::NONE)
                    .name(format!("score {score}"))
            })
            .collect();
        Plot::new("score-distribution")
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

    fn results_grid_ui(&mut self, ui: &mut egui::Ui) {
        let hits = self.search.result.hits.clone();
        let fitted_cdeg: Vec<Option<[i32; 3]>> = self
            .search
            .fitted_views
            .iter()
            .map(|v| v.as_ref().map(ThumbKey::centidegrees))
            .collect();
        let max_score = self.search.result.max_score;
        if hits.is_empty() {
            ui.add_space(20.0);
            ui.vertical_centered(|ui| {
                ui.label(RichText::new("Matching poses appear here as you sketch.").weak());
            });
            return;
        }
        let ppp = ui.ctx().pixels_per_point();
        let side_px = (tokens::THUMBNAIL_SIDE_PX * ppp).round().max(16.0) as u32;
        let gap = tokens::GAP_PX;
        let cell = vec2(
            tokens::THUMBNAIL_SIDE_PX + 8.0,
            tokens::THUMBNAIL_SIDE_PX + 62.0,
        );
        // Leave room for the scroll bar.
        let width = ui.available_width() - 14.0;
        let columns = ((width + gap) / (cell.x + gap)).floor().max(1.0) as usize;
        let rows = hits.len().div_ceil(columns);
        let selected_pose = self.viewer.as_ref().map(|v| v.pose);
        let mut clicked: Option<Hit> = None;
        let db = Arc::clone(&self.db);
        let Some(thumbnails) = self.thumbnails.as_mut() else {
            return;
        };
        egui::ScrollArea::vertical()
            .auto_shrink([false, false])
            .show_rows(ui, cell.y, rows, |ui, row_range| {
                for row in row_range {
                    ui.horizontal(|ui| {
                        for col in 0..columns {
                            let rank = row * columns + col;
                            let Some(&hit) = hits.get(rank) else { break };
                            let key = ThumbKey {
                                pose: hit.pose,
                                view: hit.view,
                                fitted_cdeg: fitted_cdeg.get(rank).copied().flatten(),
                                side_px,
                            };
                            let texture = thumbnails.get(key).map(|t| t.id());
                            let failed = thumbnails.error(key).is_some();
                            let card = ResultCard {
                                db: &db,
                                hit,
                                rank,
                                max_score,
                                texture,
                                failed,
                                selected: selected_pose == Some(hit.pose),
                                size: cell,
                            };
                            if card.ui(ui).clicked() {
                                clicked = Some(hit);
                            }
                        }
                    });
                }
            });
        for (rank, hit) in hits.iter().enumerate() {
            thumbnails.prefetch(ThumbKey {
                pose: hit.pose,
                view: hit.view,
                fitted_cdeg: fitted_cdeg.get(rank).copied().flatten(),
                side_px,
            });
        }
        if let Some(hit) = clicked {
            self.select_hit(hit);
        }
    }

    fn central_ui(&mut self, ui: &mut egui::Ui) {
        let full = ui.available_rect_before_wrap();
        let (canvas_rect, viewer_rect) = if self.viewer.is_some() {
            let split = full.left() + full.width() * 0.5;
            (
                Rect::from_min_max(full.min, egui::pos2(split - 4.0, full.bottom())),
                Some(Rect::from_min_max(
                    egui::pos2(split + 4.0, full.top()),
                    full.max,
                )),
            )
        } else {
            (full, None)
        };
        let overlay = self.match_overlay();
        let outcome = ui
            .scope_builder(UiBuilder::new().max_rect(canvas_rect), |ui| {
                canvas_ui(
                    ui,
                    CanvasParams {
                        model: &mut self.model,
                        transform: &mut self.transform,
                        gesture: &mut self.gesture,
                        reference: self
                            .reference
                            .as_ref()
                            .map(|r| (r, self.settings.reference_opacity)),
                        overlay,
                    },
                )
            })
            .inner;
        self.canvas_rect = outcome.rect;
        self.canvas_zoom_ui(ui, outcome.rect);
        if let Some(rect) = viewer_rect {
            ui.scope_builder(UiBuilder::new().max_rect(rect), |ui| {
                self.viewer_panel_ui(ui)
            });
        }
    }

    /// Zoom buttons over the canvas's bottom-right corner, for pens without a wheel or pinch.
    fn canvas_zoom_ui(&mut self, ui: &mut egui::Ui, canvas: Rect) {
        let gap = tokens::GAP_PX;
        let buttons: [(&str, &str, f32); 3] = [
            ("−", "Zoom out", tokens::MIN_TARGET_PX),
            ("+", "Zoom in", tokens::MIN_TARGET_PX),
            ("1:1", "Reset zoom", tokens::MIN_TARGET_PX + 16.0),
        ];
        let total: f32 = buttons.iter().map(|b| b.2 + gap).sum();
        let mut x = canvas.right() - total;
        let y = canvas.bottom() - gap - tokens::MIN_TARGET_PX;
        for (text, name, width) in buttons {
            let rect = Rect::from_min_size(egui::pos2(x, y), vec2(width, tokens::MIN_TARGET_PX));
            x += width + gap;
            let button = egui::Button::new(RichText::new(text).size(18.0))
                .fill(Color32::from_rgba_unmultiplied(255, 255, 255, 230))
                .stroke(Stroke::new(1.0, tokens::PANEL));
            let response = ui
                .put(rect, button)
                .accessible_name(name)
                .on_hover_text(name);
            if response.clicked() {
                let centre = canvas.center();
                match name {
                    "Zoom out" => self.transform.zoom_about(canvas, centre, 1.0 / 1.25),
                    "Zoom in" => self.transform.zoom_about(canvas, centre, 1.25),
                    _ => self.transform = CanvasTransform::default(),
                }
            }
        }
    }

    /// The selected result's joints from its matched view, fitted onto the sketch.
    fn match_overlay(&self) -> Option<[glam::Vec2; JOINT_COUNT]> {
        if !self.settings.show_match_on_sketch || self.model.placed_count() < 2 {
            return None;
        }
        let viewer = self.viewer.as_ref()?;
        let camera = viewer.start.camera();
        let projected = viewer.joints.map(|j| camera.project(j));
        let (mapped, _) =
            kamae_core::align::overlay_on_sketch(&projected, &self.sketch_as_matched());
        Some(mapped)
    }

    fn viewer_panel_ui(&mut self, ui: &mut egui::Ui) {
        let Some(viewer) = self.viewer.as_ref() else {
            return;
        };
        let pose = viewer.pose;
        let source = self.db.pose(pose).map(|p| {
            let description = if p.trial.description.is_empty() {
                "(no description)".to_owned()
            } else {
                p.trial.description.clone()
            };
            format!(
                "{description} · subject {} trial {} · frame {}",
                p.trial.subject, p.trial.trial, p.frame
            )
        });
        let mut close = false;
        let mut export_png = false;
        let mut copy = false;
        let mut export_json = false;
        let mut reset = false;
        ui.horizontal(|ui| {
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| {
                close = ui.button("Close view").clicked();
                ui.with_layout(Layout::left_to_right(Align::Center), |ui| {
                    ui.add(
                        egui::Label::new(RichText::new(source.unwrap_or_default()).strong())
                            .truncate(),
                    );
                });
            });
        });
        egui::Panel::bottom("viewer-controls")
            .resizable(false)
            .show_separator_line(false)
            .frame(egui::Frame::NONE.inner_margin(egui::Margin::symmetric(0, 6)))
            .show(ui, |ui| {
                ui.horizontal_wrapped(|ui| {
                    reset = ui.button("Reset view").clicked();
                    toggle_button(ui, &mut self.settings.show_sketch_in_3d, "Sketch on 3D")
                        .on_hover_text("Draw the sketch over this pose");
                    toggle_button(
                        ui,
                        &mut self.settings.show_match_on_sketch,
                        "Match on sketch",
                    )
                    .on_hover_text("Lay this pose over the sketch");
                    let keep_open = egui::containers::menu::MenuConfig::new()
                        .close_behavior(egui::PopupCloseBehavior::CloseOnClickOutside);
                    egui::containers::menu::MenuButton::new("Export")
                        .config(keep_open)
                        .ui(ui, |ui| {
                            ui.set_min_width(220.0);
                            ui.label(RichText::new("Image size (long side)").weak());
                            ui.horizontal(|ui| {
                                for side in [512u32, 1024, 2048, 4096] {
                                    let chosen = self.settings.export_side_px == side;
                                    let button = egui::Button::selectable(chosen, side.to_string())
                                        .min_size(tokens::MIN_TARGET);
                                    if ui.add(button).clicked() {
                                        self.settings.export_side_px = side;
                                    }
                                }
                            });
                            if ui.button("Save PNG…").clicked() {
                                export_png = true;
                                ui.close();
                            }
                            if ui.button("Copy image").clicked() {
                                copy = true;
                                ui.close();
                            }
                            if ui.button("Save joints as JSON…").clicked() {
                                export_json = true;
                                ui.close();
                            }
                        });
                });
            });
        let sketch = self.sketch_as_matched();
        let show_sketch = self.settings.show_sketch_in_3d && self.model.placed_count() >= 2;
        if let Some(viewer) = self.viewer.as_mut() {
            self.viewer_size = ui.available_size();
            viewer_ui(ui, viewer, show_sketch.then_some(&sketch));
        }
        if reset && let Some(viewer) = self.viewer.as_mut() {
            viewer.reset();
        }
        if export_png {
            let name = export::export_file_name(&self.db, pose, "png");
            self.dialog = Some((
                DialogPurpose::SavePng,
                FileDialog::new(
                    "Save the 3D view as PNG",
                    DialogMode::Save,
                    &["png"],
                    self.settings.last_folder.as_deref(),
                )
                .with_file_name(name),
            ));
        }
        if export_json {
            let name = export::export_file_name(&self.db, pose, "json");
            self.dialog = Some((
                DialogPurpose::SaveJson,
                FileDialog::new(
                    "Save the pose's joints as JSON",
                    DialogMode::Save,
                    &["json"],
                    self.settings.last_folder.as_deref(),
                )
                .with_file_name(name),
            ));
        }
        if copy {
            let (w, h) = self.export_size();
            match self.viewer.as_ref().map(|v| v.render(w, h)) {
                Some(Ok(image)) => {
                    ui.ctx().copy_image(image);
                    self.notice(Notice::info(format!("Copied a {w}×{h} image of the pose.")));
                }
                Some(Err(e)) => self.notice(Notice::error(format!("Could not render: {e}"))),
                None => {}
            }
        }
        if close {
            self.viewer = None;
        }
    }

    /// The export size: the 3D view's aspect, with the long side as chosen.
    fn export_size(&self) -> (u32, u32) {
        let long = self.settings.export_side_px.max(16) as f32;
        let (w, h) = (self.viewer_size.x.max(1.0), self.viewer_size.y.max(1.0));
        let k = long / w.max(h);
        (
            (w * k).round().max(1.0) as u32,
            (h * k).round().max(1.0) as u32,
        )
    }

    fn dialog_ui(&mut self, ctx: &egui::Context) {
        let Some((purpose, dialog)) = self.dialog.as_mut() else {
            return;
        };
        let purpose = *purpose;
        let outcome = dialog.ui(ctx);
        let folder = dialog.dir.clone();
        match outcome {
            DialogOutcome::Open => return,
            DialogOutcome::Cancelled => {}
            DialogOutcome::Chosen(path) => {
                self.settings.last_folder = Some(folder);
                self.dialog_chosen(ctx, purpose, path);
            }
        }
        self.dialog = None;
    }

    fn dialog_chosen(&mut self, ctx: &egui::Context, purpose: DialogPurpose, path: PathBuf) {
        match purpose {
            DialogPurpose::OpenDatabase => self.open_database(path),
            DialogPurpose::OpenImage => {
                let side = ctx.input(|i| i.max_texture_side);
                self.settings.reference_image = Some(path.clone());
                self.open_reference_image(path, side);
            }
            DialogPurpose::SavePng => {
                let (w, h) = self.export_size();
                let png = match self.viewer.as_ref() {
                    Some(v) => v.render_png(w, h),
                    None => Err("no pose is selected".to_owned()),
                };
                match png.and_then(|bytes| export::write_file(&path, &bytes)) {
                    Ok(()) => {
                        self.notice(Notice::info(format!("Saved {} ({w}×{h}).", path.display())))
                    }
                    Err(e) => self.notice(Notice::error(format!("Could not save the PNG: {e}"))),
                }
            }
            DialogPurpose::SaveJson => {
                let json = self
                    .viewer
                    .as_ref()
                    .and_then(|v| export::pose_json(&self.db, v.pose))
                    .ok_or_else(|| "no pose is selected".to_owned())
                    .and_then(|v| serde_json::to_vec_pretty(&v).map_err(|e| e.to_string()));
                match json.and_then(|bytes| export::write_file(&path, &bytes)) {
                    Ok(()) => self.notice(Notice::info(format!("Saved {}.", path.display()))),
                    Err(e) => self.notice(Notice::error(format!("Could not save the joints: {e}"))),
                }
            }
        }
    }

    fn about_ui(&mut self, ctx: &egui::Context) {
        let db = Arc::clone(&self.db);
        let meta = db.meta();
        let modal = egui::Modal::new(egui::Id::unique("about")).show(ctx, |ui| {
            ui.set_width(560.0_f32.min(ctx.content_rect().width() - 40.0));
            ui.heading("About Kamae");
            ui.label(
                "Kamae is a pose finder for artists: sketch a stick figure with a pen, and it finds \
                 real human poses from motion capture that match it, each seen from the angle you \
                 drew. It compares which of the ten major joints is left of or above which, after \
                 \"A 3D pose retrieval system using joint-order relationships\" (Ihara, \
                 Kanamori, Sasaki, Tokunaga).",
            );
            ui.add_space(6.0);
            ui.label(RichText::new(CMU_ATTRIBUTION).strong());
            ui.add_space(6.0);
            ui.separator();
            ui.label(RichText::new("Database in use").strong());
            let table_height = (ctx.content_rect().height() - 420.0).clamp(120.0, 420.0);
            let mut rows: Vec<(String, String)> = vec![
                ("Title".into(), meta.title.clone()),
                ("Source".into(), self.db_source.clone()),
                ("Provenance".into(), meta.provenance.clone()),
                ("Licence".into(), meta.licence.clone()),
            ];
            if !meta.attribution.is_empty() && meta.attribution != CMU_ATTRIBUTION {
                rows.push(("Attribution".into(), meta.attribution.clone()));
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
                    .take(40)
                    .map(|n| (n.key.clone(), n.value.clone())),
            );
            // A fixed height: the modal then keeps one size, and its buttons stay put.
            egui::ScrollArea::vertical()
                .min_scrolled_height(table_height)
                .max_height(table_height)
                .auto_shrink([false, false])
                .show(ui, |ui| about_rows_ui(ui, &rows));
            ui.add_space(8.0);
            ui.with_layout(Layout::right_to_left(Align::Center), |ui| ui.button("Close").clicked())
                .inner
        });
        if modal.inner || modal.should_close() {
            self.show_about = false;
        }
    }
}

/// Key/value rows: each key small above its value.
fn about_rows_ui(ui: &mut egui::Ui, rows: &[(String, String)]) {
    ui.spacing_mut().item_spacing.y = 2.0;
    for (key, value) in rows {
        ui.label(RichText::new(key).weak().size(12.5));
        ui.add(egui::Label::new(value.as_str()).wrap());
        ui.add_space(6.0);
    }
}

/// The attribution the CMU motion-capture database asks for.
pub const CMU_ATTRIBUTION: &str = "The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217.";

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

/// One result in the grid: thumbnail, score and source; a tap opens its 3D view.
struct ResultCard<'a> {
    db: &'a Database,
    hit: Hit,
    rank: usize,
    max_score: u32,
    texture: Option<egui::TextureId>,
    failed: bool,
    selected: bool,
    size: Vec2,
}

impl ResultCard<'_> {
    fn ui(self, ui: &mut egui::Ui) -> egui::Response {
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
        let label = format!(
            "Result {}: score {} of {}, {description}, {source}",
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
            (Color32::WHITE, Stroke::new(3.0, tokens::ACCENT))
        } else if response.is_pointer_button_down_on() {
            (tokens::PANEL, Stroke::new(1.0, tokens::INK))
        } else {
            (Color32::WHITE, Stroke::new(1.0, tokens::PANEL))
        };
        painter.rect(
            rect.shrink(1.5),
            6.0,
            fill,
            stroke,
            egui::StrokeKind::Inside,
        );
        let side = tokens::THUMBNAIL_SIDE_PX;
        let image_rect = Rect::from_min_size(
            rect.min + vec2((rect.width() - side) * 0.5, 5.0),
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
                painter.rect_filled(image_rect, 4.0, tokens::PAPER);
                painter.text(
                    image_rect.center(),
                    egui::Align2::CENTER_CENTER,
                    if self.failed { "no image" } else { "…" },
                    egui::FontId::proportional(14.0),
                    tokens::CENTRE_SIDE,
                );
            }
        }
        let mut y = image_rect.bottom() + 4.0;
        let x = rect.left() + 8.0;
        let text_width = rect.width() - 16.0;
        let score = format!("{} / {}", self.hit.score, self.max_score);
        painter.text(
            egui::pos2(x, y),
            egui::Align2::LEFT_TOP,
            score,
            egui::FontId::proportional(14.0),
            tokens::INK,
        );
        painter.text(
            egui::pos2(rect.right() - 8.0, y),
            egui::Align2::RIGHT_TOP,
            format!("#{}", self.rank + 1),
            egui::FontId::proportional(12.0),
            tokens::CENTRE_SIDE,
        );
        y += 18.0;
        for (text, size) in [(description, 12.0), (source, 11.5)] {
            let mut job = egui::text::LayoutJob::simple_singleline(
                text,
                egui::FontId::proportional(size),
                tokens::INK.gamma_multiply(0.8),
            );
            job.wrap = egui::text::TextWrapping::truncate_at_width(text_width);
            let galley = painter.layout_job(job);
            painter.galley(egui::pos2(x, y), galley, tokens::INK);
            y += size + 5.0;
        }
        response
    }
}
