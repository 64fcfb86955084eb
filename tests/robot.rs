//! Robot logs: the sample recordings (MCAP, ROS1 bag, ROS2 sqlite3) ingest to identical shards and give back
//! the synthetic motion; MCAP variants (lz4, uncompressed, unchunked, unindexed) read the same; the public
//! conformance recordings open with the right topics, types and counts; the decoder agrees with rosbags on
//! every message type in both wire formats; bad input fails alone, naming the file, topic and joint.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use satdata::codebook::Codebook;
use satdata::episode::Domain;
use satdata::fixtures::robot::{self as samples, SampleMessage};
use satdata::sources::Source;
use satdata::sources::robot::decode::{self, Encoding, Message, MessageType};
use satdata::sources::robot::mapping::Mapping;
use satdata::sources::robot::recording::ReadRequest;
use satdata::sources::robot::{Recording, RobotSource};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
use serde_json::Value;

const T0_NS: u64 = 1_700_000_000_000_000_000;

fn sample(part: &str) -> PathBuf {
    common::root().join("samples/robot").join(part)
}

fn mapping() -> PathBuf {
    common::root().join(samples::SAMPLE_MAPPING_PATH)
}

/// True when .bag and .db3 can be read here (the `rosbags` feature and a venv with rosbags).
fn rosbags_ready(what: &str) -> bool {
    if !cfg!(feature = "rosbags") {
        eprintln!("SKIPPED {what}: built without the `rosbags` feature");
        return false;
    }
    common::python_with(&["rosbags"], what).is_some()
}

/// `satdata --json ingest robot INPUT --mapping MAPPING --out OUT` with small shapes.
fn ingest(input: &Path, mapping: &Path, out: &Path) -> Value {
    let text = common::ok(&common::satdata(&[
        "--json",
        "ingest",
        "robot",
        input.to_str().unwrap(),
        "--mapping",
        mapping.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-N",
        "64",
        "-T",
        "8",
    ]));
    serde_json::from_str(&text).unwrap()
}

fn shards(dataset: &Path) -> Vec<(String, Vec<u8>)> {
    common::tree(&dataset.join("shards"))
}

fn skipped(summary: &Value) -> Vec<(String, String)> {
    summary["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["episode"].as_str().unwrap().to_string(),
                s["reason"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn the_three_sample_containers_ingest_to_identical_shards() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("mcap");
    let s = ingest(&sample("mcap"), &mapping(), &reference);
    assert_eq!(s["episodes"], 2, "{s}");
    assert!(skipped(&s).is_empty(), "{s}");
    // Two demonstrations of 1.3 s between markers: 38 arm frames each, resampled at 30 fps.
    assert_eq!(s["frames"], 76);
    assert_eq!(s["frames_without_cloud"], 0);
    let want = shards(&reference);
    assert_eq!(want.len(), 1);
    if !rosbags_ready("ROS1 and ROS2 sqlite samples") {
        return;
    }
    for part in ["ros1", "ros2"] {
        let out = dir.path().join(part);
        let s2 = ingest(&sample(part), &mapping(), &out);
        assert_eq!(s2["samples"], s["samples"], "{part}: {s2}");
        assert!(
            shards(&out) == want,
            "{part}: shards differ from the MCAP sample's"
        );
    }
}

fn synthetic_truth(codebook: &Codebook) -> satdata::episode::Episode {
    let s = SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec!["xarm7_xhand_right".into()],
            episodes: 1,
            seconds: 3.0,
            fps: 60.0,
            cloud_fps: 10.0,
            cloud_points: 96,
            seed: 7,
            include_mimic: false,
            domain: Some(Domain::Robot),
        },
        codebook,
    )
    .unwrap();
    s.episode(codebook.embodiment("xarm7_xhand_right").unwrap(), 0)
}

