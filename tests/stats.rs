//! `satdata stats DATASET...` (feature `stats`): exact numbers on a small synthetic mixture, checked
//! against a direct computation from satdata's own reader and against NumPy over pyarrow's reads; charts;
//! bad input.
#![cfg(feature = "stats")]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::types::{Float32Type, UInt16Type};
use satdata::codebook::Codebook;
use satdata::shard::{Dataset, SampleView};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
use satdata::stats::dataset::{GroupBy, StatsOptions, compute};

fn make(dir: &Path, embodiments: &[&str], episodes: usize, clouds: bool) {
    make_sized(dir, embodiments, episodes, clouds, 50_000);
}

fn make_sized(dir: &Path, embodiments: &[&str], episodes: usize, clouds: bool, shard_bytes: u64) {
    let cb = Codebook::builtin().unwrap();
    let src = SyntheticSource::new(
        SyntheticOptions {
            embodiments: embodiments.iter().map(|s| s.to_string()).collect(),
            episodes,
            seconds: 1.5,
            cloud_fps: if clouds { 10.0 } else { 0.0 },
            cloud_points: 300,
            ..SyntheticOptions::default()
        },
        &cb,
    )
    .unwrap();
    let mut o = common::small_options();
    o.writer.max_shard_bytes = shard_bytes;
    o.writer.row_group_rows = 16;
    common::build(&[&src], dir, &o);
}

/// The contents of every `<text>` element of an SVG document (XML entities decoded).
fn svg_texts(svg: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(start) = rest.find("<text") {
        let after = &rest[start..];
        let Some(open_end) = after.find('>') else {
            break;
        };
        let Some(close) = after.find("</text>") else {
            break;
        };
        out.push(
            after[open_end + 1..close]
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&quot;", "\"")
                .replace("&apos;", "'")
                .replace("&amp;", "&"),
        );
        rest = &after[close + 7..];
    }
    out
}

/// `width` and `height` of the root `<svg>` element.
fn svg_size(svg: &str) -> (u32, u32) {
    let root = &svg[svg.find("<svg").unwrap()..];
    let root = &root[..root.find('>').unwrap()];
    let attr = |name: &str| -> u32 {
        let k = root.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        root[k..k + root[k..].find('"').unwrap()].parse().unwrap()
    };
    (attr("width"), attr("height"))
}

/// numpy-style linear-interpolation quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// Per (embodiment, joint): state values, valid action values and deltas, read directly.
type Values = BTreeMap<(u16, u16), (Vec<f64>, Vec<f64>, Vec<f64>)>;

fn direct(dirs: &[&Path]) -> (Values, u64, u64) {
    let mut out: Values = BTreeMap::new();
    let (mut steps, mut valid) = (0u64, 0u64);
    for d in dirs {
        let ds = Dataset::open(d).unwrap();
        let t = ds.manifest.params.horizon;
        for r in ds.readers().unwrap() {
            for b in r.batches(None, 4096).unwrap() {
                let b = b.unwrap();
                let v = SampleView::new(&b, r.path());
                let e = v.primitive::<UInt16Type>("embodiment_id").unwrap();
                let idx = v.tags("joint_index").unwrap();
                let state = v.list::<Float32Type>("state").unwrap();
                let actions = v.actions().unwrap();
                let masks = v.action_mask().unwrap();
                for (row, mask) in masks.iter().enumerate() {
                    let n_valid = mask.iter().filter(|m| **m).count();
                    steps += t as u64;
                    valid += n_valid as u64;
                    for (k, &j) in idx.row(row).iter().enumerate() {
                        let entry = out.entry((e.value(row), j)).or_default();
                        entry.0.push(f64::from(state.row(row)[k]));
                        let traj = &actions.row(row)[k * t..(k + 1) * t];
                        for s in 0..n_valid {
                            entry.1.push(f64::from(traj[s]));
                            if s > 0 {
                                entry.2.push(f64::from(traj[s] - traj[s - 1]));
                            }
                        }
                    }
                }
            }
        }
    }
    for v in out.values_mut() {
        v.0.sort_by(f64::total_cmp);
        v.1.sort_by(f64::total_cmp);
        v.2.sort_by(f64::total_cmp);
    }
    (out, steps, valid)
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: {a} vs {b}"
    );
}

