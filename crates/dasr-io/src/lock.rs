//! One writer per store: an advisory lock ([`fd_lock`], `flock` on Unix) on a lock file
//! beside a directory (`<parent>/.<name>.lock`, outside the directory so its contents stay
//! exactly what the writer made). [`StoreLock::acquire`] fails at once when another process
//! holds it, with an error naming the directory and the holder's pid (which the lock file
//! records); the lock is released when the [`StoreLock`] is dropped (which clears the pid)
//! or the process dies, so the lock file of a dead process is simply taken over (and said
//! so, with its pid, through `tracing`).

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Why a store could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the lock.
    #[error(
        "{} is in use by another process (pid {holder}, lock file {}): one writer at a time; \
         wait for it to finish or stop it",
        dir.display(),
        lock.display()
    )]
    Held {
        /// The directory.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The pid recorded by the holder (`unknown` if unreadable).
        holder: String,
    },
    /// The lock file could not be created, read or written.
    #[error("lock file {}: {source}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// An exclusive lock on a directory, held until dropped.
#[derive(Debug)]
pub struct StoreLock {
    // The open lock file; the lock lives as long as this descriptor (its guard is
    // forgotten on purpose: closing the file releases the lock).
    _file: fd_lock::RwLock<File>,
    // The same open file (a duplicated descriptor), to clear the pid on release.
    clear: File,
    path: PathBuf,
}

impl Drop for StoreLock {
    fn drop(&mut self) {
        // still locked here: a lock file with a pid in it means its holder died holding it
        let _ = self.clear.set_len(0);
    }
}

/// The lock file of `dir`: `.<name>.lock` beside it (inside it for a root directory).
pub fn lock_path(dir: &Path) -> PathBuf {
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned());
    match (dir.parent(), name) {
        (Some(parent), Some(name)) => parent.join(format!(".{name}.lock")),
        _ => dir.join(".dasr.lock"),
    }
}

impl StoreLock {
    /// Takes the lock of `dir` (creating the lock file's directory), or fails at once with
    /// [`LockError::Held`] naming the holder's pid. A lock file left by a process that is no
    /// longer running is taken over, with a message on stderr naming that pid.
    pub fn acquire(dir: &Path) -> Result<StoreLock, LockError> {
        let path = lock_path(dir);
        let io = |source| LockError::Io { path: path.clone(), source };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).map_err(io)?;
        }
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(io)?;
        let clear = file.try_clone().map_err(io)?;
        let mut lock = fd_lock::RwLock::new(file);
        let previous = {
            let mut guard = match lock.try_write() {
                Ok(g) => g,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    let mut text = String::new();
                    let _ = File::open(&path).and_then(|mut f| f.read_to_string(&mut text));
                    let holder = text.trim().parse::<u32>().map(|p| p.to_string()).unwrap_or_else(|_| "unknown".into());
                    return Err(LockError::Held { dir: dir.into(), lock: path.clone(), holder });
                }
                Err(e) => return Err(io(e)),
            };
            let mut text = String::new();
            guard.read_to_string(&mut text).map_err(io)?;
            guard.set_len(0).map_err(io)?;
            guard.seek(SeekFrom::Start(0)).map_err(io)?;
            writeln!(guard, "{}", std::process::id()).map_err(io)?;
            guard.sync_all().map_err(io)?;
            std::mem::forget(guard);
            text.trim().parse::<u32>().ok()
        };
        if let Some(pid) = previous.filter(|&p| p != std::process::id()) {
            tracing::warn!("{}: taking over the lock of process {pid}, which is no longer running", dir.display());
        }
        Ok(StoreLock { _file: lock, clear, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_fails_naming_the_holder_and_a_released_one_is_taken_over() {
        let d = std::env::temp_dir().join(format!("dasr-io-lock-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        let store = d.join("store");
        let first = StoreLock::acquire(&store).unwrap();
        assert_eq!(first.path(), d.join(".store.lock"));
        // flock locks are per open file: a second acquisition in this process conflicts too
        let e = StoreLock::acquire(&store).unwrap_err().to_string();
        assert!(e.contains("store") && e.contains(&format!("pid {}", std::process::id())), "{e}");
        drop(first);
        assert_eq!(fs::read_to_string(d.join(".store.lock")).unwrap(), "", "a release clears the pid");
        // a lock file whose holder died (its pid left in it) is taken over
        fs::write(d.join(".store.lock"), "999999999\n").unwrap();
        let again = StoreLock::acquire(&store).unwrap();
        assert_eq!(fs::read_to_string(again.path()).unwrap().trim(), std::process::id().to_string());
        drop(again);
        let _ = fs::remove_dir_all(&d);
    }
}
