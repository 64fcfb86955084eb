//! `satdata ingest lerobot` (v3.0 and v2.1) and `satdata export lerobot`.
//!
//! Truth from outside satdata: the real LeRobot v3.0 dataset in `../shared/conformance/lerobot_v3_record-test`
//! (SO-101 arm), read by pyarrow and converted by this test's own arithmetic; a v2.1 layout written by
//! pyarrow from the documented spec (LeRobot `docs/source/porting_datasets_v3.mdx` and the v2.1 `info.json`
//! keys: one `episode_{i:06d}.parquet` per episode, `meta/episodes.jsonl`, `meta/tasks.jsonl`).

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use satdata::shard::{Dataset, SampleView};

/// The SO-101 follower arm as a user embodiment file (not in the built-in codebook). Joint names and order
/// from the dataset's info.json; tags chosen for the test.
const SO101: &str = r#"
id = 901
name = "so101_test"
display_name = "SO-101 follower (test)"
kind = "arm"
side = "none"
vendor = "TheRobotStudio / Hugging Face"
facts = "LeRobot so101_follower: motor names and order of the record-test dataset"
joints = [
  { name = "shoulder_pan", function = "arm_shoulder", rotation = "abduction_adduction", lower = -3.5, upper = 3.5 },
  { name = "shoulder_lift", function = "arm_shoulder", rotation = "flexion_extension", lower = -3.5, upper = 3.5 },
  { name = "elbow_flex", function = "arm_elbow", rotation = "flexion_extension", lower = -3.5, upper = 3.5 },
  { name = "wrist_flex", function = "wrist", rotation = "flexion_extension", lower = -3.5, upper = 3.5 },
  { name = "wrist_roll", function = "wrist", rotation = "pronation_supination", lower = -3.5, upper = 3.5 },
  { name = "gripper", function = "fingerA_MCP", rotation = "flexion_extension", lower = -3.5, upper = 3.5 },
]
"#;

/// Degrees to radians for the arm; the gripper by index with its own scale; a sign and an offset.
const MAPPING: &str = r#"
embodiment = "so101_test"
embodiment_dir = "emb"
scale = 0.017453292519943295
map = [
  { name = "shoulder_pan.pos", joint = "shoulder_pan" },
  { name = "shoulder_lift.pos", joint = "shoulder_lift" },
  { name = "elbow_flex.pos", joint = "elbow_flex", offset = 0.1 },
  { name = "wrist_flex.pos", joint = "wrist_flex" },
  { name = "wrist_roll.pos", joint = "wrist_roll", sign = -1 },
  { index = 5, joint = "gripper", scale = 0.01 },
]
"#;

/// The same conversion as MAPPING, written independently in Python over pyarrow's reading of the data.
const EXPECTED_PY: &str = r#"
import json, math, sys, glob
import pyarrow.parquet as pq
root, out = sys.argv[1], sys.argv[2]
def conv(v):
    d = math.pi / 180.0
    return [v[0] * d, v[1] * d, v[2] * d + 0.1, v[3] * d, -v[4] * d, v[5] * 0.01]
eps = {}
for f in sorted(glob.glob(root + "/data/*/*.parquet")):
    t = pq.read_table(f).to_pylist()
    for r in t:
        e = eps.setdefault(str(r["episode_index"]), {})
        e[r["frame_index"]] = (conv(r["observation.state"]), conv(r["action"]), r["task_index"])
tasks = pq.read_table(root + "/meta/tasks.parquet").to_pandas()
names = {int(i): str(t) for t, i in zip(tasks.index, tasks["task_index"])}
res = {}
for k, e in eps.items():
    frames = sorted(e)
    res[k] = {"state": [e[f][0] for f in frames], "action": [e[f][1] for f in frames],
              "task": names[e[frames[0]][2]]}
json.dump(res, open(out, "w"))
"#;

/// (state rows, first action rows, instruction) per episode id, keyed by anchor frame.
type Rows = BTreeMap<String, (BTreeMap<u32, (Vec<f32>, Vec<f32>)>, Option<String>)>;

