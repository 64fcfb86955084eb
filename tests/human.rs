//! `satdata ingest human`: the MANO and keypoint paths agree on a motion made from known joint angles, each
//! upstream layout ingests (committed samples, and the real Aria and DexCap files when ../shared is there),
//! bad input names the file and frame, and Python's pickles and numpy read what the project writes.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use arrow_array::types::{Float32Type, UInt32Type};
use glam::{DMat3, DQuat, DVec3};
use satdata::codebook::Codebook;
use satdata::shard::{Dataset, SampleView};
use satdata::sources::Source;
use satdata::sources::human::hand_model::{self, HandPose, HandSkeleton, JOINTS, Side};
use satdata::sources::human::mano::{NpzArray, write_npz};
use satdata::sources::human::pickle::{self, PyValue};
use satdata::sources::human::{HumanFormat, HumanOptions, HumanSource, samples};

/// Per (episode, anchor frame): joint name -> state value.
type States = BTreeMap<(String, u32), BTreeMap<String, f32>>;

fn read_states(dir: &Path) -> States {
    let cb = Codebook::builtin().unwrap();
    let ds = Dataset::open(dir).unwrap();
    let mut out = States::new();
    for reader in ds.readers().unwrap() {
        for g in 0..reader.num_row_groups() {
            let batch = reader.read_row_group(g, None).unwrap();
            let v = SampleView::new(&batch, reader.path());
            let episodes = v.strings("episode_id").unwrap();
            let embodiments = v.strings("embodiment").unwrap();
            let starts = v.primitive::<UInt32Type>("start_frame").unwrap();
            let state = v.list::<Float32Type>("state").unwrap();
            let index = v.tags("joint_index").unwrap();
            for row in 0..v.rows() {
                let emb = cb.embodiment(embodiments[row].as_deref().unwrap()).unwrap();
                let names = index
                    .row(row)
                    .iter()
                    .map(|&j| emb.joints[j as usize].name.clone());
                let values = names.zip(state.row(row).iter().copied()).collect();
                out.insert((episodes[row].clone().unwrap(), starts.value(row)), values);
            }
        }
    }
    out
}

fn ingest(inputs: &[PathBuf], options: HumanOptions, out: &Path) -> satdata::pipeline::RunSummary {
    let src = HumanSource::new(inputs.to_vec(), options).unwrap();
    let mut o = common::small_options();
    o.clouds.points = 64;
    common::build(&[&src], out, &o)
}

fn samples_dir() -> PathBuf {
    common::root().join("samples/human")
}

