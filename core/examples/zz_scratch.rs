//! scratch (temporary)
#![allow(clippy::unwrap_used, missing_docs)]
use kamae_core::search::Threads;
use kamae_core::synthetic::{SplitMix64, random_index};
use kamae_core::{INPUT_ORDER, JOINT_COUNT, Query, QueryOptions, SearchOptions, Sketch};
use std::time::Instant;
fn main() {
    let mut rng = SplitMix64::new(7);
    let full: Sketch = std::array::from_fn(|_| {
        Some(glam::Vec2::new(
            rng.range(0.0, 400.0),
            rng.range(0.0, 600.0),
        ))
    });
    let mut six: Sketch = [None; JOINT_COUNT];
    for j in &INPUT_ORDER[..6] {
        six[j.index()] = full[j.index()];
    }
    let qs = [
        ("full", Query::from_sketch(&full, &QueryOptions::default())),
        ("six", Query::from_sketch(&six, &QueryOptions::default())),
    ];
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    for n in sizes {
        let views: usize = std::env::var("VIEWS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(24);
        let index = random_index(n, views, 42);
        for (name, q) in &qs {
            for t in [1, 2] {
                for (k, hist) in [
                    (100, true),
                    (100, false),
                    (10, false),
                    (1, false),
                    (0, false),
                ] {
                    let o = SearchOptions {
                        k,
                        threads: Threads::Fixed(t),
                        histogram: hist,
                    };
                    let reps = (200_000_000 / n).clamp(5, 20000);
                    let mut best = f64::MAX;
                    let mut all = Vec::new();
                    for _ in 0..reps {
                        let t0 = Instant::now();
                        std::hint::black_box(index.search(q, &o));
                        let e = t0.elapsed().as_secs_f64();
                        best = best.min(e);
                        all.push(e);
                    }
                    all.sort_by(|a, b| a.partial_cmp(b).unwrap());
                    println!(
                        "{n:>9} {name:4} {t}t k={k:<3} hist={hist:<5} min {:>9.2} us  med {:>9.2} us  {:.2} Gf/s",
                        best * 1e6,
                        all[all.len() / 2] * 1e6,
                        n as f64 / best / 1e9
                    );
                }
            }
        }
    }
}
