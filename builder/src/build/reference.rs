//! The optional reference files a build reads before the data: the trial index (descriptions,
//! the format of CMU's `index.txt`) and the manifest (the format of `MANIFEST.tsv`).

use super::BuildOptions;
use crate::cmu::{Manifest, TrialIndex};
use anyhow::{Context, Result, bail};
use std::path::Path;

/// The trial index and the manifest, each when the options name one.
pub(super) struct ReferenceFiles {
    /// The index file's text, kept to tell whether the input looks like CMU data.
    pub index_text: Option<String>,
    /// The trial descriptions.
    pub index: Option<TrialIndex>,
    /// The files to check the input against.
    pub manifest: Option<Manifest>,
}

impl ReferenceFiles {
    /// Reads the index and the manifest the options name; an index without a single
    /// description is an error (it is most likely the wrong file).
    pub fn read(options: &BuildOptions) -> Result<ReferenceFiles> {
        let (index_text, index) = match &options.index {
            None => (None, None),
            Some(path) => {
                let text = read_text_option(path, "index")?;
                let index = TrialIndex::parse(&text);
                if index.is_empty() {
                    bail!(
                        "{}: no trial descriptions found (expected lines `SUBJECT_TRIAL<TAB>description`)",
                        path.display()
                    );
                }
                (Some(text), Some(index))
            }
        };
        let manifest = match &options.manifest {
            Some(path) => Some(Manifest::read(path)?),
            None => None,
        };
        Ok(ReferenceFiles {
            index_text,
            index,
            manifest,
        })
    }

    /// Whether the input files must be hashed: only when the manifest lists a SHA-256 digest to
    /// compare with (otherwise the digest would be computed and never read).
    pub fn wants_digests(&self) -> bool {
        self.manifest
            .as_ref()
            .is_some_and(|m| m.entries.iter().any(|e| e.sha256.is_some()))
    }
}

/// The text of a file the options name, without its trailing blanks.
fn read_text_option(path: &Path, what: &str) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the {what} file {}", path.display()))?;
    Ok(text.trim_end().to_owned())
}
