//! Rectangles as a few textured quads: a pass over the frame's shapes that redraws egui's
//! rectangles (the cards, buttons, panels and the canvas's paper) from the anti-aliased discs
//! in egui's own font texture.
//!
//! egui tessellates a rounded rectangle into a polygon of nine points a corner, with a feathered
//! edge: some 86 triangles filled, 250 filled and outlined, and 10 for a square one. On a
//! software rasteriser (Mesa's llvmpipe, where a GPU is missing) every triangle costs the UI
//! thread its setup and binning, and after the ten taps of a sketch the rounded rectangles were
//! 5,480 of a frame's 9,431 triangles (BENCHMARKS.md, "Shipped: rectangles as quads"); after
//! this pass the frame has 4,963.
//!
//! Here a rectangle becomes its pixel-aligned bands: a flat quad for each straight part and, at
//! each rounded corner, a quarter of the pre-rasterised disc that egui itself paints for a small
//! filled circle of that radius. A rounded rectangle is 7 quads, an outlined one 15 (the outline's
//! edges and corners in the stroke's colour, then the inside in the fill's, over the corners
//! only), a square one 1. The quads use the
//! font texture, as egui's own shapes do, so the frame's draw calls stay the same.
//!
//! Only what this draws as egui would is redrawn: rectangles with their corners and edges on
//! pixel bounds (egui's `round_rects_to_pixels`), unrotated, untextured and unblurred, with corners
//! of at most [`MAX_CORNER_RADIUS_PX`], and with an outline only over an opaque fill (so painting
//! the fill over the outline's shape leaves the outline's ring). Everything else is left to egui.
//! The rules follow `epaint`'s `Tessellator::tessellate_rect` of egui 0.37: the rounding to
//! pixels by the stroke's kind, the outer rectangle and its corners grown by the stroke, the
//! 0.4-point tweak of a rounded corner, and the radii clamped to half the shorter side.

use egui::emath::GuiRounding as _;
use egui::epaint::{CornerRadiusF32, Mesh, RectShape, StrokeKind};
use egui::{Color32, Context, LayerId, Pos2, Rect, Shape, TextureId, pos2, vec2};
use std::sync::Arc;

/// Corners of a larger radius, in physical pixels, are left to egui. egui's largest
/// pre-rasterised disc has a radius of 8 texels, and up to this size it is stretched at most
/// 1.25 times: its edge stays within a pixel and a quarter.
pub const MAX_CORNER_RADIUS_PX: f32 = 10.0;

/// The largest circle, in physical pixels, that egui paints from its largest disc: it picks the
/// smallest disc at least `2^(1/4)` times the circle's radius, and its largest is 8 texels.
const LARGEST_EGUI_DISC_CIRCLE_PX: f32 = 6.7;

/// egui's growth of a rounded corner, `extra_cr_tweak` in `tessellate_rect`.
const CORNER_TWEAK: f32 = 0.4;

/// Radii are looked up to this fraction of a physical pixel.
const RADIUS_STEPS_PER_PX: f32 = 8.0;

/// How the frame's rectangles are painted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RectPainting {
    /// egui tessellates every rectangle itself.
    Tessellated,
    /// The rectangles this module can draw as egui would become a few textured quads
    /// ([`replace_rects`]).
    #[default]
    Quads,
}

/// A quarter of a disc of egui's font texture: where the disc lies, and the half side of its quad
/// per unit of the radius drawn with it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct DiscQuad {
    uv: Rect,
    half_side_per_radius: f32,
}

/// A rounded rectangle: its outline's rectangle and its corners' radii, in points.
#[derive(Clone, Copy, Debug, PartialEq)]
struct RoundedRect {
    rect: Rect,
    radii: CornerRadiusF32,
}

/// What a rectangle becomes: an outline (its outer shape and width) and the shape inside it,
/// painted in that order.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plan {
    outline: Option<(RoundedRect, f32, Color32)>,
    fill: (RoundedRect, Color32),
}