/// The two paths: a motion made from known angles (no twist, which keypoints cannot see), written as MANO
/// axis-angle (npz) and as 21 keypoints (npy), ingested, recovers the angles and the wrist pose.
#[test]
fn mano_and_keypoint_paths_recover_the_known_angles_within_a_degree() {
    let dir = tempfile::tempdir().unwrap();
    let n = 45;
    let times: Vec<f64> = (0..n).map(|k| k as f64 / 30.0).collect();
    let motions: Vec<(Side, Vec<HandPose>)> = vec![
        (
            Side::Right,
            samples::motion(
                n,
                30.0,
                DVec3::new(0.2, 0.1, 0.6),
                DMat3::from_rotation_y(0.7),
                0.3,
                false,
            ),
        ),
        (
            Side::Left,
            samples::motion(
                n,
                30.0,
                DVec3::new(-0.2, 0.1, 0.6),
                DMat3::from_rotation_x(-2.0),
                1.9,
                false,
            ),
        ),
    ];
    let npz = dir.path().join("mano/take.npz");
    std::fs::create_dir_all(npz.parent().unwrap()).unwrap();
    samples::write_mano_npz(
        &npz,
        &times,
        &motions
            .iter()
            .map(|(s, m)| (*s, m.as_slice(), vec![true; n]))
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let kp_dir = dir.path().join("kp");
    std::fs::create_dir_all(&kp_dir).unwrap();
    for (side, m) in &motions {
        let frames: Vec<_> = m
            .iter()
            .map(|p| Some(samples::keypoints(p, *side)))
            .collect();
        samples::write_keypoints_npy(
            &kp_dir.join(format!("take_{}.npy", side.as_str())),
            &frames,
            Some(&times),
        )
        .unwrap();
    }
    let out_m = dir.path().join("out_mano");
    let out_k = dir.path().join("out_kp");
    let sm = ingest(&[npz], HumanOptions::default(), &out_m);
    let sk = ingest(&[kp_dir], HumanOptions::default(), &out_k);
    assert_eq!((sm.episodes, sk.episodes), (2, 2));
    assert!(sm.skipped.is_empty() && sk.skipped.is_empty());
    let mano = read_states(&out_m);
    let kp = read_states(&out_k);
    let skeleton = HandSkeleton::builtin();
    let tolerance = 1f64.to_radians();
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for (side, m) in &motions {
        for ((episode, frame), values) in &mano {
            if !episode.ends_with(side.as_str()) {
                continue;
            }
            let truth = &m[*frame as usize];
            let kp_values = &kp[&(format!("take_{0}/{0}", side.as_str()), *frame)];
            // MANO episodes have twist, keypoint episodes do not.
            assert_eq!(values.len(), 54);
            assert_eq!(kp_values.len(), 39);
            for j in 0..JOINTS {
                for c in 0..3 {
                    let name = hand_model::joint_name(j, c);
                    let want = truth.angles[j][c];
                    let got = f64::from(values[&name]);
                    assert!(
                        (got - want).abs() < tolerance,
                        "{side:?} frame {frame} {name}: MANO {got} vs {want}"
                    );
                    worst = worst.max((got - want).abs());
                    if c < 2 {
                        let got_k = f64::from(kp_values[&name]);
                        assert!(
                            (got_k - want).abs() < tolerance,
                            "{side:?} frame {frame} {name}: keypoints {got_k} vs {want}"
                        );
                        worst = worst.max((got_k - want).abs());
                    }
                }
            }
            // Wrist: position and the 6D rotation of the documented wrist frame, equal on both paths.
            let frame_truth = skeleton.wrist_frame_from_global(&truth.global, *side);
            let want = hand_model::wrist_channels(&frame_truth, truth.wrist);
            for (i, (name, _)) in satdata::codebook::FLOATING_WRIST_CHANNELS
                .iter()
                .enumerate()
            {
                for (path, v) in [("MANO", values), ("keypoints", kp_values)] {
                    let got = f64::from(v[*name]);
                    assert!(
                        (got - want[i]).abs() < 1e-4,
                        "{path} {name} frame {frame}: {got} vs {}",
                        want[i]
                    );
                }
            }
            checked += 1;
        }
    }
    // Every anchor of both hands was compared (44 anchors per 45-frame episode).
    assert_eq!(checked, 2 * 44);
    println!("worst angle error over both paths: {:.2e} rad", worst);
    assert!(worst < 1e-4);
}

fn satdata_json(args: &[&str]) -> serde_json::Value {
    let text = common::ok(&common::satdata(args));
    serde_json::from_str(&text).unwrap()
}

fn ingest_sample(rel: &str, extra: &[&str]) -> (tempfile::TempDir, serde_json::Value) {
    let out = tempfile::tempdir().unwrap();
    let ds = out.path().join("ds");
    let input = samples_dir().join(rel);
    let mut args = vec![
        "--json",
        "ingest",
        "human",
        input.to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
        "-N",
        "128",
    ];
    args.extend_from_slice(extra);
    let s = satdata_json(&args);
    common::assert_valid(&ds);
    (out, s)
}

fn manifest(out: &tempfile::TempDir) -> serde_json::Value {
    let text = std::fs::read_to_string(out.path().join("ds/manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn hoi4d_sample_gives_world_frame_poses_clouds_and_the_task_instruction() {
    let (out, s) = ingest_sample("hoi4d", &[]);
    assert_eq!(s["episodes"], 1);
    assert_eq!(
        s["gaps"], 1,
        "frames 12-17 have no hand pose: the episode splits"
    );
    // 15 fps frames 0-11 and 18-29 (0.73 s each) resampled to 30 fps: 23 + 23 frames.
    assert_eq!(s["frames"], 46);
    assert_eq!(s["frames_without_cloud"], 0);
    let ds = Dataset::open(&out.path().join("ds")).unwrap();
    let reader = &ds.readers().unwrap()[0];
    let batch = reader.read_row_group(0, None).unwrap();
    let v = SampleView::new(&batch, reader.path());
    assert_eq!(
        v.strings("instruction").unwrap()[0].as_deref(),
        Some("pour all the water from the bottle into a mug")
    );
    assert_eq!(v.actions().unwrap().len_of(0), 54);
    let counts = v.point_counts().unwrap();
    assert_eq!(counts.row(0).unwrap(), &[128, 128]);

    // The wrist is MANO trans moved by the frame's camera pose (3Dseg/output.log, camera -> world).
    let src = HumanSource::new(vec![samples_dir().join("hoi4d")], HumanOptions::default()).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys.len(), 1);
    assert_eq!(keys[0].id, format!("{}/right", samples::HOI4D_SEQUENCE));
    let e = src.load(&keys[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 24);
    assert_eq!(e.clouds.len(), 24);
    let truth = samples::motion(
        30,
        15.0,
        DVec3::new(0.0, 0.05, 0.45),
        DMat3::from_rotation_x(-1.2),
        0.3,
        true,
    );
    let k = 20; // source frame 20 is episode frame 14 (12-17 are missing)
    assert!((e.timestamps[14] - 20.0 / 15.0).abs() < 1e-12);
    let world = samples::hoi4d_camera_pose(k).transform_point3(truth[k].wrist);
    let row = e.positions.frame(14);
    assert!((DVec3::new(row[0], row[1], row[2]) - world).length() < 1e-6);
    assert_eq!(e.metadata["hoi4d_category"], "bottle");
    // MANO twist is recovered (the HOI4D sample has twist).
    assert!((row[9 + 2] - truth[k].angles[0][2]).abs() < 1e-5);
    // Clouds are in the same world frame: the table lies 0.55-1.2 m in front of the first camera.
    assert!(
        e.clouds[0]
            .cloud
            .xyz
            .iter()
            .all(|p| p[2] > 0.5 && p[2] < 1.3)
    );

    // --instruction overrides the task definitions; --no-clouds skips depth.
    let (o, _) = ingest_sample("hoi4d", &["--instruction", "pour", "--no-clouds"]);
    let ds = Dataset::open(&o.path().join("ds")).unwrap();
    let reader = &ds.readers().unwrap()[0];
    let batch = reader.read_row_group(0, None).unwrap();
    let v = SampleView::new(&batch, reader.path());
    assert_eq!(
        v.strings("instruction").unwrap()[0].as_deref(),
        Some("pour")
    );
    assert_eq!(v.point_counts().unwrap().row(0), None);
}

fn copy_tree(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let p = entry.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_tree(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

#[test]
fn hoi4d_missing_depth_frame_and_bad_pickle_name_file_and_frame_and_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("hoi4d");
    std::fs::create_dir_all(&root).unwrap();
    copy_tree(&samples_dir().join("hoi4d"), &root);
    // A second sequence (task T1) whose depth frame 3 is missing, a third whose pickle 5 has a NaN.
    for (task, _) in [("T1", ()), ("T3", ())] {
        let seq = samples::HOI4D_SEQUENCE.replace("T2", task);
        for sub in [
            "handpose/refinehandpose_right",
            "HOI4D_release",
            "HOI4D_annotations",
        ] {
            let to = root.join(sub).join(&seq);
            std::fs::create_dir_all(&to).unwrap();
            copy_tree(&root.join(sub).join(samples::HOI4D_SEQUENCE), &to);
        }
    }
    let t1 = samples::HOI4D_SEQUENCE.replace("T2", "T1");
    std::fs::remove_file(
        root.join("HOI4D_release")
            .join(&t1)
            .join("align_depth/00003.png"),
    )
    .unwrap();
    let t3 = samples::HOI4D_SEQUENCE.replace("T2", "T3");
    let mut pose = vec![0.0f32; 48];
    pose[7] = f32::NAN;
    let bad = PyValue::Dict(vec![
        ("poseCoeff".into(), PyValue::F32(vec![48], pose)),
        ("beta".into(), PyValue::F32(vec![10], vec![0.0; 10])),
        ("trans".into(), PyValue::F32(vec![3], vec![0.0; 3])),
    ]);
    std::fs::write(
        root.join("handpose/refinehandpose_right")
            .join(&t3)
            .join("5.pickle"),
        pickle::write(&bad),
    )
    .unwrap();
    let s = ingest(&[root], HumanOptions::default(), &dir.path().join("out"));
    assert_eq!(s.episodes, 1);
    assert_eq!(s.skipped.len(), 2);
    let reasons: Vec<&str> = s.skipped.iter().map(|k| k.reason.as_str()).collect();
    assert!(
        reasons
            .iter()
            .any(|r| r.contains("00003.png") && r.contains("frame 3: missing depth frame")),
        "{reasons:?}"
    );
    assert!(
        reasons
            .iter()
            .any(|r| r.contains("5.pickle") && r.contains("frame 5: `poseCoeff`[7] is NaN")),
        "{reasons:?}"
    );
}

#[test]
fn arctic_sample_recovers_angles_and_mano_model_adds_the_mean() {
    let (_out, s) = ingest_sample("arctic", &[]);
    assert_eq!(s["episodes"], 2);
    let path = samples_dir().join("arctic/s01/box_grab_01.mano.npy");
    let src = HumanSource::new(vec![path.clone()], HumanOptions::default()).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(
        eps.iter().map(|e| e.id.as_str()).collect::<Vec<_>>(),
        ["box_grab_01/right", "box_grab_01/left"]
    );
    assert!(eps[0].metadata["mano_pose"].contains("hands_mean not added"));
    let dir = tempfile::tempdir().unwrap();
    let truth = samples::write_arctic(&dir.path().join("a.mano.npy"), 45).unwrap();
    for (e, t) in eps.iter().zip(&truth) {
        for f in [0, 17, 44] {
            for j in 0..JOINTS {
                for c in 0..3 {
                    let got = e.positions.frame(f)[9 + 3 * j + c];
                    assert!(
                        (got - t[f].angles[j][c]).abs() < 1e-5,
                        "{} frame {f} joint {j}.{c}",
                        e.id
                    );
                }
            }
        }
    }
    // A MANO model adds ARCTIC's hands_mean to every pose.
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &identity_components(), 0.1);
    let opts = HumanOptions {
        mano_models: vec![model],
        hands: vec![Side::Right],
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![path], opts).unwrap();
    let with_mean = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(with_mean.len(), 1);
    assert!(with_mean[0].metadata["mano_pose"].contains("MANO_RIGHT.pkl"));
    assert_ne!(
        with_mean[0].positions.frame(3)[9],
        eps[0].positions.frame(3)[9]
    );
}

fn identity_components() -> Vec<f32> {
    // An orthonormal basis: a signed permutation.
    let mut c = vec![0.0f32; 45 * 45];
    for i in 0..45 {
        c[i * 45 + (i * 7) % 45] = if i % 2 == 0 { 1.0 } else { -1.0 };
    }
    c
}

/// A stand-in for the user's MANO model: only the two arrays PCA poses need.
fn write_model(path: &Path, components: &[f32], mean: f32) {
    let v = PyValue::Dict(vec![
        (
            "hands_components".into(),
            PyValue::F32(vec![45, 45], components.to_vec()),
        ),
        ("hands_mean".into(), PyValue::F32(vec![45], vec![mean; 45])),
    ]);
    std::fs::write(path, pickle::write(&v)).unwrap();
}

/// PCA coefficients of `pose` for the signed-permutation basis: coeffs = (pose - mean) @ components^T.
fn pca_coeffs(pose: &[f64; 45], components: &[f32], mean: f64) -> Vec<f32> {
    (0..45)
        .map(|i| {
            (0..45)
                .map(|k| (pose[k] - mean) * f64::from(components[i * 45 + k]))
                .sum::<f64>() as f32
        })
        .collect()
}

#[test]
fn mano_npz_sample_and_pca_poses_need_the_users_model() {
    let (_out, s) = ingest_sample("mano_npz", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(s["gaps"], 1, "the left hand is invalid in frames 20-35");

    let dir = tempfile::tempdir().unwrap();
    let comps = identity_components();
    let n = 20;
    let times: Vec<f64> = (0..n).map(|k| k as f64 / 30.0).collect();
    let m = samples::motion(
        n,
        30.0,
        DVec3::new(0.0, 0.0, 0.5),
        DMat3::IDENTITY,
        0.0,
        true,
    );
    let (mut g, mut pca, mut t) = (Vec::new(), Vec::new(), Vec::new());
    for p in &m {
        let (gv, pv, tv) = samples::mano_parameters(p, Side::Right);
        g.extend(gv.map(|x| x as f32));
        pca.extend(pca_coeffs(&pv, &comps, 0.05));
        t.extend(tv.map(|x| x as f32));
    }
    let npz = dir.path().join("pca.npz");
    write_npz(
        &npz,
        &[
            NpzArray::F64("timestamps", vec![n], times),
            NpzArray::F32("right_global_orient", vec![n, 3], g),
            NpzArray::F32("right_pose_pca", vec![n, 45], pca),
            NpzArray::F32("right_trans", vec![n, 3], t),
        ],
    )
    .unwrap();
    // Without the model: refused with a clear message, nothing written.
    let out = common::satdata(&[
        "ingest",
        "human",
        npz.to_str().unwrap(),
        "--out",
        dir.path().join("o1").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("MANO PCA coefficients") && err.contains("--mano-model"),
        "{err}"
    );
    // With it: the angles come back.
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &comps, 0.05);
    let opts = HumanOptions {
        mano_models: vec![model],
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![npz.clone()], opts).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    for f in [0, 9, 19] {
        for j in 0..JOINTS {
            for c in 0..3 {
                assert!((e.positions.frame(f)[9 + 3 * j + c] - m[f].angles[j][c]).abs() < 1e-5);
            }
        }
    }
    // Unknown arrays, wrong shapes and NaN name the file, array and frame.
    let cases: Vec<(Vec<NpzArray>, &str)> = vec![
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_poses", vec![2, 45], vec![0.0; 90]),
            ],
            "unknown array `right_poses`",
        ),
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_global_orient", vec![2, 3], vec![0.0; 6]),
                NpzArray::F32("right_pose", vec![2, 44], vec![0.0; 88]),
                NpzArray::F32("right_trans", vec![2, 3], vec![0.0; 6]),
            ],
            "`right_pose` has shape [2, 44], expected [2, 45]",
        ),
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_global_orient", vec![2, 3], vec![0.0; 6]),
                NpzArray::F32("right_pose", vec![2, 45], vec![0.0; 90]),
                NpzArray::F32(
                    "right_trans",
                    vec![2, 3],
                    vec![0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0],
                ),
            ],
            "frame 1: `right_trans`[1] is NaN",
        ),
    ];
    for (k, (arrays, want)) in cases.into_iter().enumerate() {
        let p = dir.path().join(format!("bad{k}.npz"));
        write_npz(&p, &arrays).unwrap();
        let src = HumanSource::new(vec![p.clone()], HumanOptions::default()).unwrap();
        let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
        assert!(
            e.contains(&format!("bad{k}.npz")) && e.contains(want),
            "{e}"
        );
    }
}

