//! The batch the SAT policy consumes, and its assembly from decoded samples (padding to the batch's largest
//! D_a, the FPS prefix of the clouds, normalization).
//!
//! Every array is flat, row-major (C order), with the shape written beside it: B = samples in the batch,
//! D = [`Batch::max_joints`] (the largest D_a in the batch), T = horizon, T_o = observation frames,
//! M = points per frame kept.

use std::sync::Arc;

use super::block::DecodedBlock;
use super::error::LoaderError;
use super::normalize::Normalizer;

/// A padded batch of samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    /// B.
    pub size: usize,
    /// D: the largest D_a in the batch (shorter samples are padded with zeros and token_mask false).
    pub max_joints: usize,
    /// T.
    pub horizon: usize,
    /// T_o.
    pub obs_horizon: usize,
    /// M: points per frame (the first M of the N stored, itself an FPS subsample).
    pub points_per_frame: usize,
    /// `[B, D, T]` f32: joint trajectories (normalized when the loader normalizes).
    pub actions: Vec<f32>,
    /// `[B, D]` bool: true for real joint tokens.
    pub token_mask: Vec<bool>,
    /// `[B, D, 3]` i64: the codebook triplet (e, f, r) of each token; 0 on padding.
    pub ids: Vec<i64>,
    /// `[B, D]` i64: each token's joint index in its embodiment (what the normalization is keyed by); 0 on
    /// padding.
    pub joint_index: Vec<i64>,
    /// `[B, T]` bool: true for real steps, false for steps padded past the end of an episode.
    pub action_mask: Vec<bool>,
    /// `[B, D]` f32: joint positions at the anchor frame (normalized when the loader normalizes).
    pub state: Vec<f32>,
    /// `[B, T_o, M, 3]` f32: point clouds, oldest frame first, metres; zeros for a frame without a cloud.
    pub points: Vec<f32>,
    /// `[B, T_o, M, 3]` u8: RGB aligned with `points`, when the loader was asked for colours (zeros where a
    /// sample has none).
    pub colors: Option<Vec<u8>>,
    /// `[B, T_o]` i32: real points per frame, at most M (0 = no cloud).
    pub point_counts: Vec<i32>,
    /// `[B]`: the instruction (`None` without one).
    pub instruction: Vec<Option<Arc<str>>>,
    /// `[B]` i64: dataset-stable instruction id (`block::instruction_id`: SHA-256 prefix), -1 without one.
    pub instruction_id: Vec<i64>,
    /// `[B]` i64: codebook embodiment id.
    pub embodiment: Vec<i64>,
    /// `[B]` u8: 0 human, 1 robot, 2 sim.
    pub domain: Vec<u8>,
    /// `[B]` i64: the sample's `sample_id` in its dataset.
    pub sample_id: Vec<i64>,
    /// `[B]` i64: index of the sample's dataset in the loader's inputs.
    pub dataset: Vec<i64>,
}

/// One sample to put in a batch.
pub(crate) struct Pick {
    pub block: Arc<DecodedBlock>,
    pub row: usize,
    pub dataset: u16,
}

/// Shapes and options of assembly.
pub(crate) struct Assembly<'a> {
    pub horizon: usize,
    pub obs_horizon: usize,
    pub n: usize,
    pub m: usize,
    pub colors: bool,
    /// Per dataset: its normalizer, when normalizing.
    pub normalizers: Option<&'a [Arc<Normalizer>]>,
}

