//! Reading datasets: [`Dataset`] (manifest + shard list) and [`ShardReader`] (one Parquet shard, with
//! column projection and row-group iteration).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

use bytes::Bytes;

use arrow_array::{RecordBatch, RecordBatchReader};
use arrow_schema::{Schema, SchemaRef};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReader,
    ParquetRecordBatchReaderBuilder,
};
use parquet::basic::Compression;
use parquet::file::metadata::{
    ColumnChunkMetaData, FileMetaData, ParquetMetaData, ParquetStatisticsPolicy, RowGroupMetaData,
};
use parquet::file::reader::{ChunkReader, Length};
use parquet::schema::types::{SchemaDescPtr, SchemaDescriptor};

use super::ShardError;
use super::manifest::Manifest;

/// A dataset directory with its manifest.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
}

impl Dataset {
    /// Opens a dataset by reading its manifest.
    pub fn open(dir: &Path) -> Result<Dataset, ShardError> {
        Ok(Dataset {
            dir: dir.to_path_buf(),
            manifest: Manifest::read(dir)?,
        })
    }

    /// Paths of the shards, in sample order.
    pub fn shard_paths(&self) -> Vec<PathBuf> {
        self.manifest
            .shards
            .iter()
            .map(|s| self.dir.join(&s.file))
            .collect()
    }

    /// Opens every shard.
    pub fn readers(&self) -> Result<Vec<ShardReader>, ShardError> {
        self.shard_paths()
            .iter()
            .map(|p| ShardReader::open(p))
            .collect()
    }
}

/// One Parquet shard. The reader may be shared between threads: each read opens its own file handle
/// (handles cloned from one `File` share a seek position, which would interleave concurrent reads).
///
/// It keeps a compact index of the footer rather than the parsed footer: per column chunk its byte range,
/// value count, codec and whether it starts with a dictionary page (32 bytes, where Parquet's
/// `ColumnChunkMetaData` takes 424), and builds one row group's metadata when that row group is read. An
/// open reader therefore costs under 1 KB per row group of 23 columns instead of 10 KB, so readers for
/// terabytes of shards stay small.
pub struct ShardReader {
    path: PathBuf,
    /// The footer's file-level part: version, writer, Parquet schema (no row groups, no key-value pairs).
    file: FileMetaData,
    /// The Arrow schema stored in the shard.
    schema: SchemaRef,
    /// Rows of each row group.
    group_rows: Vec<u64>,
    /// Column chunks, row group after row group (`group * columns + column`).
    chunks: Vec<ChunkPlace>,
}

/// Where one column chunk lies in its shard and how it is compressed: all that reading it needs.
#[derive(Clone, Copy)]
struct ChunkPlace {
    /// Its first byte: the dictionary page's, or else the first data page's.
    start: u64,
    /// Its compressed length in bytes.
    len: u64,
    /// Its value count (levels), saturated at `u32::MAX`: what readers size their buffers by.
    values: u32,
    compression: Compression,
    /// Whether it starts with a dictionary page.
    dictionary: bool,
}

/// One row group's footer: a Parquet footer whose only row group (index 0) is that row group. Readers that
/// decode column chunks themselves take its [`RowGroupFooter::parquet`] metadata.
#[derive(Clone)]
pub struct RowGroupFooter {
    metadata: ArrowReaderMetadata,
    /// The row group's index in its shard.
    index: usize,
}

impl RowGroupFooter {
    /// The footer, with this row group as row group 0.
    pub fn parquet(&self) -> &ParquetMetaData {
        self.metadata.metadata()
    }
    /// The row group's index in its shard.
    pub fn index(&self) -> usize {
        self.index
    }
    /// Its rows.
    pub fn rows(&self) -> u64 {
        self.parquet().row_group(0).num_rows().max(0) as u64
    }
}

/// The column chunks of one row group, read from their shard with one positioned read: Parquet's page
/// readers then take their pages as slices of it, where reading the file itself costs a handle, a seek and
/// a buffered read per page. It stands for the whole file, but only the range it was read from can be read.
#[derive(Clone)]
pub struct RowGroupBytes {
    /// File offset of `bytes`.
    start: u64,
    bytes: Bytes,
    file_len: u64,
}

