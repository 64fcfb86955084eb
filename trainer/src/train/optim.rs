//! AdamW with a checkpointable state, the warm-up + cosine learning-rate schedule and gradient clipping.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::model::ModelError;

/// Optimizer hyper-parameters (`[train]` of a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamWParams {
    /// beta_1.
    pub beta1: f64,
    /// beta_2.
    pub beta2: f64,
    /// epsilon.
    pub eps: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
}

impl Default for AdamWParams {
    /// The paper's optimizer settings: AdamW, beta = (0.9, 0.999), eps 1e-8, weight decay 0.01.
    fn default() -> Self {
        AdamWParams {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
        }
    }
}

/// AdamW over named variables (updated in name order, so runs are reproducible).
#[derive(Debug)]
pub struct AdamW {
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Updates done.
    pub t: u64,
    params: AdamWParams,
}

impl AdamW {
    /// A fresh optimizer over `vars` (sorted by name).
    pub fn new(vars: Vec<(String, Var)>, params: AdamWParams) -> Result<AdamW, ModelError> {
        let m = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<Result<Vec<_>, _>>()?;
        let v = m.clone();
        Ok(AdamW {
            vars,
            m,
            v,
            t: 0,
            params,
        })
    }

    /// The global L2 norm of the gradients, and the gradients scaled so that it is at most `max_norm`
    /// (no clipping when `max_norm` is 0).
    pub fn clip(
        &self,
        grads: &GradStore,
        max_norm: f64,
    ) -> Result<(f64, Vec<Option<Tensor>>), ModelError> {
        let gs: Vec<Option<Tensor>> = self
            .vars
            .iter()
            .map(|(_, v)| grads.get(v).cloned())
            .collect();
        let mut sq = 0f64;
        for g in gs.iter().flatten() {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
        let norm = sq.sqrt();
        if max_norm > 0.0 && norm > max_norm {
            let s = max_norm / (norm + 1e-6);
            let scaled = gs
                .into_iter()
                .map(|g| g.map(|g| g * s).transpose())
                .collect::<Result<Vec<_>, _>>()?;
            return Ok((norm, scaled));
        }
        Ok((norm, gs))
    }

    /// One update with learning rate `lr` from (clipped) gradients in the optimizer's variable order.
    pub fn step(&mut self, grads: &[Option<Tensor>], lr: f64) -> Result<(), ModelError> {
        self.t += 1;
        let p = &self.params;
        let bc1 = 1.0 - p.beta1.powi(self.t as i32);
        let bc2 = 1.0 - p.beta2.powi(self.t as i32);
        for (i, (_, var)) in self.vars.iter().enumerate() {
            let Some(g) = &grads[i] else { continue };
            let theta = var.as_tensor();
            if theta.device().is_cpu() && theta.dtype() == candle_core::DType::F32 {
                // One pass over the parameter, its moments and its gradient (the tensor ops below make
                // about fifteen, each a fresh tensor): the same update, element by element.
                let host = |t: &Tensor| t.flatten_all().and_then(|t| t.to_vec1::<f32>());
                let (mut x, mut m, mut v) = (host(theta)?, host(&self.m[i])?, host(&self.v[i])?);
                let g = host(g)?;
                let (b1, b2) = (p.beta1 as f32, p.beta2 as f32);
                let (c1, c2) = ((1.0 - p.beta1) as f32, (1.0 - p.beta2) as f32);
                let (bc1, bc2, eps) = (bc1 as f32, bc2 as f32, p.eps as f32);
                let (decay, lr32) = ((1.0 - lr * p.weight_decay) as f32, lr as f32);
                for k in 0..x.len() {
                    m[k] = m[k] * b1 + g[k] * c1;
                    v[k] = v[k] * b2 + g[k] * g[k] * c2;
                    let update = (m[k] / bc1) / ((v[k] / bc2).sqrt() + eps);
                    x[k] = x[k] * decay - update * lr32;
                }
                let (shape, dev) = (theta.shape().clone(), theta.device().clone());
                var.set(&Tensor::from_vec(x, shape.clone(), &dev)?)?;
                self.m[i] = Tensor::from_vec(m, shape.clone(), &dev)?;
                self.v[i] = Tensor::from_vec(v, shape, &dev)?;
                continue;
            }
            let m = ((&self.m[i] * p.beta1)? + (g * (1.0 - p.beta1))?)?;
            let v = ((&self.v[i] * p.beta2)? + (g.sqr()? * (1.0 - p.beta2))?)?;
            let mhat = (&m / bc1)?;
            let vhat = (&v / bc2)?;
            let decayed = (theta * (1.0 - lr * p.weight_decay))?;
            let update = (mhat / (vhat.sqrt()? + p.eps)?)?;
            var.set(&(decayed - (update * lr)?)?)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    /// The moments as named tensors (`m.NAME`, `v.NAME`), for a checkpoint.
    pub fn state_tensors(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (i, (name, _)) in self.vars.iter().enumerate() {
            out.insert(format!("m.{name}"), self.m[i].clone());
            out.insert(format!("v.{name}"), self.v[i].clone());
        }
        out
    }

    /// Restores the moments written by [`AdamW::state_tensors`] and the update count.
    pub fn load_state(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        t: u64,
    ) -> Result<(), OptimStateError> {
        for (i, (name, var)) in self.vars.iter().enumerate() {
            for (kind, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{kind}.{name}");
                *slot = saved_tensor(tensors.get(&key), &key, var)?.clone();
            }
        }
        self.t = t;
        Ok(())
    }
}

/// The saved tensor `key` of `var` (`found` in the file), when it is there and of the variable's shape.
pub(super) fn saved_tensor<'a>(
    found: Option<&'a Tensor>,
    key: &str,
    var: &Var,
) -> Result<&'a Tensor, OptimStateError> {
    let x = found.ok_or_else(|| OptimStateError::Missing { key: key.into() })?;
    if x.shape() != var.shape() {
        return Err(OptimStateError::Shape {
            key: key.into(),
            state: x.dims().to_vec(),
            model: var.dims().to_vec(),
        });
    }
    Ok(x)
}

/// Why saved optimizer moments or a saved moving average do not fit the model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OptimStateError {
    /// A saved tensor is missing.
    #[error("saved state lacks `{key}`")]
    Missing {
        /// The tensor (`m.NAME` or `v.NAME` of the moments, `ema.NAME` of the average).
        key: String,
    },
    /// A saved tensor's shape differs from its variable's.
    #[error("saved state `{key}` has shape {state:?}, the model {model:?}")]
    Shape {
        /// The tensor.
        key: String,
        /// Its dimensions.
        state: Vec<usize>,
        /// The variable's dimensions.
        model: Vec<usize>,
    },
    /// A saved tensor could not be read back.
    #[error("saved state `{key}`: {message}")]
    Unreadable {
        /// The tensor.
        key: String,
        /// Why.
        message: String,
    },
}

/// Learning rate after `step` updates: linear warm-up to `peak` over `warmup` steps, then a cosine decay
/// to `min` at `total` steps (constant `min` after).
pub fn learning_rate(step: u64, warmup: u64, total: u64, peak: f64, min: f64) -> f64 {
    if warmup > 0 && step < warmup {
        return peak * (step + 1) as f64 / warmup as f64;
    }
    let span = total.saturating_sub(warmup).max(1) as f64;
    let p = ((step - warmup.min(step)) as f64 / span).clamp(0.0, 1.0);
    min + 0.5 * (peak - min) * (1.0 + (std::f64::consts::PI * p).cos())
}
