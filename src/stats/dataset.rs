//! Statistics over datasets: composition and data-weighted joint-type frequency with polars lazy scans
//! (only the columns a query needs), exact normalization statistics per (embodiment, joint) and chunk-level
//! health in one parallel pass over the row groups ([`super::values`]).
//!
//! Aggregates of several datasets (a mixture) are merged, and the values whose quantiles are needed are
//! gathered across datasets, so quantiles are exact over the whole mixture (linear interpolation between
//! order statistics, as numpy's default) for every stream of at most [`StatsOptions::exact_limit`] values;
//! larger streams are summarised by the streaming sketch ([`super::sketch`], stated error bound).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use polars::prelude::*;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::values::{JointValues, ShardFile, Tally, tally};
pub use super::{DEFAULT_EXACT_BUDGET, DEFAULT_EXACT_LIMIT};
pub use super::{Health, StatsError, Summary};

use crate::codebook::{CodebookSnapshot, Embodiment, Vocabulary};
use crate::shard::{Dataset, ShardReader, columns};

/// What composition rows group by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GroupBy {
    /// Source name.
    Source,
    /// human / robot / sim.
    Domain,
    /// Embodiment name.
    Embodiment,
}

impl GroupBy {
    fn column(self) -> &'static str {
        match self {
            GroupBy::Source => columns::SOURCE,
            GroupBy::Domain => columns::DOMAIN,
            GroupBy::Embodiment => columns::EMBODIMENT,
        }
    }
}

impl std::str::FromStr for GroupBy {
    type Err = crate::UnknownValue;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "source" => Ok(GroupBy::Source),
            "domain" => Ok(GroupBy::Domain),
            "embodiment" => Ok(GroupBy::Embodiment),
            o => Err(crate::UnknownValue::new(
                "grouping",
                o,
                "source, domain or embodiment",
            )),
        }
    }
}

/// One composition row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompositionRow {
    /// Group value (source, domain or embodiment name).
    pub group: String,
    /// Samples.
    pub samples: u64,
    /// Share of all samples.
    pub sample_share: f64,
    /// Episodes (gap-free segments count as episodes of their own).
    pub episodes: u64,
    /// Resampled frames.
    pub frames: u64,
    /// Hours of data (frames / fps).
    pub hours: f64,
    /// Share of all hours.
    pub hour_share: f64,
}

/// One data-weighted joint-type row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DataFrequencyRow {
    /// Joint type (MCP, PIP, wrist, ...).
    pub function: String,
    /// Rotation axis name.
    pub rotation: String,
    /// Joint tokens in the data.
    pub tokens: u64,
    /// Share of all tokens.
    pub share: f64,
    /// Embodiments contributing, by name.
    pub embodiments: Vec<String>,
}

/// Normalization statistics of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointNormalization {
    /// Joint index in the embodiment.
    pub index: u16,
    /// Joint name.
    pub name: String,
    /// Codebook limits.
    pub lower: f64,
    /// Codebook limits.
    pub upper: f64,
    /// Measured positions at the anchor frames (`state`).
    pub position: Summary,
    /// Action values of the valid steps of the action chunks.
    pub action: Option<Summary>,
    /// Per-step deltas of the action chunks (valid steps after the first); none when T = 1.
    pub delta: Option<Summary>,
}

/// Normalization statistics of one embodiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmbodimentNormalization {
    /// Embodiment id.
    pub id: u16,
    /// Embodiment name.
    pub name: String,
    /// Joints present in the data, by index.
    pub joints: Vec<JointNormalization>,
}

/// The normalization file (`stats/normalization.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Always `satdata-normalization`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// How quantiles are computed.
    pub quantiles: String,
    /// Datasets the statistics cover (as given).
    pub datasets: Vec<String>,
    /// Per embodiment.
    pub embodiments: Vec<EmbodimentNormalization>,
}

/// Everything `satdata stats DATASET...` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetStats {
    /// Datasets read.
    pub datasets: Vec<String>,
    /// Shards skipped because `allow_missing` was set.
    pub missing_shards: Vec<String>,
    /// Rows read.
    pub rows: u64,
    /// Bytes of shard files read.
    pub bytes: u64,
    /// Composition.
    pub by: GroupBy,
    /// Composition rows, largest first.
    pub composition: Vec<CompositionRow>,
    /// Data-weighted joint-type frequency, most frequent first.
    pub frequency: Vec<DataFrequencyRow>,
    /// Normalization statistics.
    pub normalization: Normalization,
    /// Health.
    pub health: Health,
    /// The definitions of the embodiments in the data, from the datasets' own codebook snapshots (so
    /// custom embodiments count like built-in ones), in id order.
    #[serde(skip)]
    pub embodiments: Vec<Embodiment>,
    /// The vocabulary of the first dataset's snapshot.
    #[serde(skip)]
    pub vocabulary: Vocabulary,
}

