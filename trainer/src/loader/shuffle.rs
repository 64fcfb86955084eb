//! The deterministic two-level shuffle of one stream.
//!
//! A stream's k-th sample of epoch `e` lies in cycle `c = k / n` (a stream that is up-sampled starts a fresh
//! shuffle of itself each time it runs out). For each (seed, epoch, stream, cycle):
//! 1. the blocks (row groups) are permuted;
//! 2. consecutive permuted blocks are grouped into windows of at least `window_rows` samples;
//! 3. the samples of each window are permuted (a full Fisher-Yates shuffle of the window).
//!
//! Everything is a function of those integers only, so the order is the same whatever the thread count,
//! prefetch depth or batch size. A window is the unit of decoding and of memory (see the loader's bound).

use super::mixture::Stream;
use super::rng::{Rng, permutation};

/// Which window of which cycle (ordered as served: by cycle, then window).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct WindowKey {
    /// Cycle of the stream within the epoch.
    pub cycle: u64,
    /// Window index within the cycle.
    pub window: usize,
}

/// The block order and windows of one cycle.
#[derive(Debug, Clone)]
pub struct CycleLayout {
    /// The cycle.
    pub cycle: u64,
    /// Permuted block indices (into the stream's blocks).
    pub blocks: Vec<u32>,
    /// Per window: the range of `blocks` it holds.
    pub windows: Vec<(usize, usize)>,
    /// Per window: first local sample index; one more entry holds the stream's row count.
    pub starts: Vec<u64>,
}

impl CycleLayout {
    /// The layout of `cycle` of `stream` (index `stream_index`) in `epoch`.
    pub fn new(
        seed: u64,
        epoch: u64,
        stream_index: usize,
        stream: &Stream,
        cycle: u64,
        window_rows: usize,
    ) -> CycleLayout {
        let mut rng = Rng::new(&[seed, epoch, stream_index as u64, cycle, 0x626c_6f63]);
        let blocks = permutation(stream.blocks.len(), &mut rng);
        let mut windows = Vec::new();
        let mut starts = vec![0u64];
        let (mut first, mut rows, mut acc) = (0usize, 0u64, 0u64);
        for (i, &b) in blocks.iter().enumerate() {
            rows += u64::from(stream.blocks[b as usize].rows);
            if rows >= window_rows.max(1) as u64 || i + 1 == blocks.len() {
                windows.push((first, i + 1));
                acc += rows;
                starts.push(acc);
                first = i + 1;
                rows = 0;
            }
        }
        CycleLayout {
            cycle,
            blocks,
            windows,
            starts,
        }
    }

    /// The window holding cycle-local sample `j`, and `j`'s offset in it.
    pub fn locate(&self, j: u64) -> (usize, u64) {
        let w = self.starts.partition_point(|&s| s <= j) - 1;
        (
            w.min(self.windows.len().saturating_sub(1)),
            j - self.starts[w.min(self.windows.len().saturating_sub(1))],
        )
    }

    /// The key of the window after `w` (`None` at the end of the cycle).
    pub fn next(&self, key: WindowKey) -> Option<WindowKey> {
        (key.window + 1 < self.windows.len()).then_some(WindowKey {
            cycle: key.cycle,
            window: key.window + 1,
        })
    }
}

/// The permutation of the samples of one window.
pub fn window_permutation(
    seed: u64,
    epoch: u64,
    stream_index: usize,
    key: WindowKey,
    rows: usize,
) -> Vec<u32> {
    let mut rng = Rng::new(&[
        seed,
        epoch,
        stream_index as u64,
        key.cycle,
        key.window as u64,
        0x7769_6e64,
    ]);
    permutation(rows, &mut rng)
}
