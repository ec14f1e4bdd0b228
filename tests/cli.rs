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
    assert!(
        err.contains("--episodez") && err.contains("'--episodes'"),
        "{err}"
    );
    // Parse errors are one line too (clap's usage block used to follow).
    for args in [
        &["eval", "--episodez", "3"][..],
        &["eval", "--episodes", "abc"],
        &["train", "--episodes", "5", "--steps", "500"],
        &["train", "--task", "banana"],
    ] {
        let err = run_fail(args);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{args:?}: {err}");
    }
    assert!(run_fail(&["train", "--task", "banana"]).contains("reach, grasp, lay, point"));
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

/// SIGTERM is what Slurm's time limit, `timeout`, `docker stop` and systemd send: the
/// training must treat it like Ctrl-C (checkpoint, then stop), not die with its progress,
/// and exit 143 (128 + SIGTERM), so a scheduler sees the task unfinished.
#[cfg(unix)]
#[test]
fn a_terminated_training_writes_its_checkpoint_and_resumes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    let run_s = run.to_str().expect("utf-8 path");
    let child = brickgrasp()
        .args([
            "train",
            "--task",
            "point",
            "--steps",
            "100000000",
            "--worlds",
            "2",
        ])
        .args(["--threads", "1", "--out", run_s])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start train");
    // Wait until training runs (the run folder holds its metrics file).
    let t0 = std::time::Instant::now();
    while !run.join("metrics.csv").is_file() {
        assert!(t0.elapsed().as_secs() < 60, "training never started");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: sends a signal to the child this test started.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(143), "{:?}: {err}", out.status);
    assert!(run.join("checkpoint/meta.json").is_file(), "{err}");
    assert!(!run.join("done.json").exists());
    let resumed = brickgrasp()
        .args(["train", "--resume", run_s, "--steps", "1", "--threads", "1"])
        .output()
        .expect("resume");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(run.join("done.json").is_file());
}

/// `small.toml` in `dir`: a 160 x 120 depth camera.
fn write_small_camera_config(dir: &std::path::Path) {
    std::fs::write(
        dir.join("small.toml"),
        "[perception.camera]\nwidth = 160\nheight = 120\n",
    )
    .expect("config");
}

#[test]
fn a_depth_still_uses_the_config_given_not_the_latest_run_s() {
    // With a run under runs/, `render --perception depth --config F` used that run's
    // config instead of F: here a point-task run, which has no brick to look at.
    let dir = tempfile::tempdir().expect("tempdir");
    let run = brickgrasp()
        .current_dir(dir.path())
        .args([
            "train",
            "--task",
            "point",
            "--steps",
            "200",
            "--out",
            "runs/point",
        ])
        .output()
        .expect("train");
    common::success_stdout(&run);
    write_small_camera_config(dir.path());
    let seen = brickgrasp()
        .current_dir(dir.path())
        .args(["render", "--perception", "depth", "--config", "small.toml"])
        .args(["--episode", "0", "--out", "seen.png"])
        .output()
        .expect("render");
    let stdout = common::success_stdout(&seen);
    let img = image::open(dir.path().join("seen.png")).expect("png");
    assert_eq!(img.height(), 120, "{stdout}");
}

#[test]
fn budget_flags_that_never_end_are_refused_before_anything_starts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("exp");
    let out_s = out.to_str().expect("utf8");
    for args in [
        &["train", "--minutes", "0", "--out", out_s][..],
        &["train", "--episodes", "0", "--out", out_s],
        &["experiment", "--minutes", "0", "--out", out_s],
        &[
            "experiment",
            "--steps",
            "0",
            "--minutes",
            "0",
            "--out",
            out_s,
        ],
    ] {
        let o = brickgrasp().args(args).output().expect("run brickgrasp");
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("leaves no budget"), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        // The experiment used to print its plan as if it were starting.
        assert!(
            o.stdout.is_empty(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(!out.exists(), "{args:?} wrote {out:?}");
    }
}

#[test]
fn render_with_a_config_alone_plays_the_ik_under_it() {
    // `render --config F` without --run or --policy used the latest run under runs/ and
    // dropped F; with no runs/ folder it failed as if no config had been given.
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("seeded.toml"), "[train]\neval_seed = 7\n").expect("config");
    let still = brickgrasp()
        .current_dir(dir.path())
        .args(["render", "--config", "seeded.toml", "--episode", "0"])
        .args(["--width", "64", "--height", "48", "--out", "still.png"])
        .output()
        .expect("render");
    common::success_stdout(&still);
    let img = image::open(dir.path().join("still.png")).expect("png");
    assert_eq!((img.width(), img.height()), (64, 48));
}

