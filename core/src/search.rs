//! The bitset search: score every feature that can matter, keep each pose once at its best view,
//! return the top k poses and, when asked, the histogram of all scores.
//!
//! # How it is fast
//! * Features are two parallel arrays (the low 64 bits and the high 26 bits), stored pose by
//!   pose, so a scan reads 12 bytes per feature (8 when the query leaves out the legs: see
//!   [`kernels`](crate::kernels)) and a pose's views are contiguous.
//! * The scan scores a block of whole poses (about 4096 features, which stays in L1) into a
//!   byte buffer with the best [`Kernel`] for this CPU, counts the histogram from
//!   the buffer, then picks the poses that can still enter the top k.
//! * Scores are small integers (0 to 90), so the top k is a running bar over counts of admitted
//!   scores instead of a heap. Once k poses are in, the buffer is searched eight scores at a time
//!   (one add and one mask per word) for a score that reaches the bar; almost every pose costs
//!   nothing more, and only the few that reach it are looked at one by one.
//! * Large indexes are split in two halves scanned on two threads and merged; small ones stay on
//!   one thread, where a hand-off would cost more than it saves ([`PARALLEL_MIN_FEATURES`]).
//! * Without a histogram, a scan skips whole groups of neighbouring poses: the index keeps the
//!   OR and the AND of each group's (and each span of groups') codes per view, whose bound on
//!   any member's score is scored by the same kernel first ([`FeatureIndex`],
//!   [`BOUND_GROUP_POSES`], [`BOUND_SPAN_GROUPS`]). Nothing skipped could have entered the top
//!   k, so the results stay exact; on a library of every frame some 1 to 4 % of the features
//!   are scored.
//!
//! Ties are broken deterministically: equal scores rank by lower feature index, and a pose's best
//! view is its first view with the best score. The results equal [`reference_search`]'s exactly
//! (a property test checks it for every kernel and thread count).
//!
//! Measured numbers are in `BENCHMARKS.md` (`cargo bench -p kamae-core`).

use crate::feature::{BIT_COUNT, Feature};
use crate::kernels::{Kernel, KernelQuery};
use crate::query::Query;
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;

/// Number of features scored per kernel call.
const BLOCK_FEATURES: usize = 4096;

/// Below this many features the search stays on one thread (measured: `cargo bench -p
/// kamae-core`, group `threads`).
pub const PARALLEL_MIN_FEATURES: usize = 200_000;

/// How many threads one search may use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Threads {
    /// One thread for small indexes, two for large ones.
    #[default]
    Auto,
    /// Exactly this many (at least 1).
    Fixed(usize),
}

/// Settings of one search.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SearchOptions {
    /// How many distinct poses to return.
    pub k: usize,
    /// Threads to use.
    pub threads: Threads,
    /// Whether to count the histogram of every feature's score (which scores every feature,
    /// so the group bounds skip nothing).
    pub histogram: bool,
    /// Scores every feature even where a group bound ([`FeatureIndex`]) shows that none of a
    /// group's poses can enter the top k. The results are the same either way; this is for
    /// tests and benchmarks that compare the two.
    #[serde(default)]
    pub exhaustive: bool,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            k: 100,
            threads: Threads::Auto,
            histogram: true,
            exhaustive: false,
        }
    }
}

/// One result: a pose at its best-scoring view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Hit {
    /// Pose index.
    pub pose: u32,
    /// Index of the pose's best feature.
    pub feature: u32,
    /// Index of that feature's view in the view set.
    pub view: u16,
    /// Agreeing bits inside the query's mask.
    pub score: u32,
}

/// Features per part of [`FeatureIndex::histogram_unless`]: some 0.3 ms of counting on two
/// cores, so that a count no longer wanted stops that soon. (Each part starts and ends a
/// counter on each core; parts of 2^17 features cost a tenth more in all than one scan.)
pub const HISTOGRAM_PART_FEATURES: usize = 1 << 19;

/// Number of histogram bins: one per score 0..=90.
pub const HISTOGRAM_BINS: usize = BIT_COUNT + 1;

/// What a search returns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SearchResult {
    /// The best poses, best first, each once.
    pub hits: Vec<Hit>,
    /// `histogram[s]` is the number of features that scored `s` (all zero unless asked for).
    pub histogram: [u32; HISTOGRAM_BINS],
    /// The best possible score of the query.
    pub max_score: u32,
    /// Features scored one by one: all of them, less the groups that their bounds skipped.
    pub features_scanned: usize,
}

impl SearchResult {
    fn empty(max_score: u32) -> SearchResult {
        SearchResult {
            hits: Vec::new(),
            histogram: [0; HISTOGRAM_BINS],
            max_score,
            features_scanned: 0,
        }
    }
}

/// Errors in the shape of a feature index.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum IndexError {
    /// The per-feature arrays differ in length.
    #[error("feature arrays differ in length: {lo} low words, {hi} high words, {views} views")]
    LengthMismatch {
        /// Low words.
        lo: usize,
        /// High words.
        hi: usize,
        /// View indices.
        views: usize,
    },
    /// Pose offsets are not a non-decreasing sequence from 0 to the number of features.
    #[error("pose offsets must rise from 0 to {features}; offset {at} is out of order")]
    BadPoseOffsets {
        /// Number of features.
        features: usize,
        /// Index of the first bad offset.
        at: usize,
    },
    /// More features or poses than 32-bit ids allow.
    #[error("too many features or poses for 32-bit ids")]
    TooLarge,
}

/// Features stored pose by pose, ready to scan.
///
/// When every pose has the same number of features (one per view), the index also keeps, for
/// each group of [`BOUND_GROUP_POSES`] consecutive poses and each view, the OR and the AND of
/// the group's codes at that view (`GroupBounds`, built on first use or by
/// [`FeatureIndex::prepare_bounds`]). No code of the group can agree with a query on more bits
/// than `popcount(mask & code & OR) + popcount(mask & !code & !AND)`, so a scan skips every
/// group whose best view's bound is below the top k's bar: neighbouring frames of a trial have
/// nearly the same codes, and on a library of every frame most groups are skipped. The bound is
/// exact integer arithmetic, so the results are the exhaustive scan's, bit for bit.
#[derive(Clone, Debug, Default)]
pub struct FeatureIndex {
    lo: Vec<u64>,
    hi: Vec<u32>,
    view: Vec<u16>,
    /// `pose_start[p]..pose_start[p + 1]` are pose `p`'s features; one more entry than poses.
    pose_start: Vec<u32>,
    max_pose_features: usize,
    /// The number of features of every pose when all poses but the last have the same number
    /// and the last has no more (the usual case: one per view), else 0. Then a pose's index is
    /// a division away from any of its features' index.
    uniform_pose_features: usize,
    /// The number of features of the last pose.
    last_pose_features: usize,
    /// The group bounds, once built (never for an index whose poses differ in size).
    bounds: std::sync::OnceLock<Option<GroupBounds>>,
}

/// The group bounds are derived from the features, so two indexes are equal when their
/// features are, whether or not either has built its bounds yet.
impl PartialEq for FeatureIndex {
    fn eq(&self, other: &Self) -> bool {
        self.lo == other.lo
            && self.hi == other.hi
            && self.view == other.view
            && self.pose_start == other.pose_start
    }
}

impl Eq for FeatureIndex {}

/// Consecutive poses that share one bound per view (see [`FeatureIndex`]). Sixteen neighbouring
/// frames of a capture at 120 Hz span 0.13 s, within which most of a pose's bits stay put; the
/// groups' bounds take 2 / 16 of the index's memory (and the spans' a sixteenth of that).
pub const BOUND_GROUP_POSES: usize = 16;

