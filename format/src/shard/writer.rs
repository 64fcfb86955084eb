//! [`ShardWriter`]: samples in, zstd Parquet shards out.
//!
//! Samples are buffered into row groups of `row_group_rows`; a shard is closed after the row group that
//! brings it to `max_shard_bytes`. Each shard is written with [`crate::fsio::AtomicFile`] (a temporary
//! name, hashed while it is written, synced, renamed to `shards/NAME` and the directory synced) only when
//! complete.
//!
//! Several full row groups are encoded and compressed at once, one per rayon thread, and then appended to
//! the file in order. Each row group is encoded on its own, from its own rows, so nothing in the output
//! depends on the number of threads, their scheduling, time or hash-map order: the same samples give
//! byte-identical shards.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::StringDictionaryBuilder;
use arrow_array::types::Int32Type;
use arrow_array::{
    ArrayRef, BooleanArray, FixedSizeBinaryArray, FixedSizeListArray, Float32Array, Float64Array,
    ListArray, RecordBatch, StringArray, UInt8Array, UInt16Array, UInt32Array, UInt64Array,
};
use arrow_buffer::{Buffer, NullBuffer, OffsetBuffer, ScalarBuffer};
use arrow_schema::{DataType, FieldRef, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_writer::{ArrowColumnChunk, ArrowRowGroupWriterFactory, compute_leaves};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnPath;
use rayon::prelude::*;
use sha2::{Digest, Sha256};

use super::columns;
use super::manifest::ShardEntry;
use super::schema::{SchemaDef, ShapeParams};
use super::{Sample, ShardError};
use crate::fsio::AtomicFile;

/// Shard writer settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShardWriterOptions {
    /// Rows per Parquet row group (the unit a streaming reader fetches).
    pub row_group_rows: usize,
    /// A shard is closed once it holds at least this many bytes.
    pub max_shard_bytes: u64,
    /// zstd level (1-22).
    pub zstd_level: i32,
}

impl Default for ShardWriterOptions {
    fn default() -> Self {
        Self {
            row_group_rows: 256,
            max_shard_bytes: 512 << 20,
            zstd_level: 3,
        }
    }
}

/// A `Write` that hashes what passes through it.
struct HashingWriter<W: Write> {
    inner: W,
    hasher: Sha256,
    bytes: u64,
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

type ShardSink = HashingWriter<AtomicFile>;

struct OpenShard {
    name: String,
    /// The temporary file's path, for errors.
    tmp: PathBuf,
    writer: SerializedFileWriter<ShardSink>,
    columns: ArrowRowGroupWriterFactory,
    rows: u64,
    row_groups: usize,
}

/// One row group, encoded and compressed, waiting to be appended to a shard.
struct EncodedRowGroup {
    rows: u64,
    columns: Vec<ArrowColumnChunk>,
}

/// Row groups encoded in parallel at most: one per thread, bounded so that the buffered samples stay small.
fn row_groups_per_batch() -> usize {
    rayon::current_num_threads().clamp(1, 8)
}

/// Writes samples into rolling Parquet shards under `DATASET/shards/`.
pub struct ShardWriter {
    shards_dir: PathBuf,
    schema: SchemaRef,
    params: ShapeParams,
    options: ShardWriterOptions,
    properties: WriterProperties,
    current: Option<OpenShard>,
    finished: Vec<ShardEntry>,
    pending: Vec<Sample>,
    next_sample_id: u64,
}

impl ShardWriter {
    /// Starts writing into `dataset_dir/shards/` (created if missing).
    pub fn create(
        dataset_dir: &Path,
        params: ShapeParams,
        options: ShardWriterOptions,
    ) -> Result<Self, ShardError> {
        Self::resume(dataset_dir, params, options, Vec::new(), 0)
    }

    /// Goes on writing after the complete shards `finished`, which hold the first `samples` samples: the
    /// next shard and sample id follow them, so the rest comes out as an uninterrupted writer would
    /// write it (shards end on row-group boundaries, and row groups are cut from the sample sequence).
    pub fn resume(
        dataset_dir: &Path,
        params: ShapeParams,
        options: ShardWriterOptions,
        finished: Vec<ShardEntry>,
        samples: u64,
    ) -> Result<Self, ShardError> {
        let shards_dir = dataset_dir.join("shards");
        std::fs::create_dir_all(&shards_dir).map_err(ShardError::io(&shards_dir))?;
        let schema = SchemaDef::builtin().arrow_schema(&params)?;
        let properties = writer_properties(&options).map_err(ShardError::parquet(&shards_dir))?;
        Ok(Self {
            shards_dir,
            schema,
            params,
            options,
            properties,
            current: None,
            finished,
            pending: Vec::new(),
            next_sample_id: samples,
        })
    }

