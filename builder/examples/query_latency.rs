//! The product query's latency, one query at a time, on one or more databases, alternated:
//!
//! `cargo run --release -p kamae-builder --example query_latency -- DB [DB ...] [--queries N] [--seed S] [--hashes]`
//!
//! Criterion reports means and medians but no per-query p99, so this release harness times
//! each query by itself. The sketches are the evaluation's (`kamae_builder::eval`): poses of the
//! first database, each from a random view, its bones drawn up to 15% long or short, 5% jitter,
//! with 6, 8 and 10 joints placed in the app's input order; the same sketches go to every
//! database, and query `q` runs on each database in turn before query `q + 1`. Two
//! configurations:
//! * `query`: `kamae-builder query`'s (k 20, 50 bit candidates, 100 affine, no histogram);
//! * `app`: the app's (k 60, 120 bit candidates, 100 affine). The app's score histogram is
//!   exact and counted after the results, on the search worker, in parts that a newer sketch
//!   stops (`Database::score_histogram_unless`),
//!   so it is timed apart: the last column is the median time of that count (every feature
//!   scored, no top k), which is not in the query's time.
//!
//! Prints the CPU model, then one Markdown row per database, configuration and joint count:
//! median, p90, p99 and max in microseconds, the median and least number of results, and the
//! share of features the bit search scored one by one (less than all where its group bounds
//! skipped groups of poses; all of them when the histogram is counted).
//!
//! `--hashes` then prints, for each row, a hash of every result of every query (pose, score,
//! view, fit error to the bit, side): two builds of the same toolchain print the same hashes
//! exactly when they return the same results, which is how a change meant to leave the results
//! as they were is checked.

#[path = "common/mod.rs"]
mod common;
use common::{cpu_model, percentile};
use kamae_builder::eval::{Drawing, random_view, simulate_sketch};
use kamae_core::fit::{RerankOptions, search_and_rerank};
use kamae_core::synthetic::SplitMix64;
use kamae_core::{Database, QueryOptions, Sketch};
use std::path::PathBuf;
use std::time::Instant;

/// One configuration of the product query.
struct Config {
    name: &'static str,
    options: RerankOptions,
    /// Whether the app counts the histogram after the results.
    histogram: bool,
}

fn configs() -> [Config; 2] {
    let app_k = 60;
    [
        Config {
            name: "query",
            options: RerankOptions::default(),
            histogram: false,
        },
        Config {
            name: "app",
            options: RerankOptions {
                k: app_k,
                candidates: RerankOptions::default().candidates.max(2 * app_k),
                ..RerankOptions::default()
            },
            histogram: true,
        },
    ]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut paths: Vec<PathBuf> = Vec::new();
    let (mut queries, mut seed, mut print_hashes) = (1000usize, 1u64, false);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--queries" => queries = args.next().ok_or("--queries N")?.parse()?,
            "--seed" => seed = args.next().ok_or("--seed S")?.parse()?,
            "--hashes" => print_hashes = true,
            _ => paths.push(PathBuf::from(arg)),
        }
    }
    if paths.is_empty() {
        return Err("usage: query_latency DB [DB ...] [--queries N] [--seed S] [--hashes]".into());
    }
    let dbs: Vec<Database> = paths
        .iter()
        .map(|p| Database::load(p).map_err(|e| format!("{}: {e}", p.display())))
        .collect::<Result<_, _>>()?;
    let first = &dbs[0];
    println!(
        "CPU: {}; kernel {:?}, {} queries a cell, seed {seed}",
        cpu_model(),
        kamae_core::Kernel::detect(),
        queries
    );
    println!(
        "\n| database | configuration | joints | median µs | p90 µs | p99 µs | max µs | results median / least | features scored | histogram after, median µs |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut hashes = Vec::new();
    for placed in [6usize, 8, 10] {
        let mut rng = SplitMix64::new(seed ^ placed as u64);
        let sketches: Vec<Sketch> = (0..queries)
            .filter_map(|_| {
                let pose = first.pose(rng.below(first.pose_count() as u64) as u32)?;
                let drawing = Drawing {
                    view: random_view(&mut rng),
                    jitter: 0.05,
                    placed,
                    bone_change: kamae_builder::eval::BONE_CHANGE,
                };
                Some(simulate_sketch(pose.joints, &drawing, &mut rng))
            })
            .collect();
        for config in configs() {
            let mut micros = vec![Vec::with_capacity(queries); dbs.len()];
            let mut results = vec![Vec::with_capacity(queries); dbs.len()];
            let mut scored = vec![0usize; dbs.len()];
            let mut counts = vec![Vec::with_capacity(queries); dbs.len()];
            let mut hashers = vec![std::collections::hash_map::DefaultHasher::new(); dbs.len()];
            for sketch in &sketches {
                for (d, db) in dbs.iter().enumerate() {
                    let started = Instant::now();
                    let (search, ranked) = search_and_rerank(
                        db,
                        sketch,
                        &QueryOptions::default(),
                        &config.options,
                        false,
                    );
                    micros[d].push(started.elapsed().as_micros() as u64);
                    results[d].push(ranked.len() as u64);
                    for result in &ranked {
                        use std::hash::Hash;
                        (result.hit.pose, result.hit.score, result.hit.view).hash(&mut hashers[d]);
                        (result.fit.error.to_bits(), result.mirrored).hash(&mut hashers[d]);
                    }
                    scored[d] += search.features_scanned;
                    if config.histogram {
                        let started = Instant::now();
                        let counted =
                            db.score_histogram_unless(sketch, &QueryOptions::default(), &|| false);
                        counts[d].push(started.elapsed().as_micros() as u64);
                        std::hint::black_box(counted);
                    }
                }
            }
            for (d, path) in paths.iter().enumerate() {
                let name = path.file_name().map_or_else(
                    || path.display().to_string(),
                    |f| f.to_string_lossy().into_owned(),
                );
                let hash = std::hash::Hasher::finish(&hashers[d]);
                hashes.push(format!("{name} {} {placed} {hash:016x}", config.name));
                let mut us = micros[d].clone();
                us.sort_unstable();
                let mut n = results[d].clone();
                n.sort_unstable();
                let all = dbs[d].feature_count() * sketches.len();
                let mut count_us = counts[d].clone();
                count_us.sort_unstable();
                let count_column = if config.histogram {
                    percentile(&count_us, 0.5).to_string()
                } else {
                    "-".to_owned()
                };
                println!(
                    "| {name} | {} | {placed} | {} | {} | {} | {} | {} / {} | {:.1}% | {} |",
                    config.name,
                    percentile(&us, 0.5),
                    percentile(&us, 0.9),
                    percentile(&us, 0.99),
                    us.last().copied().unwrap_or(0),
                    percentile(&n, 0.5),
                    n.first().copied().unwrap_or(0),
                    100.0 * scored[d] as f64 / all.max(1) as f64,
                    count_column,
                );
            }
        }
    }
    if print_hashes {
        println!("\nResults' hashes (database, configuration, joints):");
        for line in hashes {
            println!("{line}");
        }
    }
    Ok(())
}
