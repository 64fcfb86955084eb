//! `satdata ingest dexcap` on DexCap processed HDF5 files written by h5py from the documented layout
//! (j96w/DexCap STEP2_build_dataset/dataset_utils.py `process_hdf5`: `obs/robot0_eef_pos` (T, 6),
//! `obs/robot0_eef_quat` (T, 8) as transforms3d (w, x, y, z), `obs/robot0_eef_hand` (T, 32) =
//! `(q_hw - pi) * 0.5`, `actions` (T, 46), `obs/pointcloud` (T, P, 6), right hand first in every block).
//! The expected joint values are computed here in numpy: the rotation matrix of each quaternion by the
//! textbook formula, the LEAP URDF angle as `q_hw - pi`.
#![cfg(feature = "hdf5")]

mod common;

use std::collections::BTreeMap;

use satdata::shard::{Dataset, SampleView};

const FIXTURE_PY: &str = r#"
import sys, json, numpy as np, h5py
out, exp = sys.argv[1], sys.argv[2]
rng = np.random.default_rng(7)
def rot(q):  # (w, x, y, z) unit quaternion -> 3x3 matrix
    w, x, y, z = q
    return np.array([[1 - 2*(y*y + z*z), 2*(x*y - z*w), 2*(x*z + y*w)],
                     [2*(x*y + z*w), 1 - 2*(x*x + z*z), 2*(y*z - x*w)],
                     [2*(x*z - y*w), 2*(y*z + x*w), 1 - 2*(x*x + y*y)]])
def expected(pos, quat, hand):
    rows = []
    for k in range(len(pos)):
        row = []
        for s in [1, 0]:  # left first in the codebook, blocks are right first
            R = rot(quat[k, 4*s:4*s+4] / np.linalg.norm(quat[k, 4*s:4*s+4]))
            q_hw = hand[k, 16*s:16*s+16] / 0.5 + np.pi
            row += list(pos[k, 3*s:3*s+3]) + list(R[:, 0]) + list(R[:, 1]) + list(q_hw - np.pi)
        rows.append(row)
    return rows
res = {}
with h5py.File(out, "w") as f:
    data = f.create_group("data")
    total = 0
    for d, T in enumerate([20, 15, 12]):
        g = data.create_group("demo_%d" % d)
        o = g.create_group("obs")
        pos = rng.uniform(-0.5, 0.5, (T, 6))
        quat = rng.normal(size=(T, 8))
        quat[:, :4] /= np.linalg.norm(quat[:, :4], axis=1, keepdims=True)
        quat[:, 4:] /= np.linalg.norm(quat[:, 4:], axis=1, keepdims=True)
        hand = (rng.uniform(-0.3, 1.5, (T, 32))) * 0.5   # URDF angle * 0.5
        act = np.concatenate([np.roll(pos, -1, 0), np.roll(quat, -1, 0), np.roll(hand, -1, 0)], axis=1)
        pc = np.concatenate([rng.uniform(-1, 1, (T, 300, 3)), rng.uniform(0, 1, (T, 300, 3))], axis=2)
        o.create_dataset("robot0_eef_pos", data=pos)
        o.create_dataset("robot0_eef_quat", data=quat if d != 2 else quat[:, :7])
        o.create_dataset("robot0_eef_hand", data=hand)
        o.create_dataset("pointcloud", data=pc.astype(np.float32))
        o.create_dataset("label", data=np.zeros(T))
        g.create_dataset("actions", data=act)
        g.create_dataset("dones", data=np.eye(1, T, T - 1, dtype=np.int64)[0])
        g.create_dataset("rewards", data=np.zeros(T))
        g.attrs["num_samples"] = T
        total += T
        res["demo_%d" % d] = {"state": expected(pos, quat, hand),
                              "action": expected(act[:, :6], act[:, 6:14], act[:, 14:]),
                              "cloud": pc[0].tolist()}
    data.attrs["total"] = total
json.dump(res, open(exp, "w"))
"#;