/// Redraws the frame's rectangles as quads where it can (see the module's docs). Call once a
/// frame, after the UI has painted everything.
pub fn replace_rects(ctx: &Context) {
    let options = ctx.tessellation_options(|o| *o);
    if !options.feathering || !options.prerasterized_discs {
        return;
    }
    let pixels_per_point = ctx.pixels_per_point();
    let mut layers: Vec<LayerId> = ctx.memory(|m| m.layer_ids().collect());
    if !layers.contains(&LayerId::background()) {
        layers.push(LayerId::background());
    }
    // A layer moved or scaled to the screen would put the quads' pixel bounds elsewhere.
    layers.retain(|&layer| {
        ctx.layer_transform_to_global(layer)
            .is_none_or(|t| t == egui::emath::TSTransform::IDENTITY)
    });

    // The rectangles to redraw, and what each becomes.
    let mut plans: Vec<(LayerId, usize, Plan)> = Vec::new();
    ctx.graphics(|graphics| {
        for &layer in &layers {
            let Some(list) = graphics.get(layer) else {
                continue;
            };
            for (index, clipped) in list.all_entries().enumerate() {
                let Shape::Rect(rect_shape) = &clipped.shape else {
                    continue;
                };
                let round = rect_shape
                    .round_to_pixels
                    .unwrap_or(options.round_rects_to_pixels);
                if let Some(plan) = plan(rect_shape, pixels_per_point, round) {
                    plans.push((layer, index, plan));
                }
            }
        }
    });
    if plans.is_empty() {
        return;
    }

    // egui's disc for every corner's radius.
    let mut discs: Vec<(u32, Option<DiscQuad>)> = Vec::new();
    for (_, _, plan) in &plans {
        for shape in plan.shapes() {
            for radius in corner_radii(shape.radii) {
                let key = radius_key(radius * pixels_per_point);
                if radius > 0.0 && !discs.iter().any(|(k, _)| *k == key) {
                    discs.push((key, egui_disc(ctx, key, pixels_per_point)));
                }
            }
        }
    }
    let disc_for = |radius: f32| {
        let key = radius_key(radius * pixels_per_point);
        discs.iter().find(|(k, _)| *k == key).and_then(|(_, d)| *d)
    };

    let meshes: Vec<(LayerId, usize, Mesh)> = plans
        .into_iter()
        .filter_map(|(layer, index, plan)| Some((layer, index, plan_mesh(&plan, &disc_for)?)))
        .collect();
    ctx.graphics_mut(|graphics| {
        for (layer, index, mesh) in meshes {
            let Some(list) = graphics.get_mut(layer) else {
                continue;
            };
            list.mutate_shape(egui::layers::ShapeIdx(index), |clipped| {
                clipped.shape = Shape::Mesh(Arc::new(mesh));
            });
        }
    });
}

impl Plan {
    /// The outline's shape and the fill's, whose corners need discs.
    fn shapes(&self) -> impl Iterator<Item = RoundedRect> {
        self.outline
            .map(|(shape, _, _)| shape)
            .into_iter()
            .chain(std::iter::once(self.fill.0))
    }
}

fn corner_radii(radii: CornerRadiusF32) -> [f32; 4] {
    [radii.nw, radii.ne, radii.sw, radii.se]
}

fn radius_key(radius_px: f32) -> u32 {
    (radius_px * RADIUS_STEPS_PER_PX).round().max(0.0) as u32
}

