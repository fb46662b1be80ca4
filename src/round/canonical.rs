//! Whether a tracks file is spelled as roundview's own writer spells it, told from its text
//! without writing it back: the fast answer to the round-trip check that every conversion
//! makes (`write::tracks_csv_is`), which writes the file back and compares only where this
//! cannot say yes.
//!
//! The writer's spelling is fixed by the values: the recording's id, integers without sign or
//! leading zeros, floats with exactly four decimals (`write_fixed4`), LF line ends and a final
//! line break. A cell in that form with at most 15 significant digits reads into a double
//! that `write_fixed4` writes back as the same text (the double holds the cell's value to
//! within 2^-53 of it, far less than the half unit of the fourth decimal that would change
//! a digit). The values are polars' reading of the same cells, row for row, so a file whose
//! every cell is in that form is the file the writer would write; every 64th row is read
//! back and compared with the recording's values besides, so that a reading that ever
//! reordered or changed a value is caught here and left to the full check.

use super::Recording;
use super::schema::{TRACKS_FLOAT_COLUMNS, TRACKS_INT_COLUMNS};

/// Bytes of the file scanned by one task (cut at a line break).
const BLOCK_BYTES: usize = 1 << 20;

/// Rows between two rows whose cells are read back and compared with the recording.
const SAMPLE_EVERY: usize = 64;

/// The most significant digits a fixed-4 cell may have for a double to carry it exactly.
const MAX_DIGITS: usize = 15;

/// Whether `data` (the tracks file after its header line) is exactly what roundview's writer
/// writes for `recording`. `false` means only that the text alone cannot tell.
pub(crate) fn tracks_text_is_canonical(recording: &Recording, data: &[u8]) -> bool {
    use rayon::prelude::*;
    if data.last() != Some(&b'\n') {
        return false;
    }
    let mut blocks = Vec::new();
    let mut start = 0;
    while start < data.len() {
        // The block ends at the first line break at or after BLOCK_BYTES (the data's last
        // byte is one).
        let probe = (start + BLOCK_BYTES).min(data.len() - 1);
        let end =
            probe + memchr::memchr(b'\n', &data[probe..]).map_or(data.len() - probe, |i| i + 1);
        blocks.push(start..end);
        start = end;
    }
    // Each block's lines, and from them the row it starts at.
    let lines: Vec<usize> = blocks
        .par_iter()
        .map(|block| memchr::memchr_iter(b'\n', &data[block.clone()]).count())
        .collect();
    if lines.iter().sum::<usize>() != recording.tracks.len() {
        return false;
    }
    let first_rows: Vec<usize> = lines
        .iter()
        .scan(0, |row, &n| {
            *row += n;
            Some(*row - n)
        })
        .collect();
    let id = itoa::Buffer::new()
        .format(recording.meta.recording_id)
        .as_bytes()
        .to_vec();
    let blocks: Vec<_> = blocks.into_iter().zip(first_rows).zip(lines).collect();
    blocks.par_iter().all(|((block, first_row), lines)| {
        data[block.clone()]
            .split(|&b| b == b'\n')
            .take(*lines)
            .enumerate()
            .all(|(i, line)| {
                let row = first_row + i;
                line_is_canonical(line, &id)
                    && (row % SAMPLE_EVERY != 0 || line_reads_as(line, recording, row))
            })
    })
}

/// A data line in the writer's form: the id, three plain integers, the fixed-4 floats.
fn line_is_canonical(line: &[u8], id: &[u8]) -> bool {
    let mut fields = line.split(|&b| b == b',');
    fields.next() == Some(id)
        && (1..TRACKS_INT_COLUMNS).all(|_| fields.next().is_some_and(is_plain_integer))
        && (0..TRACKS_FLOAT_COLUMNS).all(|_| fields.next().is_some_and(is_fixed4))
        && fields.next().is_none()
}

/// Digits without a sign or a leading zero (a single "0" aside), short enough for a u32.
fn is_plain_integer(cell: &[u8]) -> bool {
    !cell.is_empty()
        && cell.len() <= 9
        && (cell.len() == 1 || cell[0] != b'0')
        && cell.iter().all(u8::is_ascii_digit)
}

