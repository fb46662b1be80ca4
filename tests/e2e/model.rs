//! `roundview anchors`, `train`, `eval` on a short simulated dataset.

use crate::util::{run_err, run_ok, short_dataset, train_quick};

#[test]
fn anchors_train_and_eval_run_end_to_end() {
    let data = short_dataset().to_str().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let anchors = dir.path().join("anchors.json");
    let png = dir.path().join("anchors.png");
    let stdout = run_ok(&[
        "anchors",
        "--data",
        &data,
        "--out",
        anchors.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(stdout.starts_with("24 anchors from"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&anchors).unwrap()).unwrap();
    assert_eq!(json["trajectories"].as_array().unwrap().len(), 24);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    let model = dir.path().join("3d-a");
    let train = |nll: &str, extra: &[&str]| train_quick(&data, &model, nll, "384", extra);
    let stdout = train("1", &[]);
    assert!(stdout.contains("trained 3D-A"), "{stdout}");
    for file in [
        "model.safetensors",
        "config.json",
        "anchors.json",
        "metrics.json",
        "command.txt",
        "checkpoint.json",
        "checkpoint_optimizer.safetensors",
    ] {
        assert!(model.join(file).is_file(), "{file} missing");
    }
    let command = std::fs::read_to_string(model.join("command.txt")).unwrap();
    assert!(
        command.contains("train") && command.contains("3d-a"),
        "{command}"
    );
    // One more NLL epoch from the checkpoint: the epochs go on, both commands are kept.
    train("2", &["--resume", "--keep-by", "validation-rmse"]);
    let commands = std::fs::read_to_string(model.join("command.txt")).unwrap();
    let lines: Vec<&str> = commands.lines().collect();
    assert_eq!(lines.len(), 2, "{commands}");
    assert!(
        lines[0] == command.trim_end() && lines[1].contains("--resume"),
        "{commands}"
    );
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("metrics.json")).unwrap())
            .unwrap();
    assert_eq!(metrics["epochs"].as_array().unwrap().len(), 3, "{metrics}");
    assert!(
        metrics["epochs"][2]["validation_rmse_m"].as_f64().unwrap() > 0.0,
        "{metrics}"
    );
    // A warm start from the trained model: its commands come first; another variant's
    // weights are refused, naming the directory.
    let warm = dir.path().join("3d-a-warm");
    let stdout = train_quick(
        &data,
        &warm,
        "1",
        "384",
        &["--init-from", model.to_str().unwrap()],
    );
    assert!(stdout.contains("trained 3D-A"), "{stdout}");
    let warm_commands = std::fs::read_to_string(warm.join("command.txt")).unwrap();
    assert_eq!(warm_commands.lines().count(), 3, "{warm_commands}");
    assert!(warm_commands.starts_with(&commands), "{warm_commands}");
    let refused = run_err(&[
        "train",
        "--data",
        &data,
        "--variant",
        "3d",
        "--out",
        dir.path().join("3d").to_str().unwrap(),
        "--init-from",
        model.to_str().unwrap(),
    ]);
    assert!(
        refused.contains("3d-a") && refused.contains("cannot start the training of a 3D model"),
        "{refused}"
    );
    let model_dir = model.to_str().unwrap();
    let figures = dir.path().join("eval.json");
    let eval = |extra: &[&str]| {
        let json_arg = format!("--json={}", figures.display());
        let mut args = vec![
            "eval",
            &data,
            "--models",
            model.to_str().unwrap(),
            &json_arg,
        ];
        args.extend_from_slice(extra);
        run_ok(&args)
    };
    let stdout = eval(&[]);
    for row in [
        "3D-A-P",
        "3D-A-W",
        "CV",
        "CTRV",
        "paper convention",
        "exactly 1, 2, 3, 4 s",
        "minFDE",
    ] {
        assert!(stdout.contains(row), "missing {row}:\n{stdout}");
    }
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&figures).unwrap()).unwrap();
    // 3D-A-P, 3D-A-W, 3D-A-T (the true maneuver's mode), CV, CTRV.
    assert_eq!(rows.as_array().unwrap().len(), 5);
    assert_eq!(rows[2]["name"], "3D-A-T");
    assert!(rows[1]["rmse_m"][3].as_f64().unwrap() > 0.0);
    // The calibration of the uncertainty: the shares inside the 1- and 2-sigma ellipses at
    // the four horizons and a reliability curve of ten levels, for the rows with a mixture;
    // brier-minFDE beside minFDE.
    let coverage = &rows[1]["coverage"];
    assert_eq!(
        coverage["horizons"].as_array().unwrap().len(),
        4,
        "{coverage}"
    );
    assert_eq!(coverage["levels"].as_array().unwrap().len(), 10);
    for h in coverage["horizons"].as_array().unwrap() {
        let share = |key: &str| h[key].as_f64().unwrap();
        // A model this briefly trained may be far from calibrated: only the order holds.
        let (one, two) = (share("inside_1_sigma"), share("inside_2_sigma"));
        assert!((0.0..=two).contains(&one) && two <= 1.0, "{h}");
        assert!(h["samples"].as_u64().unwrap() > 0);
        let reliability: Vec<f64> = h["reliability"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(reliability.len(), 10);
        assert!(reliability.windows(2).all(|w| w[0] <= w[1]), "{h}");
    }
    assert!((coverage["expected_inside_2_sigma"].as_f64().unwrap() - 0.8647).abs() < 1e-3);
    assert!(
        ["calibrated", "overconfident", "underconfident"]
            .contains(&coverage["verdict"].as_str().unwrap())
    );
    let (brier, min_fde) = (
        rows[1]["brier_min_fde_m"].as_f64().unwrap(),
        rows[1]["min_fde_m"].as_f64().unwrap(),
    );
    // The mode of the lowest FDE ends no nearer than the nearest of the modes and the mean.
    assert!(brier >= min_fde - 1e-9, "{brier} {min_fde}");
    for physics in [3, 4] {
        assert!(rows[physics]["coverage"].is_null() && rows[physics]["brier_min_fde_m"].is_null());
    }
    assert!(
        stdout.contains("inside the most probable mode's 1- and 2-sigma ellipses"),
        "{stdout}"
    );

    // --heads: the mixture mean with each head replaced by the truth, after 3D-A-T.
    let stdout = eval(&["--heads"]);
    let with_heads: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&figures).unwrap()).unwrap();
    assert_eq!(with_heads.as_array().unwrap().len(), 7, "{stdout}");
    assert_eq!(with_heads[3]["name"], "3D-A-Wa");
    assert_eq!(with_heads[4]["name"], "3D-A-Wl");
    // The other rows are unchanged by the flag.
    assert_eq!(with_heads[1], rows[1]);
    let (mixture, given) = (
        rows[1]["rmse_m"][3].as_f64().unwrap(),
        with_heads[3]["rmse_m"][3].as_f64().unwrap(),
    );
    assert!(
        given > 0.0 && given.is_finite() && given != mixture,
        "{given} {mixture}"
    );

    // --compare: the two rows' RMSE per horizon (the table's), their difference and its
    // bootstrap interval, and the share of resamples in which the first is lower.
    let stdout = eval(&["--compare", "3D-A-W,CV", "--resamples", "200"]);
    let start = stdout
        .find("3D-A-W - CV, plain RMSE (m), paired bootstrap over")
        .unwrap_or_else(|| panic!("no comparison:\n{stdout}"));
    let lines: Vec<&str> = stdout[start..].lines().skip(2).take(4).collect();
    assert!(lines[3].trim_start().starts_with("4 s"), "{stdout}");
    let cells: Vec<&str> = lines[3].split_whitespace().collect();
    let (model, cv): (f64, f64) = (cells[2].parse().unwrap(), cells[3].parse().unwrap());
    assert!(
        (model - rows[1]["rmse_m"][3].as_f64().unwrap()).abs() < 5e-4,
        "{stdout}"
    );
    let number = |cell: &str| -> f64 { cell.trim_matches(['[', ']', ',']).parse().unwrap() };
    let (difference, low, high) = (number(cells[4]), number(cells[5]), number(cells[6]));
    assert!((difference - (model - cv)).abs() < 2e-3, "{stdout}");
    assert!(low <= difference && difference <= high, "{stdout}");
    // An interval on one side of 0: the same predictor is lower in every resample.
    let share = match (low > 0.0, high < 0.0) {
        (true, _) => "0%",
        (_, true) => "100%",
        _ => cells[7],
    };
    assert_eq!(cells[7], share, "{stdout}");
    let compare_err = |extra: &[&str]| {
        let mut args = vec!["eval", "--data", &data, "--models", model_dir, "--compare"];
        args.extend_from_slice(extra);
        run_err(&args)
    };
    let stderr = compare_err(&["3D-A-W,CV", "--resamples", "0"]);
    assert!(stderr.contains("--resamples 0"), "{stderr}");
    let stderr = compare_err(&["3D-A-W,3D"]);
    assert!(
        stderr.contains("no row 3D") && stderr.contains("3D-A-P"),
        "{stderr}"
    );
    let stderr = compare_err(&["3D-A-W"]);
    assert!(stderr.contains("two row names"), "{stderr}");
}

