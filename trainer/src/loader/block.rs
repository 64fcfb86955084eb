//! Decoding one row group into typed, validated columns. Every row is checked against the dataset's shape
//! (T, T_o, N) and its own D_a before any of it reaches a batch, so a corrupt or inconsistent row group is an
//! error naming the file and row group, never silently wrong data.

use std::path::Path;
use std::sync::Arc;

use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int32Type, UInt16Type, UInt32Type, UInt64Type};
use arrow_buffer::{BooleanBuffer, NullBuffer, ScalarBuffer};
use arrow_schema::DataType;
use satdata_format::shard::{SampleView, ShardReader, columns};

use super::error::LoaderError;
use super::raw::{Blobs, RowGroupFile};

/// The columns the loader reads.
pub const COLUMNS: [&str; 15] = [
    columns::SAMPLE_ID,
    columns::DOMAIN,
    columns::EMBODIMENT_ID,
    columns::NUM_JOINTS,
    columns::ACTIONS,
    columns::ACTION_MASK,
    columns::STATE,
    columns::JOINT_INDEX,
    columns::JOINT_EMBODIMENT,
    columns::JOINT_FUNCTION,
    columns::JOINT_ROTATION,
    columns::POINT_COUNTS,
    columns::POINTS,
    columns::COLORS,
    columns::INSTRUCTION,
];

/// The shape every row must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// Action horizon T.
    pub horizon: usize,
    /// Observation history T_o.
    pub obs_horizon: usize,
    /// Points per cloud N.
    pub points: usize,
}

/// A `list<primitive>` column: offsets (in tokens) and flat values.
pub(crate) struct Lists<T: arrow_buffer::ArrowNativeType> {
    offsets: ScalarBuffer<i32>,
    values: ScalarBuffer<T>,
    width: usize,
}

impl<T: arrow_buffer::ArrowNativeType> Lists<T> {
    /// Lists of `width`-value tokens: row `i` holds tokens `offsets[i]..offsets[i + 1]`.
    pub(crate) fn new(offsets: ScalarBuffer<i32>, values: ScalarBuffer<T>, width: usize) -> Self {
        Lists {
            offsets,
            values,
            width,
        }
    }
    /// Tokens in row `i`.
    pub(crate) fn count(&self, i: usize) -> usize {
        (self.offsets[i + 1] - self.offsets[i]).max(0) as usize
    }
    /// Row `i`'s values (validated at decode, so in bounds).
    pub(crate) fn row(&self, i: usize) -> &[T] {
        let a = self.offsets[i] as usize * self.width;
        let b = self.offsets[i + 1] as usize * self.width;
        &self.values[a..b]
    }
}

