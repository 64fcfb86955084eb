//! ROS1 `.bag` (plain, bz2 and lz4 chunks) and ROS2 sqlite3 `.db3`, read through the Python `rosbags`
//! library embedded with pyo3 (cargo feature `rosbags`).
//!
//! rosbags reads the container and the connection metadata; the raw message bytes come back to Rust and are
//! decoded by [`super::decode`], like MCAP messages. The bridge is `rosbags_bridge.py` beside this file,
//! compiled into the binary.
//!
//! How the embedded interpreter finds rosbags: satdata links the CPython that pyo3 found at build time
//! (`python3` on `PATH`, or `PYO3_PYTHON`) and, before importing rosbags, adds the `site-packages` of a
//! virtual environment with `site.addsitedir`: `$SATDATA_PYTHON_VENV` if set, else the first that exists
//! of `$VIRTUAL_ENV` and the venv of `$SATDATA_PYTHON` (`VENV/bin/python`). No path of the build checkout
//! is used, so a copied binary behaves the same; and a `.venv` in the current directory is never used,
//! since its `.pth` files would run that directory's code. The venv must be made by the same Python minor
//! version.
//! Do not set `PYTHONHOME` to a venv: the interpreter then fails to start ("No module named
//! 'encodings'").

use std::path::Path;

use super::container::{Container, FileInfo, ReadRequest, ReadResult};
use crate::sources::SourceError;

/// The one-line instruction printed when rosbags cannot be used.
pub const INSTALL_HINT: &str = "ROS1 .bag and ROS2 .db3 files are read through the Python package rosbags: \
build satdata with `--features rosbags` and install it with `python3 -m venv .venv && .venv/bin/pip install \
rosbags==0.11.9` (or point SATDATA_PYTHON_VENV at a venv that has it); MCAP files need neither";

/// Why rosbags could not be used or failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RosbagsError {
    /// This satdata was built without the `rosbags` feature.
    #[error("this satdata was built without the `rosbags` feature. {INSTALL_HINT}")]
    NoFeature,
    /// The embedded interpreter could not be prepared (`sys`, `site`, the bridge module).
    #[cfg(feature = "rosbags")]
    #[error("{0}")]
    Start(#[source] std::sync::Arc<pyo3::PyErr>),
    /// The bridge source holds a NUL byte.
    #[cfg(feature = "rosbags")]
    #[error("{0}")]
    Bridge(#[source] std::ffi::NulError),
    /// The embedded Python cannot import rosbags.
    #[cfg(feature = "rosbags")]
    #[error(
        "the embedded Python {major}.{minor} cannot import rosbags ({source}; looked for a venv at {looked}). {INSTALL_HINT}"
    )]
    NotInstalled {
        /// Python major version.
        major: u32,
        /// Python minor version.
        minor: u32,
        /// The `site-packages` folders looked at, comma separated.
        looked: String,
        /// The import error.
        source: std::sync::Arc<pyo3::PyErr>,
    },
    /// A rosbags call raised.
    #[cfg(feature = "rosbags")]
    #[error("rosbags: {name}: {value}")]
    Python {
        /// The exception type.
        name: String,
        /// The exception's text.
        value: String,
        /// The exception.
        source: std::sync::Arc<pyo3::PyErr>,
    },
    /// A ROS1 bag without a usable index.
    #[error(
        "{source}: the ROS1 bag has no usable index (a recording that did not finish). Rebuild it \
         with `rosbag reindex {bag}` (ROS1; keeps the original as .orig.bag), then ingest \
         the reindexed bag"
    )]
    Unindexed {
        /// The bag, as shown.
        bag: String,
        /// What rosbags said.
        source: Box<RosbagsError>,
    },
}

#[cfg_attr(not(feature = "rosbags"), allow(dead_code))]
fn kind(container: Container) -> &'static str {
    match container {
        Container::Ros1Bag => "ros1",
        _ => "ros2",
    }
}

#[cfg(not(feature = "rosbags"))]
mod imp {
    use super::*;

    pub(crate) fn info(path: &Path, _container: Container) -> Result<FileInfo, SourceError> {
        Err(SourceError::format(
            path,
            format!("this satdata was built without the `rosbags` feature. {INSTALL_HINT}"),
        ))
    }

    pub(crate) fn read(
        path: &Path,
        container: Container,
        _request: &ReadRequest,
    ) -> Result<ReadResult, SourceError> {
        info(path, container).map(|_| ReadResult::default())
    }

    /// Whether rosbags can be used (never, without the feature).
    pub fn available() -> Result<(), RosbagsError> {
        Err(RosbagsError::NoFeature)
    }
}

#[cfg(feature = "rosbags")]
mod imp {
    use std::ffi::CString;
    use std::path::PathBuf;
    use std::sync::{Arc, OnceLock};

