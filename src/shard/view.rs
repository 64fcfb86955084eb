//! Typed, zero-copy access to the columns of a shard record batch.

use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, UInt8Type, UInt16Type, UInt32Type};
use arrow_array::{
    Array, ArrowPrimitiveType, FixedSizeBinaryArray, ListArray, PrimitiveArray, RecordBatch,
};
use arrow_schema::DataType;

use super::ShardError;

/// A record batch of samples with typed column access.
pub struct SampleView<'a> {
    batch: &'a RecordBatch,
    path: &'a Path,
}

/// A `list<primitive>` column as offsets + flat values.
pub struct ListColumn<'a, T: ArrowPrimitiveType> {
    offsets: &'a [i32],
    values: &'a [T::Native],
    nested: usize,
}

impl<T: ArrowPrimitiveType> ListColumn<'_, T> {
    /// Values of row `i` (for `list<fixed_size_list<..>>` all inner values, flattened).
    pub fn row(&self, i: usize) -> &[T::Native] {
        let a = self.offsets[i] as usize * self.nested;
        let b = self.offsets[i + 1] as usize * self.nested;
        &self.values[a..b]
    }
    /// Number of list entries in row `i`.
    pub fn len_of(&self, i: usize) -> usize {
        (self.offsets[i + 1] - self.offsets[i]) as usize
    }
}

/// A `fixed_size_list<primitive, K>` column.
pub struct FixedColumn<'a, T: ArrowPrimitiveType> {
    values: &'a [T::Native],
    size: usize,
    nulls: Option<&'a arrow_buffer::NullBuffer>,
}

impl<T: ArrowPrimitiveType> FixedColumn<'_, T> {
    /// Values of row `i`, or `None` for a null row.
    pub fn row(&self, i: usize) -> Option<&[T::Native]> {
        if self.nulls.is_some_and(|n| n.is_null(i)) {
            return None;
        }
        Some(&self.values[i * self.size..(i + 1) * self.size])
    }
}

