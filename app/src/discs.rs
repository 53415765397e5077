//! Filled discs painted as textured quads: the joints' dots on the canvas, the template and the
//! 3D view's overlay.
//!
//! egui tessellates a circle of a joint dot's size with its outline into some 230 triangles,
//! and on a software rasteriser (Mesa's llvmpipe, where a GPU is missing) every triangle costs
//! the UI thread its setup and binning: the twenty dots of a full sketch were a third of a
//! frame's triangles (BENCHMARKS.md, "Shipped: joint dots as textured quads"). Here a disc is
//! two triangles of one shared texture of fixed size. It holds an anti-aliased white disc for
//! every radius asked for so far, in physical pixels to a quarter of a pixel, and the quad's
//! tint gives the colour. The edge is egui's own: coverage falls linearly over one physical
//! pixel centred on the radius. Discs of one texture painted one after another become one draw
//! call, so callers paint their dots in one pass and their labels after.
//!
//! Rings (the canvas's head, the selection's and the template's next joint's) are egui's
//! closed lines, but of only as many points as a tenth of a pixel's tolerance needs
//! ([`ring`]): egui strokes a circle of 18 points or more as 64, some 390 triangles.

use egui::{Color32, ColorImage, Id, Painter, Pos2, Rect, Stroke, TextureHandle, TextureOptions};
use egui::{pos2, vec2};

/// Radii are kept to this fraction of a physical pixel.
const RADIUS_STEPS_PER_PX: f32 = 4.0;

/// Larger discs (in physical pixels) are tessellated by egui as usual: few are painted, and
/// their texture would be large.
pub const MAX_TEXTURED_RADIUS_PX: f32 = 48.0;

/// Smaller discs (in physical pixels) are tessellated by egui as usual. egui draws filled discs
/// up to some 6.7 px from pre-rasterised ones of its font texture; the dots here come from this
/// texture even so, so that a dot's two discs and the next dot's stay one draw call.
pub const MIN_TEXTURED_RADIUS_PX: f32 = 2.0;

/// Transparent texels around every disc, so that linear filtering never reads a neighbour.
const PADDING_TEXELS: usize = 1;

/// The atlas's size in texels, fixed, so that the texture coordinates of discs already painted
/// stay right when another is added. It holds every dot of the app several times over at two
/// pixels per point (some 330 texels of a row); a disc that would not fit is left to egui.
const ATLAS_SIZE_TEXELS: [usize; 2] = [512, 256];

/// The texture of discs and where each one lies in it; kept in egui's memory.
#[derive(Clone, Default)]
struct DiscAtlas {
    texture: Option<TextureHandle>,
    /// Every disc's radius in steps of [`RADIUS_STEPS_PER_PX`], and its place in the texture.
    discs: Vec<PlacedDisc>,
    /// Where the next disc goes: the row's top, the next free column and the row's height.
    shelf: Shelf,
}

/// The shelf packing's cursor: discs go left to right in rows.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Shelf {
    top: usize,
    left: usize,
    height: usize,
}

impl Default for Shelf {
    /// An empty first row, inside the atlas's padding.
    fn default() -> Self {
        Shelf {
            top: PADDING_TEXELS,
            left: PADDING_TEXELS,
            height: 0,
        }
    }
}

/// One disc in the atlas.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PlacedDisc {
    radius_steps: u32,
    /// The top left texel of its square.
    corner: [usize; 2],
    /// The side of its square, texels (odd: the disc is centred on the middle texel).
    side: usize,
}

impl DiscAtlas {
    fn find(&self, radius_steps: u32) -> Option<PlacedDisc> {
        self.discs
            .iter()
            .copied()
            .find(|d| d.radius_steps == radius_steps)
    }

    /// Finds room for a disc of `radius_steps` and records it, or `None` when the atlas is full.
    fn place(&mut self, radius_steps: u32) -> Option<PlacedDisc> {
        let side = disc_side_texels(radius_steps as f32 / RADIUS_STEPS_PER_PX);
        let [width, height] = ATLAS_SIZE_TEXELS;
        let mut shelf = self.shelf;
        if shelf.left + side + PADDING_TEXELS > width {
            shelf = Shelf {
                top: shelf.top + shelf.height + PADDING_TEXELS,
                left: PADDING_TEXELS,
                height: 0,
            };
        }
        if shelf.left + side + PADDING_TEXELS > width || shelf.top + side + PADDING_TEXELS > height
        {
            return None;
        }
        let placed = PlacedDisc {
            radius_steps,
            corner: [shelf.left, shelf.top],
            side,
        };
        shelf.left += side + PADDING_TEXELS;
        shelf.height = shelf.height.max(side);
        self.shelf = shelf;
        self.discs.push(placed);
        Some(placed)
    }
}

