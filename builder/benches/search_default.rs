//! Search time on the default database (`assets/default.kamae`, or the file named by
//! `KAMAE_DB`) for realistic sketches: stored poses projected from random views
//! ([`kamae_builder::sketches`]), with all ten joints and with the first six of the app's input
//! order (neck, pelvis, both arms). Each iteration is one search for the next sketch of a fixed,
//! seeded set of 256.
//!
//! Group `default_db`: the bit search alone. Group `default_db_rerank`: the whole retrieval
//! (`search_and_rerank`: bit search, affine pool, view fits, diversity) for the evaluation's
//! simulated artist's sketches (random camera, bones changed by up to 15 %, 5 % jitter).
//! Group `default_db_refine`: the same query alone, and followed by the refinement of its
//! first ten results (`kamae_core::refine::refine_hits`), side by side on the same sketches;
//! the two interleaved sketch by sketch (the share is printed); and one refinement at a time
//! on one thread (`refine_hit`).
//!
//! `cargo bench -p kamae-builder --bench search_default`

// criterion's macros generate undocumented items.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use kamae_builder::sketches::{partial_six, realistic_sketches};
use kamae_core::search::Threads;
use kamae_core::{Database, Joint, QueryOptions, SearchOptions};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn database() -> Option<Database> {
    let path = std::env::var_os("KAMAE_DB")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/default.kamae")
        });
    match Database::load(&path) {
        Ok(db) => Some(db),
        Err(e) => {
            eprintln!("search_default: cannot load the database: {e}");
            None
        }
    }
}

fn bench(c: &mut Criterion) {
    let Some(db) = database() else {
        return;
    };
    eprintln!(
        "search_default: {} poses, {} features",
        db.pose_count(),
        db.feature_count()
    );
    let app = SearchOptions::default();
    let script = SearchOptions {
        k: 20,
        threads: Threads::Auto,
        histogram: false,
        exhaustive: false,
    };
    // The same scan without the group bounds, to show what they save.
    let script_exhaustive = SearchOptions {
        exhaustive: true,
        ..script
    };
    let partial = partial_six();
    let sets: [(&str, &[Joint]); 2] = [("full-10", &Joint::ALL), ("partial-6", &partial)];
    let mut group = c.benchmark_group("default_db");
    for (name, joints) in sets {
        let sketches = realistic_sketches(&db, 256, joints, 2024);
        for (options_name, options) in [
            ("app-k100-histogram", app),
            ("query-k20", script),
            ("query-k20-exhaustive", script_exhaustive),
        ] {
            let mut i = 0;
            group.bench_function(format!("{name}/{options_name}"), |b| {
                b.iter(|| {
                    let sketch = &sketches[i % sketches.len()];
                    i += 1;
                    black_box(db.search_sketch(sketch, &QueryOptions::default(), &options))
                })
            });
        }
    }
    group.finish();
    rerank_bench(c, &db);
}

/// 128 sketches of random stored poses by the evaluation's simulated artist (random camera,
/// bone lengths changed by up to 15%, 5% jitter), with the first `placed` joints.
fn simulated_sketches(
    db: &Database,
    placed: usize,
    rng: &mut kamae_core::synthetic::SplitMix64,
) -> Vec<kamae_core::Sketch> {
    use kamae_builder::eval::{BONE_CHANGE, Drawing, random_view, simulate_sketch};
    (0..128)
        .filter_map(|_| {
            let pose = db.pose(rng.below(db.pose_count() as u64) as u32)?;
            let view = random_view(rng);
            Some(simulate_sketch(
                pose.joints,
                &Drawing {
                    view,
                    jitter: 0.05,
                    placed,
                    bone_change: BONE_CHANGE,
                },
                rng,
            ))
        })
        .collect()
}

