//! `satdata ingest actionnet` on Fourier ActionNet files written by h5py from the documented layout
//! (FFTAI/fourier-lerobot DATASET.md and scripts/convert_hdf5_to_lerobot.py: `/state/robot` (T, 32) in
//! `STATE_JOINT_NAMES` order, `/state/hand` (T, 12) in `STATE_HAND6DOF_NAMES` order, `/state/pose` (T, 27),
//! `/timestamp` in seconds with repeated stamps, `metadata.json` [{id, prompt}]; GR2 (T, 29) in the GR2 urdf
//! order of FFTAI fourier_aurora_sdk's GR2 robot specs). The expected values are looked up by joint name in
//! the name lists written here.
#![cfg(feature = "hdf5")]

mod common;

use std::process::Command;

use satdata::shard::{Dataset, SampleView};

const FIXTURE_PY: &str = r#"
import sys, json, numpy as np, h5py, os
d, exp = sys.argv[1], sys.argv[2]
GR1 = ["left_hip_roll_joint", "left_hip_yaw_joint", "left_hip_pitch_joint", "left_knee_pitch_joint",
  "left_ankle_pitch_joint", "left_ankle_roll_joint", "right_hip_roll_joint", "right_hip_yaw_joint",
  "right_hip_pitch_joint", "right_knee_pitch_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
  "waist_yaw_joint", "waist_pitch_joint", "waist_roll_joint", "head_yaw_joint", "head_roll_joint",
  "head_pitch_joint", "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint",
  "left_elbow_pitch_joint", "left_wrist_yaw_joint", "left_wrist_roll_joint", "left_wrist_pitch_joint",
  "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint",
  "right_elbow_pitch_joint", "right_wrist_yaw_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint"]
GR2 = ["left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_pitch_joint",
  "left_ankle_pitch_joint", "left_ankle_roll_joint", "right_hip_pitch_joint", "right_hip_roll_joint",
  "right_hip_yaw_joint", "right_knee_pitch_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
  "waist_yaw_joint", "head_yaw_joint", "head_pitch_joint", "left_shoulder_pitch_joint",
  "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_pitch_joint", "left_wrist_yaw_joint",
  "left_wrist_pitch_joint", "left_wrist_roll_joint", "right_shoulder_pitch_joint",
  "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_pitch_joint",
  "right_wrist_yaw_joint", "right_wrist_pitch_joint", "right_wrist_roll_joint"]
HAND = ["L_pinky_proximal_joint", "L_ring_proximal_joint", "L_middle_proximal_joint", "L_index_proximal_joint",
  "L_thumb_proximal_pitch_joint", "L_thumb_proximal_yaw_joint", "R_pinky_proximal_joint",
  "R_ring_proximal_joint", "R_middle_proximal_joint", "R_index_proximal_joint",
  "R_thumb_proximal_pitch_joint", "R_thumb_proximal_yaw_joint"]
rng = np.random.default_rng(3)
res = {}
meta = []
for ulid, names, T, hand_w in [("01JH00FCRH6EIBDXTA", GR1, 40, 12), ("01JH00FRJ5YISEASEL", GR2, 30, 12),
                               ("01JH00GZZZ12DOFHND", GR1, 10, 24)]:
    with h5py.File(os.path.join(d, ulid + ".hdf5"), "w") as f:
        robot = rng.uniform(-0.5, 0.5, (T, len(names)))
        hand = rng.uniform(-1.0, 0.0, (T, hand_w))
        ts = 1.7e9 + np.arange(T) / 30.0
        ts[5] = ts[4]   # a repeated stamp, as the converter expects
        f.create_dataset("state/robot", data=robot)
        f.create_dataset("action/robot", data=robot + 0.01)
        f.create_dataset("state/hand", data=hand)
        f.create_dataset("action/hand", data=hand - 0.01)
        f.create_dataset("state/pose", data=rng.normal(size=(T, 27)))
        f.create_dataset("action/pose", data=rng.normal(size=(T, 24)))
        f.create_dataset("timestamp", data=ts)
    keep = [k for k in range(T) if k != 5]
    vals = {}
    for c, n in enumerate(names):
        vals[n] = {"state": [robot[k, c] for k in keep], "action": [robot[k, c] + 0.01 for k in keep]}
    if hand_w == 12:
        for c, n in enumerate(HAND):
            vals[n] = {"state": [hand[k, c] for k in keep], "action": [hand[k, c] - 0.01 for k in keep]}
    res[ulid] = {"values": vals, "times": [ts[k] - ts[0] for k in keep]}
    meta.append({"id": ulid, "prompt": "pour the water " + ulid[-3:]})
