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
//! Resume: the checkpoint holds networks, targets, optimisers, temperature, normaliser,
//! counters and the agent's RNG, but not the replay buffer: a resumed run re-warms it
//! with `learning_starts` transitions collected by the current (stochastic) policy before
//! updates continue. A resumed run is therefore not bitwise identical to an
//! uninterrupted one.
//!
//! Threads: worlds step on `env.threads` workers. Candle's CPU matmul (gemm) and
//! element-wise kernels read `RAYON_NUM_THREADS` / `CANDLE_NUM_THREADS` (the element-wise
//! pool only once, at its first use); the command line sets both from
//! `train.update_threads` before any tensor work, which a library cannot do safely.
//! Same seed + config + thread counts gives an identical run.

pub mod metrics;

pub use metrics::{MetricsLog, MetricsRow};

use crate::agent::checkpoint::{self, Checkpoint, Counters};
use crate::agent::{ActorPolicy, Normalizer, ReplayBuffer, Sac, UpdateStats};
use crate::config::Config;
use crate::env::{Env, VecEnv};
use crate::error::{Error, Result};
use crate::eval::{self, EvalSummary};
use crate::fsutil::write_atomic;
use crate::seed;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File names inside a run folder.
pub mod files {
    pub const CONFIG: &str = "config.toml";
    pub const METRICS: &str = "metrics.csv";
    pub const FINAL_EVAL_CSV: &str = "final_eval.csv";
    pub const FINAL_EVAL_JSON: &str = "final_eval.json";
    pub const DONE: &str = "done.json";
}

/// Training schedule (`[train]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Stop after this many training episodes (all worlds); 0 = no episode limit.
    /// Default 500: about 27 min for `sac` on the reach task on a shared 2-core machine
    /// (600 took 33 min there), so the default run finishes with a checkpoint and a
    /// final evaluation. The study's protocol is 15000.
    pub episodes: u64,
    /// Stop after this many environment steps; 0 = no step limit. Default 0.
    pub steps: u64,
    /// Stop after this much training wall time (summed over resumed sessions), minutes;
    /// 0 = no time limit. The run then writes its checkpoint and final evaluation as at
    /// any other budget. The learning-rate schedule follows `episodes`/`steps` only (a
    /// wall-clock budget would make it depend on the machine); with neither set the rate
    /// stays at `agent.lr_start`. Default 0.
    pub minutes: f64,
    /// Uniform random actions, and no updates, for the first this many environment
    /// steps. Default 10000.
    pub learning_starts: u64,
    /// Gradient updates per environment transition (UTD ratio); fractions accumulate.
    /// Default 0.25.
    pub updates_per_step: f64,
    /// Evaluation period, training episodes. Default 25 (the study's).
    pub eval_every_episodes: u64,
    /// Deterministic episodes per periodic evaluation; 0 = none. Default 20.
    pub eval_episodes: usize,
    /// Deterministic held-out episodes after training. Default 100.
    pub final_eval_episodes: usize,
    /// Checkpoint period, training episodes. Default 100.
    pub checkpoint_every_episodes: u64,
    /// Root seed of the held-out evaluation set. Default 20240601.
    pub eval_seed: u64,
    /// Threads of the tensor kernels in the update (`RAYON_NUM_THREADS` /
    /// `CANDLE_NUM_THREADS`, set by the command line before any tensor work); 0 = all
    /// cores. Default 1: on a loaded 2-core machine two kernel threads made the update
    /// 4-5x slower (spinning workers), one thread never loses much.
    pub update_threads: usize,
    /// Step the worlds on their own threads while the gradient updates run (the results
    /// are bitwise the same either way). Default true.
    pub overlap: bool,
    /// Run each periodic evaluation on its own thread, on a snapshot of the policy,
    /// while training goes on (the rows are the same either way; they appear one
    /// period later). Default true.
    pub background_eval: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes: 500,
            steps: 0,
            minutes: 0.0,
            learning_starts: 10_000,
            updates_per_step: 0.25,
            eval_every_episodes: 25,
            eval_episodes: 20,
            final_eval_episodes: 100,
            checkpoint_every_episodes: 100,
            eval_seed: eval::DEFAULT_EVAL_SEED,
            update_threads: 1,
            overlap: true,
            background_eval: true,
        }
    }
}

