//! LeRobot dataset metadata: `meta/info.json` (version, fps, features, path templates) and the episode and
//! task lists of v3.0 (`meta/episodes/chunk-*/file-*.parquet`, `meta/tasks.parquet`) and v2.1
//! (`meta/episodes.jsonl`, `meta/tasks.jsonl`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::table::Table;
use crate::sources::SourceError;

/// The two on-disk versions read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// `codebase_version` v2.0 / v2.1: one Parquet file per episode, JSON-lines metadata.
    V2,
    /// `codebase_version` v3.0: many episodes per file, Parquet metadata.
    V3,
}

/// One declared feature.
#[derive(Debug, Clone, PartialEq)]
pub struct Feature {
    /// `float32`, `int64`, `video`, ...
    pub dtype: String,
    /// The shape.
    pub shape: Vec<usize>,
    /// Element names (flattened), when given.
    pub names: Option<Vec<String>>,
}

impl Feature {
    /// Values per frame (product of the shape).
    pub fn width(&self) -> usize {
        self.shape.iter().product()
    }
}

/// `meta/info.json`, as far as it is read.
#[derive(Debug, Clone, PartialEq)]
pub struct Info {
    /// The file.
    pub path: PathBuf,
    /// v2.x or v3.0.
    pub version: Version,
    /// The `codebase_version` string.
    pub codebase_version: String,
    /// Frames per second.
    pub fps: f64,
    /// `robot_type`, when given.
    pub robot_type: Option<String>,
    /// `chunks_size` (episodes per chunk directory in v2.1).
    pub chunks_size: u64,
    /// `data_path` template.
    pub data_path: String,
    /// The features, by key.
    pub features: BTreeMap<String, Feature>,
}

/// One episode as the episodes file lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEntry {
    /// `episode_index`.
    pub index: i64,
    /// Tasks of the episode.
    pub tasks: Vec<String>,
    /// Frames.
    pub length: i64,
    /// The data file that holds it (relative to the dataset root).
    pub data_file: PathBuf,
}

fn bad(path: &Path, message: impl Into<String>) -> SourceError {
    SourceError::format(path, message)
}

/// Flattens `names` as LeRobot writes them: a list of strings, nested lists, or `{"motors": [...]}`.
fn flatten_names(v: &Value, out: &mut Vec<String>) -> bool {
    match v {
        Value::String(s) => {
            out.push(s.clone());
            true
        }
        Value::Array(a) => a.iter().all(|x| flatten_names(x, out)),
        Value::Object(o) => o.values().all(|x| flatten_names(x, out)),
        _ => false,
    }
}

impl Info {
    /// Reads `ROOT/meta/info.json`.
    pub fn read(root: &Path) -> Result<Info, SourceError> {
        let path = root.join("meta").join("info.json");
        let text = std::fs::read_to_string(&path).map_err(SourceError::io(&path))?;
        let v: Value =
            serde_json::from_str(&text).map_err(|e| bad(&path, format!("not valid JSON: {e}")))?;
        let s = |k: &str| v.get(k).and_then(Value::as_str).map(str::to_string);
        let codebase_version =
            s("codebase_version").ok_or_else(|| bad(&path, "`codebase_version` is missing"))?;
        let version = match codebase_version.as_str() {
            "v2.0" | "v2.1" => Version::V2,
            "v3.0" => Version::V3,
            other => {
                return Err(bad(
                    &path,
                    format!("`codebase_version` {other} is not supported (expected v2.1 or v3.0)"),
                ));
            }
        };
        let fps = v
            .get("fps")
            .and_then(Value::as_f64)
            .filter(|f| *f > 0.0 && f.is_finite())
            .ok_or_else(|| bad(&path, "`fps` must be a positive number"))?;
        let chunks_size = v
            .get("chunks_size")
            .and_then(Value::as_u64)
            .unwrap_or(1000)
            .max(1);
        let data_path = s("data_path").ok_or_else(|| bad(&path, "`data_path` is missing"))?;
        let mut features = BTreeMap::new();
        let Some(fs) = v.get("features").and_then(Value::as_object) else {
            return Err(bad(&path, "`features` must be an object"));
        };
        for (key, f) in fs {
            let dtype = f
                .get("dtype")
                .and_then(Value::as_str)
                .ok_or_else(|| bad(&path, format!("features.{key}: `dtype` is missing")))?
                .to_string();
            let shape = f
                .get("shape")
                .and_then(Value::as_array)
                .and_then(|a| {
                    a.iter()
                        .map(|d| d.as_u64().map(|d| d as usize))
                        .collect::<Option<Vec<_>>>()
                })
                .ok_or_else(|| {
                    bad(
                        &path,
                        format!("features.{key}: `shape` must be a list of sizes"),
                    )
                })?;
            let names = match f.get("names") {
                None | Some(Value::Null) => None,
                Some(n) => {
                    let mut out = Vec::new();
                    if !flatten_names(n, &mut out) {
                        return Err(bad(
                            &path,
                            format!("features.{key}: `names` must hold strings"),
                        ));
                    }
                    Some(out)
                }
            };
            features.insert(
                key.clone(),
                Feature {
                    dtype,
                    shape,
                    names,
                },
            );
        }
        Ok(Info {
            path,
            version,
            codebase_version,
            fps,
            robot_type: s("robot_type"),
            chunks_size,
            data_path,
            features,
        })
    }

