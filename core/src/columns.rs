//! Every pose's joints laid out column by column for scans over all poses, and the whitening
//! that turns the affine residual into a handful of sums per pose.
//!
//! The database builds one [`JointColumns`] at load time; the affine kernel
//! ([`crate::kernels`]) reads it and the affine pool of the re-ranking ranks every pose with it.
//! The constants both sides must agree on live here: the run length ([`JointColumns::LANES`]),
//! the whitened joints' unit ([`JointColumns::WHITENED_SCALE`]), the fewest joints with
//! whitened columns ([`AFFINE_MIN_JOINTS`]) and the bound under which a set of joints counts as
//! coplanar ([`MIN_RELATIVE_DETERMINANT`]).

use crate::joints::{INPUT_ORDER, JOINT_COUNT, Joint};
use glam::Vec3;

/// Millimetres in a metre: the columns, like the database file, store joints in millimetres.
pub const MILLIMETRES_PER_METRE: f32 = 1000.0;

/// The fewest placed joints for which the affine residual ranks anything: an affine camera
/// (eight unknowns) fits four points or fewer exactly, so every pose would score 0. The
/// columns keep whitened joints from this many joints up, and the affine pool ranks no sketch
/// with fewer.
pub const AFFINE_MIN_JOINTS: usize = 5;

/// A whitening of runs: [`whiten_run`], or a build of it for wider vectors
/// ([`crate::kernels::FeatureKernel::whiten_run`]), which must give its values to the bit.
pub(crate) type WhitenRun = fn(&[[Vec3; JOINT_COUNT]], &[usize], &mut [i16]);

/// A set of joints whose centred second moments `C` (3 × 3) have `det C` at most this times
/// `(trace C)³` counts as coplanar: no affine camera is determined, and the pose ranks last.
/// The whitening ([`JointColumns`]) and the general affine kernel ([`crate::kernels`]) apply
/// the same bound, so that both kernels rank the same poses.
pub const MIN_RELATIVE_DETERMINANT: f64 = 1e-9;

/// Every pose's normalised joints (as [`crate::db::PoseRef::joints`]) stored column by column: for each
/// joint and axis, one value per pose, padded with zeros to whole [`JointColumns::LANES`]. Scans
/// over all poses then read contiguous runs that the compiler turns into vector arithmetic.
///
/// Values are 16-bit integers, half the memory of `f32`, because the scan that reads them (the
/// affine pool) is bound by memory bandwidth: joints in millimetres, which is exactly how the
/// file stores them, and the whitened joints in units of 1 / [`JointColumns::WHITENED_SCALE`]
/// (they lie within ±1).
#[derive(Clone, Debug, PartialEq)]
pub struct JointColumns {
    /// `values[(3 * joint + axis) * padded + pose]`, millimetres.
    values: Vec<i16>,
    /// The whitened joints of every pose for each set of joints a sketch drawn in the app's
    /// input order can have placed: the first 5 to 10 joints of [`INPUT_ORDER`].
    /// See [`WhitenedSet`].
    whitened: Vec<WhitenedSet>,
    poses: usize,
    padded: usize,
}

/// The whitened joints of every pose for one set of placed joints, which turn the affine
/// residual into six sums per pose (the kernel in [`crate::kernels`]).
///
/// For a pose, let `X` be its joints of the set, centred (3 × count), and `L` the Cholesky
/// factor of `X Xᵀ`. The rows of `W = L⁻¹ X` are orthonormal, and orthogonal to the vector of
/// ones (`X` is centred), so for any sketch `s` of those joints `|W s|²` is `bᵀ (X Xᵀ)⁻¹ b`
/// with `b = X s`, what the affine fit explains; and it stays the same when `W` is turned
/// (`R W` for an orthogonal `R`) or the same point is taken from every point of `s`. Two such
/// choices leave fewer values to store, and so fewer bytes for the scan to read, which on a
/// large library is what bounds it:
/// * the first joint's column is left out: with `d_k = s_k − s_0`, `W s = Σ_{k ≥ 1} w_k d_k`.
///   The first joint of every set is the pelvis, which lies near the middle of a drawing, so
///   the `d_k` are not much larger than the centred points, nor is the rounding they carry (a
///   root mean square of 1.6·10⁻⁵ of `Σ|s|²` at six and at ten joints, against 1.3 and
///   1.5·10⁻⁵ with every column kept: BENCHMARKS.md, "fewer whitened values a pose");
/// * `W` is turned (three Givens rotations) so that its second column is `(a, 0, 0)` and its
///   third `(b, c, 0)`, and those three zeros are not stored.
///
/// A pose keeps [`JointColumns::whitened_values`]`(count)` = `3 (count − 2)` values, in the
/// order of [`JointColumns::whitened_entries`]: row 0 of joint 1, rows 0 and 1 of joint 2, then
/// rows 0 to 2 of joints 3 to `count − 1` (30 values of ten joints become 24, and 15 of five
/// become 9). `runs[(run * values + e) * LANES + lane]` (a run's values contiguous) is entry
/// `e` of pose `run * LANES + lane`, times [`JointColumns::WHITENED_SCALE`]; zero for a pose
/// whose joints of the set are (nearly) coplanar (then nothing is explained and the pose ranks
/// last). The rows stay orthonormal through the turn, so every entry lies within ±1.
#[derive(Clone, Debug, PartialEq)]
struct WhitenedSet {
    /// The joints' indices, ascending (the order in which a sketch lists its placed joints).
    joints: Vec<usize>,
    runs: Vec<i16>,
}

