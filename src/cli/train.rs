//! `brickgrasp train`: flags -> config -> `train::run` with a progress bar; Ctrl-C or
//! SIGTERM writes a checkpoint and exits with 128 + the signal's number (130, 143), as
//! a shell reports a process the signal stopped (a second Ctrl-C exits at once).

use anyhow::{bail, Context, Result};
use brickgrasp::agent::Algo;
use brickgrasp::config::{Config, TaskKind};
use brickgrasp::task::Task;
use brickgrasp::train::{self, Metric, MetricsRow, Observer, Progress, Start};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Algorithm: sac (2 critics, min), sac-mean (5, mean), sac-median (5, median).
    #[arg(long, value_parser = ["sac", "sac-mean", "sac-median"])]
    pub algo: Option<String>,
    /// Root seed of the run.
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML config to start from (flags override it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub budget: train::Budget,
    /// Parallel worlds.
    #[arg(long)]
    pub worlds: Option<usize>,
    /// Threads stepping the worlds (0 = all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Threads of the tensor kernels in the gradient update (0 = all cores; default 1).
    #[arg(long)]
    pub update_threads: Option<usize>,
    /// Run folder (default runs/<algo>-s<seed>-<UTC timestamp>).
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder (same metrics file and counters).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Start the agent from a trained run's (`train.init_from`): the same robot and
    /// observation layout; a reach run starts the pick (`--task grasp`).
    #[arg(long, value_name = "RUN", conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// Task (default: the config's `task.kind`, "reach"): `reach` (the study's), `grasp`
    /// (the whole pick, 7 actions), `point` (a 2-D toy for smoke tests). Saved in the
    /// run's config, so `eval`, `render` and `--resume` use the same task.
    #[arg(long, value_parser = TaskKind::NAMES)]
    pub task: Option<String>,
    /// Write no TensorBoard event files (`train.tensorboard = false`); also on --resume.
    #[arg(long)]
    pub no_tensorboard: bool,
    /// Perturb each training episode's physics and sensing (`randomize.enabled = true`,
    /// the `[randomize]` ranges); saved in the run's config.
    #[arg(long, conflicts_with = "resume")]
    pub randomize: bool,
}

/// Resolve the config and the run folder from the flags.
fn resolve(args: &TrainArgs) -> Result<(Config, PathBuf, Start)> {
    if let Some(dir) = &args.resume {
        for (given, flag) in [
            (args.algo.is_some(), "--algo"),
            (args.seed.is_some(), "--seed"),
            (args.config.is_some(), "--config"),
        ] {
            if given {
                bail!("{flag} cannot be combined with --resume: a resumed run keeps its configuration");
            }
        }
        let mut cfg = train::load_run_config(dir)?;
        // The task is part of the run's config; naming it again is allowed, changing it not.
        if let Some(task) = args.task.as_deref() {
            let kind = TaskKind::parse(task)?;
            if kind != cfg.task.kind {
                bail!(
                    "--task {} cannot be combined with --resume: this run trains on {}",
                    kind.name(),
                    cfg.task.kind.name()
                );
            }
        }
        apply_budget_and_threads(&mut cfg, args)?;
        cfg.validate()?;
        return Ok((cfg, dir.clone(), Start::Resume));
    }
    let mut cfg = super::config::load(args.config.as_deref())?;
    if let Some(a) = &args.algo {
        cfg.agent.algo = Algo::parse(a)?;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(task) = args.task.as_deref() {
        cfg.task.kind = TaskKind::parse(task)?;
    }
    if let Some(run) = &args.init_from {
        cfg.train.init_from = Some(run.clone());
    }
    if args.randomize {
        cfg.randomize.enabled = true;
    }
    apply_budget_and_threads(&mut cfg, args)?;
    cfg.validate()?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-s{}-{}",
            cfg.agent.algo.name(),
            cfg.seed,
            brickgrasp::civil_time::utc_compact(std::time::SystemTime::now())
        ))
    });
    Ok((cfg, out, Start::New))
}

/// A second interrupt this soon after the first is the same request, not "exit at once".
const REPEAT_SIGNAL_WINDOW: std::time::Duration = std::time::Duration::from_secs(2);

/// The first signal that asked the training to stop (0: none). The exit code of a
/// training it stopped is 128 + its number (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), the
/// shells' convention, so a scheduler sees the task unfinished.
static STOP_SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// Exit code of a training stopped by a signal (130 when the signal is unknown).
fn stopped_exit_code() -> i32 {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => 130,
        sig => 128 + sig,
    }
}

/// ctrlc hides which signal arrived: put a handler in front of the one it installed for
/// each of its signals that notes the signal, then calls it.
#[cfg(unix)]
mod signal_note {
    use super::STOP_SIGNAL;
    use std::sync::atomic::{AtomicUsize, Ordering};

