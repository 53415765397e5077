//! Re-ranking: the bit search's candidates and the affine pool's screened and fitted, ordered
//! by fit error (with the drawn bones' lengths free, [`RerankOptions::bone_length_prior`]) and
//! kept diverse; and the product's whole retrieval, [`search_and_rerank`].

use super::affine_pool::{Residuals, affine_fill, affine_pool_from, affine_residuals_of};
use super::drawn_lengths::free_length_error;
use super::pose_distance::{Distinct, diversified, diversify, diversify_onto};
use super::view_fit::{CentredSketch, fit_placed, placed_of, screen_axes};
use super::{FittedHit, RerankOptions};
use crate::db::Database;
use crate::query::{Query, QueryOptions, Sketch, sides_swapped};
use crate::search::{Hit, SearchOptions, SearchResult};
use glam::Vec3;

/// Screened candidates per parallel task: a task costs a few microseconds to hand over, and
/// screening a candidate about 0.1 µs.
const PARALLEL_MIN_SCREENED: usize = 512;
/// Fitted candidates per parallel task (a full fit costs a few microseconds).
const PARALLEL_MIN_FITTED: usize = 16;

/// Re-ranks bit-search hits by fitted view error ([`FittedHit::rank_error`]), best first,
/// keeping results diverse.
pub fn rerank(
    db: &Database,
    sketch: &Sketch,
    hits: &[Hit],
    options: &RerankOptions,
) -> Vec<FittedHit> {
    let fitted = fit_candidates(db, sketch, hits, &[], options, false);
    diversify(db, fitted, options)
}

/// The screening and the full fit of [`rerank`], best first by [`FittedHit::rank_error`] (equal
/// errors in the bit ranking's order), before diversity.
fn fit_candidates(
    db: &Database,
    sketch: &Sketch,
    hits: &[Hit],
    extra: &[Hit],
    options: &RerankOptions,
    mirrored: bool,
) -> Vec<FittedHit> {
    let Some(placed) = placed_of(sketch) else {
        return Vec::new();
    };
    // The stored views' screen axes, once per query rather than once per candidate.
    let axes: Vec<(Vec3, Vec3)> = db
        .views()
        .views
        .iter()
        .map(|v| screen_axes(v.azimuth_deg, v.elevation_deg))
        .collect();
    let centred = CentredSketch::of(&placed);
    // Screening: the bit score ranks poorly when the sketch's camera lies between the stored
    // views, so a larger pool is ordered by a quick fit at each candidate's own best view.
    // Both stages run on both cores for large pools (the order of the results does not depend
    // on the split: `collect` keeps the input order).
    use rayon::prelude::*;
    let screened = &hits[..hits.len().min(options.screened.max(options.candidates))];
    let mut pool: Vec<(f32, Hit)> = screened
        .par_iter()
        .with_min_len(PARALLEL_MIN_SCREENED)
        .filter_map(|&hit| {
            let pose = db.pose(hit.pose)?;
            let &(u, v) = axes.get(usize::from(hit.view))?;
            let residual = centred.residual(pose.joints, u, v)?;
            Some((residual, hit))
        })
        .collect();
    if pool.len() > options.candidates {
        pool.select_nth_unstable_by(options.candidates, |a, b| a.0.total_cmp(&b.0));
        pool.truncate(options.candidates);
    }
    pool.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.feature.cmp(&b.1.feature)));
    // Extra candidates (not in `hits`) are fitted in full without screening.
    pool.extend(extra.iter().map(|&hit| (f32::INFINITY, hit)));
    let mut fitted: Vec<FittedHit> = pool
        .par_iter()
        .with_min_len(PARALLEL_MIN_FITTED)
        .filter_map(|&(_, hit)| {
            crate::yielding::yield_point();
            let pose = db.pose(hit.pose)?;
            // A hit names a view of this database's set; one that does not is no candidate
            // (rather than one fitted from the front view).
            let start = db.views().get(usize::from(hit.view))?;
            let fit = fit_placed(pose.joints, &placed, &centred, start)?;
            let rank_error = options
                .bone_length_prior
                .and_then(|prior| free_length_error(pose.joints, &fit, &placed, prior))
                .unwrap_or(fit.error);
            Some(FittedHit {
                hit,
                fit,
                mirrored,
                rank_error,
            })
        })
        .collect();
    // Stable: equal errors keep the bit ranking's order.
    fitted.sort_by(|a, b| a.rank_error.total_cmp(&b.rank_error));
    fitted
}

