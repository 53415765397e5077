//! Scoring kernels: the inner loop of the search, chosen at run time by CPU feature.
//!
//! The default x86-64 target has no POPCNT instruction, so a plain `count_ones()` compiles to a
//! bit-twiddling sequence that is several times slower than the instruction. A binary that artists
//! download cannot assume the build machine's CPU, so the same portable loop is compiled several
//! times with `#[target_feature]`, and at run time [`Kernel::detect`] times every variant this
//! CPU supports on the same features and keeps the fastest. The portable variant serves every
//! other CPU.
//!
//! Four variants are the same loop, which the compiler vectorises for the features it may use:
//! with AVX-512 VPOPCNTDQ it scores 32 features per iteration with vector popcounts. Without
//! VPOPCNTDQ the compiler's AVX2 code measured slower than scalar POPCNT on Skylake-SP (and
//! faster on AMD Zen 3), so two more are written by hand with the nibble lookup of Muła, Kurz
//! and Lemire ("Faster Population Counts Using AVX2 Instructions"): `vpshufb` counts the bits of
//! each byte, `vpsadbw` sums a feature's low eight bytes and `vpmaddubsw`/`vpmaddwd` its high
//! four; once with AVX2 ([`Kernel::Avx2Nibble`]) and once with AVX-512 BW's 64-byte `vpshufb`
//! ([`Kernel::Avx512Nibble`]). A query whose mask has no bit in the high word (every sketch of at
//! most the first six joints in the app's input order: neck, pelvis and both arms) skips the high
//! words entirely, a third less memory to read.
//!
//! The affine residual loop ([`AffineKernel`]) is chosen apart: it needs only AVX2 or AVX-512 F
//! for its width, whatever popcount instructions the CPU has. So is the derivation of the
//! features when a database loads ([`FeatureKernel`]): with AVX-512 F a view's 90 comparisons
//! are six vector compares instead of 200 scalar ones, the same bits as the portable code.
//!
//! On aarch64 (Apple silicon, ARM laptops) every variant but the portable one is compiled out;
//! there `count_ones` on a `u64` already compiles to NEON's `cnt` + `addv`, and a hand-written
//! NEON kernel (`vcntq_u8` on 16 bytes, `vpaddlq` to sum a feature's bytes) is planned in
//! ARCHITECTURE.md but not written: no aarch64 toolchain can be installed where Kamae is built
//! and tested today, and an untested kernel is not shipped.
//!
//! This is the crate's only `unsafe`: calling a `#[target_feature]` function is sound only when
//! the CPU has those features, which [`Kernel::available`] checks with
//! `is_x86_feature_detected!` before any such kernel can be chosen; the hand-written kernels'
//! unaligned loads and stores read and write only within the slices they are given.
//! `cargo bench -p kamae-core` (groups `kernels`, `affine` and `derive`, and
//! `bench/faiss_compare.py`) measures what each variant pays back.
#![allow(unsafe_code)]

use crate::columns::{JointColumns, MIN_RELATIVE_DETERMINANT};
use crate::feature::Feature;
use crate::joints::JOINT_COUNT;
use std::sync::OnceLock;

/// A variant of the scoring loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain Rust for any CPU.
    Portable,
    /// x86-64 with the POPCNT instruction.
    Popcnt,
    /// x86-64 with AVX2: the portable loop as the compiler vectorises it (kept to compare
    /// with; it measured slower than [`Kernel::Popcnt`] on Skylake-SP, faster on Zen 3, and
    /// slower than [`Kernel::Avx2Nibble`] wherever both were measured: Ice Lake and Zen 3).
    Avx2,
    /// x86-64 with AVX2, written by hand: per-byte popcounts by nibble lookup (`vpshufb`),
    /// summed per feature with `vpsadbw` (Muła, Kurz and Lemire, "Faster Population Counts
    /// Using AVX2 Instructions"), 32 features an iteration.
    Avx2Nibble,
    /// x86-64 with AVX-512 BW: the nibble lookup with 64-byte `vpshufb`, 64 features an
    /// iteration; for AVX-512 CPUs without VPOPCNTDQ (Skylake-SP, Cascade Lake).
    Avx512Nibble,
    /// x86-64 with AVX-512 VPOPCNTDQ (vector popcount instructions).
    Avx512,
}

/// A variant of the affine residual loop ([`crate::fit::affine_pool`]): only the vector
/// width differs, so it is detected apart from the score kernels (its AVX-512 path needs only
/// AVX-512 F, which CPUs without VPOPCNTDQ have).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AffineKernel {
    /// Plain Rust (SSE2 on x86-64): 4 lanes.
    Portable,
    /// x86-64 with AVX2: 8 lanes.
    Avx2,
    /// x86-64 with AVX-512 F: 16 lanes.
    Avx512,
}

/// The inputs of a kernel: the query pre-negated so that `(f ^ negated_code) & mask` has a 1 for
/// each agreeing bit.
#[derive(Clone, Copy, Debug)]
pub struct KernelQuery {
    negated_lo: u64,
    negated_hi: u32,
    mask_lo: u64,
    mask_hi: u32,
}

impl KernelQuery {
    /// Prepares a query's code and mask for the kernels.
    pub fn new(code: Feature, mask: Feature) -> KernelQuery {
        KernelQuery {
            negated_lo: !code.lo,
            negated_hi: !code.hi,
            mask_lo: mask.lo,
            mask_hi: mask.hi & crate::feature::HI_MASK,
        }
    }
}

#[inline(always)]
fn score_body(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    let n = out.len().min(lo.len()).min(hi.len());
    let (lo, hi, out) = (&lo[..n], &hi[..n], &mut out[..n]);
    if q.mask_hi == 0 {
        // Queries that leave out the legs use only bits 0 to 63: skip a third of the reads.
        for (o, &l) in out.iter_mut().zip(lo) {
            *o = ((l ^ q.negated_lo) & q.mask_lo).count_ones() as u8;
        }
        return;
    }
    for ((o, &l), &h) in out.iter_mut().zip(lo).zip(hi) {
        let agree_lo = ((l ^ q.negated_lo) & q.mask_lo).count_ones();
        let agree_hi = ((h ^ q.negated_hi) & q.mask_hi).count_ones();
        // At most 64 + 26 = 90: fits a byte.
        *o = (agree_lo + agree_hi) as u8;
    }
}

