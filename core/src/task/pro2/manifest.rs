//! A LIBERO-PRO 2.0 checkout (`LIBERO_PRO2_ROOT`): its `assets/task_manifest.json`, which lists
//! every released instance (suite, base task, case, BDDL path and sha256, step cap), read and
//! checked against the commit this project pins.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sha2::{Digest, Sha256};

/// The commit of `LIBERO-Pro-Team/LIBERO-Pro2.0` whose manifest this project reads, and that
/// manifest's version (1,680 instances: 40 base tasks × BASE, S01–S21, D01–D19, D21).
pub const PINNED_COMMIT: &str = "0445f9699c74f7cfd52b63fbc084588ab8d50550";
pub const PINNED_VERSION: &str = "libero-pro2.0-1680-v1";

#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("LIBERO_PRO2_ROOT: cannot read {0}: {1} (point it at a checkout of LIBERO-Pro-Team/LIBERO-Pro2.0)")]
    Read(PathBuf, std::io::Error),
    #[error("LIBERO_PRO2_ROOT: {0} is not a task manifest: {1}")]
    Format(PathBuf, String),
    #[error(
        "LIBERO_PRO2_ROOT: the manifest is {found}, this project reads {PINNED_VERSION} (git checkout {PINNED_COMMIT})"
    )]
    Version { found: String },
}

/// One released instance.
#[derive(Debug, Clone, Deserialize)]
pub struct Entry {
    pub suite: String,
    /// Its index in the LIBERO suite's task order.
    pub base_task_id: usize,
    pub case_id: String,
    pub case_kind: String,
    /// Relative to the checkout's `assets/`.
    pub bddl_path: String,
    pub bddl_sha256: String,
    pub max_steps: u32,
    /// Dummy steps after reset before the policy is asked (LIBERO's 10).
    pub reset_stabilization_steps: u32,
}

#[derive(Debug, Clone, Deserialize)]
pub struct Manifest {
    pub manifest_version: String,
    pub task_count: usize,
    pub tasks: Vec<Entry>,
}

impl Manifest {
    /// The manifest of the checkout at `root`, refused unless it is the pinned version and lists
    /// as many tasks as it says.
    pub fn load(root: &Path) -> Result<Manifest, ManifestError> {
        let file = root.join("assets/task_manifest.json");
        let text = std::fs::read_to_string(&file).map_err(|e| ManifestError::Read(file.clone(), e))?;
        let manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| ManifestError::Format(file.clone(), e.to_string()))?;
        if manifest.manifest_version != PINNED_VERSION {
            return Err(ManifestError::Version { found: manifest.manifest_version });
        }
        if manifest.task_count != manifest.tasks.len() {
            let message = format!("task_count {} but {} tasks listed", manifest.task_count, manifest.tasks.len());
            return Err(ManifestError::Format(file, message));
        }
        Ok(manifest)
    }
}

impl Entry {
    pub fn bddl_file(&self, root: &Path) -> PathBuf {
        root.join("assets").join(&self.bddl_path)
    }
}

/// Whether `file` holds the bytes of the sha256 `expected` (lower-case hex).
pub fn sha256_matches(file: &Path, expected: &str) -> bool {
    std::fs::read(file).is_ok_and(|bytes| format!("{:x}", Sha256::digest(&bytes)) == expected.to_ascii_lowercase())
}