/// Groups per span: the bounds' second level, the OR and the AND of sixteen groups' (256
/// poses', some 2 s of a capture at 120 Hz). A scan bounds a span first and the span's groups
/// only if the span's bound reaches the bar: on a library of every frame most spans fail, and
/// the spans' bounds are a sixteenth of the groups' to read.
pub const BOUND_SPAN_GROUPS: usize = 16;

/// Spans whose bounds are scored per kernel call (each a pair of `views` codes).
const BOUND_CHUNK_SPANS: usize = 64;

/// The OR and the AND of a set of features per view, for each of a run of units (groups, or
/// spans): `[unit * views + v]` in each array. A view that no feature of a (last, short) unit
/// has holds OR 0 and AND all ones, which bound every query at 0.
#[derive(Clone, Debug, Default)]
struct BoundLevel {
    or_lo: Vec<u64>,
    or_hi: Vec<u32>,
    and_lo: Vec<u64>,
    and_hi: Vec<u32>,
}

impl BoundLevel {
    /// `units * views` identities (OR 0, AND all ones).
    fn new(slots: usize) -> BoundLevel {
        BoundLevel {
            or_lo: vec![0; slots],
            or_hi: vec![0; slots],
            and_lo: vec![!0; slots],
            and_hi: vec![!0; slots],
        }
    }

    /// Folds `(or, and)` of one feature or one unit into slot `slot`.
    fn fold(&mut self, slot: usize, or: (u64, u32), and: (u64, u32)) {
        self.or_lo[slot] |= or.0;
        self.or_hi[slot] |= or.1;
        self.and_lo[slot] &= and.0;
        self.and_hi[slot] &= and.1;
    }

    fn heap_bytes(&self) -> usize {
        (self.or_lo.len() + self.and_lo.len()) * 8 + (self.or_hi.len() + self.and_hi.len()) * 4
    }
}

/// For each group of [`BOUND_GROUP_POSES`] poses, and each span of [`BOUND_SPAN_GROUPS`]
/// groups, the OR and the AND of its features at each view.
#[derive(Clone, Debug)]
struct GroupBounds {
    views: usize,
    groups: BoundLevel,
    spans: BoundLevel,
}

impl GroupBounds {
    /// The bounds of an index whose poses all have `views` features (the last one may have
    /// fewer).
    fn of(index: &FeatureIndex, views: usize) -> GroupBounds {
        let poses = index.pose_count();
        let group_count = poses.div_ceil(BOUND_GROUP_POSES);
        let span_count = group_count.div_ceil(BOUND_SPAN_GROUPS);
        let mut groups = BoundLevel::new(group_count * views);
        for p in 0..poses {
            let slot = p / BOUND_GROUP_POSES * views;
            for (v, f) in index.pose_features(p).enumerate() {
                let feature = (index.lo[f], index.hi[f]);
                groups.fold(slot + v, feature, feature);
            }
        }
        let mut spans = BoundLevel::new(span_count * views);
        for g in 0..group_count {
            let slot = g / BOUND_SPAN_GROUPS * views;
            for v in 0..views {
                let at = g * views + v;
                spans.fold(
                    slot + v,
                    (groups.or_lo[at], groups.or_hi[at]),
                    (groups.and_lo[at], groups.and_hi[at]),
                );
            }
        }
        GroupBounds {
            views,
            groups,
            spans,
        }
    }

    fn heap_bytes(&self) -> usize {
        self.groups.heap_bytes() + self.spans.heap_bytes()
    }
}

impl FeatureIndex {
    /// An index from features grouped by pose: `poses[p]` lists pose `p`'s `(view, feature)`s.
    pub fn from_poses<'a, I>(poses: I) -> Result<FeatureIndex, IndexError>
    where
        I: IntoIterator<Item = &'a [(u16, Feature)]>,
    {
        let mut index = FeatureIndex {
            pose_start: vec![0],
            ..FeatureIndex::default()
        };
        for pose in poses {
            index.push_pose(pose.iter().copied())?;
        }
        Ok(index)
    }

    /// Appends one pose's `(view, feature)`s; returns the new pose's index.
    pub fn push_pose(
        &mut self,
        features: impl IntoIterator<Item = (u16, Feature)>,
    ) -> Result<u32, IndexError> {
        if self.pose_start.is_empty() {
            self.pose_start.push(0);
        }
        // New features: the bounds are built again when next needed.
        self.bounds = std::sync::OnceLock::new();
        let before = self.lo.len();
        for (view, f) in features {
            self.lo.push(f.lo);
            self.hi.push(f.hi & crate::feature::HI_MASK);
            self.view.push(view);
        }
        let end = u32::try_from(self.lo.len()).map_err(|_| IndexError::TooLarge)?;
        let pose = u32::try_from(self.pose_start.len() - 1).map_err(|_| IndexError::TooLarge)?;
        self.pose_start.push(end);
        let n = self.lo.len() - before;
        self.max_pose_features = self.max_pose_features.max(n);
        if pose == 0 {
            self.uniform_pose_features = n;
        } else if self.last_pose_features != self.uniform_pose_features
            || n > self.uniform_pose_features
        {
            // The previous last pose is now an inner one, so it must be full; the new last
            // pose must not be larger.
            self.uniform_pose_features = 0;
        }
        self.last_pose_features = n;
        Ok(pose)
    }

    /// An index from raw arrays, checked.
    pub fn from_parts(
        lo: Vec<u64>,
        hi: Vec<u32>,
        view: Vec<u16>,
        pose_start: Vec<u32>,
    ) -> Result<FeatureIndex, IndexError> {
        if lo.len() != hi.len() || lo.len() != view.len() {
            return Err(IndexError::LengthMismatch {
                lo: lo.len(),
                hi: hi.len(),
                views: view.len(),
            });
        }
        let features = lo.len();
        u32::try_from(features).map_err(|_| IndexError::TooLarge)?;
        if pose_start.first() != Some(&0) {
            return Err(IndexError::BadPoseOffsets { features, at: 0 });
        }
        let mut max_pose_features = 0;
        let mut uniform_pose_features = pose_start.get(1).map_or(0, |&e| e as usize);
        let mut last_pose_features = 0;
        for (at, w) in pose_start.windows(2).enumerate() {
            if w[1] < w[0] {
                return Err(IndexError::BadPoseOffsets {
                    features,
                    at: at + 1,
                });
            }
            let n = (w[1] - w[0]) as usize;
            max_pose_features = max_pose_features.max(n);
            if last_pose_features != uniform_pose_features && at > 0 || n > uniform_pose_features {
                uniform_pose_features = 0;
            }
            last_pose_features = n;
        }
        if pose_start.last().map(|&e| e as usize) != Some(features) {
            return Err(IndexError::BadPoseOffsets {
                features,
                at: pose_start.len() - 1,
            });
        }
        let hi = hi
            .into_iter()
            .map(|h| h & crate::feature::HI_MASK)
            .collect();
        Ok(FeatureIndex {
            lo,
            hi,
            view,
            pose_start,
            max_pose_features,
            uniform_pose_features,
            last_pose_features,
            bounds: std::sync::OnceLock::new(),
        })
    }

    /// Builds the group bounds now (a pass over the features) rather than in the first search
    /// that would use them: a database does so at load, off the search's clock.
    pub fn prepare_bounds(&self) {
        self.group_bounds();
    }