/// The quad egui paints for a filled circle of the key's radius (or of the largest it paints
/// from a disc, for a larger radius), read back from egui's own tessellation, so that the disc's
/// place in the font texture and egui's choice of disc are egui's. `None` if egui paints no
/// single quad for it.
fn egui_disc(ctx: &Context, key: u32, pixels_per_point: f32) -> Option<DiscQuad> {
    let radius_px = (key as f32 / RADIUS_STEPS_PER_PX).min(LARGEST_EGUI_DISC_CIRCLE_PX);
    let radius = radius_px / pixels_per_point;
    let circle = Shape::circle_filled(Pos2::ZERO, radius, Color32::WHITE);
    let clip = Rect::from_center_size(Pos2::ZERO, egui::Vec2::splat(100.0));
    let primitives = ctx.tessellate(
        vec![egui::epaint::ClippedShape::new(clip, circle)],
        pixels_per_point,
    );
    let [primitive] = primitives.as_slice() else {
        return None;
    };
    let egui::epaint::Primitive::Mesh(mesh) = &primitive.primitive else {
        return None;
    };
    if mesh.texture_id != TextureId::default() || mesh.vertices.len() != 4 || radius <= 0.0 {
        return None;
    }
    let bounds = Rect::from_points(&mesh.vertices.iter().map(|v| v.pos).collect::<Vec<_>>());
    let uv = Rect::from_points(&mesh.vertices.iter().map(|v| v.uv).collect::<Vec<_>>());
    Some(DiscQuad {
        uv,
        half_side_per_radius: bounds.width() * 0.5 / radius,
    })
}

/// What `rect_shape` becomes, or `None` to leave it to egui.
fn plan(rect_shape: &RectShape, pixels_per_point: f32, round_to_pixels: bool) -> Option<Plan> {
    let RectShape {
        rect,
        corner_radius,
        fill,
        mut stroke,
        stroke_kind,
        round_to_pixels: _,
        blur_width,
        ref brush,
        angle,
    } = *rect_shape;
    if !round_to_pixels || angle != 0.0 || brush.is_some() || blur_width > 0.0 {
        return None;
    }
    if !rect.is_finite() || !rect.is_positive() {
        return None;
    }
    if stroke.width == 0.0 {
        stroke.color = Color32::TRANSPARENT;
    }
    let feathering = 1.0 / pixels_per_point;
    let width = stroke.width.max(0.0);
    // How far the outline's outer edge lies outside `rect`.
    let grown_by = match stroke_kind {
        StrokeKind::Inside => 0.0,
        StrokeKind::Middle => width * 0.5,
        StrokeKind::Outside => width,
    };
    // Where egui paints something else: a stroke that covers the fill, or a thin line.
    if !stroke.is_empty()
        && rect.expand(grown_by).size().min_elem() <= 2.0 * width + 0.5 * feathering
    {
        return None;
    }
    if stroke.is_empty() && rect.size().min_elem() <= 2.0 * feathering {
        return None;
    }

    let rect = match stroke_kind {
        StrokeKind::Inside | StrokeKind::Outside => rect.round_to_pixels(pixels_per_point),
        StrokeKind::Middle => {
            let odd = (pixels_per_point * width * 0.5 + 0.25).fract() > 0.5;
            if width > 0.0 && (width <= feathering || odd) {
                rect.round_to_pixel_center(pixels_per_point)
            } else {
                rect.round_to_pixels(pixels_per_point)
            }
        }
    };
    let outer_rect = rect.expand(grown_by);
    // The outer corners, and the radii clamped to half the shorter side, as egui's
    // `RoundedRect::new` does.
    let max_radius = 0.5 * outer_rect.size().min_elem();
    let outer = RoundedRect {
        rect: outer_rect,
        radii: map_corners(CornerRadiusF32::from(corner_radius), |r| {
            let grown = if r == 0.0 {
                0.0
            } else {
                (r + grown_by + CORNER_TWEAK).max(width + 0.1)
            };
            grown.min(max_radius)
        }),
    };
    if corner_radii(outer.radii)
        .iter()
        .any(|&r| r * pixels_per_point > MAX_CORNER_RADIUS_PX)
    {
        return None;
    }
    // Inside the stroke: egui moves the outline's points in by the stroke's width.
    let inside = RoundedRect {
        rect: outer.rect.shrink(width),
        radii: map_corners(outer.radii, |r| {
            if r == 0.0 { 0.0 } else { (r - width).max(0.0) }
        }),
    };
    if stroke.is_empty() {
        if fill == Color32::TRANSPARENT || !inside.rect.is_positive() {
            return None;
        }
        return Some(Plan {
            outline: None,
            fill: (if width > 0.0 { inside } else { outer }, fill),
        });
    }
    // The inside is painted over the outline's corners, so it must hide what lies under it.
    if fill.a() != u8::MAX || !inside.rect.is_positive() {
        return None;
    }
    Some(Plan {
        outline: Some((outer, width, stroke.color)),
        fill: (inside, fill),
    })
}

