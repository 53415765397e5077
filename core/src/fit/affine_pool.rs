//! The affine candidate pool: every pose ranked by how well any affine camera explains the
//! sketch, in closed form and with no view at all.
//!
//! The bit search ranks poses by their best stored view, so it misses a pose drawn from between
//! the views. An affine camera (a 2×3 projection) includes every orthographic view, so the
//! residual of the best one bounds every view fit from below; it is computed for all poses at
//! once from the database's [`JointColumns`] by the affine kernel ([`crate::kernels`]).

use super::pose_distance::Distinct;
use super::view_fit::{CentredSketch, Placed, placed_of};
use crate::columns::{AFFINE_MIN_JOINTS, JointColumns};
use crate::db::Database;
use crate::joints::{JOINT_COUNT, Joint};
use crate::kernels::{AffineKernel, AffineSketch};
use crate::query::{Query, Sketch};
use crate::search::Hit;

/// Runs of [`JointColumns::LANES`] poses from which the affine residuals are split over two
/// threads (8,192 poses); below it the scan stays on one thread, where a hand-off would cost
/// more than it saves.
const PARALLEL_MIN_RUNS: usize = 512;
/// Affine-pool poses per parallel task when scoring their stored views (a few hundred
/// nanoseconds a pose).
const PARALLEL_MIN_SCORED: usize = 16;

/// The `n` poses (not among `exclude`) whose ten joints fit the sketch best through an affine
/// camera (`sketch ≈ A · joint + t`, any 2×3 `A`): the residual `Σ|s|² − Σ_c b_cᵀ C⁻¹ b_c` of
/// the view fit's `Moments` in closed form, with no view at all. An orthographic camera is an affine one, so
/// this residual never exceeds the view fit's: a pose drawn from any angle ranks near the top
/// whatever the stored views. Each comes back as a [`Hit`] at its best-scoring stored view under
/// `query`. Empty for fewer than [`AFFINE_MIN_JOINTS`] placed joints.
pub fn affine_pool(
    db: &Database,
    sketch: &Sketch,
    query: &Query,
    n: usize,
    exclude: &[Hit],
) -> Vec<Hit> {
    affine_pool_with_kernel(db, sketch, query, n, exclude, AffineKernel::detect())
}

/// Poses looked at in residual order, per result still wanted, when [`affine_fill`] looks for
/// more distinct poses: enough for a library of every frame, where one moment of a trial is
/// some 60 neighbouring poses and a still pose repeats across trials.
const FILL_POSES_PER_RESULT: usize = 256;

/// Candidates to fill a short result list: poses in the order of `residuals` (the drawn
/// reading's, from [`affine_residuals_of`], with the candidates already fitted set aside by
/// [`Residuals::set_aside`]), skipping every pose near-identical (by its diversity rule) to one
/// of `set` (the results so far, which it takes) or to one taken before it, until `want`
/// are taken or `want * FILL_POSES_PER_RESULT` poses were looked at. Every pose looked at is
/// set aside too, so that a next call goes further down the ranking. On a library of every
/// frame the best poses by residual are mostly neighbouring frames of a few trials, which
/// diversity collapses into one result each; this is what lets a search return the `k`
/// results it asks for.
pub(super) fn affine_fill(
    db: &Database,
    query: &Query,
    residuals: &mut Residuals,
    mut set: Distinct<'_>,
    want: usize,
) -> Vec<Hit> {
    let residuals = &mut residuals.0;
    let limit = want.saturating_mul(FILL_POSES_PER_RESULT);
    let batch = want.saturating_mul(FILL_BATCH_PER_RESULT).max(1);
    let (mut taken, mut looked) = (Vec::with_capacity(want), 0usize);
    // The ranking is taken a batch at a time: each batch is the best poses not looked at yet
    // (those looked at are set aside below), so the batches are the whole ranking's order,
    // and the poses looked at, and taken, are the same as from one ranking of `limit`.
    'ranking: while taken.len() < want && looked < limit {
        let ranked = best_of(residuals, batch.min(limit - looked));
        if ranked.is_empty() {
            break;
        }
        for &(r, p) in &ranked {
            if taken.len() >= want {
                break 'ranking;
            }
            // Looked at: taken now, or near-identical to a result for good (the results only
            // grow), so a later batch or round starts past it.
            residuals[p as usize] = f32::INFINITY;
            looked += 1;
            if set.admit(p) {
                taken.push((r, p));
            }
        }
    }
    best_views(db, query, taken)
}

