//! `loader-bench`: streams datasets through the loader and measures rows/s, MB/s of batch arrays, peak RSS
//! and shuffle quality. The CLI only parses arguments and prints the report.

use std::collections::HashMap;
use std::time::Instant;

use satdata_format::shard::SampleView;
use serde::Serialize;

use crate::loader::{Batch, Loader, LoaderError, LoaderOptions, LoaderStats, Mixture};

/// What one benchmark run measured.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Epochs streamed.
    pub epochs: u64,
    /// Samples served.
    pub rows: u64,
    /// Batches served.
    pub batches: u64,
    /// Wall time of streaming (opening and verifying the shards excluded).
    pub seconds: f64,
    /// Seconds to open the datasets (manifest, SHA-256 of every shard, footers).
    pub open_seconds: f64,
    /// Samples per second.
    pub rows_per_second: f64,
    /// CPU time of the process (user + system, all threads) while streaming, seconds: the figure to compare
    /// on a machine shared with other work, where wall time is not the loader's own.
    pub cpu_seconds: Option<f64>,
    /// CPU microseconds per sample served (`cpu_seconds / rows`).
    pub cpu_us_per_row: Option<f64>,
    /// CPU time of opening the datasets, seconds.
    pub open_cpu_seconds: Option<f64>,
    /// Megabytes (10^6 bytes) of batch arrays produced per second.
    pub megabytes_per_second: f64,
    /// Peak resident memory of the process (VmHWM), MiB, when the system reports it.
    pub peak_rss_mib: Option<f64>,
    /// Fraction of consecutive samples (within the rank's stream) from the same episode.
    pub same_episode_share: Option<f64>,
    /// The same fraction expected under a full shuffle: sum over episodes of n_e (n_e - 1) / (n (n - 1)).
    pub full_shuffle_share: Option<f64>,
    /// Bad shards and row groups.
    pub stats: LoaderStats,
}

/// Bytes of the arrays of a batch.
pub fn batch_bytes(b: &Batch) -> u64 {
    (b.actions.len() * 4
        + b.token_mask.len()
        + b.ids.len() * 8
        + b.joint_index.len() * 8
        + b.action_mask.len()
        + b.state.len() * 4
        + b.points.len() * 4
        + b.colors.as_ref().map_or(0, Vec::len)
        + b.point_counts.len() * 4
        + b.size * (8 * 5 + 1)) as u64
}

/// A SHA-256 over every array of the batches served (shapes, then values little-endian, in field order), to
/// check that two runs, builds or thread counts serve byte-identical batches.
#[derive(Default)]
pub struct BatchDigest {
    hasher: sha2::Sha256,
}

impl BatchDigest {
    /// Adds one batch.
    pub fn update(&mut self, b: &Batch) {
        use sha2::Digest;
        let h = &mut self.hasher;
        for n in [
            b.size,
            b.max_joints,
            b.horizon,
            b.obs_horizon,
            b.points_per_frame,
        ] {
            h.update((n as u64).to_le_bytes());
        }
        let f32s =
            |h: &mut sha2::Sha256, v: &[f32]| v.iter().for_each(|x| h.update(x.to_le_bytes()));
        let i64s =
            |h: &mut sha2::Sha256, v: &[i64]| v.iter().for_each(|x| h.update(x.to_le_bytes()));
        let bools =
            |h: &mut sha2::Sha256, v: &[bool]| v.iter().for_each(|&x| h.update([u8::from(x)]));
        f32s(h, &b.actions);
        bools(h, &b.token_mask);
        i64s(h, &b.ids);
        i64s(h, &b.joint_index);
        bools(h, &b.action_mask);
        f32s(h, &b.state);
        f32s(h, &b.points);
        if let Some(c) = &b.colors {
            h.update(c);
        }
        b.point_counts
            .iter()
            .for_each(|x| h.update(x.to_le_bytes()));
        for s in &b.instruction {
            match s {
                Some(s) => {
                    h.update((s.len() as u64).to_le_bytes());
                    h.update(s.as_bytes());
                }
                None => h.update(u64::MAX.to_le_bytes()),
            }
        }
        i64s(h, &b.instruction_id);
        i64s(h, &b.embodiment);
        h.update(&b.domain);
        i64s(h, &b.sample_id);
        i64s(h, &b.dataset);
    }

