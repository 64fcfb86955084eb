//! Partial statistics, for a split run: the value pass ([`super::values`]) over part I of N of the row
//! groups of a dataset (or mixture), saved to a file; the parts, merged in order, give exactly the values,
//! sketches, counters and sums of one pass, so [`super::dataset::compute_from_partials`] reports the same
//! statistics as a single-machine `satdata stats`.
//!
//! Row groups are numbered in file order over all shards of all datasets and cut into N contiguous ranges.
//! A part keeps, per (embodiment, joint) and kind of value, every finite value (f32) or, for a stream past
//! the exact limit, its sketch ([`super::sketch`], which merges independently of grouping); the integer
//! counters, the instruction set, and the point-fill sum of each row group separately, because adding
//! floating-point sums in another grouping would change their last bits.
//!
//! File layout: the 8 bytes `SATSTAT3`, a little-endian u64 header length, the header as JSON, then for each
//! stream of each joint of the header, in order: its values as little-endian f32, then, for a sketched
//! stream, its buckets (u16 bucket, u64 count, f32 smallest, f32 largest), its non-zero mantissa sums (u16
//! exponent, i128) and its non-zero square sums (u16 exponent, i128), all little-endian.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::dataset::StatsError;
use super::sketch::{EXPONENTS, SQUARE_EXPONENTS, Sketch, bucket};
use super::values::{ExactPlan, JointValues, ShardFile, Stream, Tally, row_group, row_groups};

const MAGIC: &[u8; 8] = b"SATSTAT3";
/// Largest header read (a bound on hostile files).
const MAX_HEADER_BYTES: u64 = 256 << 20;
/// Bytes of a bucket record, and of a sum record.
const BUCKET_BYTES: u64 = 18;
const SUM_BYTES: u64 = 18;

/// Where a sketched stream's records lie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SketchHeader {
    count: u64,
    buckets: u64,
    sums: u64,
    squares: u64,
}

/// One stream of a joint: its values, or its sketch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct StreamHeader {
    values: u64,
    sketch: Option<SketchHeader>,
}

impl StreamHeader {
    fn bytes(&self) -> u64 {
        let records = self.sketch.as_ref().map_or(0, |s| {
            s.buckets
                .saturating_mul(BUCKET_BYTES)
                .saturating_add(s.sums.saturating_add(s.squares).saturating_mul(SUM_BYTES))
        });
        self.values.saturating_mul(4).saturating_add(records)
    }
}

/// Counters and small sets of a part, and where its value arrays lie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Header {
    datasets: Vec<String>,
    index: usize,
    count: usize,
    groups_total: usize,
    first_group: usize,
    end_group: usize,
    /// Values per stream up to which quantiles are exact.
    exact_limit: u64,
    /// Values held exactly over all streams (the [`super::values::ExactPlan`] of the whole split).
    exact_budget: u64,
    samples: u64,
    steps: u64,
    valid_steps: u64,
    histogram: BTreeMap<u16, u64>,
    with_clouds: u64,
    frames: u64,
    empty_frames: u64,
    /// Point fill of each row group, in order.
    fills: Vec<f64>,
    with_instruction: u64,
    instructions: BTreeSet<String>,
    non_finite: u64,
    /// (embodiment, joint, [positions, actions, deltas]), in the order the arrays follow.
    joints: Vec<(u16, u16, [StreamHeader; 3])>,
}

/// The value pass over part `index` of `count` of some datasets' row groups.
pub struct PartialStats {
    header: Header,
    tally: Tally,
}

fn stream_header(s: &Stream) -> StreamHeader {
    StreamHeader {
        values: s.values.len() as u64,
        sketch: s.sketch.as_ref().map(|k| SketchHeader {
            count: k.count,
            buckets: k.buckets().count() as u64,
            sums: k.sums.iter().filter(|&&c| c != 0).count() as u64,
            squares: k.squares.iter().filter(|&&c| c != 0).count() as u64,
        }),
    }
}

fn write_stream(w: &mut impl Write, s: &Stream) -> std::io::Result<()> {
    for x in &s.values {
        w.write_all(&x.to_le_bytes())?;
    }
    let Some(k) = &s.sketch else { return Ok(()) };
    for (b, count, low, high) in k.buckets() {
        w.write_all(&(b as u16).to_le_bytes())?;
        w.write_all(&count.to_le_bytes())?;
        w.write_all(&low.to_le_bytes())?;
        w.write_all(&high.to_le_bytes())?;
    }
    for sums in [&k.sums, &k.squares] {
        for (i, v) in sums.iter().enumerate() {
            if *v != 0 {
                w.write_all(&(i as u16).to_le_bytes())?;
                w.write_all(&v.to_le_bytes())?;
            }
        }
    }
    Ok(())
}

