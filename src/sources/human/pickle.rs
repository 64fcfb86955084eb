//! NumPy arrays inside Python pickles: reading them from `serde-pickle` values, and writing the few pickle
//! shapes the project's samples need (a dict of float arrays, and NumPy's object-array `.npy`).
//!
//! `serde-pickle` (with `keep_restore_state`) turns a pickled `ndarray` into the argument of its
//! `__setstate__`: `(version, shape, dtype_state, is_fortran, data)` for protocols 2-4, or the
//! `_frombuffer` arguments `(data, dtype_state, shape, order)` for protocol 5. It keeps the dtype's byte
//! order but drops its kind, so float arrays are read by item size (4 bytes: float32, 8 bytes: float64);
//! integer data shows up as denormal floats and is rejected.

use serde_pickle::{DeOptions, HashableValue, Value};

/// A float array read from a pickle (C order).
#[derive(Debug, Clone, PartialEq)]
pub struct PyArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, C order.
    pub values: Vec<f64>,
}

/// Why pickle bytes could not be parsed.
#[derive(Debug, thiserror::Error)]
pub enum PickleError {
    /// The pickle would decode to more than the memory budget.
    #[error(transparent)]
    TooLarge(#[from] crate::limits::pickle::TooLarge),
    /// `serde-pickle` could not read it.
    #[error("not a readable pickle: {0}")]
    Unreadable(#[source] serde_pickle::Error),
}

/// Why a pickled value is not the array that was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArrayError {
    /// The data bytes do not split into whole items.
    #[error("array of shape {shape:?} has {bytes} data bytes, not a whole number of items")]
    PartialItems {
        /// The array's shape.
        shape: Vec<usize>,
        /// The number of data bytes.
        bytes: usize,
    },
    /// The items are not 4 or 8 bytes.
    #[error("array of shape {shape:?} has {size}-byte items: expected float32 or float64")]
    ItemSize {
        /// The array's shape.
        shape: Vec<usize>,
        /// The item size in bytes.
        size: usize,
    },
    /// Denormal values: integer data read as floats.
    #[error(
        "array of shape {shape:?} holds denormal values: it looks like integer data, expected float32 or float64"
    )]
    IntegerData {
        /// The array's shape.
        shape: Vec<usize>,
    },
    /// A Fortran-order array.
    #[error("Fortran-order arrays are not supported")]
    FortranOrder,
    /// An object array.
    #[error("an object array (dtype=object), expected a float array")]
    ObjectArray,
    /// Not a float array at all.
    #[error("expected a float array, found {found}")]
    NotFloat {
        /// What was found ([`describe`]).
        found: String,
    },
    /// Not an integer array at all.
    #[error("expected an integer array, found {found}")]
    NotInt {
        /// What was found ([`describe`]).
        found: String,
    },
    /// An integer array whose items are not 4 or 8 bytes.
    #[error("array of shape {shape:?} has {bytes} data bytes: expected int32 or int64 items")]
    IntItemSize {
        /// The array's shape.
        shape: Vec<usize>,
        /// The number of data bytes.
        bytes: usize,
    },
}

/// Parses pickle bytes into a value (NumPy arrays become their restore state, see the module docs).
pub fn parse(bytes: &[u8]) -> Result<Value, PickleError> {
    // serde-pickle copies memoized values: bound the decoded size before it builds anything.
    crate::limits::pickle::check(bytes, crate::limits::memory_budget())?;
    let options = DeOptions::new()
        .keep_restore_state()
        .replace_unresolved_globals()
        .replace_recursive_structures();
    serde_pickle::value_from_slice(bytes, options).map_err(PickleError::Unreadable)
}

/// The string of a dict key (Python 3 `str` or Python 2 `str` as bytes).
pub fn key_str(k: &HashableValue) -> Option<String> {
    match k {
        HashableValue::String(s) => Some(s.clone()),
        HashableValue::Bytes(b) => String::from_utf8(b.clone()).ok(),
        _ => None,
    }
}

/// The entries of a dict value with string keys.
pub fn dict_entries(v: &Value) -> Option<Vec<(String, &Value)>> {
    match v {
        Value::Dict(d) => d.iter().map(|(k, v)| key_str(k).map(|k| (k, v))).collect(),
        _ => None,
    }
}

fn int_of(v: &Value) -> Option<i64> {
    match v {
        Value::I64(i) => Some(*i),
        Value::Int(b) => i64::try_from(b.clone()).ok(),
        Value::Bool(b) => Some(i64::from(*b)),
        _ => None,
    }
}

