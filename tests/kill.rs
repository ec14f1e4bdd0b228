//! The kill test (issue 28): `train` on the point task, killed with SIGKILL at random
//! points, resumed after each kill until the run completes, then checked whole.
//!
//! Ignored by default (it takes about a minute); `.ci/run` runs it:
//! `cargo test --release --test kill -- --ignored --nocapture`.
//! `BRICKGRASP_KILL_SEED=S` repeats a run of it (the seed it drew is printed first);
//! `BRICKGRASP_KILLS=N` asks for N kills (default 32).
//!
//! The kills: from inside, through the fault-injection points of `brickgrasp::fault`
//! (`BRICKGRASP_KILL_AT=<point>:<n>`: the middle of a checkpoint's tensors, of its
//! `meta.json`, of the replay file, of `metrics.csv`, `done.json` and `final_eval.*`,
//! between a checkpoint's files, inside the periodic and the final evaluation), and
//! from outside at a random wall-clock time. After each kill the run is resumed
//! (`train --resume`); each resume must go on or refuse in one `error:` line, and one
//! refused only because no checkpoint was ever written starts the run anew.
//! Once a session completes, the run folder must hold: a `metrics.csv` with one row
//! per evaluation period, none duplicated, none missing; a whole `done.json`; a whole
//! `final_eval.csv` and `final_eval.json`; and every resume that trained said what it
//! did with the replay buffer (restored, or re-warmed and why).

#![cfg(unix)]

mod common;

use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const WORLDS: u64 = 4;
const EPISODES: u64 = 100;
const EVAL_EVERY: u64 = 10;
const FINAL_EVAL_EPISODES: usize = 10;

/// The run: the point task, small nets, an evaluation every 10 episodes, a checkpoint
/// every 20 episodes and every 0.3 s, so that every kind of point comes often.
const CONFIG: &str = "seed = 5

[task]
kind = \"point\"

[env]
worlds = 4
threads = 1

[agent]
hidden = [32, 32]
batch_size = 64
buffer_size = 20000

[train]
episodes = 100
learning_starts = 200
updates_per_step = 0.25
eval_every_episodes = 10
eval_episodes = 4
final_eval_episodes = 10
checkpoint_every_episodes = 20
checkpoint_minutes = 0.005
update_threads = 1
";

/// The named fault-injection points, and how many times one run reaches each at most
/// (the count `n` is drawn in `1..=most`; a count the run never reaches lets the
/// session complete, which the report says).
const POINTS: [(&str, u64); 12] = [
    ("write:agent.safetensors", 4),
    ("renamed:agent.safetensors", 4),
    ("write:meta.json", 4),
    ("renamed:meta.json", 4),
    ("write:replay.safetensors", 4),
    ("write:metrics.csv", 10),
    ("write:config.toml", 1),
    ("periodic-eval", 10),
    ("final-eval", 1),
    ("write:final_eval.csv", 1),
    ("write:final_eval.json", 1),
    ("write:done.json", 1),
];

/// How one session was ended.
#[derive(Clone, Debug)]
enum Kill {
    /// `BRICKGRASP_KILL_AT=<point>:<n>`.
    At(&'static str, u64),
    /// SIGKILL from outside after this long.
    After(Duration),
    /// Left to finish.
    None,
}

impl Kill {
    fn kind(&self) -> String {
        match self {
            Kill::At(p, _) => (*p).to_string(),
            Kill::After(_) => "wall-clock".into(),
            Kill::None => "none".into(),
        }
    }
}

/// What a session did.
struct Session {
    killed: bool,
    code: Option<i32>,
    stdout: String,
    stderr: String,
    resumed: bool,
}

fn brickgrasp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
}