fn score_portable(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    score_body(lo, hi, q, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt")]
fn score_popcnt(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    score_body(lo, hi, q, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt,avx2")]
fn score_avx2(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    score_body(lo, hi, q, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt,avx2,avx512f,avx512bw,avx512vl,avx512vpopcntdq")]
fn score_avx512(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    score_body(lo, hi, q, out);
}

/// The scalar loop for the last features of a hand-written kernel.
#[inline(always)]
fn score_tail(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    score_body(lo, hi, q, out);
}

/// Hand-written AVX2 nibble-lookup kernel ([`Kernel::Avx2Nibble`]), 32 features an
/// iteration: the low words' per-byte counts summed per feature by `vpsadbw`, the high words'
/// by `vpmaddubsw` and `vpmaddwd`. The counts are put in order once per 32 features, by packs
/// and 16-bit unpacks within the 128-bit halves; putting them in order every eight features
/// with cross-lane permutes measured 5 to 13 % slower on Zen 3 (BENCHMARKS.md).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn score_avx2_nibble(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    use std::arch::x86_64::*;
    const STEP: usize = 32;
    let n = out.len().min(lo.len()).min(hi.len());
    let (lo, hi, out) = (&lo[..n], &hi[..n], &mut out[..n]);
    let lookup = _mm256_setr_epi8(
        0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3,
        3, 4,
    );
    let nibble = _mm256_set1_epi8(0x0f);
    // Per-byte popcounts of a vector.
    let byte_counts = |v: __m256i| {
        let low = _mm256_and_si256(v, nibble);
        let high = _mm256_and_si256(_mm256_srli_epi16(v, 4), nibble);
        _mm256_add_epi8(
            _mm256_shuffle_epi8(lookup, low),
            _mm256_shuffle_epi8(lookup, high),
        )
    };
    let negated_lo = _mm256_set1_epi64x(q.negated_lo as i64);
    let mask_lo = _mm256_set1_epi64x(q.mask_lo as i64);
    let negated_hi = _mm256_set1_epi32(q.negated_hi as i32);
    let mask_hi = _mm256_set1_epi32(q.mask_hi as i32);
    let zero = _mm256_setzero_si256();
    let ones8 = _mm256_set1_epi8(1);
    let ones16 = _mm256_set1_epi16(1);
    let with_hi = q.mask_hi != 0;
    let mut chunks = out.chunks_exact_mut(STEP);
    let mut i = 0;
    for chunk in &mut chunks {
        let (Some(l), Some(h)) = (lo.get(i..i + STEP), hi.get(i..i + STEP)) else {
            break;
        };
        // The counts of features 8g..8g+8 as 32-bit lanes, in the order 0,1,4,5 | 2,3,6,7.
        let group = |g: usize| {
            // SAFETY: `l` holds 32 u64 and `h` 32 u32; for g < 4 each load of 32 bytes starts
            // at most at u64 28 or u32 24 and so reads within its slice.
            let (l0, l1, hv) = unsafe {
                (
                    _mm256_loadu_si256(l.as_ptr().add(8 * g).cast::<__m256i>()),
                    _mm256_loadu_si256(l.as_ptr().add(8 * g + 4).cast::<__m256i>()),
                    _mm256_loadu_si256(h.as_ptr().add(8 * g).cast::<__m256i>()),
                )
            };
            let agree = |v: __m256i| _mm256_and_si256(_mm256_xor_si256(v, negated_lo), mask_lo);
            // Each sum is a 64-bit lane under 65, so as 32-bit lanes the pack keeps features
            // 0,1 (of `l0`) and 4,5 (of `l1`) in the low half, 2,3 and 6,7 in the high half.
            let counts = _mm256_packus_epi32(
                _mm256_sad_epu8(byte_counts(agree(l0)), zero),
                _mm256_sad_epu8(byte_counts(agree(l1)), zero),
            );
            if !with_hi {
                return counts;
            }
            // The high words' pairs of features to the same order: 0,1 4,5 | 2,3 6,7.
            let hv = _mm256_permute4x64_epi64::<0b11_01_10_00>(hv);
            let agree_hi = _mm256_and_si256(_mm256_xor_si256(hv, negated_hi), mask_hi);
            let pairs = _mm256_maddubs_epi16(byte_counts(agree_hi), ones8);
            _mm256_add_epi32(counts, _mm256_madd_epi16(pairs, ones16))
        };
        let (g0, g1, g2, g3) = (group(0), group(1), group(2), group(3));
        // Bytes: the low half holds features 0,1 4,5 8,9 ... 28,29, the high half 2,3 6,7 ...
        // 30,31: pairs that the 16-bit unpacks interleave into order.
        let bytes = _mm256_packus_epi16(_mm256_packus_epi32(g0, g1), _mm256_packus_epi32(g2, g3));
        let (low, high) = (
            _mm256_castsi256_si128(bytes),
            _mm256_extracti128_si256::<1>(bytes),
        );
        let (first, second) = chunk.split_at_mut(16);
        // SAFETY: `chunk` is 32 bytes: each unaligned 16-byte store writes within its half.
        unsafe {
            _mm_storeu_si128(
                first.as_mut_ptr().cast::<__m128i>(),
                _mm_unpacklo_epi16(low, high),
            );
            _mm_storeu_si128(
                second.as_mut_ptr().cast::<__m128i>(),
                _mm_unpackhi_epi16(low, high),
            );
        }
        i += STEP;
    }
    score_tail(&lo[i..], &hi[i..], q, chunks.into_remainder());
}

/// Hand-written AVX-512 BW nibble-lookup kernel ([`Kernel::Avx512Nibble`]), 64 features an
/// iteration; the counting steps of [`score_avx2_nibble`] at twice the width. As there, the
/// counts are put in order once per iteration: within each 128-bit lane the packs leave pairs
/// of features, and one `vpermw` puts the 32 pairs in order. Putting each sixteen counts in
/// order by a permute and narrowing them by `vpmovdb` measured slower on Zen 5 (BENCHMARKS.md).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512bw")]
fn score_avx512_nibble(lo: &[u64], hi: &[u32], q: KernelQuery, out: &mut [u8]) {
    use std::arch::x86_64::*;
    const STEP: usize = 64;
    let n = out.len().min(lo.len()).min(hi.len());
    let (lo, hi, out) = (&lo[..n], &hi[..n], &mut out[..n]);
    let lookup = _mm512_broadcast_i32x4(_mm_setr_epi8(
        0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4,
    ));
    let nibble = _mm512_set1_epi8(0x0f);
    let byte_counts = |v: __m512i| {
        let low = _mm512_and_si512(v, nibble);
        let high = _mm512_and_si512(_mm512_srli_epi16(v, 4), nibble);
        _mm512_add_epi8(
            _mm512_shuffle_epi8(lookup, low),
            _mm512_shuffle_epi8(lookup, high),
        )
    };
    let negated_lo = _mm512_set1_epi64(q.negated_lo as i64);
    let mask_lo = _mm512_set1_epi64(q.mask_lo as i64);
    let negated_hi = _mm512_set1_epi32(q.negated_hi as i32);
    let mask_hi = _mm512_set1_epi32(q.mask_hi as i32);
    let zero = _mm512_setzero_si512();
    let ones8 = _mm512_set1_epi8(1);
    let ones16 = _mm512_set1_epi16(1);
    // The high words' pairs of features in the low words' order after their pack (below).
    let hi_order = _mm512_setr_epi64(0, 4, 1, 5, 2, 6, 3, 7);
    // After the packs, 128-bit lane `k` holds, for each group `g` of sixteen features, the
    // pairs starting at 16g + 2k and 16g + 8 + 2k: the 16-bit word 8k + 2g + h holds the pair
    // starting at 16g + 8h + 2k, whose place in order is the word 8g + 4h + k.
    let pairs_in_order = _mm512_set_epi16(
        31, 23, 15, 7, 30, 22, 14, 6, 29, 21, 13, 5, 28, 20, 12, 4, 27, 19, 11, 3, 26, 18, 10, 2,
        25, 17, 9, 1, 24, 16, 8, 0,
    );
    let with_hi = q.mask_hi != 0;
    let mut chunks = out.chunks_exact_mut(STEP);
    let mut i = 0;
    for chunk in &mut chunks {
        let (Some(l), Some(h)) = (lo.get(i..i + STEP), hi.get(i..i + STEP)) else {
            break;
        };
        // The counts of features 16g..16g+16 as 32-bit lanes, in the order
        // 0,1,8,9 | 2,3,10,11 | 4,5,12,13 | 6,7,14,15.
        let group = |g: usize| {
            // SAFETY: `l` holds 64 u64 and `h` 64 u32; for g < 4 each load of 64 bytes starts
            // at most at u64 56 or u32 48 and so reads within its slice.
            let (l0, l1, hv) = unsafe {
                (
                    _mm512_loadu_si512(l.as_ptr().add(16 * g).cast::<__m512i>()),
                    _mm512_loadu_si512(l.as_ptr().add(16 * g + 8).cast::<__m512i>()),
                    _mm512_loadu_si512(h.as_ptr().add(16 * g).cast::<__m512i>()),
                )
            };
            let agree = |v: __m512i| _mm512_and_si512(_mm512_xor_si512(v, negated_lo), mask_lo);
            // Each sum is a 64-bit lane under 65, so as 32-bit lanes the pack keeps, in lane k,
            // features 2k, 2k+1 (of `l0`) and 8+2k, 9+2k (of `l1`).
            let counts = _mm512_packus_epi32(
                _mm512_sad_epu8(byte_counts(agree(l0)), zero),
                _mm512_sad_epu8(byte_counts(agree(l1)), zero),
            );
            if !with_hi {
                return counts;
            }
            let hv = _mm512_permutexvar_epi64(hi_order, hv);
            let agree_hi = _mm512_and_si512(_mm512_xor_si512(hv, negated_hi), mask_hi);
            let pairs = _mm512_maddubs_epi16(byte_counts(agree_hi), ones8);
            _mm512_add_epi32(counts, _mm512_madd_epi16(pairs, ones16))
        };
        let (g0, g1, g2, g3) = (group(0), group(1), group(2), group(3));
        let bytes = _mm512_packus_epi16(_mm512_packus_epi32(g0, g1), _mm512_packus_epi32(g2, g3));
        let ordered = _mm512_permutexvar_epi16(pairs_in_order, bytes);
        // SAFETY: `chunk` is 64 bytes, the size of one unaligned 512-bit store.
        unsafe { _mm512_storeu_si512(chunk.as_mut_ptr().cast::<__m512i>(), ordered) };
        i += STEP;
    }
    score_tail(&lo[i..], &hi[i..], q, chunks.into_remainder());
}

/// Features each kernel scores when [`Kernel::detect`] times them: 16,384 (192 KiB, within a
/// core's L2 cache, so that the timing is of the kernel, not of the memory).
const CALIBRATION_FEATURES: usize = 16_384;
/// Timed rounds: each round times every kernel once, and each kernel's fastest run counts.
const CALIBRATION_RUNS: usize = 7;

impl Kernel {
    /// The fastest kernel on this CPU, chosen by measurement once and then cached: every
    /// kernel the CPU can run scores the same 16,384 pseudo-random features under a full mask
    /// in each of seven rounds, and the one with the fastest run wins (well under a
    /// millisecond in all). The rounds take the kernels in turn, so that a stretch of slower
    /// CPU (another thread's burst, a clock change, a virtual machine's neighbour) slows
    /// every kernel's run in it, not all the runs of one kernel. Which kernel wins never
    /// changes a result, only the time: every kernel computes the same scores (tested).
    pub fn detect() -> Kernel {
        static BEST: OnceLock<Kernel> = OnceLock::new();
        *BEST.get_or_init(Kernel::fastest_measured)
    }

    /// Times every available kernel (see [`Kernel::detect`]) and returns the fastest, with
    /// each kernel's best time in nanoseconds, in [`Kernel::available`]'s order.
    pub fn measure() -> (Kernel, Vec<(Kernel, u64)>) {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let lo: Vec<u64> = (0..CALIBRATION_FEATURES).map(|_| next()).collect();
        let hi: Vec<u32> = (0..CALIBRATION_FEATURES)
            .map(|_| next() as u32 & crate::feature::HI_MASK)
            .collect();
        let query = KernelQuery {
            negated_lo: next(),
            negated_hi: next() as u32,
            mask_lo: u64::MAX,
            mask_hi: crate::feature::HI_MASK,
        };
        let mut out = vec![0u8; CALIBRATION_FEATURES];
        let kernels = Kernel::detected();
        // One untimed run each warms the caches and the kernels' code.
        for kernel in kernels {
            kernel.score_unchecked_dispatch(&lo, &hi, query, &mut out);
        }
        let mut times: Vec<(Kernel, u64)> = kernels.iter().map(|&k| (k, u64::MAX)).collect();
        for _ in 0..CALIBRATION_RUNS {
            for (kernel, best) in &mut times {
                let started = std::time::Instant::now();
                kernel.score_unchecked_dispatch(&lo, &hi, query, &mut out);
                std::hint::black_box(&mut out);
                *best = (*best).min(started.elapsed().as_nanos() as u64);
            }
        }
        // On a tie the later (wider) kernel wins.
        let fastest = times
            .iter()
            .rev()
            .min_by_key(|(_, ns)| *ns)
            .map_or(Kernel::Portable, |&(k, _)| k);
        (fastest, times)
    }

    fn fastest_measured() -> Kernel {
        Kernel::measure().0
    }

    /// Every kernel this CPU can run, the portable one first, then by the features they need.
    pub fn available() -> Vec<Kernel> {
        Kernel::detected().to_vec()
    }

    /// Whether this CPU can run this kernel.
    pub fn is_available(self) -> bool {
        Kernel::detected().contains(&self)
    }

    /// The kernels this CPU can run, detected once.
    fn detected() -> &'static [Kernel] {
        static DETECTED: OnceLock<Vec<Kernel>> = OnceLock::new();
        DETECTED.get_or_init(|| {
            let mut kernels = vec![Kernel::Portable];
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("popcnt") {
                    kernels.push(Kernel::Popcnt);
                    if std::arch::is_x86_feature_detected!("avx2") {
                        kernels.push(Kernel::Avx2);
                        kernels.push(Kernel::Avx2Nibble);
                        if std::arch::is_x86_feature_detected!("avx512f")
                            && std::arch::is_x86_feature_detected!("avx512bw")
                        {
                            kernels.push(Kernel::Avx512Nibble);
                            if std::arch::is_x86_feature_detected!("avx512vl")
                                && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
                            {
                                kernels.push(Kernel::Avx512);
                            }
                        }
                    }
                }
            }
            kernels
        })
    }

    /// A short name for benchmarks and the About box.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Popcnt => "popcnt",
            Kernel::Avx2 => "avx2",
            Kernel::Avx2Nibble => "avx2-nibble",
            Kernel::Avx512Nibble => "avx512bw-nibble",
            Kernel::Avx512 => "avx512-vpopcntdq",
        }
    }

    /// Scores `lo[i], hi[i]` into `out[i]` for the shortest of the three lengths.
    ///
    /// A kernel this CPU cannot run falls back to the portable loop, so any `Kernel` value is
    /// safe to pass.
    pub fn score(self, lo: &[u64], hi: &[u32], query: KernelQuery, out: &mut [u8]) {
        let kernel = if self.is_available() {
            self
        } else {
            Kernel::Portable
        };
        kernel.score_unchecked_dispatch(lo, hi, query, out);
    }

    /// Scores with a kernel already known to be supported (the search hot path calls this with
    /// [`Kernel::detect`]'s answer, avoiding the check per block).
    #[inline]
    pub(crate) fn score_unchecked_dispatch(
        self,
        lo: &[u64],
        hi: &[u32],
        query: KernelQuery,
        out: &mut [u8],
    ) {
        match self {
            Kernel::Portable => score_portable(lo, hi, query, out),
            #[cfg(target_arch = "x86_64")]
            Kernel::Popcnt => {
                // SAFETY: a non-portable kernel is only ever chosen from `Kernel::available()`,
                // which lists it only after `is_x86_feature_detected!` confirmed every feature
                // its function enables; `score` re-checks caller-supplied values the same way.
                unsafe { score_popcnt(lo, hi, query, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                // SAFETY: as for Popcnt; Avx2 is listed only once AVX2 and POPCNT were detected.
                unsafe { score_avx2(lo, hi, query, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2Nibble => {
                // SAFETY: as for Popcnt; Avx2Nibble is listed only once AVX2 was detected.
                unsafe { score_avx2_nibble(lo, hi, query, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512Nibble => {
                // SAFETY: as for Popcnt; Avx512Nibble is listed only once AVX-512 F and BW and
                // AVX2 were detected.
                unsafe { score_avx512_nibble(lo, hi, query, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                // SAFETY: as for Popcnt; Avx512 is listed only once AVX-512 F/BW/VL/VPOPCNTDQ,
                // AVX2 and POPCNT were detected.
                unsafe { score_avx512(lo, hi, query, out) }
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => score_portable(lo, hi, query, out),
        }
    }
}

/// Poses per run of the affine kernel (the columns' padding, [`JointColumns::LANES`]).
const LANES: usize = JointColumns::LANES;

/// [`MIN_RELATIVE_DETERMINANT`] in the kernel's `f32` arithmetic.
const MIN_RELATIVE_DETERMINANT_F32: f32 = MIN_RELATIVE_DETERMINANT as f32;

/// A sketch as the affine kernel reads it: for each placed joint its three coordinate columns
/// (over all poses) and its point, centred over the placed joints.
pub(crate) struct AffineSketch<'a> {
    /// `columns[k]` = the x, y and z columns of the `k`-th placed joint (millimetres; the
    /// residual does not depend on the joints' unit).
    pub columns: [[&'a [i16]; 3]; JOINT_COUNT],
    /// [`JointColumns::whitened_runs`] for the placed joints, when the columns keep
    /// that set (then the kernel reads these instead of `columns`).
    pub whitened: Option<&'a [i16]>,
    /// The placed points, centred (they sum to zero).
    pub sketch: [glam::Vec2; JOINT_COUNT],
    /// Placed joints.
    pub count: usize,
    /// `Σ |sketch|²`.
    pub ss: f32,
}

/// The affine residuals ([`crate::fit::affine_pool`]) of poses `first..first + LANES`, lane by lane in
/// plain arrays so that the compiler vectorises it; infinite where the placed joints are
/// nearly coplanar (no affine camera is determined) and for padding.
#[inline(always)]
fn affine_run(sketch: &AffineSketch<'_>, first: usize) -> [f32; LANES] {
    const L: usize = LANES;
    let zero = [0.0f32; L];
    let (mut sx, mut sy, mut sz) = (zero, zero, zero);
    let (mut xx, mut xy, mut xz, mut yy, mut yz, mut zz) = (zero, zero, zero, zero, zero, zero);
    let (mut ax, mut ay, mut az, mut bx, mut by, mut bz) = (zero, zero, zero, zero, zero, zero);
    for k in 0..sketch.count {
        let run = |axis: usize| -> [f32; L] {
            let values: &[i16; L] = sketch.columns[k][axis]
                .get(first..first + L)
                .and_then(|r| r.try_into().ok())
                .unwrap_or(&[0; L]);
            values.map(f32::from)
        };
        let (x, y, z) = (run(0), run(1), run(2));
        let s = sketch.sketch[k];
        for l in 0..L {
            sx[l] += x[l];
            sy[l] += y[l];
            sz[l] += z[l];
            xx[l] += x[l] * x[l];
            xy[l] += x[l] * y[l];
            xz[l] += x[l] * z[l];
            yy[l] += y[l] * y[l];
            yz[l] += y[l] * z[l];
            zz[l] += z[l] * z[l];
            // With the sketch centred, b = Σ x s needs no centring of the joints.
            ax[l] += x[l] * s.x;
            ay[l] += y[l] * s.x;
            az[l] += z[l] * s.x;
            bx[l] += x[l] * s.y;
            by[l] += y[l] * s.y;
            bz[l] += z[l] * s.y;
        }
    }
    let inv_n = 1.0 / sketch.count as f32;
    let mut out = [f32::INFINITY; L];
    for l in 0..L {
        // The centred second moments C = Σ x xᵀ − n x̄ x̄ᵀ.
        let (mx, my, mz) = (sx[l] * inv_n, sy[l] * inv_n, sz[l] * inv_n);
        let c11 = xx[l] - sx[l] * mx;
        let c12 = xy[l] - sx[l] * my;
        let c13 = xz[l] - sx[l] * mz;
        let c22 = yy[l] - sy[l] * my;
        let c23 = yz[l] - sy[l] * mz;
        let c33 = zz[l] - sz[l] * mz;
        // bᵀ C⁻¹ b = bᵀ adj(C) b / det C.
        let (a11, a12, a13) = (
            c22 * c33 - c23 * c23,
            c13 * c23 - c12 * c33,
            c12 * c23 - c13 * c22,
        );
        let (a22, a23, a33) = (
            c11 * c33 - c13 * c13,
            c12 * c13 - c11 * c23,
            c11 * c22 - c12 * c12,
        );
        let det = c11 * a11 + c12 * a12 + c13 * a13;
        let trace = c11 + c22 + c33;
        let form = |u: f32, v: f32, w: f32| {
            u * (a11 * u + a12 * v + a13 * w)
                + v * (a12 * u + a22 * v + a23 * w)
                + w * (a13 * u + a23 * v + a33 * w)
        };
        let explained = (form(ax[l], ay[l], az[l]) + form(bx[l], by[l], bz[l])) / det;
        let residual = (sketch.ss - explained).max(0.0);
        // Coplanar joints (or padding) leave C singular: no affine camera is determined.
        out[l] = if det > MIN_RELATIVE_DETERMINANT_F32 * trace * trace * trace {
            residual
        } else {
            f32::INFINITY
        };
    }
    out
}

/// The placed points less the first one (`d_k = s_k − s_0`, and `d_0` zero), which the whitened
/// columns are multiplied by: they keep no column for the first joint
/// ([`JointColumns::whitened_runs`]).
fn differences_from_first(sketch: &AffineSketch<'_>) -> [glam::Vec2; JOINT_COUNT] {
    let count = sketch.count.min(JOINT_COUNT);
    let mut differences = [glam::Vec2::ZERO; JOINT_COUNT];
    if let Some(&first) = sketch.sketch[..count].first() {
        for (d, &s) in differences.iter_mut().zip(&sketch.sketch[..count]).skip(1) {
            *d = s - first;
        }
    }
    differences
}

/// [`affine_run`] from the whitened columns of the placed joints (`whitened`, laid out as
/// [`JointColumns::whitened_runs`] says): `Σ|s|² − |R L⁻¹ X s|²`, six sums per pose, over
/// `differences` ([`differences_from_first`]).
#[inline(always)]
fn affine_run_whitened(
    sketch: &AffineSketch<'_>,
    differences: &[glam::Vec2; JOINT_COUNT],
    whitened: &[i16],
    first: usize,
) -> [f32; LANES] {
    const L: usize = LANES;
    let count = sketch.count.min(JOINT_COUNT);
    let values = JointColumns::whitened_values(count);
    let start = first / L * values * L;
    // The first three values are joint 1's row 0 and joint 2's rows 0 and 1 (the turn left
    // zeros below them); then three rows for each joint after them. (Every whitened set has at
    // least `AFFINE_MIN_JOINTS`, so at least those three.)
    let Some((head, rest)) = whitened
        .get(start..start + values * L)
        .and_then(|block| block.split_at_checked(3 * L))
    else {
        return [f32::INFINITY; L];
    };
    let Ok(head) = <&[i16; 3 * L]>::try_from(head) else {
        return [f32::INFINITY; L];
    };
    let zero = [0.0f32; L];
    let (mut x1, mut x2, mut x3, mut y1, mut y2, mut y3) = (zero, zero, zero, zero, zero, zero);
    let (d1, d2) = (differences[1], differences[2]);
    for l in 0..L {
        let w = |entry: usize| f32::from(head[entry * L + l]);
        let (w0, w1, w2) = (w(0), w(1), w(2));
        x1[l] = w0 * d1.x + w1 * d2.x;
        x2[l] = w2 * d2.x;
        y1[l] = w0 * d1.y + w1 * d2.y;
        y2[l] = w2 * d2.y;
    }
    // The other placed joints, in index order, as the whitened set lists them.
    for (joint, d) in rest.chunks_exact(3 * L).zip(&differences[3..count]) {
        let Ok(joint) = <&[i16; 3 * L]>::try_from(joint) else {
            continue;
        };
        for l in 0..L {
            let w = |row: usize| f32::from(joint[row * L + l]);
            let (w1, w2, w3) = (w(0), w(1), w(2));
            x1[l] += w1 * d.x;
            x2[l] += w2 * d.x;
            x3[l] += w3 * d.x;
            y1[l] += w1 * d.y;
            y2[l] += w2 * d.y;
            y3[l] += w3 * d.y;
        }
    }
    let unit = 1.0 / (JointColumns::WHITENED_SCALE * JointColumns::WHITENED_SCALE);
    let mut out = [0.0f32; L];
    for l in 0..L {
        let explained = x1[l] * x1[l]
            + x2[l] * x2[l]
            + x3[l] * x3[l]
            + y1[l] * y1[l]
            + y2[l] * y2[l]
            + y3[l] * y3[l];
        // Coplanar poses (and padding) are stored as zeros: nothing explained.
        out[l] = (sketch.ss - explained * unit).max(0.0);
    }
    out
}

/// `out[i]` = the affine residual of pose `first + i`, run by run.
#[inline(always)]
fn affine_body(sketch: &AffineSketch<'_>, first: usize, out: &mut [f32]) {
    let differences = differences_from_first(sketch);
    for (run, chunk) in out.chunks_mut(LANES).enumerate() {
        let residuals = if let Some(whitened) = sketch.whitened {
            affine_run_whitened(sketch, &differences, whitened, first + run * LANES)
        } else {
            affine_run(sketch, first + run * LANES)
        };
        chunk.copy_from_slice(&residuals[..chunk.len()]);
    }
}

fn affine_portable(sketch: &AffineSketch<'_>, first: usize, out: &mut [f32]) {
    affine_body(sketch, first, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn affine_avx2(sketch: &AffineSketch<'_>, first: usize, out: &mut [f32]) {
    affine_body(sketch, first, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f")]
fn affine_avx512(sketch: &AffineSketch<'_>, first: usize, out: &mut [f32]) {
    affine_body(sketch, first, out);
}

impl AffineKernel {
    /// The widest affine kernel this CPU can run (detected once): the loop is the same at
    /// every width, and the `affine` benchmark group measures each width faster than the
    /// narrower ones.
    pub fn detect() -> AffineKernel {
        AffineKernel::detected()
            .last()
            .copied()
            .unwrap_or(AffineKernel::Portable)
    }

    /// Every affine kernel this CPU can run, narrowest first.
    pub fn available() -> Vec<AffineKernel> {
        AffineKernel::detected().to_vec()
    }

    /// Whether this CPU can run this kernel.
    pub fn is_available(self) -> bool {
        AffineKernel::detected().contains(&self)
    }

    fn detected() -> &'static [AffineKernel] {
        static DETECTED: OnceLock<Vec<AffineKernel>> = OnceLock::new();
        DETECTED.get_or_init(|| {
            let mut kernels = vec![AffineKernel::Portable];
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    kernels.push(AffineKernel::Avx2);
                    if std::arch::is_x86_feature_detected!("avx512f") {
                        kernels.push(AffineKernel::Avx512);
                    }
                }
            }
            kernels
        })
    }

    /// A short name for benchmarks.
    pub fn name(self) -> &'static str {
        match self {
            AffineKernel::Portable => "portable",
            AffineKernel::Avx2 => "avx2",
            AffineKernel::Avx512 => "avx512f",
        }
    }

    /// The affine residuals of poses `first..first + out.len()` (`first` a multiple of
    /// [`JointColumns::LANES`]) with the vector width of this kernel: 4 lanes on
    /// the portable (SSE2) build, 8 with AVX2, 16 with AVX-512 F. A kernel this CPU cannot
    /// run falls back to the portable loop.
    pub(crate) fn affine_residuals(self, sketch: &AffineSketch<'_>, first: usize, out: &mut [f32]) {
        let kernel = if self.is_available() {
            self
        } else {
            AffineKernel::Portable
        };
        match kernel {
            AffineKernel::Portable => affine_portable(sketch, first, out),
            #[cfg(target_arch = "x86_64")]
            AffineKernel::Avx2 => {
                // SAFETY: `kernel` is available, so `is_x86_feature_detected!` confirmed AVX2
                // (`AffineKernel::detected` lists Avx2 only then).
                unsafe { affine_avx2(sketch, first, out) }
            }
            #[cfg(target_arch = "x86_64")]
            AffineKernel::Avx512 => {
                // SAFETY: as for Avx2; Avx512 is listed only after AVX2 and AVX-512 F were
                // detected.
                unsafe { affine_avx512(sketch, first, out) }
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => affine_portable(sketch, first, out),
        }
    }
}

/// A variant of the feature derivation at load ([`FeatureKernel::derive`]): every pose's ten
/// joints projected into every view and turned into the 90 order bits of
/// [`Feature::from_points`]. It is most of a load's work (7 million features for the whole
/// staged library at every frame), so it is detected apart from the scoring kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FeatureKernel {
    /// Plain Rust: [`crate::view::Camera::project`] and [`Feature::from_points`], a feature at a
    /// time.
    Portable,
    /// x86-64 with AVX2 (AMD Zen 2 and 3, Intel since Haswell): a view's ten x and ten y
    /// projected in two registers each (the portable code's multiplications and additions, in
    /// its order), and each joint compared with all ten at once, eight lanes a compare: the
    /// rows of [`Feature::from_points`], made the same way.
    Avx2,
    /// x86-64 with AVX-512 F: the ten x and ten y of a view in two registers, projected with
    /// the portable code's multiplications and additions in its order (so the same bits), the
    /// two sides of all 90 comparisons gathered by six pairs of two-register permutes
    /// (`vpermt2ps`) and compared into mask registers, sixteen bits a compare.
    Avx512,
}

/// Lanes of the six 16-lane registers that hold one side of the 90 comparisons of a feature:
/// lane `l` of register `c` is bit `16 c + l`, pair `p = bit / 2` on axis `bit % 2`, and holds
/// that pair's first joint (`FIRST`) or second joint (`SECOND`), as an index into the 32 lanes
/// of the x register (0..16) followed by the y register (16..32). Lanes past bit 89 read lane 0
/// and are masked off.
const fn comparison_lanes(second: bool) -> [[i32; 16]; 6] {
    let mut lanes = [[0i32; 16]; 6];
    let mut bit = 0;
    while bit < crate::feature::BIT_COUNT {
        let (i, j) = crate::feature::PAIRS[bit / 2];
        let joint = if second { j } else { i };
        lanes[bit / 16][bit % 16] = joint as i32 + 16 * (bit % 2) as i32;
        bit += 1;
    }
    lanes
}

#[cfg(target_arch = "x86_64")]
const FIRST_LANES: [[i32; 16]; 6] = comparison_lanes(false);
#[cfg(target_arch = "x86_64")]
const SECOND_LANES: [[i32; 16]; 6] = comparison_lanes(true);

/// The features of ten joints seen from each camera, in view order, a feature at a time: what
/// [`FeatureKernel::Portable`] computes, and every other kernel must agree with.
pub fn joint_features(
    joints: &[glam::Vec3; JOINT_COUNT],
    cameras: &[crate::view::Camera],
) -> impl Iterator<Item = Feature> {
    cameras.iter().map(move |camera| {
        let projected: [glam::Vec2; JOINT_COUNT] =
            std::array::from_fn(|j| camera.project(joints[j]));
        Feature::from_points(&projected)
    })
}

fn derive_portable(
    joints: &[[glam::Vec3; JOINT_COUNT]],
    cameras: &[crate::view::Camera],
    lo: &mut [u64],
    hi: &mut [u32],
) {
    let features = joints.iter().flat_map(|pose| joint_features(pose, cameras));
    for ((lo, hi), f) in lo.iter_mut().zip(hi.iter_mut()).zip(features) {
        *lo = f.lo;
        *hi = f.hi;
    }
}

/// Each pose of `joints` with its views' slots of `lo` and `hi`, for as many poses as both
/// hold.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pose_slots<'a>(
    joints: &'a [[glam::Vec3; JOINT_COUNT]],
    views: usize,
    lo: &'a mut [u64],
    hi: &'a mut [u32],
) -> impl Iterator<Item = (&'a [glam::Vec3; JOINT_COUNT], &'a mut [u64], &'a mut [u32])> {
    joints
        .iter()
        .zip(
            lo.chunks_exact_mut(views.max(1))
                .zip(hi.chunks_exact_mut(views.max(1))),
        )
        .map(|(pose, (lo, hi))| (pose, lo, hi))
}

/// A pose's joints axis by axis (`axes[axis][joint]`), padded with zeros to 16 lanes.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn axes_of(pose: &[glam::Vec3; JOINT_COUNT]) -> [[f32; 16]; 3] {
    let mut axes = [[0f32; 16]; 3];
    for (j, point) in pose.iter().enumerate() {
        axes[0][j] = point.x;
        axes[1][j] = point.y;
        axes[2][j] = point.z;
    }
    axes
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn derive_avx2(
    joints: &[[glam::Vec3; JOINT_COUNT]],
    cameras: &[crate::view::Camera],
    lo: &mut [u64],
    hi: &mut [u32],
) {
    use std::arch::x86_64::*;
    for (pose, lo, hi) in pose_slots(joints, cameras.len(), lo, hi) {
        let axes = axes_of(pose);
        // SAFETY: 8 values from each half of these local arrays of 16.
        let half = |axis: &[f32; 16], h: usize| unsafe { _mm256_loadu_ps(axis[8 * h..].as_ptr()) };
        let p: [[__m256; 2]; 3] = std::array::from_fn(|a| [half(&axes[a], 0), half(&axes[a], 1)]);
        // `Vec3::dot` is `(x * x') + (y * y') + (z * z')`, left to right, and Rust never fuses
        // a multiply into an add: the same operations in the same order give the same floats.
        let dot = |d: glam::Vec3, h: usize| {
            _mm256_add_ps(
                _mm256_add_ps(
                    _mm256_mul_ps(p[0][h], _mm256_set1_ps(d.x)),
                    _mm256_mul_ps(p[1][h], _mm256_set1_ps(d.y)),
                ),
                _mm256_mul_ps(p[2][h], _mm256_set1_ps(d.z)),
            )
        };
        for ((camera, lo), hi) in cameras.iter().zip(lo.iter_mut()).zip(hi.iter_mut()) {
            let xs = [dot(camera.screen_x, 0), dot(camera.screen_x, 1)];
            let ys = [dot(camera.screen_y, 0), dot(camera.screen_y, 1)];
            let (mut x_values, mut y_values) = ([0f32; 16], [0f32; 16]);
            // SAFETY: 8 values into each half of these local arrays of 16.
            unsafe {
                _mm256_storeu_ps(x_values.as_mut_ptr(), xs[0]);
                _mm256_storeu_ps(x_values[8..].as_mut_ptr(), xs[1]);
                _mm256_storeu_ps(y_values.as_mut_ptr(), ys[0]);
                _mm256_storeu_ps(y_values[8..].as_mut_ptr(), ys[1]);
            }
            // Bit j of a row is `value_i > value_j`, ordered and quiet as Rust's `>`: false when
            // either is NaN. Lanes past joint 9 are cut off.
            let row = |values: &[__m256; 2], value: f32| {
                let v = _mm256_set1_ps(value);
                let low = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(v, values[0])) as u32;
                let high = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(v, values[1])) as u32;
                (low | high << 8) & ((1 << JOINT_COUNT) - 1)
            };
            let (mut x_bits, mut y_bits, mut pair) = (0u64, 0u64, 0u32);
            for i in 0..JOINT_COUNT - 1 {
                // Bits j > i of row i are the pairs (i, j), in order.
                x_bits |= u64::from(row(&xs, x_values[i]) >> (i + 1)) << pair;
                y_bits |= u64::from(row(&ys, y_values[i]) >> (i + 1)) << pair;
                pair += (JOINT_COUNT - 1 - i) as u32;
            }
            let feature = Feature::from_order_bits(x_bits, y_bits);
            *lo = feature.lo;
            *hi = feature.hi;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn derive_avx512(
    joints: &[[glam::Vec3; JOINT_COUNT]],
    cameras: &[crate::view::Camera],
    lo: &mut [u64],
    hi: &mut [u32],
) {
    use std::arch::x86_64::*;
    // SAFETY: each load reads 16 values from an array of exactly 16 (a row of a constant table).
    let lanes = |table: &[i32; 16]| unsafe { _mm512_loadu_si512(table.as_ptr().cast()) };
    let first: [__m512i; 6] = std::array::from_fn(|c| lanes(&FIRST_LANES[c]));
    let second: [__m512i; 6] = std::array::from_fn(|c| lanes(&SECOND_LANES[c]));
    for (pose, lo, hi) in pose_slots(joints, cameras.len(), lo, hi) {
        let axes = axes_of(pose);
        // SAFETY: 16 values from each of these local arrays of 16.
        let [px, py, pz] = axes.map(|axis| unsafe { _mm512_loadu_ps(axis.as_ptr()) });
        // `Vec3::dot` is `(x * x') + (y * y') + (z * z')`, left to right, and Rust never fuses
        // a multiply into an add: the same operations in the same order give the same floats.
        let dot = |d: glam::Vec3| {
            _mm512_add_ps(
                _mm512_add_ps(
                    _mm512_mul_ps(px, _mm512_set1_ps(d.x)),
                    _mm512_mul_ps(py, _mm512_set1_ps(d.y)),
                ),
                _mm512_mul_ps(pz, _mm512_set1_ps(d.z)),
            )
        };
        for ((camera, lo), hi) in cameras.iter().zip(lo.iter_mut()).zip(hi.iter_mut()) {
            let (xs, ys) = (dot(camera.screen_x), dot(camera.screen_y));
            // Bit b is `side_b(first) > side_b(second)`, ordered and quiet as Rust's `>`: false
            // when either is NaN.
            let bits: [u64; 6] = std::array::from_fn(|c| {
                let a = _mm512_permutex2var_ps(xs, first[c], ys);
                let b = _mm512_permutex2var_ps(xs, second[c], ys);
                u64::from(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b))
            });
            *lo = bits[0] | bits[1] << 16 | bits[2] << 32 | bits[3] << 48;
            *hi = (bits[4] | bits[5] << 16) as u32 & crate::feature::HI_MASK;
        }
    }
}

/// [`crate::columns::whiten_run`] built for AVX2: its lane loops (`f64`, IEEE operations in
/// the same order lane by lane, none fused) four lanes wide instead of two, the same values.
/// Safe to call anywhere: it checks the CPU (once detected) and otherwise runs the portable
/// build.
fn whiten_run_avx2(poses: &[[glam::Vec3; JOINT_COUNT]], set: &[usize], out: &mut [i16]) {
    #[cfg(target_arch = "x86_64")]
    if FeatureKernel::Avx2.is_available() {
        #[target_feature(enable = "avx2")]
        fn built(poses: &[[glam::Vec3; JOINT_COUNT]], set: &[usize], out: &mut [i16]) {
            crate::columns::whiten_run(poses, set, out);
        }
        // SAFETY: AVX2 was detected (`FeatureKernel::Avx2` is available only then).
        unsafe { built(poses, set, out) };
        return;
    }
    crate::columns::whiten_run(poses, set, out);
}

impl FeatureKernel {
    /// The whitening of the joint columns at load for this kernel's CPUs
    /// ([`crate::columns::whiten_run`], built for AVX2 where it runs): the other half of a
    /// load's work, with the same values on every kernel. AVX-512 CPUs take the AVX2 build
    /// too: a build for AVX-512 F measured no faster than the portable one (`whiten` group,
    /// one run: portable 23.7 ms, AVX2 17.3 ms, AVX-512 F 24.6 ms for 49,401 poses).
    pub(crate) fn whiten_run(self) -> crate::columns::WhitenRun {
        match self {
            FeatureKernel::Portable => crate::columns::whiten_run,
            FeatureKernel::Avx2 | FeatureKernel::Avx512 => whiten_run_avx2,
        }
    }

    /// Every pose's joint columns, whitened with this kernel's build of the whitening (the
    /// portable code, or built for AVX2 on CPUs that have it): what a load makes, for the
    /// `whiten` benchmark group.
    pub fn joint_columns(
        self,
        joints: &[[glam::Vec3; JOINT_COUNT]],
    ) -> crate::columns::JointColumns {
        crate::columns::JointColumns::of(joints, self.whiten_run())
    }

    /// The widest feature kernel this CPU can run (detected once); the `derive` benchmark
    /// group measures each against the portable one.
    pub fn detect() -> FeatureKernel {
        FeatureKernel::detected()
            .last()
            .copied()
            .unwrap_or(FeatureKernel::Portable)
    }

    /// Every feature kernel this CPU can run, portable first.
    pub fn available() -> Vec<FeatureKernel> {
        FeatureKernel::detected().to_vec()
    }

    /// Whether this CPU can run this kernel.
    pub fn is_available(self) -> bool {
        FeatureKernel::detected().contains(&self)
    }

    fn detected() -> &'static [FeatureKernel] {
        static DETECTED: OnceLock<Vec<FeatureKernel>> = OnceLock::new();
        DETECTED.get_or_init(|| {
            let mut kernels = vec![FeatureKernel::Portable];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                kernels.push(FeatureKernel::Avx2);
                if std::arch::is_x86_feature_detected!("avx512f") {
                    kernels.push(FeatureKernel::Avx512);
                }
            }
            kernels
        })
    }

    /// A short name for benchmarks.
    pub fn name(self) -> &'static str {
        match self {
            FeatureKernel::Portable => "portable",
            FeatureKernel::Avx2 => "avx2",
            FeatureKernel::Avx512 => "avx512f",
        }
    }

    /// The features of every pose of `joints` seen from each of `cameras`, pose by pose in
    /// view order, into `lo` and `hi` (the [`Feature`] halves); both must hold
    /// `joints.len() * cameras.len()` values, or the poses past them are left out. Every
    /// kernel gives the bits of [`Feature::from_points`] on [`crate::view::Camera::project`]; a
    /// kernel this CPU cannot run falls back to the portable one.
    pub fn derive(
        self,
        joints: &[[glam::Vec3; JOINT_COUNT]],
        cameras: &[crate::view::Camera],
        lo: &mut [u64],
        hi: &mut [u32],
    ) {
        let kernel = if self.is_available() {
            self
        } else {
            FeatureKernel::Portable
        };
        match kernel {
            FeatureKernel::Portable => derive_portable(joints, cameras, lo, hi),
            #[cfg(target_arch = "x86_64")]
            FeatureKernel::Avx2 => {
                // SAFETY: `kernel` is available, so `is_x86_feature_detected!` confirmed AVX2
                // (`FeatureKernel::available` lists Avx2 only then).
                unsafe { derive_avx2(joints, cameras, lo, hi) }
            }
            #[cfg(target_arch = "x86_64")]
            FeatureKernel::Avx512 => {
                // SAFETY: `kernel` is available, so `is_x86_feature_detected!` confirmed
                // AVX-512 F (`FeatureKernel::available` lists Avx512 only then).
                unsafe { derive_avx512(joints, cameras, lo, hi) }
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => derive_portable(joints, cameras, lo, hi),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_available_kernel_agrees_with_feature_agreement() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let features: Vec<Feature> = (0..1000)
            .map(|_| Feature {
                lo: next(),
                hi: next() as u32 & crate::feature::HI_MASK,
            })
            .collect();
        let lo: Vec<u64> = features.iter().map(|f| f.lo).collect();
        let hi: Vec<u32> = features.iter().map(|f| f.hi).collect();
        for _ in 0..20 {
            let code = Feature {
                lo: next(),
                hi: next() as u32 & crate::feature::HI_MASK,
            };
            // Every fifth query leaves out the high word (the kernels' short path).
            let mask = Feature {
                lo: next(),
                hi: if next() % 5 == 0 { 0 } else { next() as u32 },
            };
            let q = KernelQuery::new(code, mask);
            for kernel in Kernel::available() {
                let mut out = vec![0u8; features.len()];
                kernel.score(&lo, &hi, q, &mut out);
                for (f, &s) in features.iter().zip(&out) {
                    assert_eq!(u32::from(s), code.agreement(*f, mask), "{kernel:?}");
                }
                // Every length up to a few vector steps, so that each tail is scored; the
                // bytes past the shortest input stay untouched.
                for n in 0..140 {
                    let mut out = vec![0xAAu8; n + 3];
                    kernel.score(&lo[..n], &hi[..n + 1], q, &mut out);
                    for (i, &s) in out.iter().enumerate() {
                        if i < n {
                            assert_eq!(u32::from(s), code.agreement(features[i], mask));
                        } else {
                            assert_eq!(s, 0xAA, "{kernel:?} wrote past {n}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn every_feature_kernel_gives_the_bits_of_from_points() {
        use crate::view::View;
        use glam::Vec3;
        let mut rng = crate::synthetic::SplitMix64::new(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.next_u64();
        let cameras: Vec<crate::view::Camera> = (0..24)
            .map(|v| View::new(v as f32 * 15.0, -30.0 + (v % 5) as f32 * 15.0).camera())
            .chain([View::new(0.0, 0.0).camera(), View::new(90.0, 0.0).camera()])
            .collect();
        // Whole millimetres as the file stores them, many on the same few values, so that
        // exact ties (equal projections, zero differences) are common; then a few NaN and
        // infinite joints, whose comparisons are false.
        let mut joints: Vec<[Vec3; JOINT_COUNT]> = (0..400)
            .map(|p| {
                let spread = if p % 2 == 0 { 4 } else { 2000 };
                std::array::from_fn(|_| {
                    let mut mm = || ((next() % spread) as f32 - (spread / 2) as f32) / 1000.0;
                    Vec3::new(mm(), mm(), mm())
                })
            })
            .collect();
        joints[3][2].x = f32::NAN;
        joints[5][7] = Vec3::splat(f32::INFINITY);
        joints[9][0].y = f32::NEG_INFINITY;
        for kernel in FeatureKernel::available() {
            // Poses a few at a time, so that a short tail and an empty call are covered too.
            for poses in [0, 1, 3, joints.len()] {
                let n = poses * cameras.len();
                let mut lo = vec![u64::MAX; n + 1];
                let mut hi = vec![u32::MAX; n + 1];
                kernel.derive(&joints[..poses], &cameras, &mut lo[..n], &mut hi[..n]);
                for (p, pose) in joints[..poses].iter().enumerate() {
                    for (v, camera) in cameras.iter().enumerate() {
                        let projected = std::array::from_fn(|j| camera.project(pose[j]));
                        let expected = Feature::from_points(&projected);
                        let got = Feature {
                            lo: lo[p * cameras.len() + v],
                            hi: hi[p * cameras.len() + v],
                        };
                        assert_eq!(got, expected, "{kernel:?}, pose {p}, view {v}");
                    }
                }
                assert_eq!(
                    (lo[n], hi[n]),
                    (u64::MAX, u32::MAX),
                    "{kernel:?} wrote past"
                );
            }
        }
    }

    #[test]
    fn the_measured_choice_is_an_available_kernel() {
        let (fastest, times) = Kernel::measure();
        assert!(fastest.is_available());
        assert_eq!(
            times.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
            Kernel::available()
        );
        assert!(times.iter().all(|&(_, ns)| ns > 0 && ns < u64::MAX));
        assert!(Kernel::detect().is_available());
        assert!(AffineKernel::detect().is_available());
        assert!(FeatureKernel::detect().is_available());
    }
}