    /// The digest, hex.
    pub fn finish(self) -> String {
        use sha2::Digest;
        self.hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

/// Peak resident set size of this process in bytes (Linux `VmHWM`), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// CPU time (user + system) of this process so far, all threads, seconds.
pub fn process_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: `getrusage` fills the `rusage` it is given; it is only read when the call succeeds.
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, u.as_mut_ptr()) };
        if rc != 0 {
            return None;
        }
        // SAFETY: the call succeeded, so the struct is initialised.
        let u = unsafe { u.assume_init() };
        let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
        Some(t(u.ru_utime) + t(u.ru_stime))
    }
    #[cfg(not(unix))]
    None
}

/// Episode of every (dataset, sample_id), read from the small columns only.
fn episodes(loader: &Loader) -> Result<HashMap<(i64, i64), u32>, LoaderError> {
    let mut names: HashMap<String, u32> = HashMap::new();
    let mut out = HashMap::new();
    for (d, ds) in loader.datasets().iter().enumerate() {
        for (_, shard) in &ds.shards {
            for b in shard
                .reader
                .batches(Some(&["sample_id", "episode_id"]), 65_536)?
            {
                let b = b?;
                let v = SampleView::new(&b, shard.reader.path());
                let ids = v.primitive::<arrow_array::types::UInt64Type>("sample_id")?;
                for (i, e) in v.strings("episode_id")?.into_iter().enumerate() {
                    let key = format!("{d}/{}", e.unwrap_or_default());
                    let n = names.len() as u32;
                    let id = *names.entry(key).or_insert(n);
                    out.insert((d as i64, ids.value(i) as i64), id);
                }
            }
        }
    }
    Ok(out)
}

/// Streams one epoch of `mixture` with `options` and drops the loader: what a timed [`run`] after it finds
/// warm (the page cache, the process's decoding threads, the allocator's free memory).
pub fn warm_up(mixture: &Mixture, options: LoaderOptions) -> Result<(), LoaderError> {
    let mut loader = Loader::open(mixture, options)?;
    while loader.next_batch()?.is_some() {}
    Ok(())
}

/// Opens `mixture` with `options` and streams `epochs` epochs; `on_batch` sees every batch (for progress).
pub fn run(
    mixture: &Mixture,
    options: LoaderOptions,
    epochs: u64,
    measure_shuffle: bool,
    mut on_batch: impl FnMut(&Batch),
) -> Result<BenchReport, LoaderError> {
    let (t0, c0) = (Instant::now(), process_cpu_seconds());
    let mut loader = Loader::open(mixture, options)?;
    let open_seconds = t0.elapsed().as_secs_f64();
    let c_open = process_cpu_seconds();
    let episode = if measure_shuffle {
        Some(episodes(&loader)?)
    } else {
        None
    };
    let (mut rows, mut batches, mut bytes) = (0u64, 0u64, 0u64);
    let (mut same, mut pairs) = (0u64, 0u64);
    let mut last: Option<u32> = None;
    let (t1, c1) = (Instant::now(), process_cpu_seconds());
    for _ in 0..epochs {
        while let Some(b) = loader.next_batch()? {
            rows += b.size as u64;
            batches += 1;
            bytes += batch_bytes(&b);
            if let Some(ep) = &episode {
                for i in 0..b.size {
                    let e = ep.get(&(b.dataset[i], b.sample_id[i])).copied();
                    if let (Some(a), Some(e)) = (last, e) {
                        pairs += 1;
                        same += u64::from(a == e);
                    }
                    last = e;
                }
            }
            on_batch(&b);
        }
        last = None;
    }
    let seconds = t1.elapsed().as_secs_f64();
    let cpu_seconds = process_cpu_seconds().zip(c1).map(|(b, a)| b - a);
    let full = episode.as_ref().map(|ep| {
        let mut sizes: HashMap<u32, f64> = HashMap::new();
        for &e in ep.values() {
            *sizes.entry(e).or_default() += 1.0;
        }
        let n = ep.len() as f64;
        if n < 2.0 {
            return 0.0;
        }
        sizes.values().map(|&k| k * (k - 1.0)).sum::<f64>() / (n * (n - 1.0))
    });
    Ok(BenchReport {
        epochs,
        rows,
        batches,
        seconds,
        open_seconds,
        rows_per_second: rows as f64 / seconds.max(1e-9),
        cpu_seconds,
        cpu_us_per_row: cpu_seconds.map(|c| c * 1e6 / rows.max(1) as f64),
        open_cpu_seconds: c_open.zip(c0).map(|(b, a)| b - a),
        megabytes_per_second: bytes as f64 / 1e6 / seconds.max(1e-9),
        peak_rss_mib: peak_rss_bytes().map(|b| b as f64 / (1024.0 * 1024.0)),
        same_episode_share: episode.is_some().then(|| same as f64 / pairs.max(1) as f64),
        full_shuffle_share: full,
        stats: loader.stats().clone(),
    })
}
