//! Mutation testing of every parser, on stable Rust: a seeded mutator (bit flips, truncation at every
//! offset of small files, splices, inflated length fields; `tests/common/mutation.rs`) derives inputs from
//! the committed samples and the real files of `../shared/conformance`, and each parser must return (an
//! error that names the file, or a value) without a panic. Each test is a table, one entry per parser.
//!
//! `SATDATA_MUTATION_ITERS` sets the number of mutants per input file (default 60) and
//! `SATDATA_MUTATION_SEED` changes the seeds; every test prints its counts (`MUTATION parser inputs=...
//! errors=...`), which the README table reports.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use common::mutation::{
    Case, Rng, Tally, finish, first_file, iters, load_all, mix, mutants, run_table,
};
use satdata::codebook::Codebook;

fn sample(rel: &str) -> PathBuf {
    common::root().join("samples").join(rel)
}

/// The robot source (mapping, decode, resampling) with the sample mapping.
fn robot(cb: &Codebook) -> impl Fn(&Path) -> Result<(), String> + '_ {
    let mapping = common::root().join("mappings/robot/sample_xarm7_xhand.toml");
    move |p: &Path| {
        let s = satdata::sources::robot::RobotSource::new(vec![p.to_path_buf()], &mapping, cb)
            .map_err(|e| e.to_string())?;
        load_all(&s)
    }
}

/// Opens a recording and reads every topic whole (the robot source's read path, without a mapping).
fn read_recording(p: &Path) -> Result<(), String> {
    use satdata::sources::robot::recording::{ReadRequest, Recording};
    let rec = Recording::open(p).map_err(|e| e.to_string())?;
    rec.info().map_err(|e| e.to_string())?;
    let topics = rec
        .read(&ReadRequest::default())
        .map_err(|e| e.to_string())?
        .topics;
    let request = ReadRequest {
        whole: topics.keys().cloned().collect(),
        ..Default::default()
    };
    rec.read(&request).map(|_| ()).map_err(|e| e.to_string())
}

/// The sim source on one input (zarr, HDF5).
fn sim(cb: &Codebook) -> impl Fn(&Path) -> Result<(), String> + '_ {
    move |p: &Path| {
        let s = satdata::sources::sim::SimSource::new(
            satdata::sources::sim::SimOptions {
                inputs: vec![p.to_path_buf()],
                preset: None,
                success: Default::default(),
                keep_origin_points: false,
            },
            cb,
        )
        .map_err(|e| e.to_string())?;
        load_all(&s)
    }
}

#[test]
fn mutated_mcap_files() {
    let cb = Codebook::builtin().unwrap();
    let robot = robot(&cb);
    let mut cases = vec![Case::new(
        "MCAP (robot source)",
        sample("robot/mcap/pick_place.mcap"),
        &[""],
        1,
        &robot,
    )];
    // Real files from the rosbag2 test suite.
    if let Some(shared) = common::shared("MCAP conformance mutants") {
        for dir in [
            "talker",
            "cdr_test",
            "convert_b",
            "bag_with_topics_and_service_events",
        ] {
            let d = shared.join("conformance/ros2_mcap").join(dir);
            if let Some(file) = first_file(&d, ".mcap") {
                cases.push(Case::new(
                    "MCAP (conformance)",
                    d.join(file),
                    &[""],
                    2,
                    &read_recording,
                ));
            }
        }
    }
    run_table("MCAP", &cases);
}

#[test]
fn mutated_cdr_and_ros1_messages() {
    use satdata::sources::robot::decode::{MessageType, decode};
    use satdata::sources::robot::recording::{ReadRequest, Recording};
    let rec = Recording::open(&sample("robot/mcap/pick_place.mcap")).unwrap();
    let topics = rec.read(&ReadRequest::default()).unwrap().topics;
    let read = rec
        .read(&ReadRequest {
            whole: topics.keys().cloned().collect(),
            ..Default::default()
        })
        .unwrap();
    let mut rng = Rng(mix(3));
    let mut t = Tally::default();
    let mut seen = std::collections::BTreeSet::new();
    for m in &read.messages {
        let ty = topics
            .get(m.topic.as_ref())
            .and_then(|(ty, _)| MessageType::from_name(ty));
        let Some(ty) = ty else { continue };
        if !seen.insert(m.topic.clone()) {
            continue; // one message per topic
        }
        for (what, bytes) in mutants(&m.data, &mut rng, iters()) {
            for encoding in [m.encoding, satdata::sources::robot::decode::Encoding::Ros1] {
                t.inputs += 1;
                match catch_unwind(AssertUnwindSafe(|| decode(ty, &bytes, encoding))) {
                    Err(_) => t
                        .failures
                        .push(format!("{}: {what}: {encoding:?}: panicked", m.topic)),
                    Ok(Err(_)) => t.errors += 1,
                    Ok(Ok(_)) => {}
                }
            }
        }
    }
    finish("CDR / ROS1 messages", t);
}