impl Assembly<'_> {
    /// Builds the batch of `picks`.
    pub(crate) fn build(&self, picks: &[Pick]) -> Result<Batch, LoaderError> {
        let b = picks.len();
        let d = picks
            .iter()
            .map(|p| p.block.joints[p.row] as usize)
            .max()
            .unwrap_or(0);
        let (t, to, m, n) = (self.horizon, self.obs_horizon, self.m, self.n);
        let mut out = Batch {
            size: b,
            max_joints: d,
            horizon: t,
            obs_horizon: to,
            points_per_frame: m,
            // Filled in order below, tokens then padding (no zeroing pass first).
            actions: Vec::with_capacity(b * d * t),
            token_mask: vec![false; b * d],
            ids: vec![0; b * d * 3],
            joint_index: vec![0; b * d],
            action_mask: vec![false; b * t],
            state: vec![0.0; b * d],
            // Filled in order below, sample after sample (no zeroing pass over the largest array first).
            points: Vec::with_capacity(b * to * m * 3),
            colors: self.colors.then(|| Vec::with_capacity(b * to * m * 3)),
            point_counts: vec![0; b * to],
            instruction: Vec::with_capacity(b),
            instruction_id: Vec::with_capacity(b),
            embodiment: Vec::with_capacity(b),
            domain: Vec::with_capacity(b),
            sample_id: Vec::with_capacity(b),
            dataset: Vec::with_capacity(b),
        };
        for (i, p) in picks.iter().enumerate() {
            let (blk, r) = (&*p.block, p.row);
            let dj = blk.joints[r] as usize;
            let e = blk.embodiment[r];
            let joints = blk.joint_index.row(r);
            let (func, rot) = (blk.function.row(r), blk.rotation.row(r));
            let acts = blk.actions.row(r);
            let state = blk.state.row(r);
            let norm = self.normalizers.map(|n| &*n[p.dataset as usize]);
            for k in 0..dj {
                let tok = i * d + k;
                out.token_mask[tok] = true;
                out.joint_index[tok] = i64::from(joints[k]);
                out.ids[tok * 3] = i64::from(e);
                out.ids[tok * 3 + 1] = i64::from(func[k]);
                out.ids[tok * 3 + 2] = i64::from(rot[k]);
                let src = &acts[k * t..(k + 1) * t];
                match norm {
                    Some(nz) => {
                        let a = nz.action(e, joints[k])?;
                        out.actions.extend(src.iter().map(|&x| a.apply(x)));
                        out.state[tok] = nz.state(e, joints[k])?.apply(state[k]);
                    }
                    None => {
                        out.actions.extend_from_slice(src);
                        out.state[tok] = state[k];
                    }
                }
            }
            out.actions.resize(out.actions.len() + (d - dj) * t, 0.0);
            for s in 0..t {
                out.action_mask[i * t + s] = blk.action_mask.value(r * t + s);
            }
            let frame = m * 3;
            match blk.points_row(r) {
                Some(bytes) => {
                    let counts = blk.counts_row(r, to);
                    for f in 0..to {
                        out.point_counts[i * to + f] =
                            counts.get(f).map_or(0, |&c| (c as usize).min(m) as i32);
                        extend_f32_le(&mut out.points, &bytes[f * n * 12..f * n * 12 + m * 12]);
                    }
                }
                None => out.points.resize(out.points.len() + to * frame, 0.0),
            }
            if let Some(colors) = out.colors.as_mut() {
                match (blk.points_row(r), blk.colors_row(r)) {
                    (Some(_), Some(rgb)) => {
                        for f in 0..to {
                            colors.extend_from_slice(&rgb[f * n * 3..f * n * 3 + m * 3]);
                        }
                    }
                    _ => colors.resize(colors.len() + to * frame, 0),
                }
            }
            match blk.instruction[r] {
                Some(k) => {
                    let (text, id) = &blk.instructions[k as usize];
                    out.instruction.push(Some(text.clone()));
                    out.instruction_id.push(*id);
                }
                None => {
                    out.instruction.push(None);
                    out.instruction_id.push(-1);
                }
            }
            out.embodiment.push(i64::from(e));
            out.domain.push(blk.domain[r]);
            out.sample_id.push(blk.sample_id[r] as i64);
            out.dataset.push(i64::from(p.dataset));
        }
        Ok(out)
    }
}

/// Appends little-endian f32 bytes to `out` as f32 values.
fn extend_f32_le(out: &mut Vec<f32>, src: &[u8]) {
    #[cfg(target_endian = "little")]
    {
        let n = src.len() / 4;
        out.reserve(n);
        // SAFETY: `reserve` leaves room for `n` more values after `len`; the source holds `4 n` bytes and
        // does not overlap the vector's spare capacity; every bit pattern is a valid f32, and on a
        // little-endian target the stored bytes are already in native order. `set_len` then covers only
        // the values just written.
        unsafe {
            let dst = out.as_mut_ptr().add(out.len()).cast::<u8>();
            std::ptr::copy_nonoverlapping(src.as_ptr(), dst, n * 4);
            out.set_len(out.len() + n);
        }
    }
    #[cfg(not(target_endian = "little"))]
    out.extend(
        src.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
    );
}
