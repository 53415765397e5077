//! Search speed: the targets of `BENCHMARKS.md`, run by `cargo bench -p kamae-core`.
//!
//! Groups:
//! * `search`: full and 6-joint queries, top 100 distinct poses, on synthetic indexes of 13,827
//!   (the paper's size), 1,200,000 and 10,000,000 features with 24 views per pose; the small
//!   index on one thread, the larger ones on one and on two.
//! * `bandwidth`: summing a 256 MiB `u64` array on one and two threads, the memory read
//!   bandwidth that bounds the 10,000,000 case (compare its bytes/s with 12 bytes per feature).
//! * `kernels`: every scoring kernel this CPU can run, through the whole search (the benchmark
//!   that justifies `kernels.rs`'s `unsafe`), in cache and out of it.
//! * `scores`: every scoring kernel alone ([`Kernel::score`], no selection of the best), in
//!   L2 (16,384 features) and past it (1,200,000: 14 MB): what the kernel itself costs.
//! * `threads`: one against two threads at several sizes (picks `PARALLEL_MIN_FEATURES`).
//! * `histogram`: the cost of counting the score histogram.
//! * `affine`: the affine candidate pool of the re-ranking on every kernel this CPU can run
//!   (the benchmark behind that kernel's `unsafe`).
//! * `derive` and `whiten`: a load's two halves, the features of every pose and view and the
//!   whitened joint columns, on every feature kernel's build (the benchmark behind their
//!   `unsafe`).
//!
//! Each run takes a few minutes on two cores; `-- <filter>` runs one group, e.g.
//! `cargo bench -p kamae-core -- kernels`.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use glam::Vec2;
use kamae_core::search::Threads;
use kamae_core::synthetic::{SplitMix64, benchmark_queries, random_index};
use kamae_core::{
    FeatureIndex, INPUT_ORDER, JOINT_COUNT, Kernel, Query, QueryOptions, SearchOptions, Sketch,
};
use std::hint::black_box;
use std::time::Duration;

const PAPER: usize = 13_827;
const DEFAULT_DB: usize = 1_200_000;
const LARGE: usize = 10_000_000;
const VIEWS: usize = 24;
const K: usize = 100;

/// The benchmarks' queries ([`benchmark_queries`]), checked for their number of bits.
fn queries() -> [(&'static str, Query); 2] {
    let queries = benchmark_queries();
    assert_eq!(queries[0].1.max_score(), 90);
    assert_eq!(queries[1].1.max_score(), 30);
    queries
}

fn options(threads: usize) -> SearchOptions {
    SearchOptions {
        k: K,
        threads: Threads::Fixed(threads),
        histogram: true,
        exhaustive: true,
    }
}

fn index(n: usize) -> FeatureIndex {
    random_index(n, VIEWS, 42)
}

fn search(c: &mut Criterion) {
    let queries = queries();
    for (n, threads) in [
        (PAPER, &[1][..]),
        (DEFAULT_DB, &[1, 2][..]),
        (LARGE, &[1, 2][..]),
    ] {
        let index = index(n);
        let mut group = c.benchmark_group("search");
        group.throughput(Throughput::Elements(n as u64));
        if n >= LARGE {
            group.sampling_mode(SamplingMode::Flat).sample_size(20);
        }
        for (name, query) in &queries {
            for &t in threads {
                let opts = options(t);
                group.bench_function(BenchmarkId::new(format!("{name}/{t}t"), n), |b| {
                    b.iter(|| index.search(black_box(query), &opts))
                });
            }
        }
        group.finish();
    }
}

/// Sums `data` on `threads` threads (each its own contiguous part).
fn sum(data: &[u64], threads: usize) -> u64 {
    if threads <= 1 {
        return data.iter().fold(0u64, |a, &x| a.wrapping_add(x));
    }
    let part = data.len().div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = data
            .chunks(part)
            .map(|chunk| s.spawn(move || chunk.iter().fold(0u64, |a, &x| a.wrapping_add(x))))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(0))
            .fold(0, u64::wrapping_add)
    })
}

fn bandwidth(c: &mut Criterion) {
    const BYTES: usize = 256 << 20;
    let mut rng = SplitMix64::new(1);
    let data: Vec<u64> = (0..BYTES / 8).map(|_| rng.next_u64()).collect();
    let mut group = c.benchmark_group("bandwidth");
    group.throughput(Throughput::Bytes(BYTES as u64));
    group.sampling_mode(SamplingMode::Flat).sample_size(20);
    for threads in [1, 2] {
        group.bench_function(BenchmarkId::new("sum-256MiB", format!("{threads}t")), |b| {
            b.iter(|| sum(black_box(&data), threads))
        });
    }
    group.finish();
}

fn kernels(c: &mut Criterion) {
    let [(_, full), _] = queries();
    for n in [PAPER, DEFAULT_DB] {
        let index = index(n);
        let mut group = c.benchmark_group("kernels");
        group.throughput(Throughput::Elements(n as u64));
        let opts = options(1);
        for kernel in Kernel::available() {
            group.bench_function(BenchmarkId::new(kernel.name(), n), |b| {
                b.iter(|| index.search_with_kernel(black_box(&full), &opts, kernel))
            });
        }
        group.finish();
    }
}