impl JointColumns {
    /// Poses per run: the column length is a multiple of it.
    pub const LANES: usize = 16;
    /// The whitened joints' unit: a stored value `v` stands for `v / WHITENED_SCALE`.
    pub const WHITENED_SCALE: f32 = 32767.0;

    /// Whitened values kept per pose for a set of `count` joints: `3 (count − 2)` (see
    /// [`JointColumns::whitened_runs`] for the layout).
    pub const fn whitened_values(count: usize) -> usize {
        3 * count.saturating_sub(2)
    }

    /// The joint (its place in the set, `1..count`) and the row (`0..3`) of each whitened
    /// value a pose keeps for a set of `count` joints, in the order they are stored.
    pub fn whitened_entries(count: usize) -> impl Iterator<Item = (usize, usize)> {
        (1..count)
            .flat_map(|k| (0..3).map(move |row| (k, row)))
            .filter(|&(k, row)| row < k)
            .take(Self::whitened_values(count))
    }

    /// The columns of every pose's joints (metres, as [`crate::db::PoseRef::joints`]), whitened
    /// run by run with `whiten`.
    pub(crate) fn of(joints: &[[Vec3; JOINT_COUNT]], whiten: WhitenRun) -> JointColumns {
        let poses = joints.len();
        let padded = poses.next_multiple_of(Self::LANES);
        let mut values = vec![0i16; 3 * JOINT_COUNT * padded];
        // Every pass below runs on all cores, in chunks of poses: a load of the whole staged
        // library at every frame whitens 295,883 poses for each of six sets of joints.
        use rayon::prelude::*;
        // Both conversions saturate (`as` from f32), and NaN becomes 0.
        let millimetres = |v: f32| round_to_i16(v * MILLIMETRES_PER_METRE);
        // Tiles of every column over one range of poses, so that each task reads its poses
        // once and writes 30 short runs.
        const POSES_PER_TASK: usize = 4096;
        let mut tiles: Vec<Vec<&mut [i16]>> = Vec::new();
        for column in values.chunks_mut(padded.max(1)) {
            for (t, tile) in column.chunks_mut(POSES_PER_TASK).enumerate() {
                if t == tiles.len() {
                    tiles.push(Vec::with_capacity(3 * JOINT_COUNT));
                }
                tiles[t].push(tile);
            }
        }
        tiles
            .into_par_iter()
            .zip(joints.par_chunks(POSES_PER_TASK))
            .for_each(|(mut columns, poses)| {
                for (p, pose) in poses.iter().enumerate() {
                    for (j, point) in pose.iter().enumerate() {
                        for (axis, v) in point.to_array().into_iter().enumerate() {
                            columns[3 * j + axis][p] = millimetres(v);
                        }
                    }
                }
            });
        let whitened = (AFFINE_MIN_JOINTS..=JOINT_COUNT)
            .map(|count| {
                let mut set: Vec<usize> = INPUT_ORDER[..count].iter().map(|j| j.index()).collect();
                set.sort_unstable();
                Self::whitened_set(joints, padded, set, whiten)
            })
            .collect();
        JointColumns {
            values,
            whitened,
            poses,
            padded,
        }
    }

