//! Model tests on a short simulated recording: parameter count, a tiny training run whose
//! loss falls, save/load giving identical predictions, the mixture of one mode.

use super::*;
use crate::config::MethodConfig;
use crate::dataset::{Split, compute_anchors, make_batch, samples};
use crate::site::Site;

fn small_set() -> crate::dataset::SampleSet {
    let recording = crate::synth::test_recording(120.0, 60.0, 3);
    samples(&recording, &Site::neuweiler(), &MethodConfig::default())
}

fn predictor(variant: Variant, set: &crate::dataset::SampleSet) -> Predictor {
    let config = PredictorConfig::new(variant);
    let anchors = variant
        .uses_anchors()
        .then(|| compute_anchors(set, &set.indices(Split::Train), 8, 3, 20, 0.8).unwrap());
    Predictor::new(config, anchors).unwrap()
}

#[test]
fn the_3d_a_network_has_about_53k_parameters() {
    let set = small_set();
    let n = predictor(Variant::ThreeDA, &set).num_parameters();
    assert!((50_000..56_000).contains(&n), "{n} parameters");
}

#[test]
fn a_tiny_training_run_lowers_the_loss_and_save_load_predicts_the_same() {
    let set = small_set();
    let train: Vec<usize> = set.indices(Split::Train).into_iter().take(512).collect();
    for variant in [Variant::ThreeDA, Variant::TwoD] {
        let p = predictor(variant, &set);
        let mut optimizer = Adam::new(p.named_variables(), 3e-3).unwrap();
        let probe = make_batch(&set, &train[..128], p.device()).unwrap();
        let before = evaluate_loss(&p, &set, &train, Phase::Mse).unwrap().0;
        for _ in 0..10 {
            for chunk in train.chunks(64) {
                let batch = make_batch(&set, chunk, p.device()).unwrap();
                train_step(&p, &mut optimizer, &batch, Phase::Mse).unwrap();
            }
        }
        let after = evaluate_loss(&p, &set, &train, Phase::Mse).unwrap().0;
        assert!(
            after < 0.85 * before,
            "{variant:?}: loss {before} -> {after}"
        );
        let (nll, parts) = p.loss(&probe, Phase::Nll, false).unwrap();
        assert!(nll.to_scalar::<f32>().unwrap().is_finite());
        assert_eq!(parts.maneuver > 0.0, variant.uses_maneuvers());

        let dir = tempfile::tempdir().unwrap();
        p.save(dir.path()).unwrap();
        let loaded = Predictor::load(dir.path()).unwrap();
        assert_eq!(p.predict(&probe).unwrap(), loaded.predict(&probe).unwrap());
    }
}

#[test]
fn a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one() {
    let set = small_set();
    let run = |dir: &std::path::Path, nll_epochs: usize, resume: bool| {
        let mut p = predictor(Variant::ThreeDA, &set);
        p.config.training.mse_epochs = 1;
        p.config.training.nll_epochs = nll_epochs;
        p.config.training.max_samples_per_epoch = 256;
        let state = train(&mut p, &set, dir, resume, &mut Silent).unwrap();
        (p, state)
    };
    let straight = tempfile::tempdir().unwrap();
    let (a, a_state) = run(straight.path(), 2, false);
    let stopped = tempfile::tempdir().unwrap();
    run(stopped.path(), 0, false);
    let (b, b_state) = run(stopped.path(), 2, true);
    assert_eq!(a_state.epochs.len(), 3);
    assert_eq!(b_state.optimizer_steps, a_state.optimizer_steps);
    assert_eq!(b_state.best.map(|b| b.0), a_state.best.map(|b| b.0));
    let names: Vec<String> = a.named_variables().into_iter().map(|(n, _)| n).collect();
    for ((name, x), (_, y)) in a.named_variables().iter().zip(b.named_variables().iter()) {
        let (x, y) = (
            x.as_tensor().flatten_all().unwrap(),
            y.as_tensor().flatten_all().unwrap(),
        );
        assert_eq!(
            x.to_vec1::<f32>().unwrap(),
            y.to_vec1::<f32>().unwrap(),
            "{name} of {names:?}"
        );
    }
}

