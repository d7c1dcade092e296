//! dasr-io: how every dasr crate writes a file it will later trust.
//!
//! - **Job**: [`write_atomically`] (and [`write_atomically_with`] for writers that want a
//!   path) puts the bytes in a temporary file beside the target, flushes it to disk and
//!   renames it over the target, so a reader sees the old file or the whole new one, never
//!   a part. [`remove_stale_temporaries`] deletes what a killed process left behind.
//!   [`kill_point`] lets a crash test kill the process with SIGKILL in the middle of a
//!   chosen write (the environment variable [`KILL_AT_VAR`]); unset, it costs one relaxed
//!   atomic load.
//! - [`lock::StoreLock`]: one writer per store directory (an advisory lock naming its holder).
//! - **Inputs**: paths and bytes. **Outputs**: files, and [`IoError`]s naming the path.
//! - **Does not know**: file formats, checksums (each format carries its own and verifies
//!   it on read), or what a file means.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("dasr-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("table.md");
//! dasr_io::write_atomically(&path, b"| method | rMSE |")?;
//! assert_eq!(std::fs::read(&path).unwrap(), b"| method | rMSE |");
//! // Nothing but the finished file is left in the directory.
//! assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
//! assert_eq!(dasr_io::remove_stale_temporaries(&dir)?, 0);
//! # std::fs::remove_dir_all(&dir).unwrap();
//! # Ok::<(), dasr_io::IoError>(())
//! ```

pub mod lock;

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// An I/O failure on `path`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct IoError {
    /// The file or directory the operation was on.
    pub path: PathBuf,
    /// What the operating system said.
    #[source]
    pub source: std::io::Error,
}

impl IoError {
    fn new(path: &Path, source: std::io::Error) -> Self {
        IoError { path: path.into(), source }
    }
}

/// Environment variable naming a write to die in: `<substring>@<n>` kills the process
/// with SIGKILL half-way through the `n`-th (from 1) atomic write of this process whose
/// path contains `<substring>`. For crash tests only.
pub const KILL_AT_VAR: &str = "DASR_KILL_AT";

/// Marker between the owner's process id and the target's name in a temporary's name.
const TEMP_MARK: &str = ".tmp.";

/// The temporary path beside `path`, unique to this process: `.<pid>.tmp.<name>` (hidden,
/// and ending like the target, for encoders that pick the format by extension).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{}{TEMP_MARK}{name}", std::process::id()))
}

/// The process id and the target's name in a temporary file's name, if `name` is one.
fn temp_owner(name: &str) -> Option<(u32, &str)> {
    let (pid, target) = name.strip_prefix('.')?.split_once(TEMP_MARK)?;
    if target.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((pid.parse().ok()?, target))
}

/// True when the process `pid` is running (on platforms without a check, any process but
/// this one counts as gone).
fn alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    #[cfg(unix)]
    {
        // Signal 0 checks existence without sending anything; EPERM means it exists.
        let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        false
    }
}

/// Deletes the temporary files in `dir` (not below it) left by processes that are no
/// longer running; returns how many. A missing directory has none. (Every atomic write
/// does this for its own target, so a resumed run cleans up what a killed one left.)
pub fn remove_stale_temporaries(dir: &Path) -> Result<usize, IoError> {
    remove_stale(dir, None)
}

/// [`remove_stale_temporaries`] of `dir`, only of the target `only` if given.
fn remove_stale(dir: &Path, only: Option<&str>) -> Result<usize, IoError> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(IoError::new(dir, e)),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry.map_err(|e| IoError::new(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let stale = temp_owner(&name).is_some_and(|(pid, target)| only.is_none_or(|o| o == target) && !alive(pid));
        if stale {
            let path = entry.path();
            match fs::remove_file(&path) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(IoError::new(&path, e)),
            }
        }
    }
    Ok(removed)
}

/// The parsed [`KILL_AT_VAR`], if set.
fn kill_target() -> Option<&'static (String, u64)> {
    static TARGET: OnceLock<Option<(String, u64)>> = OnceLock::new();
    TARGET
        .get_or_init(|| {
            let v = std::env::var(KILL_AT_VAR).ok()?;
            let (pattern, n) = v.rsplit_once('@')?;
            Some((pattern.to_string(), n.parse().ok().filter(|&n| n > 0)?))
        })
        .as_ref()
}

/// Atomic writes so far to paths matching the kill target.
static MATCHING_WRITES: AtomicU64 = AtomicU64::new(0);

/// Kills this process with SIGKILL if `path` is the write [`KILL_AT_VAR`] names. Called
/// by the atomic writers half-way through a write; other code may call it at its own
/// critical moments.
pub fn kill_point(path: &Path) {
    let Some((pattern, n)) = kill_target() else { return };
    if !path.to_string_lossy().contains(pattern.as_str()) {
        return;
    }
    if MATCHING_WRITES.fetch_add(1, Ordering::SeqCst) + 1 == *n {
        #[cfg(unix)]
        unsafe {
            libc::kill(libc::getpid(), libc::SIGKILL);
        }
        std::process::abort();
    }
}

