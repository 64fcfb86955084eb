//! `satdata validate`: checks a dataset against its manifest, the schema and its codebook snapshot.

use std::collections::BTreeMap;
use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

use arrow_array::Array;
use arrow_array::types::{UInt16Type, UInt64Type};
use sha2::{Digest, Sha256};

use super::manifest::Manifest;
use super::reader::ShardReader;
use super::schema::{SchemaDef, ShapeParams};
use super::view::SampleView;
use super::{ShardError, columns};

/// Tolerance on joint limits (radians or metres).
pub const LIMIT_TOLERANCE: f64 = 1e-4;

/// One problem found in a dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The file at fault.
    pub file: PathBuf,
    /// What it is about: a check name, optionally with the sample id and column.
    pub subject: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {}: {}",
            self.file.display(),
            self.subject,
            self.message
        )
    }
}

/// Validation settings.
#[derive(Debug, Clone, Copy)]
pub struct ValidateOptions {
    /// Most problems reported per check and file (the rest are counted in one line).
    pub max_per_check: usize,
    /// Only the manifest and each shard's size and Parquet footer (rows, schema): no checksums, no values.
    pub quick: bool,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        Self {
            max_per_check: 10,
            quick: false,
        }
    }
}

/// Collects problems, capping repeats of the same check per file.
struct Report {
    problems: Vec<Problem>,
    counts: BTreeMap<(PathBuf, &'static str), usize>,
    max: usize,
}

impl Report {
    fn add(&mut self, file: &Path, check: &'static str, subject: String, message: String) {
        let n = self.counts.entry((file.to_path_buf(), check)).or_default();
        *n += 1;
        if *n <= self.max {
            self.problems.push(Problem {
                file: file.to_path_buf(),
                subject,
                message,
            });
        }
    }

    fn finish(mut self) -> Vec<Problem> {
        for ((file, check), n) in &self.counts {
            if *n > self.max {
                self.problems.push(Problem {
                    file: file.clone(),
                    subject: (*check).to_string(),
                    message: format!("{} more problems of this kind not shown", n - self.max),
                });
            }
        }
        self.problems
    }
}

/// Validates the dataset in `dir`; an empty result means it is sound.
pub fn validate_dataset(dir: &Path, options: &ValidateOptions) -> Vec<Problem> {
    let mut report = Report {
        problems: Vec::new(),
        counts: BTreeMap::new(),
        max: options.max_per_check.max(1),
    };
    let manifest_path = dir.join(super::manifest::MANIFEST_FILE);
    let manifest = match Manifest::read(dir) {
        Ok(m) => m,
        Err(e) => {
            report.add(
                &manifest_path,
                "manifest",
                "manifest".into(),
                strip_path(&e, &manifest_path),
            );
            return report.finish();
        }
    };
    if manifest.codebook.hash() != manifest.codebook_hash {
        report.add(
            &manifest_path,
            "manifest",
            "codebook_hash".into(),
            "does not match the embedded codebook snapshot".into(),
        );
    }
    let params = ShapeParams {
        horizon: manifest.params.horizon,
        obs_horizon: manifest.params.obs_horizon,
        points: manifest.params.points,
    };
    let expected_schema = match SchemaDef::builtin().arrow_schema(&params) {
        Ok(s) => s,
        Err(e) => {
            report.add(&manifest_path, "manifest", "params".into(), e.to_string());
            return report.finish();
        }
    };

    // Files in shards/ that the manifest does not list.
    let listed: Vec<PathBuf> = manifest.shards.iter().map(|s| dir.join(&s.file)).collect();
    if let Ok(entries) = std::fs::read_dir(dir.join("shards")) {
        let mut extra: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| !listed.contains(p))
            .collect();
        extra.sort();
        for p in extra {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let what = if name.starts_with('.') && name.contains(".tmp") {
                "a temporary file of an interrupted write"
            } else {
                "not listed in the manifest"
            };
            report.add(&p, "files", "shard".into(), what.into());
        }
    }

