//! What a database says about itself: where the data came from and under what terms, how it
//! was built, and its motion-capture trials.

use serde::{Deserialize, Serialize};

/// Where the data came from and under what terms.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DbMeta {
    /// A title for the About box ("CMU Graphics Lab Motion Capture, 201 trials").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub title: String,
    /// Provenance: the source of the data, how it was gathered.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub provenance: String,
    /// Licence / usage terms of the data.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub licence: String,
    /// The attribution line the data's owners require.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub attribution: String,
    /// How the database was built.
    pub build: BuildParams,
}

/// How a database was built.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Every `stride`-th frame was sampled.
    pub stride: u32,
    /// The paper's greedy dedup threshold, if it was used.
    pub dedup_threshold: Option<u32>,
    /// The tool and version that built it ("kamae-builder 0.1.0").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub builder: String,
    /// Further facts (frames read, trials skipped, ...).
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub notes: Vec<Note>,
}

/// A key/value fact about a build.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Note {
    /// What the fact is about ("frames read").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub key: String,
    /// The fact ("295883").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub value: String,
}

/// The file format a trial was read from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum SourceFormat {
    /// Acclaim ASF skeleton and AMC motion (the CMU files).
    #[default]
    Amc,
    /// Biovision hierarchy (BVH).
    Bvh,
}

impl SourceFormat {
    /// The format's usual name ("ASF/AMC", "BVH").
    pub fn label(self) -> &'static str {
        match self {
            SourceFormat::Amc => "ASF/AMC",
            SourceFormat::Bvh => "BVH",
        }
    }
}

/// The frame time of AMC files, which do not store one: CMU captured at 120 frames a second.
pub const DEFAULT_AMC_FRAME_TIME_S: f32 = 1.0 / 120.0;

/// One motion-capture trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Subject id as in the CMU naming ("01", "118").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub subject: String,
    /// Trial id ("01").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub trial: String,
    /// Description from the index file, or empty.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub description: String,
    /// Index of the subject's skeleton.
    pub skeleton: u16,
    /// Frames in the source file.
    pub frame_count: u32,
    /// Source file name relative to the input folder.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub file: String,
    /// Seconds between two frames of the source file (BVH `Frame Time`; for AMC the builder's
    /// `--amc-fps`). Stored poses are `stride` source frames apart.
    pub frame_time_s: f32,
    /// The format the trial was read from.
    pub source: SourceFormat,
    /// The trial's own licence or usage terms; empty when the database's
    /// ([`DbMeta::licence`]) apply.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub licence: String,
    /// The trial's own attribution line; empty when the database's
    /// ([`DbMeta::attribution`]) applies.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub attribution: String,
}

impl Default for Trial {
    /// An empty AMC trial at CMU's 120 frames a second.
    fn default() -> Self {
        Trial {
            subject: String::new(),
            trial: String::new(),
            description: String::new(),
            skeleton: 0,
            frame_count: 0,
            file: String::new(),
            frame_time_s: DEFAULT_AMC_FRAME_TIME_S,
            source: SourceFormat::Amc,
            licence: String::new(),
            attribution: String::new(),
        }
    }
}

impl Trial {
    /// The licence that applies to this trial: its own, or else the database's.
    pub fn licence_or<'a>(&'a self, meta: &'a DbMeta) -> &'a str {
        if self.licence.is_empty() {
            &meta.licence
        } else {
            &self.licence
        }
    }

    /// The attribution that applies to this trial: its own, or else the database's.
    pub fn attribution_or<'a>(&'a self, meta: &'a DbMeta) -> &'a str {
        if self.attribution.is_empty() {
            &meta.attribution
        } else {
            &self.attribution
        }
    }
}

impl DbMeta {
    /// Every distinct attribution line of the database and its trials, the database's first,
    /// empty ones left out: what an About box must show.
    pub fn attributions<'a>(&'a self, trials: &'a [Trial]) -> Vec<&'a str> {
        let mut lines: Vec<&str> = Vec::new();
        let all = std::iter::once(self.attribution.as_str())
            .chain(trials.iter().map(|t| t.attribution.as_str()));
        for line in all {
            if !line.trim().is_empty() && !lines.contains(&line) {
                lines.push(line);
            }
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attributions_list_each_line_once_the_databases_first() {
        let meta = DbMeta {
            attribution: "A".into(),
            ..DbMeta::default()
        };
        let trial = |attribution: &str| Trial {
            attribution: attribution.into(),
            ..Trial::default()
        };
        let trials = [trial(""), trial("B"), trial("A"), trial("B"), trial(" ")];
        assert_eq!(meta.attributions(&trials), ["A", "B"]);
        assert_eq!(trials[0].attribution_or(&meta), "A");
        assert_eq!(trials[1].attribution_or(&meta), "B");
        assert!(DbMeta::default().attributions(&[]).is_empty());
    }
}