    /// The shards completed so far.
    pub fn finished(&self) -> &[ShardEntry] {
        &self.finished
    }

    /// The Arrow schema of the rows.
    pub fn schema(&self) -> &SchemaRef {
        &self.schema
    }

    /// Queues one sample; encodes and writes row groups when enough are queued for every thread.
    pub fn write(&mut self, sample: Sample) -> Result<(), ShardError> {
        check_sample(&sample, &self.params)?;
        self.pending.push(sample);
        if self.pending.len() >= self.options.row_group_rows.max(1) * row_groups_per_batch() {
            self.flush_pending()?;
        }
        Ok(())
    }

    /// Writes what is queued, closes the last shard and returns all shards.
    pub fn finish(mut self) -> Result<Vec<ShardEntry>, ShardError> {
        if !self.pending.is_empty() {
            self.flush_pending()?;
        }
        self.close_shard()?;
        Ok(self.finished)
    }

    /// Encodes the queued samples as row groups of `row_group_rows` (the last one may be shorter), in
    /// parallel, and appends them to the shards in order.
    fn flush_pending(&mut self) -> Result<(), ShardError> {
        let samples = std::mem::take(&mut self.pending);
        let first_id = self.next_sample_id;
        self.next_sample_id += samples.len() as u64;
        if self.current.is_none() {
            self.open_shard()?;
        }
        let shard = self.current.as_ref().expect("opened above");
        let rows_per_group = self.options.row_group_rows.max(1);
        let groups: Vec<(u64, &[Sample])> = samples
            .chunks(rows_per_group)
            .enumerate()
            .map(|(i, rows)| (first_id + (i * rows_per_group) as u64, rows))
            .collect();
        // Column writers depend only on the schema and the writer properties, which every shard shares,
        // so row groups encoded here may be appended to the next shard when this one fills up.
        let encoded: Vec<EncodedRowGroup> = groups
            .par_iter()
            .map(|&(first, rows)| {
                encode_row_group(
                    &self.schema,
                    &self.params,
                    &shard.columns,
                    first,
                    rows,
                    &shard.tmp,
                )
            })
            .collect::<Result<_, _>>()?;
        for group in encoded {
            if self.current.is_none() {
                self.open_shard()?;
            }
            let shard = self.current.as_mut().expect("opened above");
            let mut row_group = shard
                .writer
                .next_row_group()
                .map_err(ShardError::parquet(&shard.tmp))?;
            for column in group.columns {
                column
                    .append_to_row_group(&mut row_group)
                    .map_err(ShardError::parquet(&shard.tmp))?;
            }
            row_group.close().map_err(ShardError::parquet(&shard.tmp))?;
            shard.rows += group.rows;
            shard.row_groups += 1;
            if shard.writer.bytes_written() as u64 >= self.options.max_shard_bytes {
                self.close_shard()?;
            }
        }
        Ok(())
    }

    fn open_shard(&mut self) -> Result<(), ShardError> {
        let name = format!("shard-{:05}.parquet", self.finished.len());
        let path = self.shards_dir.join(&name);
        let file = AtomicFile::create(&path).map_err(ShardError::io(&path))?;
        let tmp = file.temp().to_path_buf();
        let sink = HashingWriter {
            inner: file,
            hasher: Sha256::new(),
            bytes: 0,
        };
        // `ArrowWriter` converts the schema and stores it (ARROW:schema) in the footer's metadata; its
        // lower-level parts then let row groups be encoded in parallel.
        let (writer, columns) =
            ArrowWriter::try_new(sink, self.schema.clone(), Some(self.properties.clone()))
                .and_then(ArrowWriter::into_serialized_writer)
                .map_err(ShardError::parquet(&tmp))?;
        self.current = Some(OpenShard {
            name,
            tmp,
            writer,
            columns,
            rows: 0,
            row_groups: 0,
        });
        Ok(())
    }