#[test]
fn dexycb_labels_need_the_model_and_zero_poses_are_no_hand() {
    let dir = tempfile::tempdir().unwrap();
    let cam = dir
        .path()
        .join("20200709-subject-01/20200709_141754/836212060125");
    std::fs::create_dir_all(&cam).unwrap();
    let comps = identity_components();
    let m = samples::motion(
        40,
        30.0,
        DVec3::new(0.0, 0.0, 0.6),
        DMat3::IDENTITY,
        0.5,
        true,
    );
    for (k, p) in m.iter().enumerate() {
        let (g, pv, t) = samples::mano_parameters(p, Side::Right);
        let mut pose_m: Vec<f32> = g.map(|x| x as f32).to_vec();
        pose_m.extend(pca_coeffs(&pv, &comps, 0.0));
        pose_m.extend(t.map(|x| x as f32));
        if (10..25).contains(&k) {
            pose_m = vec![0.0; 51]; // no hand
        }
        write_npz(
            &cam.join(format!("labels_{k:06}.npz")),
            &[
                NpzArray::U8("seg", vec![4, 4], vec![0; 16]),
                NpzArray::F32("pose_m", vec![1, 51], pose_m),
                NpzArray::F32("joint_3d", vec![1, 21, 3], vec![0.0; 63]),
            ],
        )
        .unwrap();
    }
    let out = dir.path().join("out");
    let no_model = ingest(&[dir.path().to_path_buf()], HumanOptions::default(), &out);
    assert_eq!(no_model.episodes, 0);
    assert!(
        no_model.skipped[0].reason.contains("MANO PCA coefficients"),
        "{:?}",
        no_model.skipped
    );
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &comps, 0.0);
    let opts = HumanOptions {
        mano_models: vec![model],
        ..HumanOptions::default()
    };
    let s = ingest(
        std::slice::from_ref(&cam),
        opts.clone(),
        &dir.path().join("out2"),
    );
    assert_eq!((s.episodes, s.gaps), (1, 1));
    let src = HumanSource::new(vec![cam], opts).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 25);
    assert!((e.positions.frame(10)[9] - m[25].angles[0][0]).abs() < 1e-5);
}

