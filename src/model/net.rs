//! The network of Hasan et al. (2021), "Maneuver-based Anchor Trajectory Hypotheses at
//! Roundabouts": a shared input embedding and LSTM encoder for the ego and its neighbours,
//! max-pooling over the neighbours' encodings and relative poses, two maneuver heads, and an
//! LSTM decoder conditioned on the maneuvers that outputs a Gaussian per future step.
//! Weight names mirror the module tree (`encoder.weight_ih`, `pool.bn.running_mean`, ...).

use candle_core::{D, DType, Device, Result, Tensor, Var};
use candle_nn::{Linear, VarBuilder, VarMap, linear};

use super::config::PredictorConfig;
use super::lstm::{Lstm, dense, linear_leaky};
use super::pooling::NormReluMax;
use crate::dataset::Batch;

/// BatchNorm over features (N, C): batch statistics while training (and updating the running
/// ones), running statistics in evaluation.
#[derive(Debug, Clone)]
pub struct BatchNorm1d {
    weight: Tensor,
    bias: Tensor,
    running_mean: Var,
    running_var: Var,
    momentum: f64,
    eps: f64,
}

impl BatchNorm1d {
    fn new(features: usize, vb: VarBuilder, varmap: &VarMap) -> Result<BatchNorm1d> {
        let weight = vb.get_with_hints(features, "weight", candle_nn::Init::Const(1.0))?;
        let bias = vb.get_with_hints(features, "bias", candle_nn::Init::Const(0.0))?;
        vb.get_with_hints(features, "running_mean", candle_nn::Init::Const(0.0))?;
        vb.get_with_hints(features, "running_var", candle_nn::Init::Const(1.0))?;
        let var = |name: &str| -> Result<Var> {
            let key = format!("{}.{name}", vb.prefix());
            let data = varmap
                .data()
                .lock()
                .map_err(|_| candle_core::Error::Msg("variable map poisoned".into()))?;
            data.get(&key)
                .cloned()
                .ok_or_else(|| candle_core::Error::Msg(format!("missing variable {key}")))
        };
        Ok(BatchNorm1d {
            weight,
            bias,
            running_mean: var("running_mean")?,
            running_var: var("running_var")?,
            momentum: 0.1,
            eps: 1e-5,
        })
    }

    /// For inference: the normalisation with the running statistics, ReLU and the max over
    /// each ego's neighbours in one pass over the features (N, C) of the packed neighbours,
    /// ego b's being the next `counts[b]` rows; zeros for an ego without neighbours. The
    /// same f32 arithmetic as [`BatchNorm1d::forward_t`], `relu` and `max`.
    fn relu_segment_max(&self, x: &Tensor, counts: &[usize]) -> Result<Tensor> {
        let (n, c) = x.dims2()?;
        if counts.iter().sum::<usize>() != n {
            candle_core::bail!(
                "pooling: {} neighbour features for counts summing to {}",
                n,
                counts.iter().sum::<usize>()
            );
        }
        let values = |t: &Tensor| t.flatten_all()?.to_vec1::<f32>();
        let features = values(x)?;
        let mean = values(self.running_mean.as_tensor())?;
        let scale = values(&(self.running_var.as_tensor() + self.eps)?.sqrt()?)?;
        let (weight, bias) = (values(&self.weight)?, values(&self.bias)?);
        let mut pooled = vec![0.0f32; counts.len() * c];
        let mut rows = features.chunks_exact(c.max(1));
        for (count, out) in counts.iter().zip(pooled.chunks_exact_mut(c.max(1))) {
            for row in rows.by_ref().take(*count) {
                for j in 0..c {
                    let y = (row[j] - mean[j]) / scale[j] * weight[j] + bias[j];
                    out[j] = out[j].max(y);
                }
            }
        }
        Tensor::from_vec(pooled, (counts.len(), c), x.device())
    }

