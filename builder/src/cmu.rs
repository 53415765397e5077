//! The CMU database's side files: the trial index (`index.txt`), the staging manifest
//! (`MANIFEST.tsv`), and the attribution and usage terms CMU asks for.
//!
//! # Index
//! The format of B. Hahne's CMU index ("cmu-mocap-index-text"): free text, subject headings, and
//! one line per trial, `SUBJECT_TRIAL<TAB>description` (`01_01\tplayground - forward jumps`).
//! Lines that do not start with such an id and a tab are headings or prose and are ignored.
//!
//! # Manifest
//! Tab-separated with a header row naming the columns; the reader needs `subject`, `trial`,
//! `file` and `bytes` and uses `frames` and `sha256` when present (empty cells are "not given").
//! `trial` is empty on skeleton (ASF) rows. Rows are matched to input files by subject and
//! trial, not by path, so the manifest works whichever folder of the data is given as input.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The attribution CMU requires, word for word.
pub const CMU_ATTRIBUTION: &str = "The data used in this project was obtained from mocap.cs.cmu.edu. \
The database was created with funding from NSF EIA-0196217.";

/// CMU's usage terms as publicly stated on mocap.cs.cmu.edu, with a short summary.
pub const CMU_USAGE_TERMS: &str = "Usage terms as publicly stated on mocap.cs.cmu.edu: \
\"This data is free for use in research projects. You may include this data in commercially-sold \
products, but you may not resell this data directly, even in converted form. If you publish \
results obtained using this data, we would appreciate it if you would send the citation to your \
published paper to jkh+mocap@cs.cmu.edu, and also would add this text to your acknowledgments \
section: 'The data used in this project was obtained from mocap.cs.cmu.edu. The database was \
created with funding from NSF EIA-0196217.'\" In short: free to use (research and commercial), \
may be included in products, but must not be resold as data, not even in converted form.";

/// The source of CMU data, for the provenance text.
pub const CMU_SOURCE: &str = "Motion capture from the CMU Graphics Lab Motion Capture Database \
(http://mocap.cs.cmu.edu), read from its ASF/AMC files.";

/// A problem in an index or manifest file, with the file and the 1-based line.
#[derive(Debug, thiserror::Error)]
#[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SideFileError {
    /// The file.
    pub path: PathBuf,
    /// The line, when the problem is on one.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

fn read_side_file(path: &Path) -> Result<String, SideFileError> {
    let bytes = std::fs::read(path).map_err(|e| SideFileError {
        path: path.to_owned(),
        line: None,
        message: format!("cannot read the file: {e}"),
    })?;
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..offset]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        SideFileError {
            path: path.to_owned(),
            line: Some(line),
            message: format!("not UTF-8 text: invalid byte at offset {offset}"),
        }
    })
}

/// True for a CMU-style id part: ASCII letters and digits only.
pub fn is_id_part(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric())
}

/// Trial descriptions by trial id (`"05_02"`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TrialIndex {
    descriptions: HashMap<String, String>,
    /// Ids listed more than once (the first description is kept).
    pub duplicates: Vec<String>,
}

impl TrialIndex {
    /// Parses an index text. Never fails: lines that are not entries are prose.
    pub fn parse(text: &str) -> TrialIndex {
        let mut index = TrialIndex::default();
        for line in text.lines() {
            let Some((id, description)) = line.split_once('\t') else {
                continue;
            };
            let id = id.trim();
            let Some((subject, trial)) = id.split_once('_') else {
                continue;
            };
            if !is_id_part(subject) || !is_id_part(trial) {
                continue;
            }
            let description = description.trim().to_owned();
            if index.descriptions.contains_key(id) {
                index.duplicates.push(id.to_owned());
            } else {
                index.descriptions.insert(id.to_owned(), description);
            }
        }
        index
    }

    /// Reads and parses an index file.
    pub fn read(path: &Path) -> Result<TrialIndex, SideFileError> {
        Ok(TrialIndex::parse(&read_side_file(path)?))
    }

    /// The description of `subject`'s trial `trial`.
    pub fn description(&self, subject: &str, trial: &str) -> Option<&str> {
        self.descriptions
            .get(&format!("{subject}_{trial}"))
            .map(String::as_str)
    }

    /// Number of trials described.
    pub fn len(&self) -> usize {
        self.descriptions.len()
    }

    /// True when no trial is described.
    pub fn is_empty(&self) -> bool {
        self.descriptions.is_empty()
    }
}

/// One row of a manifest.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ManifestEntry {
    /// Subject id ("01").
    pub subject: String,
    /// Trial id, or `None` for a skeleton row.
    pub trial: Option<String>,
    /// The file as the manifest names it.
    pub file: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its number of frames, if given.
    pub frames: Option<u64>,
    /// Its SHA-256 digest in lower-case hex, if given.
    pub sha256: Option<String>,
    /// The row's line in the manifest.
    pub line: usize,
}

