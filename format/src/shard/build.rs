//! Where a dataset is built: a lock, a staging directory beside the output, the swap into place, and the
//! journal that lets an interrupted build resume.
//!
//! For an output `PARENT/NAME`:
//! - `PARENT/.NAME.satdata-lock` holds the id of the process building it: a second build of the same
//!   output fails with [`ShardError::Locked`]; a lock whose process is gone (killed) is taken over;
//! - `PARENT/.NAME.satdata-partial/` is the dataset being built (shards, then the manifest), with its
//!   resume journal in `.resume/`;
//! - only when the build is complete is the staging directory swapped with `NAME` (one atomic exchange on
//!   Linux), and the previous dataset removed. Any failure before that leaves the previous dataset as it
//!   was.
//!
//! The journal: `.resume/run.txt` (what the build was started with: a resumed build must match),
//! `.resume/items.jsonl` (one line per loaded input, appended before its samples are written) and
//! `.resume/shards.jsonl` (one line per completed shard, appended after the shard is renamed into place
//! and the item journal synced).

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ShardError;
use super::manifest::{MANIFEST_FILE, STATS_DIR, ShardEntry, SkippedEpisode};
use crate::fsio;

const RESUME_DIR: &str = ".resume";
const RUN_FILE: &str = "run.txt";
const ITEMS_FILE: &str = "items.jsonl";
const SHARDS_FILE: &str = "shards.jsonl";

/// The counts of one written episode: a line of the item journal, and of a split run's part record
/// ([`crate::plan::UnitOutcome::Episode`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WrittenEpisode {
    /// Episode id (without `#segK`).
    pub id: String,
    /// Codebook embodiment id.
    pub embodiment_id: u16,
    /// Rows written, in order, for this episode.
    pub samples: u64,
    /// Gap-free segments.
    pub segments: u64,
    /// Resampled frames.
    pub frames: u64,
    /// Gaps.
    pub gaps: u64,
    /// Frames without a fresh cloud.
    pub frames_without_cloud: u64,
    /// Embodiment name (keys the joint-limit counts).
    #[serde(default)]
    pub embodiment: String,
    /// Values beyond the codebook limits, per joint.
    #[serde(default)]
    pub beyond_limits: std::collections::BTreeMap<String, u64>,
}

/// What became of one episode of an input (one line of the item journal holds all of an input's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Outcome {
    /// Written: its counts.
    Written(WrittenEpisode),
    /// Skipped, with the reason.
    Skipped(SkippedEpisode),
}

/// One line of the item journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ItemRecord {
    /// Position of the input in the run's list.
    pub item: usize,
    /// Index of its source.
    pub source: usize,
    /// Its episodes.
    pub outcomes: Vec<Outcome>,
}

/// What a resumed build starts from.
#[derive(Debug, Clone, Default)]
pub struct ResumePoint {
    /// Shards already complete.
    pub shards: Vec<ShardEntry>,
    /// Samples they hold.
    pub samples: u64,
    /// Journal records of the inputs whose samples are all in those shards (in order).
    pub items: Vec<ItemRecord>,
}

/// The lock on an output directory; released when dropped.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A dataset being built beside its output directory.
#[derive(Debug)]
pub struct BuildDir {
    out: PathBuf,
    staging: PathBuf,
    items: Option<BufWriter<File>>,
    shards_log: Option<File>,
    _lock: OutputLock,
}

/// `PARENT/.NAME.SUFFIX` for an output `PARENT/NAME`.
fn sibling(out: &Path, suffix: &str) -> Result<PathBuf, ShardError> {
    let name = out.file_name().ok_or_else(|| ShardError::Manifest {
        path: out.to_path_buf(),
        message: "the output directory needs a name (not `..` or a root)".into(),
    })?;
    Ok(out.with_file_name(format!(".{}.{suffix}", name.to_string_lossy())))
}

/// The staging directory of an output.
pub fn staging_dir(out: &Path) -> Result<PathBuf, ShardError> {
    sibling(out, "satdata-partial")
}

/// Takes the lock on `out` (see the module docs).
pub fn lock(out: &Path) -> Result<OutputLock, ShardError> {
    let path = sibling(out, "satdata-lock")?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(ShardError::io(parent))?;
    }
    for _ in 0..2 {
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(mut f) => {
                writeln!(f, "{}", std::process::id()).map_err(ShardError::io(&path))?;
                f.sync_all().map_err(ShardError::io(&path))?;
                return Ok(OutputLock { path });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = std::fs::read_to_string(&path).unwrap_or_default();
                match text.trim().parse::<u32>() {
                    Ok(pid) if pid != std::process::id() && fsio::process_alive(pid) => {
                        return Err(ShardError::Locked {
                            path: out.to_path_buf(),
                            lock: path,
                            pid,
                        });
                    }
                    // The process that held it is gone (or the file is unreadable): a stale lock.
                    _ => std::fs::remove_file(&path).map_err(ShardError::io(&path))?,
                }
            }
            Err(e) => return Err(ShardError::io(&path)(e)),
        }
    }
    Err(ShardError::Manifest {
        path,
        message: "could not take the lock: another process keeps recreating it".into(),
    })
}

fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Vec<T> {
    // A torn last line (a kill in the middle of an append) ends the list.
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map_while(|l| serde_json::from_str(l).ok())
        .collect()
}

/// True when `dir` is missing or an empty directory.
fn is_empty_dir(dir: &Path) -> Result<bool, ShardError> {
    match std::fs::read_dir(dir) {
        Ok(mut entries) => Ok(entries.next().is_none()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(true),
        Err(e) => Err(ShardError::io(dir)(e)),
    }
}

impl BuildDir {
    /// Locks `out`, checks that it may be written, and prepares the staging directory: a fresh one, or
    /// with `resume` the one an interrupted build with the same `run` description left (then the returned
    /// [`ResumePoint`] says where to go on).
    pub fn begin(
        out: &Path,
        overwrite: bool,
        resume: bool,
        run: &str,
    ) -> Result<(BuildDir, Option<ResumePoint>), ShardError> {
        let lock = lock(out)?;
        let manifest = out.join(MANIFEST_FILE);
        if manifest.exists() {
            if !overwrite {
                return Err(ShardError::DatasetExists {
                    path: manifest,
                    option: crate::InvalidOption::new(
                        "IngestOptions.overwrite",
                        false,
                        "true to replace it",
                    ),
                });
            }
        } else if out.exists() && !is_empty_dir(out)? {
            // Never delete what satdata cannot recognise as its own dataset.
            return Err(ShardError::Manifest {
                path: out.to_path_buf(),
                message: "holds files (shards of an unfinished dataset, or others) but no manifest.json: satdata only replaces a complete dataset; remove the directory yourself".into(),
            });
        }
        let staging = staging_dir(out)?;
        let resume_dir = staging.join(RESUME_DIR);
        let mut point = None;
        // A staging directory without its run description was killed before anything was written.
        let previous = std::fs::read_to_string(resume_dir.join(RUN_FILE)).ok();
        if resume && previous.as_deref() == Some(run) {
            point = Some(Self::resume_point(&staging)?);
        } else if resume && previous.is_some() {
            return Err(ShardError::Manifest {
                path: staging.clone(),
                message: "the interrupted build here was started with other inputs or options; it cannot be resumed with these".into(),
            });
        }
        if point.is_none() && staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(ShardError::io(&staging))?;
        }
        std::fs::create_dir_all(staging.join(STATS_DIR)).map_err(ShardError::io(&staging))?;
        std::fs::create_dir_all(&resume_dir).map_err(ShardError::io(&resume_dir))?;
        if point.is_none() {
            fsio::write_atomic(resume_dir.join(RUN_FILE), run.as_bytes())
                .map_err(ShardError::io(&resume_dir))?;
        }
        // The journals, rewritten to what the resume point keeps, then appended to.
        let items_path = resume_dir.join(ITEMS_FILE);
        let shards_path = resume_dir.join(SHARDS_FILE);
        let (items_text, shards_text) = match &point {
            Some(p) => (
                p.items.iter().map(json_line).collect::<String>(),
                p.shards.iter().map(json_line).collect::<String>(),
            ),
            None => (String::new(), String::new()),
        };
        fsio::write_atomic(&items_path, items_text.as_bytes())
            .map_err(ShardError::io(&items_path))?;
        fsio::write_atomic(&shards_path, shards_text.as_bytes())
            .map_err(ShardError::io(&shards_path))?;
        let open = |p: &Path| {
            OpenOptions::new()
                .append(true)
                .open(p)
                .map_err(ShardError::io(p))
        };
        let dir = BuildDir {
            out: out.to_path_buf(),
            items: Some(BufWriter::new(open(&items_path)?)),
            shards_log: Some(open(&shards_path)?),
            staging,
            _lock: lock,
        };
        Ok((dir, point))
    }

    fn resume_point(staging: &Path) -> Result<ResumePoint, ShardError> {
        let resume_dir = staging.join(RESUME_DIR);
        fsio::remove_stale_temps(&staging.join("shards")).map_err(ShardError::io(staging))?;
        // Completed shards, checked: a listed shard that is missing or differs ends the list.
        let mut shards = Vec::new();
        for entry in read_lines::<ShardEntry>(&resume_dir.join(SHARDS_FILE)) {
            let Ok(path) = entry.path_in(staging) else {
                break;
            };
            match super::validate::file_digest(&path) {
                Ok((bytes, sha)) if bytes == entry.bytes && sha == entry.sha256 => {
                    shards.push(entry)
                }
                _ => break,
            }
        }
        let samples: u64 = shards.iter().map(|s| s.rows).sum();
        // Inputs whose samples all lie in those shards.
        let mut items = Vec::new();
        let mut done = 0u64;
        for (k, record) in read_lines::<ItemRecord>(&resume_dir.join(ITEMS_FILE))
            .into_iter()
            .enumerate()
        {
            let n: u64 = record
                .outcomes
                .iter()
                .map(|o| match o {
                    Outcome::Written(e) => e.samples,
                    Outcome::Skipped(_) => 0,
                })
                .sum();
            if record.item != k || done + n > samples {
                break;
            }
            done += n;
            items.push(record);
        }
        Ok(ResumePoint {
            shards,
            samples,
            items,
        })
    }

    /// The directory being built.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Appends an input's record to the item journal (before its samples are written).
    pub fn record_item(&mut self, record: &ItemRecord) -> Result<(), ShardError> {
        let path = self.staging.join(RESUME_DIR).join(ITEMS_FILE);
        if let Some(w) = &mut self.items {
            w.write_all(json_line(record).as_bytes())
                .map_err(ShardError::io(&path))?;
        }
        Ok(())
    }

    /// Records completed shards: syncs the item journal first, then appends the shards.
    pub fn record_shards(&mut self, shards: &[ShardEntry]) -> Result<(), ShardError> {
        if shards.is_empty() {
            return Ok(());
        }
        let dir = self.staging.join(RESUME_DIR);
        if let Some(w) = &mut self.items {
            w.flush().map_err(ShardError::io(dir.join(ITEMS_FILE)))?;
            w.get_ref()
                .sync_data()
                .map_err(ShardError::io(dir.join(ITEMS_FILE)))?;
        }
        if let Some(f) = &mut self.shards_log {
            let text: String = shards.iter().map(json_line).collect();
            f.write_all(text.as_bytes())
                .and_then(|_| f.sync_data())
                .map_err(ShardError::io(dir.join(SHARDS_FILE)))?;
        }
        Ok(())
    }

    /// Puts the finished build (its manifest written) in place of the output directory, then removes the
    /// previous dataset and the journal.
    pub fn commit(mut self) -> Result<(), ShardError> {
        self.items = None;
        self.shards_log = None;
        let resume_dir = self.staging.join(RESUME_DIR);
        std::fs::remove_dir_all(&resume_dir).map_err(ShardError::io(&resume_dir))?;
        let parent = match self.out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if self.out.join(MANIFEST_FILE).exists() {
            exchange(&self.staging, &self.out)?;
            // The previous dataset is now at the staging path.
            std::fs::remove_dir_all(&self.staging).map_err(ShardError::io(&self.staging))?;
        } else {
            if self.out.exists() {
                // An empty directory (checked when the build began).
                std::fs::remove_dir(&self.out).map_err(ShardError::io(&self.out))?;
            }
            std::fs::rename(&self.staging, &self.out).map_err(ShardError::io(&self.out))?;
        }
        fsio::sync_dir(&parent).map_err(ShardError::io(&parent))?;
        Ok(())
    }
}