    /// Moves the running statistics towards the batch's mean and (unbiased) variance.
    fn update_running(&self, mean: &Tensor, var: &Tensor, n: usize) -> Result<()> {
        let unbiased = (var.detach() * (n as f64 / (n as f64 - 1.0)))?;
        let m = self.momentum;
        self.running_mean.set(
            &((self.running_mean.as_tensor() * (1.0 - m))? + (mean.detach().squeeze(0)? * m)?)?,
        )?;
        self.running_var
            .set(&((self.running_var.as_tensor() * (1.0 - m))? + (unbiased.squeeze(0)? * m)?)?)
    }

    /// For training with a batch of at least two rows: normalisation with the batch's
    /// statistics, ReLU and the max over each ego's `counts` neighbours in one operation
    /// with its own backward pass ([`NormReluMax`]); the running statistics are updated as
    /// by [`BatchNorm1d::forward_t`].
    fn train_relu_segment_max(&self, x: &Tensor, counts: &[usize]) -> Result<Tensor> {
        let n = x.dim(0)?;
        let detached = x.detach();
        let mean = detached.mean_keepdim(0)?;
        let var = detached.broadcast_sub(&mean)?.sqr()?.mean_keepdim(0)?;
        self.update_running(&mean, &var, n)?;
        x.contiguous()?.apply_op3(
            &self.weight,
            &self.bias,
            NormReluMax {
                counts: counts.to_vec(),
                eps: self.eps as f32,
            },
        )
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let n = x.dim(0)?;
        let (mean, var) = if train && n > 1 {
            let mean = x.mean_keepdim(0)?;
            let centred = x.broadcast_sub(&mean)?;
            let var = centred.sqr()?.mean_keepdim(0)?;
            self.update_running(&mean, &var, n)?;
            (mean, var)
        } else {
            (
                self.running_mean.as_detached_tensor().unsqueeze(0)?,
                self.running_var.as_detached_tensor().unsqueeze(0)?,
            )
        };
        x.broadcast_sub(&mean)?
            .broadcast_div(&(var + self.eps)?.sqrt()?)?
            .broadcast_mul(&self.weight)?
            .broadcast_add(&self.bias)
    }
}

/// The encodings of a batch.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// (B, pooling + ego_embedding): [pooled neighbours, ego].
    pub context: Tensor,
    /// (B, locations) logits of the location head, for variants with maneuvers.
    pub location_logits: Option<Tensor>,
    /// (B, accelerations) logits of the acceleration head.
    pub acceleration_logits: Option<Tensor>,
}

/// The decoder's Gaussian per future step.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// (M, F, d) means (residuals to the anchor for 3D-A).
    pub mean: Tensor,
    /// (M, F, d) standard deviations.
    pub sigma: Tensor,
    /// (M, F) correlation shared by the pairs.
    pub rho: Tensor,
}

/// The network.
#[derive(Debug, Clone)]
pub struct Net {
    config: PredictorConfig,
    embed: Linear,
    encoder: Lstm,
    ego: Linear,
    pose: Linear,
    pool_fc: Linear,
    pool_bn: BatchNorm1d,
    location_head: Option<Linear>,
    acceleration_head: Option<Linear>,
    decoder: Lstm,
    output: Linear,
}

