//! The committed `samples/` are what `satdata samples generate` writes, byte for byte, and the README's
//! main job (ingesting them) gives a valid dataset with the expected contents. `samples/sim/` (zarr and
//! HDF5 stores in the upstream layouts) is written by the Python `zarr` / `h5py` packages through
//! `samples/sim/make_samples.py`; tests/sim.rs regenerates and compares it.

mod common;

#[test]
fn committed_samples_are_regenerated_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let run = common::satdata(&["samples", "generate", dir.path().to_str().unwrap()]);
    common::ok(&run);
    let fresh = common::tree(dir.path());
    // samples/sim is written by samples/sim/make_samples.py and checked by tests/sim.rs.
    let mut committed: Vec<_> = common::tree(&common::root().join("samples"))
        .into_iter()
        .filter(|(name, _)| !name.starts_with("sim/"))
        .collect();
    // The robot logs (samples/robot) are written through rosbags: only a build without the `rosbags`
    // feature skips them (with exactly this message), and then so does this comparison. With the feature,
    // a missing rosbags package fails the command above.
    let stderr = String::from_utf8_lossy(&run.stderr);
    let skipped = format!(
        "satdata: skipped the robot samples: {}\n",
        satdata::sample_inputs::ROBOT_SKIPPED
    );
    if cfg!(feature = "rosbags") {
        assert!(!stderr.contains("skipped the robot samples"), "{stderr}");
    } else {
        assert_eq!(stderr, skipped);
        eprintln!("SKIPPED comparing samples/robot: built without the `rosbags` feature");
        committed.retain(|(name, _)| !name.starts_with("robot/"));
    }
    let names = |t: &[(String, Vec<u8>)]| t.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fresh), names(&committed));
    for ((name, a), (_, b)) in fresh.iter().zip(&committed) {
        assert!(
            a == b,
            "samples/{name} differs from what `satdata samples generate` writes; regenerate it"
        );
    }
}

#[test]
fn main_job_on_the_samples_gives_a_valid_dataset() {
    let out = tempfile::tempdir().unwrap();
    let ds = out.path().join("samples");
    let samples = common::root().join("samples/npy");
    let text = common::ok(&common::satdata(&[
        "--json",
        "ingest",
        "npy",
        samples.to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
        "--points",
        "512",
    ]));
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["episodes"], 4);
    assert_eq!(s["skipped"].as_array().unwrap().len(), 0);
    // mano_right_gap has a 0.53 s tracking gap: split, reported.
    assert_eq!(s["gaps"], 1);
    // Frames: xhand 61, sat_rig 2 s at 50 Hz resampled to 30 fps = 61, mano 31 + 46 (split), allegro 61.
    assert_eq!(s["frames"], 61 + 61 + 31 + 46 + 61);
    // Samples: derived actions -> frames - 1 per segment; allegro has recorded actions -> 61.
    assert_eq!(s["samples"], 60 + 60 + 30 + 45 + 61);
    common::assert_valid(&ds);
}