#[test]
fn exact_numbers_on_a_synthetic_mixture() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    make(&a, &["xhand_right", "inspire_right"], 2, true);
    make(&b, &["mano_left", "xhand_right"], 1, false);
    let stats = compute(
        &[a.clone(), b.clone()],
        &StatsOptions {
            by: GroupBy::Embodiment,
            allow_missing: false,
            ..Default::default()
        },
    )
    .unwrap();

    // Composition: 1.5 s at 30 fps = 46 frames -> 45 samples per episode.
    let by: BTreeMap<&str, (u64, u64, u64)> = stats
        .composition
        .iter()
        .map(|r| (r.group.as_str(), (r.samples, r.episodes, r.frames)))
        .collect();
    assert_eq!(by["xhand_right"], (3 * 45, 3, 3 * 46));
    assert_eq!(by["inspire_right"], (2 * 45, 2, 2 * 46));
    assert_eq!(by["mano_left"], (45, 1, 46));
    assert_eq!(stats.rows, 6 * 45);
    let hours: f64 = stats.composition.iter().map(|r| r.hours).sum();
    close(hours, 6.0 * 46.0 / 30.0 / 3600.0, "hours");
    close(stats.composition[0].sample_share, 0.5, "xhand share");

    // Data-weighted joint types: tokens = samples x joints of each type.
    let tokens: BTreeMap<(String, String), u64> = stats
        .frequency
        .iter()
        .map(|r| ((r.function.clone(), r.rotation.clone()), r.tokens))
        .collect();
    // MCP flexion: xHand 4, Inspire 4 (independent joints), MANO 5 bend channels at MCP.
    assert_eq!(
        tokens[&("MCP".into(), "flexion_extension".into())],
        3 * 45 * 4 + 2 * 45 * 4 + 45 * 5
    );
    assert_eq!(
        stats.frequency.iter().map(|r| r.tokens).sum::<u64>(),
        3 * 45 * 12 + 2 * 45 * 6 + 45 * 54
    );

    // Normalization against a direct computation.
    let (values, steps, valid) = direct(&[&a, &b]);
    let mut joints = 0;
    for e in &stats.normalization.embodiments {
        for j in &e.joints {
            let (pos, act, del) = &values[&(e.id, j.index)];
            for (got, want, what) in [
                (&j.position, pos, "position"),
                (j.action.as_ref().unwrap(), act, "action"),
                (j.delta.as_ref().unwrap(), del, "delta"),
            ] {
                let what = format!("{} {} {what}", e.name, j.name);
                assert_eq!(got.count as usize, want.len(), "{what}");
                let mean = want.iter().sum::<f64>() / want.len() as f64;
                let var =
                    want.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (want.len() - 1) as f64;
                close(got.min, want[0], &what);
                close(got.max, want[want.len() - 1], &what);
                assert!((got.mean - mean).abs() < 1e-9, "{what} mean");
                assert!((got.std - var.sqrt()).abs() < 1e-9, "{what} std");
                close(got.q01, quantile(want, 0.01), &what);
                close(got.q50, quantile(want, 0.5), &what);
                close(got.q99, quantile(want, 0.99), &what);
            }
            joints += 1;
        }
    }
    assert_eq!(joints, 12 + 6 + 54);

    // Health.
    let h = &stats.health;
    close(
        h.padded_step_share,
        1.0 - valid as f64 / steps as f64,
        "padding",
    );
    assert_eq!(
        h.joint_count_histogram,
        BTreeMap::from([(6, 90), (12, 135), (54, 45)])
    );
    close(h.point_cloud_coverage, 4.0 * 45.0 / 270.0, "clouds");
    close(h.instruction_coverage, 1.0, "instructions");
    assert_eq!(h.instructions, 2);
    assert_eq!(h.non_finite, 0);
}

