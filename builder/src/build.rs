//! `kamae-builder build`: motion-capture folders into a pose database.
//!
//! # Steps
//! 1. **Find trials** ([`discover`]): every `SUBJECT_TRIAL.amc` under the input folders whose
//!    subject's skeleton `SUBJECT.asf` sits beside it (the CMU layout `subjects/NN/NN.asf` +
//!    `NN_MM.amc`, or any other with the same rule). Other `.amc` files are skipped with a
//!    reason. Hidden files and folders are ignored. Trials are taken in sorted order: subjects
//!    and trials by number (`2` before `10`), then by input folder and path.
//! 2. **Read** skeletons and motions on every core (rayon); a broken file is reported and its
//!    trials skipped (with `strict`, it is an error). Files are checked against the manifest
//!    when one is given (size, frames and SHA-256).
//! 3. **Sample** every `stride`-th frame of each motion: the 1st, the (1 + stride)-th, ...
//! 4. **Build** the [`Database`] (forward kinematics, facing, features, quantisation), and
//!    with a dedup threshold run the paper's greedy dedup ([`crate::dedup`]) over its features and
//!    build it again with only the kept ones.
//!
//! The result depends only on the inputs and the options, never on the thread count or the
//! machine: the same input gives the same bytes.

use crate::acclaim::{self, AcclaimError, Asf};
use crate::cmu::{self, FileFacts, Manifest, TrialIndex};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use kamae_core::db::{BuildParams, DbMeta, NewPose, Note, Trial};
use kamae_core::display::thousands;
use kamae_core::{Database, ViewSet};
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::{BTreeSet, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The texts stored in the database's [`DbMeta`]; `None` takes the default (CMU's texts when the
/// input looks like CMU data, see [`cmu::looks_like_cmu`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MetaTexts {
    /// Title for the About box.
    pub title: Option<String>,
    /// Where the data came from.
    pub provenance: Option<String>,
    /// Licence or usage terms.
    pub licence: Option<String>,
    /// Attribution line.
    pub attribution: Option<String>,
}

/// What to build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// Folders to search for trials.
    pub inputs: Vec<PathBuf>,
    /// Sample every `stride`-th frame (at least 1).
    pub stride: u32,
    /// The paper's greedy dedup threshold (1 to 90), or `None` to keep every feature.
    pub dedup_threshold: Option<u32>,
    /// The views to make features for.
    pub views: ViewSet,
    /// Trial descriptions (format of CMU's `index.txt`).
    pub index: Option<PathBuf>,
    /// Files to check the input against (format of `MANIFEST.tsv`).
    pub manifest: Option<PathBuf>,
    /// Fail instead of skipping broken or unexpected trials and manifest mismatches.
    pub strict: bool,
    /// Texts for the database's metadata.
    pub texts: MetaTexts,
    /// Draw progress bars (on standard error; only worth it on a terminal).
    pub progress: bool,
}

impl BuildOptions {
    /// Options with the defaults of the command line: stride 6, the paper's 24 views, no dedup.
    pub fn new(inputs: Vec<PathBuf>) -> BuildOptions {
        BuildOptions {
            inputs,
            stride: 6,
            dedup_threshold: None,
            views: ViewSet::paper(),
            index: None,
            manifest: None,
            strict: false,
            texts: MetaTexts::default(),
            progress: false,
        }
    }
}

/// Parses a view set: `paper` (the paper's 24 views) or `grid:AZxEL1,EL2,...` (`AZ` azimuths
/// evenly spaced from 0 at each elevation, degrees; e.g. `grid:8x0,30,-30` is the paper's set).
pub fn parse_view_set(text: &str) -> Result<ViewSet, String> {
    let text = text.trim();
    if text == "paper" {
        return Ok(ViewSet::paper());
    }
    let Some(spec) = text.strip_prefix("grid:") else {
        return Err(format!(
            "`{text}` is not a view set: expected `paper` or `grid:AZxEL1,EL2,...` (e.g. grid:8x0,30,-30)"
        ));
    };
    let (az, els) = spec.split_once('x').ok_or_else(|| {
        format!("`{text}`: expected `grid:AZxEL1,EL2,...`, with an `x` after the azimuth count")
    })?;
    let azimuths: u32 = az
        .trim()
        .parse()
        .ok()
        .filter(|&n| (1..=360).contains(&n))
        .ok_or_else(|| {
            format!("`{text}`: the azimuth count `{az}` must be a whole number from 1 to 360")
        })?;
    let elevations = els
        .split(',')
        .map(|e| {
            e.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite() && (-90.0..=90.0).contains(v))
                .ok_or_else(|| format!("`{text}`: elevation `{e}` must be a number from -90 to 90"))
        })
        .collect::<Result<Vec<f32>, String>>()?;
    let set = ViewSet::grid(azimuths, &elevations);
    if set.len() > kamae_core::db::MAX_VIEWS {
        return Err(format!(
            "`{text}` makes {} views; at most {} are allowed",
            set.len(),
            kamae_core::db::MAX_VIEWS
        ));
    }
    Ok(set)
}

