//! The rest geometry of a user's MANO model: `J = J_regressor . (v_template + shapedirs . beta)` and the
//! fingertip vertices, read from the model pickle (`MANO_RIGHT.pkl`, `MANO_LEFT.pkl`).
//!
//! `v_template` (V, 3) and `shapedirs` (V, 3, B) are float arrays (a chumpy `shapedirs` is read through its
//! `x` array); `J_regressor` (16, V) is a dense float array or a pickled scipy sparse matrix (its `data`,
//! `indices`, `indptr`, CSC or CSR by the length of `indptr`).

use glam::DVec3;
use serde_pickle::Value;

use super::hand_model::{MANO_JOINTS, MIRROR, RestGeometry, Side};
use super::pickle;

/// Fingertip vertices of MANO's right-hand template in MANO finger order (index, middle, pinky, ring,
/// thumb): 317, 444, 673, 556, 745 (the left model's middle tip is 445).
pub const RIGHT_TIPS: [usize; 5] = [317, 444, 673, 556, 745];
/// Fingertip vertices of the left-hand template.
pub const LEFT_TIPS: [usize; 5] = [317, 445, 673, 556, 745];

/// The shape part of a MANO model.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeModel {
    /// Template vertices (m).
    pub v_template: Vec<DVec3>,
    /// Shape blend directions: `shapedirs[v][b]` is vertex v's offset per unit of beta b.
    pub shapedirs: Vec<Vec<DVec3>>,
    /// Joint regressor as (joint, vertex, weight).
    pub j_regressor: Vec<(usize, usize, f64)>,
}

/// Why the shape part of a MANO model could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShapeError {
    /// An entry is missing.
    #[error("no `{name}`")]
    Missing {
        /// The entry.
        name: String,
    },
    /// An entry is not a readable array.
    #[error("`{field}`: {source}")]
    Array {
        /// The entry (`v_template`, `J_regressor.data`, ...).
        field: &'static str,
        /// The cause.
        source: pickle::ArrayError,
    },
    /// An entry has the wrong shape.
    #[error("`{field}` has shape {shape:?}, expected {expected}")]
    Shape {
        /// The entry.
        field: &'static str,
        /// Its shape.
        shape: Vec<usize>,
        /// The expected shape, as text (`(778, 3)`).
        expected: String,
    },
    /// `J_regressor` is neither a dense array nor a sparse matrix.
    #[error("`J_regressor` is {found}: expected a float array or a scipy sparse matrix")]
    RegressorKind {
        /// What was found.
        found: String,
    },
    /// The sparse `J_regressor`'s `indptr` fits neither CSC nor CSR.
    #[error("`J_regressor.indptr` has {entries} entries: expected {csc} (CSC) or {csr} (CSR)")]
    IndptrLength {
        /// Its entries.
        entries: usize,
        /// The CSC length.
        csc: usize,
        /// The CSR length.
        csr: usize,
    },
    /// The sparse `J_regressor`'s `indices` and `data` differ in length.
    #[error("`J_regressor`: indices and data differ in length")]
    SparseLengths,
    /// The sparse `J_regressor`'s `indptr` decreases or runs past the data.
    #[error("`J_regressor.indptr` is not monotone at {at}")]
    NotMonotone {
        /// The position.
        at: usize,
    },
    /// A negative sparse index.
    #[error("negative index")]
    NegativeIndex,
    /// A sparse entry outside the regressor.
    #[error("`J_regressor` entry ({joint}, {vertex}) is outside ({joints}, {vertices})")]
    OutsideRegressor {
        /// The joint.
        joint: usize,
        /// The vertex.
        vertex: usize,
        /// The joints.
        joints: usize,
        /// The vertices.
        vertices: usize,
    },
}

/// An array of a pickled value, looking through a chumpy object's `x` and one level of wrapping.
fn find_array(v: &Value, depth: usize) -> Result<pickle::PyArray, pickle::ArrayError> {
    let direct = pickle::array(v);
    if direct.is_ok() || depth == 0 {
        return direct;
    }
    if let Some(entries) = pickle::dict_entries(v)
        && let Some((_, x)) = entries.iter().find(|(k, _)| k == "x")
    {
        return find_array(x, depth - 1);
    }
    if let Value::Tuple(items) | Value::List(items) = v {
        for item in items {
            if let Ok(a) = find_array(item, depth - 1) {
                return Ok(a);
            }
        }
    }
    direct
}

/// The state dict of a pickled scipy sparse matrix (found directly or inside one level of wrapping).
fn sparse_state(v: &Value, depth: usize) -> Option<Vec<(String, &Value)>> {
    if let Some(entries) = pickle::dict_entries(v)
        && ["data", "indices", "indptr"]
            .iter()
            .all(|k| entries.iter().any(|(n, _)| n == k))
    {
        return Some(entries);
    }
    if depth == 0 {
        return None;
    }
    if let Value::Tuple(items) | Value::List(items) = v {
        return items.iter().find_map(|i| sparse_state(i, depth - 1));
    }
    None
}