    /// The group bounds, built on first use; `None` when the poses differ in their number of
    /// features (then every search scores every feature).
    fn group_bounds(&self) -> Option<&GroupBounds> {
        self.bounds
            .get_or_init(|| match self.uniform_pose_features {
                0 => None,
                n => Some(GroupBounds::of(self, n)),
            })
            .as_ref()
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.lo.len()
    }

    /// True when there are no features.
    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }

    /// Number of poses.
    pub fn pose_count(&self) -> usize {
        self.pose_start.len().saturating_sub(1)
    }

    /// Feature `i`.
    pub fn feature(&self, i: usize) -> Option<Feature> {
        Some(Feature {
            lo: *self.lo.get(i)?,
            hi: *self.hi.get(i)?,
        })
    }

    /// The view index of feature `i`.
    pub fn view_of(&self, i: usize) -> Option<u16> {
        self.view.get(i).copied()
    }

    /// The range of feature indices of pose `p`.
    pub fn pose_features(&self, p: usize) -> std::ops::Range<usize> {
        match (self.pose_start.get(p), self.pose_start.get(p + 1)) {
            (Some(&a), Some(&b)) => a as usize..b as usize,
            _ => 0..0,
        }
    }

    /// Bytes used by the scanned arrays and their bookkeeping.
    pub fn heap_bytes(&self) -> usize {
        self.lo.len() * 8
            + self.hi.len() * 4
            + self.view.len() * 2
            + self.pose_start.len() * 4
            + self
                .bounds
                .get()
                .and_then(Option::as_ref)
                .map_or(0, GroupBounds::heap_bytes)
    }

    /// Searches with the best kernel for this CPU.
    pub fn search(&self, query: &Query, options: &SearchOptions) -> SearchResult {
        self.search_with_kernel(query, options, Kernel::detect())
    }

    /// Searches with a given kernel (for benchmarks; an unsupported kernel falls back to the
    /// portable one).
    pub fn search_with_kernel(
        &self,
        query: &Query,
        options: &SearchOptions,
        kernel: Kernel,
    ) -> SearchResult {
        let max_score = query.max_score();
        if query.is_empty() || self.is_empty() {
            return SearchResult::empty(max_score);
        }
        let kernel = if kernel.is_available() {
            kernel
        } else {
            Kernel::Portable
        };
        // The bounds serve a scan that picks a top k and scores nothing else.
        let bounds = if options.histogram || options.exhaustive || options.k == 0 {
            None
        } else {
            self.group_bounds().map(|bounds| Bounds::new(bounds, query))
        };
        let scan = Scan {
            index: self,
            query: KernelQuery::new(query.code, query.mask),
            kernel,
            k: options.k,
            histogram: options.histogram,
            bounds,
            max_score,
            pose_reciprocal: self.pose_reciprocal(),
        };
        let threads = match options.threads {
            Threads::Auto if self.len() >= PARALLEL_MIN_FEATURES => {
                rayon::current_num_threads().clamp(1, 2)
            }
            Threads::Auto => 1,
            Threads::Fixed(n) => n.max(1),
        };
        let (candidates, histogram, scored) = if threads == 1 {
            let part = scan.run(0..self.pose_count());
            (part.top.candidates, part.histogram, part.scored)
        } else {
            let ranges = self.split_poses(threads);
            let mut parts: Vec<Option<Partial>> = ranges.iter().map(|_| None).collect();
            // The calling thread scans the first part while the pool scans the others: one
            // hand-off per extra part, and no thread sits idle waiting.
            rayon::in_place_scope(|s| {
                let mut slots = parts.iter_mut().zip(ranges);
                let first = slots.next();
                for (slot, range) in slots {
                    let scan = &scan;
                    s.spawn(move |_| *slot = Some(scan.run(range)));
                }
                if let Some((slot, range)) = first {
                    *slot = Some(scan.run(range));
                }
            });
            // Parts cover increasing feature ranges, and each keeps its candidates in feature
            // order, so the concatenation is in feature order too.
            let mut candidates = Vec::new();
            let mut histogram = [0u32; HISTOGRAM_BINS];
            let mut scored = 0;
            for part in parts.into_iter().flatten() {
                for (m, h) in histogram.iter_mut().zip(part.histogram.iter()) {
                    *m += h;
                }
                candidates.extend(part.top.candidates);
                scored += part.scored;
            }
            (candidates, histogram, scored)
        };
        let mut hits = best_first(candidates, options.k);
        for hit in &mut hits {
            hit.view = self.view[hit.feature as usize];
        }
        SearchResult {
            hits,
            histogram,
            max_score,
            features_scanned: scored,
        }
    }

    /// The score histogram of every feature for `query` ([`SearchResult::histogram`] with no
    /// top k), counted in parts of about [`HISTOGRAM_PART_FEATURES`] features, each on both
    /// cores, and `None` as soon as `stop` says so between two parts: a caller that no longer
    /// needs it (a newer sketch waits) is not held up by the whole count. The parts' sums are
    /// the histogram of one scan.
    pub fn histogram_unless(
        &self,
        query: &Query,
        stop: &dyn Fn() -> bool,
    ) -> Option<[u32; HISTOGRAM_BINS]> {
        self.histogram_in_parts(query, HISTOGRAM_PART_FEATURES, stop)
    }

    /// [`FeatureIndex::histogram_unless`] with parts of about `part_features` features.
    fn histogram_in_parts(
        &self,
        query: &Query,
        part_features: usize,
        stop: &dyn Fn() -> bool,
    ) -> Option<[u32; HISTOGRAM_BINS]> {
        let mut histogram = [0u32; HISTOGRAM_BINS];
        if query.is_empty() || self.is_empty() {
            return Some(histogram);
        }
        let scan = Scan {
            index: self,
            query: KernelQuery::new(query.code, query.mask),
            kernel: Kernel::detect(),
            k: 0,
            histogram: true,
            bounds: None,
            max_score: query.max_score(),
            pose_reciprocal: self.pose_reciprocal(),
        };
        let parts = self.len().div_ceil(part_features.max(1)).max(1);
        for part in self.split_poses(parts) {
            if stop() {
                return None;
            }
            // Each part's two halves on the two cores, on an index large enough for that.
            let counts = if self.len() >= PARALLEL_MIN_FEATURES {
                let halves = self.split_range(part, 2);
                let (a, b) = rayon::join(
                    || scan.run(halves[0].clone()),
                    || scan.run(halves[1].clone()),
                );
                [Some(a), Some(b)]
            } else {
                [Some(scan.run(part)), None]
            };
            for part in counts.into_iter().flatten() {
                for (m, h) in histogram.iter_mut().zip(part.histogram.iter()) {
                    *m += h;
                }
            }
        }
        Some(histogram)
    }

    /// [`Scan::pose_reciprocal`] for this index: `ceil(2^32 / n)` when every pose has the same
    /// `n` features, at most a block's.
    fn pose_reciprocal(&self) -> Option<u64> {
        match self.uniform_pose_features {
            n @ 1..=BLOCK_FEATURES => Some((1u64 << 32).div_ceil(n as u64)),
            _ => None,
        }
    }

    /// Splits poses `range` into `parts` ranges of about equal feature counts.
    fn split_range(
        &self,
        range: std::ops::Range<usize>,
        parts: usize,
    ) -> Vec<std::ops::Range<usize>> {
        let (first, last) = (
            self.pose_start[range.start] as usize,
            self.pose_start[range.end] as usize,
        );
        let mut ranges = Vec::with_capacity(parts);
        let mut start = range.start;
        for k in 1..=parts {
            let end = if k == parts {
                range.end
            } else {
                let target = (first + (last - first) * k / parts) as u32;
                self.pose_start[..=range.end]
                    .partition_point(|&s| s < target)
                    .clamp(start, range.end)
            };
            ranges.push(start..end);
            start = end;
        }
        ranges
    }

    /// Splits the poses into `parts` ranges of about equal feature counts.
    fn split_poses(&self, parts: usize) -> Vec<std::ops::Range<usize>> {
        let mut ranges = Vec::with_capacity(parts);
        let mut start = 0;
        for k in 1..=parts {
            let target = (self.len() * k / parts) as u32;
            let end = if k == parts {
                self.pose_count()
            } else {
                self.pose_start
                    .partition_point(|&s| s < target)
                    .min(self.pose_count())
                    .max(start)
            };
            ranges.push(start..end);
            start = end;
        }
        ranges
    }
}

