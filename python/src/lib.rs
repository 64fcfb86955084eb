//! `satdata._native`: the Python binding of `satdata_trainer::loader`. Batches come back as dicts of NumPy
//! arrays that take over the Rust buffers (no copy); the GIL is released while a batch is assembled.

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use satdata_trainer::loader::{
    Batch, Loader, LoaderError, LoaderOptions, LoaderState, Mixture, NormalizationMode, Remainder,
    ShardCheck, Weighting,
};

pyo3::create_exception!(
    _native,
    SatdataError,
    PyException,
    "A dataset could not be loaded."
);
pyo3::create_exception!(
    _native,
    BadShardError,
    SatdataError,
    "A shard is corrupt, truncated or does not match its manifest."
);
pyo3::create_exception!(
    _native,
    IncompatibleDatasetsError,
    SatdataError,
    "Two datasets cannot be mixed (T, T_o, N or codebook differ)."
);

fn to_py(e: LoaderError) -> PyErr {
    let msg = e.to_string();
    match e {
        LoaderError::BadShard { .. } => BadShardError::new_err(msg),
        LoaderError::Incompatible { .. } => IncompatibleDatasetsError::new_err(msg),
        LoaderError::InvalidOption { .. } | LoaderError::BadState { .. } => {
            PyValueError::new_err(msg)
        }
        _ => SatdataError::new_err(msg),
    }
}

fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    shape: &[usize],
    v: Vec<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), v)
        .map_err(|e| PyValueError::new_err(format!("batch array shape: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

fn batch_dict<'py>(py: Python<'py>, b: Batch) -> PyResult<Bound<'py, PyDict>> {
    let (n, d, t, to, m) = (
        b.size,
        b.max_joints,
        b.horizon,
        b.obs_horizon,
        b.points_per_frame,
    );
    let out = PyDict::new(py);
    out.set_item("actions", array(py, &[n, d, t], b.actions)?)?;
    out.set_item("token_mask", array(py, &[n, d], b.token_mask)?)?;
    out.set_item("ids", array(py, &[n, d, 3], b.ids)?)?;
    out.set_item("joint_index", array(py, &[n, d], b.joint_index)?)?;
    out.set_item("action_mask", array(py, &[n, t], b.action_mask)?)?;
    out.set_item("state", array(py, &[n, d], b.state)?)?;
    out.set_item("points", array(py, &[n, to, m, 3], b.points)?)?;
    if let Some(c) = b.colors {
        out.set_item("colors", array(py, &[n, to, m, 3], c)?)?;
    }
    out.set_item("point_counts", array(py, &[n, to], b.point_counts)?)?;
    let instr: Vec<Option<String>> = b
        .instruction
        .iter()
        .map(|s| s.as_deref().map(str::to_string))
        .collect();
    out.set_item("instruction", PyList::new(py, instr)?)?;
    out.set_item("instruction_id", array(py, &[n], b.instruction_id)?)?;
    out.set_item("embodiment", array(py, &[n], b.embodiment)?)?;
    out.set_item("domain", array(py, &[n], b.domain)?)?;
    out.set_item("sample_id", array(py, &[n], b.sample_id)?)?;
    out.set_item("dataset", array(py, &[n], b.dataset)?)?;
    Ok(out)
}

/// The loader (see `satdata.Loader` for the documented Python API).
#[pyclass(module = "satdata._native")]
struct NativeLoader {
    inner: Mutex<Loader>,
}

fn weighting(weights: Option<&Bound<'_, PyAny>>) -> PyResult<Weighting> {
    let Some(w) = weights else {
        return Ok(Weighting::Natural);
    };
    if w.is_none() {
        return Ok(Weighting::Natural);
    }
    if let Ok(d) = w.cast::<PyDict>() {
        let mut map = std::collections::BTreeMap::new();
        for (k, v) in d.iter() {
            map.insert(k.extract::<String>()?, v.extract::<f64>()?);
        }
        let domains = map
            .keys()
            .all(|k| matches!(k.as_str(), "human" | "robot" | "sim"));
        return Ok(if domains {
            Weighting::Domains(map)
        } else {
            Weighting::Embodiments(map)
        });
    }
    Ok(Weighting::Datasets(w.extract::<Vec<f64>>()?))
}

fn lock(m: &Mutex<Loader>) -> PyResult<std::sync::MutexGuard<'_, Loader>> {
    m.lock()
        .map_err(|_| SatdataError::new_err("the loader failed in another thread"))
}