impl RowGroupBytes {
    /// The bytes at `start..start + len` of the file, if they were read.
    fn slice(&self, start: u64, len: usize) -> parquet::errors::Result<Bytes> {
        let inside = start
            .checked_sub(self.start)
            .and_then(|a| usize::try_from(a).ok())
            .and_then(|a| Some((a, a.checked_add(len)?)))
            .filter(|&(_, b)| b <= self.bytes.len());
        match inside {
            Some((a, b)) => Ok(self.bytes.slice(a..b)),
            None => Err(parquet::errors::ParquetError::EOF(format!(
                "bytes {start}..+{len} lie outside the row group's bytes {}..{}",
                self.start,
                self.start + self.bytes.len() as u64
            ))),
        }
    }
}

impl Length for RowGroupBytes {
    fn len(&self) -> u64 {
        self.file_len
    }
}

impl ChunkReader for RowGroupBytes {
    type T = bytes::buf::Reader<Bytes>;

    fn get_read(&self, start: u64) -> parquet::errors::Result<Self::T> {
        // From `start` to the end of what was read (an error if `start` lies outside it).
        let end = self.start + self.bytes.len() as u64;
        let len = usize::try_from(end.saturating_sub(start)).unwrap_or(usize::MAX);
        Ok(bytes::Buf::reader(self.slice(start, len.max(1))?))
    }

    fn get_bytes(&self, start: u64, length: usize) -> parquet::errors::Result<Bytes> {
        self.slice(start, length)
    }
}

/// The schemas of the open shards, each kept once: a dataset's shards have one schema, which costs about
/// 12 KB (Arrow and Parquet forms) and would otherwise be held once per shard.
fn shared_schema(schema: SchemaRef, descr: SchemaDescPtr) -> (SchemaRef, SchemaDescPtr) {
    type Known = Vec<(Weak<Schema>, Weak<SchemaDescriptor>)>;
    static KNOWN: Mutex<Known> = Mutex::new(Vec::new());
    let mut known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
    known.retain(|(a, b)| a.strong_count() > 0 && b.strong_count() > 0);
    for (a, b) in known.iter() {
        if let (Some(a), Some(b)) = (a.upgrade(), b.upgrade())
            && a == schema
            && b == descr
        {
            return (a, b);
        }
    }
    known.push((Arc::downgrade(&schema), Arc::downgrade(&descr)));
    (schema, descr)
}

