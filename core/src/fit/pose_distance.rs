//! How far apart two poses are, and the diversity rule that keeps near-identical results
//! (the same moment of a trial, or the same pose by joint distance) from filling the list.

use super::{FittedHit, RerankOptions};
use crate::db::Database;
use crate::joints::{JOINT_COUNT, Joint};
use glam::Vec3;

/// Distance between two normalised poses for the diversity rule: mean joint distance after the
/// best turn about the vertical axis, in units of the first pose's torso.
pub fn pose_distance(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> f32 {
    let (torso, turn) = facing_turn(a, b);
    a.iter()
        .zip(b)
        .map(|(p, q)| turn(*p).distance(*q))
        .sum::<f32>()
        / JOINT_COUNT as f32
        / torso
}

/// Whether [`pose_distance`]`(a, b) < bound`, stopping as soon as the sum is past the bound
/// (most pairs of poses are far apart, so most calls stop after a few joints).
fn pose_distance_below(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT], bound: f32) -> bool {
    let limit = distance_limit(a, bound);
    // A turn about the vertical leaves heights alone, so the joints' height differences alone
    // bound the distance from below: most pairs are ruled out by them, before the turn.
    let heights: f32 = a.iter().zip(b).map(|(p, q)| (p.y - q.y).abs()).sum();
    if heights >= limit {
        return false;
    }
    let (_, turn) = facing_turn(a, b);
    let mut sum = 0.0;
    for (p, q) in a.iter().zip(b) {
        sum += turn(*p).distance(*q);
        if sum >= limit {
            return false;
        }
    }
    // NaN fails too.
    sum < limit
}

/// [`pose_distance_below`]'s bound on the sum of joint distances, with `a` the first pose.
fn distance_limit(a: &[Vec3; JOINT_COUNT], bound: f32) -> f32 {
    bound * JOINT_COUNT as f32 * torso_of(a)
}

/// A normalised pose's torso length (the pelvis is at the origin), at least 1 mm.
fn torso_of(pose: &[Vec3; JOINT_COUNT]) -> f32 {
    pose[Joint::Neck.index()].length().max(1e-3)
}

/// The first pose's torso length and the best turn about the vertical taking it onto the second
/// (both poses have the pelvis at the origin): in closed form over the xz plane, the turn's
/// cosine and sine being the normalised sums below.
fn facing_turn(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> (f32, impl Fn(Vec3) -> Vec3) {
    let torso = torso_of(a);
    let (mut re, mut im) = (0.0f32, 0.0f32);
    for (p, q) in a.iter().zip(b) {
        re += p.x * q.x + p.z * q.z;
        im += p.z * q.x - p.x * q.z;
    }
    let length = re.hypot(im);
    let (cos, sin) = if length > 0.0 {
        (re / length, im / length)
    } else {
        (1.0, 0.0)
    };
    // `Mat3::from_rotation_y` of the angle atan2(im, re).
    (torso, move |p: Vec3| {
        Vec3::new(p.x * cos + p.z * sin, p.y, p.z * cos - p.x * sin)
    })
}

/// A growing set of poses no two of which are near-identical by the diversity rule: the same
/// pose, the same moment of a trial (frames closer than `min_frame_gap`), or closer than
/// `min_pose_distance`. [`diversify`] grows it in fit order; the fill
/// ([`super::affine_pool::affine_fill`]) in residual order, before any pose is fitted, to pick
/// poses that can become results of their own.
#[derive(Clone)]
pub(super) struct Distinct<'a> {
    db: &'a Database,
    min_frame_gap: u32,
    kept: Vec<u32>,
    /// The kept poses' joints, for the distance rule.
    near: NearSet,
    /// The frames kept of each trial (by the trial's address in the database).
    frames_of_trial: std::collections::HashMap<usize, Vec<u32>>,
}