    /// The feature `key`, or an error naming info.json and the features it has.
    pub fn feature(&self, key: &str) -> Result<&Feature, SourceError> {
        self.features.get(key).ok_or_else(|| {
            bad(
                &self.path,
                format!(
                    "no feature `{key}` (features: {})",
                    self.features.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })
    }

    /// Fills the `data_path` template.
    fn data_file(&self, chunk: i64, file: i64, episode: i64) -> Result<PathBuf, SourceError> {
        let mut out = String::new();
        let mut rest = self.data_path.as_str();
        while let Some(open) = rest.find('{') {
            out.push_str(&rest[..open]);
            let close = rest[open..]
                .find('}')
                .ok_or_else(|| bad(&self.path, "`data_path` has an unclosed `{`"))?
                + open;
            let field = &rest[open + 1..close];
            let (name, spec) = field.split_once(':').unwrap_or((field, ""));
            let value = match name {
                "chunk_index" | "episode_chunk" => chunk,
                "file_index" => file,
                "episode_index" => episode,
                other => {
                    return Err(bad(
                        &self.path,
                        format!("`data_path` field `{other}` is not known"),
                    ));
                }
            };
            let width: usize = spec
                .trim_start_matches('0')
                .trim_end_matches('d')
                .parse()
                .unwrap_or(0);
            out.push_str(&format!("{value:0width$}"));
            rest = &rest[close + 1..];
        }
        out.push_str(rest);
        if out.split('/').any(|c| c == "..") || out.starts_with('/') {
            return Err(bad(
                &self.path,
                format!("`data_path` leaves the dataset: {out}"),
            ));
        }
        Ok(PathBuf::from(out))
    }
}

/// Task strings by `task_index`.
pub fn read_tasks(root: &Path, info: &Info) -> Result<BTreeMap<i64, String>, SourceError> {
    let mut out = BTreeMap::new();
    match info.version {
        Version::V3 => {
            let path = root.join("meta").join("tasks.parquet");
            let t = Table::read(&path, &["task_index"], &["task", "__index_level_0__"])?;
            // pandas stores the DataFrame index (the task text) as `__index_level_0__`, or as `task` when
            // the index was named.
            let name = if t.has("task") {
                "task"
            } else if t.has("__index_level_0__") {
                "__index_level_0__"
            } else {
                return Err(bad(&path, "no task column (`task` or the pandas index)"));
            };
            for (i, s) in t.ints("task_index")?.into_iter().zip(t.strings(name)?) {
                out.insert(i, s);
            }
        }
        Version::V2 => {
            let path = root.join("meta").join("tasks.jsonl");
            for (n, line) in read_lines(&path)?.iter().enumerate() {
                let v: Value = serde_json::from_str(line)
                    .map_err(|e| bad(&path, format!("line {}: {e}", n + 1)))?;
                match (
                    v.get("task_index").and_then(Value::as_i64),
                    v.get("task").and_then(Value::as_str),
                ) {
                    (Some(i), Some(s)) => {
                        out.insert(i, s.to_string());
                    }
                    _ => {
                        return Err(bad(
                            &path,
                            format!("line {}: needs `task_index` and `task`", n + 1),
                        ));
                    }
                }
            }
        }
    }
    Ok(out)
}

fn read_lines(path: &Path) -> Result<Vec<String>, SourceError> {
    let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
    Ok(text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_string)
        .collect())
}

/// The episodes, in `episode_index` order.
pub fn read_episodes(root: &Path, info: &Info) -> Result<Vec<EpisodeEntry>, SourceError> {
    let mut out = Vec::new();
    match info.version {
        Version::V3 => {
            let dir = root.join("meta").join("episodes");
            for path in parquet_files(&dir)? {
                let t = Table::read(
                    &path,
                    &[
                        "episode_index",
                        "tasks",
                        "length",
                        "data/chunk_index",
                        "data/file_index",
                    ],
                    &[],
                )?;
                let idx = t.ints("episode_index")?;
                let tasks = t.string_lists("tasks")?;
                let len = t.ints("length")?;
                let chunk = t.ints("data/chunk_index")?;
                let file = t.ints("data/file_index")?;
                for k in 0..t.rows() {
                    out.push(EpisodeEntry {
                        index: idx[k],
                        tasks: tasks[k].clone(),
                        length: len[k],
                        data_file: info.data_file(chunk[k], file[k], idx[k])?,
                    });
                }
            }
        }
        Version::V2 => {
            let path = root.join("meta").join("episodes.jsonl");
            for (n, line) in read_lines(&path)?.iter().enumerate() {
                let v: Value = serde_json::from_str(line)
                    .map_err(|e| bad(&path, format!("line {}: {e}", n + 1)))?;
                let index = v
                    .get("episode_index")
                    .and_then(Value::as_i64)
                    .ok_or_else(|| {
                        bad(&path, format!("line {}: `episode_index` is missing", n + 1))
                    })?;
                let tasks = v
                    .get("tasks")
                    .and_then(Value::as_array)
                    .map(|a| {
                        a.iter()
                            .filter_map(|s| s.as_str().map(str::to_string))
                            .collect()
                    })
                    .unwrap_or_default();
                let length = v.get("length").and_then(Value::as_i64).unwrap_or(-1);
                let chunk = index / info.chunks_size as i64;
                out.push(EpisodeEntry {
                    index,
                    tasks,
                    length,
                    data_file: info.data_file(chunk, 0, index)?,
                });
            }
        }
    }
    out.sort_by_key(|e| e.index);
    if let Some(w) = out.windows(2).find(|w| w[0].index == w[1].index) {
        return Err(bad(
            &root.join("meta"),
            format!("episode {} is listed twice", w[0].index),
        ));
    }
    Ok(out)
}

/// `DIR/chunk-*/file-*.parquet`, sorted.
fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let mut out = Vec::new();
    let mut chunks: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(SourceError::io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    chunks.sort();
    for c in chunks {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&c)
            .map_err(SourceError::io(&c))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .collect();
        files.sort();
        out.extend(files);
    }
    if out.is_empty() {
        return Err(bad(
            dir,
            "no episodes Parquet files (chunk-*/file-*.parquet)",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_in_all_three_forms_and_templates() {
        for n in [
            serde_json::json!(["a", "b"]),
            serde_json::json!([["a", "b"]]),
            serde_json::json!({"motors": ["a", "b"]}),
        ] {
            let mut out = Vec::new();
            assert!(flatten_names(&n, &mut out));
            assert_eq!(out, ["a", "b"]);
        }
        let info = Info {
            path: "info.json".into(),
            version: Version::V2,
            codebase_version: "v2.1".into(),
            fps: 30.0,
            robot_type: None,
            chunks_size: 1000,
            data_path: "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet".into(),
            features: BTreeMap::new(),
        };
        assert_eq!(
            info.data_file(0, 0, 12).unwrap(),
            PathBuf::from("data/chunk-000/episode_000012.parquet")
        );
        let mut v3 = info.clone();
        v3.data_path = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet".into();
        assert_eq!(
            v3.data_file(1, 7, 0).unwrap(),
            PathBuf::from("data/chunk-001/file-007.parquet")
        );
        v3.data_path = "../{file_index}".into();
        assert!(v3.data_file(0, 0, 0).is_err());
    }
}