impl<'a> SampleView<'a> {
    /// Wraps a batch read from `path` (the path is only used in error messages).
    pub fn new(batch: &'a RecordBatch, path: &'a Path) -> SampleView<'a> {
        SampleView { batch, path }
    }

    /// Rows in the batch.
    pub fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn err(&self, column: &str, message: impl Into<String>) -> ShardError {
        ShardError::Column {
            path: self.path.to_path_buf(),
            column: column.to_string(),
            message: message.into(),
        }
    }

    /// The raw column.
    pub fn column(&self, name: &str) -> Result<&'a dyn Array, ShardError> {
        self.batch
            .column_by_name(name)
            .map(|c| c.as_ref())
            .ok_or_else(|| self.err(name, "missing (not in the file or not projected)"))
    }

    /// A primitive column.
    pub fn primitive<T: ArrowPrimitiveType>(
        &self,
        name: &str,
    ) -> Result<&'a PrimitiveArray<T>, ShardError> {
        let c = self.column(name)?;
        c.as_primitive_opt::<T>().ok_or_else(|| {
            self.err(
                name,
                format!("has type {}, expected {}", c.data_type(), T::DATA_TYPE),
            )
        })
    }

    /// A string column (plain or dictionary-encoded) as one `Option<String>` per row.
    pub fn strings(&self, name: &str) -> Result<Vec<Option<String>>, ShardError> {
        let c = self.column(name)?;
        let out = match c.data_type() {
            DataType::Utf8 => c
                .as_string::<i32>()
                .iter()
                .map(|v| v.map(str::to_string))
                .collect(),
            DataType::Dictionary(_, v) if **v == DataType::Utf8 => {
                let d = c
                    .as_dictionary_opt::<arrow_array::types::Int32Type>()
                    .ok_or_else(|| self.err(name, "expected int32 dictionary keys"))?;
                let values = d.values().as_string::<i32>();
                d.keys()
                    .iter()
                    .map(|k| k.map(|k| values.value(k as usize).to_string()))
                    .collect()
            }
            other => {
                return Err(self.err(name, format!("has type {other}, expected a string column")));
            }
        };
        Ok(out)
    }

    /// A `list<primitive>` or `list<fixed_size_list<primitive>>` column.
    pub fn list<T: ArrowPrimitiveType>(&self, name: &str) -> Result<ListColumn<'a, T>, ShardError> {
        let c = self.column(name)?;
        let l: &ListArray = c.as_list_opt::<i32>().ok_or_else(|| {
            self.err(name, format!("has type {}, expected a list", c.data_type()))
        })?;
        let inner = l.values();
        let (values, nested): (&PrimitiveArray<T>, usize) = match inner.data_type() {
            DataType::FixedSizeList(_, k) => {
                let f = inner.as_fixed_size_list();
                let v = f.values().as_primitive_opt::<T>().ok_or_else(|| {
                    self.err(name, format!("inner values are not {}", T::DATA_TYPE))
                })?;
                (v, *k as usize)
            }
            _ => (
                inner.as_primitive_opt::<T>().ok_or_else(|| {
                    self.err(
                        name,
                        format!(
                            "values are {}, expected {}",
                            inner.data_type(),
                            T::DATA_TYPE
                        ),
                    )
                })?,
                1,
            ),
        };
        Ok(ListColumn {
            offsets: l.value_offsets(),
            values: values.values(),
            nested,
        })
    }

    /// A `fixed_size_list<primitive, K>` column.
    pub fn fixed<T: ArrowPrimitiveType>(
        &self,
        name: &str,
    ) -> Result<FixedColumn<'a, T>, ShardError> {
        let c = self.column(name)?;
        let f = c.as_fixed_size_list_opt().ok_or_else(|| {
            self.err(
                name,
                format!("has type {}, expected a fixed-size list", c.data_type()),
            )
        })?;
        let v = f
            .values()
            .as_primitive_opt::<T>()
            .ok_or_else(|| self.err(name, format!("values are not {}", T::DATA_TYPE)))?;
        Ok(FixedColumn {
            values: v.values(),
            size: f.value_length() as usize,
            nulls: f.nulls(),
        })
    }

    /// The `action_mask` column, one `Vec<bool>` per row.
    pub fn action_mask(&self) -> Result<Vec<Vec<bool>>, ShardError> {
        let c = self.column("action_mask")?;
        let f = c
            .as_fixed_size_list_opt()
            .ok_or_else(|| self.err("action_mask", "expected fixed_size_list<bool>"))?;
        let v = f
            .values()
            .as_boolean_opt()
            .ok_or_else(|| self.err("action_mask", "expected boolean values"))?;
        let k = f.value_length() as usize;
        Ok((0..self.rows())
            .map(|i| (0..k).map(|s| v.value(i * k + s)).collect())
            .collect())
    }

    /// A fixed-size binary column (points, colors).
    pub fn binary(&self, name: &str) -> Result<&'a FixedSizeBinaryArray, ShardError> {
        let c = self.column(name)?;
        c.as_fixed_size_binary_opt().ok_or_else(|| {
            self.err(
                name,
                format!("has type {}, expected fixed_size_binary", c.data_type()),
            )
        })
    }

    /// Action chunks: row `i` is `D_a * T` values, joint-major.
    pub fn actions(&self) -> Result<ListColumn<'a, Float32Type>, ShardError> {
        self.list::<Float32Type>("actions")
    }

    /// Per-token u16 tags (`joint_index`, `joint_embodiment`, `joint_function`, `joint_rotation`).
    pub fn tags(&self, name: &str) -> Result<ListColumn<'a, UInt16Type>, ShardError> {
        self.list::<UInt16Type>(name)
    }

    /// The `joint_side` column.
    pub fn sides(&self) -> Result<ListColumn<'a, UInt8Type>, ShardError> {
        self.list::<UInt8Type>("joint_side")
    }

    /// The `point_counts` column.
    pub fn point_counts(&self) -> Result<FixedColumn<'a, UInt32Type>, ShardError> {
        self.fixed::<UInt32Type>("point_counts")
    }
}

/// Decodes a `points` value (raw little-endian f32) into xyz triples.
pub fn decode_points(bytes: &[u8]) -> Vec<[f32; 3]> {
    bytes
        .chunks_exact(12)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect()
}