/// Options of a statistics run.
#[derive(Debug, Clone, Copy)]
pub struct StatsOptions {
    /// Composition grouping.
    pub by: GroupBy,
    /// Go on without shards that are missing.
    pub allow_missing: bool,
    /// Values per stream (embodiment, joint, kind) up to which quantiles are exact; a longer stream is
    /// summarised by the streaming sketch. Bounds the memory of the value pass to about 4 bytes times
    /// this per stream, plus one sketch (at most 1 MiB) per sketched stream.
    pub exact_limit: u64,
    /// Values held exactly over all streams: streams are kept exact shortest first while they fit (see
    /// `stats::values::ExactPlan`), the rest are sketched. Bounds the value pass to 4 bytes times this
    /// plus one sketch (at most 1 MiB) per sketched stream, whatever the size of the datasets.
    pub exact_budget: u64,
}

impl Default for StatsOptions {
    fn default() -> Self {
        StatsOptions {
            by: GroupBy::Source,
            allow_missing: false,
            exact_limit: DEFAULT_EXACT_LIMIT,
            exact_budget: DEFAULT_EXACT_BUDGET,
        }
    }
}

struct Opened {
    dir: PathBuf,
    files: Vec<PathBuf>,
    /// The shards of `files`, opened (footer read) once.
    readers: Vec<ShardReader>,
    fps: f64,
    points: usize,
    codebook: CodebookSnapshot,
}

fn opened(
    dir: &Path,
    options: &StatsOptions,
    missing: &mut Vec<String>,
) -> Result<Opened, StatsError> {
    let ds = Dataset::open(dir)?;
    let mut files = Vec::new();
    let mut readers = Vec::new();
    for path in ds.shard_paths() {
        if !path.exists() {
            if options.allow_missing {
                missing.push(path.display().to_string());
                continue;
            }
            return Err(StatsError::Missing { path });
        }
        let reader = ShardReader::open(&path)?;
        let version = reader
            .schema()
            .metadata()
            .get("satdata.version")
            .cloned()
            .unwrap_or_else(|| "missing".into());
        if version != crate::shard::schema::FORMAT_VERSION.to_string() {
            return Err(StatsError::Version {
                path,
                found: version,
                expected: crate::shard::schema::FORMAT_VERSION,
            });
        }
        files.push(path);
        readers.push(reader);
    }
    Ok(Opened {
        dir: dir.to_path_buf(),
        files,
        readers,
        fps: ds.manifest.params.fps,
        points: ds.manifest.params.points,
        codebook: ds.manifest.codebook,
    })
}

/// Shards per polars query. Composition and joint frequency run over groups of this many shards and are
/// summed in Rust, so their memory is bounded by one group, not by the dataset (a query over every shard
/// at once holds the exploded joint columns of the whole dataset: 1.7 GB at 20 GB of shards). One shard
/// per query is as fast as four on the scale datasets (540 MB shards) and holds a quarter of the memory:
/// the stats peak RSS at 5 and 19 GB fell from 272 and 306 MiB to 157 and 171 MiB.
const SHARDS_PER_QUERY: usize = 1;

fn scan(files: &[PathBuf]) -> PolarsResult<LazyFrame> {
    let paths: Vec<PlRefPath> = files
        .iter()
        .map(|p| PlRefPath::from(p.to_string_lossy().as_ref()))
        .collect();
    LazyFrame::scan_parquet_files(paths.into_iter().collect(), ScanArgsParquet::default())
}

/// Runs a query on each group of [`SHARDS_PER_QUERY`] shards of `o` and hands each result to `each`; on
/// failure, finds the shard at fault by running the query on each file of the group alone.
fn run(
    o: &Opened,
    query: impl Fn(LazyFrame) -> LazyFrame,
    mut each: impl FnMut(&DataFrame) -> Result<(), StatsError>,
) -> Result<(), StatsError> {
    for group in o.files.chunks(SHARDS_PER_QUERY) {
        let df = match scan(group).and_then(|lf| query(lf).collect()) {
            Ok(df) => df,
            Err(e) => {
                for f in group {
                    let r = scan(std::slice::from_ref(f)).and_then(|lf| query(lf).collect());
                    if let Err(source) = r {
                        return Err(StatsError::Polars {
                            path: f.clone(),
                            source,
                        });
                    }
                }
                return Err(StatsError::Polars {
                    path: o.dir.clone(),
                    source: e,
                });
            }
        };
        each(&df)?;
    }
    Ok(())
}