#[test]
fn keeping_by_validation_rmse_keeps_the_epoch_of_the_lowest_rmse() {
    let set = small_set();
    let mut p = predictor(Variant::ThreeD, &set);
    p.config.training.mse_epochs = 1;
    p.config.training.nll_epochs = 3;
    p.config.training.max_samples_per_epoch = 256;
    p.config.training.keep_by = KeepBy::ValidationRmse;
    let dir = tempfile::tempdir().unwrap();
    let state = train(&mut p, &set, dir.path(), false, &mut Silent).unwrap();
    let nll: Vec<(usize, f64)> = state
        .epochs
        .iter()
        .filter(|r| r.phase == Phase::Nll)
        .map(|r| (r.epoch, r.validation_rmse_m.unwrap()))
        .collect();
    assert_eq!(nll.len(), 3);
    let lowest = nll.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(state.best, Some(*lowest));
    // The weights left in the predictor are the kept epoch's: they give its RMSE again.
    let validation = crate::dataset::evenly(set.indices(Split::Validation), 10_000);
    assert_eq!(final_step_rmse(&p, &set, &validation).unwrap(), lowest.1);
}

#[test]
fn a_decay_factor_out_of_range_is_an_error_before_anything_is_written() {
    let set = small_set();
    let mut p = predictor(Variant::ThreeD, &set);
    p.config.training.decay_factor = 0.0;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("model");
    let err = train(&mut p, &set, &out, false, &mut Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("decay_factor must lie in (0, 1]"), "{err}");
    assert!(!out.exists());
}

#[test]
fn the_24_modes_have_probabilities_that_sum_to_one() {
    let set = small_set();
    let p = predictor(Variant::ThreeDA, &set);
    let batch = make_batch(&set, &[0, 1, 2, 3], p.device()).unwrap();
    let prediction = p.predict(&batch).unwrap();
    assert_eq!(
        (prediction.batch, prediction.modes, prediction.steps),
        (4, 24, 25)
    );
    for b in 0..4 {
        let sum: f32 = prediction.probabilities(b).iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "{sum}");
        assert!(prediction.map_mode(b, 8) < 24);
    }
}

#[test]
fn a_mixture_of_one_mode_equals_that_mode() {
    let steps = 2;
    let mut prediction = Prediction {
        batch: 1,
        modes: 3,
        steps,
        dims: 3,
        mean: (0..3 * steps * 3).map(|v| v as f32).collect(),
        sigma: vec![1.0; 3 * steps * 3],
        rho: vec![0.0; 3 * steps],
        probability: vec![0.0, 1.0, 0.0],
        location: vec![],
        acceleration: vec![],
    };
    let mixture = prediction.mixture_mean(0);
    for (s, point) in mixture.iter().enumerate() {
        assert_eq!(*point, prediction.point(0, 1, s));
    }
    prediction.probability = vec![0.5, 0.5, 0.0];
    assert_eq!(
        prediction.mixture_mean(0)[0][0],
        0.5 * (prediction.point(0, 0, 0)[0] + prediction.point(0, 1, 0)[0])
    );
}

#[test]
fn a_model_directory_with_a_missing_or_mismatched_file_is_a_clear_error() {
    let set = small_set();
    let p = predictor(Variant::ThreeDA, &set);
    let dir = tempfile::tempdir().unwrap();
    p.save(dir.path()).unwrap();
    std::fs::remove_file(dir.path().join(ANCHORS_FILE)).unwrap();
    let err = Predictor::load(dir.path()).err().unwrap().to_string();
    assert!(err.contains("anchors.json"), "{err}");
    p.save(dir.path()).unwrap();
    let mut config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(CONFIG_FILE)).unwrap())
            .unwrap();
    config["model"]["decoder_hidden"] = serde_json::json!(32);
    std::fs::write(dir.path().join(CONFIG_FILE), config.to_string()).unwrap();
    let err = Predictor::load(dir.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("do not match"),
        "{err}"
    );
    p.save(dir.path()).unwrap();
    let mut anchors: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(ANCHORS_FILE)).unwrap())
            .unwrap();
    anchors["trajectories"].as_array_mut().unwrap().pop();
    std::fs::write(dir.path().join(ANCHORS_FILE), anchors.to_string()).unwrap();
    let err = Predictor::load(dir.path()).err().unwrap().to_string();
    assert!(err.contains("anchors have the wrong shape"), "{err}");
}

/// A random LSTM and input; `constant` gives one projected input for every step.
fn random_lstm(
    rows: usize,
    steps: usize,
    hidden: usize,
    constant: bool,
) -> (lstm::Lstm, candle_core::Tensor, candle_nn::VarMap) {
    let device = candle_core::Device::Cpu;
    let vars = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &device);
    let layer = lstm::Lstm::new(5, hidden, vb).unwrap();
    let x = candle_core::Tensor::randn(
        0f32,
        1.5,
        (rows, if constant { 1 } else { steps }, 5),
        &device,
    )
    .unwrap();
    let (b, t, i) = x.dims3().unwrap();
    let projected = layer
        .project(&x.reshape((b * t, i)).unwrap(), true)
        .unwrap()
        .reshape((b, t, 4 * hidden))
        .unwrap();
    (layer, projected, vars)
}