/// The product's whole query: bit search for the screening pool, then the view-fit re-ranking
/// (`kamae_core::fit::rerank`), on sketches drawn by the evaluation's simulated artist (random
/// camera, bone lengths changed by up to 15%, 5% jitter).
fn rerank_bench(c: &mut Criterion, db: &Database) {
    use kamae_core::fit::{RerankOptions, search_and_rerank};
    use kamae_core::synthetic::SplitMix64;
    let mut rng = SplitMix64::new(7);
    let mut group = c.benchmark_group("default_db_rerank");
    for placed in [10usize, 6] {
        let sketches = simulated_sketches(db, placed, &mut rng);
        let previous = RerankOptions {
            screened: 2000,
            candidates: 100,
            affine: 0,
            ..RerankOptions::default()
        };
        for (name, options, histogram) in [
            // The product's path as `kamae-builder query` runs it.
            ("default", RerankOptions::default(), false),
            // The app's: the same plus the score histogram for its plot.
            ("default-histogram", RerankOptions::default(), true),
            (
                "default-either-side",
                RerankOptions {
                    mirrored: true,
                    ..RerankOptions::default()
                },
                false,
            ),
            // The previous default (bit candidates only), for comparison.
            ("screen2000-fit100", previous, false),
        ] {
            let mut i = 0;
            group.bench_function(format!("joints-{placed}/{name}"), |b| {
                b.iter(|| {
                    let sketch = &sketches[i % sketches.len()];
                    i += 1;
                    black_box(search_and_rerank(
                        db,
                        sketch,
                        &QueryOptions::default(),
                        &options,
                        histogram,
                    ))
                })
            });
        }
    }
    group.finish();
    refine_bench(c, db);
}

/// The product's query alone against the query plus the refinement of its first ten results.
fn refine_bench(c: &mut Criterion, db: &Database) {
    use kamae_core::fit::{RerankOptions, search_and_rerank};
    use kamae_core::refine::{REFINED_RESULT_COUNT, RefineOptions, refine_hit, refine_hits};
    use kamae_core::synthetic::SplitMix64;
    let sketches = simulated_sketches(db, 10, &mut SplitMix64::new(11));
    let options = RerankOptions::default();
    let refine = RefineOptions::default();
    let mut group = c.benchmark_group("default_db_refine");
    for with_refinement in [false, true] {
        let name = if with_refinement {
            "joints-10/query+refine10"
        } else {
            "joints-10/query"
        };
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                let sketch = &sketches[i % sketches.len()];
                i += 1;
                let (_, hits) =
                    search_and_rerank(db, sketch, &QueryOptions::default(), &options, false);
                let refined = with_refinement
                    .then(|| refine_hits(db, &hits, sketch, &refine, REFINED_RESULT_COUNT));
                black_box((hits, refined))
            })
        });
    }
    // The same two, interleaved sketch by sketch: the machine's speed can drift between the
    // two functions above by more than the refinement costs. Criterion times the refinement;
    // the query beside it is summed, and the share printed.
    let mut i = 0;
    let (mut query_total, mut refine_total) = (Duration::ZERO, Duration::ZERO);
    group.bench_function("joints-10/refine10-interleaved", |b| {
        b.iter_custom(|iters| {
            let mut refining = Duration::ZERO;
            for _ in 0..iters {
                let sketch = &sketches[i % sketches.len()];
                i += 1;
                let start = Instant::now();
                let (_, hits) =
                    search_and_rerank(db, sketch, &QueryOptions::default(), &options, false);
                let searched = Instant::now();
                let refined = refine_hits(db, &hits, sketch, &refine, REFINED_RESULT_COUNT);
                let done = Instant::now();
                black_box((hits, refined));
                query_total += searched - start;
                refining += done - searched;
            }
            refine_total += refining;
            refining
        })
    });
    // One refinement at a time on this thread: the solver's own cost, without the cores'
    // sharing or the query's.
    let work: Vec<(kamae_core::fit::FittedHit, &kamae_core::Sketch)> = sketches
        .iter()
        .flat_map(|sketch| {
            let (_, hits) =
                search_and_rerank(db, sketch, &QueryOptions::default(), &options, false);
            hits.into_iter()
                .take(REFINED_RESULT_COUNT)
                .map(move |hit| (hit, sketch))
        })
        .collect();
    let mut w = 0;
    group.bench_function("joints-10/refine-one", |b| {
        b.iter(|| {
            let (hit, sketch) = &work[w % work.len()];
            w += 1;
            black_box(refine_hit(db, hit, sketch, &refine))
        })
    });
    group.finish();
    if !query_total.is_zero() {
        eprintln!(
            "default_db_refine: interleaved over {i} sketches, refining ten added {:.1}% to the \
             query ({:.0} µs against {:.0} µs a query)",
            100.0 * refine_total.as_secs_f64() / query_total.as_secs_f64(),
            refine_total.as_secs_f64() * 1e6 / i as f64,
            query_total.as_secs_f64() * 1e6 / i as f64,
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
