//! Zarr v2 directory stores, read natively: the layout DP3 and 3D ManiFlow write with the Python `zarr`
//! package (a `.zgroup` per group, a `.zarray` per array, one file per chunk named by its grid index).
//!
//! Supported: any C-order array of bool, integer or float elements (either byte order), any chunk grid
//! (chunks may split every axis; edge chunks are stored full size), `.` or `/` chunk-key separators,
//! missing chunks read as the array's `fill_value` (zarr skips writing chunks that equal it), and the
//! compressors these stores use: Blosc (c-blosc 1.21, the decoder numcodecs bundles: blosclz, lz4, lz4hc
//! and zstd, with byte, bit or no shuffle), plain zstd, zlib and gzip, or none. Filters and Fortran order
//! are refused with a clear error.

use std::io::Read;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde_json::Value;

/// An error reading a zarr store: names the store, the array key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{store}: {key}: {message}")]
pub struct ZarrError {
    /// The store's root directory.
    pub store: PathBuf,
    /// The array or group key inside the store (e.g. `data/action`).
    pub key: String,
    /// What was found and what was expected.
    pub message: String,
}

/// An open zarr v2 group on disk.
#[derive(Debug, Clone)]
pub struct ZarrStore {
    root: PathBuf,
}

impl ZarrStore {
    /// Opens the group at `root` (it must hold a `.zgroup` with `zarr_format` 2).
    pub fn open(root: &Path) -> Result<ZarrStore, ZarrError> {
        let err = |message: String| ZarrError {
            store: root.to_path_buf(),
            key: ".zgroup".into(),
            message,
        };
        let text = std::fs::read_to_string(root.join(".zgroup")).map_err(|e| {
            err(format!(
                "not a zarr v2 group ({e}); expected a directory store with a .zgroup file"
            ))
        })?;
        let meta: Value = serde_json::from_str(&text).map_err(|e| err(format!("bad JSON: {e}")))?;
        match meta.get("zarr_format").and_then(Value::as_u64) {
            Some(2) => Ok(ZarrStore {
                root: root.to_path_buf(),
            }),
            other => Err(err(format!(
                "zarr_format {other:?}: only zarr v2 stores are supported"
            ))),
        }
    }

    /// The store's root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// True when `key` names an array of this store.
    pub fn has_array(&self, key: &str) -> bool {
        self.root.join(key).join(".zarray").is_file()
    }

    /// Opens the array `key` (e.g. `data/point_cloud`); a missing array is an error naming the key.
    pub fn array(&self, key: &str) -> Result<ZarrArray, ZarrError> {
        let dir = self.root.join(key);
        let err = |message: String| ZarrError {
            store: self.root.clone(),
            key: key.to_string(),
            message,
        };
        let meta_path = dir.join(".zarray");
        let text = std::fs::read_to_string(&meta_path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                err("missing array: no .zarray here".into())
            } else {
                err(format!("cannot read .zarray: {e}"))
            }
        })?;
        let meta = ArrayMeta::parse(&text).map_err(|m| err(format!(".zarray: {m}")))?;
        // Sizes the file claims: the whole array must not overflow, one chunk must fit the budget.
        let limit = |e: crate::limits::LimitError| err(e.to_string());
        crate::limits::checked_bytes(&meta_path, "shape", &meta.shape, meta.dtype.size())
            .map_err(limit)?;
        crate::limits::array_bytes(&meta_path, "chunks", &meta.chunks, meta.dtype.size())
            .map_err(limit)?;
        Ok(ZarrArray {
            store: self.root.clone(),
            key: key.to_string(),
            dir,
            meta,
        })
    }
}

/// Element type of an array (`dtype` of `.zarray`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    /// `|b1`
    Bool,
    /// Signed integer of this many bytes.
    Int(usize),
    /// Unsigned integer of this many bytes.
    UInt(usize),
    /// IEEE float of this many bytes (2, 4 or 8).
    Float(usize),
}

impl DataType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DataType::Bool => 1,
            DataType::Int(n) | DataType::UInt(n) | DataType::Float(n) => n,
        }
    }
}

/// How chunks are compressed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Compressor {
    /// `null`: raw bytes.
    None,
    /// numcodecs `blosc` (any inner codec and shuffle; the frame header says which).
    Blosc,
    /// numcodecs `zstd`.
    Zstd,
    /// numcodecs `zlib`.
    Zlib,
    /// numcodecs `gzip`.
    Gzip,
}