/// A query's view of the group bounds: the two halves of the bound as kernel queries, so that
/// the same kernel that scores the features scores the bounds.
#[derive(Clone, Copy)]
struct Bounds<'a> {
    bounds: &'a GroupBounds,
    /// Scores `popcount(mask & code & OR)`: every bit set, masked by the query's set bits.
    ones: KernelQuery,
    /// Scores `popcount(mask & !code & !AND)`: no bit set, masked by the query's clear bits.
    zeros: KernelQuery,
}

impl<'a> Bounds<'a> {
    fn new(bounds: &'a GroupBounds, query: &Query) -> Bounds<'a> {
        let (code, mask) = (query.code, query.mask);
        Bounds {
            bounds,
            ones: KernelQuery::new(
                Feature { lo: !0, hi: !0 },
                Feature {
                    lo: mask.lo & code.lo,
                    hi: mask.hi & code.hi,
                },
            ),
            zeros: KernelQuery::new(
                Feature { lo: 0, hi: 0 },
                Feature {
                    lo: mask.lo & !code.lo,
                    hi: mask.hi & !code.hi,
                },
            ),
        }
    }

    /// The bound of each unit `units` of `level` (groups or spans; at most as many as
    /// `buffers` hold) into `out`: the most bits that any code of the unit can agree on at its
    /// best view. The halves count disjoint bits (the query's set and clear ones), so their
    /// sum is at most 90.
    fn score(
        &self,
        kernel: Kernel,
        level: &BoundLevel,
        units: std::ops::Range<usize>,
        buffers: &mut [Vec<u8>; 2],
        out: &mut [u8],
    ) {
        let n = self.bounds.views;
        let features = units.start * n..units.end * n;
        let [ones, zeros] = buffers;
        let (ones, zeros) = (&mut ones[..features.len()], &mut zeros[..features.len()]);
        let or_lo = &level.or_lo[features.clone()];
        let or_hi = &level.or_hi[features.clone()];
        let and_lo = &level.and_lo[features.clone()];
        let and_hi = &level.and_hi[features];
        kernel.score_unchecked_dispatch(or_lo, or_hi, self.ones, ones);
        kernel.score_unchecked_dispatch(and_lo, and_hi, self.zeros, zeros);
        for ((o, ones), zeros) in out.iter_mut().zip(ones.chunks(n)).zip(zeros.chunks(n)) {
            *o = ones
                .iter()
                .zip(zeros)
                .map(|(a, b)| a + b)
                .max()
                .unwrap_or(0);
        }
    }
}

/// One search's fixed inputs, shared by the threads that scan parts of the index.
struct Scan<'a> {
    index: &'a FeatureIndex,
    query: KernelQuery,
    kernel: Kernel,
    k: usize,
    histogram: bool,
    /// The group bounds, when this scan may skip groups.
    bounds: Option<Bounds<'a>>,
    max_score: u32,
    /// `ceil(2^32 / n)` when poses have `n` features (see `uniform_pose_features`); then
    /// `(i * r) >> 32 == i / n` for every position `i` in a block, as `i * n < 2^32`.
    pose_reciprocal: Option<u64>,
}