impl<'a> Distinct<'a> {
    /// An empty set with `options`' diversity rule.
    pub(super) fn new(db: &'a Database, options: &RerankOptions) -> Distinct<'a> {
        Distinct {
            db,
            min_frame_gap: options.min_frame_gap,
            kept: Vec::new(),
            near: NearSet::new(options.min_pose_distance),
            frames_of_trial: std::collections::HashMap::new(),
        }
    }

    /// Adds `pose` when it is not near-identical to any pose of the set (the set's pose first
    /// in the distance); returns whether it was added. A pose the database does not have is
    /// never added.
    pub(super) fn admit(&mut self, pose: u32) -> bool {
        let Some(p) = self.db.pose(pose) else {
            return false;
        };
        // A trial is known by its place in the database.
        let trial = std::ptr::from_ref(p.trial) as usize;
        if let Some(frames) = self.frames_of_trial.get(&trial)
            && frames
                .iter()
                .any(|&f| f.abs_diff(p.frame) < self.min_frame_gap)
        {
            return false;
        }
        if self.kept.contains(&pose) || self.near.near(p.joints) {
            return false;
        }
        self.kept.push(pose);
        self.near.push(p.joints);
        self.frames_of_trial.entry(trial).or_default().push(p.frame);
        true
    }
}

/// Poses' joints, asked whether a pose is closer than a distance to one of them: exactly
/// [`pose_distance_below`] with each of them first, the answer of [`NearSet::near`].
///
/// A turn about the vertical moves no joint up or down, nor nearer to or farther from the
/// vertical through the pelvis, so each joint's distance is at least the larger of its height
/// difference and its radius difference. Their sum bounds the pose distance from below: it is
/// summed for all the set's poses at once, in vector lanes, and rules out most pairs; only the
/// pairs it leaves are looked at one by one. On a library of every frame the fill looks at some
/// 1,700 poses a query against up to 120 kept ones, and pair by pair, with heights alone, this
/// was most of its time.
#[derive(Clone)]
struct NearSet {
    /// The rule's distance ([`RerankOptions::min_pose_distance`]); none is near at 0 or less.
    distance: f32,
    /// The poses' joints, in the order they came.
    joints: Vec<[Vec3; JOINT_COUNT]>,
    /// The poses' joint heights, joint by joint (`heights[j][i]` is joint `j` of pose `i`), and
    /// their distances from the vertical axis through the pelvis (`radii`, laid out alike).
    heights: [Vec<f32>; JOINT_COUNT],
    radii: [Vec<f32>; JOINT_COUNT],
    /// Each pose's [`distance_limit`] (as [`pose_distance_below`] computes it with that pose
    /// first), widened by its share of the rounding margin ([`rule_out_bar`]).
    bars: Vec<f32>,
    /// The bounds of the pose being asked about, one per pose (kept to reuse its room).
    bounds: Vec<f32>,
    /// The set's poses (by their place in it) found near the poses asked about last, the
    /// latest first, at most [`RECENT_NEAR`]: asked first, pair by pair.
    recent: Vec<usize>,
}

/// How many of the poses found near the last ones [`NearSet::near`] asks first. The fill asks
/// in residual order, where a pose is mostly near-identical to a result because the pose before
/// it was: on the stride-1 library, with the app's 60 results (300 ten-joint sketches of
/// `query_latency`, seed 1), the last eight found decided 92 % of the poses found near one (the
/// last one alone 51 %), each by one pair instead of the bound over every kept pose.
const RECENT_NEAR: usize = 8;

impl NearSet {
    fn new(distance: f32) -> NearSet {
        NearSet {
            distance,
            joints: Vec::new(),
            heights: Default::default(),
            radii: Default::default(),
            bars: Vec::new(),
            bounds: Vec::new(),
            recent: Vec::new(),
        }
    }

    fn push(&mut self, joints: &[Vec3; JOINT_COUNT]) {
        if self.rules_nothing_out() {
            return;
        }
        self.joints.push(*joints);
        let own = heights_and_radii(joints);
        for ((heights, radii), &(y, r)) in self.heights.iter_mut().zip(&mut self.radii).zip(&own) {
            heights.push(y);
            radii.push(r);
        }
        self.bars.push(rule_out_bar(joints, &own, self.distance));
    }

    /// Whether the rule's distance is off (0, less, or NaN): then no pose is near another.
    fn rules_nothing_out(&self) -> bool {
        self.distance.is_nan() || self.distance <= 0.0
    }

