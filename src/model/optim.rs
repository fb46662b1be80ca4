//! Adam (Kingma and Ba, 2015) whose moments are saved with every checkpoint, so that a resumed
//! run continues exactly where it stopped: candle's `AdamW` keeps its moments to itself, and a
//! resume with fresh moments takes different steps from the run it continues.
//!
//! The update is candle's `AdamW` without weight decay, operation for operation, so both give
//! the same weights.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

use super::ModelError;

/// One trained variable with its two moments.
struct Moments {
    name: String,
    var: Var,
    first: Var,
    second: Var,
}

/// Adam with bias-corrected moments (no weight decay).
pub struct Adam {
    moments: Vec<Moments>,
    steps: usize,
    learning_rate: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

/// The tensor names of one variable's moments in the saved file.
fn moment_names(name: &str) -> [String; 2] {
    [format!("first.{name}"), format!("second.{name}")]
}

impl Adam {
    /// Adam over the named variables with the learning rate and the usual betas (0.9, 0.999)
    /// and epsilon (1e-8); the moments start at zero.
    pub fn new(variables: Vec<(String, Var)>, learning_rate: f64) -> Result<Adam, ModelError> {
        let mut moments = Vec::with_capacity(variables.len());
        for (name, var) in variables {
            if !var.dtype().is_float() {
                continue;
            }
            let zeros = || Var::zeros(var.shape(), var.dtype(), var.device());
            moments.push(Moments {
                first: zeros()?,
                second: zeros()?,
                name,
                var,
            });
        }
        moments.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Adam {
            moments,
            steps: 0,
            learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Sets the learning rate of the following steps.
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.learning_rate = learning_rate;
    }

    /// One update of every variable that has a gradient.
    pub fn step(&mut self, grads: &GradStore) -> Result<(), ModelError> {
        self.steps += 1;
        let t = self.steps as i32;
        let (beta1, beta2) = (self.beta1, self.beta2);
        let scale_first = 1.0 / (1.0 - beta1.powi(t));
        let scale_second = 1.0 / (1.0 - beta2.powi(t));
        for m in &self.moments {
            let Some(g) = grads.get(m.var.as_tensor()) else {
                continue;
            };
            let first = ((m.first.as_tensor() * beta1)? + (g * (1.0 - beta1))?)?;
            let second = ((m.second.as_tensor() * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let first_hat = (&first * scale_first)?;
            let second_hat = (&second * scale_second)?;
            let step = (first_hat / (second_hat.sqrt()? + self.eps)?)?;
            let next = (m.var.as_tensor() - (step * self.learning_rate)?)?;
            m.first.set(&first)?;
            m.second.set(&second)?;
            m.var.set(&next)?;
        }
        Ok(())
    }

    /// Writes the moments to `path` (safetensors, through a temporary file).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for m in &self.moments {
            let [first, second] = moment_names(&m.name);
            tensors.insert(first, m.first.as_tensor().clone());
            tensors.insert(second, m.second.as_tensor().clone());
        }
        let tmp: PathBuf = crate::fsio::temporary_path(path);
        candle_core::safetensors::save(&tensors, &tmp)?;
        std::fs::rename(&tmp, path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads the moments written by [`Adam::save`] after `steps` steps: every variable must
    /// have both moments, of its shape.
    pub fn load(&mut self, path: &Path, steps: usize) -> Result<(), ModelError> {
        let invalid = |message: String| ModelError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let device = self
            .moments
            .first()
            .map(|m| m.var.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        let tensors = candle_core::safetensors::load(path, &device)
            .map_err(|e| invalid(format!("not a safetensors file of Adam's moments: {e}")))?;
        for m in &self.moments {
            for (name, moment) in moment_names(&m.name).iter().zip([&m.first, &m.second]) {
                let tensor = tensors
                    .get(name)
                    .ok_or_else(|| invalid(format!("no tensor {name}")))?;
                if tensor.dims() != m.var.dims() {
                    return Err(invalid(format!(
                        "{name} has shape {:?}, the model's variable {:?}",
                        tensor.dims(),
                        m.var.dims()
                    )));
                }
                moment.set(tensor)?;
            }
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::Optimizer;

    fn variables(seed: f32) -> Vec<(String, Var)> {
        let device = Device::Cpu;
        ["a", "b"]
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let values: Vec<f32> = (0..12)
                    .map(|k| ((k as f32 + seed) * (i as f32 + 1.3)).sin())
                    .collect();
                let t = Tensor::from_vec(values, (3, 4), &device).unwrap();
                (name.to_string(), Var::from_tensor(&t).unwrap())
            })
            .collect()
    }

    fn loss(vars: &[(String, Var)]) -> Tensor {
        let a = vars[0].1.as_tensor();
        let b = vars[1].1.as_tensor();
        ((a.sqr().unwrap() * 0.5).unwrap() + (a * b).unwrap().sin().unwrap())
            .unwrap()
            .sum_all()
            .unwrap()
    }

    #[test]
    fn adam_takes_candles_adamw_steps_and_resumes_exactly() {
        let ours = variables(0.5);
        let theirs = variables(0.5);
        let mut adam = Adam::new(ours.clone(), 1e-2).unwrap();
        let mut adamw = candle_nn::AdamW::new(
            theirs.iter().map(|(_, v)| v.clone()).collect(),
            candle_nn::ParamsAdamW {
                lr: 1e-2,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        for _ in 0..5 {
            adam.step(&loss(&ours).backward().unwrap()).unwrap();
            adamw.step(&loss(&theirs).backward().unwrap()).unwrap();
        }
        for ((_, a), (_, b)) in ours.iter().zip(&theirs) {
            let (a, b) = (a.as_tensor(), b.as_tensor());
            assert_eq!(a.to_vec2::<f32>().unwrap(), b.to_vec2::<f32>().unwrap());
        }

        // Save after 5 steps, continue 3 more; a copy resumed from the file must agree.
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("adam.safetensors");
        adam.save(&file).unwrap();
        let resumed: Vec<(String, Var)> = ours
            .iter()
            .map(|(n, v)| {
                (
                    n.clone(),
                    Var::from_tensor(&v.as_tensor().copy().unwrap()).unwrap(),
                )
            })
            .collect();
        let mut again = Adam::new(resumed.clone(), 1e-2).unwrap();
        again.load(&file, adam.steps()).unwrap();
        for _ in 0..3 {
            adam.step(&loss(&ours).backward().unwrap()).unwrap();
            again.step(&loss(&resumed).backward().unwrap()).unwrap();
        }
        for ((_, a), (_, b)) in ours.iter().zip(&resumed) {
            let (a, b) = (a.as_tensor(), b.as_tensor());
            assert_eq!(a.to_vec2::<f32>().unwrap(), b.to_vec2::<f32>().unwrap());
        }

        // A file of other shapes is a clear error.
        let other = vec![(
            "a".to_string(),
            Var::zeros((2, 2), DType::F32, &Device::Cpu).unwrap(),
        )];
        let err = Adam::new(other, 1e-2)
            .unwrap()
            .load(&file, 5)
            .unwrap_err()
            .to_string();
        assert!(err.contains("first.a has shape [3, 4]"), "{err}");
    }
}
