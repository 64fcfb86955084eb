//! Inputs: dataset directories and mixture files, the checks that let datasets be mixed (format version,
//! T, T_o, N, codebook), and the verification of every shard against its manifest entry before it is read.
//!
//! A mixture file is JSON (described in `trainer/README.md`):
//! `{"format": "satdata-mixture", "version": 1, "datasets": [{"path": "../a", "weight": 2.0}, ...],
//! "normalization": "norm.json"}`; relative paths are relative to the file's directory.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use satdata_format::shard::{Dataset, Manifest, ShardReader};
use serde::Deserialize;
use sha2::{Digest, Sha256};

use super::error::LoaderError;

/// The `format` of a mixture file.
pub const MIXTURE_FORMAT: &str = "satdata-mixture";
/// The mixture file version this loader reads.
pub const MIXTURE_VERSION: u32 = 1;

/// One dataset to load, with an optional mixture weight.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetInput {
    /// The dataset directory.
    pub path: PathBuf,
    /// Relative weight (from a mixture file); `None` when not given.
    pub weight: Option<f64>,
}

/// Datasets plus an optional shared normalization file, as a mixture file lists them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mixture {
    /// The datasets.
    pub datasets: Vec<DatasetInput>,
    /// A normalization file for the whole mixture (else each dataset's `stats/normalization.json`).
    pub normalization: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MixtureFile {
    format: String,
    version: u32,
    datasets: Vec<MixtureEntry>,
    #[serde(default)]
    normalization: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MixtureEntry {
    path: PathBuf,
    #[serde(default)]
    weight: Option<f64>,
}

impl Mixture {
    /// Reads a mixture file.
    pub fn read(path: &Path) -> Result<Mixture, LoaderError> {
        let bad = |message: String| LoaderError::BadFile {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(LoaderError::io(path))?;
        let file: MixtureFile =
            serde_json::from_str(&text).map_err(|e| bad(format!("not a mixture file: {e}")))?;
        if file.format != MIXTURE_FORMAT {
            return Err(bad(format!(
                "format is `{}`, expected `{MIXTURE_FORMAT}`",
                file.format
            )));
        }
        if file.version != MIXTURE_VERSION {
            return Err(bad(format!(
                "version {}, this loader reads version {MIXTURE_VERSION}",
                file.version
            )));
        }
        if file.datasets.is_empty() {
            return Err(bad("lists no datasets".to_string()));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut datasets = Vec::with_capacity(file.datasets.len());
        for d in file.datasets {
            if let Some(w) = d.weight
                && !(w.is_finite() && w >= 0.0)
            {
                return Err(bad(format!(
                    "dataset {}: weight {w}, expected a finite number >= 0",
                    d.path.display()
                )));
            }
            datasets.push(DatasetInput {
                path: base.join(d.path),
                weight: d.weight,
            });
        }
        Ok(Mixture {
            datasets,
            normalization: file.normalization.map(|p| base.join(p)),
        })
    }

    /// Turns command-line style inputs (dataset directories and `.json` mixture files) into one mixture.
    pub fn from_paths(paths: &[PathBuf]) -> Result<Mixture, LoaderError> {
        let mut out = Mixture::default();
        for p in paths {
            if p.is_file() {
                let m = Mixture::read(p)?;
                out.datasets.extend(m.datasets);
                if out.normalization.is_none() {
                    out.normalization = m.normalization;
                }
            } else {
                out.datasets.push(DatasetInput {
                    path: p.clone(),
                    weight: None,
                });
            }
        }
        Ok(out)
    }
}

/// How much of each shard is checked before it is trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShardCheck {
    /// File size, footer, rows and row groups against the manifest, and the SHA-256 of the whole file
    /// (one sequential read per shard at open, in parallel). The default.
    #[default]
    Sha256,
    /// Size, footer, rows and row groups only (for datasets whose checksums were verified before); every
    /// decoded row is still checked for consistency.
    Footer,
}

/// A shard that was left out, and why.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct BadShard {
    /// The shard file.
    pub path: PathBuf,
    /// What was wrong.
    pub reason: String,
}

/// One usable shard.
pub struct OpenShard {
    /// The reader (footer already parsed).
    pub reader: Arc<ShardReader>,
    /// Rows of each row group.
    pub row_groups: Vec<u64>,
}

/// A dataset with its verified shards.
pub struct OpenDataset {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// The mixture weight given for it.
    pub weight: Option<f64>,
    /// Shards that passed the checks, in manifest order (with the index of their manifest entry).
    pub shards: Vec<(usize, OpenShard)>,
    /// Shards that failed (only when bad shards are skipped; otherwise the first one is an error).
    pub bad: Vec<BadShard>,
}

impl OpenDataset {
    /// Samples in the usable shards.
    pub fn rows(&self) -> u64 {
        self.shards
            .iter()
            .map(|(_, s)| s.row_groups.iter().sum::<u64>())
            .sum()
    }
}

/// SHA-256 (hex) of a file, read in 1 MiB pieces.
pub(crate) fn sha256_file(path: &Path) -> Result<String, std::io::Error> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn check_shard(
    dir: &Path,
    entry: &satdata_format::shard::ShardEntry,
    check: ShardCheck,
) -> Result<OpenShard, LoaderError> {
    let path = dir.join(&entry.file);
    let meta = std::fs::metadata(&path)
        .map_err(|e| LoaderError::bad_shard(&path, format!("cannot be read: {e}")))?;
    if meta.len() != entry.bytes {
        return Err(LoaderError::bad_shard(
            &path,
            format!(
                "{} bytes, the manifest says {} (truncated or replaced)",
                meta.len(),
                entry.bytes
            ),
        ));
    }
    if check == ShardCheck::Sha256 {
        let sum = sha256_file(&path)
            .map_err(|e| LoaderError::bad_shard(&path, format!("cannot be read: {e}")))?;
        if !sum.eq_ignore_ascii_case(&entry.sha256) {
            return Err(LoaderError::bad_shard(
                &path,
                format!(
                    "SHA-256 {sum} does not match the manifest's {} (corrupt or modified)",
                    entry.sha256
                ),
            ));
        }
    }
    let reader = ShardReader::open(&path)
        .map_err(|e| LoaderError::bad_shard(&path, format!("unreadable footer: {e}")))?;
    if reader.num_rows() != entry.rows || reader.num_row_groups() != entry.row_groups {
        return Err(LoaderError::bad_shard(
            &path,
            format!(
                "{} rows in {} row groups, the manifest says {} in {}",
                reader.num_rows(),
                reader.num_row_groups(),
                entry.rows,
                entry.row_groups
            ),
        ));
    }
    let row_groups = (0..reader.num_row_groups())
        .map(|g| reader.row_group_rows(g))
        .collect();
    Ok(OpenShard {
        reader: Arc::new(reader),
        row_groups,
    })
}

/// Opens a dataset and checks its shards (in parallel on the current rayon pool). With `skip_bad`, bad
/// shards are listed in [`OpenDataset::bad`]; otherwise the first bad shard (in manifest order) is the error.
pub fn open_dataset(
    input: &DatasetInput,
    check: ShardCheck,
    skip_bad: bool,
) -> Result<OpenDataset, LoaderError> {
    let ds = Dataset::open(&input.path)?;
    let results: Vec<Result<OpenShard, LoaderError>> = ds
        .manifest
        .shards
        .par_iter()
        .map(|e| check_shard(&ds.dir, e, check))
        .collect();
    let mut shards = Vec::new();
    let mut bad = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(s) => shards.push((i, s)),
            Err(e) if skip_bad => bad.push(BadShard {
                path: ds.dir.join(&ds.manifest.shards[i].file),
                reason: match e {
                    LoaderError::BadShard { message, .. } => message,
                    other => other.to_string(),
                },
            }),
            Err(e) => return Err(e),
        }
    }
    Ok(OpenDataset {
        dir: ds.dir,
        manifest: ds.manifest,
        weight: input.weight,
        shards,
        bad,
    })
}

