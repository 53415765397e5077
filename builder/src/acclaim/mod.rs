//! Reading Acclaim motion capture: ASF skeletons and AMC motions, as the CMU database uses them.
//!
//! * [`parse_asf`] / [`read_asf`] turn an ASF file into an [`Asf`]: a
//!   [`kamae_core::skeleton::Skeleton`] in metres and radians with its bones reordered so that
//!   parents come first, the ten major joints mapped onto CMU bones (see [`asf`]), plus the file's
//!   units and joint limits.
//! * [`parse_amc`] / [`read_amc`] turn an AMC file into a [`Motion`]: frame numbers and one flat
//!   run of channel values per frame, in exactly the order of [`Skeleton::channels`], ready for
//!   [`Skeleton::pose`].
//!
//! Both accept LF and CRLF line endings, tabs and runs of spaces, and `#` comments (whole lines,
//! or the rest of a line). Every failure is an [`AcclaimError`]: the file, the 1-based line and
//! an [`ErrorKind`] saying what was expected. Nothing here panics on bad input, and nothing
//! allocates by a count read from a file; memory is bounded by the file's own size.
//!
//! # Units
//! ASF lengths, the root position and AMC translations are in file units; metres are
//! `value / length_unit * 0.0254` (Acclaim's unit is an inch divided by `:units length`). ASF
//! angles (axes, root orientation, limits) are in the `:units angle` unit (degrees unless it says
//! `rad`); AMC angles are in the unit its header names (`:DEGREES` or `:RADIANS`).
//!
//! [`Skeleton::channels`]: kamae_core::skeleton::Skeleton::channels
//! [`Skeleton::pose`]: kamae_core::skeleton::Skeleton::pose

pub mod amc;
pub mod asf;

pub use amc::{Motion, parse_amc};
pub use asf::{AngleUnit, Asf, Limit, Units, parse_asf};

use kamae_core::skeleton::SkeletonError;
use std::path::Path;

/// A problem with an Acclaim file: where it is and what was expected.
pub type AcclaimError = crate::located::LocatedError<ErrorKind>;

impl AcclaimError {
    /// An error at `line` (1-based) of `path`.
    pub fn new(path: &Path, line: usize, kind: ErrorKind) -> AcclaimError {
        AcclaimError {
            path: path.to_owned(),
            line: Some(line),
            kind,
        }
    }
}

