//! Reader and writer tests on a small hand-made recording: the round trip, and one test per
//! class of format violation, each checking that the message names file, line and column.

use std::path::Path;

use super::*;

/// The metadata of a hand-made recording 07 of 0.2 s at Neuweiler with these tracks.
pub(crate) fn hand_made_meta(num_vehicles: u32, num_vrus: u32) -> RecordingMeta {
    RecordingMeta {
        recording_id: 7,
        location_id: 0,
        frame_rate_hz: 25.0,
        speed_limit_mps: 13.8889,
        weekday: "monday".into(),
        start_time_h: 9,
        duration_s: 0.2,
        num_tracks: num_vehicles + num_vrus,
        num_vehicles,
        num_vrus,
        lat_location_deg: 50.765839,
        lon_location_deg: 6.090638,
        x_utm_origin_m: 294176.5,
        y_utm_origin_m: 5628130.8,
        ortho_px_to_meter: 0.0101362,
    }
}

fn tiny_recording() -> Recording {
    let meta = hand_made_meta(1, 1);
    let tracks_meta = vec![
        TrackMeta {
            track_id: 0,
            initial_frame: 0,
            final_frame: 2,
            num_frames: 3,
            width_m: 1.8,
            length_m: 4.5,
            class: AgentClass::Car,
        },
        TrackMeta {
            track_id: 1,
            initial_frame: 3,
            final_frame: 4,
            num_frames: 2,
            width_m: 0.6,
            length_m: 0.7,
            class: AgentClass::Pedestrian,
        },
    ];
    let mut tracks = Tracks::default();
    for (track, frame, lifetime, x) in [
        (0, 0, 0, 70.1),
        (0, 1, 1, 70.6),
        (0, 2, 2, 71.1),
        (1, 3, 0, 40.0),
        (1, 4, 1, 40.05),
    ] {
        tracks.track_id.push(track);
        tracks.frame.push(frame);
        tracks.track_lifetime.push(lifetime);
        let (w, l) = if track == 0 { (1.8, 4.5) } else { (0.6, 0.7) };
        let values = [
            x, -60.25, 89.9999, w, l, 12.5, -0.0001, 0.0, -0.3, 12.5, 0.0, -0.3, 0.0,
        ];
        for (column, value) in tracks.float_columns_mut().into_iter().zip(values) {
            column.push(value);
        }
    }
    Recording::from_parts(
        meta,
        tracks_meta,
        tracks,
        b"\x89PNG\r\n\x1a\nnot really an image".to_vec(),
    )
}

fn write_tiny(dir: &Path) -> RecordingFiles {
    write_recording(&tiny_recording(), dir).unwrap()
}

/// Edits one file of a fresh tiny recording and returns the reader's error.
fn error_after(
    edit_file: fn(&RecordingFiles) -> &Path,
    edit: impl Fn(String) -> String,
) -> FormatError {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    let path = edit_file(&files).to_path_buf();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, edit(text)).unwrap();
    let error = read_recording(&files).unwrap_err();
    let format = error
        .format_error()
        .cloned()
        .unwrap_or_else(|| panic!("not a format error: {error}"));
    let message = error.to_string();
    assert!(
        message.contains(path.file_name().unwrap().to_str().unwrap()),
        "{message}"
    );
    assert!(
        message.contains(&format!("line {}", format.line)),
        "{message}"
    );
    format
}

fn tracks(f: &RecordingFiles) -> &Path {
    &f.tracks
}
fn tracks_meta(f: &RecordingFiles) -> &Path {
    &f.tracks_meta
}
fn recording_meta(f: &RecordingFiles) -> &Path {
    &f.recording_meta
}

fn replace_line(text: String, line: usize, new: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[line - 1] = new.to_string();
    lines.join("\n") + "\n"
}

fn edit_field(text: String, line: usize, column: usize, value: &str) -> String {
    let old = text.lines().nth(line - 1).unwrap().to_string();
    let mut fields: Vec<&str> = old.split(',').collect();
    fields[column - 1] = value;
    let new = fields.join(",");
    replace_line(text, line, &new)
}

fn assert_at(error: &FormatError, problem: Problem, line: usize, column: Option<(usize, &str)>) {
    assert_eq!(error.problem, problem, "{error}");
    assert_eq!(error.line, line, "{error}");
    assert_eq!(
        error.column.as_ref().map(|(n, s)| (*n, s.as_str())),
        column,
        "{error}"
    );
}

