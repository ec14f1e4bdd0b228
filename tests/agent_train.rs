//! The training loop on the PointReach toy task: learning, determinism, divergence,
//! interruption and resume.

use brickgrasp::agent::{ActorPolicy, UpdateStats};
use brickgrasp::config::Config;
use brickgrasp::config::TrainConfig;
use brickgrasp::env::point::PointReach;
use brickgrasp::env::{Env, Step};
use brickgrasp::policy::Policy;
use brickgrasp::run_dir as files;
use brickgrasp::train::Checkpoint;
use brickgrasp::train::{self, Observer, Progress, Silent, Start};
use brickgrasp::Error;
use rand::SeedableRng;

mod common;
use common::training::{metrics_without_timing, Losses};

fn point(seed: u64) -> brickgrasp::Result<PointReach> {
    Ok(PointReach::new(
        2,
        50,
        brickgrasp::seed::Rng::seed_from_u64(seed),
    ))
}

fn config(seed: u64, episodes: u64) -> Config {
    let mut cfg = Config {
        seed,
        ..Config::default()
    };
    cfg.env.worlds = 4;
    cfg.env.threads = 1;
    cfg.agent.hidden = vec![64, 64];
    cfg.agent.batch_size = 64;
    cfg.agent.buffer_size = 50_000;
    cfg.agent.lr_start = 3e-3;
    cfg.agent.lr_end = 1e-3;
    // The toy task learns in a few thousand updates: an average over the last hundred or
    // so (the reach task's default averages over a thousand of its tens of thousands).
    cfg.agent.actor_average_rate = 0.01;
    cfg.train = TrainConfig {
        episodes,
        steps: 0,
        minutes: 0.0,
        learning_starts: 500,
        updates_per_step: 0.5,
        eval_every_episodes: 25,
        eval_episodes: 10,
        final_eval_episodes: 100,
        checkpoint_every_episodes: 50,
        // Episode checkpoints only, so each test knows where its checkpoints fall.
        checkpoint_minutes: 0.0,
        checkpoint_replay: true,
        eval_seed: 99,
        update_threads: 1,
        overlap: true,
        background_eval: true,
        curriculum: Default::default(),
        demo_worlds: 0,
        demo_steps: 0,
        demo_handover_steps: 0,
        init_from: None,
        init_critic_updates: 0,
        freeze_normalizer: false,
        tensorboard: true,
    };
    cfg
}

#[test]
fn sac_learns_point_reach_to_ninety_percent() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = config(1, 300);
    let out = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    let summary = out.final_eval.expect("final eval");
    assert!(out.completed);
    assert_eq!(summary.episodes, 100);
    assert!(
        summary.success_rate >= 0.9,
        "success {}",
        summary.success_rate
    );
    for f in [
        files::CONFIG,
        files::METRICS,
        files::FINAL_EVAL_CSV,
        files::FINAL_EVAL_JSON,
        files::DONE,
    ] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
    let metrics = std::fs::read_to_string(dir.path().join(files::METRICS)).expect("metrics");
    assert_eq!(metrics.lines().count(), 1 + 12, "{metrics}");
    let saved = Config::load(&dir.path().join(files::CONFIG)).expect("config");
    assert_eq!(saved.agent.critics, Some(2), "the saved config is resolved");
}

#[test]
fn hindsight_relabelling_trains_and_learns_point_reach() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(1, 300);
    cfg.agent.her_k = Some(4);
    let out = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    let summary = out.final_eval.expect("final eval");
    assert!(
        summary.success_rate >= 0.9,
        "success {}",
        summary.success_rate
    );
    let saved = Config::load(&dir.path().join(files::CONFIG)).expect("config");
    assert_eq!(saved.agent.her_k, Some(4));
}

/// What a test changes in [`Wrapped`] PointReach; by default nothing.
trait Hooks: Send {
    fn after_step(&mut self, _step: &mut Step) {}
    fn on_success_threshold(&mut self, _distance_mm: f64, _rotation_deg: f64) {}
}

/// PointReach without goals (it does not pass on the goal methods), changed by `hooks`.
struct Wrapped<H> {
    inner: PointReach,
    hooks: H,
}
impl<H: Hooks> brickgrasp::task::Drawn for Wrapped<H> {}
impl<H: Hooks> brickgrasp::task::Task for Wrapped<H> {
    fn max_steps(&self) -> usize {
        self.inner.max_steps()
    }
}
impl<H: Hooks> Env for Wrapped<H> {
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn reset(&mut self) -> Vec<f32> {
        self.inner.reset()
    }
    fn step(&mut self, action: &[f32]) -> Step {
        let mut s = self.inner.step(action);
        self.hooks.after_step(&mut s);
        s
    }
    fn set_success_threshold(&mut self, distance_mm: f64, rotation_deg: f64) {
        self.hooks.on_success_threshold(distance_mm, rotation_deg);
    }
}

fn wrapped<H: Hooks>(seed: u64, hooks: H) -> brickgrasp::Result<Wrapped<H>> {
    Ok(Wrapped {
        inner: point(seed)?,
        hooks,
    })
}

/// A task without goals.
struct NoGoals;
impl Hooks for NoGoals {}

#[test]
fn hindsight_on_a_task_without_goals_is_refused_by_name() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(1, 10);
    cfg.agent.her_k = Some(4);
    let make = |seed: u64| wrapped(seed, NoGoals);
    let err = train::run(&cfg, &make, dir.path(), Start::New, &mut Silent).expect_err("no goals");
    assert!(err.to_string().contains("agent.her_k"), "{err}");
}

