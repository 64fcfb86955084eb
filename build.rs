//! Embeds the built-in simulation presets (`presets/sim/`) and the retargeting configs and robot models
//! (`retarget/`) into the library (the codebook is embedded by `format/build.rs`), so the binary works from any
//! directory while the data stays in data files; with the `rosbags` feature, links the embedded Python.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    // With the `rosbags` feature the binary embeds CPython: link it with an rpath to the libpython that
    // pyo3 found, or the loader may pick another one.
    #[cfg(feature = "rosbags")]
    pyo3_build_config::add_libpython_rpath_link_args();
    let root = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let root = Path::new(&root);
    let out_dir = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    let out_dir = Path::new(&out_dir);
    embed_dir(
        root,
        "presets/sim",
        "toml",
        "BUILTIN_SIM_PRESETS",
        "Built-in simulation presets",
        &out_dir.join("builtin_sim_presets.rs"),
    );
    embed_dir(
        root,
        "retarget",
        "toml",
        "BUILTIN_RETARGET_CONFIGS",
        "Built-in retargeting configs",
        &out_dir.join("builtin_retarget_configs.rs"),
    );
    embed_dir(
        root,
        "retarget",
        "urdf",
        "BUILTIN_ROBOT_MODELS",
        "Built-in robot models (kinematics-only URDFs)",
        &out_dir.join("builtin_robot_models.rs"),
    );
}

/// Writes `out`: a constant `name` listing every `*.{ext}` file of `root/dir` (sorted) as (path relative to the
/// repository, contents), and asks cargo to rerun when any of them changes.
fn embed_dir(root: &Path, dir: &str, ext: &str, name: &str, doc: &str, out: &Path) {
    let path = root.join(dir);
    println!("cargo:rerun-if-changed={}", path.display());
    let mut files: Vec<_> = std::fs::read_dir(&path)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    files.sort();
    let mut text = format!(
        "/// {doc}: (file name relative to the repository, contents).\npub const {name}: &[(&str, &str)] = &[\n"
    );
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
        let file = f.file_name().expect("file name").to_string_lossy();
        writeln!(
            text,
            "    (\"{dir}/{file}\", include_str!({:?})),",
            f.display().to_string()
        )
        .expect("write to string");
    }
    text.push_str("];\n");
    std::fs::write(out, text).expect("write generated file");
}
