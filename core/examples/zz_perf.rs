//! scratch (temporary)
#![allow(clippy::unwrap_used, missing_docs)]
use kamae_core::search::Threads;
use kamae_core::synthetic::{SplitMix64, random_index};
use kamae_core::{Query, QueryOptions, SearchOptions, Sketch};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a[1].parse().unwrap();
    let hist = a[2] == "1";
    let reps: usize = a[3].parse().unwrap();
    let mut rng = SplitMix64::new(7);
    let full: Sketch = std::array::from_fn(|_| {
        Some(glam::Vec2::new(
            rng.range(0.0, 400.0),
            rng.range(0.0, 600.0),
        ))
    });
    let q = Query::from_sketch(&full, &QueryOptions::default());
    let index = random_index(
        n,
        std::env::var("VIEWS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(24),
        42,
    );
    let o = SearchOptions {
        k: a[4].parse().unwrap(),
        threads: Threads::Fixed(1),
        histogram: hist,
    };
    let mut admitted = 0;
    for _ in 0..reps {
        admitted += std::hint::black_box(index.search(&q, &o)).hits.len();
    }
    println!("{admitted}");
}