/// Start a session on `run` (a new run, or `--resume`) and end it as `kill` says.
fn session(dir: &Path, run: &Path, resume: bool, kill: &Kill) -> Session {
    let mut cmd = brickgrasp();
    cmd.arg("train");
    if resume {
        cmd.arg("--resume").arg(run);
    } else {
        cmd.arg("--config")
            .arg(dir.join("kill.toml"))
            .arg("--out")
            .arg(run);
    }
    cmd.env_remove(brickgrasp::fault::KILL_AT);
    if let Kill::At(point, n) = kill {
        cmd.env(brickgrasp::fault::KILL_AT, format!("{point}:{n}"));
    }
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start train");
    let pid = child.id();
    let killer = match kill {
        Kill::After(d) => {
            let d = *d;
            Some(std::thread::spawn(move || {
                std::thread::sleep(d);
                // SAFETY: a signal to the child this test started (gone already: ESRCH,
                // harmless; its pid is not reused before it is waited for below).
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }))
        }
        _ => None,
    };
    let out = child.wait_with_output().expect("wait");
    if let Some(k) = killer {
        k.join().expect("killer");
    }
    Session {
        killed: out.status.signal() == Some(libc::SIGKILL),
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        resumed: resume,
    }
}

/// The checkpoint's episode count (`None` without a readable `meta.json`).
fn checkpoint_episodes(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("checkpoint/meta.json")).ok()?;
    let meta: serde_json::Value = serde_json::from_str(&text).ok()?;
    meta["counters"]["episodes"].as_u64()
}

/// The checkpoint's env step count (`None` without a readable `meta.json`).
fn checkpoint_env_steps(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("checkpoint/meta.json")).ok()?;
    let meta: serde_json::Value = serde_json::from_str(&text).ok()?;
    meta["counters"]["env_steps"].as_u64()
}

/// The checks on a completed run; `Err` names the first that fails.
fn check_complete(run: &Path) -> Result<(), String> {
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).map_err(|e| e.to_string())?;
    let mut lines = metrics.lines();
    let header = lines.next().ok_or("metrics.csv is empty")?;
    let columns = header.split(',').count();
    let done = brickgrasp::run_dir::Done::read(run)
        .map_err(|e| format!("done.json: {e}"))?
        .ok_or("no done.json")?;
    let mut rows = 0u64;
    for line in lines {
        rows += 1;
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != columns {
            return Err(format!(
                "metrics.csv row {rows} has {} fields: {line}",
                fields.len()
            ));
        }
        let episode: u64 = fields[0]
            .parse()
            .map_err(|_| format!("row {rows}: {line}"))?;
        // Worlds finish at most WORLDS episodes a step, so the k-th period's row falls
        // in [k E, k E + WORLDS): a duplicate or a gap shifts every later row out.
        let mark = rows * EVAL_EVERY;
        if !(mark..mark + WORLDS).contains(&episode) {
            return Err(format!(
                "metrics.csv row {rows} is at episode {episode}, not in [{mark}, {}): a row duplicated or missing",
                mark + WORLDS
            ));
        }
    }
    if rows != done.episodes / EVAL_EVERY {
        return Err(format!(
            "metrics.csv has {rows} rows for {} episodes",
            done.episodes
        ));
    }
    if done.episodes < EPISODES {
        return Err(format!("done.json at {} episodes", done.episodes));
    }
    let csv = std::fs::read_to_string(run.join("final_eval.csv")).map_err(|e| e.to_string())?;
    let csv_lines: Vec<&str> = csv.lines().collect();
    if csv_lines.len() != FINAL_EVAL_EPISODES + 1 {
        return Err(format!("final_eval.csv has {} lines", csv_lines.len()));
    }
    let width = csv_lines[0].split(',').count();
    if csv_lines.iter().any(|l| l.split(',').count() != width) {
        return Err("final_eval.csv has a short row".into());
    }
    let json = std::fs::read_to_string(run.join("final_eval.json")).map_err(|e| e.to_string())?;
    let summary: brickgrasp::eval::EvalSummary =
        serde_json::from_str(&json).map_err(|e| format!("final_eval.json: {e}"))?;
    if summary.episodes != FINAL_EVAL_EPISODES {
        return Err(format!("final_eval.json has {} episodes", summary.episodes));
    }
    let left = temporaries(run);
    if !left.is_empty() {
        return Err(format!("temporary files left: {left:?}"));
    }
    Ok(())
}