#[test]
fn reading_and_writing_reproduces_the_files_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    let read = read_recording(&files).unwrap();
    assert_eq!(read, tiny_recording());
    let again = tempfile::tempdir().unwrap();
    let files_again = write_recording(&read, again.path()).unwrap();
    for (a, b) in [
        (&files.recording_meta, &files_again.recording_meta),
        (&files.tracks_meta, &files_again.tracks_meta),
        (&files.tracks, &files_again.tracks),
        (&files.background, &files_again.background),
    ] {
        assert_eq!(
            std::fs::read(a).unwrap(),
            std::fs::read(b).unwrap(),
            "{}",
            a.display()
        );
    }
    let text = std::fs::read_to_string(&files.tracks).unwrap();
    assert_eq!(
        text.lines().nth(1).unwrap(),
        "7,0,0,0,70.1000,-60.2500,89.9999,1.8000,4.5000,12.5000,-0.0001,0.0000,-0.3000,12.5000,0.0000,-0.3000,0.0000"
    );
    let meta = std::fs::read_to_string(&files.recording_meta).unwrap();
    assert!(
        meta.ends_with(",50.765839,6.090638,294176.5,5628130.8,0.0101362\n"),
        "{meta}"
    );
}

#[test]
fn a_missing_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    std::fs::remove_file(&files.tracks).unwrap();
    let error = read_recording(&files).unwrap_err();
    assert!(matches!(error, RoundError::Io { .. }));
    assert!(error.to_string().contains("07_tracks.csv"), "{error}");
}

#[test]
fn a_wrong_header_names_the_column() {
    let e = error_after(tracks, |t| t.replacen("xCenter", "x_center", 1));
    assert_at(&e, Problem::Header, 1, Some((5, "xCenter")));
    assert!(e.found.contains("x_center"));
}

#[test]
fn a_missing_header_column_is_reported() {
    let e = error_after(tracks_meta, |t| t.replacen(",class", "", 1));
    assert_at(&e, Problem::Header, 1, Some((8, "class")));
}

#[test]
fn a_non_number_names_line_and_column() {
    let e = error_after(tracks, |t| edit_field(t, 3, 6, "abc"));
    assert_at(&e, Problem::NotANumber, 3, Some((6, "yCenter")));
    assert_eq!(e.found, "`abc`");
}

#[test]
fn a_non_integer_id_is_not_a_number() {
    let e = error_after(tracks, |t| edit_field(t, 4, 3, "2.5"));
    assert_at(&e, Problem::NotANumber, 4, Some((3, "frame")));
}

#[test]
fn a_nan_is_not_finite() {
    let e = error_after(tracks, |t| edit_field(t, 5, 10, "NaN"));
    assert_at(&e, Problem::NotFinite, 5, Some((10, "xVelocity")));
}

#[test]
fn a_truncated_row_names_the_first_missing_column() {
    let e = error_after(tracks, |t| {
        let cut = t.trim_end().rsplit_once(',').unwrap().0;
        cut.rsplitn(5, ',').nth(4).unwrap().to_string()
    });
    assert_at(&e, Problem::MissingField, 6, Some((13, "yAcceleration")));
}

#[test]
fn an_extra_field_is_reported() {
    let e = error_after(tracks_meta, |t| {
        let line = t.lines().nth(1).unwrap().to_string() + ",9";
        replace_line(t, 2, &line)
    });
    assert_at(&e, Problem::ExtraField, 2, Some((9, "")));
}

#[test]
fn an_empty_line_is_reported() {
    let e = error_after(tracks, |t| {
        let mut lines: Vec<&str> = t.lines().collect();
        lines.insert(3, "");
        lines.join("\n") + "\n"
    });
    assert_at(&e, Problem::EmptyLine, 4, None);
}

#[test]
fn an_unknown_class_is_reported() {
    let e = error_after(tracks_meta, |t| t.replace("pedestrian", "tram"));
    assert_at(&e, Problem::UnknownClass, 3, Some((8, "class")));
}

#[test]
fn a_gap_in_frames_is_reported() {
    let e = error_after(tracks, |t| edit_field(t, 3, 3, "5"));
    assert_at(&e, Problem::FrameGap, 3, Some((3, "frame")));
    assert!(e.expected.contains("frame 1 of track 0"), "{e}");
}

#[test]
fn rows_of_another_track_in_the_middle_are_a_gap() {
    let e = error_after(tracks, |t| edit_field(t, 3, 2, "1"));
    assert_at(&e, Problem::FrameGap, 3, Some((2, "trackId")));
}

/// Edits one file of a fresh tiny recording and returns the reader's warnings (read not
/// strictly) and its error when read strictly.
fn warnings_after(
    edit_file: fn(&RecordingFiles) -> &Path,
    edit: impl Fn(String) -> String,
) -> (Vec<FormatError>, FormatError) {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    let path = edit_file(&files).to_path_buf();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, edit(text)).unwrap();
    let reading = read_recording_with(&files, ReadOptions::default()).unwrap();
    let strict = ReadOptions {
        strict: true,
        ..ReadOptions::default()
    };
    let error = read_recording_with(&files, strict).unwrap_err();
    let error = error.format_error().cloned().unwrap();
    (reading.warnings, error)
}