/// The image of one disc's square: white, with the disc's coverage as alpha.
fn disc_image(disc: PlacedDisc) -> ColorImage {
    let radius_px = disc.radius_steps as f32 / RADIUS_STEPS_PER_PX;
    let centre = (disc.side / 2) as f32;
    let mut image = ColorImage::filled([disc.side, disc.side], Color32::TRANSPARENT);
    for y in 0..disc.side {
        for x in 0..disc.side {
            let distance = vec2(x as f32 - centre, y as f32 - centre).length();
            image[(x, y)] = Color32::from_white_alpha(disc_coverage(radius_px, distance));
        }
    }
    image
}

/// The side of a disc's square: the disc, its edge of half a pixel and a transparent texel.
fn disc_side_texels(radius_px: f32) -> usize {
    2 * ((radius_px + 0.5).ceil() as usize + 1) + 1
}

/// The alpha of a texel whose centre is `distance_px` from the centre of a disc of `radius_px`:
/// full inside, none outside, falling linearly over the pixel centred on the edge, as egui's
/// feathering does.
fn disc_coverage(radius_px: f32, distance_px: f32) -> u8 {
    let coverage = (radius_px + 0.5 - distance_px).clamp(0.0, 1.0);
    (coverage * 255.0).round() as u8
}

fn atlas_id() -> Id {
    Id::unique("kamae-disc-atlas")
}

/// The texture and the disc of `radius_steps`, adding it to the atlas if it is new; `None`
/// when the atlas is full.
fn atlas_disc(painter: &Painter, radius_steps: u32) -> Option<(egui::TextureId, PlacedDisc)> {
    let ctx = painter.ctx();
    // Looked up in place: a clone of the atlas would clone its texture handle, which takes the
    // texture manager's lock twice.
    let found = ctx.data_mut(|d| {
        let atlas = d.get_temp_mut_or_default::<DiscAtlas>(atlas_id());
        atlas
            .texture
            .as_ref()
            .map(|t| t.id())
            .zip(atlas.find(radius_steps))
    });
    if found.is_some() {
        return found;
    }
    // A new radius: draw it into its place, outside `ctx.data_mut`, whose lock loading a
    // texture would take again.
    let mut atlas =
        ctx.data_mut(|d| std::mem::take(d.get_temp_mut_or_default::<DiscAtlas>(atlas_id())));
    let Some(disc) = atlas.place(radius_steps) else {
        ctx.data_mut(|d| d.insert_temp(atlas_id(), atlas));
        return None;
    };
    let mut texture = atlas.texture.take().unwrap_or_else(|| {
        let blank = ColorImage::filled(ATLAS_SIZE_TEXELS, Color32::TRANSPARENT);
        ctx.load_texture("kamae-discs", blank, TextureOptions::LINEAR)
    });
    texture.set_partial(disc.corner, disc_image(disc), TextureOptions::LINEAR);
    let id = texture.id();
    atlas.texture = Some(texture);
    ctx.data_mut(|d| d.insert_temp(atlas_id(), atlas));
    Some((id, disc))
}

/// Paints a filled disc of `radius` (logical pixels) at `centre`.
pub fn disc(painter: &Painter, centre: Pos2, radius: f32, colour: Color32) {
    let ppp = painter.pixels_per_point();
    let radius_px = radius * ppp;
    if !(MIN_TEXTURED_RADIUS_PX..=MAX_TEXTURED_RADIUS_PX).contains(&radius_px) {
        painter.circle_filled(centre, radius, colour);
        return;
    }
    let radius_steps = (radius_px * RADIUS_STEPS_PER_PX).round() as u32;
    let Some((texture, placed)) = atlas_disc(painter, radius_steps) else {
        painter.circle_filled(centre, radius, colour);
        return;
    };
    // The stored radius is within an eighth of a pixel of the one asked for: scale the quad to
    // make up the difference.
    let scale = radius_px / (radius_steps as f32 / RADIUS_STEPS_PER_PX);
    let side = placed.side as f32 * scale / ppp;
    let rect = Rect::from_center_size(centre, vec2(side, side));
    let [width, height] = ATLAS_SIZE_TEXELS.map(|n| n as f32);
    let [left, top] = placed.corner.map(|n| n as f32);
    let extent = placed.side as f32;
    let uv = Rect::from_min_max(
        pos2(left / width, top / height),
        pos2((left + extent) / width, (top + extent) / height),
    );
    painter.image(texture, rect, uv, colour);
}

/// How far, in physical pixels, a ring's polygon may fall inside its circle ([`ring`]).
pub const RING_TOLERANCE_PX: f32 = 0.1;