/// What a resume that trained said about the replay buffer, as its kind and the
/// transitions restored.
fn replay_note(stdout: &str) -> Option<(&'static str, u64)> {
    stdout.lines().find_map(|l| {
        if let Some(n) = l.strip_prefix("replay buffer restored: ") {
            let n = n.strip_suffix(" transitions")?.parse().ok()?;
            Some(("restored", n))
        } else if l.starts_with("no saved replay buffer") {
            Some(("re-warmed: no file", 0))
        } else if l.starts_with("the saved replay buffer belongs to another checkpoint") {
            Some(("re-warmed: another save's", 0))
        } else {
            None
        }
    })
}

#[test]
#[ignore = "the kill test, about a minute: .ci/run runs it (--ignored)"]
fn train_killed_anywhere_resumes_and_loses_nothing() {
    let seed: u64 = std::env::var("BRICKGRASP_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(1)
        });
    let wanted: usize = std::env::var("BRICKGRASP_KILLS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(32);
    println!("kill test: seed {seed} (BRICKGRASP_KILL_SEED={seed} repeats it), {wanted} kills");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("kill.toml"), CONFIG).expect("config");

    // An uninterrupted run: it must pass the checks too, and its length bounds the
    // wall-clock kills.
    let t0 = Instant::now();
    let whole = dir.path().join("whole");
    let s = session(dir.path(), &whole, false, &Kill::None);
    assert_eq!(s.code, Some(0), "{}\n{}", s.stdout, s.stderr);
    let run_time = t0.elapsed();
    check_complete(&whole).unwrap_or_else(|e| panic!("the uninterrupted run: {e}"));
    println!("uninterrupted run: {:.1} s", run_time.as_secs_f64());

    let mut kills = 0usize;
    let mut hit: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut notes: BTreeMap<&str, usize> = BTreeMap::new();
    let (mut continued, mut refused_fresh, mut restarts) = (0usize, 0usize, 0usize);
    let mut failures = Vec::new();
    let (mut transitions_restored, mut transitions_not_stored, mut transitions_rewarmed) =
        (0u64, 0u64, 0u64);
    // Every point once first (in a random order, early counts), then at random.
    let mut first_pass: Vec<usize> = (0..POINTS.len()).collect();
    for i in (1..first_pass.len()).rev() {
        first_pass.swap(i, rng.random_range(0..=i));
    }
    let mut trial = 0;
    while kills < wanted {
        trial += 1;
        let run = dir.path().join(format!("run{trial}"));
        let mut resume = false;
        let mut sessions_here = 0;
        loop {
            sessions_here += 1;
            // Up to 6 sessions a run; then one left to finish.
            let kill = if sessions_here > 6 || kills >= wanted {
                Kill::None
            } else if let Some(i) = first_pass.pop() {
                let (point, most) = POINTS[i];
                Kill::At(point, rng.random_range(1..=most.min(2)))
            } else if rng.random_bool(0.3) {
                let ms = rng.random_range(0..run_time.as_millis().max(1) as u64);
                Kill::After(Duration::from_millis(ms))
            } else {
                let (point, most) = POINTS[rng.random_range(0..POINTS.len())];
                Kill::At(point, rng.random_range(1..=most))
            };
            let before = checkpoint_episodes(&run);
            let steps_before = checkpoint_env_steps(&run);
            let s = session(dir.path(), &run, resume, &kill);
            // What the resume did with the buffer (a killed one too, if it got so far).
            let note = s.resumed.then(|| replay_note(&s.stdout)).flatten();
            if let (Some((kind, n)), Some(steps)) = (note, steps_before) {
                *notes.entry(kind).or_default() += 1;
                if kind == "restored" {
                    transitions_restored += n;
                    transitions_not_stored += steps.saturating_sub(n);
                } else {
                    transitions_rewarmed += steps;
                }
            }
            let entry = hit.entry(kill.kind()).or_default();
            entry.0 += 1;
            if s.killed {
                entry.1 += 1;
                kills += 1;
                let after = checkpoint_episodes(&run);
                println!(
                    "kill {kills}: run {trial} session {sessions_here} at {kill:?}: checkpoint {before:?} -> {after:?} episodes"
                );
                if s.resumed {
                    continued += 1;
                }
                resume = true;
                continue;
            }
            if s.code == Some(0) {
                if s.resumed {
                    continued += 1;
                    let finished = before.is_some_and(|e| e >= EPISODES);
                    match note {
                        Some(_) => {}
                        None if finished => {}
                        None => failures.push(format!(
                            "run {trial}: a resume at {before:?} episodes said nothing of the replay buffer:\n{}",
                            s.stdout
                        )),
                    }
                }
                if let Err(e) = check_complete(&run) {
                    failures.push(format!("run {trial} (seed {seed}): {e}"));
                }
                break;
            }
            // Refused: in one line, and only where no checkpoint was ever written.
            let lines: Vec<&str> = s.stderr.lines().collect();
            if lines.len() != 1 || !lines[0].starts_with("error: ") {
                failures.push(format!(
                    "run {trial}: a session ended {:?} without a one-line error: {}",
                    s.code, s.stderr
                ));
                break;
            }
            if !s.resumed {
                failures.push(format!("run {trial}: a new run was refused: {}", lines[0]));
                break;
            }
            if run.join("checkpoint/meta.json").exists() {
                failures.push(format!(
                    "run {trial}: a resume was refused although a checkpoint exists: {}",
                    lines[0]
                ));
                break;
            }
            refused_fresh += 1;
            restarts += 1;
            resume = false;
        }
    }
    println!("kill points (armed, hit):");
    for (kind, (armed, killed)) in &hit {
        println!("  {kind:<34} {armed:>3} armed {killed:>3} killed");
    }
    println!(
        "{kills} kills over {trial} runs; resumes that went on: {continued}; refused (no checkpoint yet, started anew): {refused_fresh} ({restarts} restarts)"
    );
    println!(
        "replay buffer on resume: {notes:?}; transitions restored {transitions_restored}, not stored (the episodes running at the checkpoint) {transitions_not_stored}, re-warmed (file cut or absent) {transitions_rewarmed}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(kills >= wanted, "{kills} kills");
}