fn read_dataset(dir: &Path) -> Rows {
    let ds = Dataset::open(dir).expect("open dataset");
    let t = ds.manifest.params.horizon;
    let mut out: Rows = BTreeMap::new();
    for r in ds.readers().expect("readers") {
        for b in r.batches(None, 1024).expect("batches") {
            let b = b.expect("batch");
            let view = SampleView::new(&b, r.path());
            for s in view.samples().expect("samples") {
                let d = s.state.len();
                let first: Vec<f32> = (0..d).map(|j| s.actions[j * t]).collect();
                let e = out.entry(s.episode_id.to_string()).or_default();
                e.0.insert(s.start_frame, (s.state.clone(), first));
                e.1 = s.instruction.as_deref().map(str::to_string);
            }
        }
    }
    out
}

fn write_mapping(dir: &Path, mapping: &str) -> std::path::PathBuf {
    std::fs::create_dir_all(dir.join("emb")).unwrap();
    std::fs::write(dir.join("emb/so101_test.toml"), SO101).unwrap();
    let p = dir.join("so101.toml");
    std::fs::write(&p, mapping).unwrap();
    p
}

fn close(a: f32, b: f64) -> bool {
    (a as f64 - b).abs() <= 1e-6 * (1.0 + b.abs())
}

/// Compares every anchor of every episode with the expected rows (Python's conversion).
fn check_against(rows: &Rows, expected: &serde_json::Value, prefix: &str) -> usize {
    let mut checked = 0;
    let exp = expected.as_object().unwrap();
    assert_eq!(rows.len(), exp.len(), "episodes: {:?}", rows.keys());
    for (k, e) in exp {
        let id = format!("{prefix}/ep{:06}", k.parse::<u32>().unwrap());
        let (anchors, instruction) = rows.get(&id).unwrap_or_else(|| panic!("no episode {id}"));
        assert_eq!(instruction.as_deref(), e["task"].as_str(), "{id}");
        let state = e["state"].as_array().unwrap();
        let action = e["action"].as_array().unwrap();
        // With recorded actions every frame is an anchor.
        assert_eq!(anchors.len(), state.len(), "{id}: anchors");
        for (&f, (s, a)) in anchors {
            let es = state[f as usize].as_array().unwrap();
            let ea = action[f as usize].as_array().unwrap();
            for j in 0..6 {
                let (x, y) = (s[j], es[j].as_f64().unwrap());
                assert!(close(x, y), "{id} frame {f} joint {j}: state {x} vs {y}");
                let (x, y) = (a[j], ea[j].as_f64().unwrap());
                assert!(close(x, y), "{id} frame {f} joint {j}: action {x} vs {y}");
            }
            checked += 1;
        }
    }
    checked
}

fn python_expected(py: &Path, root: &Path, tmp: &Path) -> serde_json::Value {
    let script = tmp.join("expected.py");
    std::fs::write(&script, EXPECTED_PY).unwrap();
    let out = tmp.join("expected.json");
    let o = Command::new(py)
        .arg(&script)
        .arg(root)
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

#[test]
fn real_v3_sample_matches_pyarrow() {
    let Some(root) = common::shared_path(
        "conformance/lerobot_v3_record-test",
        "real_v3_sample_matches_pyarrow",
    ) else {
        return;
    };
    let Some(py) = common::python_with(&["pyarrow", "pandas"], "real_v3_sample_matches_pyarrow")
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let mapping = write_mapping(tmp.path(), MAPPING);
    let out = tmp.path().join("ds");
    let o = common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        root.to_str().unwrap(),
        "-m",
        mapping.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "16",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(summary["episodes"], 4, "{summary}");
    assert_eq!(summary["frames"], 1492, "{summary}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.is_empty() || !stderr.contains("skipped"), "{stderr}");
    let expected = python_expected(&py, &root, tmp.path());
    let rows = read_dataset(&out);
    let n = check_against(&rows, &expected, "lerobot_v3_record-test");
    assert_eq!(n, 1492);
    // Text mode tells that the videos were left out.
    let o = common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        root.to_str().unwrap(),
        "-m",
        mapping.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--overwrite",
        "-T",
        "4",
        "-N",
        "16",
    ]);
    common::ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("not decoded") && stderr.contains("observation.images.front"),
        "{stderr}"
    );
}

