//! An exponential moving average (EMA) of the weights, the copy Diffusion Policy and DP3 evaluate.
//!
//! After each optimizer step every shadow weight moves towards its parameter:
//! `shadow = decay * shadow + (1 - decay) * param`. The decay warms up as in Diffusion Policy's `EMAModel`
//! (`get_decay`, with `update_after_step = 0`, `inv_gamma = 1`, `min_value = 0`): for the update made after
//! `n` earlier ones, `k = max(0, n - 1)`, and the decay is 0 while `k` is 0, else
//! `min(max_decay, 1 - (1 + k)^-power)`. So the first two updates copy the weights and the average then
//! covers a window that grows with the run (about 1 / (1 - decay) steps: ~90 at step 400, ~1,000 at step
//! 10,000 with power 0.75).

use std::collections::HashMap;

use candle_core::{DType, Tensor, Var};
use serde::{Deserialize, Serialize};

use super::optim::{OptimStateError, saved_tensor};
use crate::model::ModelError;

/// EMA settings (`[train.ema]` of a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmaParams {
    /// Keep the average and evaluate it (`eval`, `predict`); false trains and evaluates the raw weights.
    pub enabled: bool,
    /// Exponent of the decay's warm-up (Diffusion Policy's 0.75).
    pub power: f64,
    /// Largest decay (Diffusion Policy's 0.9999).
    pub max_decay: f64,
}

impl Default for EmaParams {
    /// Diffusion Policy's settings: on, power 0.75, decay at most 0.9999.
    fn default() -> Self {
        EmaParams {
            enabled: true,
            power: 0.75,
            max_decay: 0.9999,
        }
    }
}

impl EmaParams {
    /// The decay of the update made after `updates_done` earlier ones.
    pub fn decay(&self, updates_done: u64) -> f64 {
        let k = updates_done.saturating_sub(1);
        if k == 0 {
            return 0.0;
        }
        let value = 1.0 - (1.0 + k as f64).powf(-self.power);
        value.clamp(0.0, self.max_decay)
    }
}

/// The average of one variable: a host vector on the CPU (updated in place), a tensor elsewhere.
#[derive(Debug, Clone)]
enum Shadow {
    Host(Vec<f32>),
    Device(Tensor),
}

/// The moving average of a model's variables (in the optimizer's name order).
#[derive(Debug)]
pub struct Ema {
    vars: Vec<(String, Var)>,
    shadow: Vec<Shadow>,
    /// Updates done.
    pub updates: u64,
    params: EmaParams,
}

fn host_f32(t: &Tensor) -> Option<Vec<f32>> {
    if t.device().is_cpu() && t.dtype() == DType::F32 {
        t.flatten_all().and_then(|t| t.to_vec1::<f32>()).ok()
    } else {
        None
    }
}

impl Ema {
    /// An average that starts at the variables' current values.
    pub fn new(vars: Vec<(String, Var)>, params: EmaParams) -> Result<Ema, ModelError> {
        let shadow = vars
            .iter()
            .map(|(_, v)| Self::shadow_of(v.as_tensor()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Ema {
            vars,
            shadow,
            updates: 0,
            params,
        })
    }

    fn shadow_of(t: &Tensor) -> Result<Shadow, ModelError> {
        Ok(match host_f32(t) {
            Some(v) => Shadow::Host(v),
            None => Shadow::Device(t.copy()?),
        })
    }

    /// The settings.
    pub fn params(&self) -> &EmaParams {
        &self.params
    }

    /// Moves the average towards the variables' current values (call after each optimizer step).
    pub fn update(&mut self) -> Result<(), ModelError> {
        let decay = self.params.decay(self.updates);
        let (keep, take) = (decay as f32, (1.0 - decay) as f32);
        for ((_, var), shadow) in self.vars.iter().zip(self.shadow.iter_mut()) {
            let theta = var.as_tensor();
            match shadow {
                Shadow::Host(s) => {
                    let blend = |s: &mut [f32], x: &[f32]| {
                        for (s, &x) in s.iter_mut().zip(x) {
                            *s = *s * keep + x * take;
                        }
                    };
                    // Read the parameter where it lies; a copy only if it is not one contiguous run.
                    let (storage, layout) = theta.storage_and_layout();
                    let slice = match (&*storage, layout.contiguous_offsets()) {
                        (candle_core::Storage::Cpu(cpu), Some((a, b))) => {
                            cpu.as_slice::<f32>().ok().and_then(|x| x.get(a..b))
                        }
                        _ => None,
                    };
                    match slice {
                        Some(x) => blend(s, x),
                        None => {
                            drop(storage);
                            let x = theta.flatten_all()?.to_vec1::<f32>()?;
                            blend(s, &x);
                        }
                    }
                }
                Shadow::Device(s) => {
                    *s = ((&*s * decay)? + (theta * (1.0 - decay))?)?;
                }
            }
        }
        self.updates += 1;
        Ok(())
    }

    /// The averaged weights as named tensors (the model's names, for `ema.safetensors`).
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>, ModelError> {
        let mut out = HashMap::new();
        for ((name, var), shadow) in self.vars.iter().zip(&self.shadow) {
            let t = match shadow {
                Shadow::Host(s) => {
                    let t = var.as_tensor();
                    Tensor::from_vec(s.clone(), t.shape().clone(), t.device())?
                }
                Shadow::Device(t) => t.clone(),
            };
            out.insert(name.clone(), t);
        }
        Ok(out)
    }

    /// Restores an average written by [`Ema::tensors`] and its update count.
    pub fn load(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        updates: u64,
    ) -> Result<(), OptimStateError> {
        let mut shadow = Vec::with_capacity(self.vars.len());
        for (name, var) in &self.vars {
            let key = format!("ema.{name}");
            let x = saved_tensor(tensors.get(name), &key, var)?;
            shadow.push(Self::shadow_of(x).map_err(|e| OptimStateError::Unreadable {
                key,
                message: e.to_string(),
            })?);
        }
        self.shadow = shadow;
        self.updates = updates;
        Ok(())
    }
}
