//! Embeds the codebook's embodiment files (`../codebook/embodiments/*.toml`) into the crate, so the built-in
//! codebook works from any directory while the data stays in data files.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let root = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    // The data folders are the workspace's top-level ones, beside this crate.
    let repo = Path::new(&root).join("..");
    let out_dir = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    let dir = "codebook/embodiments";
    let path = repo.join(dir);
    println!("cargo:rerun-if-changed={}", repo.join("codebook").display());
    println!("cargo:rerun-if-changed={}", repo.join("schemas").display());
    println!("cargo:rerun-if-changed={}", path.display());
    let mut files: Vec<_> = std::fs::read_dir(&path)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let mut text = String::from(
        "/// Built-in embodiment files: (file name relative to the repository, contents).\npub const BUILTIN_EMBODIMENTS: &[(&str, &str)] = &[\n",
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
    std::fs::write(Path::new(&out_dir).join("builtin_codebook.rs"), text)
        .expect("write generated file");
}