/// Poses per result still wanted in each batch of [`affine_fill`]'s ranking. Ranking all
/// `want * FILL_POSES_PER_RESULT` poses at once was most of a fill's time on the stride-1
/// library (25,600 poses ordered for 100 results, of which some 3,700 were looked at); the fill
/// looks at 10 to 40 poses per result there, so one batch mostly suffices.
const FILL_BATCH_PER_RESULT: usize = 32;

/// The affine kernel's view of a sketch: the columns of its placed joints.
fn affine_sketch<'a>(columns: &'a JointColumns, centred: &CentredSketch) -> AffineSketch<'a> {
    let mut placed_columns: [[&[i16]; 3]; JOINT_COUNT] = [[&[]; 3]; JOINT_COUNT];
    for (slot, &index) in placed_columns
        .iter_mut()
        .zip(&centred.joints[..centred.count])
    {
        // Placed joints are valid indices by construction (`placed_of`).
        if let Some(joint) = Joint::from_index(index) {
            *slot = [0, 1, 2].map(|axis| columns.column(joint, axis));
        }
    }
    AffineSketch {
        columns: placed_columns,
        whitened: columns.whitened_runs(&centred.joints[..centred.count]),
        sketch: centred.sketch,
        count: centred.count,
        ss: centred.ss,
    }
}

thread_local! {
    /// The residual buffer of this thread's last [`affine_pool`].
    static RESIDUALS: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
}

/// Every pose's affine residual (see [`affine_pool`]) for a sketch, in pose order: the sum of
/// squared distances left by the best affine camera, in units of the sketch's scale squared.
/// Never more than the residual of any view's similarity fit, so a bound on it is a necessary
/// condition for a fit. `None` for fewer than [`AFFINE_MIN_JOINTS`] placed joints or a
/// degenerate sketch.
pub fn affine_residuals(db: &Database, sketch: &Sketch) -> Option<Vec<f32>> {
    let placed = affine_placed(sketch)?;
    let mut residuals = Vec::new();
    affine_residuals_into(
        db,
        &CentredSketch::of(&placed),
        AffineKernel::detect(),
        &mut residuals,
    );
    Some(residuals)
}

/// The placed joints of a sketch the affine residual can rank: at least
/// [`AFFINE_MIN_JOINTS`] of them.
fn affine_placed(sketch: &Sketch) -> Option<Placed> {
    placed_of(sketch).filter(|p| p.count >= AFFINE_MIN_JOINTS)
}

/// Fills `residuals` with every pose's affine residual in pose order, the two halves on the two
/// cores.
fn affine_residuals_into(
    db: &Database,
    centred: &CentredSketch,
    kernel: AffineKernel,
    residuals: &mut Vec<f32>,
) {
    let columns = db.joint_columns();
    let lanes = JointColumns::LANES;
    let runs = columns.padded() / lanes;
    let affine = affine_sketch(columns, centred);
    // The kernels write every value, so the buffer of the last query is only resized, not
    // cleared: zeroing it first wrote 1.2 MB a query on the stride-1 library for nothing.
    residuals.resize(runs * lanes, 0.0);
    if runs >= PARALLEL_MIN_RUNS {
        let (a, b) = residuals.split_at_mut(runs / 2 * lanes);
        rayon::join(
            || residuals_in_pieces(kernel, &affine, 0, a),
            || residuals_in_pieces(kernel, &affine, runs / 2 * lanes, b),
        );
    } else {
        residuals_in_pieces(kernel, &affine, 0, residuals);
    }
    residuals.truncate(columns.poses());
}

/// Poses whose affine residuals are computed between two [`crate::yielding::yield_point`]s:
/// some tens of microseconds of work.
const YIELD_PIECE_POSES: usize = 4096;

/// `kernel`'s affine residuals of poses `first..first + out.len()`, a piece of
/// [`YIELD_PIECE_POSES`] at a time with a yield point before each.
fn residuals_in_pieces(
    kernel: AffineKernel,
    affine: &AffineSketch<'_>,
    first: usize,
    out: &mut [f32],
) {
    // A multiple of every kernel's lanes, so each piece starts on a lane boundary.
    const _: () = assert!(YIELD_PIECE_POSES.is_multiple_of(JointColumns::LANES));
    for (i, piece) in out.chunks_mut(YIELD_PIECE_POSES).enumerate() {
        crate::yielding::yield_point();
        kernel.affine_residuals(affine, first + i * YIELD_PIECE_POSES, piece);
    }
}

