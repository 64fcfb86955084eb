//! The one data flow: `Source -> Episode -> resample -> chunk (+ point clouds) -> ShardWriter`.
//!
//! Episodes are loaded and prepared in parallel (rayon) in windows, while a writer thread writes the previous
//! window in order, so output order (and bytes) never depend on scheduling. An episode that fails is skipped
//! and reported; the manifest is written last.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::sync_channel;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::chunk::{self, ChunkOptions};
use crate::codebook::Codebook;
use crate::episode::{Episode, JointMatrix};
use crate::plan::{UnitLog, UnitOutcome};
use crate::pointcloud::{self, CloudOptions, PreparedCloud};
use crate::progress::Progress;
use crate::resample::{self, Interp, ResampleOptions};
use crate::shard::build::{BuildDir, ItemRecord, Outcome, WrittenEpisode};
use crate::shard::manifest::{DatasetParams, Manifest, SkippedEpisode, SourceEntry, Totals};
use crate::shard::{JointTokens, Sample, ShapeParams, ShardError, ShardWriter, ShardWriterOptions};
use crate::sources::{EpisodeKey, Source, SourceError};

/// Everything that shapes a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct IngestOptions {
    /// Resampling (target fps, gap and staleness bounds).
    pub resample: ResampleOptions,
    /// Chunking (T, T_o, stride, padding).
    pub chunk: ChunkOptions,
    /// Point-cloud preparation (N, crop, voxel).
    pub clouds: CloudOptions,
    /// Shard sizes and compression.
    pub writer: ShardWriterOptions,
    /// Replace an existing dataset (built beside it, swapped in on success).
    pub overwrite: bool,
    /// Go on from an interrupted build of the same inputs and options.
    pub resume: bool,
    /// Values beyond the codebook's joint limits: clamp or keep (counted either way).
    pub limits: crate::joint_limits::LimitPolicy,
}

impl Default for IngestOptions {
    fn default() -> Self {
        Self {
            resample: ResampleOptions {
                fps: 30.0,
                max_gap: 0.25,
                cloud_staleness: 0.1,
            },
            chunk: ChunkOptions {
                horizon: 16,
                obs_horizon: 2,
                stride: 1,
                max_pad: 15,
            },
            clouds: CloudOptions {
                points: 1024,
                crop: None,
                voxel: None,
            },
            writer: ShardWriterOptions::default(),
            overwrite: false,
            resume: false,
            limits: crate::joint_limits::LimitPolicy::default(),
        }
    }
}

/// Errors that stop a whole run (single episodes fail alone and are reported instead).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Reading or writing the dataset failed.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A source could not list its inputs.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// An option value is out of range.
    #[error("{0}")]
    InvalidOption(#[from] crate::InvalidOption),
}

/// What a run did, for the terminal summary and `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// The dataset directory.
    pub dataset: PathBuf,
    /// Episodes written.
    pub episodes: u64,
    /// Episodes skipped, with reasons.
    pub skipped: Vec<SkippedEpisode>,
    /// Samples written.
    pub samples: u64,
    /// Shard files.
    pub shards: usize,
    /// Bytes of shard files.
    pub bytes: u64,
    /// Resampled frames.
    pub frames: u64,
    /// Gaps that split episodes.
    pub gaps: u64,
    /// Frames without a fresh point cloud.
    pub frames_without_cloud: u64,
    /// Wall time (seconds).
    pub seconds: f64,
    /// Per-source counts.
    pub sources: Vec<SourceEntry>,
    /// Joint values beyond the codebook limits, per joint, and the policy applied to them.
    pub limits: crate::joint_limits::LimitReport,
}

/// An episode turned into samples, with the counts the journal keeps of it.
struct PreparedEpisode {
    counts: WrittenEpisode,
    samples: Vec<Sample>,
}

type Prepared = Vec<Result<PreparedEpisode, SkippedEpisode>>;

/// The reason given for an episode whose id an earlier episode of the same source has.
pub const DUPLICATE_REASON: &str = "duplicate episode id: an earlier episode of this source has it";

/// Records what each converted unit gave (into the directory being built), for a part of a split run.
pub type RecordUnits<'a> = dyn Fn(&Path, &[UnitLog]) -> Result<(), ShardError> + Sync + 'a;

