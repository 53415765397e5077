//! The template figure beside the canvas, as in the paper: the joint to place next is red,
//! placed joints are green; tapping a joint chooses it as the next one (to skip joints or to
//! place one again). Every joint is a target of at least [`tokens::MIN_TARGET_PX`].

use crate::canvas::{bone_colour, round_segment};
use crate::discs;
use crate::sketch::SketchModel;
use crate::tokens;
use egui::{Pos2, Rect, Sense, Stroke, Vec2, pos2, vec2};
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

/// How far above the neck the template's head is centred, in the units of [`TEMPLATE_SIZE`].
const HEAD_ABOVE_NECK: f32 = 40.0;

/// Radius of the template's head, in the units of [`TEMPLATE_SIZE`].
const HEAD_RADIUS: f32 = 20.0;

/// The accessible label of a joint's target on the template.
pub fn template_label(joint: Joint) -> String {
    format!("Template: {}", joint.label())
}

/// The template figure; a tap chooses the next joint. Returns whether the choice changed.
pub fn template_ui(ui: &mut egui::Ui, model: &mut SketchModel) -> bool {
    // Fit the width, leaving room below for the panel's other controls; never so small that
    // neighbouring targets overlap.
    let by_width = ui.available_width() / TEMPLATE_SIZE.x;
    let by_height = (ui.available_height() - tokens::TEMPLATE_CONTROLS_HEIGHT_PX) / TEMPLATE_SIZE.y;
    let scale = by_width
        .min(by_height)
        .clamp(tokens::TEMPLATE_MIN_SCALE, tokens::TEMPLATE_MAX_SCALE);
    let size = TEMPLATE_SIZE * scale;
    let (rect, _) = ui.allocate_exact_size(vec2(ui.available_width(), size.y), Sense::hover());
    let origin = pos2(rect.center().x - size.x * 0.5, rect.top());
    let place = |j: Joint| origin + template_position(j).to_vec2() * scale;
    // Drawn on the panel's colour, as the canvas is (no paper of its own to fill).
    let painter = ui.painter_at(rect.expand(tokens::TEMPLATE_OVERDRAW_PX));

    // Bones; the head is painted with the dots, below.
    let head_centre = place(Joint::Neck) - vec2(0.0, HEAD_ABOVE_NECK * scale);
    for &(a, b) in &STICK_BONES {
        round_segment(
            &painter,
            place(a),
            place(b),
            tokens::TEMPLATE_BONE_WIDTH_PX,
            bone_colour(a, b),
        );
    }

    let next = model.next_joint();
    let mut changed = false;
    let mut dots = Vec::with_capacity(Joint::ALL.len());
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
        if is_next {
            discs::ring(
                &painter,
                centre,
                tokens::TEMPLATE_NEXT_RING_RADIUS_PX,
                Stroke::new(
                    tokens::TEMPLATE_NEXT_RING_WIDTH_PX,
                    tokens::NEXT_JOINT.gamma_multiply(tokens::TEMPLATE_NEXT_RING_STRENGTH),
                ),
            );
        }
        let outline = if response.is_pointer_button_down_on() {
            tokens::INK
        } else {
            tokens::HALO
        };
        let rank_colour = if placed || is_next {
            tokens::TEXT_ON_FILL
        } else {
            tokens::INK
        };
        dots.push((centre, fill, outline, joint.input_rank(), rank_colour));
    }
    // The head and the dots after the ring and before the numbers: they share one texture,
    // so painted one after another they are one draw call (`discs`). No bone reaches the
    // head, so it may come after them.
    discs::ringed_dot(
        &painter,
        head_centre,
        HEAD_RADIUS * scale,
        tokens::TEMPLATE_HEAD_FILL,
        Stroke::new(tokens::TEMPLATE_HEAD_OUTLINE_PX, tokens::CENTRE_SIDE),
    );
    for &(centre, fill, outline, _, _) in &dots {
        discs::ringed_dot(
            &painter,
            centre,
            tokens::TEMPLATE_DOT_RADIUS_PX,
            fill,
            Stroke::new(tokens::TEMPLATE_DOT_OUTLINE_PX, outline),
        );
    }
    for (centre, _, _, rank, colour) in dots {
        painter.text(
            centre,
            egui::Align2::CENTER_CENTER,
            rank.to_string(),
            egui::FontId::proportional(tokens::TEMPLATE_RANK_TEXT_PX),
            colour,
        );
    }
    changed
}
