//! `Predictor`: a network with its configuration and anchors, created fresh (seeded) or
//! loaded from a model directory, giving the training losses and the 24-mode prediction.

use std::path::{Path, PathBuf};

use candle_core::{D, DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap, ops::softmax_last_dim};
use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};

use super::ModelError;
use super::config::PredictorConfig;
use super::loss::{cross_entropy, masked_mse, masked_nll};
use super::net::Net;
use crate::dataset::{Anchors, Batch};

/// File names of a model directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The configuration.
pub const CONFIG_FILE: &str = "config.json";
/// The anchors.
pub const ANCHORS_FILE: &str = "anchors.json";
/// The evaluation figures.
pub const METRICS_FILE: &str = "metrics.json";
/// The command that produced the model.
pub const COMMAND_FILE: &str = "command.txt";

/// Which loss a training epoch uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Masked MSE of the means.
    Mse,
    /// Masked NLL plus the maneuver cross-entropy.
    Nll,
}

/// The parts of a loss, for reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LossParts {
    /// The trajectory term (MSE or NLL).
    pub trajectory: f64,
    /// The maneuver cross-entropy (0 without maneuvers or in the MSE phase).
    pub maneuver: f64,
}

/// The predicted mixture of a batch, on the CPU as flat arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Samples in the batch.
    pub batch: usize,
    /// Modes per sample (24 with maneuvers, else 1).
    pub modes: usize,
    /// Future steps.
    pub steps: usize,
    /// Point dimensions (2 or 3).
    pub dims: usize,
    /// B x K x F x 3: mode means relative to the pose at t (anchor added; heading 0 for 2D).
    pub mean: Vec<f32>,
    /// B x K x F x dims: standard deviations.
    pub sigma: Vec<f32>,
    /// B x K x F: correlations.
    pub rho: Vec<f32>,
    /// B x K: mode probabilities, P(location) P(acceleration).
    pub probability: Vec<f32>,
    /// B x locations: location-head probabilities (empty without maneuvers).
    pub location: Vec<f32>,
    /// B x accelerations.
    pub acceleration: Vec<f32>,
}

impl Prediction {
    /// The mean of mode k of sample b at step s: (x, y, heading).
    pub fn point(&self, b: usize, k: usize, s: usize) -> [f32; 3] {
        let i = ((b * self.modes + k) * self.steps + s) * 3;
        [self.mean[i], self.mean[i + 1], self.mean[i + 2]]
    }

    /// The mode probabilities of sample b.
    pub fn probabilities(&self, b: usize) -> &[f32] {
        &self.probability[b * self.modes..(b + 1) * self.modes]
    }

    /// The most probable mode: argmax location with argmax acceleration (3D-A-P).
    pub fn map_mode(&self, b: usize, locations: usize) -> usize {
        self.map_maneuver(b).map_or(0, |mode| mode.index(locations))
    }

    /// The location head's probabilities of sample b (empty without maneuvers).
    pub fn location_probabilities(&self, b: usize) -> &[f32] {
        let l = self.location.len() / self.batch.max(1);
        &self.location[b * l..(b + 1) * l]
    }

    /// The acceleration head's probabilities of sample b (empty without maneuvers).
    pub fn acceleration_probabilities(&self, b: usize) -> &[f32] {
        let a = self.acceleration.len() / self.batch.max(1);
        &self.acceleration[b * a..(b + 1) * a]
    }

    /// The heads' choice for sample b: argmax location with argmax acceleration; None for
    /// models without maneuvers.
    pub fn map_maneuver(&self, b: usize) -> Option<crate::config::Mode> {
        if self.location.is_empty() {
            return None;
        }
        Some(crate::config::Mode {
            location: crate::config::argmax(self.location_probabilities(b)),
            acceleration: crate::config::argmax(self.acceleration_probabilities(b)),
        })
    }