fn scores(c: &mut Criterion) {
    use kamae_core::kernels::KernelQuery;
    let [(_, full), _] = queries();
    let query = KernelQuery::new(full.code, full.mask);
    for n in [16_384, DEFAULT_DB] {
        let mut rng = SplitMix64::new(3);
        let lo: Vec<u64> = (0..n).map(|_| rng.next_u64()).collect();
        let hi: Vec<u32> = (0..n)
            .map(|_| rng.next_u64() as u32 & kamae_core::feature::HI_MASK)
            .collect();
        let mut out = vec![0u8; n];
        let mut group = c.benchmark_group("scores");
        group.throughput(Throughput::Elements(n as u64));
        for kernel in Kernel::available() {
            group.bench_function(BenchmarkId::new(kernel.name(), n), |b| {
                b.iter(|| kernel.score(black_box(&lo), black_box(&hi), query, &mut out))
            });
        }
        group.finish();
    }
}

fn threads(c: &mut Criterion) {
    let [(_, full), _] = queries();
    let mut group = c.benchmark_group("threads");
    for n in [50_000, 100_000, 200_000, 400_000, 800_000] {
        let index = index(n);
        group.throughput(Throughput::Elements(n as u64));
        for t in [1, 2] {
            let opts = options(t);
            group.bench_function(BenchmarkId::new(format!("{t}t"), n), |b| {
                b.iter(|| index.search(black_box(&full), &opts))
            });
        }
    }
    group.finish();
}

fn histogram(c: &mut Criterion) {
    let [(_, full), _] = queries();
    let mut group = c.benchmark_group("histogram");
    for n in [PAPER, DEFAULT_DB] {
        let index = index(n);
        group.throughput(Throughput::Elements(n as u64));
        for on in [true, false] {
            let opts = SearchOptions {
                histogram: on,
                ..options(1)
            };
            let name = if on { "on" } else { "off" };
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| index.search(black_box(&full), &opts))
            });
        }
    }
    group.finish();
}

/// The affine candidate pool (`kamae_core::fit::affine_pool`) on every kernel this CPU can run:
/// the benchmark behind its `#[target_feature]` variants. A synthetic database of 49,401 poses,
/// the default database's size.
fn affine(c: &mut Criterion) {
    use kamae_core::fit::affine_pool_with_kernel;
    let db = kamae_core::synthetic::random_database(49_401, 11);
    let mut rng = SplitMix64::new(3);
    let camera = kamae_core::View::new(37.0, 12.0).camera();
    let mut group = c.benchmark_group("affine");
    group.throughput(Throughput::Elements(db.pose_count() as u64));
    for placed in [10usize, 6] {
        let pose = db
            .pose(rng.below(db.pose_count() as u64) as u32)
            .map(|p| *p.joints);
        let Some(joints) = pose else {
            continue;
        };
        let mut sketch: Sketch = [None; JOINT_COUNT];
        for joint in &INPUT_ORDER[..placed] {
            let p = camera.project(joints[joint.index()]) * 300.0;
            sketch[joint.index()] = Some(p + Vec2::new(rng.range(-4.0, 4.0), rng.range(-4.0, 4.0)));
        }
        let query = Query::from_sketch(&sketch, &QueryOptions::default());
        for kernel in kamae_core::AffineKernel::available() {
            group.bench_function(
                BenchmarkId::new(kernel.name(), format!("{placed}-joint")),
                |b| {
                    b.iter(|| {
                        affine_pool_with_kernel(&db, black_box(&sketch), &query, 100, &[], kernel)
                    })
                },
            );
        }
    }
    group.finish();
}

/// The feature derivation of a load, every kernel, on the default library's pose count.
fn derive(c: &mut Criterion) {
    let db = kamae_core::synthetic::random_database(49_401, 11);
    let cameras: Vec<_> = db.views().views.iter().map(|v| v.camera()).collect();
    let joints: Vec<_> = (0..db.pose_count() as u32)
        .filter_map(|id| db.pose(id).map(|p| *p.joints))
        .collect();
    let n = joints.len() * cameras.len();
    let (mut lo, mut hi) = (vec![0u64; n], vec![0u32; n]);
    let mut group = c.benchmark_group("derive");
    group.throughput(Throughput::Elements(n as u64));
    for kernel in kamae_core::FeatureKernel::available() {
        group.bench_function(kernel.name(), |b| {
            b.iter(|| kernel.derive(black_box(&joints), &cameras, &mut lo, &mut hi))
        });
    }
    group.finish();
}

/// The whitening of a load's joint columns, every kernel's build, on the default library's
/// pose count.
fn whiten(c: &mut Criterion) {
    let db = kamae_core::synthetic::random_database(49_401, 12);
    let joints: Vec<_> = (0..db.pose_count() as u32)
        .filter_map(|id| db.pose(id).map(|p| *p.joints))
        .collect();
    let mut group = c.benchmark_group("whiten");
    group.throughput(Throughput::Elements(joints.len() as u64));
    for kernel in kamae_core::FeatureKernel::available() {
        group.bench_function(kernel.name(), |b| {
            b.iter(|| kernel.joint_columns(black_box(&joints)))
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = search, bandwidth, kernels, scores, threads, histogram, affine, derive, whiten
}
criterion_main!(benches);