#[test]
fn mutated_zarr_stores() {
    let cb = Codebook::builtin().unwrap();
    let sim = sim(&cb);
    run_table(
        "zarr v2 + v3",
        &[
            Case::new(
                "zarr",
                sample("sim/adroit_door_expert.zarr"),
                &[
                    ".zgroup",
                    "data/action/.zarray",
                    "data/action/0.0",
                    "data/state/.zarray",
                    "meta/episode_ends/.zarray",
                    "meta/episode_ends/0",
                ],
                4,
                &sim,
            ),
            // The zarr-python 3 fixture (tests/fixtures/zarr3): zarr.json metadata, zstd chunks with c/
            // keys, read through zarrs.
            Case::new(
                "zarr v3",
                common::root().join("tests/fixtures/zarr3/v3/adroit_door_expert.zarr"),
                &[
                    "zarr.json",
                    "data/action/zarr.json",
                    "data/action/c/0/0",
                    "data/state/zarr.json",
                    "data/point_cloud/c/2/0/0",
                    "meta/episode_ends/zarr.json",
                    "meta/episode_ends/c/0",
                ],
                14,
                &sim,
            ),
        ],
    );
}

#[test]
fn mutated_npy_episodes() {
    let npy = |p: &Path| {
        load_all(&satdata::sources::npy::NpySource::new(vec![
            p.to_path_buf(),
        ]))
    };
    run_table(
        "npy",
        &[Case::new(
            "npy",
            sample("npy/xhand_right_pick"),
            &[
                "episode.json",
                "timestamps.npy",
                "positions.npy",
                "cloud_timestamps.npy",
            ],
            5,
            &npy,
        )],
    );
}

fn human(p: &Path) -> Result<(), String> {
    let s = satdata::sources::human::HumanSource::new(vec![p.to_path_buf()], Default::default())
        .map_err(|e| e.to_string())?;
    load_all(&s)
}

/// ARCTIC's poses are relative to MANO's mean pose, which lives in the MANO model satdata does not ship:
/// without a model the sample reads relative to the mean pose (`--arctic-without-mean`).
fn human_arctic(p: &Path) -> Result<(), String> {
    let options = satdata::sources::human::HumanOptions {
        arctic_without_mean: true,
        ..Default::default()
    };
    let s = satdata::sources::human::HumanSource::new(vec![p.to_path_buf()], options)
        .map_err(|e| e.to_string())?;
    load_all(&s)
}

#[test]
fn mutated_human_inputs() {
    let mut cases = vec![
        Case::new(
            "npz (MANO)",
            sample("human/mano_npz/bimanual_wave.npz"),
            &[""],
            6,
            &human,
        ),
        Case::new(
            "MANO pickle (ARCTIC)",
            sample("human/arctic"),
            &["s01/box_grab_01.mano.npy"],
            7,
            &human_arctic,
        ),
        Case::new(
            "Aria MPS CSV",
            sample("human/aria/hand_tracking_results.csv"),
            &[""],
            8,
            &human,
        ),
        Case::new(
            "Ego-Exo4D JSON",
            sample("human/egoexo4d/take_0001.json"),
            &[""],
            9,
            &human,
        ),
    ];
    if let Some(shared) = common::shared("Aria conformance mutants") {
        cases.push(Case::new(
            "Aria MPS CSV (conformance)",
            shared.join("conformance/aria_mps/hand_tracking_results_v2.csv"),
            &[""],
            10,
            &human,
        ));
    }
    run_table("human inputs", &cases);
}

#[test]
fn mutated_openxr_and_streamer_logs() {
    use satdata::retarget::inputs::{openxr, streamer};
    let openxr = |p: &Path| openxr::read(p).map(|_| ()).map_err(|e| e.to_string());
    let streamer = |p: &Path| streamer::read(p).map(|_| ()).map_err(|e| e.to_string());
    run_table(
        "OpenXR + streamer",
        &[
            Case::new(
                "OpenXR",
                sample("quest/bimanual_pick.xrhands"),
                &[""],
                11,
                &openxr,
            ),
            Case::new(
                "streamer log",
                sample("quest/bimanual_wave_streamer.log"),
                &[""],
                12,
                &streamer,
            ),
        ],
    );
}

