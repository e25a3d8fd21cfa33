//! The project's own files as typed values: the hourly observation file,
//! the long-format forecast archive (ARCHITECTURE §3.3) and the greenhouse
//! log ([`log`]), read from and written to bytes with the `csv` crate. Each value carries the record of
//! the file it was read from or written to ([`FileRecord`]: path, SHA-256,
//! length), so a fit records its inputs without opening them again, and
//! every stage takes these values instead of paths. Paths appear only at the
//! edges (the command line and `pipeline/`).
//!
//! Every reader reports a bad file as a [`FormatError`] naming the file, the
//! line and the column.

use std::io;
use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::InputFile;
use ddrmpc_online::encoding::{hex, sha256};

pub mod archive;
pub mod log;
pub mod observations;

pub use archive::{ArchiveRow, ForecastArchive};
pub use observations::{ObservationRow, Observations};

/// Why a file of the project could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: line 1: header is {found:?}, expected {expected:?}")]
    Header {
        path: PathBuf,
        found: String,
        expected: &'static str,
    },
    #[error("{path}: line 1: missing column `{column}` (found {found:?}; {need})")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        found: Vec<String>,
        need: &'static str,
    },
    #[error("{path}: line 1: column `{column}` appears twice")]
    DuplicateColumn { path: PathBuf, column: String },
    #[error("{path}: line {line}: {found} fields, expected {expected} ({header})")]
    FieldCount {
        path: PathBuf,
        line: usize,
        found: usize,
        expected: usize,
        header: String,
    },
    #[error("{path}: line {line}: column `{column}`: {reason}")]
    Field {
        path: PathBuf,
        line: usize,
        column: &'static str,
        reason: String,
    },
    #[error("{path}: line {line}: {reason}")]
    Row { path: PathBuf, line: usize, reason: String },
    #[error("{path}: line {line}: {source}")]
    Csv {
        path: PathBuf,
        line: u64,
        source: csv::Error,
    },
    /// A row the writer refuses (the reader refuses the same values).
    #[error("{path}: row {index} (time {time_utc}): {reason}")]
    InvalidRow {
        path: PathBuf,
        index: usize,
        time_utc: i64,
        reason: String,
    },
}

/// The file a value was read from or written to: what an artifact's
/// provenance records of its inputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileRecord {
    pub path: PathBuf,
    pub sha256: String,
    pub bytes: u64,
}

impl FileRecord {
    /// The record of `bytes` as the content of `path`.
    pub fn of(path: &Path, bytes: &[u8]) -> FileRecord {
        FileRecord {
            path: path.to_path_buf(),
            sha256: hex(&sha256(bytes)),
            bytes: bytes.len() as u64,
        }
    }

    /// Read the whole file once: its bytes and its record.
    pub fn read(path: &Path) -> Result<(Vec<u8>, FileRecord), FormatError> {
        let bytes = std::fs::read(path).map_err(|source| FormatError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let record = FileRecord::of(path, &bytes);
        Ok((bytes, record))
    }

    /// As the artifact's provenance lists it.
    pub fn input_file(&self) -> InputFile {
        InputFile {
            path: self.path.display().to_string(),
            sha256: self.sha256.clone(),
            bytes: self.bytes,
        }
    }
}

/// Write `bytes` to `path` atomically (a reader sees the old file or the
/// whole new one, never a half-written file): the controller crate's
/// [`ddrmpc_online::encoding::write_atomic`], shared by every file `train` writes.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    ddrmpc_online::encoding::write_atomic(path, bytes)
}

/// Write `bytes` atomically and return their record.
pub(crate) fn write_recorded(path: &Path, bytes: &[u8]) -> Result<FileRecord, FormatError> {
    write_file_atomic(path, bytes).map_err(|source| FormatError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(FileRecord::of(path, bytes))
}

/// `bytes` without a leading UTF-8 byte-order mark.
pub(crate) fn csv_body(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(bytes)
}

/// A CSV reader over `body` ([`csv_body`]): the header row read as such,
/// rows of any length (each reader checks the count and names the line),
/// fields untrimmed.
pub(crate) fn csv_reader(body: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::None)
        .from_reader(body)
}

/// The header row of `reader`, each name trimmed.
pub(crate) fn header(path: &Path, reader: &mut csv::Reader<&[u8]>) -> Result<Vec<String>, FormatError> {
    let h = reader.headers().map_err(|source| csv_error(path, source))?;
    Ok(h.iter().map(|s| s.trim().to_string()).collect())
}

/// A CSV error with the line it happened on.
pub(crate) fn csv_error(path: &Path, source: csv::Error) -> FormatError {
    FormatError::Csv {
        path: path.to_path_buf(),
        line: source.position().map_or(0, |p| p.line()),
        source,
    }
}

/// The records of `reader` over `body` with their file lines, blank lines
/// skipped (the `csv` reader skips empty ones; a line of spaces is one empty
/// field). The line is counted from the record's first byte in `body`,
/// since the reader's own line count leaves out the empty lines it skips.
pub(crate) fn records<'r, 'b: 'r>(
    path: &'r Path,
    reader: &'r mut csv::Reader<&'b [u8]>,
    body: &'b [u8],
) -> impl Iterator<Item = Result<(usize, csv::StringRecord), FormatError>> + use<'r, 'b> {
    let newlines: Vec<usize> = body
        .iter()
        .enumerate()
        .filter(|(_, &b)| b == b'\n')
        .map(|(i, _)| i)
        .collect();
    reader.records().filter_map(move |r| match r {
        Err(source) => Some(Err(csv_error(path, source))),
        Ok(rec) if rec.len() == 1 && rec[0].trim().is_empty() => None,
        Ok(rec) => {
            // The position is where the reader began, before the empty lines it skipped.
            let mut byte = rec.position().map_or(0, |p| p.byte()) as usize;
            while matches!(body.get(byte), Some(b'\n' | b'\r')) {
                byte += 1;
            }
            Some(Ok((1 + newlines.partition_point(|&n| n < byte), rec)))
        }
    })
}

/// A CSV writer into memory, `\n` after each record, fields quoted only where needed.
pub(crate) fn csv_writer(capacity: usize) -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::with_capacity(capacity))
}

/// The bytes of a finished writer.
pub(crate) fn finish(writer: csv::Writer<Vec<u8>>) -> Vec<u8> {
    writer.into_inner().expect("writing into memory cannot fail")
}