impl TrainConfig {
    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        if !(self.minutes.is_finite() && self.minutes >= 0.0) {
            return Err(Error::config(
                "train.minutes",
                format!("{} must be >= 0", self.minutes),
            ));
        }
        if self.episodes == 0 && self.steps == 0 && self.minutes == 0.0 {
            return Err(Error::config(
                "train.episodes",
                "episodes, steps and minutes are all 0: training would never stop",
            ));
        }
        if !(self.updates_per_step.is_finite() && self.updates_per_step >= 0.0) {
            return Err(Error::config(
                "train.updates_per_step",
                format!("{} must be >= 0", self.updates_per_step),
            ));
        }
        if self.eval_every_episodes == 0 {
            return Err(Error::config(
                "train.eval_every_episodes",
                "must be at least 1",
            ));
        }
        if self.checkpoint_every_episodes == 0 {
            return Err(Error::config(
                "train.checkpoint_every_episodes",
                "must be at least 1",
            ));
        }
        Ok(())
    }

    /// Fraction of the episode and step budget done (the larger of the two), 0..1; 0
    /// when neither is set. It drives the learning-rate schedule, so it never reads the
    /// clock.
    pub fn schedule_progress(&self, c: &Counters) -> f64 {
        let mut f: f64 = 0.0;
        if self.episodes > 0 {
            f = f.max(c.episodes as f64 / self.episodes as f64);
        }
        if self.steps > 0 {
            f = f.max(c.env_steps as f64 / self.steps as f64);
        }
        f.min(1.0)
    }

    /// Fraction of the whole budget done, the time budget included, 0..1 (for display).
    pub fn progress(&self, c: &Counters) -> f64 {
        let mut f = self.schedule_progress(c);
        if self.minutes > 0.0 {
            f = f.max(c.wall_time_s / (self.minutes * 60.0));
        }
        f.min(1.0)
    }

    /// Whether the budget is used up.
    pub fn finished(&self, c: &Counters) -> bool {
        (self.episodes > 0 && c.episodes >= self.episodes)
            || (self.steps > 0 && c.env_steps >= self.steps)
            || (self.minutes > 0.0 && c.wall_time_s >= self.minutes * 60.0)
    }

    /// The seed of the validation set used by the periodic evaluations.
    pub fn validation_seed(&self) -> u64 {
        seed::derive(self.eval_seed, "validation", 0)
    }
}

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

/// `done.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Done {
    pub episodes: u64,
    pub env_steps: u64,
    pub wall_time_s: f64,
    /// When the periodic held-out success first reached each of [`MILESTONES`].
    #[serde(default)]
    pub milestones: Vec<Milestone>,
}

/// The success rates whose first crossing a run reports.
pub const MILESTONES: [f64; 4] = [0.6, 0.9, 0.95, 0.99];

/// The first periodic evaluation whose success rate reached `success_rate`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Milestone {
    pub success_rate: f64,
    pub episode: u64,
    pub env_steps: u64,
    pub wall_time_s: f64,
}

/// The first crossing of each of [`MILESTONES`] in a sequence of metrics rows.
pub fn milestones<'r>(rows: impl IntoIterator<Item = &'r MetricsRow>) -> Vec<Milestone> {
    let mut out: Vec<Milestone> = Vec::new();
    for row in rows {
        let Some(s) = row.eval_success else { continue };
        for m in MILESTONES {
            // A small tolerance: 19/20 must count as 95 %.
            if s + 1e-9 >= m && !out.iter().any(|x| x.success_rate == m) {
                out.push(Milestone {
                    success_rate: m,
                    episode: row.episode,
                    env_steps: row.env_steps,
                    wall_time_s: row.wall_time_s,
                });
            }
        }
    }
    out
}

/// Read the resolved config a run folder was trained with.
pub fn load_run_config(run_dir: &Path) -> Result<Config> {
    let p = run_dir.join(files::CONFIG);
    if !p.is_file() {
        return Err(Error::Run {
            path: run_dir.to_path_buf(),
            reason: format!("no {} (not a training run folder?)", files::CONFIG),
        });
    }
    Config::load(&p)
}