/// Writes a v2.1 dataset as the spec lays it out: per-episode files under chunk-000, `Sequence` HF
/// metadata, list<float> state/action columns, JSON-lines episodes and tasks.
const V21_PY: &str = r#"
import json, os, sys, math
import pyarrow as pa, pyarrow.parquet as pq
root = sys.argv[1]
os.makedirs(root + "/meta", exist_ok=True)
os.makedirs(root + "/data/chunk-000", exist_ok=True)
names = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos", "gripper.pos"]
feat = lambda n: {"dtype": "float32", "shape": [6], "names": {"motors": names}}
info = {"codebase_version": "v2.1", "robot_type": "so101_follower", "total_episodes": 2, "total_frames": 0,
        "total_tasks": 2, "total_videos": 0, "total_chunks": 1, "chunks_size": 1000, "fps": 30,
        "splits": {"train": "0:2"},
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": {"observation.state": feat(0), "action": feat(0),
                     "timestamp": {"dtype": "float32", "shape": [1], "names": None},
                     "frame_index": {"dtype": "int64", "shape": [1], "names": None},
                     "episode_index": {"dtype": "int64", "shape": [1], "names": None},
                     "index": {"dtype": "int64", "shape": [1], "names": None},
                     "task_index": {"dtype": "int64", "shape": [1], "names": None}}}
tasks = ["fold the towel", "open the drawer"]
hf = {"info": {"features": {
    "observation.state": {"feature": {"dtype": "float32", "_type": "Value"}, "length": 6, "_type": "Sequence"},
    "action": {"feature": {"dtype": "float32", "_type": "Value"}, "length": 6, "_type": "Sequence"},
    "timestamp": {"dtype": "float32", "_type": "Value"}, "frame_index": {"dtype": "int64", "_type": "Value"},
    "episode_index": {"dtype": "int64", "_type": "Value"}, "index": {"dtype": "int64", "_type": "Value"},
    "task_index": {"dtype": "int64", "_type": "Value"}}}}
index = 0
with open(root + "/meta/episodes.jsonl", "w") as ep, open(root + "/meta/tasks.jsonl", "w") as tk:
    for i, t in enumerate(tasks):
        tk.write(json.dumps({"task_index": i, "task": t}) + "\n")
    for e, n in enumerate([40, 25]):
        st = [[20.0 * math.sin(0.1 * k + j + e) for j in range(6)] for k in range(n)]
        ac = [[v + 1.5 for v in r] for r in st]
        cols = {
            "observation.state": pa.array(st, pa.list_(pa.float32())),
            "action": pa.array(ac, pa.list_(pa.float32())),
            "timestamp": pa.array([k / 30.0 for k in range(n)], pa.float32()),
            "frame_index": pa.array(range(n), pa.int64()),
            "episode_index": pa.array([e] * n, pa.int64()),
            "index": pa.array(range(index, index + n), pa.int64()),
            "task_index": pa.array([e] * n, pa.int64()),
        }
        index += n
        t = pa.table(cols).replace_schema_metadata({"huggingface": json.dumps(hf)})
        pq.write_table(t, root + "/data/chunk-000/episode_%06d.parquet" % e, compression="snappy")
        ep.write(json.dumps({"episode_index": e, "tasks": [tasks[e]], "length": n}) + "\n")
info["total_frames"] = index
json.dump(info, open(root + "/meta/info.json", "w"), indent=2)
"#;

/// pyarrow writes `episode_index` files that the expected-values script reads with the v3 tasks file;
/// for v2.1 the tasks come from tasks.jsonl.
const EXPECTED_V21_PY: &str = r#"
import json, math, sys, glob
import pyarrow.parquet as pq
root, out = sys.argv[1], sys.argv[2]
def conv(v):
    d = math.pi / 180.0
    return [v[0] * d, v[1] * d, v[2] * d + 0.1, v[3] * d, -v[4] * d, v[5] * 0.01]
tasks = {}
for l in open(root + "/meta/tasks.jsonl"):
    r = json.loads(l); tasks[r["task_index"]] = r["task"]
res = {}
for f in sorted(glob.glob(root + "/data/chunk-000/*.parquet")):
    t = pq.read_table(f).to_pylist()
    e = str(t[0]["episode_index"])
    res[e] = {"state": [conv(r["observation.state"]) for r in t], "action": [conv(r["action"]) for r in t],
              "task": tasks[t[0]["task_index"]]}
json.dump(res, open(out, "w"))
"#;

