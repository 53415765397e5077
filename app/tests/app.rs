//! UI tests of the Kamae app with egui_kittest: simulated pointer and key events drive the real
//! app state, and the accessibility tree is queried by label. The snapshot tests render the main
//! screen with wgpu (on a software Vulkan or GL driver, e.g. Mesa's lavapipe or llvmpipe, on CI).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use egui::accesskit::Role;
use egui::{Event, Key, Modifiers, PointerButton, Pos2, vec2};
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::{Harness, SnapshotOptions};
use glam::Vec2;
use kamae_app::AppConfig;
use kamae_app::notices::Severity;
use kamae_app::panels::Action;
use kamae_app::panels::about::{CMU_ATTRIBUTION, SHORTCUTS};
use kamae_app::rect_quads::RectPainting;
use kamae_app::search::{SearchMode, run_search};
use kamae_app::template::template_label;
use kamae_app::{KamaeApp, tokens};
use kamae_core::{INPUT_ORDER, JOINT_COUNT, Joint};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A stick figure in canvas space (y down), in input order, reaching up with its left arm.
const FIGURE: [(f32, f32); JOINT_COUNT] = [
    (0.0, -150.0),
    (6.0, 20.0),
    (-62.0, -92.0),
    (-92.0, -18.0),
    (58.0, -200.0),
    (84.0, -270.0),
    (-38.0, 120.0),
    (-52.0, 236.0),
    (44.0, 112.0),
    (86.0, 224.0),
];

/// The built-in database, decoded once for all tests.
fn default_db() -> Arc<kamae_core::Database> {
    static DB: std::sync::OnceLock<Arc<kamae_core::Database>> = std::sync::OnceLock::new();
    Arc::clone(DB.get_or_init(|| {
        Arc::new(kamae_app::default_database().expect("the built-in database loads"))
    }))
}

fn config() -> AppConfig {
    let mut config = AppConfig::new(default_db(), "built-in");
    config.show_timings = false;
    // The results are there right after a frame (the worker answers; the frame waits).
    config.search_mode = SearchMode::Blocking;
    config
}

fn app_with(config: AppConfig) -> KamaeApp {
    KamaeApp::new(config)
}

/// The app in a 1280 × 800 window, run through its `eframe::App` implementation as in the
/// real binary.
fn harness_of(app: KamaeApp) -> Harness<'static, KamaeApp> {
    Harness::builder()
        .with_size(vec2(1280.0, 800.0))
        .with_max_steps(40)
        .build_eframe(|cc| {
            tokens::apply_style(&cc.egui_ctx);
            app
        })
}

/// The stored (captured) joints of pose `pose` of the app's database.
fn stored_joints(app: &KamaeApp, pose: u32) -> [glam::Vec3; JOINT_COUNT] {
    *app.library.database().pose(pose).expect("pose").joints
}

fn harness() -> Harness<'static, KamaeApp> {
    harness_of(app_with(config()))
}

/// Snapshots use a synthetic database, so that rebuilding the default database does not change
/// them.
fn snapshot_harness() -> Harness<'static, KamaeApp> {
    let db = kamae_core::synthetic::random_database(3000, 7);
    let mut config = AppConfig::new(Arc::new(db), "synthetic");
    config.show_timings = false;
    config.search_mode = SearchMode::Blocking;
    let app = app_with(config);
    Harness::builder()
        .with_size(vec2(1280.0, 800.0))
        .with_max_steps(40)
        .wgpu()
        .build_eframe(|cc| {
            tokens::apply_style(&cc.egui_ctx);
            app
        })
}

/// Steps until the thumbnails and loaders are done, then until the UI settles.
fn settle(harness: &mut Harness<'_, KamaeApp>) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        harness.step();
        let state = harness.state();
        if state.results.thumbnails_pending() == 0
            && !state.library.is_loading()
            && !state.reference.is_loading()
        {
            break;
        }
        assert!(Instant::now() < deadline, "thumbnails did not finish");
        std::thread::sleep(Duration::from_millis(5));
    }
    harness.run_ok();
    harness.step();
}

/// Asks the app to open a database file, as the file dialog does.
fn open_database(harness: &mut Harness<'_, KamaeApp>, path: std::path::PathBuf) {
    let ctx = harness.ctx.clone();
    harness.state_mut().apply(&ctx, Action::OpenDatabase(path));
}

/// Asks the app to open a reference image, as the file dialog does.
fn open_reference_image(harness: &mut Harness<'_, KamaeApp>, path: std::path::PathBuf) {
    let ctx = harness.ctx.clone();
    let action = Action::OpenReferenceImage {
        path,
        max_side_px: 4096,
    };
    harness.state_mut().apply(&ctx, action);
}

fn screen(harness: &Harness<'_, KamaeApp>, p: (f32, f32)) -> Pos2 {
    harness.state().sketch.canvas.to_screen(Vec2::new(p.0, p.1))
}

fn press(harness: &mut Harness<'_, KamaeApp>, pos: Pos2, pressed: bool) {
    harness.event(Event::PointerMoved(pos));
    harness.event(Event::PointerButton {
        pos,
        button: PointerButton::Primary,
        pressed,
        modifiers: Modifiers::NONE,
    });
}

/// A tap: press and release at one point, a frame apart (like a pen).
fn tap(harness: &mut Harness<'_, KamaeApp>, pos: Pos2) {
    press(harness, pos, true);
    harness.step();
    press(harness, pos, false);
    harness.step();
    harness.event(Event::PointerGone);
    harness.step();
}

/// A drag in `steps` moves from `from` to `to`, one frame per move.
fn drag(harness: &mut Harness<'_, KamaeApp>, from: Pos2, to: Pos2, steps: usize) {
    press(harness, from, true);
    harness.step();
    for i in 1..=steps {
        let t = i as f32 / steps as f32;
        harness.event(Event::PointerMoved(from + (to - from) * t));
        harness.step();
    }
    press(harness, to, false);
    harness.step();
    harness.event(Event::PointerGone);
    harness.step();
}

fn place_figure(harness: &mut Harness<'_, KamaeApp>) {
    for p in FIGURE {
        let pos = screen(harness, p);
        tap(harness, pos);
    }
}

/// Places the test figure, waits for its results and opens the first in the 3D view.
fn sketch_and_open_first_result(harness: &mut Harness<'_, KamaeApp>) {
    place_figure(harness);
    settle(harness);
    open_first_result(harness);
}

#[test]
fn placing_all_ten_joints_shows_results() {
    let mut harness = harness();
    harness.run_ok();
    assert!(harness.state().search.result().hits.is_empty());
    for (i, p) in FIGURE.into_iter().enumerate() {
        let pos = screen(&harness, p);
        tap(&mut harness, pos);
        assert_eq!(harness.state().sketch.model.placed_count(), i + 1);
        let joint = INPUT_ORDER[i];
        let placed = harness
            .state()
            .sketch
            .model
            .position(joint)
            .expect("placed");
        assert!(
            placed.distance(Vec2::new(p.0, p.1)) < 0.5,
            "{joint:?} at {placed}"
        );
    }
    settle(&mut harness);
    let app = harness.state();
    assert_eq!(app.search.result().max_score, 90);
    // Re-ranked and diverse: at most the number asked for, each pose once, each with the
    // fitted view it is drawn from.
    let hits = &app.search.result().hits;
    assert!(!hits.is_empty() && hits.len() <= app.settings.search.result_count);
    let mut poses: Vec<u32> = hits.iter().map(|h| h.pose).collect();
    poses.sort_unstable();
    poses.dedup();
    assert_eq!(poses.len(), hits.len());
    assert!(app.search.fitted_views().iter().all(|v| v.is_some()));
    assert_eq!(app.search.fitted_views().len(), hits.len());
    // The grid shows them, best first.
    let first = harness.get_by_label_contains("Result 1: score");
    assert!(first.rect().width() >= tokens::MIN_TARGET_PX);
    // Every pose appears once.
    let mut poses: Vec<u32> = app.search.result().hits.iter().map(|h| h.pose).collect();
    poses.sort_unstable();
    poses.dedup();
    assert_eq!(poses.len(), app.search.result().hits.len());
}

/// The area of the frame's rectangles filled with the panels' colour, a share of the window.
fn panel_coloured_share(harness: &Harness<'_, KamaeApp>) -> f32 {
    filled_share(harness, tokens::PANEL_BACKGROUND)
}

/// The area of the frame's rectangles filled with `colour`, a share of the window.
fn filled_share(harness: &Harness<'_, KamaeApp>, colour: egui::Color32) -> f32 {
    let window = harness.ctx.content_rect();
    let filled: f32 = harness
        .output()
        .shapes
        .iter()
        .filter_map(|clipped| match &clipped.shape {
            egui::Shape::Rect(rect) if rect.fill == colour => Some(
                rect.rect
                    .intersect(clipped.clip_rect)
                    .intersect(window)
                    .area(),
            ),
            _ => None,
        })
        .sum();
    filled / window.area()
}

#[test]
fn the_product_leaves_the_panels_fill_to_the_clear_colour() {
    // kittest clears to transparent, so there the panels paint their fill. The rectangles are
    // left to egui, so that they are still rectangles in the output.
    let mut painted_config = config();
    painted_config.rect_painting = RectPainting::Tessellated;
    let mut harness = harness_of(app_with(painted_config));
    place_figure(&mut harness);
    settle(&mut harness);
    let painted = panel_coloured_share(&harness);
    assert!(painted > 0.9, "{painted}");
    // eframe clears to the panels' colour, so the product's panels paint none, not even the
    // result grid's, whose scroll fades still blend into that colour.
    let mut config = config();
    config.rect_painting = RectPainting::Tessellated;
    config.panel_background = kamae_app::PanelBackground::Cleared;
    let mut harness = harness_of(app_with(config));
    place_figure(&mut harness);
    settle(&mut harness);
    let cleared = panel_coloured_share(&harness);
    assert!(cleared < 0.01, "{cleared}");
    assert!(
        panel_coloured_fade(&harness),
        "the grid's scroll fade has the panels' colour"
    );
    // Nor do the canvas and the template paint a paper of their own over it.
    let paper = filled_share(&harness, tokens::PAPER);
    assert!(paper < 0.01, "{paper}");
    let clear = <KamaeApp as eframe::App>::clear_color(harness.state(), &egui::Visuals::light());
    assert_eq!(clear, tokens::PANEL_BACKGROUND.to_normalized_gamma_f32());
}

/// Whether the frame holds a gradient (a scroll area's fade) from the panels' colour to
/// transparent.
fn panel_coloured_fade(harness: &Harness<'_, KamaeApp>) -> bool {
    let panel = tokens::PANEL_BACKGROUND;
    harness.output().shapes.iter().any(|clipped| {
        let egui::Shape::Mesh(mesh) = &clipped.shape else {
            return false;
        };
        let colours: Vec<egui::Color32> = mesh.vertices.iter().map(|v| v.color).collect();
        // A premultiplied colour: the panels' colour scaled by the fade's opacity.
        let faded = colours.iter().any(|c| {
            let opacity = f32::from(c.a()) / 255.0;
            c.a() > 0
                && [(c.r(), panel.r()), (c.g(), panel.g()), (c.b(), panel.b())]
                    .iter()
                    .all(|&(got, full)| (f32::from(got) - f32::from(full) * opacity).abs() <= 2.0)
        });
        faded && colours.contains(&egui::Color32::TRANSPARENT)
    })
}