    /// Whether [`pose_distance_below`]`(pose, joints, distance)` holds for a pose of the set.
    fn near(&mut self, joints: &[Vec3; JOINT_COUNT]) -> bool {
        if self.rules_nothing_out() {
            return false;
        }
        // The pose's heights and radii once: every bound below asks for them.
        let own = heights_and_radii(joints);
        let own_margin = ROUNDING_PER_METRE * reach(&own);
        // The same bound and the same distance as below, pair by pair: only the order in which
        // the pairs are asked changes, not the answer.
        for slot in 0..self.recent.len() {
            let i = self.recent[slot];
            let (Some(other), Some(&bar)) = (self.joints.get(i), self.bars.get(i)) else {
                continue;
            };
            let bound = self.bound_of(i, &own);
            if (bound <= bar + own_margin || bound.is_nan())
                && pose_distance_below(other, joints, self.distance)
            {
                self.recent[..=slot].rotate_right(1);
                return true;
            }
        }
        self.bounds.clear();
        self.bounds.resize(self.joints.len(), 0.0);
        for ((heights, radii), &(y, r)) in self.heights.iter().zip(&self.radii).zip(&own) {
            for ((bound, &height), &other) in self.bounds.iter_mut().zip(heights).zip(radii) {
                *bound += (height - y).abs().max((other - r).abs());
            }
        }
        let found = self
            .bounds
            .iter()
            .zip(&self.bars)
            .zip(&self.joints)
            .position(|((&bound, &bar), other)| {
                // Past the limit by more than the rounding of either sum: the distance the
                // pair would compute is past it too. (A NaN bound is not ruled out.)
                (bound <= bar + own_margin || bound.is_nan())
                    && pose_distance_below(other, joints, self.distance)
            });
        if let Some(i) = found {
            self.recent.insert(0, i);
            self.recent.truncate(RECENT_NEAR);
        }
        found.is_some()
    }

    /// The bound of [`near`](Self::near) for the set's pose `i` alone: the same sum, joint by
    /// joint in the same order, so the same `f32`. `own` is the asked pose's
    /// [`heights_and_radii`].
    fn bound_of(&self, i: usize, own: &[(f32, f32); JOINT_COUNT]) -> f32 {
        let mut bound = 0.0f32;
        for ((heights, radii), &(y, r)) in self.heights.iter().zip(&self.radii).zip(own) {
            let (Some(&height), Some(&other)) = (heights.get(i), radii.get(i)) else {
                return f32::NAN;
            };
            bound += (height - y).abs().max((other - r).abs());
        }
        bound
    }
}

/// How far [`NearSet`]'s bound must pass the limit to rule a pair out without computing the
/// distance, per metre of [`reach`] of the two poses. Each of the ten terms of the bound and of
/// the distance is a few `f32` roundings of coordinates (the cosine and sine of the turn, the
/// differences, a square root), so either sum is off its exact value by some 10⁻⁶ of the
/// coordinates' sizes at most; this is ten times that. Below it, a pair goes to the distance.
const ROUNDING_PER_METRE: f32 = 1e-5;

/// The bar [`NearSet`]'s bound must pass to rule out a pair with `kept` first: the limit of
/// [`pose_distance_below`] plus the kept pose's share of the rounding margin (the other pose's
/// share is added when it is looked at), and a thousandth of the limit besides.
/// (`own` is `kept`'s [`heights_and_radii`].)
fn rule_out_bar(kept: &[Vec3; JOINT_COUNT], own: &[(f32, f32); JOINT_COUNT], bound: f32) -> f32 {
    distance_limit(kept, bound) * 1.001 + ROUNDING_PER_METRE * reach(own)
}

/// The sum of a pose's joint heights and radii (in absolute value), from its
/// [`heights_and_radii`]: how large the coordinates of the bound's and the distance's terms are.
fn reach(own: &[(f32, f32); JOINT_COUNT]) -> f32 {
    own.iter().map(|&(y, r)| y.abs() + r).sum()
}

/// Each joint's height and its [`radius`]: what a turn about the vertical leaves alone, so what
/// [`NearSet`]'s bound compares.
fn heights_and_radii(joints: &[Vec3; JOINT_COUNT]) -> [(f32, f32); JOINT_COUNT] {
    joints.map(|j| (j.y, radius(j)))
}

/// A joint's distance from the vertical axis through the pelvis (the origin).
fn radius(joint: Vec3) -> f32 {
    (joint.x * joint.x + joint.z * joint.z).sqrt()
}

/// The best `options.k` of fitted candidates (best first) such that no two are near-identical.
pub(super) fn diversify(
    db: &Database,
    fitted: Vec<FittedHit>,
    options: &RerankOptions,
) -> Vec<FittedHit> {
    diversified(db, fitted, options).0
}

/// [`diversify`]'s results, and their set: for a fill ([`diversify_onto`]), which adds to them.
pub(super) fn diversified<'a>(
    db: &'a Database,
    fitted: Vec<FittedHit>,
    options: &RerankOptions,
) -> (Vec<FittedHit>, Distinct<'a>) {
    let mut set = Distinct::new(db, options);
    let kept = diversify_onto(
        &mut set,
        Vec::with_capacity(options.k.min(fitted.len())),
        fitted,
        options,
    );
    (kept, set)
}