#[test]
fn aria_sample_splits_at_invalid_hands() {
    let (_out, s) = ingest_sample("aria", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(
        s["gaps"], 1,
        "the left hand has confidence -1 in rows 20-30"
    );
    let m = manifest(&_out);
    assert_eq!(m["totals"]["segments"], 3);
    // Keypoint episodes: 9 wrist + 15 x (bend, splay).
    let src = HumanSource::new(vec![samples_dir().join("aria")], HumanOptions::default()).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(eps[0].joint_names.len(), 39);
    assert_eq!(eps[1].frames(), 45 - 11);
    // A higher threshold drops the right hand's early rows (confidence 0.9 + 0.001 k).
    let opts = HumanOptions {
        min_confidence: 0.92,
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![samples_dir().join("aria")], opts).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(eps[0].frames(), 45 - 20);
}

#[test]
fn aria_bad_rows_and_columns_name_the_file_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(samples_dir().join("aria/hand_tracking_results.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[4].split(',').map(String::from).collect();
    cells[5] = "nan".into(); // left landmark 1, row 3
    lines[4] = cells.join(",");
    let p = dir.path().join("nan.csv");
    std::fs::write(&p, lines.join("\n")).unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("nan.csv") && e.contains("frame 3: left landmark 1 is not finite"),
        "{e}"
    );
    let p = dir.path().join("extra.csv");
    std::fs::write(
        &p,
        text.replacen("tracking_timestamp_us", "tracking_timestamp_us,extra", 1),
    )
    .unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("unknown column `extra`"), "{e}");
}