/// The frame's rounded rectangles, and its triangles once tessellated.
fn rounded_rects_and_triangles(harness: &Harness<'_, KamaeApp>) -> (usize, usize) {
    let shapes = harness.output().shapes.clone();
    let rounded = shapes
        .iter()
        .filter(|clipped| {
            matches!(&clipped.shape, egui::Shape::Rect(rect)
                if rect.corner_radius != egui::CornerRadius::ZERO)
        })
        .count();
    let triangles = harness
        .ctx
        .tessellate(shapes, harness.ctx.pixels_per_point())
        .iter()
        .map(|primitive| match &primitive.primitive {
            egui::epaint::Primitive::Mesh(mesh) => mesh.indices.len() / 3,
            egui::epaint::Primitive::Callback(_) => 0,
        })
        .sum();
    (rounded, triangles)
}

#[test]
fn the_rounded_rectangles_become_a_few_quads() {
    let mut tessellated = config();
    tessellated.rect_painting = RectPainting::Tessellated;
    let mut counts = Vec::new();
    for chosen in [tessellated, config()] {
        let mut harness = harness_of(app_with(chosen));
        place_figure(&mut harness);
        settle(&mut harness);
        counts.push(rounded_rects_and_triangles(&harness));
    }
    let [
        (rounded_before, triangles_before),
        (rounded_after, triangles_after),
    ] = counts[..]
    else {
        unreachable!("two configurations");
    };
    // The cards, the buttons, the canvas and the template's paper are rounded; only those over
    // a translucent fill stay egui's.
    assert!(rounded_before >= 30, "{rounded_before} rounded rectangles");
    assert!(
        rounded_after * 5 <= rounded_before,
        "{rounded_after} left of {rounded_before}"
    );
    assert!(
        triangles_after * 10 <= triangles_before * 7,
        "{triangles_after} triangles, against {triangles_before}"
    );
}

#[test]
fn result_cards_keep_an_image_while_a_joint_is_dragged_and_get_their_own_after() {
    let mut harness = harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    assert_eq!(harness.state().results.thumbnails_missing_drawn(), 0);
    // Every step refits every result's camera, so every card's thumbnail changes; the cards
    // show the last thumbnail of their pose meanwhile, not a blank.
    let from = screen(&harness, FIGURE[3]);
    press(&mut harness, from, true);
    harness.step();
    let (mut missing, mut blank) = (0, 0);
    for i in 1..=8 {
        harness.event(Event::PointerMoved(from + vec2(4.0, 2.0) * i as f32));
        harness.step();
        let results = &harness.state().results;
        missing += results.thumbnails_missing_drawn();
        blank += results.thumbnails_blank_drawn();
    }
    assert!(
        missing >= 8,
        "the drag changed no thumbnail ({missing} missing)"
    );
    assert!(
        blank * 4 <= missing,
        "{blank} blank cards of {missing} without their own"
    );
    // Released, every card gets its own thumbnail without further input.
    press(&mut harness, from + vec2(32.0, 16.0), false);
    harness.step();
    harness.event(Event::PointerGone);
    settle(&mut harness);
    let results = &harness.state().results;
    assert_eq!(results.thumbnails_missing_drawn(), 0);
    assert_eq!(results.thumbnails_blank_drawn(), 0);
}

#[test]
fn dragging_a_joint_changes_the_results_and_is_one_undo_step() {
    let mut harness = harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    let before_hits = harness.state().search.result().hits.clone();
    let before_sketch = *harness.state().sketch.model.joints();
    // Drag the right wrist up over the head, through many frames: the results follow.
    let from = screen(&harness, FIGURE[3]);
    let to = screen(&harness, (-70.0, -260.0));
    drag(&mut harness, from, to, 12);
    settle(&mut harness);
    let wrist = harness
        .state()
        .sketch
        .model
        .position(Joint::RightWrist)
        .expect("still placed");
    assert!(wrist.distance(Vec2::new(-70.0, -260.0)) < 1.0, "{wrist}");
    assert_eq!(harness.state().sketch.model.placed_count(), JOINT_COUNT);
    assert_ne!(harness.state().search.result().hits, before_hits);
    // The whole drag is one step.
    harness.get_by_label("Undo").click();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &before_sketch);
}

#[test]
fn undo_restores_the_previous_sketch_by_button_and_keys() {
    let mut harness = harness();
    harness.run_ok();
    for p in &FIGURE[..3] {
        let pos = screen(&harness, *p);
        tap(&mut harness, pos);
    }
    let three = *harness.state().sketch.model.joints();
    harness.get_by_label("Undo").click();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
    assert_eq!(
        harness.state().sketch.model.position(Joint::Neck),
        three[Joint::Neck.index()]
    );
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 1);
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &three);
    harness.get_by_label("Redo").click();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &three);
    // Clear and mirror are undoable too.
    harness.get_by_label("Clear").click();
    harness.run_ok();
    assert!(harness.state().sketch.model.is_empty());
    harness.get_by_label("Undo").click();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &three);
    harness.get_by_label("Mirror").click();
    harness.run_ok();
    let mirrored = *harness.state().sketch.model.joints();
    assert_ne!(mirrored, three);
    assert!(mirrored[Joint::LeftElbow.index()].is_some());
    assert!(mirrored[Joint::RightElbow.index()].is_none());
    harness.get_by_label("Undo").click();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &three);
}

#[test]
fn the_template_chooses_the_next_joint() {
    let mut harness = harness();
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.next_joint(), Some(Joint::Neck));
    harness
        .get_by_label(&template_label(Joint::LeftKnee))
        .click();
    harness.run_ok();
    assert_eq!(
        harness.state().sketch.model.next_joint(),
        Some(Joint::LeftKnee)
    );
    let pos = screen(&harness, (40.0, 100.0));
    tap(&mut harness, pos);
    let app = harness.state();
    assert_eq!(app.sketch.model.placed_count(), 1);
    assert_eq!(
        app.sketch.model.position(Joint::LeftKnee),
        Some(Vec2::new(40.0, 100.0))
    );
    // The next one continues after it in input order.
    assert_eq!(app.sketch.model.next_joint(), Some(Joint::LeftAnkle));
    // A placed joint can be removed.
    harness.get_by_label("Remove left knee").click();
    harness.run_ok();
    assert!(harness.state().sketch.model.is_empty());
}

/// Every node a user can act on, with its role, label and size.
fn controls(harness: &Harness<'_, KamaeApp>) -> Vec<(Role, String, egui::Rect)> {
    harness
        .root()
        .children_recursive()
        .filter(|node| {
            let n = node.accesskit_node();
            egui::accessibility::is_input(n.role()) && !n.is_hidden() && !n.is_disabled()
        })
        .map(|node| {
            let n = node.accesskit_node();
            (n.role(), n.label().unwrap_or_default(), node.rect())
        })
        .collect()
}

fn assert_labelled_and_large(harness: &Harness<'_, KamaeApp>, screen: &str) {
    let controls = controls(harness);
    assert!(controls.len() > 5, "{screen}: {controls:?}");
    for (role, label, rect) in &controls {
        assert!(
            !label.trim().is_empty(),
            "{screen}: unlabelled {role:?} at {rect:?}"
        );
        assert!(
            rect.height() >= tokens::MIN_TARGET_PX - 0.5
                && rect.width() >= tokens::MIN_TARGET_PX - 0.5,
            "{screen}: {role:?} {label:?} is {:?}, smaller than {} px",
            rect.size(),
            tokens::MIN_TARGET_PX
        );
    }
}

#[test]
fn every_control_has_an_accessible_label_and_a_large_target() {
    let mut harness = harness();
    harness.run_ok();
    for label in [
        "Undo",
        "Redo",
        "Clear",
        "Mirror",
        "Image…",
        "Database…",
        "About",
        "Remove joint",
        "Zoom in",
        "Zoom out",
        "Reset zoom",
    ] {
        harness.get_by_label(label);
    }
    for slider in ["Results", "Tie tolerance"] {
        harness.get_by_role_and_label(Role::Slider, slider);
    }
    for joint in Joint::ALL {
        let label = template_label(joint);
        let rect = harness.get_by_label(&label).rect();
        assert!(rect.width() >= tokens::MIN_TARGET_PX);
        assert!(rect.height() >= tokens::MIN_TARGET_PX);
    }
    harness.get_by_label_contains("Sketch canvas");
    assert_labelled_and_large(&harness, "empty");

    // With results and the 3D view open.
    sketch_and_open_first_result(&mut harness);
    assert!(harness.state().viewer.shown.as_ref().is_some());
    for label in [
        "Close view",
        "Reset view",
        "Sketch on 3D",
        "Match on sketch",
        "Export",
        "Play",
        "Clip frame",
    ] {
        harness.get_by_label(label);
    }
    harness.get_by_label_contains("3D view");
    assert_labelled_and_large(&harness, "results and 3D view");
    assert!(harness.unnamed_widgets().is_empty());
    harness.get_by_label("Export").click();
    harness.run_ok();
    for label in [
        "Save PNG…",
        "Copy image",
        "Save joints as JSON…",
        "1024",
        "4096",
        "Save pose as BVH…",
        "2 s",
        "Save clip as BVH…",
    ] {
        harness.get_by_label(label);
    }
    assert_labelled_and_large(&harness, "export menu");
    harness.key_press(Key::Escape);
    harness.run_ok();
    assert!(harness.query_by_label("Save PNG…").is_none());

    // The About box names the data's source.
    harness.get_by_label("About").click();
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_some());
    assert_labelled_and_large(&harness, "about");
    harness.get_by_label("Close").click();
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_none());

    // The file dialog.
    harness.get_by_label("Image…").click();
    harness.run_ok();
    for label in [
        "Up",
        "Home",
        "All files",
        "Go",
        "Cancel",
        "Folder or file path",
    ] {
        harness.get_by_label(label);
    }
    assert_labelled_and_large(&harness, "file dialog");
    harness.get_by_label("Cancel").click();
    harness.run_ok();
    assert!(harness.query_by_label("Folder or file path").is_none());
}

#[test]
fn the_3d_view_orbits_and_resets() {
    let mut harness = harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    let best = harness.state().search.result().hits[0];
    open_first_result(&mut harness);
    let viewer = harness.state().viewer.shown.as_ref().expect("open").clone();
    assert_eq!(viewer.pose, best.pose);
    // With re-ranking on (the default) the 3D view opens at the fitted view.
    let matched = harness.state().search.fitted_views()[0].expect("fitted");
    assert_eq!(viewer.view, matched, "starts at the fitted view");
    let rect = harness.get_by_label_contains("3D view").rect();
    drag(
        &mut harness,
        rect.center(),
        rect.center() + vec2(80.0, 30.0),
        6,
    );
    let turned = harness.state().viewer.shown.as_ref().expect("open").view;
    assert_ne!(turned, matched);
    // The drag orbited the 3D view, and left the sketch alone.
    assert_eq!(harness.state().sketch.model.placed_count(), JOINT_COUNT);
    harness.get_by_label("Reset view").click();
    harness.run_ok();
    assert_eq!(
        harness.state().viewer.shown.as_ref().expect("open").view,
        matched
    );
    harness.get_by_label("Close view").click();
    harness.run_ok();
    assert!(harness.state().viewer.shown.as_ref().is_none());
}

