//! Design tokens: every size and colour the app uses, in one place.
//!
//! Sizes are logical pixels (egui points); egui scales them by the screen's pixels-per-point, so
//! the app looks the same, and sharp, on high-DPI screens. Colours follow the paper: the joint to
//! place next is red, placed joints are green. Limbs use the core renderer's palette (the
//! figure's left blue, its right orange) so that thumbnails, the 3D view and the sketch agree.
//!
//! The figures' own shapes, in their own units, stay with the code that draws them: the
//! template's layout (`template::template_position`) and the sketch's head proportions.

use egui::{Color32, Margin, Vec2};
use std::time::Duration;

// Shared sizes: targets, marks, spacing and text.

/// The smallest hit target for a pen or a finger, logical pixels (Apple's and Microsoft's
/// guidance; WCAG 2.5.5).
pub const MIN_TARGET_PX: f32 = 44.0;

/// Radius around a placed joint on the canvas within which a press grabs it, logical pixels.
pub const JOINT_HIT_RADIUS_PX: f32 = MIN_TARGET_PX / 2.0;

/// How far an arrow key moves the selected joint on the canvas, logical pixels.
pub const NUDGE_STEP_PX: f32 = 1.0;

/// How far Shift + an arrow key moves the selected joint on the canvas, logical pixels.
pub const NUDGE_BIG_STEP_PX: f32 = 10.0;

/// Radius of a joint dot drawn on the canvas, logical pixels.
pub const JOINT_DOT_RADIUS_PX: f32 = 8.0;

/// Radius of the halo behind the joint under the mouse or a hovering pen, logical pixels.
pub const JOINT_HOVER_RADIUS_PX: f32 = JOINT_DOT_RADIUS_PX + 7.0;

/// Radius of a joint target on the template figure, logical pixels (its diameter is at least
/// [`MIN_TARGET_PX`]).
pub const TEMPLATE_TARGET_RADIUS_PX: f32 = MIN_TARGET_PX / 2.0;

/// Width of the sketch's bones, logical pixels.
pub const BONE_WIDTH_PX: f32 = 5.0;

/// Side of a result thumbnail, logical pixels.
pub const THUMBNAIL_SIDE_PX: f32 = 116.0;

/// Space between interface items, logical pixels.
pub const GAP_PX: f32 = 8.0;

/// Default body text size, logical pixels.
pub const BODY_TEXT_PX: f32 = 15.0;

/// Width of the left panel that holds the template figure, logical pixels.
pub const TEMPLATE_PANEL_WIDTH_PX: f32 = 230.0;

/// Default width of the results panel, logical pixels.
pub const RESULTS_PANEL_WIDTH_PX: f32 = 430.0;

/// Height of the score-distribution plot, logical pixels.
pub const PLOT_HEIGHT_PX: f32 = 130.0;

/// The smallest size of any interactive widget.
pub const MIN_TARGET: Vec2 = Vec2::splat(MIN_TARGET_PX);

/// Width of hairline strokes (card and button outlines), logical pixels.
pub const HAIRLINE_PX: f32 = 1.0;

/// Width of a scroll bar, logical pixels: wide enough for a finger.
pub const SCROLL_BAR_WIDTH_PX: f32 = 14.0;

/// Small space between a control and the text under it, logical pixels.
pub const SMALL_SPACE_PX: f32 = 4.0;

/// Space above a panel's heading, and between paragraphs, logical pixels.
pub const PARAGRAPH_SPACE_PX: f32 = 6.0;

/// Size of hint text under the controls, logical pixels.
pub const HINT_TEXT_PX: f32 = 13.0;

// The window and egui's own widgets.

/// Size of the window when the app starts, logical pixels.
pub const WINDOW_INITIAL_SIZE: Vec2 = Vec2::new(1280.0, 800.0);

/// Smallest the window can be made, logical pixels: a portrait tablet's width; below
/// [`NARROW_LAYOUT_BELOW_PX`] the results share the central area with the canvas.
pub const WINDOW_MIN_SIZE: Vec2 = Vec2::new(800.0, 600.0);