/// A motion file found in the input with its skeleton beside it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrialFile {
    /// Subject id, from the file name ("01").
    pub subject: String,
    /// Trial id, from the file name ("02").
    pub trial: String,
    /// Which input folder it was found in.
    pub input: usize,
    /// The AMC file.
    pub amc: PathBuf,
    /// Its path relative to the input folder, `/`-separated (stored in the database).
    pub rel: String,
    /// The skeleton.
    pub asf: PathBuf,
    /// Its path relative to the input folder.
    pub asf_rel: String,
    /// Size of the AMC file in bytes.
    pub bytes: u64,
}

/// A file that was not used, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skipped {
    /// The file as the user would find it.
    pub file: String,
    /// Why it was skipped.
    pub reason: String,
}

impl fmt::Display for Skipped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.reason)
    }
}

/// A sort key that orders numeric ids by value ("2" before "10") and others after them.
fn id_key(id: &str) -> (u64, &str) {
    (id.parse::<u64>().unwrap_or(u64::MAX), id)
}

fn relative(path: &Path, base: &Path) -> String {
    let rel = path.strip_prefix(base).unwrap_or(path);
    rel.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

fn walk(dir: &Path, depth: usize, files: &mut Vec<PathBuf>) -> Result<()> {
    if depth > 64 {
        bail!("{}: folders nested more than 64 deep", dir.display());
    }
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list the folder {}", dir.display()))?
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("cannot list the folder {}", dir.display()))?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let path = entry.path();
        let kind = entry
            .file_type()
            .with_context(|| format!("cannot inspect {}", path.display()))?;
        if kind.is_dir() {
            walk(&path, depth + 1, files)?;
        } else if kind.is_file() || (kind.is_symlink() && path.is_file()) {
            files.push(path);
        }
    }
    Ok(())
}

/// Finds the trials in `inputs`: every `SUBJECT_TRIAL.amc` with `SUBJECT.asf` in the same
/// folder, in sorted order (see the [module docs](self)), plus the `.amc` files that do not fit
/// that rule or repeat a trial already found, with the reason.
pub fn discover(inputs: &[PathBuf]) -> Result<(Vec<TrialFile>, Vec<Skipped>)> {
    let mut trials = Vec::new();
    let mut skipped = Vec::new();
    for (input, dir) in inputs.iter().enumerate() {
        if !dir.is_dir() {
            bail!("input {} is not a folder", dir.display());
        }
        let mut files = Vec::new();
        walk(dir, 0, &mut files)?;
        for amc in files {
            let is_amc = amc
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("amc"));
            if !is_amc {
                continue;
            }
            let rel = relative(&amc, dir);
            let stem = amc
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let Some((subject, trial)) = stem
                .split_once('_')
                .filter(|(s, t)| cmu::is_id_part(s) && cmu::is_id_part(t))
            else {
                skipped.push(Skipped {
                    file: amc.display().to_string(),
                    reason: "not named SUBJECT_TRIAL.amc (letters and digits, e.g. 01_02.amc)"
                        .into(),
                });
                continue;
            };
            let folder = amc.parent().unwrap_or(dir);
            let asf = ["asf", "ASF"]
                .iter()
                .map(|ext| folder.join(format!("{subject}.{ext}")))
                .find(|p| p.is_file());
            let Some(asf) = asf else {
                skipped.push(Skipped {
                    file: amc.display().to_string(),
                    reason: format!("no skeleton {subject}.asf beside it"),
                });
                continue;
            };
            let bytes = std::fs::metadata(&amc)
                .with_context(|| format!("cannot inspect {}", amc.display()))?
                .len();
            trials.push(TrialFile {
                subject: subject.to_owned(),
                trial: trial.to_owned(),
                input,
                asf_rel: relative(&asf, dir),
                asf,
                amc,
                rel,
                bytes,
            });
        }
    }
    trials.sort_by(|a, b| {
        (id_key(&a.subject), id_key(&a.trial), a.input, &a.rel).cmp(&(
            id_key(&b.subject),
            id_key(&b.trial),
            b.input,
            &b.rel,
        ))
    });
    let mut unique: Vec<TrialFile> = Vec::with_capacity(trials.len());
    for t in trials {
        if let Some(first) = unique
            .last()
            .filter(|u| u.subject == t.subject && u.trial == t.trial)
        {
            skipped.push(Skipped {
                file: t.amc.display().to_string(),
                reason: format!(
                    "trial {}_{} was already found as {}",
                    t.subject,
                    t.trial,
                    first.amc.display()
                ),
            });
        } else {
            unique.push(t);
        }
    }
    Ok((unique, skipped))
}

