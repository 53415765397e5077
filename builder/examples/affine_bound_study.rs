//! Could block bounds make the affine pool sub-linear? A study on a real library:
//!
//! `cargo run --release -p kamae-builder --example affine_bound_study -- DB [--sketches N] [--seed S]`
//!
//! The affine pool ranks every pose by the residual of the best affine camera, which is the
//! distance of the centred sketch `S` (n × 2) from the 3-dimensional column space of the pose's
//! centred joints: `r_p = ‖(I − P_p) S‖²`, with `P_p` the orthogonal projector onto it. For a
//! run of neighbouring poses with a centre pose `c`, `‖(I − P_p) S‖ ≥ ‖(I − P_c) S‖ −
//! ‖P_p − P_c‖ ‖S‖`, so one residual and one radius `δ = max_p ‖P_p − P_c‖` bound the whole
//! run from below. This is the tightest bound of that family (a stored, quantised centre and a
//! stored basis can only be looser), so the share of runs it skips is the most such a bound
//! could save.
//!
//! For runs of 16, 8 and 4 poses (centre: the middle pose; `δ` taken as `‖P_p − P_c‖_F / √2`,
//! which is at least the spectral norm for projectors of equal rank), it prints the radii's
//! quantiles and, over `N` of the evaluation's simulated sketches (10 joints), the share of
//! runs whose bound exceeds the 100th best residual (the pool's bar), which a bounded pool
//! could skip. All arithmetic is in `f64` from the database's joints.
//!
//! A second table asks the same of a cheaper first pass: the stored whitened joints (16-bit)
//! rounded to 8 bits, half the bytes to read. With `|w − q| ≤ δ` per value (`δ` = half a step of
//! 1/127, and the 16-bit rounding), each of a pose's six sums is off by at most `δ ‖s‖₁`, which
//! bounds the explained part from above and the residual from below (less a relative margin of
//! 1e-4 for the kernels' `f32` rounding). It prints the share of poses, and of 16-pose runs (the
//! kernel's unit of work), whose bound does not exceed the pool's bar: those a second, exact
//! pass would still have to read, and how often the bound exceeded the exact residual (it must
//! never).
//!
//! A third table bounds each 16-pose run (the kernel's unit of work, which a skip must spare
//! whole) by its sub-runs of 16, 8 or 4 poses, each with its own centre and radius, at three
//! bars: the 100th best residual (the pool's) and the 640th and 3,840th (a fill's first batch
//! for 20 or 120 results). A first pass reads one pose in every sub-run; the last columns are
//! the bytes read, centres and runs left together, against today's single pass.

use glam::{DVec3, Vec3};
use kamae_builder::eval::{BONE_CHANGE, Drawing, random_view, simulate_sketch};
use kamae_core::columns::JointColumns;
use kamae_core::synthetic::SplitMix64;
use kamae_core::{Database, JOINT_COUNT, Sketch};
use std::path::PathBuf;

/// The affine pool's size in the product query.
const POOL: usize = 100;

/// An orthonormal basis (three columns over the ten joints) of a pose's centred joints, by
/// Gram-Schmidt; `None` when they are (nearly) coplanar.
fn basis(joints: &[Vec3; JOINT_COUNT]) -> Option<[[f64; JOINT_COUNT]; 3]> {
    let mean = joints.iter().map(|v| v.as_dvec3()).sum::<DVec3>() / JOINT_COUNT as f64;
    let mut columns = [[0f64; JOINT_COUNT]; 3];
    for (k, joint) in joints.iter().enumerate() {
        let x = joint.as_dvec3() - mean;
        columns[0][k] = x.x;
        columns[1][k] = x.y;
        columns[2][k] = x.z;
    }
    for a in 0..3 {
        let (done, rest) = columns.split_at_mut(a);
        let column = &mut rest[0];
        for earlier in done.iter() {
            let d: f64 = column.iter().zip(earlier).map(|(x, y)| x * y).sum();
            for (x, y) in column.iter_mut().zip(earlier) {
                *x -= d * y;
            }
        }
        let norm = column.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < 1e-9 {
            return None;
        }
        for v in column.iter_mut() {
            *v /= norm;
        }
    }
    Some(columns)
}

