//! Reading one recording of a levelX dataset other than rounD: the three CSV files checked
//! against the dataset's schema (every error names the file, line and column), every row
//! kept as its bytes (so that writing it back is byte for byte, whatever the spelling), and
//! the columns roundview draws parsed.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use super::schema::{Dataset, FileSchema, Kind};
use crate::round::{FormatError, Problem, RoundError, format_error as error};

/// The files of one levelX recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FamilyFiles {
    /// The recording id (`XX`).
    pub recording_id: u32,
    /// `XX_recordingMeta.csv`.
    pub recording_meta: PathBuf,
    /// `XX_tracksMeta.csv`.
    pub tracks_meta: PathBuf,
    /// `XX_tracks.csv`.
    pub tracks: PathBuf,
    /// The background image, when one of the dataset's names is there.
    pub background: Option<PathBuf>,
}

impl FamilyFiles {
    /// The files of recording `recording_id` of `dataset` in `data_dir`.
    pub fn in_dir(data_dir: &Path, recording_id: u32, dataset: Dataset) -> FamilyFiles {
        let file = |suffix: &str| data_dir.join(format!("{recording_id:02}_{suffix}"));
        FamilyFiles {
            recording_id,
            recording_meta: file("recordingMeta.csv"),
            tracks_meta: file("tracksMeta.csv"),
            tracks: file("tracks.csv"),
            background: dataset
                .background_suffixes()
                .iter()
                .map(|s| data_dir.join(format!("{recording_id:02}{s}")))
                .find(|p| p.is_file()),
        }
    }
}

/// One track of the tracksMeta file.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyTrack {
    /// Its id as written.
    pub id: i64,
    /// First frame.
    pub initial_frame: u32,
    /// Last frame.
    pub final_frame: u32,
    /// The class word as written (`car`, `truck_bus`, highD's `Car`, `Truck`).
    pub class: String,
    /// Length along the heading, m.
    pub length_m: f64,
    /// Width across it, m.
    pub width_m: f64,
}

/// The rows of the tracks file as roundview draws them: the centre in a y-up metric frame,
/// the heading, the size and the velocity, and each row's bytes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FamilyRows {
    /// Index into [`FamilyRecording::tracks`] of each row.
    pub track: Vec<u32>,
    /// Frame of each row.
    pub frame: Vec<u32>,
    /// Centre x, m.
    pub x_m: Vec<f64>,
    /// Centre y, m (y up).
    pub y_m: Vec<f64>,
    /// Heading, degrees counter-clockwise from +x.
    pub heading_deg: Vec<f64>,
    /// Speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Each row's bytes in the tracks file, with its line break.
    pub spans: Vec<Range<usize>>,
}

/// A recording of highD, inD, exiD or uniD, read and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyRecording {
    /// The dataset.
    pub dataset: Dataset,
    /// Recording id.
    pub recording_id: u32,
    /// Location id.
    pub location_id: u32,
    /// Frames per second.
    pub frame_rate_hz: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// The recordingMeta row as (column, text), in file order.
    pub meta: Vec<(String, String)>,
    /// `XX_recordingMeta.csv` as read.
    pub recording_meta_file: Vec<u8>,
    /// `XX_tracksMeta.csv` as read.
    pub tracks_meta_file: Vec<u8>,
    /// `XX_tracks.csv` as read.
    pub tracks_file: Vec<u8>,
    /// The header line of the tracks file, with its line break.
    pub tracks_header: Range<usize>,
    /// The tracks, in tracksMeta order.
    pub tracks: Vec<FamilyTrack>,
    /// Every row of the tracks file.
    pub rows: FamilyRows,
    /// The background image's file name and bytes, when there is one.
    pub background: Option<(String, Vec<u8>)>,
}

impl FamilyRecording {
    /// A recordingMeta field's text.
    pub fn meta_field(&self, name: &str) -> Option<&str> {
        self.meta
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    /// A recordingMeta field as a number.
    pub fn meta_number(&self, name: &str) -> Option<f64> {
        self.meta_field(name)?.trim().parse().ok()
    }

    /// Where the recording's local frame lies on the earth, from its recordingMeta (`None`
    /// where it lacks latLocation, lonLocation, xUtmOrigin or yUtmOrigin, as highD's does).
    pub fn georeference(&self) -> Option<crate::site::wgs84::Georeference> {
        Some(crate::site::wgs84::Georeference {
            lat_deg: self.meta_number("latLocation")?,
            lon_deg: self.meta_number("lonLocation")?,
            x_utm_origin_m: self.meta_number("xUtmOrigin")?,
            y_utm_origin_m: self.meta_number("yUtmOrigin")?,
        })
    }

    /// The rows of every frame with rows, in file order within a frame.
    pub fn rows_by_frame(&self) -> Vec<(u32, Vec<usize>)> {
        let mut by_frame: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
        for (row, &frame) in self.rows.frame.iter().enumerate() {
            by_frame.entry(frame).or_default().push(row);
        }
        by_frame.into_iter().collect()
    }
}

/// One CSV file split into lines and fields, its header checked against a schema.
struct Csv<'a> {
    path: &'a Path,
    names: Vec<&'a str>,
    /// Byte range of each line with its line break (the header first).
    lines: Vec<Range<usize>>,
    text: &'a str,
    /// Index of each required column in the header.
    at: HashMap<&'static str, usize>,
}

