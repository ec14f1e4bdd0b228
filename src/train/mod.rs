//! The training loop, generic over any [`Env`]: collect from a [`VecEnv`] -> store in
//! replay -> SAC updates -> evaluate every `eval_every_episodes` -> log `metrics.csv` ->
//! checkpoint; resume; final held-out evaluation. The caller supplies the env factory
//! and an [`Observer`] (the command line draws its progress bar from it).
//!
//! Seeds: training world `i` is `make_env(seed::derive(cfg.seed, "world", i))`; after a
//! resume the worlds are re-seeded from that seed and the step counter (so they do not
//! replay the targets of the first session). Periodic evaluations run episodes
//! `0..eval_episodes` of a validation set (`eval::run_episodes` with seed
//! `seed::derive(train.eval_seed, "validation", 0)`); the final evaluation runs episodes
//! `0..final_eval_episodes` of the held-out set `train.eval_seed` that `eval` and `render`
//! use too.
//!
//! Checkpoints: every `train.checkpoint_every_episodes` episodes and every
//! `train.checkpoint_minutes` of wall time, whichever is due; the clock only decides when
//! the state is written (a save reads it, never changes it), so the run is the same.
//!
//! Resume: the checkpoint holds networks, targets, optimisers, temperature, normaliser,
//! counters, the agent's RNG and the sums of the evaluation period under way, and
//! (`train.checkpoint_replay`, on by default) the
//! replay buffer's stored transitions, so updates go on at once from the same data.
//! Without that file (or with one from another save) a resumed run re-warms an empty
//! buffer with `learning_starts` transitions collected by the current (stochastic)
//! policy before updates continue. Either way the worlds start new episodes (the steps
//! of the episodes that were running are not stored), so a resumed run is not bitwise
//! identical to an uninterrupted one; each new episode carries on the count of the one
//! its world was playing (`ResumeState::episode_steps`) and is cut where that one would
//! have timed out, so an episode budget ends at the same env steps where episodes time
//! out.
//!
//! Threads: worlds step on `env.threads` workers. Candle's CPU matmul (gemm) and
//! element-wise kernels read `RAYON_NUM_THREADS` / `CANDLE_NUM_THREADS` (the element-wise
//! pool only once, at its first use); the command line sets both from
//! `train.update_threads` before any tensor work, which a library cannot do safely.
//! Same seed + config + thread counts gives an identical run.

pub mod budget;
pub mod handover;
pub mod metrics;
pub mod state;

pub use crate::run_dir::{milestones, Done, Metric, MetricsRow, Milestone, MILESTONES};
pub use budget::Budget;
pub use metrics::MetricsLog;
pub use state::{load_policy, Checkpoint, Counters, Meta, Period, ResumeState, SuccessWindow};

use crate::agent::replay::{Acted, Restored};
use crate::agent::{ActorPolicy, Normalizer, ReplayBuffer, Sac, UpdateStats};
use crate::config::Config;
use crate::env::VecEnv;
use crate::error::{Error, Result};
use crate::eval::{self, EvalSummary};
use crate::fsutil::write_atomic;
use crate::run_dir;
use crate::seed;
use crate::task::Task;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The learning rate at budget fraction `progress`: linear from `lr_start` to `lr_end`.
pub fn learning_rate(cfg: &Config, progress: f64) -> f64 {
    let a = &cfg.agent;
    a.lr_start + (a.lr_end - a.lr_start) * progress.clamp(0.0, 1.0)
}

/// Where training stands, reported after every environment step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Progress {
    pub counters: Counters,
    /// Budget fraction done, 0..1.
    pub fraction: f64,
    /// Environment steps per second in this session.
    pub sps: f64,
    /// Success rate of the last 100 finished training episodes.
    pub recent_success: Option<f64>,
    /// Success rate of the latest periodic evaluation.
    pub eval_success: Option<f64>,
}

/// Hooks of the training loop. Every method has a no-op default.
pub trait Observer {
    /// After every environment step of all worlds.
    fn on_progress(&mut self, _p: &Progress) {}
    /// After every evaluation period (the row just written to `metrics.csv`).
    fn on_eval(&mut self, _row: &MetricsRow) {}
    /// After every gradient update.
    fn on_update(&mut self, _stats: &UpdateStats) {}
    /// A phase change worth showing ("final evaluation", "checkpoint written", ...).
    fn on_message(&mut self, _msg: &str) {}
    /// Polled after every environment step: `true` writes a checkpoint and returns.
    fn stop_requested(&mut self) -> bool {
        false
    }
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}

/// Start a new run or continue one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    New,
    Resume,
}

/// Seconds spent in each phase of this session.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Steps of the worlds without updates (the warm-up).
    pub collect_s: f64,
    /// Steps of the worlds with their gradient updates (overlapped with
    /// `train.overlap`), batch sampling included.
    pub update_s: f64,
    /// Periodic and final evaluations.
    pub eval_s: f64,
}

/// How a call to [`run`] ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The budget was used up and the final evaluation written (else: stopped early).
    pub completed: bool,
    pub counters: Counters,
    pub final_eval: Option<EvalSummary>,
    pub timing: Timing,
    pub run_dir: PathBuf,
    /// First crossings of the success milestones so far (resumed sessions included).
    pub milestones: Vec<Milestone>,
}