fn shape_of(v: &Value) -> Option<Vec<usize>> {
    match v {
        Value::Tuple(t) | Value::List(t) => t
            .iter()
            .map(|d| int_of(d).and_then(|i| usize::try_from(i).ok()))
            .collect(),
        _ => None,
    }
}

fn str_of(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Bytes(b) => String::from_utf8(b.clone()).ok(),
        _ => None,
    }
}

/// The byte order of a dtype restore state `(3, '<', ...)`: true for big-endian.
fn big_endian(dtype_state: &Value) -> bool {
    match dtype_state {
        Value::Tuple(t) => t.get(1).and_then(str_of).is_some_and(|s| s == ">"),
        _ => false,
    }
}

fn decode_floats(data: &[u8], shape: &[usize], big: bool) -> Result<Vec<f64>, ArrayError> {
    let n: usize = shape.iter().product();
    if n == 0 {
        return Ok(Vec::new());
    }
    if !data.len().is_multiple_of(n) {
        return Err(ArrayError::PartialItems {
            shape: shape.to_vec(),
            bytes: data.len(),
        });
    }
    let values: Vec<f64> = match data.len() / n {
        4 => data
            .chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                f64::from(if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                })
            })
            .collect(),
        8 => data
            .chunks_exact(8)
            .map(|c| {
                let b: [u8; 8] = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                if big {
                    f64::from_be_bytes(b)
                } else {
                    f64::from_le_bytes(b)
                }
            })
            .collect(),
        size => {
            return Err(ArrayError::ItemSize {
                shape: shape.to_vec(),
                size,
            });
        }
    };
    if values.iter().any(|v| v.is_subnormal()) {
        return Err(ArrayError::IntegerData {
            shape: shape.to_vec(),
        });
    }
    Ok(values)
}

fn flatten_list(v: &Value, shape: &mut Vec<usize>, depth: usize, out: &mut Vec<f64>) -> bool {
    match v {
        Value::List(items) | Value::Tuple(items) => {
            if shape.len() == depth {
                shape.push(items.len());
            } else if shape[depth] != items.len() {
                return false;
            }
            items.iter().all(|i| flatten_list(i, shape, depth + 1, out))
        }
        Value::F64(f) if shape.len() == depth => {
            out.push(*f);
            true
        }
        other if shape.len() == depth => match int_of(other) {
            Some(i) => {
                out.push(i as f64);
                true
            }
            None => false,
        },
        _ => false,
    }
}

/// Reads a float array from a pickled `ndarray`, a Python float, or (nested) lists of numbers.
pub fn array(v: &Value) -> Result<PyArray, ArrayError> {
    match v {
        Value::F64(f) => {
            return Ok(PyArray {
                shape: vec![],
                values: vec![*f],
            });
        }
        Value::Tuple(t) if t.len() == 5 => {
            // Protocols 2-4: (version, shape, dtype_state, is_fortran, data).
            if let (Some(shape), Value::Bytes(data)) = (shape_of(&t[1]), &t[4]) {
                if matches!(t[3], Value::Bool(true)) {
                    return Err(ArrayError::FortranOrder);
                }
                let values = decode_floats(data, &shape, big_endian(&t[2]))?;
                return Ok(PyArray { shape, values });
            }
            if matches!(t[4], Value::List(_)) {
                return Err(ArrayError::ObjectArray);
            }
        }
        Value::Tuple(t) if t.len() == 4 => {
            // Protocol 5: _frombuffer(data, dtype, shape, order).
            if let (Value::Bytes(data), Some(shape)) = (&t[0], shape_of(&t[2])) {
                if str_of(&t[3]).is_some_and(|o| o == "F") {
                    return Err(ArrayError::FortranOrder);
                }
                let values = decode_floats(data, &shape, big_endian(&t[1]))?;
                return Ok(PyArray { shape, values });
            }
        }
        _ => {}
    }
    let mut shape = Vec::new();
    let mut values = Vec::new();
    if matches!(v, Value::List(_) | Value::Tuple(_)) && flatten_list(v, &mut shape, 0, &mut values)
    {
        return Ok(PyArray { shape, values });
    }
    Err(ArrayError::NotFloat { found: describe(v) })
}

