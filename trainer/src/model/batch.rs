//! Model inputs: [`HostBatch`] (plain vectors, the fields of the loader's padded batches) and
//! [`ModelBatch`] (the same on a candle device).

use candle_core::{DType, Device, Tensor};

use super::ModelError;

/// A padded batch on the host, row-major, in normalized units (actions and state in [-1, 1]).
///
/// These are the fields of the streaming loader's batches (issue 11); `D_max` is the largest D_a in the
/// batch and shorter samples are padded with zeros and `token_mask` false.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HostBatch {
    /// B.
    pub batch_size: usize,
    /// D_max.
    pub d_max: usize,
    /// T.
    pub horizon: usize,
    /// T_o.
    pub obs_horizon: usize,
    /// Points per cloud in `points` (the FPS prefix the loader kept).
    pub points_per_cloud: usize,
    /// [B, D_max, T] normalized actions.
    pub actions: Vec<f32>,
    /// [B, D_max]: true for real joint tokens.
    pub token_mask: Vec<bool>,
    /// [B, D_max, 3]: (e, f, r) codebook ids of each token (0 for padding).
    pub ids: Vec<u16>,
    /// [B, T]: true for real steps.
    pub action_mask: Vec<bool>,
    /// [B, D_max] normalized joint state at the anchor frame (the `position` statistics).
    pub state: Vec<f32>,
    /// [B, D_max] the same anchor position in the *action's* normalization: what "hold the current state"
    /// predicts for every step, and the reference of a relative action target (0 on padding).
    pub hold: Vec<f32>,
    /// [B, T_o, M, 3] points in metres (zeros for an empty frame).
    pub points: Vec<f32>,
    /// [B, T_o] real points per frame (0: no cloud).
    pub point_counts: Vec<u32>,
    /// [B] instruction strings (for a T5 encoder).
    pub instruction: Vec<Option<String>>,
    /// [B] dataset-stable instruction ids (for the offline table; 0 = none).
    pub instruction_id: Vec<u32>,
    /// [B] codebook embodiment ids.
    pub embodiment: Vec<u16>,
    /// [B] domains (`human`, `robot`, `sim`).
    pub domain: Vec<String>,
    /// [B] sample ids.
    pub sample_id: Vec<u64>,
}

impl HostBatch {
    /// Checks that every field has the length its shape implies.
    pub fn check(&self) -> Result<(), ModelError> {
        let (b, d, t) = (self.batch_size, self.d_max, self.horizon);
        let (to, m) = (self.obs_horizon, self.points_per_cloud);
        let fields = [
            ("actions", self.actions.len(), b * d * t),
            ("token_mask", self.token_mask.len(), b * d),
            ("ids", self.ids.len(), b * d * 3),
            ("action_mask", self.action_mask.len(), b * t),
            ("state", self.state.len(), b * d),
            ("hold", self.hold.len(), b * d),
            ("points", self.points.len(), b * to * m * 3),
            ("point_counts", self.point_counts.len(), b * to),
            ("instruction", self.instruction.len(), b),
            ("instruction_id", self.instruction_id.len(), b),
        ];
        for (field, got, want) in fields {
            if got != want {
                return Err(ModelError::Batch {
                    field: field.into(),
                    expected: format!("{want} values for B={b}, D_max={d}, T={t}, T_o={to}, M={m}"),
                    got: got.to_string(),
                });
            }
        }
        if b == 0 {
            return Err(ModelError::Batch {
                field: "batch_size".into(),
                expected: "at least one sample".into(),
                got: "0".into(),
            });
        }
        Ok(())
    }