/// What is wrong with an Acclaim file. The messages read as "path:line: message".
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
    /// A required section, header or keyword is absent.
    #[error("missing {0}")]
    Missing(&'static str),
    /// A section keyword (`:name`) that this reader does not know.
    #[error("unknown section `{0}`")]
    UnknownSection(String),
    /// A section appears twice.
    #[error("section `{0}` appears a second time")]
    DuplicateSection(String),
    /// A keyword that does not belong where it is.
    #[error("unknown keyword `{keyword}` in {context}")]
    UnknownKeyword {
        /// The keyword.
        keyword: String,
        /// Where it was found (":root", "a bone block", ...).
        context: &'static str,
    },
    /// A keyword given twice where it may appear once.
    #[error("`{0}` is given a second time")]
    DuplicateKeyword(String),
    /// Something other than what the grammar allows here.
    #[error("expected {expected}, found `{found}`")]
    Expected {
        /// What would have been accepted.
        expected: &'static str,
        /// What the file has (or "end of file").
        found: String,
    },
    /// A token that should be a number is not one.
    #[error("`{0}` is not a number")]
    NotANumber(String),
    /// A number that is infinite or NaN where a finite value is needed.
    #[error("`{0}` is not a finite number")]
    NotFinite(String),
    /// A number outside what any real skeleton or motion has.
    #[error("{what} is {value}, outside the accepted range {min} to {max}")]
    OutOfRange {
        /// Which quantity.
        what: String,
        /// The value, in the unit of the bounds.
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// A line with more or fewer values than its keyword or bone takes.
    #[error("{what} takes {expected} values, found {found}")]
    WrongValueCount {
        /// Keyword or bone name.
        what: String,
        /// Number of values it takes.
        expected: usize,
        /// Number found.
        found: usize,
    },
    /// A bone name that the skeleton does not have.
    #[error("unknown bone `{0}`")]
    UnknownBone(String),
    /// Two bones of the same name (or a bone called `root`).
    #[error("bone `{0}` is defined a second time")]
    DuplicateBone(String),
    /// Two bones with the same `id`.
    #[error("bone id {0} is used a second time")]
    DuplicateId(i64),
    /// A `dof` or `order` entry that is not a channel.
    #[error("`{0}` is not a degree of freedom (expected one of rx ry rz tx ty tz l)")]
    BadDof(String),
    /// The same channel listed twice for one bone or the root.
    #[error("degree of freedom `{0}` is listed twice")]
    DuplicateDof(String),
    /// A channel this reader cannot honour (translations of bones, a length channel on the root).
    #[error("unsupported degree of freedom `{dof}` on {owner}")]
    UnsupportedDof {
        /// The channel.
        dof: String,
        /// The bone or "the root".
        owner: String,
    },
    /// A rotation order that is not a permutation of `XYZ`.
    #[error("`{0}` is not a rotation order (expected a permutation of XYZ)")]
    BadAxisOrder(String),
    /// A joint limit whose minimum exceeds its maximum.
    #[error("limit ({min} {max}) has its minimum above its maximum")]
    BadLimit {
        /// Lower bound as written.
        min: f64,
        /// Upper bound as written.
        max: f64,
    },
    /// A bone given a parent twice in `:hierarchy`.
    #[error("bone `{bone}` is given parent `{second}` but already has parent `{first}`")]
    DuplicateParent {
        /// The child.
        bone: String,
        /// Its first parent.
        first: String,
        /// The second one.
        second: String,
    },
    /// A bone of `:bonedata` that `:hierarchy` does not connect to the root (absent, or in a cycle).
    #[error("bone `{0}` is not connected to the root by :hierarchy")]
    NotInHierarchy(String),
    /// A bone needed for the major joints is absent.
    #[error("the skeleton has no bone `{bone}`, needed for {purpose}")]
    MissingJointBone {
        /// The CMU bone name.
        bone: &'static str,
        /// What needs it ("the right elbow").
        purpose: &'static str,
    },
    /// Too many bones for 16-bit bone indices.
    #[error("{0} bones is more than a skeleton may have")]
    TooManyBones(usize),
    /// The finished skeleton fails [`kamae_core::skeleton::Skeleton::validate`].
    #[error("the skeleton is invalid: {0}")]
    InvalidSkeleton(SkeletonError),
    /// A frame number not above the previous one.
    #[error("frame {found} follows frame {previous}: frame numbers must increase")]
    FrameOutOfOrder {
        /// The previous frame number.
        previous: u32,
        /// This one.
        found: u32,
    },
    /// A bone line before the first frame number.
    #[error("bone data before the first frame number")]
    DataBeforeFrame,
    /// A header line (`:DEGREES`, ...) after the frames have begun.
    #[error("header `{0}` after the first frame")]
    HeaderAfterFrames(String),
    /// A frame without a line for one of the bones that have channels.
    #[error("frame {frame} has no line for bone `{bone}`")]
    BoneMissingFromFrame {
        /// Frame number.
        frame: u32,
        /// The bone (or `root`).
        bone: String,
    },
    /// Two lines for one bone in one frame.
    #[error("bone `{bone}` appears twice in frame {frame}")]
    DuplicateBoneInFrame {
        /// Frame number.
        frame: u32,
        /// The bone (or `root`).
        bone: String,
    },
    /// An AMC file with a header but no frames.
    #[error("the motion has no frames")]
    NoFrames,
}

/// Reads a file into memory as text: an unreadable file or invalid UTF-8 is an error naming it.
pub(crate) fn read_text(path: &Path) -> Result<String, AcclaimError> {
    let bytes = std::fs::read(path).map_err(|e| AcclaimError {
        path: path.to_owned(),
        line: None,
        kind: ErrorKind::Io(e),
    })?;
    text_from_bytes(bytes, path)
}

/// UTF-8 text from raw bytes, or an error with the byte offset and line of the first bad byte.
pub(crate) fn text_from_bytes(bytes: Vec<u8>, path: &Path) -> Result<String, AcclaimError> {
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let line = 1 + bytes
            .get(..offset)
            .unwrap_or(bytes)
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        AcclaimError::new(path, line, ErrorKind::NotUtf8 { offset })
    })
}

/// Reads and parses an ASF skeleton file.
pub fn read_asf(path: &Path) -> Result<Asf, AcclaimError> {
    parse_asf(&read_text(path)?, path)
}

