//! The paper's greedy dedup, exactly as the sequential algorithm, on every core.
//!
//! Sequentially: walk the features in database order (pose by pose, each pose's views in view
//! order) and keep a feature only when its best score against the features kept so far is below
//! the threshold; the score of two features is the number of their 90 bits that agree (so a
//! threshold of 80 drops every feature within 10 flipped bits of a kept one).
//!
//! In parallel, with the same answer: candidates are taken in batches. Every candidate of a batch
//! is scored, in parallel, against the features kept *before* the batch (which no decision in the
//! batch can change); then the batch is resolved in order on one thread, each survivor being
//! compared only with the features kept earlier *in the batch*. The kept set is scanned newest
//! first, because a near-duplicate is most often the same view of a pose a few frames earlier,
//! so most rejected candidates stop after the first block.

use kamae_core::Feature;
use kamae_core::kernels::{Kernel, KernelQuery};
use rayon::prelude::*;

/// Candidates decided per batch.
const BATCH: usize = 2048;
/// Kept features scored per kernel call at first; the block doubles up to [`MAX_BLOCK`].
const FIRST_BLOCK: usize = 256;
/// Largest block scored per kernel call.
const MAX_BLOCK: usize = 16384;

/// Features kept so far, as the kernels want them.
#[derive(Default)]
struct Kept {
    lo: Vec<u64>,
    hi: Vec<u32>,
}

/// True when some feature of `lo[..]`/`hi[..]` scores at least `threshold` against `candidate`;
/// scans from the end backwards in growing blocks.
fn any_at_least(
    kernel: Kernel,
    lo: &[u64],
    hi: &[u32],
    candidate: Feature,
    threshold: u32,
    scores: &mut Vec<u8>,
) -> bool {
    let query = KernelQuery::new(candidate, Feature::ALL);
    let mut end = lo.len().min(hi.len());
    let mut block = FIRST_BLOCK;
    while end > 0 {
        let start = end.saturating_sub(block);
        scores.resize(end - start, 0);
        kernel.score(&lo[start..end], &hi[start..end], query, scores);
        if scores.iter().any(|&s| u32::from(s) >= threshold) {
            return true;
        }
        end = start;
        block = (block * 2).min(MAX_BLOCK);
    }
    false
}

/// Which of `features` the greedy dedup keeps: `result[i]` for `features[i]`. `progress` is
/// called with the number of candidates decided so far after every batch.
///
/// The answer depends only on the features and the threshold, never on the thread count.
pub fn greedy_dedup(
    features: &[Feature],
    threshold: u32,
    progress: &(dyn Fn(usize) + Sync),
) -> Vec<bool> {
    let kernel = Kernel::detect();
    let mut kept = Kept::default();
    let mut flags = vec![false; features.len()];
    for (b, batch) in features.chunks(BATCH).enumerate() {
        let before = kept.lo.len();
        let (lo, hi) = (&kept.lo[..], &kept.hi[..]);
        let matched: Vec<bool> = batch
            .par_iter()
            .map_init(Vec::new, |scores, &f| {
                any_at_least(kernel, lo, hi, f, threshold, scores)
            })
            .collect();
        let mut scores = Vec::new();
        for (i, (&f, matched)) in batch.iter().zip(matched).enumerate() {
            if matched {
                continue;
            }
            let in_batch = any_at_least(
                kernel,
                &kept.lo[before..],
                &kept.hi[before..],
                f,
                threshold,
                &mut scores,
            );
            if !in_batch {
                kept.lo.push(f.lo);
                kept.hi.push(f.hi);
                flags[b * BATCH + i] = true;
            }
        }
        progress((b * BATCH + batch.len()).min(features.len()));
    }
    flags
}

/// The sequential algorithm as written, for tests.
pub fn greedy_dedup_reference(features: &[Feature], threshold: u32) -> Vec<bool> {
    let mut kept: Vec<Feature> = Vec::new();
    features
        .iter()
        .map(|&f| {
            let best = kept
                .iter()
                .map(|k| {
                    Feature::ALL.count_ones()
                        - ((k.lo ^ f.lo).count_ones() + (k.hi ^ f.hi).count_ones())
                })
                .max();
            let keep = best.is_none_or(|b| b < threshold);
            if keep {
                kept.push(f);
            }
            keep
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use kamae_core::synthetic::SplitMix64;

    /// Random walks in feature space: runs of near-duplicates with occasional jumps, like the
    /// features of consecutive frames.
    fn walk(n: usize, seed: u64) -> Vec<Feature> {
        let mut rng = SplitMix64::new(seed);
        let mut f = Feature::default();
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            if rng.below(50) == 0 {
                f = Feature {
                    lo: rng.next_u64(),
                    hi: rng.next_u64() as u32 & kamae_core::feature::HI_MASK,
                };
            }
            for _ in 0..rng.below(3) {
                let bit = rng.below(90) as usize;
                f.set_bit(bit, !f.bit(bit));
            }
            out.push(f);
        }
        out
    }

    #[test]
    fn parallel_dedup_equals_the_sequential_algorithm_on_any_thread_count() {
        let features = walk(9000, 11);
        for threshold in [70, 80, 88, 90] {
            let reference = greedy_dedup_reference(&features, threshold);
            let kept = reference.iter().filter(|&&k| k).count();
            assert!(kept > 0 && kept < features.len(), "{threshold}: {kept}");
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let fast = pool.install(|| greedy_dedup(&features, threshold, &|_| {}));
                assert_eq!(fast, reference, "threshold {threshold}, {threads} threads");
            }
        }
    }

    #[test]
    fn the_first_feature_is_always_kept_and_exact_copies_never_are() {
        let f = Feature { lo: 5, hi: 1 };
        assert_eq!(
            greedy_dedup(&[f, f, f], 90, &|_| {}),
            vec![true, false, false]
        );
        assert!(greedy_dedup(&[], 80, &|_| {}).is_empty());
    }
}