fn quat_col(h: &csv::StringRecord, row: &csv::StringRecord, side: &str) -> DQuat {
    let g = |n: String| -> f64 { row[h.iter().position(|x| x == n).unwrap()].parse().unwrap() };
    DQuat::from_xyzw(
        g(format!("qx_{side}_device_wrist")),
        g(format!("qy_{side}_device_wrist")),
        g(format!("qz_{side}_device_wrist")),
        g(format!("qw_{side}_device_wrist")),
    )
}

/// The real MPS files: confidence -1 hands are left out, the wrist is landmark 5, the wrist frame built
/// from the landmarks keeps one fixed rotation to MPS's own wrist pose in every frame (so the landmark
/// order is read right), and the angles lie within the codebook limits.
#[test]
fn real_aria_mps_files_v1_and_v2() {
    let Some(shared) = common::shared("real Aria MPS files") else {
        return;
    };
    let dir = shared.join("conformance/aria_mps");
    let cb = Codebook::builtin().unwrap();
    for name in [
        "hand_tracking_results_v1.csv",
        "hand_tracking_results_v2.csv",
    ] {
        let path = dir.join(name);
        let src = HumanSource::new(vec![path.clone()], HumanOptions::default()).unwrap();
        let keys = src.list().unwrap();
        assert_eq!(keys.len(), 1);
        let eps = src.load(&keys[0]).unwrap();
        let frames: Vec<usize> = eps.iter().map(|e| e.frames()).collect();
        assert_eq!(
            frames,
            [3, 3],
            "{name}: right rows 1, 2, 4 and left rows 0-2 are valid"
        );
        let mut rdr = csv::Reader::from_path(&path).unwrap();
        let h = rdr.headers().unwrap().clone();
        let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
        for (e, valid_rows) in eps.iter().zip([[1usize, 2, 4], [0, 1, 2]]) {
            let side = if e.embodiment == "mano_right" {
                "right"
            } else {
                "left"
            };
            let emb = cb.embodiment(&e.embodiment).unwrap();
            let mut first: Option<DMat3> = None;
            for (f, &r) in valid_rows.iter().enumerate() {
                let row = e.positions.frame(f);
                let t: f64 = rows[r][0].parse().unwrap();
                assert!((e.timestamps[f] - t * 1e-6).abs() < 1e-9);
                let lm5 = |a: &str| -> f64 {
                    rows[r][h
                        .iter()
                        .position(|x| x == format!("t{a}_{side}_landmark_5_device"))
                        .unwrap()]
                    .parse()
                    .unwrap()
                };
                assert!((row[0] - lm5("x")).abs() < 1e-9 && (row[2] - lm5("z")).abs() < 1e-9);
                let x = DVec3::new(row[3], row[4], row[5]);
                let y = DVec3::new(row[6], row[7], row[8]);
                let ours = DMat3::from_cols(x, y, x.cross(y));
                let rel = DMat3::from_quat(quat_col(&h, &rows[r], side)).transpose() * ours;
                match first {
                    None => first = Some(rel),
                    Some(r0) => {
                        let angle = DQuat::from_mat3(&(r0.transpose() * rel))
                            .angle_between(DQuat::IDENTITY);
                        assert!(
                            angle < 3f64.to_radians(),
                            "{name} {side} row {r}: {:.2} deg",
                            angle.to_degrees()
                        );
                    }
                }
                for (k, name) in e.joint_names.iter().enumerate().skip(9) {
                    let j = &emb.joints[emb.joint_index(name).unwrap()];
                    assert!(row[k] >= j.lower && row[k] <= j.upper, "{name}: {}", row[k]);
                }
            }
        }
    }
    // The wrist-and-palm file has no finger landmarks: a clear refusal.
    let src = HumanSource::new(
        vec![dir.join("wrist_and_palm_poses.csv")],
        HumanOptions::default(),
    )
    .unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("use hand_tracking_results.csv"), "{e}");
    // The whole MPS folder: summary.json and wrist_and_palm_poses*.csv are not inputs.
    let src = HumanSource::new(vec![dir], HumanOptions::default()).unwrap();
    let ids: Vec<String> = src.list().unwrap().into_iter().map(|k| k.id).collect();
    assert_eq!(
        ids,
        ["hand_tracking_results_v1", "hand_tracking_results_v2"]
    );
}