/// Records every success threshold the trainer gives the task, without passing it on.
struct Thresholds(std::sync::Arc<std::sync::Mutex<Vec<(f64, f64)>>>);
impl Hooks for Thresholds {
    fn on_success_threshold(&mut self, distance_mm: f64, rotation_deg: f64) {
        self.0
            .lock()
            .expect("log")
            .push((distance_mm, rotation_deg));
    }
}

#[test]
fn the_curriculum_tightens_the_training_threshold_to_the_task_s_as_success_rises() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(1, 400);
    cfg.task.success_distance_mm = 2.0;
    cfg.task.success_rotation_deg = 2.0;
    cfg.train.curriculum.levels = 2;
    cfg.train.curriculum.promote_at = 0.5;
    // The wrapped task has no goals to relabel with.
    cfg.agent.her_k = Some(0);
    let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let make = |seed: u64| wrapped(seed, Thresholds(log.clone()));
    let out = train::run(&cfg, &make, dir.path(), Start::New, &mut Silent).expect("train");
    assert_eq!(out.counters.curriculum_level, 2, "{:?}", out.counters);
    let seen = log.lock().expect("log").clone();
    let mut levels: Vec<(f64, f64)> = seen.clone();
    levels.dedup();
    // Level 0 is the start threshold, level 2 the task's, level 1 the geometric middle.
    let close = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
    assert_eq!(levels.len(), 3, "{levels:?}");
    assert!(close(levels[0], (10.0, 15.0)), "{levels:?}");
    assert!(close(levels[1], (20f64.sqrt(), 30f64.sqrt())), "{levels:?}");
    assert!(close(levels[2], (2.0, 2.0)), "{levels:?}");
    // Every training world moved at each level.
    assert_eq!(seen.len(), 3 * cfg.env.worlds, "{seen:?}");
    // The level is part of the checkpoint, so a resumed run keeps it.
    let ck = Checkpoint::load(dir.path()).expect("checkpoint");
    assert_eq!(ck.meta.counters.curriculum_level, 2);
}

#[test]
fn a_resumed_run_keeps_the_curriculum_s_window_of_episodes() {
    // A resume used to start the promotion window empty, so every restart put off the
    // next curriculum level by another 100 episodes.
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(3, 200);
    cfg.train.curriculum.levels = 2;
    // Every one of 100 episodes at the start threshold: not within these budgets.
    cfg.train.curriculum.promote_at = 1.0;
    cfg.train.final_eval_episodes = 1;
    let windows = |dir: &std::path::Path| {
        let meta = Checkpoint::load(dir).expect("checkpoint").meta;
        assert_eq!(meta.counters.curriculum_level, 0);
        let (recent, level) = (meta.resume.recent_successes, meta.resume.level_successes);
        assert_eq!(recent, level, "no promotion yet: the two windows are one");
        (meta.counters.episodes, level.len())
    };
    train::run(&cfg, &point, dir.path(), Start::New, &mut StopAt::at(40)).expect("first");
    let (episodes, window) = windows(dir.path());
    assert_eq!(
        window as u64, episodes,
        "every episode so far is in the window"
    );
    train::run(&cfg, &point, dir.path(), Start::Resume, &mut StopAt::at(70)).expect("second");
    let (episodes_after, window_after) = windows(dir.path());
    assert!(episodes_after >= 70);
    assert_eq!(window_after as u64, episodes_after.min(100));
    // On disk a window is one character an episode.
    let meta = std::fs::read_to_string(dir.path().join("checkpoint/meta.json")).expect("meta");
    let saved: serde_json::Value = serde_json::from_str(&meta).expect("json");
    let text = saved["level_successes"]
        .as_str()
        .expect("a string of 0 and 1");
    assert!(text.len() == window_after && text.chars().all(|c| c == '0' || c == '1'));
}

#[test]
fn a_time_budget_stops_with_a_checkpoint_and_the_final_evaluation() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(2, 0);
    cfg.train.minutes = 0.03;
    cfg.train.final_eval_episodes = 5;
    let t0 = std::time::Instant::now();
    let out = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    assert!(out.completed);
    assert!(
        out.counters.wall_time_s >= 1.8,
        "{}",
        out.counters.wall_time_s
    );
    // Generous: the budget is checked after every step of all worlds.
    assert!(t0.elapsed().as_secs_f64() < 60.0);
    assert_eq!(out.final_eval.expect("final eval").episodes, 5);
    let done = brickgrasp::run_dir::Done::read(dir.path())
        .expect("done.json")
        .expect("written");
    assert_eq!(done.code_version, brickgrasp::version::code_version());
    Checkpoint::load(dir.path()).expect("checkpoint");
    // A run with no budget at all is refused by name.
    cfg.train.minutes = 0.0;
    let err = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect_err("no budget");
    assert!(err.to_string().contains("train.episodes"), "{err}");
}

#[test]
fn milestones_are_the_first_evaluations_at_each_success_rate() {
    use train::{Metric, MetricsRow};
    let row = |episode: u64, s: Option<f64>| {
        MetricsRow::new(episode, episode * 10, episode as f64).with(Metric::EvalSuccess, s)
    };
    let rows = [
        row(25, Some(0.5)),
        row(50, None),
        row(75, Some(0.95)),
        row(100, Some(0.9)),
        row(125, Some(1.0)),
    ];
    let m = train::milestones(&rows);
    let at: Vec<(f64, u64)> = m.iter().map(|x| (x.success_rate, x.episode)).collect();
    assert_eq!(at, vec![(0.6, 75), (0.9, 75), (0.95, 75), (0.99, 125)]);
    assert_eq!(m[0].env_steps, 750);
}

