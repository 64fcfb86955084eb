//! Export to a LeRobot v3.0 dataset (LeRobot `src/lerobot/datasets/utils.py` layout, checked against a real
//! v3.0 dataset):
//!
//! ```text
//! OUT/meta/info.json                         codebase_version v3.0, fps, features (names in codebook order)
//! OUT/meta/stats.json                        {feature: {min, max, mean, std, count, q01, q10, q50, q90, q99}}
//! OUT/meta/tasks.parquet                     task_index + the task text as the pandas index
//! OUT/meta/episodes/chunk-000/file-000.parquet   per episode: tasks, length, data file, index range, stats
//! OUT/meta/satdata.json                      where the export came from, and the point-cloud layout
//! OUT/meta/satdata_mapping.toml              the `ingest lerobot` mapping that reads the export back
//! OUT/data/chunk-000/file-NNN.parquet        per-frame rows (SNAPPY, HF feature metadata)
//! ```
//!
//! Rows: `observation.state` and `action` (float32[D], fixed-size lists), `timestamp` (float32,
//! `frame_index / fps`), `frame_index`, `episode_index`, `index`, `task_index` (int64). When the dataset has
//! clouds, `observation.pointcloud` is float32[N * 3] (the frame's N points, x y z in metres in FPS order,
//! flattened; zeros when the frame has no fresh cloud), `observation.pointcloud_count` int64 (real points,
//! 0 = none), and with colours `observation.pointcloud_rgb` uint8[N * 3]. LeRobot has no standard for
//! point clouds; this follows Fourier's converter (flat float32 list). Statistics cover every feature but
//! the point-cloud vectors. Quantiles are exact (linear interpolation, as numpy's default); std is the
//! population std.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray, UInt8Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::Serialize;
use serde_json::{Value, json};

use super::frames::{ExportEpisode, Selection, read_episodes};
use super::{ExportError, Progress, write_atomic};
use crate::shard::Dataset;

/// Export settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LerobotExportOptions {
    /// Which episodes.
    pub selection: Selection,
    /// Start a new data file after this many bytes of row data (LeRobot's `data_files_size_in_mb`).
    pub data_file_bytes: u64,
    /// Write point clouds when the dataset has them.
    pub pointclouds: bool,
    /// Replace an existing export.
    pub overwrite: bool,
}