impl Net {
    /// Builds the network of `config` under `vb` (backed by `varmap`).
    pub fn new(config: &PredictorConfig, vb: VarBuilder, varmap: &VarMap) -> Result<Net> {
        let m = &config.model;
        let d = config.variant.dims();
        let context = m.pooling + m.ego_embedding;
        let maneuvers = config.variant.uses_maneuvers();
        let (locations, accelerations) = (
            config.method.num_locations,
            config.method.num_acceleration_classes,
        );
        let decoder_input = context
            + if maneuvers {
                locations + accelerations
            } else {
                0
            };
        let outputs = if d == 2 { 5 } else { 7 };
        Ok(Net {
            config: config.clone(),
            embed: linear(d, m.input_embedding, vb.pp("embed"))?,
            encoder: Lstm::new(m.input_embedding, m.encoder_hidden, vb.pp("encoder"))?,
            ego: linear(m.encoder_hidden, m.ego_embedding, vb.pp("ego"))?,
            pose: linear(d, m.pose_embedding, vb.pp("pool.pose"))?,
            pool_fc: linear(
                m.encoder_hidden + m.pose_embedding,
                m.pooling,
                vb.pp("pool.fc"),
            )?,
            pool_bn: BatchNorm1d::new(m.pooling, vb.pp("pool.bn"), varmap)?,
            location_head: maneuvers
                .then(|| linear(context, locations, vb.pp("heads.location")))
                .transpose()?,
            acceleration_head: maneuvers
                .then(|| linear(context, accelerations, vb.pp("heads.acceleration")))
                .transpose()?,
            decoder: Lstm::new(decoder_input, m.decoder_hidden, vb.pp("decoder"))?,
            output: linear(m.decoder_hidden, outputs, vb.pp("output"))?,
        })
    }

    /// Encodes the ego and its neighbours.
    pub fn encode(&self, batch: &Batch, train: bool) -> Result<Encoded> {
        let slope = self.config.model.leaky_slope;
        let d = self.config.variant.dims();
        let b = batch.ego_history.dim(0)?;
        let n = batch.neighbour_history.dim(0)?;
        let ego = batch.ego_history.narrow(2, 0, d)?;
        let sequences = if n > 0 {
            Tensor::cat(&[&ego, &batch.neighbour_history.narrow(2, 0, d)?], 0)?
        } else {
            ego
        };
        let hidden = self
            .encoder
            .last_hidden_embedded(&sequences, &self.embed, slope, train)?;
        let ego_hidden = hidden.narrow(0, 0, b)?;
        let ego = linear_leaky(&self.ego, &ego_hidden, slope, train)?;
        let pooling = self.config.model.pooling;
        let pooled = if n > 0 {
            let neighbours = hidden.narrow(0, b, n)?;
            let poses = dense(&self.pose, &batch.neighbour_pose.narrow(1, 0, d)?, train)?;
            let features = dense(
                &self.pool_fc,
                &Tensor::cat(&[&neighbours, &poses], 1)?,
                train,
            )?;
            if !train {
                return self.finish_encoding(
                    self.pool_bn
                        .relu_segment_max(&features, &batch.neighbour_counts)?,
                    ego,
                    train,
                );
            }
            if n > 1 {
                return self.finish_encoding(
                    self.pool_bn
                        .train_relu_segment_max(&features, &batch.neighbour_counts)?,
                    ego,
                    train,
                );
            }
            let features = self.pool_bn.forward_t(&features, train)?.relu()?;
            // Features are >= 0 after the ReLU, so the zero row used for missing neighbours
            // never wins a max that has a real neighbour, and an ego with none gets zeros.
            let zero = Tensor::zeros((1, pooling), features.dtype(), features.device())?;
            Tensor::cat(&[&features, &zero], 0)?
                .index_select(&batch.pool_index, 0)?
                .reshape((b, batch.max_neighbours, pooling))?
                .max(1)?
        } else {
            Tensor::zeros((b, pooling), ego.dtype(), ego.device())?
        };
        self.finish_encoding(pooled, ego, train)
    }

    /// The context [pooled (B, pooling), ego (B, ego embedding)] and the maneuver heads.
    fn finish_encoding(&self, pooled: Tensor, ego: Tensor, train: bool) -> Result<Encoded> {
        let context = Tensor::cat(&[&pooled, &ego], 1)?;
        let location_logits = self
            .location_head
            .as_ref()
            .map(|h| dense(h, &context, train))
            .transpose()?;
        let acceleration_logits = self
            .acceleration_head
            .as_ref()
            .map(|h| dense(h, &context, train))
            .transpose()?;
        Ok(Encoded {
            context,
            location_logits,
            acceleration_logits,
        })
    }

