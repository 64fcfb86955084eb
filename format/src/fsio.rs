//! Atomic file writes, the one way satdata writes an output file: the bytes go to a temporary file in the
//! same directory (`.NAME.tmp-PID`), which is synced, renamed over `NAME` and followed by a sync of the
//! directory, so a reader (or a crash at any moment) sees the old file or the new one, never a part.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// `v` with the keys of every JSON object in it sorted, for JSON that satdata writes: its bytes must not
/// depend on the order the keys were inserted in, nor on serde_json's map type (the `zarrs` dependency
/// turns serde_json's `preserve_order` feature on for the whole build, which keeps insertion order).
pub fn sorted_json(mut v: serde_json::Value) -> serde_json::Value {
    v.sort_all_objects();
    v
}

/// The temporary name beside `path` that [`AtomicFile`] writes to.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    // The final name comes last, so the extension is kept (chart backends pick the format by it).
    path.with_file_name(format!(".tmp-{}.{name}", std::process::id()))
}

fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Syncs a directory, so that renames and new entries in it are durable (a no-op where directories
/// cannot be opened for syncing).
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    {
        File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

/// Renames `from` to `to` and syncs the directory of `to` (and of `from`, when it differs).
pub fn rename_durable(from: &Path, to: &Path) -> io::Result<()> {
    std::fs::rename(from, to)?;
    sync_dir(parent(to))?;
    if parent(from) != parent(to) {
        sync_dir(parent(from))?;
    }
    Ok(())
}

/// A file being written under a temporary name; [`AtomicFile::commit`] puts it in place. Dropped
/// without a commit, the temporary file is removed.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (its directory must exist).
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        let tmp = temp_path(path);
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary path being written.
    pub fn temp(&self) -> &Path {
        &self.tmp
    }

    /// Flushes, syncs the file, renames it over the final path and syncs the directory.
    pub fn commit(mut self) -> io::Result<()> {
        let writer = self
            .file
            .take()
            .ok_or_else(|| io::Error::other("already committed"))?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        rename_durable(&self.tmp, &self.path)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(io::Error::other("already committed")),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` atomically (a drop-in for `std::fs::write`).
pub fn write_atomic(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    let mut f = AtomicFile::create(path.as_ref())?;
    f.write_all(bytes.as_ref())?;
    f.commit()
}

/// Writes `path` atomically through a writer: `write` gets the temporary file and returns it when done
/// (for encoders that take a writer by value, such as Parquet's and CSV's).
pub fn write_with<E: From<io::Error>>(
    path: &Path,
    write: impl FnOnce(AtomicFile) -> Result<AtomicFile, E>,
) -> Result<(), E> {
    let f = AtomicFile::create(path)?;
    let f = write(f)?;
    Ok(f.commit()?)
}

/// Writes `path` atomically with a function that writes a file by name (such as a chart backend): it is
/// given the temporary path, then the file there is synced and renamed over `path` (`io` turns an I/O
/// error of that step into the caller's error).
pub fn write_via_path<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    let tmp = temp_path(path);
    let done = write(&tmp).and_then(|()| {
        File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| rename_durable(&tmp, path))
            .map_err(&io)
    });
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Removes the temporary files [`AtomicFile`] leaves behind after a crash (`.tmp-PID.NAME` with a PID
/// that is not running) from `dir`; returns how many it removed.
pub fn remove_stale_temps(dir: &Path) -> io::Result<usize> {
    let mut removed = 0;
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix(".tmp-")
            .and_then(|n| n.split_once('.'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !process_alive(pid) {
            std::fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// True when a process with this id runs (on Linux, through `/proc`; elsewhere always true, so nothing
/// is ever taken from a live process).
pub fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_and_leave_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"never committed").unwrap();
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        write_via_path(&p, |tmp| std::fs::write(tmp, b"three"), |e| e).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"three");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
        // A temporary of a dead process is stale; one of this process is not.
        std::fs::write(dir.path().join(".tmp-4294967295.x"), b"").unwrap();
        std::fs::write(
            dir.path().join(format!(".tmp-{}.y", std::process::id())),
            b"",
        )
        .unwrap();
        assert!(temp_path(&p).to_string_lossy().ends_with(".a.json"));
        assert_eq!(remove_stale_temps(dir.path()).unwrap(), 1);
    }
}
