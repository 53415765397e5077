//! Step 3 of a build, **check the manifest**: every file read is compared with its manifest row
//! (size, frames, SHA-256), and files and rows without a partner are listed.

use super::find::TrialFile;
use super::read::{Reads, SizeAndDigest};
use crate::cmu::{self, FileFacts, Manifest};
use std::path::Path;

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

/// Step 3 of a build: compares each skeleton (once) and each trial with the manifest, in the
/// trials' order, then lists the manifest rows that no file of the input matched.
pub(super) fn check_manifest(
    manifest: &Manifest,
    trials: &[TrialFile],
    reads: &Reads<'_>,
) -> ManifestReport {
    let mut checker = Checker {
        manifest,
        report: ManifestReport::default(),
        seen: Vec::new(),
    };
    let mut checked_asf: Vec<&Path> = Vec::new();
    for (t, read) in trials.iter().zip(&reads.trials) {
        if !checked_asf.contains(&t.asf.as_path()) {
            checked_asf.push(&t.asf);
            let facts = reads
                .skeletons
                .get(t.asf.as_path())
                .and_then(|s| s.facts.as_ref());
            checker.check(&t.subject, None, &t.asf, facts, None);
        }
        let facts = read.as_ref().and_then(|r| r.facts.as_ref());
        let frames = read
            .as_ref()
            .and_then(|r| r.motion.as_ref().ok())
            .map(|s| s.frames as u64);
        checker.check(&t.subject, Some(&t.trial), &t.amc, facts, frames);
    }
    checker.list_missing();
    checker.report
}

/// The manifest check under way: the problems so far and the keys of the files seen.
struct Checker<'m> {
    manifest: &'m Manifest,
    report: ManifestReport,
    /// (subject, trial) of every file met, read or not; a skeleton has no trial.
    seen: Vec<(String, Option<String>)>,
}

impl Checker<'_> {
    /// Compares one file with its row. A file that could not be read is only marked as seen:
    /// the build reports why it could not be read.
    fn check(
        &mut self,
        subject: &str,
        trial: Option<&str>,
        file: &Path,
        facts: Option<&SizeAndDigest>,
        frames: Option<u64>,
    ) {
        self.seen
            .push((subject.to_owned(), trial.map(str::to_owned)));
        let Some(facts) = facts else {
            return;
        };
        match self.manifest.get(subject, trial) {
            None => self.report.unlisted.push(file.display().to_string()),
            Some(entry) => {
                self.report.checked += 1;
                let facts = FileFacts {
                    bytes: facts.bytes,
                    frames,
                    sha256: facts.sha256.as_deref(),
                };
                for p in cmu::compare_with_manifest(entry, facts) {
                    self.report
                        .mismatches
                        .push(format!("{}: {p}", file.display()));
                }
            }
        }
    }

    /// Lists the manifest rows that no file met.
    fn list_missing(&mut self) {
        for e in &self.manifest.entries {
            if !self.seen.contains(&(e.subject.clone(), e.trial.clone())) {
                self.report.missing.push(format!(
                    "{} ({}, manifest line {})",
                    cmu::describe_key(&e.subject, e.trial.as_deref()),
                    e.file,
                    e.line
                ));
            }
        }
    }
}
