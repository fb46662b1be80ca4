//! One RounD CSV file as a typed table: polars parses it (fast path), and when polars rejects
//! it or the result holds a hole, a line-by-line scan finds the exact line and column at
//! fault (slow path, only on bad input).

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use polars::prelude::{CsvReadOptions, DataFrame, DataType, Field, PlSmallStr, Schema, SerReader};

use super::error::{FormatError, Problem, RoundError, format_error};
use super::schema::{Column, ColumnKind, header_line};

/// A parsed CSV file whose header and field types have been checked.
pub(crate) struct Table {
    pub(crate) path: PathBuf,
    columns: &'static [Column],
    frame: DataFrame,
}

impl Table {
    /// Reads and checks `path` against `columns`.
    pub(crate) fn read(path: &Path, columns: &'static [Column]) -> Result<Table, RoundError> {
        let file = std::fs::File::open(path).map_err(|e| RoundError::io(path, e))?;
        // SAFETY: the map is only read, and roundview never writes a file it is reading; a
        // file truncated meanwhile by another process is outside what any reader can promise.
        // Mapping spares copying the file into fresh memory (page faults and zeroing).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| RoundError::io(path, e))?;
        let bytes: &[u8] = &map;
        check_header(path, bytes, columns)?;
        let data_lines = count_data_lines(bytes);
        let frame = match parse_with_polars(bytes, columns) {
            Ok(frame) => frame,
            Err(polars_error) => {
                return Err(diagnose(path, bytes, columns).unwrap_or_else(|| {
                    format_error(
                        path,
                        1,
                        None,
                        Problem::NotANumber,
                        "a CSV file that polars can parse",
                        polars_error.to_string(),
                    )
                }));
            }
        };
        let has_holes = frame.height() != data_lines
            || frame.columns().iter().any(|c| c.null_count() > 0)
            || columns.iter().enumerate().any(|(i, c)| {
                matches!(c.kind, ColumnKind::Float | ColumnKind::PreciseFloat)
                    && frame.columns()[i]
                        .f64()
                        .map(|a| {
                            a.downcast_iter()
                                .any(|chunk| chunk.values().iter().any(|v| !v.is_finite()))
                        })
                        .unwrap_or(true)
            });
        if let Some(error) = has_holes.then(|| diagnose(path, bytes, columns)).flatten() {
            return Err(error);
        }
        if frame.height() == 0 {
            return Err(format_error(
                path,
                2,
                None,
                Problem::NoRows,
                "at least one data row",
                "none",
            ));
        }
        Ok(Table {
            path: path.to_path_buf(),
            columns,
            frame,
        })
    }

    /// Number of data rows.
    pub(crate) fn len(&self) -> usize {
        self.frame.height()
    }

    /// 1-based column number of a column name.
    pub(crate) fn column_number(&self, name: &str) -> usize {
        self.columns
            .iter()
            .position(|c| c.name == name)
            .map_or(0, |i| i + 1)
    }

    /// An integer column.
    pub(crate) fn ints(&self, name: &str) -> Vec<i64> {
        self.frame
            .column(name)
            .and_then(|c| {
                c.i64().map(|a| {
                    concat_chunks(
                        a.len(),
                        a.downcast_iter().map(|chunk| chunk.values().as_slice()),
                    )
                })
            })
            .unwrap_or_default()
    }

    /// A float column.
    pub(crate) fn floats(&self, name: &str) -> Vec<f64> {
        self.frame
            .column(name)
            .and_then(|c| {
                c.f64().map(|a| {
                    concat_chunks(
                        a.len(),
                        a.downcast_iter().map(|chunk| chunk.values().as_slice()),
                    )
                })
            })
            .unwrap_or_default()
    }

    /// A text column.
    pub(crate) fn texts(&self, name: &str) -> Vec<String> {
        self.frame
            .column(name)
            .and_then(|c| {
                c.str().map(|a| {
                    a.iter()
                        .map(|v| v.unwrap_or_default().to_string())
                        .collect()
                })
            })
            .unwrap_or_default()
    }