impl Scan<'_> {
    /// Scans a range of poses block by block: score, count, then pick the poses that can still
    /// enter the top k.
    fn run(&self, poses: std::ops::Range<usize>) -> Partial {
        if let Some(bounds) = self.bounds {
            return self.run_bounded(poses, bounds);
        }
        let index = self.index;
        let mut partial = Partial::new(self.k);
        let mut scores = vec![0u8; BLOCK_FEATURES.max(index.max_pose_features)];
        let mut counter = self.histogram.then(|| ScoreCounter::new(self.max_score));
        let mut pose = poses.start;
        while pose < poses.end {
            let first = index.pose_start[pose] as usize;
            // Whole poses, as many as fit in a block (at least one): with equal poses a
            // division; else a bisection of the next few thousand poses (a block holds at most
            // that many unless poses without features pad it), then of the rest.
            let end_pose = match index.uniform_pose_features {
                n @ 1.. => (pose + (BLOCK_FEATURES / n).max(1)).min(poses.end),
                0 => {
                    let limit = (first + BLOCK_FEATURES) as u64;
                    let fits = |s: &u32| u64::from(*s) <= limit;
                    let near =
                        &index.pose_start[pose + 2..=poses.end.min(pose + 2 + BLOCK_FEATURES)];
                    let found = near.partition_point(fits);
                    let found = if found == near.len() {
                        index.pose_start[pose + 2..=poses.end].partition_point(fits)
                    } else {
                        found
                    };
                    pose + 1 + found
                }
            };
            let last = index.pose_start[end_pose] as usize;
            let block = self.score_features(first..last, &mut scores, &mut partial);
            if let Some(counter) = &mut counter {
                counter.add(block);
            }
            if self.k > 0 && partial.top.min_score <= self.max_score {
                self.select(pose..end_pose, first, block, &mut partial.top);
            }
            pose = end_pose;
        }
        if let Some(counter) = counter {
            partial.histogram = counter.finish();
        }
        partial
    }

    /// [`Scan::run`] with the group bounds: the bounds of a chunk of spans first, then those of
    /// the groups of each span whose bound reaches the top k's bar, then the groups whose bound
    /// reaches it, scored and picked from as `run` does. A skipped span or group holds no pose
    /// that `run` would admit: `run` admits only poses scoring at least the bar, which is the
    /// same here (nothing else was admitted before), and no pose of it can score as much. So
    /// the candidates, and the results, are the same.
    fn run_bounded(&self, poses: std::ops::Range<usize>, bounds: Bounds<'_>) -> Partial {
        let index = self.index;
        let n = bounds.bounds.views;
        let mut partial = Partial::new(self.k);
        if poses.is_empty() {
            return partial;
        }
        let group_features = BOUND_GROUP_POSES * n;
        let mut scores = vec![0u8; BLOCK_FEATURES.max(group_features)];
        let units = BOUND_CHUNK_SPANS.max(BOUND_SPAN_GROUPS);
        let mut buffers = [0, 1].map(|_| vec![0u8; units * n]);
        let mut span_bounds = [0u8; BOUND_CHUNK_SPANS];
        let mut group_bounds = [0u8; BOUND_SPAN_GROUPS];
        // Groups scored at once: as many whole groups as fit a block.
        let block_groups = (BLOCK_FEATURES / group_features).max(1);
        let groups = poses.start / BOUND_GROUP_POSES..(poses.end - 1) / BOUND_GROUP_POSES + 1;
        let spans = groups.start / BOUND_SPAN_GROUPS..(groups.end - 1) / BOUND_SPAN_GROUPS + 1;
        let mut chunk_start = spans.start;
        while chunk_start < spans.end {
            if partial.top.min_score > self.max_score {
                // Nothing can enter any more.
                break;
            }
            let chunk = chunk_start..(chunk_start + BOUND_CHUNK_SPANS).min(spans.end);
            let chunk_bounds = &mut span_bounds[..chunk.len()];
            let level = &bounds.bounds.spans;
            bounds.score(
                self.kernel,
                level,
                chunk.clone(),
                &mut buffers,
                chunk_bounds,
            );
            for span in chunk.clone() {
                // The bar only rises, so a span or group below it now stays below it.
                if u32::from(chunk_bounds[span - chunk.start]) < partial.top.min_score {
                    continue;
                }
                let span_groups = (span * BOUND_SPAN_GROUPS).max(groups.start)
                    ..((span + 1) * BOUND_SPAN_GROUPS).min(groups.end);
                let these = &mut group_bounds[..span_groups.len()];
                let level = &bounds.bounds.groups;
                bounds.score(self.kernel, level, span_groups.clone(), &mut buffers, these);
                let mut g = span_groups.start;
                while g < span_groups.end {
                    let reaches =
                        |g: usize| u32::from(these[g - span_groups.start]) >= partial.top.min_score;
                    if !reaches(g) {
                        g += 1;
                        continue;
                    }
                    let mut end = g + 1;
                    while end < span_groups.end && end - g < block_groups && reaches(end) {
                        end += 1;
                    }
                    let first_pose = (g * BOUND_GROUP_POSES).max(poses.start);
                    let end_pose = (end * BOUND_GROUP_POSES).min(poses.end);
                    let first = index.pose_start[first_pose] as usize;
                    let last = index.pose_start[end_pose] as usize;
                    let block = self.score_features(first..last, &mut scores, &mut partial);
                    if partial.top.min_score <= self.max_score {
                        self.select(first_pose..end_pose, first, block, &mut partial.top);
                    }
                    g = end;
                }
            }
            chunk_start = chunk.end;
        }
        partial
    }

    /// Scores features `features` into the front of `scores` (which holds at least that many),
    /// counted as scored; returns the scores.
    fn score_features<'s>(
        &self,
        features: std::ops::Range<usize>,
        scores: &'s mut [u8],
        partial: &mut Partial,
    ) -> &'s mut [u8] {
        // A block is some tens of microseconds of scoring.
        crate::yielding::yield_point();
        let block = &mut scores[..features.len()];
        self.kernel.score_unchecked_dispatch(
            &self.index.lo[features.clone()],
            &self.index.hi[features],
            self.query,
            block,
        );
        partial.scored += block.len();
        block
    }

    /// Admits every pose of a scored block (`poses`, whose features start at `first`)
    /// whose best view reaches the top k's current bar. Only views at or above the bar are
    /// looked at one by one; the rest are skipped eight at a time.
    fn select(&self, poses: std::ops::Range<usize>, first: usize, block: &[u8], top: &mut TopK) {
        let pose_start = &self.index.pose_start[..=poses.end];
        let mut pose = poses.start;
        let mut from = 0;
        // Until k poses are in, every pose is: take each one's best view without searching.
        while top.min_score == 0 && pose < poses.end {
            let start = pose_start[pose] as usize - first;
            let end = pose_start[pose + 1] as usize - first;
            if start < end {
                let (best, offset) = best_view(&block[start..end]);
                let feature = first + start + offset;
                top.admit(Hit {
                    pose: pose as u32,
                    feature: feature as u32,
                    // Looked up for the final hits only (a cache miss per admission otherwise).
                    view: 0,
                    score: u32::from(best),
                });
            }
            from = end;
            pose += 1;
        }
        while top.min_score <= self.max_score {
            let Some(found) = block
                .get(from..)
                .and_then(|rest| find_at_least(rest, top.min_score))
            else {
                return;
            };
            let at = from + found;
            // The pose holding that view: blocks start at a pose, so with equal poses it is a
            // division (a multiplication by the reciprocal); else poses are contiguous, so it
            // is at or after the last one: often the next, else found by bisection within the
            // block.
            if let Some(reciprocal) = self.pose_reciprocal {
                pose = poses.start + ((at as u64 * reciprocal) >> 32) as usize;
                debug_assert_eq!(pose - poses.start, at / self.index.uniform_pose_features);
            } else {
                let feature = (first + at) as u32;
                if pose_start[pose + 1] <= feature {
                    pose += 1 + pose_start[pose + 2..].partition_point(|&s| s <= feature);
                    debug_assert!(pose < poses.end);
                }
            }
            let start = pose_start[pose] as usize - first;
            let end = pose_start[pose + 1] as usize - first;
            // Its best view: jump to each view that beats the best so far. The last jump lands
            // on the first view with the pose's best score. Every view of the pose before `at`
            // scores below the bar (the search came from at most the pose's start), so searching
            // all of the pose's views finds the same ones, in whole words.
            let views = &block[start..end];
            let mut at = at - start;
            let mut best = views[at];
            while let Some(next) = find_at_least(views, u32::from(best) + 1) {
                at = next;
                best = views[at];
            }
            let at = start + at;
            let feature = first + at;
            top.admit(Hit {
                pose: pose as u32,
                feature: feature as u32,
                // Looked up for the final hits only (a cache miss per admission otherwise).
                view: 0,
                score: u32::from(best),
            });
            from = end;
            pose += 1;
        }
    }
}

const ONES: u64 = 0x0101_0101_0101_0101;
const TOPS: u64 = 0x8080_8080_8080_8080;

/// Bytewise maximum of two words of bytes below 128.
#[inline(always)]
fn bytes_max(a: u64, b: u64) -> u64 {
    // `(a | 0x80) - b` keeps each byte's top bit exactly where `a >= b`, without borrows; then
    // each such top bit is spread over its byte.
    let top = ((a | TOPS) - b) & TOPS;
    let a_wins = top | (top - (top >> 7));
    (a & a_wins) | (b & !a_wins)
}

/// A pose's best score and the position of its first view with that score (`(0, 0)` for no
/// views), eight views at a time and without branches on the scores.
#[inline]
fn best_view(views: &[u8]) -> (u8, usize) {
    let (words, rest) = views.as_chunks::<8>();
    let mut m = 0;
    for w in words {
        m = bytes_max(m, u64::from_le_bytes(*w));
    }
    m = bytes_max(m, m >> 32);
    m = bytes_max(m, m >> 16);
    m = bytes_max(m, m >> 8);
    let best = rest.iter().fold((m & 0xff) as u8, |b, &s| b.max(s));
    let pattern = u64::from(best) * ONES;
    let mut at = 8 * words.len() + rest.iter().position(|&s| s == best).unwrap_or(0);
    for (i, w) in words.iter().enumerate().rev() {
        // Zero bytes of `x` are views scoring `best`; the lowest flagged byte is exact.
        let x = u64::from_le_bytes(*w) ^ pattern;
        let zero = x.wrapping_sub(ONES) & !x & TOPS;
        let here = 8 * i + (zero.trailing_zeros() / 8) as usize;
        at = if zero != 0 { here } else { at };
    }
    (best, at)
}

/// Counters of score pairs, indexed by two neighbouring scores read as one little-endian `u16`
/// (second × 256 + first; scores are at most 90, so below 2^15).
const PAIR_COUNTERS: usize = 1 << 15;
/// First scores folded per row: 0..=90, rounded up to whole vectors.
const PAIR_ROW: usize = 96;