/// A manifest: the files the input should hold.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Manifest {
    /// Rows in file order.
    pub entries: Vec<ManifestEntry>,
    by_key: HashMap<(String, Option<String>), usize>,
}

impl Manifest {
    /// Parses a manifest's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Manifest, SideFileError> {
        let err = |line: usize, message: String| SideFileError {
            path: path.to_owned(),
            line: Some(line),
            message,
        };
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        let Some((header_line, header)) = lines.find(|(_, l)| !l.trim().is_empty()) else {
            return Err(err(1, "empty manifest: expected a header row".into()));
        };
        let columns: Vec<&str> = header.split('\t').map(str::trim).collect();
        let column = |name: &'static str| columns.iter().position(|c| *c == name);
        let required = |name: &'static str| {
            column(name).ok_or_else(|| {
                err(
                    header_line,
                    format!(
                        "the header has no `{name}` column (found: {})",
                        columns.join(", ")
                    ),
                )
            })
        };
        let (c_subject, c_trial, c_file, c_bytes) = (
            required("subject")?,
            required("trial")?,
            required("file")?,
            required("bytes")?,
        );
        let (c_frames, c_sha) = (column("frames"), column("sha256"));
        let mut manifest = Manifest::default();
        for (line, text) in lines {
            if text.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = text.split('\t').map(str::trim).collect();
            let cell = |c: usize| cells.get(c).copied().unwrap_or("");
            let subject = cell(c_subject);
            if !is_id_part(subject) {
                return Err(err(
                    line,
                    format!("expected a subject id (letters and digits), found `{subject}`"),
                ));
            }
            let trial = match cell(c_trial) {
                "" => None,
                t if is_id_part(t) => Some(t.to_owned()),
                t => {
                    return Err(err(
                        line,
                        format!("expected a trial id (letters and digits) or nothing, found `{t}`"),
                    ));
                }
            };
            let file = cell(c_file);
            if file.is_empty() {
                return Err(err(line, "the `file` cell is empty".into()));
            }
            let number = |name: &str, value: &str| {
                value.parse::<u64>().map_err(|_| {
                    err(
                        line,
                        format!("`{name}` must be a whole number, found `{value}`"),
                    )
                })
            };
            let bytes = number("bytes", cell(c_bytes))?;
            let frames = match c_frames.map(cell).unwrap_or("") {
                "" => None,
                f => Some(number("frames", f)?),
            };
            let sha256 = match c_sha.map(cell).unwrap_or("") {
                "" => None,
                s if s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit()) => {
                    Some(s.to_ascii_lowercase())
                }
                s => {
                    return Err(err(
                        line,
                        format!("`sha256` must be 64 hex digits, found `{s}`"),
                    ));
                }
            };
            let key = (subject.to_owned(), trial.clone());
            if let Some(&first) = manifest.by_key.get(&key) {
                return Err(err(
                    line,
                    format!(
                        "a second row for {} (the first is on line {})",
                        describe_key(subject, trial.as_deref()),
                        manifest.entries[first].line
                    ),
                ));
            }
            manifest.by_key.insert(key, manifest.entries.len());
            manifest.entries.push(ManifestEntry {
                subject: subject.to_owned(),
                trial,
                file: file.to_owned(),
                bytes,
                frames,
                sha256,
                line,
            });
        }
        Ok(manifest)
    }

    /// Reads and parses a manifest file.
    pub fn read(path: &Path) -> Result<Manifest, SideFileError> {
        Manifest::parse(&read_side_file(path)?, path)
    }

    /// The row of a subject's skeleton (`trial` `None`) or of one of its trials.
    pub fn get(&self, subject: &str, trial: Option<&str>) -> Option<&ManifestEntry> {
        self.by_key
            .get(&(subject.to_owned(), trial.map(str::to_owned)))
            .and_then(|&i| self.entries.get(i))
    }
}

/// "skeleton 01" or "trial 01_02".
pub fn describe_key(subject: &str, trial: Option<&str>) -> String {
    match trial {
        Some(t) => format!("trial {subject}_{t}"),
        None => format!("skeleton {subject}"),
    }
}

/// What a file is compared with its manifest row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileFacts<'a> {
    /// Size in bytes.
    pub bytes: u64,
    /// Frames parsed, for motions that parsed.
    pub frames: Option<u64>,
    /// SHA-256 in lower-case hex.
    pub sha256: Option<&'a str>,
}

/// The differences between a file and its manifest row, as readable sentences (empty when the
/// file matches).
pub fn compare_with_manifest(entry: &ManifestEntry, facts: FileFacts<'_>) -> Vec<String> {
    let mut problems = Vec::new();
    if entry.bytes != facts.bytes {
        problems.push(format!(
            "is {} bytes, the manifest (line {}) says {}",
            facts.bytes, entry.line, entry.bytes
        ));
    }
    if let (Some(expected), Some(found)) = (entry.frames, facts.frames)
        && expected != found
    {
        problems.push(format!(
            "has {found} frames, the manifest (line {}) says {expected}",
            entry.line
        ));
    }
    if let (Some(expected), Some(found)) = (entry.sha256.as_deref(), facts.sha256)
        && expected != found
    {
        problems.push(format!(
            "has SHA-256 {found}, the manifest (line {}) says {expected}",
            entry.line
        ));
    }
    problems
}

