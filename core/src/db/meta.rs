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

/// One motion-capture trial.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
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
}