fn query_err(path: &Path) -> impl Fn(PolarsError) -> StatsError + '_ {
    move |source| StatsError::Polars {
        path: path.to_path_buf(),
        source,
    }
}

const EXPLODE: ExplodeOptions = ExplodeOptions {
    empty_as_null: false,
    keep_nulls: false,
};

fn names(cols: &[&str]) -> Selector {
    by_name(cols.iter().map(|c| PlSmallStr::from(*c)), true, false)
}

/// Computes the statistics of `datasets` (one dataset or a mixture).
pub fn compute(datasets: &[PathBuf], options: &StatsOptions) -> Result<DatasetStats, StatsError> {
    compute_with(datasets, options, |files| {
        tally(files, options.exact_limit, options.exact_budget)
    })
}

/// The value pass of part `index` of `count` of the row groups of `datasets`, for a split run (merge the
/// parts with [`compute_from_partials`]).
pub fn compute_partial(
    datasets: &[PathBuf],
    options: &StatsOptions,
    index: usize,
    count: usize,
) -> Result<super::partial::PartialStats, StatsError> {
    let mut missing = Vec::new();
    let opened: Vec<Opened> = datasets
        .iter()
        .map(|d| self::opened(d, options, &mut missing))
        .collect::<Result<_, _>>()?;
    let files = shard_files(&opened);
    super::partial::tally_part(
        &files,
        datasets,
        index,
        count,
        options.exact_limit,
        options.exact_budget,
    )
}

/// [`compute`], with the value pass taken from the parts of a split run instead of read here: the same
/// statistics, exactly.
pub fn compute_from_partials(
    datasets: &[PathBuf],
    options: &StatsOptions,
    parts: Vec<super::partial::PartialStats>,
) -> Result<DatasetStats, StatsError> {
    compute_with(datasets, options, |files| {
        super::partial::merge_parts(
            files,
            datasets,
            parts,
            options.exact_limit,
            options.exact_budget,
        )
    })
}

fn shard_files(opened: &[Opened]) -> Vec<ShardFile<'_>> {
    opened
        .iter()
        .flat_map(|o| {
            o.readers.iter().map(|reader| ShardFile {
                reader,
                points: o.points,
            })
        })
        .collect()
}

fn compute_with(
    datasets: &[PathBuf],
    options: &StatsOptions,
    pass: impl FnOnce(&[ShardFile<'_>]) -> Result<Tally, StatsError>,
) -> Result<DatasetStats, StatsError> {
    let mut missing = Vec::new();
    let opened: Vec<Opened> = datasets
        .iter()
        .map(|d| self::opened(d, options, &mut missing))
        .collect::<Result<_, _>>()?;
    let opened: Vec<Opened> = opened.into_iter().filter(|o| !o.files.is_empty()).collect();
    if opened.is_empty() {
        return Err(StatsError::Empty);
    }
    let bytes = opened
        .iter()
        .flat_map(|o| o.files.iter())
        .map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0))
        .sum();

    let composition = composition(&opened, options.by)?;
    let rows: u64 = composition.iter().map(|r| r.samples).sum();
    let frequency = frequency(&opened)?;
    let files = shard_files(&opened);
    let tally = pass(&files)?;
    let health = tally.health();
    let normalization = normalization(&opened, datasets, tally.joints, options);
    Ok(DatasetStats {
        datasets: datasets.iter().map(|d| d.display().to_string()).collect(),
        missing_shards: missing,
        rows,
        bytes,
        by: options.by,
        composition,
        frequency,
        embodiments: present_embodiments(&opened, &normalization),
        vocabulary: vocabulary(&opened).clone(),
        normalization,
        health,
    })
}

/// The snapshot definitions of the embodiments that have data (first dataset that has each id wins).
fn present_embodiments(opened: &[Opened], normalization: &Normalization) -> Vec<Embodiment> {
    normalization
        .embodiments
        .iter()
        .filter_map(|e| opened.iter().find_map(|o| o.codebook.embodiment(e.id)))
        .cloned()
        .collect()
}

