//! Splitting one ingest into independent parts, for many processes or machines.
//!
//! [`Plan::build`] lists the units of work of the sources (the keys of [`Source::list`]: episodes, files,
//! rosbag2 directories, zarr episodes), weighs each by its estimated frames ([`Source::estimate_frames`],
//! else the size of its input in bytes) and deals them into N parts of about equal weight, the same way
//! every time. [`ingest_part`] converts one part into a partial dataset (a dataset plus `part.json`, which
//! records what each unit gave), and [`crate::merge`] joins the partials into the dataset a single-machine
//! ingest would have written, byte for byte.
//!
//! Units are numbered by their position in the concatenated lists of all sources, which is the order a
//! single-machine ingest writes them in.

pub mod part;

use std::collections::BTreeSet;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use crate::progress::Progress;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::codebook::Codebook;
use crate::pipeline::{self, IngestOptions, PipelineError, RunSummary, UnitSelection};
use crate::sources::{Source, SourceError};

pub use part::{PART_FILE, PartRecord, UnitLog, UnitOutcome};

/// Most entries read while summing a directory's size for an estimate (a bound on hostile trees).
const MAX_SIZE_ENTRIES: usize = 100_000;
/// Deepest directory level read while summing a directory's size.
const MAX_SIZE_DEPTH: usize = 8;

/// One part of a split run: part `index` (0-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartSpec {
    /// Which part, 0-based.
    pub index: usize,
    /// How many parts the run is split into.
    pub count: usize,
}

/// Errors of planning a split run.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A source could not list its units.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The part does not exist.
    #[error(
        "part {index}/{count}: expected a part index below the part count, and at least one part"
    )]
    BadPart {
        /// The index given.
        index: usize,
        /// The count given.
        count: usize,
    },
    /// A part string is not `I/N`.
    #[error("`{0}` is not a part: expected I/N with 0 <= I < N, e.g. 0/4")]
    BadPartText(String),
    /// The conversion itself failed.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

impl PartSpec {
    /// A checked part.
    pub fn new(index: usize, count: usize) -> Result<PartSpec, PlanError> {
        if count == 0 || index >= count {
            return Err(PlanError::BadPart { index, count });
        }
        Ok(PartSpec { index, count })
    }
}

impl FromStr for PartSpec {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<PartSpec, PlanError> {
        let bad = || PlanError::BadPartText(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index = i.trim().parse().map_err(|_| bad())?;
        let count = n.trim().parse().map_err(|_| bad())?;
        PartSpec::new(index, count).map_err(|_| bad())
    }
}

impl fmt::Display for PartSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a unit's weight counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateKind {
    /// Frames, as the source estimates them.
    Frames,
    /// Bytes of the unit's input file or directory (the source gives no frame estimate).
    Bytes,
    /// Every unit weighs 1 (no estimate and no input path).
    Units,
}

/// One independent unit of work.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Unit {
    /// Position in the single-machine order (over all sources).
    pub unit: usize,
    /// Index of the source (in the order the sources are given).
    pub source: usize,
    /// The unit's identifier (the episode key id).
    pub id: String,
    /// Its weight.
    pub estimate: u64,
    /// What `estimate` counts.
    pub kind: EstimateKind,
}

/// The units of one part.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlannedPart {
    /// Part index.
    pub part: usize,
    /// Its units, in single-machine order.
    pub units: Vec<usize>,
    /// Sum of their estimates.
    pub estimate: u64,
}

/// Every unit of a run and the part each belongs to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Plan {
    /// SHA-256 (hex) of the units and their assignment: partial datasets of one plan carry the same hash.
    pub plan_hash: String,
    /// Number of parts.
    pub count: usize,
    /// All units, in single-machine order.
    pub units: Vec<Unit>,
    /// The parts.
    pub parts: Vec<PlannedPart>,
}

impl Plan {
    /// Lists the units of `sources` and splits them into `count` parts.
    pub fn build(sources: &[&dyn Source], count: usize) -> Result<Plan, PlanError> {
        if count == 0 {
            return Err(PlanError::BadPart { index: 0, count });
        }
        let mut units = Vec::new();
        for (s, source) in sources.iter().enumerate() {
            let keys = source.list()?;
            let frames: Vec<Option<u64>> = keys.iter().map(|k| source.estimate_frames(k)).collect();
            // One kind per source, so that its units are comparable.
            let all_frames = frames.iter().all(Option::is_some);
            let all_paths = keys.iter().all(|k| k.path.is_some());
            for (key, f) in keys.into_iter().zip(frames) {
                let (estimate, kind) = match (all_frames, all_paths) {
                    (true, _) => (f.unwrap_or(0), EstimateKind::Frames),
                    (false, true) => (
                        key.path.as_deref().map_or(0, input_bytes),
                        EstimateKind::Bytes,
                    ),
                    (false, false) => (1, EstimateKind::Units),
                };
                units.push(Unit {
                    unit: units.len(),
                    source: s,
                    id: key.id,
                    estimate,
                    kind,
                });
            }
        }
        let parts = split(&units, count);
        let plan_hash = plan_hash(&units, &parts);
        Ok(Plan {
            plan_hash,
            count,
            units,
            parts,
        })
    }

    /// The units of one part.
    pub fn part(&self, part: PartSpec) -> Result<&PlannedPart, PlanError> {
        if part.count != self.count {
            return Err(PlanError::BadPart {
                index: part.index,
                count: part.count,
            });
        }
        self.parts.get(part.index).ok_or(PlanError::BadPart {
            index: part.index,
            count: part.count,
        })
    }
}