/// Below this window width, logical pixels, the results and the 3D view move from beside the
/// canvas into a view of their own, chosen with the "Sketch | Results" switch, so that the
/// canvas keeps at least [`NARROW_CANVAS_MIN_SHARE`] of the width.
pub const NARROW_LAYOUT_BELOW_PX: f32 = 1100.0;

/// The share of the window's width the canvas keeps in the narrow layout.
pub const NARROW_CANVAS_MIN_SHARE: f32 = 0.6;

/// Height of the "Sketch | Results" switch of the narrow layout, logical pixels.
pub const VIEW_SWITCH_HEIGHT_PX: f32 = MIN_TARGET_PX;

/// Width of one segment of the "Sketch | Results" switch, logical pixels.
pub const VIEW_SWITCH_SEGMENT_WIDTH_PX: f32 = 120.0;

/// Inner margin of the strip holding the "Sketch | Results" switch: sides, then top and
/// bottom, logical pixels.
pub const VIEW_SWITCH_MARGIN: Margin = Margin::symmetric(10, 4);

/// In the narrow layout's results view, the share of the height the 3D view takes above the
/// results when the window is taller than wide (else the share of the width, beside them).
pub const NARROW_VIEWER_SHARE: f32 = 0.5;

/// Space kept between a placed joint and the canvas's edge when the canvas is re-fitted to
/// keep the whole sketch visible (room for the joint's label), logical pixels.
pub const SKETCH_FIT_MARGIN_PX: f32 = 64.0;

/// Padding inside a button: sides, then top and bottom, logical pixels.
pub const BUTTON_PADDING: Vec2 = Vec2::new(14.0, 6.0);

/// Length of a slider's rail, logical pixels.
pub const SLIDER_WIDTH_PX: f32 = 150.0;

/// Thickness of a slider's rail, logical pixels.
pub const SLIDER_RAIL_HEIGHT_PX: f32 = 6.0;

/// Side of a checkbox or radio button, logical pixels.
pub const CHECKBOX_SIDE_PX: f32 = 22.0;

/// Side of a checkbox's tick area or a radio button's dot, logical pixels.
pub const CHECKBOX_INNER_SIDE_PX: f32 = 12.0;

/// Tallest a combo box's list grows before it scrolls, logical pixels.
pub const COMBO_MAX_HEIGHT_PX: f32 = 300.0;

/// Size of headings, logical pixels.
pub const HEADING_TEXT_PX: f32 = 20.0;

/// Size of egui's small text, logical pixels.
pub const SMALL_TEXT_PX: f32 = 12.0;

/// Size of monospace text, logical pixels.
pub const MONOSPACE_TEXT_PX: f32 = 14.0;

// The panels and modals: toolbar, status bar, canvas zoom buttons, results, About.

/// Inner margin of the toolbar: sides, then top and bottom, logical pixels.
pub const TOOLBAR_MARGIN: Margin = Margin::symmetric(10, 6);

/// Space after the app's name in the toolbar, logical pixels.
pub const TOOLBAR_TITLE_SPACE_PX: f32 = 12.0;

/// Inner margin of the status bar: sides, then top and bottom, logical pixels.
pub const STATUS_BAR_MARGIN: Margin = Margin::symmetric(10, 2);

/// Inner margin of the central panel (the canvas and the 3D view), logical pixels.
pub const CENTRAL_PANEL_MARGIN_PX: i8 = 8;

/// Margin above and below a strip of controls under a panel (the score plot, the 3D view's
/// buttons), logical pixels.
pub const CONTROL_STRIP_MARGIN: Margin = Margin::symmetric(0, 6);

/// The share of the window's width the results panel takes, between
/// [`RESULTS_PANEL_WIDTH_PX`] and [`RESULTS_PANEL_MAX_WIDTH_PX`].
pub const RESULTS_PANEL_WIDTH_SHARE: f32 = 0.33;

/// Widest the results panel grows, logical pixels.
pub const RESULTS_PANEL_MAX_WIDTH_PX: f32 = 900.0;