#[test]
fn same_seed_and_config_give_identical_runs() {
    let mut runs = Vec::new();
    for _ in 0..2 {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = config(3, 30);
        cfg.agent.hidden = vec![32, 32];
        cfg.train.final_eval_episodes = 5;
        let mut obs = Losses::default();
        train::run(&cfg, &point, dir.path(), Start::New, &mut obs).expect("train");
        runs.push((obs.0, metrics_without_timing(dir.path()), dir));
    }
    assert!(runs[0].0.len() > 100, "{} updates", runs[0].0.len());
    assert_eq!(runs[0].0, runs[1].0);
    assert_eq!(runs[0].1, runs[1].1);
    // A different seed gives a different run.
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(4, 30);
    cfg.agent.hidden = vec![32, 32];
    cfg.train.final_eval_episodes = 5;
    let mut obs = Losses::default();
    train::run(&cfg, &point, dir.path(), Start::New, &mut obs).expect("train");
    assert_ne!(obs.0[..50], runs[0].0[..50]);
}

#[test]
fn overlapped_stepping_and_background_evaluation_give_the_same_run_as_sequential() {
    let mut runs = Vec::new();
    for overlap in [true, false] {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = config(7, 30);
        cfg.agent.hidden = vec![32, 32];
        cfg.env.threads = 2;
        cfg.train.overlap = overlap;
        cfg.train.background_eval = overlap;
        cfg.train.final_eval_episodes = 5;
        let mut obs = Losses::default();
        train::run(&cfg, &point, dir.path(), Start::New, &mut obs).expect("train");
        runs.push((obs.0, metrics_without_timing(dir.path())));
    }
    assert!(runs[0].0.len() > 100);
    assert_eq!(runs[0], runs[1]);
}

/// Rewards turn NaN after `after` steps.
struct Poisoned {
    steps: usize,
    after: usize,
}
impl Hooks for Poisoned {
    fn after_step(&mut self, step: &mut Step) {
        self.steps += 1;
        if self.steps > self.after {
            step.reward = f32::NAN;
        }
    }
}

#[test]
fn a_nan_loss_stops_training_after_saving_the_last_good_state() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(5, 1000);
    // The wrapped task has no goals to relabel with.
    cfg.agent.her_k = Some(0);
    let make = |seed: u64| {
        wrapped(
            seed,
            Poisoned {
                steps: 0,
                after: 400,
            },
        )
    };
    let err =
        train::run(&cfg, &make, dir.path(), Start::New, &mut Silent).expect_err("must diverge");
    let msg = err.to_string();
    assert!(matches!(err, Error::Diverged { .. }), "{msg}");
    assert!(
        msg.contains("qf_loss = NaN") && msg.contains("saved"),
        "{msg}"
    );
    let ck = Checkpoint::load(dir.path()).expect("checkpoint");
    let sac = ck.agent().expect("agent");
    assert!(sac.all_finite().expect("finite"));
    assert!(sac.updates > 0);
    assert!(!dir.path().join(files::DONE).exists());
}

/// Asks to stop once `at` episodes are done.
struct StopAt {
    at: u64,
    episodes: u64,
}
impl StopAt {
    fn at(at: u64) -> Self {
        StopAt { at, episodes: 0 }
    }
}
impl Observer for StopAt {
    fn on_progress(&mut self, p: &Progress) {
        self.episodes = p.counters.episodes;
    }
    fn stop_requested(&mut self) -> bool {
        self.episodes >= self.at
    }
}

#[test]
fn an_interrupted_run_resumes_with_the_same_metrics_and_counters() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(6, 100);
    cfg.train.final_eval_episodes = 5;
    let out = train::run(&cfg, &point, dir.path(), Start::New, &mut StopAt::at(60))
        .expect("first session");
    assert!(!out.completed && out.final_eval.is_none());
    let stopped = out.counters;
    assert!(stopped.episodes >= 60 && stopped.episodes < 70);
    assert!(!dir.path().join(files::DONE).exists());
    // A fresh start in the same folder is refused.
    let err = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect_err("exists");
    assert!(err.to_string().contains("--resume"), "{err}");
    // Resume from the saved config.
    let cfg2 = train::load_run_config(dir.path()).expect("config");
    let out = train::run(&cfg2, &point, dir.path(), Start::Resume, &mut Silent).expect("resume");
    assert!(out.completed);
    assert!(out.counters.episodes >= 100);
    assert!(out.counters.env_steps > stopped.env_steps);
    assert!(out.counters.updates > stopped.updates);
    assert!(out.counters.wall_time_s >= stopped.wall_time_s);
    let rows: Vec<u64> = std::fs::read_to_string(dir.path().join(files::METRICS))
        .expect("metrics")
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .next()
                .expect("field")
                .parse()
                .expect("episode")
        })
        .collect();
    assert_eq!(rows.len(), 4, "{rows:?}");
    assert!(rows.windows(2).all(|w| w[0] < w[1]), "{rows:?}");
    assert!(dir.path().join(files::DONE).is_file());
    // Killed during the final evaluation (budget reached, no done.json): resuming
    // finishes that evaluation and nothing else.
    let summary = std::fs::read_to_string(dir.path().join(files::FINAL_EVAL_JSON)).expect("json");
    std::fs::remove_file(dir.path().join(files::DONE)).expect("remove done");
    std::fs::remove_file(dir.path().join(files::FINAL_EVAL_JSON)).expect("remove eval");
    let checkpoint_files = ["agent.safetensors", "meta.json", "replay.safetensors"];
    let read_checkpoint =
        || checkpoint_files.map(|f| std::fs::read(dir.path().join("checkpoint").join(f)).expect(f));
    let checkpoint = read_checkpoint();
    let again = train::run(&cfg2, &point, dir.path(), Start::Resume, &mut Silent).expect("finish");
    assert!(again.completed && again.final_eval.is_some());
    // That resume restores no replay buffer, and it used to save its empty one over the
    // stored transitions: the checkpoint must stay as it was.
    assert!(
        read_checkpoint() == checkpoint,
        "the checkpoint was rewritten"
    );
    assert_eq!(again.counters.episodes, out.counters.episodes);
    assert!(dir.path().join(files::DONE).is_file());
    assert_eq!(
        std::fs::read_to_string(dir.path().join(files::FINAL_EVAL_JSON)).expect("json"),
        summary
    );
    // Nothing left to do at the same budget; a changed agent is refused.
    let err = train::run(&cfg2, &point, dir.path(), Start::Resume, &mut Silent).expect_err("done");
    assert!(err.to_string().contains("raise --episodes"), "{err}");
    let mut cfg3 = cfg2.clone();
    cfg3.train.episodes = 200;
    cfg3.agent.critics = Some(3);
    let err =
        train::run(&cfg3, &point, dir.path(), Start::Resume, &mut Silent).expect_err("changed");
    assert!(err.to_string().contains("[agent]"), "{err}");
    // So is an edited task (it used to train on, half the run on each task).
    let mut cfg4 = cfg2.clone();
    cfg4.train.episodes = 200;
    cfg4.task.max_steps += 10;
    let err = train::run(&cfg4, &point, dir.path(), Start::Resume, &mut Silent)
        .expect_err("another task")
        .to_string();
    assert!(
        err.contains("`task.max_steps`") && err.contains("in the checkpoint"),
        "{err}"
    );
    // A larger budget alone goes on.
    let mut cfg5 = cfg2.clone();
    cfg5.train.episodes = 120;
    train::run(&cfg5, &point, dir.path(), Start::Resume, &mut Silent).expect("longer");
}