    /// The rows `rows` of this batch as a new batch, re-padded to their own largest D_a.
    pub fn select(&self, rows: &[usize]) -> HostBatch {
        let (d, t, to, m) = (
            self.d_max,
            self.horizon,
            self.obs_horizon,
            self.points_per_cloud,
        );
        let d_new = rows
            .iter()
            .map(|&r| {
                self.token_mask[r * d..(r + 1) * d]
                    .iter()
                    .filter(|&&v| v)
                    .count()
            })
            .max()
            .unwrap_or(0)
            .max(1);
        let mut out = HostBatch {
            batch_size: rows.len(),
            d_max: d_new,
            horizon: t,
            obs_horizon: to,
            points_per_cloud: m,
            ..HostBatch::default()
        };
        for &r in rows {
            for j in 0..d_new {
                let real = j < d;
                out.actions.extend_from_slice(&if real {
                    self.actions[(r * d + j) * t..(r * d + j + 1) * t].to_vec()
                } else {
                    vec![0.0; t]
                });
                out.token_mask.push(real && self.token_mask[r * d + j]);
                for k in 0..3 {
                    out.ids.push(if real {
                        self.ids[(r * d + j) * 3 + k]
                    } else {
                        0
                    });
                }
                out.state
                    .push(if real { self.state[r * d + j] } else { 0.0 });
                out.hold.push(if real { self.hold[r * d + j] } else { 0.0 });
            }
            out.action_mask
                .extend_from_slice(&self.action_mask[r * t..(r + 1) * t]);
            out.points
                .extend_from_slice(&self.points[r * to * m * 3..(r + 1) * to * m * 3]);
            out.point_counts
                .extend_from_slice(&self.point_counts[r * to..(r + 1) * to]);
            out.instruction.push(self.instruction[r].clone());
            out.instruction_id.push(self.instruction_id[r]);
            if let Some(e) = self.embodiment.get(r) {
                out.embodiment.push(*e);
            }
            if let Some(e) = self.domain.get(r) {
                out.domain.push(e.clone());
            }
            if let Some(e) = self.sample_id.get(r) {
                out.sample_id.push(*e);
            }
        }
        out
    }
}

/// A batch on a candle device, the model's input.
#[derive(Debug, Clone)]
pub struct ModelBatch {
    /// [B, D_max, T] f32 normalized actions (A_1).
    pub actions: Tensor,
    /// [B, D_max] f32, 1 for real tokens.
    pub token_mask: Tensor,
    /// [B, D_max, 3] u32 (e, f, r).
    pub ids: Tensor,
    /// [B, T] f32, 1 for real steps.
    pub action_mask: Tensor,
    /// [B, D_max] f32 normalized state.
    pub state: Tensor,
    /// [B, D_max, 1] f32 anchor position in the action's normalization, 0 on padded tokens.
    pub hold: Tensor,
    /// [B, T_o, M, 3] f32 points.
    pub points: Tensor,
    /// [B, T_o] u32 point counts.
    pub point_counts: Tensor,
    /// [B] u32 instruction ids.
    pub instruction_ids: Tensor,
    /// Instruction strings, when the language model needs them.
    pub instructions: Option<Vec<Option<String>>>,
    /// Host copy of the token mask (the attention mask is built from it).
    pub token_mask_host: Vec<bool>,
    /// Host copy of the point counts.
    pub point_counts_host: Vec<u32>,
    /// Host copy of the instruction ids.
    pub instruction_ids_host: Vec<u32>,
}

impl ModelBatch {
    /// B.
    pub fn batch_size(&self) -> usize {
        self.token_mask_host.len() / self.d_max().max(1)
    }

    /// D_max.
    pub fn d_max(&self) -> usize {
        self.actions.dims().get(1).copied().unwrap_or(0)
    }