/// Reads an integer array (int32 or int64 items, by item size) from a pickled `ndarray`, e.g. the
/// `indices` / `indptr` of a pickled scipy sparse matrix.
pub fn int_array(v: &Value) -> Result<(Vec<usize>, Vec<i64>), ArrayError> {
    let (shape, data, big) = match v {
        Value::Tuple(t) if t.len() == 5 => match (shape_of(&t[1]), &t[4]) {
            (Some(shape), Value::Bytes(data)) => (shape, data, big_endian(&t[2])),
            _ => return Err(ArrayError::NotInt { found: describe(v) }),
        },
        Value::Tuple(t) if t.len() == 4 => match (&t[0], shape_of(&t[2])) {
            (Value::Bytes(data), Some(shape)) => (shape, data, big_endian(&t[1])),
            _ => return Err(ArrayError::NotInt { found: describe(v) }),
        },
        _ => return Err(ArrayError::NotInt { found: describe(v) }),
    };
    let n: usize = shape.iter().product();
    if n == 0 {
        return Ok((shape, Vec::new()));
    }
    let values = match data.len().checked_div(n) {
        Some(4) if data.len() == 4 * n => data
            .chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                i64::from(if big {
                    i32::from_be_bytes(b)
                } else {
                    i32::from_le_bytes(b)
                })
            })
            .collect(),
        Some(8) if data.len() == 8 * n => data
            .chunks_exact(8)
            .map(|c| {
                let b: [u8; 8] = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                if big {
                    i64::from_be_bytes(b)
                } else {
                    i64::from_le_bytes(b)
                }
            })
            .collect(),
        _ => {
            return Err(ArrayError::IntItemSize {
                shape,
                bytes: data.len(),
            });
        }
    };
    Ok((shape, values))
}

/// The objects of a pickled object array (`dtype=object`), e.g. what `np.save` writes for a dict.
pub fn object_array_items(v: &Value) -> Option<&[Value]> {
    match v {
        Value::Tuple(t) if t.len() == 5 => match &t[4] {
            Value::List(items) => Some(items),
            _ => None,
        },
        _ => None,
    }
}

/// A short description of a value for error messages.
pub fn describe(v: &Value) -> String {
    match v {
        Value::None => "None".into(),
        Value::Bool(_) => "a bool".into(),
        Value::I64(_) | Value::Int(_) => "an int".into(),
        Value::F64(_) => "a float".into(),
        Value::Bytes(_) => "bytes".into(),
        Value::String(_) => "a string".into(),
        Value::List(l) => format!("a list of {}", l.len()),
        Value::Tuple(t) => format!("a tuple of {}", t.len()),
        Value::Set(_) | Value::FrozenSet(_) => "a set".into(),
        Value::Dict(_) => "a dict".into(),
    }
}

/// What the project writes into pickles.
#[derive(Debug, Clone, PartialEq)]
pub enum PyValue {
    /// A float32 NumPy array.
    F32(Vec<usize>, Vec<f32>),
    /// A float64 NumPy array.
    F64(Vec<usize>, Vec<f64>),
    /// A dict with string keys (written in the given order).
    Dict(Vec<(String, PyValue)>),
    /// A 0-d NumPy object array holding one value (what `np.save` stores for a dict).
    ObjectArray(Box<PyValue>),
}

/// Pickles `value` with protocol 3, as `pickle.dump` of NumPy arrays does (readable by `pickle.load`).
pub fn write(value: &PyValue) -> Vec<u8> {
    let mut out = vec![0x80, 3];
    emit(value, &mut out);
    out.push(b'.');
    out
}

