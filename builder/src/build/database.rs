//! Step 6 of a build, **database**: the [`Database`] (forward kinematics, facing, features,
//! quantisation), and with a dedup threshold the paper's greedy dedup ([`crate::dedup`]) over
//! its features and a second build with only the kept ones.

use super::assemble::Assembled;
use super::metadata::MetaTemplate;
use super::progress::Progress;
use super::{BuildOptions, BuildReport};
use anyhow::{Context, Result, bail};
use kamae_core::Database;
use std::time::Instant;

/// Step 6 of a build: builds the database from the assembled poses, deduplicated when the
/// options ask for it. Records the times and the features kept in `report`.
pub(super) fn build_and_dedup(
    options: &BuildOptions,
    meta: &MetaTemplate,
    assembled: Assembled,
    progress: &Progress,
    report: &mut BuildReport,
) -> Result<Database> {
    let db_started = Instant::now();
    let spinner = progress.spinner("building database");
    let db = Database::new(
        meta.meta(report.features_total),
        options.views.clone(),
        assembled.skeletons.clone(),
        assembled.trials.clone(),
        &assembled.poses,
        None,
    )
    .context("cannot build the database")?;
    spinner.finish_and_clear();
    report.timings.database = db_started.elapsed();
    let db = match options.dedup_threshold {
        None => db,
        Some(threshold) => {
            let dedup_started = Instant::now();
            let db = dedup_and_rebuild(db, threshold, options, meta, assembled, progress, report)?;
            report.timings.dedup = dedup_started.elapsed();
            db
        }
    };
    report.features_kept = db.feature_count();
    report.poses_with_features = (0..db.pose_count())
        .filter(|&p| !db.index().pose_features(p).is_empty())
        .count();
    Ok(db)
}

/// Runs the greedy dedup over the features of `db` (every pose from every view) and builds the
/// database again with only the features it keeps. `db` is dropped before the rebuild, so the
/// two never take memory at once.
fn dedup_and_rebuild(
    db: Database,
    threshold: u32,
    options: &BuildOptions,
    meta: &MetaTemplate,
    assembled: Assembled,
    progress: &Progress,
    report: &BuildReport,
) -> Result<Database> {
    let index = db.index();
    let features: Vec<kamae_core::Feature> =
        (0..index.len()).filter_map(|i| index.feature(i)).collect();
    if features.len() != report.features_total {
        bail!(
            "internal error: {} features indexed, {} expected",
            features.len(),
            report.features_total
        );
    }
    drop(db);
    let bar = progress.bar(features.len() as u64, "dedup", false);
    let kept = crate::dedup::greedy_dedup(&features, threshold, &|done| {
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let kept_count = kept.iter().filter(|&&k| k).count();
    let spinner = progress.spinner("rebuilding");
    let db = Database::new(
        meta.meta(kept_count),
        options.views.clone(),
        assembled.skeletons,
        assembled.trials,
        &assembled.poses,
        Some(&kept),
    )
    .context("cannot build the deduplicated database")?;
    spinner.finish_and_clear();
    Ok(db)
}
