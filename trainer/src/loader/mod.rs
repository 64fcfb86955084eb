//! The streaming loader: shuffled, mixed, padded, normalized batches of satdata samples, split between
//! ranks and workers, resumable exactly.
//!
//! One module per concern:
//! - [`inputs`]: dataset directories and mixture files, compatibility checks, shard verification;
//! - [`mixture`]: weights (per dataset, domain or embodiment) and temperature, the per-position stream draw;
//! - [`shuffle`]: the deterministic two-level shuffle (block order, then a full shuffle of each window);
//! - [`partition`]: the split of an epoch between ranks and workers, the remainder policy;
//! - [`state`]: the resumable state;
//! - [`block`]: decoding and validating a row group;
//! - `raw` (private): the largest columns (`actions`, `points`, `colors`) decoded from their Parquet pages;
//! - [`batch`]: the [`Batch`] type and its assembly (padding, FPS prefix, normalization);
//! - [`normalize`]: the per-(embodiment, joint) affine maps and their inverse;
//! - [`episodes`]: episode filters (serve only, or leave out, a set of episodes: a held-out split).
//!
//! Memory: the loader holds, per stream, the window being served plus `prefetch` windows being decoded, each
//! at most `window_rows + (rows of one row group - 1)` decoded samples, plus the batch being assembled:
//! `streams * (1 + prefetch) * (window_rows + row_group_rows) * decoded_row_bytes + batch bytes`, whatever
//! the size of the datasets, plus the index of the datasets, which grows with them by under a kilobyte per
//! row group: the loader's own few dozen bytes, and the compact footer index of each open shard
//! ([`satdata_format::shard::ShardReader`], 32 bytes per column chunk).

pub mod batch;
pub mod block;
pub mod episodes;
pub mod error;
pub mod inputs;
pub mod mixture;
pub mod normalize;
pub mod partition;
mod raw;
mod rng;
pub mod shuffle;
pub mod state;

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, sync_channel};

use rayon::prelude::*;
use satdata_format::shard::ShardReader;
use sha2::{Digest, Sha256};

pub use batch::Batch;
pub use block::{DecodedBlock, Shape, decoded_rows_alive, instruction_id};
pub use episodes::{EpisodeFilter, episode_key};
pub use error::LoaderError;
pub use inputs::{BadShard, DatasetInput, Mixture, OpenDataset, ShardCheck};
pub use mixture::{Stream, Weighting};
pub use normalize::{Affine, NormalizationMode, Normalizer, UnknownMode};
pub use partition::{Plan, Remainder};
pub use state::LoaderState;

use batch::{Assembly, Pick};
use mixture::Chooser;
use shuffle::{CycleLayout, WindowKey, window_permutation};

/// Tunes glibc's allocator for the loader's large, short-lived buffers (decoded row groups and batches of a
/// few MB each): allocations up to 32 MiB come from the heap rather than from fresh `mmap`s, and up to
/// 128 MiB of freed heap is kept for reuse rather than handed back to the system at once. Without it every
/// such buffer is a new mapping whose pages the kernel zeroes and faults in again, which is about a sixth of
/// the CPU time of `loader-bench`. It changes the whole process, so [`Loader::open`] does not call it: the
/// `satdata-trainer` binary and the Python module do at start. A no-op where the C library is not glibc.
pub fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only sets allocator parameters; it is called with valid parameter numbers and
    // values within glibc's limits (the mmap threshold may be at most 32 MiB on 64-bit targets).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 128 << 20);
    }
}

/// The decoding threads of every loader of the process with `threads` threads: created on first use and kept.
/// Loaders made one after another (a PyTorch `IterableDataset` makes one per epoch) then reuse the same
/// threads, and with them the same allocator arenas: a fresh pool per loader would leave each dead
/// thread's arena holding up to the trim threshold of freed memory, and RSS would grow with every loader.
fn decoding_pool(threads: usize) -> Result<Arc<rayon::ThreadPool>, LoaderError> {
    static POOLS: std::sync::OnceLock<std::sync::Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> =
        std::sync::OnceLock::new();
    let pools = POOLS.get_or_init(Default::default);
    // A poisoned lock only means another thread panicked while inserting: the map is still usable.
    let mut pools = pools
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(p) = pools.get(&threads) {
        return Ok(p.clone());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("satdata-loader-{i}"))
        .build()
        .map_err(|e| {
            invalid(
                "threads",
                threads,
                &format!("a thread count the system allows ({e})"),
            )
        })?;
    let pool = Arc::new(pool);
    pools.insert(threads, pool.clone());
    Ok(pool)
}

