//! Design tokens: every size and colour the app uses, in one place.
//!
//! Sizes are logical pixels (egui points); egui scales them by the screen's pixels-per-point, so
//! the app looks the same, and sharp, on high-DPI screens. Colours follow the paper: the joint to
//! place next is red, placed joints are green. Limbs use the core renderer's palette (the
//! figure's left blue, its right orange) so that thumbnails, the 3D view and the sketch agree.

use egui::{Color32, Margin, Vec2};

/// The smallest hit target for a pen or a finger, logical pixels (Apple's and Microsoft's
/// guidance; WCAG 2.5.5).
pub const MIN_TARGET_PX: f32 = 44.0;

/// Radius around a placed joint on the canvas within which a press grabs it, logical pixels.
pub const JOINT_HIT_RADIUS_PX: f32 = MIN_TARGET_PX / 2.0;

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

/// Buttons drawn over the canvas: white, nearly opaque, so the sketch shows through a little.
pub const OVERLAY_BUTTON_FILL: Color32 = Color32::from_rgba_unmultiplied_const(255, 255, 255, 230);

/// Space above the results panel's message when there are no results, logical pixels.
pub const EMPTY_RESULTS_SPACE_PX: f32 = 20.0;

/// A result card's width beyond its thumbnail, logical pixels.
pub const CARD_EXTRA_WIDTH_PX: f32 = 8.0;

/// A result card's height beyond its thumbnail (score and two lines of text), logical pixels.
pub const CARD_EXTRA_HEIGHT_PX: f32 = 62.0;

/// Smallest thumbnail texture rendered, physical pixels a side.
pub const MIN_THUMBNAIL_TEXTURE_PX: f32 = 16.0;

/// How far a result card's frame sits inside its cell, logical pixels.
pub const CARD_INSET_PX: f32 = 1.5;

/// Corner radius of a result card and of the canvas and 3D view, logical pixels.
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
/// The canvas and the 3D view's background (the core renderer's background).
pub const PAPER: Color32 = Color32::from_rgb(246, 244, 240);
/// The frame around panels.
pub const PANEL: Color32 = Color32::from_rgb(232, 230, 226);
/// Accent for the selected result and active controls.
pub const ACCENT: Color32 = Color32::from_rgb(44, 110, 200);
/// The halo behind the joint a press would grab (the accent, translucent).
pub const JOINT_HOVER: Color32 = Color32::from_rgba_unmultiplied_const(44, 110, 200, 80);
/// Warnings and errors.
pub const WARNING: Color32 = Color32::from_rgb(176, 60, 20);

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
        spacing.interact_size = Vec2::new(MIN_TARGET_PX, MIN_TARGET_PX);
        spacing.button_padding = Vec2::new(14.0, 6.0);
        spacing.item_spacing = Vec2::new(GAP_PX, GAP_PX);
        spacing.slider_width = 150.0;
        spacing.slider_rail_height = 6.0;
        spacing.icon_width = 22.0;
        spacing.icon_width_inner = 12.0;
        spacing.combo_height = 300.0;
        // Scroll bars wide enough for a finger, always shown: nothing depends on hover.
        spacing.scroll = egui::style::ScrollStyle::solid();
        spacing.scroll.bar_width = SCROLL_BAR_WIDTH_PX;
        for (text_style, font) in style.text_styles.iter_mut() {
            font.size = match text_style {
                egui::TextStyle::Heading => 20.0,
                egui::TextStyle::Small => 12.0,
                egui::TextStyle::Monospace => 14.0,
                _ => BODY_TEXT_PX,
            };
        }
        style.visuals.selection.bg_fill = ACCENT;
        style.visuals.selection.stroke = egui::Stroke::new(1.0, Color32::WHITE);
        style.visuals.panel_fill = Color32::from_rgb(240, 238, 234);
        style.visuals.window_fill = Color32::from_rgb(250, 249, 246);
        style.visuals.extreme_bg_color = Color32::from_rgb(255, 255, 255);
    });
}