/// `f` of each corner's radius.
fn map_corners(radii: CornerRadiusF32, f: impl Fn(f32) -> f32) -> CornerRadiusF32 {
    CornerRadiusF32 {
        nw: f(radii.nw),
        ne: f(radii.ne),
        sw: f(radii.sw),
        se: f(radii.se),
    }
}

/// The plan's quads, or `None` if a corner has no disc.
fn plan_mesh(plan: &Plan, disc_for: &impl Fn(f32) -> Option<DiscQuad>) -> Option<Mesh> {
    let mut mesh = Mesh::with_texture(TextureId::default());
    if let Some((shape, width, color)) = plan.outline {
        add_outline(&mut mesh, shape, width, color, disc_for)?;
    }
    let (shape, color) = plan.fill;
    add_rounded_rect(&mut mesh, shape, color, disc_for)?;
    Some(mesh)
}

/// A flat quad of `color` from `min` to `max`, if it is not empty.
fn add_flat(mesh: &mut Mesh, min: Pos2, max: Pos2, color: Color32) {
    if max.x > min.x && max.y > min.y {
        mesh.add_colored_rect(Rect::from_min_max(min, max), color);
    }
}

/// The rounded corners of `shape`: at each, the square from the corner's centre to the
/// rectangle's sides, textured with that quarter of egui's disc.
fn add_corners(
    mesh: &mut Mesh,
    shape: RoundedRect,
    color: Color32,
    disc_for: &impl Fn(f32) -> Option<DiscQuad>,
) -> Option<()> {
    let RoundedRect { rect, radii } = shape;
    let (x0, x1, y0, y1) = (rect.min.x, rect.max.x, rect.min.y, rect.max.y);
    let corners = [
        (
            radii.nw,
            pos2(x0 + radii.nw, y0 + radii.nw),
            vec2(-1.0, -1.0),
        ),
        (
            radii.ne,
            pos2(x1 - radii.ne, y0 + radii.ne),
            vec2(1.0, -1.0),
        ),
        (
            radii.sw,
            pos2(x0 + radii.sw, y1 - radii.sw),
            vec2(-1.0, 1.0),
        ),
        (radii.se, pos2(x1 - radii.se, y1 - radii.se), vec2(1.0, 1.0)),
    ];
    for (radius, centre, outward) in corners {
        if radius <= 0.0 {
            continue;
        }
        let disc = disc_for(radius)?;
        // Only the corner's square: beyond the rectangle's sides, on pixel bounds, the straight
        // edges have no anti-aliasing either, and the disc's linear filtering would leave a
        // faint pixel outside each end of the arc.
        let far = centre + outward * radius;
        let uv_far =
            disc.uv.center() + outward * (disc.uv.size() * (0.5 / disc.half_side_per_radius));
        mesh.add_rect_with_uv(
            Rect::from_two_pos(centre, far),
            Rect::from_two_pos(disc.uv.center(), uv_far),
            color,
        );
    }
    Some(())
}