    let mut next_id = 0u64;
    let mut total_rows = 0u64;
    for entry in &manifest.shards {
        let path = dir.join(&entry.file);
        let digest = if options.quick {
            std::fs::metadata(&path).map(|m| (m.len(), entry.sha256.clone()))
        } else {
            file_digest(&path)
        };
        match digest {
            Err(e) => {
                report.add(&path, "checksum", "file".into(), e.to_string());
                continue;
            }
            Ok((bytes, sha)) => {
                if bytes != entry.bytes {
                    report.add(
                        &path,
                        "checksum",
                        "size".into(),
                        format!("{bytes} bytes, the manifest says {}", entry.bytes),
                    );
                }
                if sha != entry.sha256 {
                    report.add(
                        &path,
                        "checksum",
                        "sha256".into(),
                        format!("{sha}, the manifest says {}", entry.sha256),
                    );
                }
            }
        }
        let reader = match ShardReader::open(&path) {
            Ok(r) => r,
            Err(e) => {
                report.add(&path, "parquet", "file".into(), strip_path(&e, &path));
                continue;
            }
        };
        if reader.num_rows() != entry.rows {
            report.add(
                &path,
                "rows",
                "rows".into(),
                format!(
                    "{} rows, the manifest says {}",
                    reader.num_rows(),
                    entry.rows
                ),
            );
        }
        total_rows += reader.num_rows();
        if reader.schema().fields() != expected_schema.fields() {
            let got: Vec<String> = reader
                .schema()
                .fields()
                .iter()
                .map(|f| format!("{}: {}", f.name(), f.data_type()))
                .collect();
            report.add(
                &path,
                "schema",
                "schema".into(),
                format!(
                    "does not match schemas/shard-v1.json for T={}, T_o={}, N={}: found [{}]",
                    params.horizon,
                    params.obs_horizon,
                    params.points,
                    got.join(", ")
                ),
            );
            continue;
        }
        if options.quick {
            continue;
        }
        for g in 0..reader.num_row_groups() {
            match reader.read_row_group(g, None) {
                Ok(batch) => {
                    let view = SampleView::new(&batch, &path);
                    if let Err(e) =
                        check_rows(&view, &manifest, &params, &path, &mut next_id, &mut report)
                    {
                        report.add(
                            &path,
                            "columns",
                            format!("row group {g}"),
                            strip_path(&e, &path),
                        );
                    }
                }
                Err(e) => report.add(
                    &path,
                    "parquet",
                    format!("row group {g}"),
                    strip_path(&e, &path),
                ),
            }
        }
    }
    if total_rows != manifest.totals.samples {
        report.add(
            &manifest_path,
            "rows",
            "totals.samples".into(),
            format!(
                "{} samples, the shards hold {total_rows}",
                manifest.totals.samples
            ),
        );
    }
    report.finish()
}

fn strip_path(e: &ShardError, path: &Path) -> String {
    let s = e.to_string();
    let prefix = format!("{}: ", path.display());
    s.strip_prefix(&prefix).map(str::to_string).unwrap_or(s)
}

pub(crate) fn file_digest(path: &Path) -> std::io::Result<(u64, String)> {
    let mut f = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut total = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        total += n as u64;
    }
    Ok((total, crate::codebook::hex(&hasher.finalize())))
}

