//! The shard schema: parsed from `schemas/shard-v1.json` (the machine-readable definition) and turned into
//! an Arrow schema for given chunking parameters.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema, SchemaRef};
use serde::Deserialize;

use super::ShardError;

/// Format name stored in shard metadata and manifests.
pub const FORMAT: &str = "satdata-shard";
/// Current format version.
pub const FORMAT_VERSION: u32 = 1;
/// The machine-readable schema definition.
pub const SCHEMA_JSON: &str = include_str!("../../../schemas/shard-v1.json");

/// Chunking parameters that size the fixed-width columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, Deserialize)]
pub struct ShapeParams {
    /// Action horizon T.
    pub horizon: usize,
    /// Observation history T_o.
    pub obs_horizon: usize,
    /// Points per cloud N.
    pub points: usize,
}

/// One field of the schema definition.
#[derive(Debug, Clone, Deserialize)]
pub struct FieldDef {
    /// Column name.
    pub name: String,
    /// Type expression, e.g. `list<fixed_size_list<float32,T>>`.
    #[serde(rename = "type")]
    pub type_expr: String,
    /// Whether rows may be null.
    pub nullable: bool,
    /// Unit.
    pub unit: String,
    /// Meaning.
    pub description: String,
}

/// The parsed schema definition.
#[derive(Debug, Clone, Deserialize)]
pub struct SchemaDef {
    /// Format name.
    pub format: String,
    /// Format version.
    pub version: u32,
    /// Fields in column order.
    pub fields: Vec<FieldDef>,
}

impl SchemaDef {
    /// The built-in definition.
    pub fn builtin() -> SchemaDef {
        serde_json::from_str(SCHEMA_JSON)
            .expect("schemas/shard-v1.json is valid (checked by tests)")
    }