#[test]
fn sample_episodes_give_back_the_synthetic_motion_scene_and_instructions() {
    let cb = Codebook::builtin().unwrap();
    let truth = synthetic_truth(&cb);
    let col = |name: &str| truth.joint_names.iter().position(|n| n == name).unwrap();
    let source = RobotSource::new(vec![sample("mcap")], &mapping(), &cb).unwrap();
    let keys = source.list().unwrap();
    let ids: Vec<&str> = keys.iter().map(|k| k.id.as_str()).collect();
    assert_eq!(ids, ["pick_place/ep0000", "pick_place/ep0001"]);
    let instructions = ["pick up the red ball", "push the blue box to the left"];
    for (k, key) in keys.iter().enumerate() {
        let eps = source.load(key).unwrap();
        let ep = &eps[0];
        assert_eq!(ep.instruction.as_deref(), Some(instructions[k]));
        assert_eq!(ep.joint_names.len(), 19);
        assert_eq!(ep.embodiment, "xarm7_xhand_right");
        let start: u64 = ep.metadata["start_time_ns"].parse().unwrap();
        let offset = (start - T0_NS) as f64 * 1e-9;
        // Arm frames are the arm's own samples (every other synthetic frame): exact after sign and offset.
        // Hand values are interpolated from samples 1/60 s either side: within the interpolation error.
        for (f, &t) in ep.timestamps.iter().enumerate() {
            let frame = ((t + offset) * 60.0).round() as usize;
            assert!((truth.timestamps[frame] - (t + offset)).abs() < 1e-6);
            for (j, name) in ep.joint_names.iter().enumerate() {
                let got = ep.positions.frame(f)[j];
                let want = truth.positions.frame(frame)[col(name)];
                let tol = if name.starts_with("arm_") { 1e-9 } else { 2e-3 };
                assert!(
                    (got - want).abs() < tol,
                    "{} frame {f} joint {name}: {got} vs {want}",
                    key.id
                );
            }
        }
        // Clouds come back into the world frame through /tf (moving mount) and /tf_static.
        assert!(ep.clouds.len() >= 12, "{}", ep.clouds.len());
        for c in &ep.clouds {
            let t = c.timestamp + offset;
            let truth_cloud = truth
                .clouds
                .iter()
                .find(|tc| (tc.timestamp - t).abs() < 1e-6)
                .expect("a synthetic cloud at this time");
            assert_eq!(c.cloud.len(), 96);
            for (p, q) in c.cloud.xyz.iter().zip(&truth_cloud.cloud.xyz) {
                for a in 0..3 {
                    assert!((p[a] - q[a]).abs() < 1e-5, "{p:?} vs {q:?}");
                }
            }
            assert_eq!(c.cloud.rgb, truth_cloud.cloud.rgb);
        }
    }
}

/// Schemas (type -> ros2msg text) of the committed sample MCAP.
fn sample_schemas() -> BTreeMap<String, String> {
    let buf = std::fs::read(sample("mcap/pick_place.mcap")).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    summary
        .schemas
        .values()
        .map(|s| (s.name.clone(), String::from_utf8(s.data.to_vec()).unwrap()))
        .collect()
}

fn write(path: &Path, messages: &[SampleMessage]) {
    samples::write_mcap(
        path,
        messages,
        &sample_schemas(),
        Some(mcap::Compression::Zstd),
        true,
        true,
    )
    .unwrap();
}