/// The affine residuals a reading's pool and fill come from: `None` without an affine pool
/// (`options.affine` 0), for too few joints or a degenerate sketch.
fn reading_residuals(db: &Database, sketch: &Sketch, options: &RerankOptions) -> Option<Residuals> {
    if options.affine == 0 {
        return None;
    }
    affine_residuals_of(db, sketch)
}

/// One reading of the sketch (as drawn, or with its sides swapped) fitted: the bit search's
/// `hits` screened and fitted, and the affine pool's poses (chosen from the reading's
/// `residuals`, [`reading_residuals`]) fitted, best first; and the residuals, for a fill
/// ([`fill`]).
// (Running the affine pool beside the bit candidates' fits, with `rayon::join`, measured no
// faster: both halves are already parallel.)
fn fit_reading(
    db: &Database,
    sketch: &Sketch,
    query: &Query,
    hits: &[Hit],
    options: &RerankOptions,
    mirrored: bool,
    mut residuals: Option<Residuals>,
) -> (Vec<FittedHit>, Option<Residuals>) {
    let extra = match &mut residuals {
        Some(residuals) => affine_pool_from(db, query, options.affine, hits, residuals),
        None => Vec::new(),
    };
    (
        fit_candidates(db, sketch, hits, &extra, options, mirrored),
        residuals,
    )
}

/// The product's retrieval: the bit search for the screening pool (with the score histogram
/// when `histogram` is set, for the app's plot), then [`rerank`]. Returns the search result (its
/// `hits` are the bit-ranked pool) and the re-ranked results.
pub fn search_and_rerank(
    db: &Database,
    sketch: &Sketch,
    query_options: &QueryOptions,
    options: &RerankOptions,
    histogram: bool,
) -> (SearchResult, Vec<FittedHit>) {
    // The whole query runs on a thread of the pool (`scope` puts it there), so that each of
    // its parallel steps (the bit search's halves, the affine residuals' halves, the fits)
    // starts on the running thread at once; called from outside the pool, each would be
    // handed over and waited for, and a worker that fell asleep in between woken
    // (BENCHMARKS.md measures the difference).
    rayon::scope(|_| search_and_rerank_in_pool(db, sketch, query_options, options, histogram))
}

/// [`search_and_rerank`]'s work, on whichever thread runs it.
fn search_and_rerank_in_pool(
    db: &Database,
    sketch: &Sketch,
    query_options: &QueryOptions,
    options: &RerankOptions,
    histogram: bool,
) -> (SearchResult, Vec<FittedHit>) {
    let search = SearchOptions {
        k: options.screened.max(options.candidates).max(options.k),
        histogram,
        ..SearchOptions::default()
    };
    // One query serves both the bit search and the affine pool's best-view scores.
    let query = Query::from_sketch(sketch, query_options);
    // The affine residuals do not depend on the bit search's result (only the pool's choice
    // from them does), but they are computed after it, not beside it: each step splits its own
    // work over the two cores, and side by side the two contended for them and for memory, so
    // that both together took longer in every configuration (BENCHMARKS.md, "Issue 15,
    // 2026-12-22, second session").
    let result = db.search(&query, &search);
    let residuals = reading_residuals(db, sketch, options);
    let (mut fitted, residuals) =
        fit_reading(db, sketch, &query, &result.hits, options, false, residuals);
    if options.mirrored {
        let swapped = sides_swapped(sketch);
        let query = Query::from_sketch(&swapped, query_options);
        let search = SearchOptions {
            histogram: false,
            ..search
        };
        let other = db.search(&query, &search);
        let residuals = reading_residuals(db, &swapped, options);
        fitted.extend(fit_reading(db, &swapped, &query, &other.hits, options, true, residuals).0);
        // Stable: on equal errors the sketch as drawn comes first.
        fitted.sort_by(|a, b| a.rank_error.total_cmp(&b.rank_error));
    }
    let candidates: Vec<u32> = fitted.iter().map(|f| f.hit.pose).collect();
    let (mut ranked, set) = diversified(db, fitted, options);
    if ranked.len() < options.k
        && let Some(residuals) = residuals
    {
        ranked = fill(
            db,
            sketch,
            &query,
            residuals,
            &candidates,
            (ranked, set),
            options,
        );
    }
    (result, ranked)
}

