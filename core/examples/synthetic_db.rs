//! Writes a synthetic database: `cargo run -p kamae-core --example synthetic_db -- OUT POSES`.
//!
//! Useful for UI work and tests that must not depend on the real motion-capture data.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: synthetic_db OUT [POSES]")?;
    let poses: usize = args.next().map(|p| p.parse()).transpose()?.unwrap_or(2000);
    let db = kamae_core::synthetic::random_database(poses, 42);
    db.save(std::path::Path::new(&out))?;
    println!(
        "{out}: {} poses, {} features",
        db.pose_count(),
        db.feature_count()
    );
    Ok(())
}
