//! Normalization of actions and states with `stats/normalization.json` (`schemas/normalization-v1.md`).
//!
//! Each (embodiment, joint) gets an affine map `y = (x - center) * scale`, computed in f64:
//! - [`NormalizationMode::Quantile`] (default): q01 -> -1, q99 -> +1;
//! - [`NormalizationMode::MinMax`]: min -> -1, max -> +1;
//! - [`NormalizationMode::MeanStd`]: `(x - mean) / std`.
//!
//! Values outside the range are not clipped (clipping has no inverse). A joint whose range is empty (or
//! std = 0) gets scale 1, so it is shifted to 0 and still invertible. [`Normalizer::denormalize`] is the
//! inverse map: `x = y / scale + center`, exact up to the f32 rounding of y (a relative error of at most a
//! few units in the last place of x; the loader's tests check 4 ulp).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::LoaderError;

/// The `format` of a normalization file.
pub const NORMALIZATION_FORMAT: &str = "satdata-normalization";

/// Which statistics map a joint to [-1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalizationMode {
    /// q01 -> -1, q99 -> 1 (the default).
    #[default]
    Quantile,
    /// min -> -1, max -> 1.
    MinMax,
    /// (x - mean) / std.
    MeanStd,
}

/// A normalization mode name that is not one of the modes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`, expected quantile, min_max or mean_std")]
pub struct UnknownMode(pub String);

impl std::str::FromStr for NormalizationMode {
    type Err = UnknownMode;
    fn from_str(s: &str) -> Result<Self, UnknownMode> {
        match s {
            "quantile" | "q01_q99" => Ok(NormalizationMode::Quantile),
            "min_max" | "minmax" => Ok(NormalizationMode::MinMax),
            "mean_std" | "meanstd" => Ok(NormalizationMode::MeanStd),
            other => Err(UnknownMode(other.to_string())),
        }
    }
}

#[derive(Deserialize)]
struct File {
    format: String,
    version: u32,
    embodiments: Vec<EmbodimentStats>,
}

#[derive(Deserialize)]
struct EmbodimentStats {
    id: u16,
    joints: Vec<JointStats>,
}

#[derive(Deserialize)]
struct JointStats {
    index: u16,
    position: Option<Block>,
    action: Option<Block>,
}

#[derive(Deserialize, Clone, Copy)]
struct Block {
    min: f64,
    max: f64,
    mean: f64,
    std: f64,
    q01: f64,
    q99: f64,
}

/// One affine map `y = (x - center) * scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    /// Subtracted first.
    pub center: f64,
    /// Then multiplied.
    pub scale: f64,
}

impl Affine {
    fn from_block(b: &Block, mode: NormalizationMode) -> Affine {
        let (center, half) = match mode {
            NormalizationMode::Quantile => ((b.q01 + b.q99) / 2.0, (b.q99 - b.q01) / 2.0),
            NormalizationMode::MinMax => ((b.min + b.max) / 2.0, (b.max - b.min) / 2.0),
            NormalizationMode::MeanStd => (b.mean, b.std),
        };
        let scale = if half.is_finite() && half > 1e-12 {
            1.0 / half
        } else {
            1.0
        };
        Affine { center, scale }
    }
    /// Forward map.
    #[inline]
    pub fn apply(&self, x: f32) -> f32 {
        ((f64::from(x) - self.center) * self.scale) as f32
    }
    /// Inverse map.
    #[inline]
    pub fn invert(&self, y: f32) -> f32 {
        (f64::from(y) / self.scale + self.center) as f32
    }
}

/// The maps of one statistics file: per (embodiment id, joint index), for states and for actions.
#[derive(Debug, Clone, Default)]
pub struct Normalizer {
    /// The file it came from.
    pub path: PathBuf,
    /// Per `key(embodiment, joint)`, sorted: a binary search per token is cheaper than hashing the pair,
    /// and the tables take memory in proportion to the file.
    state: Vec<(u32, Affine)>,
    action: Vec<(u32, Affine)>,
}

/// The sort key of (embodiment, joint).
fn key(embodiment: u16, joint: u16) -> u32 {
    (u32::from(embodiment) << 16) | u32::from(joint)
}

/// The map of `k` in a sorted table.
fn find(table: &[(u32, Affine)], k: u32) -> Option<&Affine> {
    table
        .binary_search_by_key(&k, |&(t, _)| t)
        .ok()
        .map(|i| &table[i].1)
}

impl Normalizer {
    /// Reads a normalization file.
    pub fn read(path: &Path, mode: NormalizationMode) -> Result<Normalizer, LoaderError> {
        let bad = |message: String| LoaderError::BadFile {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(LoaderError::io(path))?;
        let f: File = serde_json::from_str(&text)
            .map_err(|e| bad(format!("not a normalization file: {e}")))?;
        if f.format != NORMALIZATION_FORMAT || f.version != 1 {
            return Err(bad(format!(
                "format `{}` version {}, expected `{NORMALIZATION_FORMAT}` version 1",
                f.format, f.version
            )));
        }
        // A later entry for the same joint replaces an earlier one.
        let (mut state, mut action) = (BTreeMap::new(), BTreeMap::new());
        for e in &f.embodiments {
            for j in &e.joints {
                if let Some(b) = &j.position {
                    state.insert(key(e.id, j.index), Affine::from_block(b, mode));
                }
                if let Some(b) = &j.action {
                    action.insert(key(e.id, j.index), Affine::from_block(b, mode));
                }
            }
        }
        let n = Normalizer {
            path: path.to_path_buf(),
            state: state.into_iter().collect(),
            action: action.into_iter().collect(),
        };
        Ok(n)
    }

    /// The map of a joint's actions.
    pub fn action(&self, embodiment: u16, joint: u16) -> Result<&Affine, LoaderError> {
        find(&self.action, key(embodiment, joint)).ok_or_else(|| LoaderError::MissingStatistics {
            path: self.path.clone(),
            embodiment,
            joint,
            block: "action",
        })
    }

    /// The map of a joint's state.
    pub fn state(&self, embodiment: u16, joint: u16) -> Result<&Affine, LoaderError> {
        find(&self.state, key(embodiment, joint)).ok_or_else(|| LoaderError::MissingStatistics {
            path: self.path.clone(),
            embodiment,
            joint,
            block: "position",
        })
    }
}