/// Read the resolved config a run folder was trained with.
pub fn load_run_config(run_dir: &Path) -> Result<Config> {
    let p = run_dir.join(run_dir::CONFIG);
    if !p.is_file() {
        return Err(Error::Run {
            path: run_dir.to_path_buf(),
            reason: format!("no {} (not a training run folder?)", run_dir::CONFIG),
        });
    }
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io("read config", &p, e))?;
    Config::from_saved_toml(&text, &p.display().to_string())
}

fn mean(sum: f64, n: u64) -> Option<f64> {
    (n > 0).then(|| sum / n as f64)
}

/// Everything the loop mutates, so that each phase is a short method.
struct Trainer<'a, E: Task> {
    /// The task's scripted reference, acting in the first `train.demo_worlds` worlds
    /// while `demonstrating` says so.
    demonstrator: Option<Box<dyn crate::policy::Policy>>,
    /// The task's scripted reference labelling every world's observation for the
    /// replay buffer (`agent.teacher_weight`).
    teacher: Option<Box<dyn crate::policy::Policy>>,
    cfg: Config,
    make_env: &'a dyn Fn(u64) -> Result<E>,
    run_dir: PathBuf,
    /// Held while this trainer writes to `run_dir` ([`run_dir::LOCK`]).
    _run_lock: crate::fsutil::Lock,
    worlds: VecEnv<E>,
    /// A world of its own whose goal functions relabel replayed transitions (HER), so
    /// relabelling never waits for the worlds being stepped.
    goal_env: Option<E>,
    sac: Sac,
    norm: Normalizer,
    replay: ReplayBuffer,
    counters: Counters,
    metrics: MetricsLog,
    period: Period,
    /// The success windows and the pending row a resume needs (saved in `meta.json`).
    resume_state: ResumeState,
    eval_success: Option<f64>,
    session_start: Instant,
    /// When this session last wrote a checkpoint (its start before the first): the
    /// clock of `train.checkpoint_minutes`, kept out of the counters so that it never
    /// reaches what the run computes.
    last_checkpoint: Instant,
    wall_base: f64,
    steps_at_start: u64,
    timing: Timing,
    /// Normalised observations for the actor.
    obs_buf: Vec<f32>,
    /// A periodic evaluation running on its own thread (`train.background_eval`).
    pending_eval: Option<PendingEval>,
    /// What a resume did with the saved replay buffer, told once training starts.
    replay_note: Option<String>,
    /// A resume's checkpoint recorded a periodic evaluation whose row never reached
    /// `metrics.csv`: run it before training goes on.
    lost_eval_row: Option<MetricsRow>,
}

/// A periodic evaluation of a snapshot of the policy, running while training goes on,
/// and the metrics row it completes.
struct PendingEval {
    handle: std::thread::JoinHandle<Result<Vec<eval::EpisodeOutcome>>>,
    row: MetricsRow,
    /// Environment steps when the snapshot was taken.
    env_steps: u64,
}

/// Train (or continue training) in `run_dir`. See the module docs for seeds, resume
/// and threads. On `Start::Resume`, `cfg` must agree with the checkpoint on `seed` and
/// `[agent]`; the budget (`[train]`) and thread counts may differ.
pub fn run<E: Task + 'static>(
    cfg: &Config,
    make_env: &dyn Fn(u64) -> Result<E>,
    run_dir: &Path,
    start: Start,
    observer: &mut dyn Observer,
) -> Result<Outcome> {
    cfg.validate()?;
    // Unset relabelling takes the task's default; the saved config names what was used.
    let resolved;
    let cfg = match cfg.agent.her_k {
        Some(_) => cfg,
        None => {
            let goal_dim = make_env(seed::derive(cfg.seed, "relabel", 0))?.goal_dim();
            let mut c = cfg.clone();
            c.agent.her_k = Some(cfg.agent.her_k_for(goal_dim));
            resolved = c;
            &resolved
        }
    };
    let mut t = Trainer::open(cfg, make_env, run_dir, start)?;
    t.train(observer)
}

/// Load the replay buffer saved with the checkpoint of `counters` into `replay`, and say
/// what happened. A missing file or one from another save leaves the buffer empty (the
/// run re-warms it); a damaged one is an error naming it.
fn restore_replay(replay: &mut ReplayBuffer, run_dir: &Path, counters: Counters) -> Result<String> {
    let path = run_dir::checkpoint_replay(run_dir);
    if !path.is_file() {
        return Ok(format!(
            "no saved replay buffer ({}): re-warming an empty one",
            path.display()
        ));
    }
    let restored = replay
        .restore(&path, &counters.stamp())
        .map_err(|e| match e {
            Error::Checkpoint { path, reason } => Error::Checkpoint {
                path,
                reason: format!("{reason}; remove the file to resume with an empty buffer"),
            },
            other => other,
        })?;
    Ok(match restored {
        Restored::Loaded(n) => format!("replay buffer restored: {n} transitions"),
        Restored::OtherSave(why) => format!(
            "the saved replay buffer belongs to another checkpoint ({why}): re-warming an empty one"
        ),
    })
}

