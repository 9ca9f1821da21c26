//! The one lock of an output folder, taken by every writer (`eval`, `merge`, `collect`,
//! `wm-eval`): a file `lock` naming its owner (process id, host, the process's start time), so a
//! second writer on the same folder is refused and told who holds it.
//!
//! The file appears with its owner already in it: it is written under a temporary name and
//! hard-linked to `lock`, which fails when a `lock` exists, so no writer ever sees an empty lock
//! of a live owner. A lock of this host whose process is gone (or is another process that reused
//! its id: the start time differs) is taken over. One from another host is never taken over
//! (its process cannot be checked from here: a shared cluster volume), nor is an empty or
//! unreadable one (a full disk or another program wrote it); both are refused with what to do.

use std::fs;
use std::path::{Path, PathBuf};

pub const LOCK_FILE: &str = "lock";

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "{dir} is in use by another writer (process {pid} on {host}, see {dir}/{LOCK_FILE}); wait for it, or delete that file if the process is gone"
    )]
    Held { dir: PathBuf, host: String, pid: String },
    #[error(
        "{dir}/{LOCK_FILE} names no writer (it is empty or unreadable, as a full disk leaves it); delete it if no other command writes {dir}"
    )]
    Unreadable { dir: PathBuf },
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

/// A process's start time (clock ticks since boot, `/proc/PID/stat`'s 22nd field), which tells
/// a process from a later one given the same id.
fn start_time(pid: &str) -> Option<String> {
    let stat = fs::read_to_string(Path::new("/proc").join(pid).join("stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    stat.rsplit_once(')')?.1.split_whitespace().nth(19).map(str::to_string)
}

/// Whether the owner written in a lock is a live process. `None`: the text names no owner.
fn owner_alive(text: &str, here: &str) -> Option<(bool, String, String)> {
    let mut words = text.split_whitespace();
    let pid = words.next().filter(|p| p.parse::<u32>().is_ok())?.to_string();
    // Locks written before the host and start time were recorded hold the pid alone.
    let owner = words.next().unwrap_or(here).to_string();
    let alive = owner != here
        || match (words.next(), start_time(&pid)) {
            (_, None) => false,
            (Some(recorded), Some(now)) => recorded == now,
            (None, Some(_)) => true,
        };
    Some((alive, owner, pid))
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
        let me = std::process::id().to_string();
        let text = format!("{me} {here} {}\n", start_time(&me).unwrap_or_default());
        let tmp = dir.join(format!("{LOCK_FILE}.{me}.tmp"));
        let write = fs::File::create(&tmp).and_then(|mut f| {
            std::io::Write::write_all(&mut f, text.as_bytes())?;
            f.sync_data()
        });
        if let Err(e) = write {
            let _ = fs::remove_file(&tmp);
            return Err(io(&tmp)(e));
        }
        let taken = (|| {
            for _ in 0..2 {
                match fs::hard_link(&tmp, &path) {
                    Ok(()) => return Ok(DirLock { path: path.clone() }),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                        let held = fs::read_to_string(&path);
                        let Some((alive, host, pid)) = held.as_deref().ok().and_then(|t| owner_alive(t, &here)) else {
                            // Gone between the link and the read: try again; else it names no one.
                            if held.as_ref().is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound) {
                                continue;
                            }
                            return Err(LockError::Unreadable { dir: dir.to_path_buf() });
                        };
                        if alive {
                            return Err(LockError::Held { dir: dir.to_path_buf(), host, pid });
                        }
                        match fs::remove_file(&path) {
                            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&path)(e)),
                            _ => {}
                        }
                    }
                    // A file system without hard links (FAT, some FUSE mounts): created
                    // exclusively, then written, as close as it allows.
                    Err(_) => {
                        let created = fs::OpenOptions::new().write(true).create_new(true).open(&path);
                        match created.and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes())) {
                            Ok(()) => return Ok(DirLock { path: path.clone() }),
                            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                            Err(e) => return Err(io(&path)(e)),
                        }
                    }
                }
            }
            Err(LockError::Held { dir: dir.to_path_buf(), host: here.clone(), pid: "unknown".into() })
        })();
        let _ = fs::remove_file(&tmp);
        taken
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
        let text = fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert_eq!(text.split_whitespace().count(), 3, "pid, host and start time: {text}");
        let err = DirLock::take(&dir).err().unwrap().to_string();
        assert!(err.contains(&format!("process {} on {}", std::process::id(), host())), "{err}");
        drop(lock);
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0, "no lock and no temporary file left");
        // A process that is gone (pid beyond the kernel's limit), in every format; this process
        // with another start time (its id reused).
        let me = std::process::id();
        for text in ["4194999".to_string(), format!("4194999 {}", host()), format!("{me} {} 1", host())] {
            fs::write(dir.join(LOCK_FILE), text).unwrap();
            drop(DirLock::take(&dir).unwrap());
        }
        fs::write(dir.join(LOCK_FILE), "1 another-host 5").unwrap();
        assert!(DirLock::take(&dir).err().unwrap().to_string().contains("process 1 on another-host"));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_empty_or_garbled_lock_is_refused_not_taken_over() {
        let dir = std::env::temp_dir().join(format!("libero-lock-empty-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        for text in ["", "\n", "not-a-pid host"] {
            fs::write(dir.join(LOCK_FILE), text).unwrap();
            let err = DirLock::take(&dir).err().unwrap().to_string();
            assert!(err.contains("names no writer") && err.contains("delete it"), "{text:?}: {err}");
            assert_eq!(fs::read_to_string(dir.join(LOCK_FILE)).unwrap(), text, "left as it was");
        }
        fs::remove_dir_all(&dir).unwrap();
    }
}