/// Decoded samples alive in the process (all loaders): what the memory bound is about.
static LIVE_ROWS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Samples currently held decoded by every loader of the process (windows being served or prefetched, and
/// batches being assembled).
pub fn decoded_rows_alive() -> usize {
    LIVE_ROWS.load(std::sync::atomic::Ordering::Relaxed)
}

impl Drop for DecodedBlock {
    fn drop(&mut self) {
        LIVE_ROWS.fetch_sub(self.rows, std::sync::atomic::Ordering::Relaxed);
    }
}

/// One decoded row group (or the rows of it a stream uses).
pub struct DecodedBlock {
    pub(crate) rows: usize,
    pub(crate) sample_id: ScalarBuffer<u64>,
    /// 0 human, 1 robot, 2 sim.
    pub(crate) domain: Vec<u8>,
    pub(crate) embodiment: ScalarBuffer<u16>,
    pub(crate) joints: ScalarBuffer<u16>,
    pub(crate) actions: Lists<f32>,
    pub(crate) action_mask: BooleanBuffer,
    pub(crate) state: Lists<f32>,
    pub(crate) joint_index: Lists<u16>,
    pub(crate) function: Lists<u16>,
    pub(crate) rotation: Lists<u16>,
    pub(crate) point_counts: Option<(ScalarBuffer<u32>, Option<NullBuffer>)>,
    pub(crate) points: Option<Blobs>,
    pub(crate) colors: Option<Blobs>,
    /// Per row: index into `instructions`.
    pub(crate) instruction: Vec<Option<u32>>,
    /// Distinct instructions of the block with their stable ids.
    pub(crate) instructions: Vec<(Arc<str>, i64)>,
}

impl DecodedBlock {
    /// Rows in the block.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Whether row `i` has a point cloud.
    pub(crate) fn points_row(&self, i: usize) -> Option<&[u8]> {
        let p = self.points.as_ref()?.value(i)?;
        let (counts, nulls) = self.point_counts.as_ref()?;
        if nulls.as_ref().is_some_and(|n| n.is_null(i)) || counts.is_empty() {
            return None;
        }
        Some(p)
    }
    /// Row `i`'s T_o point counts (validated <= N).
    pub(crate) fn counts_row(&self, i: usize, obs: usize) -> &[u32] {
        match &self.point_counts {
            Some((c, _)) if c.len() >= (i + 1) * obs => &c[i * obs..(i + 1) * obs],
            _ => &[],
        }
    }
    /// Row `i`'s colours, if any.
    pub(crate) fn colors_row(&self, i: usize) -> Option<&[u8]> {
        self.colors.as_ref()?.value(i)
    }
}

/// The dataset-stable id of an instruction: the first 8 bytes of its UTF-8 SHA-256, big-endian, with the top
/// bit cleared (so it is a non-negative int64); `-1` stands for no instruction.
pub fn instruction_id(text: &str) -> i64 {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(text.as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    (u64::from_be_bytes(b) >> 1) as i64
}

fn lists<T: arrow_array::ArrowPrimitiveType>(
    view: &SampleView<'_>,
    name: &str,
    path: &Path,
) -> Result<Lists<T::Native>, LoaderError> {
    let c = view.column(name)?;
    let l = c.as_list_opt::<i32>().ok_or_else(|| {
        LoaderError::bad_shard(
            path,
            format!("column `{name}` is {}, expected a list", c.data_type()),
        )
    })?;
    let inner = l.values();
    let (values, width) = match inner.data_type() {
        DataType::FixedSizeList(_, k) => (
            inner
                .as_fixed_size_list()
                .values()
                .as_primitive_opt::<T>()
                .cloned(),
            (*k).max(0) as usize,
        ),
        _ => (inner.as_primitive_opt::<T>().cloned(), 1),
    };
    let values = values.ok_or_else(|| {
        LoaderError::bad_shard(
            path,
            format!("column `{name}`: values are not {}", T::DATA_TYPE),
        )
    })?;
    let offsets = l.offsets().inner().clone();
    let last = offsets.last().copied().unwrap_or(0).max(0) as usize;
    if offsets.first().copied().unwrap_or(0) < 0
        || offsets.windows(2).any(|w| w[1] < w[0])
        || last * width > values.len()
    {
        return Err(LoaderError::bad_shard(
            path,
            format!("column `{name}`: list offsets out of range"),
        ));
    }
    Ok(Lists {
        offsets,
        values: values.values().clone(),
        width,
    })
}

fn domain_code(s: &str) -> Option<u8> {
    match s {
        "human" => Some(0),
        "robot" => Some(1),
        "sim" => Some(2),
        _ => None,
    }
}

/// The columns read through Arrow: [`COLUMNS`] without `actions`, `points` and `colors`, the three largest,
/// which [`RowGroupFile`] decodes from their pages.
const ARROW_COLUMNS: [&str; 12] = [
    columns::SAMPLE_ID,
    columns::DOMAIN,
    columns::EMBODIMENT_ID,
    columns::NUM_JOINTS,
    columns::ACTION_MASK,
    columns::STATE,
    columns::JOINT_INDEX,
    columns::JOINT_EMBODIMENT,
    columns::JOINT_FUNCTION,
    columns::JOINT_ROTATION,
    columns::POINT_COUNTS,
    columns::INSTRUCTION,
];

/// Runs `f`, turning a panic of the Parquet decoder (on a hostile file) into an error.
fn guarded<T>(
    path: &Path,
    group: usize,
    f: impl FnOnce() -> Result<T, String>,
) -> Result<T, LoaderError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .map_err(|_| {
            LoaderError::bad_shard(
                path,
                format!("row group {group}: the Parquet decoder failed"),
            )
        })?
        .map_err(|e| LoaderError::bad_shard(path, format!("row group {group}: {e}")))
}

/// Reads row group `group` of `reader` and checks every row against `shape`; `colors` also reads the
/// colours (otherwise [`DecodedBlock`] holds none).
pub fn decode(
    reader: &ShardReader,
    group: usize,
    shape: Shape,
    colors: bool,
) -> Result<DecodedBlock, LoaderError> {
    let path = reader.path();
    // Every column chunk this decode reads, in one read of the file.
    let mut wanted: Vec<&str> = ARROW_COLUMNS.to_vec();
    wanted.extend([columns::ACTIONS, columns::POINTS]);
    if colors {
        wanted.push(columns::COLORS);
    }
    // A decoder bug on a hostile file must not take the process down: turn a panic into an error.
    let (bytes, footer, batch) = guarded(path, group, || {
        let footer = reader.row_group_footer(group).map_err(|e| e.to_string())?;
        let bytes = reader
            .row_group_bytes(group, Some(&wanted))
            .map_err(|e| e.to_string())?;
        let batch = reader
            .read_row_group_from(&bytes, &footer, Some(&ARROW_COLUMNS))
            .map_err(|e| e.to_string())?;
        Ok((bytes, footer, batch))
    })?;
    let at = |m: String| LoaderError::bad_shard(path, format!("row group {group}: {m}"));
    let view = SampleView::new(&batch, path);
    let rows = view.rows();
    if rows as u64 != reader.row_group_rows(group) {
        return Err(at(format!(
            "decoded {rows} rows, the footer says {}",
            reader.row_group_rows(group)
        )));
    }
    let sample_id = view
        .primitive::<UInt64Type>(columns::SAMPLE_ID)?
        .values()
        .clone();
    let embodiment = view
        .primitive::<UInt16Type>(columns::EMBODIMENT_ID)?
        .values()
        .clone();
    let joints = view
        .primitive::<UInt16Type>(columns::NUM_JOINTS)?
        .values()
        .clone();
    let domain = view
        .strings(columns::DOMAIN)?
        .iter()
        .enumerate()
        .map(|(i, d)| {
            d.as_deref().and_then(domain_code).ok_or_else(|| {
                at(format!(
                    "row {i}: domain {d:?}, expected human, robot or sim"
                ))
            })
        })
        .collect::<Result<Vec<u8>, _>>()?;
    let frame = shape.obs_horizon * shape.points;
    let (actions, points, colors) = guarded(path, group, || {
        let mut file = RowGroupFile::new(bytes, footer.parquet(), 0)?;
        let actions = file.nested_f32(columns::ACTIONS, shape.horizon)?;
        let points = file.blobs(columns::POINTS, frame * 12)?;
        let colors = if colors {
            Some(file.blobs(columns::COLORS, frame * 3)?)
        } else {
            None
        };
        Ok((actions, points, colors))
    })?;
    let state = lists::<Float32Type>(&view, columns::STATE, path)?;
    let joint_index = lists::<UInt16Type>(&view, columns::JOINT_INDEX, path)?;
    let joint_embodiment = lists::<UInt16Type>(&view, columns::JOINT_EMBODIMENT, path)?;
    let function = lists::<UInt16Type>(&view, columns::JOINT_FUNCTION, path)?;
    let rotation = lists::<UInt16Type>(&view, columns::JOINT_ROTATION, path)?;
    let mask_col = view.column(columns::ACTION_MASK)?;
    let mask = mask_col
        .as_fixed_size_list_opt()
        .filter(|f| f.value_length() as usize == shape.horizon)
        .and_then(|f| f.values().as_boolean_opt().map(|b| b.values().clone()))
        .ok_or_else(|| {
            at(format!(
                "action_mask is not fixed_size_list<bool, {}>",
                shape.horizon
            ))
        })?;
    if mask.len() != rows * shape.horizon {
        return Err(at("action_mask has the wrong length".to_string()));
    }
    let counts_col = view.column(columns::POINT_COUNTS)?;
    let point_counts = match counts_col.as_fixed_size_list_opt() {
        Some(f) if f.value_length() as usize == shape.obs_horizon => {
            let v = f
                .values()
                .as_primitive_opt::<UInt32Type>()
                .ok_or_else(|| at("point_counts values are not uint32".to_string()))?;
            if v.len() != rows * shape.obs_horizon {
                return Err(at("point_counts has the wrong length".to_string()));
            }
            Some((v.values().clone(), f.nulls().cloned()))
        }
        _ => {
            return Err(at(format!(
                "point_counts is not fixed_size_list<uint32, {}>",
                shape.obs_horizon
            )));
        }
    };
    debug_assert_eq!(points.width(), frame * 12);
    // Instructions: dictionary keys resolved once per block.
    let instr_col = view.column(columns::INSTRUCTION)?;
    let (instruction, instructions) = match instr_col.data_type() {
        DataType::Dictionary(_, v) if **v == DataType::Utf8 => {
            let d = instr_col
                .as_dictionary_opt::<Int32Type>()
                .ok_or_else(|| at("instruction keys are not int32".to_string()))?;
            let values = d.values().as_string::<i32>();
            let dict: Vec<(Arc<str>, i64)> = values
                .iter()
                .map(|v| {
                    let s = v.unwrap_or_default();
                    (Arc::<str>::from(s), instruction_id(s))
                })
                .collect();
            let keys = d
                .keys()
                .iter()
                .map(|k| match k {
                    Some(k) if (k as usize) < dict.len() && k >= 0 => Ok(Some(k as u32)),
                    Some(k) => Err(at(format!("instruction key {k} outside its dictionary"))),
                    None => Ok(None),
                })
                .collect::<Result<Vec<_>, _>>()?;
            (keys, dict)
        }
        _ => {
            let strings = view.strings(columns::INSTRUCTION)?;
            let mut dict: Vec<(Arc<str>, i64)> = Vec::new();
            let keys = strings
                .iter()
                .map(|s| {
                    s.as_ref().map(|s| {
                        let k = dict.iter().position(|(d, _)| &**d == s).unwrap_or_else(|| {
                            dict.push((Arc::from(s.as_str()), instruction_id(s)));
                            dict.len() - 1
                        });
                        k as u32
                    })
                })
                .collect();
            (keys, dict)
        }
    };
    LIVE_ROWS.fetch_add(rows, std::sync::atomic::Ordering::Relaxed);
    let block = DecodedBlock {
        rows,
        sample_id,
        domain,
        embodiment,
        joints,
        actions,
        action_mask: mask,
        state,
        joint_index,
        function,
        rotation,
        point_counts,
        points: Some(points),
        colors,
        instruction,
        instructions,
    };
    // NaN and infinity are looked for once over the block's flat values (a loop the compiler vectorizes);
    // only a block that has one is searched row by row, for the message.
    let finite = all_finite(&block.actions.values) && all_finite(&block.state.values);
    for i in 0..rows {
        check_row(&block, &joint_embodiment, i, shape, finite)
            .map_err(|m| at(format!("sample {}: {m}", block.sample_id[i])))?;
    }
    Ok(block)
}

/// Whether no value is NaN or infinite (all exponent bits set), without an early exit so that it vectorizes.
fn all_finite(values: &[f32]) -> bool {
    const EXP: u32 = 0x7f80_0000;
    values.chunks(4096).all(|c| {
        c.iter()
            .fold(0u32, |acc, v| acc | u32::from(v.to_bits() & EXP == EXP))
            == 0
    })
}

/// Why one decoded sample is inconsistent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(crate) enum RowError {
    /// `num_joints` is 0.
    #[error("has no joint tokens")]
    NoJoints,
    /// A per-joint column disagrees with `num_joints`.
    #[error("{column} has {tokens} tokens, num_joints is {joints}")]
    Tokens {
        /// The column.
        column: &'static str,
        /// Its tokens in this sample.
        tokens: usize,
        /// `num_joints`.
        joints: usize,
    },
    /// A token of another embodiment.
    #[error("a token has embodiment {token}, the sample's is {sample}")]
    Embodiment {
        /// The token's embodiment.
        token: u16,
        /// The sample's.
        sample: u16,
    },
    /// NaN or infinity.
    #[error("actions or state hold NaN or infinity")]
    NotFinite,
    /// A frame with more points than the block's `N`.
    #[error("a frame claims {count} points, N is {points}")]
    Points {
        /// The frame's count.
        count: u32,
        /// The points per frame.
        points: usize,
    },
}