/// Means over one evaluation period.
#[derive(Default)]
struct Period {
    episodes: u64,
    return_sum: f64,
    length_sum: f64,
    successes: u64,
    updates: u64,
    actor_loss_sum: f64,
    qf_loss_sum: f64,
    alpha_sum: f64,
    start_wall: f64,
    start_steps: u64,
}

fn mean(sum: f64, n: u64) -> Option<f64> {
    (n > 0).then(|| sum / n as f64)
}

/// Everything the loop mutates, so that each phase is a short method.
struct Trainer<'a, E: Env> {
    cfg: Config,
    make_env: &'a dyn Fn(u64) -> Result<E>,
    run_dir: PathBuf,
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
    recent: VecDeque<bool>,
    eval_success: Option<f64>,
    session_start: Instant,
    wall_base: f64,
    steps_at_start: u64,
    timing: Timing,
    /// Normalised observations for the actor.
    obs_buf: Vec<f32>,
    /// A periodic evaluation running on its own thread (`train.background_eval`).
    pending_eval: Option<PendingEval>,
}

/// A periodic evaluation of a snapshot of the policy, running while training goes on,
/// and the metrics row it completes.
struct PendingEval {
    handle: std::thread::JoinHandle<Result<Vec<eval::EpisodeOutcome>>>,
    row: MetricsRow,
}

/// Train (or continue training) in `run_dir`. See the module docs for seeds, resume
/// and threads. On `Start::Resume`, `cfg` must agree with the checkpoint on `seed` and
/// `[agent]`; the budget (`[train]`) and thread counts may differ.
pub fn run<E: Env + 'static>(
    cfg: &Config,
    make_env: &dyn Fn(u64) -> Result<E>,
    run_dir: &Path,
    start: Start,
    observer: &mut dyn Observer,
) -> Result<Outcome> {
    cfg.validate()?;
    let mut t = Trainer::open(cfg, make_env, run_dir, start)?;
    t.train(observer)
}

