//! `ingest sim`: DP3 / 3D ManiFlow zarr stores and Minari / D4RL HDF5 files from samples/sim.
//!
//! Covers episode counts, D_a, joint tags, the values of a known frame, sample counts for a given T and
//! stride, bit-for-bit agreement with the Python `zarr` / `h5py` readers, byte-exact regeneration of the
//! samples, and bad input (missing key, action width, corrupt chunk, non-increasing episode_ends) failing
//! alone with the store, key and episode named.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use satdata::codebook::Codebook;
use satdata::pipeline::IngestOptions;
use satdata::shard::{SampleView, ShardReader};
use satdata::sources::Source;
use satdata::sources::sim::zarr::{DataType, ZarrStore};
use satdata::sources::sim::{SimOptions, SimSource, SuccessRule};

fn sample(name: &str) -> PathBuf {
    common::root().join("samples/sim").join(name)
}

fn source(inputs: &[&Path], preset: Option<&str>) -> Result<SimSource, String> {
    SimSource::new(
        SimOptions {
            inputs: inputs.iter().map(|p| p.to_path_buf()).collect(),
            preset: preset.map(str::to_string),
            success: SuccessRule::default(),
            keep_origin_points: false,
        },
        &Codebook::builtin().unwrap(),
    )
    .map_err(|e| e.to_string())
}

/// Copies a directory tree.
/// An array's values as little-endian bytes, as NumPy stores them (`None` for a dtype the tests don't use).
fn le_bytes(arr: &satdata::sources::sim::zarr::ZarrArray) -> Option<Vec<u8>> {
    fn bytes<T: Copy, const N: usize>(v: Vec<T>, f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
        v.into_iter().flat_map(f).collect()
    }
    Some(match arr.dtype() {
        DataType::Float(4) => bytes(arr.read_all::<f32>().unwrap(), f32::to_le_bytes),
        DataType::Float(8) => bytes(arr.read_all::<f64>().unwrap(), f64::to_le_bytes),
        DataType::Int(8) => bytes(arr.read_all::<i64>().unwrap(), i64::to_le_bytes),
        DataType::UInt(1) => arr
            .read_all::<f64>()
            .unwrap()
            .iter()
            .map(|v| *v as u8)
            .collect(),
        _ => return None,
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dst = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dst);
        } else {
            std::fs::copy(&p, &dst).unwrap();
        }
    }
}

/// Options with no resampling at 50 Hz (the DP3 Adroit rate), T = 8, stride `stride`.
fn options(stride: usize, max_pad: usize) -> IngestOptions {
    let mut o = common::small_options();
    o.resample.fps = 50.0;
    o.chunk.horizon = 8;
    o.chunk.stride = stride;
    o.chunk.max_pad = max_pad;
    o.clouds.points = 32;
    o
}

