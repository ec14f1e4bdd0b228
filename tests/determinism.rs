//! Same seed and config, same run, bit for bit, on one machine: across the features that
//! the toy task's determinism test (tests/agent_train.rs) does not reach: the reach and
//! the grasp task trained, the scripted pick evaluated, and the depth camera's estimates
//! with both tasks. Each test runs the same thing twice and compares everything the run
//! computes (wall times and throughput aside).
//!
//! The depth-camera tests need a graphics adapter (lavapipe will do): without one they
//! print a notice and pass, except under `CI=true`, where they fail.

use brickgrasp::config::{Config, PerceptionSource, TaskKind};
use brickgrasp::eval::EpisodeOutcome;
use brickgrasp::run_dir as files;
use brickgrasp::task::{PerceptionOutcome, TaskOutcome};
use brickgrasp::train::{self, Start};

mod common;
use common::training::{metrics_without_timing, Losses};

fn no_adapter(e: &dyn std::fmt::Display) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but no renderer: {e}");
    }
    eprintln!("notice: skipping depth test, no graphics adapter: {e}");
}

/// A training of a few short episodes on `kind`: enough for updates, periodic
/// evaluations and a final one.
fn tiny_training(kind: TaskKind, seed: u64) -> Config {
    let mut cfg = Config {
        seed,
        ..Config::default()
    };
    cfg.task.kind = kind;
    cfg.task.max_steps = 20;
    cfg.grasp.max_steps = 20;
    cfg.env.worlds = 2;
    cfg.env.threads = 2;
    cfg.agent.hidden = vec![32, 32];
    cfg.agent.batch_size = 16;
    cfg.agent.buffer_size = 2_000;
    let t = &mut cfg.train;
    t.episodes = 8;
    t.minutes = 0.0;
    t.learning_starts = 40;
    t.updates_per_step = 0.5;
    t.eval_every_episodes = 4;
    t.eval_episodes = 2;
    t.final_eval_episodes = 2;
    t.checkpoint_every_episodes = 4;
    t.checkpoint_minutes = 0.0;
    cfg
}

/// What a training computes: the losses of every update, metrics.csv (timing aside) and
/// the final evaluation's episodes.
#[derive(Debug, PartialEq)]
struct Trained {
    losses: Vec<[u32; 3]>,
    metrics: Vec<String>,
    final_eval: String,
}

fn train_once(cfg: &Config) -> brickgrasp::Result<Trained> {
    let dir = tempfile::tempdir().expect("tmp");
    let make = brickgrasp::task::env_factory(cfg)?;
    let mut losses = Losses::default();
    let out = train::run(cfg, &make, dir.path(), Start::New, &mut losses)?;
    assert!(out.completed, "{out:?}");
    let final_eval =
        std::fs::read_to_string(dir.path().join(files::FINAL_EVAL_CSV)).expect("final eval");
    Ok(Trained {
        losses: losses.0,
        metrics: metrics_without_timing(dir.path()),
        final_eval,
    })
}

/// Train `cfg` twice and require the same run; `None` when the task cannot be built here
/// (no graphics adapter for the depth camera).
fn assert_trains_the_same_twice(cfg: &Config) -> Option<Trained> {
    let first = match train_once(cfg) {
        Ok(t) => t,
        Err(e) if cfg.perception.source == PerceptionSource::Depth => {
            no_adapter(&e);
            return None;
        }
        Err(e) => panic!("train: {e}"),
    };
    let second = train_once(cfg).expect("train again");
    assert!(!first.losses.is_empty(), "no update ran");
    // The header and at least one periodic row.
    assert!(first.metrics.len() >= 2, "{:?}", first.metrics);
    assert_eq!(first.losses, second.losses, "the updates");
    assert_eq!(first.metrics, second.metrics, "metrics.csv");
    assert_eq!(first.final_eval, second.final_eval, "final_eval.csv");
    Some(first)
}

#[test]
fn the_reach_task_trained_twice_gives_the_same_run() {
    let run = assert_trains_the_same_twice(&tiny_training(TaskKind::Reach, 5)).expect("reach");
    // Another seed, another run: the comparison can tell runs apart.
    let other = train_once(&tiny_training(TaskKind::Reach, 6)).expect("another seed");
    assert_ne!(run.losses, other.losses);
}