    fn close_shard(&mut self) -> Result<(), ShardError> {
        let Some(shard) = self.current.take() else {
            return Ok(());
        };
        let mut sink = shard
            .writer
            .into_inner()
            .map_err(ShardError::parquet(&shard.tmp))?;
        sink.flush().map_err(ShardError::io(&shard.tmp))?;
        let HashingWriter {
            inner,
            hasher,
            bytes,
        } = sink;
        let path = inner.path().to_path_buf();
        inner.commit().map_err(ShardError::io(&path))?;
        self.finished.push(ShardEntry {
            file: format!("shards/{}", shard.name),
            rows: shard.rows,
            row_groups: shard.row_groups,
            bytes,
            sha256: crate::codebook::hex(&hasher.finalize()),
        });
        Ok(())
    }
}

/// Builds the Arrow columns of `rows` (sample ids from `first_id`) and encodes and compresses them as one
/// Parquet row group.
fn encode_row_group(
    schema: &SchemaRef,
    params: &ShapeParams,
    factory: &ArrowRowGroupWriterFactory,
    first_id: u64,
    rows: &[Sample],
    path: &Path,
) -> Result<EncodedRowGroup, ShardError> {
    let batch = build_batch(schema, params, first_id, rows).map_err(ShardError::arrow(path))?;
    let parquet = |e| ShardError::parquet(path)(e);
    let mut writers = factory.create_column_writers(0).map_err(parquet)?;
    let mut next = 0;
    for (field, column) in schema.fields().iter().zip(batch.columns()) {
        for leaf in compute_leaves(field, column).map_err(parquet)? {
            let writer = writers.get_mut(next).ok_or_else(|| ShardError::Parquet {
                path: path.to_path_buf(),
                message: "the schema has more leaf columns than the file has column writers".into(),
            })?;
            writer.write(&leaf).map_err(parquet)?;
            next += 1;
        }
    }
    let columns = writers
        .into_iter()
        .map(|w| w.close())
        .collect::<Result<_, _>>()
        .map_err(parquet)?;
    Ok(EncodedRowGroup {
        rows: rows.len() as u64,
        columns,
    })
}

/// The Parquet settings of every shard: zstd, row groups of `row_group_rows`, dictionary encoding only for
/// the string columns, no statistics for the point-cloud blobs.
pub fn writer_properties(
    options: &ShardWriterOptions,
) -> Result<WriterProperties, parquet::errors::ParquetError> {
    let level = ZstdLevel::try_new(options.zstd_level)?;
    let mut props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_max_row_group_row_count(Some(options.row_group_rows.max(1)))
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::Chunk);
    for column in [
        columns::EPISODE_ID,
        columns::SOURCE,
        columns::DOMAIN,
        columns::EMBODIMENT,
        columns::INSTRUCTION,
    ] {
        props = props.set_column_dictionary_enabled(ColumnPath::from(column), true);
    }
    for column in [columns::POINTS, columns::COLORS] {
        props =
            props.set_column_statistics_enabled(ColumnPath::from(column), EnabledStatistics::None);
    }
    Ok(props.build())
}

fn check_sample(s: &Sample, p: &ShapeParams) -> Result<(), ShardError> {
    let d = s.tokens.len();
    let bad = |message: String| ShardError::Sample {
        episode: s.episode_id.to_string(),
        message,
    };
    if d == 0 || d > usize::from(u16::MAX) {
        return Err(bad(format!("{d} joint tokens: expected 1..=65535")));
    }
    if s.actions.len() != d * p.horizon {
        return Err(bad(format!(
            "{} action values, expected {d} joints x T={}",
            s.actions.len(),
            p.horizon
        )));
    }
    if s.action_mask.len() != p.horizon || s.state.len() != d {
        return Err(bad(format!(
            "mask has {} steps (expected {}), state {} values (expected {d})",
            s.action_mask.len(),
            p.horizon,
            s.state.len()
        )));
    }
    if let Some(clouds) = &s.clouds {
        if clouds.len() != p.obs_horizon {
            return Err(bad(format!(
                "{} observation frames, expected T_o={}",
                clouds.len(),
                p.obs_horizon
            )));
        }
        for c in clouds.iter().flatten() {
            if c.xyz.len() != p.points || c.rgb.as_ref().is_some_and(|r| r.len() != p.points) {
                return Err(bad(format!(
                    "a cloud has {} points, expected N={}",
                    c.xyz.len(),
                    p.points
                )));
            }
        }
    }
    Ok(())
}

fn child(dt: &DataType) -> FieldRef {
    match dt {
        DataType::List(f) | DataType::FixedSizeList(f, _) => f.clone(),
        other => unreachable!("schema type {other} has no child"),
    }
}