#[test]
fn adroit_door_zarr_episodes_joints_and_a_known_frame() {
    let src = source(&[&sample("adroit_door_expert.zarr")], None).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys.len(), 3, "meta/episode_ends = [40, 73, 120]");
    assert_eq!(keys[1].id, "adroit_door_expert/ep0001");
    let ep = src.load(&keys[1]).unwrap().remove(0);
    assert_eq!(ep.frames(), 33);
    assert_eq!(ep.embodiment, "adroit");
    assert_eq!(ep.joint_names.len(), 28, "D_a = the door action width");
    assert_eq!(
        &ep.joint_names[..5],
        ["ARTz", "ARRx", "ARRy", "ARRz", "WRJ1"]
    );
    assert_eq!(ep.joint_names[27], "THJ0");
    assert_eq!(ep.timestamps[1], 0.02, "DP3 Adroit: 50 Hz");
    assert_eq!(
        ep.instruction.as_deref().unwrap().split(':').next(),
        Some("open the door")
    );
    // Row 40 (episode 1, frame 0) as the Python zarr package reads it: action[40][0] = 0.3130919933319092,
    // action[40][3] = 0.19901570677757263, action[40][4] = 0.32893168926239014, state[40][0] =
    // 0.09200867265462875, point_cloud[40][0] = (-0.03485897555947304, -0.05868592,
    // 0.1735718846321106).
    let a = ep.actions.as_ref().unwrap().frame(0);
    let p = ep.positions.frame(0);
    // ARTz: ctrlrange [-0.3, 0.5].
    let artz = -0.3 + (0.3130919933319092 + 1.0) / 2.0 * 0.8;
    assert!((a[0] - artz).abs() < 1e-12, "{}", a[0]);
    assert_eq!(p[0], a[0], "ARTz is not in DP3's state: position = target");
    // ARRz: ctrlrange [-1, 2] (the codebook's ARRz range covers the door task's).
    let arrz = -1.0 + (0.19901570677757263 + 1.0) / 2.0 * 3.0;
    assert!((a[3] - arrz).abs() < 1e-12, "{}", a[3]);
    // WRJ1: ctrlrange [-0.524, 0.175] (DAPG_assets.xml); its position is state column 0.
    let wrj1 = -0.524 + (0.32893168926239014 + 1.0) / 2.0 * 0.699;
    assert!((a[4] - wrj1).abs() < 1e-12, "{}", a[4]);
    assert_eq!(p[4], 0.09200867265462875);
    assert_eq!(
        ep.clouds[0].cloud.xyz[0],
        [-0.034858976, -0.05868592, 0.17357188]
    );
    assert_eq!(ep.clouds.len(), 33);
    assert_eq!(ep.clouds[0].cloud.len(), 64);
    assert!(ep.clouds[0].cloud.rgb.is_none());
    assert_eq!(
        ep.metadata["positions"],
        "state (24 joints), actions (4 joints)"
    );
    // Every target of this episode lies inside the codebook limits: nothing was clamped.
    assert!(
        !ep.metadata.contains_key("clamped_values"),
        "{:?}",
        ep.metadata.get("clamped_values")
    );
    assert_eq!(
        ep.metadata["img"],
        "present in the store, not stored in shards"
    );
}

#[test]
fn sample_counts_follow_t_and_stride_and_tags_come_from_the_codebook() {
    let src = source(&[&sample("adroit_door_expert.zarr")], None).unwrap();
    let out = tempfile::tempdir().unwrap();
    // Recorded actions, T = 8, stride 4, up to 7 padded steps: anchors 0, 4, ... < frames:
    // ceil(40/4) + ceil(33/4) + ceil(47/4) = 10 + 9 + 12.
    let s = common::build(&[&src], out.path(), &options(4, 7));
    assert_eq!((s.episodes, s.frames, s.samples), (3, 120, 31));
    // No padding: anchors 0, 4, ... <= frames - 8: 9 + 7 + 10.
    let out2 = tempfile::tempdir().unwrap();
    let s2 = common::build(&[&src], out2.path(), &options(4, 0));
    assert_eq!(s2.samples, 26);

    let cb = Codebook::builtin().unwrap();
    let emb = cb.embodiment("adroit").unwrap();
    let r = ShardReader::open(&out.path().join("shards/shard-00000.parquet")).unwrap();
    let batch = r.read_row_group(0, None).unwrap();
    let v = SampleView::new(&batch, r.path());
    let index = v.tags("joint_index").unwrap();
    let function = v.tags("joint_function").unwrap();
    let rotation = v.tags("joint_rotation").unwrap();
    let e = v.tags("joint_embodiment").unwrap();
    assert_eq!(index.row(0).len(), 28);
    for (k, &j) in index.row(0).iter().enumerate() {
        let joint = &emb.joints[usize::from(j)];
        assert_eq!(e.row(0)[k], emb.id);
        assert_eq!(function.row(0)[k], joint.function, "{}", joint.name);
        assert_eq!(rotation.row(0)[k], joint.rotation, "{}", joint.name);
    }
    // Arm base first (ARTz is joint 2 of the adroit embodiment), then the hand.
    assert_eq!(&index.row(0)[..5], &[2, 3, 4, 5, 6]);
    common::assert_valid(out.path());
}