/// An optional minus, the whole part without leading zeros, a point and four decimals, at
/// most [`MAX_DIGITS`] digits in all.
fn is_fixed4(cell: &[u8]) -> bool {
    let digits = cell.strip_prefix(b"-").unwrap_or(cell);
    let Some(point) = digits.len().checked_sub(5) else {
        return false;
    };
    let (whole, fraction) = (&digits[..point], &digits[point + 1..]);
    digits[point] == b'.'
        && !whole.is_empty()
        && digits.len() - 1 <= MAX_DIGITS
        && (whole.len() == 1 || whole[0] != b'0')
        && whole.iter().all(u8::is_ascii_digit)
        && fraction.iter().all(u8::is_ascii_digit)
}

/// Whether the cells of `line` (a line in the writer's form) read back as the recording's
/// values at `row`.
fn line_reads_as(line: &[u8], recording: &Recording, row: usize) -> bool {
    let tracks = &recording.tracks;
    let cells: Vec<&str> = match std::str::from_utf8(line) {
        Ok(line) => line.split(',').collect(),
        Err(_) => return false,
    };
    let ints = [&tracks.track_id, &tracks.frame, &tracks.track_lifetime];
    ints.iter()
        .zip(&cells[1..TRACKS_INT_COLUMNS])
        .all(|(column, cell)| cell.parse::<u32>().ok() == column.get(row).copied())
        && tracks
            .float_columns()
            .iter()
            .zip(&cells[TRACKS_INT_COLUMNS..])
            .all(|(column, cell)| {
                let read = cell.parse::<f64>().ok().map(f64::to_bits);
                read.is_some() && read == column.get(row).map(|v| v.to_bits())
            })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_in_the_writers_form() {
        for good in [
            "0.0000",
            "-0.0000",
            "12.3456",
            "-7.5000",
            "12345678901.2345",
        ] {
            assert!(is_fixed4(good.as_bytes()), "{good}");
        }
        for bad in [
            "",
            "1",
            "1.000",
            "1.00000",
            "01.0000",
            "+1.0000",
            "1.0e00",
            "-.0000",
            ".0000",
            "123456789012.3456",
            "1,0000",
            "1.00 0",
            "--1.0000",
        ] {
            assert!(!is_fixed4(bad.as_bytes()), "{bad}");
        }
        for good in ["0", "7", "1234"] {
            assert!(is_plain_integer(good.as_bytes()), "{good}");
        }
        for bad in ["", "07", "+7", "-7", "1.0", "1234567890"] {
            assert!(!is_plain_integer(bad.as_bytes()), "{bad}");
        }
    }

    #[test]
    fn the_text_test_agrees_with_writing_the_file_back() {
        let recording = crate::synth::test_recording(20.0, 30.0, 3);
        let csv = super::super::write::tracks_csv_spelled(&recording, &Default::default());
        let data = &csv[csv.iter().position(|&b| b == b'\n').unwrap() + 1..];
        assert!(tracks_text_is_canonical(&recording, data));
        // A trailing zero too many, a line end in CR LF, a missing final break, a row short:
        // the text cannot tell, and the full check decides.
        let text = String::from_utf8(data.to_vec()).unwrap();
        let first_float = text.find('.').unwrap();
        let mut padded = text.clone();
        padded.insert(first_float + 5, '0');
        assert!(!tracks_text_is_canonical(&recording, padded.as_bytes()));
        assert!(!tracks_text_is_canonical(
            &recording,
            text.replace('\n', "\r\n").as_bytes()
        ));
        assert!(!tracks_text_is_canonical(
            &recording,
            text.trim_end().as_bytes()
        ));
        let short = &text[..text.trim_end().rfind('\n').unwrap() + 1];
        assert!(!tracks_text_is_canonical(&recording, short.as_bytes()));
        // A value the reading changed (here: the recording's, after the read) is caught by
        // the sampled rows.
        let mut changed = recording.clone();
        changed.tracks.x_m[SAMPLE_EVERY] += 1.0;
        assert!(!tracks_text_is_canonical(&changed, data));
    }
}
