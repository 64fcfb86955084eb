//! Reading datasets: [`Dataset`] (manifest + shard list) and [`ShardReader`] (one Parquet shard, with
//! column projection and row-group iteration).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use bytes::Bytes;

use arrow_array::{RecordBatch, RecordBatchReader};
use arrow_schema::SchemaRef;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::file::reader::{ChunkReader, Length};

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
pub struct ShardReader {
    path: PathBuf,
    metadata: ArrowReaderMetadata,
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

impl ShardReader {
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
        self.check_group(index)?;
        let meta = self.metadata.metadata();
        let mut file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
        let file_len = file.metadata().map_err(ShardError::io(&self.path))?.len();
        let (mut start, mut end) = (u64::MAX, 0u64);
        for chunk in meta.row_group(index).columns() {
            let root = chunk.column_descr().path().parts().first();
            if columns.is_some_and(|c| !root.is_some_and(|r| c.contains(&r.as_str()))) {
                continue;
            }
            let (a, len) = chunk.byte_range();
            let b = a
                .checked_add(len)
                .filter(|&b| b <= file_len)
                .ok_or_else(|| {
                    bad(format!(
                        "row group {index}: column `{}` claims bytes {a}..+{len} of a {file_len}-byte \
                         file",
                        chunk.column_path()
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

    /// [`ShardReader::read_row_group`] from bytes [`ShardReader::row_group_bytes`] read (for `index` and
    /// at least `columns`).
    pub fn read_row_group_from(
        &self,
        bytes: &RowGroupBytes,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        self.read_one_group(bytes.clone(), index, columns)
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

    /// Row group `index` (of `columns`) as one batch, read from `input`.
    fn read_one_group<R: ChunkReader + 'static>(
        &self,
        input: R,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        self.check_group(index)?;
        let rows = self.row_group_rows(index).max(1) as usize;
        let mut reader =
            ParquetRecordBatchReaderBuilder::new_with_metadata(input, self.metadata.clone())
                .with_projection(self.mask(columns)?)
                .with_row_groups(vec![index])
                .with_batch_size(rows)
                .build()
                .map_err(ShardError::parquet(&self.path))?;
        let schema = reader.schema();
        match reader.next() {
            Some(batch) => batch.map_err(ShardError::arrow(&self.path)),
            None => Ok(RecordBatch::new_empty(schema)),
        }
    }

    /// Opens a shard and reads its footer.
    pub fn open(path: &Path) -> Result<ShardReader, ShardError> {
        let file = File::open(path).map_err(ShardError::io(path))?;
        let metadata = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new())
            .map_err(ShardError::parquet(path))?;
        Ok(ShardReader {
            path: path.to_path_buf(),
            metadata,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The Arrow schema stored in the shard.
    pub fn schema(&self) -> &SchemaRef {
        self.metadata.schema()
    }

    /// The Parquet footer (row groups and their column chunks), for readers that decode column chunks
    /// themselves.
    pub fn parquet_metadata(&self) -> &parquet::file::metadata::ParquetMetaData {
        self.metadata.metadata()
    }

    /// Rows in the shard.
    pub fn num_rows(&self) -> u64 {
        self.metadata.metadata().file_metadata().num_rows() as u64
    }

    /// Row groups in the shard.
    pub fn num_row_groups(&self) -> usize {
        self.metadata.metadata().num_row_groups()
    }

    /// Rows of one row group.
    pub fn row_group_rows(&self, index: usize) -> u64 {
        self.metadata.metadata().row_group(index).num_rows() as u64
    }

    fn mask(&self, columns: Option<&[&str]>) -> Result<ProjectionMask, ShardError> {
        let Some(columns) = columns else {
            return Ok(ProjectionMask::all());
        };
        let schema = self.schema();
        let roots = columns
            .iter()
            .map(|c| {
                schema.index_of(c).map_err(|_| ShardError::Column {
                    path: self.path.clone(),
                    column: (*c).to_string(),
                    message: "no such column".to_string(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ProjectionMask::roots(
            self.metadata.metadata().file_metadata().schema_descr(),
            roots,
        ))
    }

    fn builder(&self) -> Result<ParquetRecordBatchReaderBuilder<File>, ShardError> {
        let file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
        Ok(ParquetRecordBatchReaderBuilder::new_with_metadata(
            file,
            self.metadata.clone(),
        ))
    }

    /// Reads one row group as a single batch, optionally only the named columns.
    pub fn read_row_group(
        &self,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<RecordBatch, ShardError> {
        self.check_group(index)?;
        let file = File::open(&self.path).map_err(ShardError::io(&self.path))?;
        self.read_one_group(file, index, columns)
    }

    /// Iterates over the shard in batches of up to `batch_size` rows.
    pub fn batches(
        &self,
        columns: Option<&[&str]>,
        batch_size: usize,
    ) -> Result<impl Iterator<Item = Result<RecordBatch, ShardError>> + use<>, ShardError> {
        let path = self.path.clone();
        let reader = self
            .builder()?
            .with_projection(self.mask(columns)?)
            .with_batch_size(batch_size.max(1))
            .build()
            .map_err(ShardError::parquet(&self.path))?;
        Ok(reader.map(move |b| b.map_err(ShardError::arrow(&path))))
    }
}