/// What the manifest check found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ManifestReport {
    /// Files compared with a manifest row.
    pub checked: usize,
    /// Files that differ from their row, with how.
    pub mismatches: Vec<String>,
    /// Input files the manifest does not list.
    pub unlisted: Vec<String>,
    /// Manifest rows with no file in the input.
    pub missing: Vec<String>,
}

impl ManifestReport {
    /// Every problem, one sentence each.
    pub fn problems(&self) -> impl Iterator<Item = String> + '_ {
        self.mismatches
            .iter()
            .cloned()
            .chain(
                self.unlisted
                    .iter()
                    .map(|f| format!("{f}: not in the manifest")),
            )
            .chain(
                self.missing
                    .iter()
                    .map(|m| format!("{m}: in the manifest but not in the input")),
            )
    }

    /// Number of problems.
    pub fn problem_count(&self) -> usize {
        self.mismatches.len() + self.unlisted.len() + self.missing.len()
    }
}

/// Seconds spent in each step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// Finding the trials.
    pub discover: Duration,
    /// Reading, checking and parsing the files, and sampling.
    pub read: Duration,
    /// Building the database (the first time, with every feature).
    pub database: Duration,
    /// The dedup and the second build, when asked for.
    pub dedup: Duration,
    /// Everything.
    pub total: Duration,
}

/// The closing summary of a build.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BuildReport {
    /// Trials found (with a skeleton beside them, duplicates left out).
    pub trials_found: usize,
    /// Trials read into the database.
    pub trials_read: usize,
    /// Skeletons (subjects) in the database.
    pub skeletons: usize,
    /// Files skipped, with the reason.
    pub skipped: Vec<Skipped>,
    /// Frames in the trials read.
    pub frames: u64,
    /// Poses sampled (= poses in the database).
    pub poses: usize,
    /// Views per pose.
    pub views: usize,
    /// Features before the dedup (poses × views).
    pub features_total: usize,
    /// Features in the database.
    pub features_kept: usize,
    /// Poses with at least one feature kept.
    pub poses_with_features: usize,
    /// The stride used.
    pub stride: u32,
    /// The dedup threshold used.
    pub dedup_threshold: Option<u32>,
    /// The manifest check, when a manifest was given.
    pub manifest: Option<ManifestReport>,
    /// Trials that got a description from the index, when one was given.
    pub described: Option<usize>,
    /// Whether CMU's attribution and terms were stored.
    pub cmu_texts: bool,
    /// Warnings that are not about one file (no licence text, ...).
    pub warnings: Vec<String>,
    /// Time per step.
    pub timings: Timings,
}

/// Most manifest problems the summary lists one by one.
const MAX_LISTED: usize = 40;

