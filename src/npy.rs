//! NumPy `.npy` arrays of floats: the one reader and writer that the sources and the retargeting inputs
//! share (built on the `npyz` crate).

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use npyz::WriterBuilder;

/// An n-dimensional array read from a `.npy` file, as f64.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values in C order.
    pub values: Vec<f64>,
}

/// Errors of reading or writing `.npy` files; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a usable `.npy` array.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was found and what was expected.
        message: String,
    },
}

/// Reads a C-order float32 or float64 `.npy` file.
pub fn read(path: &Path) -> Result<NpyArray, NpyError> {
    let format = |message: String| NpyError::Format {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| format(format!("not a .npy file: {e}")))?;
    if npy.order() != npyz::Order::C {
        return Err(format(
            "Fortran-order arrays are not supported: save with np.ascontiguousarray".into(),
        ));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let dtype = npy.dtype().descr();
    let values = match npy.try_data::<f64>() {
        Ok(data) => data.into_iter().collect::<Result<Vec<f64>, _>>(),
        Err(npy) => match npy.try_data::<f32>() {
            Ok(data) => data.into_iter().map(|v| v.map(f64::from)).collect(),
            Err(_) => {
                return Err(format(format!(
                    "dtype {dtype}: expected float32 or float64"
                )));
            }
        },
    }
    .map_err(|e| format(format!("truncated data: {e}")))?;
    Ok(NpyArray { shape, values })
}

/// Writes a little-endian `.npy` file of the given shape (C order).
pub fn write<T: npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[usize],
    values: &[T],
) -> Result<(), NpyError> {
    let io = |source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(path).map_err(io)?;
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(BufWriter::new(file))
        .begin_nd()
        .map_err(io)?;
    w.extend(values.iter().copied()).map_err(io)?;
    w.finish().map_err(io)
}