/// Start `sac` and `norm` from the agent of the run folder `from` (`train.init_from`),
/// and say what was loaded.
fn init_from(cfg: &Config, from: &Path, sac: &mut Sac, norm: &mut Normalizer) -> Result<String> {
    let refuse =
        |reason: String| Error::config("train.init_from", format!("{}: {reason}", from.display()));
    if !from.is_dir() {
        return Err(refuse("no such run folder".into()));
    }
    let ck = Checkpoint::load(from)?;
    let source = &ck.meta.config;
    if !crate::task::builds_on(source.task.kind, cfg.task.kind) {
        return Err(refuse(format!(
            "its agent learnt the {} task, which the {} task does not build on",
            source.task.kind.name(),
            cfg.task.kind.name()
        )));
    }
    if source.robot != cfg.robot {
        return Err(refuse(
            "its agent was trained on another robot ([robot] differs)".into(),
        ));
    }
    if source.task.observation != cfg.task.observation {
        return Err(refuse(format!(
            "its agent observes the {:?} layout, this task the {:?} one",
            source.task.observation, cfg.task.observation
        )));
    }
    let dims = crate::agent::transfer::SourceDims {
        obs: ck.meta.agent.obs_dim,
        act: ck.meta.agent.act_dim,
    };
    crate::agent::transfer::embed(sac, norm, &ck.tensors, dims)?;
    sac.log_alpha = crate::agent::transfer::log_alpha(&ck.tensors)?;
    Ok(format!(
        "started from the agent of {} ({} task, {} episodes, {} env steps): observation {} -> {}, action {} -> {}",
        from.display(),
        source.task.kind.name(),
        ck.meta.counters.episodes,
        ck.meta.counters.env_steps,
        dims.obs,
        sac.obs_dim,
        dims.act,
        sac.act_dim
    ))
}

/// Lock the run folder `run_dir` (which exists) for this training, or say who has it.
fn lock_run(run_dir: &Path) -> Result<crate::fsutil::Lock> {
    let busy = || Error::Run {
        path: run_dir.to_path_buf(),
        reason: format!(
            "another training writes to this folder (it holds {}): wait for it, or stop it",
            run_dir::LOCK
        ),
    };
    crate::fsutil::lock_or_else(&run_dir.join(run_dir::LOCK), busy)
}

/// The checkpoint a `start` resumes from (`None` for a new run), refused where resuming
/// would change the run: another seed or agent, another problem, or a run already
/// trained to its budget. A new run is refused where the folder already holds one.
fn checkpoint_to_resume(cfg: &Config, run_dir: &Path, start: Start) -> Result<Option<Checkpoint>> {
    let run_err = |reason: String| Error::Run {
        path: run_dir.to_path_buf(),
        reason,
    };
    match start {
        Start::New => {
            // A folder without a checkpoint cannot be resumed: starting over is safe.
            // `meta.json` is written last, so without it there is none (a first save cut
            // by a kill leaves only tensors or temporary files in `checkpoint/`).
            if run_dir::checkpoint_meta(run_dir).exists() {
                return Err(run_err(
                    "already holds a run: resume it (--resume) or choose another --out".into(),
                ));
            }
            Ok(None)
        }
        Start::Resume => {
            let ck = Checkpoint::load(run_dir)?;
            let stored = &ck.meta.config;
            if stored.seed != cfg.seed || stored.agent.resolved() != cfg.agent {
                return Err(run_err(
                    "the seed or [agent] section differs from the checkpoint's; a resumed run keeps them".into(),
                ));
            }
            // An edited config.toml would change the task halfway through the run.
            if let Some((key, now, saved)) = cfg.problem_difference(stored) {
                return Err(run_err(format!(
                    "`{key}` is {now} here but {saved} in the checkpoint: a resumed run keeps its task, physics and perception (change [train], the worlds or threads instead)"
                )));
            }
            // A run stopped after its budget but before `done.json` (killed during
            // the final evaluation) resumes straight into that evaluation.
            let done = run_dir::RunState::of(run_dir) == run_dir::RunState::Done;
            if done && ck.meta.counters.finished(&cfg.train) {
                return Err(run_err(format!(
                    "already trained to its budget ({} episodes, {} steps, {:.1} min); raise --episodes or --steps (or --minutes) to continue",
                    ck.meta.counters.episodes,
                    ck.meta.counters.env_steps,
                    ck.meta.counters.wall_time_s / 60.0
                )));
            }
            Ok(Some(ck))
        }
    }
}

/// An empty replay buffer for the task's goal length `goal_dim`: with hindsight
/// relabelling where the config asks for it (which needs goals).
fn new_replay(
    cfg: &Config,
    goal_dim: usize,
    obs_dim: usize,
    act_dim: usize,
) -> Result<ReplayBuffer> {
    let a = &cfg.agent;
    match (a.her_k_for(goal_dim), goal_dim) {
        (0, _) => ReplayBuffer::new(a.buffer_size, obs_dim, act_dim),
        (_, 0) => return Err(Error::config(
            "agent.her_k",
            "hindsight relabelling (on by default) needs a goal-conditioned task; this one has no goals: set agent.her_k = 0",
        )),
        (k, g) => ReplayBuffer::with_hindsight(a.buffer_size, obs_dim, act_dim, g, k),
    }
    .with_n_step(a.n_step, a.gamma)
    .map(|rb| if a.teacher_weight > 0.0 { rb.with_teacher() } else { rb })
}

