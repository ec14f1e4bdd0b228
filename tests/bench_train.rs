//! `brickgrasp bench --train`: the documented JSON, one object per named algorithm.

mod common;

use std::process::Command;

#[test]
fn bench_train_json_has_every_algorithm_with_its_figures() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = dir.path().join("small.toml");
    // Small networks keep the test quick; the figures' shape is what is checked.
    std::fs::write(&cfg, "[agent]\nhidden = [32, 32]\nbatch_size = 32\n").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .args([
            "bench",
            "--train",
            "--json",
            "--train-worlds",
            "2",
            "--train-steps",
            "4",
            "--update-threads",
            "2",
            "--config",
            cfg.to_str().expect("utf8"),
        ])
        .output()
        .expect("run brickgrasp");
    let v = common::json_stdout(&out);
    let obj = v.as_object().expect("object");
    assert_eq!(obj.len(), 3, "{v}");
    for (algo, critics) in [("sac", 2), ("sac-mean", 5), ("sac-median", 5)] {
        let f = &obj[algo];
        assert_eq!(f["critics"], critics, "{algo}: {f}");
        assert_eq!(f["threads"], 2, "{algo}: {f}");
        assert_eq!(f["worlds"], 2, "{algo}: {f}");
        assert_eq!(f["steps"], 4, "{algo}: {f}");
        for key in ["ms_per_update", "sps"] {
            let x = f[key].as_f64().expect(key);
            assert!(x.is_finite() && x > 0.0, "{algo}: {key} = {x}");
        }
    }

    let out = Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .args(["bench", "--train", "--algos", "sac,td3"])
        .output()
        .expect("run brickgrasp");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("td3") && !err.contains("panicked"), "{err}");
}