impl fmt::Display for BuildReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.timings;
        writeln!(
            f,
            "trials:   {} read, {} skipped ({} found with a skeleton beside them); {} skeletons",
            self.trials_read,
            self.skipped.len(),
            self.trials_found,
            self.skeletons
        )?;
        writeln!(
            f,
            "frames:   {} read; {} poses sampled ({})",
            thousands(self.frames),
            thousands(self.poses as u64),
            every_nth_frame(self.stride)
        )?;
        let dedup = match self.dedup_threshold {
            Some(th) => format!(
                "greedy dedup at {th}: {:.1}% kept, {} poses keep at least one",
                100.0 * self.features_kept as f64 / self.features_total.max(1) as f64,
                thousands(self.poses_with_features as u64)
            ),
            None => "no dedup".to_owned(),
        };
        writeln!(
            f,
            "features: {} kept of {} ({} views a pose; {dedup})",
            thousands(self.features_kept as u64),
            thousands(self.features_total as u64),
            self.views
        )?;
        if let Some(m) = &self.manifest {
            if m.problem_count() == 0 {
                writeln!(f, "manifest: {} files checked, all match", m.checked)?;
            } else {
                writeln!(
                    f,
                    "manifest: {} files checked, {} problems (listed below)",
                    m.checked,
                    m.problem_count()
                )?;
            }
        }
        if let Some(d) = self.described {
            writeln!(
                f,
                "index:    descriptions for {d} of {} trials",
                self.trials_read
            )?;
        }
        writeln!(
            f,
            "time:     {:.2} s (find {:.2} s, read and parse {:.2} s, database {:.2} s{})",
            t.total.as_secs_f64(),
            t.discover.as_secs_f64(),
            t.read.as_secs_f64(),
            t.database.as_secs_f64(),
            if self.dedup_threshold.is_some() {
                format!(", dedup and rebuild {:.2} s", t.dedup.as_secs_f64())
            } else {
                String::new()
            }
        )?;
        if !self.skipped.is_empty() {
            writeln!(f, "skipped:")?;
            for s in &self.skipped {
                writeln!(f, "  {s}")?;
            }
        }
        if let Some(m) = self.manifest.as_ref().filter(|m| m.problem_count() > 0) {
            writeln!(f, "manifest problems:")?;
            for p in m.problems().take(MAX_LISTED) {
                writeln!(f, "  {p}")?;
            }
            if m.problem_count() > MAX_LISTED {
                writeln!(f, "  ... and {} more", m.problem_count() - MAX_LISTED)?;
            }
        }
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}

struct Progress {
    enabled: bool,
}

impl Progress {
    fn bar(&self, len: u64, message: &'static str, bytes: bool) -> ProgressBar {
        if !self.enabled {
            return ProgressBar::hidden();
        }
        let template = if bytes {
            "{msg:>20} [{bar:40}] {binary_bytes}/{binary_total_bytes} {elapsed}/{duration}"
        } else {
            "{msg:>20} [{bar:40}] {human_pos}/{human_len} {elapsed}/{duration}"
        };
        let style = ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        bar.set_style(style);
        bar.set_message(message);
        bar
    }

    fn spinner(&self, message: &'static str) -> ProgressBar {
        if !self.enabled {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{msg:>20} {spinner} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_message(message);
        bar.enable_steady_tick(Duration::from_millis(120));
        bar
    }
}

/// A file read whole, with its digest when the manifest wants one.
struct ReadFile {
    bytes: Vec<u8>,
    sha256: Option<String>,
}

fn read_file(path: &Path, hash: bool) -> std::io::Result<ReadFile> {
    let bytes = std::fs::read(path)?;
    let sha256 = hash.then(|| {
        let digest = Sha256::digest(&bytes);
        digest.iter().map(|b| format!("{b:02x}")).collect()
    });
    Ok(ReadFile { bytes, sha256 })
}

/// A parsed skeleton, or why not.
struct SkeletonRead {
    asf: Result<Asf, String>,
    facts: Option<(u64, Option<String>)>,
}

/// A parsed and sampled trial, or why not.
struct TrialRead {
    motion: Result<SampledMotion, String>,
    facts: Option<(u64, Option<String>)>,
}

struct SampledMotion {
    frames: usize,
    poses: Vec<(u32, Vec<f32>)>,
}

/// An Acclaim error without its file name (the report names the file): "line 43: ...".
fn describe_acclaim_error(e: &AcclaimError) -> String {
    match e.line {
        Some(line) => format!("line {line}: {}", e.kind),
        None => e.kind.to_string(),
    }
}

/// "every frame", "every 2nd frame", "every 6th frame".
pub fn every_nth_frame(n: u32) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    if n == 1 {
        "every frame".to_owned()
    } else {
        format!("every {n}{suffix} frame")
    }
}

