//! Design tokens: every size and colour the app uses, in one place.
//!
//! Sizes are logical pixels (egui points); egui scales them by the screen's pixels-per-point, so
//! the app looks the same, and sharp, on high-DPI screens. Colours follow the paper: the joint to
//! place next is red, placed joints are green. Limbs use the core renderer's palette (the
//! figure's left blue, its right orange) so that thumbnails, the 3D view and the sketch agree.

use egui::{Color32, Vec2};

/// The smallest hit target for a pen or a finger, logical pixels (Apple's and Microsoft's
/// guidance; WCAG 2.5.5).
pub const MIN_TARGET_PX: f32 = 44.0;

/// Radius around a placed joint on the canvas within which a press grabs it, logical pixels.
pub const JOINT_HIT_RADIUS_PX: f32 = MIN_TARGET_PX / 2.0;

/// Radius of a joint dot drawn on the canvas, logical pixels.
pub const JOINT_DOT_RADIUS_PX: f32 = 8.0;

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
        spacing.scroll.bar_width = 14.0;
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