/// Some of the units of work of a run (one part of a split run, see [`crate::plan`]).
pub struct UnitSelection<'a> {
    /// Units to convert, by position in the concatenated [`Source::list`]s of all sources.
    pub units: &'a BTreeSet<usize>,
    /// Called with the directory being built and what each converted unit gave, after the shards and
    /// before the manifest.
    pub record: &'a RecordUnits<'a>,
}

/// Builds a dataset in `out` from `sources`.
///
/// The dataset is built beside `out` and swapped in only when complete ([`crate::shard::build`]), under a
/// lock on `out`; with `options.resume` an interrupted build of the same inputs and options goes on from
/// its completed shards, and gives the same bytes as an uninterrupted one. A panic while loading or
/// preparing one episode fails that episode alone.
pub fn ingest(
    sources: &[&dyn Source],
    codebook: &Codebook,
    out: &Path,
    options: &IngestOptions,
    progress: &dyn Progress,
) -> Result<RunSummary, PipelineError> {
    ingest_units(sources, codebook, out, options, progress, None)
}

/// [`ingest`] of only the units in `selection` (all units when `None`).
pub fn ingest_units(
    sources: &[&dyn Source],
    codebook: &Codebook,
    out: &Path,
    options: &IngestOptions,
    progress: &dyn Progress,
    selection: Option<&UnitSelection>,
) -> Result<RunSummary, PipelineError> {
    let started = Instant::now();
    check_options(options)?;
    let mut items: Vec<(usize, EpisodeKey)> = Vec::new();
    for (s, source) in sources.iter().enumerate() {
        items.extend(source.list()?.into_iter().map(|k| (s, k)));
    }
    let (units, items): (Vec<usize>, Vec<(usize, EpisodeKey)>) = items
        .into_iter()
        .enumerate()
        .filter(|(u, _)| selection.is_none_or(|sel| sel.units.contains(u)))
        .unzip();
    let run = run_description(sources, options, items.len());
    let (mut build, resume) = BuildDir::begin(out, options.overwrite, options.resume, &run)?;
    let resume = resume.unwrap_or_default();
    progress.start(items.len() as u64);

    let params = ShapeParams {
        horizon: options.chunk.horizon,
        obs_horizon: options.chunk.obs_horizon,
        points: options.clouds.points,
    };
    let writer = ShardWriter::resume(
        build.dir(),
        params,
        options.writer,
        resume.shards.clone(),
        resume.samples,
    )?;
    let window = (rayon::current_num_threads() * 4).max(4);
    let (tx, rx) = sync_channel::<Vec<(usize, (usize, Prepared))>>(1);

    let names: Vec<String> = sources.iter().map(|s| s.name().to_string()).collect();
    let mut c = Collected {
        totals: Totals::default(),
        skipped: Vec::new(),
        per_source: vec![(0, 0); names.len()],
        embodiments: BTreeSet::new(),
        shards: Vec::new(),
        seen: HashSet::new(),
        log: Vec::new(),
        limits: crate::joint_limits::LimitReport {
            policy: options.limits,
            ..Default::default()
        },
    };
    // Inputs whose samples are all in the completed shards: counted from the journal, not loaded again.
    for record in &resume.items {
        for outcome in &record.outcomes {
            c.apply(record.source, outcome.clone());
        }
        if selection.is_some() {
            c.log.push(unit_log(
                units[record.item],
                record.source,
                &record.outcomes,
            ));
        }
    }
    let first = resume.items.len();
    // Samples of the first input to load that are already in the completed shards.
    let replayed: u64 = resume
        .items
        .iter()
        .flat_map(|r| &r.outcomes)
        .map(|o| match o {
            Outcome::Written(e) => e.samples,
            Outcome::Skipped(_) => 0,
        })
        .sum();
    let mut already_written = resume.samples - replayed;
    progress.advance(first as u64);

    let build_ref = &mut build;
    let collected: Result<Collected, ShardError> = std::thread::scope(|scope| {
        let handle = scope.spawn(move || -> Result<Collected, ShardError> {
            let mut writer = writer;
            let mut recorded = writer.finished().len();
            for batch in rx {
                for (item, (s, results)) in batch {
                    let mut outcomes = Vec::new();
                    let mut to_write = Vec::new();
                    for r in results {
                        let outcome = match r {
                            Ok(ep) if c.seen.contains(&(s, ep.counts.id.clone())) => {
                                Outcome::Skipped(SkippedEpisode {
                                    source: names[s].clone(),
                                    episode: ep.counts.id,
                                    reason: DUPLICATE_REASON.into(),
                                })
                            }
                            Ok(ep) => {
                                to_write.extend(ep.samples);
                                Outcome::Written(ep.counts)
                            }
                            Err(skip) => Outcome::Skipped(skip),
                        };
                        c.apply(s, outcome.clone());
                        outcomes.push(outcome);
                    }
                    if selection.is_some() {
                        c.log.push(unit_log(units[item], s, &outcomes));
                    }
                    build_ref.record_item(&ItemRecord {
                        item,
                        source: s,
                        outcomes,
                    })?;
                    let skip = std::mem::take(&mut already_written) as usize;
                    for sample in to_write.into_iter().skip(skip) {
                        writer.write(sample)?;
                        if writer.finished().len() > recorded {
                            build_ref.record_shards(&writer.finished()[recorded..])?;
                            recorded = writer.finished().len();
                        }
                    }
                    progress.step();
                    progress.samples(c.totals.samples);
                }
            }
            c.shards = writer.finish()?;
            Ok(c)
        });
        let todo = &items[first..];
        for (k, chunk) in todo.chunks(window).enumerate() {
            let prepared: Vec<(usize, (usize, Prepared))> = chunk
                .par_iter()
                .enumerate()
                .map(|(j, (s, key))| {
                    let item = first + k * window + j;
                    (
                        item,
                        (*s, load_and_prepare(sources[*s], key, codebook, options)),
                    )
                })
                .collect();
            if tx.send(prepared).is_err() {
                break; // the writer failed; its error is returned below
            }
        }
        drop(tx);
        handle
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p))
    });
    let c = collected?;

    let mut manifest = Manifest::new(
        DatasetParams {
            horizon: options.chunk.horizon,
            obs_horizon: options.chunk.obs_horizon,
            stride: options.chunk.stride,
            max_pad: options.chunk.max_pad,
            fps: options.resample.fps,
            points: options.clouds.points,
            max_gap: options.resample.max_gap,
            cloud_staleness: options.resample.cloud_staleness,
            crop: options.clouds.crop,
            voxel: options.clouds.voxel,
        },
        codebook.snapshot(&c.embodiments.iter().copied().collect::<Vec<_>>()),
    );
    manifest.sources = sources
        .iter()
        .zip(&c.per_source)
        .map(|(s, (ok, failed))| SourceEntry {
            name: s.name().to_string(),
            inputs: s.inputs(),
            options: sorted_options(*s),
            episodes: *ok,
            episodes_failed: *failed,
        })
        .collect();
    manifest.totals = c.totals.clone();
    manifest.shards = c.shards.clone();
    manifest.skipped = c.skipped.clone();
    manifest.limits = c.limits.clone();
    if let Some(sel) = selection {
        (sel.record)(build.dir(), &c.log)?;
    }
    manifest.write(build.dir())?;
    build.commit()?;

    Ok(RunSummary {
        dataset: out.to_path_buf(),
        episodes: c.totals.episodes,
        skipped: c.skipped,
        samples: c.totals.samples,
        shards: c.shards.len(),
        bytes: c.shards.iter().map(|s| s.bytes).sum(),
        frames: c.totals.frames,
        gaps: c.totals.gaps,
        frames_without_cloud: c.totals.frames_without_cloud,
        seconds: started.elapsed().as_secs_f64(),
        sources: manifest.sources,
        limits: c.limits,
    })
}

