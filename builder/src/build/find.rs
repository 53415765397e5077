//! Step 1 of a build, **find**: the trials in the input folders (each AMC motion with its
//! skeleton beside it, and every BVH file), in sorted order, and the motion files that cannot
//! be used, with the reason.

use super::BuildOptions;
use crate::cmu;
use anyhow::{Context, Result, bail};
use std::fmt;
use std::path::{Path, PathBuf};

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

/// A file under one of the input folders.
struct InputFile<'a> {
    /// Which input folder.
    input: usize,
    /// That folder.
    dir: &'a Path,
    /// The file.
    path: PathBuf,
}

impl InputFile<'_> {
    fn has_extension(&self, extension: &str) -> bool {
        self.path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case(extension))
    }
}

/// Every file under the input folders, folder by folder, each walked once in sorted order;
/// fails on an input that is not a folder.
fn input_files(inputs: &[PathBuf]) -> Result<Vec<InputFile<'_>>> {
    let mut found = Vec::new();
    for (input, dir) in inputs.iter().enumerate() {
        if !dir.is_dir() {
            bail!("input {} is not a folder", dir.display());
        }
        let mut files = Vec::new();
        walk(dir, 0, &mut files)?;
        found.extend(files.into_iter().map(|path| InputFile { input, dir, path }));
    }
    Ok(found)
}

/// Finds the trials in `inputs`: every `SUBJECT_TRIAL.amc` with `SUBJECT.asf` in the same
/// folder, in sorted order (see the [module docs](super)), plus the `.amc` files that do not fit
/// that rule or repeat a trial already found, with the reason.
pub fn discover(inputs: &[PathBuf]) -> Result<(Vec<TrialFile>, Vec<Skipped>)> {
    amc_trials(&input_files(inputs)?)
}

/// [`discover`] among files already found.
fn amc_trials(files: &[InputFile<'_>]) -> Result<(Vec<TrialFile>, Vec<Skipped>)> {
    let mut trials = Vec::new();
    let mut skipped = Vec::new();
    for file in files.iter().filter(|f| f.has_extension("amc")) {
        let (input, dir, amc) = (file.input, file.dir, file.path.clone());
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
                reason: "not named SUBJECT_TRIAL.amc (letters and digits, e.g. 01_02.amc)".into(),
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

/// A BVH file found in the input: a trial with its own skeleton.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BvhFile {
    /// Subject id: `SUBJECT` of `SUBJECT_TRIAL.bvh`, else the file's stem ("walk").
    pub subject: String,
    /// Trial id: `TRIAL` of `SUBJECT_TRIAL.bvh`, else "01".
    pub trial: String,
    /// Which input folder it was found in.
    pub input: usize,
    /// The file.
    pub path: PathBuf,
    /// Its path relative to the input folder, `/`-separated (stored in the database).
    pub rel: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// The `.bvh` files of `inputs`, named by the rule of [`BvhFile`], in the order of the folder
/// walk (sorted by name).
pub fn discover_bvh(inputs: &[PathBuf]) -> Result<Vec<BvhFile>> {
    bvh_files(&input_files(inputs)?)
}

/// [`discover_bvh`] among files already found.
fn bvh_files(files: &[InputFile<'_>]) -> Result<Vec<BvhFile>> {
    let mut found = Vec::new();
    for file in files.iter().filter(|f| f.has_extension("bvh")) {
        let (input, dir, path) = (file.input, file.dir, file.path.clone());
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let (subject, trial) = match stem
            .split_once('_')
            .filter(|(s, t)| cmu::is_id_part(s) && cmu::is_id_part(t))
        {
            Some((s, t)) => (s.to_owned(), t.to_owned()),
            None => (stem.clone(), "01".to_owned()),
        };
        let bytes = std::fs::metadata(&path)
            .with_context(|| format!("cannot inspect {}", path.display()))?
            .len();
        found.push(BvhFile {
            subject,
            trial,
            input,
            rel: relative(&path, dir),
            path,
            bytes,
        });
    }
    Ok(found)
}

/// One trial of the build, of either format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Source {
    /// `trials[i]`: ASF/AMC.
    Amc(usize),
    /// `bvh[i]`.
    Bvh(usize),
}

/// The trials a build will read and the motion files it will not.
pub(super) struct FoundTrials {
    /// The ASF/AMC trials, in sorted order.
    pub trials: Vec<TrialFile>,
    /// The BVH trials.
    pub bvh: Vec<BvhFile>,
    /// Every trial of both kinds, in sorted order: subjects and trials by number, then input
    /// folder and path; a trial id met a second time is skipped.
    pub order: Vec<Source>,
    /// The motion files that are not trials or repeat one, with the reason.
    pub skipped: Vec<Skipped>,
}

/// Step 1 of a build: [`discover`]s the trials of `options.inputs`, and fails when there are
/// none, or (with `strict`) when any motion file cannot be used.
pub(super) fn find_trials(options: &BuildOptions) -> Result<FoundTrials> {
    // One walk of the input folders serves both formats.
    let files = input_files(&options.inputs)?;
    let (trials, mut skipped) = amc_trials(&files)?;
    let all_bvh = bvh_files(&files)?;
    // Both kinds in one order; a BVH trial whose id an earlier trial has is skipped.
    let mut keyed: Vec<(Source, &str, &str, usize, &str)> = trials
        .iter()
        .enumerate()
        .map(|(i, t)| {
            (
                Source::Amc(i),
                t.subject.as_str(),
                t.trial.as_str(),
                t.input,
                t.rel.as_str(),
            )
        })
        .chain(all_bvh.iter().enumerate().map(|(i, b)| {
            (
                Source::Bvh(i),
                b.subject.as_str(),
                b.trial.as_str(),
                b.input,
                b.rel.as_str(),
            )
        }))
        .collect();
    keyed.sort_by(|a, b| {
        (id_key(a.1), id_key(a.2), a.3, a.4).cmp(&(id_key(b.1), id_key(b.2), b.3, b.4))
    });
    let mut order: Vec<Source> = Vec::with_capacity(keyed.len());
    let mut last: Option<(&str, &str, String)> = None;
    for (source, subject, trial, _, _) in &keyed {
        let file = match *source {
            Source::Amc(i) => trials[i].amc.display().to_string(),
            Source::Bvh(i) => all_bvh[i].path.display().to_string(),
        };
        if let Some((s, t, first)) = &last
            && s == subject
            && t == trial
        {
            skipped.push(Skipped {
                file,
                reason: format!("trial {subject}_{trial} was already found as {first}"),
            });
            continue;
        }
        last = Some((subject, trial, file));
        order.push(*source);
    }
    let bvh = all_bvh;
    if order.is_empty() {
        bail!(
            "no trials found in {} (expected SUBJECT_TRIAL.amc files next to SUBJECT.asf, or .bvh files){}",
            options
                .inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            if skipped.is_empty() {
                String::new()
            } else {
                format!(
                    "; skipped: {}",
                    skipped
                        .iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            }
        );
    }
    if options.strict && !skipped.is_empty() {
        bail!(
            "--strict: {} motion files cannot be used:\n  {}",
            skipped.len(),
            skipped
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }
    Ok(FoundTrials {
        trials,
        bvh,
        order,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_sort_by_number_then_text() {
        let mut ids = vec!["118", "13", "02", "10", "a1"];
        ids.sort_by_key(|s| id_key(s));
        assert_eq!(ids, vec!["02", "10", "13", "118", "a1"]);
    }
}