    use pyo3::prelude::*;
    use pyo3::types::{PyBytes, PyDict, PyList, PyTuple};

    use super::super::container::RawMessage;
    use super::super::decode::Encoding;
    use super::*;

    static BRIDGE: OnceLock<Result<Py<PyModule>, RosbagsError>> = OnceLock::new();

    /// Virtual environments to look for rosbags in, in order (only `$SATDATA_PYTHON_VENV` when it is set).
    fn venv_candidates() -> Vec<PathBuf> {
        if let Some(p) = std::env::var_os("SATDATA_PYTHON_VENV") {
            return vec![PathBuf::from(p)];
        }
        let mut v = Vec::new();
        for var in ["VIRTUAL_ENV"] {
            if let Some(p) = std::env::var_os(var) {
                v.push(PathBuf::from(p));
            }
        }
        if let Some(py) = std::env::var_os("SATDATA_PYTHON")
            && let Some(venv) = Path::new(&py).parent().and_then(Path::parent)
        {
            v.push(venv.to_path_buf());
        }
        v
    }

    fn start(py: Python<'_>) -> Result<Py<PyModule>, RosbagsError> {
        let failed = |e: PyErr| RosbagsError::Start(Arc::new(e));
        let sys = py.import("sys").map_err(failed)?;
        let version: (u32, u32) = sys
            .getattr("version_info")
            .and_then(|v| Ok((v.get_item(0)?.extract()?, v.get_item(1)?.extract()?)))
            .map_err(failed)?;
        let site = py.import("site").map_err(failed)?;
        let mut looked = Vec::new();
        for venv in venv_candidates() {
            let sp = venv
                .join("lib")
                .join(format!("python{}.{}", version.0, version.1))
                .join("site-packages");
            looked.push(sp.display().to_string());
            if sp.is_dir() {
                site.call_method1("addsitedir", (sp.display().to_string(),))
                    .map_err(failed)?;
                break;
            }
        }
        if let Err(e) = py.import("rosbags.rosbag1") {
            return Err(RosbagsError::NotInstalled {
                major: version.0,
                minor: version.1,
                looked: looked.join(", "),
                source: Arc::new(e),
            });
        }
        let code = CString::new(include_str!("rosbags_bridge.py")).map_err(RosbagsError::Bridge)?;
        let module = PyModule::from_code(
            py,
            &code,
            c"satdata/rosbags_bridge.py",
            c"satdata_rosbags_bridge",
        )
        .map_err(failed)?;
        Ok(module.unbind())
    }

    /// Runs `f` with the bridge module (starting the interpreter the first time).
    pub(crate) fn with_bridge<R>(
        f: impl for<'py> FnOnce(Python<'py>, &Bound<'py, PyModule>) -> PyResult<R>,
    ) -> Result<R, RosbagsError> {
        Python::initialize();
        Python::attach(|py| {
            let bridge = BRIDGE.get_or_init(|| start(py));
            let module = bridge.as_ref().map_err(Clone::clone)?.bind(py);
            f(py, module).map_err(|e| python_error(py, e))
        })
    }

    /// A rosbags error, with the fix for a ROS1 bag whose index is missing or damaged (the recorder
    /// stopped before writing it: rosbags reads only indexed bags).
    fn bag_error(path: &Path, container: Container, e: RosbagsError) -> SourceError {
        let text = e.to_string();
        let unindexed = text.contains("not indexed") || text.contains("index looks damaged");
        if container == Container::Ros1Bag && unindexed {
            return SourceError::invalid(path, "")(RosbagsError::Unindexed {
                bag: path.display().to_string(),
                source: Box::new(e),
            });
        }
        SourceError::invalid(path, "")(e)
    }

