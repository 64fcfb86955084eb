//! Where training batches come from: the [`BatchSource`] trait (the streaming loader implements it) and
//! [`MemorySource`], shuffled batches of samples held in memory.

use serde::{Deserialize, Serialize};

use super::TrainError;
use crate::model::batch::stack;
use crate::model::{HostBatch, Rng};

/// An endless, resumable stream of padded host batches.
pub trait BatchSource {
    /// The next batch.
    fn next_batch(&mut self) -> Result<HostBatch, TrainError>;
    /// Resume state (stored in checkpoints).
    fn state(&self) -> serde_json::Value;
    /// Restores a state from [`BatchSource::state`].
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), TrainError>;
}

/// Samples in memory, reshuffled every epoch from (seed, epoch), served in batches (the last incomplete
/// batch of an epoch is dropped).
#[derive(Debug, Clone)]
pub struct MemorySource {
    samples: Vec<HostBatch>,
    batch_size: usize,
    seed: u64,
    pos: SourceState,
    order: Vec<usize>,
}

/// Position of a [`MemorySource`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceState {
    /// Epoch.
    pub epoch: u64,
    /// Samples of the epoch consumed.
    pub consumed: usize,
}

impl MemorySource {
    /// Batches of `batch_size` from single-sample batches.
    pub fn new(
        samples: Vec<HostBatch>,
        batch_size: usize,
        seed: u64,
    ) -> Result<MemorySource, TrainError> {
        if samples.is_empty() {
            return Err(TrainError::EmptySource);
        }
        let batch_size = batch_size.clamp(1, samples.len());
        let mut s = MemorySource {
            samples,
            batch_size,
            seed,
            pos: SourceState {
                epoch: 0,
                consumed: 0,
            },
            order: Vec::new(),
        };
        s.shuffle();
        Ok(s)
    }

    fn shuffle(&mut self) {
        self.order = (0..self.samples.len()).collect();
        Rng::derive(self.seed, 1000 + self.pos.epoch).shuffle(&mut self.order);
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True without samples (never: construction refuses it).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

impl BatchSource for MemorySource {
    fn next_batch(&mut self) -> Result<HostBatch, TrainError> {
        if self.pos.consumed + self.batch_size > self.order.len() {
            self.pos = SourceState {
                epoch: self.pos.epoch + 1,
                consumed: 0,
            };
            self.shuffle();
        }
        let rows = &self.order[self.pos.consumed..self.pos.consumed + self.batch_size];
        let parts: Vec<&HostBatch> = rows.iter().map(|&i| &self.samples[i]).collect();
        self.pos.consumed += self.batch_size;
        Ok(stack(&parts)?)
    }

    fn state(&self) -> serde_json::Value {
        serde_json::to_value(self.pos).unwrap_or_default()
    }

    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), TrainError> {
        let pos: SourceState =
            serde_json::from_value(state.clone()).map_err(|e| TrainError::Checkpoint {
                path: Default::default(),
                message: format!("loader state {state}: {e}"),
            })?;
        self.pos = pos;
        self.shuffle();
        Ok(())
    }
}
