//! `kamae-builder build`: motion-capture folders into a pose database.
//!
//! # Steps
//! [`build_database`] runs these steps, each in its own module:
//! 0. **Check the options** and read the **reference files** (the trial index and the manifest,
//!    when given).
//! 1. **Find trials** ([`discover`]): every `SUBJECT_TRIAL.amc` under the input folders whose
//!    subject's skeleton `SUBJECT.asf` sits beside it (the CMU layout `subjects/NN/NN.asf` +
//!    `NN_MM.amc`, or any other with the same rule). Other `.amc` files are skipped with a
//!    reason. Hidden files and folders are ignored. Every `.bvh` file is a trial too, with its
//!    own skeleton ([`discover_bvh`]): `SUBJECT_TRIAL.bvh` (letters and digits either side of
//!    one `_`, as CMU names them) is subject `SUBJECT`, trial `TRIAL`; any other `NAME.bvh` is
//!    subject `NAME`, trial `01`. Trials of both kinds are taken in one sorted order: subjects
//!    and trials by number (`2` before `10`), then by input folder and path; a trial id met a
//!    second time (`10_01.amc` and `10_01.bvh`) is skipped with the reason.
//! 2. **Read** skeletons and motions on every core (rayon), and **sample** every `stride`-th
//!    frame of each motion: the 1st, the (1 + stride)-th, ... A broken file is reported and its
//!    trials skipped (with `strict`, it is an error). BVH files are imported by
//!    [`crate::bvh::import`] with [`BuildOptions::bvh`] (joint map, units, up axis, leading
//!    T-pose); a dropped T-pose frame is listed in the report, and sampling starts at the first
//!    frame kept. The `NAME.json` beside `NAME.bvh`, when there is one, gives the trial's texts
//!    (`description`, `licence`, `attribution`, `source`; all optional).
//! 3. **Check the manifest**, when one is given: every ASF/AMC file against its row (size,
//!    frames and SHA-256). BVH files are not checked.
//! 4. **Assemble** the skeletons, trials and poses of the trials read, in order.
//! 5. **Metadata**: the texts and build notes stored in the database.
//! 6. **Database**: build the [`Database`] (forward kinematics, facing, features,
//!    quantisation), and with a dedup threshold run the paper's greedy dedup
//!    ([`crate::dedup`]) over its features and build it again with only the kept ones.
//!
//! The result depends only on the inputs and the options, never on the thread count or the
//! machine: the same input gives the same bytes.

mod assemble;
mod database;
mod find;
mod manifest;
mod metadata;
mod options;
mod progress;
mod read;
mod reference;
mod report;

use anyhow::{Context, Result, bail};
use kamae_core::Database;
use kamae_core::display::thousands;
use metadata::MetaTemplate;
use progress::Progress;
use reference::ReferenceFiles;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use find::{BvhFile, Skipped, TrialFile, discover, discover_bvh};
pub use manifest::ManifestReport;
pub use options::{BuildOptions, MetaTexts, parse_view_set};
pub use report::{BuildReport, Timings, every_nth_frame};

/// Fails, before the database is made (its forward kinematics and features are most of a
/// build), when the sampled poses would have more features than a database may hold
/// ([`kamae_core::db::MAX_FEATURES`]), naming the count and the smallest stride that fits.
fn check_feature_count(assembled: &assemble::Assembled, options: &BuildOptions) -> Result<()> {
    let views = options.views.len() as u64;
    let features = assembled.poses.len() as u64 * views;
    let max = kamae_core::db::MAX_FEATURES;
    if features <= max {
        return Ok(());
    }
    // Poses at stride s: frames 1, 1 + s, ... of every trial (an upper bound for BVH files
    // that lose a T-pose frame).
    let poses_at = |stride: u64| -> u64 {
        assembled
            .trials
            .iter()
            .map(|t| u64::from(t.frame_count).div_ceil(stride))
            .sum()
    };
    // Past the longest trial every trial gives one pose: no larger stride can fit better.
    let longest = assembled
        .trials
        .iter()
        .map(|t| u64::from(t.frame_count))
        .max()
        .unwrap_or(0);
    let fits =
        (u64::from(options.stride) + 1..=longest.max(1)).find(|&s| poses_at(s) * views <= max);
    let advice = match fits {
        Some(s) => format!(
            "; --stride {s} is the densest sampling that fits ({} poses)",
            thousands(poses_at(s))
        ),
        None => String::new(),
    };
    bail!(
        "{} poses x {views} views = {} features is more than a database may hold ({}){advice}",
        thousands(assembled.poses.len() as u64),
        thousands(features),
        thousands(max)
    )
}