    const SIGNALS: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];
    /// The handler ctrlc installed for each of [`SIGNALS`] (0: none to call).
    static FORWARD_TO: [AtomicUsize; 3] = [const { AtomicUsize::new(0) }; 3];

    extern "C" fn note_then_forward(sig: libc::c_int) {
        // Only atomics here: this runs in a signal handler.
        let _ = STOP_SIGNAL.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
        let Some(k) = SIGNALS.iter().position(|&s| s == sig) else {
            return;
        };
        let h = FORWARD_TO[k].load(Ordering::SeqCst);
        if h != 0 {
            // SAFETY: `h` is the plain (non-SA_SIGINFO) handler that sigaction reported
            // for this signal when `install` ran: a function of this signature.
            let f = unsafe { std::mem::transmute::<usize, extern "C" fn(libc::c_int)>(h) };
            f(sig);
        }
    }

    /// Call after `ctrlc::set_handler`.
    pub fn install() {
        for (k, &sig) in SIGNALS.iter().enumerate() {
            // SAFETY: sigaction(2) reads and replaces this process's action for `sig`;
            // the structs are zero-initialised C data.
            unsafe {
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(sig, std::ptr::null(), &mut old) != 0 {
                    continue;
                }
                let plain = old.sa_flags & libc::SA_SIGINFO == 0;
                if !plain || old.sa_sigaction == libc::SIG_DFL || old.sa_sigaction == libc::SIG_IGN
                {
                    continue;
                }
                FORWARD_TO[k].store(old.sa_sigaction, Ordering::SeqCst);
                let mut new = old;
                new.sa_sigaction = note_then_forward as extern "C" fn(libc::c_int) as usize;
                libc::sigaction(sig, &new, std::ptr::null_mut());
            }
        }
    }
}

/// The budget flags (the rule in [`train::Budget`]) and the thread flags.
fn apply_budget_and_threads(cfg: &mut Config, args: &TrainArgs) -> Result<()> {
    args.budget.validate()?;
    args.budget.apply(&mut cfg.train);
    if let Some(w) = args.worlds {
        cfg.env.worlds = w;
    }
    if let Some(t) = args.threads {
        cfg.env.threads = t;
    }
    if let Some(t) = args.update_threads {
        cfg.train.update_threads = t;
    }
    if args.no_tensorboard {
        cfg.train.tensorboard = false;
    }
    Ok(())
}

/// Candle's kernels read their thread count from the environment; set it before any
/// tensor work and before other threads exist, unless the user already did. The world
/// pool with `env.threads = 0` would read `RAYON_NUM_THREADS` too, so it is pinned to
/// the core count first.
fn set_threads(cfg: &mut Config) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cfg.env.threads == 0 {
        cfg.env.threads = cores;
    }
    let t = match cfg.train.update_threads {
        0 => cores,
        t => t,
    };
    for var in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(var).is_none() {
            std::env::set_var(var, t.to_string());
        }
    }
}

/// What the progress bar counts.
#[derive(Clone, Copy, PartialEq, Eq)]
enum BarUnit {
    Episodes,
    Steps,
    Seconds,
}

struct Bar {
    pb: ProgressBar,
    unit: BarUnit,
    stop: Arc<AtomicBool>,
    last_msg: Instant,
}

