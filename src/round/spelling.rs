//! What a recording's values alone do not say: how its numbers were spelled and how its lines
//! end. roundview writes 4 decimals and `\n`; RounD writes the same, but other tools write
//! `25.0000` or `25`, Python's `repr` (`0.0`, `1e-05`), exponents or CRLF. A recording read with
//! [`ReadOptions::keep_spelling`](super::ReadOptions) carries a [`Spelling`] that the writer
//! applies, so that any valid input writes back byte for byte; the reader checks that by
//! writing the three files back in memory and comparing them with the input bytes, and keeps
//! whatever it still cannot reproduce as the original text.

use super::number::{write_fixed, write_python_repr, write_shortest};

/// How one float column spells its numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NumberStyle {
    /// A fixed number of decimals (`%.4f`: RounD's and roundview's own).
    Fixed(u8),
    /// The shortest text that reads back exactly, never an exponent (Rust's `{}`: `25`, `0.0001`).
    Shortest,
    /// Python's `repr` (pandas' default): shortest digits, at least one decimal, an exponent
    /// below 1e-4 and from 1e16 on (`25.0`, `1e-05`).
    PythonRepr,
}

impl NumberStyle {
    /// Appends `value` in this style.
    pub fn write(self, out: &mut Vec<u8>, value: f64) {
        match self {
            NumberStyle::Fixed(decimals) => write_fixed(out, value, decimals),
            NumberStyle::Shortest => write_shortest(out, value),
            NumberStyle::PythonRepr => write_python_repr(out, value),
        }
    }

    /// The style's name as stored in MCAP (`fixed4`, `shortest`, `python_repr`).
    pub fn name(self) -> String {
        match self {
            NumberStyle::Fixed(decimals) => format!("fixed{decimals}"),
            NumberStyle::Shortest => "shortest".into(),
            NumberStyle::PythonRepr => "python_repr".into(),
        }
    }

    /// Parses a name written by [`NumberStyle::name`].
    pub fn parse(name: &str) -> Option<NumberStyle> {
        match name {
            "shortest" => Some(NumberStyle::Shortest),
            "python_repr" => Some(NumberStyle::PythonRepr),
            _ => name
                .strip_prefix("fixed")?
                .parse()
                .ok()
                .filter(|d| *d <= 20)
                .map(NumberStyle::Fixed),
        }
    }

    /// The candidate styles for a cell spelled `text`: fixed at its number of decimals, and the
    /// two shortest forms.
    fn candidates(text: &str) -> [NumberStyle; 3] {
        let decimals = match text.find('.') {
            Some(dot) if !text.contains(['e', 'E']) => (text.len() - dot - 1).min(20) as u8,
            _ => 0,
        };
        [
            NumberStyle::Fixed(decimals),
            NumberStyle::Shortest,
            NumberStyle::PythonRepr,
        ]
    }
}

/// One cell whose text is not its column's spelling of its value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cell {
    /// 0-based data row (the header is not a row).
    pub row: u64,
    /// 0-based column.
    pub column: u16,
    /// The text as read.
    pub text: String,
}

/// How a `XX_tracks.csv` file was spelled.
#[derive(Debug, Clone, PartialEq)]
pub struct TracksSpelling {
    /// Lines end with `\r\n` instead of `\n`.
    pub crlf: bool,
    /// The last line ends with a line break.
    pub final_line_break: bool,
    /// The style of each float column (xCenter .. latAcceleration), in file order.
    pub styles: Vec<NumberStyle>,
    /// The cells that their column's style does not reproduce, by row and column.
    pub cells: Vec<Cell>,
    /// The whole file as read, when styles and cells cannot reproduce it (quoted fields,
    /// spaces around numbers): then it is written as it is.
    pub verbatim: Option<Vec<u8>>,
}

impl Default for TracksSpelling {
    fn default() -> Self {
        TracksSpelling {
            crlf: false,
            final_line_break: true,
            styles: vec![NumberStyle::Fixed(4); super::schema::TRACKS_FLOAT_COLUMNS],
            cells: Vec::new(),
            verbatim: None,
        }
    }
}