/// The points of a ring's polygon for a circle of `radius_px` physical pixels: enough that no
/// edge falls more than [`RING_TOLERANCE_PX`] inside the circle, and at least eight.
pub fn ring_points(radius_px: f32) -> usize {
    if radius_px <= RING_TOLERANCE_PX {
        return 8;
    }
    let half_angle = (1.0 - RING_TOLERANCE_PX / radius_px).acos();
    ((std::f32::consts::PI / half_angle).ceil() as usize).clamp(8, 256)
}

/// Paints a ring: `stroke` outside a circle of `radius`, as egui's `circle_stroke` strokes it,
/// as a closed line of [`ring_points`] points. egui takes 64 points from a radius of 18 points
/// (some 390 triangles for a ring), where a tenth of a pixel's tolerance needs about 35 at 24
/// pixels.
pub fn ring(painter: &Painter, centre: Pos2, radius: f32, stroke: Stroke) {
    if stroke.width <= 0.0 || stroke.color == Color32::TRANSPARENT || radius < 0.0 {
        return;
    }
    // The stroke's middle, so that a middle stroke covers what egui's outside one does.
    let middle = radius + stroke.width * 0.5;
    let n = ring_points(middle * painter.ctx().pixels_per_point());
    let points = (0..n)
        .map(|i| {
            let angle = std::f32::consts::TAU * i as f32 / n as f32;
            centre + middle * vec2(angle.cos(), angle.sin())
        })
        .collect();
    painter.add(egui::Shape::closed_line(points, stroke));
}