#[test]
fn the_grasp_task_trained_twice_gives_the_same_run() {
    assert_trains_the_same_twice(&tiny_training(TaskKind::Grasp, 5)).expect("grasp");
}

/// An episode's outcome in full: `Debug` writes each float as the shortest text that
/// reads back to the same bits, so equal texts are equal outcomes.
fn exactly(outcomes: &[EpisodeOutcome]) -> Vec<String> {
    outcomes.iter().map(|o| format!("{o:?}")).collect()
}

/// The task's scripted reference on held-out episodes `0..episodes`, as `eval --policy
/// ik` plays them.
fn scripted(cfg: &Config, episodes: usize) -> brickgrasp::Result<Vec<EpisodeOutcome>> {
    let make = brickgrasp::task::env_factory(cfg)?;
    let mut policy = brickgrasp::task::reference_policy(cfg)?;
    brickgrasp::eval::run_episodes(policy.as_mut(), &make, cfg.train.eval_seed, 0..episodes)
}

#[test]
fn the_scripted_grasp_evaluated_twice_gives_the_same_outcomes() {
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Grasp;
    let first = scripted(&cfg, 3).expect("eval");
    let second = scripted(&cfg, 3).expect("eval again");
    assert_eq!(first.len(), 3);
    assert_eq!(exactly(&first), exactly(&second));
    // Picks, with what the pick adds (phase, rise, slip, grip) compared too.
    assert!(
        first
            .iter()
            .all(|o| o.steps > 0 && matches!(o.task, TaskOutcome::Grasp(_))),
        "{first:?}"
    );
}

/// A depth-camera estimate without its timings (wall and CPU time are the machine's).
fn estimate(o: &PerceptionOutcome) -> String {
    let mut o = o.clone();
    o.estimate_ms = 0.0;
    o.estimate_cpu_ms = 0.0;
    format!("{o:?}")
}

/// The depth camera's estimates on held-out episodes `0..episodes` of `kind`, twice, and
/// the scripted policy played on them, twice; `false` without a graphics adapter.
fn assert_perceives_the_same_twice(kind: TaskKind, episodes: usize) -> bool {
    let mut cfg = Config::default();
    cfg.task.kind = kind;
    cfg.perception.source = PerceptionSource::Depth;
    let seed = cfg.train.eval_seed;
    let first = match brickgrasp::task::measure_perception(&cfg, seed, 0..episodes) {
        Ok(o) => o,
        Err(e) => {
            no_adapter(&e);
            return false;
        }
    };
    let second = brickgrasp::task::measure_perception(&cfg, seed, 0..episodes).expect("again");
    assert_eq!(first.len(), episodes);
    assert!(first.iter().any(|o| o.found), "{first:?}");
    let (a, b): (Vec<String>, Vec<String>) = (
        first.iter().map(estimate).collect(),
        second.iter().map(estimate).collect(),
    );
    assert_eq!(a, b, "the estimates");
    // Acting on the estimates: the same episodes.
    let played = scripted(&cfg, episodes).expect("eval");
    let again = scripted(&cfg, episodes).expect("eval again");
    assert_eq!(exactly(&played), exactly(&again), "the episodes");
    true
}

#[test]
fn depth_perception_gives_the_same_estimates_and_episodes_on_the_reach() {
    assert_perceives_the_same_twice(TaskKind::Reach, 3);
}

#[test]
fn depth_perception_gives_the_same_estimates_and_episodes_on_the_grasp() {
    assert_perceives_the_same_twice(TaskKind::Grasp, 3);
}

#[test]
fn the_reach_task_trained_on_the_depth_camera_twice_gives_the_same_run() {
    let mut cfg = tiny_training(TaskKind::Reach, 5);
    cfg.perception.source = PerceptionSource::Depth;
    assert_trains_the_same_twice(&cfg);
}

#[test]
fn the_grasp_task_trained_on_the_depth_camera_twice_gives_the_same_run() {
    let mut cfg = tiny_training(TaskKind::Grasp, 5);
    cfg.perception.source = PerceptionSource::Depth;
    assert_trains_the_same_twice(&cfg);
}
