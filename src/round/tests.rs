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

#[test]
fn num_frames_must_match_initial_and_final_frame() {
    let e = error_after(tracks_meta, |t| edit_field(t, 2, 5, "4"));
    assert_at(&e, Problem::Inconsistent, 2, Some((5, "numFrames")));
}

#[test]
fn sizes_must_match_tracks_meta() {
    let e = error_after(tracks, |t| edit_field(t, 3, 8, "2.1000"));
    assert_at(&e, Problem::Inconsistent, 3, Some((8, "width")));
}

#[test]
fn counts_in_recording_meta_must_match() {
    let e = error_after(recording_meta, |t| edit_field(t, 2, 10, "0"));
    assert_at(&e, Problem::Inconsistent, 2, Some((10, "numVRUs")));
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