/// NumPy over the shards as pyarrow reads them: every (embodiment, joint) block of positions, valid actions and
/// their per-step deltas, computed by a tool satdata did not write (numpy's default linear quantiles, the
/// sample standard deviation), equals satdata's exact statistics.
const NUMPY_STATS: &str = r#"
import json, sys, pathlib
import numpy as np, pyarrow.parquet as pq
blocks = {}
for shard in sorted(pathlib.Path(sys.argv[1], "shards").glob("*.parquet")):
    t = pq.read_table(shard, columns=["embodiment_id", "joint_index", "state", "actions", "action_mask"])
    for e, idx, state, acts, mask in zip(*(t.column(c).to_pylist() for c in t.column_names)):
        valid = sum(mask)
        for k, j in enumerate(idx):
            b = blocks.setdefault(f"{e}:{j}", ([], [], []))
            b[0].append(state[k])
            a = np.asarray(acts[k][:valid], dtype=np.float32)
            b[1].extend(a.tolist())
            b[2].extend((a[1:] - a[:-1]).tolist())
def summary(v):
    v = np.asarray(v, dtype=np.float64)
    return [len(v), v.min(), v.max(), v.mean(), v.std(ddof=1), *np.quantile(v, [0.01, 0.5, 0.99])]
print(json.dumps({k: [summary(x) for x in b] for k, b in blocks.items()}))
"#;

#[test]
fn exact_statistics_match_numpy_over_pyarrow_reads() {
    let Some(py) = common::python_with(&["numpy", "pyarrow"], "stats against NumPy") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    make(&a, &["xhand_right", "inspire_right"], 2, true);
    let stats = compute(std::slice::from_ref(&a), &StatsOptions::default()).unwrap();
    let out = common::python_run(&py, NUMPY_STATS, &[a.to_str().unwrap()]);
    let numpy: BTreeMap<String, Vec<Vec<f64>>> = serde_json::from_slice(&out.stdout).unwrap();
    let mut checked = 0;
    for e in &stats.normalization.embodiments {
        for j in &e.joints {
            let key = format!("{}:{}", e.id, j.index);
            let want = &numpy[&key];
            for (kind, (got, want)) in [Some(&j.position), j.action.as_ref(), j.delta.as_ref()]
                .into_iter()
                .zip(want)
                .enumerate()
            {
                let got = got.unwrap_or_else(|| panic!("{key} kind {kind}: no block"));
                assert!(!got.sketched, "{key} kind {kind} is sketched");
                assert_eq!(got.count as f64, want[0], "{key} kind {kind} count");
                let fields = [
                    got.min, got.max, got.mean, got.std, got.q01, got.q50, got.q99,
                ];
                for (f, (g, w)) in fields.iter().zip(&want[1..]).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                        "{key} kind {kind} field {f}: satdata {g}, numpy {w}"
                    );
                }
                checked += 1;
            }
        }
    }
    assert_eq!(
        checked,
        3 * numpy.len(),
        "every block of NumPy's is in satdata's"
    );
    assert!(checked > 30, "{checked} blocks");
}