#[test]
fn mcap_variants_read_like_the_sample() {
    let cb = Codebook::builtin().unwrap();
    let messages = samples::sample_messages(&cb).unwrap();
    // The committed MCAP holds exactly the generated messages.
    let rec = Recording::open(&sample("mcap/pick_place.mcap")).unwrap();
    let read = rec.read(&ReadRequest {
        whole: rec
            .info()
            .unwrap()
            .topics
            .iter()
            .map(|t| t.topic.clone())
            .collect(),
        ..Default::default()
    });
    let read = read.unwrap();
    assert_eq!(read.messages.len(), messages.len());
    for (a, b) in read.messages.iter().zip(&messages) {
        assert_eq!(
            (a.topic.as_ref(), a.log_time, &a.data),
            (b.0.as_str(), b.2, &b.3)
        );
    }

    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("ref");
    let mut o = common::small_options();
    o.clouds.points = 64;
    let m = Mapping::load(&mapping(), &cb).unwrap();
    let build = |input: &Path, out: &Path| {
        let s = RobotSource::with_mapping(vec![input.to_path_buf()], m.clone());
        let summary = common::build(&[&s], out, &o);
        assert_eq!(summary.episodes, 2, "{input:?}: {:?}", summary.skipped);
        shards(out)
    };
    let want = build(&sample("mcap/pick_place.mcap"), &reference);
    let variants: [(&str, Option<mcap::Compression>, bool, bool); 4] = [
        ("lz4", Some(mcap::Compression::Lz4), true, true),
        ("uncompressed", None, true, true),
        ("unchunked", None, false, true),
        ("unindexed", Some(mcap::Compression::Zstd), true, false),
    ];
    for (name, compression, chunked, summary) in variants {
        let sub = dir.path().join(name);
        std::fs::create_dir_all(&sub).unwrap();
        let path = sub.join("pick_place.mcap");
        samples::write_mcap(
            &path,
            &messages,
            &sample_schemas(),
            compression,
            chunked,
            summary,
        )
        .unwrap();
        let info = Recording::open(&path).unwrap().info().unwrap();
        assert_eq!(info.messages, 279, "{name}");
        assert_eq!(info.indexed, summary, "{name}");
        let counts: BTreeMap<&str, u64> = info
            .topics
            .iter()
            .map(|t| (t.topic.as_str(), t.messages))
            .collect();
        assert_eq!(counts["/xarm/joint_states"], 91, "{name}");
        assert_eq!(counts["/camera/depth/points"], 30, "{name}");
        let expect_chunks: &[&str] = match (chunked, compression) {
            (false, _) => &[],
            (true, Some(mcap::Compression::Lz4)) => &["lz4"],
            (true, Some(mcap::Compression::Zstd)) => &["zstd"],
            (true, _) => &["none"],
        };
        assert_eq!(info.compression, expect_chunks, "{name}");
        assert!(
            build(&path, &dir.path().join(format!("{name}-out"))) == want,
            "{name}: shards differ"
        );
    }
}

fn inspect_json(path: &Path) -> Value {
    let text = common::ok(&common::satdata(&[
        "--json",
        "inspect",
        path.to_str().unwrap(),
    ]));
    let v: Value = serde_json::from_str(&text).unwrap();
    v[0].clone()
}

/// topic -> (type, messages, connections).
fn topics(info: &Value) -> BTreeMap<String, (String, u64, u64)> {
    info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["topic"].as_str().unwrap().to_string(),
                (
                    t["msgtype"].as_str().unwrap().to_string(),
                    t["messages"].as_u64().unwrap(),
                    t["connections"].as_u64().unwrap(),
                ),
            )
        })
        .collect()
}

fn expect(info: &Value, total: u64, want: &[(&str, &str, u64, u64)]) {
    assert_eq!(info["messages"], total, "{info}");
    let got = topics(info);
    let want: BTreeMap<String, (String, u64, u64)> = want
        .iter()
        .map(|(t, ty, n, c)| (t.to_string(), (ty.to_string(), *n, *c)))
        .collect();
    assert_eq!(got, want, "{}", info["path"]);
}

