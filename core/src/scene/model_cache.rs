//! Compiled models kept on disk between processes, in MuJoCo's own binary format
//! (`mj_saveModel`/`mj_loadModel`, an exact copy of every array of the `mjModel`).
//!
//! Why: MuJoCo's asset cache lives in memory only, so every process's first compile of a scene
//! decodes each PNG texture again (LIBERO's scanned objects carry 4096² ones) and parses, hulls
//! and indexes each mesh again: 3.3 s for KITCHEN_SCENE3 and 4.5 s for a libero_object floor
//! scene on 2 cores, against 0.5 and 1.0 s to load their binaries (152 and 271 MB). Every
//! `eval` start, every shard and every test process paid it.
//!
//! The key is the MJCF text, every file it names (path, size, modification time) and the
//! MuJoCo library (version and sha256), so another scene, edited data or another libmujoco is
//! a miss. Files are written under a temporary name and renamed, so
//! a crash or a full disk leaves no partial entry; an entry that does not load is compiled
//! again and replaced. The folder is kept under a size cap by deleting the entries used
//! longest ago (`LIBERO_INTEGRAL_MODEL_CACHE_GB`, default 8; 0 turns the cache off).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::SystemTime;

use mujoco_rs::prelude::MjModel;
use sha2::{Digest, Sha256};

pub const CAP_ENV: &str = "LIBERO_INTEGRAL_MODEL_CACHE_GB";
const DEFAULT_CAP_GB: f64 = 8.0;