/// Checks that every dataset can be mixed with the first: the same T, T_o and N, the same codebook
/// vocabulary, and the same definition of every embodiment they share (the format version is checked when
/// each manifest is read).
pub fn check_compatible(datasets: &[OpenDataset]) -> Result<(), LoaderError> {
    let Some(first) = datasets.first() else {
        return Ok(());
    };
    let a = &first.manifest;
    for other in &datasets[1..] {
        let b = &other.manifest;
        let fail = |message: String| LoaderError::Incompatible {
            first: first.dir.clone(),
            second: other.dir.clone(),
            message,
        };
        for (what, x, y) in [
            ("horizon T", a.params.horizon, b.params.horizon),
            (
                "observation history T_o",
                a.params.obs_horizon,
                b.params.obs_horizon,
            ),
            ("points per cloud N", a.params.points, b.params.points),
        ] {
            if x != y {
                return Err(fail(format!("{what} is {x} and {y}")));
            }
        }
        if a.codebook_hash == b.codebook_hash {
            continue;
        }
        if a.codebook.vocabulary != b.codebook.vocabulary {
            return Err(fail(format!(
                "codebook vocabularies differ (codebook hashes {} and {})",
                a.codebook_hash, b.codebook_hash
            )));
        }
        for e in &a.codebook.embodiments {
            if let Some(f) = b.codebook.embodiment(e.id)
                && f != e
            {
                return Err(fail(format!(
                    "embodiment {} (id {}) is defined differently (codebook hashes {} and {})",
                    e.name, e.id, a.codebook_hash, b.codebook_hash
                )));
            }
        }
        for f in &b.codebook.embodiments {
            if let Some(e) = a.codebook.embodiments.iter().find(|e| e.name == f.name)
                && e.id != f.id
            {
                return Err(fail(format!(
                    "embodiment {} has id {} and {}",
                    f.name, e.id, f.id
                )));
            }
        }
    }
    Ok(())
}