fn unicode(s: &str, out: &mut Vec<u8>) {
    out.push(b'X'); // BINUNICODE
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn global(module: &str, name: &str, out: &mut Vec<u8>) {
    out.push(b'c'); // GLOBAL
    out.extend_from_slice(module.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(name.as_bytes());
    out.push(b'\n');
}

fn int(i: i32, out: &mut Vec<u8>) {
    out.push(b'J'); // BININT
    out.extend_from_slice(&i.to_le_bytes());
}

fn bytes(b: &[u8], out: &mut Vec<u8>) {
    out.push(b'B'); // BINBYTES
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b);
}

/// `numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')` then `BUILD` with the state.
fn ndarray(
    shape: &[usize],
    descr: &str,
    order: &str,
    flags: i32,
    data: &dyn Fn(&mut Vec<u8>),
    out: &mut Vec<u8>,
) {
    global("numpy.core.multiarray", "_reconstruct", out);
    global("numpy", "ndarray", out);
    out.push(b'(');
    int(0, out);
    out.push(b't');
    bytes(b"b", out);
    out.push(0x87); // TUPLE3
    out.push(b'R'); // REDUCE
    out.push(b'(');
    int(1, out);
    out.push(b'(');
    for &d in shape {
        int(d as i32, out);
    }
    out.push(b't');
    global("numpy", "dtype", out);
    unicode(descr, out);
    out.push(0x89); // NEWFALSE
    out.push(0x88); // NEWTRUE
    out.push(0x87);
    out.push(b'R');
    out.push(b'(');
    int(3, out);
    unicode(order, out);
    out.extend_from_slice(b"NNN");
    int(-1, out);
    int(-1, out);
    int(flags, out);
    out.push(b't');
    out.push(b'b'); // BUILD dtype
    out.push(0x89); // not Fortran
    data(out);
    out.push(b't');
    out.push(b'b'); // BUILD array
}

fn emit(value: &PyValue, out: &mut Vec<u8>) {
    match value {
        PyValue::F32(shape, v) => ndarray(
            shape,
            "f4",
            "<",
            0,
            &|o| {
                bytes(
                    &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
                    o,
                )
            },
            out,
        ),
        PyValue::F64(shape, v) => ndarray(
            shape,
            "f8",
            "<",
            0,
            &|o| {
                bytes(
                    &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
                    o,
                )
            },
            out,
        ),
        PyValue::Dict(entries) => {
            out.push(b'}'); // EMPTY_DICT
            out.push(b'(');
            for (k, v) in entries {
                unicode(k, out);
                emit(v, out);
            }
            out.push(b'u'); // SETITEMS
        }
        PyValue::ObjectArray(inner) => ndarray(
            &[],
            "O8",
            "|",
            63,
            &|o| {
                o.push(b']'); // EMPTY_LIST
                emit(inner, o);
                o.push(b'a'); // APPEND
            },
            out,
        ),
    }
}

/// A `.npy` file holding `value` as a pickled 0-d object array (what `np.save(path, a_dict)` writes).
pub fn npy_object_file(value: &PyValue) -> Vec<u8> {
    let mut header = String::from("{'descr': '|O', 'fortran_order': False, 'shape': (), }");
    // Pad with spaces so that magic + version + length + header (with its newline) is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&write(&PyValue::ObjectArray(Box::new(value.clone()))));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_arrays_read_back() {
        let v = PyValue::Dict(vec![
            (
                "a".into(),
                PyValue::F32(vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]),
            ),
            ("b".into(), PyValue::F64(vec![3], vec![0.25, -1.0, 1e-3])),
        ]);
        let parsed = parse(&write(&v)).unwrap();
        let d = dict_entries(&parsed).unwrap();
        assert_eq!(d[0].0, "a");
        let a = array(d[0].1).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.values[5], 6.5);
        let b = array(d[1].1).unwrap();
        assert_eq!(b.values, vec![0.25, -1.0, 1e-3]);
    }

    #[test]
    fn object_npy_round_trip() {
        let inner = PyValue::Dict(vec![(
            "right".into(),
            PyValue::Dict(vec![(
                "rot".into(),
                PyValue::F32(vec![1, 3], vec![0.1, 0.2, 0.3]),
            )]),
        )]);
        let file = npy_object_file(&inner);
        assert_eq!(
            (file.len() - write(&PyValue::ObjectArray(Box::new(inner.clone()))).len()) % 64,
            0
        );
        let v = parse(crate::npy_format::object_payload(&file).unwrap()).unwrap();
        let items = object_array_items(&v).unwrap();
        let d = dict_entries(&items[0]).unwrap();
        let r = dict_entries(d[0].1).unwrap();
        assert_eq!(array(r[0].1).unwrap().shape, vec![1, 3]);
    }

    #[test]
    fn integer_data_and_lists() {
        // int64 [1, 2] pickled as if it were float64: denormals.
        let ints: Vec<u8> = [1i64, 2].iter().flat_map(|i| i.to_le_bytes()).collect();
        assert!(
            decode_floats(&ints, &[2], false)
                .unwrap_err()
                .to_string()
                .contains("integer")
        );
        let l = Value::List(vec![
            Value::List(vec![Value::F64(1.0), Value::I64(2)]),
            Value::List(vec![Value::F64(3.0), Value::F64(4.0)]),
        ]);
        let a = array(&l).unwrap();
        assert_eq!((a.shape, a.values), (vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]));
        let ragged = Value::List(vec![Value::List(vec![Value::F64(1.0)]), Value::F64(2.0)]);
        assert!(array(&ragged).is_err());
    }
}
