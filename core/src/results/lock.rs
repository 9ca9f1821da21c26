//! The one lock of an output folder, taken by every writer (`eval`, `merge`, `collect`,
//! `wm-eval`): a file `lock` holding the writer's process id and host, created exclusively, so
//! a second writer on the same folder is refused and told who holds it. A lock left by a
//! process of this host that no longer exists is taken over; one from another host is not
//! (its process cannot be checked from here).

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub const LOCK_FILE: &str = "lock";

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "{dir} is in use by another writer (process {pid} on {host}, see {dir}/{LOCK_FILE}); wait for it, or delete that file if the process is gone"
    )]
    Held { dir: PathBuf, host: String, pid: String },
    #[error("{path}: {detail}")]
    Io { path: PathBuf, detail: String },
}

/// The folder's lock, released when dropped.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
}

/// This machine's name, as the lock records it.
fn host() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

impl DirLock {
    /// Takes `dir` (created if missing) for this process.
    pub fn take(dir: &Path) -> Result<DirLock, LockError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |e: std::io::Error| LockError::Io { path, detail: e.to_string() }
        };
        fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(LOCK_FILE);
        let here = host();
        for _ in 0..2 {
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    f.write_all(format!("{} {here}\n", std::process::id()).as_bytes())
                        .and_then(|_| f.sync_data())
                        .map_err(io(&path))?;
                    return Ok(DirLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = fs::read_to_string(&path).unwrap_or_default();
                    let mut words = text.split_whitespace();
                    let pid = words.next().unwrap_or("").to_string();
                    // Locks written before the host was recorded hold the pid alone.
                    let owner = words.next().unwrap_or(&here).to_string();
                    let alive = owner != here || (!pid.is_empty() && Path::new("/proc").join(&pid).exists());
                    if alive {
                        return Err(LockError::Held { dir: dir.to_path_buf(), host: owner, pid });
                    }
                    fs::remove_file(&path).map_err(io(&path))?;
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(LockError::Held { dir: dir.to_path_buf(), host: here, pid: "unknown".into() })
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_with_its_owner_and_a_stale_lock_taken_over() {
        let dir = std::env::temp_dir().join(format!("libero-lock-test-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let lock = DirLock::take(&dir).unwrap();
        let err = DirLock::take(&dir).err().unwrap().to_string();
        assert!(err.contains(&format!("process {} on {}", std::process::id(), host())), "{err}");
        drop(lock);
        assert!(!dir.join(LOCK_FILE).exists());
        // A process that is gone (pid beyond the kernel's limit), old format and new.
        for text in ["4194999", &format!("4194999 {}", host())] {
            fs::write(dir.join(LOCK_FILE), text).unwrap();
            drop(DirLock::take(&dir).unwrap());
        }
        fs::write(dir.join(LOCK_FILE), "1 another-host").unwrap();
        assert!(DirLock::take(&dir).err().unwrap().to_string().contains("process 1 on another-host"));
        fs::remove_dir_all(&dir).unwrap();
    }
}