fn check_row(
    b: &DecodedBlock,
    joint_embodiment: &Lists<u16>,
    i: usize,
    shape: Shape,
    finite: bool,
) -> Result<(), RowError> {
    let d = b.joints[i] as usize;
    if d == 0 {
        return Err(RowError::NoJoints);
    }
    for (name, n) in [
        (columns::ACTIONS, b.actions.count(i)),
        (columns::STATE, b.state.count(i)),
        (columns::JOINT_INDEX, b.joint_index.count(i)),
        (columns::JOINT_EMBODIMENT, joint_embodiment.count(i)),
        (columns::JOINT_FUNCTION, b.function.count(i)),
        (columns::JOINT_ROTATION, b.rotation.count(i)),
    ] {
        if n != d {
            return Err(RowError::Tokens {
                column: name,
                tokens: n,
                joints: d,
            });
        }
    }
    let e = b.embodiment[i];
    if let Some(&x) = joint_embodiment.row(i).iter().find(|&&x| x != e) {
        return Err(RowError::Embodiment {
            token: x,
            sample: e,
        });
    }
    if !finite
        && b.actions
            .row(i)
            .iter()
            .chain(b.state.row(i))
            .any(|v| !v.is_finite())
    {
        return Err(RowError::NotFinite);
    }
    if b.points_row(i).is_some() {
        let counts = b.counts_row(i, shape.obs_horizon);
        if let Some(c) = counts.iter().find(|&&c| c as usize > shape.points) {
            return Err(RowError::Points {
                count: *c,
                points: shape.points,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_finds_nan_and_infinity_anywhere() {
        let mut v: Vec<f32> = (0..10_000).map(|i| (i as f32 - 5000.0) * 1e-3).collect();
        v.extend([f32::MAX, f32::MIN, f32::MIN_POSITIVE, 1e-45, -0.0]);
        assert!(all_finite(&v));
        assert!(all_finite(&[]));
        for at in [0, 1, 4095, 4096, 4097, 9_999, v.len() - 1] {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -f32::NAN] {
                let mut w = v.clone();
                w[at] = bad;
                assert!(!all_finite(&w), "{bad} at {at}");
            }
        }
    }
}