/// [`affine_pool`] with a given kernel for the residuals (for benchmarks; one this CPU cannot
/// run falls back to the portable one).
pub fn affine_pool_with_kernel(
    db: &Database,
    sketch: &Sketch,
    query: &Query,
    n: usize,
    exclude: &[Hit],
    kernel: AffineKernel,
) -> Vec<Hit> {
    if n == 0 {
        return Vec::new();
    }
    let Some(mut residuals) = residuals_with_kernel(db, sketch, kernel) else {
        return Vec::new();
    };
    // The residuals go back to this thread's buffer as they drop.
    affine_pool_from(db, query, n, exclude, &mut residuals)
}

/// Every pose's affine residual for one sketch ([`affine_residuals_of`]): the pool is chosen
/// from them ([`affine_pool_from`]) and a fill goes on from them ([`affine_fill`]), so that
/// neither computes them again. Dropped, it gives its buffer back to this thread for the next
/// query.
pub(super) struct Residuals(Vec<f32>);

impl Residuals {
    /// Takes `poses` out of the ranking (their residuals become infinite).
    pub(super) fn set_aside(&mut self, poses: &[u32]) {
        for &p in poses {
            if let Some(r) = self.0.get_mut(p as usize) {
                *r = f32::INFINITY;
            }
        }
    }
}

impl Drop for Residuals {
    fn drop(&mut self) {
        let buffer = std::mem::take(&mut self.0);
        RESIDUALS.with(|r| r.set(buffer));
    }
}

/// Every pose's affine residual for `sketch` (`None` for too few joints or a degenerate
/// sketch), computed before the pool is chosen from them ([`affine_pool_from`]): the product's
/// query computes them right after the bit search, whose hits the pool excludes.
pub(super) fn affine_residuals_of(db: &Database, sketch: &Sketch) -> Option<Residuals> {
    residuals_with_kernel(db, sketch, AffineKernel::detect())
}

fn residuals_with_kernel(
    db: &Database,
    sketch: &Sketch,
    kernel: AffineKernel,
) -> Option<Residuals> {
    let placed = affine_placed(sketch)?;
    // The buffer is kept per thread: at 200 KB a fresh one per query would be fresh pages
    // from the kernel every time.
    let mut values = RESIDUALS.with(|r| r.take());
    affine_residuals_into(db, &CentredSketch::of(&placed), kernel, &mut values);
    Some(Residuals(values))
}

/// [`affine_pool`] from residuals computed before: the `n` poses not among `exclude` with the
/// least residuals, each at its best-scoring stored view under `query`. The residuals are as
/// they were after it (the excluded poses' too), for a fill.
pub(super) fn affine_pool_from(
    db: &Database,
    query: &Query,
    n: usize,
    exclude: &[Hit],
    residuals: &mut Residuals,
) -> Vec<Hit> {
    let residuals = &mut residuals.0;
    // Excluded poses are set aside for the selection, and their residuals kept to be put back.
    let set_aside: Vec<(usize, f32)> = exclude
        .iter()
        .filter_map(|hit| {
            let p = hit.pose as usize;
            let r = residuals.get_mut(p)?;
            Some((p, std::mem::replace(r, f32::INFINITY)))
        })
        .collect();
    let ranked = best_of(residuals, n);
    // Every pose's own residual again, for a fill (which excludes what it is told to).
    for (p, r) in set_aside.into_iter().rev() {
        residuals[p] = r;
    }
    best_views(db, query, ranked)
}

