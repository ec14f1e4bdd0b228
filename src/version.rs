//! Which build this is, for the records a run and an experiment leave behind.

/// The source this build was made from: `git <describe>` (`git describe --always
/// --dirty` of the crate's checkout when it was built, recorded by `build.rs`), else
/// the crate version (a build outside a git checkout).
pub fn code_version() -> String {
    match env!("BRICKGRASP_SOURCE") {
        "" => format!("brickgrasp {}", env!("CARGO_PKG_VERSION")),
        described => format!("git {described}"),
    }
}