#[test]
fn egoexo4d_sample_and_unknown_keypoints() {
    let (_out, s) = ingest_sample("egoexo4d", &[]);
    assert_eq!(s["episodes"], 2);
    let src = HumanSource::new(
        vec![samples_dir().join("egoexo4d")],
        HumanOptions::default(),
    )
    .unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(
        eps[1].frames(),
        30 - 7,
        "the left hand is not annotated in frames 10-16"
    );
    assert!((eps[1].timestamps[10] - 17.0 / 30.0).abs() < 1e-12);
    let truth = samples::motion(
        30,
        30.0,
        DVec3::new(1.2, 0.4, 0.9),
        DMat3::from_rotation_z(2.0),
        0.4,
        false,
    );
    assert!((eps[0].positions.frame(5)[9] - truth[5].angles[0][0]).abs() < 1e-4);

    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("take.json");
    let text = std::fs::read_to_string(samples_dir().join("egoexo4d/take_0001.json")).unwrap();
    std::fs::write(
        &p,
        text.replacen("\"right_index_2\"", "\"right_index_5\"", 1),
    )
    .unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("take.json") && e.contains("frame 0: unknown keypoint `right_index_5`"),
        "{e}"
    );
}

#[test]
fn keypoint_npy_sample_nan_frames_and_bad_shapes() {
    let (_out, s) = ingest_sample("keypoints", &[]);
    assert_eq!(s["episodes"], 1);
    assert_eq!(
        s["gaps"], 0,
        "three NaN frames (0.13 s) are a short gap, interpolated"
    );
    let src = HumanSource::new(
        vec![samples_dir().join("keypoints")],
        HumanOptions::default(),
    )
    .unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 37);
    assert_eq!(e.embodiment, "mano_right");
    assert!(
        (e.timestamps[0] - 10.0).abs() < 1e-12,
        "times from right_pinch.timestamps.npy"
    );

    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("left_hand.npy");
    let mut v = vec![0.0f32; 2 * 63];
    v[63 + 10] = f32::NAN;
    satdata::sources::npy::write_npy(&p, &[2, 21, 3], &v).unwrap();
    let src = HumanSource::new(vec![p.clone()], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("frame 1: keypoint 3 coordinate 1 is NaN"), "{e}");
    satdata::sources::npy::write_npy(&p, &[2, 20, 3], &vec![0.0f32; 120]).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("shape [2, 20, 3], expected (T, 21, 3)"), "{e}");
    // All-zero keypoints: no palm, named.
    satdata::sources::npy::write_npy(&p, &[2, 21, 3], &vec![0.0f32; 126]).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("frame 0: left hand: keypoints 1 and 2 coincide")
            || e.contains("do not span a palm"),
        "{e}"
    );
}

