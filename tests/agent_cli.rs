//! `brickgrasp train` end to end on the point task and the pick: files, resume, refusals.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn bin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .args(args)
        .output()
        .expect("run brickgrasp")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn metric_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .expect("metrics")
        .lines()
        .count()
        - 1
}

/// `brickgrasp train --out run` with a small agent and short evaluations (the config
/// written beside `run` as `small.toml`) and `flags`.
fn train_small(run: &Path, flags: &[&str]) -> Output {
    let cfg = run.with_file_name("small.toml");
    std::fs::write(
        &cfg,
        "[agent]\nhidden = [32, 32]\nbatch_size = 32\n[train]\nlearning_starts = 200\nfinal_eval_episodes = 5\neval_episodes = 5\n",
    )
    .expect("write config");
    let (cfg, run) = (cfg.display().to_string(), run.display().to_string());
    let mut args = vec!["train", "--config", &cfg, "--out", &run];
    args.extend_from_slice(flags);
    bin(&args)
}

#[test]
fn train_resume_and_refusals() {
    let tmp = tempfile::tempdir().expect("tmp");
    let run = tmp.path().join("run");
    let run_s = run.display().to_string();
    let flags = [
        "--task",
        "point",
        "--episodes",
        "30",
        "--seed",
        "2",
        "--threads",
        "1",
    ];
    let o = train_small(&run, &flags);
    let stdout = common::success_stdout(&o);
    assert!(stdout.contains("run folder"), "{stdout}");
    for f in [
        "config.toml",
        "metrics.csv",
        "final_eval.csv",
        "final_eval.json",
        "done.json",
    ] {
        assert!(run.join(f).is_file(), "{f}");
    }
    assert_eq!(metric_rows(&run), 1);
    let saved = std::fs::read_to_string(run.join("config.toml")).expect("config");
    assert!(
        // --episodes alone is the whole budget: the default 10 minutes no longer cut it.
        saved.contains("seed = 2")
            && saved.contains("episodes = 30")
            && saved.contains("minutes = 0.0"),
        "{saved}"
    );

    // Flags that would change the run are refused on resume, in one line.
    let o = bin(&["train", "--resume", &run_s, "--algo", "sac-mean"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.starts_with("error: --algo cannot be combined with --resume"),
        "{e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    // A second fresh run into the same folder is refused.
    let o = bin(&["train", "--task", "point", "--out", &run_s]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));

    // Extending the budget continues the same metrics file.
    let o = bin(&[
        "train",
        "--task",
        "point",
        "--resume",
        &run_s,
        "--episodes",
        "60",
    ]);
    common::success_stdout(&o);
    assert_eq!(metric_rows(&run), 2);
    let done = std::fs::read_to_string(run.join("done.json")).expect("done");
    assert!(done.contains("\"episodes\": 6"), "{done}");
    // The task is saved with the run: eval builds the point task without being told.
    let o = bin(&["eval", "--run", &run_s, "--episodes", "3", "--json"]);
    common::success_stdout(&o);
    // ... and a different task on resume is refused by name.
    let o = bin(&["train", "--task", "reach", "--resume", &run_s]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--task"), "{}", stderr(&o));
}

#[test]
fn a_run_folder_named_ik_is_evaluated_as_the_trained_run_it_holds() {
    // The grasp task used to take a run called `ik` for the scripted IK reach.
    let tmp = tempfile::tempdir().expect("tmp");
    let ik = tmp.path().join("ik");
    let o = train_small(&ik, &["--steps", "400", "--minutes", "0", "--worlds", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let other = tmp.path().join("trained");
    std::fs::create_dir_all(other.join("checkpoint")).expect("mkdir");
    for f in [
        "config.toml",
        "checkpoint/agent.safetensors",
        "checkpoint/meta.json",
    ] {
        std::fs::copy(ik.join(f), other.join(f)).expect(f);
    }
    let outcomes = |run: &Path| {
        let o = bin(&[
            "eval",
            "--run",
            &run.display().to_string(),
            "--task",
            "grasp",
            "--episodes",
            "2",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(run.join("eval-grasp/eval.csv")).expect("eval.csv")
    };
    assert_eq!(outcomes(&ik), outcomes(&other));
}

#[test]
fn regression_eval_of_a_run_uses_the_run_s_own_held_out_set() {
    // `eval --run` used the built-in eval seed whatever the run's `train.eval_seed`, so
    // it measured other poses than the run's own final evaluation.
    let tmp = tempfile::tempdir().expect("tmp");
    let (run, cfg) = (tmp.path().join("run"), tmp.path().join("seeded.toml"));
    std::fs::write(
        &cfg,
        "[agent]\nhidden = [32, 32]\nbatch_size = 32\n[train]\nlearning_starts = 200\nfinal_eval_episodes = 4\neval_episodes = 4\neval_seed = 7\n",
    )
    .expect("write config");
    let (cfg_s, run_s) = (cfg.display().to_string(), run.display().to_string());
    let o = bin(&[
        "train",
        "--config",
        &cfg_s,
        "--out",
        &run_s,
        "--task",
        "point",
        "--episodes",
        "30",
        "--threads",
        "1",
    ]);
    common::success_stdout(&o);
    let out = tmp.path().join("eval");
    let out_s = out.display().to_string();
    let o = bin(&["eval", "--run", &run_s, "--episodes", "4", "--out", &out_s]);
    common::success_stdout(&o);
    let read = |p: &Path| std::fs::read_to_string(p).expect("csv");
    assert_eq!(
        read(&out.join("eval.csv")),
        read(&run.join("final_eval.csv")),
        "the same episodes as the run's final evaluation"
    );
    // --seed still picks another set.
    let other = tmp.path().join("other");
    let other_s = other.display().to_string();
    let o = bin(&[
        "eval",
        "--run",
        &run_s,
        "--episodes",
        "4",
        "--out",
        &other_s,
        "--seed",
        "8",
    ]);
    common::success_stdout(&o);
    assert_ne!(
        read(&other.join("eval.csv")),
        read(&run.join("final_eval.csv"))
    );
}

#[test]
fn a_run_trained_on_the_pick_is_evaluated_as_a_pick() {
    // `train --task grasp` was refused, and a pick trained through a config failed in
    // `eval --run R --task grasp` (the grasp evaluation took every run for a reach
    // policy: "expected 500, got 360"); its final_eval.csv had no phase column.
    let tmp = tempfile::tempdir().expect("tmp");
    let run = tmp.path().join("pick");
    let run_s = run.display().to_string();
    let o = train_small(
        &run,
        &[
            "--task",
            "grasp",
            "--steps",
            "300",
            "--worlds",
            "2",
            "--threads",
            "1",
        ],
    );
    let stdout = common::success_stdout(&o);
    assert!(stdout.contains("pick: failures by phase"), "{stdout}");
    let saved = std::fs::read_to_string(run.join("config.toml")).expect("config");
    assert!(saved.contains("kind = \"grasp\""), "{saved}");
    // Unset relabelling resolves to off on a task without goals, and says so.
    assert!(saved.contains("her_k = 0"), "{saved}");
    let header = |p: &Path| {
        std::fs::read_to_string(p)
            .expect("csv")
            .lines()
            .next()
            .map(str::to_string)
            .unwrap_or_default()
    };
    let final_header = header(&run.join("final_eval.csv"));
    assert!(
        final_header
            .ends_with(",phase,rise_mm,hold_slip_mm,grip_slip_mm,max_penetration_mm,max_grip_n"),
        "{final_header}"
    );
    for flags in [&[][..], &["--task", "grasp"]] {
        let mut args = vec!["eval", "--run", &run_s, "--episodes", "2", "--json"];
        args.extend_from_slice(flags);
        let o = bin(&args);
        let json = common::success_stdout(&o);
        assert!(json.contains("\"failures_by_phase\""), "{json}");
    }
    assert_eq!(header(&run.join("eval/eval.csv")), final_header);
    // A pick's policy cannot play the reach: refused by name, on one line.
    let o = bin(&[
        "eval",
        "--run",
        &run_s,
        "--task",
        "reach",
        "--episodes",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("trained on the grasp task cannot play the reach task"),
        "{e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    // Nor start a reach agent, and a folder without a run is named.
    let reach = tmp.path().join("reach").display().to_string();
    for (from, says) in [
        (
            run_s.as_str(),
            "learnt the grasp task, which the reach task does not build on",
        ),
        ("/no/such/run", "no such run folder"),
    ] {
        let o = bin(&[
            "train",
            "--task",
            "reach",
            "--init-from",
            from,
            "--steps",
            "10",
            "--out",
            &reach,
        ]);
        assert_eq!(o.status.code(), Some(1));
        let e = stderr(&o);
        assert!(e.contains("train.init_from") && e.contains(says), "{e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    }
    // The lay builds on the pick: its observation is the pick's and its phase one-hot.
    let lay = tmp.path().join("lay");
    let o = train_small(
        &lay,
        &[
            "--task",
            "lay",
            "--init-from",
            &run_s,
            "--steps",
            "100",
            "--worlds",
            "2",
            "--threads",
            "1",
        ],
    );
    let stdout = common::success_stdout(&o);
    assert!(
        stdout.contains("grasp task") && stdout.contains("lay: failures by phase"),
        "{stdout}"
    );
}

#[test]
fn demonstration_settings_that_cannot_work_are_refused_by_name() {
    // (config, the key named, what the line says): the actor needs a world of its own, a
    // handover needs a world that demonstrates, and a teacher needs a scripted reference.
    for (toml, key, says) in [
        (
            "[task]\nkind = \"grasp\"\n[train]\ndemo_worlds = 2\n",
            "train.demo_worlds",
            "fewer than env.worlds",
        ),
        (
            "[task]\nkind = \"grasp\"\n[train]\ndemo_handover_steps = 100\n",
            "train.demo_handover_steps",
            "demo_worlds is 0",
        ),
        (
            "[task]\nkind = \"point\"\n[agent]\nteacher_weight = 1.0\n",
            "agent.teacher_weight",
            "no scripted reference",
        ),
    ] {
        let tmp = tempfile::tempdir().expect("tmp");
        let cfg = tmp.path().join("demo.toml");
        std::fs::write(&cfg, toml).expect("write");
        let o = bin(&[
            "train",
            "--config",
            &cfg.display().to_string(),
            "--worlds",
            "2",
            "--steps",
            "10",
            "--out",
            &tmp.path().join("run").display().to_string(),
        ]);
        assert_eq!(o.status.code(), Some(1), "{toml}");
        let e = stderr(&o);
        assert!(e.contains(key) && e.contains(says), "{e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    }
}

/// A 200-step pick training on 2 worlds and 1 thread, with tiny networks and 40-step
/// episodes, plus `agent` (keys of `[agent]`) and `train` (keys of `[train]`); returns
/// the temporary folder that holds the run and the run folder.
fn tiny_pick_run(agent: &str, train: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let tmp = tempfile::tempdir().expect("tmp");
    let (run, cfg) = (tmp.path().join("run"), tmp.path().join("pick.toml"));
    std::fs::write(
        &cfg,
        format!(
            "[task]\nkind = \"grasp\"\n[grasp]\nmax_steps = 40\n[agent]\nhidden = [32, 32]\nbatch_size = 32\n{agent}[train]\nlearning_starts = 100\nfinal_eval_episodes = 2\neval_episodes = 2\n{train}"
        ),
    )
    .expect("write");
    let o = bin(&[
        "train",
        "--config",
        &cfg.display().to_string(),
        "--worlds",
        "2",
        "--threads",
        "1",
        "--steps",
        "200",
        "--out",
        &run.display().to_string(),
    ]);
    common::success_stdout(&o);
    (tmp, run)
}

#[test]
fn a_pick_with_demonstrations_that_hand_over_trains_and_keeps_its_handovers() {
    let (_tmp, run) = tiny_pick_run("", "demo_worlds = 1\ndemo_handover_steps = 30\n");
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("checkpoint/meta.json")).expect("meta.json"),
    )
    .expect("json");
    let handover = meta.pointer("/handover_at").expect("handover_at kept");
    let at: Vec<u64> = handover
        .as_array()
        .expect("array")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    assert_eq!(at.len(), 1, "{handover}");
    assert!(at[0] <= 30, "{handover}");
}

#[test]
fn a_pick_with_a_teacher_trains_and_resumes_with_the_labels_of_its_replay_buffer() {
    // The scripted pick labels every stored transition; the labels are saved with the
    // replay buffer and a resume restores them (a file without them would be refused).
    let (_tmp, run) = tiny_pick_run("teacher_weight = 2.0\n", "");
    let run_s = run.display().to_string();
    let replay = std::fs::read(run.join("checkpoint/replay.safetensors")).expect("replay file");
    let tensors = safetensors::SafeTensors::deserialize(&replay).expect("safetensors");
    let labels = tensors.tensor("teacher").expect("a teacher column");
    assert_eq!(labels.shape()[1], 7, "one label per joint and the gripper");
    assert!(labels.shape()[0] > 0);
    let o = bin(&["train", "--resume", &run_s, "--steps", "300"]);
    let out = common::success_stdout(&o);
    assert!(out.contains("replay buffer restored"), "{out}");
}