/// What the collector has counted so far.
struct Collected {
    totals: Totals,
    skipped: Vec<SkippedEpisode>,
    per_source: Vec<(usize, usize)>,
    embodiments: BTreeSet<u16>,
    shards: Vec<crate::shard::ShardEntry>,
    seen: HashSet<(usize, String)>,
    limits: crate::joint_limits::LimitReport,
    /// Per converted unit, what it gave (kept only for a part of a split run).
    log: Vec<UnitLog>,
}

/// What one unit of work gave, for the part record of a split run.
fn unit_log(unit: usize, source: usize, outcomes: &[Outcome]) -> UnitLog {
    UnitLog {
        unit,
        source,
        outcomes: outcomes
            .iter()
            .map(|o| match o {
                Outcome::Written(e) => UnitOutcome::Episode(e.clone()),
                Outcome::Skipped(skip) => UnitOutcome::Skipped(skip.clone()),
            })
            .collect(),
    }
}

impl Collected {
    /// Counts one episode's outcome (live or replayed from the journal).
    fn apply(&mut self, s: usize, outcome: Outcome) {
        match outcome {
            Outcome::Written(WrittenEpisode {
                id,
                embodiment_id,
                samples,
                segments,
                frames,
                gaps,
                frames_without_cloud,
                embodiment,
                beyond_limits,
            }) => {
                self.limits.add(&embodiment, &beyond_limits);
                self.seen.insert((s, id));
                self.per_source[s].0 += 1;
                self.totals.episodes += 1;
                self.totals.segments += segments;
                self.totals.frames += frames;
                self.totals.gaps += gaps;
                self.totals.frames_without_cloud += frames_without_cloud;
                self.totals.samples += samples;
                self.embodiments.insert(embodiment_id);
            }
            Outcome::Skipped(skip) => {
                self.per_source[s].1 += 1;
                self.skipped.push(skip);
            }
        }
    }
}