os.makedirs(os.path.join(d, "01JH00FCRH6EIBDXTA", "top"))
open(os.path.join(d, "01JH00FCRH6EIBDXTA", "top", "depth.mkv"), "wb").write(b"\x1aE\xdf\xa3")
json.dump(meta, open(os.path.join(d, "metadata.json"), "w"))
json.dump(res, open(exp, "w"))
"#;

#[test]
fn actionnet_gr1_and_gr2_onto_the_fourier_embodiments() {
    let Some(py) = common::python_with(&["h5py", "numpy"], "actionnet_hdf5") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let raw = tmp.path().join("raw");
    std::fs::create_dir_all(&raw).unwrap();
    let exp = tmp.path().join("expected.json");
    let script = tmp.path().join("fixture.py");
    std::fs::write(&script, FIXTURE_PY).unwrap();
    let o = Command::new(&py)
        .arg(&script)
        .arg(&raw)
        .arg(&exp)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&exp).unwrap()).unwrap();

    let out = tmp.path().join("ds");
    let o = common::satdata(&[
        "ingest",
        "actionnet",
        "--limits",
        "keep",
        raw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-T",
        "4",
        "--max-gap",
        "1",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(summary["episodes"], 2, "{summary}");
    let reason = summary["skipped"][0]["reason"].as_str().unwrap();
    assert!(
        reason.contains("01JH00GZZZ12DOFHND.hdf5")
            && reason.contains("/state/hand")
            && reason.contains("12-DoF"),
        "{reason}"
    );
    // The text summary says why there are no clouds.
    let o = common::satdata(&[
        "ingest",
        "actionnet",
        "--limits",
        "keep",
        raw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-T",
        "4",
        "--max-gap",
        "1",
        "--overwrite",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no point clouds") && err.contains("depth.mkv"),
        "{err}"
    );
    assert!(err.contains("1 of 40 frames dropped"), "{err}");

    let ds = Dataset::open(&out).unwrap();
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let t = ds.manifest.params.horizon;
    let mut checked = 0;
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1024).unwrap() {
            let b = b.unwrap();
            for s in SampleView::new(&b, r.path()).samples().unwrap() {
                let e = &expected[&*s.episode_id];
                let emb = cb.embodiment(&s.embodiment).unwrap();
                assert_eq!(
                    &*s.embodiment,
                    if s.episode_id.ends_with("XTA") {
                        "fourier_gr1"
                    } else {
                        "fourier_gr2"
                    }
                );
                assert_eq!(
                    s.instruction.as_deref(),
                    Some(format!("pour the water {}", &s.episode_id[15..]).as_str())
                );
                assert_eq!(s.state.len(), 26, "arms 14 + hands 12");
                assert!(s.clouds.is_none());
                // Frames are resampled to 30 fps from the kept stamps; compare where they coincide. Epoch
                // stamps (1.7e9 s) carry about 1e-7 s of rounding, so the resampler interpolates a little:
                // random values that change up to 30 rad/s move by up to a few 1e-6.
                let times = e["times"].as_array().unwrap();
                let Some(src) = times
                    .iter()
                    .position(|x| (x.as_f64().unwrap() - s.start_time).abs() < 1e-6)
                else {
                    continue;
                };
                for (j, &ji) in s.tokens.index.iter().enumerate() {
                    let name = &emb.joints[ji as usize].name;
                    let v = &e["values"][name.as_str()];
                    let want = v["state"][src]
                        .as_f64()
                        .unwrap_or_else(|| panic!("no column for {name}"));
                    assert!(
                        (s.state[j] as f64 - want).abs() < 2e-5,
                        "{} {name}: {} vs {want}",
                        s.episode_id,
                        s.state[j]
                    );
                    let want = v["action"][src].as_f64().unwrap();
                    assert!(
                        (s.actions[j * t] as f64 - want).abs() < 2e-5,
                        "{} {name} action",
                        s.episode_id
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 40, "{checked}");
}