/// Everything that shapes what the loader serves. `Default` gives the documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct LoaderOptions {
    /// Samples per batch (256).
    pub batch_size: usize,
    /// Seed of every shuffle and draw (0).
    pub seed: u64,
    /// This process's rank (0).
    pub rank: usize,
    /// Number of ranks (1).
    pub world_size: usize,
    /// This data-loader worker within the rank (0).
    pub worker: usize,
    /// Data-loader workers per rank (1).
    pub num_workers: usize,
    /// Mixture weights ([`Weighting::Natural`]).
    pub weighting: Weighting,
    /// Mixture temperature: p ∝ n^(1/temperature) (1.0).
    pub temperature: f64,
    /// Samples per epoch (default: all samples of all datasets).
    pub epoch_samples: Option<u64>,
    /// Samples per shuffle window (4096): the in-memory level of the shuffle.
    pub window_rows: usize,
    /// Windows decoded ahead of the one being served, per stream (2: with one, the decoding threads idle
    /// while the last row groups of a window finish).
    pub prefetch: usize,
    /// Decoding threads (0 = one per core).
    pub threads: usize,
    /// Points kept per frame, M <= N (default N).
    pub points: Option<usize>,
    /// Also return colours (false).
    pub colors: bool,
    /// Normalize actions and states (None = raw values).
    pub normalize: Option<NormalizationMode>,
    /// Normalization file for every dataset (default: the mixture file's, else each dataset's
    /// `stats/normalization.json`).
    pub normalization_file: Option<PathBuf>,
    /// What to do with the remainder of an epoch that does not split evenly (drop).
    pub remainder: Remainder,
    /// Leave out a last, short batch of an epoch (false).
    pub drop_last: bool,
    /// How shards are verified before they are read (SHA-256).
    pub check: ShardCheck,
    /// Skip bad shards and row groups (listed in [`LoaderStats`]) instead of failing (false).
    pub skip_bad_shards: bool,
    /// Serve only some episodes, or leave some out (None = every episode).
    pub episodes: Option<EpisodeFilter>,
}

impl Default for LoaderOptions {
    fn default() -> Self {
        LoaderOptions {
            batch_size: 256,
            seed: 0,
            rank: 0,
            world_size: 1,
            worker: 0,
            num_workers: 1,
            weighting: Weighting::Natural,
            temperature: 1.0,
            epoch_samples: None,
            window_rows: 4096,
            prefetch: 2,
            threads: 0,
            points: None,
            colors: false,
            normalize: None,
            normalization_file: None,
            remainder: Remainder::Drop,
            drop_last: false,
            check: ShardCheck::Sha256,
            skip_bad_shards: false,
            episodes: None,
        }
    }
}

/// What the loader did and left out.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoaderStats {
    /// Samples served.
    pub samples: u64,
    /// Batches served.
    pub batches: u64,
    /// Shards left out at open (checksum, size, footer).
    pub bad_shards: Vec<BadShard>,
    /// Row groups that failed to decode or validate while streaming (skipped).
    pub bad_row_groups: Vec<BadShard>,
    /// Epoch positions skipped because their row group was bad.
    pub skipped_samples: u64,
    /// Windows that were not decoded ahead (prefetched), so serving waited for all of their decoding: one
    /// per stream at the start, more after a jump (`set_epoch`, `load_state`) or with `prefetch` 0.
    pub windows_on_demand: u64,
}

type BlockResult = Result<Arc<DecodedBlock>, (PathBuf, String)>;

struct Window {
    perm: Vec<u32>,
    /// Prefix sums of the rows of the window's blocks.
    cum: Vec<u64>,
    /// Stream block indices.
    ids: Vec<u32>,
    blocks: Vec<BlockResult>,
}

/// A window of the next epoch decoding while the current epoch ends (see [`Loader::prefetch_next_epoch`]).
struct Ahead {
    epoch: u64,
    key: WindowKey,
    layout: Arc<CycleLayout>,
    job: WindowJob,
}