    /// Moves a host batch onto `device`, keeping the first `points` points of every cloud (the FPS prefix).
    pub fn from_host(
        host: &HostBatch,
        points: usize,
        device: &Device,
    ) -> Result<ModelBatch, ModelError> {
        host.check()?;
        let (b, d, t, to, n) = (
            host.batch_size,
            host.d_max,
            host.horizon,
            host.obs_horizon,
            host.points_per_cloud,
        );
        if n < points {
            return Err(ModelError::Batch {
                field: "points".into(),
                expected: format!("at least {points} points per cloud (the model's `points`)"),
                got: n.to_string(),
            });
        }
        let pts: Vec<f32> = if n == points {
            host.points.clone()
        } else {
            host.points
                .chunks_exact(n * 3)
                .flat_map(|c| c[..points * 3].iter().copied())
                .collect()
        };
        let f = |v: &[bool]| {
            v.iter()
                .map(|&x| if x { 1f32 } else { 0.0 })
                .collect::<Vec<f32>>()
        };
        let ids: Vec<u32> = host.ids.iter().map(|&v| v as u32).collect();
        Ok(ModelBatch {
            actions: Tensor::from_vec(host.actions.clone(), (b, d, t), device)?,
            token_mask: Tensor::from_vec(f(&host.token_mask), (b, d), device)?,
            ids: Tensor::from_vec(ids, (b, d, 3), device)?,
            action_mask: Tensor::from_vec(f(&host.action_mask), (b, t), device)?,
            state: Tensor::from_vec(host.state.clone(), (b, d), device)?,
            hold: Tensor::from_vec(
                host.hold
                    .iter()
                    .zip(&host.token_mask)
                    .map(|(&h, &m)| if m { h } else { 0.0 })
                    .collect::<Vec<f32>>(),
                (b, d, 1),
                device,
            )?,
            points: Tensor::from_vec(pts, (b, to, points, 3), device)?,
            point_counts: Tensor::from_vec(host.point_counts.clone(), (b, to), device)?,
            instruction_ids: Tensor::from_vec(host.instruction_id.clone(), b, device)?,
            instructions: Some(host.instruction.clone()),
            token_mask_host: host.token_mask.clone(),
            point_counts_host: host.point_counts.clone(),
            instruction_ids_host: host.instruction_id.clone(),
        })
    }

    /// The element mask of the flow loss, action_mask x token_mask: [B, D_max, T] f32.
    pub fn loss_mask(&self) -> Result<Tensor, ModelError> {
        let (b, d, t) = self.actions.dims3()?;
        Ok(self
            .token_mask
            .reshape((b, d, 1))?
            .broadcast_mul(&self.action_mask.reshape((b, 1, t))?)?
            .to_dtype(DType::F32)?)
    }
}

/// Stacks single samples (or batches) into one batch padded to the largest D_a.
pub fn stack(parts: &[&HostBatch]) -> Result<HostBatch, ModelError> {
    let first = parts.first().ok_or(ModelError::Batch {
        field: "batch_size".into(),
        expected: "at least one sample".into(),
        got: "0".into(),
    })?;
    let (t, to, m) = (first.horizon, first.obs_horizon, first.points_per_cloud);
    let d_max = parts.iter().map(|p| p.d_max).max().unwrap_or(1);
    let mut out = HostBatch {
        d_max,
        horizon: t,
        obs_horizon: to,
        points_per_cloud: m,
        ..HostBatch::default()
    };
    for p in parts {
        p.check()?;
        if (p.horizon, p.obs_horizon, p.points_per_cloud) != (t, to, m) {
            return Err(ModelError::Batch {
                field: "horizon/obs_horizon/points".into(),
                expected: format!("T={t}, T_o={to}, M={m} like the first part"),
                got: format!(
                    "T={}, T_o={}, M={}",
                    p.horizon, p.obs_horizon, p.points_per_cloud
                ),
            });
        }
        let d = p.d_max;
        for r in 0..p.batch_size {
            for j in 0..d_max {
                if j < d {
                    let k = r * d + j;
                    out.actions
                        .extend_from_slice(&p.actions[k * t..(k + 1) * t]);
                    out.token_mask.push(p.token_mask[k]);
                    out.ids.extend_from_slice(&p.ids[k * 3..k * 3 + 3]);
                    out.state.push(p.state[k]);
                    out.hold.push(p.hold[k]);
                } else {
                    out.actions.extend(std::iter::repeat_n(0.0, t));
                    out.token_mask.push(false);
                    out.ids.extend([0, 0, 0]);
                    out.state.push(0.0);
                    out.hold.push(0.0);
                }
            }
        }
        out.action_mask.extend_from_slice(&p.action_mask);
        out.points.extend_from_slice(&p.points);
        out.point_counts.extend_from_slice(&p.point_counts);
        out.instruction.extend(p.instruction.iter().cloned());
        out.instruction_id.extend_from_slice(&p.instruction_id);
        out.embodiment.extend_from_slice(&p.embodiment);
        out.domain.extend(p.domain.iter().cloned());
        out.sample_id.extend_from_slice(&p.sample_id);
        out.batch_size += p.batch_size;
    }
    Ok(out)
}