#[test]
fn dexart_colours_and_bidexhands_widths() {
    let src = source(&[&sample("dexart_laptop_expert.zarr")], None).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys.len(), 2);
    let ep = src.load(&keys[0]).unwrap().remove(0);
    assert_eq!(ep.joint_names.len(), 22);
    assert_eq!(ep.joint_names[0], "joint1");
    assert_eq!(ep.joint_names[21], "joint_15.0");
    let rgb = ep.clouds[0].cloud.rgb.as_ref().expect("xyz + rgb cloud");
    assert_eq!(rgb.len(), 48);
    // Arm targets are the next frame's measured arm positions (state columns 0..6).
    let a = ep.actions.as_ref().unwrap();
    assert_eq!(a.frame(0)[..6], ep.positions.frame(1)[..6]);
    assert_eq!(
        a.frame(29)[..6],
        ep.positions.frame(29)[..6],
        "last frame holds"
    );

    let src = source(&[&sample("bidexhands_handover.zarr")], None).unwrap();
    let ep = src.load(&src.list().unwrap()[1]).unwrap().remove(0);
    assert_eq!(ep.frames(), 31);
    assert_eq!(ep.joint_names.len(), 40);
    assert_eq!(ep.joint_names[0], "robot0:WRJ1");
    assert_eq!(ep.joint_names[20], "robot1:WRJ1");
    assert_eq!(
        ep.positions,
        *ep.actions.as_ref().unwrap(),
        "no state layout: positions = actions"
    );
    assert_eq!(ep.timestamps[3], 3.0 / 60.0);
}