fn read_skeleton(path: &Path, hash: bool) -> SkeletonRead {
    match read_file(path, hash) {
        Err(e) => SkeletonRead {
            asf: Err(format!("cannot read the file: {e}")),
            facts: None,
        },
        Ok(file) => {
            let facts = Some((file.bytes.len() as u64, file.sha256));
            let asf = acclaim::text_from_bytes(file.bytes, path)
                .and_then(|text| acclaim::parse_asf(&text, path))
                .map_err(|e| describe_acclaim_error(&e));
            SkeletonRead { asf, facts }
        }
    }
}

fn read_trial(path: &Path, asf: &Asf, stride: usize, hash: bool) -> TrialRead {
    match read_file(path, hash) {
        Err(e) => TrialRead {
            motion: Err(format!("cannot read the file: {e}")),
            facts: None,
        },
        Ok(file) => {
            let facts = Some((file.bytes.len() as u64, file.sha256));
            let motion = acclaim::text_from_bytes(file.bytes, path)
                .and_then(|text| acclaim::parse_amc(&text, path, asf))
                .map_err(|e| describe_acclaim_error(&e))
                .map(|motion| SampledMotion {
                    frames: motion.len(),
                    poses: motion
                        .frames()
                        .step_by(stride)
                        .map(|(n, values)| (n, values.to_vec()))
                        .collect(),
                });
            TrialRead { motion, facts }
        }
    }
}

fn read_text_option(path: &Path, what: &str) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the {what} file {}", path.display()))?;
    Ok(text.trim_end().to_owned())
}