#[test]
fn conformance_mcap_files_report_their_topics_types_and_counts() {
    let Some(shared) = common::shared("conformance MCAP files") else {
        return;
    };
    let c = shared.join("conformance/ros2_mcap");
    let talker = inspect_json(&c.join("talker/talker.mcap"));
    expect(
        &talker,
        20,
        &[
            (
                "/parameter_events",
                "rcl_interfaces/msg/ParameterEvent",
                0,
                1,
            ),
            ("/rosout", "rcl_interfaces/msg/Log", 10, 1),
            ("/topic", "std_msgs/msg/String", 10, 1),
        ],
    );
    assert_eq!(talker["profile"], "ros2");
    assert_eq!(talker["compression"], serde_json::json!(["zstd"]));
    expect(
        &inspect_json(&c.join("cdr_test/cdr_test_0.mcap")),
        7,
        &[
            ("/array_topic", "test_msgs/msg/Arrays", 4, 1),
            ("/test_topic", "test_msgs/msg/BasicTypes", 3, 1),
        ],
    );
    expect(
        &inspect_json(&c.join("convert_b/rewriter_b_0.mcap")),
        75,
        &[
            ("a_empty", "test_msgs/msg/Empty", 25, 1),
            ("c_strings", "test_msgs/msg/Strings", 50, 1),
        ],
    );
    // rosbags 0.11.9 fails to parse this file's service-event schema; satdata does not parse schemas.
    let events = c.join("bag_with_topics_and_service_events");
    expect(
        &inspect_json(&events),
        10,
        &[
            (
                "/events/write_split",
                "rosbag2_interfaces/msg/WriteSplitEvent",
                0,
                1,
            ),
            (
                "/test_service1/_service_event",
                "test_msgs/srv/BasicTypes_Event",
                4,
                1,
            ),
            (
                "/test_service2/_service_event",
                "test_msgs/srv/BasicTypes_Event",
                4,
                1,
            ),
            ("/test_topic1", "test_msgs/msg/Strings", 1, 1),
            ("/test_topic2", "test_msgs/msg/Strings", 1, 1),
        ],
    );
    assert_eq!(inspect_json(&events)["container"], "mcap");

    // The talker's strings decode, in order.
    let rec = Recording::open(&c.join("talker/talker.mcap")).unwrap();
    let strings = read_strings(&rec, "/topic");
    let want: Vec<String> = (0..10).map(|k| format!("Hello, world! {k}")).collect();
    assert_eq!(strings, want);
}

fn read_strings(rec: &Recording, topic: &str) -> Vec<String> {
    let read = rec
        .read(&ReadRequest {
            whole: [topic.to_string()].into(),
            ..Default::default()
        })
        .unwrap();
    read.messages
        .iter()
        .map(
            |m| match decode::decode(MessageType::String, &m.data, m.encoding).unwrap() {
                Message::String(s) => s.data,
                other => panic!("{other:?}"),
            },
        )
        .collect()
}

const ROS1_TOPICS: [(&str, &str, u64); 9] = [
    ("/rosout", "rosgraph_msgs/Log", 10),
    ("/tf", "tf/tfMessage", 2688),
    ("/tf_static", "tf2_msgs/TFMessage", 1),
    ("/turtle1/cmd_vel", "geometry_msgs/Twist", 357),
    ("/turtle1/color_sensor", "turtlesim/Color", 1351),
    ("/turtle1/pose", "turtlesim/Pose", 1344),
    ("/turtle2/cmd_vel", "geometry_msgs/Twist", 208),
    ("/turtle2/color_sensor", "turtlesim/Color", 1344),
    ("/turtle2/pose", "turtlesim/Pose", 1344),
];

