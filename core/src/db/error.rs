//! Errors from reading and writing a database: what is wrong, at which byte offset, and for a
//! file, which file.

use super::format::{FORMAT_VERSION, HEADER_LEN};
use crate::skeleton::SkeletonError;
use std::path::PathBuf;

/// Errors from reading a database.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// Fewer bytes than the header.
    #[error("file is {len} bytes, shorter than the {HEADER_LEN}-byte header")]
    TooShort {
        /// Bytes present.
        len: usize,
    },
    /// The magic is wrong.
    #[error("not a Kamae database: bytes 0..8 are {found:02x?}, expected \"KAMAEDB\\0\"")]
    BadMagic {
        /// The first bytes found.
        found: Vec<u8>,
    },
    /// A newer format than this build reads.
    #[error(
        "format version {found} (byte offset 8) is newer than this build of Kamae reads (up to {FORMAT_VERSION}); update Kamae"
    )]
    NewerVersion {
        /// The version found.
        found: u32,
    },
    /// A file written by an older build of Kamae: the format has changed since, and the file
    /// is rebuilt from its mocap files.
    #[error(
        "format version {found} (byte offset 8) is older than this build of Kamae reads (version {FORMAT_VERSION}); rebuild it from its mocap files with `kamae-builder build --input DIR --output FILE`"
    )]
    OlderVersion {
        /// The version found.
        found: u32,
    },
    /// A version that no build of Kamae ever wrote (0).
    #[error(
        "format version {found} (byte offset 8) is not one this build reads (expected {FORMAT_VERSION})"
    )]
    UnsupportedVersion {
        /// The version found.
        found: u32,
    },
    /// The payload length in the header disagrees with the file.
    #[error(
        "header (byte offset 12) declares a payload of {declared} bytes but {actual} bytes follow the header"
    )]
    LengthMismatch {
        /// Declared length.
        declared: u64,
        /// Bytes present after the header.
        actual: u64,
    },
    /// The checksum disagrees: the payload is corrupt.
    #[error(
        "payload checksum is {actual:016x} but the header (byte offset 20) says {expected:016x}: the file is corrupt"
    )]
    Checksum {
        /// From the header.
        expected: u64,
        /// Of the payload.
        actual: u64,
    },
    /// The payload does not decode.
    #[error("payload does not decode (starting at byte offset {HEADER_LEN}): {0}")]
    Decode(String),
    /// Trailing bytes after the decoded payload.
    #[error("{0} unexpected bytes after the payload's last table")]
    TrailingBytes(usize),
    /// The decoded tables are inconsistent.
    #[error("invalid database: {0}")]
    Invalid(String),
    /// A skeleton is malformed.
    #[error("invalid skeleton {index}: {source}")]
    Skeleton {
        /// Skeleton index.
        index: usize,
        /// What is wrong.
        source: SkeletonError,
    },
}

/// An error reading or writing a database file, with its path.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    // The cause is part of the message and deliberately not a `source`, so that error chains
    // do not print it twice.
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        error: std::io::Error,
    },
    /// The file's content is not a valid database.
    #[error("{path}: {error}")]
    Db {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: DbError,
    },
}
