//! The Structural Action Transformer: tokenizers + DiT + velocity head, the flow-matching loss and the
//! Euler sampler.

use std::path::Path;

use candle_core::{D, DType, Device, Tensor};
use candle_nn::{Module, VarBuilder, VarMap};

use super::action::ActionTokenizer;
use super::config::{ActionTarget, Activation, Prediction, SAMPLE_MIN_1_MINUS_TAU, SatConfig};
use super::dit::{Block, attention_bias};
use super::fused::layer_norm_modulate;
use super::language::Language;
use super::nn::{Linear, Mlp, init_vars, linear};
use super::point::PointTokenizer;
use super::rng::Rng;
use super::{ModelBatch, ModelError};

/// The policy: v_theta(A_tau, tau | observation, instruction, codebook tags).
pub struct Sat {
    /// Its configuration.
    pub cfg: SatConfig,
    /// The trainable parameters (a frozen T5 encoder is not among them).
    pub varmap: VarMap,
    device: Device,
    points: PointTokenizer,
    obs_proj: Linear,
    language: Language,
    actions: ActionTokenizer,
    act_proj: Linear,
    time: Mlp,
    blocks: Vec<Block>,
    final_ada: Linear,
    final_hidden: Linear,
    final_out: Linear,
}

impl std::fmt::Debug for Sat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Sat(d_feat {}, depth {}, {:?})",
            self.cfg.d_feat, self.cfg.depth, self.language
        )
    }
}

/// What [`Sat::observe`] computes once per batch: the observation tokens and the attention mask.
#[derive(Debug, Clone)]
pub struct Observation {
    /// [B, 1 + M + L, width]: the point tokens then the language tokens, projected to the width.
    pub tokens: Tensor,
    /// [B, 1, S, S]: the additive attention mask over the observation and action tokens.
    pub bias: Tensor,
}

/// The flow-matching loss of a batch.
#[derive(Debug, Clone)]
pub struct FlowLoss {
    /// Masked MSE over every real (token, step) of the batch (differentiable scalar).
    pub loss: Tensor,
    /// [B]: each sample's masked MSE over its own real elements.
    pub per_sample: Tensor,
}

impl Sat {
    /// A freshly initialised model (seeded); with `t5`, the language tokens come from that T5 directory.
    pub fn new(
        cfg: &SatConfig,
        t5: Option<&Path>,
        device: &Device,
        seed: u64,
    ) -> Result<Sat, ModelError> {
        let sat = Sat::build(cfg, t5, device)?;
        init_vars(&sat.varmap, seed)?;
        Ok(sat)
    }

    /// The model with every parameter 0 (no initialisation): for counting parameters and for loading weights
    /// that overwrite every variable.
    pub fn build(cfg: &SatConfig, t5: Option<&Path>, device: &Device) -> Result<Sat, ModelError> {
        cfg.validate()?;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
        let (d, w, c) = (cfg.d_feat, cfg.width(), cfg.cond_dim);
        let language = match t5 {
            Some(dir) => Language::t5(cfg, dir, vb.pp("language"), device)?,
            None => Language::table(cfg, vb.pp("language"))?,
        };
        let sat = Sat {
            points: PointTokenizer::new(cfg, vb.pp("points"))?,
            obs_proj: linear(d, w, vb.pp("obs_proj"))?,
            language,
            actions: ActionTokenizer::new(cfg, vb.pp("actions"))?,
            act_proj: linear(d, w, vb.pp("act_proj"))?,
            time: Mlp::new(&[cfg.time_freqs, c, c], vb.pp("time"))?,
            blocks: (0..cfg.depth)
                .map(|i| Block::new(cfg, vb.pp(format!("blocks.{i:02}"))))
                .collect::<Result<_, _>>()?,
            final_ada: linear(c, 2 * w, vb.pp("final.ada"))?,
            final_hidden: linear(w, w, vb.pp("final.hidden"))?,
            final_out: linear(w, cfg.horizon, vb.pp("final.out"))?,
            cfg: cfg.clone(),
            varmap,
            device: device.clone(),
        };
        Ok(sat)
    }

    /// The language encoder.
    pub fn language(&self) -> &Language {
        &self.language
    }

    /// The device the model lives on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Trainable parameters (excluding a frozen T5 encoder).
    pub fn parameter_count(&self) -> usize {
        self.varmap.all_vars().iter().map(|v| v.elem_count()).sum()
    }

