//! The binary end to end: bad input gets one clear line and a non-zero exit; eval prints
//! the documented JSON.

mod common;

use std::process::Command;

fn brickgrasp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
}

fn run_fail(args: &[&str]) -> String {
    let out = brickgrasp().args(args).output().expect("run brickgrasp");
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

#[test]
fn unknown_flag_is_rejected_by_name() {
    let err = run_fail(&["eval", "--episodez", "3"]);
    assert!(err.contains("--episodez"), "{err}");
}

#[test]
fn malformed_config_is_one_line_naming_the_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[task]\nsuccess_distance_mm = -5.0\n").expect("write");
    let err = run_fail(&[
        "eval",
        "--policy",
        "ik",
        "--episodes",
        "1",
        "--config",
        path.to_str().expect("utf8"),
    ]);
    assert!(
        err.starts_with("error: ") && err.contains("task.success_distance_mm"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    std::fs::write(&path, "[task]\nbogus = 1\n").expect("write");
    let err = run_fail(&["config", "--config", path.to_str().expect("utf8")]);
    assert!(err.contains("bogus"), "{err}");
}

#[test]
fn missing_run_folder_is_reported() {
    let err = run_fail(&["eval", "--run", "runs/does-not-exist", "--episodes", "1"]);
    assert!(err.contains("does-not-exist"), "{err}");
}

#[test]
fn ik_eval_json_has_the_documented_fields() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = brickgrasp()
        .args([
            "eval",
            "--policy",
            "ik",
            "--episodes",
            "3",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("run");
    let v = common::json_stdout(&out);
    assert_eq!(v["episodes"], 3);
    assert!(v["success_rate"]
        .as_f64()
        .is_some_and(|s| (0.0..=1.0).contains(&s)));
    for key in ["distance_mm", "rotation_deg"] {
        for stat in ["mean", "median", "p90"] {
            assert!(
                v[key][stat].as_f64().is_some_and(f64::is_finite),
                "{key}.{stat}: {v}"
            );
        }
    }
    let csv = std::fs::read_to_string(dir.path().join("eval.csv")).expect("eval.csv");
    assert_eq!(csv.lines().count(), 4);
}