    /// The Arrow schema for these parameters, with format metadata.
    pub fn arrow_schema(&self, params: &ShapeParams) -> Result<SchemaRef, ShardError> {
        let fields = self
            .fields
            .iter()
            .map(|f| {
                let dt = parse_type(&f.type_expr, params).map_err(|source| ShardError::Schema {
                    field: f.name.clone(),
                    source,
                })?;
                Ok(Field::new(&f.name, dt, f.nullable))
            })
            .collect::<Result<Vec<_>, ShardError>>()?;
        let metadata: HashMap<String, String> = [
            ("satdata.format", self.format.clone()),
            ("satdata.version", self.version.to_string()),
            ("satdata.T", params.horizon.to_string()),
            ("satdata.T_o", params.obs_horizon.to_string()),
            ("satdata.N", params.points.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        Ok(Arc::new(Schema::new_with_metadata(fields, metadata)))
    }
}

/// Why a type expression of the schema definition (`list<fixed_size_list<float32,T>>`) does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TypeExprError {
    /// A `<` without its closing `>`.
    #[error("unbalanced `<` in type `{0}`")]
    Unbalanced(String),
    /// Not one of the known type names, or a known name with the wrong arguments.
    #[error("unknown type `{0}`")]
    UnknownType(String),
    /// A two-argument type (`fixed_size_list`, `dictionary`) with one argument.
    #[error("expected two type arguments in `{0}`")]
    TwoArguments(String),
    /// A size term that is neither an integer nor `T`, `T_o` or `N`.
    #[error("unknown size term `{term}` in `{expr}`")]
    UnknownSizeTerm {
        /// The term.
        term: String,
        /// The whole size expression.
        expr: String,
    },
    /// The product overflows 64 bits.
    #[error("size `{0}` overflows")]
    Overflow(String),
    /// The product does not fit an Arrow fixed size (i32).
    #[error("size `{expr}` = {value} is too large for an Arrow fixed size")]
    TooLarge {
        /// The size expression.
        expr: String,
        /// Its value.
        value: i64,
    },
}

/// Parses a type expression of the definition file.
fn parse_type(expr: &str, p: &ShapeParams) -> Result<DataType, TypeExprError> {
    let s = expr.replace(' ', "");
    let (head, args) = match s.find('<') {
        Some(i) if s.ends_with('>') => (&s[..i], Some(&s[i + 1..s.len() - 1])),
        Some(_) => return Err(TypeExprError::Unbalanced(expr.to_string())),
        None => (s.as_str(), None),
    };
    let item = |dt: DataType| Arc::new(Field::new("item", dt, false));
    Ok(match (head, args) {
        ("bool", None) => DataType::Boolean,
        ("uint8", None) => DataType::UInt8,
        ("uint16", None) => DataType::UInt16,
        ("uint32", None) => DataType::UInt32,
        ("uint64", None) => DataType::UInt64,
        ("int32", None) => DataType::Int32,
        ("float32", None) => DataType::Float32,
        ("float64", None) => DataType::Float64,
        ("utf8", None) => DataType::Utf8,
        ("list", Some(a)) => DataType::List(item(parse_type(a, p)?)),
        ("fixed_size_list", Some(a)) => {
            let (inner, size) = split_last_arg(a)?;
            DataType::FixedSizeList(item(parse_type(inner, p)?), size_expr(size, p)?)
        }
        ("fixed_size_binary", Some(a)) => DataType::FixedSizeBinary(size_expr(a, p)?),
        ("dictionary", Some(a)) => {
            let (k, v) = split_last_arg(a)?;
            DataType::Dictionary(Box::new(parse_type(k, p)?), Box::new(parse_type(v, p)?))
        }
        _ => return Err(TypeExprError::UnknownType(expr.to_string())),
    })
}

/// Splits `a,b` at the last top-level comma.
fn split_last_arg(a: &str) -> Result<(&str, &str), TypeExprError> {
    let mut depth = 0i32;
    let mut at = None;
    for (i, c) in a.char_indices() {
        match c {
            '<' => depth += 1,
            '>' => depth -= 1,
            ',' if depth == 0 => at = Some(i),
            _ => {}
        }
    }
    at.map(|i| (&a[..i], &a[i + 1..]))
        .ok_or_else(|| TypeExprError::TwoArguments(a.to_string()))
}

/// Evaluates a product of integers and parameters, e.g. `T_o*N*12`.
fn size_expr(e: &str, p: &ShapeParams) -> Result<i32, TypeExprError> {
    let mut v: i64 = 1;
    for term in e.split('*') {
        let t: i64 = match term {
            "T" => p.horizon as i64,
            "T_o" => p.obs_horizon as i64,
            "N" => p.points as i64,
            n => n.parse().map_err(|_| TypeExprError::UnknownSizeTerm {
                term: n.to_string(),
                expr: e.to_string(),
            })?,
        };
        v = v
            .checked_mul(t)
            .ok_or_else(|| TypeExprError::Overflow(e.to_string()))?;
    }
    i32::try_from(v).map_err(|_| TypeExprError::TooLarge {
        expr: e.to_string(),
        value: v,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_nested_types_with_parameters() {
        let p = ShapeParams {
            horizon: 16,
            obs_horizon: 2,
            points: 1024,
        };
        assert_eq!(
            parse_type("list<fixed_size_list<float32,T>>", &p).unwrap(),
            DataType::List(Arc::new(Field::new(
                "item",
                DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, false)), 16),
                false
            )))
        );
        assert_eq!(
            parse_type("fixed_size_binary<T_o*N*12>", &p).unwrap(),
            DataType::FixedSizeBinary(2 * 1024 * 12)
        );
        assert!(parse_type("fixed_size_binary<Q>", &p).is_err());
        assert!(parse_type("float16", &p).is_err());
        let s = SchemaDef::builtin().arrow_schema(&p).unwrap();
        assert_eq!(s.fields().len(), SchemaDef::builtin().fields.len());
        assert_eq!(s.metadata()["satdata.T"], "16");
    }
}