/// The best `n` finite residuals as `(residual, pose)`, by residual, ties by pose id.
///
/// Only the residuals under a bar are collected and ordered: a selection over all of them costs
/// as much as computing them. The bar is taken from [`BAR_SAMPLE`] residuals spread evenly over
/// the poses, at the rank about `2n` of all would have; when fewer than `n` pass it (the
/// sample misjudged the spread, or many of the best were set aside), from four times the rank,
/// and so on, until every finite residual passes. Any bar that `n` pass gives the same best `n`.
fn best_of(residuals: &[f32], n: usize) -> Vec<(f32, u32)> {
    if n == 0 {
        return Vec::new();
    }
    let step = (residuals.len() / BAR_SAMPLE).max(1);
    let mut sample: Vec<f32> = residuals
        .iter()
        .step_by(step)
        .copied()
        .filter(|r| r.is_finite())
        .collect();
    let collect = |bar: f32| -> Vec<u64> {
        const CHUNK: usize = 64;
        // Room for what a bar about 2n pass lets through, never more than there are poses:
        // the fill asks for up to 256 poses per missing result, far more than a small
        // library holds.
        let mut passed = Vec::with_capacity(n.saturating_mul(4).min(residuals.len()));
        for (c, chunk) in residuals.chunks(CHUNK).enumerate() {
            // Most chunks hold no pose under the bar: a branch-free count (which vectorises)
            // rules them out before any pose is looked at.
            if chunk.iter().map(|&r| u32::from(r <= bar)).sum::<u32>() == 0 {
                continue;
            }
            for (i, &r) in chunk.iter().enumerate() {
                if r <= bar && r.is_finite() {
                    passed.push(rank_key(r, (c * CHUNK + i) as u32));
                }
            }
        }
        passed
    };
    let mut rank = (2 * n).div_ceil(step) + 4;
    let mut ranked = loop {
        let bar = if rank < sample.len() {
            *sample.select_nth_unstable_by(rank, f32::total_cmp).1
        } else {
            f32::INFINITY
        };
        let passed = collect(bar);
        if passed.len() >= n || bar == f32::INFINITY {
            break passed;
        }
        rank = rank.saturating_mul(4);
    };
    keep_best(&mut ranked, n);
    ranked.into_iter().map(from_rank_key).collect()
}

/// A `(residual, pose)` pair as one integer that orders as the pair does: by the residual in
/// [`f32::total_cmp`]'s order, then by the pose id. With the fill's batch (some 2,700 pairs on
/// the stride-1 library) ordered by a comparison of pairs, its ranking took 202 µs a query (the
/// app's configuration, ten joints); as integers, 153 µs (BENCHMARKS.md).
fn rank_key(residual: f32, pose: u32) -> u64 {
    // `total_cmp`'s own mapping (negative values' other bits flipped, so that the bits order
    // as signed integers do), then the sign bit flipped so that they order as unsigned ones.
    let bits = residual.to_bits();
    let ordered = bits ^ ((((bits as i32) >> 31) as u32) >> 1) ^ SIGN_BIT;
    (u64::from(ordered) << 32) | u64::from(pose)
}

/// The `(residual, pose)` pair of a [`rank_key`].
fn from_rank_key(key: u64) -> (f32, u32) {
    let ordered = (key >> 32) as u32 ^ SIGN_BIT;
    // The same flip again: it depends on the sign bit only, which it leaves alone.
    let bits = ordered ^ ((((ordered as i32) >> 31) as u32) >> 1);
    (f32::from_bits(bits), key as u32)
}

/// An `f32`'s sign bit.
const SIGN_BIT: u32 = 1 << 31;

/// Residuals [`best_of`] samples to choose its bar, spread evenly over the poses: enough for a
/// bar near the rank it aims at, few enough to select from in some 10 µs (a sample of every
/// 16th residual, 18,500 on the stride-1 library, took some 90 µs a call, half of the fill's
/// ranking).
const BAR_SAMPLE: usize = 4096;

/// Keeps the best `n` of `(residual, pose)` pairs ([`rank_key`]s), ordered by residual, ties by
/// pose id.
fn keep_best(ranked: &mut Vec<u64>, n: usize) {
    if ranked.len() > n {
        ranked.select_nth_unstable(n);
        ranked.truncate(n);
    }
    // Keys are distinct (a pose is collected once), so an unstable sort is the stable order.
    ranked.sort_unstable();
}