/// The outline of `shape`, `width` wide: its rounded corners whole (the inside, painted after,
/// covers their inner part) and its four straight edges, so that no pixel outside the corners
/// is painted twice.
fn add_outline(
    mesh: &mut Mesh,
    shape: RoundedRect,
    width: f32,
    color: Color32,
    disc_for: &impl Fn(f32) -> Option<DiscQuad>,
) -> Option<()> {
    let RoundedRect { rect, radii } = shape;
    let (x0, x1, y0, y1) = (rect.min.x, rect.max.x, rect.min.y, rect.max.y);
    // Where a side edge starts: below a rounded corner, or below the top edge's own strip.
    let inset = |r: f32| if r > 0.0 { r } else { width };
    add_flat(
        mesh,
        pos2(x0 + radii.nw, y0),
        pos2(x1 - radii.ne, y0 + width),
        color,
    );
    add_flat(
        mesh,
        pos2(x0 + radii.sw, y1 - width),
        pos2(x1 - radii.se, y1),
        color,
    );
    add_flat(
        mesh,
        pos2(x0, y0 + inset(radii.nw)),
        pos2(x0 + width, y1 - inset(radii.sw)),
        color,
    );
    add_flat(
        mesh,
        pos2(x1 - width, y0 + inset(radii.ne)),
        pos2(x1, y1 - inset(radii.se)),
        color,
    );
    add_corners(mesh, shape, color, disc_for)
}

/// Adds `shape` as flat quads and textured corners, in three bands: the top corners' rows, the
/// middle, and the bottom corners' rows.
fn add_rounded_rect(
    mesh: &mut Mesh,
    shape: RoundedRect,
    color: Color32,
    disc_for: &impl Fn(f32) -> Option<DiscQuad>,
) -> Option<()> {
    let RoundedRect { rect, radii } = shape;
    let (x0, x1, y0, y1) = (rect.min.x, rect.max.x, rect.min.y, rect.max.y);
    let top = radii.nw.max(radii.ne);
    let bottom = radii.sw.max(radii.se);
    // The top band: the straight part between the corners, and under a smaller corner what
    // the larger one's rows leave.
    add_flat(
        mesh,
        pos2(x0 + radii.nw, y0),
        pos2(x1 - radii.ne, y0 + top),
        color,
    );
    add_flat(
        mesh,
        pos2(x0, y0 + radii.nw),
        pos2(x0 + radii.nw, y0 + top),
        color,
    );
    add_flat(
        mesh,
        pos2(x1 - radii.ne, y0 + radii.ne),
        pos2(x1, y0 + top),
        color,
    );
    // The middle band.
    add_flat(mesh, pos2(x0, y0 + top), pos2(x1, y1 - bottom), color);
    // The bottom band.
    add_flat(
        mesh,
        pos2(x0 + radii.sw, y1 - bottom),
        pos2(x1 - radii.se, y1),
        color,
    );
    add_flat(
        mesh,
        pos2(x0, y1 - bottom),
        pos2(x0 + radii.sw, y1 - radii.sw),
        color,
    );
    add_flat(
        mesh,
        pos2(x1 - radii.se, y1 - bottom),
        pos2(x1, y1 - radii.se),
        color,
    );
    add_corners(mesh, shape, color, disc_for)
}

#[cfg(test)]
mod tests {
    use super::*;
    use egui::epaint::WHITE_UV;
    use egui::{CornerRadius, Stroke};

    fn card(stroke: Stroke, fill: Color32) -> RectShape {
        RectShape::new(
            Rect::from_min_max(pos2(860.2, 274.4), pos2(981.7, 465.6)),
            CornerRadius::same(6),
            fill,
            stroke,
            StrokeKind::Middle,
        )
    }

    fn a_disc(_radius: f32) -> Option<DiscQuad> {
        Some(DiscQuad {
            uv: Rect::from_min_max(pos2(0.1, 0.1), pos2(0.2, 0.2)),
            half_side_per_radius: 1.2,
        })
    }