    fn python_error(py: Python<'_>, e: PyErr) -> RosbagsError {
        let name = e
            .get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "error".into());
        let value = e.value(py).to_string();
        RosbagsError::Python {
            name,
            value,
            source: Arc::new(e),
        }
    }

    /// Whether rosbags can be used here.
    pub fn available() -> Result<(), RosbagsError> {
        with_bridge(|_, _| Ok(()))
    }

    pub(crate) fn info(path: &Path, container: Container) -> Result<FileInfo, SourceError> {
        let path_str = path.display().to_string();
        let (conns, messages, start, end, compression) = with_bridge(|_, m| {
            let d = m.call_method1("info", (path_str.as_str(), kind(container)))?;
            let d = d.cast_into::<PyDict>()?;
            let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
                d.get_item(k)?
                    .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(k.to_string()))
            };
            let conns: Vec<(String, String, String, u64)> = get("connections")?.extract()?;
            let messages: u64 = get("messages")?.extract()?;
            let start: Option<u64> = get("start")?.extract()?;
            let end: Option<u64> = get("end")?.extract()?;
            let compression: Vec<String> = get("compression")?.extract()?;
            Ok((conns, messages, start, end, compression))
        })
        .map_err(|e| bag_error(path, container, e))?;
        let mut out = FileInfo {
            indexed: true,
            messages,
            start_ns: start,
            end_ns: end,
            compression: compression.into_iter().collect(),
            ..FileInfo::default()
        };
        for (topic, ty, enc, n) in conns {
            let e = out.topics.entry((topic, ty, enc)).or_insert((0, 0));
            e.0 += n;
            e.1 += 1;
        }
        if container == Container::Ros2Sqlite
            && path
                .parent()
                .is_some_and(|d| d.join(super::super::container::ROSBAG2_METADATA).is_file())
        {
            out.notes.push(format!(
                "{}: read through rosbags' sqlite3 storage reader; its topics table is the authority, \
                 not metadata.yaml",
                path.display()
            ));
        }
        Ok(out)
    }

    pub(crate) fn read(
        path: &Path,
        container: Container,
        request: &ReadRequest,
    ) -> Result<ReadResult, SourceError> {
        let path_str = path.display().to_string();
        let (start, stop) = match request.window {
            // sqlite binds signed 64-bit integers.
            Some((a, b)) => (Some(a), Some(b.min(i64::MAX as u64))),
            None => (None, None),
        };
        let windowed: Vec<String> = request.windowed.iter().cloned().collect();
        let whole: Vec<String> = request.whole.iter().cloned().collect();
        let (conns, raw) = with_bridge(|_, m| {
            let r = m.call_method1(
                "read",
                (
                    path_str.as_str(),
                    kind(container),
                    windowed,
                    whole,
                    start,
                    stop,
                ),
            )?;
            let r = r.cast_into::<PyTuple>()?;
            let conns: Vec<(String, String, String)> = r.get_item(0)?.extract()?;
            let list = r.get_item(1)?.cast_into::<PyList>()?;
            let mut raw = Vec::with_capacity(list.len());
            for item in list.iter() {
                let t = item.cast_into::<PyTuple>()?;
                let topic: String = t.get_item(0)?.extract()?;
                let time: u64 = t.get_item(1)?.extract()?;
                let bytes = t.get_item(2)?.cast_into::<PyBytes>()?;
                raw.push((topic, time, bytes.as_bytes().to_vec()));
            }
            Ok((conns, raw))
        })
        .map_err(|e| bag_error(path, container, e))?;
        let mut result = ReadResult::default();
        let mut encodings = std::collections::BTreeMap::new();
        for (topic, ty, enc) in conns {
            encodings.insert(topic.clone(), enc.clone());
            result.topics.entry(topic).or_insert((ty, enc));
        }
        let mut names: std::collections::BTreeMap<String, Arc<str>> = Default::default();
        for (topic, log_time, data) in raw {
            let enc_name = encodings.get(&topic).map(String::as_str).unwrap_or("");
            let encoding = Encoding::from_name(enc_name).ok_or_else(|| {
                SourceError::format(
                    path,
                    format!(
                        "topic {topic}: serialization `{enc_name}`: satdata decodes `cdr` and `ros1`"
                    ),
                )
            })?;
            let topic = names
                .entry(topic.clone())
                .or_insert_with(|| Arc::from(topic.as_str()))
                .clone();
            result.messages.push(RawMessage {
                topic,
                log_time,
                encoding,
                data,
            });
        }
        Ok(result)
    }

    /// Writes the sample recording as a ROS1 bag (lz4 chunks, ROS1 bytes converted by rosbags from the CDR
    /// bytes) and a rosbag2 sqlite3 directory. `messages`: (topic, ROS2 type, log time ns, CDR bytes).
    pub fn write_samples(
        bag: &Path,
        rosbag2_dir: &Path,
        messages: &[(String, String, u64, Vec<u8>)],
    ) -> Result<(), RosbagsError> {
        with_bridge(|py, m| {
            let list = PyList::empty(py);
            for (topic, ty, t, data) in messages {
                list.append((
                    topic.as_str(),
                    ty.as_str(),
                    *t,
                    PyBytes::new(py, data.as_slice()),
                ))?;
            }
            m.call_method1(
                "write_samples",
                (
                    bag.display().to_string(),
                    rosbag2_dir.display().to_string(),
                    list,
                ),
            )?;
            Ok(())
        })
    }

    /// ROS2 message definitions (`ros2msg`, dependencies appended) of `types`, from rosbags' type store.
    pub fn msgdefs(types: &[&str]) -> Result<Vec<String>, RosbagsError> {
        with_bridge(|_, m| m.call_method1("msgdefs", (types.to_vec(),))?.extract())
    }
}

pub use imp::available;
pub(crate) use imp::{info, read};
#[cfg(feature = "rosbags")]
pub use imp::{msgdefs, write_samples};
