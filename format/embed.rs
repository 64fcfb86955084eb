//! The build scripts' embedding helper (this crate's `build.rs` and the `satdata` crate's, which includes
//! this file with `#[path]`): a data folder compiled in as a list of (file name, contents).

use std::fmt::Write as _;
use std::path::Path;

/// Writes `out`: a constant `name` listing every `*.{ext}` file of `root/dir` (sorted) as (path relative to the
/// repository, contents), and asks cargo to rerun when any of them changes.
pub fn embed_dir(root: &Path, dir: &str, ext: &str, name: &str, doc: &str, out: &Path) {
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