/// The agent, its normaliser and the counters: fresh, restored from the checkpoint `ck`,
/// or (a new run with `train.init_from`) started from another run's agent, which the
/// returned note describes.
fn open_agent(
    cfg: &Config,
    ck: Option<&Checkpoint>,
    obs_dim: usize,
    act_dim: usize,
) -> Result<(Sac, Normalizer, Counters, Option<String>)> {
    let a = &cfg.agent;
    let (mut sac, mut norm, counters) = match ck {
        None => (
            Sac::new(a, obs_dim, act_dim, cfg.seed)?,
            Normalizer::new(obs_dim, a.normalize_obs.then_some(a.obs_clip)),
            Counters::start(&cfg.train),
        ),
        Some(ck) => {
            let mut sac = Sac::new(a, obs_dim, act_dim, cfg.seed)?;
            ck.restore_agent(&mut sac)?;
            (sac, ck.normalizer()?, ck.meta.counters)
        }
    };
    if cfg.train.init_from.is_some() {
        sac.hold_actor_until = cfg.train.init_critic_updates;
    }
    let init_note = match (ck, &cfg.train.init_from) {
        (None, Some(from)) => Some(init_from(cfg, from, &mut sac, &mut norm)?),
        _ => None,
    };
    Ok((sac, norm, counters, init_note))
}

/// Create and lock `run_dir` (unless `run_lock` already holds it), write the config the
/// run trains with, and remove a `done.json` the run is about to outdate.
fn claim_folder(
    cfg: &Config,
    run_dir: &Path,
    run_lock: Option<crate::fsutil::Lock>,
) -> Result<crate::fsutil::Lock> {
    std::fs::create_dir_all(run_dir).map_err(|e| Error::io("create folder", run_dir, e))?;
    let run_lock = match run_lock {
        Some(lock) => lock,
        None => lock_run(run_dir)?,
    };
    // The lock is ours: any temporary file left in the folder is a killed session's.
    for dir in [run_dir.to_path_buf(), run_dir::checkpoint_dir(run_dir)] {
        crate::fsutil::remove_stale_temporaries(&dir)?;
    }
    write_atomic(&run_dir.join(run_dir::CONFIG), cfg.to_toml()?.as_bytes())?;
    let done = run_dir.join(run_dir::DONE);
    if done.exists() {
        std::fs::remove_file(&done).map_err(|e| Error::io("remove", &done, e))?;
    }
    Ok(run_lock)
}

/// The periodic evaluation a resume's checkpoint recorded as pending whose row is not in
/// `metrics` (it was lost with the stop), to run again before training goes on.
fn lost_eval_row(
    run_dir: &Path,
    resume_state: &ResumeState,
    metrics: &MetricsLog,
) -> Result<Option<MetricsRow>> {
    let Some(line) = resume_state.pending_eval_row.as_deref() else {
        return Ok(None);
    };
    let row = MetricsRow::from_csv(line).ok_or_else(|| Error::Checkpoint {
        path: run_dir::checkpoint_meta(run_dir),
        reason: format!("pending_eval_row `{line}` is not a metrics.csv row"),
    })?;
    let written = metrics.history().iter().any(|r| r.episode == row.episode);
    Ok((!written).then_some(row))
}

/// The task's scripted reference for the first `train.demo_worlds` worlds, if any; the
/// actor keeps at least one world of its own.
fn demonstrator(cfg: &Config) -> Result<Option<Box<dyn crate::policy::Policy>>> {
    match cfg.train.demo_worlds {
        0 => Ok(None),
        k if k >= cfg.env.worlds => Err(Error::config(
            "train.demo_worlds",
            format!(
                "{k} must be fewer than env.worlds ({}): the actor needs worlds of its own",
                cfg.env.worlds
            ),
        )),
        _ => Ok(Some(crate::task::reference_policy(cfg)?)),
    }
}