#[test]
fn conformance_bags_and_db3_report_their_topics_types_and_counts() {
    let Some(shared) = common::shared("conformance bags and .db3") else {
        return;
    };
    if !rosbags_ready("conformance bags and .db3") {
        return;
    }
    let c = shared.join("conformance");
    for (file, compression, conns) in [
        ("example.bag", "none", [3u64, 2]),
        ("example-lz4.bag", "lz4", [1, 1]),
        ("example-bz2.bag", "bz2", [1, 1]),
    ] {
        let info = inspect_json(&c.join("ros1").join(file));
        let want: Vec<(&str, &str, u64, u64)> = ROS1_TOPICS
            .iter()
            .map(|(t, ty, n)| {
                let k = match *t {
                    "/rosout" => conns[0],
                    "/tf" => conns[1],
                    _ => 1,
                };
                (*t, *ty, *n, k)
            })
            .collect();
        expect(&info, 8647, &want);
        assert_eq!(
            info["compression"],
            serde_json::json!([compression]),
            "{file}"
        );
        assert_eq!(info["start_ns"], 1_396_293_887_844_783_943u64, "{file}");
        assert_eq!(info["end_ns"], 1_396_293_909_544_870_199u64, "{file}");
    }
    let empty = inspect_json(&c.join("ros1/no-messages.bag"));
    expect(&empty, 0, &[]);
    assert!(empty["start_ns"].is_null());

    let db3 = [
        (
            "/parameter_events",
            "rcl_interfaces/msg/ParameterEvent",
            0,
            1,
        ),
        ("/rosout", "rcl_interfaces/msg/Log", 10, 1),
        ("/topic", "std_msgs/msg/String", 10, 1),
    ];
    // rosbags' directory reader reports 20 messages here but yields none (metadata.yaml and the database
    // disagree on QoS); satdata reads the database itself and gets all of them.
    expect(&inspect_json(&c.join("ros2_db3/talker")), 20, &db3);
    expect(
        &inspect_json(&c.join("ros2_db3/talker/talker.db3")),
        20,
        &db3,
    );
    let rec = Recording::open(&c.join("ros2_db3/talker")).unwrap();
    let want: Vec<String> = (0..10).map(|k| format!("Hello, world! {k}")).collect();
    assert_eq!(read_strings(&rec, "/topic"), want);
    expect(
        &inspect_json(&c.join("ros2_db3/cdr_test")),
        7,
        &[
            ("/array_topic", "test_msgs/msg/Arrays", 4, 1),
            ("/test_topic", "test_msgs/msg/BasicTypes", 3, 1),
        ],
    );

    // The bag's transforms decode to what rosbags' own deserializer reads.
    let py = common::python_with(&["rosbags"], "ROS1 transforms").unwrap();
    let script = r#"
import json, sys
from pathlib import Path
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS1_NOETIC)
from rosbags.typesys import get_types_from_msg
out = []
with Reader(Path(sys.argv[1])) as r:
    for c in r.connections:
        if c.topic in ('/tf', '/tf_static'):
            ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
    conns = [c for c in r.connections if c.topic in ('/tf', '/tf_static')]
    for c, t, raw in r.messages(connections=conns):
        m = ts.deserialize_ros1(raw, c.msgtype)
        for x in m.transforms:
            out.append([c.topic, x.header.frame_id, x.child_frame_id, x.header.stamp.sec, x.header.stamp.nanosec,
                        x.transform.translation.x, x.transform.translation.y, x.transform.rotation.z, x.transform.rotation.w])
print(json.dumps(out))
"#;
    for file in ["example.bag", "example-lz4.bag", "example-bz2.bag"] {
        let path = c.join("ros1").join(file);
        let o = common::python_run(&py, script, &[path.to_str().unwrap()]);
        let want: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
        let rec = Recording::open(&path).unwrap();
        let read = rec
            .read(&ReadRequest {
                whole: ["/tf".to_string(), "/tf_static".to_string()].into(),
                ..Default::default()
            })
            .unwrap();
        let mut got = Vec::new();
        for m in &read.messages {
            assert_eq!(m.encoding, Encoding::Ros1);
            let Message::TfMessage(tf) =
                decode::decode(MessageType::TfMessage, &m.data, m.encoding).unwrap()
            else {
                panic!()
            };
            for x in tf.transforms {
                got.push(serde_json::json!([
                    m.topic.as_ref(),
                    x.header.frame_id,
                    x.child_frame_id,
                    x.header.stamp.sec,
                    x.header.stamp.nsec,
                    x.transform.translation[0],
                    x.transform.translation[1],
                    x.transform.rotation[2],
                    x.transform.rotation[3]
                ]));
            }
        }
        assert_eq!(got.len(), 2689, "{file}");
        assert_eq!(want.len(), 2689, "{file}");
        let diff: Vec<(usize, &Value, &Value)> = got
            .iter()
            .zip(&want)
            .enumerate()
            .filter(|(_, (a, b))| !same(a, b))
            .map(|(i, (a, b))| (i, a, b))
            .take(3)
            .collect();
        assert!(diff.is_empty(), "{file}: {diff:?}");
    }
}

/// Equal, with floats within 1e-12 relative (serde_json's float parsing may be off by an ulp).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        (Value::Number(p), Value::Number(q)) if p.is_f64() || q.is_f64() => {
            let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
            (p - q).abs() <= 1e-12 * p.abs().max(1.0)
        }
        _ => a == b,
    }
}