#[test]
fn eval_with_a_missing_model_is_a_clear_error() {
    let data = short_dataset().to_str().unwrap().to_string();
    let stderr = run_err(&["eval", "--data", &data, "--models", "/no/such/model"]);
    assert!(
        stderr.contains("/no/such/model") && stderr.contains("config.json"),
        "{stderr}"
    );
}

#[test]
fn training_without_usable_samples_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("tiny");
    // No vehicle flow: only pedestrians and bicycles, which the method leaves out.
    run_ok(&[
        "synth",
        "--minutes",
        "0.5",
        "--flow-scale",
        "0",
        "--out",
        data.to_str().unwrap(),
    ]);
    let stderr = run_err(&[
        "train",
        "--data",
        data.to_str().unwrap(),
        "--variant",
        "3d",
        "--out",
        dir.path().join("m").to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("no usable samples") || stderr.contains("no training sample"),
        "{stderr}"
    );
}

#[test]
fn calibrate_fits_a_scale_per_step_that_eval_applies_and_can_leave_out() {
    let dir = tempfile::tempdir().unwrap();
    let data = short_dataset().to_str().unwrap().to_string();
    let model = dir.path().join("model");
    train_quick(&data, &model, "1", "256", &[]);
    let eval = |extra: &[&str]| {
        let json = dir.path().join("eval.json");
        let json_arg = format!("--json={}", json.display());
        let mut args = vec![
            "eval",
            &data,
            "--models",
            model.to_str().unwrap(),
            "--split",
            "test",
            &json_arg,
        ];
        args.extend_from_slice(extra);
        run_ok(&args);
        let rows: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        rows[1]["nll"].as_f64().unwrap()
    };
    let before = eval(&[]);
    let stdout = run_ok(&["calibrate", &data, "--model", model.to_str().unwrap()]);
    assert!(stdout.contains("deviation scale per step"), "{stdout}");
    assert!(
        stdout.contains("validation  before") && stdout.contains("test        after"),
        "{stdout}"
    );
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("calibration.json")).unwrap())
            .unwrap();
    let scales = written["per_step"].as_array().unwrap();
    assert_eq!(scales.len(), 25);
    assert!(scales.iter().all(|s| s.as_f64().unwrap() > 0.0));
    // The fit never makes the validation NLL worse, and eval applies it.
    assert!(written["nll_after"].as_f64().unwrap() <= written["nll_before"].as_f64().unwrap());
    let after = eval(&[]);
    assert_ne!(before, after);
    assert_eq!(eval(&["--no-calibration"]), before);
    assert_eq!(written["objective"], "likelihood");
    // Fitted for the coverage instead, the most probable mode's 2-sigma ellipse holds a
    // Gaussian's 86.5 % of the validation truths (at 4 s, the row calibrate prints).
    let stdout = run_ok(&[
        "calibrate",
        &data,
        "--model",
        model.to_str().unwrap(),
        "--fit",
        "coverage",
    ]);
    assert!(stdout.contains("for the 2-sigma coverage"), "{stdout}");
    let validation_after = stdout
        .lines()
        .find(|l| l.starts_with("validation  after"))
        .unwrap();
    let inside_2_sigma: f64 = validation_after
        .split_whitespace()
        .nth(4)
        .unwrap()
        .trim_end_matches('%')
        .parse()
        .unwrap();
    assert!((86.4..=87.5).contains(&inside_2_sigma), "{stdout}");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(written["objective"], "coverage");
    assert_ne!(eval(&[]), before);
    // command.txt says how the calibration was made: the latest one, after the training.
    let commands = std::fs::read_to_string(model.join("command.txt")).unwrap();
    let lines: Vec<&str> = commands.lines().collect();
    assert_eq!(
        lines.iter().filter(|l| l.contains(" calibrate ")).count(),
        1,
        "{commands}"
    );
    assert!(
        lines.last().unwrap().ends_with("--fit coverage"),
        "{commands}"
    );
    assert!(lines[0].contains(" train "), "{commands}");
    // A damaged calibration is refused, naming the file.
    std::fs::write(model.join("calibration.json"), "{\"per_step\": [1.0]}").unwrap();
    let stderr = run_err(&["eval", &data, "--models", model.to_str().unwrap()]);
    assert!(stderr.contains("calibration.json"), "{stderr}");
    // New weights in the directory leave no calibration of the old ones behind.
    train_quick(&data, &model, "1", "256", &[]);
    assert!(!model.join("calibration.json").exists());
    let commands = std::fs::read_to_string(model.join("command.txt")).unwrap();
    assert!(!commands.contains(" calibrate "), "{commands}");
}

