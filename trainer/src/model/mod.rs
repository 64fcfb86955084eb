//! The Structural Action Transformer (SAT) on candle.
//!
//! - [`config`]: [`SatConfig`], the sizes (`[model]` of `trainer/configs/*.toml`);
//! - [`batch`]: [`HostBatch`] (the loader's padded batch as vectors) and [`ModelBatch`] (on a device);
//! - [`point`]: observation tokenizer (FPS centres, kNN groups, PointNets, positional MLP, T_o concatenation);
//! - [`language`]: T5 encoder or the offline instruction table;
//! - [`action`]: structural action tokenizer (trajectory MLP + (e, f, r) tables);
//! - [`dit`]: DiT blocks with adaLN-Zero and the structural attention mask;
//! - [`sat`]: [`Sat`], the flow-matching loss and the Euler sampler;
//! - [`nn`], [`rng`]: layers, deterministic initialisation and random numbers;
//! - [`synthetic`]: synthetic one-sample batches (the policy benchmark, the tests).

pub mod action;
pub mod batch;
pub mod config;
pub mod dit;
pub mod flops;
pub mod fused;
pub mod language;
pub mod nn;
pub mod point;
pub mod rng;
pub mod sat;
pub mod synthetic;

use std::path::PathBuf;

pub use batch::{HostBatch, ModelBatch};
pub use config::{ActionTarget, Activation, Prediction, SatConfig, TauDistribution};
pub use rng::Rng;
pub use sat::{FlowLoss, Observation, Sat};

/// Errors of building or running the model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A tensor operation failed.
    #[error("tensor operation: {0}")]
    Candle(#[from] candle_core::Error),
    /// A configuration value does not fit.
    #[error("model config `{field}`: expected {expected}")]
    Config {
        /// The field(s).
        field: String,
        /// What was expected.
        expected: String,
    },
    /// A batch field has the wrong size.
    #[error("batch field `{field}`: expected {expected}, got {got}")]
    Batch {
        /// The field.
        field: String,
        /// What was expected.
        expected: String,
        /// What came.
        got: String,
    },
    /// A codebook or instruction id is outside its embedding table.
    #[error(
        "{table} id {id} is outside the model's table of {size} rows (the codebook does not match the model)"
    )]
    Id {
        /// Which table.
        table: &'static str,
        /// The id.
        id: usize,
        /// Rows of the table.
        size: usize,
    },
    /// The T5 directory could not be loaded.
    #[error("T5 file {path}: {message}")]
    T5 {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An instruction could not be tokenized.
    #[error("tokenizing instruction {text:?}: {message}")]
    Tokenize {
        /// The instruction.
        text: String,
        /// The tokenizer's message.
        message: String,
    },
    /// A lock was poisoned by a panic in another thread.
    #[error("a model lock was poisoned")]
    Poisoned,
}