/// Paints a dot: a disc of `radius` filled with `fill`, ringed by `outline` outside it (as
/// egui's `circle` strokes it), as two discs.
pub fn ringed_dot(painter: &Painter, centre: Pos2, radius: f32, fill: Color32, outline: Stroke) {
    if outline.width > 0.0 && outline.color != Color32::TRANSPARENT {
        disc(painter, centre, radius + outline.width, outline.color);
    }
    disc(painter, centre, radius, fill);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokens;

    #[test]
    fn a_ring_has_enough_points_for_a_tenth_of_a_pixel_and_no_more() {
        for radius_px in [0.05_f32, 1.0, 4.0, 14.0, 24.0, 60.0, 400.0] {
            let n = ring_points(radius_px);
            assert!((8..=256).contains(&n));
            // An edge's middle lies `r (1 - cos(pi / n))` inside the circle.
            let sag = |n: usize| radius_px * (1.0 - (std::f32::consts::PI / n as f32).cos());
            if n > 8 && n < 256 {
                assert!(sag(n) <= RING_TOLERANCE_PX + 1e-4, "{radius_px}: {n}");
                assert!(
                    sag(n - 1) > RING_TOLERANCE_PX - 1e-4,
                    "{radius_px}: {n} is more"
                );
            }
        }
        // The canvas's head ring: about half of egui's 64.
        assert_eq!(ring_points(24.0), 35);
    }

    #[test]
    fn coverage_falls_over_one_pixel_centred_on_the_radius() {
        assert_eq!(disc_coverage(8.0, 0.0), 255);
        assert_eq!(disc_coverage(8.0, 7.5), 255);
        assert_eq!(disc_coverage(8.0, 8.0), 128);
        assert_eq!(disc_coverage(8.0, 8.5), 0);
        assert_eq!(disc_coverage(8.0, 12.0), 0);
    }

    #[test]
    fn every_disc_fits_its_square_with_a_transparent_border() {
        for steps in 1..(MAX_TEXTURED_RADIUS_PX as u32 * 4) {
            let radius_px = steps as f32 / RADIUS_STEPS_PER_PX;
            let side = disc_side_texels(radius_px);
            assert_eq!(side % 2, 1, "odd, so the centre is a texel's centre");
            let half = (side / 2) as f32;
            // The texels along the square's edge are all outside the disc's edge.
            assert_eq!(disc_coverage(radius_px, half), 0, "radius {radius_px}");
        }
    }

    #[test]
    fn the_atlas_places_discs_without_overlap_until_it_is_full() {
        let mut atlas = DiscAtlas::default();
        let mut placed = Vec::new();
        // Radii of 6 to 48 px in quarter pixels, in a scrambled order, until one does not fit.
        for i in 0.. {
            let steps = 24 + (i * 37) % 169;
            match atlas.place(steps) {
                Some(disc) => placed.push(disc),
                None => break,
            }
        }
        assert!(placed.len() > 10, "only {} discs fitted", placed.len());
        assert_eq!(atlas.find(placed[3].radius_steps), Some(placed[3]));
        for (i, a) in placed.iter().enumerate() {
            let [x, y] = a.corner;
            assert!(x >= PADDING_TEXELS && y >= PADDING_TEXELS);
            assert!(x + a.side + PADDING_TEXELS <= ATLAS_SIZE_TEXELS[0]);
            assert!(y + a.side + PADDING_TEXELS <= ATLAS_SIZE_TEXELS[1]);
            for b in &placed[i + 1..] {
                let apart = |a0: usize, a_side: usize, b0: usize, b_side: usize| {
                    a0 + a_side + PADDING_TEXELS <= b0 || b0 + b_side + PADDING_TEXELS <= a0
                };
                assert!(
                    apart(a.corner[0], a.side, b.corner[0], b.side)
                        || apart(a.corner[1], a.side, b.corner[1], b.side),
                    "{a:?} and {b:?} overlap"
                );
            }
        }
        // Each disc's image has an opaque white centre and transparent corners.
        let disc = placed[0];
        let image = disc_image(disc);
        assert_eq!(image[(disc.side / 2, disc.side / 2)], Color32::WHITE);
        assert_eq!(image[(0, 0)], Color32::TRANSPARENT);
    }

    #[test]
    fn the_atlas_holds_the_apps_dots_at_one_to_two_pixels_per_point() {
        let radii = [
            tokens::JOINT_DOT_RADIUS_PX,
            tokens::JOINT_DOT_RADIUS_PX + tokens::JOINT_DOT_OUTLINE_PX,
            tokens::JOINT_HOVER_RADIUS_PX,
            tokens::TEMPLATE_DOT_RADIUS_PX,
            tokens::TEMPLATE_DOT_RADIUS_PX + tokens::TEMPLATE_DOT_OUTLINE_PX,
            tokens::SKETCH_OVERLAY_JOINT_RADIUS_PX,
            tokens::SKETCH_OVERLAY_JOINT_RADIUS_PX + tokens::SKETCH_OVERLAY_JOINT_OUTLINE_PX,
        ];
        let mut atlas = DiscAtlas::default();
        for ppp in [1.0, 1.25, 1.5, 2.0] {
            for radius in radii {
                let radius_px = radius * ppp;
                if (MIN_TEXTURED_RADIUS_PX..=MAX_TEXTURED_RADIUS_PX).contains(&radius_px) {
                    let steps = (radius_px * RADIUS_STEPS_PER_PX).round() as u32;
                    if atlas.find(steps).is_none() {
                        assert!(atlas.place(steps).is_some(), "{radius} at {ppp}");
                    }
                }
            }
        }
    }

    /// Paints `paint` in one frame of a fresh context and returns the frame's meshes.
    fn meshes_of(mut paint: impl FnMut(&egui::Ui)) -> Vec<egui::Mesh> {
        let ctx = egui::Context::default();
        let mut output = ctx.run_ui(egui::RawInput::default(), |ui| paint(ui));
        // No renderer takes the textures here.
        output.textures_delta.clear();
        ctx.tessellate(output.shapes, output.pixels_per_point)
            .into_iter()
            .filter_map(|p| match p.primitive {
                egui::epaint::Primitive::Mesh(mesh) => Some(mesh),
                egui::epaint::Primitive::Callback(_) => None,
            })
            .collect()
    }

    #[test]
    fn a_ringed_dot_is_four_triangles_of_one_texture_whatever_its_radii() {
        let meshes = meshes_of(|ui| {
            let painter = ui.painter();
            ringed_dot(
                painter,
                pos2(100.0, 100.0),
                8.0,
                Color32::RED,
                Stroke::new(2.0, Color32::WHITE),
            );
            ringed_dot(
                painter,
                pos2(140.0, 100.0),
                13.64,
                Color32::GREEN,
                Stroke::new(2.5, Color32::WHITE),
            );
        });
        // Four discs of four radii, in one mesh (one draw call) of a texture not egui's fonts.
        assert_eq!(meshes.len(), 1, "{meshes:?}");
        assert_eq!(meshes[0].indices.len() / 3, 8);
        assert_ne!(meshes[0].texture_id, egui::TextureId::default());
    }

    #[test]
    fn discs_outside_the_textured_sizes_are_left_to_egui() {
        let meshes = meshes_of(|ui| {
            disc(ui.painter(), pos2(50.0, 50.0), 1.5, Color32::RED);
            disc(ui.painter(), pos2(150.0, 150.0), 80.0, Color32::RED);
        });
        assert!(
            meshes
                .iter()
                .all(|m| m.texture_id == egui::TextureId::default())
        );
        let triangles: usize = meshes.iter().map(|m| m.indices.len() / 3).sum();
        assert!(
            triangles > 8,
            "the large disc is tessellated: {triangles} triangles"
        );
    }
}
