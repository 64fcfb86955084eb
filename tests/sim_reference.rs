//! Sim presets and codebook limits against the benchmarks' own model files and environment code.
//!
//! The MuJoCo XML under `../shared/reference/mjcf/` are public copies of the files the environments load:
//! every normalized preset range is compared with its actuator's `ctrlrange`, and every codebook limit with
//! its joint's `range`. Facts from upstream code that no reference file carries are cited where they are
//! used.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use satdata::codebook::{Codebook, Side};
use satdata::sources::sim::presets::{Preset, Unit};

/// `../shared/reference/mjcf`, or None (a skip; a failure when `CI` is set).
fn mjcf() -> Option<std::path::PathBuf> {
    match common::shared("sim presets vs reference MJCF") {
        Some(s) => Some(s.join("reference/mjcf")),
        None if std::env::var_os("CI").is_some() => {
            panic!("CI is set but ../shared (the reference MJCF files) is missing")
        }
        None => None,
    }
}

/// Every `<tag ...>` element's attributes, in file order (a scanner for these flat MJCF files: comments
/// are skipped, attribute values are double-quoted).
fn elements(path: &Path, tag: &str) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    let open = format!("<{tag} ");
    let mut rest = text.as_str();
    while let Some(i) = rest.find(&open) {
        // Skip elements inside comments.
        let before = &rest[..i];
        let in_comment = before
            .rfind("<!--")
            .is_some_and(|c| before[c..].find("-->").is_none());
        let body_start = i + open.len();
        let end = rest[body_start..]
            .find('>')
            .map(|e| body_start + e)
            .expect("element closes");
        let body = &rest[body_start..end];
        rest = &rest[end..];
        if in_comment {
            continue;
        }
        let mut attrs = BTreeMap::new();
        let mut b = body;
        while let Some(eq) = b.find("=\"") {
            let name = b[..eq].trim().to_string();
            let v0 = eq + 2;
            let v1 = b[v0..].find('"').map(|e| v0 + e).expect("attribute closes");
            attrs.insert(name, b[v0..v1].to_string());
            b = &b[v1 + 1..];
        }
        out.push(attrs);
    }
    out
}

fn pair(s: &str) -> [f64; 2] {
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(v.len(), 2, "range `{s}`");
    [v[0], v[1]]
}

/// name -> range attribute of every `<tag>` with both.
fn ranges(path: &Path, tag: &str, key: &str, attr: &str) -> BTreeMap<String, [f64; 2]> {
    elements(path, tag)
        .into_iter()
        .filter_map(|a| Some((a.get(key)?.clone(), pair(a.get(attr)?))))
        .collect()
}

fn close(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9
}

