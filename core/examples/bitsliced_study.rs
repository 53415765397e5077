//! A study, not the product: would a bit-sliced (transposed) layout of the codes score faster
//! than today's kernels?
//!
//! `cargo run --release -p kamae-core --example bitsliced_study -- N [N ...]`
//!
//! Today a feature's 90 bits sit in one `u64` and one `u32`, and a kernel counts each feature's
//! agreeing bits with a per-byte lookup (`vpshufb`) and sums. Transposed, a block of 256
//! features holds 90 words of 256 bits, word `i` holding bit `i` of every feature of the block.
//! A query then touches only its mask's words, and a carry-save adder tree (Harley and Seal)
//! adds the agreeing bits of all 256 features at once into seven counter words, about two
//! vector operations a feature for a full query. The counts never leave that form unless they
//! reach the bar: a bit-sliced compare against the bar gives the features worth extracting.
//!
//! For each N this builds the benchmarks' synthetic codes (`random_index(N, 24, 42)`, as
//! `bench_codes` does), scans them for the top 100 features of its full and six-joint queries
//! on one thread, with today's `Kernel::Avx2Nibble` (an exhaustive `FeatureIndex` search) and
//! with the transposed scan, checks that both give the same top-100 scores, and prints medians.
#![allow(unsafe_code)]

use kamae_core::search::Threads;
use kamae_core::synthetic::{benchmark_queries, random_index};
use kamae_core::{Feature, FeatureIndex, Kernel, Query, SearchOptions};
use std::arch::x86_64::*;
use std::error::Error;
use std::time::Instant;

const K: usize = 100;
const BITS: usize = 90;
/// Planes stored a block: the 90 bits and six zero planes, six rounds of sixteen.
const PLANES: usize = 96;
const BLOCK: usize = 256;

/// 256 bits: one bit of 256 features.
#[derive(Clone, Copy)]
struct W(__m256i);

impl Default for W {
    #[inline(always)]
    fn default() -> W {
        // SAFETY: only ever called where AVX2 is enabled (the scan is `target_feature` AVX2,
        // and the layout's construction runs after the check in `main`).
        W(unsafe { _mm256_setzero_si256() })
    }
}

impl W {
    #[inline(always)]
    fn xor(self, o: W) -> W {
        // SAFETY: as for `default`.
        W(unsafe { _mm256_xor_si256(self.0, o.0) })
    }
    #[inline(always)]
    fn and(self, o: W) -> W {
        // SAFETY: as for `default`.
        W(unsafe { _mm256_and_si256(self.0, o.0) })
    }
    #[inline(always)]
    fn or(self, o: W) -> W {
        // SAFETY: as for `default`.
        W(unsafe { _mm256_or_si256(self.0, o.0) })
    }
    #[inline(always)]
    fn not(self) -> W {
        // SAFETY: as for `default`.
        W(unsafe { _mm256_xor_si256(self.0, _mm256_set1_epi64x(-1)) })
    }
    #[inline(always)]
    fn splat(bit: bool) -> W {
        // SAFETY: as for `default`.
        W(unsafe { _mm256_set1_epi64x(if bit { -1 } else { 0 }) })
    }
    fn lane(self, i: usize) -> u64 {
        let mut out = [0u64; 4];
        // SAFETY: as for `default`; `out` is 32 bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), self.0) };
        out[i]
    }
    fn from_lanes(l: [u64; 4]) -> W {
        // SAFETY: as for `default`; `l` is 32 bytes.
        W(unsafe { _mm256_loadu_si256(l.as_ptr().cast()) })
    }
}

/// Full adder: (sum, carry) of three bit words.
#[inline(always)]
fn csa(a: W, b: W, c: W) -> (W, W) {
    let u = a.xor(b);
    (u.xor(c), a.and(b).or(u.and(c)))
}

/// The codes transposed: block `b`'s word `i` at `b * BITS + i`.
struct Sliced {
    words: Vec<W>,
    len: usize,
}

impl Sliced {
    fn new(features: &[Feature]) -> Sliced {
        let blocks = features.len().div_ceil(BLOCK);
        let mut lanes = vec![[0u64; 4]; blocks * PLANES];
        for (f, feature) in features.iter().enumerate() {
            let (b, lane, bit) = (f / BLOCK, (f % BLOCK) / 64, f % 64);
            for i in 0..BITS {
                let set = if i < 64 {
                    feature.lo >> i & 1
                } else {
                    u64::from(feature.hi >> (i - 64) & 1)
                };
                lanes[b * PLANES + i][lane] |= set << bit;
            }
        }
        let words = lanes.into_iter().map(W::from_lanes).collect();
        Sliced {
            words,
            len: features.len(),
        }
    }
}

