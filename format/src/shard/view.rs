//! Typed, zero-copy access to the columns of a shard record batch.

use std::path::Path;

use arrow_array::cast::AsArray;
use std::sync::Arc;

use arrow_array::types::{Float32Type, Float64Type, UInt8Type, UInt16Type, UInt32Type};
use arrow_array::{
    Array, ArrowPrimitiveType, FixedSizeBinaryArray, ListArray, PrimitiveArray, RecordBatch,
};
use arrow_schema::DataType;

use super::{JointTokens, Sample, ShardError, columns};
use crate::episode::Domain;
use crate::pointcloud::PreparedCloud;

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
        let c = self.column(columns::ACTION_MASK)?;
        let f = c
            .as_fixed_size_list_opt()
            .ok_or_else(|| self.err(columns::ACTION_MASK, "expected fixed_size_list<bool>"))?;
        let v = f
            .values()
            .as_boolean_opt()
            .ok_or_else(|| self.err(columns::ACTION_MASK, "expected boolean values"))?;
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
        self.list::<Float32Type>(columns::ACTIONS)
    }

    /// Per-token u16 tags (`joint_index`, `joint_embodiment`, `joint_function`, `joint_rotation`).
    pub fn tags(&self, name: &str) -> Result<ListColumn<'a, UInt16Type>, ShardError> {
        self.list::<UInt16Type>(name)
    }

    /// The `joint_side` column.
    pub fn sides(&self) -> Result<ListColumn<'a, UInt8Type>, ShardError> {
        self.list::<UInt8Type>(columns::JOINT_SIDE)
    }

    /// The `point_counts` column.
    pub fn point_counts(&self) -> Result<FixedColumn<'a, UInt32Type>, ShardError> {
        self.fixed::<UInt32Type>(columns::POINT_COUNTS)
    }

    /// The rows as [`Sample`]s, ready for a `ShardWriter` (to merge, filter or re-shard datasets; the writer
    /// numbers the samples anew). Needs every column. A cloud frame with no points comes back as `None`;
    /// colours come back for every frame of a row that has them.
    pub fn samples(&self) -> Result<Vec<Sample>, ShardError> {
        let strings = |name: &str| -> Result<Vec<Arc<str>>, ShardError> {
            self.strings(name)?
                .into_iter()
                .map(|v| v.map(Arc::from).ok_or_else(|| self.err(name, "null value")))
                .collect()
        };
        let (episode, source, domain, embodiment) = (
            strings(columns::EPISODE_ID)?,
            strings(columns::SOURCE)?,
            self.strings(columns::DOMAIN)?,
            strings(columns::EMBODIMENT)?,
        );
        let instruction = self.strings(columns::INSTRUCTION)?;
        let embodiment_id = self.primitive::<UInt16Type>(columns::EMBODIMENT_ID)?;
        let start_frame = self.primitive::<UInt32Type>(columns::START_FRAME)?;
        let start_time = self.primitive::<Float64Type>(columns::START_TIME)?;
        let segment_frames = self.primitive::<UInt32Type>(columns::SEGMENT_FRAMES)?;
        let fps = self.primitive::<Float32Type>(columns::FPS)?;
        let (actions, mask, state) = (
            self.actions()?,
            self.action_mask()?,
            self.list::<Float32Type>(columns::STATE)?,
        );
        let tags = [
            self.tags(columns::JOINT_INDEX)?,
            self.tags(columns::JOINT_EMBODIMENT)?,
            self.tags(columns::JOINT_FUNCTION)?,
            self.tags(columns::JOINT_ROTATION)?,
        ];
        let sides = self.sides()?;
        let counts = self.point_counts()?;
        let (points, colors) = (self.binary(columns::POINTS)?, self.binary(columns::COLORS)?);
        let frames = self
            .column(columns::POINT_COUNTS)?
            .as_fixed_size_list_opt()
            .map_or(0, |f| f.value_length() as usize);
        let n = if frames == 0 {
            0
        } else {
            points.value_length() as usize / (frames * 12)
        };
        if points.value_length() as usize != frames * n * 12
            || colors.value_length() as usize != frames * n * 3
        {
            return Err(self.err(
                columns::POINTS,
                format!(
                    "{} bytes of points and {} of colours per row do not hold {frames} frames of the same N",
                    points.value_length(),
                    colors.value_length()
                ),
            ));
        }
        let mut out = Vec::with_capacity(self.rows());
        for i in 0..self.rows() {
            let domain: Domain = domain[i]
                .as_deref()
                .unwrap_or_default()
                .parse()
                .map_err(|e: String| self.err(columns::DOMAIN, format!("row {i}: {e}")))?;
            let clouds = match counts.row(i) {
                Some(c) if points.is_valid(i) => {
                    let xyz = decode_points(points.value(i));
                    let rgb = colors.is_valid(i).then(|| colors.value(i));
                    Some(
                        c.iter()
                            .enumerate()
                            .map(|(k, &count)| {
                                (count > 0).then(|| {
                                    Arc::new(PreparedCloud {
                                        xyz: xyz[k * n..(k + 1) * n].to_vec(),
                                        rgb: rgb.map(|b| {
                                            b[k * n * 3..(k + 1) * n * 3]
                                                .chunks_exact(3)
                                                .map(|q| [q[0], q[1], q[2]])
                                                .collect()
                                        }),
                                        count: count as usize,
                                    })
                                })
                            })
                            .collect(),
                    )
                }
                _ => None,
            };
            out.push(Sample {
                episode_id: episode[i].clone(),
                source: source[i].clone(),
                domain,
                embodiment_id: embodiment_id.value(i),
                embodiment: embodiment[i].clone(),
                start_frame: start_frame.value(i),
                start_time: start_time.value(i),
                segment_frames: segment_frames.value(i),
                fps: fps.value(i),
                tokens: Arc::new(JointTokens {
                    index: tags[0].row(i).to_vec(),
                    embodiment: tags[1].row(i).to_vec(),
                    function: tags[2].row(i).to_vec(),
                    rotation: tags[3].row(i).to_vec(),
                    side: sides.row(i).to_vec(),
                }),
                actions: actions.row(i).to_vec(),
                action_mask: mask[i].clone(),
                state: state.row(i).to_vec(),
                clouds,
                instruction: instruction[i].as_deref().map(Arc::from),
            });
        }
        Ok(out)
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
