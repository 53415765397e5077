//! Step 2 of a build, **read**: the skeletons, then the motions, on every core (rayon), each
//! motion sampled at the stride. A broken file is kept as the reason it is broken; the
//! [assemble](super::assemble) step turns that into a skipped trial.

use super::find::{BvhFile, TrialFile};
use super::progress::Progress;
use crate::acclaim::{self, AcclaimError, Asf};
use crate::bvh::{self, BvhError, Converted, ImportOptions};
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::path::Path;

/// What the manifest check needs to know of a file that could be read.
pub(super) struct SizeAndDigest {
    /// Its size in bytes.
    pub bytes: u64,
    /// Its SHA-256 digest in lower-case hex, when the manifest wants digests.
    pub sha256: Option<String>,
}

/// A parsed skeleton, or why not.
pub(super) struct SkeletonRead {
    /// The skeleton, or why it cannot be used (without the file name).
    pub asf: Result<Asf, String>,
    /// The file's facts, when it could be read at all.
    pub facts: Option<SizeAndDigest>,
}

/// A parsed and sampled trial, or why not.
pub(super) struct TrialRead {
    /// The sampled motion, or why it cannot be used (without the file name).
    pub motion: Result<SampledMotion, String>,
    /// The file's facts, when it could be read at all.
    pub facts: Option<SizeAndDigest>,
}

/// The frames of a motion taken at the stride.
pub(super) struct SampledMotion {
    /// Frames in the whole motion.
    pub frames: usize,
    /// The sampled frames: the frame number and its channel values.
    pub poses: Vec<(u32, Vec<f32>)>,
}

/// Everything step 2 read, for the manifest check and the assembly.
pub(super) struct Reads<'a> {
    /// Each skeleton file once, by path.
    pub skeletons: HashMap<&'a Path, SkeletonRead>,
    /// One entry per trial, in the trials' order; `None` when its skeleton could not be used
    /// (so the motion was not read).
    pub trials: Vec<Option<TrialRead>>,
}

/// Step 2 of a build: reads and parses every skeleton the trials use, then every motion whose
/// skeleton parsed, sampling every `stride`-th frame; with `hash`, also takes each file's
/// SHA-256. The result is in the trials' order whatever the thread count.
pub(super) fn read_all<'a>(
    trials: &'a [TrialFile],
    stride: u32,
    hash: bool,
    progress: &Progress,
) -> Reads<'a> {
    let mut asf_paths: Vec<&Path> = trials.iter().map(|t| t.asf.as_path()).collect();
    asf_paths.sort();
    asf_paths.dedup();
    let skeletons: HashMap<&Path, SkeletonRead> = asf_paths
        .par_iter()
        .map(|&p| (p, read_skeleton(p, hash)))
        .collect();
    let total_bytes: u64 = trials.iter().map(|t| t.bytes).sum();
    let bar = progress.bar(total_bytes, "reading motions", true);
    let stride = stride as usize;
    let trial_reads: Vec<Option<TrialRead>> = trials
        .par_iter()
        .map(|t| {
            let read = match skeletons.get(t.asf.as_path()).map(|s| &s.asf) {
                Some(Ok(asf)) => Some(read_trial(&t.amc, asf, stride, hash)),
                _ => None,
            };
            bar.inc(t.bytes);
            read
        })
        .collect();
    bar.finish_and_clear();
    Reads {
        skeletons,
        trials: trial_reads,
    }
}

/// A file read whole, with its digest when the manifest wants one.
struct ReadFile {
    bytes: Vec<u8>,
    sha256: Option<String>,
}

/// Reads `path` whole, and with `hash` takes its SHA-256.
fn read_file(path: &Path, hash: bool) -> std::io::Result<ReadFile> {
    let bytes = std::fs::read(path)?;
    let sha256 = hash.then(|| {
        let digest = Sha256::digest(&bytes);
        digest.iter().map(|b| format!("{b:02x}")).collect()
    });
    Ok(ReadFile { bytes, sha256 })
}

/// An Acclaim error without its file name (the report names the file): "line 43: ...".
fn describe_acclaim_error(e: &AcclaimError) -> String {
    match e.line {
        Some(line) => format!("line {line}: {}", e.kind),
        None => e.kind.to_string(),
    }
}