fn dictionary<'a>(values: impl Iterator<Item = Option<&'a str>>) -> ArrayRef {
    let mut b = StringDictionaryBuilder::<Int32Type>::new();
    for v in values {
        match v {
            Some(v) => {
                b.append_value(v);
            }
            None => b.append_null(),
        }
    }
    Arc::new(b.finish())
}

/// Builds the record batch of `samples`, numbered from `first_id`.
pub(crate) fn build_batch(
    schema: &SchemaRef,
    p: &ShapeParams,
    first_id: u64,
    samples: &[Sample],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let rows = samples.len();
    let field = |name: &str| -> DataType {
        schema
            .field_with_name(name)
            .map(|f| f.data_type().clone())
            .expect("column defined in schema")
    };
    let t = p.horizon;
    let frame_bytes = p.points * 12;

    let mut offsets = Vec::with_capacity(rows + 1);
    offsets.push(0i32);
    for s in samples {
        offsets.push(offsets[offsets.len() - 1] + s.tokens.len() as i32);
    }
    let offsets = OffsetBuffer::new(ScalarBuffer::from(offsets));
    let list_of = |name: &str, values: ArrayRef| -> ArrayRef {
        Arc::new(ListArray::new(
            child(&field(name)),
            offsets.clone(),
            values,
            None,
        ))
    };

    let actions_dt = field(columns::ACTIONS);
    let inner = child(&actions_dt);
    let action_values =
        Float32Array::from_iter_values(samples.iter().flat_map(|s| s.actions.iter().copied()));
    let per_joint = FixedSizeListArray::try_new(
        child(inner.data_type()),
        t as i32,
        Arc::new(action_values),
        None,
    )?;
    let actions = list_of(columns::ACTIONS, Arc::new(per_joint));

    let mask_values = BooleanArray::from_iter(
        samples
            .iter()
            .flat_map(|s| s.action_mask.iter().map(|&m| Some(m))),
    );
    let action_mask = Arc::new(FixedSizeListArray::try_new(
        child(&field(columns::ACTION_MASK)),
        t as i32,
        Arc::new(mask_values),
        None,
    )?);

    let state = list_of(
        columns::STATE,
        Arc::new(Float32Array::from_iter_values(
            samples.iter().flat_map(|s| s.state.iter().copied()),
        )),
    );
    let u16s = |f: fn(&Sample) -> &[u16]| -> ArrayRef {
        Arc::new(UInt16Array::from_iter_values(
            samples.iter().flat_map(|s| f(s).iter().copied()),
        ))
    };
    let joint_index = list_of(columns::JOINT_INDEX, u16s(|s| &s.tokens.index));
    let joint_embodiment = list_of(columns::JOINT_EMBODIMENT, u16s(|s| &s.tokens.embodiment));
    let joint_function = list_of(columns::JOINT_FUNCTION, u16s(|s| &s.tokens.function));
    let joint_rotation = list_of(columns::JOINT_ROTATION, u16s(|s| &s.tokens.rotation));
    let joint_side = list_of(
        columns::JOINT_SIDE,
        Arc::new(UInt8Array::from_iter_values(
            samples.iter().flat_map(|s| s.tokens.side.iter().copied()),
        )),
    );

    // Point clouds: counts, raw little-endian xyz, rgb.
    let has_cloud: Vec<bool> = samples.iter().map(|s| s.clouds.is_some()).collect();
    let has_color: Vec<bool> = samples
        .iter()
        .map(|s| {
            s.clouds
                .as_ref()
                .is_some_and(|c| c.iter().flatten().any(|c| c.rgb.is_some()))
        })
        .collect();
    let cloud_nulls = has_cloud
        .iter()
        .any(|h| !h)
        .then(|| NullBuffer::from(has_cloud.clone()));
    let color_nulls = has_color
        .iter()
        .any(|h| !h)
        .then(|| NullBuffer::from(has_color.clone()));
    let mut counts = Vec::with_capacity(rows * p.obs_horizon);
    let mut xyz = Vec::with_capacity(rows * p.obs_horizon * frame_bytes);
    let mut rgb = Vec::with_capacity(rows * p.obs_horizon * p.points * 3);
    for (s, colored) in samples.iter().zip(&has_color) {
        for k in 0..p.obs_horizon {
            let frame = s.clouds.as_ref().and_then(|c| c[k].as_ref());
            counts.push(frame.map_or(0, |c| c.count as u32));
            match frame {
                Some(c) => {
                    for q in &c.xyz {
                        for v in q {
                            xyz.extend_from_slice(&v.to_le_bytes());
                        }
                    }
                }
                None => xyz.resize(xyz.len() + frame_bytes, 0),
            }
            match frame.and_then(|c| c.rgb.as_ref()) {
                Some(c) if *colored => c.iter().for_each(|q| rgb.extend_from_slice(q)),
                _ => rgb.resize(rgb.len() + p.points * 3, 0),
            }
        }
    }
    let point_counts = Arc::new(FixedSizeListArray::try_new(
        child(&field(columns::POINT_COUNTS)),
        p.obs_horizon as i32,
        Arc::new(UInt32Array::from(counts)),
        cloud_nulls.clone(),
    )?);
    let points = Arc::new(FixedSizeBinaryArray::try_new(
        (p.obs_horizon * frame_bytes) as i32,
        Buffer::from_vec(xyz),
        cloud_nulls,
    )?);
    let colors = Arc::new(FixedSizeBinaryArray::try_new(
        (p.obs_horizon * p.points * 3) as i32,
        Buffer::from_vec(rgb),
        color_nulls,
    )?);

    let mut columns: Vec<(&str, ArrayRef)> = vec![
        (
            columns::SAMPLE_ID,
            Arc::new(UInt64Array::from_iter_values(
                first_id..first_id + rows as u64,
            )),
        ),
        (
            columns::EPISODE_ID,
            Arc::new(StringArray::from_iter_values(
                samples.iter().map(|s| &*s.episode_id),
            )),
        ),
        (
            columns::SOURCE,
            dictionary(samples.iter().map(|s| Some(&*s.source))),
        ),
        (
            columns::DOMAIN,
            dictionary(samples.iter().map(|s| Some(s.domain.as_str()))),
        ),
        (
            columns::EMBODIMENT_ID,
            Arc::new(UInt16Array::from_iter_values(
                samples.iter().map(|s| s.embodiment_id),
            )),
        ),
        (
            columns::EMBODIMENT,
            dictionary(samples.iter().map(|s| Some(&*s.embodiment))),
        ),
        (
            columns::START_FRAME,
            Arc::new(UInt32Array::from_iter_values(
                samples.iter().map(|s| s.start_frame),
            )),
        ),
        (
            columns::START_TIME,
            Arc::new(Float64Array::from_iter_values(
                samples.iter().map(|s| s.start_time),
            )),
        ),
        (
            columns::SEGMENT_FRAMES,
            Arc::new(UInt32Array::from_iter_values(
                samples.iter().map(|s| s.segment_frames),
            )),
        ),
        (
            columns::FPS,
            Arc::new(Float32Array::from_iter_values(
                samples.iter().map(|s| s.fps),
            )),
        ),
        (
            columns::NUM_JOINTS,
            Arc::new(UInt16Array::from_iter_values(
                samples.iter().map(|s| s.tokens.len() as u16),
            )),
        ),
        (columns::ACTIONS, actions),
        (columns::ACTION_MASK, action_mask),
        (columns::STATE, state),
        (columns::JOINT_INDEX, joint_index),
        (columns::JOINT_EMBODIMENT, joint_embodiment),
        (columns::JOINT_FUNCTION, joint_function),
        (columns::JOINT_ROTATION, joint_rotation),
        (columns::JOINT_SIDE, joint_side),
        (columns::POINT_COUNTS, point_counts),
        (columns::POINTS, points),
        (columns::COLORS, colors),
        (
            columns::INSTRUCTION,
            dictionary(samples.iter().map(|s| s.instruction.as_deref())),
        ),
    ];
    // Columns in the order of the schema definition; a column the writer does not produce is an error.
    let ordered = schema
        .fields()
        .iter()
        .map(|f| {
            let at = columns
                .iter()
                .position(|(n, _)| *n == f.name())
                .ok_or_else(|| {
                    arrow_schema::ArrowError::SchemaError(format!(
                        "the writer has no column `{}`",
                        f.name()
                    ))
                })?;
            Ok(columns.swap_remove(at).1)
        })
        .collect::<Result<Vec<_>, arrow_schema::ArrowError>>()?;
    if let Some((extra, _)) = columns.first() {
        return Err(arrow_schema::ArrowError::SchemaError(format!(
            "the writer produces `{extra}`, which the schema does not define"
        )));
    }
    RecordBatch::try_new(schema.clone(), ordered)
}