/// The kill test's config in a fresh folder: the folder and the run's path in it.
fn kill_config_dir() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("kill.toml"), CONFIG).expect("config");
    let run = dir.path().join("run");
    (dir, run)
}

#[test]
fn regression_a_first_checkpoint_cut_before_its_meta_json_lets_the_run_start_over() {
    // Found by the kill test: killed between the first save's tensors and its
    // meta.json, the folder could neither be resumed (no meta.json) nor started anew
    // ("already holds a run", because checkpoint/ existed).
    let (dir, run) = kill_config_dir();
    let s = session(
        dir.path(),
        &run,
        false,
        &Kill::At("renamed:agent.safetensors", 1),
    );
    assert!(s.killed, "{}\n{}", s.stdout, s.stderr);
    assert!(run.join("checkpoint/agent.safetensors").is_file());
    assert!(!run.join("checkpoint/meta.json").exists());
    let resumed = session(dir.path(), &run, true, &Kill::None);
    let refusal: Vec<&str> = resumed.stderr.lines().collect();
    assert_eq!(resumed.code, Some(1));
    assert!(
        refusal.len() == 1 && refusal[0].contains("meta.json"),
        "{refusal:?}"
    );
    let again = session(dir.path(), &run, false, &Kill::None);
    assert_eq!(again.code, Some(0), "{}\n{}", again.stdout, again.stderr);
    check_complete(&run).expect("the run started over");
}

