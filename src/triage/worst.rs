//! `worst.rrd`: the worst cases one after another on a `review` timeline, each with its
//! context before and after, its prediction and its truth drawn as replay draws them, a
//! marker entity per case, a state lane that names the case on screen and a linked list.

use std::fmt::Write as _;
use std::path::Path;

use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintPanel, SelectionPanel, StateTimelineView, TextDocumentView,
    Vertical, components::PanelState,
};

use super::names::{maneuver_name, predicted_name};
use super::{Input, TriageError, TriageOptions, io_error};
use crate::replay::{
    CaseRecord, Context, Drawing, HISTORY_MARGIN_FRAMES, Measure, ReplayModel, TrackLabels,
    log_road_users, predict_window,
};
use crate::viz::{self, VizError};

/// Gap between two cases on the review timeline, s.
const GAP_S: f64 = 2.0;
/// Entity of the list of cases.
pub const CASE_LIST: &str = "triage/cases";
/// Entity of the state lane naming the case on screen.
pub const CASE_LANE: &str = "triage/case";
/// Entity of the state lane that marks the context before t and after it.
pub const CASE_PHASE: &str = "triage/phase";
/// Entity of the details of the case on screen.
pub const CASE_DETAILS: &str = "triage/details";
/// Parent entity of the per-case markers.
pub const CASES: &str = "world/cases";

/// Where the case of rank `rank` (0-based) starts on the review timeline, s.
pub fn review_start_s(rank: usize, context_s: f64) -> f64 {
    rank as f64 * (2.0 * context_s + GAP_S)
}

use crate::viz::rerun_error;

fn send_blueprint(
    rec: &rerun::RecordingStream,
    live: bool,
    models: &[String],
) -> Result<(), VizError> {
    let lane = StateTimelineView::new("Case on screen").with_origin("/triage");
    let list = TextDocumentView::new("Cases").with_origin(format!("/{CASE_LIST}"));
    let details = TextDocumentView::new("This case").with_origin(format!("/{CASE_DETAILS}"));
    let maneuvers = BarChartView::new("Maneuver probabilities (k = acc * 8 + location)")
        .with_origin(format!("/{}", viz::MANEUVERS));
    let side = Vertical::new([lane.into(), details.into(), maneuvers.into(), list.into()])
        .with_row_shares([0.16, 0.24, 0.18, 0.42]);
    let root = viz::side_by_side(
        viz::model_views("Worst cases", models),
        side.into(),
        0.34,
        0.34,
    );
    viz::activate(
        rec,
        Blueprint::new(root)
            .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
            .with_time_panel(viz::time_panel("review", live)),
    )
}

fn case_title(rank: usize, c: &CaseRecord) -> String {
    format!(
        "#{} rec {:02} track {} frame {}",
        rank + 1,
        c.recording_id,
        c.track_id,
        c.frame
    )
}