/// `‖P_a − P_b‖_F / √2` for two bases.
fn distance(a: &[[f64; JOINT_COUNT]; 3], b: &[[f64; JOINT_COUNT]; 3]) -> f64 {
    let mut overlap = 0.0;
    for u in a {
        for v in b {
            let d: f64 = u.iter().zip(v).map(|(x, y)| x * y).sum();
            overlap += d * d;
        }
    }
    ((6.0 - 2.0 * overlap).max(0.0)).sqrt() / 2f64.sqrt()
}

/// `‖(I − P) S‖²` for a basis and a centred sketch given as its two columns.
fn residual(basis: &Option<[[f64; JOINT_COUNT]; 3]>, s: &[[f64; JOINT_COUNT]; 2]) -> f64 {
    let total: f64 = s.iter().flatten().map(|v| v * v).sum();
    let Some(basis) = basis else {
        return total;
    };
    let explained: f64 = s
        .iter()
        .flat_map(|column| {
            basis.iter().map(move |u| {
                let d: f64 = u.iter().zip(column).map(|(x, y)| x * y).sum();
                d * d
            })
        })
        .sum();
    (total - explained).max(0.0)
}

/// The radius of each of the first `count` runs of `size` poses: the largest distance of a
/// pose's basis from the run's centre's (its middle pose), infinite where either is coplanar.
fn radii(bases: &[Option<[[f64; JOINT_COUNT]; 3]>], size: usize, count: usize) -> Vec<f64> {
    (0..count)
        .map(|run| {
            let centre = &bases[run * size + size / 2];
            (run * size..(run + 1) * size)
                .map(|p| match (centre, &bases[p]) {
                    (Some(c), Some(b)) => distance(c, b),
                    _ => f64::INFINITY,
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((q * sorted.len() as f64) as usize).min(sorted.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut path = None;
    let (mut sketches, mut seed) = (20usize, 1u64);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--sketches" => sketches = args.next().ok_or("--sketches N")?.parse()?,
            "--seed" => seed = args.next().ok_or("--seed S")?.parse()?,
            _ => path = Some(PathBuf::from(arg)),
        }
    }
    let path = path.ok_or("usage: affine_bound_study DB [--sketches N] [--seed S]")?;
    let db = Database::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let poses = db.pose_count();
    let bases: Vec<_> = (0..poses as u32)
        .map(|p| db.pose(p).and_then(|pose| basis(pose.joints)))
        .collect();
    let mut rng = SplitMix64::new(seed);
    let mut kept: Vec<Sketch> = Vec::new();
    let drawn: Vec<[[f64; JOINT_COUNT]; 2]> = (0..sketches)
        .filter_map(|_| {
            let pose = db.pose(rng.below(poses as u64) as u32)?;
            let drawing = Drawing {
                view: random_view(&mut rng),
                jitter: 0.05,
                placed: JOINT_COUNT,
                bone_change: BONE_CHANGE,
            };
            let sketch = simulate_sketch(pose.joints, &drawing, &mut rng);
            kept.push(sketch);
            let points: Vec<glam::DVec2> = sketch
                .iter()
                .map(|p| p.unwrap_or_default().as_dvec2())
                .collect();
            let mean = points.iter().copied().sum::<glam::DVec2>() / JOINT_COUNT as f64;
            let mut columns = [[0f64; JOINT_COUNT]; 2];
            for (k, p) in points.iter().enumerate() {
                columns[0][k] = p.x - mean.x;
                columns[1][k] = p.y - mean.y;
            }
            Some(columns)
        })
        .collect();
    println!(
        "{}: {poses} poses, {} sketches of 10 joints, pool of {POOL}",
        path.display(),
        drawn.len()
    );
    println!(
        "\n| poses per run | radius q10 | q50 | q90 | 100th residual / Σ|s|², median | runs a bound skips, median | least | most |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for lanes in [16usize, 8, 4] {
        let runs = poses / lanes;
        let radius = radii(bases.as_slice(), lanes, runs);
        let mut sorted = radius.clone();
        sorted.sort_by(f64::total_cmp);
        let (mut skipped, mut bars) = (Vec::new(), Vec::new());
        for s in &drawn {
            let total: f64 = s.iter().flatten().map(|v| v * v).sum();
            let mut residuals: Vec<f64> = bases.iter().map(|b| residual(b, s)).collect();
            let mut ranked = residuals.clone();
            ranked.select_nth_unstable_by(POOL - 1, f64::total_cmp);
            let bar = ranked[POOL - 1];
            bars.push(bar / total);
            let skip = (0..runs)
                .filter(|&run| {
                    let centre = residuals[run * lanes + lanes / 2].sqrt();
                    let least = (centre - radius[run] * total.sqrt()).max(0.0);
                    least * least > bar
                })
                .count();
            skipped.push(skip as f64 / runs as f64);
            residuals.clear();
        }
        skipped.sort_by(f64::total_cmp);
        bars.sort_by(f64::total_cmp);
        println!(
            "| {lanes} | {:.4} | {:.4} | {:.4} | {:.5} | {:.1}% | {:.1}% | {:.1}% |",
            quantile(&sorted, 0.1),
            quantile(&sorted, 0.5),
            quantile(&sorted, 0.9),
            quantile(&bars, 0.5),
            100.0 * quantile(&skipped, 0.5),
            100.0 * skipped.first().copied().unwrap_or(0.0),
            100.0 * skipped.last().copied().unwrap_or(0.0),
        );
    }
    eight_bit_bound_table(&db, &kept)?;
    sub_run_table(&bases, &drawn);
    Ok(())
}

/// The third table: 16-pose runs (the kernel's unit of work, which a skip must spare whole)
/// bounded by the centres of their sub-runs of 16, 8 or 4 poses, each with its own radius: a run
/// is skipped when every sub-run's bound exceeds the bar. The bars are the 100th best residual
/// (the pool's) and the 640th and 3,840th (a fill's first batch: 20 or 120 poses wanted, 32
/// looked at per pose). A first pass reads the centres, one pose in every sub-run.
fn sub_run_table(bases: &[Option<[[f64; JOINT_COUNT]; 3]>], drawn: &[[[f64; JOINT_COUNT]; 2]]) {
    const RUN: usize = 16;
    let runs = bases.len() / RUN;
    println!(
        "\n| sub-run | centres read | bar | 16-pose runs skipped, median | q10 | bytes read vs today, median | q90 |"
    );
    println!("|---|---|---|---|---|---|---|");
    for sub in [16usize, 8, 4] {
        let per_run = RUN / sub;
        let radius = radii(bases, sub, runs * per_run);
        for depth in [100usize, 640, 3840] {
            let mut skipped = Vec::new();
            for s in drawn {
                let total: f64 = s.iter().flatten().map(|v| v * v).sum();
                let residuals: Vec<f64> = bases.iter().map(|b| residual(b, s)).collect();
                let mut ranked = residuals.clone();
                ranked.select_nth_unstable_by(depth - 1, f64::total_cmp);
                let bar = ranked[depth - 1];
                let skip = (0..runs)
                    .filter(|&run| {
                        (run * per_run..(run + 1) * per_run).all(|s| {
                            let centre = residuals[s * sub + sub / 2].sqrt();
                            let least = (centre - radius[s] * total.sqrt()).max(0.0);
                            least * least > bar
                        })
                    })
                    .count();
                skipped.push(skip as f64 / runs as f64);
            }
            skipped.sort_by(f64::total_cmp);
            let centres = 1.0 / sub as f64;
            let median = quantile(&skipped, 0.5);
            let q10 = quantile(&skipped, 0.1);
            println!(
                "| {sub} | {:.1}% | {depth}th | {:.1}% | {:.1}% | {:.0}% | {:.0}% |",
                100.0 * centres,
                100.0 * median,
                100.0 * q10,
                100.0 * (centres + 1.0 - median),
                100.0 * (centres + 1.0 - q10),
            );
        }
    }
}

/// The second table: how much of the affine pass an 8-bit first pass could leave out.
fn eight_bit_bound_table(
    db: &Database,
    sketches: &[Sketch],
) -> Result<(), Box<dyn std::error::Error>> {
    const LANES: usize = JointColumns::LANES;
    let columns = db.joint_columns();
    let scale = JointColumns::WHITENED_SCALE;
    // Half an 8-bit step, and the 16-bit rounding the stored values already carry.
    let delta = 0.5 / 127.0 + 0.5 / scale;
    let (mut poses_left, mut runs_left, mut violations) = (Vec::new(), Vec::new(), 0usize);
    for sketch in sketches {
        let Some(residuals) = kamae_core::fit::affine_residuals(db, sketch) else {
            continue;
        };
        // The kernel's units: the sketch as the fit scales it, centred.
        let Some(unit) = kamae_core::query::sketch_scale(sketch) else {
            continue;
        };
        let placed: Vec<usize> = (0..JOINT_COUNT).filter(|&j| sketch[j].is_some()).collect();
        let points: Vec<glam::Vec2> = placed
            .iter()
            .filter_map(|&j| sketch[j].map(|p| p / unit))
            .collect();
        let mean = points.iter().copied().sum::<glam::Vec2>() / points.len() as f32;
        let centred: Vec<glam::Vec2> = points.iter().map(|p| *p - mean).collect();
        let ss: f32 = centred.iter().map(|p| p.length_squared()).sum();
        // The stored values multiply the points less the first one (no column is kept for
        // the first joint: `JointColumns::whitened_runs`).
        let Some(&first) = centred.first() else {
            continue;
        };
        let differences: Vec<glam::Vec2> = centred.iter().map(|p| *p - first).collect();
        let l1 = differences
            .iter()
            .fold(glam::Vec2::ZERO, |sum, p| sum + p.abs());
        let Some(whitened) = columns.whitened_runs(&placed) else {
            continue;
        };
        let mut ranked = residuals.clone();
        ranked.select_nth_unstable_by(POOL - 1, f32::total_cmp);
        let bar = ranked[POOL - 1];
        let n = placed.len();
        let values = JointColumns::whitened_values(n);
        let (mut poses, mut runs) = (0usize, 0usize);
        for run in 0..residuals.len().div_ceil(LANES) {
            let mut any = false;
            for lane in 0..LANES {
                let p = run * LANES + lane;
                let Some(&exact) = residuals.get(p) else {
                    break;
                };
                let (mut ax, mut ay) = ([0f32; 3], [0f32; 3]);
                for (e, (k, row)) in JointColumns::whitened_entries(n).enumerate() {
                    let stored = f32::from(whitened[(run * values + e) * LANES + lane]);
                    let q = (stored / scale * 127.0).round() / 127.0;
                    let d = differences[k];
                    ax[row] += q * d.x;
                    ay[row] += q * d.y;
                }
                let explained: f32 = ax
                    .iter()
                    .map(|a| (a.abs() + delta * l1.x).powi(2))
                    .sum::<f32>()
                    + ay.iter()
                        .map(|a| (a.abs() + delta * l1.y).powi(2))
                        .sum::<f32>();
                let bound = ss - explained - 1e-4 * ss;
                if bound > exact {
                    violations += 1;
                }
                if bound <= bar {
                    poses += 1;
                    any = true;
                }
            }
            runs += usize::from(any);
        }
        poses_left.push(poses as f64 / residuals.len() as f64);
        runs_left.push(runs as f64 / residuals.len().div_ceil(LANES) as f64);
    }
    poses_left.sort_by(f64::total_cmp);
    runs_left.sort_by(f64::total_cmp);
    println!("\n| 8-bit first pass | median | q90 | most |");
    println!("|---|---|---|---|");
    for (name, shares) in [
        ("poses to score exactly", &poses_left),
        ("16-pose runs to read again", &runs_left),
    ] {
        println!(
            "| {name} | {:.1}% | {:.1}% | {:.1}% |",
            100.0 * quantile(shares, 0.5),
            100.0 * quantile(shares, 0.9),
            100.0 * shares.last().copied().unwrap_or(0.0),
        );
    }
    println!("\nbounds above the exact residual: {violations}");
    Ok(())
}