/// Reads `n` fixed-size records (the length was checked against the file's size).
fn records<const N: usize>(r: &mut impl Read, n: u64) -> std::io::Result<Vec<[u8; N]>> {
    let mut bytes = vec![0u8; n as usize * N];
    r.read_exact(&mut bytes)?;
    Ok(bytes
        .chunks_exact(N)
        .map(|c| {
            let mut a = [0u8; N];
            a.copy_from_slice(c);
            a
        })
        .collect())
}

fn le<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&b[..N]);
    a
}

/// A malformed stream in a partial statistics file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StreamError {
    /// A sketch bucket out of order, empty, or with bounds outside it.
    #[error("{what}: malformed sketch bucket {bucket}")]
    Bucket {
        /// The stream (embodiment, joint, kind).
        what: String,
        /// The bucket.
        bucket: usize,
    },
    /// The buckets' counts do not add up to the header's.
    #[error("{what}: sketch buckets hold {total} values, its header says {header}")]
    Count {
        /// The stream.
        what: String,
        /// The buckets' total.
        total: u64,
        /// The header's count.
        header: u64,
    },
    /// A sketch sum out of range or out of order.
    #[error("{what}: malformed sketch sum {index}")]
    Sum {
        /// The stream.
        what: String,
        /// The sum's index.
        index: usize,
    },
    /// A stream with both exact values and a sketch.
    #[error("{what}: both values and a sketch")]
    Both {
        /// The stream.
        what: String,
    },
}

/// Reads one stream, checking that a sketch is well formed (increasing buckets, values inside their
/// bucket, counts adding up).
fn read_stream(
    r: &mut impl Read,
    h: &StreamHeader,
    what: &str,
) -> Result<Result<Stream, StreamError>, std::io::Error> {
    let values: Vec<f32> = records::<4>(r, h.values)?
        .into_iter()
        .map(f32::from_le_bytes)
        .collect();
    let Some(sh) = &h.sketch else {
        return Ok(Ok(Stream {
            values,
            sketch: None,
        }));
    };
    let mut k = Sketch::default();
    let mut previous: Option<usize> = None;
    let mut total = 0u64;
    for rec in records::<18>(r, sh.buckets)? {
        let b = usize::from(u16::from_le_bytes(le(&rec[0..2])));
        let count = u64::from_le_bytes(le(&rec[2..10]));
        let low = f32::from_le_bytes(le(&rec[10..14]));
        let high = f32::from_le_bytes(le(&rec[14..18]));
        if previous.is_some_and(|p| p >= b)
            || count == 0
            || !(low.is_finite() && high.is_finite() && low <= high)
            || bucket(low) != b
            || bucket(high) != b
        {
            return Ok(Err(StreamError::Bucket {
                what: what.into(),
                bucket: b,
            }));
        }
        previous = Some(b);
        total = total.saturating_add(count);
        k.set_bucket(b, count, low, high);
    }
    if total != sh.count {
        return Ok(Err(StreamError::Count {
            what: what.into(),
            total,
            header: sh.count,
        }));
    }
    k.count = total;
    for (n, into, len) in [
        (sh.sums, &mut k.sums, EXPONENTS),
        (sh.squares, &mut k.squares, SQUARE_EXPONENTS),
    ] {
        let mut previous: Option<usize> = None;
        for rec in records::<18>(r, n)? {
            let i = usize::from(u16::from_le_bytes(le(&rec[0..2])));
            if i >= len || previous.is_some_and(|p| p >= i) {
                return Ok(Err(StreamError::Sum {
                    what: what.into(),
                    index: i,
                }));
            }
            previous = Some(i);
            into[i] = i128::from_le_bytes(le(&rec[2..18]));
        }
    }
    if !values.is_empty() {
        return Ok(Err(StreamError::Both { what: what.into() }));
    }
    Ok(Ok(Stream {
        values,
        sketch: Some(Box::new(k)),
    }))
}

impl PartialStats {
    /// Which part this is: (index, count).
    pub fn part(&self) -> (usize, usize) {
        (self.header.index, self.header.count)
    }

    /// Samples the part read.
    pub fn samples(&self) -> u64 {
        self.header.samples
    }

    /// Row groups the part read.
    pub fn row_groups(&self) -> usize {
        self.header.end_group - self.header.first_group
    }