/// The histogram of a scan, counted two scores at a time.
///
/// A histogram costs one memory increment per count, which is most of its price; counting each
/// pair of neighbouring scores in one 16-bit counter halves them. The pair counters are folded
/// into the plain histogram at the end, and before any can overflow. Their table (64 KiB, of
/// which about 17 KiB is ever touched) is kept per thread and left zeroed by each fold, so a
/// search neither allocates nor clears it.
struct ScoreCounter {
    pairs: Box<[u16; PAIR_COUNTERS]>,
    /// Pairs counted since the last fold (at most `u16::MAX`, so no counter can overflow).
    pending: usize,
    /// Scores that had no partner (odd block lengths), and everything already folded.
    counts: [u32; 256],
    /// Scores range over `0..bins` (the query's best score + 1), so only those rows and columns
    /// of the table can be non-zero.
    bins: usize,
}

thread_local! {
    /// The pair table of this thread's last scan (`None` while a scan is using it).
    static PAIR_TABLE: std::cell::Cell<Option<Box<[u16; PAIR_COUNTERS]>>> =
        const { std::cell::Cell::new(None) };
}

impl ScoreCounter {
    fn new(max_score: u32) -> ScoreCounter {
        let pairs = PAIR_TABLE
            .with(|t| t.take())
            .unwrap_or_else(|| Box::new([0; PAIR_COUNTERS]));
        ScoreCounter {
            pairs,
            pending: 0,
            counts: [0; 256],
            bins: (max_score as usize + 1).min(HISTOGRAM_BINS),
        }
    }

    /// Counts every score of `block`.
    #[inline]
    fn add(&mut self, block: &[u8]) {
        let (pairs, rest) = block.as_chunks::<2>();
        if self.pending + pairs.len() > usize::from(u16::MAX) {
            self.fold();
        }
        self.pending += pairs.len();
        for p in pairs {
            self.pairs[usize::from(u16::from_le_bytes(*p)) & (PAIR_COUNTERS - 1)] += 1;
        }
        for &s in rest {
            self.counts[usize::from(s)] += 1;
        }
    }

    /// Moves the pair counts into `counts` and zeroes them.
    fn fold(&mut self) {
        // All the counters together hold `pending <= u16::MAX` counts, so every row and column
        // sum fits 16 bits too (and 16-bit lanes are twice as many per vector).
        let mut firsts = [0u16; PAIR_ROW];
        let columns = self.bins.next_multiple_of(16).min(PAIR_ROW);
        for (second, row) in self.pairs.chunks_exact_mut(256).take(self.bins).enumerate() {
            let row = &mut row[..columns];
            // Most rows of a query's table stay empty (scores cluster): skip them cheaply.
            let (words, _) = row.as_chunks::<4>();
            if words.iter().all(|w| *w == [0; 4]) {
                continue;
            }
            let mut sum = 0u16;
            for (f, &c) in firsts.iter_mut().zip(row.iter()) {
                *f = f.wrapping_add(c);
                sum = sum.wrapping_add(c);
            }
            row.fill(0);
            self.counts[second] += u32::from(sum);
        }
        for (c, f) in self.counts.iter_mut().zip(firsts) {
            *c += u32::from(f);
        }
        self.pending = 0;
    }

    /// The histogram; gives the (zeroed) pair table back to this thread.
    fn finish(mut self) -> [u32; HISTOGRAM_BINS] {
        self.fold();
        let mut histogram = [0; HISTOGRAM_BINS];
        histogram.copy_from_slice(&self.counts[..HISTOGRAM_BINS]);
        PAIR_TABLE.with(|t| t.set(Some(self.pairs)));
        histogram
    }
}

/// The position of the first score at or above `min` (at most 128) in `scores`.
///
/// Scores are at most 90, so adding `128 - min` to every byte of a word at once sets a byte's
/// top bit exactly when that score is at least `min`, with no carry into the next byte.
#[inline]
fn find_at_least(scores: &[u8], min: u32) -> Option<usize> {
    debug_assert!(min <= 128);
    let add = u64::from(128 - min.min(128)) * ONES;
    let (words, rest) = scores.as_chunks::<8>();
    // Four words at a time while nothing is found (the usual case once the top k has filled).
    let (quads, _) = words.as_chunks::<4>();
    let skip = quads
        .iter()
        .position(|q| {
            q.iter()
                .fold(0, |m, w| m | u64::from_le_bytes(*w).wrapping_add(add))
                & TOPS
                != 0
        })
        .unwrap_or(quads.len());
    for (i, w) in words.iter().enumerate().skip(skip * 4) {
        let hit = u64::from_le_bytes(*w).wrapping_add(add) & TOPS;
        if hit != 0 {
            return Some(8 * i + (hit.trailing_zeros() / 8) as usize);
        }
    }
    rest.iter()
        .position(|&s| u32::from(s) >= min)
        .map(|i| 8 * words.len() + i)
}

struct Partial {
    top: TopK,
    histogram: [u32; HISTOGRAM_BINS],
    /// Features scored one by one.
    scored: usize,
}

impl Partial {
    fn new(k: usize) -> Partial {
        Partial {
            top: TopK::new(k),
            histogram: [0; HISTOGRAM_BINS],
            scored: 0,
        }
    }
}

/// The top k of one scan by a running bar instead of a heap.
///
/// A scan admits poses in increasing feature order, so a newcomer loses every tie against what
/// is already admitted: once k admitted poses score at least `s`, a newcomer needs `s + 1`.
/// `min_score` is that bar (0 until k poses are in, and above the query's best score once k poses
/// have it, when nothing more can enter).
struct TopK {
    k: usize,
    min_score: u32,
    /// Admitted poses scoring at least `min_score` (always fewer than k).
    at_or_above: usize,
    counts: [usize; HISTOGRAM_BINS + 1],
    /// Admitted poses in feature order (some of them already pushed out of the top k).
    candidates: Vec<Hit>,
}

impl TopK {
    fn new(k: usize) -> TopK {
        TopK {
            k,
            min_score: 0,
            at_or_above: 0,
            counts: [0; HISTOGRAM_BINS + 1],
            candidates: Vec::with_capacity(k.min(4096) * 2),
        }
    }

    /// Admits a pose scoring at least `min_score`.
    #[inline]
    fn admit(&mut self, hit: Hit) {
        debug_assert!(hit.score >= self.min_score);
        let score = (hit.score as usize).min(HISTOGRAM_BINS - 1);
        self.candidates.push(hit);
        self.counts[score] += 1;
        self.at_or_above += 1;
        while self.at_or_above >= self.k {
            self.at_or_above -= self.counts[self.min_score as usize];
            self.min_score += 1;
        }
        if self.candidates.len() >= 2 * self.k + 1024 {
            // Poses scoring `min_score - 1` may still be in the top k; lower ones never again.
            let keep = self.min_score.saturating_sub(1);
            self.candidates.retain(|h| h.score >= keep);
        }
    }
}

/// The best `k` of candidates given in feature order: by score, best first, ties by lower
/// feature index. A counting sort by score keeps the feature order within each score.
fn best_first(candidates: Vec<Hit>, k: usize) -> Vec<Hit> {
    if k == 0 {
        return Vec::new();
    }
    let mut counts = [0usize; HISTOGRAM_BINS];
    for h in &candidates {
        counts[(h.score as usize).min(HISTOGRAM_BINS - 1)] += 1;
    }
    // Lowest score that makes the top k, and how many of that score fit.
    let mut taken = 0;
    let mut cut = 0;
    for s in (0..HISTOGRAM_BINS).rev() {
        if taken + counts[s] >= k {
            cut = s;
            break;
        }
        taken += counts[s];
    }
    let mut starts = [0usize; HISTOGRAM_BINS];
    let mut at = 0;
    for s in (cut..HISTOGRAM_BINS).rev() {
        starts[s] = at;
        at += counts[s];
    }
    let len = at.min(k);
    let mut hits = vec![
        Hit {
            pose: 0,
            feature: 0,
            view: 0,
            score: 0,
        };
        len
    ];
    for h in candidates {
        let s = (h.score as usize).min(HISTOGRAM_BINS - 1);
        if s < cut {
            continue;
        }
        if let Some(slot) = hits.get_mut(starts[s]) {
            *slot = h;
        }
        starts[s] += 1;
    }
    hits
}