#[test]
fn the_fused_recurrence_matches_candles_step_by_step_lstm_with_its_gradients() {
    for (rows, steps, hidden, constant) in
        [(7, 13, 32, false), (300, 25, 64, true), (1, 2, 8, false)]
    {
        let (layer, projected, vars) = random_lstm(rows, steps, hidden, constant);
        let weight = layer_weight(&vars, "weight_hh");
        let input_weight = layer_weight(&vars, "weight_ih");
        let fused = if constant {
            layer
                .unroll_constant(&projected.squeeze(1).unwrap(), steps)
                .unwrap()
        } else {
            projected
                .apply_op2(
                    &weight.t().unwrap().contiguous().unwrap(),
                    recurrence::Recurrence::keeping_trace(steps),
                )
                .unwrap()
        };
        let expanded = if constant {
            projected.repeat((1, steps, 1)).unwrap()
        } else {
            projected.clone()
        };
        let reference = layer.unroll_reference(&expanded).unwrap();
        let max_diff = max_abs_diff(&fused, &reference);
        assert!(max_diff < 1e-5, "forward differs by {max_diff}");
        // A loss that weighs every hidden state differently.
        let weights = candle_core::Tensor::randn(0f32, 1.0, fused.shape(), fused.device()).unwrap();
        let grads_of = |out: &candle_core::Tensor| {
            let loss = (out * &weights).unwrap().sum_all().unwrap();
            let grads = loss.backward().unwrap();
            (
                grads.get(&weight).unwrap().flatten_all().unwrap(),
                // The input projection's gradient reaches its weight.
                grads.get(&input_weight).unwrap().flatten_all().unwrap(),
            )
        };
        let (gw_fused, gx_fused) = grads_of(&fused);
        let (gw_ref, gx_ref) = grads_of(&reference);
        // A second backward pass finds the kept trace taken and runs the forward pass again.
        let (gw_again, gx_again) = grads_of(&fused);
        assert!(max_abs_diff(&gw_again, &gw_fused) < 1e-6);
        assert!(max_abs_diff(&gx_again, &gx_fused) < 1e-6);
        for (a, b, what) in [
            (&gw_fused, &gw_ref, "weight"),
            (&gx_fused, &gx_ref, "input"),
        ] {
            assert_gradient_close(a, b, what);
        }
    }
}

fn layer_weight(vars: &candle_nn::VarMap, name: &str) -> candle_core::Tensor {
    vars.data()
        .lock()
        .unwrap()
        .get(name)
        .unwrap()
        .as_tensor()
        .clone()
}

#[test]
fn the_fused_recurrence_with_its_output_layer_matches_the_two_apart() {
    for (rows, steps, hidden) in [(300, 25, 64), (3, 4, 8)] {
        let (layer, projected, _) = random_lstm(rows, steps, hidden, true);
        let device = projected.device().clone();
        let vars = candle_nn::VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &device);
        let output = candle_nn::linear(hidden, 7, vb).unwrap();
        let projected = projected.squeeze(1).unwrap();
        let apart = lstm::dense(
            &output,
            &layer.unroll_constant(&projected, steps).unwrap(),
            false,
        )
        .unwrap();
        let fused = layer
            .unroll_constant_output(&projected, steps, &output)
            .unwrap();
        assert_eq!(fused.dims(), &[rows, steps, 7]);
        let max_diff = max_abs_diff(&fused, &apart);
        assert!(max_diff < 1e-5, "fused output differs by {max_diff}");
    }
}