    #[test]
    fn an_outlined_card_is_its_outline_then_its_inside_on_pixel_bounds() {
        let stroke = Stroke::new(1.0, Color32::from_gray(90));
        let Some(plan) = plan(&card(stroke, Color32::from_gray(30)), 1.0, true) else {
            panic!("an outlined card over an opaque fill is redrawn");
        };
        let Some((outer, width, outer_color)) = plan.outline else {
            panic!("the outline is painted");
        };
        assert_eq!((width, outer_color), (1.0, Color32::from_gray(90)));
        // A 1 px middle stroke: the rect on pixel centres, grown by half a pixel.
        assert_eq!(
            outer.rect,
            Rect::from_min_max(pos2(860.0, 274.0), pos2(982.0, 466.0))
        );
        assert!((outer.radii.nw - 6.9).abs() < 1e-5);
        let (inner, inner_color) = plan.fill;
        assert_eq!(inner_color, Color32::from_gray(30));
        assert_eq!(
            inner.rect,
            Rect::from_min_max(pos2(861.0, 275.0), pos2(981.0, 465.0))
        );
        assert!((inner.radii.se - 5.9).abs() < 1e-5);
    }

    #[test]
    fn what_it_cannot_draw_as_egui_does_is_left_to_egui() {
        let stroke = Stroke::new(1.0, Color32::from_gray(90));
        // An outline over a translucent or missing fill would show the outline's inside.
        assert!(plan(&card(stroke, Color32::from_black_alpha(100)), 1.0, true).is_none());
        assert!(plan(&card(stroke, Color32::TRANSPARENT), 1.0, true).is_none());
        // Not on pixel bounds, rotated, or with corners too large for egui's discs.
        assert!(plan(&card(stroke, Color32::BLACK), 1.0, false).is_none());
        let mut rotated = card(stroke, Color32::BLACK);
        rotated.angle = 0.3;
        assert!(plan(&rotated, 1.0, true).is_none());
        assert!(plan(&card(stroke, Color32::BLACK), 2.0, true).is_none());
        let mut round = card(Stroke::NONE, Color32::BLACK);
        round.corner_radius = CornerRadius::same(12);
        assert!(plan(&round, 1.0, true).is_none());
        // A thin fill is a line to egui.
        let line = RectShape::filled(
            Rect::from_min_max(pos2(0.0, 0.0), pos2(100.0, 1.5)),
            0.0,
            Color32::WHITE,
        );
        assert!(plan(&line, 1.0, true).is_none());
    }

    #[test]
    fn a_fill_under_a_transparent_stroke_keeps_inside_it() {
        let mut shape = card(
            Stroke::new(2.0, Color32::TRANSPARENT),
            Color32::from_gray(40),
        );
        shape.stroke_kind = StrokeKind::Inside;
        shape.rect = Rect::from_min_max(pos2(10.0, 10.0), pos2(110.0, 60.0));
        let Some(plan) = plan(&shape, 1.0, true) else {
            panic!("a translucent fill alone is redrawn");
        };
        assert_eq!(
            plan.fill.0.rect,
            Rect::from_min_max(pos2(12.0, 12.0), pos2(108.0, 58.0))
        );
        assert!(plan.outline.is_none());
    }

    /// The quads' rects, and whether each is a corner.
    fn quads(mesh: &Mesh) -> Vec<(Rect, bool)> {
        mesh.indices
            .chunks(6)
            .map(|quad| {
                let points: Vec<Pos2> = quad
                    .iter()
                    .map(|&i| mesh.vertices[i as usize].pos)
                    .collect();
                let corner = mesh.vertices[quad[0] as usize].uv != WHITE_UV;
                (Rect::from_points(&points), corner)
            })
            .collect()
    }

    fn assert_no_overlap(quads: &[(Rect, bool)]) {
        for (i, (a, _)) in quads.iter().enumerate() {
            for (b, _) in &quads[i + 1..] {
                let overlap = a.intersect(*b);
                assert!(
                    !overlap.is_positive(),
                    "{a:?} and {b:?} overlap: a pixel there would be blended twice"
                );
            }
        }
    }