    fn whitened_set(
        joints: &[[Vec3; JOINT_COUNT]],
        padded: usize,
        set: Vec<usize>,
        whiten: WhitenRun,
    ) -> WhitenedSet {
        use rayon::prelude::*;
        /// Runs of [`JointColumns::LANES`] poses per parallel task.
        const RUNS_PER_TASK: usize = 64;
        let count = set.len();
        let mut runs = vec![0i16; Self::whitened_values(count) * padded];
        // A run's values are contiguous, so each task owns whole runs of the output, and a run
        // is whitened as one: its 16 poses side by side (`whiten_run`).
        let run_len = Self::whitened_values(count) * Self::LANES;
        runs.par_chunks_mut((run_len * RUNS_PER_TASK).max(1))
            .zip(joints.par_chunks(Self::LANES * RUNS_PER_TASK))
            .for_each(|(runs, joints)| {
                for (out, poses) in runs
                    .chunks_exact_mut(run_len.max(1))
                    .zip(joints.chunks(Self::LANES))
                {
                    whiten(poses, &set, out);
                }
            });
        WhitenedSet { joints: set, runs }
    }

    /// Poses described (the columns hold zeros after them).
    pub fn poses(&self) -> usize {
        self.poses
    }

    /// Length of every column: poses rounded up to whole [`JointColumns::LANES`].
    pub fn padded(&self) -> usize {
        self.padded
    }

    /// The whitened joints of every pose for exactly the placed joints `placed` (indices,
    /// ascending), if that set is one the columns keep: the first 5 to 10 joints of the app's
    /// input order. `None` for any other set (the affine kernel then works from the plain
    /// columns).
    ///
    /// For `count` placed joints, `runs[(run * values + e) * LANES + lane]`, with `values` =
    /// [`JointColumns::whitened_values`]`(count)`, is the `e`-th of
    /// [`JointColumns::whitened_entries`]`(count)` of pose `run * LANES + lane`: for entry
    /// `(k, row)`, row `row` of column `k` of the pose's whitened joints `R L⁻¹ X` (in units of
    /// 1 / [`JointColumns::WHITENED_SCALE`]), where `X` is its placed joints centred, `L` the
    /// Cholesky factor of `X Xᵀ` and `R` the turn that zeroes the entries below the diagonal of
    /// the second and third columns. The first joint's column is not kept: for a sketch `s` of
    /// the placed joints, `|R L⁻¹ X s|²` (what the best affine camera explains) is
    /// `Σ_rows (Σ_{(k, row)} w · (s_k − s_0))²`, summed over the x and y of the sketch.
    pub fn whitened_runs(&self, placed: &[usize]) -> Option<&[i16]> {
        self.whitened
            .iter()
            .find(|set| set.joints == placed)
            .map(|set| set.runs.as_slice())
    }

    /// Coordinate `axis` (0 = x, 1 = y, 2 = z) of joint `joint` for every pose, padded, in
    /// millimetres.
    pub fn column(&self, joint: Joint, axis: usize) -> &[i16] {
        let start = (3 * joint.index() + axis.min(2)) * self.padded;
        &self.values[start..start + self.padded]
    }
}

/// `v.round() as i16` (half away from zero, saturating, NaN to 0) without the call to `roundf`
/// that `f32::round` is on the baseline x86-64 target: `v ± 0.5` is exact in `f64` for every
/// `f32`, and the cast truncates toward zero.
#[inline]
fn round_to_i16(v: f32) -> i16 {
    let v = f64::from(v);
    (v + 0.5f64.copysign(v)) as i16
}

