//! The databases an evaluation derives from the one it is given: a subset of the trials
//! (held out), the paper's dedup, another view set.

use kamae_core::db::{Database, NewPose};

/// A database with only the poses of trials for which `keep` is true (trial ids stay the same,
/// so query poses keep naming their trials), optionally with the paper's dedup applied.
pub fn subset_database(
    db: &Database,
    keep: &dyn Fn(u16) -> bool,
    dedup_threshold: Option<u32>,
) -> Result<Database, kamae_core::db::DbError> {
    let mut poses = Vec::new();
    for id in 0..db.pose_count() as u32 {
        let Some(pose) = db.pose(id) else { continue };
        let trial = db
            .trials()
            .iter()
            .position(|t| std::ptr::eq(t, pose.trial))
            .unwrap_or(0) as u16;
        if !keep(trial) {
            continue;
        }
        let Some(channels) = db.channels(id) else {
            continue;
        };
        poses.push(NewPose {
            trial,
            frame: pose.frame,
            channels,
        });
    }
    let mut meta = db.meta().clone();
    meta.build.dedup_threshold = dedup_threshold;
    let full = Database::new(
        meta.clone(),
        db.views().clone(),
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        None,
    )?;
    let Some(threshold) = dedup_threshold else {
        return Ok(full);
    };
    let features: Vec<kamae_core::Feature> = (0..full.feature_count())
        .filter_map(|i| full.index().feature(i))
        .collect();
    let kept = crate::dedup::greedy_dedup(&features, threshold, &|_| {});
    Database::new(
        meta,
        db.views().clone(),
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        Some(&kept),
    )
}

/// The same database with another view set.
pub fn with_views(
    db: &Database,
    views: kamae_core::ViewSet,
) -> Result<Database, kamae_core::db::DbError> {
    let mut poses = Vec::with_capacity(db.pose_count());
    for id in 0..db.pose_count() as u32 {
        let (Some(pose), Some(channels)) = (db.pose(id), db.channels(id)) else {
            continue;
        };
        let trial = db
            .trials()
            .iter()
            .position(|t| std::ptr::eq(t, pose.trial))
            .unwrap_or(0) as u16;
        poses.push(NewPose {
            trial,
            frame: pose.frame,
            channels,
        });
    }
    Database::new(
        db.meta().clone(),
        views,
        db.skeletons().to_vec(),
        db.trials().to_vec(),
        &poses,
        None,
    )
}
