//! Reading BVH (Biovision hierarchy) motion capture into Kamae's skeletons and channel values.
//!
//! * [`parse_bvh`] / [`read_bvh_file`] read the text into a [`Bvh`]: the joints (names,
//!   offsets, channels in any order, End Sites) and the frames of values, in file units and
//!   degrees, with the frame time ([`parse`] documents the grammar and the bounds).
//! * [`JointMap`] names which BVH joints carry the ten joint sites, the hips and the head:
//!   built-in maps for DAZ-style, CMU-conversion, Mixamo and Kamae's own names, chosen by the
//!   names a file has, or a JSON file ([`map`]).
//! * [`convert()`] turns a [`Bvh`] and its map into a [`kamae_core::skeleton::Skeleton`] and a
//!   [`Motion`] in metres and radians whose forward kinematics ([`Skeleton::pose`]) reproduce
//!   the BVH's exactly, after the units and up axis are found ([`Units`], [`UpAxis`]) and a
//!   leading T-pose frame is dropped ([`SkipFirstFrame`]).
//! * [`import`] does all of that for one file.
//!
//! Every failure is a [`BvhError`]: the file, the 1-based line when there is one, and an
//! [`ErrorKind`] saying what was expected. Nothing here panics on bad input.
//!
//! [`Skeleton::pose`]: kamae_core::skeleton::Skeleton::pose

pub mod convert;
pub mod map;
pub mod parse;

pub use convert::{
    Converted, ImportOptions, SkipFirstFrame, Units, UpAxis, convert, detect_units, import,
    leading_t_pose,
};
pub use map::{JointMap, choose_map};
pub use parse::{Bvh, BvhJoint, Channel, parse_bvh};

use kamae_core::skeleton::SkeletonError;
use std::path::Path;

pub use crate::acclaim::Motion;

/// A problem with a BVH file (or its joint map): where it is and what was expected.
pub type BvhError = crate::located::LocatedError<ErrorKind>;

impl BvhError {
    /// An error at `line` of `path`.
    pub fn new(path: &Path, line: Option<usize>, kind: ErrorKind) -> BvhError {
        BvhError {
            path: path.to_owned(),
            line,
            kind,
        }
    }
}

/// What is wrong with a BVH file or its joint map. The messages read as "path:line: message".
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The file could not be read.
    #[error("cannot read the file: {0}")]
    Io(std::io::Error),
    /// The file is not UTF-8 text.
    #[error("not UTF-8 text: invalid byte at offset {offset}")]
    NotUtf8 {
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
    /// The file ends before something it needs.
    #[error("missing {0}")]
    Missing(&'static str),
    /// Something other than what the grammar allows here.
    #[error("expected {expected}, found `{found}`")]
    Expected {
        /// What would have been accepted.
        expected: &'static str,
        /// What the file has.
        found: String,
    },
    /// A token that should be a number is not one.
    #[error("`{0}` is not a number")]
    NotANumber(String),
    /// A number that is infinite or NaN (or too large for a double).
    #[error("`{0}` is not a finite number")]
    NotFinite(String),
    /// A number outside what any real skeleton or motion has.
    #[error("{what} is {value}, beyond the accepted magnitude {max}")]
    OutOfRange {
        /// Which quantity.
        what: String,
        /// The value.
        value: f64,
        /// The largest accepted magnitude.
        max: f64,
    },
    /// A count beyond the reader's bounds.
    #[error("{what} would be {count}, more than the {max} accepted")]
    TooLarge {
        /// What is counted.
        what: &'static str,
        /// The count (declared or reached).
        count: usize,
        /// The bound.
        max: usize,
    },
    /// Two joints of the same name.
    #[error("joint `{name}` is defined a second time (first at line {first_line})")]
    DuplicateJoint {
        /// The name.
        name: String,
        /// The line of the first one.
        first_line: usize,
    },
    /// A keyword given twice in one joint.
    #[error("`{0}` is given a second time in this joint")]
    DuplicateKeyword(&'static str),
    /// The same channel listed twice for one joint.
    #[error("joint `{joint}` lists `{channel}` twice")]
    DuplicateChannel {
        /// The joint.
        joint: String,
        /// The channel.
        channel: &'static str,
    },
    /// A channel name that is not one of the six.
    #[error(
        "`{0}` is not a channel (expected Xposition Yposition Zposition Xrotation Yrotation Zrotation)"
    )]
    BadChannel(String),
    /// A second `ROOT`.
    #[error("a second ROOT: a BVH file has one hierarchy")]
    SecondRoot,
    /// A `}` with no joint open.
    #[error("`}}` with no joint open: the braces are unbalanced")]
    Unbalanced,
    /// `MOTION` while joints are still open.
    #[error(
        "MOTION while {open} joints are still open (innermost `{joint}`): the braces are unbalanced"
    )]
    Unclosed {
        /// The innermost open joint.
        joint: String,
        /// How many are open.
        open: usize,
    },
    /// A joint without a required keyword.
    #[error("joint `{joint}` has no {what}")]
    MissingInJoint {
        /// The joint.
        joint: String,
        /// The keyword.
        what: &'static str,
    },
    /// A motion line with more or fewer values than the hierarchy has channels.
    #[error("a motion line takes {expected} values (the hierarchy's channels), found {found}")]
    WrongValueCount {
        /// Channels of the hierarchy.
        expected: usize,
        /// Values on the line.
        found: usize,
    },
    /// `Frames:` says one number and the lines another.
    #[error("`Frames:` says {declared} but the file has {found} motion lines")]
    FrameCountMismatch {
        /// The declared count.
        declared: usize,
        /// "more" or "fewer".
        found: &'static str,
    },
    /// A zero, negative or absurd `Frame Time`.
    #[error("Frame Time {0} s: expected a number of seconds above 0 and at most 3600")]
    BadFrameTime(f64),
    /// The motion has no frames (or none left after the T-pose).
    #[error("the motion has no frames")]
    NoFrames,
    /// A joint map names a joint that the file does not have.
    #[error("the joint map `{map}` puts {site} at joint `{joint}`, which the file does not have")]
    UnknownMappedJoint {
        /// The map's name.
        map: String,
        /// The site ("the left knee").
        site: &'static str,
        /// The joint name.
        joint: String,
    },
    /// A joint map file without an entry it needs.
    #[error("the joint map has no `{0}`")]
    MissingMapEntry(&'static str),
    /// One BVH joint given two sites.
    #[error("the joint map puts both {first} and {second} at joint `{joint}`")]
    MappedTwice {
        /// The joint.
        joint: String,
        /// One site.
        first: &'static str,
        /// The other.
        second: &'static str,
    },
    /// No built-in map fits the file's names.
    #[error("no built-in joint map fits the joint names ({0}); give --joint-map FILE")]
    NoJointMap(String),
    /// A joint map file that is not the expected JSON.
    #[error("not a joint map: {0}")]
    BadMapFile(String),
    /// The units cannot be told from the skeleton's height.
    #[error(
        "cannot tell the units from the skeleton's height of {height} file units (expected a person of 0.5 to 3 metres in inches, centimetres or metres); give --bvh-units"
    )]
    UnknownUnits {
        /// The height of the rest pose, file units.
        height: f64,
    },
    /// A bone longer than any real one, once in metres.
    #[error("the bone to joint `{joint}` is {metres} m long, more than the {max} m accepted")]
    BoneTooLong {
        /// The joint at its end.
        joint: String,
        /// Its length, metres.
        metres: f64,
        /// The bound.
        max: f64,
    },
    /// The converted skeleton fails [`kamae_core::skeleton::Skeleton::validate`].
    #[error("the skeleton is invalid: {0}")]
    InvalidSkeleton(SkeletonError),
}