/// Creates `path`'s parent directory if it has one, and removes the temporaries of `path`
/// that killed processes left there.
fn create_parent(path: &Path) -> Result<(), IoError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(|e| IoError::new(dir, e))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    remove_stale(dir, Some(&name)).map(|_| ())
}

/// Renames the finished temporary `tmp` over `path` (removing `tmp` if that fails).
fn commit(tmp: &Path, path: &Path) -> Result<(), IoError> {
    fs::rename(tmp, path).map_err(|e| {
        let _ = fs::remove_file(tmp);
        IoError::new(path, e)
    })
}

/// Writes `bytes` to `path` through a temporary file beside it, flushed to disk before
/// the rename; creates the parent directory.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    create_parent(path)?;
    let tmp = temp_path(path);
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        let half = bytes.len() / 2;
        f.write_all(&bytes[..half])?;
        f.flush()?;
        kill_point(path);
        f.write_all(&bytes[half..])?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        // the error names the path the caller gave, not the temporary beside it
        return Err(IoError::new(path, e));
    }
    commit(&tmp, path)
}

/// Runs `write` on a temporary path beside `path`, flushes that file to disk and renames
/// it over `path`; creates the parent directory. For writers (EXR, PNG encoders) that want
/// a path; `io` turns this module's failures into the caller's error type.
pub fn write_atomically_with<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(IoError) -> E,
) -> Result<(), E> {
    create_parent(path).map_err(&io)?;
    let tmp = temp_path(path);
    let result = write(&tmp).and_then(|()| {
        kill_point(path);
        let synced = fs::OpenOptions::new().write(true).open(&tmp).and_then(|f| f.sync_all());
        synced.map_err(|e| io(IoError::new(path, e)))?;
        commit(&tmp, path).map_err(&io)
    });
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dasr-io-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn writes_whole_files_and_leaves_no_temporary() {
        let d = dir("write");
        let p = d.join("sub").join("a.bin");
        write_atomically(&p, b"hello").unwrap();
        write_atomically(&p, b"replaced").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"replaced");
        let q = d.join("b.txt");
        write_atomically_with(&q, |t| fs::write(t, "via path").map_err(|e| e.to_string()), |e| e.to_string()).unwrap();
        assert_eq!(fs::read_to_string(&q).unwrap(), "via path");
        let names: Vec<_> = fs::read_dir(d.join("sub")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.bin")]);
        // A failing writer leaves nothing and reports its own error.
        let r = write_atomically_with(&d.join("c"), |_| Err("nope".to_string()), |e| e.to_string());
        assert_eq!(r.unwrap_err(), "nope");
        assert!(!d.join("c").exists() && !temp_path(&d.join("c")).exists());
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn an_unwritable_target_names_the_path() {
        let d = dir("unwritable");
        fs::create_dir_all(d.join("target-is-a-dir")).unwrap();
        let e = write_atomically(&d.join("target-is-a-dir"), b"x").unwrap_err();
        assert!(e.to_string().contains("target-is-a-dir"), "{e}");
        assert_eq!(fs::read_dir(&d).unwrap().count(), 1, "the temporary was removed");
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed_live_ones_kept() {
        let d = dir("stale");
        fs::create_dir_all(&d).unwrap();
        // A process id far above any pid_max is not running.
        let dead = d.join(".2147483000.tmp.level00-alt0.plane");
        let mine = temp_path(&d.join("mine.json"));
        let other = d.join(".not.tmp.a-temp");
        for p in [&dead, &mine, &other] {
            fs::write(p, b"partial").unwrap();
        }
        let dead_other = d.join(".2147483000.tmp.b.json");
        fs::write(&dead_other, b"partial").unwrap();
        // A write cleans up after its own target only.
        write_atomically(&d.join("level00-alt0.plane"), b"whole").unwrap();
        assert!(!dead.exists() && dead_other.exists());
        assert_eq!(remove_stale_temporaries(&d).unwrap(), 1);
        assert!(!dead_other.exists() && mine.exists() && other.exists());
        assert_eq!(remove_stale_temporaries(&d.join("missing")).unwrap(), 0);
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn temporary_names_parse_back_to_their_owner() {
        let t = temp_path(Path::new("/x/level00-alt0.plane"));
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(temp_owner(&name), Some((std::process::id(), "level00-alt0.plane")));
        for not in ["a.tmp", ".1.tmp.", "1.tmp.a", ".x1.tmp.a", ".+1.tmp.a", ".1.tmpa"] {
            assert_eq!(temp_owner(not), None, "{not}");
        }
    }
}