fn run_py(py: &Path, script: &str, args: &[&Path], tmp: &Path) {
    let p = tmp.join("script.py");
    std::fs::write(&p, script).unwrap();
    let o = Command::new(py).arg(&p).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn v21_layout_from_the_spec() {
    let Some(py) = common::python_with(&["pyarrow"], "v21_layout_from_the_spec") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("v21set");
    run_py(&py, V21_PY, &[&root], tmp.path());
    let mapping = write_mapping(tmp.path(), MAPPING);
    let out = tmp.path().join("ds");
    let o = common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        root.to_str().unwrap(),
        "-m",
        mapping.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-T",
        "4",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(summary["episodes"], 2, "{summary}");
    let exp_path = tmp.path().join("expected.json");
    run_py(&py, EXPECTED_V21_PY, &[&root, &exp_path], tmp.path());
    let expected: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&exp_path).unwrap()).unwrap();
    assert_eq!(check_against(&read_dataset(&out), &expected, "v21set"), 65);

    // A damaged data file fails its episode alone, naming the file.
    std::fs::write(
        root.join("data/chunk-000/episode_000001.parquet"),
        b"PAR1garbage",
    )
    .unwrap();
    let o = common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        root.to_str().unwrap(),
        "-m",
        mapping.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--overwrite",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(summary["episodes"], 1, "{summary}");
    let reason = summary["skipped"][0]["reason"].as_str().unwrap();
    assert!(reason.contains("episode_000001.parquet"), "{reason}");

    // A mapped name the feature lacks is an error naming info.json and the element.
    let bad = write_mapping(
        tmp.path(),
        &MAPPING.replace("wrist_flex.pos", "wrist_bend.pos"),
    );
    let o = common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        root.to_str().unwrap(),
        "-m",
        bad.to_str().unwrap(),
        "--out",
        tmp.path().join("ds2").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("info.json") && e.contains("wrist_bend.pos") && e.contains("observation.state"),
        "{e}"
    );
}

/// LeRobot's schema rules, checked with pyarrow, pandas and numpy on an export, and against the real v3.0
/// sample's own files where it is present (same column types for the columns both have).
const CHECK_EXPORT_PY: &str = r#"
import json, sys, glob
import numpy as np, pyarrow as pa, pyarrow.parquet as pq, pandas as pd
out, real = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else None)
info = json.load(open(out + "/meta/info.json"))
assert info["codebase_version"] == "v3.0", info
files = sorted(glob.glob(out + "/data/chunk-*/file-*.parquet"))
t = pa.concat_tables([pq.read_table(f) for f in files])
schema = pq.read_schema(files[0])
hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
assert set(info["features"]) == set(t.column_names), (info["features"].keys(), t.column_names)
dtypes = {"float32": pa.float32(), "int64": pa.int64(), "uint8": pa.uint8()}
for k, f in info["features"].items():
    typ = schema.field(k).type
    if f["shape"] == [1]:
        assert typ == dtypes[f["dtype"]], (k, typ)
        assert hf[k] == {"dtype": f["dtype"], "_type": "Value"}, (k, hf[k])
    else:
        assert pa.types.is_fixed_size_list(typ) and typ.list_size == f["shape"][0], (k, typ)
        assert typ.value_type == dtypes[f["dtype"]], (k, typ)
        assert hf[k] == {"feature": {"dtype": f["dtype"], "_type": "Value"}, "length": f["shape"][0], "_type": "List"}, (k, hf[k])
n = t.num_rows
assert n == info["total_frames"], (n, info["total_frames"])
assert t["index"].to_pylist() == list(range(n))
fi = np.array(t["frame_index"].to_pylist()); ts = np.array(t["timestamp"].to_pylist())
assert np.allclose(ts, (fi / info["fps"]).astype(np.float32), atol=1e-6)
ep = pq.read_table(out + "/meta/episodes/chunk-000/file-000.parquet")
assert ep.num_rows == info["total_episodes"]
lo, hi, ln = ep["dataset_from_index"].to_pylist(), ep["dataset_to_index"].to_pylist(), ep["length"].to_pylist()
assert lo[0] == 0 and hi[-1] == n and all(a == b for a, b in zip(hi[:-1], lo[1:])) and [b - a for a, b in zip(lo, hi)] == ln
epi = np.array(t["episode_index"].to_pylist())
for e in range(ep.num_rows):
    assert (epi[lo[e]:hi[e]] == e).all()