    /// Writes the part to `path` (atomically: temporary file, sync, rename, directory sync).
    pub fn write(&self, path: &Path) -> Result<(), StatsError> {
        let io = |source| StatsError::Io {
            path: path.to_path_buf(),
            source,
        };
        let header = serde_json::to_vec(&self.header).map_err(|e| io(std::io::Error::other(e)))?;
        let empty = JointValues::default();
        crate::fsio::write_with(path, |mut w| {
            w.write_all(MAGIC)?;
            w.write_all(&(header.len() as u64).to_le_bytes())?;
            w.write_all(&header)?;
            for (e, j, _) in &self.header.joints {
                let v = self.tally.joints.get(&(*e, *j)).unwrap_or(&empty);
                for s in [&v.position, &v.action, &v.delta] {
                    write_stream(&mut w, s)?;
                }
            }
            Ok::<_, std::io::Error>(w)
        })
        .map_err(io)
    }

    /// Reads a part written by [`PartialStats::write`], checking every length against the file's size
    /// before allocating.
    pub fn read(path: &Path) -> Result<PartialStats, StatsError> {
        let bad = |message: String| StatsError::Query {
            path: path.to_path_buf(),
            message,
        };
        let io = |source| StatsError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut f = std::fs::File::open(path).map_err(io)?;
        let size = f.metadata().map_err(io)?.len();
        let mut head = [0u8; 16];
        f.read_exact(&mut head)
            .map_err(|_| bad("too short for a partial statistics file".into()))?;
        if &head[..8] != MAGIC {
            return Err(bad(
                "not a partial statistics file of this version (made by a partial statistics pass)"
                    .into(),
            ));
        }
        let header_len = u64::from_le_bytes(head[8..16].try_into().unwrap_or_default());
        if header_len > MAX_HEADER_BYTES || header_len > size - 16 {
            return Err(bad(format!(
                "header of {header_len} bytes in a file of {size}"
            )));
        }
        let mut text = vec![0u8; header_len as usize];
        f.read_exact(&mut text).map_err(io)?;
        let header: Header =
            serde_json::from_slice(&text).map_err(|e| bad(format!("header: {e}")))?;
        let expected = header
            .joints
            .iter()
            .flat_map(|(_, _, s)| s.iter().map(StreamHeader::bytes))
            .fold(0u64, u64::saturating_add);
        if expected != size - 16 - header_len {
            return Err(bad(format!(
                "the header lists {expected} bytes of values and sketches, the file holds {}",
                size - 16 - header_len
            )));
        }
        // A sketch takes up to 1 MiB in memory whatever its size in the file: bound their number.
        let sketches = header
            .joints
            .iter()
            .flat_map(|(_, _, s)| s.iter())
            .filter(|s| s.sketch.is_some())
            .count() as u64;
        crate::limits::check_budget(
            path,
            "sketched streams",
            sketches.saturating_mul(super::sketch::SKETCH_BYTES),
        )
        .map_err(|e| bad(format!("{}: {}", e.field, e.message)))?;
        if header.first_group > header.end_group
            || header.end_group > header.groups_total
            || header.fills.len() != header.end_group - header.first_group
            || header.index >= header.count
        {
            return Err(bad("inconsistent part or row-group range".into()));
        }
        let mut r = std::io::BufReader::new(f);
        let mut tally = Tally::default();
        for (e, j, streams) in &header.joints {
            let mut read = |i: usize, kind: &str| -> Result<Stream, StatsError> {
                let what = format!("embodiment {e} joint {j} {kind}");
                let s = read_stream(&mut r, &streams[i], &what).map_err(io)?;
                let s = s.map_err(|source| StatsError::Partial {
                    path: path.to_path_buf(),
                    source,
                })?;
                if s.values.len() as u64 > header.exact_limit {
                    return Err(bad(format!(
                        "{what}: {} values held, above the part's exact limit {}",
                        s.values.len(),
                        header.exact_limit
                    )));
                }
                Ok(s)
            };
            let v = JointValues {
                position: read(0, "positions")?,
                action: read(1, "actions")?,
                delta: read(2, "deltas")?,
            };
            tally.joints.insert((*e, *j), v);
        }
        tally.samples = header.samples;
        tally.steps = header.steps;
        tally.valid_steps = header.valid_steps;
        tally.histogram = header.histogram.clone();
        tally.with_clouds = header.with_clouds;
        tally.frames = header.frames;
        tally.empty_frames = header.empty_frames;
        tally.with_instruction = header.with_instruction;
        tally.instructions = header.instructions.clone();
        tally.non_finite = header.non_finite;
        Ok(PartialStats { header, tally })
    }
}