/// `R L⁻¹ (x_j − x̄)` for each joint `j` of `set` but the first (in entries `1..set.len()`;
/// the rest are zero), with `L Lᵀ = Σ (x_j − x̄)(x_j − x̄)ᵀ` over the set (Cholesky)
/// and `R` the turn of [`whiten_run`]; `None` when that matrix is not clearly positive
/// definite (the joints nearly coplanar) or the set is empty or out of range. The reference
/// for [`whiten_run`], one pose at a time.
#[cfg(test)]
fn whiten(joints: &[Vec3; JOINT_COUNT], set: &[usize]) -> Option<[Vec3; JOINT_COUNT]> {
    // In f64: a nearly coplanar set (an arm held straight beside the torso) makes the Cholesky
    // factor ill-conditioned, and f32 would leave rows that are no longer orthonormal.
    let mut centred = [glam::DVec3::ZERO; JOINT_COUNT];
    for (slot, &j) in centred.iter_mut().zip(set) {
        *slot = joints.get(j)?.as_dvec3();
    }
    let n = set.len().min(JOINT_COUNT);
    if n == 0 {
        return None;
    }
    let centred = &mut centred[..n];
    let mean = centred.iter().copied().sum::<glam::DVec3>() / n as f64;
    for x in centred.iter_mut() {
        *x -= mean;
    }
    let (mut c11, mut c12, mut c13, mut c22, mut c23, mut c33) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    for x in centred.iter() {
        c11 += x.x * x.x;
        c12 += x.x * x.y;
        c13 += x.x * x.z;
        c22 += x.y * x.y;
        c23 += x.y * x.z;
        c33 += x.z * x.z;
    }
    let trace = c11 + c22 + c33;
    let det = c11 * (c22 * c33 - c23 * c23) - c12 * (c12 * c33 - c13 * c23)
        + c13 * (c12 * c23 - c13 * c22);
    if det.partial_cmp(&(MIN_RELATIVE_DETERMINANT * trace * trace * trace))
        != Some(std::cmp::Ordering::Greater)
    {
        return None;
    }
    let l11 = c11.sqrt();
    let l21 = c12 / l11;
    let l31 = c13 / l11;
    let l22 = (c22 - l21 * l21).max(0.0).sqrt();
    let l32 = (c23 - l31 * l21) / l22;
    let l33 = (c33 - l31 * l31 - l32 * l32).max(0.0).sqrt();
    if !(l11 > 0.0 && l22 > 0.0 && l33 > 0.0) {
        return None;
    }
    // Forward substitution: y = L⁻¹ x, for every joint but the first.
    let mut y = [[0f64; 3]; JOINT_COUNT];
    for (y, x) in y.iter_mut().zip(centred.iter()).skip(1) {
        let y1 = x.x / l11;
        let y2 = (x.y - l21 * y1) / l22;
        let y3 = (x.z - l31 * y1 - l32 * y2) / l33;
        *y = [y1, y2, y3];
    }
    // The turns of `whiten_run`, in its order.
    let turn = |y: &mut [[f64; 3]; JOINT_COUNT], (p, q): (usize, usize), (c, s): (f64, f64)| {
        for y in y[1..n].iter_mut() {
            (y[p], y[q]) = (c * y[p] + s * y[q], c * y[q] - s * y[p]);
        }
    };
    if n >= 2 {
        let g = givens(y[1][1], y[1][2]);
        turn(&mut y, (1, 2), g);
        let g = givens(y[1][0], y[1][1]);
        turn(&mut y, (0, 1), g);
        if n >= 3 {
            let g = givens(y[2][1], y[2][2]);
            turn(&mut y, (1, 2), g);
        }
    }
    let rows: [Vec3; JOINT_COUNT] =
        std::array::from_fn(|k| Vec3::new(y[k][0] as f32, y[k][1] as f32, y[k][2] as f32));
    rows.iter().all(|y| y.is_finite()).then_some(rows)
}

/// The cosine and sine of the turn in a plane that takes `(a, b)` onto `(√(a² + b²), 0)`:
/// `(c a + s b, c b − s a)`. No turn, `(1, 0)`, when both are zero (or either is NaN).
#[inline(always)]
fn givens(a: f64, b: f64) -> (f64, f64) {
    let h = (a * a + b * b).sqrt();
    if h > 0.0 { (a / h, b / h) } else { (1.0, 0.0) }
}