impl ShardReader {
    /// Opens a shard and reads its footer into the compact index.
    pub fn open(path: &Path) -> Result<ShardReader, ShardError> {
        let file = File::open(path).map_err(ShardError::io(path))?;
        // Statistics are never read back: leave them undecoded.
        let options = ArrowReaderOptions::new()
            .with_column_stats_policy(ParquetStatisticsPolicy::SkipAll)
            .with_size_stats_policy(ParquetStatisticsPolicy::SkipAll)
            .with_encoding_stats_policy(ParquetStatisticsPolicy::SkipAll);
        let full = ArrowReaderMetadata::load(&file, options).map_err(ShardError::parquet(path))?;
        let meta = full.metadata();
        let columns = meta.file_metadata().schema_descr().num_columns();
        let mut group_rows = Vec::with_capacity(meta.num_row_groups());
        let mut chunks = Vec::with_capacity(meta.num_row_groups().saturating_mul(columns));
        for (g, group) in meta.row_groups().iter().enumerate() {
            let rows = u64::try_from(group.num_rows()).map_err(|_| ShardError::Parquet {
                path: path.to_path_buf(),
                message: format!("row group {g}: {} rows in the footer", group.num_rows()),
            })?;
            group_rows.push(rows);
            if group.columns().len() != columns {
                return Err(ShardError::Parquet {
                    path: path.to_path_buf(),
                    message: format!(
                        "row group {g}: {} column chunks, the schema has {columns} columns",
                        group.columns().len()
                    ),
                });
            }
            for chunk in group.columns() {
                let (start, len) = chunk.byte_range();
                chunks.push(ChunkPlace {
                    start,
                    len,
                    values: u32::try_from(chunk.num_values().max(0)).unwrap_or(u32::MAX),
                    compression: chunk.compression(),
                    dictionary: chunk.dictionary_page_offset().is_some(),
                });
            }
        }
        let f = meta.file_metadata();
        let (schema, descr) = shared_schema(full.schema().clone(), f.schema_descr_ptr());
        let file_level = FileMetaData::new(
            f.version(),
            f.num_rows(),
            f.created_by().map(str::to_string),
            None,
            descr,
            f.column_orders().cloned(),
        );
        Ok(ShardReader {
            path: path.to_path_buf(),
            file: file_level,
            schema,
            group_rows,
            chunks,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The Arrow schema stored in the shard.
    pub fn schema(&self) -> &SchemaRef {
        &self.schema
    }

    /// Rows in the shard.
    pub fn num_rows(&self) -> u64 {
        self.file.num_rows().max(0) as u64
    }

    /// Row groups in the shard.
    pub fn num_row_groups(&self) -> usize {
        self.group_rows.len()
    }

    /// Rows of one row group (0 for one that does not exist).
    pub fn row_group_rows(&self, index: usize) -> u64 {
        self.group_rows.get(index).copied().unwrap_or(0)
    }

    /// The column chunks of row group `index`.
    fn group_chunks(&self, index: usize) -> Result<&[ChunkPlace], ShardError> {
        self.check_group(index)?;
        let columns = self.file.schema_descr().num_columns();
        // `open` checked that every row group has one chunk per column.
        self.chunks
            .get(index * columns..(index + 1) * columns)
            .ok_or_else(|| ShardError::Parquet {
                path: self.path.clone(),
                message: format!("row group {index}: its column chunks are missing"),
            })
    }

    /// Row group `index`'s footer, rebuilt from the index.
    pub fn row_group_footer(&self, index: usize) -> Result<RowGroupFooter, ShardError> {
        let chunks = self.group_chunks(index)?;
        let rows = self.row_group_rows(index);
        let schema = self.file.schema_descr_ptr();
        let bad = |e: parquet::errors::ParquetError| ShardError::Parquet {
            path: self.path.clone(),
            message: format!("row group {index}: {e}"),
        };
        let signed = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
        let columns = chunks
            .iter()
            .enumerate()
            .map(|(c, place)| {
                ColumnChunkMetaData::builder(schema.column(c))
                    .set_compression(place.compression)
                    .set_data_page_offset(signed(place.start))
                    .set_dictionary_page_offset(place.dictionary.then(|| signed(place.start)))
                    .set_total_compressed_size(signed(place.len))
                    .set_num_values(i64::from(place.values))
                    .build()
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(bad)?;
        let group = RowGroupMetaData::builder(schema.clone())
            .set_num_rows(signed(rows))
            .set_column_metadata(columns)
            .build()
            .map_err(bad)?;
        let file = FileMetaData::new(
            self.file.version(),
            signed(rows),
            self.file.created_by().map(str::to_string),
            None,
            schema,
            self.file.column_orders().cloned(),
        );
        let parquet = Arc::new(ParquetMetaData::new(file, vec![group]));
        let metadata = ArrowReaderMetadata::try_new(
            parquet,
            ArrowReaderOptions::new().with_schema(self.schema.clone()),
        )
        .map_err(bad)?;
        Ok(RowGroupFooter { metadata, index })
    }

    /// Reads the column chunks of `columns` (all columns by default) of row group `index` in one read: the
    /// file range from the first chunk to the end of the last (chunks of other columns between them too).
    /// Every chunk must lie inside the file, so the read is at most the file's size.
    pub fn row_group_bytes(
        &self,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<RowGroupBytes, ShardError> {
        let bad = |message: String| ShardError::Parquet {
            path: self.path.clone(),
            message,
        };
        let chunks = self.group_chunks(index)?;
        let descr = self.file.schema_descr();
        let mut file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
        let file_len = file.metadata().map_err(ShardError::io(&self.path))?.len();
        let (mut start, mut end) = (u64::MAX, 0u64);
        for (c, place) in chunks.iter().enumerate() {
            let column = descr.column(c);
            let root = column.path().parts().first();
            if columns.is_some_and(|c| !root.is_some_and(|r| c.contains(&r.as_str()))) {
                continue;
            }
            let (a, len) = (place.start, place.len);
            let b = a
                .checked_add(len)
                .filter(|&b| b <= file_len)
                .ok_or_else(|| {
                    bad(format!(
                        "row group {index}: column `{}` claims bytes {a}..+{len} of a {file_len}-byte \
                         file",
                        column.path()
                    ))
                })?;
            start = start.min(a);
            end = end.max(b);
        }
        if start >= end {
            return Ok(RowGroupBytes {
                start: 0,
                bytes: Bytes::new(),
                file_len,
            });
        }
        // At most the file's length (checked above); read into spare capacity, without zeroing it first.
        let len = (end - start) as usize;
        let mut buf = Vec::with_capacity(len);
        file.seek(SeekFrom::Start(start))
            .and_then(|_| (&mut file).take(len as u64).read_to_end(&mut buf))
            .map_err(ShardError::io(&self.path))?;
        if buf.len() != len {
            return Err(bad(format!(
                "row group {index}: {} of {len} bytes at offset {start} could be read (truncated?)",
                buf.len()
            )));
        }
        Ok(RowGroupBytes {
            start,
            bytes: Bytes::from(buf),
            file_len,
        })
    }

    /// [`ShardReader::read_row_group`] from bytes [`ShardReader::row_group_bytes`] read (for the footer's
    /// row group and at least `columns`).
    pub fn read_row_group_from(
        &self,
        bytes: &RowGroupBytes,
        footer: &RowGroupFooter,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        self.read_one_group(bytes.clone(), footer, columns)
    }

    /// An error unless row group `index` exists.
    fn check_group(&self, index: usize) -> Result<(), ShardError> {
        if index < self.num_row_groups() {
            return Ok(());
        }
        Err(ShardError::Parquet {
            path: self.path.clone(),
            message: format!(
                "row group {index} does not exist ({} row groups)",
                self.num_row_groups()
            ),
        })
    }

    /// A reader of the footer's row group (the columns of `mask`), from `input`, in batches of `batch_size`
    /// rows.
    fn group_reader<R: ChunkReader + 'static>(
        &self,
        input: R,
        footer: &RowGroupFooter,
        mask: ProjectionMask,
        batch_size: usize,
    ) -> Result<ParquetRecordBatchReader, ShardError> {
        ParquetRecordBatchReaderBuilder::new_with_metadata(input, footer.metadata.clone())
            .with_projection(mask)
            .with_row_groups(vec![0])
            .with_batch_size(batch_size.max(1))
            .build()
            .map_err(ShardError::parquet(&self.path))
    }

    /// The footer's row group (of `columns`) as one batch, read from `input`.
    fn read_one_group<R: ChunkReader + 'static>(
        &self,
        input: R,
        footer: &RowGroupFooter,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        let rows = footer.rows().max(1) as usize;
        let mut reader = self.group_reader(input, footer, self.mask(columns)?, rows)?;
        let schema = reader.schema();
        match reader.next() {
            Some(batch) => batch.map_err(ShardError::arrow(&self.path)),
            None => Ok(RecordBatch::new_empty(schema)),
        }
    }

    fn mask(&self, columns: Option<&[&str]>) -> Result<ProjectionMask, ShardError> {
        let Some(columns) = columns else {
            return Ok(ProjectionMask::all());
        };
        let roots = columns
            .iter()
            .map(|c| {
                self.schema.index_of(c).map_err(|_| ShardError::Column {
                    path: self.path.clone(),
                    column: (*c).to_string(),
                    message: "no such column".to_string(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ProjectionMask::roots(self.file.schema_descr(), roots))
    }

    /// Reads one row group as a single batch, optionally only the named columns.
    pub fn read_row_group(
        &self,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        let footer = self.row_group_footer(index)?;
        let file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
        self.read_one_group(file, &footer, columns)
    }

    /// Iterates over the shard in batches of up to `batch_size` rows (a batch never spans two row groups).
    pub fn batches(
        &self,
        columns: Option<&[&str]>,
        batch_size: usize,
    ) -> Result<impl Iterator<Item = Result<RecordBatch, ShardError>> + use<'_>, ShardError> {
        // Resolved once here, so that a bad column name is an error before the first batch.
        let mask = self.mask(columns)?;
        Ok((0..self.num_row_groups()).flat_map(move |g| {
            let reader = self.row_group_footer(g).and_then(|footer| {
                let file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
                self.group_reader(file, &footer, mask.clone(), batch_size)
            });
            // The group's batches, or the error that stopped it from being read.
            let (batches, failed) = match reader {
                Ok(r) => (Some(r), None),
                Err(e) => (None, Some(Err(e))),
            };
            batches
                .into_iter()
                .flatten()
                .map(|b| b.map_err(ShardError::arrow(&self.path)))
                .chain(failed)
        }))
    }
}
