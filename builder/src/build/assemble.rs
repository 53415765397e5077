//! Step 4 of a build, **assemble**: the trials that were read, in order, become the database's
//! skeletons, trials and poses; the others become skipped files with the reason. Each BVH file
//! brings its own skeleton (named by the file's stem), its frame time and, from the `NAME.json`
//! beside it, its description (else the index's), licence and attribution; the JSON's `source`
//! becomes a build note.

use super::find::{BvhFile, FoundTrials, Skipped, Source, TrialFile};
use super::read::{BvhRead, BvhTexts, Reads, SampledMotion, SkeletonRead, TrialRead};
use super::{BuildOptions, BuildReport};
use crate::acclaim::Asf;
use crate::bvh::Converted;
use crate::cmu::TrialIndex;
use anyhow::{Context, Result, bail};
use kamae_core::db::{NewPose, SourceFormat, Trial};
use kamae_core::skeleton::Skeleton;
use std::collections::{BTreeSet, HashMap};
use std::path::Path;

/// What goes into the database: each skeleton once, the trials and their sampled poses.
pub(super) struct Assembled {
    /// The skeletons, in the order of their first trial.
    pub skeletons: Vec<Skeleton>,
    /// The trials read, in the trials' order.
    pub trials: Vec<Trial>,
    /// The sampled poses of every trial, trial by trial.
    pub poses: Vec<NewPose>,
    /// Distinct subjects among the trials.
    pub subject_count: usize,
}

/// Step 4 of a build: assembles the trials whose motion and skeleton were read, with their
/// descriptions from `index`, and adds the others to the report's skipped files (after those
/// the search found, in trial order). Records the counts in `report`.
pub(super) fn assemble(
    found: &FoundTrials,
    reads: Reads<'_>,
    bvh_reads: Vec<BvhRead>,
    index: Option<&TrialIndex>,
    options: &BuildOptions,
    report: &mut BuildReport,
) -> Result<Assembled> {
    let Reads {
        skeletons: skeleton_reads,
        trials: trial_reads,
    } = reads;
    let mut trial_reads: Vec<Option<Option<TrialRead>>> =
        trial_reads.into_iter().map(Some).collect();
    let mut bvh_reads: Vec<Option<BvhRead>> = bvh_reads.into_iter().map(Some).collect();
    let mut assembler = Assembler {
        index,
        amc_frame_time_s: 1.0 / options.amc_fps,
        skeleton_index: HashMap::new(),
        subjects: BTreeSet::new(),
        described: 0,
        frames: 0,
        skeletons: Vec::new(),
        trials: Vec::new(),
        poses: Vec::new(),
    };
    for source in &found.order {
        match *source {
            Source::Amc(i) => {
                let (Some(t), Some(read)) = (
                    found.trials.get(i),
                    trial_reads.get_mut(i).and_then(Option::take),
                ) else {
                    continue;
                };
                match usable_motion(t, read, &skeleton_reads) {
                    Ok((motion, asf)) => assembler.add(t, motion, asf)?,
                    Err(skipped) => report.skipped.push(skipped),
                }
            }
            Source::Bvh(i) => {
                let (Some(f), Some(read)) = (
                    found.bvh.get(i),
                    bvh_reads.get_mut(i).and_then(Option::take),
                ) else {
                    continue;
                };
                match read.read {
                    Ok((converted, motion, texts)) => {
                        if converted.skipped_first_frame {
                            report.lost_first_frame.push(f.rel.clone());
                        }
                        assembler.add_bvh(f, converted, motion, texts, &mut report.bvh_sources)?;
                    }
                    Err(reason) => report.skipped.push(Skipped {
                        file: f.path.display().to_string(),
                        reason,
                    }),
                }
            }
        }
    }
    report.frames += assembler.frames;
    report.trials_read = assembler.trials.len();
    report.skeletons = assembler.skeletons.len();
    report.poses = assembler.poses.len();
    report.features_total = assembler.poses.len() * report.views;
    report.described = index.map(|_| assembler.described);
    Ok(Assembled {
        skeletons: assembler.skeletons,
        trials: assembler.trials,
        poses: assembler.poses,
        subject_count: assembler.subjects.len(),
    })
}

/// Fails when the assembly cannot make a useful database: with `strict`, on any skipped file
/// or manifest problem; always, when no trial could be read.
pub(super) fn check_usable(report: &BuildReport, strict: bool) -> Result<()> {
    if strict {
        let mut problems: Vec<String> = report.skipped.iter().map(ToString::to_string).collect();
        if let Some(m) = &report.manifest {
            problems.extend(m.problems());
        }
        if !problems.is_empty() {
            bail!(
                "--strict: {} problems:\n  {}",
                problems.len(),
                problems.join("\n  ")
            );
        }
    }
    if report.trials_read == 0 {
        bail!(
            "none of the {} trials found could be read:\n  {}",
            report.trials_found,
            report
                .skipped
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }
    Ok(())
}

/// A trial's sampled motion and its skeleton, or why the trial is skipped.
fn usable_motion<'r>(
    t: &TrialFile,
    read: Option<TrialRead>,
    skeleton_reads: &'r HashMap<&Path, SkeletonRead>,
) -> Result<(SampledMotion, &'r Asf), Skipped> {
    let skip = |reason: String| Skipped {
        file: t.amc.display().to_string(),
        reason,
    };
    match (read, skeleton_reads.get(t.asf.as_path())) {
        (_, Some(SkeletonRead { asf: Err(e), .. })) => Err(skip(format!(
            "its skeleton {} cannot be read: {e}",
            t.asf.display()
        ))),
        (Some(TrialRead { motion: Err(e), .. }), _) => Err(skip(e)),
        (Some(TrialRead { motion: Ok(m), .. }), Some(SkeletonRead { asf: Ok(asf), .. })) => {
            Ok((m, asf))
        }
        _ => Err(skip("its skeleton was not read".into())),
    }
}