    /// Decodes contexts (M, C), conditioned on one-hot maneuvers (M, locations +
    /// accelerations) for the variants that use them. With `train` false the recurrence and
    /// the output layer run fused, without gradients.
    pub fn decode(
        &self,
        context: &Tensor,
        maneuvers: Option<&Tensor>,
        train: bool,
    ) -> Result<Decoded> {
        let input = match maneuvers {
            Some(one_hot) => Tensor::cat(&[context, one_hot], 1)?,
            None => context.clone(),
        };
        self.decode_projected(&self.decoder.project(&input, train)?, train)
    }

    /// For inference, the decoder's raw output (B * K, steps, 2 dims + 1: mean, log sigma,
    /// rho before its tanh) for every sample's context (B, C) under every mode's one-hot
    /// maneuvers (K, locations + accelerations), row b * K + k; without maneuvers (`None`),
    /// K = 1.
    pub fn decode_modes_raw(
        &self,
        context: &Tensor,
        mode_one_hot: Option<&Tensor>,
    ) -> Result<Tensor> {
        let projected = match mode_one_hot {
            Some(one_hot) => self.decoder.project_pairs(context, one_hot)?,
            None => self.decoder.project(context, false)?,
        };
        self.decode_output(&projected, false)
    }

    /// The decoder from its projected input (M, 4 hidden) on.
    fn decode_projected(&self, projected: &Tensor, train: bool) -> Result<Decoded> {
        let out = self.decode_output(projected, train)?;
        let d = self.config.variant.dims();
        Ok(Decoded {
            mean: out.narrow(D::Minus1, 0, d)?,
            sigma: out.narrow(D::Minus1, d, d)?.exp()?,
            rho: (out
                .narrow(D::Minus1, 2 * d, 1)?
                .squeeze(D::Minus1)?
                .tanh()?
                * self.config.model.rho_bound)?,
        })
    }

    /// The recurrence and the output layer: (M, steps, 2 dims + 1).
    fn decode_output(&self, projected: &Tensor, train: bool) -> Result<Tensor> {
        let steps = self.config.method.future_steps;
        Ok(if train {
            dense(
                &self.output,
                &self.decoder.unroll_constant(projected, steps)?,
                true,
            )?
        } else {
            self.decoder
                .unroll_constant_output(projected, steps, &self.output)?
        })
    }

    /// One-hot maneuvers (M, locations + accelerations) for location and acceleration
    /// indices (M,).
    pub fn one_hot(&self, location: &Tensor, acceleration: &Tensor) -> Result<Tensor> {
        let (l, a) = (
            self.config.method.num_locations,
            self.config.method.num_acceleration_classes,
        );
        let device = location.device();
        let eye_l = Tensor::eye(l, DType::F32, device)?;
        let eye_a = Tensor::eye(a, DType::F32, device)?;
        Tensor::cat(
            &[
                eye_l.index_select(location, 0)?,
                eye_a.index_select(acceleration, 0)?,
            ],
            1,
        )
    }

