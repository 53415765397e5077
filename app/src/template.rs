//! The template figure beside the canvas, as in the paper: the joint to place next is red,
//! placed joints are green; tapping a joint chooses it as the next one (to skip joints or to
//! place one again). Every joint is a target of at least [`tokens::MIN_TARGET_PX`].

use crate::canvas::{bone_colour, round_segment};
use crate::sketch::SketchModel;
use crate::tokens;
use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2, pos2, vec2};
use kamae_core::Joint;
use kamae_core::joints::STICK_BONES;

/// Where each joint sits on the template, in a 200 × 420 box. The figure faces the viewer, so
/// its right side is on the left of the screen.
pub fn template_position(joint: Joint) -> Pos2 {
    match joint {
        Joint::Neck => pos2(100.0, 78.0),
        Joint::Pelvis => pos2(100.0, 214.0),
        Joint::RightElbow => pos2(42.0, 140.0),
        Joint::RightWrist => pos2(26.0, 212.0),
        Joint::LeftElbow => pos2(158.0, 140.0),
        Joint::LeftWrist => pos2(174.0, 212.0),
        Joint::RightKnee => pos2(66.0, 304.0),
        Joint::RightAnkle => pos2(56.0, 392.0),
        Joint::LeftKnee => pos2(134.0, 304.0),
        Joint::LeftAnkle => pos2(144.0, 392.0),
    }
}

/// Size of the box [`template_position`] is laid out in.
pub const TEMPLATE_SIZE: Vec2 = vec2(200.0, 420.0);

/// The accessible label of a joint's target on the template.
pub fn template_label(joint: Joint) -> String {
    format!("Template: {}", joint.label())
}

/// The template figure; a tap chooses the next joint. Returns whether the choice changed.
pub fn template_ui(ui: &mut egui::Ui, model: &mut SketchModel) -> bool {
    // Fit the width, leaving room below for the panel's other controls; never so small that
    // neighbouring targets overlap.
    let by_width = ui.available_width() / TEMPLATE_SIZE.x;
    let by_height = (ui.available_height() - 250.0) / TEMPLATE_SIZE.y;
    let scale = by_width.min(by_height).clamp(0.9, 1.3);
    let size = TEMPLATE_SIZE * scale;
    let (rect, _) = ui.allocate_exact_size(vec2(ui.available_width(), size.y), Sense::hover());
    let origin = pos2(rect.center().x - size.x * 0.5, rect.top());
    let place = |j: Joint| origin + template_position(j).to_vec2() * scale;
    let painter = ui.painter_at(rect.expand(2.0));
    painter.rect_filled(rect, 8.0, tokens::PAPER);

    // Head and bones.
    let neck = place(Joint::Neck);
    painter.circle(
        neck - vec2(0.0, 40.0 * scale),
        20.0 * scale,
        Color32::WHITE,
        Stroke::new(3.0, tokens::CENTRE_SIDE),
    );
    for &(a, b) in &STICK_BONES {
        round_segment(&painter, place(a), place(b), 6.0, bone_colour(a, b));
    }

    let next = model.next_joint();
    let mut changed = false;
    for joint in Joint::ALL {
        let centre = place(joint);
        let target = Rect::from_center_size(centre, tokens::MIN_TARGET);
        let id = ui.scope_id().with(("template", joint));
        let response = ui.interact(target, id, Sense::click());
        let placed = model.position(joint).is_some();
        let is_next = next == Some(joint);
        response.widget_info(|| {
            egui::WidgetInfo::selected(egui::Role::Button, true, is_next, template_label(joint))
        });
        if response.clicked() {
            model.choose_next(joint);
            changed = true;
        }
        let fill = if is_next {
            tokens::NEXT_JOINT
        } else if placed {
            tokens::PLACED_JOINT
        } else {
            tokens::UNPLACED_JOINT
        };
        let radius = tokens::TEMPLATE_TARGET_RADIUS_PX * 0.62;
        if is_next {
            painter.circle_stroke(
                centre,
                tokens::TEMPLATE_TARGET_RADIUS_PX - 2.0,
                Stroke::new(3.0, tokens::NEXT_JOINT.gamma_multiply(0.6)),
            );
        }
        let outline = if response.is_pointer_button_down_on() {
            tokens::INK
        } else {
            Color32::WHITE
        };
        painter.circle(centre, radius, fill, Stroke::new(2.5, outline));
        let rank = joint.input_rank().to_string();
        painter.text(
            centre,
            egui::Align2::CENTER_CENTER,
            rank,
            egui::FontId::proportional(12.0),
            if placed || is_next {
                Color32::WHITE
            } else {
                tokens::INK
            },
        );
    }
    changed
}
