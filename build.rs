//! Embeds the codebook data files (`codebook/`) and the shard schema (`schemas/`) into the library, so the
//! binary works from any directory while the data stays in data files; with the `rosbags` feature, links the
//! embedded Python.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    // With the `rosbags` feature the binary embeds CPython: link it with an rpath to the libpython that
    // pyo3 found, or the loader may pick another one.
    #[cfg(feature = "rosbags")]
    pyo3_build_config::add_libpython_rpath_link_args();
    let root = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let root = Path::new(&root);
    println!("cargo:rerun-if-changed=codebook");
    println!("cargo:rerun-if-changed=schemas");

    let dir = root.join("codebook").join("embodiments");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("codebook/embodiments exists")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();

    let mut out = String::from(
        "/// Built-in embodiment files: (file name relative to the repository, contents).\n",
    );
    out.push_str("pub const BUILTIN_EMBODIMENTS: &[(&str, &str)] = &[\n");
    for f in &files {
        let name = f
            .file_name()
            .expect("file name")
            .to_string_lossy()
            .to_string();
        println!("cargo:rerun-if-changed={}", f.display());
        writeln!(
            out,
            "    (\"codebook/embodiments/{name}\", include_str!({:?})),",
            f.display().to_string()
        )
        .expect("write to string");
    }
    out.push_str("];\n");
    let out_dir = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    std::fs::write(Path::new(&out_dir).join("builtin_codebook.rs"), out)
        .expect("write generated file");
    embed_sim_presets(root, Path::new(&out_dir));
}

/// Embeds the built-in `ingest sim` presets (`presets/sim/*.toml`).
fn embed_sim_presets(root: &Path, out_dir: &Path) {
    let dir = root.join("presets").join("sim");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("presets/sim exists")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let mut out = String::from(
        "/// Built-in simulation presets: (file name relative to the repository, contents).\n",
    );
    out.push_str("pub const BUILTIN_SIM_PRESETS: &[(&str, &str)] = &[\n");
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
        let name = f
            .file_name()
            .expect("file name")
            .to_string_lossy()
            .to_string();
        writeln!(
            out,
            "    (\"presets/sim/{name}\", include_str!({:?})),",
            f.display().to_string()
        )
        .expect("write to string");
    }
    out.push_str("];\n");
    std::fs::write(out_dir.join("builtin_sim_presets.rs"), out).expect("write generated file");
}