#[test]
fn a_second_training_in_a_folder_in_use_stops_before_touching_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(2, 10);
    cfg.train.final_eval_episodes = 1;
    let held = brickgrasp::fsutil::lock(&dir.path().join(".lock")).expect("lock");
    assert!(matches!(held, brickgrasp::fsutil::Lock::Held(_)));
    let err = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent)
        .expect_err("in use")
        .to_string();
    assert!(
        err.contains("another training writes to this folder"),
        "{err}"
    );
    assert!(!dir.path().join(files::CONFIG).exists(), "nothing written");
    drop(held);
    train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("free again");
}

#[test]
fn a_save_cut_between_its_renames_falls_back_to_the_previous_pair() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(7, 60);
    cfg.train.final_eval_episodes = 1;
    let mut stop = StopAt::at(30);
    train::run(&cfg, &point, dir.path(), Start::New, &mut stop).expect("first save");
    let ck = dir.path().join("checkpoint");
    let read = |f: &str| std::fs::read(ck.join(f)).expect(f);
    let (old_tensors, old_meta) = (read("agent.safetensors"), read("meta.json"));
    train::run(&cfg, &point, dir.path(), Start::Resume, &mut Silent).expect("second save");
    assert!(
        !ck.join("agent.previous.safetensors").exists(),
        "a complete save leaves one pair"
    );
    let old_updates = {
        std::fs::write(ck.join("meta.json"), &old_meta).expect("old meta");
        std::fs::write(ck.join("agent.previous.safetensors"), &old_tensors).expect("set aside");
        // Cut after the new tensors: new agent.safetensors, old meta.json.
        let loaded = Checkpoint::load(dir.path()).expect("falls back to the set-aside tensors");
        assert_eq!(loaded.tensors.path, ck.join("agent.previous.safetensors"));
        loaded.meta.counters.updates
    };
    // Cut before them: no agent.safetensors at all.
    std::fs::remove_file(ck.join("agent.safetensors")).expect("rm");
    let loaded = Checkpoint::load(dir.path()).expect("the set-aside pair");
    assert_eq!(loaded.meta.counters.updates, old_updates);
    // The run resumes from it.
    std::fs::remove_file(dir.path().join(files::DONE)).expect("rm done");
    let out = train::run(&cfg, &point, dir.path(), Start::Resume, &mut Silent).expect("resume");
    assert!(out.completed && out.counters.updates > old_updates);
    // Without a matching set-aside file the mismatch is one line naming both files.
    let new_tensors = read("agent.safetensors");
    std::fs::write(ck.join("meta.json"), &old_meta).expect("old meta");
    std::fs::write(ck.join("agent.previous.safetensors"), &new_tensors).expect("no match");
    let err = Checkpoint::load(dir.path())
        .err()
        .expect("mismatch")
        .to_string();
    assert!(
        err.contains("agent.safetensors and meta.json come from different saves")
            && !err.contains('\n'),
        "{err}"
    );
}