fn text_of<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, RoundError> {
    std::str::from_utf8(bytes).map_err(|e| {
        error(
            path,
            0,
            None,
            Problem::NotANumber,
            "UTF-8 text",
            format!("invalid bytes at offset {}", e.valid_up_to()),
        )
    })
}

impl<'a> Csv<'a> {
    fn parse(
        path: &'a Path,
        bytes: &'a [u8],
        schema: &FileSchema,
        dataset: Dataset,
    ) -> Result<Csv<'a>, RoundError> {
        let text = text_of(path, bytes)?;
        let mut lines = Vec::new();
        let mut start = 0;
        for (i, b) in bytes.iter().enumerate() {
            if *b == b'\n' {
                lines.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < bytes.len() {
            lines.push(start..bytes.len());
        }
        let header = lines.first().map_or("", |r| trim_break(&text[r.clone()]));
        let names: Vec<&str> = header.split(',').collect();
        let mut at = HashMap::new();
        for (name, _) in schema.required {
            match names.iter().position(|n| n == name) {
                Some(i) => {
                    at.insert(*name, i);
                }
                None => {
                    return Err(error(
                        path,
                        1,
                        None,
                        Problem::Header,
                        format!("a column `{name}` (a {dataset} file must have it)"),
                        format!("the columns {}", names.join(",")),
                    ));
                }
            }
        }
        for (i, name) in names.iter().enumerate() {
            if names[..i].contains(name) {
                return Err(error(
                    path,
                    1,
                    Some((i + 1, name)),
                    Problem::Header,
                    "each column once",
                    format!("`{name}` a second time"),
                ));
            }
        }
        if lines.len() < 2 {
            return Err(error(
                path,
                2,
                None,
                Problem::NoRows,
                "at least one data row",
                "none",
            ));
        }
        Ok(Csv {
            path,
            names,
            lines,
            text,
            at,
        })
    }

    /// The fields of data line `i` (0-based after the header), checked for their number.
    fn fields(&self, i: usize) -> Result<Vec<&'a str>, RoundError> {
        let line = trim_break(&self.text[self.lines[i + 1].clone()]);
        let fields: Vec<&str> = line.split(',').collect();
        if line.is_empty() {
            return Err(error(
                self.path,
                i + 2,
                None,
                Problem::EmptyLine,
                format!("a row of {} fields", self.names.len()),
                "an empty line",
            ));
        }
        if fields.len() != self.names.len() {
            let (problem, column) = match fields.len() < self.names.len() {
                true => (Problem::MissingField, fields.len()),
                false => (Problem::ExtraField, self.names.len()),
            };
            let name = self.names.get(column).copied().unwrap_or("");
            return Err(error(
                self.path,
                i + 2,
                Some((column + 1, name)),
                problem,
                format!("{} fields", self.names.len()),
                format!("{} fields", fields.len()),
            ));
        }
        Ok(fields)
    }

    fn rows(&self) -> usize {
        self.lines.len() - 1
    }

    /// A required column's value in `fields` of data line `i`, parsed as its kind says.
    fn number(
        &self,
        fields: &[&str],
        i: usize,
        name: &'static str,
        kind: Kind,
    ) -> Result<f64, RoundError> {
        let column = self.at[name];
        let text = fields[column].trim();
        let value = match kind {
            Kind::Int => text.parse::<i64>().map(|v| v as f64).ok(),
            _ => text.parse::<f64>().ok().filter(|v| v.is_finite()),
        };
        value.ok_or_else(|| {
            error(
                self.path,
                i + 2,
                Some((column + 1, name)),
                Problem::NotANumber,
                match kind {
                    Kind::Int => "an integer",
                    _ => "a finite number",
                },
                format!("`{text}`"),
            )
        })
    }

    fn text_field(&self, fields: &[&'a str], name: &'static str) -> &'a str {
        fields[self.at[name]]
    }
}

fn trim_break(line: &str) -> &str {
    let line = line.strip_suffix('\n').unwrap_or(line);
    line.strip_suffix('\r').unwrap_or(line)
}

