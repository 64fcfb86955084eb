//! `satdata retarget` end to end: trajectories (CSV, Parquet, summary) from the committed Quest samples, a
//! valid bimanual dataset through the pipeline, determinism, and bad inputs failing alone.

mod common;

use std::fs::File;
use std::path::Path;

use parquet::file::reader::{FileReader, SerializedFileReader};
use satdata::codebook::Codebook;

fn quest(name: &str) -> String {
    common::root()
        .join("samples/quest")
        .join(name)
        .to_string_lossy()
        .to_string()
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["--json", "retarget"];
    all.extend_from_slice(args);
    let text = common::ok(&common::satdata(&all));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn retarget_writes_trajectories_and_a_valid_bimanual_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("traj");
    let ds = dir.path().join("ds");
    let s = run_json(&[
        &quest("bimanual_pick.xrhands"),
        &quest("bimanual_wave_streamer.log"),
        "--out",
        out.to_str().unwrap(),
        "--dataset",
        ds.to_str().unwrap(),
        "--joint-order",
        "sdk",
    ]);
    let t = s["trajectories"].as_array().unwrap();
    assert_eq!(t.len(), 4);
    let counts: Vec<(String, u64, u64)> = t
        .iter()
        .map(|x| {
            (
                x["hand"].as_str().unwrap().to_string(),
                x["frames"].as_u64().unwrap(),
                x["frames_invalid"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        counts,
        vec![
            ("left".into(), 57, 3),
            ("right".into(), 47, 13),
            ("left".into(), 60, 0),
            ("right".into(), 55, 0)
        ]
    );
    for x in t {
        let r = &x["residual_mm"];
        let (mean, p95, max) = (
            r["mean"].as_f64().unwrap(),
            r["p95"].as_f64().unwrap(),
            r["max"].as_f64().unwrap(),
        );
        assert!(mean > 0.0 && mean <= p95 && p95 <= max && max < 25.0, "{r}");
        assert_eq!(x["method"], "vector");
    }
    assert_eq!(s["frames"], 57 + 47 + 60 + 55);
    assert!(s["failed"].as_array().unwrap().is_empty());

    // CSV: time, the xHand joints in SDK order, then the per-frame diagnostics.
    let cb = Codebook::builtin().unwrap();
    let xr = cb.embodiment("xhand_right").unwrap();
    let csv = std::fs::read_to_string(out.join("bimanual_pick.right.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut expect = vec!["time_s"];
    expect.extend(xr.joints.iter().map(|j| j.name.as_str()));
    expect.extend(["objective", "residual_mm", "residual_max_mm", "iterations"]);
    assert_eq!(header, expect);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 47);
    for row in &rows {
        for (j, joint) in xr.joints.iter().enumerate() {
            let v = row[1 + j];
            assert!(v >= joint.lower && v <= joint.upper, "{} = {v}", joint.name);
        }
    }
    // The right hand's frames skip the tracking gap (frames 30-41) and the bad frame 50.
    assert!((rows[30][0] - 42.0 / 30.0).abs() < 1e-9);

    // Parquet: same rows, joints as float64 columns, the description in the schema metadata.
    let f = File::open(out.join("bimanual_pick.right.parquet")).unwrap();
    let reader = SerializedFileReader::new(f).unwrap();
    let meta = reader.metadata();
    assert_eq!(meta.file_metadata().num_rows(), 47);
    let schema = meta.file_metadata().schema_descr();
    let names: Vec<String> = schema
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    assert_eq!(names, expect);
    let kv = meta.file_metadata().key_value_metadata().unwrap();
    let arrow_schema = kv.iter().find(|k| k.key == "ARROW:schema");
    assert!(arrow_schema.is_some());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["trajectories"].as_array().unwrap().len(), 4);
    assert_eq!(summary["written"].as_array().unwrap().len(), 8);

    // Dataset: one bimanual xHand episode per file; the 0.4 s gap of the right hand splits one.
    let d = &s["dataset"];
    assert_eq!(d["episodes"], 2);
    assert!(d["gaps"].as_u64().unwrap() >= 1);
    assert!(d["skipped"].as_array().unwrap().is_empty());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ds.join("manifest.json")).unwrap()).unwrap();
    let text = manifest.to_string();
    assert!(text.contains("xhand_bimanual"), "{text}");
    common::assert_valid(&ds);
}

#[test]
fn retarget_output_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = Vec::new();
    for k in 0..2 {
        let out = dir.path().join(format!("o{k}"));
        let ds = dir.path().join(format!("d{k}"));
        run_json(&[
            &quest("bimanual_pick.xrhands"),
            &quest("xhand_right_keypoints.npy"),
            "--out",
            out.to_str().unwrap(),
            "--dataset",
            ds.to_str().unwrap(),
        ]);
        // summary.json names the output files, which differ between the two runs by directory.
        let summary = std::fs::read_to_string(out.join("summary.json"))
            .unwrap()
            .replace(out.to_str().unwrap(), "OUT")
            .replace(ds.to_str().unwrap(), "DS");
        let mut files: Vec<(String, Vec<u8>)> = common::tree(&out)
            .into_iter()
            .filter(|(n, _)| n != "summary.json")
            .collect();
        files.push(("summary.json".into(), summary.into_bytes()));
        files.extend(common::tree(&ds.join("shards")));
        bytes.push(files);
    }
    assert_eq!(bytes[0].len(), 3 * 2 + 1 + 1);
    assert!(bytes[0] == bytes[1], "two runs wrote different files");
}