/// The sha256 of the libmujoco this process runs on ("unknown" when it cannot be read).
pub fn library_sha256() -> &'static str {
    static HASH: OnceLock<String> = OnceLock::new();
    HASH.get_or_init(|| {
        let maps = fs::read_to_string("/proc/self/maps").unwrap_or_default();
        let path = maps
            .lines()
            .filter_map(|l| l.split_whitespace().nth(5))
            .find(|p| Path::new(p).file_name().is_some_and(|n| n.to_string_lossy().starts_with("libmujoco")));
        path.and_then(|p| fs::read(p).ok()).map_or_else(|| "unknown".into(), |b| hex(&Sha256::digest(&b)))
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The cache folder and its cap, or `None` when the cache is off.
struct Cache {
    dir: PathBuf,
    cap_bytes: u64,
}

fn cache() -> Option<&'static Cache> {
    static CACHE: OnceLock<Option<Cache>> = OnceLock::new();
    CACHE
        .get_or_init(|| {
            let gb = match std::env::var(CAP_ENV) {
                Ok(v) => v.trim().parse::<f64>().ok().filter(|g| g.is_finite() && *g >= 0.0).unwrap_or_else(|| {
                    eprintln!("warning: {CAP_ENV}={v} is not a size in GB; using {DEFAULT_CAP_GB}");
                    DEFAULT_CAP_GB
                }),
                Err(_) => DEFAULT_CAP_GB,
            };
            (gb > 0.0).then(|| Cache { dir: crate::data::cache_dir().join("models"), cap_bytes: (gb * 1e9) as u64 })
        })
        .as_ref()
}

/// The entry's file name for `mjcf`, or `None` when the model cannot be keyed (a file it names
/// is relative or cannot be read: MuJoCo reports that when it compiles).
fn key(mjcf: &str) -> Option<String> {
    let mut h = Sha256::new();
    h.update(mujoco_rs::get_mujoco_version().as_bytes());
    h.update(library_sha256().as_bytes());
    h.update(mjcf.as_bytes());
    for file in mjcf.split("file=\"").skip(1).filter_map(|s| s.split('"').next()) {
        let path = Path::new(file);
        let meta = fs::metadata(path).ok().filter(|_| path.is_absolute())?;
        let modified = meta.modified().ok()?.duration_since(SystemTime::UNIX_EPOCH).ok()?;
        h.update(format!("\n{file} {} {}", meta.len(), modified.as_nanos()).as_bytes());
    }
    Some(format!("{}.mjb", hex(&h.finalize())))
}

/// `mjcf` compiled by `compile`, or its entry loaded when there is one.
pub fn compiled<E>(mjcf: &str, compile: impl FnOnce() -> Result<MjModel, E>) -> Result<MjModel, E> {
    let Some((cache, name)) = cache().zip(key(mjcf)) else { return compile() };
    let path = cache.dir.join(&name);
    if let Some(model) = load(&path) {
        return Ok(model);
    }
    let model = compile()?;
    if let Err(e) = store(cache, &path, &model) {
        eprintln!("warning: cannot keep the compiled scene in {}: {e}", cache.dir.display());
    }
    Ok(model)
}

fn load(path: &Path) -> Option<MjModel> {
    let bytes = fs::read(path).ok()?;
    let model = MjModel::from_buffer(&bytes).ok();
    match &model {
        // Used now: the last to be evicted.
        Some(_) => {
            let _ = fs::File::options().append(true).open(path).and_then(|f| f.set_modified(SystemTime::now()));
        }
        None => {
            let _ = fs::remove_file(path);
        }
    }
    model
}

fn store(cache: &Cache, path: &Path, model: &MjModel) -> std::io::Result<()> {
    fs::create_dir_all(&cache.dir)?;
    let mut bytes = vec![0u8; model.size().max(0) as usize];
    model.save(None, Some(&mut bytes));
    // Unique to this process and call: threads of one process may store the same scene at once.
    static STORES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = STORES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_extension(format!("tmp{}-{n}", std::process::id()));
    let written = fs::File::create(&tmp).and_then(|mut f| f.write_all(&bytes)).and_then(|_| fs::rename(&tmp, path));
    if written.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    written?;
    evict(&cache.dir, cache.cap_bytes);
    Ok(())
}

/// Deletes the entries used longest ago until the folder holds at most `cap` bytes, and what a
/// killed process left half written (a temporary file over an hour old).
fn evict(dir: &Path, cap: u64) {
    let Ok(read) = fs::read_dir(dir) else { return };
    let files: Vec<fs::DirEntry> = read.filter_map(Result::ok).collect();
    let hour_ago = SystemTime::now() - std::time::Duration::from_secs(3600);
    for e in &files {
        let temporary = e.path().extension().is_some_and(|x| x.to_string_lossy().starts_with("tmp"));
        if temporary && e.metadata().and_then(|m| m.modified()).is_ok_and(|t| t < hour_ago) {
            let _ = fs::remove_file(e.path());
        }
    }
    let mut entries: Vec<(SystemTime, u64, PathBuf)> = files
        .into_iter()
        .filter(|e| e.path().extension().is_some_and(|x| x == "mjb"))
        .filter_map(|e| {
            let m = e.metadata().ok()?;
            Some((m.modified().ok()?, m.len(), e.path()))
        })
        .collect();
    entries.sort();
    let mut total: u64 = entries.iter().map(|e| e.1).sum();
    for (_, len, path) in entries {
        if total <= cap {
            break;
        }
        if fs::remove_file(&path).is_ok() {
            total -= len;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loaded_libmujoco_is_hashed() {
        // Touch MuJoCo so its library is mapped.
        let _ = mujoco_rs::get_mujoco_version();
        assert_eq!(library_sha256().len(), 64, "libmujoco found in /proc/self/maps");
    }

    #[test]
    fn the_key_follows_the_text_and_the_files_it_names() {
        let dir = std::env::temp_dir().join(format!("model-cache-key-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let tex = dir.join("t.png");
        fs::write(&tex, b"one").unwrap();
        let xml = format!("<mujoco><asset><texture file=\"{}\"/></asset></mujoco>", tex.display());
        let a = key(&xml).unwrap();
        assert_eq!(key(&xml).unwrap(), a);
        assert_ne!(key(&xml.replace("<asset>", "<asset> ")).unwrap(), a);
        fs::write(&tex, b"three").unwrap();
        assert_ne!(key(&xml).unwrap(), a, "a changed file is another model");
        assert_eq!(key("<mujoco><mesh file=\"relative.obj\"/></mujoco>"), None);
        assert_eq!(key(&xml.replace("t.png", "missing.png")), None);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn eviction_keeps_the_entries_used_last_under_the_cap() {
        let dir = std::env::temp_dir().join(format!("model-cache-evict-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let t0 = SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000);
        for (i, name) in ["a.mjb", "b.mjb", "c.mjb"].iter().enumerate() {
            fs::write(dir.join(name), [0u8; 100]).unwrap();
            let f = fs::File::options().append(true).open(dir.join(name)).unwrap();
            f.set_modified(t0 + std::time::Duration::from_secs([3, 1, 2][i])).unwrap();
        }
        fs::write(dir.join("other.txt"), [0u8; 500]).unwrap();
        for (name, age) in [("d.tmp7-0", 7200), ("e.tmp8-1", 10)] {
            fs::write(dir.join(name), [0u8; 10]).unwrap();
            let f = fs::File::options().append(true).open(dir.join(name)).unwrap();
            f.set_modified(SystemTime::now() - std::time::Duration::from_secs(age)).unwrap();
        }
        evict(&dir, 250);
        let left = |n: &str| dir.join(n).exists();
        assert!(left("a.mjb") && !left("b.mjb") && left("c.mjb") && left("other.txt"));
        assert!(!left("d.tmp7-0") && left("e.tmp8-1"), "a killed writer's file is cleared, a live one's kept");
        fs::remove_dir_all(&dir).unwrap();
    }
}
