//! Reading LeRobot Parquet files into plain vectors: vector features (fixed-size or variable lists of
//! float32/float64), integer and float scalars, and lists of strings. Every error names the file and the
//! column.

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type, UInt32Type, UInt64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::sources::SourceError;

/// The columns of a Parquet file, read whole (one batch per row group, concatenated on access).
pub struct Table {
    path: PathBuf,
    batches: Vec<RecordBatch>,
    rows: usize,
}

fn format(path: &Path, message: impl Into<String>) -> SourceError {
    SourceError::format(path, message)
}

impl Table {
    /// Reads the named columns of `path` (all of them must exist; `optional` ones may be absent).
    pub fn read(path: &Path, columns: &[&str], optional: &[&str]) -> Result<Table, SourceError> {
        Self::read_where(path, columns, optional, None)
    }

    /// Like [`Table::read`], skipping the row groups whose statistics show that the int64 column `filter.0`
    /// never equals `filter.1` (the rows of one episode in a file of many); row groups without statistics
    /// are read.
    pub fn read_where(
        path: &Path,
        columns: &[&str],
        optional: &[&str],
        filter: Option<(&str, i64)>,
    ) -> Result<Table, SourceError> {
        let file = File::open(path).map_err(SourceError::io(path))?;
        let mut builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| format(path, format!("not a readable Parquet file: {e}")))?;
        if let Some((column, value)) = filter {
            let meta = builder.metadata().clone();
            let leaf = meta
                .file_metadata()
                .schema_descr()
                .columns()
                .iter()
                .position(|c| c.path().string() == column);
            if let Some(leaf) = leaf {
                let groups: Vec<usize> = (0..meta.num_row_groups())
                    .filter(|&g| match meta.row_group(g).column(leaf).statistics() {
                        Some(parquet::file::statistics::Statistics::Int64(st)) => {
                            match (st.min_opt(), st.max_opt()) {
                                (Some(lo), Some(hi)) => *lo <= value && value <= *hi,
                                _ => true,
                            }
                        }
                        _ => true,
                    })
                    .collect();
                builder = builder.with_row_groups(groups);
            }
        }
        let schema = builder.schema().clone();
        let mut roots = Vec::new();
        for c in columns {
            match schema.index_of(c) {
                Ok(i) => roots.push(i),
                Err(_) => {
                    let have: Vec<&str> =
                        schema.fields().iter().map(|f| f.name().as_str()).collect();
                    return Err(format(
                        path,
                        format!("column `{c}` is missing (columns: {})", have.join(", ")),
                    ));
                }
            }
        }
        for c in optional {
            if let Ok(i) = schema.index_of(c) {
                roots.push(i);
            }
        }
        roots.sort_unstable();
        roots.dedup();
        let mask = ProjectionMask::roots(builder.parquet_schema(), roots);
        let reader = builder
            .with_projection(mask)
            .with_batch_size(8192)
            .build()
            .map_err(|e| format(path, e.to_string()))?;
        let mut batches = Vec::new();
        let mut rows = 0;
        for b in reader {
            let b = b.map_err(|e| format(path, format!("cannot decode: {e}")))?;
            rows += b.num_rows();
            batches.push(b);
        }
        Ok(Table {
            path: path.to_path_buf(),
            batches,
            rows,
        })
    }

    /// Rows in the file.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// True when the file has this column (among those read).
    pub fn has(&self, name: &str) -> bool {
        self.batches
            .first()
            .is_some_and(|b| b.schema().index_of(name).is_ok())
    }

    fn chunks(&self, name: &str) -> Result<Vec<&ArrayRef>, SourceError> {
        self.batches
            .iter()
            .map(|b| {
                b.column_by_name(name)
                    .ok_or_else(|| format(&self.path, format!("column `{name}` is missing")))
            })
            .collect()
    }

    fn col_err(&self, name: &str, message: impl std::fmt::Display) -> SourceError {
        format(&self.path, format!("column `{name}`: {message}"))
    }

    /// An integer column (int32/int64/uint32/uint64, or a one-element list of one) as i64.
    pub fn ints(&self, name: &str) -> Result<Vec<i64>, SourceError> {
        let mut out = Vec::with_capacity(self.rows);
        for a in self.chunks(name)? {
            let a = unwrap_single(a);
            if a.null_count() > 0 {
                return Err(self.col_err(name, "has null values"));
            }
            match a.data_type() {
                DataType::Int64 => out.extend(a.as_primitive::<Int64Type>().values().iter()),
                DataType::Int32 => out.extend(
                    a.as_primitive::<Int32Type>()
                        .values()
                        .iter()
                        .map(|v| *v as i64),
                ),
                DataType::UInt32 => out.extend(
                    a.as_primitive::<UInt32Type>()
                        .values()
                        .iter()
                        .map(|v| *v as i64),
                ),
                DataType::UInt64 => {
                    for v in a.as_primitive::<UInt64Type>().values().iter() {
                        out.push(
                            i64::try_from(*v).map_err(|_| self.col_err(name, "value too large"))?,
                        );
                    }
                }
                t => return Err(self.col_err(name, format!("is {t}, expected an integer"))),
            }
        }
        Ok(out)
    }

    /// A float column (float32/float64, or a one-element list of one) as f64.
    pub fn floats(&self, name: &str) -> Result<Vec<f64>, SourceError> {
        let mut out = Vec::with_capacity(self.rows);
        for a in self.chunks(name)? {
            let a = unwrap_single(a);
            if a.null_count() > 0 {
                return Err(self.col_err(name, "has null values"));
            }
            match a.data_type() {
                DataType::Float32 => out.extend(
                    a.as_primitive::<Float32Type>()
                        .values()
                        .iter()
                        .map(|v| *v as f64),
                ),
                DataType::Float64 => out.extend(a.as_primitive::<Float64Type>().values().iter()),
                t => return Err(self.col_err(name, format!("is {t}, expected a float"))),
            }
        }
        Ok(out)
    }

    /// A vector column of `width` floats per row (fixed-size list, or a list whose rows all have `width`
    /// values), row-major as f64.
    pub fn vectors(&self, name: &str, width: usize) -> Result<Vec<f64>, SourceError> {
        let mut out = Vec::with_capacity(self.rows.saturating_mul(width));
        for a in self.chunks(name)? {
            if a.null_count() > 0 {
                return Err(self.col_err(name, "has null rows"));
            }
            let (values, lens): (ArrayRef, Vec<usize>) = match a.data_type() {
                DataType::FixedSizeList(_, n) => {
                    let l = a.as_fixed_size_list();
                    (l.values().clone(), vec![*n as usize; l.len()])
                }
                DataType::List(_) => {
                    let l = a.as_list::<i32>();
                    let off = l.value_offsets();
                    let lens = off.windows(2).map(|w| (w[1] - w[0]) as usize).collect();
                    (
                        l.values()
                            .slice(off[0] as usize, (off[l.len()] - off[0]) as usize),
                        lens,
                    )
                }
                DataType::LargeList(_) => {
                    let l = a.as_list::<i64>();
                    let off = l.value_offsets();
                    let lens = off.windows(2).map(|w| (w[1] - w[0]) as usize).collect();
                    (
                        l.values()
                            .slice(off[0] as usize, (off[l.len()] - off[0]) as usize),
                        lens,
                    )
                }
                t => {
                    return Err(self.col_err(name, format!("is {t}, expected a list of floats")));
                }
            };
            if let Some((row, n)) = lens.iter().enumerate().find(|(_, n)| **n != width) {
                return Err(self.col_err(
                    name,
                    format!("row has {n} values, expected {width} (info.json shape)")
                        .replace("row", &format!("row {row}")),
                ));
            }
            if values.null_count() > 0 {
                return Err(self.col_err(name, "has null values"));
            }
            match values.data_type() {
                DataType::Float32 => out.extend(
                    values
                        .as_primitive::<Float32Type>()
                        .values()
                        .iter()
                        .map(|v| *v as f64),
                ),
                DataType::Float64 => {
                    out.extend(values.as_primitive::<Float64Type>().values().iter())
                }
                t => {
                    return Err(
                        self.col_err(name, format!("holds {t}, expected float32 or float64"))
                    );
                }
            }
        }
        Ok(out)
    }

    /// A vector column of `width` uint8 values per row (fixed-size list), row-major.
    pub fn byte_vectors(&self, name: &str, width: usize) -> Result<Vec<u8>, SourceError> {
        let mut out = Vec::with_capacity(self.rows.saturating_mul(width));
        for a in self.chunks(name)? {
            let DataType::FixedSizeList(_, n) = a.data_type() else {
                return Err(self.col_err(
                    name,
                    format!("is {}, expected a fixed-size list", a.data_type()),
                ));
            };
            if *n as usize != width || a.null_count() > 0 {
                return Err(
                    self.col_err(name, format!("expected {width} values per row, no nulls"))
                );
            }
            let values = a.as_fixed_size_list().values().clone();
            let Some(v) = values.as_primitive_opt::<arrow_array::types::UInt8Type>() else {
                return Err(self.col_err(
                    name,
                    format!("holds {}, expected uint8", values.data_type()),
                ));
            };
            out.extend_from_slice(v.values());
        }
        Ok(out)
    }

    /// A string column.
    pub fn strings(&self, name: &str) -> Result<Vec<String>, SourceError> {
        let mut out = Vec::with_capacity(self.rows);
        for a in self.chunks(name)? {
            match a.data_type() {
                DataType::Utf8 => {
                    let s = a.as_string::<i32>();
                    out.extend((0..s.len()).map(|i| s.value(i).to_string()));
                }
                DataType::LargeUtf8 => {
                    let s = a.as_string::<i64>();
                    out.extend((0..s.len()).map(|i| s.value(i).to_string()));
                }
                t => return Err(self.col_err(name, format!("is {t}, expected strings"))),
            }
        }
        Ok(out)
    }

    /// A list-of-strings column (the episodes' `tasks`).
    pub fn string_lists(&self, name: &str) -> Result<Vec<Vec<String>>, SourceError> {
        let mut out = Vec::with_capacity(self.rows);
        for a in self.chunks(name)? {
            let DataType::List(_) = a.data_type() else {
                return Err(self.col_err(
                    name,
                    format!("is {}, expected a list of strings", a.data_type()),
                ));
            };
            let l = a.as_list::<i32>();
            for i in 0..l.len() {
                let v = l.value(i);
                let s = v
                    .as_string_opt::<i32>()
                    .ok_or_else(|| self.col_err(name, "expected a list of strings"))?;
                out.push((0..s.len()).map(|k| s.value(k).to_string()).collect());
            }
        }
        Ok(out)
    }
}

/// LeRobot v2.1 files may store a shape-[1] feature as a one-element list; treat it as the scalar.
fn unwrap_single(a: &ArrayRef) -> ArrayRef {
    match a.data_type() {
        DataType::FixedSizeList(_, 1) => a.as_fixed_size_list().values().clone(),
        _ => a.clone(),
    }
}
