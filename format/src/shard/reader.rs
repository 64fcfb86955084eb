//! Reading datasets: [`Dataset`] (manifest + shard list) and [`ShardReader`] (one Parquet shard, with
//! column projection and row-group iteration).

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{RecordBatch, RecordBatchReader};
use arrow_schema::SchemaRef;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};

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

impl ShardReader {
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
        if index >= self.num_row_groups() {
            return Err(ShardError::Parquet {
                path: self.path.clone(),
                message: format!(
                    "row group {index} does not exist ({} row groups)",
                    self.num_row_groups()
                ),
            });
        }
        let rows = self.row_group_rows(index).max(1) as usize;
        let mut reader = self
            .builder()?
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