#[test]
fn two_cut_saves_in_a_row_keep_the_last_complete_pair() {
    // The second save used to set aside the first cut's orphan tensors over the good ones.
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(7, 60);
    cfg.train.final_eval_episodes = 1;
    train::run(&cfg, &point, dir.path(), Start::New, &mut StopAt::at(30)).expect("save A");
    let ck = dir.path().join("checkpoint");
    let read = |f: &str| std::fs::read(ck.join(f)).expect(f);
    let (tensors_a, meta_a) = (read("agent.safetensors"), read("meta.json"));
    let updates_a = Checkpoint::load(dir.path())
        .expect("A")
        .meta
        .counters
        .updates;
    train::run(&cfg, &point, dir.path(), Start::Resume, &mut Silent).expect("save B");
    let (tensors_b, meta_b) = (read("agent.safetensors"), read("meta.json"));
    let write = |f: &str, bytes: &[u8]| std::fs::write(ck.join(f), bytes).expect(f);
    // Save B cut before its meta.json: B's tensors, A's meta.json, A's set aside.
    write("meta.json", &meta_a);
    write("agent.previous.safetensors", &tensors_a);
    // The next save starts by setting tensors aside; the pair left must still be A's.
    train::state::set_aside_last_complete_tensors(dir.path()).expect("set aside");
    assert_eq!(read("agent.previous.safetensors"), tensors_a);
    assert!(!ck.join("agent.safetensors").exists());
    let loaded = Checkpoint::load(dir.path()).expect("A's pair survives a second cut");
    assert_eq!(loaded.meta.counters.updates, updates_a);
    // Save B cut after its meta.json: then B's own tensors are the pair to keep.
    write("meta.json", &meta_b);
    write("agent.safetensors", &tensors_b);
    write("agent.previous.safetensors", &tensors_a);
    train::state::set_aside_last_complete_tensors(dir.path()).expect("set aside");
    assert_eq!(read("agent.previous.safetensors"), tensors_b);
    assert!(!ck.join("agent.safetensors").exists());
    Checkpoint::load(dir.path()).expect("B's pair");
    // A cut that left agent.safetensors unreadable: the set-aside pair still loads, and
    // the next save keeps it rather than setting the damaged file aside over it.
    write("meta.json", &meta_a);
    write("agent.previous.safetensors", &tensors_a);
    write("agent.safetensors", &tensors_b[..tensors_b.len() / 3]);
    let loaded = Checkpoint::load(dir.path()).expect("the set-aside pair");
    assert_eq!(loaded.meta.counters.updates, updates_a);
    train::state::set_aside_last_complete_tensors(dir.path()).expect("set aside");
    assert_eq!(read("agent.previous.safetensors"), tensors_a);
}

/// Panics, standing in for a kill, at the first progress report after the periodic
/// checkpoint at `checkpoint` episodes was written.
struct KillAfterCheckpoint {
    checkpoint: u64,
    reports: u32,
}
impl Observer for KillAfterCheckpoint {
    fn on_progress(&mut self, p: &Progress) {
        // The report of the step that crosses the mark comes before its checkpoint.
        if p.counters.episodes >= self.checkpoint {
            self.reports += 1;
            assert!(self.reports < 2, "killed after the checkpoint");
        }
    }
}

#[test]
fn a_kill_after_a_checkpoint_does_not_lose_the_background_evaluation_s_row() {
    let mut cfg = config(9, 60);
    cfg.agent.hidden = vec![32, 32];
    cfg.train.final_eval_episodes = 5;
    assert!(cfg.train.background_eval);
    let whole = tempfile::tempdir().expect("tmp");
    train::run(&cfg, &point, whole.path(), Start::New, &mut Silent).expect("train");
    let (killed, at) = killed_after_first_checkpoint(&cfg);
    let at = at.episodes;
    let rows = |dir: &std::path::Path| -> Vec<String> {
        metrics_without_timing(dir)
            .into_iter()
            .skip(1)
            .filter(|l| l.split(',').next().and_then(|e| e.parse::<u64>().ok()) <= Some(at))
            .collect()
    };
    // The period that ended at the checkpoint was still being evaluated: its row is not
    // in the file. It used to be lost for good.
    let before = rows(killed.path());
    let expected = rows(whole.path());
    assert_eq!(before.len() + 1, expected.len(), "{before:?} {expected:?}");
    let mut said = Messages::default();
    train::run(&cfg, &point, killed.path(), Start::Resume, &mut said).expect("resume");
    assert!(
        said.0
            .iter()
            .any(|m| m.contains(&format!("evaluation at episode {at}"))),
        "{:?}",
        said.0
    );
    // Evaluated again from the checkpoint: the same row the whole run wrote.
    assert_eq!(rows(killed.path()), expected);
}

/// Keeps every message of the run.
#[derive(Default)]
struct Messages(Vec<String>);
impl Observer for Messages {
    fn on_message(&mut self, msg: &str) {
        self.0.push(msg.to_string());
    }
}

