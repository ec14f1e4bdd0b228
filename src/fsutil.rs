//! File helpers: atomic writes (temp file in the same folder, fsync, rename), so an
//! interrupted run never leaves a half-written checkpoint or metrics file.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io("create folder", dir, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}{TEMPORARY_MARK}{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        let half = bytes.len() / 2;
        f.write_all(&bytes[..half])?;
        crate::fault::reach_file("write:", path);
        f.write_all(&bytes[half..])?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable, so renames reach the disk in the order they
        // were made (a checkpoint's tensors before its meta.json). Not every platform
        // can open a folder: there the rename stands as it is.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        crate::fault::reach_file("renamed:", path);
        Ok(())
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io("write", path, e)
    })
}

/// What names a temporary file of [`write_atomic`]: `.<name><mark><pid>`.
const TEMPORARY_MARK: &str = ".tmp-";

/// Remove the temporary files of [`write_atomic`] in `dir` (missing: nothing to do),
/// and return how many there were. Only for a folder nobody else writes to (its lock
/// held): a process killed in the middle of a write leaves its temporary file behind,
/// and one of a replay buffer can be as large as the buffer.
pub fn remove_stale_temporaries(dir: &Path) -> Result<usize> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(Error::io("list", dir, e)),
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let temporary = name.starts_with('.')
            && name
                .rsplit_once(TEMPORARY_MARK)
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        if temporary && entry.path().is_file() {
            let path = entry.path();
            std::fs::remove_file(&path).map_err(|e| Error::io("remove", &path, e))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// An exclusive lock on a file: see [`lock`].
#[derive(Debug)]
pub enum Lock {
    /// Held until this file is dropped.
    Held(std::fs::File),
    /// Someone else holds it (another process, or another open of the file in this one).
    Busy,
    /// The file system cannot lock files (some network and FUSE file systems): nothing is
    /// locked, and work goes on as it did before locks existed.
    Unsupported,
}

/// Take the exclusive lock on the file `path` (created if missing). The OS releases it
/// when the process ends, however it ends, so a killed process leaves no stale lock.
pub fn lock(path: &Path) -> Result<Lock> {
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .map_err(|e| Error::io("open lock file", path, e))?;
    Ok(match file.try_lock() {
        Ok(()) => Lock::Held(file),
        Err(std::fs::TryLockError::WouldBlock) => Lock::Busy,
        Err(std::fs::TryLockError::Error(_)) => Lock::Unsupported,
    })
}

/// How long [`lock_or_else`] keeps trying a busy lock before it reports it.
///
/// A lock is held by an open file description, and a process forked by any thread of
/// this one (to spawn a training, a shell, ...) holds a copy of every descriptor until it
/// execs. So a lock just released can stay busy for a few milliseconds after its owner
/// dropped it; a real second owner holds it for far longer than this.
pub const LOCK_GRACE: std::time::Duration = std::time::Duration::from_millis(1500);

/// [`lock`], with `busy()` as the error when someone else still holds it after
/// [`LOCK_GRACE`].
pub(crate) fn lock_or_else(path: &Path, busy: impl FnOnce() -> Error) -> Result<Lock> {
    let start = std::time::Instant::now();
    loop {
        match lock(path)? {
            Lock::Busy if start.elapsed() < LOCK_GRACE => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Lock::Busy => return Err(busy()),
            lock => return Ok(lock),
        }
    }
}

/// One CSV line, newline included, of fields that are already CSV-safe (numbers, names
/// without commas; quote a free text before passing it).
pub fn csv_line(fields: &[&dyn std::fmt::Display]) -> String {
    let texts: Vec<String> = fields.iter().map(ToString::to_string).collect();
    texts.join(",") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_content_and_leaves_no_temp() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"one").expect("write");
        write_atomic(&p, b"two").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 1);
    }

    #[test]
    fn stale_temporaries_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().expect("tempdir");
        for name in [
            ".meta.json.tmp-123",
            ".replay.safetensors.tmp-9",
            "metrics.csv",
            ".lock",
            ".x.tmp-",
        ] {
            std::fs::write(dir.path().join(name), b"x").expect("write");
        }
        assert_eq!(remove_stale_temporaries(dir.path()).expect("remove"), 2);
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .expect("ls")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, [".lock", ".x.tmp-", "metrics.csv"]);
        assert_eq!(
            remove_stale_temporaries(&dir.path().join("gone")).expect("none"),
            0
        );
    }

    fn busy_error() -> Error {
        Error::InvalidArgument {
            name: "lock",
            reason: "busy".into(),
        }
    }

    #[test]
    fn regression_a_lock_released_while_a_forked_child_still_holds_a_copy_is_taken() {
        // CI once refused a second experiment on a folder whose first experiment had
        // ended: a child forked by another test still held the lock's descriptor. A
        // second descriptor released shortly after stands in for that child.
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join(".lock");
        let held = lock(&p).expect("lock");
        assert!(matches!(held, Lock::Held(_)));
        let release = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(200));
            drop(held);
        });
        let second = lock_or_else(&p, busy_error).expect("taken once released");
        assert!(matches!(second, Lock::Held(_)));
        release.join().expect("join");
    }

    #[test]
    fn a_lock_held_past_the_grace_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join(".lock");
        let _held = lock(&p).expect("lock");
        let start = std::time::Instant::now();
        assert!(lock_or_else(&p, busy_error).is_err());
        assert!(start.elapsed() >= LOCK_GRACE);
    }
}