#[test]
fn cli_writes_normalization_tables_and_charts() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    make(&ds, &["xhand_right", "allegro_right"], 1, true);
    let plots = tmp.path().join("plots");
    let out = common::ok(&common::satdata(&[
        "stats",
        ds.to_str().unwrap(),
        "--by",
        "domain",
        "--format",
        "md",
        "--plot",
        plots.to_str().unwrap(),
    ]));
    assert!(
        out.contains("### composition by domain") && out.contains("| sim | 90 | 1.000 | 2 | 92 |"),
        "{out}"
    );
    assert!(
        out.contains(
            "| MCP | flexion_extension | 360 | 0.286 | 8 | 0.286 | allegro_right xhand_right |"
        ),
        "{out}"
    );
    let norm: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(ds.join("stats/normalization.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(norm["format"], "satdata-normalization");
    assert_eq!(norm["embodiments"][0]["name"], "xhand_right");
    assert_eq!(
        norm["embodiments"][0]["joints"].as_array().unwrap().len(),
        12
    );
    assert_eq!(norm["embodiments"][0]["joints"][0]["position"]["count"], 45);
    let mut files: Vec<String> = std::fs::read_dir(&plots)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    assert_eq!(files.len(), 10, "{files:?}");
    let stems = [
        "composition_by_domain",
        "joint_types_codebook",
        "joint_types_data",
        "ranges_allegro_right",
        "ranges_xhand_right",
    ];
    let mut expected: Vec<String> = stems
        .iter()
        .flat_map(|s| [format!("{s}.png"), format!("{s}.svg")])
        .collect();
    expected.sort();
    assert_eq!(files, expected);
    // Each chart shows what it is about: its title and its series' labels as SVG text, and a PNG of the
    // same size.
    let xhand = Codebook::builtin().unwrap();
    let xhand_joints: Vec<String> = xhand
        .embodiment("xhand_right")
        .unwrap()
        .joints
        .iter()
        .map(|j| j.name.clone())
        .collect();
    let checks: [(&str, Vec<String>); 5] = [
        (
            "composition_by_domain",
            vec![
                "Samples by domain (90 samples".into(),
                "sim (100.0%)".into(),
            ],
        ),
        (
            "joint_types_data",
            vec![
                "Joint tokens in the data by type".into(),
                "MCP flexion_extension".into(),
                "PIP flexion_extension".into(),
            ],
        ),
        (
            "joint_types_codebook",
            vec!["MCP flexion_extension".into(), "independent joints".into()],
        ),
        ("ranges_xhand_right", {
            let mut v = vec!["xhand_right: joint positions".to_string()];
            v.extend(xhand_joints.iter().cloned());
            v
        }),
        (
            "ranges_allegro_right",
            vec!["allegro_right: joint positions".into(), "joint_0.0".into()],
        ),
    ];
    for (stem, labels) in checks {
        let svg = std::fs::read_to_string(plots.join(format!("{stem}.svg"))).unwrap();
        let texts = svg_texts(&svg);
        for label in &labels {
            assert!(
                texts.iter().any(|t| t.contains(label.as_str())),
                "{stem}.svg has no text `{label}`: {texts:?}"
            );
        }
        let (w, h) = svg_size(&svg);
        let png = std::fs::read(plots.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        let dim = |k: usize| u32::from_be_bytes(png[k..k + 4].try_into().unwrap());
        assert_eq!((dim(16), dim(20)), (w, h), "{stem}.png size");
    }
    let csv = common::ok(&common::satdata(&[
        "stats",
        ds.to_str().unwrap(),
        "--format",
        "csv",
        "--normalization",
        tmp.path().join("n.json").to_str().unwrap(),
    ]));
    assert!(csv.starts_with("# composition by source\ngroup,samples,share,episodes,frames,hours,hour_share\nsynthetic,90,"), "{csv}");
    assert!(tmp.path().join("n.json").exists());
    let json = common::ok(&common::satdata(&["--json", "stats", ds.to_str().unwrap()]));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["stats"]["rows"], 90);
}

/// Replaces `path`'s contents through a new file renamed over it: the old file stays intact for any reader
/// that still maps it (polars memory-maps the shards it scans, and a query that failed may still have
/// tasks reading them; truncating the same file under such a mapping raises SIGBUS).
fn replace(path: &Path, bytes: &[u8]) {
    let tmp = path.with_extension("replacing");
    std::fs::write(&tmp, bytes).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

#[test]
fn bad_input_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    make_sized(&ds, &["xhand_right"], 3, false, 8_000);
    let m = Dataset::open(&ds).unwrap().manifest;
    assert!(m.shards.len() >= 3, "{} shards", m.shards.len());
    let opts = StatsOptions {
        by: GroupBy::Source,
        allow_missing: false,
        ..Default::default()
    };

    // A missing shard: an error naming it, or a report with --allow-missing.
    let gone = ds.join(&m.shards[1].file);
    let saved = std::fs::read(&gone).unwrap();
    std::fs::remove_file(&gone).unwrap();
    let err = compute(std::slice::from_ref(&ds), &opts)
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        format!(
            "{}: shard listed in the manifest is missing",
            gone.display()
        )
    );
    // The command names the flag that goes on without it.
    let out = common::satdata(&["stats", ds.to_str().unwrap()]);
    assert!(!out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stderr),
        format!(
            "satdata: error: {}: shard listed in the manifest is missing (pass --allow-missing to go on without it)\n",
            gone.display()
        )
    );
    let s = compute(
        std::slice::from_ref(&ds),
        &StatsOptions {
            allow_missing: true,
            ..opts
        },
    )
    .unwrap();
    assert_eq!(s.missing_shards.len(), 1);
    assert_eq!(s.rows, 135 - m.shards[1].rows);
    replace(&gone, &saved);

    // A truncated (corrupt) shard.
    replace(&gone, &saved[..saved.len() / 2]);
    let err = compute(std::slice::from_ref(&ds), &opts)
        .unwrap_err()
        .to_string();
    assert!(err.contains("shard-00001.parquet"), "{err}");
    // Corrupt bytes inside the data, footer intact: found by the scan, still named.
    let mut bad = saved.clone();
    for b in &mut bad[200..1200] {
        *b ^= 0x5a;
    }
    replace(&gone, &bad);
    let err = compute(std::slice::from_ref(&ds), &opts)
        .unwrap_err()
        .to_string();
    assert!(err.contains("shard-00001.parquet"), "{err}");
    replace(&gone, &saved);

    // A shard written by another format version.
    let path = ds.join(&m.shards[0].file);
    let reader = satdata::shard::ShardReader::open(&path).unwrap();
    let batches: Vec<_> = reader
        .batches(None, 1000)
        .unwrap()
        .map(|b| b.unwrap())
        .collect();
    let mut meta = reader.schema().metadata().clone();
    meta.insert("satdata.version".to_string(), "2".to_string());
    let schema = std::sync::Arc::new(reader.schema().as_ref().clone().with_metadata(meta));
    let mut rewritten = Vec::new();
    let mut w = parquet::arrow::ArrowWriter::try_new(&mut rewritten, schema.clone(), None).unwrap();
    for b in batches {
        w.write(&b.with_schema(schema.clone()).unwrap()).unwrap();
    }
    w.close().unwrap();
    replace(&path, &rewritten);
    let err = compute(std::slice::from_ref(&ds), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("shard-00000.parquet: shard format version 2, this satdata reads version 1"),
        "{err}"
    );

    // And a manifest of another format version.
    let mpath = ds.join("manifest.json");
    let text = std::fs::read_to_string(&mpath)
        .unwrap()
        .replace("\"format_version\": 1", "\"format_version\": 7");
    std::fs::write(&mpath, text).unwrap();
    let out = common::satdata(&["stats", ds.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("manifest.json: format version 7"));
}

