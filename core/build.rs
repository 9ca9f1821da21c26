//! Records the git revision the core is built from, for runs' fingerprints (`run.json`), and
//! embeds `assets/parity/` (Python LIBERO's recorded behaviour) for `verify`.
use std::path::{Path, PathBuf};
use std::process::Command;

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("assets/parity exists") {
        let path = entry.expect("readable").path();
        if path.is_dir() { files(&path, out) } else { out.push(path) }
    }
}

fn main() {
    let parity = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/parity");
    println!("cargo:rerun-if-changed={}", parity.display());
    let mut list = Vec::new();
    files(&parity, &mut list);
    list.sort();
    let entries: Vec<String> = list
        .iter()
        .map(|p| {
            format!(
                "    ({:?}, include_bytes!({:?})),",
                p.strip_prefix(&parity).unwrap().to_string_lossy(),
                p.canonicalize().unwrap().display().to_string()
            )
        })
        .collect();
    let code = format!("pub const FILES: &[(&str, &[u8])] = &[\n{}\n];\n", entries.join("\n"));
    std::fs::write(PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("parity_files.rs"), code).unwrap();

    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let head = Command::new("git")
        .arg("-C")
        .arg(&root)
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success());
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