    /// The mixture mean of sample b with one head's probabilities replaced by the truth
    /// (a one-hot on `true_location` or `true_acceleration`, whichever is given): what the
    /// mixture would score with that head perfect, the other as it is.
    pub fn mixture_mean_given(
        &self,
        b: usize,
        true_location: Option<usize>,
        true_acceleration: Option<usize>,
    ) -> Vec<[f32; 3]> {
        let locations = self.location.len() / self.batch;
        let accelerations = self.acceleration.len() / self.batch;
        let one_hot = |truth: Option<usize>, i: usize, p: f32| match truth {
            Some(t) => f32::from(u8::from(t == i)),
            None => p,
        };
        let weights: Vec<f32> = (0..self.modes)
            .map(|k| {
                let crate::config::Mode {
                    location: l,
                    acceleration: a,
                } = crate::config::Mode::of(k, locations);
                one_hot(true_location, l, self.location[b * locations + l])
                    * one_hot(
                        true_acceleration,
                        a,
                        self.acceleration[b * accelerations + a],
                    )
            })
            .collect();
        let total = weights.iter().sum::<f32>().max(f32::MIN_POSITIVE);
        let normalised: Vec<f32> = weights.iter().map(|w| w / total).collect();
        self.weighted_mean(b, &normalised)
    }

    /// The mixture mean of sample b (3D-A-W): sum over k of P(k) mean_k, per step.
    pub fn mixture_mean(&self, b: usize) -> Vec<[f32; 3]> {
        self.weighted_mean(b, self.probabilities(b))
    }

    /// Sum over k of weights[k] mean_k of sample b, per step.
    fn weighted_mean(&self, b: usize, weights: &[f32]) -> Vec<[f32; 3]> {
        (0..self.steps)
            .map(|s| {
                let mut out = [0.0f32; 3];
                for (k, &w) in weights.iter().enumerate() {
                    let q = self.point(b, k, s);
                    for d in 0..3 {
                        out[d] += w * q[d];
                    }
                }
                out
            })
            .collect()
    }
}

/// A predictor: network, configuration, anchors.
pub struct Predictor {
    /// The configuration.
    pub config: PredictorConfig,
    /// The anchors (3D-A only).
    pub anchors: Option<Anchors>,
    /// The calibration of its deviations (the model directory's `calibration.json`), applied
    /// by [`Predictor::predict`]; None predicts the deviations as the network gives them.
    pub calibration: Option<super::SigmaScale>,
    varmap: VarMap,
    net: Net,
    anchor_tensor: Option<Tensor>,
    device: Device,
}

impl Predictor {
    /// A fingerprint of the model: FNV-1a over its configuration, its anchors and every
    /// weight (in name order), so that two models differ in it when they predict differently.
    pub fn fingerprint(&self) -> Result<u64, ModelError> {
        let mut hash = Fnv::default();
        hash.write(super::compact_json(&self.config, "the model configuration")?.as_bytes());
        if let Some(anchors) = &self.anchors {
            hash.write(super::compact_json(anchors, "the anchors")?.as_bytes());
        }
        if let Some(calibration) = &self.calibration {
            for scale in &calibration.per_step {
                hash.write(&scale.to_le_bytes());
            }
        }
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("variable map poisoned".into()))?;
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        for name in names {
            hash.write(name.as_bytes());
            let values: Vec<f32> = data[name].as_tensor().flatten_all()?.to_vec1()?;
            for v in values {
                hash.write(&v.to_le_bytes());
            }
        }
        Ok(hash.0)
    }
}

/// The 64-bit FNV-1a hash (a stable fingerprint, not a cryptographic one).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Mixes `bytes` in.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// Overwrites every weight with seeded values of PyTorch's default initialisation
/// (uniform in +-1/sqrt(fan in)); batch-norm parameters keep their identity values.
fn seed_weights(varmap: &VarMap, seed: u64) -> candle_core::Result<()> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("variable map poisoned".into()))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for name in names {
        if name.contains(".bn.") {
            continue;
        }
        let var = &data[name];
        let dims = var.dims().to_vec();
        let fan_in =
            if name.contains("weight_ih") || name.contains("weight_hh") || name.contains("bias_") {
                dims[0] / 4
            } else if dims.len() == 2 {
                dims[1]
            } else {
                let weight = name.trim_end_matches("bias").to_string() + "weight";
                data.get(&weight).map_or(dims[0], |w| w.dims()[1])
            };
        let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
        let count: usize = dims.iter().product();
        let values: Vec<f32> = (0..count)
            .map(|_| ((rng.random::<f64>() * 2.0 - 1.0) * bound) as f32)
            .collect();
        var.set(&Tensor::from_vec(values, dims, var.device())?)?;
    }
    Ok(())
}

