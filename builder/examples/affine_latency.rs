//! The affine pass alone: every pose's affine residual for one sketch, timed one sketch at a
//! time, on one or more databases:
//!
//! `cargo run --release -p kamae-builder --example affine_latency -- DB [DB ...] [--sketches N]`
//!
//! This is the step of the product query that reads the whitened joint columns of every pose
//! (`kamae_core::fit::affine_residuals`), and on a large library the step that grows with it.
//! The sketches are the evaluation's (`kamae_builder::eval`): poses of each database, each from
//! a random view, bones up to 15% long or short, 5% jitter, with 6, 8 and 10 joints placed in
//! the app's input order (seed 3). It uses the thread pool as the query does (set
//! `RAYON_NUM_THREADS=1` for one thread). Prints the CPU model, then one line per database:
//! the median and p90 in microseconds at each joint count. Compare two builds by running them
//! one after the other, several times over, in one session.

#[path = "common/mod.rs"]
mod common;
use common::{cpu_model, percentile};
use kamae_builder::eval::{BONE_CHANGE, Drawing, random_view, simulate_sketch};
use kamae_core::Database;
use kamae_core::synthetic::SplitMix64;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut paths: Vec<PathBuf> = Vec::new();
    let mut sketches = 400usize;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--sketches" => sketches = args.next().ok_or("--sketches N")?.parse()?,
            _ => paths.push(PathBuf::from(arg)),
        }
    }
    if paths.is_empty() || sketches == 0 {
        return Err("usage: affine_latency DB [DB ...] [--sketches N]".into());
    }
    println!("CPU: {}; {sketches} sketches a cell", cpu_model());
    for path in &paths {
        let db = Database::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut line = path.file_name().map_or_else(
            || path.display().to_string(),
            |f| f.to_string_lossy().into_owned(),
        );
        for placed in [6usize, 8, 10] {
            let mut rng = SplitMix64::new(3);
            let mut micros = Vec::with_capacity(sketches);
            for _ in 0..sketches {
                let Some(pose) = db.pose(rng.below(db.pose_count() as u64) as u32) else {
                    continue;
                };
                let drawing = Drawing {
                    view: random_view(&mut rng),
                    jitter: 0.05,
                    placed,
                    bone_change: BONE_CHANGE,
                };
                let sketch = simulate_sketch(pose.joints, &drawing, &mut rng);
                let started = Instant::now();
                let residuals = kamae_core::fit::affine_residuals(&db, &sketch);
                micros.push(started.elapsed().as_micros() as u64);
                std::hint::black_box(residuals);
            }
            micros.sort_unstable();
            line += &format!(
                " | {placed} joints: median {} µs, p90 {} µs",
                percentile(&micros, 0.5),
                percentile(&micros, 0.9)
            );
        }
        println!("{line}");
    }
    Ok(())
}
