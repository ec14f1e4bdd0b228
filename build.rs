//! Build script: records which source this build is made of, `git describe --always
//! --dirty` of the checkout, as `BRICKGRASP_SOURCE` (empty when the crate is not the top
//! of a git checkout, for example unpacked from an archive, perhaps inside some other
//! repository) and in `BRICKGRASP_VERSION_LINE`, so that an experiment's manifest and
//! `--version` describe the binary, not whatever the checkout holds when it runs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    (out.status.success() && !text.trim().is_empty()).then(|| text.trim().to_string())
}

/// The checkout's top folder when it is this crate's folder.
fn own_checkout(crate_dir: &Path) -> Option<PathBuf> {
    let top = PathBuf::from(git(crate_dir, &["rev-parse", "--show-toplevel"])?);
    let same = top.canonicalize().ok()? == crate_dir.canonicalize().ok()?;
    same.then_some(top)
}

fn main() {
    let crate_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let checkout = own_checkout(&crate_dir);
    let described = checkout
        .as_deref()
        .and_then(|top| git(top, &["describe", "--always", "--dirty"]))
        .unwrap_or_default();
    println!("cargo:rustc-env=BRICKGRASP_SOURCE={described}");
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let line = match described.as_str() {
        "" => version,
        d => format!("{version} (git {d})"),
    };
    println!("cargo:rustc-env=BRICKGRASP_VERSION_LINE={line}");

    // Outside a checkout nothing is named, and Cargo's default (any change in the
    // package) applies.
    let Some(top) = checkout else {
        return;
    };
    // An edit to a tracked file can turn the build dirty; files git ignores (build
    // outputs, test artefacts) cannot, so only tracked files are watched.
    for file in git(&top, &["ls-files"]).unwrap_or_default().lines() {
        if top.join(file).exists() {
            println!("cargo:rerun-if-changed={file}");
        }
    }
    // A commit, checkout or new tag moves what HEAD describes without touching a file.
    if let Some(git_dir) = git(&top, &["rev-parse", "--absolute-git-dir"]) {
        let git_dir = PathBuf::from(git_dir);
        let head_ref = git(&top, &["symbolic-ref", "-q", "HEAD"]);
        let watched = ["HEAD", "logs/HEAD", "packed-refs", "refs/tags"]
            .into_iter()
            .map(String::from)
            .chain(head_ref);
        for name in watched {
            let path = git_dir.join(name);
            if path.exists() {
                println!("cargo:rerun-if-changed={}", path.display());
            }
        }
    }
}