/// Builds the database described by `options`, and the summary of what was done.
pub fn build_database(options: &BuildOptions) -> Result<(Database, BuildReport)> {
    let started = Instant::now();
    if options.stride == 0 {
        bail!("the stride must be at least 1");
    }
    if let Some(th) = options.dedup_threshold
        && !(1..=90).contains(&th)
    {
        bail!("the dedup threshold must be from 1 to 90 (a score out of 90 bits), not {th}");
    }
    if options.inputs.is_empty() {
        bail!("no input folder given");
    }
    if options.views.is_empty() {
        bail!("the view set is empty");
    }
    let progress = Progress {
        enabled: options.progress,
    };
    let mut report = BuildReport {
        stride: options.stride,
        dedup_threshold: options.dedup_threshold,
        views: options.views.len(),
        ..BuildReport::default()
    };

    let index_text = match &options.index {
        Some(path) => Some(read_text_option(path, "index")?),
        None => None,
    };
    let index = match (&options.index, &index_text) {
        (Some(path), Some(text)) => {
            let index = TrialIndex::parse(text);
            if index.is_empty() {
                bail!(
                    "{}: no trial descriptions found (expected lines `SUBJECT_TRIAL<TAB>description`)",
                    path.display()
                );
            }
            Some(index)
        }
        _ => None,
    };
    let manifest = match &options.manifest {
        Some(path) => Some(Manifest::read(path)?),
        None => None,
    };

    // 1. Find.
    let (trial_files, skipped) = discover(&options.inputs)?;
    report.skipped = skipped;
    report.trials_found = trial_files.len();
    report.timings.discover = started.elapsed();
    if trial_files.is_empty() {
        bail!(
            "no trials found in {} (expected SUBJECT_TRIAL.amc files next to SUBJECT.asf){}",
            options
                .inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            if report.skipped.is_empty() {
                String::new()
            } else {
                format!(
                    "; skipped: {}",
                    report
                        .skipped
                        .iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            }
        );
    }
    if options.strict && !report.skipped.is_empty() {
        bail!(
            "--strict: {} motion files cannot be used:\n  {}",
            report.skipped.len(),
            report
                .skipped
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }

    // 2. Read skeletons, then motions.
    let read_started = Instant::now();
    let hash = manifest
        .as_ref()
        .is_some_and(|m| m.entries.iter().any(|e| e.sha256.is_some()));
    let mut asf_paths: Vec<&Path> = trial_files.iter().map(|t| t.asf.as_path()).collect();
    asf_paths.sort();
    asf_paths.dedup();
    let skeleton_reads: HashMap<&Path, SkeletonRead> = asf_paths
        .par_iter()
        .map(|&p| (p, read_skeleton(p, hash)))
        .collect();
    let total_bytes: u64 = trial_files.iter().map(|t| t.bytes).sum();
    let bar = progress.bar(total_bytes, "reading motions", true);
    let stride = options.stride as usize;
    let trial_reads: Vec<Option<TrialRead>> = trial_files
        .par_iter()
        .map(|t| {
            let read = match skeleton_reads.get(t.asf.as_path()).map(|s| &s.asf) {
                Some(Ok(asf)) => Some(read_trial(&t.amc, asf, stride, hash)),
                _ => None,
            };
            bar.inc(t.bytes);
            read
        })
        .collect();
    bar.finish_and_clear();

    // Manifest check.
    if let Some(manifest) = &manifest {
        let mut m = ManifestReport::default();
        let mut seen: Vec<(String, Option<String>)> = Vec::new();
        let mut check = |subject: &str,
                         trial: Option<&str>,
                         file: &Path,
                         facts: Option<&(u64, Option<String>)>,
                         frames: Option<u64>| {
            seen.push((subject.to_owned(), trial.map(str::to_owned)));
            let Some((bytes, sha)) = facts else {
                return;
            };
            match manifest.get(subject, trial) {
                None => m.unlisted.push(file.display().to_string()),
                Some(entry) => {
                    m.checked += 1;
                    let facts = FileFacts {
                        bytes: *bytes,
                        frames,
                        sha256: sha.as_deref(),
                    };
                    for p in cmu::compare_with_manifest(entry, facts) {
                        m.mismatches.push(format!("{}: {p}", file.display()));
                    }
                }
            }
        };
        let mut checked_asf: Vec<&Path> = Vec::new();
        for (t, read) in trial_files.iter().zip(&trial_reads) {
            if !checked_asf.contains(&t.asf.as_path()) {
                checked_asf.push(&t.asf);
                let facts = skeleton_reads
                    .get(t.asf.as_path())
                    .and_then(|s| s.facts.as_ref());
                check(&t.subject, None, &t.asf, facts, None);
            }
            let facts = read.as_ref().and_then(|r| r.facts.as_ref());
            let frames = read
                .as_ref()
                .and_then(|r| r.motion.as_ref().ok())
                .map(|s| s.frames as u64);
            check(&t.subject, Some(&t.trial), &t.amc, facts, frames);
        }
        for e in &manifest.entries {
            if !seen.contains(&(e.subject.clone(), e.trial.clone())) {
                m.missing.push(format!(
                    "{} ({}, manifest line {})",
                    cmu::describe_key(&e.subject, e.trial.as_deref()),
                    e.file,
                    e.line
                ));
            }
        }
        report.manifest = Some(m);
    }

    // 3. Assemble trials and poses in order.
    let mut skeletons = Vec::new();
    let mut skeleton_index: HashMap<&Path, u16> = HashMap::new();
    let mut trials: Vec<Trial> = Vec::new();
    let mut poses: Vec<NewPose> = Vec::new();
    let mut described = 0;
    let mut subjects_seen: BTreeSet<String> = BTreeSet::new();
    for (t, read) in trial_files.iter().zip(trial_reads) {
        let sampled = match (read, skeleton_reads.get(t.asf.as_path())) {
            (_, Some(SkeletonRead { asf: Err(e), .. })) => {
                report.skipped.push(Skipped {
                    file: t.amc.display().to_string(),
                    reason: format!("its skeleton {} cannot be read: {e}", t.asf.display()),
                });
                continue;
            }
            (Some(TrialRead { motion: Err(e), .. }), _) => {
                report.skipped.push(Skipped {
                    file: t.amc.display().to_string(),
                    reason: e,
                });
                continue;
            }
            (Some(TrialRead { motion: Ok(m), .. }), Some(SkeletonRead { asf: Ok(asf), .. })) => {
                (m, asf)
            }
            _ => {
                report.skipped.push(Skipped {
                    file: t.amc.display().to_string(),
                    reason: "its skeleton was not read".into(),
                });
                continue;
            }
        };
        let (motion, asf) = sampled;
        let skeleton = match skeleton_index.get(t.asf.as_path()) {
            Some(&s) => s,
            None => {
                let s = u16::try_from(skeletons.len())
                    .ok()
                    .filter(|&s| s < u16::MAX)
                    .context("more than 65,535 skeletons")?;
                skeletons.push(asf.skeleton.clone());
                skeleton_index.insert(t.asf.as_path(), s);
                s
            }
        };
        let trial_id = u16::try_from(trials.len())
            .ok()
            .filter(|&s| s < u16::MAX)
            .context("more than 65,535 trials")?;
        let description = index
            .as_ref()
            .and_then(|i| i.description(&t.subject, &t.trial))
            .map(str::to_owned);
        described += usize::from(description.is_some());
        subjects_seen.insert(t.subject.clone());
        trials.push(Trial {
            subject: t.subject.clone(),
            trial: t.trial.clone(),
            description: description.unwrap_or_default(),
            skeleton,
            frame_count: u32::try_from(motion.frames).unwrap_or(u32::MAX),
            file: t.rel.clone(),
        });
        report.frames += motion.frames as u64;
        poses.extend(motion.poses.into_iter().map(|(frame, channels)| NewPose {
            trial: trial_id,
            frame,
            channels,
        }));
    }
    report.timings.read = read_started.elapsed();
    report.trials_read = trials.len();
    report.skeletons = skeletons.len();
    report.poses = poses.len();
    report.features_total = poses.len() * options.views.len();
    report.described = index.as_ref().map(|_| described);
    // Skips found while reading come after those found while searching; keep them in trial order.
    if options.strict {
        let mut problems: Vec<String> = report.skipped.iter().map(ToString::to_string).collect();
        if let Some(m) = &report.manifest {
            problems.extend(m.problems());
        }
        if !problems.is_empty() {
            bail!(
                "--strict: {} problems:\n  {}",
                problems.len(),
                problems.join("\n  ")
            );
        }
    }
    if trials.is_empty() {
        bail!(
            "none of the {} trials found could be read:\n  {}",
            report.trials_found,
            report
                .skipped
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }

    // Metadata.
    let is_cmu = cmu::looks_like_cmu(&options.inputs, index_text.as_deref());
    report.cmu_texts = is_cmu;
    let texts = &options.texts;
    let title = texts.title.clone().unwrap_or_else(|| {
        let what = if is_cmu {
            "CMU Graphics Lab Motion Capture Database"
        } else {
            "Motion capture"
        };
        format!(
            "{what}: {} trials of {} subjects",
            trials.len(),
            subjects_seen.len()
        )
    });
    let provenance = texts.provenance.clone().unwrap_or_else(|| {
        let source = if is_cmu {
            cmu::CMU_SOURCE.to_owned()
        } else {
            "Motion capture read from ASF/AMC files.".to_owned()
        };
        let manifest_sentence = match &report.manifest {
            Some(m) if m.problem_count() == 0 => format!(
                " Every file was checked against the data's manifest (size, frames, SHA-256): {} files, all matching.",
                m.checked
            ),
            Some(m) => format!(
                " The files were checked against the data's manifest: {} problems.",
                m.problem_count()
            ),
            None => String::new(),
        };
        format!(
            "{source} {} trials of {} subjects, {} frames; {} sampled, {} poses, \
             seen from {} views ({}).{manifest_sentence}",
            trials.len(),
            subjects_seen.len(),
            report.frames,
            every_nth_frame(options.stride),
            poses.len(),
            options.views.len(),
            options.views.name,
        )
    });
    let licence = texts.licence.clone().unwrap_or_else(|| {
        if is_cmu {
            cmu::CMU_USAGE_TERMS.to_owned()
        } else {
            report.warnings.push(
                "no licence text stored: the input does not look like CMU data; give --licence-file"
                    .into(),
            );
            String::new()
        }
    });
    let attribution = texts.attribution.clone().unwrap_or_else(|| {
        if is_cmu {
            cmu::CMU_ATTRIBUTION.to_owned()
        } else {
            String::new()
        }
    });
    let notes_before = [
        Note {
            key: "trials read".into(),
            value: trials.len().to_string(),
        },
        Note {
            key: "trials skipped".into(),
            value: report.skipped.len().to_string(),
        },
        Note {
            key: "frames read".into(),
            value: report.frames.to_string(),
        },
        Note {
            key: "poses sampled".into(),
            value: poses.len().to_string(),
        },
    ];
    let mut notes_after = Vec::new();
    if let Some(m) = &report.manifest {
        notes_after.push(Note {
            key: "manifest".into(),
            value: format!(
                "{} files checked, {} problems",
                m.checked,
                m.problem_count()
            ),
        });
    }
    if let Some(d) = report.described {
        notes_after.push(Note {
            key: "descriptions".into(),
            value: format!("{d} of {} trials", trials.len()),
        });
    }
    notes_after.extend(report.skipped.iter().map(|s| Note {
        key: "skipped".into(),
        value: skipped_note(s, &options.inputs),
    }));
    let meta_with = |features_kept: usize| DbMeta {
        title: title.clone(),
        provenance: provenance.clone(),
        licence: licence.clone(),
        attribution: attribution.clone(),
        build: BuildParams {
            stride: options.stride,
            dedup_threshold: options.dedup_threshold,
            builder: format!("kamae-builder {}", env!("CARGO_PKG_VERSION")),
            notes: notes_before
                .iter()
                .cloned()
                .chain(std::iter::once(Note {
                    key: "features kept".into(),
                    value: features_kept.to_string(),
                }))
                .chain(notes_after.iter().cloned())
                .collect(),
        },
    };

    // 4. Build.
    let db_started = Instant::now();
    let spinner = progress.spinner("building database");
    let db = Database::new(
        meta_with(report.features_total),
        options.views.clone(),
        skeletons.clone(),
        trials.clone(),
        &poses,
        None,
    )
    .context("cannot build the database")?;
    spinner.finish_and_clear();
    report.timings.database = db_started.elapsed();
    let db = match options.dedup_threshold {
        None => db,
        Some(threshold) => {
            let dedup_started = Instant::now();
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
                meta_with(kept_count),
                options.views.clone(),
                skeletons,
                trials,
                &poses,
                Some(&kept),
            )
            .context("cannot build the deduplicated database")?;
            spinner.finish_and_clear();
            report.timings.dedup = dedup_started.elapsed();
            db
        }
    };
    report.features_kept = db.feature_count();
    report.poses_with_features = (0..db.pose_count())
        .filter(|&p| !db.index().pose_features(p).is_empty())
        .count();
    report.timings.total = started.elapsed();
    Ok((db, report))
}

/// A skipped file as stored in the database: its path relative to its input folder (never a
/// path of the machine that built it).
fn skipped_note(s: &Skipped, inputs: &[PathBuf]) -> String {
    let mut text = s.to_string();
    for dir in inputs {
        let prefix = format!("{}/", dir.display());
        text = text.replace(&prefix, "");
    }
    text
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

    #[test]
    fn view_sets_parse() {
        assert_eq!(parse_view_set("paper").unwrap(), ViewSet::paper());
        let g = parse_view_set("grid:8x0,30,-30").unwrap();
        assert_eq!(g.views, ViewSet::paper().views);
        assert_eq!(parse_view_set("grid:4x0").unwrap().len(), 4);
        for bad in [
            "grid:0x0",
            "grid:8",
            "grid:8x100",
            "grid:8xa",
            "round",
            "grid:x0",
        ] {
            assert!(parse_view_set(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn ids_sort_by_number_then_text() {
        let mut ids = vec!["118", "13", "02", "10", "a1"];
        ids.sort_by_key(|s| id_key(s));
        assert_eq!(ids, vec!["02", "10", "13", "118", "a1"]);
        assert_eq!(every_nth_frame(1), "every frame");
        assert_eq!(every_nth_frame(2), "every 2nd frame");
        assert_eq!(every_nth_frame(6), "every 6th frame");
        assert_eq!(every_nth_frame(12), "every 12th frame");
        assert_eq!(every_nth_frame(23), "every 23rd frame");
    }
}