#[test]
fn num_frames_that_disagree_with_the_frames_are_a_warning_or_under_strict_an_error() {
    let (warnings, strict) = warnings_after(tracks_meta, |t| edit_field(t, 2, 5, "4"));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_at(
        &warnings[0],
        Problem::Inconsistent,
        2,
        Some((5, "numFrames")),
    );
    assert_eq!(strict, warnings[0]);
}

#[test]
fn a_track_past_the_duration_is_a_warning() {
    // 0.04 s at 25 Hz: frames 0 ..= 1, but the tracks end at frames 2 and 4.
    let (warnings, _) = warnings_after(recording_meta, |t| edit_field(t, 2, 7, "0.0400"));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_at(
        &warnings[0],
        Problem::OutOfRange,
        2,
        Some((4, "finalFrame")),
    );
    assert!(warnings[0].found.contains("1 more rows"), "{}", warnings[0]);
}

#[test]
fn sizes_must_match_tracks_meta() {
    let e = error_after(tracks, |t| edit_field(t, 3, 8, "2.1000"));
    assert_at(&e, Problem::Inconsistent, 3, Some((8, "width")));
}

#[test]
fn counts_in_recording_meta_that_no_convention_explains_are_a_warning() {
    let (warnings, strict) = warnings_after(recording_meta, |t| edit_field(t, 2, 10, "0"));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_at(
        &warnings[0],
        Problem::Inconsistent,
        2,
        Some((10, "numVRUs")),
    );
    assert_eq!(strict, warnings[0]);
}

#[test]
fn motorcycles_counted_as_vehicles_are_accepted_silently() {
    let dir = tempfile::tempdir().unwrap();
    let mut recording = tiny_recording();
    recording.tracks_meta[1].class = AgentClass::Motorcycle;
    recording.tracks_meta[1].width_m = 0.6;
    // RounD counts the motorcycle among the VRUs (1 + 1); another writer among the vehicles.
    recording.meta.num_vehicles = 2;
    recording.meta.num_vrus = 0;
    let files = write_recording(&recording, dir.path()).unwrap();
    let strict = ReadOptions {
        strict: true,
        keep_spelling: true,
    };
    let reading = read_recording_with(&files, strict).unwrap();
    assert!(reading.warnings.is_empty(), "{:?}", reading.warnings);
    assert_eq!(reading.recording.meta.num_vehicles, 2);
}

#[test]
fn a_recording_without_its_background_is_read_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    std::fs::remove_file(&files.background).unwrap();
    let reading = read_recording_with(&files, ReadOptions::default()).unwrap();
    assert!(reading.recording.background_png.is_empty());
    assert_eq!(reading.warnings.len(), 1);
    assert_eq!(reading.warnings[0].problem, Problem::MissingFile);
    assert!(
        reading.warnings[0]
            .to_string()
            .contains("07_background.png")
    );
    let again = tempfile::tempdir().unwrap();
    let written = write_recording(&reading.recording, again.path()).unwrap();
    assert!(
        !written.background.exists(),
        "no background is made up on export"
    );
}

/// Rewrites a tiny recording's files in another tool's spelling, reads them keeping the
/// spelling, and checks that writing the recording back gives the input byte for byte.
fn round_trip_in_spelling(spell: impl Fn(&str, String) -> String) -> Recording {
    let dir = tempfile::tempdir().unwrap();
    let files = write_tiny(dir.path());
    for path in [&files.recording_meta, &files.tracks_meta, &files.tracks] {
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(path).unwrap();
        std::fs::write(path, spell(&name, text)).unwrap();
    }
    let options = ReadOptions {
        strict: false,
        keep_spelling: true,
    };
    let reading = read_recording_with(&files, options).unwrap();
    assert_eq!(reading.recording.tracks, tiny_recording().tracks);
    let again = tempfile::tempdir().unwrap();
    let written = write_recording(&reading.recording, again.path()).unwrap();
    for (a, b) in [
        (&files.recording_meta, &written.recording_meta),
        (&files.tracks_meta, &written.tracks_meta),
        (&files.tracks, &written.tracks),
    ] {
        assert_eq!(
            String::from_utf8(std::fs::read(b).unwrap()).unwrap(),
            String::from_utf8(std::fs::read(a).unwrap()).unwrap(),
            "{}",
            a.display()
        );
    }
    reading.recording
}

