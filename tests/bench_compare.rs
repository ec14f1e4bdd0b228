//! `brickgrasp bench --json` and `bench --compare OLD.json`: the figures of one run set
//! beside an earlier run's, as ratios.

mod common;

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .arg("bench")
        .args(args)
        .output()
        .expect("run brickgrasp")
}

#[test]
fn bench_json_then_compare_prints_ratios() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Physics and the robot only: the other parts are skipped to keep the test quick.
    let quick = ["--skip", "grasp,env,update,render", "--repeats", "1"];
    let out = bench(&[&quick[..], &["--json"]].concat());
    let v = common::json_stdout(&out);
    let us = v["physics"]["us_per_physics_step"]
        .as_f64()
        .expect("physics");
    assert!(us.is_finite() && us > 0.0, "{v}");
    assert!(v["render"].is_null() && v["update"].is_null(), "{v}");
    let old = dir.path().join("old.json");
    std::fs::write(&old, v.to_string()).expect("write");

    let out = bench(&[&quick[..], &["--compare", old.to_str().expect("utf8")]].concat());
    let text = common::success_stdout(&out);
    assert!(text.contains("physics.us_per_physics_step"), "{text}");
    assert!(text.contains("robot.load_ms"), "{text}");
    assert!(text.contains("faster") || text.contains("slower"), "{text}");
    let out = bench(
        &[
            &quick[..],
            &["--json", "--compare", old.to_str().expect("utf8")],
        ]
        .concat(),
    );
    let c = common::json_stdout(&out);
    let rows = c["comparison"].as_array().expect("rows");
    let row = rows
        .iter()
        .find(|r| r["figure"] == "physics.us_per_physics_step")
        .expect("physics row");
    let ratio = row["ratio"].as_f64().expect("ratio");
    assert!(ratio > 0.0 && ratio.is_finite(), "{row}");
    assert_eq!(c["old"], v);

    // Bad input: one line naming the problem.
    std::fs::write(&old, "not json").expect("write");
    for (args, needle) in [
        (vec!["--compare", old.to_str().expect("utf8")], "old.json"),
        (vec!["--compare", "/nonexistent/old.json"], "nonexistent"),
        (vec!["--skip", "physiks"], "physiks"),
    ] {
        let out = bench(&args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(needle) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
}
