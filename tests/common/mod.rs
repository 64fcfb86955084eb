//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod mutation;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use satdata::codebook::Codebook;
use satdata::pipeline::{IngestOptions, RunSummary, ingest};
use satdata::progress::NoProgress;
use satdata::sources::Source;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A test cannot run here: when the environment variable `CI` is set this is a failure (CI has everything
/// the tests need), otherwise the reason is printed where it is seen (stderr) and the caller skips.
pub fn skip(what: &str, why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("{what}: {why} (CI is set, so this is a failure, not a skip)");
    }
    eprintln!("SKIPPED {what}: {why}");
}

/// `../shared` beside the checkout, if present; otherwise [`skip`]s.
pub fn shared(what: &str) -> Option<PathBuf> {
    let p = root().join("..").join("shared");
    if p.is_dir() {
        Some(p)
    } else {
        skip(
            what,
            "../shared is absent (it holds the public reference data)",
        );
        None
    }
}

/// The Python interpreter of the test venv (SATDATA_PYTHON, else .venv/bin/python), if it has `modules`.
pub fn python_with(modules: &[&str], what: &str) -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = std::env::var_os("SATDATA_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain([root().join(".venv/bin/python")])
        .collect();
    for py in candidates {
        if !py.exists() {
            continue;
        }
        let probe = format!("import {}", modules.join(", "));
        if Command::new(&py)
            .args(["-c", &probe])
            .output()
            .is_ok_and(|o| o.status.success())
        {
            return Some(py);
        }
    }
    skip(
        what,
        &format!(
            "no Python with {} (run the README's test command, which creates .venv, or set SATDATA_PYTHON)",
            modules.join(", ")
        ),
    );
    None
}

/// Runs the Python `script` with `py` (`python -c script args...`) and asserts that it succeeded (its stderr
/// in the message); returns its output.
pub fn python_run(py: &Path, script: &str, args: &[&str]) -> Output {
    let out = Command::new(py)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "python script failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs the satdata binary.
pub fn satdata(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_satdata"))
        .args(args)
        .env_remove("SATDATA_EMBODIMENTS")
        .output()
        .expect("run satdata")
}

/// Stdout of a successful run (panics with stderr otherwise).
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Small, fast dataset options.
pub fn small_options() -> IngestOptions {
    let mut o = IngestOptions::default();
    o.chunk.horizon = 8;
    o.chunk.max_pad = 7;
    o.clouds.points = 128;
    o.writer.row_group_rows = 64;
    o
}

/// Ingests `sources` into `out` without a progress bar.
pub fn build(sources: &[&dyn Source], out: &Path, options: &IngestOptions) -> RunSummary {
    let cb = Codebook::builtin().expect("codebook");
    ingest(sources, &cb, out, options, &NoProgress).expect("ingest")
}

/// Every file under `dir`, relative path -> bytes, sorted.
pub fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .expect("prefix")
                    .to_string_lossy()
                    .to_string();
                out.push((rel, std::fs::read(&p).expect("read")));
            }
        }
    }
    out.sort();
    out
}

/// Runs `satdata validate DATASET` and checks that it prints exactly `DATASET: valid` and succeeds.
pub fn assert_valid(dataset: &Path) {
    let out = satdata(&["validate", dataset.to_str().expect("utf-8 path")]);
    let text = ok(&out);
    assert_eq!(text, format!("{}: valid\n", dataset.display()));
}

/// `../shared/<rel>` for a test that needs it: `None` (with a printed skip) where it is absent, but a
/// failure when the `CI` environment variable is set, since CI always has it.
pub fn shared_path(rel: &str, what: &str) -> Option<PathBuf> {
    let p = root().join("..").join("shared").join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("{what}: ../shared/{rel} is absent, and CI must have it");
    }
    eprintln!("SKIPPED {what}: ../shared/{rel} is absent (it holds the public reference data)");
    None
}

/// The error of `result`, which must be one whose message contains every one of `needles` (panics with
/// the message otherwise).
pub fn refused<T, E: std::fmt::Display>(result: Result<T, E>, needles: &[&str]) -> String {
    let e = match result {
        Ok(_) => panic!("expected an error containing {needles:?}, got a value"),
        Err(e) => e.to_string(),
    };
    assert!(needles.iter().all(|n| e.contains(n)), "{e}");
    e
}
