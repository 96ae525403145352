//! The output folder of a run: what may start in it, and who owns it.
//!
//! Finished results are never overwritten: a new run refuses a folder that
//! holds a report, a finished shard or an unfinished run's checkpoint (that
//! one is continued with `--resume`). A folder belongs to one process at a
//! time: [`RunFolder`] holds an exclusive advisory lock (flock) on
//! `OUT/.granwgpu.lock` for as long as it lives. The kernel drops the lock
//! when the process ends, however it ends (kill -9 included), so a lock left
//! behind never blocks a resume; the file keeps the owner's pid for the
//! message a second process gets.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The lock file's name inside an output folder.
pub const LOCK_FILE: &str = ".granwgpu.lock";

/// Why a folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("{} is in use by another granwgpu process (pid {pid}): wait for it to end, or choose another --out", .path.display())]
    Busy { path: PathBuf, pid: String },
    #[error("{} holds an unfinished run (checkpoint.bin): continue it with `granwgpu run --resume {}`, or choose another --out", .path.display(), .path.display())]
    Unfinished { path: PathBuf },
    #[error("{} already holds a finished shard: choose another --out, or remove it", .path.display())]
    FinishedShard { path: PathBuf },
    #[error("{} already holds the results of a run: choose another --out, or remove them", .path.display())]
    FinishedRun { path: PathBuf },
    #[error("cannot use the output folder {}: {source}; choose another --out", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

/// An output folder this process owns while the value lives.
#[derive(Debug)]
pub struct RunFolder {
    path: PathBuf,
    _lock: File,
}

impl RunFolder {
    /// The folder of a new run: created if missing, locked, then refused if
    /// it holds a run's results, a finished shard or a checkpoint; checked
    /// writable now rather than after hours.
    pub fn new_run(path: &Path) -> Result<RunFolder, FolderError> {
        let io = |source| FolderError::Io { path: path.to_path_buf(), source };
        std::fs::create_dir_all(path).map_err(io)?;
        let folder = RunFolder::lock(path)?;
        if crate::checkpoint::path(path).exists() || crate::checkpoint::previous_path(path).exists() {
            return Err(FolderError::Unfinished { path: path.to_path_buf() });
        }
        if crate::shard::path(path).exists() {
            return Err(FolderError::FinishedShard { path: path.to_path_buf() });
        }
        if path.join("summary.json").exists() {
            return Err(FolderError::FinishedRun { path: path.to_path_buf() });
        }
        let probe = path.join(".granwgpu-write-test");
        std::fs::write(&probe, b"").map_err(io)?;
        let _ = std::fs::remove_file(&probe);
        Ok(folder)
    }

    /// The folder of an interrupted run, locked for `--resume` (the
    /// checkpoint itself is read and checked by `checkpoint::read`).
    pub fn resume(path: &Path) -> Result<RunFolder, FolderError> {
        RunFolder::lock(path)
    }

    /// Takes the folder's lock, or says who holds it.
    pub fn lock(path: &Path) -> Result<RunFolder, FolderError> {
        let io = |source| FolderError::Io { path: path.to_path_buf(), source };
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path.join(LOCK_FILE))
            .map_err(io)?;
        match f.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = f.read_to_string(&mut pid);
                let pid = if pid.trim().is_empty() { "unknown".to_string() } else { pid.trim().to_string() };
                return Err(FolderError::Busy { path: path.to_path_buf(), pid });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        f.set_len(0).map_err(io)?;
        f.seek(SeekFrom::Start(0)).map_err(io)?;
        write!(f, "{}", std::process::id()).map_err(io)?;
        f.flush().map_err(io)?;
        Ok(RunFolder { path: path.to_path_buf(), _lock: f })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_owner_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let first = RunFolder::new_run(&out).unwrap();
        let e = RunFolder::new_run(&out).unwrap_err().to_string();
        assert!(e.contains("in use by another granwgpu process") && e.contains(&std::process::id().to_string()), "{e}");
        assert!(matches!(RunFolder::resume(&out), Err(FolderError::Busy { .. })));
        drop(first);
        let _again = RunFolder::new_run(&out).unwrap();
    }

    #[test]
    fn finished_results_are_not_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("summary.json"), "{}").unwrap();
        assert!(matches!(RunFolder::new_run(dir.path()), Err(FolderError::FinishedRun { .. })));
    }
}