/// The share of the central panel's width the canvas keeps while the 3D view is open.
pub const CANVAS_SHARE_WITH_VIEWER: f32 = 0.5;

/// Half the gap between the canvas and the 3D view beside it, logical pixels.
pub const SPLIT_HALF_GAP_PX: f32 = 4.0;

/// Size of the canvas zoom buttons' symbols, logical pixels.
pub const ZOOM_BUTTON_TEXT_PX: f32 = 18.0;

/// How much wider the "1:1" zoom button is than the others, logical pixels.
pub const ZOOM_RESET_EXTRA_WIDTH_PX: f32 = 16.0;

/// Buttons drawn over the canvas: white, opaque. (They were 90 % opaque, which over the paper
/// looked the same, and which kept them on egui's tessellation, 250 triangles each, where an
/// opaque outlined button is 30 of `rect_quads`.)
pub const OVERLAY_BUTTON_FILL: Color32 = Color32::WHITE;

/// Space above the results panel's message when there are no results, logical pixels.
pub const EMPTY_RESULTS_SPACE_PX: f32 = 20.0;

/// How long a search runs before the results header says [`SEARCHING_HINT`]: about a frame,
/// so that a quick search never makes it flicker.
pub const SEARCHING_HINT_DELAY: Duration = Duration::from_millis(16);

/// The results header's hint while a search takes longer than [`SEARCHING_HINT_DELAY`].
pub const SEARCHING_HINT: &str = "Searching…";

/// A result card's width beyond its thumbnail, logical pixels.
pub const CARD_EXTRA_WIDTH_PX: f32 = 8.0;

/// A result card's height beyond its thumbnail (score and three lines of text: description,
/// source, and how the pose follows the drawing), logical pixels.
pub const CARD_EXTRA_HEIGHT_PX: f32 = 78.0;

/// Smallest thumbnail texture rendered, physical pixels a side.
pub const MIN_THUMBNAIL_TEXTURE_PX: f32 = 16.0;

/// How far a result card's frame sits inside its cell, logical pixels.
pub const CARD_INSET_PX: f32 = 1.5;

/// Corner radius of a result card and of the 3D view, logical pixels.
pub const CARD_CORNER_RADIUS_PX: f32 = 6.0;

/// Outline of the selected result card, logical pixels.
pub const CARD_SELECTED_STROKE_PX: f32 = 3.0;

/// Space above a card's thumbnail, logical pixels.
pub const CARD_THUMBNAIL_TOP_PX: f32 = 5.0;

/// Corner radius of a thumbnail's placeholder, logical pixels.
pub const THUMBNAIL_CORNER_RADIUS_PX: f32 = 4.0;

/// Space between a card's text and its sides, logical pixels.
pub const CARD_TEXT_INSET_PX: f32 = 8.0;

/// Size of a card's score (and of a missing thumbnail's placeholder text), logical pixels.
pub const CARD_SCORE_TEXT_PX: f32 = 14.0;

/// Size of a card's rank, logical pixels.
pub const CARD_RANK_TEXT_PX: f32 = 12.0;

/// Height of a card's score line, logical pixels.
pub const CARD_SCORE_LINE_PX: f32 = 18.0;

/// Size of a card's description of the trial, logical pixels.
pub const CARD_DESCRIPTION_TEXT_PX: f32 = 12.0;

/// Size of a card's source (subject, trial and frame), logical pixels.
pub const CARD_SOURCE_TEXT_PX: f32 = 11.5;

/// Space under each of a card's lines of text, logical pixels.
pub const CARD_LINE_GAP_PX: f32 = 5.0;

/// Size of a card's note on how the pose follows the drawing ("bent 14°"), logical pixels.
pub const CARD_NOTE_TEXT_PX: f32 = 11.5;

/// Colour of a card's note on how the pose follows the drawing.
pub const CARD_NOTE_INK: Color32 = ACCENT;

/// How strong a card's secondary text is, as a factor on [`INK`].
pub const CARD_TEXT_STRENGTH: f32 = 0.8;

