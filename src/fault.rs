//! Fault injection for the kill test (`tests/kill.rs`): with
//! `BRICKGRASP_KILL_AT=<point>:<n>` in its environment the process kills itself with
//! SIGKILL the `n`-th time (from 1) it reaches the named point, so a test can cut a
//! write in its middle, which a kill from outside only hits by chance. Compiled in
//! always; the variable is read once, and without it a point costs one atomic load.
//!
//! The points ([`POINTS`] lists their kinds):
//! - `write:<file>`: halfway through writing `<file>`'s bytes (the file name only, e.g.
//!   `write:agent.safetensors`, `write:replay.safetensors`, `write:meta.json`), in every
//!   atomic write ([`fsutil::write_atomic`](super::fsutil::write_atomic)): the temporary file holds half;
//! - `renamed:<file>`: just after `<file>` was renamed into place, before the next file
//!   of the same save (between a checkpoint's tensors and its `meta.json`);
//! - `periodic-eval`: inside a periodic evaluation, its row not yet written;
//! - `final-eval`: inside the final evaluation, its episodes run, nothing written yet.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// The environment variable that arms a point.
pub const KILL_AT: &str = "BRICKGRASP_KILL_AT";

/// The kinds of point, as their names begin (`write:` and `renamed:` take a file name).
pub const POINTS: [&str; 4] = ["write:", "renamed:", "periodic-eval", "final-eval"];

/// The armed point and the count at which it fires.
struct Armed {
    point: String,
    at: u64,
    reached: AtomicU64,
}

fn armed() -> Option<&'static Armed> {
    static ARMED: OnceLock<Option<Armed>> = OnceLock::new();
    ARMED
        .get_or_init(|| {
            let value = std::env::var(KILL_AT).ok()?;
            parse(&value).map(|(point, at)| Armed {
                point,
                at,
                reached: AtomicU64::new(0),
            })
        })
        .as_ref()
}

/// `<point>:<n>` as the point and `n` (at least 1); `None` for anything else, which
/// leaves every point inert (a typo must not kill a real run).
pub fn parse(value: &str) -> Option<(String, u64)> {
    let (point, n) = value.rsplit_once(':')?;
    let n: u64 = n.parse().ok()?;
    (n >= 1 && !point.is_empty()).then(|| (point.to_string(), n))
}

/// Reach the point `name`: dies here if it is the armed one and this is its `n`-th time.
pub fn reach(name: &str) {
    if let Some(a) = armed() {
        if a.point == name && a.reached.fetch_add(1, Ordering::SeqCst) + 1 == a.at {
            kill_self();
        }
    }
}

/// Reach the point `<kind><file name of path>` (`write:` or `renamed:`).
pub fn reach_file(kind: &str, path: &std::path::Path) {
    if armed().is_some() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default();
        reach(&format!("{kind}{name}"));
    }
}

#[cfg(unix)]
fn kill_self() {
    // SAFETY: getpid and kill have no memory effects; SIGKILL ends the process here.
    unsafe {
        libc::kill(libc::getpid(), libc::SIGKILL);
    }
}

#[cfg(not(unix))]
fn kill_self() {
    std::process::abort();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_and_count_parse_and_anything_else_is_inert() {
        assert_eq!(
            parse("write:meta.json:3"),
            Some(("write:meta.json".to_string(), 3))
        );
        assert_eq!(parse("final-eval:1"), Some(("final-eval".to_string(), 1)));
        for bad in ["", "final-eval", "final-eval:0", ":2", "x:-1", "x:y"] {
            assert_eq!(parse(bad), None, "{bad}");
        }
    }
}