#[test]
fn a_resumed_run_goes_on_from_its_saved_replay_buffer() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(8, 80);
    cfg.train.final_eval_episodes = 2;
    let mut stop = StopAt::at(60);
    let stopped = train::run(&cfg, &point, dir.path(), Start::New, &mut stop)
        .expect("first session")
        .counters;
    let replay = dir.path().join("checkpoint/replay.safetensors");
    let saved = std::fs::read(&replay).expect("the checkpoint holds the replay buffer");

    // A damaged file stops the resume with one line naming it and the way out.
    std::fs::write(&replay, &saved[..saved.len() / 2]).expect("truncate");
    let err = train::run(&cfg, &point, dir.path(), Start::Resume, &mut Silent)
        .expect_err("damaged replay file")
        .to_string();
    assert!(
        err.contains("replay.safetensors") && err.contains("remove the file"),
        "{err}"
    );
    assert!(!err.contains('\n'), "{err}");

    // The intact file: the buffer comes back whole (every finished episode's steps; the
    // 4 running episodes' steps were not stored) and updates go on at once, without
    // re-warming `learning_starts` transitions first.
    std::fs::write(&replay, &saved).expect("restore");
    let mut said = Messages::default();
    let resumed = train::run(&cfg, &point, dir.path(), Start::Resume, &mut said)
        .expect("resume")
        .counters;
    let restored: usize = said
        .0
        .iter()
        .find_map(|m| m.strip_prefix("replay buffer restored: "))
        .and_then(|m| m.strip_suffix(" transitions"))
        .unwrap_or_else(|| panic!("{:?}", said.0))
        .parse()
        .expect("a count");
    let steps = stopped.env_steps as usize;
    assert!(
        restored <= steps && restored + 4 * 50 >= steps,
        "{restored} of {steps}"
    );
    let gained_steps = (resumed.env_steps - stopped.env_steps) as f64;
    let gained_updates = (resumed.updates - stopped.updates) as f64;
    assert!(
        (gained_updates - cfg.train.updates_per_step * gained_steps).abs() <= 1.0,
        "{gained_updates} updates in {gained_steps} steps"
    );

    // Without the file (or with the option off) a resume re-warms, and says so.
    std::fs::remove_file(dir.path().join(files::DONE)).expect("remove done");
    std::fs::remove_file(&replay).expect("remove replay");
    let mut more = cfg.clone();
    more.train.episodes = 100;
    let mut said = Messages::default();
    let again = train::run(&more, &point, dir.path(), Start::Resume, &mut said)
        .expect("resume without the file")
        .counters;
    assert!(
        said.0
            .iter()
            .any(|m| m.starts_with("no saved replay buffer")),
        "{:?}",
        said.0
    );
    let rewarm = (more.train.learning_starts as f64 * more.train.updates_per_step) as u64;
    assert!(
        again.updates - resumed.updates + rewarm / 2
            < ((again.env_steps - resumed.env_steps) as f64 * more.train.updates_per_step) as u64,
        "{again:?}"
    );
    assert!(replay.is_file(), "the next checkpoint writes it again");
    let off = tempfile::tempdir().expect("tmp");
    let mut cfg_off = config(8, 5);
    cfg_off.train.checkpoint_replay = false;
    cfg_off.train.final_eval_episodes = 1;
    train::run(&cfg_off, &point, off.path(), Start::New, &mut Silent).expect("train");
    assert!(off.path().join("checkpoint/meta.json").is_file());
    assert!(!off.path().join("checkpoint/replay.safetensors").exists());
}

#[test]
fn a_run_with_an_averaged_actor_is_evaluated_and_reloaded_with_that_actor() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(4, 60);
    cfg.agent.actor_average_rate = 0.05;
    cfg.train.final_eval_episodes = 20;
    // The run's config names the task, so its checkpoint loads as a point-task policy.
    cfg.task.kind = brickgrasp::config::TaskKind::Point;
    let out = train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    let trained = out.final_eval.expect("final eval");
    // `eval --run` loads the run's policy from its checkpoint: the averaged actor, so it
    // repeats the final evaluation episode for episode.
    let (saved, mut policy) = train::load_policy(dir.path()).expect("load");
    assert_eq!(saved.agent.actor_average_rate, 0.05);
    let again = brickgrasp::eval::run_episodes(policy.as_mut(), &point, cfg.train.eval_seed, 0..20)
        .expect("eval");
    let csv = std::fs::read_to_string(dir.path().join(files::FINAL_EVAL_CSV)).expect("csv");
    let steps: Vec<usize> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).expect("steps").parse().expect("n"))
        .collect();
    assert_eq!(steps, again.iter().map(|o| o.steps).collect::<Vec<_>>());
    assert_eq!(trained.episodes, 20);
    // The actor and its average have parted: the same checkpoint read as a run without
    // an average (the raw actor) acts differently.
    let ck = Checkpoint::load(dir.path()).expect("checkpoint");
    let mut raw_cfg = saved.agent.clone();
    raw_cfg.actor_average_rate = 0.0;
    let dims = (ck.meta.agent.obs_dim, ck.meta.agent.act_dim);
    let mut raw = ActorPolicy::from_tensors(&ck.tensors, &raw_cfg, dims, 0).expect("raw");
    let mut averaged =
        ActorPolicy::from_tensors(&ck.tensors, &saved.agent, dims, 0).expect("averaged");
    let obs: Vec<f32> = (0..8 * dims.0).map(|i| (i as f32 * 0.37).sin()).collect();
    let a = raw.act(&obs, 8, true).expect("act");
    let m = averaged.act(&obs, 8, true).expect("act");
    let gap = a
        .iter()
        .zip(&m)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(gap > 1e-4, "largest action difference {gap}");
}