#[test]
fn bad_zarr_input_fails_alone_naming_store_key_and_episode() {
    let good = sample("adroit_door_expert.zarr");
    let tmp = tempfile::tempdir().unwrap();

    // Corrupt chunk: data/action/1.0 holds rows 32..64, read by episodes 0 (0..40) and 1 (40..73).
    let corrupt = tmp.path().join("corrupt.zarr");
    copy_dir(&good, &corrupt);
    std::fs::write(
        corrupt.join("data/action/1.0"),
        b"not a blosc frame at all, just bytes",
    )
    .unwrap();
    // Non-increasing episode_ends: [40, 30, 120] as a raw chunk.
    let ends = tmp.path().join("ends.zarr");
    copy_dir(&good, &ends);
    let zarray = ends.join("meta/episode_ends/.zarray");
    let meta = std::fs::read_to_string(&zarray).unwrap();
    let meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    let mut meta = meta.as_object().unwrap().clone();
    meta.insert("compressor".into(), serde_json::Value::Null);
    std::fs::write(&zarray, serde_json::to_string(&meta).unwrap()).unwrap();
    let raw: Vec<u8> = [40i64, 30, 120]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(ends.join("meta/episode_ends/0"), raw).unwrap();
    // Missing key: no data/state.
    let nostate = tmp.path().join("nostate.zarr");
    copy_dir(&good, &nostate);
    std::fs::remove_dir_all(nostate.join("data/state")).unwrap();

    let src = source(&[&corrupt, &ends, &nostate, &good], Some("adroit_door")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let s = common::build(&[&src], out.path(), &options(1, 7));
    let reasons = |ep: &str| -> String {
        s.skipped
            .iter()
            .find(|k| k.episode == ep)
            .map(|k| k.reason.clone())
            .unwrap_or_else(|| panic!("{ep} not skipped: {:?}", s.skipped))
    };
    // corrupt: ep 0 and 1 fail, ep 2 (rows 73..120, chunks 2 and 3) is written.
    for ep in ["corrupt/ep0000", "corrupt/ep0001"] {
        let r = reasons(ep);
        assert!(
            r.contains("corrupt.zarr")
                && r.contains("data/action")
                && r.contains("chunk 1.0 is corrupt"),
            "{r}"
        );
        assert!(
            r.contains(&format!("episode {}", &ep[ep.len() - 1..])),
            "{r}"
        );
    }
    let r = reasons("ends/ep0001");
    assert!(
        r.contains("ends.zarr")
            && r.contains("meta/episode_ends")
            && r.contains("episode 1")
            && r.contains("must increase"),
        "{r}"
    );
    for k in 0..3 {
        let r = reasons(&format!("nostate/ep000{k}"));
        assert!(
            r.contains("nostate.zarr")
                && r.contains("data/state")
                && r.contains("missing array")
                && r.contains(&format!("episode {k}")),
            "{r}"
        );
    }
    assert_eq!(s.skipped.len(), 2 + 1 + 3);
    // Written: corrupt ep2, ends ep0 and ep2 (rows 40..120), all three good episodes.
    assert_eq!(s.episodes, 1 + 2 + 3);
    assert_eq!(s.frames, 47 + (40 + 80) + 120);

    // An action width the preset does not map: every episode of that store names data/action.
    let src = source(&[&good], Some("adroit_hammer")).unwrap();
    let err = src.load(&src.list().unwrap()[2]).unwrap_err().to_string();
    assert!(
        err.contains("adroit_door_expert.zarr")
            && err.contains("episode 2")
            && err.contains("data/action")
            && err.contains("shape [120, 28]")
            && err.contains("maps 26 action columns"),
        "{err}"
    );
}

#[test]
fn user_preset_files_need_no_recompile() {
    let text =
        std::fs::read_to_string(common::root().join("presets/sim/adroit_door.toml")).unwrap();
    let text = text
        .replace("name = \"adroit_door\"", "name = \"my_door\"")
        .replace("rate_hz = 50.0", "rate_hz = 25.0");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("my_door.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.path().join("ds");
    let json = common::ok(&common::satdata(&[
        "--json",
        "ingest",
        "sim",
        sample("adroit_door_expert.zarr").to_str().unwrap(),
        "--preset",
        file.to_str().unwrap(),
        "--fps",
        "25",
        "--out",
        out.to_str().unwrap(),
        "-N",
        "16",
    ]));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["episodes"], 3);
    assert_eq!(v["frames"], 120, "25 Hz data at 25 fps: no resampling");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(
        manifest["sources"][0]["options"]["stores"][0]["preset"],
        "my_door"
    );
    // A broken preset is an error naming it.
    std::fs::write(&file, "name = \"x\"\n").unwrap();
    let o = common::satdata(&[
        "ingest",
        "sim",
        sample("adroit_door_expert.zarr").to_str().unwrap(),
        "--preset",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("my_door.toml") && e.contains("preset"), "{e}");
}

/// Python that dumps every array of the named zarr stores: one raw little-endian file per array plus
/// index.json with dtype and shape.
const DUMP_ZARR: &str = r#"
import json, os, sys, zarr
out = sys.argv[1]
index = {}
for store in sys.argv[2:]:
    root = zarr.open(store, mode="r")
    def visit(name, obj):
        if isinstance(obj, zarr.Array):
            a = obj[:]
            key = os.path.basename(store) + "/" + name
            fname = key.replace("/", "__")
            a.astype(a.dtype.newbyteorder("<")).tofile(os.path.join(out, fname))
            index[key] = {"dtype": a.dtype.str, "shape": list(a.shape), "file": fname}
    root.visititems(visit)
json.dump(index, open(os.path.join(out, "index.json"), "w"))
"#;

#[test]
fn every_zarr_array_matches_the_python_zarr_reader_bit_for_bit() {
    let Some(py) = common::python_with(&["zarr", "numcodecs"], "zarr bit-for-bit comparison")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let stores = [
        "adroit_door_expert.zarr",
        "dexart_laptop_expert.zarr",
        "bidexhands_handover.zarr",
    ];
    let mut cmd = Command::new(py);
    cmd.args(["-c", DUMP_ZARR, dir.path().to_str().unwrap()]);
    for s in stores {
        cmd.arg(sample(s));
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("index.json")).unwrap())
            .unwrap();
    let index = index.as_object().unwrap();
    assert_eq!(index.len(), 6 + 5 + 4, "every array of the three stores");
    for (key, info) in index {
        let (store, array) = key.split_once('/').unwrap();
        let zs = ZarrStore::open(&sample(store)).unwrap();
        let arr = zs.array(array).unwrap();
        let shape: Vec<usize> = info["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(arr.shape(), &shape[..], "{key}");
        let expected = std::fs::read(dir.path().join(info["file"].as_str().unwrap())).unwrap();
        let ours =
            le_bytes(&arr).unwrap_or_else(|| panic!("{key}: unexpected dtype {:?}", arr.dtype()));
        assert!(
            ours == expected,
            "{key}: satdata's values differ from zarr's"
        );
    }
}

#[cfg(feature = "hdf5")]
mod hdf5 {
    use super::*;
    use satdata::sources::sim::hdf5::Hdf5Store;

    #[test]
    fn minari_success_filter_keeps_successful_episodes_and_counts_the_rest() {
        let src = source(&[&sample("door-human-v2")], None).unwrap();
        let c = src.filter_counts();
        assert_eq!((c.kept, c.dropped), (2, 2));
        let keys = src.list().unwrap();
        assert_eq!(
            keys.iter().map(|k| k.id.as_str()).collect::<Vec<_>>(),
            ["door-human-v2/episode_0", "door-human-v2/episode_2"]
        );
        let ep = src.load(&keys[1]).unwrap().remove(0);
        assert_eq!(
            ep.frames(),
            18,
            "T actions (the T + 1st observation is dropped)"
        );
        assert_eq!(ep.joint_names.len(), 28);
        assert_eq!(ep.timestamps[1], 0.01, "Minari Adroit: 100 Hz");
        assert_eq!(ep.metadata["dataset_id"], "D4RL/door/human-v2");
        // Positions: observation columns 0..27 are ARRx, ARRy, ARRz and the 24 hand joints; ARTz (not
        // observed) takes its target.
        let h = Hdf5Store::open(&sample("door-human-v2")).unwrap();
        let raw = h.episode(2).unwrap();
        assert_eq!(ep.positions.frame(5)[1], raw.observations[5 * 39]);
        assert_eq!(ep.positions.frame(5)[4], raw.observations[5 * 39 + 3]);
        assert_eq!(
            ep.positions.frame(5)[0],
            ep.actions.as_ref().unwrap().frame(5)[0]
        );

        // The CLI prints the counts; --keep-all keeps everything.
        let out = tempfile::tempdir().unwrap();
        let run = |extra: &[&str]| {
            let ds = out.path().join(format!("d{}", extra.len()));
            let input = sample("door-human-v2");
            let mut args = vec![
                "ingest",
                "sim",
                input.to_str().unwrap(),
                "--out",
                ds.to_str().unwrap(),
                "-N",
                "16",
            ];
            args.extend(extra);
            common::ok(&common::satdata(&args))
        };
        let text = run(&[]);
        assert!(
            text.contains("success filter: kept 2 episode(s), dropped 2 unsuccessful"),
            "{text}"
        );
        let text = run(&["--keep-all"]);
        assert!(text.contains("kept 4 episode(s), dropped 0"), "{text}");
        // The reward rule: the successful episodes return 90 and 81, the others less than 0.
        let text = run(&["--min-return", "40", "--success-steps", "1", "--fps", "100"]);
        assert!(text.contains("kept 2 episode(s), dropped 2"), "{text}");
    }

    #[test]
    fn d4rl_flat_files_split_at_timeouts() {
        let src = source(&[&sample("hammer-expert-v1.hdf5")], None).unwrap();
        assert_eq!(src.filter_counts().dropped, 1);
        let keys = src.list().unwrap();
        assert_eq!(keys.len(), 2);
        let lens: Vec<usize> = keys
            .iter()
            .map(|k| src.load(k).unwrap()[0].frames())
            .collect();
        assert_eq!(lens, [15, 20]);
        let ep = src.load(&keys[0]).unwrap().remove(0);
        assert_eq!(ep.joint_names.len(), 26);
        assert_eq!(&ep.joint_names[..2], ["ARRx", "ARRy"]);
        assert_eq!(ep.metadata["positions"], "state");
    }

    const DUMP_H5: &str = r#"
import json, os, sys, h5py, numpy as np
out = sys.argv[1]
index = {}
with h5py.File(sys.argv[2], "r") as f:
    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            a = obj[()].astype(np.float64)
            fname = name.replace("/", "__")
            a.tofile(os.path.join(out, fname))
            index[name] = {"shape": list(obj.shape), "file": fname}
    f.visititems(visit)
json.dump(index, open(os.path.join(out, "index.json"), "w"))
"#;

    #[test]
    fn minari_arrays_match_h5py_bit_for_bit() {
        let Some(py) = common::python_with(&["h5py"], "HDF5 bit-for-bit comparison") else {
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let file = sample("door-human-v2/data/main_data.hdf5");
        common::python_run(
            &py,
            DUMP_H5,
            &[dir.path().to_str().unwrap(), file.to_str().unwrap()],
        );
        let index: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("index.json")).unwrap())
                .unwrap();
        let read = |name: &str| -> Vec<f64> {
            let info = &index[name];
            std::fs::read(dir.path().join(info["file"].as_str().unwrap()))
                .unwrap()
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
                .collect()
        };
        let h = Hdf5Store::open(&sample("door-human-v2")).unwrap();
        assert_eq!(h.len(), 4);
        for k in 0..4 {
            let g = format!("episode_{k}");
            let e = h.episode(k).unwrap();
            let steps = e.rewards.len();
            let obs = read(&format!("{g}/observations"));
            assert_eq!(obs.len(), (steps + 1) * 39);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&e.observations),
                bits(&obs[..steps * 39]),
                "{g}/observations"
            );
            assert_eq!(
                bits(&e.actions),
                bits(&read(&format!("{g}/actions"))),
                "{g}/actions"
            );
            assert_eq!(
                bits(&e.rewards),
                bits(&read(&format!("{g}/rewards"))),
                "{g}/rewards"
            );
            let success = read(&format!("{g}/infos/success"));
            let s = h.summary(k).unwrap();
            assert_eq!(
                s.success_steps,
                Some(success.iter().filter(|v| **v != 0.0).count())
            );
            assert_eq!(
                s.episode_return,
                read(&format!("{g}/rewards")).iter().sum::<f64>()
            );
        }
    }

    #[test]
    fn a_bad_minari_episode_fails_alone() {
        let Some(py) = common::python_with(&["h5py"], "broken Minari episode") else {
            return;
        };
        let tmp = tempfile::tempdir().unwrap();
        let ds = tmp.path().join("door-human-v2");
        copy_dir(&sample("door-human-v2"), &ds);
        let file = ds.join("data/main_data.hdf5");
        let o = Command::new(py)
            .args([
                "-c",
                "import h5py, sys\nwith h5py.File(sys.argv[1], 'r+') as f:\n    del f['episode_2/actions']\n    d = f['episode_0/actions'][()]\n    del f['episode_0/actions']\n    f['episode_0/actions'] = d[:, :26]\n",
                file.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let opts = SuccessRule {
            keep_all: true,
            ..SuccessRule::default()
        };
        let src = SimSource::new(
            SimOptions {
                inputs: vec![ds.clone()],
                preset: None,
                success: opts,
                keep_origin_points: false,
            },
            &Codebook::builtin().unwrap(),
        )
        .unwrap();
        let out = tempfile::tempdir().unwrap();
        let mut o = options(1, 7);
        o.resample.fps = 100.0;
        let s = common::build(&[&src], out.path(), &o);
        assert_eq!(s.episodes, 2);
        assert_eq!(s.skipped.len(), 2);
        let r0 = &s
            .skipped
            .iter()
            .find(|k| k.episode.ends_with("episode_0"))
            .unwrap()
            .reason;
        assert!(
            r0.contains("main_data.hdf5")
                && r0.contains("episode 0")
                && r0.contains("actions")
                && r0.contains("26 columns"),
            "{r0}"
        );
        let r2 = &s
            .skipped
            .iter()
            .find(|k| k.episode.ends_with("episode_2"))
            .unwrap()
            .reason;
        assert!(
            r2.contains("main_data.hdf5")
                && r2.contains("episode_2/actions")
                && r2.contains("missing"),
            "{r2}"
        );
    }
}

/// Pads frames of a copied store the way DP3 pads a cropped cloud with too few points
/// (3D-Diffusion-Policy's `point_cloud_sampling`: `np.concatenate([point_cloud, np.zeros((num_points -
/// point_cloud.shape[0], point_cloud_dim))])`, YanjieZe/3D-Diffusion-Policy@e65e2ae8c6fcc36d6ff016766aa3c56e86147ad2,
/// MujocoPointcloudWrapperAdroit): frame k keeps its first 64 - (k % 5) points and is zero-filled after.
const PAD_LIKE_DP3: &str = r#"
import sys, numpy as np, zarr
root = zarr.open(sys.argv[1], mode="r+")
pc = root["data/point_cloud"]
a = pc[:]
for k in range(a.shape[0]):
    n = a.shape[1] - (k % 5)
    a[k] = np.concatenate([a[k, :n], np.zeros((a.shape[1] - n, a.shape[2]), dtype=a.dtype)], axis=0)
pc[:] = a
"#;

#[test]
fn dp3_zero_padding_rows_are_dropped_by_default_and_kept_on_request() {
    let Some(py) = common::python_with(&["zarr", "numpy"], "DP3 zero padding") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("adroit_door_padded.zarr");
    copy_dir(&sample("adroit_door_expert.zarr"), &store);
    common::python_run(&py, PAD_LIKE_DP3, &[store.to_str().unwrap()]);
    let open = |keep: bool| {
        SimSource::new(
            SimOptions {
                inputs: vec![store.clone()],
                preset: None,
                success: SuccessRule::default(),
                keep_origin_points: keep,
            },
            &Codebook::builtin().unwrap(),
        )
        .unwrap()
    };
    let src = open(false);
    let key = &src.list().unwrap()[1]; // rows 40..73
    let ep = src.load(key).unwrap().remove(0);
    let mut padded = 0;
    for (i, f) in ep.clouds.iter().enumerate() {
        let pad = (40 + i) % 5;
        padded += pad;
        assert_eq!(f.cloud.len(), 64 - pad, "frame {i}");
        assert!(f.cloud.xyz.iter().all(|p| p != &[0.0, 0.0, 0.0]));
    }
    assert!(
        ep.metadata["padding_points_dropped"].starts_with(&format!("{padded} ")),
        "{:?}",
        ep.metadata.get("padding_points_dropped")
    );
    let kept = open(true).load(key).unwrap().remove(0);
    assert!(kept.clouds.iter().all(|f| f.cloud.len() == 64));
    assert!(!kept.metadata.contains_key("padding_points_dropped"));
}

/// The zarr-python 3 fixtures (tests/fixtures/zarr3/make_fixtures.py): the sample's first two episodes as
/// zarr v3 (zarr-python 3's default) and as zarr v2 written by zarr-python 3.
fn zarr3_fixture(format: &str) -> PathBuf {
    common::root()
        .join("tests/fixtures/zarr3")
        .join(format)
        .join("adroit_door_expert.zarr")
}

fn expected_npy(array: &str) -> Vec<u8> {
    let path = common::root()
        .join("tests/fixtures/zarr3/expected")
        .join(format!("{}.npy", array.replace('/', "__")));
    let bytes = std::fs::read(&path).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    let order = npy.header().order();
    assert_eq!(order, npyz::Order::C, "{}", path.display());
    let dtype = npy.header().dtype().descr();
    match dtype.as_str() {
        "'<f4'" => npy
            .into_vec::<f32>()
            .unwrap()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect(),
        "'<i8'" => npy
            .into_vec::<i64>()
            .unwrap()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect(),
        other => panic!("{}: unexpected dtype {other}", path.display()),
    }
}

#[test]
fn zarr_python_3_stores_hold_the_generators_values() {
    let sample_store = ZarrStore::open(&sample("adroit_door_expert.zarr")).unwrap();
    for (format, zarr_format) in [
        ("v3", satdata::sources::sim::zarr::ZarrFormat::V3),
        ("v2", satdata::sources::sim::zarr::ZarrFormat::V2),
    ] {
        let zs = ZarrStore::open(&zarr3_fixture(format)).unwrap();
        assert_eq!(zs.format(), zarr_format);
        for array in [
            "data/action",
            "data/state",
            "data/point_cloud",
            "meta/episode_ends",
        ] {
            let arr = zs.array(array).unwrap();
            let ours = le_bytes(&arr)
                .unwrap_or_else(|| panic!("{format} {array}: unexpected dtype {:?}", arr.dtype()));
            assert!(
                ours == expected_npy(array),
                "{format} {array}: satdata's values differ from the generator's"
            );
        }
        // The same values as the zarr-python 2 sample they were taken from (rows 0..73, 16 points).
        for array in ["data/action", "data/state"] {
            let a: Vec<f32> = zs.array(array).unwrap().read_all().unwrap();
            let b: Vec<f32> = sample_store.array(array).unwrap().read_rows(0..73).unwrap();
            assert_eq!(a, b, "{format} {array}");
        }
        let a: Vec<f32> = zs.array("data/point_cloud").unwrap().read_all().unwrap();
        let b: Vec<f32> = sample_store
            .array("data/point_cloud")
            .unwrap()
            .read_rows(0..73)
            .unwrap();
        let b: Vec<f32> = b
            .chunks(64 * 3)
            .flat_map(|frame| frame[..16 * 3].to_vec())
            .collect();
        assert_eq!(a, b, "{format} data/point_cloud");
    }
}

#[test]
fn zarr_python_3_stores_ingest_like_the_zarr_python_2_sample() {
    let v3 = source(&[&zarr3_fixture("v3")], None).unwrap();
    let v2 = source(&[&zarr3_fixture("v2")], None).unwrap();
    let old = source(&[&sample("adroit_door_expert.zarr")], None).unwrap();
    let keys = v3.list().unwrap();
    assert_eq!(keys.len(), 2);
    assert_eq!(v2.list().unwrap().len(), 2);
    for (k, key) in keys.iter().enumerate() {
        let a = v3.load(key).unwrap().remove(0);
        let b = v2.load(&v2.list().unwrap()[k]).unwrap().remove(0);
        let c = old.load(&old.list().unwrap()[k]).unwrap().remove(0);
        assert_eq!(a.frames(), [40, 33][k]);
        assert_eq!(a.positions, b.positions, "episode {k}");
        assert_eq!(a.actions, b.actions, "episode {k}");
        assert_eq!(a.clouds, b.clouds, "episode {k}");
        assert_eq!(a.timestamps, c.timestamps, "episode {k}");
        assert_eq!(a.positions, c.positions, "episode {k}");
        assert_eq!(a.actions, c.actions, "episode {k}");
        assert_eq!(a.clouds.len(), c.clouds.len());
        assert_eq!(a.metadata["format"], "zarr");
    }
    // A v3 chunk that does not decompress fails naming the store, array and chunk key.
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("adroit_door_expert.zarr");
    copy_dir(&zarr3_fixture("v3"), &bad);
    std::fs::write(bad.join("data/action/c/1/0"), b"not a zstd frame").unwrap();
    let src = source(&[&bad], None).unwrap();
    let err = src.load(&src.list().unwrap()[1]).unwrap_err().to_string();
    assert!(
        err.contains("adroit_door_expert.zarr")
            && err.contains("data/action")
            && err.contains("chunk c/1/0 is corrupt"),
        "{err}"
    );
}