/// Writes the worst cases `worst` (indices into `cases`, the first model's) into `path`,
/// each drawn with every one of `models`' predictions, side by side, listed under `title`.
pub(crate) fn write(
    inputs: &[Input],
    models: &[ReplayModel],
    cases: &[CaseRecord],
    worst: &[usize],
    options: &TriageOptions,
    title: &str,
    path: &Path,
) -> Result<(), TriageError> {
    let first = &inputs[0];
    if let Some(other) = inputs.iter().find(|i| i.site.name != first.site.name) {
        return Err(TriageError::Invalid(format!(
            "{} is at {}, {} at {}: triage recordings of one site together",
            first.bag.path().display(),
            first.site.name,
            other.bag.path().display(),
            other.site.name
        )));
    }
    // Made from the inputs, the model and the worst cases drawn, so that two triages opened
    // together do not merge.
    let mut hash = crate::model::Fnv::default();
    for input in inputs {
        hash.write(&input.bag.recording_meta().recording_id.to_le_bytes());
        hash.write(&input.bag.recording_meta().location_id.to_le_bytes());
    }
    let predictor = models[0].predictor;
    for model in models {
        hash.write(
            &model
                .predictor
                .fingerprint()
                .map_err(crate::replay::ReplayError::from)?
                .to_le_bytes(),
        );
    }
    for &i in worst {
        hash.write(
            format!(
                "{} {} {}",
                cases[i].recording_id, cases[i].track_id, cases[i].frame
            )
            .as_bytes(),
        );
    }
    let variants: Vec<String> = models
        .iter()
        .map(|m| m.predictor.config.variant.name().to_lowercase())
        .collect();
    let recording_id = format!("triage-{}-{:016x}", variants.join("+"), hash.0);
    let names: Vec<String> = models.iter().map(|m| m.name.to_string()).collect();
    let background = first
        .bag
        .display_background_png()
        .map_err(crate::replay::ReplayError::from)?
        .unwrap_or_default();
    let lanelet2 = first
        .bag
        .lanelet2()
        .map_err(crate::replay::ReplayError::from)?;
    crate::fsio::write_via_temporary(
        path,
        |tmp| {
            let rec = viz::create(
                tmp,
                viz::TRIAGE_APPLICATION,
                &recording_id,
                options.live.as_ref(),
            )?;
            send_blueprint(&rec, options.live.is_some(), &names)?;
            viz::log_site(&rec, &first.site, &background)?;
            if let Some(map) = &lanelet2 {
                viz::log_lanelet2(&rec, map)?;
            }
            if let Some(anchors) = models.iter().find_map(|m| m.predictor.anchors.as_ref()) {
                viz::log_anchor_legend(&rec, &first.site, anchors)?;
            }
            let mut list = format!(
                "# {title}\n\nClick a case to select its marker; its span on the `review` timeline is given in s.\n\n| case | track | frame | FDE (m) | baseline (m) | true -> predicted | review (s) |\n|---|---|---|---|---|---|---|\n"
            );
            let mut labels: Vec<Option<TrackLabels>> = (0..inputs.len()).map(|_| None).collect();
            for (rank, &i) in worst.iter().enumerate() {
                let case = &cases[i];
                let Some(k) = inputs
                    .iter()
                    .position(|x| x.bag.recording_meta().recording_id == case.recording_id)
                else {
                    continue;
                };
                let input = &inputs[k];
                let bag = &input.bag;
                let tracks_meta = bag
                    .tracks_meta()
                    .map_err(crate::replay::ReplayError::from)?;
                if labels[k].is_none() {
                    labels[k] = Some(
                        TrackLabels::of(bag, &tracks_meta, &input.site)
                            .map_err(crate::replay::ReplayError::from)?,
                    );
                }
                let Some(track_labels) = labels[k].as_ref() else {
                    continue;
                };
                let rate = bag.recording_meta().frame_rate_hz;
                let context = (options.context_s * rate).round() as u32;
                let (a, b) = (
                    case.frame.saturating_sub(context),
                    (case.frame + context).min(bag.recording_meta().last_frame()),
                );
                let method = &predictor.config.method;
                let recording = bag
                    .recording((
                        a.saturating_sub(HISTORY_MARGIN_FRAMES),
                        b + method.downsample as u32 * method.future_steps as u32,
                    ))
                    .map_err(crate::replay::ReplayError::from)?;
                let predictors: Vec<&crate::model::Predictor> =
                    models.iter().map(|m| m.predictor).collect();
                let mut p = predict_window(
                    &predictors,
                    track_labels,
                    &input.site,
                    &recording,
                    (case.frame, case.frame),
                    &|m| m.track_id == case.track_id,
                )?;
                let start = review_start_s(rank, options.context_s);
                let at = |frame: u32| start + f64::from(frame - a) / rate;
                let title = case_title(rank, case);
                let entity = format!("{CASES}/{}", rank + 1);
                rec.set_duration_secs("review", start);
                rec.log(CASE_LANE, &rerun::StateChange::single(title.clone()))
                    .map_err(rerun_error)?;
                let details = format!(
                    "## {title}\n\n- time in the recording: {:.2} s\n- class: {}, zone {} (location {}), route {} -> {}\n- maneuver: true {}, predicted {}\n- speed {:.1} m/s, {} neighbours\n- {}: {}\n- FDE {} m (baseline {} m), ADE {} m, minFDE {} m, NLL {}\n",
                    case.time_s,
                    case.class.as_str(),
                    case.zone,
                    case.zone_location_class,
                    case.entry_arm,
                    case.exit_arm,
                    maneuver_name(case.true_location, case.true_acceleration),
                    predicted_name(case),
                    case.speed_mps,
                    case.neighbours,
                    options.metric.name(),
                    fmt(options.metric.of(case)),
                    fmt(case.errors.fde_m),
                    fmt(case.baseline_errors.fde_m),
                    fmt(case.errors.ade_m),
                    fmt(case.errors.min_fde_m),
                    fmt(case.nll),
                );
                rec.log(CASE_DETAILS, &rerun::TextDocument::from_markdown(details))
                    .map_err(rerun_error)?;
                // The case's prediction and truth stay drawn over its whole span: the road
                // users move through them, and the ring marks where the ego is at t.
                let ctx = Context {
                    recording: &recording,
                    labels: track_labels,
                    site: &input.site,
                };
                for (m, model) in models.iter().enumerate() {
                    // Drawn once at t, it stays over the case's span: its own entity, not
                    // cleared with the ego's when the ego leaves.
                    let mut drawing =
                        Drawing::new(model.name, crate::replay::mean_pen(m, models.len()));
                    let mut measure = Measure::new(model.predictor, options.baseline);
                    p.advance(0..p.kept.len())?;
                    for k in 0..p.kept.len() {
                        let (s, (prediction, bi)) = (p.kept[k], p.of(m, k));
                        let measured = measure.add(&ctx, &p.set, s, prediction, bi);
                        drawing.add(model.predictor, &p.set, s, prediction, bi, &measured, 3);
                    }
                    drawing.log(&rec, crate::replay::model_color(m))?;
                }
                for &s in &p.kept {
                    let pose = p.set.meta[s].pose;
                    let ring: Vec<[f64; 2]> = (0..=32)
                        .map(|q| {
                            let t = f64::from(q) / 32.0 * std::f64::consts::TAU;
                            [pose[0] + 4.0 * t.cos(), pose[1] + 4.0 * t.sin()]
                        })
                        .collect();
                    viz::log_paths(
                        &rec,
                        &entity,
                        &[ring],
                        &[viz::color([230, 30, 30], 255)],
                        0.25,
                        Some(vec![format!("#{}", rank + 1)]),
                    )?;
                }
                rec.log(CASE_PHASE, &rerun::StateChange::single("before t"))
                    .map_err(rerun_error)?;
                let by_frame = recording.rows_by_frame();
                let mut on_screen: Vec<u32> = Vec::new();
                let rows_at =
                    |frame: u32| by_frame.get(frame as usize).map_or(&[][..], Vec::as_slice);
                for frame in a..=b {
                    rec.set_duration_secs("review", at(frame));
                    if frame == case.frame {
                        rec.log(CASE_PHASE, &rerun::StateChange::single("t: predicted"))
                            .map_err(rerun_error)?;
                    }
                    let previous = if frame > a { rows_at(frame - 1) } else { &[] };
                    let gone = log_road_users(&rec, &recording, rows_at(frame), previous)?;
                    on_screen.retain(|id| !gone.contains(id));
                    for &r in rows_at(frame) {
                        let id = recording.tracks.track_id[r];
                        if !on_screen.contains(&id) {
                            on_screen.push(id);
                        }
                    }
                }
                // Clear the case before the next one starts: its marker, its predictions and
                // each road user it drew.
                rec.set_duration_secs("review", at(b) + GAP_S / 2.0);
                viz::clear(&rec, &entity)?;
                viz::clear(&rec, viz::PREDICTIONS)?;
                for id in on_screen {
                    viz::clear(&rec, &viz::agent_entity(id))?;
                }
                for lane in [CASE_LANE, CASE_PHASE] {
                    rec.log(lane, &rerun::StateChange::single(""))
                        .map_err(rerun_error)?;
                }
                let _ = writeln!(
                    list,
                    "| [{}](recording://{entity}) | {} | {} | {} | {} | {} -> {} | {:.0}-{:.0} |",
                    title,
                    case.track_id,
                    case.frame,
                    fmt(case.errors.fde_m),
                    fmt(case.baseline_errors.fde_m),
                    maneuver_name(case.true_location, case.true_acceleration),
                    predicted_name(case),
                    start,
                    at(b)
                );
            }
            viz::log_report(&rec, CASE_LIST, &list)?;
            viz::finish(rec, tmp)?;
            Ok::<_, TriageError>(())
        },
        io_error(path),
    )
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".to_string()
    }
}