    /// The maneuver indices of every mode k = acceleration * locations + location.
    pub fn mode_maneuvers(&self, device: &Device) -> Result<(Tensor, Tensor)> {
        let (l, a) = (
            self.config.method.num_locations,
            self.config.method.num_acceleration_classes,
        );
        let modes: Vec<crate::config::Mode> =
            (0..l * a).map(|k| crate::config::Mode::of(k, l)).collect();
        let location: Vec<u32> = modes.iter().map(|m| m.location as u32).collect();
        let acceleration: Vec<u32> = modes.iter().map(|m| m.acceleration as u32).collect();
        Ok((
            Tensor::new(location, device)?,
            Tensor::new(acceleration, device)?,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fused_pooling_equals_normalisation_relu_and_max_apart() {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let bn = BatchNorm1d::new(8, vb.pp("bn"), &varmap).unwrap();
        // Running statistics and an affine part away from the identity.
        let x = Tensor::randn(0.5f32, 2.0, (40, 8), &device).unwrap();
        bn.forward_t(&x, true).unwrap();
        let counts = [3usize, 0, 7, 1, 4];
        let n: usize = counts.iter().sum();
        let features = Tensor::randn(0f32, 1.0, (n, 8), &device).unwrap();
        let fused = bn.relu_segment_max(&features, &counts).unwrap();
        let apart = bn.forward_t(&features, false).unwrap().relu().unwrap();
        let mut start = 0;
        for (b, &count) in counts.iter().enumerate() {
            let expected = if count == 0 {
                Tensor::zeros(8, DType::F32, &device).unwrap()
            } else {
                apart.narrow(0, start, count).unwrap().max(0).unwrap()
            };
            let diff = super::super::tests::max_abs_diff(&fused.get(b).unwrap(), &expected);
            assert_eq!(diff, 0.0, "ego {b}");
            start += count;
        }
        assert!(bn.relu_segment_max(&features, &[1, 2]).is_err());
    }

    #[test]
    fn the_fused_training_pooling_equals_the_operations_apart_with_gradients() {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let bn = BatchNorm1d::new(6, vb.pp("bn"), &varmap).unwrap();
        // A weight and bias away from the identity.
        for name in ["bn.weight", "bn.bias"] {
            let data = varmap.data().lock().unwrap();
            data[name]
                .set(&Tensor::randn(0.5f32, 1.0, 6, &device).unwrap())
                .unwrap();
        }
        let counts = [3usize, 0, 7, 1, 4, 2];
        let n: usize = counts.iter().sum();
        let k = *counts.iter().max().unwrap();
        let x = Var::from_tensor(&Tensor::randn(0.3f32, 1.7, (n, 6), &device).unwrap()).unwrap();
        // Apart: the normalisation, ReLU, a zero row, the gather and the max, as before.
        let mut index = Vec::new();
        let mut start = 0u32;
        for &count in &counts {
            for slot in 0..k as u32 {
                index.push(if (slot as usize) < count {
                    start + slot
                } else {
                    n as u32
                });
            }
            start += count as u32;
        }
        let index = Tensor::from_vec(index, counts.len() * k, &device).unwrap();
        let features = bn.forward_t(&x, true).unwrap().relu().unwrap();
        let zero = Tensor::zeros((1, 6), DType::F32, &device).unwrap();
        let apart = Tensor::cat(&[&features, &zero], 0)
            .unwrap()
            .index_select(&index, 0)
            .unwrap()
            .reshape((counts.len(), k, 6))
            .unwrap()
            .max(1)
            .unwrap();
        let fused = bn.train_relu_segment_max(&x, &counts).unwrap();
        let diff = super::super::tests::max_abs_diff;
        assert!(diff(&fused, &apart) < 1e-5, "{}", diff(&fused, &apart));
        let probe = Tensor::randn(0f32, 1.0, (counts.len(), 6), &device).unwrap();
        let loss = |t: &Tensor| (t * &probe).unwrap().sum_all().unwrap();
        let (ga, gf) = (
            loss(&apart).backward().unwrap(),
            loss(&fused).backward().unwrap(),
        );
        for (name, t) in [
            ("x", x.as_tensor()),
            ("weight", &bn.weight),
            ("bias", &bn.bias),
        ] {
            let (a, f) = (ga.get(t).unwrap(), gf.get(t).unwrap());
            assert!(
                diff(a, f) < 1e-4,
                "gradient of {name} differs by {}",
                diff(a, f)
            );
        }
        assert!(bn.train_relu_segment_max(&x, &[1, 2]).is_err());
    }
}
