//! Scoring kernels: the inner loop of the search, chosen at run time by CPU feature.
//!
//! The default x86-64 target has no POPCNT instruction, so a plain `count_ones()` compiles to a
//! bit-twiddling sequence that is several times slower than the instruction. A binary that artists
//! download cannot assume the build machine's CPU, so the same portable loop is compiled several
//! times with `#[target_feature]` and the best one this CPU supports is picked once, at run time.
//! The portable variant serves every other CPU (on aarch64 `count_ones` is already a vector
//! instruction).
//!
//! Each variant is the same loop, which the compiler vectorises for the features it may use:
//! with AVX-512 VPOPCNTDQ it scores 32 features per iteration with vector popcounts. A query
//! whose mask has no bit in the high word (every sketch of at most the first six joints in the
//! app's input order: neck, pelvis and both arms) skips the high words entirely, a third less
//! memory to read.
//!
//! This is the crate's only `unsafe`: calling a `#[target_feature]` function is sound only when
//! the CPU has those features, which [`Kernel::detect`] checks with `is_x86_feature_detected!`
//! before any such kernel can be chosen. `cargo bench -p kamae-core` (group `kernels`) measures
//! what each variant pays back.
#![allow(unsafe_code)]

use crate::feature::Feature;
use std::sync::OnceLock;

/// A variant of the scoring loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain Rust for any CPU.
    Portable,
    /// x86-64 with the POPCNT instruction.
    Popcnt,
    /// x86-64 with AVX2 (vectorised popcount through byte shuffles).
    Avx2,
    /// x86-64 with AVX-512 VPOPCNTDQ (vector popcount instructions).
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

impl Kernel {
    /// The best kernel this CPU supports (detected once, then cached).
    pub fn detect() -> Kernel {
        static BEST: OnceLock<Kernel> = OnceLock::new();
        *BEST.get_or_init(|| {
            Kernel::detected()
                .last()
                .copied()
                .unwrap_or(Kernel::Portable)
        })
    }

    /// Every kernel this CPU can run, slowest first.
    pub fn available() -> Vec<Kernel> {
        Kernel::detected().to_vec()
    }

    /// Whether this CPU can run this kernel.
    pub fn is_available(self) -> bool {
        Kernel::detected().contains(&self)
    }

    /// The kernels this CPU can run, slowest first, detected once.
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
                        if std::arch::is_x86_feature_detected!("avx512f")
                            && std::arch::is_x86_feature_detected!("avx512bw")
                            && std::arch::is_x86_feature_detected!("avx512vl")
                            && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
                        {
                            kernels.push(Kernel::Avx512);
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
            // SAFETY: a non-portable kernel is only ever chosen from `Kernel::available()`,
            // which lists it only after `is_x86_feature_detected!` confirmed every feature its
            // function enables; `score` re-checks caller-supplied values the same way.
            Kernel::Popcnt => unsafe { score_popcnt(lo, hi, query, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above, AVX2 and POPCNT were detected.
            Kernel::Avx2 => unsafe { score_avx2(lo, hi, query, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above, AVX-512 F/BW/VL/VPOPCNTDQ and POPCNT were detected.
            Kernel::Avx512 => unsafe { score_avx512(lo, hi, query, out) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => score_portable(lo, hi, query, out),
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
            let mask = Feature {
                lo: next(),
                hi: next() as u32,
            };
            let q = KernelQuery::new(code, mask);
            for kernel in Kernel::available() {
                let mut out = vec![0u8; features.len()];
                kernel.score(&lo, &hi, q, &mut out);
                for (f, &s) in features.iter().zip(&out) {
                    assert_eq!(u32::from(s), code.agreement(*f, mask), "{kernel:?}");
                }
            }
        }
    }
}