#[test]
fn adroit_preset_ranges_are_the_loaded_ctrlranges_and_codebook_limits_the_joint_ranges() {
    let Some(dir) = mjcf() else { return };
    // Actuators of the vikashplus/Adroit copy (joint_position_actuation.xml, keyed by joint).
    let mut ctrl = ranges(
        &dir.join("adroit_act.xml"),
        "position",
        "joint",
        "ctrlrange",
    );
    assert_eq!(ctrl.len(), 24);
    // The environments load mj_envs' DAPG_assets.xml instead, which differs from that copy in one place:
    // `<general name="A_WRJ1" joint="WRJ1" ctrlrange="-0.524 0.175" ...>` (the copy has the rounded
    // -0.52 0.17). Upstream: ethanluoyc/mj_envs@f352b9cda4a5ea28cbdfa2a5c0691281b56739d1:
    // mj_envs/hand_manipulation_suite/assets/DAPG_assets.xml (A_THJ4 has no ctrlrange there and takes the
    // default class's -1 1, equal to the copy's).
    let copy = ctrl.insert("WRJ1".into(), [-0.524, 0.175]);
    assert_eq!(
        copy,
        Some([-0.52, 0.17]),
        "the reference copy's rounded WRJ1"
    );

    let joints = ranges(&dir.join("adroit_chain.xml"), "joint", "name", "range");
    assert_eq!(joints.len(), 24);
    let cb = Codebook::builtin().unwrap();
    let emb = cb.embodiment("adroit").unwrap();
    for (name, r) in &joints {
        let j = &emb.joints[emb.joint_index(name).unwrap_or_else(|| panic!("{name}"))];
        assert!(
            close([j.lower, j.upper], *r),
            "codebook {name} {:?} vs chain.xml {r:?}",
            [j.lower, j.upper]
        );
    }
    let mut compared = 0;
    for task in ["pen", "hammer", "door", "relocate"] {
        let p = Preset::builtin(&format!("adroit_{task}")).unwrap();
        for col in &p.actions {
            let Some(want) = ctrl.get(&col.joint) else {
                continue; // arm DoFs: their actuators are in DAPG_<task>.xml, not in the reference copies
            };
            assert_eq!(col.unit, Unit::Normalized, "{task} {}", col.joint);
            let got = col.range.unwrap();
            assert!(
                close(got, *want),
                "adroit_{task} {}: preset {got:?}, XML ctrlrange {want:?}",
                col.joint
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 4 * 24);
}

#[test]
fn bidexhands_ranges_sides_and_dropped_wrench_columns_follow_the_upstream_model() {
    let Some(dir) = mjcf() else { return };
    let ctrl = ranges(
        &dir.join("bidex_shared.xml"),
        "position",
        "joint",
        "ctrlrange",
    );
    assert_eq!(ctrl.len(), 20, "20 finger actuators per hand");
    let joints = ranges(&dir.join("bidex_robot.xml"), "joint", "name", "range");
    let cb = Codebook::builtin().unwrap();
    let emb = cb.embodiment("bidexhands").unwrap();
    // robot1.xml is robot.xml with the prefix "robot1:" (PKU-MARL/DexterousHands
    // assets/mjcf/open_ai_assets/hand/): both hands are right hands with the same ranges.
    for prefix in ["robot0:", "robot1:"] {
        for (name, r) in &joints {
            let name = name.replacen("robot0:", prefix, 1);
            let j = &emb.joints[emb.joint_index(&name).unwrap_or_else(|| panic!("{name}"))];
            assert!(
                close([j.lower, j.upper], *r),
                "codebook {name} {:?} vs robot.xml {r:?}",
                [j.lower, j.upper]
            );
        }
    }
    assert!(
        emb.joints.iter().all(|j| j.side == Side::Right),
        "both Bi-DexHands hands are right hands"
    );
    let mut compared = 0;
    for p in Preset::builtin_all()
        .unwrap()
        .iter()
        .filter(|p| p.benchmark == "bidexhands")
    {
        for col in p.actions.iter().filter(|c| c.kept()) {
            let base = col.joint.replacen("robot1:", "robot0:", 1);
            let want = ctrl
                .get(&base)
                .unwrap_or_else(|| panic!("{}: {} has no actuator", p.name, col.joint));
            let got = col.range.unwrap();
            assert!(
                close(got, *want),
                "{} {}: preset {got:?}, XML ctrlrange {want:?}",
                p.name,
                col.joint
            );
            compared += 1;
        }
        // 52-D tasks: [0:6] and [26:32] are force / torque commands (shadow_hand_catch_underarm.py
        // pre_physics_step: apply_forces = actions[:, 0:3] * dt * transition_scale * 100000, apply_torque =
        // actions[:, 3:6] * dt * orientation_scale * 1000; PKU-MARL/DexterousHands@dc41afd134cebfe4d80a5b861f0b8c15d734320a).
        if p.width() == 52 {
            let dropped: Vec<usize> = (0..52).filter(|&c| !p.actions[c].kept()).collect();
            assert_eq!(
                dropped,
                [0, 1, 2, 3, 4, 5, 26, 27, 28, 29, 30, 31],
                "{}",
                p.name
            );
        }
    }
    assert_eq!(compared, 5 * 40);
}

#[test]
fn dexart_rate_is_frame_skip_times_the_sapien_timestep() {
    // DexArt: create_env(..., frame_skip=10) and every sim_env sets scene.set_timestep(0.004); DP3's
    // gen_demonstration_expert.py calls create_env without frame_skip. Upstream:
    // YanjieZe/3D-Diffusion-Policy@e65e2ae8c6fcc36d6ff016766aa3c56e86147ad2:third_party/dexart-release/
    // dexart/env/create_env.py, dexart/env/sim_env/laptop_env.py, examples/gen_demonstration_expert.py.
    let control_period = 10.0 * 0.004;
    for task in ["laptop", "faucet", "bucket", "toilet"] {
        let p = Preset::builtin(&format!("dexart_{task}")).unwrap();
        let rate = p.zarr.as_ref().unwrap().rate_hz;
        assert!(
            (rate - 1.0 / control_period).abs() < 1e-9,
            "dexart_{task}: {rate} Hz"
        );
    }
}