/// The parsed `.zarray` of an array.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayMeta {
    /// Array shape.
    pub shape: Vec<usize>,
    /// Chunk shape.
    pub chunks: Vec<usize>,
    /// Element type.
    pub dtype: DataType,
    /// True for big-endian elements.
    pub big_endian: bool,
    /// Chunk compressor.
    pub compressor: Compressor,
    /// Value of elements in chunks that are not stored (None: `fill_value` null).
    pub fill_value: Option<f64>,
    /// Chunk key separator (`.` or `/`).
    pub separator: char,
}

impl ArrayMeta {
    fn parse(text: &str) -> Result<ArrayMeta, String> {
        let v: Value = serde_json::from_str(text).map_err(|e| format!("bad JSON: {e}"))?;
        if v.get("zarr_format").and_then(Value::as_u64) != Some(2) {
            return Err("zarr_format is not 2".into());
        }
        let dims = |name: &str| -> Result<Vec<usize>, String> {
            v.get(name)
                .and_then(Value::as_array)
                .ok_or_else(|| format!("`{name}` missing"))?
                .iter()
                .map(|x| {
                    x.as_u64()
                        .map(|x| x as usize)
                        .ok_or_else(|| format!("`{name}` holds {x}, expected integers"))
                })
                .collect()
        };
        let shape = dims("shape")?;
        let chunks = dims("chunks")?;
        if shape.len() != chunks.len() || chunks.contains(&0) {
            return Err(format!(
                "chunks {chunks:?} do not fit shape {shape:?} (one positive chunk size per axis)"
            ));
        }
        let dtype_text = v
            .get("dtype")
            .and_then(Value::as_str)
            .ok_or("`dtype` missing or not a string (structured dtypes are not supported)")?;
        let (dtype, big_endian) = parse_dtype(dtype_text)?;
        if v.get("order").and_then(Value::as_str).unwrap_or("C") != "C" {
            return Err("order F: only C-order arrays are supported".into());
        }
        match v.get("filters") {
            None | Some(Value::Null) => {}
            Some(Value::Array(a)) if a.is_empty() => {}
            Some(f) => return Err(format!("filters {f} are not supported")),
        }
        let compressor = match v.get("compressor") {
            None | Some(Value::Null) => Compressor::None,
            Some(c) => match c.get("id").and_then(Value::as_str) {
                Some("blosc") => Compressor::Blosc,
                Some("zstd") => Compressor::Zstd,
                Some("zlib") => Compressor::Zlib,
                Some("gzip") => Compressor::Gzip,
                _ => {
                    return Err(format!(
                        "compressor {c} is not supported (blosc, zstd, zlib, gzip or null)"
                    ));
                }
            },
        };
        let fill_value = match v.get("fill_value") {
            None | Some(Value::Null) => None,
            Some(Value::Number(n)) => n.as_f64(),
            Some(Value::Bool(b)) => Some(f64::from(u8::from(*b))),
            Some(Value::String(s)) => match s.as_str() {
                "NaN" => Some(f64::NAN),
                "Infinity" => Some(f64::INFINITY),
                "-Infinity" => Some(f64::NEG_INFINITY),
                other => return Err(format!("fill_value {other:?} is not a number")),
            },
            Some(other) => return Err(format!("fill_value {other} is not a number")),
        };
        let separator = match v.get("dimension_separator").and_then(Value::as_str) {
            None | Some(".") => '.',
            Some("/") => '/',
            Some(other) => return Err(format!("dimension_separator {other:?}")),
        };
        Ok(ArrayMeta {
            shape,
            chunks,
            dtype,
            big_endian,
            compressor,
            fill_value,
            separator,
        })
    }
}

fn parse_dtype(s: &str) -> Result<(DataType, bool), String> {
    let bad = || format!("dtype {s:?}: expected bool, integer or float (e.g. \"<f4\")");
    let mut chars = s.chars();
    let order = chars.next().ok_or_else(bad)?;
    let kind = chars.next().ok_or_else(bad)?;
    let size: usize = chars.as_str().parse().map_err(|_| bad())?;
    let big_endian = match order {
        '<' | '|' => false,
        '>' => true,
        _ => return Err(bad()),
    };
    let dtype = match (kind, size) {
        ('b', 1) => DataType::Bool,
        ('i', 1 | 2 | 4 | 8) => DataType::Int(size),
        ('u', 1 | 2 | 4 | 8) => DataType::UInt(size),
        ('f', 2 | 4 | 8) => DataType::Float(size),
        _ => return Err(bad()),
    };
    Ok((dtype, big_endian))
}