/// Reads and parses one skeleton file.
fn read_skeleton(path: &Path, hash: bool) -> SkeletonRead {
    match read_file(path, hash) {
        Err(e) => SkeletonRead {
            asf: Err(format!("cannot read the file: {e}")),
            facts: None,
        },
        Ok(file) => {
            let ReadFile { bytes, sha256 } = file;
            let facts = Some(SizeAndDigest {
                bytes: bytes.len() as u64,
                sha256,
            });
            let asf = acclaim::text_from_bytes(bytes, path)
                .and_then(|text| acclaim::parse_asf(&text, path))
                .map_err(|e| describe_acclaim_error(&e));
            SkeletonRead { asf, facts }
        }
    }
}

/// Reads and parses one motion file against its skeleton, and samples it.
fn read_trial(path: &Path, asf: &Asf, stride: usize, hash: bool) -> TrialRead {
    match read_file(path, hash) {
        Err(e) => TrialRead {
            motion: Err(format!("cannot read the file: {e}")),
            facts: None,
        },
        Ok(file) => {
            let ReadFile { bytes, sha256 } = file;
            let facts = Some(SizeAndDigest {
                bytes: bytes.len() as u64,
                sha256,
            });
            let motion = acclaim::text_from_bytes(bytes, path)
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

/// A BVH file's texts from the `NAME.json` beside it (every field optional).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BvhTexts {
    /// The trial's description.
    #[serde(default)]
    pub description: String,
    /// Its licence or usage terms.
    #[serde(default)]
    pub licence: String,
    /// Its attribution line.
    #[serde(default)]
    pub attribution: String,
    /// Where it came from.
    #[serde(default)]
    pub source: String,
}

/// A converted and sampled BVH file, or why not.
pub(super) struct BvhRead {
    /// The converted file and its sampled frames, or why it cannot be used (without the file
    /// name).
    pub read: Result<(Converted, SampledMotion, BvhTexts), String>,
}

/// A BVH error without its file name (the report names the file): "line 43: ...".
fn describe_bvh_error(e: &BvhError) -> String {
    match e.line {
        Some(line) => format!("line {line}: {}", e.kind),
        None => e.kind.to_string(),
    }
}

/// Step 2 for BVH files: reads, converts and samples every file (on every core), with its
/// `NAME.json` when there is one. In the files' order whatever the thread count.
pub(super) fn read_all_bvh(
    files: &[BvhFile],
    stride: u32,
    options: &ImportOptions,
    progress: &Progress,
) -> Vec<BvhRead> {
    let total: u64 = files.iter().map(|f| f.bytes).sum();
    let bar = progress.bar(total, "reading BVH files", true);
    let stride = stride as usize;
    let reads = files
        .par_iter()
        .map(|f| {
            let read = read_bvh(&f.path, stride, options);
            bar.inc(f.bytes);
            BvhRead { read }
        })
        .collect();
    bar.finish_and_clear();
    reads
}

fn read_bvh(
    path: &Path,
    stride: usize,
    options: &ImportOptions,
) -> Result<(Converted, SampledMotion, BvhTexts), String> {
    let text = bvh::read_text(path).map_err(|e| describe_bvh_error(&e))?;
    let converted = bvh::import(&text, path, options).map_err(|e| describe_bvh_error(&e))?;
    let sampled = SampledMotion {
        frames: converted.frames_in_file,
        poses: converted
            .motion
            .frames()
            .step_by(stride.max(1))
            .map(|(n, values)| (n, values.to_vec()))
            .collect(),
    };
    let json = path.with_extension("json");
    let texts = if json.is_file() {
        let text = std::fs::read_to_string(&json)
            .map_err(|e| format!("cannot read {}: {e}", json.display()))?;
        serde_json::from_str(&text).map_err(|e| {
            format!(
                "{}:{}: not the texts of a BVH trial (description, licence, attribution, source): {e}",
                json.display(),
                e.line()
            )
        })?
    } else {
        BvhTexts::default()
    };
    Ok((converted, sampled, texts))
}