impl Observer for Bar {
    fn on_progress(&mut self, p: &Progress) {
        let c = &p.counters;
        self.pb.set_position(match self.unit {
            BarUnit::Episodes => c.episodes,
            BarUnit::Steps => c.env_steps,
            BarUnit::Seconds => c.wall_time_s as u64,
        });
        if self.last_msg.elapsed() >= Duration::from_millis(250) {
            self.last_msg = Instant::now();
            let pct = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v));
            self.pb.set_message(format!(
                "{:.0} SPS | success train {} eval {} | {} steps, {} updates",
                p.sps,
                pct(p.recent_success),
                pct(p.eval_success),
                c.env_steps,
                c.updates
            ));
        }
    }

    fn on_eval(&mut self, r: &MetricsRow) {
        let f = |m: Metric| r.get(m).map_or("-".to_string(), |v| format!("{v:.3}"));
        let line = format!(
            "ep {:>6} steps {:>9} | train return {} success {} | eval return {} steps {} success {} | qf {} actor {} alpha {} | {:.0} SPS",
            r.episode,
            r.env_steps,
            f(Metric::TrainReturn),
            f(Metric::TrainSuccess),
            f(Metric::EvalReturn),
            f(Metric::EvalSteps),
            f(Metric::EvalSuccess),
            f(Metric::QfLoss),
            f(Metric::ActorLoss),
            f(Metric::Alpha),
            r.get(Metric::Sps).unwrap_or(0.0)
        );
        // suspend prints even when the bar is hidden (output not a terminal).
        self.pb.suspend(|| println!("{line}"));
    }

    fn on_message(&mut self, msg: &str) {
        self.pb.suspend(|| println!("{msg}"));
    }

    fn stop_requested(&mut self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

fn train_on<E: Task + 'static>(
    cfg: &Config,
    make_env: &dyn Fn(u64) -> brickgrasp::Result<E>,
    run_dir: &Path,
    start: Start,
) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let first = std::sync::Mutex::new(None::<std::time::Instant>);
        ctrlc::set_handler(move || {
            let mut first = first.lock().unwrap_or_else(|p| p.into_inner());
            if stop.swap(true, Ordering::SeqCst) {
                // One stop often arrives twice (a scheduler signals every process of the
                // job, and `experiment` hands its own on): only a later one means "now".
                if first.is_some_and(|t| t.elapsed() < REPEAT_SIGNAL_WINDOW) {
                    return;
                }
                eprintln!("second interrupt: exiting without a checkpoint");
                std::process::exit(stopped_exit_code());
            }
            *first = Some(std::time::Instant::now());
            // Ctrl-C, or SIGTERM / SIGHUP (a scheduler's time limit, `timeout`, a
            // container stop): checkpoint at the next step and stop.
            eprintln!("interrupt: writing a checkpoint (Ctrl-C again to exit at once)");
        })
        .context("install the interrupt handler")?;
        #[cfg(unix)]
        signal_note::install();
    }
    let t = &cfg.train;
    let (unit, total, label) = if t.episodes > 0 {
        (BarUnit::Episodes, t.episodes, "episodes")
    } else if t.steps > 0 {
        (BarUnit::Steps, t.steps, "steps")
    } else {
        (BarUnit::Seconds, (t.minutes * 60.0).ceil() as u64, "s")
    };
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{{bar:28}} {{pos}}/{{len}} {label} {{msg}} [{{elapsed_precise}} < {{eta_precise}}]"
        ))
        .context("progress bar template")?,
    );
    println!(
        "training {} ({} critics, {}) seed {} on {} worlds ({} threads, {} update threads) into {}",
        cfg.agent.algo.name(),
        cfg.agent.n_critics(),
        cfg.agent.target_reducer().name(),
        cfg.seed,
        cfg.env.worlds,
        cfg.env.threads,
        std::env::var("RAYON_NUM_THREADS").unwrap_or_default(),
        run_dir.display()
    );
    let mut bar = Bar {
        pb,
        unit,
        stop,
        last_msg: Instant::now(),
    };
    let outcome = train::run(cfg, make_env, run_dir, start, &mut bar);
    bar.pb.finish_and_clear();
    let outcome = outcome.with_context(|| format!("training in {}", run_dir.display()))?;
    let c = outcome.counters;
    let t = outcome.timing;
    println!(
        "{} episodes, {} env steps, {} updates, {:.0} s (this session: collect {:.0} s, update {:.0} s, eval {:.0} s)",
        c.episodes, c.env_steps, c.updates, c.wall_time_s, t.collect_s, t.update_s, t.eval_s
    );
    for m in train::MILESTONES {
        match outcome.milestones.iter().find(|x| x.success_rate == m) {
            Some(x) => println!(
                "held-out success first reached {:>3.0} % at {:.1} min, {} env steps (episode {})",
                100.0 * m,
                x.wall_time_s / 60.0,
                x.env_steps,
                x.episode
            ),
            None => println!(
                "held-out success never reached {:>3.0} % in the periodic evaluations",
                100.0 * m
            ),
        }
    }
    match outcome.final_eval {
        Some(summary) => {
            println!("{}", summary.to_text());
            println!(
                "run folder {}: config.toml, metrics.csv, checkpoint/, {}, {}, {}",
                run_dir.display(),
                brickgrasp::run_dir::FINAL_EVAL_CSV,
                brickgrasp::run_dir::FINAL_EVAL_JSON,
                brickgrasp::run_dir::DONE
            );
        }
        None => {
            let code = stopped_exit_code();
            println!(
                "stopped early (exit code {code}); continue with: brickgrasp train --resume {}",
                run_dir.display()
            );
            // Non-zero, so a scheduler or script sees the budget unfinished; the
            // checkpoint is written and every file closed (train::run has returned).
            std::process::exit(code);
        }
    }
    Ok(())
}

pub fn run(args: &TrainArgs) -> Result<()> {
    let (mut cfg, run_dir, start) = resolve(args)?;
    set_threads(&mut cfg);
    let make = brickgrasp::task::env_factory(&cfg)?;
    train_on(&cfg, &make, &run_dir, start)
}