#[test]
fn dexcap_hdf5_onto_the_dexcap_embodiment() {
    let Some(py) = common::python_with(&["h5py", "numpy"], "dexcap_hdf5") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("wipe.hdf5");
    let exp = tmp.path().join("expected.json");
    common::python_run(
        &py,
        FIXTURE_PY,
        &[file.to_str().unwrap(), exp.to_str().unwrap()],
    );
    let expected: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&exp).unwrap()).unwrap();

    let out = tmp.path().join("ds");
    let o = common::satdata(&[
        "ingest",
        "dexcap",
        "--limits",
        "keep",
        file.to_str().unwrap(),
        "--rate",
        "10",
        "--fps",
        "10",
        "--instruction",
        "wipe the table",
        "--out",
        out.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "64",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    // demo_2 has a (T, 7) quaternion block: skipped, naming the key and the shape.
    assert_eq!(summary["episodes"], 2, "{summary}");
    let reason = summary["skipped"][0]["reason"].as_str().unwrap();
    assert!(
        reason.contains("data/demo_2/obs/robot0_eef_quat") && reason.contains("(T, 8)"),
        "{reason}"
    );
    assert_eq!(summary["frames_without_cloud"], 0, "{summary}");

    let ds = Dataset::open(&out).unwrap();
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let emb = cb.embodiment("dexcap").unwrap();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1024).unwrap() {
            let b = b.unwrap();
            for s in SampleView::new(&b, r.path()).samples().unwrap() {
                let demo = s.episode_id.rsplit('/').next().unwrap().to_string();
                let e = &expected[&demo];
                let k = s.start_frame as usize;
                assert_eq!(s.state.len(), 50);
                assert_eq!(s.instruction.as_deref(), Some("wipe the table"));
                // Tokens in codebook order: left wrist, left LEAP, right wrist, right LEAP.
                let idx: Vec<usize> = s.tokens.index.iter().map(|i| *i as usize).collect();
                assert_eq!(idx, (0..50).collect::<Vec<_>>());
                assert_eq!(emb.joints[9].name, "left_0");
                let t = ds.manifest.params.horizon;
                for j in 0..50 {
                    let want = e["state"][k][j].as_f64().unwrap();
                    assert!(
                        (s.state[j] as f64 - want).abs() < 1e-5,
                        "{demo} frame {k} joint {j}: {} vs {want}",
                        s.state[j]
                    );
                    let want = e["action"][k][j].as_f64().unwrap();
                    assert!(
                        (s.actions[j * t] as f64 - want).abs() < 1e-5,
                        "{demo} frame {k} joint {j} action"
                    );
                }
                if k == 0 {
                    // The first cloud: 64 FPS points out of the file's 300, each with its own colour.
                    let c = s.clouds.as_ref().unwrap().last().unwrap().as_ref().unwrap();
                    assert_eq!(c.count, 64);
                    let pts = e["cloud"].as_array().unwrap();
                    for (p, rgb) in c.xyz.iter().zip(c.rgb.as_ref().unwrap()) {
                        let m = pts
                            .iter()
                            .find(|q| {
                                (0..3).all(|i| (q[i].as_f64().unwrap() as f32 - p[i]).abs() < 1e-6)
                            })
                            .unwrap_or_else(|| panic!("point {p:?} not in the file"));
                        for i in 0..3 {
                            let want = (m[3 + i].as_f64().unwrap() * 255.0).round() as u8;
                            assert!((rgb[i] as i32 - want as i32).abs() <= 1, "{rgb:?}");
                        }
                    }
                }
                *seen.entry(demo).or_default() += 1;
            }
        }
    }
    assert_eq!(seen["demo_0"], 20);
    assert_eq!(seen["demo_1"], 15);

    // A file that is not HDF5 is an error naming it.
    let junk = tmp.path().join("junk.hdf5");
    std::fs::write(&junk, b"not hdf5").unwrap();
    let o = common::satdata(&[
        "ingest",
        "dexcap",
        "--limits",
        "keep",
        junk.to_str().unwrap(),
        "--out",
        tmp.path().join("j").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("junk.hdf5"));
}