/// For each bit, the word that XORs a plane into "agrees" (plane XNOR q = plane ^ !q) and the
/// mask's word; and whether the mask leaves any bit out.
struct Terms {
    /// Planes where the query has a 1, then where it has a 0 (inside the mask), each padded
    /// to a multiple of sixteen with plane 90 (zero).
    ones: Vec<u8>,
    zeros: Vec<u8>,
    /// Bits of the mask where the query has a 0.
    n0: u32,
    bits: usize,
}

fn query_terms(query: &Query) -> Terms {
    let bit = |f: Feature, i: usize| {
        if i < 64 {
            f.lo >> i & 1 == 1
        } else {
            f.hi >> (i - 64) & 1 == 1
        }
    };
    let (mut ones, mut zeros) = (Vec::new(), Vec::new());
    for i in 0..BITS {
        if bit(query.mask, i) {
            if bit(query.code, i) {
                ones.push(i as u8)
            } else {
                zeros.push(i as u8)
            }
        }
    }
    let (n0, bits) = (zeros.len() as u32, ones.len() + zeros.len());
    for l in [&mut ones, &mut zeros] {
        while l.len() % 16 != 0 {
            l.push(BITS as u8);
        }
    }
    Terms {
        ones,
        zeros,
        n0,
        bits,
    }
}

/// The number of set bits, lane by lane, of the planes `list` names (a multiple of sixteen
/// long; padding names a zero plane), bit-sliced: `c[j]` is bit `j` of each count.
#[inline(always)]
fn count_planes(planes: &[W; PLANES], list: &[u8]) -> [W; 7] {
    let z = W::default();
    let (mut ones, mut twos, mut fours, mut eights) = (z, z, z, z);
    let mut high = [z; 3]; // weights 16, 32, 64
    for c in list.chunks_exact(16) {
        // SAFETY: every index in a list is below PLANES (`query_terms` pushes bits below 90
        // and the padding plane 90).
        let p = |i: usize| unsafe { *planes.get_unchecked(usize::from(*c.get_unchecked(i))) };
        let (o, twos_a) = csa(ones, p(0), p(1));
        let (o, twos_b) = csa(o, p(2), p(3));
        let (t, fours_a) = csa(twos, twos_a, twos_b);
        let (o, twos_a) = csa(o, p(4), p(5));
        let (o, twos_b) = csa(o, p(6), p(7));
        let (t, fours_b) = csa(t, twos_a, twos_b);
        let (f, eights_a) = csa(fours, fours_a, fours_b);
        let (o, twos_a) = csa(o, p(8), p(9));
        let (o, twos_b) = csa(o, p(10), p(11));
        let (t, fours_a) = csa(t, twos_a, twos_b);
        let (o, twos_a) = csa(o, p(12), p(13));
        let (o, twos_b) = csa(o, p(14), p(15));
        let (t, fours_b) = csa(t, twos_a, twos_b);
        let (f, eights_b) = csa(f, fours_a, fours_b);
        let (e, sixteens) = csa(eights, eights_a, eights_b);
        ones = o;
        twos = t;
        fours = f;
        eights = e;
        let c = high[0].and(sixteens);
        high[0] = high[0].xor(sixteens);
        let c2 = high[1].and(c);
        high[1] = high[1].xor(c);
        high[2] = high[2].xor(c2);
    }
    [ones, twos, fours, eights, high[0], high[1], high[2]]
}

/// `a + !b` over seven bits, eight bits out: `a - b + 127` lane by lane.
#[inline(always)]
fn add_not(a: &[W; 7], b: &[W; 7]) -> [W; 8] {
    let mut out = [W::default(); 8];
    let mut carry = W::default();
    for j in 0..7 {
        let (s, c) = csa(a[j], b[j].not(), carry);
        out[j] = s;
        carry = c;
    }
    out[7] = carry;
    out
}

/// Lanes whose eight-bit value is at least `bar`, bit-sliced (from the top bit down).
#[inline(always)]
fn at_least(c: &[W; 8], bar: u32) -> W {
    if bar > 255 {
        return W::default();
    }
    // gt: count > bar so far; eq: equal so far.
    let mut gt = W::default();
    let mut eq = W::splat(true);
    for j in (0..8).rev() {
        let b = bar >> j & 1 == 1;
        if b {
            eq = eq.and(c[j]);
        } else {
            gt = gt.or(eq.and(c[j]));
            eq = eq.and(c[j].not());
        }
    }
    gt.or(eq)
}

#[target_feature(enable = "avx2")]
fn scan_avx2(s: &Sliced, terms: &Terms, k: usize, count_only: bool) -> Vec<(u32, u32)> {
    scan_inline(s, terms, k, count_only)
}