/// Width of a bar of the score plot, in score units (1 is touching bars).
pub const PLOT_BAR_WIDTH_SCORES: f64 = 0.9;

/// Narrowest the 3D view's export menu is, logical pixels.
pub const EXPORT_MENU_MIN_WIDTH_PX: f32 = 220.0;

/// The 3D view's size assumed before it is first drawn (for the export size), logical pixels.
pub const VIEWER_INITIAL_SIZE: Vec2 = Vec2::new(400.0, 600.0);

/// Widest the About box is, logical pixels.
pub const ABOUT_WIDTH_PX: f32 = 560.0;

/// Space kept between a modal window and the window's sides, logical pixels.
pub const MODAL_WINDOW_MARGIN_PX: f32 = 40.0;

/// Height of the About box besides its table (text, headings, buttons), logical pixels.
pub const ABOUT_TEXT_HEIGHT_PX: f32 = 420.0;

/// Shortest the About box's table is, logical pixels.
pub const ABOUT_TABLE_MIN_HEIGHT_PX: f32 = 120.0;

/// Tallest the About box's table is, logical pixels.
pub const ABOUT_TABLE_MAX_HEIGHT_PX: f32 = 420.0;

/// Space between a key and its value in the About box's table, logical pixels.
pub const ABOUT_KEY_SPACE_PX: f32 = 2.0;

/// Size of a key in the About box's table, logical pixels.
pub const ABOUT_KEY_TEXT_PX: f32 = 12.5;

// The sketch canvas: grid, bones, joints, labels and the hint chip.

/// Spacing of the canvas's grid lines, canvas units.
pub const GRID_STEP_UNITS: f32 = 40.0;

/// Closest the grid lines get on screen before the grid is hidden (zoomed far out), logical
/// pixels.
pub const GRID_MIN_STEP_PX: f32 = 12.0;

/// Width of the canvas's grid lines, logical pixels.
pub const GRID_STROKE_WIDTH_PX: f32 = HAIRLINE_PX;

/// Width of the canvas's outline (in [`PANEL`]), logical pixels.
pub const CANVAS_OUTLINE_WIDTH_PX: f32 = 1.0;

/// Smallest factor the canvas's zoom scales a line's width by (line widths follow the square
/// root of the zoom, so a zoomed-out sketch stays legible and a zoomed-in one stays light).
pub const ZOOMED_WIDTH_MIN_FACTOR: f32 = 0.5;

/// Largest factor the canvas's zoom scales a line's width by.
pub const ZOOMED_WIDTH_MAX_FACTOR: f32 = 2.0;

/// Width of the selected result's bones laid over the sketch, logical pixels (at zoom 1).
pub const MATCH_OVERLAY_WIDTH_PX: f32 = BONE_WIDTH_PX * 2.2;

/// How strong the selected result laid over the sketch is, as a factor on its bones' colours:
/// faint, so the sketch stays in front.
pub const MATCH_OVERLAY_STRENGTH: f32 = 0.35;

/// Width of the ring drawn for the sketch's head, logical pixels (at zoom 1).
pub const HEAD_RING_WIDTH_PX: f32 = BONE_WIDTH_PX * 0.8;

/// How much wider the light halo under each bone of the sketch is than the bone, logical
/// pixels: it keeps bones apart where they cross.
pub const BONE_HALO_EXTRA_WIDTH_PX: f32 = 3.0;

/// Space between a joint dot and the ring around the selected joint, logical pixels.
pub const SELECTED_RING_GAP_PX: f32 = 6.0;

/// Width of the ring around the selected joint, logical pixels.
pub const SELECTED_RING_WIDTH_PX: f32 = 2.5;

/// Width of a joint dot's outline on the canvas, logical pixels.
pub const JOINT_DOT_OUTLINE_PX: f32 = 2.0;

/// Space between a joint dot and its label chip, logical pixels.
pub const LABEL_CHIP_GAP_PX: f32 = 6.0;

/// Space between a joint's label and the sides of its chip, logical pixels.
pub const LABEL_CHIP_PADDING_PX: f32 = 2.0;