/// Respells every float field of a CSV text with `respell(field)`.
fn respell_floats(text: &str, respell: impl Fn(f64) -> String) -> String {
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            if i == 0 {
                return line.to_string();
            }
            line.split(',')
                .map(|field| match field.contains('.') {
                    true => respell(field.parse().unwrap()),
                    false => field.to_string(),
                })
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

#[test]
fn trailing_zeros_in_the_meta_files_export_byte_for_byte() {
    let recording = round_trip_in_spelling(|name, text| match name {
        "07_recordingMeta.csv" => text.replace(",25,", ",25.0000,"),
        _ => text,
    });
    assert_eq!(recording.meta.frame_rate_hz, 25.0);
    assert!(recording.spelling.recording_meta.is_some());
    assert!(recording.spelling.tracks.is_default());
}

#[test]
fn pandas_spelling_crlf_and_exponents_export_byte_for_byte() {
    // pandas' to_csv writes Python's repr: 70.1, 0.0, -0.0001, 1e-05.
    let python = |v: f64| {
        let mut out = Vec::new();
        super::number::write_python_repr(&mut out, v);
        String::from_utf8(out).unwrap()
    };
    let recording = round_trip_in_spelling(|name, text| {
        let text = match name {
            "07_tracks.csv" => respell_floats(&text, python).replace("12.5,", "1.25e+01,"),
            _ => respell_floats(&text, python),
        };
        text.replace('\n', "\r\n")
    });
    let tracks = &recording.spelling.tracks;
    assert!(tracks.crlf);
    assert!(
        tracks.verbatim.is_none(),
        "reproduced from values, not kept as text"
    );
    assert_eq!(tracks.styles[0], NumberStyle::PythonRepr);
    assert!(
        !tracks.cells.is_empty(),
        "the exponents are kept cell by cell"
    );
}

#[test]
fn six_decimals_without_a_final_line_break_export_byte_for_byte() {
    let recording = round_trip_in_spelling(|name, text| match name {
        "07_tracks.csv" => respell_floats(&text, |v| format!("{v:.6}"))
            .trim_end()
            .to_string(),
        _ => text,
    });
    let tracks = &recording.spelling.tracks;
    assert_eq!(tracks.styles, vec![NumberStyle::Fixed(6); 13]);
    assert!(tracks.cells.is_empty() && !tracks.final_line_break);
}

#[test]
fn what_no_spelling_reproduces_is_kept_verbatim() {
    let recording = round_trip_in_spelling(|name, text| match name {
        // Line endings mixed within the file: only the text itself reproduces it.
        "07_tracks.csv" => text.replacen('\n', "\r\n", 2),
        _ => text,
    });
    assert!(recording.spelling.tracks.verbatim.is_some());
}

#[test]
fn roundviews_own_files_need_no_spelling() {
    let recording = round_trip_in_spelling(|_, text| text);
    assert!(recording.spelling.is_default());
}

#[test]
fn recording_ids_read_as_ranges_and_lists() {
    let ids = |text: &str| text.parse::<RecordingIds>().map(|r| r.0);
    assert_eq!(ids("2-5").unwrap(), vec![2, 3, 4, 5]);
    assert_eq!(ids("0,1,5-7,1").unwrap(), vec![0, 1, 5, 6, 7]);
    assert_eq!(ids("3").unwrap(), vec![3]);
    assert!(ids("5-2").unwrap_err().contains("backwards"));
    assert!(ids("a").unwrap_err().contains("not a recording id"));
    assert!(ids("").is_err());
}

#[test]
fn the_recording_id_must_agree_between_files() {
    let e = error_after(tracks, |t| edit_field(t, 2, 1, "8"));
    assert_at(&e, Problem::Inconsistent, 2, Some((1, "recordingId")));
}

#[test]
fn a_negative_frame_is_out_of_range() {
    let e = error_after(tracks_meta, |t| edit_field(t, 2, 3, "-1"));
    assert_at(&e, Problem::OutOfRange, 2, Some((3, "initialFrame")));
}

#[test]
fn an_empty_table_has_no_rows() {
    let e = error_after(tracks_meta, |t| {
        t.lines().next().unwrap().to_string() + "\n"
    });
    assert_at(&e, Problem::NoRows, 2, None);
}

#[test]
fn inds_truck_bus_reads_as_truck() {
    assert_eq!(AgentClass::parse("truck_bus"), Some(AgentClass::Truck));
}

#[test]
fn a_folder_without_recordings_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let error = DatasetFolder::open(dir.path()).unwrap_err();
    assert!(error.to_string().contains("no RounD recording"), "{error}");
}

#[test]
fn a_dataset_folder_lists_and_selects_recordings() {
    let dir = tempfile::tempdir().unwrap();
    write_tiny(&dir.path().join("data"));
    let folder = DatasetFolder::open(dir.path()).unwrap();
    assert_eq!(folder.recording_ids, vec![7]);
    assert!(folder.select(Some(&[3])).is_err());
    let files = RecordingFiles::from_file(&folder.data_dir.join("07_tracks.csv")).unwrap();
    assert_eq!(files, folder.recording(7).unwrap());
}