/// Reads and parses an AMC motion file for the skeleton `asf`.
pub fn read_amc(path: &Path, asf: &Asf) -> Result<Motion, AcclaimError> {
    parse_amc(&read_text(path)?, path, asf)
}

/// Metres per inch: Acclaim lengths are inches divided by `:units length`.
pub(crate) const METRES_PER_INCH: f64 = 0.0254;

/// `text` without a UTF-8 byte order mark, which some Windows tools write.
pub(crate) fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Number of the last line of `text` (1 for an empty text): where "missing" errors point.
pub(crate) fn last_line(text: &str) -> usize {
    let newlines = text.bytes().filter(|&b| b == b'\n').count();
    if text.ends_with('\n') {
        newlines.max(1)
    } else {
        newlines + 1
    }
}

/// The hand-written fixtures, for the unit tests of every module.
#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod fixtures {
    use super::*;
    use std::path::PathBuf;

    /// The ten-joint skeleton of `tests/fixtures/mini.asf` (file units are metres).
    pub(crate) const MINI_ASF: &str = include_str!("../../tests/fixtures/mini.asf");
    /// Three frames for it (`tests/fixtures/mini.amc`).
    pub(crate) const MINI_AMC: &str = include_str!("../../tests/fixtures/mini.amc");

    /// The fixtures folder.
    pub(crate) fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
    }

    pub(crate) fn mini() -> Asf {
        parse_asf(MINI_ASF, Path::new("mini.asf")).unwrap()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// Every file of `tests/fixtures/malformed` starts with `# expect: Kind LINE (why)`: it must
    /// fail with that kind of error at that line, naming the file. AMC files are read against
    /// `mini.asf`.
    #[test]
    fn malformed_files_fail_with_the_expected_error_at_the_expected_line() {
        let asf = fixtures::mini();
        let mut paths: Vec<PathBuf> = std::fs::read_dir(fixtures::dir().join("malformed"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        paths.sort();
        assert!(paths.len() >= 50, "{} malformed files", paths.len());
        let mut failures = Vec::new();
        for path in &paths {
            let bytes = std::fs::read(path).unwrap();
            let header = String::from_utf8_lossy(bytes.split(|&b| b == b'\n').next().unwrap());
            let mut words = header
                .strip_prefix("# expect: ")
                .expect("an expectation line")
                .split_whitespace();
            let kind = words.next().unwrap();
            let line: usize = words.next().unwrap().parse().unwrap();
            let result = match path.extension().and_then(|e| e.to_str()) {
                Some("asf") => read_asf(path).map(|_| ()),
                Some("amc") => read_amc(path, &asf).map(|_| ()),
                other => panic!("unexpected file type {other:?}"),
            };
            match result {
                Ok(()) => failures.push(format!("{}: parsed without error", path.display())),
                Err(e) => {
                    let got = format!("{:?}", e.kind);
                    let got = got.split(['(', ' ', '{']).next().unwrap();
                    if got != kind || e.line != Some(line) || e.path != *path {
                        failures.push(format!(
                            "{}: expected {kind} at line {line}, got {e}",
                            path.display()
                        ));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "\n{}", failures.join("\n"));
    }

    #[test]
    fn errors_display_file_and_line() {
        let e = AcclaimError::new(
            Path::new("a/b.amc"),
            7,
            ErrorKind::UnknownBone("lhumerus2".into()),
        );
        assert_eq!(e.to_string(), "a/b.amc:7: unknown bone `lhumerus2`");
        let e = read_asf(Path::new("no/such/file.asf")).unwrap_err();
        assert_eq!(e.line, None);
        assert!(matches!(e.kind, ErrorKind::Io(_)));
        assert!(
            e.to_string()
                .starts_with("no/such/file.asf: cannot read the file"),
            "{e}"
        );
    }

    #[test]
    fn invalid_utf8_is_reported_with_offset_and_line() {
        let e = text_from_bytes(b"ab\ncd\n\xFFx".to_vec(), Path::new("x.asf")).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(matches!(e.kind, ErrorKind::NotUtf8 { offset: 6 }), "{e}");
    }

    #[test]
    fn last_line_counts_lines() {
        assert_eq!(last_line(""), 1);
        assert_eq!(last_line("a"), 1);
        assert_eq!(last_line("a\n"), 1);
        assert_eq!(last_line("a\nb"), 2);
        assert_eq!(last_line("a\r\nb\r\n"), 2);
    }
}
