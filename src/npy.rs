//! NumPy `.npy` arrays of floats: the one reader and writer that the sources and the retargeting inputs
//! share (built on the `npyz` crate).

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
    let bytes = crate::limits::read_file(path).map_err(|source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let format = |message: String| NpyError::Format {
        path: path.to_path_buf(),
        message,
    };
    check_header(path, &bytes).map_err(format)?;
    parse(&bytes, Accept::Floats).map_err(format)
}

/// Checks the shape a `.npy` header claims against the bytes that follow it (checked arithmetic), before
/// any parser sizes a buffer from it.
pub fn check_header(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let (header, data_len) = split_header(bytes)?;
    let item = header_value(header, "descr")
        .and_then(|d| {
            let d = d.trim_matches(|c| c == '\'' || c == '"');
            d.trim_start_matches(['<', '>', '|', '='])
                .get(1..)?
                .parse::<usize>()
                .ok()
        })
        .ok_or("the header has no simple `descr` (expected e.g. '<f8')")?;
    let shape = header_value(header, "shape").ok_or("the header has no `shape`")?;
    let dims = shape
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.trim_end_matches('L')
                .parse::<usize>()
                .map_err(|_| format!("shape entry {d:?} is not a size"))
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let need = crate::limits::checked_bytes(path, "shape", &dims, item).map_err(|e| e.message)?;
    if need > data_len as u64 {
        return Err(format!(
            "shape {dims:?} of {item}-byte items needs {need} bytes, the file holds {data_len} after its header (truncated or corrupt)"
        ));
    }
    crate::limits::check_budget(
        path,
        "shape",
        need.saturating_mul(8 / item.clamp(1, 8) as u64),
    )
    .map_err(|e| e.message)?;
    Ok(())
}

/// The header text and the number of bytes after it.
fn split_header(bytes: &[u8]) -> Result<(&str, usize), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file: no \\x93NUMPY magic".into());
    }
    let (len, start): (usize, usize) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(format!("not a .npy file: format version {v}")),
    };
    let end = start
        .checked_add(len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            format!(
                "the header claims {len} bytes, the file is {} bytes",
                bytes.len()
            )
        })?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| "the header is not text".to_string())?;
    Ok((header, bytes.len() - end))
}

/// The text of `'key': VALUE` in a header dict (VALUE up to the next `,` outside parentheses, or `}`).
fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = header[at + key.len() + 2..]
        .trim_start()
        .strip_prefix(':')?
        .trim_start();
    let mut depth = 0i32;
    for (i, c) in rest.char_indices() {
        match c {
            '(' | '[' => depth += 1,
            ')' | ']' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&rest[..=i]);
                }
            }
            ',' | '}' if depth == 0 => return Some(rest[..i].trim()),
            _ => {}
        }
    }
    None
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
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut bytes = Vec::new();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut bytes)
        .begin_nd()
        .map_err(io)?;
    w.extend(values.iter().copied()).map_err(io)?;
    w.finish().map_err(io)?;
    crate::fsio::write_atomic(path, bytes).map_err(io)
}