impl TracksSpelling {
    /// Whether this is roundview's own spelling (4 decimals, `\n`, nothing kept).
    pub fn is_default(&self) -> bool {
        *self == TracksSpelling::default()
    }
}

/// How a recording's three CSV files were spelled, where their values alone do not say.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spelling {
    /// `XX_recordingMeta.csv` as read, when writing its values back gives other bytes.
    pub recording_meta: Option<Vec<u8>>,
    /// `XX_tracksMeta.csv` as read, when writing its values back gives other bytes.
    pub tracks_meta: Option<Vec<u8>>,
    /// How `XX_tracks.csv` was spelled.
    pub tracks: TracksSpelling,
}

impl Spelling {
    /// Whether the files are in roundview's own spelling (nothing to keep).
    pub fn is_default(&self) -> bool {
        self.recording_meta.is_none() && self.tracks_meta.is_none() && self.tracks.is_default()
    }
}

/// The data lines of a CSV file without their line breaks (the header skipped), or `None`
/// when line endings are mixed.
fn data_lines(bytes: &[u8], crlf: bool) -> Option<Vec<&[u8]>> {
    let body = bytes.strip_suffix(b"\n").unwrap_or(bytes);
    let mut lines = Vec::new();
    for line in body.split(|&b| b == b'\n').skip(1) {
        let stripped = line.strip_suffix(b"\r");
        if crlf != stripped.is_some() && !(crlf && line.is_empty()) {
            return None;
        }
        lines.push(stripped.unwrap_or(line));
    }
    Some(lines)
}

/// Rows looked at to choose a column's style.
const STYLE_SAMPLE_ROWS: usize = 1000;

/// Works out how `input` (a tracks file whose values are `floats` by column and `ints` by
/// column, in file order) was spelled, so that `write` reproduces it. `write(spelling)` must
/// give the file's bytes for a spelling; the result is checked with it, and when cells and
/// styles cannot reproduce the input the whole file is kept verbatim.
pub(crate) fn capture_tracks_spelling(
    input: &[u8],
    ints: &[&[u32]],
    floats: &[&[f64]],
    write: impl Fn(&TracksSpelling) -> Vec<u8>,
) -> TracksSpelling {
    let verbatim = || TracksSpelling {
        verbatim: Some(input.to_vec()),
        ..TracksSpelling::default()
    };
    let crlf = input
        .iter()
        .position(|&b| b == b'\n')
        .is_some_and(|i| i > 0 && input[i - 1] == b'\r');
    let Some(lines) = data_lines(input, crlf) else {
        return verbatim();
    };
    let rows = floats.first().map_or(0, |c| c.len());
    if lines.len() != rows {
        return verbatim();
    }
    let cells_of = |line: &[u8]| -> Vec<String> {
        line.split(|&b| b == b',')
            .map(|c| String::from_utf8_lossy(c).into_owned())
            .collect()
    };
    let sample: Vec<Vec<String>> = lines
        .iter()
        .take(STYLE_SAMPLE_ROWS)
        .map(|l| cells_of(l))
        .collect();
    let first_float = ints.len();
    let mut styles = Vec::with_capacity(floats.len());
    for (c, values) in floats.iter().enumerate() {
        let column = first_float + c;
        let Some(first) = sample.first().and_then(|cells| cells.get(column)) else {
            return verbatim();
        };
        let misses = |style: NumberStyle| {
            sample
                .iter()
                .zip(values.iter())
                .filter(|(cells, value)| {
                    let mut out = Vec::new();
                    style.write(&mut out, **value);
                    cells.get(column).map(String::as_bytes) != Some(out.as_slice())
                })
                .count()
        };
        let best = NumberStyle::candidates(first)
            .into_iter()
            .min_by_key(|&s| misses(s))
            .unwrap_or(NumberStyle::Fixed(4));
        styles.push(best);
    }
    let mut cells = Vec::new();
    let mut spelled = Vec::new();
    let mut integer = itoa::Buffer::new();
    for (row, line) in lines.iter().enumerate() {
        for (column, text) in line.split(|&b| b == b',').enumerate() {
            spelled.clear();
            if column < first_float {
                let Some(values) = ints.get(column) else {
                    continue;
                };
                spelled.extend_from_slice(integer.format(values[row]).as_bytes());
            } else if let (Some(values), Some(style)) = (
                floats.get(column - first_float),
                styles.get(column - first_float),
            ) {
                style.write(&mut spelled, values[row]);
            } else {
                continue;
            }
            if spelled != text {
                cells.push(Cell {
                    row: row as u64,
                    column: column as u16,
                    text: String::from_utf8_lossy(text).into_owned(),
                });
            }
        }
    }
    let spelling = TracksSpelling {
        crlf,
        final_line_break: input.ends_with(b"\n"),
        styles,
        cells,
        verbatim: None,
    };
    if write(&spelling) == input {
        spelling
    } else {
        verbatim()
    }
}