fn read_file(path: &Path) -> Result<Vec<u8>, RoundError> {
    std::fs::read(path).map_err(|source| RoundError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn frame_of(
    path: &Path,
    line: usize,
    name: &str,
    column: usize,
    v: f64,
) -> Result<u32, RoundError> {
    if v < 0.0 || v > f64::from(u32::MAX) {
        return Err(error(
            path,
            line,
            Some((column, name)),
            Problem::OutOfRange,
            "a non-negative frame",
            format!("{v}"),
        ));
    }
    Ok(v as u32)
}

/// Reads and checks one recording of `dataset` (not rounD, which [`crate::round`] reads);
/// derived fields that disagree (numFrames) are returned as warnings.
pub fn read_family(
    files: &FamilyFiles,
    dataset: Dataset,
) -> Result<(FamilyRecording, Vec<FormatError>), RoundError> {
    let [meta_schema, tracks_meta_schema, tracks_schema] = dataset.schema();
    let mut warnings = Vec::new();

    let recording_meta_file = read_file(&files.recording_meta)?;
    let meta_csv = Csv::parse(
        &files.recording_meta,
        &recording_meta_file,
        &meta_schema,
        dataset,
    )?;
    if meta_csv.rows() != 1 {
        return Err(error(
            &files.recording_meta,
            3,
            None,
            Problem::ExtraField,
            "exactly one data row",
            format!("{} rows", meta_csv.rows()),
        ));
    }
    let fields = meta_csv.fields(0)?;
    let mut numbers = HashMap::new();
    for (name, kind) in meta_schema.required {
        if *kind != Kind::Text {
            numbers.insert(*name, meta_csv.number(&fields, 0, name, *kind)?);
        }
    }
    let recording_id = numbers[dataset.recording_id_column()] as u32;
    if recording_id != files.recording_id {
        let column = meta_csv.at[dataset.recording_id_column()];
        return Err(error(
            &files.recording_meta,
            2,
            Some((column + 1, dataset.recording_id_column())),
            Problem::Inconsistent,
            format!("recording {} (from the file name)", files.recording_id),
            recording_id.to_string(),
        ));
    }
    let meta: Vec<(String, String)> = meta_csv
        .names
        .iter()
        .zip(&fields)
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let frame_rate_hz = numbers["frameRate"];
    let duration_s = numbers["duration"];
    let location_id = numbers["locationId"] as u32;

    let tracks_meta_file = read_file(&files.tracks_meta)?;
    let csv = Csv::parse(
        &files.tracks_meta,
        &tracks_meta_file,
        &tracks_meta_schema,
        dataset,
    )?;
    let id_column = dataset.track_id_column();
    let mut tracks = Vec::with_capacity(csv.rows());
    let mut index_of = HashMap::new();
    for i in 0..csv.rows() {
        let f = csv.fields(i)?;
        let id = csv.number(&f, i, id_column, Kind::Int)? as i64;
        let initial = csv.number(&f, i, "initialFrame", Kind::Int)?;
        let last = csv.number(&f, i, "finalFrame", Kind::Int)?;
        let num_frames = csv.number(&f, i, "numFrames", Kind::Int)?;
        let initial_frame = frame_of(
            &files.tracks_meta,
            i + 2,
            "initialFrame",
            csv.at["initialFrame"] + 1,
            initial,
        )?;
        let final_frame = frame_of(
            &files.tracks_meta,
            i + 2,
            "finalFrame",
            csv.at["finalFrame"] + 1,
            last,
        )?;
        if final_frame < initial_frame {
            return Err(error(
                &files.tracks_meta,
                i + 2,
                Some((csv.at["finalFrame"] + 1, "finalFrame")),
                Problem::OutOfRange,
                format!("a frame from initialFrame {initial_frame} on"),
                final_frame.to_string(),
            ));
        }
        let expected = f64::from(final_frame - initial_frame + 1);
        if num_frames != expected {
            warnings.push(FormatError {
                path: files.tracks_meta.clone(),
                line: i + 2,
                column: Some((csv.at["numFrames"] + 1, "numFrames".into())),
                problem: Problem::Inconsistent,
                expected: format!("{expected} (finalFrame - initialFrame + 1)"),
                found: format!("{num_frames}"),
            });
        }
        if index_of.insert(id, tracks.len()).is_some() {
            return Err(error(
                &files.tracks_meta,
                i + 2,
                Some((csv.at[id_column] + 1, id_column)),
                Problem::Inconsistent,
                "each track once",
                format!("track {id} a second time"),
            ));
        }
        // highD's width is the box along x (the vehicle's length), its height across.
        let (length_m, width_m) = match dataset {
            Dataset::HighD => (
                csv.number(&f, i, "width", Kind::Float)?,
                csv.number(&f, i, "height", Kind::Float)?,
            ),
            _ => (
                csv.number(&f, i, "length", Kind::Float)?,
                csv.number(&f, i, "width", Kind::Float)?,
            ),
        };
        tracks.push(FamilyTrack {
            id,
            initial_frame,
            final_frame,
            class: csv.text_field(&f, "class").to_string(),
            length_m,
            width_m,
        });
    }

    let tracks_file = read_file(&files.tracks)?;
    let (rows, header_len) = read_rows(
        files,
        dataset,
        &tracks_file,
        &tracks_schema,
        &tracks,
        &index_of,
    )?;
    let background = match &files.background {
        Some(path) => Some((
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            read_file(path)?,
        )),
        None => None,
    };
    Ok((
        FamilyRecording {
            dataset,
            recording_id,
            location_id,
            frame_rate_hz,
            duration_s,
            meta,
            recording_meta_file,
            tracks_meta_file,
            tracks_file,
            tracks_header: 0..header_len,
            tracks,
            rows,
            background,
        },
        warnings,
    ))
}

/// The rows of the tracks file, checked: each row's track in tracksMeta, each track's rows
/// one block of consecutive frames from its initialFrame to its finalFrame. Also returns the
/// header line's length.
fn read_rows(
    files: &FamilyFiles,
    dataset: Dataset,
    bytes: &[u8],
    schema: &FileSchema,
    tracks: &[FamilyTrack],
    index_of: &HashMap<i64, usize>,
) -> Result<(FamilyRows, usize), RoundError> {
    let path = &files.tracks;
    let csv = Csv::parse(path, bytes, schema, dataset)?;
    let id_column = dataset.track_id_column();
    let n = csv.rows();
    let mut rows = FamilyRows {
        track: Vec::with_capacity(n),
        frame: Vec::with_capacity(n),
        x_m: Vec::with_capacity(n),
        y_m: Vec::with_capacity(n),
        heading_deg: Vec::with_capacity(n),
        speed_mps: Vec::with_capacity(n),
        spans: csv.lines[1..].to_vec(),
    };
    let mut seen = vec![0u32; tracks.len()];
    let mut current: Option<usize> = None;
    for i in 0..n {
        let f = csv.fields(i)?;
        let id = csv.number(&f, i, id_column, Kind::Int)? as i64;
        let line = i + 2;
        let Some(&t) = index_of.get(&id) else {
            return Err(error(
                path,
                line,
                Some((csv.at[id_column] + 1, id_column)),
                Problem::Inconsistent,
                "a track of the tracksMeta file",
                format!("track {id}"),
            ));
        };
        let track = &tracks[t];
        if current != Some(t) && seen[t] > 0 {
            return Err(error(
                path,
                line,
                Some((csv.at[id_column] + 1, id_column)),
                Problem::FrameGap,
                format!("the rows of track {id} in one block"),
                format!("track {id} again after other tracks"),
            ));
        }
        current = Some(t);
        let frame_value = csv.number(&f, i, "frame", Kind::Int)?;
        let frame = frame_of(path, line, "frame", csv.at["frame"] + 1, frame_value)?;
        let expected = track.initial_frame + seen[t];
        if frame != expected || frame > track.final_frame {
            return Err(error(
                path,
                line,
                Some((csv.at["frame"] + 1, "frame")),
                Problem::FrameGap,
                format!(
                    "frame {expected} of track {id} (its frames run {}..={})",
                    track.initial_frame, track.final_frame
                ),
                frame.to_string(),
            ));
        }
        seen[t] += 1;
        let number = |name: &'static str| csv.number(&f, i, name, Kind::Float);
        let (x, y, heading, vx, vy) = match dataset {
            Dataset::HighD => {
                // Image axes (y down), x and y the box's top-left corner.
                let (x, y) = (number("x")?, number("y")?);
                let (w, h) = (number("width")?, number("height")?);
                let (vx, vy) = (number("xVelocity")?, -number("yVelocity")?);
                (
                    x + w / 2.0,
                    -(y + h / 2.0),
                    vy.atan2(vx).to_degrees(),
                    vx,
                    vy,
                )
            }
            _ => (
                number("xCenter")?,
                number("yCenter")?,
                number("heading")?,
                number("xVelocity")?,
                number("yVelocity")?,
            ),
        };
        rows.track.push(t as u32);
        rows.frame.push(frame);
        rows.x_m.push(x);
        rows.y_m.push(y);
        rows.heading_deg.push(heading);
        rows.speed_mps.push(vx.hypot(vy));
    }
    for (t, track) in tracks.iter().enumerate() {
        let expected = track.final_frame - track.initial_frame + 1;
        if seen[t] != expected {
            return Err(error(
                path,
                csv.lines.len() + 1,
                None,
                Problem::FrameGap,
                format!(
                    "{expected} rows of track {} (frames {}..={})",
                    track.id, track.initial_frame, track.final_frame
                ),
                format!("{} rows", seen[t]),
            ));
        }
    }
    Ok((rows, csv.lines[0].end))
}
