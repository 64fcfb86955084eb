//! The binary works anywhere: copied into an empty temporary directory, with no checkout beside it and an
//! environment without the build's variables, it retargets to every built-in robot (all robot models are
//! compiled in), and the library reads no path of the build checkout at run time.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Every built-in robot of `satdata retarget --robot`.
const ROBOTS: [&str; 7] = [
    "xhand", "allegro", "shadow", "leap", "inspire", "ability", "svh",
];

/// Copies the built binary into `dir` and returns the copy.
fn copied_binary(dir: &Path) -> PathBuf {
    let bin = dir.join("satdata");
    std::fs::copy(env!("CARGO_BIN_EXE_satdata"), &bin).expect("copy the binary");
    bin
}

/// Runs `bin ARGS` in `cwd` with only PATH (and HOME) from this environment.
fn run_clean(bin: &Path, cwd: &Path, args: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(bin);
    cmd.args(args).current_dir(cwd).env_clear();
    for var in ["PATH", "HOME"] {
        if let Some(v) = std::env::var_os(var) {
            cmd.env(var, v);
        }
    }
    cmd.output().expect("run the copied binary")
}

#[test]
fn a_copied_binary_retargets_to_every_built_in_robot() {
    let dir = tempfile::tempdir().unwrap();
    let bin = copied_binary(dir.path());
    let input = dir.path().join("keypoints.npy");
    std::fs::copy(
        common::root().join("samples/quest/xhand_right_keypoints.npy"),
        &input,
    )
    .unwrap();
    for robot in ROBOTS {
        for hand in ["right", "left"] {
            let out = run_clean(
                &bin,
                dir.path(),
                &[
                    "--json",
                    "retarget",
                    "keypoints.npy",
                    "--robot",
                    robot,
                    "--mano-hand",
                    hand,
                ],
            );
            let text = common::ok(&out);
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            let t = &v["trajectories"][0];
            assert_eq!(t["embodiment"], format!("{robot}_{hand}"), "{v}");
            assert_eq!(t["frames"], 240, "{robot} {hand}");
            assert_eq!(v["failed"].as_array().map(Vec::len), Some(0), "{v}");
        }
    }
    // Nothing was written beside the binary but what the test put there.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    assert_eq!(names, ["keypoints.npy", "satdata"]);
}

#[test]
fn a_copied_binary_lists_and_validates_the_codebook() {
    let dir = tempfile::tempdir().unwrap();
    let bin = copied_binary(dir.path());
    let out = run_clean(&bin, dir.path(), &["codebook", "validate"]);
    common::ok(&out);
    let out = run_clean(&bin, dir.path(), &["--json", "codebook", "list"]);
    let v: serde_json::Value = serde_json::from_str(&common::ok(&out)).unwrap();
    assert!(
        v.as_array()
            .is_some_and(|a| a.iter().any(|e| e["name"] == "allegro_right")),
        "{v}"
    );
}

/// The library resolves no run-time path through the build checkout: `CARGO_MANIFEST_DIR` appears in no
/// source file except inside `include_str!` / `include!` (which embed at compile time). Without this, the
/// copied-binary test above could pass on the build machine only because the checkout is still there.
#[test]
fn no_run_time_path_goes_through_the_build_checkout() {
    let mut stack = vec![common::root().join("src")];
    let mut offenders = Vec::new();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                for (k, line) in lines.iter().enumerate() {
                    if !line.contains("CARGO_MANIFEST_DIR") {
                        continue;
                    }
                    // Allowed only as the argument of a compile-time include (on this or the line above).
                    let context = format!("{}{line}", if k > 0 { lines[k - 1] } else { "" });
                    if !(context.contains("include_str!(") || context.contains("include!(")) {
                        offenders.push(format!("{}:{}: {line}", p.display(), k + 1));
                    }
                }
            }
        }
    }
    assert!(offenders.is_empty(), "{offenders:#?}");
}

/// With the `rosbags` feature the copied binary reads a ROS1 bag when it is told the venv
/// (`SATDATA_PYTHON_VENV`), and fails with the install hint when no venv is found.
#[test]
fn a_copied_binary_reads_bags_through_the_named_venv() {
    if !cfg!(feature = "rosbags") {
        eprintln!("SKIPPED copied binary and rosbags: built without the `rosbags` feature");
        return;
    }
    let Some(py) = common::python_with(&["rosbags"], "copied binary and rosbags") else {
        return;
    };
    let venv = py
        .parent()
        .and_then(Path::parent)
        .expect("VENV/bin/python")
        .to_path_buf();
    let dir = tempfile::tempdir().unwrap();
    let bin = copied_binary(dir.path());
    let bag = dir.path().join("pick_place.bag");
    std::fs::copy(
        common::root().join("samples/robot/ros1/pick_place.bag"),
        &bag,
    )
    .unwrap();
    let mut cmd = Command::new(&bin);
    cmd.args(["--json", "inspect", "pick_place.bag"])
        .current_dir(dir.path())
        .env_clear()
        .env("SATDATA_PYTHON_VENV", &venv);
    if let Some(v) = std::env::var_os("PATH") {
        cmd.env("PATH", v);
    }
    let out = cmd.output().unwrap();
    let v: serde_json::Value = serde_json::from_str(&common::ok(&out)).unwrap();
    assert!(v.to_string().contains("/xhand/joint_states"), "{v}");
    // Without any venv the bag is refused with the hint that names the way out.
    let out = run_clean(&bin, dir.path(), &["inspect", "pick_place.bag"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("SATDATA_PYTHON_VENV"), "{err}");
}
