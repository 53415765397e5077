//! An error in a file at a line: the shape the ASF/AMC and BVH readers' errors share.

use std::fmt;
use std::path::PathBuf;

/// A problem in a file: where it is and what was expected. The message reads
/// "path:line: message" (or "path: message" when it is not at one line).
#[derive(Debug)]
pub struct LocatedError<K> {
    /// The file, as given to the reader.
    pub path: PathBuf,
    /// 1-based line; `None` when the problem is not at one line (the file cannot be read, a
    /// joint a map names is missing from it).
    pub line: Option<usize>,
    /// What is wrong.
    pub kind: K,
}

impl<K: fmt::Display> fmt::Display for LocatedError<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}: {}", self.path.display(), self.kind),
            None => write!(f, "{}: {}", self.path.display(), self.kind),
        }
    }
}

// The kind's message already carries any underlying cause (the I/O error text), so `source` is
// left empty: error chains (anyhow's `{:#}`) would otherwise print it twice.
impl<K: fmt::Debug + fmt::Display> std::error::Error for LocatedError<K> {}