/// Hits for poses `ranked` (residual, pose), in that order: each at its best stored view for
/// `query`.
fn best_views(db: &Database, query: &Query, ranked: Vec<(f32, u32)>) -> Vec<Hit> {
    let index = db.index();
    // Each pose's stored views scored on both cores.
    use rayon::prelude::*;
    ranked
        .into_par_iter()
        .with_min_len(PARALLEL_MIN_SCORED)
        .filter_map(|(_, p)| {
            let features = index.pose_features(p as usize);
            let (score, feature) = features
                .clone()
                .filter_map(|i| Some((query.score(index.feature(i)?), i)))
                .min_by_key(|&(score, i)| (std::cmp::Reverse(score), i))?;
            Some(Hit {
                pose: p,
                feature: feature as u32,
                view: index.view_of(feature)?,
                score,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::ViewFit;
    use crate::fit::test_sketch::traced_in_pixels;
    use crate::fit::view_fit::{Moments, fit_placed};
    use crate::synthetic::random_database;
    use crate::view::View;
    use glam::{Vec2, Vec3};

    #[test]
    fn the_affine_residual_bounds_the_view_fit_from_below() {
        let db = random_database(37, 12);
        let mut rng = crate::synthetic::SplitMix64::new(5);
        for trial in 0..12u32 {
            let drawn = View {
                azimuth_deg: rng.range(0.0, 360.0),
                elevation_deg: rng.range(-40.0, 40.0),
                roll_deg: rng.range(-10.0, 10.0),
            };
            let mut sketch = traced_in_pixels(&db, trial % 37, &drawn);
            // The first joints of the input order (with whitened columns), and for odd trials
            // a set without them (the plain columns' kernel).
            for j in 0..(trial as usize % 5) {
                sketch[JOINT_COUNT - 1 - j] = None;
            }
            if trial % 2 == 1 {
                sketch[crate::Joint::RightWrist.index()] = None;
            }
            let placed = placed_of(&sketch).unwrap();
            let centred = CentredSketch::of(&placed);
            let columns = db.joint_columns();
            for run in 0..columns.padded() / crate::columns::JointColumns::LANES {
                let first = run * crate::columns::JointColumns::LANES;
                for (lane, &fast) in affine_run(&db, &centred, first).iter().enumerate() {
                    let p = first + lane;
                    // Padding lanes are cut off by `affine_pool`; their values mean nothing.
                    let Some(pose) = db.pose(p as u32) else {
                        continue;
                    };
                    // The same residual from the moments, in the scalar way.
                    let m = Moments::of(pose.joints, &centred);
                    let inverse = m.xx.inverse();
                    let slow = m.ss - m.bx.dot(inverse * m.bx) - m.by.dot(inverse * m.by);
                    assert!(
                        (fast - slow.max(0.0)).abs() < 1e-3 * (1.0 + slow.abs()),
                        "{fast} vs {slow}"
                    );
                    // An orthographic camera is an affine one: the view fit can only do worse
                    // (up to the 16-bit storage of the whitened joints: a few 1e-5 of Σ|s|²).
                    let fit = fit_placed(pose.joints, &placed, &centred, View::default()).unwrap();
                    let fitted_sum = moments_residual_at_fit(pose.joints, &placed, &fit);
                    assert!(
                        fast <= fitted_sum + 1e-4 * (1.0 + centred.ss),
                        "pose {p}: affine {fast} > fitted {fitted_sum}"
                    );
                }
            }
            // The traced pose fits exactly.
            let fast = affine_run(&db, &centred, 0);
            let traced_pose = (trial % 37) as usize;
            if traced_pose < crate::columns::JointColumns::LANES {
                assert!(
                    fast[traced_pose] < 1e-4 * (1.0 + centred.ss),
                    "{}",
                    fast[traced_pose]
                );
            }
        }
    }

    #[test]
    fn the_affine_pool_is_the_best_of_all_poses_by_the_affine_residual() {
        // Enough poses for the two-core split of the residuals.
        let db = random_database(9000, 2);
        let mut rng = crate::synthetic::SplitMix64::new(3);
        for trial in 0..4u32 {
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-30.0, 30.0));
            let mut sketch = traced_in_pixels(&db, trial * 1000 + 7, &drawn);
            for (j, point) in sketch.iter_mut().enumerate() {
                // Jitter, so that no residual is zero; and some joints left out.
                *point = point.map(|p| p + Vec2::new(rng.range(-9.0, 9.0), rng.range(-9.0, 9.0)));
                if j >= JOINT_COUNT - trial as usize {
                    *point = None;
                }
            }
            let residuals = affine_residuals(&db, &sketch).unwrap();
            assert_eq!(residuals.len(), db.pose_count());
            let query = crate::Query::from_sketch(&sketch, &crate::QueryOptions::default());
            let exclude: Vec<Hit> = db
                .search(&query, &crate::SearchOptions::default())
                .hits
                .into_iter()
                .take(5)
                .collect();
            let mut expected: Vec<(f32, u32)> = residuals
                .iter()
                .enumerate()
                .map(|(p, &r)| (r, p as u32))
                .filter(|&(_, p)| exclude.iter().all(|h| h.pose != p))
                .collect();
            expected.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for n in [1, 10, 100, 700] {
                let pool = affine_pool(&db, &sketch, &query, n, &exclude);
                let poses: Vec<u32> = pool.iter().map(|h| h.pose).collect();
                let best: Vec<u32> = expected.iter().take(n).map(|e| e.1).collect();
                assert_eq!(poses, best, "n = {n}");
                // Each comes at its best-scoring stored view.
                for hit in &pool {
                    let features = db.index().pose_features(hit.pose as usize);
                    assert!(features.contains(&(hit.feature as usize)));
                    let best_score = features
                        .filter_map(|i| Some(query.score(db.index().feature(i)?)))
                        .max();
                    assert_eq!(Some(hit.score), best_score);
                }
            }
        }
        // Three joints: any affine camera fits exactly, so there is no ranking.
        let mut three = traced_in_pixels(&db, 1, &View::default());
        for point in three.iter_mut().skip(3) {
            *point = None;
        }
        assert!(affine_residuals(&db, &three).is_none());
    }

    /// [`affine_fill`] as it was, from one ranking of every pose it may look at.
    fn affine_fill_from_one_ranking(
        db: &Database,
        query: &crate::Query,
        residuals: &mut Residuals,
        kept: &[u32],
        want: usize,
        options: &crate::fit::RerankOptions,
    ) -> Vec<Hit> {
        let residuals = &mut residuals.0;
        let ranked = best_of(residuals, want.saturating_mul(FILL_POSES_PER_RESULT));
        let mut set = crate::fit::pose_distance::Distinct::new(db, options);
        for &p in kept {
            set.admit(p);
        }
        let mut taken = Vec::with_capacity(want);
        for &(r, p) in &ranked {
            if taken.len() >= want {
                break;
            }
            residuals[p as usize] = f32::INFINITY;
            if set.admit(p) {
                taken.push((r, p));
            }
        }
        best_views(db, query, taken)
    }

    #[test]
    fn rank_keys_order_as_residual_and_pose_do() {
        use crate::synthetic::SplitMix64;
        let mut rng = SplitMix64::new(3);
        let mut residuals = vec![
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            -f32::from_bits(1),
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1.0,
            -1.0,
        ];
        residuals.extend((0..200).map(|_| rng.range(-2.0, 2.0) * 10f32.powf(rng.range(-8.0, 8.0))));
        let pairs: Vec<(f32, u32)> = residuals
            .iter()
            .flat_map(|&r| [(r, 0), (r, 7), (r, u32::MAX)])
            .collect();
        for &a in &pairs {
            let key = rank_key(a.0, a.1);
            let back = from_rank_key(key);
            assert_eq!((back.0.to_bits(), back.1), (a.0.to_bits(), a.1));
            for &b in pairs.iter().step_by(5) {
                let expected = a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                assert_eq!(
                    key.cmp(&rank_key(b.0, b.1)),
                    expected,
                    "{a:?} against {b:?}"
                );
            }
        }
    }

    #[test]
    fn best_of_is_the_head_of_the_whole_ranking() {
        use crate::synthetic::SplitMix64;
        let mut rng = SplitMix64::new(31);
        let reference = |residuals: &[f32], n: usize| {
            let mut all: Vec<(f32, u32)> = residuals
                .iter()
                .enumerate()
                .filter(|(_, r)| r.is_finite())
                .map(|(i, &r)| (r, i as u32))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            all.truncate(n);
            all
        };
        for len in [1usize, 100, 5_000, 60_000] {
            let step = (len / BAR_SAMPLE).max(1);
            let patterns: [(&str, Vec<f32>); 5] = [
                ("random", (0..len).map(|_| rng.range(0.0, 1.0)).collect()),
                // Ties everywhere: the order is the pose ids'.
                ("tied", (0..len).map(|i| (i % 3) as f32).collect()),
                // The sampled poses are the best ones, so the first bar lets too few through.
                (
                    "sampled best",
                    (0..len)
                        .map(|i| {
                            if i % step == 0 {
                                0.01
                            } else {
                                0.5 + (i % 7) as f32
                            }
                        })
                        .collect(),
                ),
                // Most set aside (infinite) or not a number.
                (
                    "set aside",
                    (0..len)
                        .map(|i| match i % 5 {
                            0 => rng.range(0.0, 1.0),
                            1 => f32::NAN,
                            _ => f32::INFINITY,
                        })
                        .collect(),
                ),
                ("none finite", vec![f32::INFINITY; len]),
            ];
            for (name, residuals) in &patterns {
                for n in [1usize, 7, 100, 5_000, len + 5] {
                    let got = best_of(residuals, n);
                    let expected = reference(residuals, n);
                    let bits = |v: &[(f32, u32)]| -> Vec<(u32, u32)> {
                        v.iter().map(|&(r, p)| (r.to_bits(), p)).collect()
                    };
                    let (got, expected) = (bits(&got), bits(&expected));
                    let differs = got.iter().zip(&expected).position(|(a, b)| a != b);
                    assert!(
                        got.len() == expected.len() && differs.is_none(),
                        "{name}, {len} poses, best {n}: {} of {}, first differing at {differs:?}",
                        got.len(),
                        expected.len()
                    );
                }
            }
        }
    }

    #[test]
    fn the_batched_fill_takes_what_one_ranking_takes() {
        // Every pose three times over (ties at every residual) and neighbouring frames alike,
        // so that diversity turns most poses away and the fill needs several batches.
        use crate::db::{DbMeta, NewPose, Trial};
        use crate::synthetic::{SplitMix64, random_channels, stick_skeleton};
        let skeleton = stick_skeleton();
        let mut rng = SplitMix64::new(5);
        let mut poses = Vec::new();
        for i in 0..1500u32 {
            let channels = random_channels(&skeleton, &mut rng);
            for copy in 0..3 {
                poses.push(NewPose {
                    trial: 0,
                    frame: i * 40 + copy * 7 + 1,
                    channels: channels.clone(),
                });
            }
        }
        let trial = Trial {
            frame_count: 1500 * 40,
            ..Trial::default()
        };
        let db = Database::new(
            DbMeta::default(),
            crate::view::ViewSet::paper(),
            vec![skeleton],
            vec![trial],
            &poses,
            None,
        )
        .expect("a valid synthetic database");
        // Far apart only: most poses are turned away, so the fill needs batch after batch
        // and some calls end at their limit of poses looked at, others with every pose seen.
        let strict = |min_pose_distance| crate::fit::RerankOptions {
            min_pose_distance,
            ..crate::fit::RerankOptions::default()
        };
        for (trial, options) in [
            crate::fit::RerankOptions::default(),
            strict(0.8),
            strict(3.0),
        ]
        .iter()
        .enumerate()
        {
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-30.0, 30.0));
            let sketch = traced_in_pixels(&db, 11 + trial as u32, &drawn);
            let query = crate::Query::from_sketch(&sketch, &crate::QueryOptions::default());
            for want in [0, 1, 7, 40, 400] {
                let kept: Vec<u32> = (0..5).map(|i| i * 97).collect();
                let (Some(mut batched), Some(mut whole)) = (
                    affine_residuals_of(&db, &sketch),
                    affine_residuals_of(&db, &sketch),
                ) else {
                    panic!("ten joints placed");
                };
                batched.set_aside(&kept);
                whole.set_aside(&kept);
                // Two rounds, as the fill runs them: the second starts past the first.
                for round in 0..2 {
                    let mut set = Distinct::new(&db, options);
                    for &p in &kept {
                        set.admit(p);
                    }
                    let got = affine_fill(&db, &query, &mut batched, set, want);
                    let expected =
                        affine_fill_from_one_ranking(&db, &query, &mut whole, &kept, want, options);
                    let poses = |hits: &[Hit]| hits.iter().map(|h| h.pose).collect::<Vec<_>>();
                    assert_eq!(poses(&got), poses(&expected), "want {want}, round {round}");
                    assert_eq!(got, expected);
                    let same = batched.0.len() == whole.0.len()
                        && batched
                            .0
                            .iter()
                            .zip(&whole.0)
                            .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(
                        same,
                        "residuals set aside differ: want {want}, round {round}"
                    );
                }
            }
        }
    }

    #[test]
    fn whitened_columns_give_the_affine_residual_for_every_input_order_prefix() {
        let db = random_database(70, 2);
        let mut rng = crate::synthetic::SplitMix64::new(8);
        let columns = db.joint_columns();
        for count in AFFINE_MIN_JOINTS..=JOINT_COUNT {
            let drawn = View::new(rng.range(0.0, 360.0), rng.range(-30.0, 30.0));
            let mut sketch = traced_in_pixels(&db, count as u32, &drawn);
            for (j, point) in sketch.iter_mut().enumerate() {
                *point =
                    point.map(|p| p + Vec2::new(rng.range(-20.0, 20.0), rng.range(-20.0, 20.0)));
                let placed = crate::joints::INPUT_ORDER[..count]
                    .iter()
                    .any(|p| p.index() == j);
                if !placed {
                    *point = None;
                }
            }
            let placed = placed_of(&sketch).unwrap();
            let centred = CentredSketch::of(&placed);
            let whitened = affine_sketch(columns, &centred);
            assert!(whitened.whitened.is_some(), "{count} joints");
            let mut fast = vec![0.0; columns.padded()];
            for kernel in AffineKernel::available() {
                kernel.affine_residuals(&whitened, 0, &mut fast);
                for (p, &value) in fast.iter().enumerate().take(columns.poses()) {
                    let reference = affine_residual_f64(&db, p, &centred);
                    assert!(
                        (value - reference).abs() < 1e-4 * (1.0 + centred.ss),
                        "{kernel:?}, {count} joints, pose {p}: {value} vs {reference}"
                    );
                }
            }
        }
        // Other sets have none: the plain columns serve them.
        assert!(columns.whitened_runs(&[0, 1, 2, 4, 5]).is_none());
        assert!(columns.whitened_runs(&[0, 1, 2, 3]).is_none());
        assert!(columns.whitened_runs(&[0, 1, 2, 3, 4]).is_some());
    }

    /// The affine residual of one pose in `f64` from its joints, by the normal equations.
    fn affine_residual_f64(db: &Database, pose: usize, centred: &CentredSketch) -> f32 {
        let joints = db.pose(pose as u32).unwrap().joints;
        let n = centred.count;
        let points: Vec<glam::DVec3> = (0..n)
            .map(|k| joints[centred.joints[k]].as_dvec3())
            .collect();
        let mean = points.iter().copied().sum::<glam::DVec3>() / n as f64;
        let (mut xx, mut bx, mut by) = (glam::DMat3::ZERO, glam::DVec3::ZERO, glam::DVec3::ZERO);
        for (x, s) in points.iter().zip(&centred.sketch[..n]) {
            let x = *x - mean;
            xx += glam::DMat3::from_cols(x * x.x, x * x.y, x * x.z);
            bx += x * f64::from(s.x);
            by += x * f64::from(s.y);
        }
        let inverse = xx.inverse();
        let explained = bx.dot(inverse * bx) + by.dot(inverse * by);
        (f64::from(centred.ss) - explained).max(0.0) as f32
    }

    /// The affine residuals of poses `first..first + LANES`, on every kernel this CPU has
    /// (which must agree).
    fn affine_run(db: &Database, centred: &CentredSketch, first: usize) -> Vec<f32> {
        let affine = affine_sketch(db.joint_columns(), centred);
        let lanes = crate::columns::JointColumns::LANES;
        let mut first_answer = None;
        for kernel in AffineKernel::available() {
            let mut out = vec![0.0; lanes];
            kernel.affine_residuals(&affine, first, &mut out);
            match &first_answer {
                None => first_answer = Some(out),
                Some(expected) => {
                    for (a, b) in out.iter().zip(expected) {
                        assert!(
                            a == b || (a - b).abs() < 1e-4 * (1.0 + b.abs()),
                            "{kernel:?}: {a} vs {b}"
                        );
                    }
                }
            }
        }
        first_answer.unwrap()
    }

    /// The sum of squared distances of a view fit (what the pattern search minimises).
    fn moments_residual_at_fit(
        joints: &[Vec3; JOINT_COUNT],
        placed: &Placed,
        fit: &ViewFit,
    ) -> f32 {
        let camera = fit.view.camera();
        (0..placed.count)
            .map(|k| {
                let a = fit.overlay.apply(camera.project(joints[placed.joints[k]]));
                let s = placed.sketch[k] * placed.scale + placed.origin;
                (a - s).length_squared() / (placed.scale * placed.scale)
            })
            .sum()
    }
}
