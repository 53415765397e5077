//! What one frame of the app hands the renderer, for BENCHMARKS.md ("The app"): shapes,
//! vertices, triangles, the fragments they cover (triangle areas clipped to each clip rect,
//! in physical pixels) and texture uploads, after the ten taps of the stick figure and in the
//! middle of a drag, at 1280 × 800. A measurement, not a check, so it is ignored by default:
//!
//! ```sh
//! cargo test -p kamae --test app paint_stats -- --ignored --nocapture
//! ```

#![allow(clippy::unwrap_used, clippy::expect_used)]

use egui::epaint::{ClippedShape, Primitive};
use egui::{Event, Pos2, Rect, vec2};
use egui_kittest::Harness;
use glam::Vec2;
use kamae_app::search::SearchMode;
use kamae_app::{AppConfig, KamaeApp, PanelBackground, tokens};
use std::sync::Arc;

// The stick figure the other app tests (and the bench) tap, and their press.
use super::{FIGURE, press};

/// The window, logical pixels (the bench's size).
const WINDOW_PX: egui::Vec2 = vec2(1280.0, 800.0);

/// `polygon` clipped to `rect` (Sutherland–Hodgman, one edge of the rect at a time).
fn clip_to_rect(polygon: Vec<Pos2>, rect: Rect) -> Vec<Pos2> {
    // Signed distance inside each edge of the rect.
    let edges: [&dyn Fn(Pos2) -> f32; 4] = [
        &|p| p.x - rect.min.x,
        &|p| rect.max.x - p.x,
        &|p| p.y - rect.min.y,
        &|p| rect.max.y - p.y,
    ];
    let mut points = polygon;
    for inside in edges {
        let mut out = Vec::with_capacity(points.len() + 2);
        for (i, &a) in points.iter().enumerate() {
            let b = points[(i + 1) % points.len()];
            let (da, db) = (inside(a), inside(b));
            if da >= 0.0 {
                out.push(a);
            }
            if (da >= 0.0) != (db >= 0.0) {
                out.push(a + (b - a) * (da / (da - db)));
            }
        }
        points = out;
        if points.is_empty() {
            break;
        }
    }
    points
}

fn area_px(polygon: &[Pos2]) -> f64 {
    let twice: f32 = (0..polygon.len())
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
            a.x * b.y - b.x * a.y
        })
        .sum();
    f64::from(twice.abs() * 0.5)
}

/// Prints the frame's totals and its largest shapes by fragments.
fn report(label: &str, harness: &Harness<'_, KamaeApp>) {
    let output = harness.output();
    let ppp = harness.ctx.pixels_per_point();
    let screen = Rect::from_min_size(Pos2::ZERO, WINDOW_PX * ppp);
    let shapes: &[ClippedShape] = &output.shapes;
    let (mut vertices, mut triangles, mut fragments) = (0, 0, 0.0);
    let mut largest = Vec::new();
    let mut by_triangles = Vec::new();
    let mut triangles_by_kind: std::collections::BTreeMap<&'static str, (usize, usize)> =
        std::collections::BTreeMap::new();
    for shape in shapes {
        // Shape by shape, so each one's fragments can be told apart.
        let mut shape_fragments = 0.0;
        let mut shape_triangles = 0;
        for primitive in harness.ctx.tessellate(vec![shape.clone()], ppp) {
            let Primitive::Mesh(mesh) = &primitive.primitive else {
                continue;
            };
            vertices += mesh.vertices.len();
            triangles += mesh.indices.len() / 3;
            shape_triangles += mesh.indices.len() / 3;
            let clip = Rect::from_min_max(
                (primitive.clip_rect.min.to_vec2() * ppp).to_pos2(),
                (primitive.clip_rect.max.to_vec2() * ppp).to_pos2(),
            )
            .intersect(screen);
            for triangle in mesh.indices.chunks(3) {
                let corners = triangle
                    .iter()
                    .map(|&i| mesh.vertices[i as usize].pos.to_vec2() * ppp)
                    .map(|v| v.to_pos2())
                    .collect();
                shape_fragments += area_px(&clip_to_rect(corners, clip));
            }
        }
        fragments += shape_fragments;
        let kind: String = format!("{:?}", shape.shape).chars().take(100).collect();
        let entry = triangles_by_kind
            .entry(shape_kind(&shape.shape))
            .or_default();
        entry.0 += 1;
        entry.1 += shape_triangles;
        by_triangles.push((shape_triangles, kind.clone()));
        largest.push((shape_fragments, kind));
    }
    let window_px = f64::from(screen.area());
    // The renderer draws one mesh per run of shapes with the same clip rect and texture.
    let meshes: Vec<_> = harness
        .ctx
        .tessellate(shapes.to_vec(), ppp)
        .into_iter()
        .filter_map(|p| match p.primitive {
            Primitive::Mesh(mesh) => Some(mesh.texture_id),
            Primitive::Callback(_) => None,
        })
        .collect();
    let mut textures = meshes.clone();
    textures.sort_by_key(|id| format!("{id:?}"));
    textures.dedup();
    println!(
        "{label}: {} meshes (draw calls) with {} textures",
        meshes.len(),
        textures.len()
    );
    println!(
        "{label}: {} shapes, {vertices} vertices, {triangles} triangles, {fragments:.0} fragments \
         ({:.2} × the window), textures set {} freed {}",
        shapes.len(),
        fragments / window_px,
        output.textures_delta.set.len(),
        output.textures_delta.free.len(),
    );
    println!("{label}: the largest shapes by fragments");
    largest.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (shape_fragments, kind) in largest.iter().take(8) {
        println!("  {shape_fragments:>9.0}  {kind}");
    }
    println!("{label}: triangles by kind of shape (shapes, triangles)");
    for (kind, (count, kind_triangles)) in &triangles_by_kind {
        println!("  {kind:<12} {count:>5} {kind_triangles:>7}");
    }
    println!("{label}: the largest shapes by triangles");
    by_triangles.sort_by_key(|entry| std::cmp::Reverse(entry.0));
    for (shape_triangles, kind) in by_triangles.iter().take(12) {
        println!("  {shape_triangles:>9}  {kind}");
    }
}