#[test]
fn bad_inputs_fail_alone_and_methods_and_hands_can_be_chosen() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.log");
    std::fs::write(&junk, "Right landmarks:, 1, 2\n").unwrap();
    let out = dir.path().join("o");
    let s = run_json(&[
        junk.to_str().unwrap(),
        &quest("bimanual_wave_streamer.log"),
        "--hand",
        "left",
        "--method",
        "dexpilot",
        "--out",
        out.to_str().unwrap(),
    ]);
    let failed = s["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1);
    let e = failed[0]["error"].as_str().unwrap();
    assert!(
        failed[0]["input"].as_str().unwrap().ends_with("junk.log")
            && e.contains("line 1")
            && e.contains("expected 63"),
        "{e}"
    );
    let t = s["trajectories"].as_array().unwrap();
    assert_eq!(t.len(), 1);
    assert_eq!(
        (t[0]["hand"].as_str(), t[0]["method"].as_str()),
        (Some("left"), Some("dexpilot"))
    );
    assert!(Path::new(&out.join("bimanual_wave_streamer.left.csv")).exists());
    // --strict turns the failure into an error exit.
    let o = common::satdata(&[
        "-q",
        "retarget",
        junk.to_str().unwrap(),
        &quest("bimanual_wave_streamer.log"),
        "--strict",
    ]);
    assert!(!o.status.success());
    // Nothing retargetable at all fails.
    let o = common::satdata(&["-q", "retarget", junk.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("junk.log"));
}

#[test]
fn other_robots_retarget_the_mano_sample() {
    for robot in ["allegro", "shadow", "leap", "inspire", "ability", "svh"] {
        let s = run_json(&[&quest("xhand_right_keypoints.npy"), "--robot", robot]);
        let t = &s["trajectories"][0];
        assert_eq!(t["embodiment"], format!("{robot}_right"), "{s}");
        assert_eq!(t["frames"], 240);
    }
}

#[test]
fn parquet_trajectories_read_in_pyarrow() {
    let Some(py) = common::python_with(&["pyarrow"], "trajectory Parquet in pyarrow") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    run_json(&[
        &quest("xhand_right_keypoints.npy"),
        "--out",
        out.to_str().unwrap(),
    ]);
    let script = r#"
import json, sys, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
meta = json.loads(t.schema.metadata[b"satdata.retarget"])
assert t.num_rows == 240, t.num_rows
assert meta["embodiment"] == "xhand_right" and meta["hand"] == "right", meta
assert meta["sdk_joint_order"][0] == "right_hand_thumb_bend_joint", meta
assert t.column_names[1:13] == meta["joints"][:12], t.column_names
print("ok", t.num_rows)
"#;
    common::python_run(
        &py,
        script,
        &[out
            .join("xhand_right_keypoints.right.parquet")
            .to_str()
            .unwrap()],
    );
}

#[test]
fn an_input_without_times_is_skipped_with_the_flag_that_fixes_it() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("untimed.log");
    // The streamer sample with its `| t = ...` labels removed: the frame rate is unknown.
    let text = std::fs::read_to_string(quest("bimanual_wave_streamer.log")).unwrap();
    let untimed: String = text
        .lines()
        .map(|l| match (l.find(" | t = "), l.find(":,")) {
            (Some(a), Some(b)) if a < b => format!("{}{}\n", &l[..a], &l[b..]),
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&log, untimed).unwrap();
    let o = common::satdata(&["retarget", log.to_str().unwrap()]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).lines().next(),
        Some(
            format!(
                "satdata: skipped {}: {}: the log has no timestamps (labels without `| t = ...`): its sample rate must be given (pass --rate HZ)",
                log.display(),
                log.display()
            )
            .as_str()
        )
    );
    // With the rate it is retargeted.
    let o = common::satdata(&["-q", "retarget", log.to_str().unwrap(), "--rate", "30"]);
    common::ok(&o);
}