#[test]
fn decoder_agrees_with_rosbags_on_every_type_in_both_wire_formats() {
    let Some(py) = common::python_with(&["rosbags", "numpy"], "decoder vectors") else {
        return;
    };
    let o = Command::new(py)
        .arg(common::root().join("tests/python/ros_messages.py"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cases: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(cases.len(), 6);
    let hex = |s: &str| -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    };
    let f64s = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let header_ok = |h: &decode::Header, v: &Value| {
        assert_eq!(h.frame_id, v["frame_id"].as_str().unwrap());
        assert_eq!(h.stamp.sec, v["sec"].as_i64().unwrap());
        assert_eq!(i64::from(h.stamp.nsec), v["nsec"].as_i64().unwrap());
    };
    let tf_ok = |x: &decode::TransformStamped, v: &Value| {
        header_ok(&x.header, v);
        assert_eq!(x.child_frame_id, v["child"].as_str().unwrap());
        assert_eq!(x.transform.translation.to_vec(), f64s(&v["t"]));
        assert_eq!(x.transform.rotation.to_vec(), f64s(&v["q"]));
    };
    for case in &cases {
        let ty = MessageType::from_name(case["type"].as_str().unwrap()).unwrap();
        let v = &case["value"];
        for (key, enc) in [
            ("cdr_le", Encoding::Cdr),
            ("cdr_be", Encoding::Cdr),
            ("ros1", Encoding::Ros1),
        ] {
            let bytes = hex(case[key].as_str().unwrap());
            let m = decode::decode(ty, &bytes, enc)
                .unwrap_or_else(|e| panic!("{} {key}: {e}", case["type"]));
            match m {
                Message::JointState(j) => {
                    header_ok(&j.header, v);
                    let names: Vec<&str> = v["name"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|n| n.as_str().unwrap())
                        .collect();
                    assert_eq!(j.name, names);
                    assert_eq!(j.position, f64s(&v["position"]));
                    assert_eq!(j.velocity, f64s(&v["velocity"]));
                    assert_eq!(j.effort, f64s(&v["effort"]));
                }
                Message::PointCloud2(p) => {
                    header_ok(&p.header, v);
                    assert_eq!(p.point_step, 24);
                    let pc = decode::decode_points(&p).unwrap();
                    let want: Vec<[f32; 3]> = v["xyz"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|q| {
                            let q = f64s(q);
                            [q[0] as f32, q[1] as f32, q[2] as f32]
                        })
                        .collect();
                    assert_eq!(pc.xyz, want, "{key}");
                }
                Message::PoseStamped(p) => {
                    header_ok(&p.header, v);
                    assert_eq!(p.pose.translation.to_vec(), f64s(&v["t"]));
                    assert_eq!(p.pose.rotation.to_vec(), f64s(&v["q"]));
                }
                Message::TransformStamped(x) => tf_ok(&x, v),
                Message::TfMessage(tf) => {
                    let want = v["transforms"].as_array().unwrap();
                    assert_eq!(tf.transforms.len(), want.len());
                    for (x, w) in tf.transforms.iter().zip(want) {
                        tf_ok(x, w);
                    }
                }
                Message::String(s) => assert_eq!(s.data, v["data"].as_str().unwrap()),
            }
            // Truncated bytes are an error, never a panic or a wrong value.
            for cut in [1, bytes.len() / 2, bytes.len().saturating_sub(5)] {
                if cut < bytes.len() && cut > 0 {
                    assert!(
                        decode::decode(ty, &bytes[..cut], enc).is_err(),
                        "{key} cut {cut}"
                    );
                }
            }
        }
    }
}

/// Replaces the first occurrence of `from` with `to` (same length) in `data`.
fn patch(data: &mut [u8], from: &[u8], to: &[u8]) {
    assert_eq!(from.len(), to.len());
    let at = data
        .windows(from.len())
        .position(|w| w == from)
        .expect("pattern present");
    data[at..at + to.len()].copy_from_slice(to);
}

fn in_second_episode(m: &SampleMessage) -> bool {
    m.2 > T0_NS + 1_700_000_000
}

#[test]
fn bad_recordings_fail_alone_naming_file_topic_and_joint() {
    let cb = Codebook::builtin().unwrap();
    let messages = samples::sample_messages(&cb).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("in");
    std::fs::create_dir_all(&inputs).unwrap();

    // A good recording, and one truncated at 60%.
    write(&inputs.join("a_good.mcap"), &messages);
    let bytes = std::fs::read(inputs.join("a_good.mcap")).unwrap();
    std::fs::write(
        inputs.join("b_truncated.mcap"),
        &bytes[..bytes.len() * 6 / 10],
    )
    .unwrap();
    // One without the hand topic.
    let no_hand: Vec<SampleMessage> = messages
        .iter()
        .filter(|m| m.0 != "/xhand/joint_states")
        .cloned()
        .collect();
    write(&inputs.join("c_no_hand.mcap"), &no_hand);
    // One whose hand driver stops publishing `pinky2` in the second demonstration.
    let mut renamed = messages.clone();
    for m in renamed
        .iter_mut()
        .filter(|m| m.0 == "/xhand/joint_states" && in_second_episode(m))
    {
        patch(&mut m.3, b"pinky2\0", b"pinkyX\0");
    }
    write(&inputs.join("d_no_pinky2.mcap"), &renamed);
    // One whose second demonstration's clouds lack `z`.
    let mut flat = messages.clone();
    for m in flat
        .iter_mut()
        .filter(|m| m.0 == "/camera/depth/points" && in_second_episode(m))
    {
        patch(&mut m.3, &[2, 0, 0, 0, b'z', 0], &[2, 0, 0, 0, b'w', 0]);
    }
    write(&inputs.join("e_no_z.mcap"), &flat);
    // One whose arm stamps go back once in the second demonstration.
    let mut back = messages.clone();
    let arm: Vec<usize> = (0..back.len())
        .filter(|&i| back[i].0 == "/xarm/joint_states" && in_second_episode(&back[i]))
        .collect();
    let (i, j) = (arm[3], arm[4]);
    let (si, sj) = (back[i].3[4..12].to_vec(), back[j].3[4..12].to_vec());
    back[i].3[4..12].copy_from_slice(&sj);
    back[j].3[4..12].copy_from_slice(&si);
    write(&inputs.join("f_backwards.mcap"), &back);
    // One whose markers never say `start`.
    let mut no_start = messages.clone();
    for m in no_start.iter_mut().filter(|m| m.0 == "/episode/marker") {
        if m.3.windows(6).any(|w| w == b"start\0") {
            patch(&mut m.3, b"start\0", b"begin\0");
        }
    }
    write(&inputs.join("g_no_start.mcap"), &no_start);

    let s = ingest(&inputs, &mapping(), &dir.path().join("out"));
    let skips = skipped(&s);
    let reason = |id: &str| -> String {
        skips
            .iter()
            .find(|(e, _)| e == id)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| panic!("{id} not skipped: {skips:?}"))
    };
    // The copy cut at 60% ends inside its only chunk, one zstd block: nothing before the break can be
    // decoded, and the error says the file is truncated (tests/robot_logs.rs checks recovered prefixes).
    let r = reason("b_truncated");
    assert!(
        r.contains("b_truncated.mcap") && r.contains("truncated"),
        "{r}"
    );
    for k in 0..2 {
        let r = reason(&format!("c_no_hand/ep000{k}"));
        assert!(
            r.contains("c_no_hand.mcap")
                && r.contains("/xhand/joint_states")
                && r.contains("not in the recording"),
            "{r}"
        );
    }
    // A hand driver that stops publishing `pinky2` is merged by name like a second publisher: the frames
    // its remaining messages cannot cover are dropped and reported (a name no message ever carries is an
    // error, tests/robot_logs.rs), so d_no_pinky2's second demonstration is written, shorter.
    assert!(
        skips.iter().all(|(e, _)| !e.starts_with("d_no_pinky2")),
        "{skips:?}"
    );
    let r = reason("e_no_z/ep0001");
    assert!(
        r.contains("e_no_z.mcap")
            && r.contains("/camera/depth/points")
            && r.contains("no field `z`"),
        "{r}"
    );
    let r = reason("f_backwards/ep0001");
    assert!(
        r.contains("f_backwards.mcap")
            && r.contains("/xarm/joint_states")
            && r.contains("must increase"),
        "{r}"
    );
    let r = reason("g_no_start");
    assert!(
        r.contains("g_no_start.mcap") && r.contains("no `start` marker on /episode/marker"),
        "{r}"
    );
    assert_eq!(skips.len(), 1 + 2 + 2 + 1, "{skips:?}");
    // Everything else goes on: a_good (2), d (2), and the first demonstration of e and f.
    assert_eq!(s["episodes"], 2 + 2 + 2, "{s}");

    // A mapping that names a joint the embodiment lacks fails up front, naming the file and joint.
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        samples::SAMPLE_MAPPING.replace("\"arm_joint5\"", "\"arm_joint8\""),
    )
    .unwrap();
    let o = common::satdata(&[
        "ingest",
        "robot",
        inputs.to_str().unwrap(),
        "--mapping",
        bad.to_str().unwrap(),
        "--out",
        dir.path().join("out2").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.toml") && e.contains("arm_joint8"), "{e}");
}

#[test]
fn truncated_bags_fail_alone_naming_the_file() {
    if !rosbags_ready("truncated ROS1 bag") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = std::fs::read(sample("ros1/pick_place.bag")).unwrap();
    std::fs::write(dir.path().join("a.bag"), &bag).unwrap();
    std::fs::write(dir.path().join("b.bag"), &bag[..bag.len() / 2]).unwrap();
    let s = ingest(dir.path(), &mapping(), &dir.path().join("out"));
    assert_eq!(s["episodes"], 2, "{s}");
    let skips = skipped(&s);
    assert_eq!(skips.len(), 1, "{skips:?}");
    assert_eq!(skips[0].0, "b");
    assert!(skips[0].1.contains("b.bag"), "{:?}", skips[0]);
}

#[test]
fn inspect_reports_the_sample_recording() {
    let info = inspect_json(&sample("mcap/pick_place.mcap"));
    let want = [
        ("/camera/depth/points", "sensor_msgs/msg/PointCloud2", 30, 1),
        ("/episode/marker", "std_msgs/msg/String", 4, 1),
        ("/task/instruction", "std_msgs/msg/String", 2, 1),
        ("/tf", "tf2_msgs/msg/TFMessage", 61, 1),
        ("/tf_static", "tf2_msgs/msg/TFMessage", 1, 1),
        ("/xarm/joint_states", "sensor_msgs/msg/JointState", 91, 1),
        ("/xhand/joint_states", "sensor_msgs/msg/JointState", 90, 1),
    ];
    expect(&info, 279, &want);
    assert_eq!(info["start_ns"], T0_NS);
    assert_eq!(info["indexed"], true);
    let text = common::ok(&common::satdata(&[
        "inspect",
        sample("mcap/pick_place.mcap").to_str().unwrap(),
    ]));
    assert!(text.contains("2023-11-14T22:13:20.000Z"), "{text}");
    assert!(text.contains("/xhand/joint_states") && text.contains("sensor_msgs/msg/JointState"));
    if rosbags_ready("inspect of the ROS1 and ROS2 samples") {
        let bag = inspect_json(&sample("ros1/pick_place.bag"));
        let got = topics(&bag);
        for (t, ty, n, _) in want {
            assert_eq!(got[t].0, ty.replace("/msg/", "/"));
            assert_eq!(got[t].1, n);
        }
        assert_eq!(bag["compression"], serde_json::json!(["lz4"]));
        expect(&inspect_json(&sample("ros2/pick_place")), 279, &want);
    }
}

#[test]
fn without_rosbags_a_one_line_error_says_how_to_install_it_and_mcap_still_works() {
    let empty = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_satdata"))
        .args([
            "inspect",
            sample("ros1/pick_place.bag").to_str().unwrap(),
            sample("mcap/pick_place.mcap").to_str().unwrap(),
        ])
        .env("SATDATA_PYTHON_VENV", empty.path())
        .env_remove("VIRTUAL_ENV")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("pick_place.bag") && lines[0].contains("pip install rosbags==0.11.9"),
        "{err}"
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("pick_place.mcap") && out.contains("279 messages"),
        "{out}"
    );
}