#[test]
fn eval_reports_an_out_of_distribution_set_beside_the_split() {
    // The shipped 3D-A on the short dataset's test split and, as the out-of-distribution set,
    // a minute of one of tools/ood's configurations (flows that no training recording has).
    let dir = tempfile::tempdir().unwrap();
    let data = short_dataset().to_str().unwrap().to_string();
    let ood = dir.path().join("ood");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/ood/flows.toml");
    run_ok(&[
        "synth",
        "--config",
        config,
        "--minutes",
        "1",
        "--seed",
        "3042",
        "--recording-id",
        "42",
        "--out",
        ood.to_str().unwrap(),
    ]);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/models/3d-a");
    let json = dir.path().join("generalisation.json");
    let stdout = run_ok(&[
        "eval",
        &data,
        "--models",
        model,
        "--max-samples",
        "2000",
        "--ood-data",
        ood.to_str().unwrap(),
        &format!("--json={}", json.display()),
    ]);
    assert!(stdout.contains("in distribution: "), "{stdout}");
    assert!(stdout.contains("out of distribution: "), "{stdout}");
    let gap = stdout
        .split("in / out of distribution")
        .nth(1)
        .unwrap_or_else(|| panic!("no generalisation table:\n{stdout}"));
    let line = gap
        .lines()
        .find(|l| l.starts_with("3D-A-W "))
        .unwrap_or_else(|| panic!("no generalisation row:\n{stdout}"));
    let figures: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rmse_4s = |set: &str| -> f64 {
        figures[set]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == "3D-A-W")
            .unwrap()["rmse_m"][3]
            .as_f64()
            .unwrap()
    };
    let (inside, outside) = (rmse_4s("in_distribution"), rmse_4s("out_of_distribution"));
    assert!(
        inside > 0.0 && outside > 0.0 && inside != outside,
        "{figures}"
    );
    // The row gives both RMSEs and their ratio as the JSON has them.
    assert!(
        line.contains(&format!("{inside:.2} / {outside:.2}"))
            && line.contains(&format!("{:.2}x", outside / inside)),
        "{line}\n{stdout}"
    );
    // The location head's accuracy by time before the decision, for the mixture rows.
    assert!(
        stdout.contains("Location head right in the ring sectors at exits"),
        "{stdout}"
    );
    let bins = figures["out_of_distribution"][1]["legibility"]
        .as_array()
        .unwrap_or_else(|| panic!("{figures}"));
    assert_eq!(bins.len(), 6, "{figures}");
    assert!(bins.iter().any(|b| b["samples"].as_u64().unwrap() > 0));
    // A folder without recordings is a clear error naming it.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let stderr = run_err(&[
        "eval",
        &data,
        "--models",
        model,
        "--ood-data",
        empty.to_str().unwrap(),
    ]);
    assert!(stderr.contains("empty"), "{stderr}");
}
