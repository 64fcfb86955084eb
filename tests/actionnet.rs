//! `satdata ingest actionnet` on Fourier ActionNet files written by h5py from the documented layout
//! (FFTAI/fourier-lerobot DATASET.md and scripts/convert_hdf5_to_lerobot.py: `/state/robot` (T, 32) in
//! `STATE_JOINT_NAMES` order, `/state/hand` (T, 12) in `STATE_HAND6DOF_NAMES` order, `/state/pose` (T, 27),
//! `/timestamp` in seconds with repeated stamps, `metadata.json` [{id, prompt}]; GR2 (T, 29) in the GR2 urdf
//! order of FFTAI fourier_aurora_sdk's GR2 robot specs; (T, 24) 12-DoF hands in the order derived from
//! FFTAI/teleoperation's 12-DoF hand config, see `HAND12_JOINTS`). The expected values are looked up by
//! joint name in the name lists written here. The 12-DoF hand embodiment is checked against a joint table
//! transcribed from a second Fourier description (the GR1T2 robot with 12-DoF hands).
#![cfg(feature = "hdf5")]

mod common;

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
# Per hand: index intermediate, proximal, metacarpal; middle, ring, pinky intermediate and proximal; thumb
# distal, proximal pitch, proximal yaw (FFTAI/teleoperation configs/hand/fourier_12dof.yaml
# target_joint_names; for the 6-DoF hand that repository's target_joint_names are the converter's HAND list).
H12 = ["index_intermediate", "index_proximal", "index_metacarpal", "middle_intermediate", "middle_proximal",
  "ring_intermediate", "ring_proximal", "pinky_intermediate", "pinky_proximal", "thumb_distal",
  "thumb_proximal_pitch", "thumb_proximal_yaw"]
