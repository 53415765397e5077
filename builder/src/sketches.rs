//! Realistic sketches for measuring search: stored poses projected from random views.
//!
//! A sketch is a database pose seen from a random camera (azimuth anywhere around the figure,
//! elevation from -40 to 40 degrees, a roll of up to 10 degrees either way, as a hand-drawn figure
//! is rarely upright), scaled to about 300 pixels a metre and placed on a canvas, keeping only the
//! joints asked for. The random views are not the database's views, so a search rarely finds
//! a perfect score, as with a real drawing.

use glam::Vec2;
use kamae_core::synthetic::SplitMix64;
use kamae_core::{Database, JOINT_COUNT, Joint, Sketch, View};

/// The joints an artist has placed after the first six steps of the app's input order: neck,
/// pelvis and both arms.
pub fn partial_six() -> [Joint; 6] {
    let mut joints = [Joint::Neck; 6];
    joints.copy_from_slice(&kamae_core::INPUT_ORDER[..6]);
    joints
}

/// `count` sketches of random poses of `db` from random views, with only `joints` placed;
/// reproducible from `seed`. Empty when the database has no poses.
pub fn realistic_sketches(db: &Database, count: usize, joints: &[Joint], seed: u64) -> Vec<Sketch> {
    let mut rng = SplitMix64::new(seed);
    let poses = db.pose_count() as u64;
    if poses == 0 {
        return Vec::new();
    }
    (0..count)
        .filter_map(|_| {
            let pose = db.pose(rng.below(poses) as u32)?;
            let view = View::new(rng.range(0.0, 360.0), rng.range(-40.0, 40.0))
                .with_roll(rng.range(-10.0, 10.0));
            let camera = view.camera();
            let mut sketch: Sketch = [None; JOINT_COUNT];
            for j in joints {
                let p = camera.project(pose.joints[j.index()]);
                sketch[j.index()] = Some(p * 300.0 + Vec2::new(400.0, 300.0));
            }
            Some(sketch)
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn sketches_are_reproducible_and_partial() {
        let db = kamae_core::synthetic::random_database(30, 1);
        let a = realistic_sketches(&db, 10, &partial_six(), 3);
        assert_eq!(a, realistic_sketches(&db, 10, &partial_six(), 3));
        assert_eq!(a.len(), 10);
        for s in &a {
            assert_eq!(s.iter().flatten().count(), 6);
            assert!(s[Joint::LeftKnee.index()].is_none());
        }
        let full = realistic_sketches(&db, 4, &Joint::ALL, 3);
        assert!(full.iter().all(|s| s.iter().all(Option::is_some)));
    }
}