/// Corner radius of a joint's label chip, logical pixels.
pub const LABEL_CHIP_CORNER_RADIUS_PX: f32 = 3.0;

/// Size of text drawn over the canvas and the 3D view (the joints' labels, the view's angles),
/// logical pixels.
pub const CAPTION_TEXT_PX: f32 = 13.0;

/// Distance of the hint chip ("Tap to place: …") from the canvas's top-left corner, logical
/// pixels.
pub const HINT_CHIP_OFFSET: Vec2 = Vec2::new(12.0, 12.0);

/// Space between the hint chip's text and its sides: sides, then top and bottom, logical
/// pixels.
pub const HINT_CHIP_PADDING: Vec2 = Vec2::new(10.0, 6.0);

/// Corner radius of the hint chip, logical pixels.
pub const HINT_CHIP_CORNER_RADIUS_PX: f32 = 6.0;

/// Size of the hint chip's text, logical pixels.
pub const HINT_CHIP_TEXT_PX: f32 = 16.0;

// The template figure.

/// Height of the template panel's controls under the figure, kept free when the figure is
/// scaled, logical pixels.
pub const TEMPLATE_CONTROLS_HEIGHT_PX: f32 = 250.0;

/// Smallest scale of the template figure: smaller, neighbouring joint targets would overlap.
pub const TEMPLATE_MIN_SCALE: f32 = 0.9;

/// Largest scale of the template figure.
pub const TEMPLATE_MAX_SCALE: f32 = 1.3;

/// How far the template's drawing may reach past its box (the outlines of the joints at its
/// edges), logical pixels.
pub const TEMPLATE_OVERDRAW_PX: f32 = 2.0;

/// Width of the template's head outline, logical pixels.
pub const TEMPLATE_HEAD_OUTLINE_PX: f32 = 3.0;

/// Width of the template's bones, logical pixels.
pub const TEMPLATE_BONE_WIDTH_PX: f32 = 6.0;

/// Radius of a joint's dot on the template, logical pixels (inside its larger target).
pub const TEMPLATE_DOT_RADIUS_PX: f32 = TEMPLATE_TARGET_RADIUS_PX * 0.62;

/// Width of a joint dot's outline on the template, logical pixels.
pub const TEMPLATE_DOT_OUTLINE_PX: f32 = 2.5;

/// Radius of the ring around the template's next joint, logical pixels (just inside its
/// target).
pub const TEMPLATE_NEXT_RING_RADIUS_PX: f32 = TEMPLATE_TARGET_RADIUS_PX - 2.0;

/// Width of the ring around the template's next joint, logical pixels.
pub const TEMPLATE_NEXT_RING_WIDTH_PX: f32 = 3.0;

/// How strong the ring around the template's next joint is, as a factor on [`NEXT_JOINT`].
pub const TEMPLATE_NEXT_RING_STRENGTH: f32 = 0.6;

/// Size of the input rank written on each of the template's joints, logical pixels.
pub const TEMPLATE_RANK_TEXT_PX: f32 = 12.0;

// The 3D view.

/// The share of the 3D view's shorter side the figure's bounding sphere spans at zoom 1 (also
/// in exports).
pub const VIEWER_FIGURE_SHARE: f32 = 0.94;

/// Width of the 3D figure's outline, metres: it scales with the figure, between
/// [`VIEWER_OUTLINE_MIN_PX`] and [`VIEWER_OUTLINE_MAX_PX`].
pub const VIEWER_OUTLINE_M: f32 = 0.008;

/// Thinnest the 3D figure's outline is, logical pixels.
pub const VIEWER_OUTLINE_MIN_PX: f32 = HAIRLINE_PX;

/// Thickest the 3D figure's outline is, logical pixels.
pub const VIEWER_OUTLINE_MAX_PX: f32 = 4.0;

/// Smallest width of a limb, and radius of the head, in the 3D view, logical pixels: a figure
/// seen from far away stays visible.
pub const VIEWER_MIN_MARK_PX: f32 = 1.0;