HAND12 = [s + j + "_joint" for s in ("L_", "R_") for j in H12]
rng = np.random.default_rng(3)
res = {}
meta = []
for ulid, names, T, hand_w in [("01JH00FCRH6EIBDXTA", GR1, 40, 12), ("01JH00FRJ5YISEASEL", GR2, 30, 12),
                               ("01JH00GZZZ12DOFHND", GR1, 20, 24), ("01JH00GZZZ12DOFGR2", GR2, 20, 24),
                               ("01JH00GZZZBADHAND0", GR1, 10, 18)]:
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
    for c, n in enumerate(HAND if hand_w == 12 else HAND12 if hand_w == 24 else []):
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
    common::python_run(
        &py,
        FIXTURE_PY,
        &[raw.to_str().unwrap(), exp.to_str().unwrap()],
    );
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
    assert_eq!(summary["episodes"], 4, "{summary}");
    // A hand array of neither width fails alone, naming the file, the key and the widths read.
    let reason = summary["skipped"][0]["reason"].as_str().unwrap();
    assert!(
        reason.contains("01JH00GZZZBADHAND0.hdf5")
            && reason.contains("/state/hand")
            && reason.contains("[10, 18]")
            && reason.contains("24 (two 12-DoF hands)"),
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
    let mut twelve = [0; 2];
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1024).unwrap() {
            let b = b.unwrap();
            for s in SampleView::new(&b, r.path()).samples().unwrap() {
                let e = &expected[&*s.episode_id];
                let emb = cb.embodiment(&s.embodiment).unwrap();
                let (want_emb, width) = match &s.episode_id[6..] {
                    "FCRH6EIBDXTA" => ("fourier_gr1", 26),
                    "FRJ5YISEASEL" => ("fourier_gr2", 26),
                    "GZZZ12DOFHND" => ("fourier_gr1_12dof", 38),
                    "GZZZ12DOFGR2" => ("fourier_gr2_12dof", 38),
                    other => panic!("unexpected episode {other}"),
                };
                assert_eq!(&*s.embodiment, want_emb);
                assert_eq!(
                    s.instruction.as_deref(),
                    Some(format!("pour the water {}", &s.episode_id[15..]).as_str())
                );
                assert_eq!(s.state.len(), width, "arms 14 + hands 12 or 24");
                if width == 38 {
                    twelve[usize::from(want_emb == "fourier_gr2_12dof")] += 1;
                }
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
    assert!(twelve[0] > 0 && twelve[1] > 0, "{twelve:?}");
}

/// The 12-DoF hand joints of FFTAI/teleoperation@41db923 assets/urdf/GR1T2_fourier_hand_12dof.urdf (the
/// whole robot; the codebook files were written from the single-hand fourier_{left,right}_hand_12dof.urdf):
/// (name without the side prefix, axis, lower, upper) for the right hand; the left hand has the same joints
/// with the index metacarpal range mirrored (-0.2618, 0.0524). The URDF writes 1.5708, not pi / 2.
#[allow(clippy::approx_constant)]
const GR1T2_12DOF_RIGHT: [(&str, &str, f64, f64); 12] = [
    ("thumb_proximal_yaw_joint", "z", -1.4661, 0.0),
    ("thumb_proximal_pitch_joint", "z", 0.0, 1.274),
    ("thumb_distal_joint", "z", 0.0, 1.3614),
    ("index_metacarpal_joint", "y", -0.0524, 0.2618),
    ("index_proximal_joint", "z", -1.5185, 0.0),
    ("index_intermediate_joint", "z", -1.5708, 0.0),
    ("middle_proximal_joint", "z", -1.5185, 0.0),
    ("middle_intermediate_joint", "z", -1.5708, 0.0),
    ("ring_proximal_joint", "z", -1.5185, 0.0),
    ("ring_intermediate_joint", "z", -1.5708, 0.0),
    ("pinky_proximal_joint", "z", -1.5185, 0.0),
    ("pinky_intermediate_joint", "z", -1.5708, 0.0),
];

#[test]
fn the_12dof_hand_matches_the_gr1t2_description_and_fills_every_actionnet_column() {
    use satdata::codebook::Side;
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    for (name, prefix, side) in [
        ("fourier_12dof_right", "R_", Side::Right),
        ("fourier_12dof_left", "L_", Side::Left),
    ] {
        let e = cb.embodiment(name).unwrap();
        assert_eq!(e.joints.len(), 12, "{name}");
        assert_eq!(
            e.independent_joint_count(),
            12,
            "{name}: the URDF has no mimic joints"
        );
        for (j, (base, axis, lower, upper)) in e.joints.iter().zip(GR1T2_12DOF_RIGHT) {
            assert_eq!(j.name, format!("{prefix}{base}"), "{name}: URDF order");
            let (lower, upper) = if side == Side::Left && base == "index_metacarpal_joint" {
                (-upper, -lower)
            } else {
                (lower, upper)
            };
            assert!(
                (j.lower - lower).abs() < 1e-9 && (j.upper - upper).abs() < 1e-9,
                "{}",
                j.name
            );
            assert_eq!(j.side, side);
            // The only joint about another axis (y) is the index splay; the others about z bend, but for the
            // thumb yaw (CMC abduction, as on the 6-DoF hand).
            let rotation = &cb.vocabulary().rotation(j.rotation).unwrap().name;
            let want = if axis == "y" || base == "thumb_proximal_yaw_joint" {
                "abduction_adduction"
            } else {
                "flexion_extension"
            };
            assert_eq!(rotation, want, "{}", j.name);
        }
    }
    // The ActionNet column list names each joint of both hands exactly once.
    let mut cols: Vec<&str> = satdata::sources::actionnet::HAND12_JOINTS.to_vec();
    cols.sort_unstable();
    let mut joints: Vec<String> = ["fourier_12dof_left", "fourier_12dof_right"]
        .iter()
        .flat_map(|n| {
            cb.embodiment(n)
                .unwrap()
                .joints
                .iter()
                .map(|j| j.name.clone())
        })
        .collect();
    joints.sort_unstable();
    assert_eq!(cols, joints);
    // The composites put left arm, left hand, right arm, right hand, as for the 6-DoF hands.
    for (name, six) in [
        ("fourier_gr1_12dof", "fourier_gr1"),
        ("fourier_gr2_12dof", "fourier_gr2"),
    ] {
        let e = cb.embodiment(name).unwrap();
        let s = cb.embodiment(six).unwrap();
        assert_eq!(e.joints.len(), 38, "{name}");
        assert_eq!(e.joints[0].name, s.joints[0].name);
        assert_eq!(e.joints[7].name, "L_thumb_proximal_yaw_joint");
        assert_eq!(e.joints[19].name, s.joints[18].name, "right arm");
        assert_eq!(e.joints[26].name, "R_thumb_proximal_yaw_joint");
    }
}