#[test]
fn mutated_toml_files() {
    let cb = Codebook::builtin().unwrap();
    let mapping = |p: &Path| {
        satdata::sources::robot::mapping::Mapping::load(p, &cb)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let retarget = |p: &Path| {
        satdata::retarget::config::RetargetConfig::load(p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let codebook = |p: &Path| Codebook::from_dir(p).map(|_| ()).map_err(|e| e.to_string());
    let embodiment = std::fs::read_dir(common::root().join("codebook/embodiments"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| format!("embodiments/{}", e.file_name().to_string_lossy()))
        .filter(|n| n.ends_with(".toml"))
        .min()
        .unwrap();
    run_table(
        "TOML",
        &[
            Case::new(
                "mapping TOML",
                common::root().join("mappings/robot/sample_xarm7_xhand.toml"),
                &[""],
                13,
                &mapping,
            ),
            Case::new(
                "retarget config TOML",
                common::root().join("retarget/allegro_right.toml"),
                &[""],
                14,
                &retarget,
            ),
            Case::new(
                "codebook / embodiment TOML",
                common::root().join("codebook"),
                &["vocabulary.toml", &embodiment],
                15,
                &codebook,
            ),
        ],
    );
}

#[test]
fn mutated_shards_and_manifests() {
    use satdata::shard::Dataset;
    use satdata::shard::validate::{ValidateOptions, validate_dataset};
    let built = tempfile::tempdir().unwrap();
    let ds = built.path().join("dataset");
    let src = satdata::sources::synthetic::SyntheticSource::new(
        satdata::sources::synthetic::SyntheticOptions {
            embodiments: vec!["inspire_right".into()],
            episodes: 1,
            seconds: 1.0,
            cloud_points: 100,
            ..Default::default()
        },
        &Codebook::builtin().unwrap(),
    )
    .unwrap();
    let mut opts = common::small_options();
    opts.clouds.points = 16;
    common::build(&[&src], &ds, &opts);
    let read = |p: &Path| {
        // The reader, then validate (which must report, never panic).
        let problems = validate_dataset(p, &ValidateOptions::default());
        for q in &problems {
            let text = q.to_string();
            if !text.contains("dataset") {
                return Err(format!("a problem names no file: {text}"));
            }
        }
        let d = Dataset::open(p).map_err(|e| e.to_string())?;
        for r in d.readers().map_err(|e| e.to_string())? {
            for g in 0..r.num_row_groups() {
                let batch = r.read_row_group(g, None).map_err(|e| e.to_string())?;
                let view = satdata::shard::SampleView::new(&batch, r.path());
                view.samples().map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    };
    run_table(
        "shards + manifest",
        &[Case::new(
            "shards + manifest",
            &ds,
            &["manifest.json", "shards/shard-00000.parquet"],
            16,
            &read,
        )],
    );
}

/// ROS1 .bag and ROS2 .db3 through the rosbags bridge: the samples through the robot source (mapping,
/// decode, resampling), the rosbag / rosbag2 test-suite files through the recording reader.
#[cfg(feature = "rosbags")]
#[test]
fn mutated_ros1_bags_and_ros2_db3() {
    if common::python_with(&["rosbags"], "ROS1 / ROS2 mutants").is_none() {
        return;
    }
    let cb = Codebook::builtin().unwrap();
    let robot = robot(&cb);
    let mut cases = vec![
        Case::new(
            "ROS1 bag (robot source)",
            sample("robot/ros1/pick_place.bag"),
            &[""],
            17,
            &robot,
        ),
        Case::new(
            "ROS2 db3 (robot source)",
            sample("robot/ros2/pick_place"),
            &["pick_place.db3", "metadata.yaml"],
            18,
            &robot,
        ),
    ];
    if let Some(shared) = common::shared("ROS1 / ROS2 conformance mutants") {
        let c = shared.join("conformance");
        let talker = c.join("ros2_db3/talker");
        let db3 = first_file(&talker, ".db3").unwrap();
        cases.push(Case::new(
            "ROS1 bag (conformance)",
            c.join("ros1/example-bz2.bag"),
            &[""],
            19,
            &read_recording,
        ));
        cases.push(Case::new(
            "ROS2 db3 (conformance)",
            &talker,
            &[db3.as_str()],
            20,
            &read_recording,
        ));
    }
    run_table("ROS1 bag + ROS2 db3 (rosbags)", &cases);
}

/// D4RL and Minari HDF5 files through the sim source (the HDF5 C library reads them).
#[cfg(feature = "hdf5")]
#[test]
fn mutated_hdf5_files() {
    let cb = Codebook::builtin().unwrap();
    let sim = sim(&cb);
    run_table(
        "HDF5",
        &[
            Case::new(
                "HDF5 (D4RL)",
                sample("sim/hammer-expert-v1.hdf5"),
                &[""],
                21,
                &sim,
            ),
            Case::new(
                "HDF5 (Minari)",
                sample("sim/door-human-v2"),
                &["data/main_data.hdf5", "data/metadata.json"],
                22,
                &sim,
            ),
        ],
    );
}

/// 16-bit depth PNGs (DexCap, HOI4D).
#[test]
fn mutated_depth_pngs() {
    use satdata::sources::human::depth::read_depth_png;
    let parse = |p: &Path| read_depth_png(p).map(|_| ()).map_err(|e| e.to_string());
    run_table(
        "depth PNG",
        &[
            Case::new(
                "depth PNG (DexCap)",
                sample("human/dexcap/recording/frame_0/depth_image.png"),
                &[""],
                23,
                &parse,
            ),
            Case::new(
                "depth PNG (HOI4D)",
                sample(
                    "human/hoi4d/HOI4D_release/ZY20210800001/H1/C5/N12/S100/s01/T2/align_depth/00000.png",
                ),
                &[""],
                24,
                &parse,
            ),
        ],
    );
}