/// Brightness of the 3D figure's farthest parts, as a factor on their colours: nearer parts
/// are brighter, up to 1 (this plus [`VIEWER_DEPTH_BRIGHTNESS_RANGE`]).
pub const VIEWER_FAR_BRIGHTNESS: f32 = 0.72;

/// How much brighter the 3D figure's nearest parts are than its farthest.
pub const VIEWER_DEPTH_BRIGHTNESS_RANGE: f32 = 0.28;

/// Width of the sketch's bones laid over the 3D view, logical pixels.
pub const SKETCH_OVERLAY_BONE_WIDTH_PX: f32 = 3.0;

/// Radius of the sketch's joints laid over the 3D view, logical pixels.
pub const SKETCH_OVERLAY_JOINT_RADIUS_PX: f32 = 5.0;

/// Width of the outline of the sketch's joints laid over the 3D view, logical pixels.
pub const SKETCH_OVERLAY_JOINT_OUTLINE_PX: f32 = 1.5;

/// The scrubber's Play/Pause button: one width for both words, so that the slider beside it
/// stays put when it turns from one into the other.
pub const SCRUB_BUTTON_SIZE: Vec2 = Vec2::new(84.0, MIN_TARGET_PX);

/// Distance of the 3D view's caption (its angles) from the view's bottom-left corner, logical
/// pixels.
pub const VIEWER_CAPTION_INSET_PX: f32 = 10.0;

/// How strong the 3D view's caption is, as a factor on [`INK`].
pub const VIEWER_CAPTION_STRENGTH: f32 = 0.7;

// The file dialog.

/// Widest the file dialog is, logical pixels.
pub const FILE_DIALOG_WIDTH_PX: f32 = 620.0;

/// Width kept beside the file dialog's path field for its "Go" button, logical pixels.
pub const FILE_DIALOG_GO_WIDTH_PX: f32 = 70.0;

/// The share of the window's height the file dialog's listing takes, between
/// [`FILE_LIST_MIN_HEIGHT_PX`] and [`FILE_LIST_MAX_HEIGHT_PX`].
pub const FILE_LIST_HEIGHT_SHARE: f32 = 0.5;

/// Shortest the file dialog's listing is, logical pixels.
pub const FILE_LIST_MIN_HEIGHT_PX: f32 = 140.0;

/// Tallest the file dialog's listing is, logical pixels.
pub const FILE_LIST_MAX_HEIGHT_PX: f32 = 440.0;

// Colours.

/// The joint the next tap places (the paper's red).
pub const NEXT_JOINT: Color32 = Color32::from_rgb(222, 45, 38);
/// A placed joint (the paper's green).
pub const PLACED_JOINT: Color32 = Color32::from_rgb(38, 160, 72);
/// A joint not placed yet.
pub const UNPLACED_JOINT: Color32 = Color32::from_rgb(196, 196, 200);
/// The figure's left side (the core renderer's blue).
pub const LEFT_SIDE: Color32 = Color32::from_rgb(66, 133, 220);
/// The figure's right side (the core renderer's orange).
pub const RIGHT_SIDE: Color32 = Color32::from_rgb(236, 128, 52);
/// The spine and head.
pub const CENTRE_SIDE: Color32 = Color32::from_rgb(120, 120, 130);
/// Dark outlines and text on paper.
pub const INK: Color32 = Color32::from_rgb(40, 40, 48);
/// The 3D view's background (the core renderer's background). The canvas and the template
/// have none of their own: they lie on [`PANEL_BACKGROUND`].
pub const PAPER: Color32 = Color32::from_rgb(246, 244, 240);
/// The frame around panels.
pub const PANEL: Color32 = Color32::from_rgb(232, 230, 226);
/// Accent for the selected result and active controls.
pub const ACCENT: Color32 = Color32::from_rgb(44, 110, 200);
/// The halo behind the joint a press would grab (the accent, translucent).
pub const JOINT_HOVER: Color32 = Color32::from_rgba_unmultiplied_const(44, 110, 200, 80);
/// Warnings and errors.
pub const WARNING: Color32 = Color32::from_rgb(176, 60, 20);