/// An element type satdata reads arrays into.
pub trait Element: Copy + Default + Send {
    /// Converts one stored element.
    fn from_f64(v: f64) -> Self;
    /// Decodes a run of stored elements (`bytes.len() == out.len() * dtype.size()`).
    fn decode_run(dtype: DataType, big_endian: bool, bytes: &[u8], out: &mut [Self]);
}

fn read_scalar(dtype: DataType, big_endian: bool, b: &[u8]) -> f64 {
    macro_rules! num {
        ($t:ty) => {{
            let a = b.try_into().expect("element slice has the dtype's size");
            (if big_endian {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }) as f64
        }};
    }
    match dtype {
        DataType::Bool => f64::from(u8::from(b[0] != 0)),
        DataType::Int(1) => f64::from(b[0] as i8),
        DataType::Int(2) => num!(i16),
        DataType::Int(4) => num!(i32),
        DataType::Int(_) => num!(i64),
        DataType::UInt(1) => f64::from(b[0]),
        DataType::UInt(2) => num!(u16),
        DataType::UInt(4) => num!(u32),
        DataType::UInt(_) => num!(u64),
        DataType::Float(2) => {
            let bits = if big_endian {
                u16::from_be_bytes([b[0], b[1]])
            } else {
                u16::from_le_bytes([b[0], b[1]])
            };
            half_to_f64(bits)
        }
        DataType::Float(4) => num!(f32),
        DataType::Float(_) => num!(f64),
    }
}

/// IEEE 754 binary16 to f64.
fn half_to_f64(bits: u16) -> f64 {
    let sign = if bits & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((bits >> 10) & 0x1f);
    let frac = f64::from(bits & 0x3ff);
    sign * match exp {
        0 => frac * 2f64.powi(-24),
        31 if frac == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        e => (1.0 + frac / 1024.0) * 2f64.powi(e - 15),
    }
}

impl Element for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn decode_run(dtype: DataType, big_endian: bool, bytes: &[u8], out: &mut [f64]) {
        if dtype == DataType::Float(8) && !big_endian {
            for (o, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
                *o = f64::from_le_bytes(b.try_into().expect("8 bytes"));
            }
            return;
        }
        let n = dtype.size();
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(n)) {
            *o = read_scalar(dtype, big_endian, b);
        }
    }
}

impl Element for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn decode_run(dtype: DataType, big_endian: bool, bytes: &[u8], out: &mut [f32]) {
        if dtype == DataType::Float(4) && !big_endian {
            for (o, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
                *o = f32::from_le_bytes(b.try_into().expect("4 bytes"));
            }
            return;
        }
        let n = dtype.size();
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(n)) {
            *o = read_scalar(dtype, big_endian, b) as f32;
        }
    }
}

impl Element for i64 {
    fn from_f64(v: f64) -> Self {
        v as i64
    }
    fn decode_run(dtype: DataType, big_endian: bool, bytes: &[u8], out: &mut [i64]) {
        let n = dtype.size();
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(n)) {
            *o = match (dtype, big_endian) {
                (DataType::Int(8), false) => i64::from_le_bytes(b.try_into().expect("8 bytes")),
                (DataType::Int(8), true) => i64::from_be_bytes(b.try_into().expect("8 bytes")),
                // u64 above i64::MAX and floats are caught by the caller's range checks.
                _ => read_scalar(dtype, big_endian, b) as i64,
            };
        }
    }
}

/// One array of a store.
#[derive(Debug, Clone)]
pub struct ZarrArray {
    store: PathBuf,
    key: String,
    dir: PathBuf,
    meta: ArrayMeta,
}

impl ZarrArray {
    /// The parsed `.zarray`.
    pub fn meta(&self) -> &ArrayMeta {
        &self.meta
    }
    /// The array's shape.
    pub fn shape(&self) -> &[usize] {
        &self.meta.shape
    }
    /// The array's key inside the store.
    pub fn key(&self) -> &str {
        &self.key
    }