/// What must match for a build to be resumed: the satdata version, the options that shape the data, the
/// sources and their inputs.
fn run_description(sources: &[&dyn Source], options: &IngestOptions, items: usize) -> String {
    let shaping = IngestOptions {
        overwrite: false,
        resume: false,
        ..options.clone()
    };
    let mut text = format!(
        "satdata {}\n{shaping:?}\ninputs to load: {items}\n",
        env!("CARGO_PKG_VERSION")
    );
    for s in sources {
        text.push_str(&format!(
            "source {} {:?} {}\n",
            s.name(),
            s.inputs(),
            sorted_options(*s)
        ));
    }
    text
}

/// A source's options with sorted keys ([`crate::fsio::sorted_json`]), for the manifest and the
/// fingerprint.
fn sorted_options(s: &dyn Source) -> serde_json::Value {
    crate::fsio::sorted_json(s.options())
}

fn check_options(o: &IngestOptions) -> Result<(), crate::InvalidOption> {
    use crate::InvalidOption as Bad;
    if !(o.resample.fps > 0.0 && o.resample.fps.is_finite()) {
        return Err(Bad::new(
            "IngestOptions.resample.fps",
            o.resample.fps,
            "positive",
        ));
    }
    for (option, value) in [
        ("IngestOptions.chunk.horizon", o.chunk.horizon),
        ("IngestOptions.chunk.obs_horizon", o.chunk.obs_horizon),
        ("IngestOptions.chunk.stride", o.chunk.stride),
        ("IngestOptions.clouds.points", o.clouds.points),
    ] {
        if value == 0 {
            return Err(Bad::new(option, value, "at least 1"));
        }
    }
    if o.resample.max_gap.is_nan() || o.resample.max_gap <= 0.0 {
        return Err(Bad::new(
            "IngestOptions.resample.max_gap",
            o.resample.max_gap,
            "positive",
        ));
    }
    if o.resample.cloud_staleness.is_nan() || o.resample.cloud_staleness < 0.0 {
        return Err(Bad::new(
            "IngestOptions.resample.cloud_staleness",
            o.resample.cloud_staleness,
            "not negative",
        ));
    }
    Ok(())
}