/// Joins `lines` (each without a line break) as the spelling says they end.
pub(crate) fn finish_lines(out: &mut Vec<u8>, spelling: &TracksSpelling) {
    if spelling.crlf {
        let mut crlf = Vec::with_capacity(out.len() + out.len() / 64);
        for &b in out.iter() {
            if b == b'\n' {
                crlf.push(b'\r');
            }
            crlf.push(b);
        }
        *out = crlf;
    }
    if !spelling.final_line_break {
        if out.ends_with(b"\r\n") {
            out.truncate(out.len() - 2);
        } else if out.ends_with(b"\n") {
            out.truncate(out.len() - 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spelled(style: NumberStyle, v: f64) -> String {
        let mut out = Vec::new();
        style.write(&mut out, v);
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn styles_spell_like_their_writers() {
        assert_eq!(spelled(NumberStyle::Fixed(4), 25.0), "25.0000");
        assert_eq!(spelled(NumberStyle::Fixed(0), 25.0), "25");
        assert_eq!(spelled(NumberStyle::Fixed(6), -0.5), "-0.500000");
        assert_eq!(spelled(NumberStyle::Shortest, 25.0), "25");
        // Python: repr(25.0), repr(1e-05), repr(0.0001), repr(1e16), repr(-0.0), repr(123.456)
        assert_eq!(spelled(NumberStyle::PythonRepr, 25.0), "25.0");
        assert_eq!(spelled(NumberStyle::PythonRepr, 1e-5), "1e-05");
        assert_eq!(spelled(NumberStyle::PythonRepr, 0.0001), "0.0001");
        assert_eq!(spelled(NumberStyle::PythonRepr, 1e16), "1e+16");
        assert_eq!(spelled(NumberStyle::PythonRepr, 1.5e16), "1.5e+16");
        assert_eq!(
            spelled(NumberStyle::PythonRepr, 9999999999999998.0),
            "9999999999999998.0"
        );
        assert_eq!(spelled(NumberStyle::PythonRepr, -0.0), "-0.0");
        assert_eq!(spelled(NumberStyle::PythonRepr, 123.456), "123.456");
        assert_eq!(spelled(NumberStyle::PythonRepr, -2.5e-7), "-2.5e-07");
        assert_eq!(spelled(NumberStyle::PythonRepr, 1.25e200), "1.25e+200");
        for style in [
            NumberStyle::Fixed(4),
            NumberStyle::Shortest,
            NumberStyle::PythonRepr,
        ] {
            assert_eq!(NumberStyle::parse(&style.name()), Some(style));
        }
        assert_eq!(NumberStyle::parse("fixed99"), None);
    }

    #[test]
    fn crlf_and_a_missing_final_break_are_restored() {
        let spelling = TracksSpelling {
            crlf: true,
            final_line_break: false,
            ..TracksSpelling::default()
        };
        let mut out = b"a,b\n1,2\n".to_vec();
        finish_lines(&mut out, &spelling);
        assert_eq!(out, b"a,b\r\n1,2");
    }
}