fn check_rows(
    view: &SampleView<'_>,
    manifest: &Manifest,
    params: &ShapeParams,
    path: &Path,
    next_id: &mut u64,
    report: &mut Report,
) -> Result<(), ShardError> {
    let t = params.horizon;
    let ids = view.primitive::<UInt64Type>(columns::SAMPLE_ID)?;
    let emb_ids = view.primitive::<UInt16Type>(columns::EMBODIMENT_ID)?;
    let num_joints = view.primitive::<UInt16Type>(columns::NUM_JOINTS)?;
    let actions = view.actions()?;
    let state = view.list::<arrow_array::types::Float32Type>(columns::STATE)?;
    let index = view.tags(columns::JOINT_INDEX)?;
    let e_col = view.tags(columns::JOINT_EMBODIMENT)?;
    let f_col = view.tags(columns::JOINT_FUNCTION)?;
    let r_col = view.tags(columns::JOINT_ROTATION)?;
    let side = view.sides()?;
    let masks = view.action_mask()?;
    let counts = view.point_counts()?;
    let points = view.binary(columns::POINTS)?;

    for (row, mask) in masks.iter().enumerate() {
        let id = ids.value(row);
        let at = |column: &str| format!("sample {id}: {column}");
        if id != *next_id {
            report.add(
                path,
                "sample_id",
                at(columns::SAMPLE_ID),
                format!("expected {next_id} (ids run 0, 1, 2, ... across shards)"),
            );
        }
        *next_id = id + 1;
        let d = usize::from(num_joints.value(row));
        for (name, len) in [
            (columns::ACTIONS, actions.len_of(row)),
            (columns::STATE, state.len_of(row)),
            (columns::JOINT_INDEX, index.len_of(row)),
            (columns::JOINT_EMBODIMENT, e_col.len_of(row)),
            (columns::JOINT_FUNCTION, f_col.len_of(row)),
            (columns::JOINT_ROTATION, r_col.len_of(row)),
            (columns::JOINT_SIDE, side.len_of(row)),
        ] {
            if len != d {
                report.add(
                    path,
                    "shape",
                    at(name),
                    format!("{len} joint entries, num_joints says {d}"),
                );
            }
        }
        let a = actions.row(row);
        let s = state.row(row);
        if a.len() != d * t || s.len() != d {
            continue;
        }
        if let Some(j) = a.iter().position(|v| !v.is_finite()) {
            report.add(
                path,
                "finite",
                at(columns::ACTIONS),
                format!("joint token {} step {} is {}", j / t, j % t, a[j]),
            );
        }
        if let Some(j) = s.iter().position(|v| !v.is_finite()) {
            report.add(
                path,
                "finite",
                at(columns::STATE),
                format!("joint token {j} is {}", s[j]),
            );
        }
        // Mask: a non-empty valid prefix, padded steps repeating the last valid value.
        let valid = mask.iter().take_while(|m| **m).count();
        if valid == 0 || mask[valid..].iter().any(|m| *m) {
            report.add(
                path,
                "mask",
                at(columns::ACTION_MASK),
                format!("expected true steps then false steps, found {mask:?}"),
            );
        } else {
            for j in 0..d {
                let traj = &a[j * t..(j + 1) * t];
                if traj[valid..]
                    .iter()
                    .any(|v| v.to_bits() != traj[valid - 1].to_bits())
                {
                    report.add(
                        path,
                        "mask",
                        at(columns::ACTIONS),
                        format!("joint token {j}: padded steps do not repeat the last valid value"),
                    );
                    break;
                }
            }
        }
        // Tags and limits against the codebook snapshot.
        let e = emb_ids.value(row);
        match manifest.codebook.embodiment(e) {
            None => report.add(
                path,
                "codebook",
                at(columns::EMBODIMENT_ID),
                format!("embodiment id {e} is not in the manifest's codebook"),
            ),
            Some(emb) => {
                for k in 0..d {
                    let ji = usize::from(index.row(row)[k]);
                    let Some(joint) = emb.joints.get(ji) else {
                        report.add(
                            path,
                            "codebook",
                            at(columns::JOINT_INDEX),
                            format!(
                                "joint index {ji} out of range for `{}` ({} joints)",
                                emb.name,
                                emb.joints.len()
                            ),
                        );
                        continue;
                    };
                    let tags = (
                        e_col.row(row)[k],
                        f_col.row(row)[k],
                        r_col.row(row)[k],
                        side.row(row)[k],
                    );
                    if tags != (e, joint.function, joint.rotation, joint.side.code()) {
                        report.add(path, "codebook", at("joint tags"), format!("joint `{}`: (e,f,r,side) = {tags:?}, the codebook says ({e}, {}, {}, {})", joint.name, joint.function, joint.rotation, joint.side.code()));
                    }
                    if joint.continuous {
                        continue;
                    }
                    let lo = joint.lower - LIMIT_TOLERANCE;
                    let hi = joint.upper + LIMIT_TOLERANCE;
                    let values = a[k * t..(k + 1) * t].iter().chain(std::iter::once(&s[k]));
                    // A `keep` dataset may hold values beyond the limits of the joints its manifest
                    // counted; a `clamp` dataset none.
                    let allowed = manifest.limits.allows(&emb.name, &joint.name);
                    if let Some(v) = values
                        .map(|v| f64::from(*v))
                        .find(|v| !allowed && (*v < lo || *v > hi))
                    {
                        report.add(
                            path,
                            "limits",
                            at(columns::ACTIONS),
                            format!(
                                "joint `{}` = {v:.5} outside its limits [{}, {}] (manifest: policy {:?}, {} value(s) of this joint counted beyond its limits)",
                                joint.name,
                                joint.lower,
                                joint.upper,
                                manifest.limits.policy,
                                manifest
                                    .limits
                                    .per_joint
                                    .get(&format!("{}/{}", emb.name, joint.name))
                                    .copied()
                                    .unwrap_or(0)
                            ),
                        );
                    }
                }
            }
        }
        // Point clouds.
        match (counts.row(row), points.is_null(row)) {
            (None, true) => {}
            (Some(c), false) => {
                if let Some(bad) = c.iter().find(|c| **c as usize > params.points) {
                    report.add(
                        path,
                        "points",
                        at(columns::POINT_COUNTS),
                        format!("{bad} points, more than N={}", params.points),
                    );
                }
                let p = points.value(row);
                if p.chunks_exact(4)
                    .any(|b| !f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite())
                {
                    report.add(
                        path,
                        "finite",
                        at(columns::POINTS),
                        "holds a NaN or infinite coordinate".into(),
                    );
                }
            }
            _ => report.add(
                path,
                "points",
                at(columns::POINTS),
                "points and point_counts must be null together".into(),
            ),
        }
    }
    Ok(())
}
