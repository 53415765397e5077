//! `info`, `dump` and `render`: looking into a database.

use crate::query::{JointMap, Source};
use anyhow::{Context, Result, bail};
use kamae_core::display::thousands;
use kamae_core::render::{Figure, RenderStyle, render_png};
use kamae_core::{Database, View};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;
use std::time::Duration;

/// Parses a view `az,el[,roll]` in degrees (the core's convention, [`kamae_core::view`]).
pub fn parse_view(text: &str) -> Result<View, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if !(2..=3).contains(&parts.len()) {
        return Err(format!(
            "`{text}` is not a view: expected `azimuth,elevation` or `azimuth,elevation,roll` in degrees"
        ));
    }
    let mut values = [0.0f32; 3];
    for (v, p) in values.iter_mut().zip(&parts) {
        *v = p
            .parse::<f32>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{text}`: `{p}` is not a finite number of degrees"))?;
    }
    Ok(View::new(values[0], values[1]).with_roll(values[2]))
}

/// The `info` text of a database: counts, views, build parameters, sources, provenance.
pub fn info_text(db: &Database, file: &Path, file_bytes: u64, load_time: Duration) -> String {
    let mut s = String::new();
    let meta = db.meta();
    let _ = writeln!(s, "file:        {}", file.display());
    let _ = writeln!(
        s,
        "size:        {} bytes ({:.2} MB); loaded and validated in {:.1} ms",
        thousands(file_bytes),
        file_bytes as f64 / 1e6,
        load_time.as_secs_f64() * 1e3
    );
    let _ = writeln!(s, "title:       {}", meta.title);
    let with_features = (0..db.pose_count())
        .filter(|&p| !db.index().pose_features(p).is_empty())
        .count();
    let _ = writeln!(
        s,
        "poses:       {} ({} with at least one feature)",
        thousands(db.pose_count() as u64),
        thousands(with_features as u64)
    );
    let _ = writeln!(
        s,
        "features:    {} of {} possible (index: {:.1} MB in memory)",
        thousands(db.feature_count() as u64),
        thousands((db.pose_count() * db.views().len()) as u64),
        db.index().heap_bytes() as f64 / 1e6
    );
    let _ = writeln!(
        s,
        "trials:      {} of {} subjects ({} skeletons)",
        db.trials().len(),
        db.trials()
            .iter()
            .map(|t| t.subject.as_str())
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        db.skeletons().len()
    );
    let views = db.views();
    let _ = writeln!(
        s,
        "views:       {} ({} views; azimuth/elevation/roll in degrees: {})",
        views.name,
        views.len(),
        views
            .views
            .iter()
            .map(|v| format!("{}/{}/{}", v.azimuth_deg, v.elevation_deg, v.roll_deg))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let b = &meta.build;
    let _ = writeln!(
        s,
        "build:       {}; {}; {}",
        b.builder,
        crate::build::every_nth_frame(b.stride),
        match b.dedup_threshold {
            Some(t) => format!("greedy dedup at {t}"),
            None => "no dedup".to_owned(),
        }
    );
    for note in &b.notes {
        let _ = writeln!(s, "  {}: {}", note.key, note.value);
    }
    let mut by_subject: BTreeMap<(u64, &str), (usize, usize, u64)> = BTreeMap::new();
    let mut poses_of_trial = vec![0usize; db.trials().len()];
    let mut last = 0;
    for p in 0..db.pose_count() as u32 {
        if let Some(pose) = db.pose(p) {
            // Poses are stored trial by trial: look further only when the trial changes.
            if !db
                .trials()
                .get(last)
                .is_some_and(|t| std::ptr::eq(t, pose.trial))
            {
                last = db
                    .trials()
                    .iter()
                    .position(|t| std::ptr::eq(t, pose.trial))
                    .unwrap_or(0);
            }
            if let Some(n) = poses_of_trial.get_mut(last) {
                *n += 1;
            }
        }
    }
    for (t, trial) in db.trials().iter().enumerate() {
        let key = (
            trial.subject.parse::<u64>().unwrap_or(u64::MAX),
            trial.subject.as_str(),
        );
        let e = by_subject.entry(key).or_default();
        e.0 += 1;
        e.1 += poses_of_trial[t];
        e.2 += u64::from(trial.frame_count);
    }
    let _ = writeln!(s, "sources:     subject: trials, frames, poses");
    for ((_, subject), (trials, poses, frames)) in &by_subject {
        let _ = writeln!(
            s,
            "  {subject}: {trials} {}, {} frames, {} poses",
            if *trials == 1 { "trial" } else { "trials" },
            thousands(*frames),
            thousands(*poses as u64)
        );
    }
    let or_none = |t: &str| {
        if t.is_empty() {
            "(none)".to_owned()
        } else {
            t.to_owned()
        }
    };
    // Formats and frame rates: (format, frames a second in hundredths) -> trials.
    let mut formats: BTreeMap<(&str, u64), usize> = BTreeMap::new();
    for trial in db.trials() {
        let fps_centi = (100.0 / f64::from(trial.frame_time_s)).round() as u64;
        *formats
            .entry((trial.source.label(), fps_centi))
            .or_default() += 1;
    }
    for (i, ((format, fps_centi), trials)) in formats.iter().enumerate() {
        let _ = writeln!(
            s,
            "{} {format}: {trials} {} at {} frames a second",
            if i == 0 {
                "formats:    "
            } else {
                "            "
            },
            if *trials == 1 { "trial" } else { "trials" },
            *fps_centi as f64 / 100.0
        );
    }
    let attributions = meta.attributions(db.trials());
    if attributions.is_empty() {
        let _ = writeln!(s, "attribution: (none)");
    }
    for (i, line) in attributions.iter().enumerate() {
        let _ = writeln!(
            s,
            "{} {line}",
            if i == 0 {
                "attribution:"
            } else {
                "            "
            }
        );
    }
    let _ = writeln!(s, "provenance:  {}", or_none(&meta.provenance));
    let _ = writeln!(s, "licence:     {}", or_none(&meta.licence));
    let mut own_terms: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for trial in db.trials().iter().filter(|t| !t.licence.is_empty()) {
        own_terms
            .entry(trial.licence.as_str())
            .or_default()
            .push(format!("{}_{}", trial.subject, trial.trial));
    }
    for (licence, trials) in own_terms {
        let _ = writeln!(s, "  trials {} under: {licence}", trials.join(", "));
    }
    s
}

#[derive(Serialize)]
struct DumpLine {
    pose: u32,
    source: Source,
    joints: JointMap<[f32; 3]>,
}

/// Writes one JSON line per pose: its id, its source and its ten joints in metres (y up; the
/// pelvis at the origin and the figure turned to face +z, as stored).
pub fn dump(db: &Database, mut out: impl Write) -> Result<()> {
    for id in 0..db.pose_count() as u32 {
        let (Some(pose), Some(source)) = (db.pose(id), Source::of(db, id)) else {
            continue;
        };
        let line = DumpLine {
            pose: id,
            source,
            joints: JointMap(pose.joints.map(|j| [j.x, j.y, j.z])),
        };
        serde_json::to_writer(&mut out, &line).context("cannot encode a pose")?;
        out.write_all(b"\n").context("cannot write")?;
    }
    out.flush().context("cannot write")?;
    Ok(())
}

/// Renders pose `id` from `view` as a `size` × `size` PNG with the core's thumbnail renderer.
pub fn render_pose(db: &Database, id: u32, view: &View, size: u32) -> Result<Vec<u8>> {
    if id as usize >= db.pose_count() {
        bail!(
            "no pose {id}: the database has {} poses (0 to {})",
            db.pose_count(),
            db.pose_count().saturating_sub(1)
        );
    }
    let figure = Figure::of_pose(db, id).with_context(|| format!("pose {id} cannot be drawn"))?;
    render_png(&figure, view, size, size, &RenderStyle::default())
        .with_context(|| format!("cannot render pose {id} at {size} px"))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use kamae_core::synthetic;

    #[test]
    fn views_parse() {
        assert_eq!(parse_view("45,30").unwrap(), View::new(45.0, 30.0));
        assert_eq!(
            parse_view(" -90, 0 , 15").unwrap(),
            View::new(-90.0, 0.0).with_roll(15.0)
        );
        for bad in ["45", "1,2,3,4", "a,0", "inf,0", ""] {
            assert!(parse_view(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn info_dump_and_render_work_on_a_small_database() {
        let db = synthetic::random_database(12, 4);
        let info = info_text(&db, Path::new("x.kamae"), 1234, Duration::from_millis(3));
        assert!(info.contains("poses:       12"), "{info}");
        assert!(info.contains("paper-24"), "{info}");
        assert!(
            info.contains("formats:     ASF/AMC: 1 trial at 120 frames a second"),
            "{info}"
        );
        let mut out = Vec::new();
        dump(&db, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(text.lines().count(), 12);
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["pose"], 0);
        assert_eq!(
            first["joints"]["pelvis"],
            serde_json::json!([0.0, 0.0, 0.0])
        );
        assert!(first["joints"]["left_ankle"][1].as_f64().unwrap() < 0.0);
        let png = render_pose(&db, 3, &View::default(), 64).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(render_pose(&db, 12, &View::default(), 64).is_err());
        assert!(render_pose(&db, 1, &View::default(), 0).is_err());
    }
}