/// Reads a file into UTF-8 text, with errors that name it.
pub fn read_text(path: &Path) -> Result<String, BvhError> {
    let bytes = std::fs::read(path).map_err(|e| BvhError::new(path, None, ErrorKind::Io(e)))?;
    text_from_bytes(bytes, path)
}

/// UTF-8 text from raw bytes, or an error with the byte offset and line of the first bad byte.
pub fn text_from_bytes(bytes: Vec<u8>, path: &Path) -> Result<String, BvhError> {
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let line = 1 + bytes
            .get(..offset)
            .unwrap_or(bytes)
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        BvhError::new(path, Some(line), ErrorKind::NotUtf8 { offset })
    })
}

/// Reads and parses a BVH file.
pub fn read_bvh_file(path: &Path) -> Result<Bvh, BvhError> {
    parse_bvh(&read_text(path)?, path)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// Every file of `tests/fixtures/malformed-bvh` must fail to import (built-in maps,
    /// detected units) with the error kind and at the line `EXPECT.tsv` gives, naming the file.
    #[test]
    fn malformed_files_fail_with_the_expected_error_at_the_expected_line() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/malformed-bvh");
        let expect = std::fs::read_to_string(dir.join("EXPECT.tsv")).unwrap();
        let mut failures = Vec::new();
        let mut count = 0;
        for row in expect
            .lines()
            .filter(|l| !l.starts_with('#') && !l.is_empty())
        {
            let cells: Vec<&str> = row.split('\t').collect();
            let (file, kind, line) = (cells[0], cells[1], cells[2]);
            let line: Option<usize> = line.parse().ok();
            let path = dir.join(file);
            let result =
                read_text(&path).and_then(|text| import(&text, &path, &ImportOptions::default()));
            count += 1;
            match result {
                Ok(_) => failures.push(format!("{file}: imported without error")),
                Err(e) => {
                    let got = format!("{:?}", e.kind);
                    let got = got.split(['(', ' ', '{']).next().unwrap();
                    if got != kind || e.line != line || e.path != path {
                        failures.push(format!("{file}: expected {kind} at {line:?}, got {e}"));
                    }
                }
            }
        }
        assert!(count >= 25, "{count} malformed files");
        let files = std::fs::read_dir(&dir).unwrap().count() - 1;
        assert_eq!(files, count, "every file is listed in EXPECT.tsv");
        assert!(failures.is_empty(), "\n{}", failures.join("\n"));
    }

    #[test]
    fn errors_display_file_and_line() {
        let e = BvhError::new(Path::new("a/b.bvh"), Some(7), ErrorKind::Unbalanced);
        assert_eq!(
            e.to_string(),
            "a/b.bvh:7: `}` with no joint open: the braces are unbalanced"
        );
        let e = read_bvh_file(Path::new("no/such/file.bvh")).unwrap_err();
        assert_eq!(e.line, None);
        assert!(
            e.to_string().starts_with("no/such/file.bvh: cannot read"),
            "{e}"
        );
    }
}
