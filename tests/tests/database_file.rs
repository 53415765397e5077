//! The database file: round trips, and damaged files giving errors instead of panics.

use kamae_core::Database;
use kamae_core::db::{DbError, FORMAT_VERSION, HEADER_LEN};
use kamae_core::synthetic::random_database;

fn sample_bytes() -> Vec<u8> {
    random_database(40, 9).to_bytes()
}

#[test]
fn a_saved_database_loads_back_equal_from_bytes_and_from_a_file() {
    let db = random_database(60, 4);
    let back = Database::from_bytes(&db.to_bytes()).expect("round trip");
    assert_eq!(back, db);
    let dir = std::env::temp_dir().join(format!("kamae-tests-db-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("x.kamae");
    db.save(&path).expect("save");
    assert_eq!(Database::load(&path).expect("load"), db);
    let missing = Database::load(&dir.join("missing.kamae")).expect_err("missing file");
    assert!(missing.to_string().contains("missing.kamae"), "{missing}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_embedded_default_database_loads() {
    let bytes = include_bytes!("../../assets/default.kamae");
    let db = Database::from_bytes(bytes).expect("the shipped database must load");
    assert!(db.pose_count() > 0 && db.feature_count() > 0);
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = sample_bytes();
    // Every prefix up to the header and a sample of the rest (each must fail cleanly).
    let step = (bytes.len() / 400).max(1);
    for len in (0..HEADER_LEN + 8).chain((HEADER_LEN..bytes.len()).step_by(step)) {
        assert!(
            Database::from_bytes(&bytes[..len]).is_err(),
            "prefix of {len} bytes loaded"
        );
    }
}

#[test]
fn bit_flips_are_caught() {
    let bytes = sample_bytes();
    let step = (bytes.len() / 300).max(1);
    for at in (0..bytes.len()).step_by(step) {
        for bit in [0u8, 3, 7] {
            let mut damaged = bytes.clone();
            damaged[at] ^= 1 << bit;
            assert!(
                Database::from_bytes(&damaged).is_err(),
                "flip at byte {at} bit {bit} loaded"
            );
        }
    }
}

#[test]
fn a_flipped_payload_with_a_fixed_checksum_is_still_rejected_or_valid() {
    // Past the checksum, the decoder and validator must never panic on any single-byte change.
    let bytes = sample_bytes();
    let payload = &bytes[HEADER_LEN..];
    let step = (payload.len() / 500).max(1);
    for at in (0..payload.len()).step_by(step) {
        let mut damaged = payload.to_vec();
        damaged[at] = damaged[at].wrapping_add(0x55);
        let _ = Database::from_payload(&damaged);
    }
}

#[test]
fn empty_wrong_magic_and_wrong_version_files_are_named_errors() {
    assert!(matches!(
        Database::from_bytes(&[]),
        Err(DbError::TooShort { .. })
    ));
    let mut bytes = sample_bytes();
    bytes[0] = b'X';
    assert!(matches!(
        Database::from_bytes(&bytes),
        Err(DbError::BadMagic { .. })
    ));
    let mut bytes = sample_bytes();
    bytes[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let err = Database::from_bytes(&bytes).expect_err("newer version");
    assert!(matches!(err, DbError::NewerVersion { .. }));
    assert!(err.to_string().contains("newer"), "{err}");
    bytes[8..12].copy_from_slice(&0u32.to_le_bytes());
    assert!(matches!(
        Database::from_bytes(&bytes),
        Err(DbError::UnsupportedVersion { found: 0 })
    ));
}