    /// Sinusoidal embedding of the flow times (DiT's timestep embedding, tau scaled by 1000).
    fn time_embedding(&self, tau: &[f32]) -> Result<Tensor, ModelError> {
        let half = self.cfg.time_freqs / 2;
        let mut v = Vec::with_capacity(tau.len() * 2 * half);
        for &t in tau {
            let t = t as f64 * 1000.0;
            let freqs = (0..half).map(|i| (-(10_000f64.ln()) * i as f64 / half as f64).exp());
            let args: Vec<f64> = freqs.map(|f| t * f).collect();
            v.extend(args.iter().map(|a| a.cos() as f32));
            v.extend(args.iter().map(|a| a.sin() as f32));
        }
        let e = Tensor::from_vec(v, (tau.len(), 2 * half), &self.device)?;
        Ok(if 2 * half < self.cfg.time_freqs {
            e.pad_with_zeros(1, 0, self.cfg.time_freqs - 2 * half)?
        } else {
            e
        })
    }

    /// The velocity field: `a_tau` [B, D_max, T] at flow times `tau` (one per sample) -> [B, D_max, T].
    /// `shuffle` turns on the training augmentation of the point tokenizer.
    pub fn velocity(
        &self,
        batch: &ModelBatch,
        a_tau: &Tensor,
        tau: &[f32],
        shuffle: Option<&mut Rng>,
    ) -> Result<Tensor, ModelError> {
        let obs = self.observe(batch, shuffle)?;
        self.velocity_given(&obs, batch, a_tau, tau)
    }

    /// The parts of the input that do not depend on A_tau or tau: the observation tokens (point cloud and
    /// language, projected to the width) and the attention mask. The sampler computes them once per
    /// chunk, not once per Euler step.
    pub fn observe(
        &self,
        batch: &ModelBatch,
        shuffle: Option<&mut Rng>,
    ) -> Result<Observation, ModelError> {
        let (b, dm, _) = batch.actions.dims3()?;
        let pts = self.points.forward(batch, shuffle)?;
        let obs = self.obs_proj.forward(&pts.tokens)?;
        let lang = self.language.forward(
            &batch.instruction_ids_host,
            &batch.instruction_ids,
            batch.instructions.as_deref(),
        )?;
        let n_pts = obs.dims()[1];
        let n_obs = n_pts + lang.len;
        let s = n_obs + dm;
        let mut valid = Vec::with_capacity(b * s);
        for i in 0..b {
            valid.extend(std::iter::repeat_n(pts.valid[i], n_pts));
            valid.extend_from_slice(&lang.valid[i * lang.len..(i + 1) * lang.len]);
            valid.extend_from_slice(&batch.token_mask_host[i * dm..(i + 1) * dm]);
        }
        Ok(Observation {
            tokens: Tensor::cat(&[&obs, &lang.tokens], 1)?,
            bias: attention_bias(&valid, b, s, n_obs, &self.device)?,
        })
    }

    /// The velocity field given the batch's [`Observation`] (from [`Sat::observe`] on the same batch).
    pub fn velocity_given(
        &self,
        observation: &Observation,
        batch: &ModelBatch,
        a_tau: &Tensor,
        tau: &[f32],
    ) -> Result<Tensor, ModelError> {
        let (_, dm, _) = a_tau.dims3()?;
        let n_obs = observation.tokens.dims()[1];
        let bias = &observation.bias;
        let act =
            self.act_proj
                .forward(&self.actions.forward(a_tau, &batch.ids, &batch.state)?)?;
        let c = self.time.forward(&self.time_embedding(tau)?)?.silu()?;
        let x = Tensor::cat(&[&observation.tokens, &act], 1)?;
        let (b, s, w) = x.dims3()?;
        // The blocks work on the rows [B * S, w].
        let mut x = x.reshape((b * s, w))?;
        for block in &self.blocks {
            x = block.forward(&x, &c, bias)?;
        }
        let x = x.reshape((b, s, w))?;
        let m = self.final_ada.forward(&c)?.chunk(2, D::Minus1)?;
        let h = layer_norm_modulate(&x.narrow(1, n_obs, dm)?, &m[0], &m[1], 1e-6)?;
        let out = self
            .final_out
            .forward(&self.final_hidden.forward_activated(&h, Activation::Gelu)?)?;
        Ok(match self.cfg.prediction {
            Prediction::Velocity => out,
            Prediction::Skip => (out - a_tau)?,
            Prediction::Sample => (out - a_tau)?.broadcast_div(&self.one_minus_tau(tau)?)?,
        })
    }

