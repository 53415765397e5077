//! What a build is asked to do: [`BuildOptions`], the metadata texts and the view-set syntax of
//! the command line, and the check that the options make sense before any file is read.

use anyhow::{Result, bail};
use kamae_core::ViewSet;
use std::path::PathBuf;

/// The texts stored in the database's [`DbMeta`](kamae_core::db::DbMeta); `None` takes the
/// default (CMU's texts when the input looks like CMU data, see
/// [`cmu::looks_like_cmu`](crate::cmu::looks_like_cmu)).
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
    /// Frames a second of the AMC files, which do not say (CMU's are 120).
    pub amc_fps: f32,
    /// How BVH files are imported: joint map, units, up axis, leading T-pose.
    pub bvh: crate::bvh::ImportOptions,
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
            amc_fps: 120.0,
            bvh: crate::bvh::ImportOptions::default(),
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

/// Step 0 of a build: fails on options that cannot make a database (a zero stride, a dedup
/// threshold outside 1 to 90, no input folder, an empty view set), before any file is read.
pub(super) fn check_options(options: &BuildOptions) -> Result<()> {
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
    if !(options.amc_fps.is_finite() && (1.0..=10_000.0).contains(&options.amc_fps)) {
        bail!(
            "the AMC frame rate must be from 1 to 10,000 frames a second, not {}",
            options.amc_fps
        );
    }
    Ok(())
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
}
