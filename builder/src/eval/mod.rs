//! Retrieval quality, measured the way an artist draws: `kamae-builder eval`.
//!
//! # The protocol
//! * A query starts from a pose of a source trial at **any** frame (not only the sampled ones),
//!   turned to face +z like the database's poses.
//! * It is drawn from a random camera: azimuth uniform over 360 degrees, elevation uniform in
//!   ±30, roll uniform in ±10.
//! * Each bone of the stick figure is lengthened or shortened by a factor uniform in
//!   [0.85, 1.15] (children move with their parent joint), then the figure is projected and
//!   scaled to about 200 pixels of torso.
//! * Each joint is jittered by a Gaussian offset with a standard deviation of 0, 2 or 5 % of the
//!   sketch's torso length per axis.
//! * Partial input keeps the first 4, 6, 8 or 10 joints of the app's input order.
//!
//! A **3D hit at k**: one of the top k distinct poses is within 0.1 of the query's 3D pose (mean
//! distance over the ten joints after the best rotation, uniform scale and translation, no
//! reflection; the query's neck-pelvis length is the unit). A **2D hit at k**: one of the top k,
//! drawn from its returned view and laid over the sketch by the best similarity transform, is
//! within 0.1 of the sketch (mean over the placed joints, the sketch's torso as the unit). The
//! **3D oracle** is the share of queries for which some searchable stored pose is within 0.1 in
//! 3D; the **2D oracle** the share for which some searchable stored pose, from some view, is
//! within 0.1 of the sketch in 2D ([`oracle_2d_hit`]). No ranking can pass either. The **2D
//! ceiling** is the share for which the query's own pose, at its fitted view, is.
//!
//! *In-database* queries come from the trials the database was built from; *held-out* queries
//! come from trials left out of a database built without them.
//!
//! # Layout
//! This module holds the protocol's constants and [`run`], which reads the source trials, derives
//! the databases and scores every method. `simulate` draws the query sketches, `metrics` scores
//! them (errors, hit counts and the oracles), `methods` lists the rankings compared, `derive`
//! makes the derived databases and `report` writes the Markdown. Their public items are
//! re-exported here.

mod derive;
mod methods;
mod metrics;
mod report;
mod simulate;

pub use derive::{subset_database, with_views};
pub use methods::{Method, REFINED_RESULTS, Ranked, RefinedStats, methods, refine_sweep, retrieve};
pub use metrics::{
    Cell, Oracle2d, RefineTally, error_2d, error_3d, evaluate, oracle_2d, oracle_2d_hit,
    oracle_hit, searchable, searchable_count,
};
pub use report::report;
pub use simulate::{
    Drawing, QueryPose, query_sketch, random_view, sample_query_poses, simulate_sketch,
};

use crate::acclaim::Motion;
use anyhow::Context;
use kamae_core::db::Database;
use kamae_core::fit::RerankOptions;
use kamae_core::skeleton::Skeleton;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

/// The threshold of a hit, in torso lengths.
pub const HIT_THRESHOLD: f32 = 0.1;
/// The k of the reported Hit@k.
pub const KS: [usize; 3] = [1, 10, 20];
/// Jitter levels, as fractions of the torso length.
pub const JITTERS: [f32; 3] = [0.0, 0.02, 0.05];
/// Joint counts of partial input.
pub const JOINT_COUNTS: [usize; 4] = [4, 6, 8, 10];
/// Largest relative change of a drawn bone's length.
pub const BONE_CHANGE: f32 = 0.15;
/// Torso length of a simulated sketch, pixels.
pub const SKETCH_TORSO_PX: f32 = 200.0;

/// Settings of a whole evaluation run.
#[derive(Clone, Debug)]
pub struct EvalConfig {
    /// Folders with the source trials (as given to `build`).
    pub inputs: Vec<std::path::PathBuf>,
    /// Query poses per setting.
    pub queries: usize,
    /// Seed of everything random.
    pub seed: u64,
    /// Every n-th trial (in sorted order) is held out for the held-out setting.
    pub held_out_every: usize,
    /// Also evaluate a denser view set (slower).
    pub dense_views: bool,
    /// Add the refinement's sweep of its settings, one at a time ([`refine_sweep`]).
    pub refine_sweep: bool,
    /// Score only the methods whose label contains this text (all when empty).
    pub only_methods: String,
    /// Largest relative change of a drawn bone's length ([`BONE_CHANGE`] in the protocol; 0
    /// draws every bone at its true length, to see what the distortion costs).
    pub bone_change: f32,
}