#[test]
fn dexcap_sample_has_both_hands_and_clouds() {
    let (_out, s) = ingest_sample("dexcap", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(s["frames_without_cloud"], 0);
    let src =
        HumanSource::new(vec![samples_dir().join("dexcap")], HumanOptions::default()).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys[0].id, "recording");
    let eps = src.load(&keys[0]).unwrap();
    assert_eq!(eps[0].clouds.len(), 6);
    // The depth band, 160 x 60 px, at the automatic stride 7 of 1280x720 images: 23 x 8 pixels.
    assert_eq!(eps[0].clouds[0].cloud.len(), 23 * 8);
}

/// The real DexCap frame: 1280x720 depth at DexCap's intrinsics, both hands' 21 joints.
#[test]
fn real_dexcap_frame() {
    let Some(shared) = common::shared("the real DexCap frame") else {
        return;
    };
    let dir = shared.join("conformance/dexcap_raw_frame");
    let opts = HumanOptions {
        depth: satdata::sources::human::depth::DepthOptions {
            stride: 1,
            ..HumanOptions::default().depth
        },
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![dir.clone()], opts).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(eps.len(), 2);
    let img = satdata::sources::human::depth::read_depth_png(&dir.join("frame_0/depth_image.png"))
        .unwrap();
    assert_eq!((img.width, img.height), (1280, 720));
    let in_range = img
        .depth
        .iter()
        .filter(|&&d| d != 0 && (0.1..=2.0).contains(&(f64::from(d) * 0.001)))
        .count();
    let cloud = &eps[0].clouds[0].cloud;
    assert_eq!(
        cloud.len(),
        in_range,
        "every pixel within 0.1-2 m becomes a point"
    );
    assert!(cloud.len() > 100_000);
    let cb = Codebook::builtin().unwrap();
    for e in &eps {
        let emb = cb.embodiment(&e.embodiment).unwrap();
        let row = e.positions.frame(0);
        // Wrist = the recorded hand joint 0; angles within the codebook limits.
        let side = if e.embodiment == "mano_right" {
            "right"
        } else {
            "left"
        };
        let first =
            std::fs::read_to_string(dir.join(format!("frame_0/{side}_hand_joint.txt"))).unwrap();
        let x0: f64 = first.split_whitespace().next().unwrap().parse().unwrap();
        assert!((row[0] - x0).abs() < 1e-12);
        for (k, name) in e.joint_names.iter().enumerate().skip(9) {
            let j = &emb.joints[emb.joint_index(name).unwrap()];
            assert!(
                row[k] >= j.lower && row[k] <= j.upper,
                "{}: {name} = {}",
                e.id,
                row[k]
            );
        }
    }
    // The pipeline's preparation: FPS to 1,024 points, in FPS order.
    let prepared = satdata::pointcloud::prepare(
        cloud,
        &satdata::pointcloud::CloudOptions {
            points: 1024,
            crop: None,
            voxel: Some(0.01),
        },
    );
    assert_eq!(prepared.count, 1024);
    let order = satdata::pointcloud::farthest_point_sampling_reference(&prepared.xyz, 64, 0);
    assert_eq!(order, (0..64).collect::<Vec<u32>>());
}