/// A dataset of a custom embodiment (from `--embodiment-dir` at ingest time) keeps its joints in the
/// statistics without the flag: `satdata stats` reads the dataset's own codebook snapshot.
#[test]
fn custom_embodiments_count_from_the_dataset_snapshot() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("emb");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("my_gripper.toml"),
        "id = 1001\nname = \"my_gripper\"\nkind = \"gripper\"\njoints = [\n  { name = \"finger_joint\", function = \"fingerA_MCP\", rotation = \"flexion_extension\", lower = 0.0, upper = 0.8 },\n  { name = \"other_finger\", function = \"fingerB_MCP\", rotation = \"flexion_extension\", lower = 0.0, upper = 0.8 },\n]\n",
    )
    .unwrap();
    let ds = tmp.path().join("ds");
    common::ok(&common::satdata(&[
        "--embodiment-dir",
        dir.to_str().unwrap(),
        "ingest",
        "synthetic",
        "-e",
        "my_gripper,xhand_right",
        "--episodes",
        "1",
        "--out",
        ds.to_str().unwrap(),
        "-N",
        "64",
        "-T",
        "8",
    ]));
    let json = common::ok(&common::satdata(&["--json", "stats", ds.to_str().unwrap()]));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let names = &v["codebook_frequency"]["embodiment_names"];
    assert_eq!(
        names,
        &serde_json::json!(["xhand_right", "my_gripper"]),
        "{v}"
    );
    // 12 xHand joints + the gripper's 2.
    assert_eq!(v["codebook_frequency"]["total_joints"], 14, "{v}");
    let norm = v["stats"]["normalization"]["embodiments"]
        .as_array()
        .unwrap();
    assert!(norm.iter().any(|e| e["name"] == "my_gripper"), "{v}");
}

/// The error bound the sketch states for a quantile interpolated at `q` between exact order statistics.
fn sketch_bound(sorted: &[f64], q: f64) -> f64 {
    use satdata::stats::sketch::error_bound;
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let f = pos - lo as f64;
    (1.0 - f) * error_bound(sorted[lo]) + f * error_bound(sorted[hi])
}