#[pymethods]
impl NativeLoader {
    #[new]
    #[pyo3(signature = (datasets, batch_size, seed, rank, world_size, weights, points, normalize,
        normalize_mode, normalization, temperature, epoch_samples, window_rows, prefetch, threads, colors,
        remainder, drop_last, skip_bad_shards, verify_checksums, worker, num_workers))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        datasets: Vec<PathBuf>,
        batch_size: usize,
        seed: u64,
        rank: usize,
        world_size: usize,
        weights: Option<Bound<'_, PyAny>>,
        points: Option<usize>,
        normalize: bool,
        normalize_mode: &str,
        normalization: Option<PathBuf>,
        temperature: f64,
        epoch_samples: Option<u64>,
        window_rows: usize,
        prefetch: usize,
        threads: usize,
        colors: bool,
        remainder: &str,
        drop_last: bool,
        skip_bad_shards: bool,
        verify_checksums: bool,
        worker: usize,
        num_workers: usize,
    ) -> PyResult<Self> {
        let mode: NormalizationMode =
            normalize_mode
                .parse()
                .map_err(|e: satdata_trainer::loader::UnknownMode| {
                    PyValueError::new_err(format!("normalize_mode: {e}"))
                })?;
        let remainder = match remainder {
            "drop" => Remainder::Drop,
            "pad" => Remainder::Pad,
            other => {
                return Err(PyValueError::new_err(format!(
                    "remainder: `{other}`, expected \"drop\" or \"pad\""
                )));
            }
        };
        let options = LoaderOptions {
            batch_size,
            seed,
            rank,
            world_size,
            worker,
            num_workers,
            weighting: weighting(weights.as_ref())?,
            temperature,
            epoch_samples,
            window_rows,
            prefetch,
            threads,
            points,
            colors,
            normalize: normalize.then_some(mode),
            normalization_file: normalization,
            remainder,
            drop_last,
            check: if verify_checksums {
                ShardCheck::Sha256
            } else {
                ShardCheck::Footer
            },
            skip_bad_shards,
            episodes: None,
        };
        let mixture = py
            .detach(|| Mixture::from_paths(&datasets))
            .map_err(to_py)?;
        let loader = py
            .detach(|| Loader::open(&mixture, options))
            .map_err(to_py)?;
        Ok(NativeLoader {
            inner: Mutex::new(loader),
        })
    }

    /// The next batch as a dict, or None at the end of the epoch.
    fn next_batch<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let batch = py.detach(|| lock(&self.inner)?.next_batch().map_err(to_py))?;
        batch.map(|b| batch_dict(py, b)).transpose()
    }

    /// Inverts the normalization of `actions` [B, D, T] and `state` [B, D] given the batch's `dataset`,
    /// `embodiment`, `joint_index` and `token_mask`; returns the new (actions, state).
    fn denormalize<'py>(
        &self,
        py: Python<'py>,
        batch: &Bound<'py, PyDict>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let get = |k: &str| {
            batch
                .get_item(k)?
                .ok_or_else(|| PyValueError::new_err(format!("batch has no `{k}`")))
        };
        let actions: numpy::PyReadonlyArrayDyn<'py, f32> = get("actions")?.extract()?;
        let state: numpy::PyReadonlyArrayDyn<'py, f32> = get("state")?.extract()?;
        let mask: numpy::PyReadonlyArrayDyn<'py, bool> = get("token_mask")?.extract()?;
        let joints: numpy::PyReadonlyArrayDyn<'py, i64> = get("joint_index")?.extract()?;
        let emb: numpy::PyReadonlyArrayDyn<'py, i64> = get("embodiment")?.extract()?;
        let ds: numpy::PyReadonlyArrayDyn<'py, i64> = get("dataset")?.extract()?;
        let shape = actions.shape().to_vec();
        if shape.len() != 3 || state.shape() != [shape[0], shape[1]] {
            return Err(PyValueError::new_err(
                "actions must be [B, D, T] and state [B, D]",
            ));
        }
        let mut b = Batch {
            size: shape[0],
            max_joints: shape[1],
            horizon: shape[2],
            actions: actions.as_array().iter().copied().collect(),
            state: state.as_array().iter().copied().collect(),
            token_mask: mask.as_array().iter().copied().collect(),
            joint_index: joints.as_array().iter().copied().collect(),
            embodiment: emb.as_array().iter().copied().collect(),
            dataset: ds.as_array().iter().copied().collect(),
            ..Batch::default()
        };
        if b.token_mask.len() != b.size * b.max_joints
            || b.joint_index.len() != b.token_mask.len()
            || b.embodiment.len() != b.size
            || b.dataset.len() != b.size
        {
            return Err(PyValueError::new_err(
                "token_mask/joint_index must be [B, D], embodiment/dataset [B]",
            ));
        }
        lock(&self.inner)?.denormalize(&mut b).map_err(to_py)?;
        Ok((
            array(py, &shape, b.actions)?,
            array(py, &[shape[0], shape[1]], b.state)?,
        ))
    }

    /// The state as a JSON string.
    fn state_json(&self) -> PyResult<String> {
        Ok(lock(&self.inner)?.state().to_json())
    }

    /// Continues from a state JSON string.
    fn load_state_json(&self, text: &str) -> PyResult<()> {
        let s = LoaderState::from_json(text).map_err(to_py)?;
        lock(&self.inner)?.load_state(&s).map_err(to_py)
    }

    /// Jumps to the start of an epoch.
    fn set_epoch(&self, epoch: u64) -> PyResult<()> {
        lock(&self.inner)?.set_epoch(epoch);
        Ok(())
    }

    /// The current epoch.
    fn epoch(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.epoch())
    }

    /// Batches this rank/worker serves per epoch.
    fn batches_per_epoch(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.batches_per_epoch())
    }

    /// Samples per epoch over all ranks.
    fn epoch_len(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.epoch_len())
    }

    /// T, T_o and N.
    fn shape(&self) -> PyResult<(usize, usize, usize)> {
        let s = lock(&self.inner)?.shape();
        Ok((s.horizon, s.obs_horizon, s.points))
    }

    /// Served, skipped and bad shards, as a JSON string.
    fn stats_json(&self) -> PyResult<String> {
        serde_json::to_string(lock(&self.inner)?.stats())
            .map_err(|e| SatdataError::new_err(e.to_string()))
    }

    /// Streams and their target probabilities: a list of (name, samples, probability).
    fn streams(&self) -> PyResult<Vec<(String, u64, f64)>> {
        Ok(lock(&self.inner)?
            .streams()
            .iter()
            .map(|s| (s.name.clone(), s.rows, s.probability))
            .collect())
    }
}

/// The instruction id the loader gives `text` (SHA-256 prefix, non-negative int64).
#[pyfunction]
fn instruction_id(text: &str) -> i64 {
    satdata_trainer::loader::instruction_id(text)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The loader's buffers are a few MB each: keep freed ones for reuse (see `tune_allocator`).
    satdata_trainer::loader::tune_allocator();
    m.add_class::<NativeLoader>()?;
    m.add_function(wrap_pyfunction!(instruction_id, m)?)?;
    m.add("SatdataError", m.py().get_type::<SatdataError>())?;
    m.add("BadShardError", m.py().get_type::<BadShardError>())?;
    m.add(
        "IncompatibleDatasetsError",
        m.py().get_type::<IncompatibleDatasetsError>(),
    )?;
    Ok(())
}
