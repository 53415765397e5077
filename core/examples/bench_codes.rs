//! Kamae's half of the FAISS comparison (`bench/faiss_compare.py` runs it):
//!
//! `cargo run --release -p kamae-core --example bench_codes -- OUT_DIR N [N ...]`
//!
//! For each N it builds the benchmarks' synthetic index (`random_index(N, 24, 42)`), writes its
//! codes to `OUT_DIR/codes-N.bin` (16 bytes per feature, little-endian: the low 64 bits, the
//! high 26 bits in a 32-bit word, 4 zero bytes, so FAISS can read them as 128-bit codes, or the
//! first 12 bytes as 96-bit codes), the full-query top 100 of the feature-level search to
//! `OUT_DIR/top-N.txt` (`feature score` per line) for checking against FAISS, and prints one
//! JSON object per line for each timing. The two queries (a random full sketch and its first six
//! joints in input order) go to `OUT_DIR/queries.bin`: code then mask of each, 16 bytes apiece.
//!
//! Cases: `features` is like for like with FAISS, the same codes as an index of one feature per
//! pose, so grouping is trivial and the result is the top 100 features (histogram off, as FAISS
//! has none; `features+hist` with it); `poses` is Kamae's real search, top 100 distinct poses of
//! 24 views each, with the histogram. `features kernel=NAME` repeats `features` on one thread with
//! each score kernel this CPU can run (the others use [`Kernel::detect`]'s choice), and `read of
//! the scanned words` times summing the 12 bytes a feature that every scan reads, on one thread
//! and on two (half each): the memory bandwidth that bounds any kernel.

use kamae_core::search::Threads;
use kamae_core::synthetic::{benchmark_queries, random_index};
use kamae_core::{Feature, FeatureIndex, Kernel, SearchOptions};
use std::error::Error;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

const K: usize = 100;

fn code_bytes(f: Feature) -> [u8; 16] {
    let mut b = [0u8; 16];
    b[..8].copy_from_slice(&f.lo.to_le_bytes());
    b[8..12].copy_from_slice(&f.hi.to_le_bytes());
    b
}

/// Median and minimum of `reps` timed searches, in microseconds.
fn time(reps: usize, mut search: impl FnMut() -> usize) -> (f64, f64) {
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(search());
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], times[0])
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: bench_codes OUT_DIR N [N ...]";
    let out = args.next().ok_or(usage)?;
    let out = Path::new(&out);
    let sizes: Vec<usize> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    if sizes.is_empty() {
        return Err(usage.into());
    }
    std::fs::create_dir_all(out)?;
    let queries = benchmark_queries();
    let mut q = Vec::new();
    for (_, query) in &queries {
        q.extend_from_slice(&code_bytes(query.code));
        q.extend_from_slice(&code_bytes(query.mask));
    }
    std::fs::write(out.join("queries.bin"), q)?;

    for n in sizes {
        let grouped = random_index(n, 24, 42);
        let features: Vec<Feature> = (0..grouped.len())
            .filter_map(|i| grouped.feature(i))
            .collect();
        let mut file =
            std::io::BufWriter::new(std::fs::File::create(out.join(format!("codes-{n}.bin")))?);
        for &f in &features {
            file.write_all(&code_bytes(f))?;
        }
        file.flush()?;
        let flat = FeatureIndex::from_parts(
            features.iter().map(|f| f.lo).collect(),
            features.iter().map(|f| f.hi).collect(),
            vec![0; features.len()],
            (0..=features.len() as u32).collect(),
        )?;

        let options = |threads: usize, histogram: bool| SearchOptions {
            k: K,
            threads: Threads::Fixed(threads),
            histogram,
            // Like for like with FAISS's flat index: every code scored.
            exhaustive: true,
        };
        let top = flat.search(&queries[0].1, &options(1, false));
        let mut lines = String::new();
        for h in &top.hits {
            lines.push_str(&format!("{} {}\n", h.feature, h.score));
        }
        std::fs::write(out.join(format!("top-{n}.txt")), lines)?;

        let reps = (300_000_000 / n.max(1)).clamp(15, 5000);
        // Like for like on every score kernel this CPU can run (full query, one thread), and
        // the memory read alone: summing the same scanned words, which no kernel can beat.
        let full = &queries[0].1;
        for kernel in Kernel::available() {
            let (median, min) = time(reps, || {
                flat.search_with_kernel(full, &options(1, false), kernel)
                    .hits
                    .len()
            });
            println!(
                "{{\"n\": {n}, \"query\": \"full\", \"case\": \"features kernel={}\", \
                 \"threads\": 1, \"median_us\": {median:.2}, \"min_us\": {min:.2}, \
                 \"reps\": {reps}}}",
                kernel.name()
            );
        }
        let (lo, hi): (Vec<u64>, Vec<u32>) = features.iter().map(|f| (f.lo, f.hi)).unzip();
        // On one thread, and on two as the two-thread scan splits it (the calling thread and
        // one of rayon's, half each): what reading the words costs when the two cores share
        // the memory's bandwidth.
        for threads in [1, 2] {
            let (median, min) = time(reps, || {
                if threads == 1 {
                    return read_sum(&lo, &hi) as usize;
                }
                let half = (lo.len() / 2) & !7;
                let (a, b) = rayon::join(
                    || read_sum(&lo[..half], &hi[..half]),
                    || read_sum(&lo[half..], &hi[half..]),
                );
                (a ^ b) as usize
            });
            let gbps = (n * 12) as f64 / (median * 1e3);
            println!(
                "{{\"n\": {n}, \"query\": \"full\", \"case\": \"read of the scanned words ({gbps:.1} GB/s)\", \
                 \"threads\": {threads}, \"median_us\": {median:.2}, \"min_us\": {min:.2}, \"reps\": {reps}}}"
            );
        }
        for (qname, query) in &queries {
            for (case, index, histogram) in [
                ("features", &flat, false),
                ("features+hist", &flat, true),
                ("poses", &grouped, true),
            ] {
                for threads in [1, 2] {
                    let opts = options(threads, histogram);
                    let (median, min) = time(reps, || index.search(query, &opts).hits.len());
                    println!(
                        "{{\"n\": {n}, \"query\": \"{qname}\", \"case\": \"{case}\", \
                         \"threads\": {threads}, \"median_us\": {median:.2}, \"min_us\": {min:.2}, \
                         \"reps\": {reps}}}"
                    );
                }
            }
        }
    }
    Ok(())
}

/// Both arrays read in lockstep, as the scan reads them (two streams), folded into eight
/// independent sums so that the adds never wait for each other.
fn read_sum(lo: &[u64], hi: &[u32]) -> u64 {
    let mut sums = [0u64; 8];
    for (l, h) in lo.chunks_exact(8).zip(hi.chunks_exact(8)) {
        for k in 0..8 {
            sums[k] = sums[k].wrapping_add(l[k]).wrapping_add(u64::from(h[k]));
        }
    }
    sums.iter().fold(0u64, |a, &s| a ^ s)
}
