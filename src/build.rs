//! Build script: records which source this build is made of, `git describe --always
//! --dirty` of the checkout, as `BRICKGRASP_SOURCE` (empty outside a git checkout, for
//! example a crate unpacked from an archive) and in `BRICKGRASP_VERSION_LINE`, so that
//! an experiment's manifest and `--version` describe the binary, not whatever the
//! checkout holds when it runs.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    (out.status.success() && !text.trim().is_empty()).then(|| text.trim().to_string())
}

fn main() {
    let described = git(&["describe", "--always", "--dirty"]).unwrap_or_default();
    println!("cargo:rustc-env=BRICKGRASP_SOURCE={described}");
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let line = match described.as_str() {
        "" => version,
        d => format!("{version} (git {d})"),
    };
    println!("cargo:rustc-env=BRICKGRASP_VERSION_LINE={line}");
    // Any change to a tracked file can turn the build dirty, and a commit or checkout
    // moves HEAD without touching one: watch both. (Without git nothing is named, and
    // Cargo's default, any change in the package, applies.)
    if let Some(files) = git(&["ls-files"]) {
        let mut tops: Vec<&str> = files.lines().filter_map(|f| f.split('/').next()).collect();
        tops.dedup();
        for top in tops {
            println!("cargo:rerun-if-changed={top}");
        }
    }
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for file in ["HEAD", "logs/HEAD", "index"] {
            let p = Path::new(&git_dir).join(file);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
}