    fn err(&self, message: String) -> ZarrError {
        ZarrError {
            store: self.store.clone(),
            key: self.key.clone(),
            message,
        }
    }

    /// Reads the whole array, C order.
    pub fn read_all<T: Element>(&self) -> Result<Vec<T>, ZarrError> {
        let rows = self.meta.shape.first().copied().unwrap_or(1);
        self.read_rows(0..rows)
    }

    /// Reads rows `rows` of the first axis (all of every other axis), C order.
    pub fn read_rows<T: Element>(&self, rows: Range<usize>) -> Result<Vec<T>, ZarrError> {
        let m = &self.meta;
        if m.shape.is_empty() {
            return Err(self.err("0-dimensional arrays are not supported".into()));
        }
        if rows.start > rows.end || rows.end > m.shape[0] {
            return Err(self.err(format!(
                "rows {}..{} are outside the array's {} rows",
                rows.start, rows.end, m.shape[0]
            )));
        }
        let nd = m.shape.len();
        let row_elems: usize = m.shape[1..].iter().product();
        let mut wanted = m.shape.clone();
        wanted[0] = rows.end - rows.start;
        crate::limits::array_bytes(
            &self.dir.join(".zarray"),
            "shape",
            &wanted,
            std::mem::size_of::<T>(),
        )
        .map_err(|e| self.err(e.to_string()))?;
        let fill = T::from_f64(m.fill_value.unwrap_or(0.0));
        let mut out = vec![fill; (rows.end - rows.start) * row_elems];
        if out.is_empty() {
            return Ok(out);
        }
        // Chunk index ranges per axis: axis 0 limited to `rows`, the others complete.
        let ranges: Vec<Range<usize>> = (0..nd)
            .map(|d| {
                if d == 0 {
                    rows.start / m.chunks[0]..(rows.end - 1) / m.chunks[0] + 1
                } else {
                    0..m.shape[d].div_ceil(m.chunks[d])
                }
            })
            .collect();
        if ranges.iter().any(|r| r.is_empty()) {
            return Ok(out);
        }
        // Output strides (elements) for the sliced array.
        let mut out_shape = m.shape.clone();
        out_shape[0] = rows.end - rows.start;
        let out_strides = strides(&out_shape);
        let chunk_strides = strides(&m.chunks);
        let chunk_elems: usize = m.chunks.iter().product();
        let itemsize = m.dtype.size();
        let mut idx: Vec<usize> = ranges.iter().map(|r| r.start).collect();
        loop {
            if let Some(bytes) = self.read_chunk(&idx, chunk_elems * itemsize)? {
                // Intersection of this chunk with the requested region, in array coordinates.
                let lo: Vec<usize> = (0..nd)
                    .map(|d| {
                        let c0 = idx[d] * m.chunks[d];
                        if d == 0 { c0.max(rows.start) } else { c0 }
                    })
                    .collect();
                let hi: Vec<usize> = (0..nd)
                    .map(|d| {
                        let c1 = ((idx[d] + 1) * m.chunks[d]).min(m.shape[d]);
                        if d == 0 { c1.min(rows.end) } else { c1 }
                    })
                    .collect();
                let last = nd - 1;
                let run = hi[last] - lo[last];
                let mut pos = lo.clone();
                loop {
                    let mut src = 0;
                    let mut dst = 0;
                    for d in 0..nd {
                        src += (pos[d] - idx[d] * m.chunks[d]) * chunk_strides[d];
                        let a = if d == 0 { pos[d] - rows.start } else { pos[d] };
                        dst += a * out_strides[d];
                    }
                    T::decode_run(
                        m.dtype,
                        m.big_endian,
                        &bytes[src * itemsize..(src + run) * itemsize],
                        &mut out[dst..dst + run],
                    );
                    // Next position over the axes before the last (innermost first).
                    let mut d = last;
                    let mut done = true;
                    while d > 0 {
                        d -= 1;
                        pos[d] += 1;
                        if pos[d] < hi[d] {
                            done = false;
                            break;
                        }
                        pos[d] = lo[d];
                    }
                    if done {
                        break;
                    }
                }
            }
            // Next chunk index.
            let mut d = nd;
            loop {
                if d == 0 {
                    return Ok(out);
                }
                d -= 1;
                idx[d] += 1;
                if idx[d] < ranges[d].end {
                    break;
                }
                idx[d] = ranges[d].start;
            }
        }
    }

