//! Step 5 of a build, **metadata**: the texts and the build notes stored in the database's
//! [`DbMeta`], from the options, or CMU's texts when the input looks like CMU data.

use super::assemble::Assembled;
use super::find::Skipped;
use super::reference::ReferenceFiles;
use super::{BuildOptions, BuildReport, every_nth_frame};
use crate::cmu;
use kamae_core::db::{BuildParams, DbMeta, Note};
use std::path::PathBuf;

/// Everything of the [`DbMeta`] but the number of features kept, which only the last build
/// knows (the dedup changes it).
pub(super) struct MetaTemplate {
    title: String,
    provenance: String,
    licence: String,
    attribution: String,
    stride: u32,
    dedup_threshold: Option<u32>,
    /// The notes before "features kept".
    notes_before: Vec<Note>,
    /// The notes after "features kept".
    notes_after: Vec<Note>,
}

impl MetaTemplate {
    /// Step 5 of a build: the texts (given, CMU's, or made up from the counts) and the notes.
    /// Records in `report` whether CMU's texts were used, and warns when no licence is stored.
    pub fn new(
        options: &BuildOptions,
        references: &ReferenceFiles,
        assembled: &Assembled,
        report: &mut BuildReport,
    ) -> MetaTemplate {
        let is_cmu = cmu::looks_like_cmu(&options.inputs, references.index_text.as_deref());
        report.cmu_texts = is_cmu;
        let texts = &options.texts;
        let title = texts
            .title
            .clone()
            .unwrap_or_else(|| default_title(is_cmu, assembled));
        let provenance = texts
            .provenance
            .clone()
            .unwrap_or_else(|| default_provenance(is_cmu, options, assembled, report));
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
        MetaTemplate {
            title,
            provenance,
            licence,
            attribution,
            stride: options.stride,
            dedup_threshold: options.dedup_threshold,
            notes_before: notes_before(assembled, report),
            notes_after: notes_after(assembled, report, &options.inputs),
        }
    }

    /// The metadata of a database that keeps `features_kept` features.
    pub fn meta(&self, features_kept: usize) -> DbMeta {
        DbMeta {
            title: self.title.clone(),
            provenance: self.provenance.clone(),
            licence: self.licence.clone(),
            attribution: self.attribution.clone(),
            build: BuildParams {
                stride: self.stride,
                dedup_threshold: self.dedup_threshold,
                builder: format!("kamae-builder {}", env!("CARGO_PKG_VERSION")),
                notes: self
                    .notes_before
                    .iter()
                    .cloned()
                    .chain(std::iter::once(Note {
                        key: "features kept".into(),
                        value: features_kept.to_string(),
                    }))
                    .chain(self.notes_after.iter().cloned())
                    .collect(),
            },
        }
    }
}

/// "CMU Graphics Lab Motion Capture Database: N trials of M subjects", or "Motion capture: ..."
/// for other data.
fn default_title(is_cmu: bool, assembled: &Assembled) -> String {
    let what = if is_cmu {
        "CMU Graphics Lab Motion Capture Database"
    } else {
        "Motion capture"
    };
    format!(
        "{what}: {} trials of {} subjects",
        assembled.trials.len(),
        assembled.subject_count
    )
}

/// Where the data came from, what was sampled and, when there was one, what the manifest check
/// found.
fn default_provenance(
    is_cmu: bool,
    options: &BuildOptions,
    assembled: &Assembled,
    report: &BuildReport,
) -> String {
    use kamae_core::db::SourceFormat;
    let has = |format: SourceFormat| assembled.trials.iter().any(|t| t.source == format);
    let formats = match (has(SourceFormat::Amc), has(SourceFormat::Bvh)) {
        (true, true) => "ASF/AMC and BVH",
        (false, true) => "BVH",
        _ => "ASF/AMC",
    };
    let source = match (is_cmu, formats) {
        (true, "ASF/AMC") => cmu::CMU_SOURCE.to_owned(),
        (true, _) => format!(
            "Motion capture from the CMU Graphics Lab Motion Capture Database \
             (http://mocap.cs.cmu.edu), read from {formats} files."
        ),
        (false, _) => format!("Motion capture read from {formats} files."),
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
        assembled.trials.len(),
        assembled.subject_count,
        report.frames,
        every_nth_frame(options.stride),
        assembled.poses.len(),
        options.views.len(),
        options.views.name,
    )
}

/// The counts noted before "features kept".
fn notes_before(assembled: &Assembled, report: &BuildReport) -> Vec<Note> {
    vec![
        Note {
            key: "trials read".into(),
            value: assembled.trials.len().to_string(),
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
            value: assembled.poses.len().to_string(),
        },
    ]
}

/// The manifest check, the descriptions and the skipped files, noted after "features kept".
fn notes_after(assembled: &Assembled, report: &BuildReport, inputs: &[PathBuf]) -> Vec<Note> {
    let mut notes = Vec::new();
    if let Some(m) = &report.manifest {
        notes.push(Note {
            key: "manifest".into(),
            value: format!(
                "{} files checked, {} problems",
                m.checked,
                m.problem_count()
            ),
        });
    }
    if let Some(d) = report.described {
        notes.push(Note {
            key: "descriptions".into(),
            value: format!("{d} of {} trials", assembled.trials.len()),
        });
    }
    notes.extend(report.bvh_sources.iter().map(|(file, source)| Note {
        key: format!("source of {file}"),
        value: source.clone(),
    }));
    notes.extend(report.skipped.iter().map(|s| Note {
        key: "skipped".into(),
        value: skipped_note(s, inputs),
    }));
    notes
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