#[inline(always)]
fn scan_inline(s: &Sliced, terms: &Terms, k: usize, count_only: bool) -> Vec<(u32, u32)> {
    let mut cands: Vec<(u32, u32)> = Vec::with_capacity(4 * k); // (score, feature)
    let mut bar = 0u32;
    let blocks = s.words.len() / PLANES;
    for b in 0..blocks {
        let Ok(planes) = <&[W; PLANES]>::try_from(&s.words[b * PLANES..(b + 1) * PLANES]) else {
            break;
        };
        // score = A + n0 - B = (A + !B) - 127 + n0.
        let a = count_planes(planes, &terms.ones);
        let z = count_planes(planes, &terms.zeros);
        let c = add_not(&a, &z);
        if count_only {
            // The counts alone: kept from being optimised away, never compared.
            std::hint::black_box(&c);
            continue;
        }
        let pass = at_least(&c, (bar + 127).saturating_sub(terms.n0));
        for lane in 0..4 {
            let mut m = pass.lane(lane);
            while m != 0 {
                let bit = m.trailing_zeros() as usize;
                m &= m - 1;
                let f = b * BLOCK + lane * 64 + bit;
                if f >= s.len {
                    continue;
                }
                let v: u32 = (0..8)
                    .map(|j| ((c[j].lane(lane) >> bit & 1) as u32) << j)
                    .sum();
                let score = v + terms.n0 - 127;
                cands.push((score, f as u32));
            }
        }
        if cands.len() >= 4 * k {
            cands.select_nth_unstable_by(k - 1, |a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            cands.truncate(k);
            let worst = cands.iter().min_by(|a, b| a.0.cmp(&b.0)).map_or(0, |c| c.0);
            debug_assert_eq!(worst, cands[k - 1].0);
            // Later features lose ties to earlier ones: only a higher score enters.
            bar = worst + 1;
        }
    }
    cands.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    cands.truncate(k);
    cands
}

fn time(reps: usize, mut f: impl FnMut() -> usize) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(f());
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn Error>> {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    if !is_x86_feature_detected!("avx2") {
        return Err("needs AVX2".into());
    }
    let (chosen, times) = Kernel::measure();
    println!("Kernel::measure: {chosen:?} of {times:?} (ns)");
    // Today's fastest kernel without VPOPCNTDQ, whatever the calibration picked this time.
    let kernel = if Kernel::Avx2Nibble.is_available() {
        Kernel::Avx2Nibble
    } else {
        chosen
    };
    println!("today's kernel below: {kernel:?}");
    for n in sizes {
        let grouped = random_index(n, 24, 42);
        let features: Vec<Feature> = (0..grouped.len())
            .filter_map(|i| grouped.feature(i))
            .collect();
        let flat = FeatureIndex::from_parts(
            features.iter().map(|f| f.lo).collect(),
            features.iter().map(|f| f.hi).collect(),
            vec![0; features.len()],
            (0..=features.len() as u32).collect(),
        )?;
        let t = Instant::now();
        let sliced = Sliced::new(&features);
        let build_ms = t.elapsed().as_secs_f64() * 1e3;
        let reps = (300_000_000 / n.max(1)).clamp(15, 3000);
        for (name, query) in benchmark_queries() {
            let options = SearchOptions {
                k: K,
                threads: Threads::Fixed(1),
                histogram: false,
                exhaustive: true,
            };
            let today = flat.search_with_kernel(&query, &options, kernel);
            let terms = query_terms(&query);
            // SAFETY: AVX2 was detected above.
            let new = unsafe { scan_avx2(&sliced, &terms, K, false) };
            let a: Vec<u32> = today.hits.iter().map(|h| h.score).collect();
            let b: Vec<u32> = new.iter().map(|c| c.0).collect();
            assert_eq!(a, b, "top-{K} scores differ at n={n} ({name})");
            // Interleave the two, three rounds.
            let mut rows = Vec::new();
            for _ in 0..3 {
                let t_today = time(reps, || {
                    flat.search_with_kernel(&query, &options, kernel).hits.len()
                });
                let t_new = time(reps, || {
                    // SAFETY: AVX2 was detected above.
                    unsafe { scan_avx2(&sliced, &terms, K, false) }.len()
                });
                let t_count = time(reps, || {
                    // SAFETY: AVX2 was detected above.
                    unsafe { scan_avx2(&sliced, &terms, K, true) }.len()
                });
                rows.push(format!("{t_today:.1} / {t_new:.1} / {t_count:.1}"));
            }
            println!(
                "n={n} {name} ({} mask bits), µs medians, today / bit-sliced / its counts alone: {} \
                 (transposing took {build_ms:.0} ms)",
                terms.bits,
                rows.join(", ")
            );
        }
    }
    Ok(())
}
