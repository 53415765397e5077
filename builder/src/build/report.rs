//! The closing summary of a build ([`BuildReport`]) and how it reads on the terminal.

use super::ManifestReport;
use super::find::Skipped;
use kamae_core::display::thousands;
use std::fmt;
use std::time::Duration;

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
    /// The BVH files whose first frame (a T-pose) was dropped, relative to their input folder.
    pub lost_first_frame: Vec<String>,
    /// The `source` texts of the BVH files' `NAME.json`, by file (relative to its input).
    pub bvh_sources: Vec<(String, String)>,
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
        if !self.lost_first_frame.is_empty() {
            writeln!(
                f,
                "T-pose:   the first frame (a T-pose) dropped from {} BVH files:",
                self.lost_first_frame.len()
            )?;
            for file in &self.lost_first_frame {
                writeln!(f, "  {file}")?;
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strides_read_as_ordinals() {
        assert_eq!(every_nth_frame(1), "every frame");
        assert_eq!(every_nth_frame(2), "every 2nd frame");
        assert_eq!(every_nth_frame(6), "every 6th frame");
        assert_eq!(every_nth_frame(12), "every 12th frame");
        assert_eq!(every_nth_frame(23), "every 23rd frame");
    }
}