impl Default for LerobotExportOptions {
    fn default() -> Self {
        Self {
            selection: Selection::default(),
            data_file_bytes: 100 << 20,
            pointclouds: true,
            overwrite: false,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LerobotExportSummary {
    /// The output directory.
    pub out: PathBuf,
    /// Episodes written.
    pub episodes: usize,
    /// Frames (rows) written.
    pub frames: usize,
    /// Distinct tasks.
    pub tasks: usize,
    /// Data files.
    pub data_files: usize,
    /// Frame rate.
    pub fps: f64,
    /// Embodiment exported.
    pub embodiment: String,
    /// Joints per state vector.
    pub joints: usize,
    /// Points per cloud frame, when clouds were written.
    pub points: Option<usize>,
}

/// Name of the point-cloud feature.
pub const POINTCLOUD: &str = "observation.pointcloud";
/// Name of the point-count feature.
pub const POINTCLOUD_COUNT: &str = "observation.pointcloud_count";
/// Name of the point-colour feature.
pub const POINTCLOUD_RGB: &str = "observation.pointcloud_rgb";

/// The mapping file an export writes for `ingest lerobot` (in `meta/`).
pub const MAPPING_FILE: &str = "satdata_mapping.toml";

const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
const CHUNKS_SIZE: usize = 1000;

fn dataset_err(dir: &Path, message: impl Into<String>) -> ExportError {
    ExportError::Dataset {
        dataset: dir.to_path_buf(),
        message: message.into(),
    }
}

/// Prepares the output directory: absent, empty, or (with `overwrite`) a previous LeRobot export.
pub(crate) fn prepare_out(out: &Path, overwrite: bool) -> Result<(), ExportError> {
    if out.exists() {
        let empty = std::fs::read_dir(out)
            .map_err(ExportError::io(out))?
            .next()
            .is_none();
        if !empty {
            if !overwrite {
                return Err(ExportError::Exists(out.to_path_buf()));
            }
            if !out.join("meta").join("info.json").is_file() {
                return Err(ExportError::Dataset {
                    dataset: out.to_path_buf(),
                    message:
                        "is not empty and holds no LeRobot dataset (meta/info.json): not replaced"
                            .into(),
                });
            }
            // The info.json goes first, so an interrupted replacement never looks finished.
            std::fs::remove_file(out.join("meta").join("info.json"))
                .map_err(ExportError::io(out))?;
            for sub in ["meta", "data"] {
                let p = out.join(sub);
                if p.exists() {
                    std::fs::remove_dir_all(&p).map_err(ExportError::io(&p))?;
                }
            }
        }
    }
    std::fs::create_dir_all(out).map_err(ExportError::io(out))
}

/// Per-element statistics of one feature, as LeRobot stores them.
#[derive(Debug, Clone, PartialEq)]
struct Stats {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    count: i64,
    quantiles: [Vec<f64>; 5],
}

const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics over `rows` of `width` values each (row-major).
fn stats(values: &[f64], width: usize) -> Stats {
    let n = values.len().checked_div(width).unwrap_or(0);
    let mut st = Stats {
        min: Vec::new(),
        max: Vec::new(),
        mean: Vec::new(),
        std: Vec::new(),
        count: n as i64,
        quantiles: Default::default(),
    };
    for j in 0..width {
        let mut col: Vec<f64> = (0..n).map(|r| values[r * width + j]).collect();
        col.sort_by(f64::total_cmp);
        let mean = col.iter().sum::<f64>() / n.max(1) as f64;
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n.max(1) as f64;
        st.min.push(col.first().copied().unwrap_or(0.0));
        st.max.push(col.last().copied().unwrap_or(0.0));
        st.mean.push(mean);
        st.std.push(var.sqrt());
        for (k, (_, q)) in QUANTILES.iter().enumerate() {
            st.quantiles[k].push(quantile(&col, *q));
        }
    }
    st
}

/// Linear-interpolation quantile of sorted values (numpy's default method).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

impl Stats {
    /// As stats.json holds it; integer features have integer min and max (as LeRobot writes them).
    fn to_json(&self, integer: bool) -> Value {
        let mut m = serde_json::Map::new();
        if integer {
            let ints = |v: &[f64]| v.iter().map(|x| *x as i64).collect::<Vec<_>>();
            m.insert("min".into(), json!(ints(&self.min)));
            m.insert("max".into(), json!(ints(&self.max)));
        } else {
            m.insert("min".into(), json!(self.min));
            m.insert("max".into(), json!(self.max));
        }
        m.insert("mean".into(), json!(self.mean));
        m.insert("std".into(), json!(self.std));
        m.insert("count".into(), json!([self.count]));
        for (k, (name, _)) in QUANTILES.iter().enumerate() {
            m.insert((*name).into(), json!(self.quantiles[k]));
        }
        Value::Object(m)
    }
}

/// The per-frame columns of all exported episodes, flattened.
struct Rows {
    state: Vec<f64>,
    action: Vec<f64>,
    timestamp: Vec<f64>,
    frame_index: Vec<f64>,
    episode_index: Vec<f64>,
    index: Vec<f64>,
    task_index: Vec<f64>,
    count: Vec<f64>,
}

fn element() -> Arc<Field> {
    Arc::new(Field::new("element", DataType::Float32, true))
}

fn fixed_f32(values: Vec<f32>, width: usize) -> ArrayRef {
    Arc::new(FixedSizeListArray::new(
        element(),
        width as i32,
        Arc::new(Float32Array::from(values)),
        None,
    ))
}

fn fixed_u8(values: Vec<u8>, width: usize) -> ArrayRef {
    Arc::new(FixedSizeListArray::new(
        Arc::new(Field::new("element", DataType::UInt8, true)),
        width as i32,
        Arc::new(UInt8Array::from(values)),
        None,
    ))
}

fn hf_value(dtype: &str) -> Value {
    json!({"dtype": dtype, "_type": "Value"})
}

fn hf_list(dtype: &str, length: usize) -> Value {
    json!({"feature": {"dtype": dtype, "_type": "Value"}, "length": length, "_type": "List"})
}

fn parquet_bytes(path: &Path, batch: &RecordBatch) -> Result<Vec<u8>, ExportError> {
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("satdata {}", env!("CARGO_PKG_VERSION")))
        .build();
    let enc = |source: parquet::errors::ParquetError| ExportError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props)).map_err(enc)?;
    w.write(batch).map_err(enc)?;
    w.close().map_err(enc)?;
    Ok(buf)
}

