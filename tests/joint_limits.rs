//! One joint-limit policy for every source: values beyond the codebook limits are counted per joint in the
//! summary and the manifest under both `clamp` and `keep`; sim and robot episodes are treated alike; and
//! `validate` accepts a `keep` dataset's counted values while rejecting uncounted ones.
//!
//! The out-of-limit values come from upstream facts, not from satdata's own generators: Adroit's loaded
//! `DAPG_assets.xml` gives `A_WRJ0` the ctrlrange -0.79..0.61 while `chain.xml` limits the joint `WRJ0`
//! to -0.785..0.611, so a fully negative command (a = -1) lands 5 mrad below the joint limit; and the
//! public xHand URDF limits `right_hand_index_joint1` to 0..1.919, which a 2.5 rad calibration offset
//! pushes every sample beyond.

mod common;

use std::path::{Path, PathBuf};

use satdata::codebook::Codebook;
use satdata::joint_limits::LimitPolicy;
use satdata::shard::manifest::Manifest;
use satdata::sources::Source;
use satdata::sources::robot::RobotSource;
use satdata::sources::robot::mapping::Mapping;
use satdata::sources::sim::{SimOptions, SimSource, SuccessRule};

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

/// Ingests `source` under `policy`, then runs `satdata validate`; returns the manifest and whether it
/// validated.
fn build_and_validate(source: &dyn Source, out: &Path, policy: LimitPolicy) -> (Manifest, bool) {
    let mut o = common::small_options();
    o.clouds.points = 32;
    o.limits = policy;
    let s = common::build(&[source], out, &o);
    assert!(s.episodes > 0, "{:?}", s.skipped);
    let m = Manifest::read(out).unwrap();
    assert_eq!(s.limits, m.limits, "summary and manifest agree");
    let v = common::satdata(&["validate", out.to_str().unwrap()]);
    (m, v.status.success())
}

/// Both policies count the same values; clamp validates; keep validates, and stops validating once the
/// manifest no longer counts the joint.
fn check_policies(source: &dyn Source, key: &str, expected: u64) {
    let dir = tempfile::tempdir().unwrap();
    let (clamped, ok) = build_and_validate(source, &dir.path().join("clamp"), LimitPolicy::Clamp);
    assert!(ok, "a clamped dataset validates");
    assert_eq!(clamped.limits.policy, LimitPolicy::Clamp);
    assert_eq!(
        clamped.limits.per_joint.get(key),
        Some(&expected),
        "{:?}",
        clamped.limits
    );
    let kept_dir = dir.path().join("keep");
    let (kept, ok) = build_and_validate(source, &kept_dir, LimitPolicy::Keep);
    assert!(
        ok,
        "a kept dataset validates: its manifest counts the values"
    );
    assert_eq!(
        kept.limits.per_joint, clamped.limits.per_joint,
        "keep and clamp count alike"
    );
    // The same dataset with the joint's count removed from the manifest: validate rejects it.
    let path = kept_dir.join("manifest.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    json["limits"]["per_joint"]
        .as_object_mut()
        .unwrap()
        .remove(key);
    std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap()).unwrap();
    let v = common::satdata(&["validate", kept_dir.to_str().unwrap()]);
    assert!(
        !v.status.success(),
        "uncounted out-of-limit values must not validate"
    );
    let text = String::from_utf8_lossy(&v.stdout).to_string() + &String::from_utf8_lossy(&v.stderr);
    assert!(text.contains("outside its limits"), "{text}");
}

/// Sets `data/action` column `col` to `value` in every row.
const SET_COLUMN: &str = r#"
import sys, zarr
a = zarr.open(sys.argv[1], mode="r+")["data/action"]
v = a[:]
v[:, int(sys.argv[2])] = float(sys.argv[3])
a[:] = v
"#;

#[test]
fn sim_wrj0_commands_below_the_joint_limit_are_counted_under_both_policies() {
    let Some(py) = common::python_with(&["zarr"], "sim limit policy") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("adroit_door_limits.zarr");
    copy_dir(
        &common::root().join("samples/sim/adroit_door_expert.zarr"),
        &store,
    );
    // adroit_door column 5 is A_WRJ0 (after ARTz, ARRx, ARRy, ARRz, WRJ1).
    common::python_run(&py, SET_COLUMN, &[store.to_str().unwrap(), "5", "-1.0"]);
    let src = SimSource::new(
        SimOptions {
            inputs: vec![store.clone()],
            preset: None,
            success: SuccessRule::default(),
            keep_origin_points: false,
        },
        &Codebook::builtin().unwrap(),
    )
    .unwrap();
    // The source writes what it converted: -0.79 (ctrlrange lower), 5 mrad below WRJ0's -0.785.
    let mut targets = 0u64;
    let mut below = 0u64;
    for key in src.list().unwrap() {
        let ep = src.load(&key).unwrap().remove(0);
        let c = ep.joint_names.iter().position(|j| j == "WRJ0").unwrap();
        let a = ep.actions.as_ref().unwrap();
        for k in 0..a.frames() {
            assert!((a.frame(k)[c] + 0.79).abs() < 1e-12);
            targets += 1;
        }
        below += (0..ep.frames())
            .filter(|&k| ep.positions.frame(k)[c] < -0.785)
            .count() as u64;
    }
    assert_eq!(targets, 120);
    check_policies(&src, "adroit/WRJ0", targets + below);
}

#[test]
fn robot_positions_beyond_the_urdf_limit_are_counted_under_both_policies() {
    let cb = Codebook::builtin().unwrap();
    let text =
        std::fs::read_to_string(common::root().join("mappings/robot/sample_xarm7_xhand.toml"))
            .unwrap();
    let from = r#"{ name = "index1", joint = "right_hand_index_joint1" }"#;
    assert!(text.contains(from));
    let text = text.replace(
        from,
        r#"{ name = "index1", joint = "right_hand_index_joint1", offset = 2.5 }"#,
    );
    let tmp = tempfile::tempdir().unwrap();
    let mapping_path = tmp.path().join("offset.toml");
    std::fs::write(&mapping_path, text).unwrap();
    let m = Mapping::load(&mapping_path, &cb).unwrap();
    let input: PathBuf = common::root().join("samples/robot/mcap/pick_place.mcap");
    let src = RobotSource::with_mapping(vec![input], m);
    let mut values = 0u64;
    for key in src.list().unwrap() {
        for ep in src.load(&key).unwrap() {
            let c = ep
                .joint_names
                .iter()
                .position(|j| j == "right_hand_index_joint1")
                .unwrap();
            // xhand_right.urdf: index_joint1 upper 1.919; every sample is offset past it.
            assert!((0..ep.frames()).all(|k| ep.positions.frame(k)[c] > 1.919));
            values += ep.frames() as u64 * if ep.actions.is_some() { 2 } else { 1 };
        }
    }
    assert!(values > 0);
    check_policies(&src, "xarm7_xhand_right/right_hand_index_joint1", values);
}
