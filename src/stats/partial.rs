//! Partial statistics, for a split run: the value pass ([`super::values`]) over part I of N of the row
//! groups of a dataset (or mixture), saved to a file; the parts, merged in order, give exactly the values,
//! counters and sums of one pass, so [`super::dataset::compute_from_partials`] reports the same statistics
//! as a single-machine `satdata stats`.
//!
//! Row groups are numbered in file order over all shards of all datasets and cut into N contiguous ranges.
//! A part keeps every finite value (f32) per (embodiment, joint), the integer counters, the instruction set,
//! and the point-fill sum of each row group separately, because adding floating-point sums in another
//! grouping would change their last bits.
//!
//! File layout: the 8 bytes `SATSTAT1`, a little-endian u64 header length, the header as JSON, then for each
//! joint of the header, in order, its position, action and delta values as little-endian f32.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::dataset::StatsError;
use super::values::{JointValues, ShardFile, Tally, row_group};

const MAGIC: &[u8; 8] = b"SATSTAT1";
/// Largest header read (a bound on hostile files).
const MAX_HEADER_BYTES: u64 = 256 << 20;

/// Counters and small sets of a part, and where its value arrays lie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Header {
    datasets: Vec<String>,
    index: usize,
    count: usize,
    groups_total: usize,
    first_group: usize,
    end_group: usize,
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
    /// (embodiment, joint, positions, actions, deltas): value counts, in the order the arrays follow.
    joints: Vec<(u16, u16, u64, u64, u64)>,
}

/// The value pass over part `index` of `count` of some datasets' row groups.
pub struct PartialStats {
    header: Header,
    tally: Tally,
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

    /// Writes the part to `path` (temporary file, sync, rename).
    pub fn write(&self, path: &Path) -> Result<(), StatsError> {
        let io = |p: &Path| {
            let path = p.to_path_buf();
            move |source| StatsError::Io { path, source }
        };
        let tmp = path.with_extension("tmp");
        let header = serde_json::to_vec(&self.header).map_err(|e| StatsError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
        let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        let mut w = BufWriter::new(file);
        w.write_all(MAGIC).map_err(io(&tmp))?;
        w.write_all(&(header.len() as u64).to_le_bytes())
            .map_err(io(&tmp))?;
        w.write_all(&header).map_err(io(&tmp))?;
        for (e, j, ..) in &self.header.joints {
            let v = self.tally.joints.get(&(*e, *j));
            for values in [
                v.map(|v| &v.position),
                v.map(|v| &v.action),
                v.map(|v| &v.delta),
            ]
            .into_iter()
            .flatten()
            {
                for x in values {
                    w.write_all(&x.to_le_bytes()).map_err(io(&tmp))?;
                }
            }
        }
        let file = w.into_inner().map_err(|e| StatsError::Io {
            path: tmp.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))?;
        Ok(())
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
                "not a partial statistics file (from `satdata stats --part I/N --partial-out`)"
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
        let values: u64 = header
            .joints
            .iter()
            .map(|&(_, _, a, b, c)| a.saturating_add(b).saturating_add(c))
            .fold(0u64, u64::saturating_add);
        let expected = values.saturating_mul(4);
        if expected != size - 16 - header_len {
            return Err(bad(format!(
                "the header lists {values} values, the file holds {} bytes of them",
                size - 16 - header_len
            )));
        }
        if header.first_group > header.end_group
            || header.end_group > header.groups_total
            || header.fills.len() != header.end_group - header.first_group
            || header.index >= header.count
        {
            return Err(bad("inconsistent part or row-group range".into()));
        }
        let mut r = std::io::BufReader::new(f);
        let mut read_f32s = |n: u64| -> Result<Vec<f32>, StatsError> {
            let mut bytes = vec![0u8; n as usize * 4];
            r.read_exact(&mut bytes).map_err(io)?;
            Ok(bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect())
        };
        let mut tally = Tally::default();
        for &(e, j, np, na, nd) in &header.joints {
            let v = JointValues {
                position: read_f32s(np)?,
                action: read_f32s(na)?,
                delta: read_f32s(nd)?,
            };
            tally.joints.insert((e, j), v);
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
) -> Result<PartialStats, StatsError> {
    if count == 0 || index >= count {
        return Err(StatsError::Query {
            path: datasets.first().cloned().unwrap_or_default(),
            message: format!("part {index}/{count}: expected 0 <= I < N"),
        });
    }
    let groups: Vec<(&ShardFile<'_>, usize)> = files
        .iter()
        .flat_map(|f| (0..f.reader.num_row_groups()).map(move |g| (f, g)))
        .collect();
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
            tally.merge(part);
        }
    }
    let header = Header {
        datasets: datasets.iter().map(|d| d.display().to_string()).collect(),
        index,
        count,
        groups_total: groups.len(),
        first_group: first,
        end_group: end,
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
                    v.position.len() as u64,
                    v.action.len() as u64,
                    v.delta.len() as u64,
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
    let mut merged = Tally::default();
    for p in parts {
        let h = &p.header;
        let (first, end) = group_range(total, h.index, count);
        if h.count != count
            || h.groups_total != total
            || (h.first_group, h.end_group) != (first, end)
            || h.datasets != names
        {
            return Err(bad(format!(
                "part {}/{} was computed over {} row groups of {:?}; these datasets have {total}",
                h.index, h.count, h.groups_total, h.datasets
            )));
        }
        let fills = h.fills.clone();
        let mut tally = p.tally;
        tally.fill = 0.0;
        merged.merge(tally);
        for f in fills {
            merged.fill += f;
        }
    }
    Ok(merged)
}