impl Predictor {
    /// A fresh predictor with seeded weights.
    pub fn new(config: PredictorConfig, anchors: Option<Anchors>) -> Result<Predictor, ModelError> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let net = Net::new(&config, vb, &varmap)?;
        seed_weights(&varmap, config.training.seed)?;
        Predictor::assemble(config, anchors, varmap, net, device)
    }

    fn assemble(
        config: PredictorConfig,
        anchors: Option<Anchors>,
        varmap: VarMap,
        net: Net,
        device: Device,
    ) -> Result<Predictor, ModelError> {
        let m = &config.method;
        let anchor_tensor = match (&anchors, config.variant.uses_anchors()) {
            (Some(a), true) => {
                a.check(m.num_locations, m.num_acceleration_classes, m.future_steps)?;
                Some(Tensor::from_vec(
                    a.flat(),
                    (a.len(), m.future_steps, 3),
                    &device,
                )?)
            }
            (None, true) => return Err(ModelError::Missing("anchors for the 3d-a variant".into())),
            _ => None,
        };
        Ok(Predictor {
            config,
            anchors,
            calibration: None,
            varmap,
            net,
            anchor_tensor,
            device,
        })
    }

    /// Loads a model directory (config.json, model.safetensors, anchors.json for 3D-A).
    pub fn load(dir: &Path) -> Result<Predictor, ModelError> {
        let read = |name: &str| -> Result<String, ModelError> {
            let path = dir.join(name);
            std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path, source })
        };
        let config: PredictorConfig =
            serde_json::from_str(&read(CONFIG_FILE)?).map_err(|e| ModelError::Invalid {
                path: dir.join(CONFIG_FILE),
                message: e.to_string(),
            })?;
        let anchors = if config.variant.uses_anchors() {
            let anchors: Anchors =
                serde_json::from_str(&read(ANCHORS_FILE)?).map_err(|e| ModelError::Invalid {
                    path: dir.join(ANCHORS_FILE),
                    message: e.to_string(),
                })?;
            Some(anchors)
        } else {
            None
        };
        let device = Device::Cpu;
        let mut varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let net = Net::new(&config, vb, &varmap)?;
        let weights = dir.join(WEIGHTS_FILE);
        if !weights.is_file() {
            return Err(ModelError::Io {
                path: weights,
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no weights file"),
            });
        }
        varmap.load(&weights).map_err(|e| ModelError::Invalid {
            path: weights.clone(),
            message: format!("weights do not match the configuration ({e})"),
        })?;
        let calibration = super::SigmaScale::load(dir)?;
        if let Some(c) = &calibration
            && c.per_step.len() != config.method.future_steps
        {
            return Err(ModelError::Invalid {
                path: dir.join(super::CALIBRATION_FILE),
                message: format!(
                    "per_step: {} scales for a future of {} steps",
                    c.per_step.len(),
                    config.method.future_steps
                ),
            });
        }
        let mut predictor = Predictor::assemble(config, anchors, varmap, net, device)?;
        predictor.calibration = calibration;
        Ok(predictor)
    }

    /// Saves the weights, configuration and anchors into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        self.save_weights(&dir.join(WEIGHTS_FILE))?;
        super::write_model_file(
            &dir.join(CONFIG_FILE),
            &super::pretty_json(&self.config, "the model configuration")?,
        )?;
        if let Some(anchors) = &self.anchors {
            super::write_model_file(
                &dir.join(ANCHORS_FILE),
                &super::pretty_json(anchors, "the anchors")?,
            )?;
        }
        // A calibration belongs to the weights it was fitted for: a model saved without one
        // leaves none behind from earlier weights.
        match &self.calibration {
            Some(calibration) => calibration.save(dir)?,
            None => {
                let stale = dir.join(super::CALIBRATION_FILE);
                if stale.is_file() {
                    std::fs::remove_file(&stale).map_err(|source| ModelError::Io {
                        path: stale,
                        source,
                    })?;
                }
            }
        }
        Ok(())
    }

    /// Saves only the weights (through a temporary file).
    pub fn save_weights(&self, path: &Path) -> Result<(), ModelError> {
        let tmp: PathBuf = crate::fsio::temporary_path(path);
        self.varmap.save(&tmp)?;
        std::fs::rename(&tmp, path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Loads weights saved by [`Predictor::save_weights`].
    pub fn load_weights(&mut self, path: &Path) -> Result<(), ModelError> {
        self.varmap.load(path).map_err(|e| ModelError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// The trainable variables.
    pub fn variables(&self) -> Vec<candle_core::Var> {
        self.varmap.all_vars()
    }

    /// The trainable variables with their names in the weights file, sorted by name.
    pub fn named_variables(&self) -> Vec<(String, candle_core::Var)> {
        let mut named: Vec<(String, candle_core::Var)> = self
            .varmap
            .data()
            .lock()
            .map(|d| d.iter().map(|(n, v)| (n.clone(), v.clone())).collect())
            .unwrap_or_default();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        named
    }

    /// Number of parameters (running statistics excluded).
    pub fn num_parameters(&self) -> usize {
        let data = self.varmap.data().lock().map(|d| {
            d.iter()
                .filter(|(name, _)| !name.contains("running"))
                .map(|(_, v)| v.elem_count())
                .sum()
        });
        data.unwrap_or(0)
    }

    /// The device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The loss of a batch (teacher-forced on the true maneuvers).
    pub fn loss(
        &self,
        batch: &Batch,
        phase: Phase,
        train: bool,
    ) -> Result<(Tensor, LossParts), ModelError> {
        let variant = self.config.variant;
        let encoded = self.net.encode(batch, train)?;
        let maneuvers = if variant.uses_maneuvers() {
            Some(self.net.one_hot(&batch.location, &batch.acceleration)?)
        } else {
            None
        };
        let decoded = self
            .net
            .decode(&encoded.context, maneuvers.as_ref(), train)?;
        let d = variant.dims();
        let mut target = batch.future.narrow(D::Minus1, 0, d)?;
        if let Some(anchors) = &self.anchor_tensor {
            let locations = self.config.method.num_locations as u32;
            let k = ((&batch.acceleration * f64::from(locations))? + &batch.location)?;
            target = (target - anchors.index_select(&k, 0)?)?;
        }
        let trajectory = match phase {
            Phase::Mse => masked_mse(&decoded.mean, &target, &batch.future_mask)?,
            Phase::Nll => masked_nll(
                &target,
                &decoded.mean,
                &decoded.sigma,
                &decoded.rho,
                &batch.future_mask,
            )?,
        };
        let mut parts = LossParts {
            trajectory: f64::from(trajectory.to_scalar::<f32>()?),
            maneuver: 0.0,
        };
        let total = match (
            phase,
            &encoded.location_logits,
            &encoded.acceleration_logits,
        ) {
            (Phase::Nll, Some(l), Some(a)) => {
                let maneuver =
                    (cross_entropy(l, &batch.location)? + cross_entropy(a, &batch.acceleration)?)?;
                parts.maneuver = f64::from(maneuver.to_scalar::<f32>()?);
                (trajectory + maneuver)?
            }
            _ => trajectory,
        };
        Ok((total, parts))
    }

    /// Predicts every mode of every sample of a batch (evaluation mode).
    pub fn predict(&self, batch: &Batch) -> Result<Prediction, ModelError> {
        let variant = self.config.variant;
        let encoded = self.net.encode(batch, false)?;
        let b = encoded.context.dim(0)?;
        let steps = self.config.method.future_steps;
        let d = variant.dims();
        let (modes, raw, probability, location, acceleration) = if variant.uses_maneuvers() {
            let k = self.config.num_modes();
            let (mode_location, mode_acceleration) = self.net.mode_maneuvers(&self.device)?;
            let one_hot = self.net.one_hot(&mode_location, &mode_acceleration)?;
            // Every sample under every mode: (B*K) decoder rows.
            let raw = self
                .net
                .decode_modes_raw(&encoded.context, Some(&one_hot))?;
            let (Some(l), Some(a)) = (&encoded.location_logits, &encoded.acceleration_logits)
            else {
                return Err(ModelError::Missing("maneuver heads".into()));
            };
            let pl = softmax_last_dim(l)?;
            let pa = softmax_last_dim(a)?;
            // P(k) = P(acceleration) P(location), k = acceleration * locations + location.
            let probability = pa
                .unsqueeze(2)?
                .broadcast_mul(&pl.unsqueeze(1)?)?
                .reshape((b, k))?;
            (
                k,
                raw,
                probability.flatten_all()?.to_vec1()?,
                pl.flatten_all()?.to_vec1()?,
                pa.flatten_all()?.to_vec1()?,
            )
        } else {
            let raw = self.net.decode_modes_raw(&encoded.context, None)?;
            (1, raw, vec![1.0; b], Vec::new(), Vec::new())
        };
        let anchors: Option<Vec<f32>> = self
            .anchor_tensor
            .as_ref()
            .map(|a| a.flatten_all()?.to_vec1())
            .transpose()?;
        let (mean, mut sigma, rho) = mixture_from_raw(
            &raw.flatten_all()?.to_vec1()?,
            modes,
            steps,
            d,
            anchors.as_deref(),
            self.config.model.rho_bound as f32,
        );
        if let Some(calibration) = &self.calibration {
            // sigma is B x K x F x d: step s of every point scaled by its factor.
            for (point, values) in sigma.chunks_mut(d).enumerate() {
                let scale = calibration.per_step[point % steps] as f32;
                values.iter_mut().for_each(|v| *v *= scale);
            }
        }
        Ok(Prediction {
            batch: b,
            modes,
            steps,
            dims: d,
            mean,
            sigma,
            rho,
            probability,
            location,
            acceleration,
        })
    }
}

/// The decoder's raw output rows (B * K, steps, 2 d + 1) as the mixture's parameters, in one
/// pass: mode means with their anchor added (K, steps, 3; heading 0 for 2-D), standard
/// deviations exp(log sigma), correlations `rho_bound` tanh(.) -- the same arithmetic as
/// [`Decoded`] in f32, so the same numbers.
/// Samples run in parallel, each sample's K modes in one task.
fn mixture_from_raw(
    raw: &[f32],
    modes: usize,
    steps: usize,
    d: usize,
    anchors: Option<&[f32]>,
    rho_bound: f32,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    use rayon::prelude::*;
    let width = 2 * d + 1;
    let points = raw.len() / width;
    let (mut mean, mut sigma, mut rho) = (
        vec![0.0f32; points * 3],
        vec![0.0f32; points * d],
        vec![0.0f32; points],
    );
    // One sample's points: every mode's every step.
    let per_sample = (modes * steps).max(1);
    raw.par_chunks(per_sample * width)
        .zip(mean.par_chunks_mut(per_sample * 3))
        .zip(sigma.par_chunks_mut(per_sample * d))
        .zip(rho.par_chunks_mut(per_sample))
        .for_each(|(((raw, mean), sigma), rho)| {
            for (i, o) in raw.chunks_exact(width).enumerate() {
                let (k, s) = (i / steps, i % steps);
                let anchor = anchors.map(|a| &a[(k * steps + s) * 3..][..3]);
                for j in 0..3 {
                    let v = if j < d { o[j] } else { 0.0 };
                    mean[i * 3 + j] = anchor.map_or(v, |a| v + a[j]);
                }
                for (dst, v) in sigma[i * d..(i + 1) * d].iter_mut().zip(&o[d..2 * d]) {
                    *dst = v.exp();
                }
                rho[i] = o[2 * d].tanh() * rho_bound;
            }
        });
    (mean, sigma, rho)
}