fn regressor(v: &Value, vertices: usize) -> Result<Vec<(usize, usize, f64)>, ShapeError> {
    if let Ok(dense) = pickle::array(v) {
        if dense.shape != [MANO_JOINTS, vertices] {
            return Err(ShapeError::Shape {
                field: "J_regressor",
                shape: dense.shape,
                expected: format!("({MANO_JOINTS}, {vertices})"),
            });
        }
        return Ok(dense
            .values
            .iter()
            .enumerate()
            .filter(|(_, w)| **w != 0.0)
            .map(|(i, w)| (i / vertices, i % vertices, *w))
            .collect());
    }
    let state = sparse_state(v, 3).ok_or_else(|| ShapeError::RegressorKind {
        found: pickle::describe(v),
    })?;
    let get = |k: &str| state.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    let data =
        pickle::array(get("data").unwrap_or(&Value::None)).map_err(|source| ShapeError::Array {
            field: "J_regressor.data",
            source,
        })?;
    let (_, indices) =
        pickle::int_array(get("indices").unwrap_or(&Value::None)).map_err(|source| {
            ShapeError::Array {
                field: "J_regressor.indices",
                source,
            }
        })?;
    let (_, indptr) =
        pickle::int_array(get("indptr").unwrap_or(&Value::None)).map_err(|source| {
            ShapeError::Array {
                field: "J_regressor.indptr",
                source,
            }
        })?;
    let csc = match indptr.len() {
        n if n == vertices + 1 => true,
        n if n == MANO_JOINTS + 1 => false,
        n => {
            return Err(ShapeError::IndptrLength {
                entries: n,
                csc: vertices + 1,
                csr: MANO_JOINTS + 1,
            });
        }
    };
    if indices.len() != data.values.len() {
        return Err(ShapeError::SparseLengths);
    }
    let mut out = Vec::with_capacity(indices.len());
    for outer in 0..indptr.len() - 1 {
        let (a, b) = (indptr[outer], indptr[outer + 1]);
        if a < 0 || b < a || b as usize > indices.len() {
            return Err(ShapeError::NotMonotone { at: outer });
        }
        for (k, &index) in indices.iter().enumerate().take(b as usize).skip(a as usize) {
            let inner = usize::try_from(index).map_err(|_| ShapeError::NegativeIndex)?;
            let (joint, vertex) = if csc { (inner, outer) } else { (outer, inner) };
            if joint >= MANO_JOINTS || vertex >= vertices {
                return Err(ShapeError::OutsideRegressor {
                    joint,
                    vertex,
                    joints: MANO_JOINTS,
                    vertices,
                });
            }
            out.push((joint, vertex, data.values[k]));
        }
    }
    Ok(out)
}

impl ShapeModel {
    /// Reads the shape part from the entries of a MANO model pickle.
    pub fn from_entries(entries: &[(String, &Value)]) -> Result<ShapeModel, ShapeError> {
        let get = |name: &str| {
            entries
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| *v)
                .ok_or_else(|| ShapeError::Missing { name: name.into() })
        };
        let vt = find_array(get("v_template")?, 2).map_err(|source| ShapeError::Array {
            field: "v_template",
            source,
        })?;
        if vt.shape.len() != 2 || vt.shape[1] != 3 || vt.shape[0] <= RIGHT_TIPS[4] {
            return Err(ShapeError::Shape {
                field: "v_template",
                shape: vt.shape,
                expected: "(778, 3)".into(),
            });
        }
        let vertices = vt.shape[0];
        let sd = find_array(get("shapedirs")?, 2).map_err(|source| ShapeError::Array {
            field: "shapedirs",
            source,
        })?;
        if sd.shape.len() != 3 || sd.shape[0] != vertices || sd.shape[1] != 3 {
            return Err(ShapeError::Shape {
                field: "shapedirs",
                shape: sd.shape,
                expected: format!("({vertices}, 3, B)"),
            });
        }
        let betas = sd.shape[2];
        let v_template = vt
            .values
            .chunks_exact(3)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect();
        let shapedirs = (0..vertices)
            .map(|v| {
                (0..betas)
                    .map(|b| {
                        let at = |axis: usize| sd.values[(v * 3 + axis) * betas + b];
                        DVec3::new(at(0), at(1), at(2))
                    })
                    .collect()
            })
            .collect();
        let j_regressor = regressor(get("J_regressor")?, vertices)?;
        Ok(ShapeModel {
            v_template,
            shapedirs,
            j_regressor,
        })
    }

    /// The rest geometry of shape `betas` (missing betas are zero, extra ones ignored) of a `side` model,
    /// as the right-hand geometry the skeleton works on (a left model is mirrored in x).
    pub fn rest_geometry(&self, betas: &[f64], side: Side) -> RestGeometry {
        let vertex = |v: usize| {
            let mut p = self.v_template[v];
            for (b, d) in betas.iter().zip(&self.shapedirs[v]) {
                p += *d * *b;
            }
            p
        };
        let mut joints = [DVec3::ZERO; MANO_JOINTS];
        let mut cache: Vec<Option<DVec3>> = vec![None; self.v_template.len()];
        for &(j, v, w) in &self.j_regressor {
            let p = *cache[v].get_or_insert_with(|| vertex(v));
            joints[j] += p * w;
        }
        let tips = match side {
            Side::Right => RIGHT_TIPS,
            Side::Left => LEFT_TIPS,
        }
        .map(vertex);
        let m = |p: DVec3| match side {
            Side::Right => p,
            Side::Left => MIRROR * p,
        };
        RestGeometry {
            joints: joints.map(m),
            tips: tips.map(m),
        }
    }
}