tasks = pd.read_parquet(out + "/meta/tasks.parquet")
names = list(tasks.index)
ti = t["task_index"].to_pylist()
for e in range(ep.num_rows):
    assert ep["tasks"][e].as_py() == [names[tasks["task_index"].tolist().index(ti[lo[e]])]]
stats = json.load(open(out + "/meta/stats.json"))
for k in ["observation.state", "action", "timestamp", "frame_index", "index"]:
    col = t[k].to_pylist()
    a = np.array(col, dtype=np.float64).reshape(n, -1)
    s = stats[k]
    assert np.allclose(s["min"], a.min(0)) and np.allclose(s["max"], a.max(0)), k
    assert np.allclose(s["mean"], a.mean(0), rtol=1e-9, atol=1e-9) and np.allclose(s["std"], a.std(0), rtol=1e-6, atol=1e-9), k
    assert s["count"] == [n], k
    for q in [1, 10, 50, 90, 99]:
        assert np.allclose(s["q%02d" % q], np.quantile(a, q / 100.0, axis=0), rtol=1e-9, atol=1e-9), (k, q)
names_state = info["features"]["observation.state"]["names"]
res = {"rows": n, "episodes": ep.num_rows, "names": names_state,
       "has_cloud": "observation.pointcloud" in t.column_names}
if real:
    rs = pq.read_schema(glob.glob(real + "/data/chunk-000/*.parquet")[0])
    for c in ["timestamp", "frame_index", "episode_index", "index", "task_index"]:
        assert rs.field(c).type == schema.field(c).type, c
    assert str(rs.field("action").type).split("[")[0] == str(schema.field("action").type).split("[")[0]
    re_ = pq.read_schema(real + "/meta/episodes/chunk-000/file-000.parquet")
    es = pq.read_schema(out + "/meta/episodes/chunk-000/file-000.parquet")
    common = [c for c in re_.names if not c.startswith("videos/") and "images" not in c and c in es.names]
    assert len(common) >= 27, common
    for c in common:
        assert re_.field(c).type == es.field(c).type, (c, re_.field(c).type, es.field(c).type)
    rt = pq.read_schema(real + "/meta/tasks.parquet"); ot = pq.read_schema(out + "/meta/tasks.parquet")
    assert rt.names == ot.names and rt.types == ot.types
    rp = json.loads(rt.metadata[b"pandas"]); op = json.loads(ot.metadata[b"pandas"])
    assert rp["index_columns"] == op["index_columns"] and rp["columns"] == op["columns"]
    res["real_columns_compared"] = len(common)
print(json.dumps(res))
"#;

/// Anchor frame -> (state, first action, the anchor frame's cloud) per episode, in dataset order.
type Frames = BTreeMap<u32, (Vec<f32>, Vec<f32>, Option<Vec<[f32; 3]>>)>;

fn episodes_in_order(dir: &Path) -> Vec<(String, Frames)> {
    let ds = Dataset::open(dir).expect("open dataset");
    let t = ds.manifest.params.horizon;
    let mut out: Vec<(String, Frames)> = Vec::new();
    for r in ds.readers().expect("readers") {
        for b in r.batches(None, 1024).expect("batches") {
            let b = b.expect("batch");
            for s in SampleView::new(&b, r.path()).samples().expect("samples") {
                let d = s.state.len();
                let first: Vec<f32> = (0..d).map(|j| s.actions[j * t]).collect();
                if out.last().is_none_or(|(id, _)| **id != *s.episode_id) {
                    out.push((s.episode_id.to_string(), BTreeMap::new()));
                }
                let cloud = s
                    .clouds
                    .as_ref()
                    .and_then(|c| c.last().cloned().flatten())
                    .map(|c| c.xyz[..c.count].to_vec());
                if let Some(last) = out.last_mut() {
                    last.1
                        .insert(s.start_frame, (s.state.clone(), first, cloud));
                }
            }
        }
    }
    out
}