impl<'a, E: Env + 'static> Trainer<'a, E> {
    fn open(
        cfg: &Config,
        make_env: &'a dyn Fn(u64) -> Result<E>,
        run_dir: &Path,
        start: Start,
    ) -> Result<Self> {
        let mut cfg = cfg.clone();
        cfg.agent = cfg.agent.resolved();
        let run_err = |reason: String| Error::Run {
            path: run_dir.to_path_buf(),
            reason,
        };
        let ck = match start {
            Start::New => {
                // A folder without a checkpoint cannot be resumed: starting over is safe.
                if run_dir.join(checkpoint::DIR).exists() {
                    return Err(run_err(
                        "already holds a run: resume it (--resume) or choose another --out".into(),
                    ));
                }
                None
            }
            Start::Resume => {
                let ck = Checkpoint::load(run_dir)?;
                let stored = &ck.meta.config;
                if stored.seed != cfg.seed || stored.agent.resolved() != cfg.agent {
                    return Err(run_err(
                        "the seed or [agent] section differs from the checkpoint's; a resumed run keeps them".into(),
                    ));
                }
                if cfg.train.finished(&ck.meta.counters) {
                    return Err(run_err(format!(
                        "already trained to its budget ({} episodes, {} steps); raise --episodes or --steps to continue",
                        ck.meta.counters.episodes, ck.meta.counters.env_steps
                    )));
                }
                Some(ck)
            }
        };
        let resumed_at = ck.as_ref().map(|c| c.meta.counters);
        let envs = (0..cfg.env.worlds as u64)
            .map(|i| {
                let s = seed::derive(cfg.seed, seed::stream::WORLD, i);
                make_env(match resumed_at {
                    None => s,
                    Some(c) => seed::derive(s, "resume", c.env_steps),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let worlds = VecEnv::new(envs, cfg.env.threads)?;
        let (obs_dim, act_dim) = (worlds.obs_dim(), worlds.act_dim());
        let a = &cfg.agent;
        let replay =
            match (a.her_k, worlds.goal_dim()) {
                (0, _) => ReplayBuffer::new(a.buffer_size, obs_dim, act_dim),
                (_, 0) => return Err(Error::config(
                    "agent.her_k",
                    "hindsight relabelling needs a goal-conditioned task; this one has no goals",
                )),
                (k, g) => ReplayBuffer::with_hindsight(a.buffer_size, obs_dim, act_dim, g, k),
            };
        let (sac, norm, counters) = match &ck {
            None => (
                Sac::new(a, obs_dim, act_dim, cfg.seed)?,
                Normalizer::new(obs_dim, a.normalize_obs.then_some(a.obs_clip)),
                Counters {
                    next_eval_episode: cfg.train.eval_every_episodes,
                    next_checkpoint_episode: cfg.train.checkpoint_every_episodes,
                    ..Counters::default()
                },
            ),
            Some(ck) => {
                let mut sac = Sac::new(a, obs_dim, act_dim, cfg.seed)?;
                ck.restore_agent(&mut sac)?;
                (sac, ck.normalizer()?, ck.meta.counters)
            }
        };
        // Everything is checked; only now touch the folder.
        std::fs::create_dir_all(run_dir).map_err(|e| Error::io("create folder", run_dir, e))?;
        write_atomic(&run_dir.join(files::CONFIG), cfg.to_toml()?.as_bytes())?;
        let done = run_dir.join(files::DONE);
        if done.exists() {
            std::fs::remove_file(&done).map_err(|e| Error::io("remove", &done, e))?;
        }
        let metrics_path = run_dir.join(files::METRICS);
        let metrics = match &ck {
            None => MetricsLog::create(&metrics_path)?,
            Some(_) => MetricsLog::resume(&metrics_path, counters.episodes)?,
        };
        let goal_env = match cfg.agent.her_k {
            0 => None,
            _ => Some(make_env(seed::derive(cfg.seed, "relabel", 0))?),
        };
        Ok(Trainer {
            goal_env,
            make_env,
            run_dir: run_dir.to_path_buf(),
            replay,
            worlds,
            sac,
            norm,
            period: Period {
                start_wall: counters.wall_time_s,
                start_steps: counters.env_steps,
                ..Period::default()
            },
            wall_base: counters.wall_time_s,
            steps_at_start: counters.env_steps,
            counters,
            metrics,
            recent: VecDeque::with_capacity(100),
            eval_success: None,
            session_start: Instant::now(),
            timing: Timing::default(),
            obs_buf: Vec::new(),
            pending_eval: None,
            cfg,
        })
    }

    fn wall(&self) -> f64 {
        self.wall_base + self.session_start.elapsed().as_secs_f64()
    }

    fn save(&mut self) -> Result<()> {
        self.counters.wall_time_s = self.wall();
        let meta = checkpoint::meta_of(&self.sac, &self.cfg, self.counters);
        checkpoint::save(&self.run_dir, &self.sac, &self.norm, &meta)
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
        let obs = self.worlds.reset().to_vec();
        self.norm.update(&obs)?;
        let n = self.worlds.num_envs();
        let ready = self
            .cfg
            .agent
            .batch_size
            .max(self.cfg.train.learning_starts as usize);
        while !self.cfg.train.finished(&self.counters) {
            if observer.stop_requested() {
                self.finish_pending_eval(observer)?;
                self.save()?;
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
            if self.counters.episodes >= self.counters.next_checkpoint_episode {
                let every = self.cfg.train.checkpoint_every_episodes;
                while self.counters.next_checkpoint_episode <= self.counters.episodes {
                    self.counters.next_checkpoint_episode += every;
                }
                self.save()?;
            }
        }
        self.finish_pending_eval(observer)?;
        self.save()?;
        let summary = self.final_eval(observer)?;
        let done = Done {
            episodes: self.counters.episodes,
            env_steps: self.counters.env_steps,
            wall_time_s: self.wall(),
            milestones: milestones(self.metrics.history()),
        };
        write_json(&self.run_dir.join(files::DONE), &done)?;
        Ok(self.outcome(true, Some(summary)))
    }

    fn progress(&self) -> Progress {
        let elapsed = self.session_start.elapsed().as_secs_f64();
        Progress {
            counters: self.counters,
            fraction: self.cfg.train.progress(&self.counters),
            sps: if elapsed > 0.0 {
                (self.counters.env_steps - self.steps_at_start) as f64 / elapsed
            } else {
                0.0
            },
            recent_success: (!self.recent.is_empty()).then(|| {
                self.recent.iter().filter(|&&s| s).count() as f64 / self.recent.len() as f64
            }),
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
        let actions = if self.counters.env_steps < self.cfg.train.learning_starts {
            self.sac.random_actions(n)
        } else {
            self.norm.normalize_into(&obs, &mut self.obs_buf);
            self.sac.act(&self.obs_buf, n, false)?
        };
        let lr = learning_rate(&self.cfg, self.cfg.train.schedule_progress(&self.counters));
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
            return Err(self.diverged(e)?);
        }
        self.replay.push_step(&obs, &actions, &step)?;
        self.norm.update(&step.obs)?;
        self.counters.env_steps += n as u64;
        for ep in step.finished.iter().flatten() {
            self.counters.episodes += 1;
            let p = &mut self.period;
            p.episodes += 1;
            p.return_sum += f64::from(ep.episode_return);
            p.length_sum += ep.length as f64;
            p.successes += u64::from(ep.success);
            if self.recent.len() == 100 {
                self.recent.pop_front();
            }
            self.recent.push_back(ep.success);
        }
        Ok(())
    }

    /// A failed update: on divergence save the state if it is still finite, and say so.
    fn diverged(&mut self, e: Error) -> Result<Error> {
        let Error::Diverged { update, what } = e else {
            return Ok(e);
        };
        let kept = if self.sac.all_finite()? {
            self.save()?;
            format!(
                "the state before this update was saved to {}",
                self.run_dir.join(checkpoint::DIR).display()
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
        ActorPolicy::new(self.sac.actor.clone(), self.norm.clone(), self.cfg.seed)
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
        let t0 = Instant::now();
        let wall = self.wall();
        let p = &self.period;
        let dt = wall - p.start_wall;
        let row = MetricsRow {
            episode: self.counters.episodes,
            env_steps: self.counters.env_steps,
            wall_time_s: wall,
            train_return: mean(p.return_sum, p.episodes),
            train_length: mean(p.length_sum, p.episodes),
            train_success: mean(p.successes as f64, p.episodes),
            eval_return: None,
            eval_steps: None,
            eval_success: None,
            actor_loss: mean(p.actor_loss_sum, p.updates),
            qf_loss: mean(p.qf_loss_sum, p.updates),
            alpha: mean(p.alpha_sum, p.updates),
            sps: if dt > 0.0 {
                (self.counters.env_steps - p.start_steps) as f64 / dt
            } else {
                0.0
            },
        };
        self.period = Period {
            start_wall: wall,
            start_steps: self.counters.env_steps,
            ..Period::default()
        };
        let k = self.cfg.train.eval_episodes;
        if k == 0 {
            return self.complete_row(row, Vec::new(), observer);
        }
        let seed = self.cfg.train.validation_seed();
        let envs = (0..k)
            .map(|i| (self.make_env)(eval::episode_seed(seed, i)))
            .collect::<Result<Vec<_>>>()?;
        let mut pol = ActorPolicy::new(
            self.sac.actor.deep_copy()?,
            self.norm.clone(),
            self.cfg.seed,
        );
        if self.cfg.train.background_eval {
            // One thread: the core the update leaves over; the worlds step in bursts.
            let handle = std::thread::Builder::new()
                .name("brickgrasp-periodic-eval".into())
                .spawn(move || eval::run_built_episodes(&mut pol, envs, 0, 1))
                .map_err(|e| Error::InvalidArgument {
                    name: "periodic evaluation thread",
                    reason: e.to_string(),
                })?;
            self.pending_eval = Some(PendingEval { handle, row });
            self.timing.eval_s += t0.elapsed().as_secs_f64();
            Ok(())
        } else {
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
            row.eval_return = Some(sum(&|o| f64::from(o.episode_return)) / m);
            row.eval_steps = Some(sum(&|o| o.steps as f64) / m);
            row.eval_success = Some(sum(&|o| f64::from(u8::from(o.success))) / m);
            self.eval_success = row.eval_success;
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
        self.timing.eval_s += t0.elapsed().as_secs_f64();
        eval::write_outcomes_csv(&self.run_dir.join(files::FINAL_EVAL_CSV), &outcomes)?;
        let summary = EvalSummary::from_outcomes(self.cfg.agent.algo.name(), seed, &outcomes);
        write_json(&self.run_dir.join(files::FINAL_EVAL_JSON), &summary)?;
        Ok(summary)
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::Json {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}