/// [`whiten`] for a run of up to [`JointColumns::LANES`] poses at once, written into `out` as
/// [`WhitenedSet`] lays out a run (`out[e * LANES + lane]` for the `e`-th of
/// [`JointColumns::whitened_entries`], in units of [`JointColumns::WHITENED_SCALE`]); a pose that [`whiten`] gives `None` for, and the lanes
/// past the last pose, are left as they are (zeros).
///
/// Every step is the scalar code's expression, in its order, lane by lane over the poses: the
/// compiler turns those loops into vector arithmetic, which has no dependency chain through the
/// divisions and square roots, and the values are the scalar code's to the bit (IEEE
/// arithmetic, no fused or reordered operations). Builds of it for wider vectors inline it
/// ([`crate::kernels::FeatureKernel::whiten_run`]).
#[inline(always)]
pub(crate) fn whiten_run(poses: &[[Vec3; JOINT_COUNT]], set: &[usize], out: &mut [i16]) {
    const L: usize = JointColumns::LANES;
    let n = set.len().min(JOINT_COUNT);
    if n < 2
        || set.iter().any(|&j| j >= JOINT_COUNT)
        || out.len() < JointColumns::whitened_values(n) * L
    {
        return;
    }
    let lanes = poses.len().min(L);
    // x[k][axis][lane]: joint k of the set, centred below.
    let mut x = [[[0f64; L]; 3]; JOINT_COUNT];
    for (lane, pose) in poses.iter().enumerate().take(L) {
        for (k, &j) in set[..n].iter().enumerate() {
            for (axis, v) in pose[j].to_array().into_iter().enumerate() {
                x[k][axis][lane] = f64::from(v);
            }
        }
    }
    let mut mean = [[0f64; L]; 3];
    for joint in &x[..n] {
        for (mean, values) in mean.iter_mut().zip(joint) {
            for l in 0..L {
                mean[l] += values[l];
            }
        }
    }
    for axis in &mut mean {
        for value in axis.iter_mut() {
            *value /= n as f64;
        }
    }
    for joint in &mut x[..n] {
        for (values, mean) in joint.iter_mut().zip(&mean) {
            for l in 0..L {
                values[l] -= mean[l];
            }
        }
    }
    let zero = [0f64; L];
    let (mut c11, mut c12, mut c13, mut c22, mut c23, mut c33) =
        (zero, zero, zero, zero, zero, zero);
    for [px, py, pz] in &x[..n] {
        for l in 0..L {
            c11[l] += px[l] * px[l];
            c12[l] += px[l] * py[l];
            c13[l] += px[l] * pz[l];
            c22[l] += py[l] * py[l];
            c23[l] += py[l] * pz[l];
            c33[l] += pz[l] * pz[l];
        }
    }
    let (mut l11, mut l21, mut l31, mut l22, mut l32, mut l33) =
        (zero, zero, zero, zero, zero, zero);
    let mut valid = [false; L];
    for l in 0..L {
        let trace = c11[l] + c22[l] + c33[l];
        let det = c11[l] * (c22[l] * c33[l] - c23[l] * c23[l])
            - c12[l] * (c12[l] * c33[l] - c13[l] * c23[l])
            + c13[l] * (c12[l] * c23[l] - c13[l] * c22[l]);
        l11[l] = c11[l].sqrt();
        l21[l] = c12[l] / l11[l];
        l31[l] = c13[l] / l11[l];
        l22[l] = (c22[l] - l21[l] * l21[l]).max(0.0).sqrt();
        l32[l] = (c23[l] - l31[l] * l21[l]) / l22[l];
        l33[l] = (c33[l] - l31[l] * l31[l] - l32[l] * l32[l]).max(0.0).sqrt();
        // NaN fails every comparison, as `partial_cmp` is not `Greater` for it.
        valid[l] = det > MIN_RELATIVE_DETERMINANT * trace * trace * trace
            && l11[l] > 0.0
            && l22[l] > 0.0
            && l33[l] > 0.0;
    }
    // Forward substitution, y = L⁻¹ x, for every joint but the first (whose column is not
    // kept: `WhitenedSet`).
    let mut y = [[[0f64; L]; 3]; JOINT_COUNT];
    for ([px, py, pz], y) in x[1..n].iter().zip(&mut y[1..n]) {
        for l in 0..L {
            let y1 = px[l] / l11[l];
            let y2 = (py[l] - l21[l] * y1) / l22[l];
            let y3 = (pz[l] - l31[l] * y1 - l32[l] * y2) / l33[l];
            y[0][l] = y1;
            y[1][l] = y2;
            y[2][l] = y3;
        }
    }
    // The turn `R` that leaves the second column `(a, 0, 0)` and the third `(b, c, 0)`: three
    // Givens rotations of the rows, each applied to every kept column.
    let turn = |y: &mut [[[f64; L]; 3]; JOINT_COUNT], (p, q): (usize, usize), k: usize| {
        let mut cs = [(1.0, 0.0); L];
        for (l, cs) in cs.iter_mut().enumerate() {
            *cs = givens(y[k][p][l], y[k][q][l]);
        }
        for y in y[1..n].iter_mut() {
            for (l, &(c, s)) in cs.iter().enumerate() {
                (y[p][l], y[q][l]) = (c * y[p][l] + s * y[q][l], c * y[q][l] - s * y[p][l]);
            }
        }
    };
    if n >= 2 {
        turn(&mut y, (1, 2), 1);
        turn(&mut y, (0, 1), 1);
        if n >= 3 {
            turn(&mut y, (1, 2), 2);
        }
    }
    // In f32 as stored.
    let mut rows = [[[0f32; L]; 3]; JOINT_COUNT];
    for (rows, y) in rows[1..n].iter_mut().zip(&y[1..n]) {
        for (row, y) in rows.iter_mut().zip(y) {
            for l in 0..L {
                row[l] = y[l] as f32;
            }
        }
    }
    for y in &rows[1..n] {
        for axis in y {
            for l in 0..L {
                valid[l] &= axis[l].is_finite();
            }
        }
    }
    for (e, (k, row)) in JointColumns::whitened_entries(n).enumerate() {
        let out = &mut out[e * L..(e + 1) * L];
        let values = &rows[k][row];
        for l in 0..lanes {
            if valid[l] {
                out[l] = round_to_i16(values[l] * JointColumns::WHITENED_SCALE);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_to_i16_is_f32_round() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut values = vec![
            0.5f32,
            -0.5,
            1.5,
            -2.5,
            0.49999997,
            -0.49999997,
            32767.4,
            32767.6,
            -32768.6,
            1e9,
            -1e9,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
        ];
        for _ in 0..100_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            values.push(f32::from_bits(state as u32) % 40_000.0);
            values.push((state >> 40) as f32 / 256.0 - 20_000.0);
        }
        for v in values {
            assert_eq!(round_to_i16(v), v.round() as i16, "{v}");
        }
    }

    #[test]
    fn runs_of_poses_are_whitened_as_pose_by_pose() {
        let mut rng = crate::synthetic::SplitMix64::new(0x9e37_79b9_7f4a_7c15);
        let mut next = move || rng.next_f32();
        // Random poses (a partial last run), poses in a plane, on a line and on one point
        // (coplanar: no whitening), a tiny pose and one with a joint repeated.
        let mut joints: Vec<[Vec3; JOINT_COUNT]> = (0..203)
            .map(|_| std::array::from_fn(|_| Vec3::new(next(), next(), next()) - 0.5))
            .collect();
        joints[3] = std::array::from_fn(|j| Vec3::new(next(), next(), 0.0) * (j as f32));
        // Nearly in a plane: positive definite, but under the relative bound.
        joints[5] = std::array::from_fn(|_| Vec3::new(next(), next(), 1e-5 * next()));
        joints[17] = std::array::from_fn(|j| Vec3::splat(j as f32 * 0.1));
        joints[18] = [Vec3::new(0.2, -0.1, 0.3); JOINT_COUNT];
        joints[40] = std::array::from_fn(|_| (Vec3::new(next(), next(), next()) - 0.5) * 1e-4);
        joints[41][4] = joints[41][2];
        for kernel in crate::kernels::FeatureKernel::available() {
            let columns = JointColumns::of(&joints, kernel.whiten_run());
            runs_match_poses(&columns, &joints, kernel);
        }
    }

    /// Checks every whitened value of `columns` against [`whiten`] of `joints`.
    fn runs_match_poses(
        columns: &JointColumns,
        joints: &[[Vec3; JOINT_COUNT]],
        kernel: crate::kernels::FeatureKernel,
    ) {
        for count in AFFINE_MIN_JOINTS..=JOINT_COUNT {
            let mut set: Vec<usize> = INPUT_ORDER[..count].iter().map(|j| j.index()).collect();
            set.sort_unstable();
            let Some(runs) = columns.whitened_runs(&set) else {
                panic!("a set for {count} joints");
            };
            let lanes = JointColumns::LANES;
            for (p, pose) in joints.iter().enumerate() {
                let (run, lane) = (p / lanes, p % lanes);
                let expected = whiten(pose, &set);
                let values = JointColumns::whitened_values(count);
                for (e, (k, row)) in JointColumns::whitened_entries(count).enumerate() {
                    let got = runs[(run * values + e) * lanes + lane];
                    let want = expected.map_or(0, |rows| {
                        round_to_i16(rows[k].to_array()[row] * JointColumns::WHITENED_SCALE)
                    });
                    assert_eq!(
                        got, want,
                        "{kernel:?}: pose {p}, {count} joints, joint {k}, row {row}"
                    );
                }
            }
            assert!(whiten(&joints[17], &set).is_none() && whiten(&joints[18], &set).is_none());
        }
    }
}
