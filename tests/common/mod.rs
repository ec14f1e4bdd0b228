//! Helpers shared by the integration tests that run the binary.

// Each test binary compiles its own copy and uses only some of them.
#![allow(dead_code)]

use std::process::Output;

/// The stdout of a command that must have succeeded. Fails the test with its stdout and
/// stderr if it exited non-zero.
pub fn success_stdout(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "the command failed ({}): {stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The JSON value a command that must have succeeded printed on stdout.
pub fn json_stdout(out: &Output) -> serde_json::Value {
    let stdout = success_stdout(out);
    serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON value ({e}): {stdout}"))
}
pub mod training;