#[test]
fn export_follows_lerobot_rules_and_round_trips() {
    let Some(py) = common::python_with(&["pyarrow", "pandas", "numpy"], "export_lerobot") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    common::ok(&common::satdata(&[
        "ingest",
        "synthetic",
        "-e",
        "xhand_right",
        "--episodes",
        "3",
        "--seconds",
        "2",
        "--out",
        a.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "32",
        "--quiet",
    ]));
    let l = tmp.path().join("lerobot_export");
    let o = common::satdata(&[
        "export",
        "lerobot",
        a.to_str().unwrap(),
        "--out",
        l.to_str().unwrap(),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(summary["episodes"], 3, "{summary}");
    assert_eq!(summary["points"], 32, "{summary}");
    // Deterministic: a second export is byte-identical.
    let l2 = tmp.path().join("lerobot_export2");
    common::ok(&common::satdata(&[
        "export",
        "lerobot",
        a.to_str().unwrap(),
        "--out",
        l2.to_str().unwrap(),
        "--quiet",
    ]));
    assert_eq!(common::tree(&l), common::tree(&l2));
    // An existing export is not replaced without --overwrite; with it, it is.
    let o = common::satdata(&[
        "export",
        "lerobot",
        a.to_str().unwrap(),
        "--out",
        l2.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("already exists"));
    common::ok(&common::satdata(&[
        "export",
        "lerobot",
        a.to_str().unwrap(),
        "--out",
        l2.to_str().unwrap(),
        "--overwrite",
        "--quiet",
    ]));
    assert_eq!(common::tree(&l), common::tree(&l2));
    let mut args = vec![
        tmp.path().join("check.py").display().to_string(),
        l.display().to_string(),
    ];
    std::fs::write(&args[0], CHECK_EXPORT_PY).unwrap();
    if let Some(real) = common::shared_path(
        "conformance/lerobot_v3_record-test",
        "export schema vs the real sample",
    ) {
        args.push(real.display().to_string());
    }
    let c = Command::new(&py).args(&args).output().unwrap();
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let res: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(res["episodes"], 3, "{res}");
    assert_eq!(res["has_cloud"], true, "{res}");

    // Joint names in codebook order.
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let emb = cb.embodiment("xhand_right").unwrap();
    let names: Vec<&str> = res["names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let order: Vec<usize> = names.iter().map(|n| emb.joint_index(n).unwrap()).collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{names:?}");

    // Round trip: ingest lerobot of the export (with the mapping it writes) gives the same joint values.
    let b = tmp.path().join("b");
    common::ok(&common::satdata(&[
        "ingest",
        "lerobot",
        "--limits",
        "keep",
        l.to_str().unwrap(),
        "-m",
        l.join("meta/satdata_mapping.toml").to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "32",
        "--quiet",
    ]));
    let (ea, eb) = (episodes_in_order(&a), episodes_in_order(&b));
    assert_eq!(ea.len(), eb.len());
    let mut compared = 0;
    for ((ida, fa), (idb, fb)) in ea.iter().zip(&eb) {
        assert_eq!(fa.len(), fb.len(), "{ida} vs {idb}");
        for ((ka, va), (kb, vb)) in fa.iter().zip(fb) {
            assert_eq!(ka, kb);
            assert_eq!(va.0, vb.0, "{ida} frame {ka}: state");
            assert_eq!(va.1, vb.1, "{ida} frame {ka}: action");
            // The clouds come back through observation.pointcloud (the same points; FPS of an FPS-ordered
            // cloud keeps its order).
            assert_eq!(va.2, vb.2, "{ida} frame {ka}: cloud");
            compared += 1;
        }
    }
    assert!(compared > 100, "{compared}");

    // Several embodiments cannot share one LeRobot state vector.
    let m = tmp.path().join("mixed");
    common::ok(&common::satdata(&[
        "ingest",
        "synthetic",
        "-e",
        "xhand_right,allegro_right",
        "--episodes",
        "1",
        "--seconds",
        "1",
        "--out",
        m.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "32",
        "--quiet",
    ]));
    let o = common::satdata(&[
        "export",
        "lerobot",
        m.to_str().unwrap(),
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("several embodiments"));
    common::ok(&common::satdata(&[
        "export",
        "lerobot",
        m.to_str().unwrap(),
        "--out",
        tmp.path().join("x").to_str().unwrap(),
        "--embodiment",
        "allegro_right",
        "--quiet",
    ]));
}