#[test]
fn sketch_and_settings_survive_a_restart_and_bad_state_starts_clean() {
    let dir = std::env::temp_dir().join(format!("kamae-app-test-{}", std::process::id()));
    let path = dir.join("state.json");
    let _ = std::fs::remove_dir_all(&dir);
    let mut first = config();
    first.state_path = Some(path.clone());
    let mut harness = harness_of(app_with(first));
    harness.run_ok();
    place_figure(&mut harness);
    harness.state_mut().save_state_now();
    let sketch = *harness.state().sketch.model.joints();
    drop(harness);

    let mut second = config();
    second.state_path = Some(path.clone());
    let app = app_with(second);
    assert_eq!(app.sketch.model.joints(), &sketch);
    assert!(
        app.status
            .notices
            .all()
            .iter()
            .all(|n| n.severity != Severity::Error)
    );

    std::fs::write(&path, b"{ this is not json").expect("write");
    let mut third = config();
    third.state_path = Some(path.clone());
    let app = app_with(third);
    assert!(app.sketch.model.is_empty());
    assert!(
        app.status
            .notices
            .all()
            .iter()
            .any(|n| n.severity == Severity::Error)
    );

    // Binary garbage, valid JSON of the wrong shape, and a folder where the file should be.
    for bad in [
        &b"\xff\xfe\x00garbage"[..],
        b"[1, 2, 3]",
        b"{\"sketch\": 7}",
    ] {
        std::fs::write(&path, bad).expect("write");
        let mut config = config();
        config.state_path = Some(path.clone());
        let app = app_with(config);
        assert!(
            app.sketch.model.is_empty(),
            "{:?}",
            String::from_utf8_lossy(bad)
        );
    }
    std::fs::remove_file(&path).expect("remove");
    std::fs::create_dir_all(&path).expect("a folder in its place");
    let mut config = config();
    config.state_path = Some(path.clone());
    let app = app_with(config);
    assert!(app.sketch.model.is_empty());
    assert!(
        app.status
            .notices
            .all()
            .iter()
            .any(|n| n.severity == Severity::Error)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_database_file_keeps_the_current_one() {
    let dir = std::env::temp_dir().join(format!("kamae-app-db-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let bad = dir.join("bad.kamae");
    std::fs::write(&bad, b"KAMAEDB\0 but not really a database").expect("write");
    let mut harness = harness();
    harness.run_ok();
    let poses = harness.state().library.database().pose_count();
    open_database(&mut harness, bad);
    settle(&mut harness);
    let app = harness.state();
    assert_eq!(app.library.database().pose_count(), poses);
    let last = app.status.notices.all().last().expect("a notice");
    assert_eq!(last.severity, Severity::Error, "{last:?}");
    // A good one replaces it.
    let good = dir.join("good.kamae");
    kamae_core::synthetic::random_database(50, 3)
        .save(&good)
        .expect("save");
    open_database(&mut harness, good);
    settle(&mut harness);
    assert_eq!(harness.state().library.database().pose_count(), 50);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `kamae --db FILE`: the window opens with the built-in database standing in, the library is
/// read in the background while sketching works, and the search waits for it instead of
/// searching the stand-in; a file that cannot be read leaves the built-in one, searched.
#[test]
fn a_library_opened_at_start_loads_in_the_background_and_the_search_waits() {
    let dir = temp_dir("open-at-start");
    let library = dir.join("library.kamae");
    kamae_core::synthetic::random_database(60_000, 4)
        .save(&library)
        .expect("save");
    let mut at_start = config();
    at_start.open_at_start = Some(library.clone());
    let mut harness = harness_of(app_with(at_start));
    harness.step();
    let app = harness.state();
    // (Reading 60,000 poses takes far longer than one frame.)
    assert!(app.library.search_waits());
    let notice = app.status.notices.all().last().expect("a notice");
    assert!(notice.text.contains("Opening"), "{notice:?}");
    // Sketching works at once; nothing is searched on the stand-in while the library is read.
    let nothing_searched_while_waiting = |app: &KamaeApp| {
        if app.library.search_waits() {
            assert!(app.search.result().hits.is_empty());
            assert!(!app.search.is_searching());
        }
    };
    for p in FIGURE {
        let pos = screen(&harness, p);
        tap(&mut harness, pos);
        nothing_searched_while_waiting(harness.state());
    }
    assert_eq!(
        harness
            .state()
            .sketch
            .model
            .joints()
            .iter()
            .flatten()
            .count(),
        10
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    while harness.state().library.is_loading() {
        harness.step();
        nothing_searched_while_waiting(harness.state());
        assert!(Instant::now() < deadline, "the library did not load");
        std::thread::sleep(Duration::from_millis(5));
    }
    wait_for_search(&mut harness);
    let app = harness.state();
    assert_eq!(app.library.database().pose_count(), 60_000);
    assert!(!app.search.result().hits.is_empty());
    // A file that is not there: the built-in database stays and is searched.
    let mut missing = config();
    missing.open_at_start = Some(dir.join("missing.kamae"));
    let mut harness = harness_of(app_with(missing));
    place_figure(&mut harness);
    settle(&mut harness);
    wait_for_search(&mut harness);
    let app = harness.state();
    assert_eq!(
        app.library.database().pose_count(),
        default_db().pose_count()
    );
    assert!(!app.search.result().hits.is_empty());
    let last = app.status.notices.all().last().expect("a notice");
    assert_eq!(last.severity, Severity::Error, "{last:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_file_of_the_broken_database_corpus_is_refused_with_a_message() {
    let corpus = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/corpus/broken-db");
    let mut files: Vec<_> = std::fs::read_dir(&corpus)
        .expect("the broken-database corpus")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "kamae"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 80,
        "{} files in {}",
        files.len(),
        corpus.display()
    );
    let mut harness = harness();
    harness.run_ok();
    for file in files {
        let control = file.file_stem().is_some_and(|s| s == "valid-control");
        let poses = harness.state().library.database().pose_count();
        open_database(&mut harness, file.clone());
        settle(&mut harness);
        let app = harness.state();
        if control {
            // The undamaged 3-pose database of the corpus does replace the current one.
            assert_eq!(app.library.database().pose_count(), 3, "{}", file.display());
            continue;
        }
        assert_eq!(
            app.library.database().pose_count(),
            poses,
            "{}",
            file.display()
        );
        let last = app.status.notices.all().last().expect("a notice");
        assert_eq!(
            last.severity,
            Severity::Error,
            "{}: {last:?}",
            file.display()
        );
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default();
        assert!(
            last.text.contains(name.as_ref()),
            "{}: {last:?}",
            file.display()
        );
    }
}

fn snapshot_options() -> SnapshotOptions {
    // Software rasterisers (lavapipe, llvmpipe, WARP) differ in antialiasing by a few pixels.
    SnapshotOptions::new()
        .threshold(1.2)
        .max_failed_pixels(2500)
}

#[test]
fn snapshot_main_screen_with_sketch_and_results() {
    let mut harness = snapshot_harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    harness.snapshot_options("main_screen_results", &snapshot_options());
}

#[test]
fn snapshot_main_screen_with_3d_view() {
    let mut harness = snapshot_harness();
    harness.run_ok();
    sketch_and_open_first_result(&mut harness);
    harness.event(Event::PointerGone);
    settle(&mut harness);
    harness.snapshot_options("main_screen_3d_view", &snapshot_options());
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("kamae-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn exports_write_a_png_and_the_joints_through_the_file_dialog() {
    let dir = temp_dir("export");
    let mut harness = harness();
    harness.state_mut().settings.last_folder = Some(dir.clone());
    harness.run_ok();
    sketch_and_open_first_result(&mut harness);
    let pose = harness.state().viewer.shown.as_ref().expect("open").pose;

    harness.get_by_label("Export").click();
    harness.run_ok();
    harness.get_by_label("512").click();
    harness.run_ok();
    harness.get_by_label("Save PNG…").click();
    harness.run_ok();
    harness.get_by_label("Save").click();
    settle(&mut harness);
    let pngs: Vec<_> = std::fs::read_dir(&dir)
        .expect("listing")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    assert_eq!(pngs.len(), 1, "{pngs:?}");
    let image = image::open(&pngs[0]).expect("a PNG");
    assert_eq!(image.width().max(image.height()), 512);

    harness.get_by_label("Export").click();
    harness.run_ok();
    harness.get_by_label("Save joints as JSON…").click();
    harness.run_ok();
    harness.get_by_label("Save").click();
    settle(&mut harness);
    let json_path = std::fs::read_dir(&dir)
        .expect("listing")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "json"))
        .expect("a JSON file");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json_path).expect("read")).expect("JSON");
    assert_eq!(json["pose"], pose);
    // With "Follow drawing" (on by default) the joints are the refined ones shown.
    let refined = harness
        .state()
        .viewer
        .shown
        .as_ref()
        .and_then(|v| v.refined().cloned())
        .expect("the first result is shown refined");
    assert!(json["refined"]["max_change_deg"].as_f64().is_some());
    let wrist = refined.joints[Joint::LeftWrist.index()];
    let exported = json["joints"]["left_wrist"][0].as_f64().expect("x");
    assert!(
        (exported - f64::from(wrist.x)).abs() < 1e-4,
        "{exported} {wrist}"
    );
    for joint in Joint::ALL {
        assert_eq!(
            json["joints"][joint.name()].as_array().map(Vec::len),
            Some(3)
        );
    }
    // Copying puts an image on the clipboard (as an output command) and says so.
    harness.get_by_label("Export").click();
    harness.run_ok();
    harness.get_by_label("Copy image").click();
    harness.run_ok();
    assert!(
        harness
            .state()
            .status
            .notices
            .all()
            .iter()
            .any(|n| n.text.starts_with("Copied")),
        "{:?}",
        harness.state().status.notices.all()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_reference_image_loads_and_a_broken_one_is_an_error() {
    let dir = temp_dir("reference");
    let good = dir.join("photo.png");
    image::RgbaImage::from_pixel(300, 200, image::Rgba([200, 120, 80, 255]))
        .save(&good)
        .expect("save");
    let bad = dir.join("broken.jpg");
    std::fs::write(&bad, b"\xff\xd8\xff\xe0 definitely not a whole JPEG").expect("write");

    let mut harness = harness();
    harness.run_ok();
    open_reference_image(&mut harness, bad);
    settle(&mut harness);
    assert!(harness.state().reference.path().is_none());
    assert_eq!(
        harness
            .state()
            .status
            .notices
            .all()
            .last()
            .map(|n| n.severity),
        Some(Severity::Error)
    );

    open_reference_image(&mut harness, good.clone());
    settle(&mut harness);
    assert_eq!(harness.state().reference.path(), Some(good.as_path()));
    harness.get_by_role_and_label(Role::Slider, "Opacity");
    harness.get_by_label("Hide image").click();
    harness.run_ok();
    assert!(harness.state().reference.path().is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wheel_and_pinch_zoom_and_pan_the_canvas_without_placing_joints() {
    let mut harness = harness();
    harness.run_ok();
    let centre = harness.state().sketch.canvas.rect.center();
    harness.hover_at(centre);
    harness.run_ok();
    // The wheel pans.
    harness.event(Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: vec2(0.0, -60.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: Modifiers::NONE,
    });
    harness.run_ok();
    let panned = harness.state().sketch.canvas.transform;
    assert!(panned.pan.y < -1.0, "{panned:?}");
    assert_eq!(panned.zoom, 1.0);
    // Ctrl + wheel zooms.
    harness.event(Event::Zoom(1.5));
    harness.run_ok();
    assert!(harness.state().sketch.canvas.transform.zoom > 1.2);
    // Two fingers pinch outwards: zoom in, and no joint is placed.
    let before = harness.state().sketch.canvas.transform.zoom;
    let touch = |id: u64, phase: egui::TouchPhase, pos: Pos2| Event::Touch {
        device_id: egui::TouchDeviceId(1),
        id: egui::TouchId(id),
        phase,
        pos,
        force: None,
    };
    harness.event(touch(0, egui::TouchPhase::Start, centre - vec2(40.0, 0.0)));
    harness.event(touch(1, egui::TouchPhase::Start, centre + vec2(40.0, 0.0)));
    harness.step();
    for i in 1..=5 {
        let spread = 40.0 + 16.0 * i as f32;
        harness.event(touch(0, egui::TouchPhase::Move, centre - vec2(spread, 0.0)));
        harness.event(touch(1, egui::TouchPhase::Move, centre + vec2(spread, 0.0)));
        harness.step();
    }
    harness.event(touch(0, egui::TouchPhase::End, centre - vec2(120.0, 0.0)));
    harness.event(touch(1, egui::TouchPhase::End, centre + vec2(120.0, 0.0)));
    harness.run_ok();
    assert!(
        harness.state().sketch.canvas.transform.zoom > before * 1.5,
        "{:?}",
        harness.state().sketch.canvas.transform
    );
    assert!(harness.state().sketch.model.is_empty());
    // Joints placed after zooming land where they were tapped, in canvas space.
    let target = centre + vec2(30.0, -40.0);
    tap(&mut harness, target);
    let expected = harness
        .state()
        .sketch
        .canvas
        .transform
        .to_canvas(harness.state().sketch.canvas.rect, target);
    let placed = harness
        .state()
        .sketch
        .model
        .position(Joint::Neck)
        .expect("placed");
    assert!(placed.distance(expected) < 0.5, "{placed} vs {expected}");
}

#[test]
fn escape_closes_the_about_box_and_the_file_dialog_still_opens() {
    let mut harness = harness();
    harness.run_ok();
    harness.get_by_label("About").click();
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_some());
    harness.key_press(Key::Escape);
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_none());
    harness.get_by_label("Image…").click();
    harness.run_ok();
    harness.get_by_label("Folder or file path");
    harness.key_press(Key::Escape);
    harness.run_ok();
    assert!(harness.query_by_label("Folder or file path").is_none());
}

/// The poses of the results shown, in order.
fn result_poses(harness: &Harness<'_, KamaeApp>) -> Vec<u32> {
    harness
        .state()
        .search
        .result()
        .hits
        .iter()
        .map(|h| h.pose)
        .collect()
}

#[test]
fn either_side_matches_a_figure_labelled_the_wrong_way_round() {
    let mut harness = harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    assert!(!harness.state().settings.search.mirrored);
    let before = result_poses(&harness);
    assert!(
        before
            .iter()
            .all(|&p| !harness.state().search.is_mirrored(p))
    );

    harness.get_by_label("Either side").click();
    settle(&mut harness);
    assert!(harness.state().settings.search.mirrored);
    let after = result_poses(&harness);
    assert!(!after.is_empty());
    // Both readings compete: the figure as placed has no privileged side among random poses,
    // so some of the best matches now come from the swapped reading.
    assert!(
        after.iter().any(|&p| harness.state().search.is_mirrored(p)),
        "no mirrored match among {after:?}"
    );
    // Off again, the ranking is the one of the sketch as drawn.
    harness.get_by_label("Either side").click();
    settle(&mut harness);
    let again = result_poses(&harness);
    assert_eq!(again, before);
}

/// Sends `events` to the app in one frame (kittest's `event` gives each event a frame of its
/// own).
fn one_frame(harness: &mut Harness<'_, KamaeApp>, events: Vec<Event>) {
    harness.input_mut().events.extend(events);
    harness.step();
}

fn primary(pos: Pos2, pressed: bool) -> Event {
    Event::PointerButton {
        pos,
        button: PointerButton::Primary,
        pressed,
        modifiers: Modifiers::NONE,
    }
}

/// A quick tap: move, press and release, all in one frame.
fn quick_tap_events(pos: Pos2) -> Vec<Event> {
    vec![
        Event::PointerMoved(pos),
        primary(pos, true),
        primary(pos, false),
    ]
}

/// Steps only while the app asks for an immediate repaint, as eframe does once the input stops.
/// Frames come in real time, as in eframe: the thumbnails the app waits for render on their own
/// thread, so a count of frames stepped back to back would depend on that thread's speed.
fn frames_without_input(harness: &mut Harness<'_, KamaeApp>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        let wants_frame = harness
            .output()
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .is_some_and(|v| v.repaint_delay == Duration::ZERO);
        if !wants_frame {
            return;
        }
        harness.step();
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("the app kept asking for frames");
}

fn assert_placed_at(harness: &Harness<'_, KamaeApp>, joint: Joint, screen_pos: Pos2) {
    let placed = harness
        .state()
        .sketch
        .model
        .position(joint)
        .unwrap_or_else(|| panic!("{joint:?} is not placed"));
    let placed_screen = harness.state().sketch.canvas.to_screen(placed);
    assert!(
        placed_screen.distance(screen_pos) < 1.0,
        "{joint:?} at {placed_screen:?}, tapped at {screen_pos:?}"
    );
}

#[test]
fn a_press_and_release_in_one_frame_places_a_joint() {
    let mut harness = harness();
    harness.run_ok();
    let pos = screen(&harness, FIGURE[0]);
    one_frame(&mut harness, quick_tap_events(pos));
    assert_eq!(harness.state().sketch.model.placed_count(), 1);
    assert_placed_at(&harness, INPUT_ORDER[0], pos);
}

#[test]
fn ten_quick_taps_place_ten_joints_in_order_and_the_screen_catches_up() {
    let mut harness = harness();
    harness.run_ok();
    let taps: Vec<Pos2> = FIGURE.iter().map(|&p| screen(&harness, p)).collect();
    // Four taps each within one frame, with a frame between, as at 60 Hz with taps 20 ms apart.
    for &pos in &taps[..4] {
        one_frame(&mut harness, quick_tap_events(pos));
        harness.step();
    }
    // Four taps whose release shares a (slow) frame with the next tap's press.
    one_frame(
        &mut harness,
        vec![Event::PointerMoved(taps[4]), primary(taps[4], true)],
    );
    for pair in taps[4..9].windows(2) {
        let (done, next) = (pair[0], pair[1]);
        one_frame(
            &mut harness,
            vec![
                primary(done, false),
                Event::PointerMoved(next),
                primary(next, true),
            ],
        );
    }
    // The ninth's release and the whole tenth tap in one frame.
    let mut events = vec![primary(taps[8], false)];
    events.extend(quick_tap_events(taps[9]));
    one_frame(&mut harness, events);
    for (joint, &pos) in INPUT_ORDER.iter().zip(&taps) {
        assert_placed_at(&harness, *joint, pos);
    }
    // No further input: the frames the app asks for show the tenth joint and its search.
    frames_without_input(&mut harness);
    assert!(harness.query_by_label("10 of 10 placed").is_some());
    assert_eq!(harness.state().search.result().max_score, 90);
}

#[test]
fn the_template_shows_the_tenth_joint_without_more_input() {
    let mut harness = harness();
    harness.run_ok();
    for &p in &FIGURE {
        let pos = screen(&harness, p);
        one_frame(
            &mut harness,
            vec![Event::PointerMoved(pos), primary(pos, true)],
        );
        one_frame(&mut harness, vec![primary(pos, false)]);
        frames_without_input(&mut harness);
    }
    assert_eq!(harness.state().sketch.model.placed_count(), JOINT_COUNT);
    harness.get_by_label("10 of 10 placed");
}

/// A touch as egui-winit delivers it: an `Event::Touch`, and for the first touch down, the
/// pointer events that mimic a mouse.
fn touch_events(
    device: u64,
    id: u64,
    phase: egui::TouchPhase,
    pos: Pos2,
    force: Option<f32>,
    emulated: bool,
) -> Vec<Event> {
    let mut events = vec![Event::Touch {
        device_id: egui::TouchDeviceId(device),
        id: egui::TouchId(id),
        phase,
        pos,
        force,
    }];
    if emulated {
        match phase {
            egui::TouchPhase::Start => {
                events.extend([Event::PointerMoved(pos), primary(pos, true)]);
            }
            egui::TouchPhase::Move => events.push(Event::PointerMoved(pos)),
            egui::TouchPhase::End => events.extend([primary(pos, false), Event::PointerGone]),
            egui::TouchPhase::Cancel => events.push(Event::PointerGone),
        }
    }
    events
}

#[test]
fn pen_and_finger_touches_tap_and_drag_and_a_second_touch_never_taps() {
    use egui::TouchPhase::{End, Move, Start};
    const PEN: u64 = 7;
    const FINGER: u64 = 8;
    let mut harness = harness();
    harness.run_ok();
    // A pen tap within one frame, with pressure.
    let a = screen(&harness, FIGURE[0]);
    let mut events = touch_events(PEN, 1, Start, a, Some(0.4), true);
    events.extend(touch_events(PEN, 1, End, a, Some(0.0), true));
    one_frame(&mut harness, events);
    assert_placed_at(&harness, INPUT_ORDER[0], a);
    // A finger tap over two frames.
    let b = screen(&harness, FIGURE[1]);
    one_frame(
        &mut harness,
        touch_events(FINGER, 2, Start, b, Some(1.0), true),
    );
    one_frame(
        &mut harness,
        touch_events(FINGER, 2, End, b, Some(1.0), true),
    );
    assert_placed_at(&harness, INPUT_ORDER[1], b);
    // A pen drag of the first joint.
    let to = a + vec2(30.0, 20.0);
    one_frame(
        &mut harness,
        touch_events(PEN, 3, Start, a, Some(0.5), true),
    );
    for i in 1..=5 {
        let p = a + (to - a) * (i as f32 / 5.0);
        one_frame(&mut harness, touch_events(PEN, 3, Move, p, Some(0.6), true));
    }
    one_frame(&mut harness, touch_events(PEN, 3, End, to, Some(0.0), true));
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
    assert_placed_at(&harness, INPUT_ORDER[0], to);
    // A pinch: the second finger lands while the first is down, and neither places a joint.
    let centre = screen(&harness, (0.0, 200.0));
    let (left, right) = (centre - vec2(40.0, 0.0), centre + vec2(40.0, 0.0));
    one_frame(
        &mut harness,
        touch_events(FINGER, 4, Start, left, Some(1.0), true),
    );
    one_frame(
        &mut harness,
        touch_events(FINGER, 5, Start, right, Some(1.0), false),
    );
    for i in 1..=3 {
        let spread = vec2(10.0 * i as f32, 0.0);
        let mut events = touch_events(FINGER, 4, Move, left - spread, Some(1.0), true);
        events.extend(touch_events(
            FINGER,
            5,
            Move,
            right + spread,
            Some(1.0),
            false,
        ));
        one_frame(&mut harness, events);
    }
    one_frame(
        &mut harness,
        touch_events(FINGER, 4, End, left, Some(1.0), true),
    );
    // With the first finger up, egui-winit lets the second one drive the pointer.
    one_frame(
        &mut harness,
        touch_events(FINGER, 5, End, right, Some(1.0), true),
    );
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
    // A palm resting while a finger taps quickly: neither is a tap.
    let palm = screen(&harness, (-150.0, 150.0));
    let tip = screen(&harness, (120.0, -60.0));
    one_frame(
        &mut harness,
        touch_events(FINGER, 6, Start, palm, Some(1.0), true),
    );
    let mut events = touch_events(FINGER, 7, Start, tip, Some(1.0), false);
    events.extend(touch_events(FINGER, 7, End, tip, Some(1.0), false));
    one_frame(&mut harness, events);
    one_frame(
        &mut harness,
        touch_events(FINGER, 6, End, palm, Some(1.0), true),
    );
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
    // And the next single touch taps again.
    let c = screen(&harness, FIGURE[2]);
    let mut events = touch_events(FINGER, 8, Start, c, Some(1.0), true);
    events.extend(touch_events(FINGER, 8, End, c, Some(1.0), true));
    one_frame(&mut harness, events);
    assert_placed_at(&harness, INPUT_ORDER[2], c);
}

#[test]
fn taps_on_the_zoom_buttons_zoom_and_place_no_joint() {
    let mut harness = harness();
    harness.run_ok();
    let zoom_in = harness.get_by_label("Zoom in").rect().center();
    // A quick tap and a slow one.
    one_frame(&mut harness, quick_tap_events(zoom_in));
    frames_without_input(&mut harness);
    tap(&mut harness, zoom_in);
    harness.run_ok();
    assert!(harness.state().sketch.model.is_empty());
    assert!(harness.state().sketch.canvas.transform.zoom > 1.0);
    let reset = harness.get_by_label("Reset zoom").rect().center();
    one_frame(&mut harness, quick_tap_events(reset));
    tap(&mut harness, reset);
    harness.run_ok();
    assert!(harness.state().sketch.model.is_empty());
}

/// The app with its search on the worker, as in the product, where each search first sleeps
/// `delay` (a slow database); `calls` counts the searches run.
fn slow_search_config(delay: Duration, calls: Arc<AtomicUsize>) -> AppConfig {
    let mut config = config();
    config.search_mode = SearchMode::Background;
    config.search_function = Arc::new(move |db, sketch, settings| {
        calls.fetch_add(1, Ordering::SeqCst);
        std::thread::sleep(delay);
        run_search(db, sketch, settings)
    });
    config
}

/// Steps until the results shown answer the newest sketch, checking every frame that they
/// never go back to an older revision, nor show a pose the database in use does not have.
fn wait_for_search(harness: &mut Harness<'_, KamaeApp>) {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut last = harness.state().search.results_revision();
    loop {
        harness.step();
        let app = harness.state();
        let shown = app.search.results_revision();
        assert!(shown >= last, "results of revision {shown} replaced {last}");
        assert!(shown <= app.search.revision());
        let poses = app.library.database().pose_count() as u32;
        assert!(
            app.search.result().hits.iter().all(|h| h.pose < poses),
            "results of another database"
        );
        last = shown;
        if !app.search.is_searching() && shown == app.search.revision() {
            break;
        }
        assert!(Instant::now() < deadline, "the search did not answer");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn result_poses_of(result: &kamae_core::search::SearchResult) -> Vec<u32> {
    result.hits.iter().map(|h| h.pose).collect()
}

#[test]
fn superseded_search_answers_never_replace_newer_ones() {
    let calls = Arc::new(AtomicUsize::new(0));
    let config = slow_search_config(Duration::from_millis(250), Arc::clone(&calls));
    let mut harness = harness_of(app_with(config));
    harness.step();
    wait_for_search(&mut harness);
    let first_revision = harness.state().search.revision();
    // Ten quick taps: each a new sketch, all while a search runs.
    let mut shown = Vec::new();
    for p in FIGURE {
        let pos = screen(&harness, p);
        tap(&mut harness, pos);
        shown.push(harness.state().search.results_revision());
    }
    assert!(shown.windows(2).all(|w| w[0] <= w[1]), "{shown:?}");
    // The frame never waited, and a search longer than a frame says so.
    assert!(harness.state().search.is_searching());
    std::thread::sleep(Duration::from_millis(30));
    harness.step();
    assert!(harness.query_by_label(tokens::SEARCHING_HINT).is_some());
    wait_for_search(&mut harness);
    harness.step();
    assert!(harness.query_by_label(tokens::SEARCHING_HINT).is_none());
    let app = harness.state();
    assert_eq!(app.sketch.model.placed_count(), JOINT_COUNT);
    assert_eq!(app.search.results_revision(), app.search.revision());
    let expected = run_search(
        app.library.database(),
        app.sketch.model.joints(),
        &app.settings.search,
    );
    assert_eq!(app.search.result().max_score, 90);
    assert_eq!(
        result_poses_of(app.search.result()),
        result_poses_of(&expected.result)
    );
    // The refinement shown is the newest sketch's, made in the same answer.
    let refined = kamae_app::search::answer_request(
        &kamae_app::search::default_search_function(),
        app.library.database(),
        app.sketch.model.joints(),
        &app.settings.search,
        None,
    );
    assert!(!refined.refinements.is_empty());
    assert_eq!(app.search.refinements(), refined.refinements.as_slice());
    // Superseded sketches were never searched.
    let revisions = app.search.revision() - first_revision;
    let searched = calls.load(Ordering::SeqCst) as u64 - 1;
    assert!(
        searched < revisions,
        "{searched} searches for {revisions} sketches"
    );
}

#[test]
fn a_database_switch_drops_the_old_databases_answer() {
    let dir = temp_dir("switch");
    let small = dir.join("small.kamae");
    kamae_core::synthetic::random_database(50, 3)
        .save(&small)
        .expect("save");
    let calls = Arc::new(AtomicUsize::new(0));
    let config = slow_search_config(Duration::from_millis(250), Arc::clone(&calls));
    let mut harness = harness_of(app_with(config));
    harness.step();
    place_figure(&mut harness);
    wait_for_search(&mut harness);
    assert!(
        harness
            .state()
            .search
            .result()
            .hits
            .iter()
            .any(|h| h.pose >= 50),
        "the default database's results include poses the small one does not have"
    );
    // A search on the default database starts; the small one replaces it meanwhile.
    harness.state_mut().settings.search.result_count = 40;
    harness.step();
    assert!(harness.state().search.is_searching());
    open_database(&mut harness, small);
    let deadline = Instant::now() + Duration::from_secs(10);
    while harness.state().library.is_loading() {
        harness.step();
        assert!(Instant::now() < deadline, "the database did not load");
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        harness.state().search.is_searching(),
        "the old database's search is still running"
    );
    wait_for_search(&mut harness);
    let app = harness.state();
    assert_eq!(app.library.database().pose_count(), 50);
    let expected = run_search(
        app.library.database(),
        app.sketch.model.joints(),
        &app.settings.search,
    );
    assert_eq!(
        result_poses_of(app.search.result()),
        result_poses_of(&expected.result)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_status_file_has_the_joints_in_points_and_the_painted_revisions() {
    let dir = temp_dir("status");
    let path = dir.join("status.json");
    let mut config = config();
    // As the end-to-end run: the search on its worker, answers painted when they come.
    config.search_mode = SearchMode::Background;
    config.status_path = Some(path.clone());
    let mut harness = Harness::builder()
        .with_size(vec2(1280.0, 800.0))
        .with_pixels_per_point(1.5)
        .with_max_steps(40)
        .build_eframe(|cc| {
            tokens::apply_style(&cc.egui_ctx);
            app_with(config)
        });
    harness.step();
    place_figure(&mut harness);
    wait_for_search(&mut harness);
    harness.step();
    let revision = harness.state().search.revision();
    let expected: Vec<Pos2> = FIGURE.iter().map(|&p| screen(&harness, p)).collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        let status: Option<serde_json::Value> = std::fs::read(&path)
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok());
        if let Some(status) = status.filter(|s| s["painted_results_revision"] == revision) {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "no status for revision {revision}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status["pixels_per_point"], 1.5);
    assert_eq!(status["sketch_revision"], revision);
    assert_eq!(status["painted_revision"], revision);
    assert_eq!(status["joints_placed"], JOINT_COUNT);
    for (joint, want) in INPUT_ORDER.iter().zip(&expected) {
        let at = &status["joints_pt"][joint.index()];
        let (x, y) = (at[0].as_f64().unwrap(), at[1].as_f64().unwrap());
        assert!(
            (x - f64::from(want.x)).abs() < 0.01 && (y - f64::from(want.y)).abs() < 0.01,
            "{joint:?} at {x},{y}, tapped at {want:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn harness_sized(width: f32, height: f32) -> Harness<'static, KamaeApp> {
    let app = app_with(config());
    Harness::builder()
        .with_size(vec2(width, height))
        .with_max_steps(40)
        .build_eframe(|cc| {
            tokens::apply_style(&cc.egui_ctx);
            app
        })
}

/// Every interactive node is at least `MIN_TARGET_PX` square, and every label lies inside the
/// window and inside the panel that holds its centre.
fn assert_layout_fits(harness: &Harness<'_, KamaeApp>, screen: &str) {
    assert_labelled_and_large(harness, screen);
    let window = harness.ctx.content_rect();
    let panels = harness.state().layout.panels().to_vec();
    assert!(
        panels.iter().any(|(name, _)| *name == "central"),
        "{screen}: {panels:?}"
    );
    let labels: Vec<_> = harness.query_all_by_role(Role::Label).collect();
    assert!(labels.len() > 5, "{screen}: {} labels", labels.len());
    for node in labels {
        let rect = node.rect();
        let label = node.accesskit_node().label().unwrap_or_default();
        assert!(
            window.expand(0.5).contains_rect(rect),
            "{screen}: label {label:?} at {rect:?} leaves the window {window:?}"
        );
        let Some((name, panel)) = panels.iter().find(|(_, p)| p.contains(rect.center())) else {
            panic!("{screen}: label {label:?} at {rect:?} is in no panel of {panels:?}");
        };
        assert!(
            panel.expand(0.5).contains_rect(rect),
            "{screen}: label {label:?} at {rect:?} leaves its panel {name} at {panel:?}"
        );
    }
}

/// A figure spread over most of the canvas, placed by screen fractions of the canvas rect.
fn place_wide_figure(harness: &mut Harness<'_, KamaeApp>) {
    let rect = harness.state().sketch.canvas.rect;
    for (x, y) in FIGURE {
        // FIGURE spans about ±100 by ±270: stretch it to 80 % of the canvas.
        let pos = rect.center()
            + vec2(
                x / 100.0 * rect.width() * 0.4,
                y / 270.0 * rect.height() * 0.4,
            );
        tap(harness, pos);
    }
}

/// Opens the first result in the 3D view (switching to the results first in the narrow
/// layout), and lets everything settle.
fn open_first_result(harness: &mut Harness<'_, KamaeApp>) {
    if harness
        .query_by_role_and_label(Role::Button, "Results")
        .is_some()
    {
        harness
            .get_by_role_and_label(Role::Button, "Results")
            .click();
        harness.run_ok();
    }
    harness.get_by_label_contains("Result 1: score").click();
    settle(harness);
    assert!(harness.state().viewer.shown.is_some());
}

#[test]
fn the_layout_fits_at_tablet_laptop_and_desktop_sizes() {
    for (width, height) in [(1280.0, 800.0), (1920.0, 1080.0), (800.0, 1280.0)] {
        let screen = format!("{width}x{height}");
        let mut harness = harness_sized(width, height);
        harness.run_ok();
        assert_layout_fits(&harness, &format!("{screen} empty"));
        place_figure(&mut harness);
        settle(&mut harness);
        assert_layout_fits(&harness, &format!("{screen} sketch"));
        let canvas = harness.state().sketch.canvas.rect;
        // Checked against the size, not the layout token, so that it fails on a wide layout.
        if width <= 800.0 {
            assert!(
                canvas.width() >= tokens::NARROW_CANVAS_MIN_SHARE * width,
                "{screen}: the canvas is {} px wide",
                canvas.width()
            );
        }
        open_first_result(&mut harness);
        assert_layout_fits(&harness, &format!("{screen} 3D view"));
    }
}

#[test]
fn opening_the_3d_view_keeps_every_placed_joint_on_the_canvas() {
    for (width, height) in [(1280.0, 800.0), (800.0, 1280.0)] {
        let mut harness = harness_sized(width, height);
        harness.run_ok();
        place_wide_figure(&mut harness);
        settle(&mut harness);
        assert_eq!(harness.state().sketch.model.placed_count(), JOINT_COUNT);
        open_first_result(&mut harness);
        if harness
            .query_by_role_and_label(Role::Button, "Sketch")
            .is_some()
        {
            harness
                .get_by_role_and_label(Role::Button, "Sketch")
                .click();
            settle(&mut harness);
        }
        let state = harness.state();
        let rect = state.sketch.canvas.rect;
        for joint in Joint::ALL {
            let at = state
                .sketch
                .canvas
                .to_screen(state.sketch.model.position(joint).unwrap());
            assert!(
                rect.contains(at),
                "{width}x{height}: {joint:?} at {at:?} is off the canvas {rect:?}"
            );
        }
        // Closing the view gives the artist's own zoom back.
        if state.viewer.shown.is_some() && width >= tokens::NARROW_LAYOUT_BELOW_PX {
            harness.get_by_label("Close view").click();
            settle(&mut harness);
            assert_eq!(
                harness.state().sketch.canvas.transform,
                kamae_app::canvas::CanvasTransform::default()
            );
        }
    }
}

/// Presses `key` with `modifiers` and runs one frame, so that presses come a frame apart as a
/// typist's do.
fn key_frame(harness: &mut Harness<'_, KamaeApp>, modifiers: Modifiers, key: Key) {
    harness.key_press_modifiers(modifiers, key);
    harness.step();
}

fn canvas_focused(harness: &Harness<'_, KamaeApp>) -> bool {
    harness.get_by_label_contains("Sketch canvas").is_focused()
}

/// Places the first `count` joints of [`FIGURE`] by tapping, which also gives the canvas the
/// keyboard.
fn place_first(harness: &mut Harness<'_, KamaeApp>, count: usize) {
    for p in &FIGURE[..count] {
        let pos = screen(harness, *p);
        tap(harness, pos);
    }
    harness.run_ok();
}

#[test]
fn tab_and_shift_tab_choose_the_joint_and_the_focus_stays_on_the_canvas() {
    let mut harness = harness();
    harness.run_ok();
    place_first(&mut harness, 3);
    let selected = |h: &Harness<'_, KamaeApp>| h.state().sketch.model.selected();
    assert_eq!(selected(&harness), Some(INPUT_ORDER[2]));
    assert!(
        canvas_focused(&harness),
        "a tap gives the canvas the keyboard"
    );
    // Forward wraps round to the first placed joint, in input order.
    key_frame(&mut harness, Modifiers::NONE, Key::Tab);
    assert_eq!(selected(&harness), Some(INPUT_ORDER[0]));
    key_frame(&mut harness, Modifiers::NONE, Key::Tab);
    assert_eq!(selected(&harness), Some(INPUT_ORDER[1]));
    key_frame(&mut harness, Modifiers::SHIFT, Key::Tab);
    assert_eq!(selected(&harness), Some(INPUT_ORDER[0]));
    key_frame(&mut harness, Modifiers::SHIFT, Key::Tab);
    assert_eq!(selected(&harness), Some(INPUT_ORDER[2]));
    harness.run_ok();
    // Tab stayed with the canvas: egui moved the focus nowhere else.
    assert!(
        canvas_focused(&harness),
        "Tab moved the focus off the canvas"
    );
    assert_eq!(harness.state().sketch.model.placed_count(), 3);
}

#[test]
fn tab_on_the_canvas_does_not_move_egui_focus_away() {
    let mut harness = harness();
    harness.run_ok();
    place_first(&mut harness, 1);
    for _ in 0..4 {
        key_frame(&mut harness, Modifiers::NONE, Key::Tab);
        key_frame(&mut harness, Modifiers::SHIFT, Key::Tab);
    }
    harness.run_ok();
    assert!(canvas_focused(&harness), "the focus left the canvas");
    // Escape lets go of the keyboard, so egui's Tab navigation works again.
    key_frame(&mut harness, Modifiers::NONE, Key::Escape);
    harness.run_ok();
    assert!(!canvas_focused(&harness));
}

#[test]
fn arrows_nudge_by_one_and_ten_points_and_a_run_of_nudges_undoes_at_once() {
    let mut harness = harness();
    harness.run_ok();
    // Zoomed in, so that points on screen and canvas units differ.
    harness.get_by_label("Zoom in").click();
    harness.run_ok();
    assert!((harness.state().sketch.canvas.transform.zoom - 1.25).abs() < 1e-6);
    place_first(&mut harness, 2);
    let joint = INPUT_ORDER[1];
    let before = *harness.state().sketch.model.joints();
    let on_screen = |h: &Harness<'_, KamaeApp>| {
        let p = h.state().sketch.model.position(joint).expect("placed");
        h.state().sketch.canvas.to_screen(p)
    };
    let start = on_screen(&harness);
    let close = |a: Pos2, b: Pos2| (a - b).length() < 0.01;
    key_frame(&mut harness, Modifiers::NONE, Key::ArrowRight);
    assert!(close(on_screen(&harness), start + vec2(1.0, 0.0)));
    key_frame(&mut harness, Modifiers::NONE, Key::ArrowRight);
    key_frame(&mut harness, Modifiers::NONE, Key::ArrowUp);
    assert!(close(on_screen(&harness), start + vec2(2.0, -1.0)));
    key_frame(&mut harness, Modifiers::SHIFT, Key::ArrowDown);
    key_frame(&mut harness, Modifiers::SHIFT, Key::ArrowLeft);
    let end = on_screen(&harness);
    assert!(
        close(end, start + vec2(-8.0, 9.0)),
        "{end:?} from {start:?}"
    );
    harness.run_ok();
    // The whole run is one undo step; the tap that placed the joint is the one before.
    key_frame(&mut harness, Modifiers::COMMAND, Key::Z);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.joints(), &before);
    key_frame(&mut harness, Modifiers::COMMAND, Key::Z);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 1);
}

#[test]
fn delete_and_backspace_remove_the_selected_joint() {
    let mut harness = harness();
    harness.run_ok();
    place_first(&mut harness, 3);
    key_frame(&mut harness, Modifiers::NONE, Key::Delete);
    harness.run_ok();
    let model = &harness.state().sketch.model;
    assert_eq!(model.placed_count(), 2);
    assert!(model.position(INPUT_ORDER[2]).is_none());
    key_frame(&mut harness, Modifiers::NONE, Key::Tab);
    assert_eq!(
        harness.state().sketch.model.selected(),
        Some(INPUT_ORDER[0])
    );
    key_frame(&mut harness, Modifiers::NONE, Key::Backspace);
    harness.run_ok();
    let model = &harness.state().sketch.model;
    assert_eq!(model.placed_count(), 1);
    assert!(model.position(INPUT_ORDER[0]).is_none());
    // Each removal is one undo step.
    key_frame(&mut harness, Modifiers::COMMAND, Key::Z);
    harness.run_ok();
    assert_eq!(harness.state().sketch.model.placed_count(), 2);
}

#[test]
fn escape_closes_the_about_box_and_then_the_3d_view() {
    let mut harness = harness();
    harness.run_ok();
    sketch_and_open_first_result(&mut harness);
    assert!(harness.state().viewer.shown.is_some());
    harness.get_by_label("About").click();
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_some());
    // The About box lists the shortcuts.
    for (keys, what) in SHORTCUTS {
        for label in [keys, what] {
            let found = harness.query_all_by_label(label).next().is_some();
            assert!(found, "About does not list {label:?}");
        }
    }
    key_frame(&mut harness, Modifiers::NONE, Key::Escape);
    harness.run_ok();
    assert!(harness.query_all_by_label(CMU_ATTRIBUTION).next().is_none());
    assert!(
        harness.state().viewer.shown.is_some(),
        "one Escape, one close"
    );
    // An open menu is above the 3D view: Escape closes it first.
    harness.get_by_label("Export").click();
    harness.run_ok();
    assert!(harness.query_by_label("Copy image").is_some());
    key_frame(&mut harness, Modifiers::NONE, Key::Escape);
    harness.run_ok();
    assert!(harness.query_by_label("Copy image").is_none());
    let shown = harness.state().viewer.shown.is_some();
    assert!(shown, "Escape closed the menu only");
    key_frame(&mut harness, Modifiers::NONE, Key::Escape);
    harness.run_ok();
    assert!(harness.state().viewer.shown.is_none());
    assert_eq!(harness.state().sketch.model.placed_count(), JOINT_COUNT);
}

#[test]
fn the_empty_score_plot_shows_a_hint_and_the_full_score_range() {
    let mut harness = harness();
    harness.run_ok();
    harness.get_by_label("Scores appear once two joints are placed");
    let memory = egui_plot::PlotMemory::load(&harness.ctx, egui::Id::unique("score-distribution"))
        .expect("the score plot is drawn");
    let bounds = memory.bounds();
    let (min, max) = (bounds.min()[0], bounds.max()[0]);
    assert!(
        min <= 0.0 && (90.0..100.0).contains(&max),
        "x from {min} to {max}"
    );
    // With scores, the hint goes.
    place_first(&mut harness, 2);
    settle(&mut harness);
    assert!(
        harness
            .query_by_label("Scores appear once two joints are placed")
            .is_none()
    );
}

/// The largest distance between two sets of ten joints, metres.
fn largest_joint_distance(a: &[glam::Vec3; JOINT_COUNT], b: &[glam::Vec3; JOINT_COUNT]) -> f32 {
    a.iter()
        .zip(b.iter())
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}

/// The mean distance of an overlay's joints to the sketch's placed ones, canvas units.
fn overlay_error(overlay: &[Vec2; JOINT_COUNT], sketch: &kamae_core::Sketch) -> f32 {
    let distances: Vec<f32> = sketch
        .iter()
        .zip(overlay.iter())
        .filter_map(|(s, o)| s.map(|s| s.distance(*o)))
        .collect();
    distances.iter().sum::<f32>() / distances.len() as f32
}

#[test]
fn follow_drawing_is_on_by_default_and_survives_a_restart() {
    let dir = temp_dir("follow-state");
    let path = dir.join("state.json");
    let mut first = config();
    first.state_path = Some(path.clone());
    let mut harness = harness_of(app_with(first));
    harness.run_ok();
    assert!(
        harness.state().settings.search.follow_drawing,
        "on by default"
    );
    harness.get_by_label("Follow drawing").click();
    harness.run_ok();
    assert!(!harness.state().settings.search.follow_drawing);
    harness.state_mut().save_state_now();
    drop(harness);

    let mut second = config();
    second.state_path = Some(path.clone());
    assert!(!app_with(second).settings.search.follow_drawing, "kept off");

    // A state file from before the setting existed loads, with the setting on.
    let old = br#"{"version": 1, "sketch": [null, null, null, null, null, null, null, null,
        null, null], "settings": {"search": {"result_count": 24, "tolerance": 0.0,
        "rerank": true, "mirrored": false}}}"#;
    std::fs::write(&path, old).expect("write");
    let mut third = config();
    third.state_path = Some(path.clone());
    let app = app_with(third);
    assert_eq!(
        app.settings.search.result_count, 24,
        "the old file was read"
    );
    assert!(app.settings.search.follow_drawing);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_follow_drawing_the_first_results_are_bent_into_the_sketch() {
    // Tall enough that the eleventh card is on screen.
    let mut harness = harness_sized(1280.0, 1500.0);
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    let (first, refinement, stored) = {
        let app = harness.state();
        let hits = &app.search.result().hits;
        assert!(hits.len() > kamae_core::refine::REFINED_RESULT_COUNT);
        assert_eq!(
            app.search.refinements().len(),
            kamae_core::refine::REFINED_RESULT_COUNT
        );
        let first = hits[0];
        let refinement = app.search.refinement(first.pose).expect("refined").clone();
        let stored = stored_joints(app, first.pose);
        (first, refinement, stored)
    };
    // The drawing is no stored pose: the best match was bent toward it.
    assert!(
        refinement.not_refined.is_none(),
        "{:?}",
        refinement.not_refined
    );
    assert!(largest_joint_distance(&refinement.pose.joints, &stored) > 0.005);
    let bent = format!("bent {}°", refinement.pose.max_change_deg.round() as i32);
    let card = harness.get_by_label_contains("Result 1: score");
    let label = card.accesskit_node().label().unwrap_or_default().to_owned();
    assert!(label.contains(&bent), "{label}");
    // Past the first ten, the results are shown as captured and say so.
    let eleventh = harness.get_by_label_contains("Result 11: score");
    let label = eleventh
        .accesskit_node()
        .label()
        .unwrap_or_default()
        .to_owned();
    assert!(label.contains("as captured"), "{label}");
    assert!(!label.contains("bent"), "{label}");

    // The 3D view shows the refined pose, says how far it was bent, and lays it over the
    // sketch through the refinement's fit, closer than the captured pose lies.
    open_first_result(&mut harness);
    let app = harness.state();
    let viewer = app.viewer.shown.as_ref().expect("open");
    assert_eq!(viewer.pose, first.pose);
    assert_eq!(viewer.joints, refinement.pose.joints);
    assert!(largest_joint_distance(&viewer.joints, &stored) > 0.005);
    assert!(
        harness.query_by_label(&bent).is_some(),
        "the 3D view says {bent}"
    );
    let sketch = app.viewer.sketch_as_matched(app.sketch.model.joints());
    let overlay = app.viewer.match_overlay(&sketch).expect("an overlay");
    let camera = viewer.start.camera();
    let captured =
        kamae_core::align::overlay_on_sketch(&stored.map(|j| camera.project(j)), &sketch).0;
    assert!(
        overlay_error(&overlay, &sketch) < overlay_error(&captured, &sketch),
        "the refined overlay lies closer to the sketch"
    );
}

#[test]
fn with_follow_drawing_off_the_results_are_shown_as_captured() {
    let mut harness = harness();
    harness.run_ok();
    harness.get_by_label("Follow drawing").click();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    let app = harness.state();
    assert!(app.search.refinements().is_empty());
    let first = app.search.result().hits[0];
    let stored = stored_joints(app, first.pose);
    let label = harness
        .get_by_label_contains("Result 1: score")
        .accesskit_node()
        .label()
        .unwrap_or_default()
        .to_owned();
    assert!(
        !label.contains("bent") && !label.contains("as captured"),
        "{label}"
    );
    open_first_result(&mut harness);
    let viewer = harness.state().viewer.shown.as_ref().expect("open").clone();
    assert_eq!(viewer.joints, stored);
    assert!(viewer.refinement.is_none());

    // On again, the search runs again and the open 3D view follows the drawing.
    let searches = harness.state().search.count();
    harness.get_by_label("Follow drawing").click();
    settle(&mut harness);
    let app = harness.state();
    assert!(app.search.count() > searches, "toggling re-ran the search");
    let viewer = app.viewer.shown.as_ref().expect("still open");
    let refined = app.search.refinement(viewer.pose).expect("refined").clone();
    assert_eq!(viewer.joints, refined.pose.joints);
    assert!(largest_joint_distance(&viewer.joints, &stored) > 0.005);
}

#[test]
fn the_selected_result_follows_the_drawing_after_the_search_stops_ranking_it() {
    let mut harness = harness();
    harness.state_mut().settings.search.result_count = 3;
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    harness.get_by_label_contains("Result 3: score").click();
    settle(&mut harness);
    let pose = harness.state().viewer.shown.as_ref().expect("open").pose;
    // Move joints, one after another, until the three results no longer hold the pose.
    let moves = [
        (3, (150.0, -260.0)),
        (5, (-160.0, -40.0)),
        (9, (160.0, 60.0)),
        (7, (-170.0, 90.0)),
    ];
    let mut unranked = false;
    for (joint, to) in moves {
        let from = screen(&harness, FIGURE[joint]);
        let to = screen(&harness, to);
        drag(&mut harness, from, to, 12);
        settle(&mut harness);
        if harness.state().search.position(pose).is_none() {
            unranked = true;
            break;
        }
    }
    assert!(unranked, "pose {pose} stayed among the results");
    let app = harness.state();
    let viewer = app.viewer.shown.as_ref().expect("the 3D view stays open");
    assert_eq!(viewer.pose, pose, "and keeps the selected pose");
    let pinned = app
        .search
        .pinned_answer(pose)
        .expect("the answer fitted and refined the unranked pose");
    // Its camera was fitted to the new sketch, and it is bent into it.
    assert_eq!(viewer.start, pinned.view);
    let refinement = pinned.refinement.as_ref().expect("Follow drawing is on");
    assert_eq!(viewer.refinement.as_ref(), Some(refinement));
    let expected = kamae_core::refine::refine_stored(
        app.library.database(),
        pose,
        pinned.view,
        viewer.mirrored,
        app.sketch.model.joints(),
        &kamae_core::refine::RefineOptions::default(),
    );
    assert_eq!(
        expected.as_ref(),
        Some(refinement),
        "refined against the newest sketch"
    );
}

/// The BVH files in `dir`.
fn bvh_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("listing")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    files.sort();
    files
}

/// A BVH file's frame count, after checking that it has a hierarchy, a root and a motion of
/// as many lines as it says, each with as many numbers as the hierarchy has channels.
fn bvh_frames(text: &str) -> usize {
    assert!(text.starts_with("HIERARCHY\nROOT "), "{}", &text[..40]);
    let (hierarchy, motion) = text.split_once("\nMOTION\n").expect("a MOTION section");
    let channels: usize = hierarchy
        .lines()
        .filter_map(|l| l.trim().strip_prefix("CHANNELS "))
        .map(|l| {
            l.split_whitespace()
                .next()
                .and_then(|n| n.parse::<usize>().ok())
        })
        .map(|n| n.expect("a channel count"))
        .sum();
    let mut lines = motion.lines();
    let frames: usize = lines
        .next()
        .and_then(|l| l.strip_prefix("Frames: "))
        .and_then(|n| n.trim().parse().ok())
        .expect("Frames:");
    let frame_time: f64 = lines
        .next()
        .and_then(|l| l.strip_prefix("Frame Time: "))
        .and_then(|n| n.trim().parse().ok())
        .expect("Frame Time:");
    assert!(frame_time > 0.0);
    let rows: Vec<&str> = lines.filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(rows.len(), frames);
    for row in rows {
        let values: Vec<f64> = row
            .split_whitespace()
            .map(|v| v.parse().expect("a number"))
            .collect();
        assert_eq!(values.len(), channels);
        assert!(values.iter().all(|v| v.is_finite()));
    }
    frames
}

/// Opens the Export menu and saves through `item` and the file dialog's "Save".
fn export_through_dialog(harness: &mut Harness<'_, KamaeApp>, item: &str) {
    harness.get_by_label("Export").click();
    harness.run_ok();
    harness.get_by_label(item).click();
    harness.run_ok();
    harness.get_by_label("Save").click();
    settle(harness);
}

#[test]
fn bvh_exports_write_the_pose_as_shown_and_the_clip_as_captured() {
    let dir = temp_dir("export-bvh");
    let mut harness = harness();
    harness.state_mut().settings.last_folder = Some(dir.clone());
    harness.run_ok();
    sketch_and_open_first_result(&mut harness);
    let viewer = harness.state().viewer.shown.clone().expect("open");
    let pose = viewer.pose;
    let refined = viewer.refined().expect("shown refined").clone();
    let db = default_db();

    // The pose as shown: refined, one frame, the file the core writes for the refined channels.
    export_through_dialog(&mut harness, "Save pose as BVH…");
    let files = bvh_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    assert_eq!(
        files[0].file_name().and_then(|n| n.to_str()),
        Some(kamae_app::export::export_file_name(&db, pose, "bvh").as_str())
    );
    let text = std::fs::read_to_string(&files[0]).expect("read");
    assert_eq!(bvh_frames(&text), 1);
    let bent = kamae_core::bvh::export_pose(&db, pose, Some(&refined.channels)).expect("bvh");
    let captured = kamae_core::bvh::export_pose(&db, pose, None).expect("bvh");
    assert!(text == bent.text, "the file is the refined pose's export");
    // Its joints land where the 3D view draws them.
    assert!(largest_joint_distance(&bent.joints[0], &viewer.joints) < 1e-4);
    let motion = |t: &str| t.split_once("MOTION").map(|(_, m)| m.to_owned());
    assert_ne!(
        motion(&text),
        motion(&captured.text),
        "the bent pose is exported"
    );
    std::fs::remove_file(&files[0]).expect("remove");

    // The menu says a clip is as captured, and offers its length.
    harness.get_by_label("Export").click();
    harness.run_ok();
    harness.get_by_label(kamae_app::panels::viewer_panel::CLIP_AS_CAPTURED_NOTE);
    harness.get_by_label("1 s").click();
    harness.run_ok();
    assert_eq!(harness.state().settings.clip_seconds, 1.0);
    harness.key_press(Key::Escape);
    harness.run_ok();
    export_through_dialog(&mut harness, "Save clip as BVH…");
    let files = bvh_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().and_then(|n| n.to_str()).unwrap_or("");
    assert!(name.ends_with("-clip1s.bvh"), "{name}");
    let text = std::fs::read_to_string(&files[0]).expect("read");
    let clip = db.clip_around(pose, 1.0).expect("a clip");
    assert!(clip.ids.len() > 1);
    assert_eq!(bvh_frames(&text), clip.ids.len());
    let clip_export = kamae_core::bvh::export_clip(&db, pose, 1.0).expect("bvh");
    assert!(text == clip_export.text, "the file is the clip's export");
    let notices = harness.state().status.notices.all();
    assert!(
        notices.iter().any(|n| n.text.contains("as captured")
            && n.text.contains(&format!("{} frames", clip.ids.len()))),
        "{notices:?}"
    );

    // A file that cannot be written is an error that names it.
    let blocked = dir.join("a-file");
    std::fs::write(&blocked, b"x").expect("write");
    let bad = blocked.join("pose.bvh");
    let ctx = harness.ctx.clone();
    harness
        .state_mut()
        .apply(&ctx, Action::SaveBvh(bad.clone()));
    let last = harness
        .state()
        .status
        .notices
        .all()
        .last()
        .cloned()
        .expect("a notice");
    assert_eq!(last.severity, Severity::Error, "{last:?}");
    assert!(
        last.text.contains(&bad.display().to_string()),
        "{}",
        last.text
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Taps the scrubber's slider at `fraction` of its width.
fn scrub_to(harness: &mut Harness<'_, KamaeApp>, fraction: f32) {
    let rect = harness.get_by_label("Clip frame").rect();
    let x = rect.left() + rect.width() * fraction;
    tap(harness, egui::pos2(x, rect.center().y));
    harness.run_ok();
}

#[test]
fn the_scrubber_shows_the_frames_around_the_match_and_plays_them() {
    let mut harness = harness();
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    open_first_result(&mut harness);
    let db = default_db();
    let viewer = harness.state().viewer.shown.clone().expect("open");
    let pose = viewer.pose;
    let clip = harness
        .state()
        .viewer
        .scrubber
        .clip()
        .cloned()
        .expect("a clip");
    assert_eq!(
        clip,
        db.clip_around(pose, 2.0).expect("a clip"),
        "2 s either side"
    );
    assert_eq!(clip.ids[clip.centre], pose);
    assert!(harness.query_by_label_contains("0.00 s").is_some());
    let enabled = |h: &Harness<'_, KamaeApp>, label: &str| {
        !h.get_by_label(label).accesskit_node().is_disabled()
    };
    assert!(!enabled(&harness, "Back to match"), "at the match");
    assert!(!enabled(&harness, "Use this frame"));

    // Scrubbing to the start shows that frame, as captured, placed as the pose is.
    scrub_to(&mut harness, 0.0);
    let app = harness.state();
    assert_eq!(app.viewer.scrubber.frame(), 0);
    let shown = app.viewer.shown.as_ref().expect("open");
    assert_eq!(shown.pose, pose, "the selected result stays");
    assert_eq!(shown.frame_shown, Some(clip.ids[0]));
    let channels = db.channels(clip.ids[0]).expect("channels");
    let expected = kamae_core::render::Figure::of_channels(&db, pose, &channels).expect("figure");
    assert_eq!(shown.joints, expected.joints);
    assert!(largest_joint_distance(&shown.joints, &viewer.joints) > 0.01);
    assert!(shown.refined().is_none());
    let offset = -(clip.centre as f32) * clip.frame_time_s;
    let label = kamae_app::panels::scrubber::signed_seconds(offset);
    assert!(label.starts_with('−'), "{label}");
    let source_frame = db.pose(clip.ids[0]).expect("pose").frame;
    harness.get_by_label_contains(&format!("{label} · frame {source_frame} · as captured"));
    assert!(enabled(&harness, "Back to match"));
    assert!(enabled(&harness, "Use this frame"));
    // The exports of the pose are of the frame drawn, placed as drawn.
    let app = harness.state();
    let shown = app.viewer.shown.as_ref().expect("open");
    let bvh = kamae_app::export::pose_bvh(&db, shown).expect("bvh");
    assert_eq!(bvh.joints.len(), 1);
    assert!(largest_joint_distance(&bvh.joints[0], &shown.joints) < 1e-4);
    assert_eq!(app.viewer.pose_drawn(), Some(clip.ids[0]));
    // Back to the match shows the pose again, refined as before.
    harness.get_by_label("Back to match").click();
    harness.run_ok();
    let shown = harness.state().viewer.shown.clone().expect("open");
    assert_eq!(shown.frame_shown, None);
    assert_eq!(shown.joints, viewer.joints);

    // Play moves the figure on at the clip's frame time; Pause stops it and the repaints.
    let repaint_delay = |h: &Harness<'_, KamaeApp>| {
        h.output().viewport_output[&egui::ViewportId::ROOT].repaint_delay
    };
    assert!(repaint_delay(&harness) > Duration::from_secs(1), "idle");
    harness.get_by_label("Play").click();
    harness.run_ok();
    let started = harness.state().viewer.scrubber.frame();
    let mut shown_frames = Vec::new();
    let steps = 4;
    for _ in 0..steps {
        assert!(
            repaint_delay(&harness) <= Duration::from_secs_f32(clip.frame_time_s),
            "the next frame is asked for"
        );
        harness.step();
        shown_frames.push(
            harness
                .state()
                .viewer
                .shown
                .as_ref()
                .and_then(|v| v.frame_shown),
        );
    }
    let played = harness.state().viewer.scrubber.frame() - started;
    // kittest steps 0.25 s of input time a frame: five frames of 0.05 s each.
    let expected = (steps as f32 * 0.25 / clip.frame_time_s).round() as usize;
    assert!(
        played.abs_diff(expected) <= 1,
        "{played} frames in {steps} steps"
    );
    assert_eq!(
        shown_frames.last().copied().flatten(),
        Some(clip.ids[started + played])
    );
    assert!(
        shown_frames.windows(2).all(|w| w[0] != w[1]),
        "{shown_frames:?}"
    );
    harness.get_by_label("Pause").click();
    harness.run_ok();
    let paused = harness.state().viewer.scrubber.frame();
    assert!(!harness.state().viewer.scrubber.is_playing());
    assert!(
        repaint_delay(&harness) > Duration::from_secs(1),
        "no repaints once paused"
    );
    harness.step();
    harness.step();
    assert_eq!(harness.state().viewer.scrubber.frame(), paused);
}

#[test]
fn use_this_frame_selects_the_frame_fitted_and_refined() {
    let mut harness = harness();
    harness.state_mut().settings.search.result_count = 3;
    harness.run_ok();
    place_figure(&mut harness);
    settle(&mut harness);
    open_first_result(&mut harness);
    let match_pose = harness.state().viewer.pose().expect("open");
    let undo_before = harness.state().sketch.model.can_undo();
    let searches = harness.state().search.count();
    scrub_to(&mut harness, 0.0);
    let frame = harness
        .state()
        .viewer
        .shown
        .as_ref()
        .and_then(|v| v.frame_shown)
        .expect("a frame");
    assert!(
        harness.state().search.position(frame).is_none(),
        "not a result"
    );
    harness.get_by_label("Use this frame").click();
    settle(&mut harness);

    let app = harness.state();
    assert!(app.search.count() > searches, "the frame was asked for");
    let viewer = app.viewer.shown.as_ref().expect("open");
    assert_eq!(viewer.pose, frame, "the frame is the selected result");
    assert_ne!(viewer.pose, match_pose);
    assert_eq!(viewer.frame_shown, None);
    let pinned = app
        .search
        .pinned_answer(frame)
        .expect("fitted though not ranked");
    assert_eq!(viewer.start, pinned.view, "its camera fitted to the sketch");
    assert_eq!(viewer.view, pinned.view, "and the 3D view went there");
    let refinement = pinned.refinement.as_ref().expect("Follow drawing is on");
    assert_eq!(refinement.not_refined, None);
    assert_eq!(viewer.refinement.as_ref(), Some(refinement));
    assert_eq!(viewer.joints, refinement.pose.joints, "shown refined");
    assert!(largest_joint_distance(&viewer.joints, &stored_joints(app, frame)) > 0.005);
    let expected = kamae_core::refine::refine_stored(
        app.library.database(),
        frame,
        pinned.view,
        viewer.mirrored,
        app.sketch.model.joints(),
        &kamae_core::refine::RefineOptions::default(),
    );
    assert_eq!(expected.as_ref(), Some(refinement));
    // The scrubber is around the new selection now, and the sketch's undo is untouched, as
    // when a result is chosen.
    assert_eq!(app.viewer.scrubber.shown_pose(), Some(frame));
    assert_eq!(app.sketch.model.can_undo(), undo_before);

    // Without Follow drawing it is fitted and shown as captured.
    harness.get_by_label("Follow drawing").click();
    settle(&mut harness);
    let app = harness.state();
    let viewer = app.viewer.shown.as_ref().expect("open");
    assert_eq!(viewer.pose, frame);
    let pinned = app.search.pinned_answer(frame).expect("still fitted");
    assert!(pinned.refinement.is_none());
    assert!(viewer.refinement.is_none());
    assert_eq!(viewer.joints, stored_joints(app, frame));
}

// What a frame paints (an ignored measurement for BENCHMARKS.md), in this binary so that the
// app keeps one integration-test binary.
mod paint_stats;