/// [`diversify`] after the results `kept`, whose poses make up `set`: appends candidates of
/// `fitted` (best first) that are near-identical to none of `kept` or of those appended before
/// them, up to `options.k` results in all, and adds them to `set`. (Carrying the set along,
/// rather than asking for the results' poses again each fill round, saves each round the bound
/// of every result against every one before it.)
pub(super) fn diversify_onto(
    set: &mut Distinct<'_>,
    mut kept: Vec<FittedHit>,
    fitted: Vec<FittedHit>,
    options: &RerankOptions,
) -> Vec<FittedHit> {
    debug_assert!(
        set.kept.iter().eq(kept.iter().map(|r| &r.hit.pose)),
        "the set is not the results' own"
    );
    for candidate in fitted {
        if kept.len() >= options.k {
            break;
        }
        // (The same pose can come from both readings of a mirrored search.)
        if set.admit(candidate.hit.pose) {
            kept.push(candidate);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_database;

    /// [`Distinct::admit`] as it was, pair by pair: the reference for the height sums over all
    /// kept poses at once.
    fn admitted_pair_by_pair(db: &Database, options: &RerankOptions, order: &[u32]) -> Vec<bool> {
        let mut kept: Vec<u32> = Vec::new();
        order
            .iter()
            .map(|&pose| {
                let Some(p) = db.pose(pose) else {
                    return false;
                };
                let near = kept.iter().any(|&k| {
                    let Some(other) = db.pose(k) else {
                        return false;
                    };
                    (std::ptr::eq(other.trial, p.trial)
                        && other.frame.abs_diff(p.frame) < options.min_frame_gap)
                        || k == pose
                        || (options.min_pose_distance > 0.0
                            && pose_distance_below(
                                other.joints,
                                p.joints,
                                options.min_pose_distance,
                            ))
                });
                if !near {
                    kept.push(pose);
                }
                !near
            })
            .collect()
    }

    /// `count` poses of joints anywhere in the cube of side 2 about the pelvis.
    fn random_poses(
        rng: &mut crate::synthetic::SplitMix64,
        count: usize,
    ) -> Vec<[Vec3; JOINT_COUNT]> {
        (0..count)
            .map(|_| {
                std::array::from_fn(|_| {
                    Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    )
                })
            })
            .collect()
    }

    #[test]
    fn the_near_set_answers_as_the_distance_does_at_the_limit() {
        // Pairs whose bound is their distance (all joints raised alike, or moved out from the
        // vertical alike: no turn helps), at distances a hair either side of the limit, beside
        // turned and random ones, where the bound is loose.
        use crate::synthetic::SplitMix64;
        let mut rng = SplitMix64::new(23);
        let bases = random_poses(&mut rng, 12);
        let others = random_poses(&mut rng, 12);
        let mut near_limit = 0;
        for (b, base) in bases.iter().enumerate() {
            let raised = base.map(|j| j + Vec3::Y * 0.05);
            let outward = base.map(|j| Vec3::new(j.x * 1.07, j.y, j.z * 1.07));
            let turned = base.map(|j| glam::Mat3::from_rotation_y(0.3) * j + Vec3::Y * 0.02);
            for (candidate, name) in [
                (raised, "raised"),
                (outward, "outward"),
                (turned, "turned"),
                (others[b], "random"),
            ] {
                let exact = pose_distance(base, &candidate);
                for share in [-1e-3, -1e-5, -1e-6, 0.0, 1e-6, 1e-5, 1e-3, 0.5, -0.5] {
                    let distance = exact * (1.0 + share);
                    // The pose among others: the answer is any of them.
                    let mut set = NearSet::new(distance);
                    let kept: Vec<_> = others.iter().take(b).chain([base]).collect();
                    for pose in &kept {
                        set.push(pose);
                    }
                    let expected = kept
                        .iter()
                        .any(|pose| pose_distance_below(pose, &candidate, distance));
                    if share.abs() < 1e-4 {
                        near_limit += 1;
                    }
                    assert_eq!(
                        set.near(&candidate),
                        expected,
                        "{name} pose {b}, distance {exact} x (1 + {share})"
                    );
                }
            }
        }
        assert!(near_limit > 100);
        // Off: nothing is near.
        for distance in [0.0, -1.0, f32::NAN] {
            let mut set = NearSet::new(distance);
            set.push(&bases[0]);
            assert!(!set.near(&bases[0]));
        }
    }

    #[test]
    fn the_near_set_asked_in_a_row_answers_as_the_distance_does() {
        // One set asked again and again, as the fill asks it: each pose near one of the set
        // comes before poses a hair nearer to and farther from the same one than the limit,
        // so the poses found near last are asked first, and must answer what every pair
        // would: a hit among them is a hit, and a miss among them is a miss unless another
        // pose of the set is near.
        use crate::synthetic::SplitMix64;
        let mut rng = SplitMix64::new(41);
        let distance = 0.05;
        let kept = random_poses(&mut rng, 20);
        let mut set = NearSet::new(distance);
        for pose in &kept {
            set.push(pose);
        }
        // A pose raised by `share` of the height that puts it at the limit from `base` (a
        // uniform raise has the bound as its distance, so these are the tightest pairs).
        let raised = |base: &[Vec3; JOINT_COUNT], share: f32| {
            let at_limit = 0.05 * distance / pose_distance(base, &base.map(|j| j + Vec3::Y * 0.05));
            base.map(|j| j + Vec3::Y * at_limit * share)
        };
        let (mut asked, mut near, mut far) = (0, 0, 0);
        for round in 0..3 {
            for (b, base) in kept.iter().enumerate() {
                // Back to an earlier pose now and then, so that the recent list holds several.
                let base = if round > 0 && b % 3 == 0 {
                    &kept[b / 2]
                } else {
                    base
                };
                for share in [0.5, 1.0 - 1e-5, 1.0 + 1e-5, 0.999, 1.001, 2.0, 0.0] {
                    let candidate = raised(base, share);
                    let expected = kept
                        .iter()
                        .any(|pose| pose_distance_below(pose, &candidate, distance));
                    assert_eq!(
                        set.near(&candidate),
                        expected,
                        "round {round}, pose {b}, {share} of the limit"
                    );
                    asked += 1;
                    if expected {
                        near += 1;
                    } else {
                        far += 1;
                    }
                }
            }
        }
        assert!(
            near > 100 && far > 100,
            "{near} near and {far} far of {asked}"
        );
        assert_eq!(set.recent.len(), RECENT_NEAR);
    }

    #[test]
    fn the_set_admits_what_pair_by_pair_admits() {
        // Poses repeated, nudged a little and a lot, at neighbouring and distant frames, so that
        // every rule turns some away and the height bound both rules pairs out and lets near
        // ones through to the full distance.
        use crate::db::{DbMeta, NewPose, Trial};
        use crate::synthetic::{SplitMix64, random_channels, stick_skeleton};
        let skeleton = stick_skeleton();
        let mut rng = SplitMix64::new(17);
        let mut poses = Vec::new();
        for i in 0..120u32 {
            let channels = random_channels(&skeleton, &mut rng);
            for copy in 0..4u32 {
                let nudge = [0.0, 0.5, 3.0, 12.0][copy as usize];
                let nudged = channels
                    .iter()
                    .map(|c| c + rng.range(-nudge, nudge))
                    .collect();
                // Two trials with the same frame numbers: the frame rule is per trial.
                poses.push(NewPose {
                    trial: (i % 2) as u16,
                    frame: i / 2 * 50 + copy * [1, 9, 30, 3][(i % 4) as usize] + 1,
                    channels: nudged,
                });
            }
        }
        let trial = Trial {
            frame_count: 60 * 50 + 200,
            ..Trial::default()
        };
        let db = Database::new(
            DbMeta::default(),
            crate::view::ViewSet::paper(),
            vec![skeleton],
            vec![trial.clone(), trial],
            &poses,
            None,
        )
        .expect("a valid synthetic database");
        let count = db.pose_count() as u32;
        for (min_frame_gap, min_pose_distance) in [
            (0, 0.0),
            (6, 0.0),
            (6, 0.02),
            (6, 0.1),
            (0, 0.3),
            (12, 1.0),
            (6, 5.0),
        ] {
            let options = RerankOptions {
                min_frame_gap,
                min_pose_distance,
                ..RerankOptions::default()
            };
            // Each pose twice (the second is always turned away), a missing pose, in a
            // shuffled order.
            let mut order: Vec<u32> = (0..count).chain(0..count).chain([count + 3]).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, rng.below(i as u64 + 1) as usize);
            }
            let mut set = Distinct::new(&db, &options);
            let got: Vec<bool> = order.iter().map(|&p| set.admit(p)).collect();
            let expected = admitted_pair_by_pair(&db, &options, &order);
            let admitted = expected.iter().filter(|&&a| a).count();
            // Every pose once at most; a rule turns some poses away as well.
            let rule = min_frame_gap > 0 || min_pose_distance > 0.0;
            assert!(
                admitted > 0 && admitted <= count as usize && !(rule && admitted == count as usize),
                "the rule ({min_frame_gap}, {min_pose_distance}) admitted {admitted} of {count}"
            );
            let differs = got.iter().zip(&expected).position(|(a, b)| a != b);
            assert_eq!(
                differs,
                None,
                "({min_frame_gap}, {min_pose_distance}): pose {:?} of the order",
                differs.map(|i| order[i])
            );
        }
    }

    #[test]
    fn a_carried_set_admits_what_a_fresh_one_over_all_candidates_admits() {
        // Diversity in two steps, the set carried from the first to the second (as the fill
        // runs it), against one step over both lists in a row.
        use crate::synthetic::SplitMix64;
        let db = random_database(300, 12);
        let fitted = |pose: u32| FittedHit {
            hit: crate::search::Hit {
                pose,
                feature: 0,
                view: 0,
                score: 0,
            },
            fit: super::super::ViewFit {
                view: crate::view::View::new(0.0, 0.0),
                error: pose as f32,
                overlay: crate::align::Similarity::IDENTITY,
            },
            mirrored: false,
            rank_error: 0.0,
        };
        let mut rng = SplitMix64::new(9);
        for (k, min_pose_distance) in [(20, 0.3), (60, 0.6), (300, 0.1), (5, 0.0)] {
            let options = RerankOptions {
                k,
                min_pose_distance,
                ..RerankOptions::default()
            };
            // Some poses twice, within and across the two lists.
            let all: Vec<u32> = (0..400).map(|_| rng.below(300) as u32).collect();
            let (first, second) = all.split_at(150);
            let (kept, mut set) =
                diversified(&db, first.iter().map(|&p| fitted(p)).collect(), &options);
            let carried = diversify_onto(
                &mut set,
                kept,
                second.iter().map(|&p| fitted(p)).collect(),
                &options,
            );
            let at_once = diversify(&db, all.iter().map(|&p| fitted(p)).collect(), &options);
            let poses = |hits: &[FittedHit]| hits.iter().map(|h| h.hit.pose).collect::<Vec<_>>();
            assert_eq!(
                poses(&carried),
                poses(&at_once),
                "k {k}, distance {min_pose_distance}"
            );
            assert!(!carried.is_empty() && carried.len() <= k);
        }
    }

    #[test]
    fn pose_distance_ignores_facing() {
        let db = random_database(2, 1);
        let a = *db
            .pose(0)
            .map(|p| p.joints)
            .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
        let turned = a.map(|p| glam::Mat3::from_rotation_y(1.2) * p);
        assert!(pose_distance(&a, &turned) < 1e-4);
        let b = *db
            .pose(1)
            .map(|p| p.joints)
            .unwrap_or(&[Vec3::ZERO; JOINT_COUNT]);
        assert!(pose_distance(&a, &b) > 0.05);
        // The early-stopping test agrees with the distance itself.
        let db = random_database(30, 9);
        for i in 0..30u32 {
            for j in 0..30u32 {
                let (Some(p), Some(q)) = (db.pose(i), db.pose(j)) else {
                    continue;
                };
                let d = pose_distance(p.joints, q.joints);
                for bound in [0.05f32, 0.1, 0.3, 1.0] {
                    if (d - bound).abs() > 1e-4 {
                        assert_eq!(pose_distance_below(p.joints, q.joints, bound), d < bound);
                    }
                }
            }
        }
    }
}