/// The obvious search, for tests: score everything, best view per pose, sort.
pub fn reference_search(index: &FeatureIndex, query: &Query, k: usize) -> SearchResult {
    let mut result = SearchResult::empty(query.max_score());
    if query.is_empty() {
        return result;
    }
    let mut hits = Vec::new();
    for p in 0..index.pose_count() {
        let mut best: Option<Hit> = None;
        for f in index.pose_features(p) {
            let Some(feature) = index.feature(f) else {
                continue;
            };
            let score = query.score(feature);
            result.histogram[score as usize] += 1;
            if best.is_none_or(|b| score > b.score) {
                let view = index.view_of(f).unwrap_or(0);
                best = Some(Hit {
                    pose: p as u32,
                    feature: f as u32,
                    view,
                    score,
                });
            }
        }
        hits.extend(best);
    }
    hits.sort_by_key(|h| (Reverse(h.score), h.feature));
    hits.truncate(k);
    result.hits = hits;
    result.features_scanned = index.len();
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn index_from(poses: &[Vec<Feature>]) -> FeatureIndex {
        let grouped: Vec<Vec<(u16, Feature)>> = poses
            .iter()
            .map(|p| p.iter().enumerate().map(|(v, &f)| (v as u16, f)).collect())
            .collect();
        FeatureIndex::from_poses(grouped.iter().map(|p| p.as_slice())).unwrap_or_default()
    }

    fn feature_strategy() -> impl Strategy<Value = Feature> {
        (any::<u64>(), any::<u32>()).prop_map(|(lo, hi)| Feature {
            lo,
            hi: hi & crate::feature::HI_MASK,
        })
    }

    #[test]
    fn empty_mask_returns_nothing() {
        let index = index_from(&[vec![Feature::default(); 3]]);
        let r = index.search(&Query::default(), &SearchOptions::default());
        assert!(r.hits.is_empty());
        assert_eq!(r.histogram.iter().sum::<u32>(), 0);
    }

    #[test]
    fn exact_match_ranks_first_and_ties_go_to_the_lower_index() {
        let target = Feature {
            lo: 0xdead_beef,
            hi: 0x155,
        };
        let other = Feature {
            lo: !0xdead_beef,
            hi: 0,
        };
        let index = index_from(&[
            vec![other, other],
            vec![other, target],
            vec![target, target],
        ]);
        let r = index.search(
            &Query::exact(target),
            &SearchOptions {
                k: 2,
                ..Default::default()
            },
        );
        assert_eq!(r.hits.len(), 2);
        assert_eq!(
            (r.hits[0].pose, r.hits[0].view, r.hits[0].score),
            (1, 1, 90)
        );
        assert_eq!(
            (r.hits[1].pose, r.hits[1].view, r.hits[1].feature),
            (2, 0, 4)
        );
        assert_eq!(r.histogram.iter().sum::<u32>(), 6);
        assert_eq!(r.histogram[90], 3);
    }

    #[test]
    fn bad_parts_are_rejected() {
        assert!(FeatureIndex::from_parts(vec![1], vec![], vec![0], vec![0, 1]).is_err());
        assert!(FeatureIndex::from_parts(vec![1], vec![1], vec![0], vec![0, 2]).is_err());
        assert!(
            FeatureIndex::from_parts(vec![1, 2], vec![1, 2], vec![0, 0], vec![0, 2, 1, 2]).is_err()
        );
        assert!(FeatureIndex::from_parts(vec![1], vec![1], vec![0], vec![1, 1]).is_err());
        assert!(FeatureIndex::from_parts(vec![1], vec![1], vec![0], vec![0, 1]).is_ok());
    }

    #[test]
    fn large_indexes_match_the_reference_across_blocks_and_threads() {
        let mut rng = crate::synthetic::SplitMix64::new(5);
        for (n, views) in [(20_000, 1), (30_011, 24), (9_000, 7)] {
            let index = crate::synthetic::random_index(n, views, n as u64);
            for bits in [90, 30, 8, 1] {
                let mut mask = Feature::default();
                while mask.count_ones() < bits {
                    mask.set_bit(rng.below(90) as usize, true);
                }
                let query = Query {
                    code: Feature {
                        lo: rng.next_u64(),
                        hi: rng.next_u64() as u32 & crate::feature::HI_MASK,
                    },
                    mask,
                };
                for (k, threads) in [(100, 1), (100, 2), (1, 2), (5000, 1), (0, 2)] {
                    let slow = reference_search(&index, &query, k);
                    for kernel in Kernel::available() {
                        let context = format!("n={n} bits={bits} k={k} t={threads} {kernel:?}");
                        assert_matches_reference(
                            &index, &query, k, threads, kernel, &slow, &context,
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn uniform_poses_are_recognised_by_both_constructors() {
        let f = Feature::default();
        for (shape, uniform) in [
            (vec![3, 3, 3], 3),
            (vec![3, 3, 1], 3),
            (vec![3, 3, 0], 3),
            (vec![3], 3),
            (vec![3, 1, 3], 0),
            (vec![3, 4], 0),
            (vec![0, 0], 0),
            (vec![], 0),
        ] {
            let poses: Vec<Vec<Feature>> = shape.iter().map(|&n| vec![f; n]).collect();
            let a = index_from(&poses);
            let mut starts = vec![0u32];
            for &n in &shape {
                starts.push(starts[starts.len() - 1] + n as u32);
            }
            let n = a.len();
            let views = shape.iter().flat_map(|&n| 0..n as u16).collect();
            let b = FeatureIndex::from_parts(vec![0; n], vec![0; n], views, starts);
            assert_eq!(a.uniform_pose_features, uniform, "{shape:?}");
            assert_eq!(Ok(&a), b.as_ref(), "{shape:?}");
        }
    }

    #[test]
    fn histogram_off_keeps_the_hits() {
        let index = crate::synthetic::random_index(10_000, 24, 1);
        let query = Query::exact(index.feature(777).unwrap_or_default());
        let on = index.search(&query, &SearchOptions::default());
        let off = index.search(
            &query,
            &SearchOptions {
                histogram: false,
                ..SearchOptions::default()
            },
        );
        assert_eq!(on.hits, off.hits);
        assert_eq!(on.hits[0].feature, 777);
        assert_eq!(off.histogram, [0; HISTOGRAM_BINS]);
        assert_eq!(on.histogram.iter().sum::<u32>(), 10_000);
    }

    #[test]
    fn the_histogram_in_parts_is_the_histogram_of_one_scan() {
        // Enough features for several parts on both cores, and a partial masked query.
        const PART: usize = 1 << 16;
        let index = crate::synthetic::random_index(3 * PART + 1234 + PARALLEL_MIN_FEATURES, 24, 5);
        let code = index.feature(4321).unwrap_or_default();
        let mask = Feature {
            lo: 0x0f0f_f0f0_1234_5678,
            hi: 0x2aa_aaaa,
        };
        let query = Query { code, mask };
        let whole = index.search(&query, &SearchOptions::default()).histogram;
        let asked = std::cell::Cell::new(0);
        let parts = index.histogram_in_parts(&query, PART, &|| {
            asked.set(asked.get() + 1);
            false
        });
        assert_eq!(parts, Some(whole));
        assert_eq!(whole.iter().sum::<u32>() as usize, index.len());
        // Asked before each part.
        let count = index.len().div_ceil(PART);
        assert!(count >= 4);
        assert_eq!(asked.get(), count);
        // Stopped after the first part: nothing, not a partial count.
        asked.set(0);
        let stopped = index.histogram_in_parts(&query, PART, &|| {
            asked.set(asked.get() + 1);
            asked.get() > 1
        });
        assert_eq!(stopped, None);
        assert_eq!(asked.get(), 2);
        assert_eq!(index.histogram_unless(&query, &|| false), Some(whole));
        // A small index, in one part on one core.
        let small = crate::synthetic::random_index(5_000, 24, 6);
        let whole = small.search(&query, &SearchOptions::default()).histogram;
        assert_eq!(small.histogram_unless(&query, &|| false), Some(whole));
        assert_eq!(whole.iter().sum::<u32>(), 5_000);
        // An empty query counts nothing and is never stopped.
        assert_eq!(
            index.histogram_unless(&Query::default(), &|| true),
            Some([0; HISTOGRAM_BINS])
        );
    }

    proptest! {
        #[test]
        fn fast_search_equals_reference(
            poses in proptest::collection::vec(proptest::collection::vec(feature_strategy(), 0..30), 0..400),
            code in feature_strategy(),
            mask in feature_strategy(),
            k in 0usize..50,
            threads in 1usize..4,
        ) {
            let index = index_from(&poses);
            let query = Query { code, mask };
            assert_every_kernel_matches_reference(&index, &query, k, threads);
        }

        #[test]
        fn fast_search_equals_reference_with_many_ties(
            pool in proptest::collection::vec(feature_strategy(), 1..5),
            shape in proptest::collection::vec(proptest::collection::vec(0usize..5, 0..30), 0..300),
            code in feature_strategy(),
            mask_bits in proptest::collection::vec(0usize..90, 1..12),
            lo_only in any::<bool>(),
            k in 0usize..120,
            threads in 1usize..4,
        ) {
            let poses: Vec<Vec<Feature>> = shape
                .iter()
                .map(|p| p.iter().map(|&i| pool[i % pool.len()]).collect())
                .collect();
            let index = index_from(&poses);
            let mut mask = Feature::default();
            for b in mask_bits {
                mask.set_bit(if lo_only { b % 64 } else { b }, true);
            }
            let query = Query { code, mask };
            assert_every_kernel_matches_reference(&index, &query, k, threads);
        }

        /// Poses of one size (so the group bounds serve), held for runs of frames (so whole
        /// groups are alike and get skipped) and drawn from a few codes (so scores tie at the
        /// k-th place, often across a skipped group).
        #[test]
        fn bounded_search_equals_reference_on_held_poses(
            pool in proptest::collection::vec(feature_strategy(), 1..6),
            views in 1usize..6,
            held in proptest::collection::vec((0usize..64, 1usize..50), 0..40),
            code in feature_strategy(),
            mask_bits in proptest::collection::vec(0usize..90, 1..20),
            k in 0usize..120,
            threads in 1usize..4,
        ) {
            let poses: Vec<Vec<Feature>> = held
                .iter()
                .flat_map(|&(pose, frames)| {
                    let features: Vec<Feature> =
                        (0..views).map(|v| pool[(pose + v * 7) % pool.len()]).collect();
                    std::iter::repeat_n(features, frames)
                })
                .collect();
            let index = index_from(&poses);
            let mut mask = Feature::default();
            for b in mask_bits {
                mask.set_bit(b, true);
            }
            let query = Query { code, mask };
            assert_every_kernel_matches_reference(&index, &query, k, threads);
        }
    }

    /// [`assert_matches_reference`] for every kernel this CPU has.
    fn assert_every_kernel_matches_reference(
        index: &FeatureIndex,
        query: &Query,
        k: usize,
        threads: usize,
    ) {
        let slow = reference_search(index, query, k);
        for kernel in Kernel::available() {
            assert_matches_reference(index, query, k, threads, kernel, &slow, "");
        }
    }

    /// Every way of running the search gives the reference's results: with the histogram
    /// (which scores every feature), and without it with and without the group bounds.
    fn assert_matches_reference(
        index: &FeatureIndex,
        query: &Query,
        k: usize,
        threads: usize,
        kernel: Kernel,
        reference: &SearchResult,
        context: &str,
    ) {
        for (histogram, exhaustive) in [(true, false), (false, true), (false, false)] {
            let options = SearchOptions {
                k,
                threads: Threads::Fixed(threads),
                histogram,
                exhaustive,
            };
            let fast = index.search_with_kernel(query, &options, kernel);
            let context =
                format!("{context} {kernel:?} histogram {histogram} exhaustive {exhaustive}");
            assert_eq!(fast.hits, reference.hits, "{context}");
            assert_eq!(fast.max_score, reference.max_score, "{context}");
            if histogram {
                assert_eq!(fast.histogram, reference.histogram, "{context}");
            } else {
                assert_eq!(fast.histogram, [0; HISTOGRAM_BINS], "{context}");
            }
            if histogram || exhaustive {
                assert_eq!(fast.features_scanned, index.len(), "{context}");
            } else {
                assert!(fast.features_scanned <= index.len(), "{context}");
            }
        }
    }

    #[test]
    fn group_bounds_skip_held_poses_and_keep_the_ties() {
        // 20 codes each held for 500 frames; the query matches code 3 exactly, and k cuts into
        // its 500 equal poses: the tie at the k-th place goes to the lowest pose ids, as in the
        // exhaustive scan, and most groups are never scored.
        let mut rng = crate::synthetic::SplitMix64::new(11);
        let codes: Vec<Vec<Feature>> = (0..20)
            .map(|_| {
                (0..24)
                    .map(|_| Feature {
                        lo: rng.next_u64(),
                        hi: rng.next_u64() as u32 & crate::feature::HI_MASK,
                    })
                    .collect()
            })
            .collect();
        let poses: Vec<Vec<Feature>> = codes
            .iter()
            .flat_map(|c| std::iter::repeat_n(c.clone(), 500))
            .collect();
        let index = index_from(&poses);
        let query = Query::exact(codes[3][5]);
        for (k, threads) in [(120, 1), (120, 2), (50, 2), (600, 1)] {
            let slow = reference_search(&index, &query, k);
            let options = SearchOptions {
                k,
                threads: Threads::Fixed(threads),
                histogram: false,
                exhaustive: false,
            };
            for kernel in Kernel::available() {
                let fast = index.search_with_kernel(&query, &options, kernel);
                assert_eq!(fast.hits, slow.hits, "k {k} threads {threads} {kernel:?}");
                assert!(
                    fast.features_scanned * 4 < index.len(),
                    "k {k} threads {threads} {kernel:?}: {} of {} scored",
                    fast.features_scanned,
                    index.len()
                );
            }
            assert_eq!(slow.hits[0].pose, 1500);
        }
        // Pushing a pose builds the bounds again: the new pose is found.
        let mut index = index;
        let new_code = Feature { lo: 0x5555, hi: 3 };
        let search = |index: &FeatureIndex| {
            index.search(
                &Query::exact(new_code),
                &SearchOptions {
                    k: 1,
                    histogram: false,
                    ..SearchOptions::default()
                },
            )
        };
        assert_ne!(search(&index).hits[0].pose, 10_000);
        index
            .push_pose((0..24).map(|v| (v as u16, new_code)))
            .unwrap();
        assert_eq!(search(&index).hits[0].pose, 10_000);
    }
}