#[test]
fn a_run_saved_before_the_averaged_actor_still_loads_and_resumes_without_one() {
    // Regression: its config has no `actor_average_rate`, whose default is now on, nor the
    // `config_version` that came later; the run must load as it ran (no averaged actor in
    // its checkpoint), not ask for one.
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(6, 30);
    cfg.agent.actor_average_rate = 0.0;
    cfg.task.kind = brickgrasp::config::TaskKind::Point;
    train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    let strip = |path: std::path::PathBuf| {
        let text = std::fs::read_to_string(&path).expect("read");
        let kept: Vec<&str> = text
            .lines()
            .filter(|l| !l.contains("actor_average_rate") && !l.starts_with("config_version"))
            .collect();
        std::fs::write(&path, kept.join("\n")).expect("write");
    };
    strip(dir.path().join(files::CONFIG));
    let meta_path = dir.path().join("checkpoint").join("meta.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta_path).expect("meta")).expect("json");
    let removed = meta["config"]["agent"]
        .as_object_mut()
        .and_then(|agent| agent.remove("actor_average_rate"));
    assert!(removed.is_some(), "{meta}");
    let unversioned = meta["config"]
        .as_object_mut()
        .and_then(|config| config.remove("config_version"));
    assert!(unversioned.is_some(), "{meta}");
    std::fs::write(&meta_path, meta.to_string()).expect("write meta");
    let (saved, _) = train::load_policy(dir.path()).expect("loads without an average");
    assert_eq!(saved.agent.actor_average_rate, 0.0);
    let mut cfg2 = train::load_run_config(dir.path()).expect("config");
    assert_eq!(cfg2.agent.actor_average_rate, 0.0);
    cfg2.train.episodes = 40;
    let out = train::run(&cfg2, &point, dir.path(), Start::Resume, &mut Silent).expect("resume");
    assert!(out.completed && out.counters.episodes >= 40);
}

/// Sleeps once, past `train.checkpoint_minutes`, when `pause_at` episodes are done, and
/// panics, standing in for a kill, once `kill_at` are.
struct PauseThenKill {
    pause_at: u64,
    kill_at: u64,
    paused: bool,
}
impl Observer for PauseThenKill {
    fn on_progress(&mut self, p: &Progress) {
        if p.counters.episodes >= self.pause_at && !self.paused {
            self.paused = true;
            std::thread::sleep(std::time::Duration::from_millis(150));
        }
        assert!(p.counters.episodes < self.kill_at, "killed");
    }
}

#[test]
fn a_time_checkpoint_comes_before_the_first_episode_checkpoint_and_resumes() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(10, 60);
    cfg.train.checkpoint_every_episodes = 1000;
    // 60 ms: due at the step after the pause, and many times besides.
    cfg.train.checkpoint_minutes = 0.001;
    cfg.train.final_eval_episodes = 2;
    let mut kill = PauseThenKill {
        pause_at: 10,
        kill_at: 20,
        paused: false,
    };
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train::run(&cfg, &point, dir.path(), Start::New, &mut kill)
    }));
    assert!(run.is_err(), "the stand-in kill");
    let ck = Checkpoint::load(dir.path()).expect("a time checkpoint");
    let at = ck.meta.counters;
    assert!(at.episodes >= 10 && at.episodes < 20, "{at:?}");
    assert_eq!(
        at.next_checkpoint_episode, 1000,
        "no episode checkpoint yet"
    );
    let replay = dir.path().join("checkpoint/replay.safetensors");
    assert!(
        replay.is_file(),
        "written with it, as an episode checkpoint writes it"
    );
    assert!(!dir
        .path()
        .join("checkpoint/agent.previous.safetensors")
        .exists());
    let mut said = Messages::default();
    let out = train::run(&cfg, &point, dir.path(), Start::Resume, &mut said).expect("resume");
    assert!(out.completed && out.counters.episodes >= 60);
    assert!(out.counters.env_steps > at.env_steps);
    assert!(
        said.0
            .iter()
            .any(|m| m.starts_with("replay buffer restored")),
        "{:?}",
        said.0
    );
}

/// Records the losses of every update, and the episode count at the first progress
/// report that finds a checkpoint in `dir`.
struct LossesAndFirstCheckpoint {
    losses: Losses,
    dir: std::path::PathBuf,
    first_checkpoint: Option<u64>,
}
impl Observer for LossesAndFirstCheckpoint {
    fn on_update(&mut self, s: &UpdateStats) {
        self.losses.on_update(s);
    }
    fn on_progress(&mut self, p: &Progress) {
        if self.first_checkpoint.is_none() && dir_has_checkpoint(&self.dir) {
            self.first_checkpoint = Some(p.counters.episodes);
        }
    }
}

fn dir_has_checkpoint(dir: &std::path::Path) -> bool {
    dir.join("checkpoint/meta.json").is_file()
}

#[test]
fn time_checkpoints_leave_the_run_bitwise_the_same() {
    let mut runs = Vec::new();
    for minutes in [0.0, 1e-5] {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = config(3, 40);
        cfg.agent.hidden = vec![32, 32];
        cfg.train.checkpoint_every_episodes = 1000;
        // 0.6 ms: a checkpoint after nearly every step of the worlds.
        cfg.train.checkpoint_minutes = minutes;
        cfg.train.final_eval_episodes = 5;
        let mut obs = LossesAndFirstCheckpoint {
            losses: Losses::default(),
            dir: dir.path().to_path_buf(),
            first_checkpoint: None,
        };
        train::run(&cfg, &point, dir.path(), Start::New, &mut obs).expect("train");
        let final_eval =
            std::fs::read_to_string(dir.path().join(files::FINAL_EVAL_CSV)).expect("final eval");
        runs.push((
            obs.first_checkpoint,
            obs.losses.0,
            metrics_without_timing(dir.path()),
            final_eval,
        ));
    }
    let (without, with) = (&runs[0], &runs[1]);
    assert_eq!(without.0, None, "no checkpoint before the end");
    assert!(with.0.is_some_and(|e| e < 40), "{:?}", with.0);
    assert!(without.1.len() > 100, "{} updates", without.1.len());
    assert_eq!(without.1, with.1, "the updates");
    assert_eq!(without.2, with.2, "metrics.csv");
    assert_eq!(without.3, with.3, "final_eval.csv");
}

/// A metrics.csv row (timing aside) as its episode and fields.
fn metric_rows(dir: &std::path::Path) -> Vec<(u64, Vec<String>)> {
    metrics_without_timing(dir)
        .into_iter()
        .skip(1)
        .map(|l| {
            let f: Vec<String> = l.split(',').map(str::to_string).collect();
            (f[0].parse().expect("episode"), f)
        })
        .collect()
}

/// A run of `cfg` on the point task killed (a panic standing in) right after its first
/// episode checkpoint: its folder and the counters that checkpoint saved.
fn killed_after_first_checkpoint(cfg: &Config) -> (tempfile::TempDir, brickgrasp::train::Counters) {
    let killed = tempfile::tempdir().expect("tmp");
    let mut kill = KillAfterCheckpoint {
        checkpoint: cfg.train.checkpoint_every_episodes,
        reports: 0,
    };
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train::run(cfg, &point, killed.path(), Start::New, &mut kill)
    }));
    assert!(run.is_err(), "the stand-in kill");
    let at = Checkpoint::load(killed.path())
        .expect("checkpoint")
        .meta
        .counters;
    (killed, at)
}