/// Deals units into `count` parts: heaviest first, each onto the lightest part so far (ties: the lower
/// unit, the lower part), then each part's units back into single-machine order. Deterministic.
pub fn split(units: &[Unit], count: usize) -> Vec<PlannedPart> {
    let mut order: Vec<&Unit> = units.iter().collect();
    order.sort_by(|a, b| b.estimate.cmp(&a.estimate).then(a.unit.cmp(&b.unit)));
    let mut parts: Vec<PlannedPart> = (0..count)
        .map(|part| PlannedPart {
            part,
            units: Vec::new(),
            estimate: 0,
        })
        .collect();
    for u in order {
        // Lightest part; among equals the one with fewer units, then the lowest index.
        let Some(p) = parts
            .iter_mut()
            .min_by_key(|p| (p.estimate, p.units.len(), p.part))
        else {
            break;
        };
        p.units.push(u.unit);
        p.estimate = p.estimate.saturating_add(u.estimate);
    }
    for p in &mut parts {
        p.units.sort_unstable();
    }
    parts
}

fn plan_hash(units: &[Unit], parts: &[PlannedPart]) -> String {
    #[derive(Serialize)]
    struct Hashed<'a> {
        units: &'a [Unit],
        parts: &'a [PlannedPart],
    }
    let json = serde_json::to_vec(&Hashed { units, parts }).unwrap_or_default();
    crate::codebook::hex(&Sha256::digest(&json))
}

/// Bytes of a file, or of the files under a directory (symbolic links not followed; at most
/// [`MAX_SIZE_ENTRIES`] entries and [`MAX_SIZE_DEPTH`] levels are read). Unreadable entries count 0.
pub fn input_bytes(path: &Path) -> u64 {
    fn walk(dir: &Path, depth: usize, budget: &mut usize) -> u64 {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return 0;
        };
        // Sorted, so that the entry budget cuts the same entries every time.
        let mut entries: Vec<std::fs::DirEntry> = entries.flatten().take(*budget).collect();
        entries.sort_by_key(|e| e.file_name());
        let mut total = 0u64;
        for entry in entries {
            if *budget == 0 {
                break;
            }
            *budget -= 1;
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_file() {
                total = total.saturating_add(entry.metadata().map_or(0, |m| m.len()));
            } else if kind.is_dir() && depth < MAX_SIZE_DEPTH {
                total = total.saturating_add(walk(&entry.path(), depth + 1, budget));
            }
        }
        total
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            let mut budget = MAX_SIZE_ENTRIES;
            walk(path, 0, &mut budget)
        }
        Ok(_) => std::fs::metadata(path).map_or(0, |m| m.len()),
        Err(_) => 0,
    }
}

/// Converts one part of the plan of `sources` into a partial dataset in `out`: the same shards a whole
/// ingest writes, of this part's units only, plus [`PART_FILE`] (written before the manifest).
pub fn ingest_part(
    sources: &[&dyn Source],
    codebook: &Codebook,
    out: &Path,
    options: &IngestOptions,
    part: PartSpec,
    progress: &dyn Progress,
) -> Result<(RunSummary, Plan), PlanError> {
    let plan = Plan::build(sources, part.count)?;
    let units: BTreeSet<usize> = plan.part(part)?.units.iter().copied().collect();
    let record = |dir: &Path, log: &[UnitLog]| {
        PartRecord::new(&plan, part, codebook, options, log.to_vec()).write(dir)
    };
    let summary = pipeline::ingest_units(
        sources,
        codebook,
        out,
        options,
        progress,
        Some(&UnitSelection {
            units: &units,
            record: &record,
        }),
    )?;
    Ok((summary, plan))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn units(weights: &[u64]) -> Vec<Unit> {
        weights
            .iter()
            .enumerate()
            .map(|(i, &w)| Unit {
                unit: i,
                source: 0,
                id: format!("u{i}"),
                estimate: w,
                kind: EstimateKind::Frames,
            })
            .collect()
    }

    #[test]
    fn parses_parts() {
        assert_eq!(
            "2/4".parse::<PartSpec>().unwrap(),
            PartSpec { index: 2, count: 4 }
        );
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert!(bad.parse::<PartSpec>().is_err(), "{bad}");
        }
    }

    #[test]
    fn every_unit_in_exactly_one_part_and_balanced() {
        let u = units(&[100, 90, 80, 10, 10, 10, 5, 5, 300]);
        let parts = split(&u, 3);
        let mut all: Vec<usize> = parts.iter().flat_map(|p| p.units.clone()).collect();
        all.sort_unstable();
        assert_eq!(all, (0..u.len()).collect::<Vec<_>>());
        // Heaviest first onto the lightest part, by hand: 300 -> p0; 100 -> p1; 90 -> p2; 80 -> p2 (90 <
        // 100); then 10, 10, 10, 5, 5 all onto p1 (110, 120, 130, 135, 140 stay below p2's 170).
        let loads: Vec<u64> = parts.iter().map(|p| p.estimate).collect();
        assert_eq!(loads, vec![300, 140, 170]);
        assert_eq!(parts[2].units, vec![1, 2]);
        for p in &parts {
            assert!(p.units.windows(2).all(|w| w[0] < w[1]));
        }
        assert_eq!(split(&u, 3), parts, "deterministic");
    }

    #[test]
    fn more_parts_than_units_leaves_parts_empty() {
        let parts = split(&units(&[1, 1]), 4);
        assert_eq!(parts.iter().filter(|p| p.units.is_empty()).count(), 2);
    }
}
