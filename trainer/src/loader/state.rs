//! The resumable state of a loader: the epoch, what was left of it when the current split started, how it
//! was split, and how many samples each part consumed since.

use serde::{Deserialize, Serialize};

use super::partition::{Plan, Remainder};

/// Version of the state layout.
pub const STATE_VERSION: u32 = 1;

/// A loader's position, serializable (JSON) for checkpoints. Every rank of a job saves the same numbers
/// (ranks consume in lockstep), so any rank's state resumes the whole job, with any world size.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoaderState {
    /// Layout version.
    pub version: u32,
    /// Fingerprint of the datasets and the options that fix the order (seed, window, weights, epoch size).
    pub fingerprint: String,
    /// The epoch.
    pub epoch: u64,
    /// What of the epoch was left when the current split started (the whole epoch unless resumed with a
    /// different world size or worker count).
    pub plan: Plan,
    /// Parts (world_size * num_workers) the plan is split into.
    pub parts: u64,
    /// Remainder policy of the split.
    pub remainder: Remainder,
    /// Samples consumed by each part since the split started.
    pub consumed: u64,
}

impl LoaderState {
    /// As JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
    /// From JSON.
    pub fn from_json(text: &str) -> Result<LoaderState, super::LoaderError> {
        let s: LoaderState =
            serde_json::from_str(text).map_err(|e| super::LoaderError::BadState {
                message: format!("not a loader state: {e}"),
            })?;
        if s.version != STATE_VERSION {
            return Err(super::LoaderError::BadState {
                message: format!("version {}, expected {STATE_VERSION}", s.version),
            });
        }
        Ok(s)
    }
}