fn json_line<T: Serialize>(v: &T) -> String {
    let mut s = serde_json::to_string(v).unwrap_or_default();
    s.push('\n');
    s
}

/// Swaps two directories: atomically on Linux (`renameat2` with `RENAME_EXCHANGE`), elsewhere by two
/// renames (the previous dataset then lies complete under the staging name for a moment).
fn exchange(a: &Path, b: &Path) -> Result<(), ShardError> {
    #[cfg(target_os = "linux")]
    {
        use std::ffi::CString;
        use std::os::unix::ffi::OsStrExt;
        let ca = CString::new(a.as_os_str().as_bytes()).map_err(|e| ShardError::Manifest {
            path: a.to_path_buf(),
            message: e.to_string(),
        })?;
        let cb = CString::new(b.as_os_str().as_bytes()).map_err(|e| ShardError::Manifest {
            path: b.to_path_buf(),
            message: e.to_string(),
        })?;
        // SAFETY: both are valid NUL-terminated paths; the call only renames.
        let rc = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                ca.as_ptr(),
                libc::AT_FDCWD,
                cb.as_ptr(),
                libc::RENAME_EXCHANGE,
            )
        };
        if rc == 0 {
            return Ok(());
        }
        let err = std::io::Error::last_os_error();
        // Filesystems without RENAME_EXCHANGE fall back to two renames.
        if err.raw_os_error() != Some(libc::EINVAL) && err.raw_os_error() != Some(libc::ENOSYS) {
            return Err(ShardError::io(b)(err));
        }
    }
    let old = sibling(b, "satdata-old")?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(ShardError::io(&old))?;
    }
    std::fs::rename(b, &old).map_err(ShardError::io(b))?;
    std::fs::rename(a, b).map_err(ShardError::io(b))?;
    std::fs::rename(&old, a).map_err(ShardError::io(a))?;
    Ok(())
}
