//! Cross-crate integration tests for Kamae live in `tests/integration.rs`; this library only
//! holds helpers they share.

use glam::Vec2;
use kamae_core::{Database, JOINT_COUNT, Sketch, View};

/// The sketch a user would draw if they traced pose `pose` of `db` from `view` exactly, with the
/// first `placed` joints of the app's input order.
pub fn traced_sketch(db: &Database, pose: u32, view: &View, placed: usize) -> Sketch {
    let mut sketch: Sketch = [None; JOINT_COUNT];
    let Some(p) = db.pose(pose) else {
        return sketch;
    };
    let camera = view.camera();
    for joint in kamae_core::INPUT_ORDER.iter().take(placed) {
        let s: Vec2 = camera.project(p.joints[joint.index()]);
        sketch[joint.index()] = Some(s);
    }
    sketch
}
