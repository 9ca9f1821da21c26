//! Records the git revision the core is built from, for runs' fingerprints (`run.json`).
use std::process::Command;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let head = Command::new("git").arg("-C").arg(&root).args(["rev-parse", "HEAD"]).output().ok().filter(|o| o.status.success());
    if let Some(o) = head {
        println!("cargo:rustc-env=LIBERO_INTEGRAL_GIT={}", String::from_utf8_lossy(&o.stdout).trim());
    }
    // Rebuilt when HEAD moves (a commit, a checkout).
    for f in [".git/HEAD", ".git/refs/heads", ".git/packed-refs"] {
        let p = root.join(f);
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
}