/// Builds the database described by `options`, and the summary of what was done.
pub fn build_database(options: &BuildOptions) -> Result<(Database, BuildReport)> {
    let started = Instant::now();
    options::check_options(options)?;
    let progress = Progress {
        enabled: options.progress,
    };
    let mut report = BuildReport {
        stride: options.stride,
        dedup_threshold: options.dedup_threshold,
        views: options.views.len(),
        ..BuildReport::default()
    };
    let references = ReferenceFiles::read(options)?;

    let mut found = find::find_trials(options)?;
    report.trials_found = found.order.len();
    report.skipped = std::mem::take(&mut found.skipped);
    report.timings.discover = started.elapsed();

    let read_started = Instant::now();
    let reads = read::read_all(
        &found.trials,
        options.stride,
        references.wants_digests(),
        &progress,
    );
    let bvh_reads = read::read_all_bvh(&found.bvh, options.stride, &options.bvh, &progress);
    report.manifest = references
        .manifest
        .as_ref()
        .map(|m| manifest::check_manifest(m, &found.trials, &reads));
    let assembled = assemble::assemble(
        &found,
        reads,
        bvh_reads,
        references.index.as_ref(),
        options,
        &mut report,
    )?;
    report.timings.read = read_started.elapsed();
    assemble::check_usable(&report, options.strict)?;
    check_feature_count(&assembled, options)?;

    let meta = MetaTemplate::new(options, &references, &assembled, &mut report);
    let db = database::build_and_dedup(options, &meta, assembled, &progress, &mut report)?;
    report.timings.total = started.elapsed();
    Ok((db, report))
}

/// Builds and writes the database to `output` atomically, first removing temporary files that
/// an interrupted earlier run left beside it. Returns the summary and the number of stale
/// temporary files removed.
pub fn build_to_file(options: &BuildOptions, output: &Path) -> Result<(BuildReport, usize)> {
    let folder = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !folder.is_dir() {
        bail!(
            "cannot write {}: the folder {} does not exist",
            output.display(),
            folder.display()
        );
    }
    let removed = kamae_core::fsutil::remove_stale_temp_files(output).with_context(|| {
        format!(
            "cannot look for stale temporary files in {}",
            folder.display()
        )
    })?;
    let (db, mut report) = build_database(options)?;
    let started = Instant::now();
    let spinner = Progress {
        enabled: options.progress,
    }
    .spinner("writing");
    db.save(output)
        .with_context(|| format!("cannot write the database {}", output.display()))?;
    spinner.finish_and_clear();
    report.timings.total += started.elapsed();
    Ok((report, removed))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use kamae_core::ViewSet;
    use kamae_core::db::{NewPose, Trial};

    /// Ten trials of 4,000 frames sampled at every frame.
    fn assembled() -> assemble::Assembled {
        assemble::Assembled {
            skeletons: Vec::new(),
            trials: vec![
                Trial {
                    frame_count: 4000,
                    ..Trial::default()
                };
                10
            ],
            poses: vec![
                NewPose {
                    trial: 0,
                    frame: 1,
                    channels: Vec::new(),
                };
                40_000
            ],
            subject_count: 1,
        }
    }

    #[test]
    fn too_many_features_fail_before_the_database_with_the_stride_that_fits() {
        let mut options = BuildOptions::new(vec![PathBuf::from("in")]);
        options.stride = 1;
        // 40,000 poses x 1,080 views = 43,200,000 features: over 2^25 = 33,554,432.
        options.views = ViewSet::grid(360, &[0.0, 30.0, -30.0]);
        let error = check_feature_count(&assembled(), &options)
            .unwrap_err()
            .to_string();
        assert_eq!(
            error,
            "40,000 poses x 1080 views = 43,200,000 features is more than a database may hold \
             (33,554,432); --stride 2 is the densest sampling that fits (20,000 poses)"
        );
        // The paper's 24 views fit at every frame.
        options.views = ViewSet::paper();
        assert!(check_feature_count(&assembled(), &options).is_ok());
    }
}
