//! Embeds the codebook's embodiment files (`../codebook/embodiments/*.toml`) into the crate, so the built-in
//! codebook works from any directory while the data stays in data files.

use std::path::Path;

mod embed;

fn main() {
    let root = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    // The data folders are the workspace's top-level ones, beside this crate.
    let repo = Path::new(&root).join("..");
    let out_dir = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    println!("cargo:rerun-if-changed={}", repo.join("codebook").display());
    println!("cargo:rerun-if-changed={}", repo.join("schemas").display());
    embed::embed_dir(
        &repo,
        "codebook/embodiments",
        "toml",
        "BUILTIN_EMBODIMENTS",
        "Built-in embodiment files",
        &Path::new(&out_dir).join("builtin_codebook.rs"),
    );
}