fn strings(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<String>, StatsError> {
    let s = df
        .column(name)
        .and_then(|c| c.cast(&DataType::String))
        .map_err(query_err(path))?;
    let ca = s.str().map_err(query_err(path))?.clone();
    Ok(ca.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

fn numbers(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<f64>, StatsError> {
    let s = df
        .column(name)
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(query_err(path))?;
    let ca = s.f64().map_err(query_err(path))?.clone();
    Ok(ca.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

fn composition(opened: &[Opened], by: GroupBy) -> Result<Vec<CompositionRow>, StatsError> {
    // group -> (samples, episodes, frames, hours)
    let mut acc: BTreeMap<String, (u64, u64, u64, f64)> = BTreeMap::new();
    let key = by.column();
    for o in opened {
        // episode -> (group, frames), and samples per group, in one pass: an episode has one source, domain
        // and embodiment, but its rows may lie in several shards of different query groups.
        let mut episodes: BTreeMap<String, (String, f64)> = BTreeMap::new();
        run(
            o,
            |lf| {
                lf.group_by([col(columns::EPISODE_ID), col(key)])
                    .agg([len().alias("samples"), col(columns::SEGMENT_FRAMES).first()])
            },
            |segments| {
                let ids = strings(segments, columns::EPISODE_ID, &o.dir)?;
                let groups = strings(segments, key, &o.dir)?;
                let counts = numbers(segments, "samples", &o.dir)?;
                let frames = numbers(segments, columns::SEGMENT_FRAMES, &o.dir)?;
                for (((id, g), n), f) in ids.into_iter().zip(groups).zip(counts).zip(frames) {
                    acc.entry(g.clone()).or_default().0 += n as u64;
                    episodes.entry(id).or_insert((g, f));
                }
                Ok(())
            },
        )?;
        // group -> (episodes, frames) of this dataset; hours from the summed frames, as one query gave them.
        let mut per_group: BTreeMap<String, (u64, f64)> = BTreeMap::new();
        for (g, f) in episodes.into_values() {
            let e = per_group.entry(g).or_default();
            e.0 += 1;
            e.1 += f;
        }
        for (g, (e, f)) in per_group {
            let a = acc.entry(g).or_default();
            a.1 += e;
            a.2 += f as u64;
            a.3 += f / o.fps / 3600.0;
        }
    }
    let total_samples: u64 = acc.values().map(|a| a.0).sum();
    let total_hours: f64 = acc.values().map(|a| a.3).sum();
    let mut rows: Vec<CompositionRow> = acc
        .into_iter()
        .map(
            |(group, (samples, episodes, frames, hours))| CompositionRow {
                group,
                samples,
                sample_share: samples as f64 / total_samples.max(1) as f64,
                episodes,
                frames,
                hours,
                hour_share: if total_hours > 0.0 {
                    hours / total_hours
                } else {
                    0.0
                },
            },
        )
        .collect();
    rows.sort_by(|a, b| b.samples.cmp(&a.samples).then(a.group.cmp(&b.group)));
    Ok(rows)
}

fn vocabulary(opened: &[Opened]) -> &Vocabulary {
    &opened[0].codebook.vocabulary
}

fn embodiment_name(opened: &[Opened], id: u16) -> String {
    opened
        .iter()
        .find_map(|o| o.codebook.embodiment(id).map(|e| e.name.clone()))
        .unwrap_or_else(|| format!("#{id}"))
}

fn frequency(opened: &[Opened]) -> Result<Vec<DataFrequencyRow>, StatsError> {
    let v = vocabulary(opened);
    let mut acc: BTreeMap<(String, String), (u64, BTreeSet<String>)> = BTreeMap::new();
    for o in opened {
        run(
            o,
            |lf| {
                lf.select([
                    col(columns::EMBODIMENT_ID),
                    col(columns::JOINT_FUNCTION),
                    col(columns::JOINT_ROTATION),
                ])
                .explode(
                    names(&[columns::JOINT_FUNCTION, columns::JOINT_ROTATION]),
                    EXPLODE,
                )
                .group_by([
                    col(columns::EMBODIMENT_ID),
                    col(columns::JOINT_FUNCTION),
                    col(columns::JOINT_ROTATION),
                ])
                .agg([len().alias("tokens")])
            },
            |df| {
                let e = numbers(df, columns::EMBODIMENT_ID, &o.dir)?;
                let f = numbers(df, columns::JOINT_FUNCTION, &o.dir)?;
                let r = numbers(df, columns::JOINT_ROTATION, &o.dir)?;
                let n = numbers(df, "tokens", &o.dir)?;
                for i in 0..df.height() {
                    let function = v
                        .function(f[i] as u16)
                        .map_or_else(|| format!("#{}", f[i]), |x| x.joint_type.clone());
                    let rotation = v
                        .rotation(r[i] as u16)
                        .map_or_else(|| format!("#{}", r[i]), |x| x.name.clone());
                    let a = acc.entry((function, rotation)).or_default();
                    a.0 += n[i] as u64;
                    a.1.insert(embodiment_name(opened, e[i] as u16));
                }
                Ok(())
            },
        )?;
    }
    let total: u64 = acc.values().map(|a| a.0).sum();
    let mut rows: Vec<DataFrequencyRow> = acc
        .into_iter()
        .map(|((function, rotation), (tokens, embs))| DataFrequencyRow {
            function,
            rotation,
            tokens,
            share: tokens as f64 / total.max(1) as f64,
            embodiments: embs.into_iter().collect(),
        })
        .collect();
    rows.sort_by(|a, b| {
        b.tokens
            .cmp(&a.tokens)
            .then(a.function.cmp(&b.function))
            .then(a.rotation.cmp(&b.rotation))
    });
    Ok(rows)
}

/// Long frames (embodiment_id, joint_index, value) of one kind of value, over all datasets.
/// Normalization statistics from the values the pass gathered (summaries of the joints in parallel).
fn normalization(
    opened: &[Opened],
    datasets: &[PathBuf],
    joints: BTreeMap<(u16, u16), JointValues>,
    options: &StatsOptions,
) -> Normalization {
    type Summaries = (Option<Summary>, Option<Summary>, Option<Summary>);
    let mut joints: Vec<((u16, u16), JointValues)> = joints.into_iter().collect();
    let summaries: Vec<((u16, u16), Summaries)> = joints
        .par_iter_mut()
        .map(|(key, v)| {
            let s = (
                v.position.summarize(),
                v.action.summarize(),
                v.delta.summarize(),
            );
            (*key, s)
        })
        .collect();
    let sketched = summaries.iter().any(|(_, (p, a, d))| {
        [p, a, d]
            .iter()
            .any(|s| s.as_ref().is_some_and(|s| s.sketched))
    });
    let mut embodiments: BTreeMap<u16, EmbodimentNormalization> = BTreeMap::new();
    for ((e, j), (position, action, delta)) in summaries {
        let Some(position) = position else { continue };
        let emb = opened.iter().find_map(|o| o.codebook.embodiment(e));
        let entry = embodiments
            .entry(e)
            .or_insert_with(|| EmbodimentNormalization {
                id: e,
                name: embodiment_name(opened, e),
                joints: Vec::new(),
            });
        let joint = emb.and_then(|m| m.joints.get(usize::from(j)));
        entry.joints.push(JointNormalization {
            index: j,
            name: joint.map_or_else(|| format!("#{j}"), |x| x.name.clone()),
            lower: joint.map_or(f64::NAN, |x| x.lower),
            upper: joint.map_or(f64::NAN, |x| x.upper),
            position,
            action,
            delta,
        });
    }
    Normalization {
        format: "satdata-normalization".into(),
        version: 1,
        quantiles: quantiles_method(options.exact_limit, options.exact_budget, sketched),
        datasets: datasets.iter().map(|d| d.display().to_string()).collect(),
        embodiments: embodiments.into_values().collect(),
    }
}

/// The `quantiles` text of the normalization file: the exact rule, and the sketch's bound when a stream
/// was sketched (those summaries say `"sketched": true`).
fn quantiles_method(exact_limit: u64, exact_budget: u64, sketched: bool) -> String {
    if !sketched {
        return "exact: linear interpolation between order statistics (numpy's default)".into();
    }
    format!(
        "exact: linear interpolation between order statistics (numpy's default), for streams of at most \
         {exact_limit} values, the shortest first while all of them hold at most {exact_budget}; the others \
         (marked sketched) estimate each order statistic within max(2^-8 |x|, 2^-134) of the exact x"
    )
}

/// Writes `normalization` to `DATASET/stats/normalization.json` (temporary file, then rename).
pub fn write_normalization(
    dataset: &Path,
    normalization: &Normalization,
) -> Result<PathBuf, StatsError> {
    let dir = dataset.join(crate::shard::manifest::STATS_DIR);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| StatsError::Io { path, source }
    };
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let path = dir.join("normalization.json");
    let mut text = serde_json::to_string_pretty(normalization).map_err(|e| StatsError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    crate::fsio::write_atomic(&path, text.as_bytes()).map_err(io(&path))?;
    Ok(path)
}