/// The temporary files of atomic writes in `dir` and its checkpoint folder.
fn temporaries(dir: &Path) -> Vec<String> {
    [dir.to_path_buf(), dir.join("checkpoint")]
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect()
}

#[test]
fn regression_a_write_cut_by_a_kill_leaves_no_temporary_file_after_the_resume() {
    // Found by the kill test: each kill in the middle of a write left its temporary
    // file for good, one as large as the replay buffer for a cut replay file.
    let (dir, run) = kill_config_dir();
    let s = session(
        dir.path(),
        &run,
        false,
        &Kill::At("write:replay.safetensors", 2),
    );
    assert!(s.killed, "{}\n{}", s.stdout, s.stderr);
    let left = temporaries(&run);
    assert!(
        left.iter()
            .any(|n| n.starts_with(".replay.safetensors.tmp-")),
        "{left:?}"
    );
    let resumed = session(dir.path(), &run, true, &Kill::None);
    assert_eq!(
        resumed.code,
        Some(0),
        "{}\n{}",
        resumed.stdout,
        resumed.stderr
    );
    assert_eq!(temporaries(&run), Vec::<String>::new());
    check_complete(&run).expect("resumed whole");
}

#[test]
fn an_unset_or_malformed_kill_point_is_inert() {
    let (dir, run) = kill_config_dir();
    let mut cmd = brickgrasp();
    cmd.args(["train", "--config"])
        .arg(dir.path().join("kill.toml"))
        .arg("--out")
        .arg(&run)
        .env(brickgrasp::fault::KILL_AT, "write:meta.json");
    let out = cmd.output().expect("train");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    check_complete(&run).expect("whole");
}