#[test]
fn a_run_resumed_from_a_checkpoint_matches_the_uninterrupted_one_up_to_it_and_how_far_after() {
    let mut cfg = config(6, 150);
    cfg.train.final_eval_episodes = 100;
    let whole = tempfile::tempdir().expect("tmp");
    let uninterrupted =
        train::run(&cfg, &point, whole.path(), Start::New, &mut Silent).expect("train");
    let (killed, at) = killed_after_first_checkpoint(&cfg);
    let resumed =
        train::run(&cfg, &point, killed.path(), Start::Resume, &mut Silent).expect("resume");
    let (a, b) = (metric_rows(whole.path()), metric_rows(killed.path()));
    assert_eq!(a.len(), b.len(), "{a:?} {b:?}");
    let (before, after): (Vec<_>, Vec<_>) = a.iter().zip(&b).partition(|(x, _)| x.0 <= at.episodes);
    // Up to the checkpoint the two runs are one.
    for (x, y) in &before {
        assert_eq!(x, y);
    }
    // After it they part: the resumed worlds start new episodes, re-seeded from the step
    // counter, and the steps of the episodes cut off were never stored.
    let column = metrics_without_timing(whole.path())[0]
        .split(',')
        .position(|c| c == "eval/success_rate")
        .expect("eval/success_rate");
    let eval_success = |r: &(u64, Vec<String>)| -> f64 { r.1[column].parse().expect("a rate") };
    for (x, y) in &after {
        eprintln!(
            "episode {}: eval success {} uninterrupted, {} resumed; rows {}",
            x.0,
            eval_success(x),
            eval_success(y),
            if x == y { "equal" } else { "differ" }
        );
    }
    let (u, r) = (
        uninterrupted
            .final_eval
            .as_ref()
            .expect("final")
            .success_rate,
        resumed.final_eval.as_ref().expect("final").success_rate,
    );
    eprintln!(
        "checkpoint at {} episodes; final success {u} uninterrupted, {r} resumed; env steps {} vs {}, updates {} vs {}",
        at.episodes,
        uninterrupted.counters.env_steps,
        resumed.counters.env_steps,
        uninterrupted.counters.updates,
        resumed.counters.updates
    );
    // Measured on the development machine: final success 1.0 resumed against 0.98; 3788
    // env steps resumed against 3832, 1594 updates against 1616, and periodic evaluations
    // 0.6 / 1.0 / 1.0 / 1.0 against 0.9 / 0.9 / 1.0 / 1.0.
    assert!((u - r).abs() <= 0.1, "final success {u} vs {r}");
    let steps = |o: &train::Outcome| o.counters.env_steps as f64;
    assert!(
        (steps(&uninterrupted) - steps(&resumed)).abs() <= 0.05 * steps(&uninterrupted),
        "{:?} vs {:?}",
        uninterrupted.counters,
        resumed.counters
    );
}

#[test]
fn a_checkpoint_inside_an_evaluation_period_carries_its_sums_to_the_resumed_run() {
    // A resume used to start the period over, so the row of the period a checkpoint fell
    // in (time checkpoints and Ctrl-C fall anywhere) lost the episodes before the stop.
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(11, 100);
    cfg.train.final_eval_episodes = 1;
    train::run(&cfg, &point, dir.path(), Start::New, &mut StopAt::at(60)).expect("first");
    let meta = Checkpoint::load(dir.path()).expect("checkpoint").meta;
    let period = meta.resume.period.clone().expect("the period's sums");
    let (last_row, _) = metric_rows(dir.path()).pop().expect("a row");
    assert_eq!(period.episodes, meta.counters.episodes - last_row);
    assert!(period.episodes > 0 && period.updates > 0, "{period:?}");
    // Stopped again at once, the resumed run saves the same sums: carried on, not begun anew.
    train::run(&cfg, &point, dir.path(), Start::Resume, &mut StopAt::at(0)).expect("second");
    let again = Checkpoint::load(dir.path())
        .expect("checkpoint")
        .meta
        .resume
        .period
        .expect("the period's sums");
    let counts = |p: &train::Period| (p.episodes, p.successes, p.updates, p.start_steps);
    assert_eq!(counts(&again), counts(&period));
    let sums = |p: &train::Period| [p.return_sum, p.length_sum, p.actor_loss_sum, p.start_wall];
    for (a, b) in sums(&again).iter().zip(sums(&period)) {
        // As read back from meta.json's decimal text.
        assert!(
            (a - b).abs() <= 1e-12 * b.abs().max(1.0),
            "{again:?} vs {period:?}"
        );
    }
}

#[test]
fn a_frozen_normaliser_keeps_its_starting_statistics() {
    let run = |freeze: bool| {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = config(1, 30);
        cfg.train.freeze_normalizer = freeze;
        train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
        Checkpoint::load(dir.path())
            .expect("checkpoint")
            .normalizer()
            .expect("normaliser")
    };
    let (frozen, updated) = (run(true), run(false));
    assert!(frozen.mean.iter().all(|m| *m == 0.0), "{:?}", frozen.mean);
    assert!(frozen.var.iter().all(|v| *v == 1.0), "{:?}", frozen.var);
    // Without the key the same run folds its observations in.
    assert!(updated.mean.iter().any(|m| *m != 0.0), "{:?}", updated.mean);
}
