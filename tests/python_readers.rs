//! Shards are readable as they are by pyarrow and polars, with the one-step recipes of
//! schemas/shard-v1.md, and give the same values as satdata's reader.

mod common;

use satdata::shard::view::decode_points;
use satdata::shard::{Dataset, SampleView};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};

#[test]
fn pyarrow_and_polars_read_the_same_values() {
    let Some(python) =
        common::python_with(&["pyarrow", "polars", "numpy"], "pyarrow/polars readers")
    else {
        return;
    };
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let src = SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec!["xhand_right".into(), "shadow_right".into()],
            episodes: 2,
            seconds: 2.0,
            cloud_points: 500,
            ..SyntheticOptions::default()
        },
        &cb,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut opts = common::small_options();
    opts.writer.max_shard_bytes = 100_000; // several shards
    let s = common::build(&[&src], dir.path(), &opts);
    assert!(s.shards > 1);

    // What satdata reads for a few rows.
    let ds = Dataset::open(dir.path()).unwrap();
    let mut ours = Vec::new();
    for r in ds.readers().unwrap() {
        for batch in r.batches(None, 10_000).unwrap() {
            let batch = batch.unwrap();
            let v = SampleView::new(&batch, r.path());
            let a = v.actions().unwrap();
            let f = v.tags("joint_function").unwrap();
            let p = v.binary("points").unwrap();
            let c = v.point_counts().unwrap();
            let emb = v.strings("embodiment").unwrap();
            let ins = v.strings("instruction").unwrap();
            for row in 0..v.rows() {
                let bytes = p.value(row);
                let frame1 = decode_points(&bytes[bytes.len() / 2..]);
                ours.push(serde_json::json!({
                    "embodiment": emb[row],
                    "instruction": ins[row],
                    "actions": a.row(row).iter().map(|x| f64::from(*x)).collect::<Vec<_>>(),
                    "actions_shape": [a.len_of(row), opts.chunk.horizon],
                    "function": f.row(row),
                    "points_frame1": frame1[..4].iter().flatten().map(|x| f64::from(*x)).collect::<Vec<_>>(),
                    "point_counts": c.row(row),
                }));
            }
        }
    }
    assert_eq!(ours.len() as u64, s.samples);
    let rows = [0usize, 7, 100, ours.len() - 1];
    let out = std::process::Command::new(python)
        .arg(common::root().join("tests/python/read_shards.py"))
        .arg(dir.path())
        .arg(rows.map(|r| r.to_string()).join(","))
        .output()
        .unwrap();
    let text = common::ok(&out);
    let got: serde_json::Value = serde_json::from_str(&text).unwrap();
    for reader in ["pyarrow", "polars"] {
        assert_eq!(got[reader]["rows"], s.samples, "{reader}");
        for (k, &row) in rows.iter().enumerate() {
            let theirs = &got[reader]["samples"][k];
            assert_eq!(theirs["sample_id"], row, "{reader}");
            for key in [
                "embodiment",
                "instruction",
                "actions",
                "actions_shape",
                "function",
                "points_frame1",
                "point_counts",
            ] {
                assert_eq!(
                    as_f32(&theirs[key]),
                    as_f32(&ours[row][key]),
                    "{reader} row {row} {key}"
                );
            }
        }
    }
}

/// Rounds every number to f32, so values printed by Python and by serde_json compare exactly.
fn as_f32(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Number(n) => serde_json::json!(n.as_f64().map(|x| x as f32)),
        serde_json::Value::Array(a) => serde_json::Value::Array(a.iter().map(as_f32).collect()),
        other => other.clone(),
    }
}