    fn uneven_corners() -> RoundedRect {
        RoundedRect {
            rect: Rect::from_min_max(pos2(0.0, 0.0), pos2(40.0, 30.0)),
            radii: CornerRadiusF32 {
                nw: 6.0,
                ne: 2.0,
                sw: 0.0,
                se: 4.0,
            },
        }
    }

    #[test]
    fn the_quads_tile_the_rectangle_and_the_corners_come_from_the_disc() {
        let shape = uneven_corners();
        let mut mesh = Mesh::default();
        assert!(add_rounded_rect(&mut mesh, shape, Color32::WHITE, &a_disc).is_some());
        let quads = quads(&mesh);
        assert_no_overlap(&quads);
        let area: f32 = quads.iter().map(|(r, _)| r.area()).sum();
        assert!((area - shape.rect.area()).abs() < 1e-3, "{area} covered");
        assert!(quads.iter().all(|(r, _)| shape.rect.contains_rect(*r)));
        assert_eq!(quads.iter().filter(|(_, corner)| *corner).count(), 3);
        // The north-west corner: its square, and the disc's quarter out to the radius (the
        // disc's quad is 1.2 times the radius, so the radius is 1 / 1.2 of its half).
        let nw = &mesh.vertices[mesh.vertices.len() - 12..mesh.vertices.len() - 8];
        let bounds = Rect::from_points(&nw.iter().map(|v| v.pos).collect::<Vec<_>>());
        assert_eq!(bounds, Rect::from_min_max(pos2(0.0, 0.0), pos2(6.0, 6.0)));
        let uv = Rect::from_points(&nw.iter().map(|v| v.uv).collect::<Vec<_>>());
        let expected =
            Rect::from_min_max(pos2(0.15 - 0.05 / 1.2, 0.15 - 0.05 / 1.2), pos2(0.15, 0.15));
        assert!((uv.min - expected.min).length() < 1e-6, "{uv:?}");
        assert!((uv.max - expected.max).length() < 1e-6, "{uv:?}");
    }

    #[test]
    fn an_outline_paints_each_pixel_of_its_ring_once() {
        let shape = uneven_corners();
        let width = 1.5;
        let mut mesh = Mesh::default();
        assert!(add_outline(&mut mesh, shape, width, Color32::WHITE, &a_disc).is_some());
        let quads = quads(&mesh);
        assert_no_overlap(&quads);
        assert!(quads.iter().all(|(r, _)| shape.rect.contains_rect(*r)));
        // The straight edges, and the corners' squares, cover the ring and no more.
        let corners: f32 = [6.0_f32, 2.0, 0.0, 4.0].iter().map(|r| r * r).sum();
        let edges = (40.0 - 6.0 - 2.0) * width // top
            + (40.0 - 0.0 - 4.0) * width // bottom
            + (30.0 - 6.0 - width) * width // left, from under the corner to the bottom's strip
            + (30.0 - 2.0 - 4.0) * width; // right
        let area: f32 = quads.iter().map(|(r, _)| r.area()).sum();
        assert!((area - corners - edges).abs() < 1e-3, "{area} covered");
    }

    #[test]
    fn a_missing_disc_leaves_the_rectangle_to_egui() {
        let stroke = Stroke::new(1.0, Color32::from_gray(90));
        let Some(plan) = plan(&card(stroke, Color32::BLACK), 1.0, true) else {
            panic!("redrawn");
        };
        assert!(plan_mesh(&plan, &|_| None).is_none());
        let Some(mesh) = plan_mesh(&plan, &a_disc) else {
            panic!("with discs it is drawn");
        };
        // The outline's 4 corners and 4 edges, and the inside's 7 quads.
        assert_eq!(mesh.indices.len(), 15 * 6);
    }
}