/// The assembly under way.
struct Assembler<'a> {
    index: Option<&'a TrialIndex>,
    /// Seconds per AMC frame (from `--amc-fps`).
    amc_frame_time_s: f32,
    /// Where each skeleton file's skeleton went in `skeletons`.
    skeleton_index: HashMap<&'a Path, u16>,
    subjects: BTreeSet<String>,
    /// Trials that got a description from the index.
    described: usize,
    /// Frames in the trials added.
    frames: u64,
    skeletons: Vec<Skeleton>,
    trials: Vec<Trial>,
    poses: Vec<NewPose>,
}

impl<'a> Assembler<'a> {
    /// The number the next trial gets; fails past 65,535 trials (16 bits in the file).
    fn next_trial_id(&self) -> Result<u16> {
        u16::try_from(self.trials.len())
            .ok()
            .filter(|&s| s < u16::MAX)
            .context("more than 65,535 trials")
    }

    /// Adds the sampled poses of trial `trial_id`.
    fn push_poses(&mut self, trial_id: u16, motion: SampledMotion) {
        self.frames += motion.frames as u64;
        self.poses
            .extend(motion.poses.into_iter().map(|(frame, channels)| NewPose {
                trial: trial_id,
                frame,
                channels,
            }));
    }

    /// Adds one BVH trial with its own skeleton (named by the file's stem) and its poses.
    fn add_bvh(
        &mut self,
        f: &BvhFile,
        converted: Converted,
        motion: SampledMotion,
        texts: BvhTexts,
        report_source: &mut Vec<(String, String)>,
    ) -> Result<()> {
        let skeleton = u16::try_from(self.skeletons.len())
            .ok()
            .filter(|&s| s < u16::MAX)
            .context("more than 65,535 skeletons")?;
        if !texts.source.is_empty() {
            report_source.push((f.rel.clone(), texts.source.clone()));
        }
        let mut s = converted.skeleton.clone();
        s.name = Path::new(&f.rel)
            .file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        self.skeletons.push(s);
        let trial_id = self.next_trial_id()?;
        let description = if texts.description.is_empty() {
            self.index
                .and_then(|i| i.description(&f.subject, &f.trial))
                .map(str::to_owned)
                .unwrap_or_default()
        } else {
            texts.description
        };
        self.described += usize::from(!description.is_empty());
        self.subjects.insert(f.subject.clone());
        self.trials.push(Trial {
            subject: f.subject.clone(),
            trial: f.trial.clone(),
            description,
            skeleton,
            frame_count: u32::try_from(motion.frames).unwrap_or(u32::MAX),
            file: f.rel.clone(),
            frame_time_s: converted.frame_time as f32,
            source: SourceFormat::Bvh,
            licence: texts.licence,
            attribution: texts.attribution,
        });
        self.push_poses(trial_id, motion);
        Ok(())
    }

    /// Adds one trial, its skeleton if it is the first trial of that skeleton, and its poses.
    /// Fails past 65,535 skeletons or trials (the file stores their numbers in 16 bits).
    fn add(&mut self, t: &'a TrialFile, motion: SampledMotion, asf: &Asf) -> Result<()> {
        let skeleton = match self.skeleton_index.get(t.asf.as_path()) {
            Some(&s) => s,
            None => {
                let s = u16::try_from(self.skeletons.len())
                    .ok()
                    .filter(|&s| s < u16::MAX)
                    .context("more than 65,535 skeletons")?;
                self.skeletons.push(asf.skeleton.clone());
                self.skeleton_index.insert(t.asf.as_path(), s);
                s
            }
        };
        let trial_id = self.next_trial_id()?;
        let description = self
            .index
            .and_then(|i| i.description(&t.subject, &t.trial))
            .map(str::to_owned);
        self.described += usize::from(description.is_some());
        self.subjects.insert(t.subject.clone());
        self.trials.push(Trial {
            subject: t.subject.clone(),
            trial: t.trial.clone(),
            description: description.unwrap_or_default(),
            skeleton,
            frame_count: u32::try_from(motion.frames).unwrap_or(u32::MAX),
            file: t.rel.clone(),
            frame_time_s: self.amc_frame_time_s,
            source: SourceFormat::Amc,
            licence: String::new(),
            attribution: String::new(),
        });
        self.push_poses(trial_id, motion);
        Ok(())
    }
}