/// The row groups `[first, end)` of part `index` of `count` among `total`.
fn group_range(total: usize, index: usize, count: usize) -> (usize, usize) {
    (total * index / count, total * (index + 1) / count)
}

/// The value pass over part `index` of `count` of the row groups of `files`.
pub(super) fn tally_part(
    files: &[ShardFile<'_>],
    datasets: &[PathBuf],
    index: usize,
    count: usize,
    exact_limit: u64,
    exact_budget: u64,
) -> Result<PartialStats, StatsError> {
    if count == 0 || index >= count {
        return Err(StatsError::Query {
            path: datasets.first().cloned().unwrap_or_default(),
            message: format!("part {index}/{count}: expected 0 <= I < N"),
        });
    }
    let groups = row_groups(files);
    // The plan of the whole split (every part reads the lengths of all row groups), so that each stream is
    // exact or sketched in every part alike.
    let plan = ExactPlan::of(&groups, exact_limit, exact_budget)?;
    let (first, end) = group_range(groups.len(), index, count);
    let window = rayon::current_num_threads().max(1) * 2;
    let mut tally = Tally::default();
    let mut fills = Vec::with_capacity(end - first);
    for chunk in groups[first..end].chunks(window) {
        let parts: Vec<Tally> = chunk
            .par_iter()
            .map(|&(f, g)| row_group(f.reader, g, f.points))
            .collect::<Result<_, _>>()?;
        for mut part in parts {
            fills.push(part.fill);
            part.fill = 0.0;
            tally.merge(part, &plan, exact_limit);
        }
    }
    let header = Header {
        datasets: datasets.iter().map(|d| d.display().to_string()).collect(),
        index,
        count,
        groups_total: groups.len(),
        first_group: first,
        end_group: end,
        exact_limit,
        exact_budget,
        samples: tally.samples,
        steps: tally.steps,
        valid_steps: tally.valid_steps,
        histogram: tally.histogram.clone(),
        with_clouds: tally.with_clouds,
        frames: tally.frames,
        empty_frames: tally.empty_frames,
        fills,
        with_instruction: tally.with_instruction,
        instructions: tally.instructions.clone(),
        non_finite: tally.non_finite,
        joints: tally
            .joints
            .iter()
            .map(|(&(e, j), v)| {
                (
                    e,
                    j,
                    [
                        stream_header(&v.position),
                        stream_header(&v.action),
                        stream_header(&v.delta),
                    ],
                )
            })
            .collect(),
    };
    Ok(PartialStats { header, tally })
}

/// Merges all `count` parts of the row groups of `files` (in any order) into the tally of one pass.
pub(super) fn merge_parts(
    files: &[ShardFile<'_>],
    datasets: &[PathBuf],
    mut parts: Vec<PartialStats>,
    exact_limit: u64,
    exact_budget: u64,
) -> Result<Tally, StatsError> {
    let total: usize = files.iter().map(|f| f.reader.num_row_groups()).sum();
    let names: Vec<String> = datasets.iter().map(|d| d.display().to_string()).collect();
    parts.sort_by_key(|p| p.header.index);
    let bad = |message: String| StatsError::Query {
        path: datasets.first().cloned().unwrap_or_default(),
        message,
    };
    let count = parts.first().map_or(0, |p| p.header.count);
    if parts.len() != count || parts.iter().enumerate().any(|(i, p)| p.header.index != i) {
        let got: Vec<String> = parts
            .iter()
            .map(|p| format!("{}/{}", p.header.index, p.header.count))
            .collect();
        return Err(bad(format!(
            "expected parts 0..{count} of one split once each, got {got:?}"
        )));
    }
    let plan = ExactPlan::of(&row_groups(files), exact_limit, exact_budget)?;
    let mut merged = Tally::default();
    for p in parts {
        let h = &p.header;
        let (first, end) = group_range(total, h.index, count);
        if h.count != count
            || h.groups_total != total
            || (h.first_group, h.end_group) != (first, end)
            || h.datasets != names
            || h.exact_limit != exact_limit
            || h.exact_budget != exact_budget
        {
            return Err(bad(format!(
                "part {}/{} was computed over {} row groups of {:?} with exact quantiles up to {} \
                 values per stream and {} in all; these datasets have {total}, and this run's exact \
                 limit is {exact_limit} with an exact budget of {exact_budget}",
                h.index, h.count, h.groups_total, h.datasets, h.exact_limit, h.exact_budget
            )));
        }
        let fills = h.fills.clone();
        let mut tally = p.tally;
        tally.fill = 0.0;
        merged.merge(tally, &plan, exact_limit);
        for f in fills {
            merged.fill += f;
        }
    }
    Ok(merged)
}