    /// [B, 1, 1]: max(1 - tau, [`SAMPLE_MIN_1_MINUS_TAU`]) per sample (the x-prediction's divisor).
    fn one_minus_tau(&self, tau: &[f32]) -> Result<Tensor, ModelError> {
        let v: Vec<f32> = tau
            .iter()
            .map(|&t| (1.0 - t as f64).max(SAMPLE_MIN_1_MINUS_TAU) as f32)
            .collect();
        Ok(Tensor::from_vec(v, (tau.len(), 1, 1), &self.device)?)
    }

    /// The flow's A_1 of a batch: the normalized chunks, minus the anchor position with a relative target.
    pub fn target_chunks(&self, batch: &ModelBatch) -> Result<Tensor, ModelError> {
        Ok(match self.cfg.action_target {
            ActionTarget::Absolute => batch.actions.clone(),
            ActionTarget::Relative => batch.actions.broadcast_sub(&batch.hold)?,
        })
    }

    /// Flow-matching loss with given noise A_0 ([B * D_max * T] values) and flow times tau ([B]):
    /// A_tau = (1 - tau) A_0 + tau A_1, target A_1 - A_0, MSE masked by action_mask x token_mask.
    /// A_1 is [`Sat::target_chunks`]. With [`Prediction::Sample`] the target is written
    /// (A_1 - A_tau) / max(1 - tau, 0.05), which is A_1 - A_0 up to tau = 0.95 and that scaled by
    /// (1 - tau) / 0.05 above (the clamp of the prediction's divisor, applied to both sides as JiT does).
    pub fn flow_loss(
        &self,
        batch: &ModelBatch,
        noise: &[f32],
        tau: &[f32],
        shuffle: Option<&mut Rng>,
    ) -> Result<FlowLoss, ModelError> {
        let (b, d, t) = batch.actions.dims3()?;
        let a0 = Tensor::from_vec(noise.to_vec(), (b, d, t), &self.device)?;
        let tt = Tensor::from_vec(tau.to_vec(), (b, 1, 1), &self.device)?;
        let a1 = &self.target_chunks(batch)?;
        let a_tau = (a0.broadcast_mul(&tt.affine(-1.0, 1.0)?)? + a1.broadcast_mul(&tt)?)?;
        let target = match self.cfg.prediction {
            Prediction::Sample => (a1 - &a_tau)?.broadcast_div(&self.one_minus_tau(tau)?)?,
            _ => (a1 - &a0)?,
        };
        let v = self.velocity(batch, &a_tau, tau, shuffle)?;
        let mask = batch.loss_mask()?;
        let err = ((v - target)?.sqr()? * &mask)?;
        let per_count = mask.sum((1, 2))?;
        let per_sample = err.sum((1, 2))?.broadcast_div(&per_count.maximum(1.0)?)?;
        let loss = err
            .sum_all()?
            .broadcast_div(&mask.sum_all()?.maximum(1.0)?)?;
        Ok(FlowLoss { loss, per_sample })
    }

    /// Euler integration of the velocity from tau = 0 (noise drawn from `rng`, scaled by `noise`) to 1 in
    /// `steps` steps (at least 1): the sampled normalized chunks [B, D_max, T] (with a relative target, the
    /// anchor position added back), padded tokens zeroed. `noise` 1 starts from the training distribution
    /// N(0, I); 0 starts every chunk at the noise mean, a deterministic sampler (the flow's image of 0).
    pub fn sample(
        &self,
        batch: &ModelBatch,
        steps: usize,
        noise: f32,
        rng: &mut Rng,
    ) -> Result<Tensor, ModelError> {
        let (b, d, t) = batch.actions.dims3()?;
        let steps = steps.max(1);
        let mut start = rng.normals(b * d * t);
        start.iter_mut().for_each(|x| *x *= noise);
        let mut a = Tensor::from_vec(start, (b, d, t), &self.device)?;
        let dt = 1.0 / steps as f64;
        let observation = self.observe(batch, None)?;
        for k in 0..steps {
            let tau = vec![(k as f64 * dt) as f32; b];
            let v = self.velocity_given(&observation, batch, &a, &tau)?;
            a = (a + (v * dt)?)?;
        }
        if self.cfg.action_target == ActionTarget::Relative {
            a = a.broadcast_add(&batch.hold)?;
        }
        Ok(a.broadcast_mul(&batch.token_mask.unsqueeze(2)?)?)
    }
}