#[test]
fn sketched_quantiles_stay_within_the_stated_bound_and_merge_like_one_pass() {
    use satdata::stats::dataset::{Normalization, compute_from_partials, compute_partial};
    use satdata::stats::partial::PartialStats;
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    make(&ds, &["xhand_right", "inspire_right"], 3, false);
    let (values, ..) = direct(&[&ds]);
    let datasets = vec![ds.clone()];
    let exact = compute(&datasets, &StatsOptions::default()).unwrap();
    // A limit far below the streams' lengths (90 to 2,000 values each): every stream above it is sketched.
    let options = StatsOptions {
        exact_limit: 100,
        ..Default::default()
    };
    let pool = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    };
    let sketched = pool(1).install(|| compute(&datasets, &options).unwrap());
    let text = |n: &Normalization| serde_json::to_string_pretty(n).unwrap();
    // Deterministic: byte-identical normalization whatever the thread count, run to run.
    for threads in [3, 1] {
        let again = pool(threads).install(|| compute(&datasets, &options).unwrap());
        assert_eq!(text(&again.normalization), text(&sketched.normalization));
    }
    assert!(sketched.normalization.quantiles.contains("2^-8"));
    assert!(!exact.normalization.quantiles.contains("2^-8"));

    let (mut checked, mut kept) = (0, 0);
    for (e, s) in exact
        .normalization
        .embodiments
        .iter()
        .zip(&sketched.normalization.embodiments)
    {
        for (je, js) in e.joints.iter().zip(&s.joints) {
            let want = &values[&(e.id, je.index)];
            let kinds = [
                (Some(&je.position), Some(&js.position), &want.0, "position"),
                (je.action.as_ref(), js.action.as_ref(), &want.1, "action"),
                (je.delta.as_ref(), js.delta.as_ref(), &want.2, "delta"),
            ];
            for (x, y, sorted, kind) in kinds {
                let (Some(x), Some(y)) = (x, y) else {
                    assert_eq!(x.is_some(), y.is_some());
                    continue;
                };
                let what = format!("{} {} {kind}", e.name, je.name);
                assert!(!x.sketched, "{what}");
                assert_eq!(y.sketched, y.count > 100, "{what}");
                if !y.sketched {
                    assert_eq!(x, y, "{what}");
                    kept += 1;
                    continue;
                }
                assert_eq!((y.count, y.min, y.max), (x.count, x.min, x.max), "{what}");
                close(y.mean, x.mean, &format!("{what} mean"));
                close(y.std, x.std, &format!("{what} std"));
                for (got, q, exact_q) in [
                    (y.q01, 0.01, x.q01),
                    (y.q50, 0.5, x.q50),
                    (y.q99, 0.99, x.q99),
                ] {
                    let bound = sketch_bound(sorted, q);
                    assert!(
                        (got - exact_q).abs() <= bound * (1.0 + 1e-9),
                        "{what} q{q}: sketch {got}, exact {exact_q}, bound {bound}"
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(
        checked >= 20 && kept == 0,
        "{checked} sketched, {kept} exact"
    );

    // A split run keeps sketches in its parts and merges to the single pass, exactly.
    let mut parts = Vec::new();
    for i in [1, 0, 2] {
        let path = tmp.path().join(format!("part{i}.bin"));
        compute_partial(&datasets, &options, i, 3)
            .unwrap()
            .write(&path)
            .unwrap();
        parts.push(PartialStats::read(&path).unwrap());
    }
    let merged = compute_from_partials(&datasets, &options, parts).unwrap();
    assert_eq!(text(&merged.normalization), text(&sketched.normalization));
    assert_eq!(merged, sketched);
    // Parts made with another limit are refused.
    let parts = (0..3)
        .map(|i| PartialStats::read(&tmp.path().join(format!("part{i}.bin"))).unwrap())
        .collect();
    let err = compute_from_partials(&datasets, &StatsOptions::default(), parts)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("exact limit"), "{err}");
    // The command: --sketch-above marks sketched summaries in normalization.json.
    let out = common::satdata(&["stats", ds.to_str().unwrap(), "--sketch-above", "100"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written = std::fs::read_to_string(ds.join("stats/normalization.json")).unwrap();
    assert_eq!(written, text(&sketched.normalization) + "\n");
}
