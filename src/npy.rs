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

/// The element types a parse accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accept {
    /// float32 and float64 only.
    Floats,
    /// Floats, signed and unsigned 8/32/64-bit integers, and bools (as 0 and 1).
    Numbers,
}

/// Parses the bytes of a C-order `.npy` array into f64 values; the message says what was wrong.
pub fn parse(bytes: &[u8], accept: Accept) -> Result<NpyArray, String> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| format!("not a .npy file: {e}"))?;
    if npy.order() != npyz::Order::C {
        return Err(
            "Fortran-order arrays are not supported: save with np.ascontiguousarray".into(),
        );
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let dtype = npy.dtype().descr();
    let truncated = |e: std::io::Error| format!("truncated data: {e}");
    macro_rules! try_as {
        ($npy:expr, $($t:ty),*) => {{
            let npy = $npy;
            $(
                let npy = match npy.try_data::<$t>() {
                    Ok(data) => {
                        let values = data
                            .into_iter()
                            .map(|v| v.map(|x| x as f64))
                            .collect::<Result<Vec<f64>, _>>()
                            .map_err(truncated)?;
                        return Ok(NpyArray { shape, values });
                    }
                    Err(npy) => npy,
                };
            )*
            npy
        }};
    }
    let npy = try_as!(npy, f64, f32);
    if accept == Accept::Floats {
        return Err(format!("dtype {dtype}: expected float32 or float64"));
    }
    let npy = try_as!(npy, i64, i32, u8, i8, u32, u64);
    match npy.try_data::<bool>() {
        Ok(data) => {
            let values = data
                .into_iter()
                .map(|v| v.map(|b| if b { 1.0 } else { 0.0 }))
                .collect::<Result<Vec<f64>, _>>()
                .map_err(truncated)?;
            Ok(NpyArray { shape, values })
        }
        Err(_) => Err(format!(
            "dtype {dtype}: expected a float, integer or bool array"
        )),
    }
}

/// Reads a C-order float32 or float64 `.npy` file.
pub fn read(path: &Path) -> Result<NpyArray, NpyError> {
    let bytes = std::fs::read(path).map_err(|source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes, Accept::Floats).map_err(|message| NpyError::Format {
        path: path.to_path_buf(),
        message,
    })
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