fn load_and_prepare(
    source: &dyn Source,
    key: &EpisodeKey,
    codebook: &Codebook,
    options: &IngestOptions,
) -> Prepared {
    let skip = |episode: &str, reason: String| SkippedEpisode {
        source: source.name().to_string(),
        episode: episode.to_string(),
        reason,
    };
    let file = key
        .path
        .as_ref()
        .map(|p| format!(" ({})", p.display()))
        .unwrap_or_default();
    match catch_unwind(AssertUnwindSafe(|| source.load(key))) {
        Err(panic) => vec![Err(skip(
            &key.id,
            format!(
                "the source panicked reading it{file}: {}",
                panic_message(&panic)
            ),
        ))],
        Ok(Err(e)) => vec![Err(skip(&key.id, e.to_string()))],
        Ok(Ok(episodes)) => episodes
            .into_iter()
            .map(|ep| {
                let id = ep.id.clone();
                // The episode's own file when the source records one, else the input it was listed from.
                let from = ep
                    .metadata
                    .get("file")
                    .cloned()
                    .or_else(|| key.path.as_ref().map(|p| p.display().to_string()));
                match catch_unwind(AssertUnwindSafe(|| prepare_episode(ep, codebook, options))) {
                    Ok(r) => r.map_err(|reason| {
                        let reason = reason.to_string();
                        match &from {
                            Some(f) if !reason.contains(f.as_str()) => {
                                skip(&id, format!("{reason} (in {f})"))
                            }
                            _ => skip(&id, reason),
                        }
                    }),
                    Err(panic) => Err(skip(
                        &id,
                        format!(
                            "the conversion panicked on it{file}: {}",
                            panic_message(&panic)
                        ),
                    )),
                }
            })
            .collect(),
    }
}