    /// An error at data row `row` (0-based) in column `name`.
    pub(crate) fn error_at(
        &self,
        row: usize,
        name: &str,
        problem: Problem,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> RoundError {
        RoundError::Format(Box::new(
            self.problem_at(row, name, problem, expected, found),
        ))
    }

    /// The place and kind of a problem at data row `row` (0-based) in column `name`, for an
    /// error or a warning.
    pub(crate) fn problem_at(
        &self,
        row: usize,
        name: &str,
        problem: Problem,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> FormatError {
        FormatError {
            path: self.path.clone(),
            line: row + 2,
            column: Some((self.column_number(name), name.to_string())),
            problem,
            expected: expected.into(),
            found: found.into(),
        }
    }
}

fn polars_dtype(kind: ColumnKind) -> DataType {
    match kind {
        ColumnKind::Int => DataType::Int64,
        ColumnKind::Float | ColumnKind::PreciseFloat => DataType::Float64,
        ColumnKind::Text => DataType::String,
    }
}

fn parse_with_polars(bytes: &[u8], columns: &[Column]) -> polars::prelude::PolarsResult<DataFrame> {
    let schema: Schema = columns
        .iter()
        .map(|c| Field::new(PlSmallStr::from_static(c.name), polars_dtype(c.kind)))
        .collect();
    CsvReadOptions::default()
        .with_has_header(true)
        .with_schema(Some(Arc::new(schema)))
        // Each column is copied once, chunk by chunk, into the recording's own vectors
        // (`Table::floats`): rechunking first would copy every column twice.
        .with_rechunk(false)
        .into_reader_with_file_handle(Cursor::new(bytes))
        .finish()
}

/// One column's values, its parsed chunks end to end (the table has no holes: `Table::read`).
fn concat_chunks<'a, T: Copy + 'a>(len: usize, chunks: impl Iterator<Item = &'a [T]>) -> Vec<T> {
    let mut values = Vec::with_capacity(len);
    for chunk in chunks {
        values.extend_from_slice(chunk);
    }
    values
}

fn first_line(bytes: &[u8]) -> &[u8] {
    let end = bytes
        .iter()
        .position(|&b| b == b'\n')
        .unwrap_or(bytes.len());
    let line = &bytes[..end];
    line.strip_suffix(b"\r").unwrap_or(line)
}

fn check_header(path: &Path, bytes: &[u8], columns: &[Column]) -> Result<(), RoundError> {
    let found = String::from_utf8_lossy(first_line(bytes));
    let expected = header_line(columns);
    if found == expected {
        return Ok(());
    }
    let names: Vec<&str> = found.split(',').collect();
    for (i, column) in columns.iter().enumerate() {
        match names.get(i) {
            Some(name) if *name == column.name => continue,
            Some(name) => {
                return Err(format_error(
                    path,
                    1,
                    Some((i + 1, column.name)),
                    Problem::Header,
                    format!("header `{}`", column.name),
                    format!("`{name}`"),
                ));
            }
            None => {
                return Err(format_error(
                    path,
                    1,
                    Some((i + 1, column.name)),
                    Problem::Header,
                    format!("{} columns ({expected})", columns.len()),
                    format!("{} columns", names.len()),
                ));
            }
        }
    }
    Err(format_error(
        path,
        1,
        Some((columns.len() + 1, "")),
        Problem::Header,
        format!("{} columns ({expected})", columns.len()),
        format!("{} columns", names.len()),
    ))
}

/// Lines after the header, not counting a final line break.
fn count_data_lines(bytes: &[u8]) -> usize {
    let breaks = memchr::memchr_iter(b'\n', bytes).count();
    let unterminated = usize::from(!bytes.is_empty() && bytes.last() != Some(&b'\n'));
    (breaks + unterminated).saturating_sub(1)
}

/// Scans the data lines one by one and returns the first violation, if any.
fn diagnose(path: &Path, bytes: &[u8], columns: &[Column]) -> Option<RoundError> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text.split('\n').enumerate().skip(1).peekable();
    while let Some((index, raw)) = lines.next() {
        let line_number = index + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        if line.is_empty() {
            if lines.peek().is_none() {
                break;
            }
            return Some(format_error(
                path,
                line_number,
                None,
                Problem::EmptyLine,
                format!("a row of {} fields", columns.len()),
                "an empty line",
            ));
        }
        let fields: Vec<&str> = line.split(',').collect();
        for (i, column) in columns.iter().enumerate() {
            let Some(field) = fields.get(i) else {
                return Some(format_error(
                    path,
                    line_number,
                    Some((i + 1, column.name)),
                    Problem::MissingField,
                    format!("{} fields", columns.len()),
                    format!("{} fields", fields.len()),
                ));
            };
            if let Some(error) = check_field(path, line_number, i, column, field) {
                return Some(error);
            }
        }
        if fields.len() > columns.len() {
            return Some(format_error(
                path,
                line_number,
                Some((columns.len() + 1, "")),
                Problem::ExtraField,
                format!("{} fields", columns.len()),
                format!("{} fields", fields.len()),
            ));
        }
    }
    None
}

fn check_field(
    path: &Path,
    line: usize,
    index: usize,
    column: &Column,
    field: &str,
) -> Option<RoundError> {
    let place = Some((index + 1, column.name));
    match column.kind {
        ColumnKind::Int => field.parse::<i64>().is_err().then(|| {
            format_error(
                path,
                line,
                place,
                Problem::NotANumber,
                "an integer",
                format!("`{field}`"),
            )
        }),
        ColumnKind::Float | ColumnKind::PreciseFloat => match field.parse::<f64>() {
            Err(_) => Some(format_error(
                path,
                line,
                place,
                Problem::NotANumber,
                "a number",
                format!("`{field}`"),
            )),
            Ok(v) if !v.is_finite() => Some(format_error(
                path,
                line,
                place,
                Problem::NotFinite,
                "a finite number",
                format!("`{field}`"),
            )),
            Ok(_) => None,
        },
        ColumnKind::Text => field.is_empty().then(|| {
            format_error(
                path,
                line,
                place,
                Problem::MissingField,
                "a word",
                "an empty field",
            )
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_lines_with_and_without_final_break() {
        assert_eq!(count_data_lines(b"a,b\n1,2\n3,4\n"), 2);
        assert_eq!(count_data_lines(b"a,b\n1,2\n3,4"), 2);
        assert_eq!(count_data_lines(b"a,b\n"), 0);
    }
}