/// The variant's name, and for a rectangle whether its corners are rounded and outlined, the
/// two things that decide its triangles.
fn shape_kind(shape: &egui::Shape) -> &'static str {
    use egui::Shape;
    match shape {
        Shape::Rect(rect) => match (
            rect.corner_radius == egui::CornerRadius::ZERO,
            rect.stroke.is_empty(),
        ) {
            (true, true) => "Rect",
            (true, false) => "Rect+stroke",
            (false, true) => "Rect round",
            (false, false) => "Rect round+s",
        },
        Shape::Text(_) => "Text",
        Shape::Circle(_) => "Circle",
        Shape::Ellipse(_) => "Ellipse",
        Shape::LineSegment { .. } => "LineSegment",
        Shape::Path(_) => "Path",
        Shape::Mesh(_) => "Mesh",
        Shape::Vec(_) => "Vec",
        Shape::QuadraticBezier(_) | Shape::CubicBezier(_) => "Bezier",
        Shape::Callback(_) => "Callback",
        _ => "other",
    }
}

#[test]
#[ignore = "a measurement for BENCHMARKS.md; run with --ignored --nocapture"]
fn paint_stats() {
    let db = Arc::new(kamae_app::default_database().expect("the built-in database loads"));
    let mut config = AppConfig::new(db, "built-in");
    config.search_mode = SearchMode::Blocking;
    // As the product paints (`main.rs`): the panels' fill left to the clear colour.
    config.panel_background = PanelBackground::Cleared;
    let app = KamaeApp::new(config);
    let mut harness = Harness::builder()
        .with_size(WINDOW_PX)
        .with_max_steps(40)
        .build_eframe(|cc| {
            tokens::apply_style(&cc.egui_ctx);
            app
        });
    harness.run_ok();
    for (x, y) in FIGURE {
        let pos = harness.state().sketch.canvas.to_screen(Vec2::new(x, y));
        for pressed in [true, false] {
            press(&mut harness, pos, pressed);
            harness.step();
        }
    }
    for _ in 0..400 {
        harness.step();
        if harness.state().results.thumbnails_pending() == 0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    harness.step();
    harness.step();
    report("after the taps", &harness);

    // The right wrist, dragged a few steps.
    let (x, y) = FIGURE[3];
    let from = harness.state().sketch.canvas.to_screen(Vec2::new(x, y));
    press(&mut harness, from, true);
    harness.step();
    for step in 1..5 {
        harness.event(Event::PointerMoved(from + vec2(5.0 * step as f32, 3.0)));
        harness.step();
    }
    report("mid-drag", &harness);
}
