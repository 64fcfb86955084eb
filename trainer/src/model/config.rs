//! The model's hyper-parameters (`[model]` of a `trainer/configs/*.toml` file).

use serde::{Deserialize, Serialize};

use super::ModelError;

/// Shape and size of a Structural Action Transformer.
///
/// Sizes the paper gives are cited where used; the rest are this crate's choices (trainer/README.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SatConfig {
    /// d_feat: width of an observation token and of an action token before the transformer.
    pub d_feat: usize,
    /// Transformer width as a multiple of d_feat.
    pub width_mult: usize,
    /// DiT blocks.
    pub depth: usize,
    /// Attention heads (must divide the width).
    pub heads: usize,
    /// MLP hidden width as a multiple of the transformer width.
    pub mlp_ratio: usize,
    /// Width of the conditioning vector c (the flow-time embedding) that feeds every adaLN-Zero modulation.
    pub cond_dim: usize,
    /// Sinusoidal frequencies of the flow-time embedding (its input width).
    pub time_freqs: usize,
    /// M: FPS group centres (local tokens) per cloud.
    pub groups: usize,
    /// K: points per kNN group.
    pub group_size: usize,
    /// Points of each cloud the model reads (the FPS prefix; at most the dataset's N).
    pub points: usize,
    /// Hidden widths of the shared PointNet (point-wise MLP before the max-pool), also used by the global one.
    pub pointnet: Vec<usize>,
    /// Hidden width of the centre-coordinate MLP (positional embedding).
    pub centre_hidden: usize,
    /// Hidden width of the shared action MLP T -> d_feat.
    pub action_hidden: usize,
    /// T: action horizon (steps per joint trajectory).
    pub horizon: usize,
    /// T_o: observation frames.
    pub obs_horizon: usize,
    /// Rows of the e (embodiment) table.
    pub embodiments: usize,
    /// Rows of the f (function) table.
    pub functions: usize,
    /// Rows of the r (rotation) table.
    pub rotations: usize,
    /// Rows of the offline instruction table (instruction ids must be below it).
    pub instructions: usize,
    /// Most T5 tokens kept per instruction.
    #[serde(default = "default_language_tokens")]
    pub language_tokens: usize,
    /// What the flow models: the normalized chunk itself (`absolute`, the default) or the chunk minus the
    /// anchor position in the action's normalization (`relative`), so "hold the current state" is A_1 = 0.
    #[serde(default)]
    pub action_target: ActionTarget,
    /// Activation of the PointNets' point-wise layers (`relu` as in PointNet, or `gelu`).
    #[serde(default)]
    pub pointnet_activation: Activation,
    /// What the network's head outputs: the velocity itself (`velocity`, the default), the velocity plus
    /// A_tau (`skip`: v = head - A_tau, so at tau = 0 the head outputs the chunk and one Euler step returns
    /// it), or the clean chunk (`sample`: v = (head - A_tau) / (1 - tau)); the loss is the velocity MSE
    /// in every case.
    #[serde(default)]
    pub prediction: Prediction,
}

/// The head's output (the paper does not say; trainer/README.md).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The head outputs the velocity A_1 - A_0.
    #[default]
    Velocity,
    /// The head outputs v + A_tau (v = head - A_tau): the noisy input skips the network, so the network
    /// never has to carry the noise through the d_feat-wide action tokens to cancel it (exact at tau = 0
    /// only: at tau > 0 the head must output (A_1 - tau A_tau) / (1 - tau), the noisy input scaled).
    Skip,
    /// The head outputs the clean chunk A_1 (x-prediction: DP3's `prediction_type = "sample"`; Li & He
    /// 2025, "Back to Basics: Let Denoising Generative Models Denoise"): v = (head - A_tau) / (1 - tau), so
    /// the network never carries the noise at any tau and every Euler step moves toward its estimate of
    /// the chunk. 1 - tau is clamped at [`SAMPLE_MIN_1_MINUS_TAU`] in the loss and the sampler (JiT's
    /// clamp): for tau above 0.95 the velocity MSE is down-weighted by ((1 - tau) / 0.05)^2.
    Sample,
}

/// The clamp of 1 - tau of [`Prediction::Sample`] (JiT's 0.05).
pub const SAMPLE_MIN_1_MINUS_TAU: f64 = 0.05;

/// The distribution of the flow time tau in training (the paper does not say; trainer/README.md).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TauDistribution {
    /// tau ~ U[0, 1).
    #[default]
    Uniform,
    /// pi0's schedule (Black et al. 2024: a beta distribution that emphasizes the noisier times). pi0's
    /// flow time, 1 at the noise, is 0.999 b + 0.001 with b ~ Beta(1.5, 1); here tau = 1 - that =
    /// 0.999 (1 - b), in [0, 0.999) with density 1.5 sqrt(1 - tau / 0.999) / 0.999, highest at the noise.
    Beta,
}

impl TauDistribution {
    /// One flow time from `rng`.
    pub fn draw(&self, rng: &mut super::Rng) -> f32 {
        match self {
            TauDistribution::Uniform => rng.uniform() as f32,
            TauDistribution::Beta => {
                // Beta(1.5, 1) by inversion: its CDF is u^1.5.
                let u = rng.uniform().powf(1.0 / 1.5);
                (0.999 * (1.0 - u)) as f32
            }
        }
    }
}

/// The flow's target chunk (the paper does not say; trainer/README.md).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionTarget {
    /// A_1 = the normalized chunk.
    #[default]
    Absolute,
    /// A_1 = the normalized chunk minus the anchor position (in the action's normalization), per joint and
    /// step; the sampler adds the position back.
    Relative,
}

/// An MLP activation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// GELU (tanh approximation).
    #[default]
    Gelu,
    /// ReLU.
    Relu,
}

fn default_language_tokens() -> usize {
    32
}

impl SatConfig {
    /// Transformer width.
    pub fn width(&self) -> usize {
        self.d_feat * self.width_mult
    }

    /// Feature width of one frame's share of a token (d_feat / T_o).
    pub fn frame_feat(&self) -> usize {
        self.d_feat / self.obs_horizon.max(1)
    }

    /// Checks that the sizes fit together.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field: &str, expected: String| {
            Err(ModelError::Config {
                field: field.into(),
                expected,
            })
        };
        if self.d_feat == 0 || self.width_mult == 0 || self.depth == 0 {
            return bad("d_feat/width_mult/depth", "positive values".into());
        }
        if self.obs_horizon == 0 || !self.d_feat.is_multiple_of(self.obs_horizon) {
            return bad(
                "obs_horizon",
                format!("a positive divisor of d_feat = {}", self.d_feat),
            );
        }
        if self.heads == 0 || !self.width().is_multiple_of(self.heads) {
            return bad(
                "heads",
                format!("a positive divisor of the width {}", self.width()),
            );
        }
        if self.groups == 0 || self.group_size == 0 || self.points < self.groups {
            return bad(
                "groups/group_size/points",
                "groups > 0, group_size > 0, points >= groups".into(),
            );
        }
        if self.group_size > self.points {
            return bad("group_size", format!("at most points = {}", self.points));
        }
        if self.pointnet.is_empty() || self.horizon == 0 || self.time_freqs < 2 {
            return bad(
                "pointnet/horizon/time_freqs",
                "a non-empty PointNet, T > 0, at least 2 frequencies".into(),
            );
        }
        if self.embodiments == 0
            || self.functions == 0
            || self.rotations == 0
            || self.instructions == 0
        {
            return bad(
                "embodiments/functions/rotations/instructions",
                "positive table sizes".into(),
            );
        }
        Ok(())
    }
}