fn batch(path: &Path, schema: Schema, columns: Vec<ArrayRef>) -> Result<RecordBatch, ExportError> {
    RecordBatch::try_new(Arc::new(schema), columns).map_err(|source| ExportError::Arrow {
        path: path.to_path_buf(),
        source,
    })
}

/// Exports `dataset` (a satdata dataset) to a LeRobot v3.0 dataset in `out`.
pub fn export(
    dataset: &Dataset,
    out: &Path,
    options: &LerobotExportOptions,
    progress: &dyn Progress,
) -> Result<LerobotExportSummary, ExportError> {
    let dir = dataset.dir.as_path();
    let episodes = read_episodes(dataset, &options.selection, progress)?;
    let Some(first) = episodes.first() else {
        return Err(dataset_err(dir, "no episode to export"));
    };
    let names: Vec<&str> = {
        let mut v: Vec<&str> = episodes
            .iter()
            .map(|e| e.embodiment.name.as_str())
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    if names.len() > 1 {
        return Err(dataset_err(
            dir,
            format!(
                "holds several embodiments ({}); a LeRobot dataset has one state vector: export one embodiment at a time",
                names.join(", ")
            ),
        ));
    }
    if let Some(e) = episodes.iter().find(|e| e.joint_names != first.joint_names) {
        return Err(dataset_err(
            dir,
            format!(
                "episode {} has other joints than episode {}: a LeRobot dataset has one state vector",
                e.id, first.id
            ),
        ));
    }
    let d = first.joint_names.len();
    let fps = first.fps;
    let n_points = dataset.manifest.params.points;
    let has_clouds = options.pointclouds
        && episodes
            .iter()
            .any(|e| e.frames.iter().any(|f| f.cloud.is_some()));
    let has_rgb = has_clouds
        && episodes.iter().any(|e| {
            e.frames
                .iter()
                .any(|f| f.cloud.as_ref().is_some_and(|c| c.rgb.is_some()))
        });
    prepare_out(out, options.overwrite)?;

    // Tasks in order of first use; an episode without an instruction gets the empty task.
    let mut tasks: Vec<String> = Vec::new();
    let task_of = |e: &ExportEpisode, tasks: &mut Vec<String>| -> usize {
        let t = e.instruction.clone().unwrap_or_default();
        match tasks.iter().position(|x| *x == t) {
            Some(i) => i,
            None => {
                tasks.push(t);
                tasks.len() - 1
            }
        }
    };

    // Feature list (info.json and the HF metadata), in column order.
    let joint_names: Vec<String> = first.joint_names.clone();
    let mut features = serde_json::Map::new();
    let mut hf = serde_json::Map::new();
    let mut fields = vec![
        Field::new(
            "observation.state",
            DataType::FixedSizeList(element(), d as i32),
            true,
        ),
        Field::new("action", DataType::FixedSizeList(element(), d as i32), true),
    ];
    for key in ["observation.state", "action"] {
        features.insert(
            key.into(),
            json!({"dtype": "float32", "shape": [d], "names": joint_names}),
        );
        hf.insert(key.into(), hf_list("float32", d));
    }
    if has_clouds {
        let w = n_points * 3;
        fields.push(Field::new(
            POINTCLOUD,
            DataType::FixedSizeList(element(), w as i32),
            true,
        ));
        features.insert(
            POINTCLOUD.into(),
            json!({"dtype": "float32", "shape": [w], "names": null,
                   "info": {"layout": "N x (x, y, z) flattened, metres, farthest-point-sampling order",
                            "points": n_points, "count_feature": POINTCLOUD_COUNT}}),
        );
        hf.insert(POINTCLOUD.into(), hf_list("float32", w));
        fields.push(Field::new(POINTCLOUD_COUNT, DataType::Int64, true));
        features.insert(
            POINTCLOUD_COUNT.into(),
            json!({"dtype": "int64", "shape": [1], "names": null}),
        );
        hf.insert(POINTCLOUD_COUNT.into(), hf_value("int64"));
        if has_rgb {
            fields.push(Field::new(
                POINTCLOUD_RGB,
                DataType::FixedSizeList(
                    Arc::new(Field::new("element", DataType::UInt8, true)),
                    w as i32,
                ),
                true,
            ));
            features.insert(
                POINTCLOUD_RGB.into(),
                json!({"dtype": "uint8", "shape": [w], "names": null,
                       "info": {"layout": "N x (r, g, b) flattened, 0-255, aligned with observation.pointcloud"}}),
            );
            hf.insert(POINTCLOUD_RGB.into(), hf_list("uint8", w));
        }
    }
    fields.push(Field::new("timestamp", DataType::Float32, true));
    features.insert(
        "timestamp".into(),
        json!({"dtype": "float32", "shape": [1], "names": null}),
    );
    hf.insert("timestamp".into(), hf_value("float32"));
    for key in ["frame_index", "episode_index", "index", "task_index"] {
        fields.push(Field::new(key, DataType::Int64, true));
        features.insert(
            key.into(),
            json!({"dtype": "int64", "shape": [1], "names": null}),
        );
        hf.insert(key.into(), hf_value("int64"));
    }
    let hf_meta =
        crate::fsio::sorted_json(json!({"info": {"features": Value::Object(hf)}})).to_string();
    let schema = || {
        Schema::new_with_metadata(
            fields.clone(),
            std::collections::HashMap::from([("huggingface".to_string(), hf_meta.clone())]),
        )
    };

    // Data files: whole episodes, a new file once the current one passes the size limit.
    let row_bytes = (2 * d * 4 + 4 + 4 * 8) as u64
        + if has_clouds {
            (n_points * 12 + 8 + if has_rgb { n_points * 3 } else { 0 }) as u64
        } else {
            0
        };
    let mut all = Rows {
        state: Vec::new(),
        action: Vec::new(),
        timestamp: Vec::new(),
        frame_index: Vec::new(),
        episode_index: Vec::new(),
        index: Vec::new(),
        task_index: Vec::new(),
        count: Vec::new(),
    };
    let mut episode_rows: Vec<EpisodeRow> = Vec::new();
    let mut file_index = 0usize;
    let mut file_eps: Vec<usize> = Vec::new();
    let mut data_files = 0usize;
    let mut global = 0usize;
    let flush = |eps: &[usize],
                 file_index: usize,
                 episode_rows: &[EpisodeRow]|
     -> Result<(), ExportError> {
        if eps.is_empty() {
            return Ok(());
        }
        let rel = data_rel(file_index);
        let path = out.join(&rel);
        let mut st = Vec::new();
        let mut ac = Vec::new();
        let mut ts = Vec::new();
        let mut fi = Vec::new();
        let mut ei = Vec::new();
        let mut ix = Vec::new();
        let mut ti = Vec::new();
        let mut pts: Vec<f32> = Vec::new();
        let mut cnt: Vec<i64> = Vec::new();
        let mut rgb: Vec<u8> = Vec::new();
        for &k in eps {
            let e = &episodes[k];
            let row = &episode_rows[k];
            for (f, fr) in e.frames.iter().enumerate() {
                st.extend_from_slice(&fr.state);
                ac.extend_from_slice(&fr.action);
                ts.push((f as f64 / fps) as f32);
                fi.push(f as i64);
                ei.push(k as i64);
                ix.push((row.from + f) as i64);
                ti.push(row.task as i64);
                if has_clouds {
                    match &fr.cloud {
                        Some(c) if c.xyz.len() == n_points => {
                            pts.extend(c.xyz.iter().flatten());
                            cnt.push(c.count as i64);
                            if has_rgb {
                                match &c.rgb {
                                    Some(v) => rgb.extend(v.iter().flatten()),
                                    None => rgb.extend(std::iter::repeat_n(0, n_points * 3)),
                                }
                            }
                        }
                        _ => {
                            pts.extend(std::iter::repeat_n(0.0, n_points * 3));
                            cnt.push(0);
                            if has_rgb {
                                rgb.extend(std::iter::repeat_n(0, n_points * 3));
                            }
                        }
                    }
                }
            }
        }
        let mut cols: Vec<ArrayRef> = vec![fixed_f32(st, d), fixed_f32(ac, d)];
        if has_clouds {
            cols.push(fixed_f32(pts, n_points * 3));
            cols.push(Arc::new(Int64Array::from(cnt)));
            if has_rgb {
                cols.push(fixed_u8(rgb, n_points * 3));
            }
        }
        cols.push(Arc::new(Float32Array::from(ts)));
        for v in [fi, ei, ix, ti] {
            cols.push(Arc::new(Int64Array::from(v)));
        }
        let b = batch(&path, schema(), cols)?;
        write_atomic(&path, &parquet_bytes(&path, &b)?)
    };
    let mut bytes_in_file = 0u64;
    for (k, e) in episodes.iter().enumerate() {
        let task = task_of(e, &mut tasks);
        let len = e.frames.len();
        let size = row_bytes * len as u64;
        if !file_eps.is_empty() && bytes_in_file + size > options.data_file_bytes {
            file_index += 1;
            bytes_in_file = 0;
        }
        bytes_in_file += size;
        episode_rows.push(EpisodeRow {
            task,
            from: global,
            file: file_index,
        });
        for (f, fr) in e.frames.iter().enumerate() {
            all.state.extend(fr.state.iter().map(|v| *v as f64));
            all.action.extend(fr.action.iter().map(|v| *v as f64));
            all.timestamp.push((f as f64 / fps) as f32 as f64);
            all.frame_index.push(f as f64);
            all.episode_index.push(k as f64);
            all.index.push((global + f) as f64);
            all.task_index.push(task as f64);
            if has_clouds {
                all.count
                    .push(fr.cloud.as_ref().map_or(0.0, |c| c.count as f64));
            }
        }
        global += len;
    }
    // Write the data files (episodes grouped by file).
    let mut k = 0;
    while k < episodes.len() {
        let f = episode_rows[k].file;
        file_eps.clear();
        while k < episodes.len() && episode_rows[k].file == f {
            file_eps.push(k);
            k += 1;
        }
        flush(&file_eps, f, &episode_rows)?;
        data_files += 1;
    }
    progress.step();

    // Statistics per feature: over all frames (stats.json) and per episode (episodes file).
    let scalar_features: Vec<(&str, &Vec<f64>)> = {
        let mut v = vec![
            ("timestamp", &all.timestamp),
            ("frame_index", &all.frame_index),
            ("episode_index", &all.episode_index),
            ("index", &all.index),
            ("task_index", &all.task_index),
        ];
        if has_clouds {
            v.push((POINTCLOUD_COUNT, &all.count));
        }
        v
    };
    let vector_features: [(&str, &Vec<f64>); 2] =
        [("observation.state", &all.state), ("action", &all.action)];
    let mut stats_json = serde_json::Map::new();
    for (name, v) in vector_features {
        stats_json.insert(name.into(), stats(v, d).to_json(false));
    }
    for (name, v) in &scalar_features {
        stats_json.insert((*name).into(), stats(v, 1).to_json(*name != "timestamp"));
    }
    write_atomic(
        &out.join("meta").join("stats.json"),
        serde_json::to_string_pretty(&crate::fsio::sorted_json(Value::Object(stats_json)))
            .unwrap_or_default()
            .as_bytes(),
    )?;

    // meta/tasks.parquet: task_index with the task text as the pandas index.
    {
        let path = out.join("meta").join("tasks.parquet");
        let pandas = crate::fsio::sorted_json(json!({
            "index_columns": ["__index_level_0__"],
            "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                                "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                 "numpy_type": "int64", "metadata": null},
                {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode",
                 "numpy_type": "object", "metadata": null}],
            "attributes": {},
            "creator": {"library": "satdata", "version": env!("CARGO_PKG_VERSION")},
            "pandas_version": "2.3.3"
        }))
        .to_string();
        let schema = Schema::new_with_metadata(
            vec![
                Field::new("task_index", DataType::Int64, true),
                Field::new("__index_level_0__", DataType::Utf8, true),
            ],
            std::collections::HashMap::from([("pandas".to_string(), pandas)]),
        );
        let cols: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
            Arc::new(StringArray::from_iter_values(tasks.iter())),
        ];
        let b = batch(&path, schema, cols)?;
        write_atomic(&path, &parquet_bytes(&path, &b)?)?;
    }

    // meta/episodes/chunk-000/file-000.parquet.
    {
        let path = out.join("meta/episodes/chunk-000/file-000.parquet");
        let n = episodes.len();
        let mut fields = vec![
            Field::new("episode_index", DataType::Int64, true),
            Field::new(
                "tasks",
                DataType::List(Arc::new(Field::new("element", DataType::Utf8, true))),
                true,
            ),
            Field::new("length", DataType::Int64, true),
            Field::new("data/chunk_index", DataType::Int64, true),
            Field::new("data/file_index", DataType::Int64, true),
            Field::new("dataset_from_index", DataType::Int64, true),
            Field::new("dataset_to_index", DataType::Int64, true),
        ];
        let mut tasks_col = ListBuilder::new(StringBuilder::new())
            .with_field(Arc::new(Field::new("element", DataType::Utf8, true)));
        for r in &episode_rows {
            tasks_col.values().append_value(&tasks[r.task]);
            tasks_col.append(true);
        }
        let lens: Vec<i64> = episodes.iter().map(|e| e.frames.len() as i64).collect();
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from_iter_values(0..n as i64)),
            Arc::new(tasks_col.finish()),
            Arc::new(Int64Array::from(lens.clone())),
            Arc::new(Int64Array::from(
                episode_rows
                    .iter()
                    .map(|r| (r.file / CHUNKS_SIZE) as i64)
                    .collect::<Vec<_>>(),
            )),
            Arc::new(Int64Array::from(
                episode_rows
                    .iter()
                    .map(|r| (r.file % CHUNKS_SIZE) as i64)
                    .collect::<Vec<_>>(),
            )),
            Arc::new(Int64Array::from(
                episode_rows
                    .iter()
                    .map(|r| r.from as i64)
                    .collect::<Vec<_>>(),
            )),
            Arc::new(Int64Array::from(
                episode_rows
                    .iter()
                    .zip(&lens)
                    .map(|(r, l)| r.from as i64 + l)
                    .collect::<Vec<_>>(),
            )),
        ];
        // Per-episode statistics columns: stats/<feature>/<stat> as lists of doubles (count: int64).
        let mut per_feature: Vec<(String, bool, Vec<Stats>)> = Vec::new();
        for (name, v) in vector_features {
            per_feature.push((
                name.to_string(),
                false,
                episode_rows
                    .iter()
                    .zip(&lens)
                    .map(|(r, l)| stats(&v[r.from * d..(r.from + *l as usize) * d], d))
                    .collect(),
            ));
        }
        for (name, v) in &scalar_features {
            per_feature.push((
                name.to_string(),
                *name != "timestamp",
                episode_rows
                    .iter()
                    .zip(&lens)
                    .map(|(r, l)| stats(&v[r.from..r.from + *l as usize], 1))
                    .collect(),
            ));
        }
        let dlist = || DataType::List(Arc::new(Field::new("element", DataType::Float64, true)));
        let ilist = || DataType::List(Arc::new(Field::new("element", DataType::Int64, true)));
        for (name, integer, sts) in &per_feature {
            let mut push = |stat: &str, int: bool, get: &dyn Fn(&Stats) -> Vec<f64>| {
                if int {
                    fields.push(Field::new(format!("stats/{name}/{stat}"), ilist(), true));
                    let mut b = ListBuilder::new(Int64Builder::new())
                        .with_field(Arc::new(Field::new("element", DataType::Int64, true)));
                    for s in sts {
                        for v in get(s) {
                            b.values().append_value(v as i64);
                        }
                        b.append(true);
                    }
                    cols.push(Arc::new(b.finish()));
                } else {
                    fields.push(Field::new(format!("stats/{name}/{stat}"), dlist(), true));
                    let mut b = ListBuilder::new(Float64Builder::new())
                        .with_field(Arc::new(Field::new("element", DataType::Float64, true)));
                    for s in sts {
                        b.values().append_slice(&get(s));
                        b.append(true);
                    }
                    cols.push(Arc::new(b.finish()));
                }
            };
            push("min", *integer, &|s| s.min.clone());
            push("max", *integer, &|s| s.max.clone());
            push("mean", false, &|s| s.mean.clone());
            push("std", false, &|s| s.std.clone());
            fields.push(Field::new(
                format!("stats/{name}/count"),
                DataType::List(Arc::new(Field::new("element", DataType::Int64, true))),
                true,
            ));
            let mut b = ListBuilder::new(Int64Builder::new()).with_field(Arc::new(Field::new(
                "element",
                DataType::Int64,
                true,
            )));
            for s in sts {
                b.values().append_value(s.count);
                b.append(true);
            }
            cols.push(Arc::new(b.finish()));
            for (k, (q, _)) in QUANTILES.iter().enumerate() {
                let mut b = ListBuilder::new(Float64Builder::new())
                    .with_field(Arc::new(Field::new("element", DataType::Float64, true)));
                for s in sts {
                    b.values().append_slice(&s.quantiles[k]);
                    b.append(true);
                }
                fields.push(Field::new(format!("stats/{name}/{q}"), dlist(), true));
                cols.push(Arc::new(b.finish()));
            }
        }
        fields.push(Field::new(
            "meta/episodes/chunk_index",
            DataType::Int64,
            true,
        ));
        fields.push(Field::new(
            "meta/episodes/file_index",
            DataType::Int64,
            true,
        ));
        cols.push(Arc::new(Int64Array::from(vec![0i64; n])));
        cols.push(Arc::new(Int64Array::from(vec![0i64; n])));
        let b = batch(&path, Schema::new(fields), cols)?;
        write_atomic(&path, &parquet_bytes(&path, &b)?)?;
    }

    // meta/satdata.json: provenance and the point-cloud layout.
    let satdata = json!({
        "exported_from": dataset.dir.display().to_string(),
        "satdata_version": env!("CARGO_PKG_VERSION"),
        "embodiment": first.embodiment.name,
        "embodiment_id": first.embodiment.id,
        "codebook_hash": dataset.manifest.codebook_hash,
        "episode_ids": episodes.iter().map(|e| e.id.clone()).collect::<Vec<_>>(),
        "frames": "one row per sample anchor: observation.state = the anchor's joint state, action = the first step of its action chunk",
        "pointcloud": if has_clouds { json!({"feature": POINTCLOUD, "points": n_points, "layout": "N x (x, y, z) float32, metres, FPS order; zeros where observation.pointcloud_count is 0"}) } else { Value::Null },
    });
    write_atomic(
        &out.join("meta").join("satdata.json"),
        serde_json::to_string_pretty(&crate::fsio::sorted_json(satdata))
            .unwrap_or_default()
            .as_bytes(),
    )?;

    // meta/satdata_mapping.toml: the `ingest lerobot` mapping that reads the export back.
    let mut mapping = format!(
        "# `satdata ingest lerobot` mapping of this export: every state element is its codebook joint.\nembodiment = \"{}\"\nmap = [\n",
        first.embodiment.name
    );
    for n in &joint_names {
        mapping.push_str(&format!("  {{ name = \"{n}\", joint = \"{n}\" }},\n"));
    }
    mapping.push_str("]\n");
    write_atomic(&out.join("meta").join(MAPPING_FILE), mapping.as_bytes())?;

    // meta/info.json last: its presence marks a finished export.
    let info = json!({
        "codebase_version": "v3.0",
        "robot_type": first.embodiment.name,
        "total_episodes": episodes.len(),
        "total_frames": global,
        "total_tasks": tasks.len(),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": (options.data_file_bytes >> 20).max(1),
        "video_files_size_in_mb": 500,
        "fps": fps,
        "splits": {"train": format!("0:{}", episodes.len())},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": Value::Object(features),
    });
    write_atomic(
        &out.join("meta").join("info.json"),
        serde_json::to_string_pretty(&crate::fsio::sorted_json(info))
            .unwrap_or_default()
            .as_bytes(),
    )?;
    Ok(LerobotExportSummary {
        out: out.to_path_buf(),
        episodes: episodes.len(),
        frames: global,
        tasks: tasks.len(),
        data_files,
        fps,
        embodiment: first.embodiment.name.clone(),
        joints: d,
        points: has_clouds.then_some(n_points),
    })
}

struct EpisodeRow {
    task: usize,
    from: usize,
    file: usize,
}

fn data_rel(file: usize) -> PathBuf {
    PathBuf::from(format!(
        "data/chunk-{:03}/file-{:03}.parquet",
        file / CHUNKS_SIZE,
        file % CHUNKS_SIZE
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_linear() {
        // numpy.quantile([1, 2, 3, 4], 0.1) = 1.3; 0.5 -> 2.5; 0.99 -> 3.97
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile(&v, 0.1) - 1.3).abs() < 1e-12);
        assert!((quantile(&v, 0.5) - 2.5).abs() < 1e-12);
        assert!((quantile(&v, 0.99) - 3.97).abs() < 1e-12);
        let s = stats(&[1.0, 10.0, 3.0, 30.0], 2);
        assert_eq!(s.min, [1.0, 10.0]);
        assert_eq!(s.mean, [2.0, 20.0]);
        assert_eq!(s.std, [1.0, 10.0]);
        assert_eq!(s.count, 2);
    }
}