/// True when the data looks like CMU's: an index whose text names the CMU database, or a
/// README in one of the input folders (or the folder above) that does.
pub fn looks_like_cmu(inputs: &[PathBuf], index_text: Option<&str>) -> bool {
    let names_cmu = |t: &str| {
        t.contains("mocap.cs.cmu.edu") || t.contains("Carnegie-Mellon Graphics Lab Motion Capture")
    };
    if index_text.is_some_and(names_cmu) {
        return true;
    }
    inputs.iter().any(|dir| {
        let above = dir.parent().map(Path::to_path_buf);
        std::iter::once(dir.clone()).chain(above).any(|d| {
            ["README.md", "README.txt", "README"].iter().any(|name| {
                std::fs::read(d.join(name))
                    .is_ok_and(|bytes| names_cmu(&String::from_utf8_lossy(&bytes)))
            })
        })
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn index_reads_entries_and_ignores_prose() {
        let text = "Carnegie-Mellon Graphics Lab Motion Capture Database\n\nSubject #1 (climb)\n\n\
01_01\tplayground - forward jumps, turn around\r\n01_02\tplayground - climb\n\
not an id\tignored\n05_02\t dance - pirouette \n01_01\tsecond\n";
        let index = TrialIndex::parse(text);
        assert_eq!(index.len(), 3);
        assert_eq!(
            index.description("01", "01"),
            Some("playground - forward jumps, turn around")
        );
        assert_eq!(index.description("05", "02"), Some("dance - pirouette"));
        assert_eq!(index.description("05", "03"), None);
        assert_eq!(index.duplicates, vec!["01_01".to_owned()]);
    }

    const MANIFEST: &str = "subject\ttrial\tfile\tbytes\tframes\tsha256\tsource_repo\tline_endings\n\
01\t\tsubjects/01/01.asf\t7262\t\te993ace64e67bcfeaa378e1818db48dbc80fa1ebc3942c07338498ce5fdbcce5\tx/y\tCRLF\n\
01\t01\tsubjects/01/01_01.amc\t2198779\t2751\t00a0c2889be1b8348ad31af98a1121fc0514984822922811de8564c83406b944\tx/y\tCRLF\n";

    #[test]
    fn manifest_rows_are_found_by_subject_and_trial() {
        let m = Manifest::parse(MANIFEST, Path::new("M.tsv")).unwrap();
        assert_eq!(m.entries.len(), 2);
        let asf = m.get("01", None).unwrap();
        assert_eq!((asf.bytes, asf.frames, asf.line), (7262, None, 2));
        let amc = m.get("01", Some("01")).unwrap();
        assert_eq!(amc.frames, Some(2751));
        assert!(m.get("01", Some("02")).is_none());
        let ok = FileFacts {
            bytes: 2198779,
            frames: Some(2751),
            sha256: amc.sha256.as_deref(),
        };
        assert!(compare_with_manifest(amc, ok).is_empty());
        let bad = FileFacts {
            bytes: 5,
            frames: Some(2750),
            sha256: Some("00"),
        };
        let problems = compare_with_manifest(amc, bad);
        assert_eq!(problems.len(), 3, "{problems:?}");
        assert!(problems[0].contains("line 3"), "{}", problems[0]);
    }

    #[test]
    fn manifest_errors_name_the_file_and_line() {
        let e = Manifest::parse("subject\tfile\tbytes\n", Path::new("M.tsv")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("M.tsv:1: the header has no `trial`"),
            "{e}"
        );
        let text = format!("{MANIFEST}02\t01\tsubjects/02/02_01.amc\tlots\t\t\n");
        let e = Manifest::parse(&text, Path::new("M.tsv")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "M.tsv:4: `bytes` must be a whole number, found `lots`"
        );
        let text = format!("{MANIFEST}01\t01\tagain.amc\t1\t\t\n");
        let e = Manifest::parse(&text, Path::new("M.tsv")).unwrap_err();
        assert!(
            e.to_string()
                .contains("M.tsv:4: a second row for trial 01_01"),
            "{e}"
        );
        let e = Manifest::read(Path::new("no/such/manifest.tsv")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("no/such/manifest.tsv: cannot read"),
            "{e}"
        );
    }

    #[test]
    fn attribution_is_exactly_cmus() {
        assert_eq!(
            CMU_ATTRIBUTION,
            "The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217."
        );
        assert!(looks_like_cmu(&[], Some("see http://mocap.cs.cmu.edu")));
        assert!(!looks_like_cmu(&[], Some("my own captures")));
    }
}