/// One row of the report.
#[derive(Clone, Debug)]
pub struct Row {
    /// Method label.
    pub method: String,
    /// "in-database" or "held-out".
    pub setting: &'static str,
    /// Poses and features of the database used.
    pub db_size: (usize, usize),
    /// Cells by (jitter, joints).
    pub cells: Vec<((f32, usize), Cell)>,
}

/// Runs the evaluation on `db` (built from `config.inputs`) and returns the rows: every method
/// of [`methods`] in both settings, then (when asked) the product's method on a denser view set.
pub fn run(db: &Database, config: &EvalConfig, log: &dyn Fn(&str)) -> anyhow::Result<Vec<Row>> {
    let sources = read_sources(db, &config.inputs)?;
    log(&format!("read {} source trials", sources.len()));
    let every = config.held_out_every.max(2);
    let held_out = |t: u16| (t as usize) % every == every - 1;
    let refs = |filter: &dyn Fn(u16) -> bool| -> Vec<(u16, &Skeleton, &Motion)> {
        sources
            .iter()
            .filter(|s| filter(s.trial))
            .map(|s| (s.trial, &s.skeleton, &s.motion))
            .collect()
    };
    let in_db_poses = sample_query_poses(&refs(&|_| true), config.queries, config.seed);
    let held_poses = sample_query_poses(&refs(&held_out), config.queries, config.seed ^ 0xface);
    let derived = derive_databases(db, &held_out, log)?;
    let [in_db_full, in_db_paper, held_full, held_paper] = judge(
        [
            (db, in_db_poses.as_slice()),
            (&derived.paper, in_db_poses.as_slice()),
            (&derived.held, held_poses.as_slice()),
            (&derived.held_paper, held_poses.as_slice()),
        ],
        config.seed,
        config.bone_change,
        log,
    );
    let settings = [
        Setting {
            name: "in-database",
            full: in_db_full,
            paper: in_db_paper,
        },
        Setting {
            name: "held-out",
            full: held_full,
            paper: held_paper,
        },
    ];
    let mut rows = Vec::new();
    let mut compared = methods();
    if config.refine_sweep {
        compared.extend(refine_sweep());
    }
    compared.retain(|(m, _)| m.name.contains(&config.only_methods));
    for (method, paper) in compared {
        for setting in &settings {
            let judged = if paper { &setting.paper } else { &setting.full };
            rows.push(score_method(&method, setting.name, judged, config, log));
        }
    }
    if config.dense_views {
        rows.push(dense_views_row(db, &settings[0].full, config)?);
    }
    Ok(rows)
}

/// A source trial of the database, read again from the input.
struct Source {
    /// Its index in the database.
    trial: u16,
    skeleton: Skeleton,
    /// Every frame, not only the sampled ones.
    motion: Motion,
}

/// Reads the source motion of every trial of `db` from `inputs`, in parallel.
fn read_sources(db: &Database, inputs: &[PathBuf]) -> anyhow::Result<Vec<Source>> {
    let (files, _) = crate::build::discover(inputs)?;
    let by_key: HashMap<(String, String), &crate::build::TrialFile> = files
        .iter()
        .map(|f| ((f.subject.clone(), f.trial.clone()), f))
        .collect();
    db.trials()
        .par_iter()
        .enumerate()
        .map(|(i, t)| -> anyhow::Result<_> {
            let file = by_key
                .get(&(t.subject.clone(), t.trial.clone()))
                .with_context(|| {
                    format!(
                        "trial {}_{} of the database is not in the input",
                        t.subject, t.trial
                    )
                })?;
            let asf = crate::acclaim::read_asf(&file.asf)?;
            let motion = crate::acclaim::read_amc(&file.amc, &asf)?;
            Ok(Source {
                trial: i as u16,
                skeleton: asf.skeleton,
                motion,
            })
        })
        .collect()
}

/// The databases derived from the one given.
struct Derived {
    /// Every trial, the paper's dedup at 80.
    paper: Database,
    /// Without the held-out trials.
    held: Database,
    /// Without the held-out trials, the paper's dedup at 80.
    held_paper: Database,
}

