//! The `query` JSON-lines protocol: `parse_request` on the input as one line, and `serve` on
//! the input as a stream of lines against a small synthetic database. Every answer must be one
//! line of valid JSON: results or an error.
#![no_main]

use kamae_builder::query::{parse_request, serve};
use kamae_core::Database;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn db() -> &'static Database {
    static DB: OnceLock<Database> = OnceLock::new();
    DB.get_or_init(|| kamae_core::synthetic::random_database(40, 11))
}

fuzz_target!(|data: &[u8]| {
    let db = db();
    // A query may ask for up to MAX_K (10,000) results, and the re-ranking reserves room for
    // k of them (48 bytes each) whatever the database's size: allow 2 MiB for that.
    let _run = kamae_fuzz::Run::start_with_floor(data.len(), 2 << 20);
    if let Ok(line) = std::str::from_utf8(data)
        && let Ok(request) = parse_request(line)
    {
        assert!(request.k <= kamae_builder::query::MAX_K);
        assert!(request.tolerance.is_finite() && request.tolerance >= 0.0);
        assert!(request.sketch.iter().flatten().all(|p| p.is_finite()));
    }
    let mut out = Vec::new();
    let stats = serve(db, data, &mut out).expect("writing to memory cannot fail");
    let mut lines = 0;
    for line in out.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
        lines += 1;
        let value: serde_json::Value = match serde_json::from_slice(line) {
            Ok(v) => v,
            Err(e) => panic!(
                "answer is not JSON ({e}): {}",
                String::from_utf8_lossy(line)
            ),
        };
        assert!(
            value.get("results").is_some() != value.get("error").is_some(),
            "answer is neither results nor an error: {value}"
        );
        // Numbers stay numbers: a non-finite result would be written as `null`.
        for result in value["results"].as_array().into_iter().flatten() {
            for xy in result["joints2d"]
                .as_object()
                .into_iter()
                .flat_map(|m| m.values())
            {
                assert!(
                    xy[0].is_number() && xy[1].is_number(),
                    "joint laid at {xy}: {value}"
                );
            }
        }
    }
    assert_eq!(lines, stats.answered + stats.errors);
    // Per answered line.
    kamae_fuzz::tally(stats.answered as u64, stats.errors as u64);
});
