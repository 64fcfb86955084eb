//! Embeds the built-in simulation presets (`presets/sim/`) and the retargeting configs and robot models
//! (`retarget/`) into the library (the codebook is embedded by `format/build.rs`), so the binary works from any
//! directory while the data stays in data files; with the `rosbags` feature, links the embedded Python.

use std::path::Path;

// The one embedding helper, shared with the format crate's build script.
#[path = "format/embed.rs"]
mod embed;
use embed::embed_dir;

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