    /// Path of the chunk file at grid index `idx`.
    pub fn chunk_path(&self, idx: &[usize]) -> PathBuf {
        let name: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
        self.dir.join(name.join(&self.meta.separator.to_string()))
    }

    /// Reads and decodes one chunk; None when it is not stored (it holds the fill value).
    fn read_chunk(&self, idx: &[usize], nbytes: usize) -> Result<Option<Vec<u8>>, ZarrError> {
        let path = self.chunk_path(idx);
        let name: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
        let name = name.join(&self.meta.separator.to_string());
        let raw = match crate::limits::read_file(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if self.meta.fill_value.is_none() {
                    return Err(self.err(format!(
                        "chunk {name} is missing and the array has no fill_value"
                    )));
                }
                return Ok(None);
            }
            Err(e) => return Err(self.err(format!("chunk {name}: {e}"))),
        };
        let decoded = match self.meta.compressor {
            Compressor::None => Ok(raw),
            Compressor::Blosc => blosc_decompress_expected(&raw, nbytes),
            Compressor::Zstd => {
                zstd::bulk::decompress(&raw, nbytes).map_err(|e| format!("zstd: {e}"))
            }
            Compressor::Zlib => {
                let mut v = Vec::with_capacity(nbytes);
                flate2::read::ZlibDecoder::new(&raw[..])
                    .take(nbytes as u64 + 1)
                    .read_to_end(&mut v)
                    .map(|_| v)
                    .map_err(|e| format!("zlib: {e}"))
            }
            Compressor::Gzip => {
                let mut v = Vec::with_capacity(nbytes);
                flate2::read::GzDecoder::new(&raw[..])
                    .take(nbytes as u64 + 1)
                    .read_to_end(&mut v)
                    .map(|_| v)
                    .map_err(|e| format!("gzip: {e}"))
            }
        }
        .map_err(|m| self.err(format!("chunk {name} is corrupt: {m}")))?;
        if decoded.len() != nbytes {
            return Err(self.err(format!(
                "chunk {name} is corrupt: {} bytes after decompression, expected {nbytes} (chunk shape {:?} x {} bytes)",
                decoded.len(),
                self.meta.chunks,
                self.meta.dtype.size()
            )));
        }
        Ok(Some(decoded))
    }
}

fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1; shape.len()];
    for d in (0..shape.len().saturating_sub(1)).rev() {
        s[d] = s[d + 1] * shape[d + 1];
    }
    s
}

/// Inner codec names by the Blosc frame header's format code.
const BLOSC_CODECS: [&str; 5] = ["blosclz", "lz4", "snappy", "zlib", "zstd"];

/// Decompresses one Blosc frame with c-blosc (validated header first, so a corrupt frame is an error).
/// The header's uncompressed size must fit the memory budget.
pub fn blosc_decompress(src: &[u8]) -> Result<Vec<u8>, String> {
    blosc_decompress_limited(src, None)
}

/// [`blosc_decompress`] for a frame that must decompress to exactly `expected` bytes (checked against the
/// header before anything is allocated).
fn blosc_decompress_expected(src: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    blosc_decompress_limited(src, Some(expected))
}

