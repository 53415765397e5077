//! # kamae (the app)
//!
//! The pen-first desktop app of Kamae: sketch the joints of a stick figure on a canvas and see
//! the best matching 3D poses from motion capture, each drawn from the view that matches the
//! sketch. Built on [`kamae_core`] with egui/eframe.
//!
//! ## Brief overview
//! * [`app`]: [`KamaeApp`], the state of the whole app in a few parts, and the frame: it draws
//!   the panels and applies the actions they return.
//! * [`panels`]: each panel and modal in a file: toolbar, template, canvas, results, 3D view,
//!   scrubber, status bar, About box, file dialogs.
//! * [`library`]: the database in use and a load replacing it.
//! * [`search`]: the search worker, which answer is shown, and the revisions they carry.
//! * [`notices`]: messages to the artist, shown in the status bar.
//! * [`background`]: work on a thread of its own, polled once a frame (database and image loads).
//! * [`sketch`]: the sketch editing model (placed joints, next joint, undo/redo), UI-free.
//! * [`canvas`]: the sketch canvas (tap, drag, pinch, wheel) and its zoom/pan transform.
//! * [`template`]: the template figure that shows and chooses the next joint.
//! * [`discs`]: filled discs as textured quads (the joints' dots), two triangles each, and
//!   rings of few points.
//! * [`rect_quads`]: the frame's rectangles redrawn as a few quads from egui's own discs.
//! * [`thumbs`]: result thumbnails rendered on a worker thread and cached.
//! * [`viewer`]: the 3D view of a selected result, and its exports.
//! * [`export`]: pose JSON, BVH of the pose as shown, and atomic file writes.
//! * [`file_dialog`]: a pure-egui file dialog (no portal needed).
//! * [`reference`](mod@reference): reference images decoded with limits and downscaled.
//! * [`persist`]: the sketch and settings kept between runs.
//! * [`priority`]: the workers' lanes: a drag's work in the idle scheduling class.
//! * [`status`]: background file writes and the status file for end-to-end tests.
//! * [`frame_log`]: a line per frame for measuring (`KAMAE_FRAME_LOG`), off by default.
//! * [`tokens`]: design tokens: sizes and colours.
//!
//! Every interactive element is at least [`tokens::MIN_TARGET_PX`] logical pixels, nothing
//! depends on hover, and a drag on the canvas never scrolls: it works with a pen, a finger and a
//! mouse.

pub mod app;
pub mod background;
pub mod canvas;
pub mod discs;
pub mod export;
pub mod file_dialog;
pub mod frame_log;
pub mod library;
pub mod notices;
pub mod panels;
pub mod persist;
pub mod priority;
pub mod rect_quads;
pub mod reference;
pub mod search;
pub mod sketch;
pub mod status;
pub mod template;
pub mod thumbs;
pub mod tokens;
pub mod viewer;

pub use app::{AppConfig, KamaeApp, PanelBackground};
pub use notices::Notice;

/// The database compiled into the binary.
pub static DEFAULT_DATABASE: &[u8] = include_bytes!("../../assets/default.kamae");

/// Decodes the built-in database.
pub fn default_database() -> Result<kamae_core::Database, kamae_core::db::DbError> {
    kamae_core::Database::from_bytes(DEFAULT_DATABASE)
}

/// Asks the painter to sample egui's font atlas with nearest filtering instead of linear.
///
/// Every fragment egui paints samples that atlas: text its glyphs, and flat shapes its white
/// texel. Glyphs are rasterised at the screen's own pixel size and placed on whole pixels, so
/// at one texel a pixel nearest and linear sampling give the same colours; only the atlas's
/// small anti-aliased discs (rounded corners, small circles) lose a little smoothing. On Mesa's
/// software rasteriser a frame then takes some 30 % less painting (BENCHMARKS.md, "The app's
/// frames, 2026-12-24, twelfth session"); on a GPU either costs next to nothing.
///
/// egui uploads the atlas with linear filtering and offers no setting, and egui's painters
/// (glow's and wgpu's) take a texture's filter from each upload, partial ones too. So this
/// re-uploads the atlas's first texel, which epaint keeps white for its `WHITE_UV`, with
/// nearest filtering. Call it once a frame: egui uploads new glyphs at the end of the frame,
/// after this, so a frame that adds glyphs is painted linear and the next one nearest.
pub fn sample_font_atlas_nearest(ctx: &egui::Context) {
    let font_atlas = egui::TextureId::default();
    let textures = ctx.tex_manager();
    let mut textures = textures.write();
    // Until egui's first pass has uploaded the atlas it is empty, and a texel would lie
    // outside it.
    let uploaded = textures
        .meta(font_atlas)
        .is_some_and(|meta| meta.size[0] > 0 && meta.size[1] > 0);
    if !uploaded {
        return;
    }
    let white_texel = egui::ColorImage::filled([1, 1], egui::Color32::WHITE);
    textures.set(
        font_atlas,
        egui::epaint::ImageDelta::partial([0, 0], white_texel, egui::TextureOptions::NEAREST),
    );
}

impl eframe::App for KamaeApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let prev_cpu_ms = frame.info().cpu_usage.map(|s| s * 1000.0);
        self.set_frame_cpu_ms(prev_cpu_ms);
        sample_font_atlas_nearest(ui.ctx());
        self.logged_app_ui(ui, prev_cpu_ms);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.save_state_now();
    }

    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        // The panels tile the window, so this shows only where they paint no fill
        // (`PanelBackground::Cleared`), and there it is their colour.
        tokens::PANEL_BACKGROUND.to_normalized_gamma_f32()
    }
}

#[cfg(test)]
mod tests {
    use super::sample_font_atlas_nearest;

    /// The uploads of egui's font atlas in one frame's output, in the painter's order. They are
    /// then marked as handled, which egui checks in debug builds when the output is dropped.
    fn font_atlas_uploads(output: &mut egui::FullOutput) -> Vec<egui::epaint::ImageDelta> {
        let uploads = output
            .textures_delta
            .set
            .get(&egui::TextureId::default())
            .map(|deltas| deltas.to_vec())
            .unwrap_or_default();
        output.textures_delta.clear();
        uploads
    }

    #[test]
    fn the_font_atlas_is_sampled_nearest_from_the_frame_after_its_upload() {
        let ctx = egui::Context::default();
        let frame = || {
            ctx.run_ui(egui::RawInput::default(), |ui| {
                sample_font_atlas_nearest(ui.ctx());
                ui.label("Tap a joint to place it next.");
            })
        };

        let uploads = font_atlas_uploads(&mut frame());
        assert_eq!(
            uploads.len(),
            1,
            "the first frame uploads the atlas once, whole"
        );
        let atlas = &uploads[0];
        assert_eq!(atlas.pos, None);
        assert_eq!(atlas.options, egui::TextureOptions::LINEAR);
        // The texel re-uploaded below is the white one that flat shapes sample.
        let egui::ImageData::Color(image) = &atlas.image;
        assert_eq!(image.pixels.first(), Some(&egui::Color32::WHITE));

        let uploads = font_atlas_uploads(&mut frame());
        let last = uploads
            .last()
            .expect("the second frame re-uploads the white texel");
        assert_eq!(last.pos, Some([0, 0]));
        assert_eq!(last.image.size(), [1, 1]);
        assert_eq!(last.options, egui::TextureOptions::NEAREST);
    }
}