/// A window being decoded, whose result arrives on `rx`. Dropping it (the window is no longer wanted: the
/// loader jumped elsewhere or was dropped) makes the decoding job skip the row groups it has not started.
struct WindowJob {
    rx: Receiver<Window>,
    cancelled: Arc<AtomicBool>,
}

impl Drop for WindowJob {
    fn drop(&mut self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
}

#[derive(Default)]
struct Cursor {
    /// The layouts of the cycle being served and of the next one (prefetch may reach into it).
    layouts: Vec<Arc<CycleLayout>>,
    current: Option<(WindowKey, Arc<Window>)>,
    pending: VecDeque<(WindowKey, WindowJob)>,
}

/// The loader of one rank (and worker).
pub struct Loader {
    options: LoaderOptions,
    datasets: Vec<Arc<OpenDataset>>,
    streams: Arc<Vec<Stream>>,
    chooser: Chooser,
    pooled: bool,
    shape: Shape,
    pool: Arc<rayon::ThreadPool>,
    normalizers: Option<Vec<Arc<Normalizer>>>,
    epoch_len: u64,
    fingerprint: String,
    epoch: u64,
    plan: Plan,
    parts: u64,
    remainder: Remainder,
    consumed: u64,
    counts: Vec<u64>,
    counts_pos: u64,
    cursors: Vec<Cursor>,
    /// Per stream: the first window of the next epoch, when its decoding already started.
    ahead: Vec<Option<Ahead>>,
    /// The epoch of [`Loader::ahead`]'s windows and, per stream, the stream-local index of its first sample
    /// in this rank and worker's part of that epoch.
    ahead_starts: Option<(u64, Vec<u64>)>,
    /// Per stream: the last window this rank and worker serves in the current epoch (computed once per
    /// epoch or plan, see [`Loader::last_windows`]).
    last_windows: Option<Vec<Option<WindowKey>>>,
    stats: LoaderStats,
    reported_bad: std::collections::HashSet<(u16, u32, u32)>,
}

fn invalid(option: &'static str, value: impl ToString, expected: &str) -> LoaderError {
    LoaderError::InvalidOption {
        option,
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

impl Loader {
    /// Opens the datasets of `mixture` (verifying every shard) and prepares epoch 0.
    pub fn open(mixture: &Mixture, options: LoaderOptions) -> Result<Loader, LoaderError> {
        let o = &options;
        if o.batch_size == 0 {
            return Err(invalid("batch_size", 0, "at least 1"));
        }
        if o.world_size == 0 || o.rank >= o.world_size {
            return Err(invalid(
                "rank",
                format!("{} of world_size {}", o.rank, o.world_size),
                "0 <= rank < world_size",
            ));
        }
        if o.num_workers == 0 || o.worker >= o.num_workers {
            return Err(invalid(
                "worker",
                format!("{} of num_workers {}", o.worker, o.num_workers),
                "0 <= worker < num_workers",
            ));
        }
        if o.window_rows == 0 {
            return Err(invalid("window_rows", 0, "at least 1"));
        }
        if mixture.datasets.is_empty() {
            return Err(LoaderError::Empty {
                message: "no dataset given".to_string(),
            });
        }
        let threads = if o.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            o.threads
        };
        let pool = decoding_pool(threads)?;
        let datasets: Vec<OpenDataset> = pool.install(|| {
            mixture
                .datasets
                .iter()
                .map(|d| inputs::open_dataset(d, o.check, o.skip_bad_shards))
                .collect::<Result<_, _>>()
        })?;
        inputs::check_compatible(&datasets)?;
        let p = &datasets[0].manifest.params;
        let shape = Shape {
            horizon: p.horizon,
            obs_horizon: p.obs_horizon,
            points: p.points,
        };
        if let Some(m) = o.points
            && m > shape.points
        {
            return Err(invalid(
                "points",
                m,
                &format!("at most the datasets' N = {}", shape.points),
            ));
        }
        let (streams, pooled) =
            mixture::streams(&datasets, &o.weighting, o.temperature, o.episodes.as_ref())?;
        let total: u64 = streams.iter().map(|s| s.rows).sum();
        let epoch_len = o.epoch_samples.unwrap_or(total);
        if epoch_len == 0 {
            return Err(LoaderError::Empty {
                message: "the datasets hold no readable samples".to_string(),
            });
        }
        let normalizers = match o.normalize {
            None => None,
            Some(mode) => {
                let mut cache: HashMap<PathBuf, Arc<Normalizer>> = HashMap::new();
                let mut out = Vec::new();
                for d in &datasets {
                    let path = o
                        .normalization_file
                        .clone()
                        .or_else(|| mixture.normalization.clone())
                        .unwrap_or_else(|| {
                            d.dir
                                .join(&d.manifest.statistics_dir)
                                .join("normalization.json")
                        });
                    if !cache.contains_key(&path) {
                        if !path.is_file() {
                            return Err(LoaderError::BadFile {
                                path,
                                message: "normalization statistics are missing (write them with `satdata stats`)".to_string(),
                            });
                        }
                        cache.insert(path.clone(), Arc::new(Normalizer::read(&path, mode)?));
                    }
                    out.push(cache[&path].clone());
                }
                Some(out)
            }
        };
        let mut h = Sha256::new();
        for d in &datasets {
            for (i, _) in &d.shards {
                h.update(d.manifest.shards[*i].sha256.as_bytes());
            }
            h.update(b"|");
        }
        h.update(
            format!(
                "{}|{}|{:?}|{}|{}|{:?}|{}",
                o.seed,
                o.window_rows,
                o.weighting,
                o.temperature,
                epoch_len,
                streams
                    .iter()
                    .map(|s| (s.rows, s.probability))
                    .collect::<Vec<_>>(),
                o.episodes
                    .as_ref()
                    .map_or_else(|| "all".to_string(), EpisodeFilter::canonical)
            )
            .as_bytes(),
        );
        let fingerprint: String = h
            .finalize()
            .iter()
            .take(16)
            .map(|b| format!("{b:02x}"))
            .collect();
        let stats = LoaderStats {
            bad_shards: datasets.iter().flat_map(|d| d.bad.clone()).collect(),
            ..LoaderStats::default()
        };
        let parts = (o.world_size * o.num_workers) as u64;
        let n_streams = streams.len();
        Ok(Loader {
            chooser: Chooser::new(&streams),
            pooled,
            shape,
            pool,
            normalizers,
            epoch_len,
            fingerprint,
            epoch: 0,
            plan: Plan::full(epoch_len),
            parts,
            remainder: o.remainder,
            consumed: 0,
            counts: vec![0; n_streams],
            counts_pos: 0,
            cursors: (0..n_streams).map(|_| Cursor::default()).collect(),
            ahead: (0..n_streams).map(|_| None).collect(),
            ahead_starts: None,
            last_windows: None,
            stats,
            reported_bad: Default::default(),
            datasets: datasets.into_iter().map(Arc::new).collect(),
            streams: Arc::new(streams),
            options,
        })
    }

    /// The options.
    pub fn options(&self) -> &LoaderOptions {
        &self.options
    }
    /// The datasets, in input order.
    pub fn datasets(&self) -> &[Arc<OpenDataset>] {
        &self.datasets
    }
    /// The streams samples are drawn from, with their target probabilities.
    pub fn streams(&self) -> &[Stream] {
        &self.streams
    }
    /// T, T_o and N.
    pub fn shape(&self) -> Shape {
        self.shape
    }
    /// Samples per epoch (over all ranks).
    pub fn epoch_len(&self) -> u64 {
        self.epoch_len
    }
    /// The current epoch.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// Samples this rank/worker serves in the current epoch (the same for every rank and worker).
    pub fn part_len(&self) -> u64 {
        self.plan.part_len(self.parts, self.remainder)
    }
    /// Batches this rank/worker serves in the current epoch.
    pub fn batches_per_epoch(&self) -> u64 {
        let l = self.part_len();
        let b = self.options.batch_size as u64;
        if self.options.drop_last {
            l / b
        } else {
            l.div_ceil(b)
        }
    }
    /// What was served and left out so far.
    pub fn stats(&self) -> &LoaderStats {
        &self.stats
    }
    /// The episode keys ([`episode_key`]) of every dataset, in input order, whatever the episode filter
    /// (reads only the `episode_id` column of each row group).
    pub fn episodes(&self) -> Result<Vec<std::collections::BTreeSet<String>>, LoaderError> {
        episodes::list_episodes(&self.datasets)
    }
    /// The normalizer of each dataset, when normalizing.
    pub fn normalizers(&self) -> Option<&[Arc<Normalizer>]> {
        self.normalizers.as_deref()
    }

    /// Jumps to the start of `epoch`.
    pub fn set_epoch(&mut self, epoch: u64) {
        self.epoch = epoch;
        self.plan = Plan::full(self.epoch_len);
        self.parts = (self.options.world_size * self.options.num_workers) as u64;
        self.remainder = self.options.remainder;
        self.consumed = 0;
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.counts_pos = 0;
        self.last_windows = None;
        for (c, ahead) in self.cursors.iter_mut().zip(&mut self.ahead) {
            *c = Cursor::default();
            // A window of this epoch decoded ahead is kept; one of another epoch is dropped.
            if let Some(a) = ahead.take()
                && a.epoch == epoch
            {
                c.layouts.push(a.layout);
                c.pending.push_back((a.key, a.job));
            }
        }
    }

    /// The resumable state (after the last batch returned).
    pub fn state(&self) -> LoaderState {
        LoaderState {
            version: state::STATE_VERSION,
            fingerprint: self.fingerprint.clone(),
            epoch: self.epoch,
            plan: self.plan.clone(),
            parts: self.parts,
            remainder: self.remainder,
            consumed: self.consumed,
        }
    }

    /// Continues from `state`. With the same world size and workers, the batches that follow are
    /// byte-identical to those of the run that saved it; with another, what was left of the epoch is split
    /// anew, so nothing of the epoch is served twice or skipped (beyond the new split's dropped remainder).
    pub fn load_state(&mut self, state: &LoaderState) -> Result<(), LoaderError> {
        if state.version != state::STATE_VERSION {
            return Err(LoaderError::BadState {
                message: format!(
                    "version {}, expected {}",
                    state.version,
                    state::STATE_VERSION
                ),
            });
        }
        if state.fingerprint != self.fingerprint {
            return Err(LoaderError::BadState {
                message: format!(
                    "saved for other datasets or options (fingerprint {}, this loader's is {})",
                    state.fingerprint, self.fingerprint
                ),
            });
        }
        let sorted = state.plan.ranges.windows(2).all(|w| w[0].1 <= w[1].0);
        if state.parts == 0
            || !sorted
            || state
                .plan
                .ranges
                .last()
                .is_some_and(|r| r.1 > self.epoch_len)
        {
            return Err(LoaderError::BadState {
                message: "the saved plan does not fit this epoch".to_string(),
            });
        }
        let parts = (self.options.world_size * self.options.num_workers) as u64;
        self.set_epoch(state.epoch);
        if state.parts == parts && state.remainder == self.options.remainder {
            self.plan = state.plan.clone();
            self.consumed = state
                .consumed
                .min(self.plan.part_len(parts, self.remainder));
        } else {
            self.plan = state
                .plan
                .remaining(state.parts, state.remainder, state.consumed);
            self.consumed = 0;
        }
        self.last_windows = None;
        Ok(())
    }

    /// The next batch, or `None` at the end of the epoch (the call after that starts the next epoch).
    pub fn next_batch(&mut self) -> Result<Option<Batch>, LoaderError> {
        let part = (self.options.rank * self.options.num_workers + self.options.worker) as u64;
        let len = self.part_len();
        let mut picks = Vec::with_capacity(self.options.batch_size);
        while picks.len() < self.options.batch_size && self.consumed < len {
            let pos = self
                .plan
                .part_position(part, self.parts, self.remainder, self.consumed);
            match self.sample_at(pos)? {
                Some(p) => picks.push(p),
                None => self.stats.skipped_samples += 1,
            }
            self.consumed += 1;
        }
        if picks.is_empty() || (self.options.drop_last && picks.len() < self.options.batch_size) {
            let next = self.epoch + 1;
            self.set_epoch(next);
            return Ok(None);
        }
        let assembly = Assembly {
            horizon: self.shape.horizon,
            obs_horizon: self.shape.obs_horizon,
            n: self.shape.points,
            m: self.options.points.unwrap_or(self.shape.points),
            colors: self.options.colors,
            normalizers: self.normalizers.as_deref(),
        };
        let batch = assembly.build(&picks)?;
        self.stats.samples += batch.size as u64;
        self.stats.batches += 1;
        Ok(Some(batch))
    }

    /// Inverts the normalization of a batch's `actions` and `state` in place (no-op when not normalizing).
    pub fn denormalize(&self, batch: &mut Batch) -> Result<(), LoaderError> {
        let Some(nz) = &self.normalizers else {
            return Ok(());
        };
        let (d, t) = (batch.max_joints, batch.horizon);
        for i in 0..batch.size {
            let n = &nz[batch.dataset[i] as usize];
            let e = batch.embodiment[i] as u16;
            for k in 0..d {
                let tok = i * d + k;
                if !batch.token_mask[tok] {
                    continue;
                }
                let j = batch.joint_index[tok] as u16;
                let a = n.action(e, j)?;
                for v in &mut batch.actions[tok * t..(tok + 1) * t] {
                    *v = a.invert(*v);
                }
                batch.state[tok] = n.state(e, j)?.invert(batch.state[tok]);
            }
        }
        Ok(())
    }

    /// The stream-local index of epoch position `pos` and its stream.
    fn local(&mut self, pos: u64) -> (usize, u64) {
        if self.pooled {
            return (0, pos);
        }
        let (seed, epoch) = (self.options.seed, self.epoch);
        if pos < self.counts_pos {
            self.counts.iter_mut().for_each(|c| *c = 0);
            self.counts_pos = 0;
        }
        count_draws(
            &self.chooser,
            seed,
            epoch,
            &mut self.counts,
            self.counts_pos..pos,
        );
        self.counts_pos = self.counts_pos.max(pos);
        let s = self.chooser.choose(seed, epoch, pos);
        let k = self.counts[s];
        self.counts[s] += 1;
        self.counts_pos += 1;
        (s, k)
    }

    fn layout(&mut self, s: usize, cycle: u64) -> Arc<CycleLayout> {
        if let Some(l) = self.cursors[s].layouts.iter().find(|l| l.cycle == cycle) {
            return l.clone();
        }
        let l = Arc::new(self.new_layout(self.epoch, s, cycle));
        let layouts = &mut self.cursors[s].layouts;
        if layouts.len() >= 2 {
            layouts.remove(0);
        }
        layouts.push(l.clone());
        l
    }

    fn new_layout(&self, epoch: u64, s: usize, cycle: u64) -> CycleLayout {
        CycleLayout::new(
            self.options.seed,
            epoch,
            s,
            &self.streams[s],
            cycle,
            self.options.window_rows,
        )
    }

    /// The layout of the cycle holding stream-local sample `k` of stream `s` in `epoch`, and the key of
    /// the window holding it.
    fn window_of(&self, epoch: u64, s: usize, k: u64) -> (CycleLayout, WindowKey) {
        let rows = self.streams[s].rows.max(1);
        let cycle = k / rows;
        let layout = self.new_layout(epoch, s, cycle);
        let (window, _) = layout.locate(k % rows);
        (layout, WindowKey { cycle, window })
    }

    /// Per stream, the window holding the last sample that this rank and worker serves from it in the
    /// current epoch and plan (`None`: it serves none). Found by walking the chooser's draws up to the part's
    /// last position, once per epoch or plan. A padded part that wraps around to the plan's start is
    /// followed up to the wrap only (the repeated samples at its end may then wait for their window).
    fn last_windows(&mut self) -> &[Option<WindowKey>] {
        if self.last_windows.is_none() {
            let computed = self.compute_last_windows();
            self.last_windows = Some(computed);
        }
        self.last_windows.as_deref().unwrap_or(&[])
    }

    fn compute_last_windows(&mut self) -> Vec<Option<WindowKey>> {
        let n = self.streams.len();
        let mut last_local: Vec<Option<u64>> = vec![None; n];
        let o = &self.options;
        let part = (o.rank * o.num_workers + o.worker) as u64;
        let len = self.part_len();
        let first = part * len;
        let served = len.min(self.plan.len().saturating_sub(first));
        if served > 0 {
            if self.pooled {
                last_local[0] = Some(self.plan.position(first + served - 1));
            } else {
                // counts[s]: draws of stream s at the positions before `cursor`.
                let (mut counts, mut cursor) = (vec![0u64; n], 0u64);
                for j in 0..served {
                    let p = self.plan.position(first + j);
                    count_draws(&self.chooser, o.seed, self.epoch, &mut counts, cursor..p);
                    let s = self.chooser.choose(o.seed, self.epoch, p);
                    last_local[s] = Some(counts[s]);
                    counts[s] += 1;
                    cursor = p + 1;
                }
            }
        }
        (0..n)
            .map(|s| Some(self.window_of(self.epoch, s, last_local[s]?).1))
            .collect()
    }

    /// Starts decoding the window of stream `s` that the next epoch serves first for this rank and worker,
    /// so that the epoch boundary does not wait for it. It is called when the stream's last window of this
    /// epoch is being served, so the memory bound holds (that stream decodes nothing else then). What the
    /// next epoch serves does not depend on it: a window is a function of (seed, epoch, stream, key) only.
    fn prefetch_next_epoch(&mut self, s: usize) {
        let epoch = self.epoch + 1;
        if self.ahead[s].as_ref().is_some_and(|a| a.epoch == epoch) || self.options.prefetch == 0 {
            return;
        }
        let o = &self.options;
        let (parts, remainder) = ((o.world_size * o.num_workers) as u64, o.remainder);
        let part = (o.rank * o.num_workers + o.worker) as u64;
        let plan = Plan::full(self.epoch_len);
        if plan.part_len(parts, remainder) == 0 {
            return;
        }
        if self.ahead_starts.as_ref().is_none_or(|(e, _)| *e != epoch) {
            let start = plan.part_position(part, parts, remainder, 0);
            // Each stream's first local index in this part: its draws before `start`.
            let mut starts = vec![0u64; self.streams.len()];
            if self.pooled {
                starts[0] = start;
            } else {
                count_draws(&self.chooser, o.seed, epoch, &mut starts, 0..start);
            }
            self.ahead_starts = Some((epoch, starts));
        }
        let k = self.ahead_starts.as_ref().map_or(0, |(_, v)| v[s]);
        let (layout, key) = self.window_of(epoch, s, k);
        let layout = Arc::new(layout);
        let job = self.spawn_window(s, epoch, &layout, key);
        self.ahead[s] = Some(Ahead {
            epoch,
            key,
            layout,
            job,
        });
    }

    fn spawn_window(
        &self,
        s: usize,
        epoch: u64,
        layout: &CycleLayout,
        key: WindowKey,
    ) -> WindowJob {
        let (tx, rx) = sync_channel(1);
        let cancelled = Arc::new(AtomicBool::new(false));
        let skip = cancelled.clone();
        let (a, b) = layout.windows[key.window];
        let ids: Vec<u32> = layout.blocks[a..b].to_vec();
        let streams = self.streams.clone();
        let readers: Vec<Arc<ShardReader>> = ids
            .iter()
            .map(|&i| {
                let blk = &streams[s].blocks[i as usize];
                self.datasets[blk.dataset as usize].shards[blk.shard as usize]
                    .1
                    .reader
                    .clone()
            })
            .collect();
        let (seed, shape, colors) = (self.options.seed, self.shape, self.options.colors);
        let pool = self.pool.clone();
        pool.spawn(move || {
            let stream = &streams[s];
            let mut cum = vec![0u64];
            for &i in &ids {
                cum.push(
                    cum.last().copied().unwrap_or(0) + u64::from(stream.blocks[i as usize].rows),
                );
            }
            let rows = cum.last().copied().unwrap_or(0) as usize;
            let blocks: Vec<BlockResult> = ids
                .par_iter()
                .zip(readers.par_iter())
                .map(|(&i, reader)| {
                    let blk = &stream.blocks[i as usize];
                    if skip.load(Ordering::Relaxed) {
                        // Nobody will receive this window.
                        return Err((reader.path().to_path_buf(), "not wanted".to_string()));
                    }
                    block::decode(reader, blk.group as usize, shape, colors)
                        .map(Arc::new)
                        .map_err(|e| {
                            (
                                reader.path().to_path_buf(),
                                format!("row group {}: {e}", blk.group),
                            )
                        })
                })
                .collect();
            if skip.load(Ordering::Relaxed) {
                return;
            }
            let perm = window_permutation(seed, epoch, s, key, rows);
            let _ = tx.send(Window {
                perm,
                cum,
                ids,
                blocks,
            });
        });
        WindowJob { rx, cancelled }
    }

    fn next_key(&mut self, s: usize, key: WindowKey) -> Option<(Arc<CycleLayout>, WindowKey)> {
        let layout = self.layout(s, key.cycle);
        if let Some(k) = layout.next(key) {
            return Some((layout, k));
        }
        // Next cycle: only when the stream is drawn more than its size in an epoch.
        let rows = self.streams[s].rows;
        if rows * (key.cycle + 1) >= self.epoch_len {
            return None;
        }
        let next = self.layout(s, key.cycle + 1);
        Some((
            next,
            WindowKey {
                cycle: key.cycle + 1,
                window: 0,
            },
        ))
    }

    fn window(&mut self, s: usize, key: WindowKey) -> Result<Arc<Window>, LoaderError> {
        if let Some((k, w)) = &self.cursors[s].current
            && *k == key
        {
            return Ok(w.clone());
        }
        // Drop prefetched windows before `key`; keep the one that is `key`.
        let mut found = None;
        while let Some((k, job)) = self.cursors[s].pending.pop_front() {
            if k == key {
                found = Some(job);
                break;
            }
        }
        let job = match found {
            Some(job) => job,
            None => {
                self.stats.windows_on_demand += 1;
                self.cursors[s].pending.clear();
                let layout = self.layout(s, key.cycle);
                self.spawn_window(s, self.epoch, &layout, key)
            }
        };
        let w = Arc::new(job.rx.recv().map_err(|_| LoaderError::Empty {
            message: "a decoding thread stopped".to_string(),
        })?);
        self.cursors[s].current = Some((key, w.clone()));
        // Keep `prefetch` windows decoding ahead.
        let mut last = self.cursors[s].pending.back().map_or(key, |(k, _)| *k);
        let last_needed = self.last_windows().get(s).copied().flatten();
        while self.cursors[s].pending.len() < self.options.prefetch {
            // Past the last window this part serves, the next epoch's first one is decoded instead.
            let next = match last_needed {
                Some(l) if last >= l => None,
                _ => self.next_key(s, last),
            };
            let Some((layout, k)) = next else {
                self.prefetch_next_epoch(s);
                break;
            };
            let job = self.spawn_window(s, self.epoch, &layout, k);
            self.cursors[s].pending.push_back((k, job));
            last = k;
        }
        Ok(w)
    }

    fn sample_at(&mut self, pos: u64) -> Result<Option<Pick>, LoaderError> {
        let (s, k) = self.local(pos);
        let rows = self.streams[s].rows;
        let (cycle, j) = (k / rows, k % rows);
        let layout = self.layout(s, cycle);
        let (w, off) = layout.locate(j);
        let window = self.window(s, WindowKey { cycle, window: w })?;
        let m = u64::from(window.perm[off as usize]);
        let bi = window.cum.partition_point(|&c| c <= m) - 1;
        let row = (m - window.cum[bi]) as usize;
        let id = window.ids[bi];
        let blk = &self.streams[s].blocks[id as usize];
        let row = match &blk.subset {
            Some(sub) => sub[row] as usize,
            None => row,
        };
        match &window.blocks[bi] {
            Ok(b) => Ok(Some(Pick {
                block: b.clone(),
                row,
                dataset: blk.dataset,
            })),
            Err((path, message)) => {
                if !self.options.skip_bad_shards {
                    return Err(LoaderError::BadShard {
                        path: path.clone(),
                        message: message.clone(),
                    });
                }
                if self
                    .reported_bad
                    .insert((blk.dataset, blk.shard, blk.group))
                {
                    self.stats.bad_row_groups.push(BadShard {
                        path: path.clone(),
                        reason: message.clone(),
                    });
                }
                Ok(None)
            }
        }
    }
}

/// Adds to `counts[s]` the draws of stream `s` at epoch positions `positions` (the mixture's stream choice
/// of each position).
fn count_draws(
    chooser: &Chooser,
    seed: u64,
    epoch: u64,
    counts: &mut [u64],
    positions: std::ops::Range<u64>,
) {
    for p in positions {
        counts[chooser.choose(seed, epoch, p)] += 1;
    }
}

impl Iterator for Loader {
    type Item = Result<Batch, LoaderError>;
    /// Batches of the current epoch; `None` at its end (iterating again serves the next epoch).
    fn next(&mut self) -> Option<Self::Item> {
        self.next_batch().transpose()
    }
}
