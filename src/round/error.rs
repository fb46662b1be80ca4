//! Errors of the RounD reader and writer: each names the file, the line and the column, and
//! says what was expected and what was found.

use std::fmt;
use std::path::PathBuf;

/// What is wrong with a RounD file, one variant per class of violation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Problem {
    /// The header line differs from the format's.
    Header,
    /// A field that must be a number is not one.
    NotANumber,
    /// A number is NaN or infinite.
    NotFinite,
    /// A row has fewer fields than the header (a truncated row).
    MissingField,
    /// A row has more fields than the header.
    ExtraField,
    /// A line with no fields at all.
    EmptyLine,
    /// A file without any data row.
    NoRows,
    /// The `class` column names no known road-user class.
    UnknownClass,
    /// A track's rows skip, repeat or reorder frames, or tracks are not grouped in id order.
    FrameGap,
    /// A value contradicts another file or another column (counts, sizes, ids, lifetimes).
    Inconsistent,
    /// A value is out of its valid range (a negative id, a non-positive size or rate).
    OutOfRange,
    /// A file of the recording is not there.
    MissingFile,
}

impl Problem {
    /// A short name of the class of violation, used in messages.
    pub fn as_str(self) -> &'static str {
        match self {
            Problem::Header => "wrong header",
            Problem::NotANumber => "not a number",
            Problem::NotFinite => "not a finite number",
            Problem::MissingField => "truncated row",
            Problem::ExtraField => "too many fields",
            Problem::EmptyLine => "empty line",
            Problem::NoRows => "no data rows",
            Problem::UnknownClass => "unknown class",
            Problem::FrameGap => "frames out of sequence",
            Problem::Inconsistent => "inconsistent value",
            Problem::OutOfRange => "value out of range",
            Problem::MissingFile => "missing file",
        }
    }
}

/// A violation of the RounD format at a known place in a file.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatError {
    /// The file that holds the violation.
    pub path: PathBuf,
    /// 1-based line number (the header is line 1); 0 when the whole file is at fault.
    pub line: usize,
    /// 1-based column number and the column's name, when one column is at fault.
    pub column: Option<(usize, String)>,
    /// The class of violation.
    pub problem: Problem,
    /// What the format expects there.
    pub expected: String,
    /// What the file holds there.
    pub found: String,
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ": line {}", self.line)?;
        }
        if let Some((number, name)) = &self.column {
            write!(f, ", column {number} ({name})")?;
        }
        write!(
            f,
            ": {}: expected {}, found {}",
            self.problem.as_str(),
            self.expected,
            self.found
        )
    }
}

impl std::error::Error for FormatError {}

/// Any failure of reading or writing RounD data.
#[derive(Debug, thiserror::Error)]
pub enum RoundError {
    /// A file could not be opened, read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file violates the format.
    #[error(transparent)]
    Format(#[from] Box<FormatError>),
    /// A folder holds no recording, or not the one asked for.
    #[error("{}: {message}", path.display())]
    Dataset {
        /// The folder.
        path: PathBuf,
        /// What is missing.
        message: String,
    },
}

impl RoundError {
    /// The format violation behind this error, if it is one.
    pub fn format_error(&self) -> Option<&FormatError> {
        match self {
            RoundError::Format(e) => Some(e),
            _ => None,
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RoundError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Builds a [`RoundError::Format`] for a given place.
pub(crate) fn format_error(
    path: &std::path::Path,
    line: usize,
    column: Option<(usize, &str)>,
    problem: Problem,
    expected: impl Into<String>,
    found: impl Into<String>,
) -> RoundError {
    RoundError::Format(Box::new(FormatError {
        path: path.to_path_buf(),
        line,
        column: column.map(|(n, name)| (n, name.to_string())),
        problem,
        expected: expected.into(),
        found: found.into(),
    }))
}

impl From<crate::fsio::FsError> for RoundError {
    fn from(e: crate::fsio::FsError) -> Self {
        RoundError::io(e.path, e.source)
    }
}