#[test]
fn explicit_format_and_hand_filters() {
    let src = HumanSource::new(
        vec![samples_dir()],
        HumanOptions {
            format: Some(HumanFormat::Egoexo4d),
            hands: vec![Side::Left],
            ..HumanOptions::default()
        },
    )
    .unwrap();
    let keys = src.list().unwrap();
    assert_eq!(
        keys.iter().map(|k| k.id.as_str()).collect::<Vec<_>>(),
        ["egoexo4d/take_0001"]
    );
    let eps = src.load(&keys[0]).unwrap();
    assert_eq!(eps.len(), 1);
    assert_eq!(eps[0].embodiment, "mano_left");
    // The whole samples tree, detected: every layout once.
    let src = HumanSource::new(vec![samples_dir()], HumanOptions::default()).unwrap();
    assert_eq!(src.list().unwrap().len(), 7);
    let e = HumanSource::new(
        vec![common::root().join("codebook")],
        HumanOptions::default(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("no human-demonstration input found here"), "{e}");
}

/// Python's pickle and numpy are the producers and consumers of these layouts: numpy pickles of
/// protocols 2, 4 and 5 read here, and the project's pickles, .mano.npy and .npz load in numpy.
#[test]
fn python_pickles_and_numpy_interoperate() {
    let Some(py) = common::python_with(&["numpy"], "pickle/numpy interoperability") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import pickle, sys, numpy as np
d = sys.argv[1]
pose = (np.arange(48) * 0.01).astype(np.float32)
for proto in (2, 4, 5):
    for dt in (np.float32, np.float64):
        with open(f"{d}/p{proto}_{np.dtype(dt).name}.pickle", "wb") as f:
            pickle.dump({"poseCoeff": pose.astype(dt), "beta": np.zeros(10, dt),
                         "trans": np.array([0.1, -0.2, 0.5], dt), "kps2D": np.ones((21, 2), dt)}, f, protocol=proto)
"#;
    let out = Command::new(&py)
        .args(["-c", script, dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for proto in [2, 4, 5] {
        for dt in ["float32", "float64"] {
            let p = dir.path().join(format!("p{proto}_{dt}.pickle"));
            let (f, beta) = satdata::sources::human::mano::read_hoi4d_frame(&p, 0, 0.0).unwrap();
            assert_eq!(beta.len(), 10);
            assert!(
                (f.pose[44] - 0.47).abs() < 1e-6 && (f.global.y - 0.01).abs() < 1e-6,
                "{proto} {dt}"
            );
            assert!((f.trans.y + 0.2).abs() < 1e-6);
        }
    }
    let check = r#"
import pickle, sys, numpy as np, warnings, zipfile
warnings.simplefilter("ignore")
s = sys.argv[1]
with open(f"{s}/hoi4d/handpose/refinehandpose_right/ZY20210800001/H1/C5/N12/S100/s01/T2/0.pickle", "rb") as f:
    d = pickle.load(f)
assert d["poseCoeff"].dtype == np.float32 and d["poseCoeff"].shape == (48,), d
assert d["kps2D"].shape == (21, 2)
a = np.load(f"{s}/arctic/s01/box_grab_01.mano.npy", allow_pickle=True).item()
assert a["right"]["pose"].shape == (45, 45) and a["left"]["rot"].shape == (45, 3)
z = np.load(f"{s}/mano_npz/bimanual_wave.npz")
assert z["right_pose"].shape == (60, 45) and z["left_valid"].sum() == 60 - 16
assert zipfile.ZipFile(f"{s}/mano_npz/bimanual_wave.npz").testzip() is None
k = np.load(f"{s}/keypoints/right_pinch.npy")
assert k.shape == (40, 21, 3) and np.isnan(k[15:18]).all() and not np.isnan(k[:15]).any()
print(float(d["poseCoeff"][3]), float(a["right"]["pose"][17, 4]))
"#;
    let out = Command::new(&py)
        .args(["-c", check, samples_dir().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The values numpy sees are the skeleton's MANO parameters.
    let text = String::from_utf8_lossy(&out.stdout);
    let vals: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let hoi = samples::motion(
        30,
        15.0,
        DVec3::new(0.0, 0.05, 0.45),
        DMat3::from_rotation_x(-1.2),
        0.3,
        true,
    );
    let (_, p, _) = samples::mano_parameters(&hoi[0], Side::Right);
    assert!((vals[0] - p[0]).abs() < 1e-6);
    let dir2 = tempfile::tempdir().unwrap();
    let arctic = samples::write_arctic(&dir2.path().join("a.mano.npy"), 45).unwrap();
    let (_, p, _) = samples::mano_parameters(&arctic[0][17], Side::Right);
    assert!((vals[1] - p[4]).abs() < 1e-6);
}