/// The background behind the side panels.
pub const PANEL_BACKGROUND: Color32 = Color32::from_rgb(240, 238, 234);
/// The background of windows and modals.
pub const WINDOW_BACKGROUND: Color32 = Color32::from_rgb(250, 249, 246);
/// The background of text fields and plots.
pub const FIELD_BACKGROUND: Color32 = Color32::from_rgb(255, 255, 255);
/// Text on a coloured fill: the selection, the canvas's hint chip, the template's ranks.
pub const TEXT_ON_FILL: Color32 = Color32::WHITE;
/// A result card (the pressed card takes [`PANEL`]).
pub const CARD_FILL: Color32 = Color32::WHITE;
/// The light outline that sets a mark apart from what is under it: the halo under the sketch's
/// bones and the outlines of joint dots.
pub const HALO: Color32 = Color32::WHITE;
/// The inside of the template's head.
pub const TEMPLATE_HEAD_FILL: Color32 = Color32::WHITE;
/// The canvas's grid lines: barely there.
pub const GRID_LINE: Color32 = Color32::from_rgba_unmultiplied_const(0, 0, 0, 14);
/// A joint's label chip on the canvas: light, so the sketch shows through a little.
pub const LABEL_CHIP_FILL: Color32 = Color32::from_rgba_unmultiplied_const(255, 255, 255, 190);
/// The sketch laid over the 3D view: dark, slightly see-through.
pub const SKETCH_OVERLAY_INK: Color32 = Color32::from_rgba_unmultiplied_const(30, 30, 36, 200);

/// Colour of a limb on the given side of the figure.
pub fn side_colour(side: kamae_core::joints::Side) -> Color32 {
    match side {
        kamae_core::joints::Side::Left => LEFT_SIDE,
        kamae_core::joints::Side::Right => RIGHT_SIDE,
        kamae_core::joints::Side::Centre => CENTRE_SIDE,
    }
}

/// Applies the app's look to an egui context: a light, paper-like theme (also when the system
/// prefers dark) with every interactive widget at least [`MIN_TARGET_PX`] tall.
pub fn apply_style(ctx: &egui::Context) {
    ctx.set_theme(egui::Theme::Light);
    // Paper-like in both themes: the app draws on light paper whatever the system prefers.
    ctx.all_styles_mut(|style| {
        style.visuals = egui::Visuals::light();
        let spacing = &mut style.spacing;
        spacing.interact_size = MIN_TARGET;
        spacing.button_padding = BUTTON_PADDING;
        spacing.item_spacing = Vec2::new(GAP_PX, GAP_PX);
        spacing.slider_width = SLIDER_WIDTH_PX;
        spacing.slider_rail_height = SLIDER_RAIL_HEIGHT_PX;
        spacing.icon_width = CHECKBOX_SIDE_PX;
        spacing.icon_width_inner = CHECKBOX_INNER_SIDE_PX;
        spacing.combo_height = COMBO_MAX_HEIGHT_PX;
        // Scroll bars wide enough for a finger, always shown: nothing depends on hover.
        spacing.scroll = egui::style::ScrollStyle::solid();
        spacing.scroll.bar_width = SCROLL_BAR_WIDTH_PX;
        for (text_style, font) in style.text_styles.iter_mut() {
            font.size = match text_style {
                egui::TextStyle::Heading => HEADING_TEXT_PX,
                egui::TextStyle::Small => SMALL_TEXT_PX,
                egui::TextStyle::Monospace => MONOSPACE_TEXT_PX,
                _ => BODY_TEXT_PX,
            };
        }
        style.visuals.selection.bg_fill = ACCENT;
        style.visuals.selection.stroke = egui::Stroke::new(HAIRLINE_PX, TEXT_ON_FILL);
        style.visuals.panel_fill = PANEL_BACKGROUND;
        style.visuals.window_fill = WINDOW_BACKGROUND;
        style.visuals.extreme_bg_color = FIELD_BACKGROUND;
    });
}
