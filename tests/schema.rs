//! The writer's Arrow schema is the one `schemas/shard-v1.json` defines, and the human description
//! `schemas/shard-v1.md` covers every field.

mod common;

use arrow_schema::DataType;
use satdata::shard::ShardReader;
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};

/// Writes an Arrow type in the definition file's notation, with T, T_o and N substituted.
fn notation(dt: &DataType) -> String {
    match dt {
        DataType::Boolean => "bool".into(),
        DataType::UInt8 => "uint8".into(),
        DataType::UInt16 => "uint16".into(),
        DataType::UInt32 => "uint32".into(),
        DataType::UInt64 => "uint64".into(),
        DataType::Int32 => "int32".into(),
        DataType::Float32 => "float32".into(),
        DataType::Float64 => "float64".into(),
        DataType::Utf8 => "utf8".into(),
        DataType::List(f) => {
            assert_eq!(f.name(), "item");
            assert!(!f.is_nullable(), "list items are not nullable");
            format!("list<{}>", notation(f.data_type()))
        }
        DataType::FixedSizeList(f, n) => {
            assert!(!f.is_nullable());
            format!("fixed_size_list<{},{n}>", notation(f.data_type()))
        }
        DataType::FixedSizeBinary(n) => format!("fixed_size_binary<{n}>"),
        DataType::Dictionary(k, v) => format!("dictionary<{},{}>", notation(k), notation(v)),
        other => panic!("unexpected type {other}"),
    }
}

fn substitute(expr: &str, t: usize, t_o: usize, n: usize) -> String {
    // Evaluate products like T_o*N*12 inside <...>.
    let expr = expr.replace(' ', "");
    let mut out = String::new();
    let mut token = String::new();
    let flush = |token: &mut String, out: &mut String| {
        if token.is_empty() {
            return;
        }
        let is_size = token
            .split('*')
            .all(|p| matches!(p, "T" | "T_o" | "N") || p.parse::<usize>().is_ok());
        if is_size {
            let v: usize = token
                .split('*')
                .map(|p| match p {
                    "T" => t,
                    "T_o" => t_o,
                    "N" => n,
                    x => x.parse().unwrap(),
                })
                .product();
            out.push_str(&v.to_string());
        } else {
            out.push_str(token);
        }
        token.clear();
    };
    for c in expr.chars() {
        if matches!(c, '<' | '>' | ',') {
            flush(&mut token, &mut out);
            out.push(c);
        } else {
            token.push(c);
        }
    }
    flush(&mut token, &mut out);
    out
}

#[test]
fn written_shards_have_exactly_the_schema_of_the_definition_file() {
    let def: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(common::root().join("schemas/shard-v1.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(def["format"], "satdata-shard");
    assert_eq!(def["version"], 1);
    let fields = def["fields"].as_array().unwrap();

    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let src = SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec!["allegro_right".into()],
            episodes: 1,
            seconds: 1.0,
            ..SyntheticOptions::default()
        },
        &cb,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut opts = common::small_options();
    opts.chunk.horizon = 5;
    opts.chunk.max_pad = 4;
    opts.chunk.obs_horizon = 3;
    opts.clouds.points = 64;
    common::build(&[&src], dir.path(), &opts);
    let reader = ShardReader::open(&dir.path().join("shards/shard-00000.parquet")).unwrap();
    let schema = reader.schema();
    assert_eq!(schema.fields().len(), fields.len());
    for (f, d) in schema.fields().iter().zip(fields) {
        assert_eq!(f.name(), d["name"].as_str().unwrap());
        assert_eq!(
            f.is_nullable(),
            d["nullable"].as_bool().unwrap(),
            "{}",
            f.name()
        );
        assert_eq!(
            notation(f.data_type()),
            substitute(d["type"].as_str().unwrap(), 5, 3, 64),
            "column {}",
            f.name()
        );
        assert!(!d["description"].as_str().unwrap().is_empty());
    }
    assert_eq!(schema.metadata()["satdata.T"], "5");
    assert_eq!(schema.metadata()["satdata.T_o"], "3");
    assert_eq!(schema.metadata()["satdata.N"], "64");

    // The human description documents every field.
    let md = std::fs::read_to_string(common::root().join("schemas/shard-v1.md")).unwrap();
    for d in fields {
        let name = d["name"].as_str().unwrap();
        assert!(
            md.contains(&format!("`{name}`")),
            "schemas/shard-v1.md does not describe `{name}`"
        );
    }
}