#[test]
fn a_run_with_a_config_is_refused_naming_both() {
    // A run plays under its own saved config: a --config beside it was silently dropped.
    let err = run_fail(&["eval", "--run", "runs/any", "--config", "other.toml"]);
    assert!(err.contains("--config") && err.contains("--run"), "{err}");
}

#[test]
fn eval_without_seed_takes_the_configs_eval_seed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = dir.path().join("seeded.toml");
    std::fs::write(&cfg, "[train]\neval_seed = 7\n").expect("config");
    for (seed, want) in [(None, 7), (Some("8"), 8)] {
        let mut cmd = brickgrasp();
        cmd.args(["eval", "--policy=ik", "--episodes=1", "--json"]);
        cmd.arg("--config").arg(&cfg);
        cmd.arg("--out")
            .arg(dir.path().join(format!("eval-{want}")));
        if let Some(s) = seed {
            cmd.args(["--seed", s]);
        }
        let v = common::json_stdout(&cmd.output().expect("eval"));
        assert_eq!(v["eval_seed"], want, "{v}");
    }
}

#[test]
fn regression_the_depth_camera_renders_on_gl() {
    // Its target was Rg32Float, which Mesa's GL cannot render to: with no Vulkan driver
    // installed every depth perception failed.
    let dir = tempfile::tempdir().expect("tempdir");
    write_small_camera_config(dir.path());
    let seen = brickgrasp()
        .current_dir(dir.path())
        .env("WGPU_BACKEND", "gl")
        .args(["render", "--perception", "depth", "--policy", "ik"])
        .args([
            "--config",
            "small.toml",
            "--episode",
            "0",
            "--out",
            "seen.png",
        ])
        .output()
        .expect("render");
    let stdout = common::success_stdout(&seen);
    assert!(stdout.contains("brick found"), "{stdout}");
}

#[test]
fn slurm_flags_are_checked_by_name_and_need_emit_jobs_slurm() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("exp");
    let out_s = out.to_str().expect("utf-8 path");
    let slurm = |flags: &[&str]| {
        let mut a = vec!["experiment", "--emit-jobs", "slurm", "--out", out_s];
        a.extend_from_slice(flags);
        run_fail(&a)
    };
    for (flags, needle) in [
        (&["--time", "1h"][..], "--time"),
        (&["--time", "1-24:00"][..], "--time"),
        (&["--mem", "4GB"][..], "--mem"),
        (&["--max-running", "0"][..], "--max-running"),
        (&["--partition", "a b"][..], "--partition"),
    ] {
        let err = slurm(flags);
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{flags:?}: {err}"
        );
    }
    for cmd in [
        &["experiment", "--time", "30", "--out", out_s][..],
        &[
            "experiment",
            "--mem",
            "4G",
            "--emit-jobs",
            "parallel",
            "--out",
            out_s,
        ][..],
        &[
            "experiment",
            "--account",
            "a",
            "--aggregate-only",
            "--out",
            out_s,
        ][..],
    ] {
        let err = run_fail(cmd);
        assert!(err.contains("only to --emit-jobs slurm"), "{cmd:?}: {err}");
    }
    assert!(!out.exists(), "nothing is written for refused flags");
}

#[test]
fn eval_randomize_perturbs_the_pick_and_a_bad_range_is_named() {
    let tmp = tempfile::tempdir().expect("tmp");
    let csv = |flag: Option<&str>, name: &str| {
        let out = tmp.path().join(name);
        let out_s = out.display().to_string();
        let mut args = vec![
            "eval",
            "--policy",
            "ik",
            "--task",
            "grasp",
            "--episodes",
            "1",
            "--out",
            &out_s,
        ];
        args.extend(flag);
        let o = brickgrasp().args(&args).output().expect("run brickgrasp");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout).to_string();
        let text = std::fs::read_to_string(out.join("eval.csv")).expect("eval.csv");
        (stdout, text)
    };
    let (nominal_text, nominal) = csv(None, "nominal");
    let (randomized_text, randomized) = csv(Some("--randomize"), "randomized");
    assert!(
        randomized_text.contains("(randomized)"),
        "{randomized_text}"
    );
    assert!(!nominal_text.contains("(randomized)"), "{nominal_text}");
    // The same pose, another brick and gripper: the episode's row differs.
    assert_ne!(nominal, randomized);
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "[randomize]\nlatency_steps = [3, 1]\n").expect("write");
    let err = run_fail(&[
        "eval",
        "--policy",
        "ik",
        "--config",
        &cfg.display().to_string(),
    ]);
    assert!(err.contains("randomize.latency_steps"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