/// The text of a panic's payload.
fn panic_message(payload: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// Why one episode cannot be prepared (it is skipped with this reason).
#[derive(Debug, thiserror::Error)]
enum PrepareError {
    /// The episode is malformed.
    #[error("{}", .0.message)]
    Episode(#[from] crate::episode::EpisodeError),
    /// Its embodiment is not in the codebook.
    #[error(transparent)]
    Codebook(#[from] crate::codebook::CodebookError),
    /// A joint the embodiment does not have.
    #[error("joint `{joint}` is not a joint of embodiment `{embodiment}` (its joints: {known})")]
    UnknownJoint {
        /// The joint name.
        joint: String,
        /// The embodiment.
        embodiment: String,
        /// The first joints of the embodiment.
        known: String,
    },
    /// Too few frames for one sample.
    #[error(
        "too short: {frames} frames at {fps} fps give no sample with T={horizon} and at most {max_pad} padded steps"
    )]
    TooShort {
        /// Resampled frames.
        frames: u64,
        /// The dataset rate.
        fps: f64,
        /// Action horizon T.
        horizon: usize,
        /// Most padded steps.
        max_pad: usize,
    },
}

/// Resamples, chunks and prepares the point clouds of one episode.
fn prepare_episode(
    ep: Episode,
    codebook: &Codebook,
    options: &IngestOptions,
) -> Result<PreparedEpisode, PrepareError> {
    ep.check()?;
    let emb = codebook.embodiment(&ep.embodiment)?;

    // Columns in embodiment joint order.
    let mut cols: Vec<(usize, usize)> = Vec::with_capacity(ep.joint_names.len());
    for (c, name) in ep.joint_names.iter().enumerate() {
        let j = emb.joint_index(name).ok_or_else(|| {
            let known: Vec<&str> = emb.joints.iter().take(6).map(|j| j.name.as_str()).collect();
            PrepareError::UnknownJoint {
                joint: name.clone(),
                embodiment: emb.name.clone(),
                known: format!(
                    "{}{}",
                    known.join(", "),
                    if emb.joints.len() > 6 { ", ..." } else { "" }
                ),
            }
        })?;
        cols.push((j, c));
    }
    cols.sort_unstable();
    let reorder = |m: &JointMatrix| -> JointMatrix {
        let mut out = JointMatrix::new(cols.len());
        for k in 0..m.frames() {
            let f = m.frame(k);
            out.values.extend(cols.iter().map(|&(_, c)| f[c]));
        }
        out
    };
    let tokens = Arc::new(JointTokens {
        index: cols.iter().map(|&(j, _)| j as u16).collect(),
        embodiment: vec![emb.id; cols.len()],
        function: cols.iter().map(|&(j, _)| emb.joints[j].function).collect(),
        rotation: cols.iter().map(|&(j, _)| emb.joints[j].rotation).collect(),
        side: cols
            .iter()
            .map(|&(j, _)| emb.joints[j].side.code())
            .collect(),
    });
    let interp: Vec<Interp> = cols
        .iter()
        .map(|&(j, _)| {
            if emb.joints[j].continuous {
                Interp::Angle
            } else {
                Interp::Linear
            }
        })
        .collect();
    let groups = crate::codebook::rot6d_groups(&tokens.rotation, codebook.vocabulary());
    let mut ordered = Episode {
        joint_names: cols
            .iter()
            .map(|&(j, _)| emb.joints[j].name.clone())
            .collect(),
        positions: reorder(&ep.positions),
        actions: ep.actions.as_ref().map(reorder),
        ..ep
    };
    let beyond_limits = crate::joint_limits::apply(&mut ordered, emb, options.limits);
    let resampled = resample::resample(&ordered, &interp, &groups, &options.resample);

    let plans: Vec<Vec<chunk::ChunkPlan>> = resampled
        .segments
        .iter()
        .map(|s| chunk::plan(s, &options.chunk))
        .collect();
    let needed: BTreeSet<usize> = resampled
        .segments
        .iter()
        .zip(&plans)
        .flat_map(|(s, ps)| {
            ps.iter()
                .flat_map(move |p| p.obs_frames.iter().filter_map(move |&f| s.cloud_index[f]))
        })
        .collect();
    let prepared: BTreeMap<usize, Arc<PreparedCloud>> = needed
        .into_par_iter()
        .map(|ci| {
            (
                ci,
                Arc::new(pointcloud::prepare(
                    &ordered.clouds[ci].cloud,
                    &options.clouds,
                )),
            )
        })
        .collect();

    let id: Arc<str> = Arc::from(ordered.id.as_str());
    let source: Arc<str> = Arc::from(ordered.source.as_str());
    let embodiment: Arc<str> = Arc::from(emb.name.as_str());
    let instruction: Option<Arc<str>> = ordered.instruction.as_deref().map(Arc::from);
    let t = options.chunk.horizon;
    let d = tokens.len();
    let mut samples = Vec::new();
    let mut frames = 0u64;
    for (k, (segment, plans)) in resampled.segments.iter().zip(&plans).enumerate() {
        frames += segment.frames() as u64;
        let episode_id: Arc<str> = if k == 0 {
            id.clone()
        } else {
            Arc::from(format!("{id}#seg{k}").as_str())
        };
        for plan in plans {
            let mut actions = vec![0.0f32; d * t];
            let mut mask = vec![false; t];
            chunk::fill_actions(segment, plan, t, &mut actions, &mut mask);
            let clouds = (!ordered.clouds.is_empty()).then(|| {
                plan.obs_frames
                    .iter()
                    .map(|&f| segment.cloud_index[f].map(|ci| prepared[&ci].clone()))
                    .collect()
            });
            samples.push(Sample {
                episode_id: episode_id.clone(),
                source: source.clone(),
                domain: ordered.domain,
                embodiment_id: emb.id,
                embodiment: embodiment.clone(),
                start_frame: plan.anchor as u32,
                start_time: segment.start_time + plan.anchor as f64 / options.resample.fps,
                segment_frames: segment.frames() as u32,
                fps: options.resample.fps as f32,
                tokens: tokens.clone(),
                actions,
                action_mask: mask,
                state: segment
                    .positions
                    .frame(plan.anchor)
                    .iter()
                    .map(|v| *v as f32)
                    .collect(),
                clouds,
                instruction: instruction.clone(),
            });
        }
    }
    if samples.is_empty() {
        return Err(PrepareError::TooShort {
            frames,
            fps: options.resample.fps,
            horizon: options.chunk.horizon,
            max_pad: options.chunk.max_pad,
        });
    }
    Ok(PreparedEpisode {
        counts: WrittenEpisode {
            id: ordered.id,
            embodiment_id: emb.id,
            samples: samples.len() as u64,
            segments: resampled.segments.len() as u64,
            frames,
            gaps: resampled.gaps.len() as u64,
            frames_without_cloud: resampled.frames_without_cloud as u64,
            embodiment: emb.name.clone(),
            beyond_limits,
        },
        samples,
    })
}