fn blosc_decompress_limited(src: &[u8], expected: Option<usize>) -> Result<Vec<u8>, String> {
    let mut nbytes = 0usize;
    // SAFETY: c-blosc reads at most `src.len()` bytes of `src` (it checks the header's compressed size
    // against it) and writes `nbytes` through the pointer.
    let rc =
        unsafe { blosc_src::blosc_cbuffer_validate(src.as_ptr().cast(), src.len(), &mut nbytes) };
    if rc < 0 {
        return Err(format!(
            "not a valid Blosc frame ({} bytes; the header's sizes do not match the chunk file)",
            src.len()
        ));
    }
    if let Some(expected) = expected.filter(|&e| e != nbytes) {
        return Err(format!(
            "the Blosc header claims {nbytes} bytes after decompression, expected {expected}"
        ));
    }
    if nbytes as u64 > crate::limits::memory_budget() {
        return Err(format!(
            "the Blosc header claims {nbytes} bytes, above the memory budget of {} bytes",
            crate::limits::memory_budget()
        ));
    }
    let mut out = vec![0u8; nbytes];
    if nbytes == 0 {
        return Ok(out);
    }
    // SAFETY: `src` was validated above (its header's compressed size equals `src.len()`), `out` has
    // room for the `nbytes` the header promises; the context variant keeps no global state.
    let n = unsafe {
        blosc_src::blosc_decompress_ctx(src.as_ptr().cast(), out.as_mut_ptr().cast(), out.len(), 1)
    };
    if n < 0 || n as usize != nbytes {
        let codec = src
            .get(2)
            .and_then(|flags| BLOSC_CODECS.get(usize::from(flags >> 5)))
            .copied()
            .unwrap_or("unknown");
        return Err(format!(
            "Blosc decompression failed (code {n}, inner codec {codec}; satdata's c-blosc has blosclz, lz4 and zstd)"
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dtypes_parse() {
        assert_eq!(parse_dtype("<f4").unwrap(), (DataType::Float(4), false));
        assert_eq!(parse_dtype(">i8").unwrap(), (DataType::Int(8), true));
        assert_eq!(parse_dtype("|u1").unwrap(), (DataType::UInt(1), false));
        assert_eq!(parse_dtype("|b1").unwrap(), (DataType::Bool, false));
        assert!(parse_dtype("<c8").is_err());
        assert!(parse_dtype("|O").is_err());
    }

    #[test]
    fn half_floats() {
        assert_eq!(half_to_f64(0x3c00), 1.0);
        assert_eq!(half_to_f64(0xc000), -2.0);
        assert_eq!(half_to_f64(0x0001), 2f64.powi(-24));
        assert!(half_to_f64(0x7e00).is_nan());
    }

    #[test]
    fn corrupt_blosc_frames_are_errors() {
        assert!(blosc_decompress(&[]).is_err());
        assert!(blosc_decompress(&[2, 1, 0x21, 4, 64, 0, 0, 0, 1, 2, 3]).is_err());
        let mut frame = vec![2u8, 1, 0x21, 4, 0, 1, 0, 0, 0, 1, 0, 0, 40, 0, 0, 0];
        frame.extend([7u8; 24]);
        assert!(blosc_decompress(&frame).is_err());
    }

    #[test]
    fn multi_axis_chunks_reassemble() {
        // A 5 x 3 x 2 f64 array in chunks of 2 x 2 x 1, raw, written by hand.
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::write(root.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
        let a = root.join("a");
        std::fs::create_dir(&a).unwrap();
        std::fs::write(
            a.join(".zarray"),
            r#"{"zarr_format": 2, "shape": [5, 3, 2], "chunks": [2, 2, 1], "dtype": "<f8",
                "compressor": null, "fill_value": -1.0, "order": "C", "filters": null}"#,
        )
        .unwrap();
        let value = |i: usize, j: usize, k: usize| (i * 100 + j * 10 + k) as f64;
        for ci in 0..3 {
            for cj in 0..2 {
                for ck in 0..2 {
                    if (ci, cj, ck) == (1, 1, 1) {
                        continue; // missing: fill value
                    }
                    let mut bytes = Vec::new();
                    for i in 0..2 {
                        for j in 0..2 {
                            let (gi, gj, gk) = (ci * 2 + i, cj * 2 + j, ck);
                            bytes.extend(value(gi, gj, gk).to_le_bytes());
                        }
                    }
                    std::fs::write(a.join(format!("{ci}.{cj}.{ck}")), bytes).unwrap();
                }
            }
        }
        let store = ZarrStore::open(root).unwrap();
        let arr = store.array("a").unwrap();
        let all: Vec<f64> = arr.read_all().unwrap();
        for i in 0..5 {
            for j in 0..3 {
                for k in 0..2 {
                    let expect = if (i / 2, j / 2, k) == (1, 1, 1) {
                        -1.0
                    } else {
                        value(i, j, k)
                    };
                    assert_eq!(all[(i * 3 + j) * 2 + k], expect, "({i},{j},{k})");
                }
            }
        }
        let rows: Vec<f32> = arr.read_rows(1..4).unwrap();
        assert_eq!(rows.len(), 18);
        assert_eq!(rows[0], 100.0);
        assert_eq!(rows[16], 320.0);
        assert_eq!(rows[17], -1.0); // (3, 2, 1) lies in the missing chunk 1.1.1
        let err = store.array("missing").unwrap_err();
        assert!(err.to_string().contains("missing: missing array"), "{err}");
        assert!(arr.read_rows::<f64>(4..6).is_err());
    }
}