/// Fills a result list that diversity left short of `options.k` (the candidates were mostly
/// near-identical: neighbouring frames, poses held still) with further distinct poses from the
/// drawn reading's affine residuals ([`affine_fill`], no second pass over the poses), fitted
/// and appended after the results already ranked, best first among themselves. The results
/// already ranked never move, so a search whose candidates give `k` distinct results is
/// exactly what it was without the fill. `ranked` comes with its poses' diversity set
/// ([`diversified`]), which each round copies for its candidates and grows by its results.
fn fill(
    db: &Database,
    sketch: &Sketch,
    query: &Query,
    mut residuals: Residuals,
    candidates: &[u32],
    (mut ranked, mut set): (Vec<FittedHit>, Distinct<'_>),
    options: &RerankOptions,
) -> Vec<FittedHit> {
    residuals.set_aside(candidates);
    // A few rounds: the poses of one round can lose to each other once fitted, or all be
    // near-identical to results.
    for _ in 0..FILL_ROUNDS {
        let short = options.k.saturating_sub(ranked.len());
        if short == 0 {
            break;
        }
        // Twice the shortfall, for the same reason.
        let more = affine_fill(db, query, &mut residuals, set.clone(), 2 * short);
        if more.is_empty() {
            // Every pose looked at was near-identical to a result: the next round looks
            // further down the ranking.
            continue;
        }
        let fitted = fit_candidates(db, sketch, &[], &more, options, false);
        ranked = diversify_onto(&mut set, ranked, fitted, options);
    }
    ranked
}

/// Rounds of [`fill`] at most, each looking further down the affine ranking.
const FILL_ROUNDS: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::test_sketch::traced_in_pixels;
    use crate::synthetic::random_database;
    use crate::view::View;

    #[test]
    fn the_traced_pose_ranks_first_after_reranking() {
        let db = random_database(400, 8);
        let truth = View {
            azimuth_deg: 100.0,
            elevation_deg: -12.0,
            roll_deg: -5.0,
        };
        let sketch = traced_in_pixels(&db, 123, &truth);
        let query = crate::Query::from_sketch(&sketch, &crate::QueryOptions::default());
        // Every pose is a candidate, so the traced one must win on its fit alone.
        let result = db.search(
            &query,
            &crate::SearchOptions {
                k: 400,
                ..Default::default()
            },
        );
        let options = RerankOptions {
            screened: 400,
            candidates: 400,
            ..RerankOptions::default()
        };
        let ranked = rerank(&db, &sketch, &result.hits, &options);
        assert_eq!(ranked[0].hit.pose, 123);
        assert!(ranked[0].fit.error < 0.01);
        assert!(ranked[0].rank_error <= ranked[0].fit.error + 1e-4);
        for pair in ranked.windows(2) {
            assert!(pair[0].rank_error <= pair[1].rank_error);
        }
        // Without the drawn lengths the order is the plain fit error's, with the same winner.
        let plain = rerank(
            &db,
            &sketch,
            &result.hits,
            &RerankOptions {
                bone_length_prior: None,
                ..options
            },
        );
        assert_eq!(plain[0].hit.pose, 123);
        for pair in plain.windows(2) {
            assert!(pair[0].fit.error <= pair[1].fit.error);
            assert_eq!(pair[0].rank_error, pair[0].fit.error);
        }
    }

    /// `groups` random poses, each held still for 40 frames of one trial: a library of every
    /// frame in miniature, where each moment is 40 identical poses.
    fn held_poses(groups: usize) -> Database {
        let base = random_database(groups, 4);
        let stored = base.stored();
        let poses: Vec<crate::db::NewPose> = (0..groups * 40)
            .map(|i| crate::db::NewPose {
                trial: 0,
                frame: i as u32 + 1,
                channels: base.channels((i / 40) as u32).unwrap_or_default(),
            })
            .collect();
        Database::new(
            stored.meta.clone(),
            stored.views.clone(),
            stored.skeletons.clone(),
            stored.trials.clone(),
            &poses,
            None,
        )
        .unwrap()
    }

    #[test]
    fn as_many_results_as_asked_for_from_a_library_of_held_poses() {
        let db = held_poses(30);
        let truth = View::new(40.0, 10.0);
        let sketch = traced_in_pixels(&db, 5 * 40 + 7, &truth);
        let options = RerankOptions::default();
        let (result, ranked) = search_and_rerank(
            &db,
            &sketch,
            &crate::QueryOptions::default(),
            &options,
            false,
        );
        assert_eq!(ranked.len(), options.k, "{} results", ranked.len());
        // The bit search's 50 candidates alone cover only a few moments.
        let bit_only = rerank(&db, &sketch, &result.hits, &options);
        assert!(bit_only.len() < options.k / 2, "{} results", bit_only.len());
        // The drawn pose still comes first, and no two results are the same moment.
        assert_eq!(ranked[0].hit.pose / 40, 5);
        let mut moments: Vec<u32> = ranked.iter().map(|h| h.hit.pose / 40).collect();
        moments.sort_unstable();
        moments.dedup();
        assert_eq!(moments.len(), ranked.len());
        // A library of fewer distinct poses than asked for gives all of them.
        let db = held_poses(12);
        let sketch = traced_in_pixels(&db, 3 * 40, &truth);
        let (_, ranked) = search_and_rerank(
            &db,
            &sketch,
            &crate::QueryOptions::default(),
            &options,
            false,
        );
        assert_eq!(ranked.len(), 12);
    }

    #[test]
    fn mirrored_matching_finds_a_pose_drawn_with_its_sides_swapped() {
        let db = random_database(400, 8);
        let truth = View {
            azimuth_deg: 200.0,
            elevation_deg: 10.0,
            roll_deg: 3.0,
        };
        let drawn = crate::query::sides_swapped(&traced_in_pixels(&db, 77, &truth));
        let options = RerankOptions {
            screened: 400,
            candidates: 400,
            ..RerankOptions::default()
        };
        let (_, plain) =
            search_and_rerank(&db, &drawn, &crate::QueryOptions::default(), &options, true);
        assert!(plain.iter().all(|h| !h.mirrored));
        assert!(
            plain[0].hit.pose != 77 || plain[0].fit.error > 0.01,
            "the swapped drawing should not fit pose 77 as drawn: {:?}",
            plain[0]
        );
        let mirrored = RerankOptions {
            mirrored: true,
            ..options
        };
        let (result, ranked) = search_and_rerank(
            &db,
            &drawn,
            &crate::QueryOptions::default(),
            &mirrored,
            true,
        );
        assert_eq!(ranked[0].hit.pose, 77);
        assert!(ranked[0].mirrored);
        assert!(ranked[0].fit.error < 0.01, "{:?}", ranked[0]);
        // Both readings are merged best first, each pose once, and the histogram is the
        // drawing's own.
        for pair in ranked.windows(2) {
            assert!(pair[0].rank_error <= pair[1].rank_error);
        }
        let mut poses: Vec<u32> = ranked.iter().map(|h| h.hit.pose).collect();
        poses.sort_unstable();
        poses.dedup();
        assert_eq!(poses.len(), ranked.len());
        assert_eq!(
            result.histogram.iter().sum::<u32>() as usize,
            db.feature_count()
        );
    }
}