/// The largest absolute difference between two tensors of one shape.
pub(crate) fn max_abs_diff(a: &candle_core::Tensor, b: &candle_core::Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Asserts that gradient `got` is within 1e-4 of `reference`, relative to the reference's
/// largest magnitude where that exceeds 1.
fn assert_gradient_close(got: &candle_core::Tensor, reference: &candle_core::Tensor, what: &str) {
    let scale = reference
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let diff = max_abs_diff(got, reference);
    assert!(
        diff <= 1e-4 * scale.max(1.0),
        "gradient of {what} differs by {diff} (scale {scale})"
    );
}

#[test]
fn the_fused_projection_recurrence_and_last_state_match_the_steps_apart() {
    let device = candle_core::Device::Cpu;
    for (rows, steps, width, hidden) in [(200, 13, 16, 32), (3, 1, 5, 8), (70, 4, 3, 16)] {
        let vars = candle_nn::VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &device);
        let layer = lstm::Lstm::new(width, hidden, vb).unwrap();
        let x = candle_core::Var::from_tensor(
            &candle_core::Tensor::randn(0f32, 1.5, (rows, steps, width), &device).unwrap(),
        )
        .unwrap();
        let apart = layer.last_hidden_apart(&x).unwrap();
        for train in [true, false] {
            let fused = layer.last_hidden(&x, train).unwrap();
            assert_eq!(fused.dims(), &[rows, hidden]);
            let max_diff = max_abs_diff(&fused, &apart);
            assert!(max_diff < 1e-5, "fused last state differs by {max_diff}");
        }
        // The fused backward pass: the same gradients of the input and of every weight.
        let probe = candle_core::Tensor::randn(0f32, 1.0, (rows, hidden), &device).unwrap();
        let loss = |h: candle_core::Tensor| (h * &probe).unwrap().sum_all().unwrap();
        let grads_apart = loss(apart).backward().unwrap();
        let grads_fused = loss(layer.last_hidden(&x, true).unwrap())
            .backward()
            .unwrap();
        let mut tensors: Vec<(String, candle_core::Tensor)> =
            vec![("input".into(), x.as_tensor().clone())];
        for (name, var) in vars.data().lock().unwrap().iter() {
            tensors.push((name.clone(), var.as_tensor().clone()));
        }
        for (name, t) in tensors {
            assert_gradient_close(
                grads_fused.get(&t).unwrap(),
                grads_apart.get(&t).unwrap(),
                &name,
            );
        }
    }
}

#[test]
fn the_fused_embedding_projection_and_recurrence_match_the_layers_apart() {
    let device = candle_core::Device::Cpu;
    for (rows, steps, raw, width, hidden) in [(200, 13, 3, 16, 32), (3, 1, 2, 16, 8)] {
        let vars = candle_nn::VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &device);
        let embed = candle_nn::linear(raw, width, vb.pp("embed")).unwrap();
        let layer = lstm::Lstm::new(width, hidden, vb.pp("lstm")).unwrap();
        let x = candle_core::Var::from_tensor(
            &candle_core::Tensor::randn(0f32, 1.5, (rows, steps, raw), &device).unwrap(),
        )
        .unwrap();
        let embedded = lstm::linear_leaky(&embed, &x, 0.1, true).unwrap();
        let apart = layer.last_hidden_apart(&embedded).unwrap();
        for train in [true, false] {
            let fused = layer.last_hidden_embedded(&x, &embed, 0.1, train).unwrap();
            assert_eq!(fused.dims(), &[rows, hidden]);
            let max_diff = max_abs_diff(&fused, &apart);
            assert!(max_diff < 1e-5, "fused embedding differs by {max_diff}");
        }
        // The fused backward pass: the same gradients of the input and of every weight,
        // the embedding's included.
        let probe = candle_core::Tensor::randn(0f32, 1.0, (rows, hidden), &device).unwrap();
        let loss = |h: candle_core::Tensor| (h * &probe).unwrap().sum_all().unwrap();
        let grads_apart = loss(apart).backward().unwrap();
        let fused_loss = loss(layer.last_hidden_embedded(&x, &embed, 0.1, true).unwrap());
        let grads_fused = fused_loss.backward().unwrap();
        // A second backward pass finds the kept trace taken and runs the forward pass again:
        // the same gradients.
        let grads_again = fused_loss.backward().unwrap();
        // With the input as data (not tracked), no input gradient and the same weights'.
        let data = x.as_tensor().detach();
        let grads_data = loss(
            layer
                .last_hidden_embedded(&data, &embed, 0.1, true)
                .unwrap(),
        )
        .backward()
        .unwrap();
        assert!(grads_data.get(&data).is_none());
        for (name, var) in vars.data().lock().unwrap().iter() {
            let t = var.as_tensor();
            let diff = max_abs_diff(grads_fused.get(t).unwrap(), grads_data.get(t).unwrap());
            assert!(
                diff < 1e-6,
                "with the input as data, {name} differs by {diff}"
            );
        }
        let mut tensors: Vec<(String, candle_core::Tensor)> =
            vec![("input".into(), x.as_tensor().clone())];
        for (name, var) in vars.data().lock().unwrap().iter() {
            tensors.push((name.clone(), var.as_tensor().clone()));
        }
        assert_eq!(tensors.len(), 7);
        for (name, t) in tensors {
            let (a, f) = (grads_apart.get(&t).unwrap(), grads_fused.get(&t).unwrap());
            let again = max_abs_diff(f, grads_again.get(&t).unwrap());
            assert!(
                again < 1e-6,
                "the second backward pass of {name} differs by {again}"
            );
            assert_gradient_close(f, a, &name);
        }
    }
}
