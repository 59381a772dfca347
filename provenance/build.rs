//! Records, at build time, the git commit the tree was built from, whether the tree differed
//! from it, and the numerics fingerprint: a hash of every file that can change a solved
//! number (the numeric crates' sources, their embedded tables and their manifests).
//!
//! Builds without git (a source archive, a container without `.git`) may set
//! `CSM_BUILD_COMMIT` (and `CSM_BUILD_DIRTY=1`) instead; otherwise the commit is `unknown`.

use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

/// The crates whose code and data decide the numbers a worker posts. The planner's tables
/// (server/data) change which configurations are run, not what a configuration's values are,
/// so they are not part of it.
const NUMERIC_CRATES: [&str; 4] = ["observables", "physics", "configs", "compute"];

/// Every tracked folder of the repository, watched so that the dirty mark follows edits (the
/// build folder `target/` is not among them).
const WATCHED: [&str; 20] = [
    "observables",
    "physics",
    "configs",
    "shared",
    "client",
    "server",
    "compute",
    "worker",
    "cli",
    "lab",
    "models",
    "provenance",
    "migrations",
    "docs",
    "scripts",
    "deploy",
    "tests",
    "clients",
    "results",
    ".ci",
];

/// Tracked files at the top of the repository, watched likewise.
const WATCHED_FILES: [&str; 7] = [
    "Cargo.toml",
    "Cargo.lock",
    "README.md",
    "ARCHITECTURE.md",
    "docker-compose.yml",
    "rust-toolchain.toml",
    ".gitignore",
];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root = manifest
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf();
    for dir in WATCHED {
        println!("cargo:rerun-if-changed={}", root.join(dir).display());
    }
    for file in WATCHED_FILES {
        println!("cargo:rerun-if-changed={}", root.join(file).display());
    }
    println!("cargo:rerun-if-env-changed=CSM_BUILD_COMMIT");
    println!("cargo:rerun-if-env-changed=CSM_BUILD_DIRTY");

    let (commit, dirty) = git_state(&root);
    println!("cargo:rustc-env=CSM_BUILD_COMMIT={commit}");
    println!("cargo:rustc-env=CSM_BUILD_DIRTY={dirty}");
    println!("cargo:rustc-env=CSM_NUMERICS={}", numerics(&root));
}

/// `(commit, dirty)` from git, else from the environment, else `("unknown", false)`.
fn git_state(root: &Path) -> (String, bool) {
    if let Ok(commit) = std::env::var("CSM_BUILD_COMMIT") {
        let dirty = std::env::var("CSM_BUILD_DIRTY").is_ok_and(|d| d == "1" || d == "true");
        return (commit, dirty);
    }
    let git = |args: &[&str]| -> Option<String> {
        let out = Command::new("git")
            .arg("-C")
            .arg(root)
            .args(args)
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let Some(commit) = git(&["rev-parse", "HEAD"]) else {
        return ("unknown".to_string(), false);
    };
    // The commit moves with HEAD's ref and the index: watch them too.
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        let dir = PathBuf::from(dir);
        for f in ["HEAD", "index", "packed-refs"] {
            println!("cargo:rerun-if-changed={}", dir.join(f).display());
        }
        if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"]) {
            let common = git(&["rev-parse", "--git-common-dir"])
                .map(|c| root.join(c))
                .unwrap_or(dir);
            println!("cargo:rerun-if-changed={}", common.join(head).display());
        }
    }
    // Tracked files changed (staged or not); untracked files do not make a build differ from
    // its commit unless they are sources, and those are caught when they are added.
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_none_or(|s| !s.is_empty());
    (commit, dirty)
}

/// The first 16 hex digits of SHA-256 over the numeric crates' files (path and content, in
/// sorted order).
fn numerics(root: &Path) -> String {
    let mut files = Vec::new();
    for krate in NUMERIC_CRATES {
        let dir = root.join(krate);
        files.push(dir.join("Cargo.toml"));
        for sub in ["src", "data"] {
            collect(&dir.join(sub), &mut files);
        }
    }
    files.sort();
    let mut hash = Sha256::new();
    for f in files {
        let Ok(bytes) = std::fs::read(&f) else {
            continue;
        };
        let rel = f.strip_prefix(root).unwrap_or(&f);
        hash.update(rel.to_string_lossy().as_bytes());
        hash.update([0]);
        hash.update((bytes.len() as u64).to_le_bytes());
        hash.update(&bytes);
    }
    hash.finalize()
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else {
            out.push(p);
        }
    }
}