/// Derives the paper's database and the held-out ones from `db`.
fn derive_databases(
    db: &Database,
    held_out: &dyn Fn(u16) -> bool,
    log: &dyn Fn(&str),
) -> anyhow::Result<Derived> {
    let start = Instant::now();
    let derived = Derived {
        paper: subset_database(db, &|_| true, Some(80))?,
        held: subset_database(db, &|t| !held_out(t), None)?,
        held_paper: subset_database(db, &|t| !held_out(t), Some(80))?,
    };
    log(&format!(
        "derived databases in {:.1} s: paper {} features; held-out {} poses",
        start.elapsed().as_secs_f64(),
        derived.paper.feature_count(),
        derived.held.pose_count()
    ));
    Ok(derived)
}

/// A database a method is scored on, with a setting's queries and their oracles on it.
struct Judged<'a> {
    db: &'a Database,
    poses: &'a [QueryPose],
    /// The 3D oracle of each query.
    oracle: Vec<bool>,
    /// The 2D oracle of each query in each cell.
    oracle_2d: Oracle2d,
}

/// One setting: the database every method but the paper's runs on, and the paper's.
struct Setting<'a> {
    /// "in-database" or "held-out".
    name: &'static str,
    /// Every pose of the setting's trials.
    full: Judged<'a>,
    /// The same trials with the paper's dedup at 80.
    paper: Judged<'a>,
}

/// The 3D oracles of every target, then the 2D oracles (the slow part).
fn judge<'a, const N: usize>(
    targets: [(&'a Database, &'a [QueryPose]); N],
    seed: u64,
    bone_change: f32,
    log: &dyn Fn(&str),
) -> [Judged<'a>; N] {
    let mut judged = targets.map(|(db, poses)| Judged {
        db,
        poses,
        oracle: Vec::new(),
        oracle_2d: Oracle2d::new(),
    });
    let start = Instant::now();
    for j in &mut judged {
        j.oracle = oracle_3d(j.db, j.poses);
    }
    log(&format!(
        "3D oracle in {:.1} s",
        start.elapsed().as_secs_f64()
    ));
    let start = Instant::now();
    for j in &mut judged {
        j.oracle_2d = oracle_2d(j.db, j.poses, seed, bone_change);
    }
    log(&format!(
        "2D oracle in {:.1} s",
        start.elapsed().as_secs_f64()
    ));
    judged
}

/// [`oracle_hit`] for each query pose.
fn oracle_3d(db: &Database, poses: &[QueryPose]) -> Vec<bool> {
    poses.iter().map(|p| oracle_hit(db, &p.joints)).collect()
}

/// The row of one method in one setting.
fn score_method(
    method: &Method,
    setting: &'static str,
    judged: &Judged<'_>,
    config: &EvalConfig,
    log: &dyn Fn(&str),
) -> Row {
    let start = Instant::now();
    let cells = evaluate(
        judged.db,
        judged.poses,
        &judged.oracle,
        &judged.oracle_2d,
        method,
        config.seed,
        config.bone_change,
    );
    log(&format!(
        "{} / {setting}: {:.1} s",
        method.name,
        start.elapsed().as_secs_f64()
    ));
    Row {
        method: method.name.clone(),
        setting,
        db_size: (searchable_count(judged.db), judged.db.feature_count()),
        cells,
    }
}

/// The product's method on 80 views (16 azimuths at 5 elevations), in-database.
fn dense_views_row(db: &Database, in_db: &Judged<'_>, config: &EvalConfig) -> anyhow::Result<Row> {
    let dense = with_views(
        db,
        kamae_core::ViewSet::grid(16, &[-45.0, -22.5, 0.0, 22.5, 45.0]),
    )?;
    let oracle_dense = oracle_3d(&dense, in_db.poses);
    let method = Method {
        name: "80 views (16 x 5), default re-ranking".into(),
        tolerance: 0.0,
        rerank: Some(RerankOptions::default()),
        refine: None,
    };
    // The 2D oracle is the poses', whatever the stored views.
    let cells = evaluate(
        &dense,
        in_db.poses,
        &oracle_dense,
        &in_db.oracle_2d,
        &method,
        config.seed,
        config.bone_change,
    );
    Ok(Row {
        method: method.name,
        setting: "in-database",
        db_size: (searchable_count(&dense), dense.feature_count()),
        cells,
    })
}