impl<'a, E: Task + 'static> Trainer<'a, E> {
    /// Open `run_dir` for a training from `start`: check a resume against its checkpoint,
    /// build the worlds, the replay buffer and the agent (restored where the run is
    /// resumed), and only then claim the folder.
    fn open(
        cfg: &Config,
        make_env: &'a dyn Fn(u64) -> Result<E>,
        run_dir: &Path,
        start: Start,
    ) -> Result<Self> {
        let mut cfg = cfg.clone();
        cfg.agent = cfg.agent.resolved();
        // A folder that exists is locked before anything in it is read: a checkpoint read
        // while another training writes the next one would be resumed from and overwritten.
        let run_lock = if run_dir.is_dir() {
            Some(lock_run(run_dir)?)
        } else {
            None
        };
        let ck = checkpoint_to_resume(&cfg, run_dir, start)?;
        let worlds = Self::open_worlds(&cfg, make_env, ck.as_ref().map(|c| c.meta.counters))?;
        let mut replay = new_replay(&cfg, worlds.goal_dim(), worlds.obs_dim(), worlds.act_dim())?;
        let replay_note = match &ck {
            // A run that only has its final evaluation left needs no data.
            Some(ck) if cfg.train.checkpoint_replay && !ck.meta.counters.finished(&cfg.train) => {
                Some(restore_replay(&mut replay, run_dir, ck.meta.counters)?)
            }
            _ => None,
        };
        let (sac, norm, counters, init_note) =
            open_agent(&cfg, ck.as_ref(), worlds.obs_dim(), worlds.act_dim())?;
        // Everything is checked; only now touch the folder.
        let run_lock = claim_folder(&cfg, run_dir, run_lock)?;
        let metrics_path = run_dir.join(run_dir::METRICS);
        let metrics = match &ck {
            None => MetricsLog::create(&metrics_path)?,
            Some(_) => MetricsLog::resume(&metrics_path, counters.episodes)?,
        };
        let metrics = if cfg.train.tensorboard {
            metrics.with_tensorboard(run_dir)?
        } else {
            metrics
        };
        let resume_state = ck
            .as_ref()
            .map(|c| c.meta.resume.clone())
            .unwrap_or_default();
        let lost_eval_row = lost_eval_row(run_dir, &resume_state, &metrics)?;
        let goal_env = match cfg.agent.her_k_for(worlds.goal_dim()) {
            0 => None,
            _ => Some(make_env(seed::derive(cfg.seed, "relabel", 0))?),
        };
        let demonstrator = demonstrator(&cfg)?;
        let teacher = match cfg.agent.teacher_weight {
            w if w > 0.0 => Some(crate::task::reference_policy(&cfg).map_err(|e| {
                Error::config(
                    "agent.teacher_weight",
                    format!("{w} needs a task with a scripted reference to label its states ({e})"),
                )
            })?),
            _ => None,
        };
        let mut t = Trainer {
            demonstrator,
            teacher,
            goal_env,
            make_env,
            run_dir: run_dir.to_path_buf(),
            _run_lock: run_lock,
            replay,
            worlds,
            sac,
            norm,
            // A checkpoint inside a period carries its sums on, so that period's row
            // still covers the episodes before the stop.
            period: resume_state.period.clone().unwrap_or(Period {
                start_wall: counters.wall_time_s,
                start_steps: counters.env_steps,
                ..Period::default()
            }),
            wall_base: counters.wall_time_s,
            steps_at_start: counters.env_steps,
            counters,
            metrics,
            resume_state,
            eval_success: None,
            session_start: Instant::now(),
            last_checkpoint: Instant::now(),
            timing: Timing::default(),
            obs_buf: Vec::new(),
            pending_eval: None,
            replay_note: replay_note.or(init_note),
            lost_eval_row,
            cfg,
        };
        if t.cfg.train.curriculum.levels > 0 {
            t.apply_curriculum_level();
        }
        if t.cfg.train.demo_handover_steps > 0 && t.resume_state.handover_at.is_empty() {
            t.resume_state.handover_at = handover::first_handovers(&t.cfg);
        }
        Ok(t)
    }

    /// The training worlds; a resumed run (at `resumed_at`) re-seeds them from the step
    /// counter, so they do not replay the first session's targets.
    fn open_worlds(
        cfg: &Config,
        make_env: &dyn Fn(u64) -> Result<E>,
        resumed_at: Option<Counters>,
    ) -> Result<VecEnv<E>> {
        let envs = (0..cfg.env.worlds as u64)
            .map(|i| {
                let s = seed::derive(cfg.seed, seed::stream::WORLD, i);
                make_env(match resumed_at {
                    None => s,
                    Some(c) => seed::derive(s, "resume", c.env_steps),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        VecEnv::new(envs, cfg.env.threads)
    }

    /// The success threshold of the current curriculum level, (mm, deg).
    fn curriculum_threshold(&self) -> (f64, f64) {
        let task = &self.cfg.task;
        self.cfg.train.curriculum.threshold(
            self.counters.curriculum_level,
            (task.success_distance_mm, task.success_rotation_deg),
        )
    }

    /// Give the training worlds (and the relabelling world) the current level's threshold.
    fn apply_curriculum_level(&mut self) {
        let (d, r) = self.curriculum_threshold();
        self.worlds.set_success_threshold(d, r);
        if let Some(env) = self.goal_env.as_mut() {
            env.set_success_threshold(d, r);
        }
    }

    /// Move to the next curriculum level once the last 100 training episodes at this one
    /// reached `promote_at`.
    fn advance_curriculum(&mut self, observer: &mut dyn Observer) {
        let (levels, promote_at) = {
            let c = &self.cfg.train.curriculum;
            (c.levels, c.promote_at)
        };
        let window = &self.resume_state.level_successes;
        if levels == 0 || self.counters.curriculum_level >= levels || !window.is_full() {
            return;
        }
        if window.rate().unwrap_or(0.0) < promote_at {
            return;
        }
        self.counters.curriculum_level += 1;
        self.resume_state.level_successes.clear();
        self.apply_curriculum_level();
        let (d, r) = self.curriculum_threshold();
        observer.on_message(&format!(
            "curriculum level {}/{} at {} env steps: success within {d:.1} mm and {r:.1} deg",
            self.counters.curriculum_level, levels, self.counters.env_steps
        ));
    }

    fn wall(&self) -> f64 {
        self.wall_base + self.session_start.elapsed().as_secs_f64()
    }

    /// Whether a periodic checkpoint is due: the episode period
    /// (`train.checkpoint_every_episodes`, whose next mark this moves on) or the wall-clock
    /// one (`train.checkpoint_minutes`). Either way the checkpoint only reads the state.
    fn checkpoint_due(&mut self) -> bool {
        let episodes_due = self.counters.episodes >= self.counters.next_checkpoint_episode;
        if episodes_due {
            let every = self.cfg.train.checkpoint_every_episodes;
            while self.counters.next_checkpoint_episode <= self.counters.episodes {
                self.counters.next_checkpoint_episode += every;
            }
        }
        let minutes = self.cfg.train.checkpoint_minutes;
        let time_due =
            minutes > 0.0 && self.last_checkpoint.elapsed().as_secs_f64() >= minutes * 60.0;
        episodes_due || time_due
    }

    fn save(&mut self, observer: &mut dyn Observer) -> Result<()> {
        // A periodic evaluation still running: one started at this very step evaluates
        // the agent being saved, so the checkpoint records its row and a resume after a
        // kill runs it again. One started earlier evaluated an older agent: wait for it.
        if self
            .pending_eval
            .as_ref()
            .is_some_and(|p| p.env_steps != self.counters.env_steps)
        {
            self.finish_pending_eval(observer)?;
        }
        self.resume_state.pending_eval_row = self.pending_eval.as_ref().map(|p| p.row.to_csv());
        self.resume_state.period = Some(self.period.clone());
        self.resume_state.episode_steps = self.worlds.episode_lengths();
        self.counters.wall_time_s = self.wall();
        state::save(
            &self.run_dir,
            &self.sac,
            &self.norm,
            &self.cfg,
            self.counters,
            &self.resume_state,
        )?;
        // Written last: if it is cut off, the agent's checkpoint stands and a resume
        // sees the older replay file's stamp and re-warms instead.
        if self.cfg.train.checkpoint_replay {
            self.replay.save(
                &run_dir::checkpoint_replay(&self.run_dir),
                &self.counters.stamp(),
            )?;
        }
        // From the end of the save: a slow save does not eat the next period.
        self.last_checkpoint = Instant::now();
        Ok(())
    }

    fn outcome(&self, completed: bool, final_eval: Option<EvalSummary>) -> Outcome {
        Outcome {
            completed,
            counters: self.counters,
            final_eval,
            timing: self.timing,
            run_dir: self.run_dir.clone(),
            milestones: milestones(self.metrics.history()),
        }
    }

    fn train(&mut self, observer: &mut dyn Observer) -> Result<Outcome> {
        if let Some(note) = self.replay_note.take() {
            observer.on_message(&note);
        }
        if let Some(row) = self.lost_eval_row.take() {
            observer.on_message(&format!(
                "the periodic evaluation at episode {} was cut off with the last session: running it again",
                row.episode
            ));
            self.evaluate_row(row, false, observer)?;
        }
        // A resumed run already at its budget only has its final evaluation left: the
        // worlds are not reset, so the normaliser stays as it was saved, and the
        // checkpoint is not written again (its replay buffer was not restored).
        let trains = !self.counters.finished(&self.cfg.train);
        if trains {
            let obs = self.worlds.reset().to_vec();
            if !self.cfg.train.freeze_normalizer {
                self.norm.update(&obs)?;
            }
            // The episodes running at the checkpoint go on, and are cut where they would
            // have timed out: the budget's episodes end at the same step counts.
            let played = std::mem::take(&mut self.resume_state.episode_steps);
            if let Some(max_steps) = self.worlds.env(0).map(|e| e.max_steps()) {
                self.worlds.continue_episodes(&played, max_steps);
            }
        }
        let n = self.worlds.num_envs();
        let ready = self
            .cfg
            .agent
            .batch_size
            .max(self.cfg.train.learning_starts as usize);
        while !self.counters.finished(&self.cfg.train) {
            if observer.stop_requested() {
                self.finish_pending_eval(observer)?;
                self.save(observer)?;
                observer.on_message("interrupted: checkpoint written");
                return Ok(self.outcome(false, None));
            }
            let updates = if self.replay.len() >= ready {
                self.counters.update_credit += n as f64 * self.cfg.train.updates_per_step;
                let k = self.counters.update_credit.floor();
                self.counters.update_credit -= k;
                k as usize
            } else {
                0
            };
            self.step_and_update(updates, observer)?;
            self.counters.wall_time_s = self.wall();
            observer.on_progress(&self.progress());
            if self.counters.episodes >= self.counters.next_eval_episode {
                self.evaluate_period(observer)?;
            }
            if self.checkpoint_due() {
                self.save(observer)?;
            }
        }
        self.finish_pending_eval(observer)?;
        if trains {
            self.save(observer)?;
        }
        let summary = self.final_eval(observer)?;
        let done = Done {
            episodes: self.counters.episodes,
            env_steps: self.counters.env_steps,
            wall_time_s: self.wall(),
            milestones: milestones(self.metrics.history()),
            code_version: crate::version::code_version(),
        };
        done.write(&self.run_dir)?;
        Ok(self.outcome(true, Some(summary)))
    }

    fn progress(&self) -> Progress {
        let elapsed = self.session_start.elapsed().as_secs_f64();
        Progress {
            counters: self.counters,
            fraction: self.counters.progress(&self.cfg.train),
            sps: if elapsed > 0.0 {
                (self.counters.env_steps - self.steps_at_start) as f64 / elapsed
            } else {
                0.0
            },
            recent_success: self.resume_state.recent_successes.rate(),
            eval_success: self.eval_success,
        }
    }

    /// One step of every world and `updates` gradient updates. The actions come from the
    /// policy before the updates, and the updates draw from the replay buffer before the
    /// new transitions enter it, so stepping and updating are independent: with
    /// `train.overlap` the worlds step on their own threads while the update runs here,
    /// and the run is bitwise the same as without.
    fn step_and_update(&mut self, updates: usize, observer: &mut dyn Observer) -> Result<()> {
        let t0 = Instant::now();
        let n = self.worlds.num_envs();
        let obs = self.worlds.observations().to_vec();
        let mut actions = if self.counters.env_steps < self.cfg.train.learning_starts {
            self.sac.random_actions(n)
        } else {
            self.norm.normalize_into(&obs, &mut self.obs_buf);
            self.sac.act(&self.obs_buf, n, false)?
        };
        let demos = self.demonstrating();
        let shown_worlds = handover::demonstrated_worlds(
            demos,
            &self.worlds.episode_lengths(),
            &self.resume_state.handover_at,
        );
        if let Some(policy) = self
            .demonstrator
            .as_mut()
            .filter(|_| !shown_worlds.is_empty())
        {
            let (obs_dim, act_dim) = (self.worlds.obs_dim(), self.worlds.act_dim());
            let rows: Vec<f32> = shown_worlds
                .iter()
                .flat_map(|&i| obs[i * obs_dim..(i + 1) * obs_dim].iter().copied())
                .collect();
            let shown = policy.act(&rows, shown_worlds.len(), true)?;
            for (k, &i) in shown_worlds.iter().enumerate() {
                actions[i * act_dim..(i + 1) * act_dim]
                    .copy_from_slice(&shown[k * act_dim..(k + 1) * act_dim]);
            }
        }
        let lr = learning_rate(&self.cfg, self.counters.schedule_progress(&self.cfg.train));
        let Trainer {
            worlds,
            goal_env,
            sac,
            norm,
            replay,
            cfg,
            ..
        } = self;
        let batch_size = cfg.agent.batch_size;
        let mut run_updates = || -> (Vec<UpdateStats>, Option<Error>) {
            let mut stats = Vec::with_capacity(updates);
            for _ in 0..updates {
                let batch = match goal_env.as_ref() {
                    Some(env) => replay.sample_relabelled(&mut sac.rng, batch_size, norm, env),
                    None => replay.sample(&mut sac.rng, batch_size, norm),
                };
                match batch.and_then(|b| sac.update(&b, lr)) {
                    Ok(s) => stats.push(s),
                    Err(e) => return (stats, Some(e)),
                }
            }
            (stats, None)
        };
        let (step, (stats, failure)) = if cfg.train.overlap && updates > 0 {
            std::thread::scope(|scope| {
                let stepping = scope.spawn(|| worlds.step(&actions));
                let updated = run_updates();
                let step = stepping.join().unwrap_or_else(|_| {
                    Err(Error::InvalidArgument {
                        name: "worlds",
                        reason: "a world panicked while stepping".into(),
                    })
                });
                (step, updated)
            })
        } else {
            let updated = run_updates();
            (worlds.step(&actions), updated)
        };
        let step = step?;
        let wall = t0.elapsed().as_secs_f64();
        if updates > 0 {
            self.timing.update_s += wall;
        } else {
            self.timing.collect_s += wall;
        }
        for s in &stats {
            self.counters.updates = self.sac.updates;
            let p = &mut self.period;
            p.updates += 1;
            p.actor_loss_sum += f64::from(s.actor_loss);
            p.qf_loss_sum += f64::from(s.qf_loss);
            p.alpha_sum += f64::from(s.alpha);
            observer.on_update(s);
        }
        if let Some(e) = failure {
            return Err(self.diverged(e, observer)?);
        }
        let labels = match self.teacher.as_mut() {
            Some(teacher) => Some(teacher.act(&obs, n, true)?),
            None => None,
        };
        self.replay.push_acted(
            Acted {
                obs: &obs,
                actions: &actions,
                teacher: labels.as_deref(),
            },
            &step,
        )?;
        if !self.cfg.train.freeze_normalizer {
            self.norm.update(&step.obs)?;
        }
        self.counters.env_steps += n as u64;
        for (i, ep) in step.finished.iter().enumerate() {
            let Some(ep) = ep else { continue };
            self.counters.episodes += 1;
            if i < demos {
                if let Some(at) = self.resume_state.handover_at.get_mut(i) {
                    *at = handover::handover_step(&self.cfg, self.counters.episodes);
                }
                continue;
            }
            let p = &mut self.period;
            p.episodes += 1;
            p.return_sum += f64::from(ep.episode_return);
            p.length_sum += ep.length as f64;
            p.successes += u64::from(ep.success);
            self.resume_state.recent_successes.push(ep.success);
            self.resume_state.level_successes.push(ep.success);
        }
        self.advance_curriculum(observer);
        Ok(())
    }

    /// How many worlds (the first ones) the demonstrator drives this step.
    fn demonstrating(&self) -> usize {
        let t = &self.cfg.train;
        let on = self.demonstrator.is_some()
            && (t.demo_steps == 0 || self.counters.env_steps < t.demo_steps);
        if on {
            t.demo_worlds
        } else {
            0
        }
    }

    /// A failed update: on divergence save the state if it is still finite, and say so.
    fn diverged(&mut self, e: Error, observer: &mut dyn Observer) -> Result<Error> {
        let Error::Diverged { update, what } = e else {
            return Ok(e);
        };
        let kept = if self.sac.all_finite()? {
            self.save(observer)?;
            format!(
                "the parameters, all still finite, were saved to {}",
                run_dir::checkpoint_dir(&self.run_dir).display()
            )
        } else {
            "the parameters are not finite; the previous checkpoint was kept".into()
        };
        Ok(Error::Diverged {
            update,
            what: format!("{what}; {kept}"),
        })
    }

    fn policy(&self) -> ActorPolicy {
        let actor = self.sac.evaluation_actor().clone();
        ActorPolicy::new(actor, self.norm.clone(), self.cfg.seed)
    }

    /// Close the evaluation period: start the periodic evaluation of a snapshot of the
    /// policy (on its own thread with `train.background_eval`, so training goes on
    /// meanwhile), and write the period's metrics row once it is done. The row carries
    /// the counters and wall time of the snapshot, so the curves say what the policy of
    /// that moment could do; a background evaluation only makes its row appear later.
    fn evaluate_period(&mut self, observer: &mut dyn Observer) -> Result<()> {
        let every = self.cfg.train.eval_every_episodes;
        while self.counters.next_eval_episode <= self.counters.episodes {
            self.counters.next_eval_episode += every;
        }
        self.finish_pending_eval(observer)?;
        let wall = self.wall();
        let p = &self.period;
        let dt = wall - p.start_wall;
        let sps = if dt > 0.0 {
            (self.counters.env_steps - p.start_steps) as f64 / dt
        } else {
            0.0
        };
        let row = MetricsRow::new(self.counters.episodes, self.counters.env_steps, wall)
            .with(Metric::TrainReturn, mean(p.return_sum, p.episodes))
            .with(Metric::TrainLength, mean(p.length_sum, p.episodes))
            .with(Metric::TrainSuccess, mean(p.successes as f64, p.episodes))
            .with(Metric::ActorLoss, mean(p.actor_loss_sum, p.updates))
            .with(Metric::QfLoss, mean(p.qf_loss_sum, p.updates))
            .with(Metric::Alpha, mean(p.alpha_sum, p.updates))
            .with(Metric::Sps, Some(sps));
        self.period = Period {
            start_wall: wall,
            start_steps: self.counters.env_steps,
            ..Period::default()
        };
        self.evaluate_row(row, self.cfg.train.background_eval, observer)
    }

    /// Evaluate the current policy into `row` and write it, now or (`background`) on its
    /// own thread, the row then written when the next period starts.
    fn evaluate_row(
        &mut self,
        row: MetricsRow,
        background: bool,
        observer: &mut dyn Observer,
    ) -> Result<()> {
        let t0 = Instant::now();
        let k = self.cfg.train.eval_episodes;
        if k == 0 {
            return self.complete_row(row, Vec::new(), observer);
        }
        let seed = self.cfg.train.validation_seed();
        let envs = (0..k)
            .map(|i| (self.make_env)(seed::episode_seed(seed, i)))
            .collect::<Result<Vec<_>>>()?;
        let mut pol = ActorPolicy::new(
            self.sac.evaluation_actor().deep_copy()?,
            self.norm.clone(),
            self.cfg.seed,
        );
        if background {
            // One thread: the core the update leaves over; the worlds step in bursts.
            let handle = std::thread::Builder::new()
                .name("brickgrasp-periodic-eval".into())
                .spawn(move || {
                    crate::fault::reach("periodic-eval");
                    eval::run_built_episodes(&mut pol, envs, 0, 1)
                })
                .map_err(|e| Error::InvalidArgument {
                    name: "periodic evaluation thread",
                    reason: e.to_string(),
                })?;
            self.pending_eval = Some(PendingEval {
                handle,
                row,
                env_steps: self.counters.env_steps,
            });
            self.timing.eval_s += t0.elapsed().as_secs_f64();
            Ok(())
        } else {
            crate::fault::reach("periodic-eval");
            let outcomes = eval::run_built_episodes(&mut pol, envs, 0, 0)?;
            self.timing.eval_s += t0.elapsed().as_secs_f64();
            self.complete_row(row, outcomes, observer)
        }
    }

    /// Wait for a background evaluation, if one runs, and write its row.
    fn finish_pending_eval(&mut self, observer: &mut dyn Observer) -> Result<()> {
        let Some(p) = self.pending_eval.take() else {
            return Ok(());
        };
        let t0 = Instant::now();
        let outcomes = p.handle.join().unwrap_or_else(|_| {
            Err(Error::InvalidArgument {
                name: "periodic evaluation",
                reason: "the evaluation thread panicked".into(),
            })
        })?;
        self.timing.eval_s += t0.elapsed().as_secs_f64();
        self.complete_row(p.row, outcomes, observer)
    }

    /// Fill a period's row with its evaluation and write it.
    fn complete_row(
        &mut self,
        mut row: MetricsRow,
        outcomes: Vec<eval::EpisodeOutcome>,
        observer: &mut dyn Observer,
    ) -> Result<()> {
        if !outcomes.is_empty() {
            let m = outcomes.len() as f64;
            let sum =
                |f: &dyn Fn(&eval::EpisodeOutcome) -> f64| outcomes.iter().map(f).sum::<f64>();
            let success = sum(&|o| f64::from(u8::from(o.success))) / m;
            row.set(
                Metric::EvalReturn,
                Some(sum(&|o| f64::from(o.episode_return)) / m),
            );
            row.set(Metric::EvalSteps, Some(sum(&|o| o.steps as f64) / m));
            row.set(Metric::EvalSuccess, Some(success));
            self.eval_success = Some(success);
        }
        self.metrics.push(&row)?;
        observer.on_eval(&row);
        Ok(())
    }

    fn final_eval(&mut self, observer: &mut dyn Observer) -> Result<EvalSummary> {
        let k = self.cfg.train.final_eval_episodes;
        observer.on_message(&format!("final evaluation on {k} held-out episodes"));
        let t0 = Instant::now();
        let mut pol = self.policy();
        let seed = self.cfg.train.eval_seed;
        let outcomes = eval::run_episodes(&mut pol, self.make_env, seed, 0..k)?;
        crate::fault::reach("final-eval");
        self.timing.eval_s += t0.elapsed().as_secs_f64();
        eval::write_outcomes_csv(&self.run_dir.join(run_dir::FINAL_EVAL_CSV), &outcomes)?;
        let summary = EvalSummary::from_outcomes(self.cfg.agent.algo.name(), seed, &outcomes);
        run_dir::write_json(&self.run_dir.join(run_dir::FINAL_EVAL_JSON), &summary)?;
        Ok(summary)
    }
}
