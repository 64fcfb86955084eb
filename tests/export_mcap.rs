//! `satdata export mcap`: the recording read back by satdata's own `inspect` and by the mcap crate's reader,
//! with message counts and time ranges matching the exported episode, JointState decoded with the `cdr`
//! crate, the foxglove.PointCloud JSON decoded here, and each wrist transform checked against the 6D
//! rotation by this test's own quaternion-to-matrix arithmetic.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use satdata::shard::{Dataset, Sample, SampleView};

fn samples(dir: &Path) -> Vec<Sample> {
    let ds = Dataset::open(dir).unwrap();
    let mut out = Vec::new();
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1024).unwrap() {
            let b = b.unwrap();
            out.extend(SampleView::new(&b, r.path()).samples().unwrap());
        }
    }
    out
}

#[derive(serde::Deserialize)]
#[allow(dead_code)]
struct Time {
    sec: i32,
    nanosec: u32,
}
#[derive(serde::Deserialize)]
#[allow(dead_code)]
struct Header {
    stamp: Time,
    frame_id: String,
}
#[derive(serde::Deserialize)]
#[allow(dead_code)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

fn unbase64(s: &str) -> Vec<u8> {
    let val = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a' + 26) as u32,
            b'0'..=b'9' => (c - b'0' + 52) as u32,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("bad base64 {c}"),
        }
    };
    let mut out = Vec::new();
    for q in s.as_bytes().chunks(4) {
        let pad = q.iter().filter(|c| **c == b'=').count();
        let n = q
            .iter()
            .map(|c| if *c == b'=' { 0 } else { val(*c) })
            .fold(0u32, |a, v| a << 6 | v);
        let b = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&b[..3 - pad]);
    }
    out
}

