//! The checks a database's tables pass before anything is derived from them: sizes within
//! bounds, tables that agree with each other, indices in range, finite numbers.

use super::error::DbError;
use super::format::StoredDb;
use crate::joints::JOINT_COUNT;
use crate::skeleton::Dof;

/// The most views a database may have. Features are derived at load time (poses x views), so
/// without this bound a small file naming many views could demand gigabytes; 4,096 views is
/// about a 6-degree grid over the whole sphere, far denser than retrieval needs.
pub const MAX_VIEWS: usize = 4096;
/// The most features (poses x views) a database may derive: 2^25, 28 times the default
/// database's 1.2 million (the whole CMU library at the paper's 24 views would have about 17
/// million) and about 1.7 GB at the peak of loading: 50 bytes a feature, measured as the peak
/// resident set of `kamae-builder info` between the default and the stride-1 libraries
/// (BENCHMARKS.md); some 16 of them stay (the index with its group bounds).
pub const MAX_FEATURES: u64 = 1 << 25;

/// Checks the tables of a database (see the module docs).
pub(super) fn validate(s: &StoredDb) -> Result<(), DbError> {
    let invalid = |m: String| Err(DbError::Invalid(m));
    if s.views.views.is_empty() {
        return invalid("the view set is empty".into());
    }
    if s.views.views.len() > MAX_VIEWS {
        return invalid(format!(
            "{} views is more than a database may have (at most {MAX_VIEWS})",
            s.views.len()
        ));
    }
    for (i, v) in s.views.views.iter().enumerate() {
        if !(v.azimuth_deg.is_finite() && v.elevation_deg.is_finite() && v.roll_deg.is_finite()) {
            return invalid(format!("view {i} has a non-finite angle"));
        }
    }
    if s.skeletons.len() > u16::MAX as usize + 1 {
        return invalid(format!("{} skeletons is too many", s.skeletons.len()));
    }
    for (index, skeleton) in s.skeletons.iter().enumerate() {
        skeleton
            .validate()
            .map_err(|source| DbError::Skeleton { index, source })?;
    }
    s.ranges.validate().map_err(DbError::Invalid)?;
    for (i, t) in s.trials.iter().enumerate() {
        if t.skeleton as usize >= s.skeletons.len() {
            return invalid(format!(
                "trial {i} ({}_{}) names skeleton {}, but there are {}",
                t.subject,
                t.trial,
                t.skeleton,
                s.skeletons.len()
            ));
        }
        if !(t.frame_time_s.is_finite() && t.frame_time_s > 0.0) {
            return invalid(format!(
                "trial {i} ({}_{}) has frame time {} s, expected a positive number",
                t.subject, t.trial, t.frame_time_s
            ));
        }
    }
    let n = s.pose_trial.len();
    // Before the tables' agreement: this bound is what keeps a small file from demanding a
    // huge index, whatever else is wrong with it.
    let features = n as u64 * s.views.len() as u64;
    if features > MAX_FEATURES {
        return invalid(format!(
            "{n} poses x {} views = {features} features is more than a database may have \
             (at most {MAX_FEATURES})",
            s.views.len()
        ));
    }
    if s.pose_frame.len() != n
        || s.pose_yaw.len() != n
        || s.pose_joints_mm.len() != n * 3 * JOINT_COUNT
    {
        return invalid(format!(
            "pose tables disagree: {n} trials, {} frames, {} yaws, {} joint values (expected {})",
            s.pose_frame.len(),
            s.pose_yaw.len(),
            s.pose_joints_mm.len(),
            n * 3 * JOINT_COUNT
        ));
    }
    if !s.kept.is_empty() && s.kept.len() as u64 != features.div_ceil(64) {
        return invalid(format!(
            "kept-feature bitset has {} words; {} poses x {} views need {}",
            s.kept.len(),
            n,
            s.views.len(),
            features.div_ceil(64)
        ));
    }
    Ok(())
}

/// Where each pose's rotation and translation values start in the channel tables (`kinds`:
/// each skeleton's channels), checking that the tables hold exactly what the poses need.
pub(super) fn channel_offsets(
    stored: &StoredDb,
    kinds: &[Vec<Dof>],
) -> Result<(Vec<u32>, Vec<u32>), DbError> {
    let mut rotation_start = Vec::with_capacity(stored.pose_trial.len() + 1);
    let mut translation_start = Vec::with_capacity(stored.pose_trial.len() + 1);
    let (mut r, mut t) = (0u64, 0u64);
    let per_skeleton: Vec<(u64, u64)> = kinds
        .iter()
        .map(|k| {
            let rot = k.iter().filter(|d| d.is_rotation()).count() as u64;
            (rot, k.len() as u64 - rot)
        })
        .collect();
    for (p, &trial) in stored.pose_trial.iter().enumerate() {
        let skeleton = stored
            .trials
            .get(trial as usize)
            .map(|t| t.skeleton as usize)
            .ok_or_else(|| {
                DbError::Invalid(format!(
                    "pose {p} names trial {trial}, but there are {} trials",
                    stored.trials.len()
                ))
            })?;
        let &(rc, tc) = per_skeleton.get(skeleton).ok_or_else(|| {
            DbError::Invalid(format!(
                "trial {trial} names skeleton {skeleton}, but there are {}",
                kinds.len()
            ))
        })?;
        rotation_start.push(
            u32::try_from(r).map_err(|_| DbError::Invalid("too many channel values".into()))?,
        );
        translation_start.push(
            u32::try_from(t).map_err(|_| DbError::Invalid("too many channel values".into()))?,
        );
        r += rc;
        t += tc;
    }
    if r != stored.rotations.len() as u64 || (t != stored.translations.len() as u64) {
        // While building, the arrays are filled exactly; a loaded file must agree too.
        return Err(DbError::Invalid(format!(
            "poses need {r} rotation and {t} translation values; the file has {} and {}",
            stored.rotations.len(),
            stored.translations.len()
        )));
    }
    Ok((rotation_start, translation_start))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    #[test]
    fn a_consistent_database_passes() {
        let db = synthetic::random_database(3, 2);
        assert!(validate(&db.stored).is_ok());
    }

    #[test]
    fn view_counts_are_bounded() {
        let db = synthetic::random_database(2, 5);
        let mut empty = db.stored.clone();
        empty.views.views.clear();
        assert!(matches!(validate(&empty), Err(DbError::Invalid(m)) if m.contains("empty")));
        let mut many = db.stored.clone();
        many.views.views = vec![crate::view::View::default(); MAX_VIEWS + 1];
        assert!(matches!(validate(&many), Err(DbError::Invalid(m)) if m.contains("views")));
    }

    #[test]
    fn tables_that_disagree_fail() {
        let db = synthetic::random_database(2, 5);
        let mut short = db.stored.clone();
        short.pose_frame.pop();
        assert!(matches!(validate(&short), Err(DbError::Invalid(m)) if m.contains("disagree")));
        let mut channels = db.stored.clone();
        channels.rotations.pop();
        let kinds: Vec<Vec<Dof>> = channels
            .skeletons
            .iter()
            .map(|s| s.channels().collect())
            .collect();
        assert!(channel_offsets(&channels, &kinds).is_err());
    }
}