#[test]
#[ignore = "the experiment kill test, about a minute: .ci/run runs it (--ignored)"]
fn experiment_killed_with_its_children_reruns_to_a_complete_table() {
    use std::os::unix::process::CommandExt;
    let seed: u64 = std::env::var("BRICKGRASP_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(1)
        });
    let wanted: usize = 8;
    println!("experiment kill test: seed {seed}, {wanted} kills");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dir = tempfile::tempdir().expect("tmp");
    let args = |out: &Path| -> Vec<String> {
        [
            "experiment",
            "--algos",
            "sac,sac-mean",
            "--seeds",
            "2",
            "--episodes",
            "60",
            "--task",
            "point",
            "--jobs",
            "2",
            "--threads",
            "1",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
    };
    let t0 = Instant::now();
    let o = brickgrasp()
        .args(args(&dir.path().join("whole")))
        .output()
        .expect("experiment");
    common::success_stdout(&o);
    let run_time = t0.elapsed();
    println!("uninterrupted experiment: {:.1} s", run_time.as_secs_f64());
    let (mut group_kills, mut training_kills, mut rounds) = (0usize, 0usize, 0usize);
    while group_kills + training_kills < wanted {
        rounds += 1;
        let out = dir.path().join(format!("exp{rounds}"));
        for attempt in 0.. {
            // Up to 4 kills a round, then one run left to finish.
            let kill = attempt < 4 && group_kills + training_kills < wanted;
            let mut cmd = brickgrasp();
            cmd.args(args(&out))
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                // Its own process group, so that one signal kills it and its trainings.
                .process_group(0)
                .env_remove(brickgrasp::fault::KILL_AT);
            // Half the kills from inside the trainings (every child inherits the point).
            let inside = kill && rng.random_bool(0.5);
            if inside {
                let (point, most) = POINTS[rng.random_range(0..POINTS.len())];
                cmd.env(
                    brickgrasp::fault::KILL_AT,
                    format!("{point}:{}", rng.random_range(1..=most.min(2))),
                );
            }
            let child = cmd.spawn().expect("experiment");
            let pgid = child.id() as i32;
            let killer = (kill && !inside).then(|| {
                let ms = rng.random_range(0..(run_time.as_millis() as u64 / 2).max(1));
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_millis(ms));
                    // The trainings lead process groups of their own: kill them first,
                    // then the experiment, so none outlives it.
                    for child in children_of(pgid) {
                        // SAFETY: signals a process group the experiment started.
                        unsafe { libc::kill(-child, libc::SIGKILL) };
                    }
                    // SAFETY: signals the process group this test started.
                    unsafe { libc::kill(-pgid, libc::SIGKILL) };
                })
            });
            let o = child.wait_with_output().expect("wait");
            if let Some(k) = killer {
                k.join().expect("killer");
            }
            let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
            let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
            let status = if o.status.signal() == Some(libc::SIGKILL) {
                group_kills += 1;
                "the experiment and its trainings killed".to_string()
            } else if !o.status.success() {
                // A training killed itself at the point: the experiment says so and fails.
                training_kills += 1;
                if !inside {
                    let logs: Vec<String> = std::fs::read_dir(out.join("logs"))
                        .into_iter()
                        .flatten()
                        .flatten()
                        .map(|e| {
                            let text = std::fs::read_to_string(e.path()).unwrap_or_default();
                            let tail: Vec<&str> = text.lines().rev().take(4).collect();
                            format!("{}: {tail:?}", e.path().display())
                        })
                        .collect();
                    panic!("a re-run failed: {stdout}\n{stderr}\n{}", logs.join("\n"));
                }
                format!(
                    "a training killed, the experiment exited {:?}",
                    o.status.code()
                )
            } else {
                "completed".to_string()
            };
            println!("round {rounds} attempt {attempt} (inside: {inside}): {status}");
            if o.status.success() {
                // The table is complete: both algorithms, both seeds.
                assert!(stdout.contains("| sac (baseline) | 2 (2) |"), "{stdout}");
                assert!(stdout.contains("| sac-mean | 2 (2) |"), "{stdout}");
                let m = brickgrasp::experiment::Manifest::read(&out).expect("manifest");
                let finished = m.count(brickgrasp::experiment::RunStatus::Done)
                    + m.count(brickgrasp::experiment::RunStatus::AlreadyDone);
                assert_eq!(finished, 4, "{stdout}");
                for run in ["sac-s0", "sac-s1", "sac-mean-s0", "sac-mean-s1"] {
                    check_complete_experiment_run(&out.join(run))
                        .unwrap_or_else(|e| panic!("{run}: {e}"));
                }
                break;
            }
            assert!(
                attempt < 8,
                "the experiment never completed: {stdout}\n{stderr}"
            );
        }
    }
    println!(
        "experiment kill test: {group_kills} kills of the experiment with its trainings, {training_kills} of a training inside it, over {rounds} rounds; every round re-ran to a complete table"
    );
}

/// The pids whose parent is `pid` (from /proc; empty where it cannot be read).
fn children_of(pid: i32) -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
        .filter(|p| {
            let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default();
            // `pid (name) state ppid ...`: the name may hold spaces, so after the last ')'.
            stat.rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<i32>().ok())
                == Some(pid)
        })
        .collect()
}

/// An experiment run's folder is whole: done.json, metrics.csv with no duplicated
/// episode, final_eval.csv, no temporary file.
fn check_complete_experiment_run(run: &Path) -> Result<(), String> {
    brickgrasp::run_dir::Done::read(run)
        .map_err(|e| e.to_string())?
        .ok_or("no done.json")?;
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).map_err(|e| e.to_string())?;
    let episodes: Vec<&str> = metrics
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').next())
        .collect();
    let mut unique = episodes.clone();
    unique.dedup();
    if unique.len() != episodes.len() || episodes.is_empty() {
        return Err(format!("metrics.csv episodes {episodes:?}"));
    }
    brickgrasp::report::runs::read_outcomes_csv(&run.join("final_eval.csv"))
        .map_err(|e| e.to_string())?;
    let left = temporaries(run);
    if !left.is_empty() {
        return Err(format!("temporary files left: {left:?}"));
    }
    Ok(())
}