#[test]
fn mcap_export_reads_back_with_matching_counts_and_times() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    // dexcap: two floating wrists (9 channels each) and two LEAP hands; clouds with colours.
    common::ok(&common::satdata(&[
        "ingest",
        "synthetic",
        "-e",
        "dexcap",
        "--episodes",
        "2",
        "--seconds",
        "1.5",
        "--out",
        ds.to_str().unwrap(),
        "-T",
        "4",
        "-N",
        "64",
        "--quiet",
    ]));
    let all = samples(&ds);
    let id = all[0].episode_id.to_string();
    let mut ep: Vec<&Sample> = all.iter().filter(|s| *s.episode_id == *id).collect();
    ep.sort_by_key(|s| s.start_frame);
    let frames = ep.len() as u64;
    let with_cloud = ep
        .iter()
        .filter(|s| {
            s.clouds
                .as_ref()
                .and_then(|c| c.last().cloned())
                .flatten()
                .is_some()
        })
        .count() as u64;
    assert!(with_cloud > 0);
    let span = ep.last().unwrap().start_time - ep[0].start_time;

    let file = tmp.path().join("ep.mcap");
    let o = common::satdata(&[
        "export",
        "mcap",
        ds.to_str().unwrap(),
        "--episodes",
        &id,
        "--out",
        file.to_str().unwrap(),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    assert_eq!(
        summary["episodes"].as_array().unwrap().len(),
        1,
        "{summary}"
    );
    // Deterministic: the same export again is byte-identical.
    let again = tmp.path().join("again.mcap");
    common::ok(&common::satdata(&[
        "export",
        "mcap",
        ds.to_str().unwrap(),
        "--episodes",
        &id,
        "--out",
        again.to_str().unwrap(),
        "--quiet",
    ]));
    assert_eq!(
        std::fs::read(&file).unwrap(),
        std::fs::read(&again).unwrap()
    );

    // satdata inspect.
    let o = common::satdata(&["inspect", file.to_str().unwrap(), "--json"]);
    let info: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    let info = &info[0];
    let counts: BTreeMap<String, u64> = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["topic"].as_str().unwrap().to_string(),
                t["messages"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(counts["/joint_states"], frames, "{info}");
    assert_eq!(counts["/joint_commands"], frames, "{info}");
    assert_eq!(counts["/point_cloud"], with_cloud, "{info}");
    assert_eq!(counts["/log"], 1, "{info}");
    assert_eq!(counts["/tf"], 2 * frames, "{info}");
    let duration = info["duration_s"].as_f64().unwrap();
    assert!((duration - span).abs() < 1e-6, "{duration} vs {span}");

    // The mcap crate's reader.
    let bytes = std::fs::read(&file).unwrap();
    let mut per_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        per_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
    }
    let js = &per_topic["/joint_states"];
    assert_eq!(js.len() as u64, frames);
    let (t0, t1) = (js[0].0, js.last().unwrap().0);
    assert!(((t1 - t0) as f64 * 1e-9 - span).abs() < 1e-6);
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let emb = cb.embodiment("dexcap").unwrap();
    for (k, (t, data)) in js.iter().enumerate() {
        let msg: JointState = cdr::deserialize(data).unwrap();
        let s = ep[k];
        assert_eq!(msg.name.len(), s.state.len());
        for (j, n) in msg.name.iter().enumerate() {
            assert_eq!(*n, emb.joints[s.tokens.index[j] as usize].name);
            assert_eq!(msg.position[j], s.state[j] as f64);
        }
        let stamp = msg.header.stamp.sec as u64 * 1_000_000_000 + msg.header.stamp.nanosec as u64;
        assert_eq!(stamp, *t);
        assert!(((t - t0) as f64 * 1e-9 - (s.start_time - ep[0].start_time)).abs() < 1e-6);
    }

    // The first point cloud: real points with colours, as in the dataset.
    let first_cloud = ep
        .iter()
        .find_map(|s| s.clouds.as_ref().and_then(|c| c.last().cloned()).flatten())
        .unwrap();
    let pc: serde_json::Value = serde_json::from_slice(&per_topic["/point_cloud"][0].1).unwrap();
    assert_eq!(pc["point_stride"], 16);
    let data = unbase64(pc["data"].as_str().unwrap());
    assert_eq!(data.len(), first_cloud.count * 16);
    for k in 0..first_cloud.count {
        let p = &data[k * 16..k * 16 + 16];
        let f = |o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
        assert_eq!([f(0), f(4), f(8)], first_cloud.xyz[k]);
        assert_eq!([p[12], p[13], p[14]], first_cloud.rgb.as_ref().unwrap()[k]);
    }

    // Wrist transforms: translation = the wrist channels; the quaternion's matrix has the normalized 6D
    // columns (Gram-Schmidt) as its first two columns.
    let tf = &per_topic["/tf"];
    let names: Vec<&str> = ep[0]
        .tokens
        .index
        .iter()
        .map(|&i| emb.joints[i as usize].name.as_str())
        .collect();
    let col = |n: &str| names.iter().position(|x| *x == n).unwrap();
    for (k, s) in ep.iter().enumerate().take(5) {
        for (m, side) in ["left_", "right_"].iter().enumerate() {
            let v: serde_json::Value = serde_json::from_slice(&tf[2 * k + m].1).unwrap();
            assert_eq!(v["child_frame_id"], format!("{side}wrist"));
            let tx = s.state[col(&format!("{side}wrist_tx"))] as f64;
            assert!((v["translation"]["x"].as_f64().unwrap() - tx).abs() < 1e-12);
            let r: Vec<f64> = (0..6)
                .map(|c| s.state[col(&format!("{side}wrist_rot6d_{c}"))] as f64)
                .collect();
            let q = &v["rotation"];
            let (x, y, z, w) = (
                q["x"].as_f64().unwrap(),
                q["y"].as_f64().unwrap(),
                q["z"].as_f64().unwrap(),
                q["w"].as_f64().unwrap(),
            );
            // Rotation matrix columns of a unit quaternion.
            let c1 = [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y + z * w),
                2.0 * (x * z - y * w),
            ];
            let c2 = [
                2.0 * (x * y - z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z + x * w),
            ];
            let na = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            let a = [r[0] / na, r[1] / na, r[2] / na];
            let d = a[0] * r[3] + a[1] * r[4] + a[2] * r[5];
            let b = [r[3] - d * a[0], r[4] - d * a[1], r[5] - d * a[2]];
            let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
            for i in 0..3 {
                assert!(
                    (c1[i] - a[i]).abs() < 1e-9,
                    "frame {k} {side}: {c1:?} vs {a:?}"
                );
                assert!((c2[i] - b[i] / nb).abs() < 1e-9, "frame {k} {side}");
            }
        }
    }

    // Two episodes follow one another: the second starts after the first ends.
    let both = tmp.path().join("both.mcap");
    let o = common::satdata(&[
        "export",
        "mcap",
        ds.to_str().unwrap(),
        "--out",
        both.to_str().unwrap(),
        "--json",
    ]);
    let s: serde_json::Value = serde_json::from_str(&common::ok(&o)).unwrap();
    let eps = s["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 2);
    assert!(eps[1]["start_ns"].as_u64().unwrap() > eps[0]["end_ns"].as_u64().unwrap());
    // An unknown episode is an error naming it; an existing file is not replaced without --overwrite.
    let o = common::satdata(&[
        "export",
        "mcap",
        ds.to_str().unwrap(),
        "--episodes",
        "nope",
        "--out",
        tmp.path().join("n.mcap").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("nope"));
    let o = common::satdata(&[
        "export",
        "mcap",
        ds.to_str().unwrap(),
        "--out",
        both.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("already exists"));
}
