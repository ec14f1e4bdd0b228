//! `brickgrasp experiment`: the study's comparison. Trains every (algorithm, seed) as an
//! ordinary run folder (a child `brickgrasp train` each), then builds the report; or
//! writes a Slurm / GNU parallel job file instead; or only aggregates what is there.

use anyhow::{bail, Context, Result};
use brickgrasp::experiment::{
    self, emit_jobs_with, parse_algos, parse_seeds, run_experiment, Event, ExperimentPlan,
    JobsFormat, Manifest, ProcessLauncher, RunBudget, RunStatus, SlurmOptions, DEFAULT_ALGOS,
};
use brickgrasp::report::runs::last_episode;
use brickgrasp::report::ReportOptions;
use brickgrasp::run_dir::RunState;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum EmitJobs {
    /// A Slurm array script (jobs.slurm), one task per (algorithm, seed), the report
    /// as a job after it (report.slurm), and submit.sh, which submits both.
    Slurm,
    /// A GNU parallel job list (jobs.txt), one command per line.
    Parallel,
}

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// Algorithms, comma-separated; the first is the baseline of the comparison.
    #[arg(long, default_value = DEFAULT_ALGOS)]
    pub algos: String,
    /// Seeds: a count (5 = seeds 0 to 4), a range (3..8) or a list (0,4,9).
    #[arg(long, default_value = "5")]
    pub seeds: String,
    #[command(flatten)]
    pub budget: RunBudget,
    /// Experiment folder: one run folder per (algorithm, seed), manifest, logs, report.
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// Trainings at once on this machine.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Threads per training (default: cores / jobs).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Config file for every run (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write a job file for a scheduler into the experiment folder instead of training.
    #[arg(long, value_enum, conflicts_with = "aggregate_only")]
    pub emit_jobs: Option<EmitJobs>,
    /// What the Slurm jobs ask for (with --emit-jobs slurm only).
    #[command(flatten)]
    pub slurm: SlurmOptions,
    /// Build the report from the run folders already there, and record in the manifest
    /// how each run ended; train nothing.
    #[arg(long)]
    pub aggregate_only: bool,
    /// Trailing smoothing window of the curves, in evaluation points (1 = none).
    #[arg(long, default_value_t = 1)]
    pub smooth: usize,
    /// The binary that trains (default: this one).
    #[arg(long, hide = true)]
    pub train_bin: Option<PathBuf>,
}

fn plan(args: &ExperimentArgs) -> Result<ExperimentPlan> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    if args.jobs == 0 {
        bail!("--jobs 0: must be at least 1");
    }
    if args.jobs > cores {
        eprintln!(
            "warning: --jobs {} is more than the {cores} cores here; each training gets 1 thread",
            args.jobs
        );
    }
    let algos = parse_algos(&args.algos)?;
    // The real trainer knows only the named algorithms: refuse others now rather than
    // in every training (or every array task) later.
    if args.train_bin.is_none() {
        for a in &algos {
            brickgrasp::agent::Algo::parse(a)?;
        }
    }
    let plan = ExperimentPlan {
        out: args.out.clone(),
        algos,
        seeds: parse_seeds(&args.seeds)?,
        budget: args.budget.clone(),
        config: args.config.clone(),
        jobs: args.jobs,
        threads_per_job: args
            .threads
            .unwrap_or_else(|| experiment::threads_per_job(args.jobs, cores)),
    };
    // Refuse a bad plan before printing it as if it were starting.
    plan.validate()?;
    Ok(plan)
}

fn launcher(args: &ExperimentArgs) -> Result<ProcessLauncher> {
    match &args.train_bin {
        Some(p) => Ok(ProcessLauncher { program: p.clone() }),
        None => Ok(ProcessLauncher::current_exe()?),
    }
}

/// The Slurm flags given, if `--emit-jobs slurm` is not: they would be ignored.
fn refuse_stray_slurm_flags(args: &ExperimentArgs) -> Result<()> {
    if !args.slurm.any() || matches!(args.emit_jobs, Some(EmitJobs::Slurm)) {
        return Ok(());
    }
    let o = &args.slurm;
    let given: Vec<&str> = [
        (o.time.is_some(), "--time"),
        (o.mem.is_some(), "--mem"),
        (o.partition.is_some(), "--partition"),
        (o.account.is_some(), "--account"),
        (o.max_running.is_some(), "--max-running"),
    ]
    .into_iter()
    .filter_map(|(g, flag)| g.then_some(flag))
    .collect();
    bail!(
        "{} {} only to --emit-jobs slurm (the Slurm jobs' resources)",
        given.join(", "),
        if given.len() == 1 { "applies" } else { "apply" }
    )
}

/// `--aggregate-only`: record how each run ended in the manifest (the report job of
/// `--emit-jobs slurm` runs this once the array has ended), then build the report.
fn aggregate_only(
    args: &ExperimentArgs,
    report_dir: &std::path::Path,
    opts: &ReportOptions,
) -> Result<()> {
    if !args.out.is_dir() {
        bail!("--out {}: no experiment folder there", args.out.display());
    }
    match experiment::close_manifest(&args.out) {
        Ok(Some(m)) => println!(
            "manifest {}: {} of {} runs done, {} interrupted, {} failed",
            args.out.join(experiment::MANIFEST).display(),
            m.count(RunStatus::Done) + m.count(RunStatus::AlreadyDone),
            m.runs.len(),
            m.count(RunStatus::Interrupted),
            m.count(RunStatus::Failed)
        ),
        Ok(None) => {}
        // The report is still worth building from the folders.
        Err(e) => eprintln!("warning: manifest not updated: {e}"),
    }
    super::plot::report(&args.out, report_dir, opts)?;
    Ok(())
}

pub fn run(args: &ExperimentArgs) -> Result<()> {
    refuse_stray_slurm_flags(args)?;
    let opts = ReportOptions {
        smooth: args.smooth.max(1),
        ..ReportOptions::default()
    };
    let report_dir = args.out.join("report");
    if args.aggregate_only {
        return aggregate_only(args, &report_dir, &opts);
    }
    let plan = plan(args)?;
    let launcher = launcher(args)?;
    if let Some(kind) = args.emit_jobs {
        return write_job_file(&plan, &launcher, kind, &args.slurm);
    }
    let manifest = train_all(&plan, &launcher)?;
    let failed = manifest.count(RunStatus::Failed);
    let interrupted = manifest.count(RunStatus::Interrupted) + manifest.count(RunStatus::Pending);
    println!(
        "trainings: {} done now, {} done before, {failed} failed, {interrupted} not finished; manifest {}",
        manifest.count(RunStatus::Done),
        manifest.count(RunStatus::AlreadyDone),
        plan.out.join(experiment::MANIFEST).display()
    );
    super::plot::report(&plan.out, &report_dir, &opts)?;
    if failed > 0 {
        bail!(
            "{failed} of {} trainings failed (see {} and the logs in {})",
            manifest.runs.len(),
            plan.out.join(experiment::MANIFEST).display(),
            plan.out.join("logs").display()
        );
    }
    if interrupted > 0 {
        bail!(
            "stopped with {interrupted} trainings unfinished; run the same command again to resume"
        );
    }
    Ok(())
}

/// `--emit-jobs`: write the scheduler's job file (and the manifest) instead of training.
fn write_job_file(
    plan: &ExperimentPlan,
    launcher: &ProcessLauncher,
    kind: EmitJobs,
    slurm: &SlurmOptions,
) -> Result<()> {
    let format = match kind {
        EmitJobs::Slurm => JobsFormat::Slurm,
        EmitJobs::Parallel => JobsFormat::Parallel,
    };
    let emitted = emit_jobs_with(plan, format, &launcher.program, slurm)?;
    let also: String = emitted
        .also
        .iter()
        .map(|p| format!(", {}", p.display()))
        .collect();
    println!(
        "wrote {} ({} training{}){also} and {}",
        emitted.path.display(),
        emitted.runs,
        if emitted.runs == 1 { "" } else { "s" },
        plan.out.join(experiment::MANIFEST).display()
    );
    println!("{}", emitted.instructions);
    Ok(())
}

/// Train every unfinished run of `plan` on this machine, with a progress bar, and return
/// the manifest the trainings left.
fn train_all(plan: &ExperimentPlan, launcher: &ProcessLauncher) -> Result<Manifest> {
    let specs = plan.specs();
    let todo: Vec<_> = specs.iter().filter(|s| s.state != RunState::Done).collect();
    println!(
        "experiment {}: {} algorithms x {} seeds = {} trainings ({} already done), {} at a time, {} threads each",
        plan.out.display(),
        plan.algos.len(),
        plan.seeds.len(),
        specs.len(),
        specs.len() - todo.len(),
        plan.jobs,
        plan.threads_per_job
    );
    let stop = stop_on_interrupt()?;
    // Progress in episodes when the budget is known, else in trainings.
    let per_run = plan.budget.limits.episode_limit();
    let bar = progress_bar(per_run, todo.len() as u64)?;
    let finished = AtomicBool::new(false);
    let manifest = std::thread::scope(|scope| {
        if let Some(n) = per_run {
            let (todo, bar, finished) = (&todo, &bar, &finished);
            scope.spawn(move || {
                while !finished.load(Ordering::SeqCst) {
                    let done: u64 = todo
                        .iter()
                        .map(|s| last_episode(&s.dir).unwrap_or(0).min(n))
                        .sum();
                    bar.set_position(done);
                    std::thread::sleep(Duration::from_millis(500));
                }
            });
        }
        let on_event = |e: Event<'_>| show_event(e, &bar, plan, per_run.is_none());
        let r = run_experiment(plan, launcher, &stop, &on_event);
        finished.store(true, Ordering::SeqCst);
        r
    })?;
    bar.finish_and_clear();
    Ok(manifest)
}

/// The flag Ctrl-C raises: start nothing new, and tell the running trainings to
/// checkpoint and end (they are in process groups of their own: this is the one signal
/// they get). A second Ctrl-C exits at once.
fn stop_on_interrupt() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let raised = stop.clone();
    ctrlc::set_handler(move || {
        if raised.swap(true, Ordering::SeqCst) {
            // The trainings were told already and checkpoint on their own.
            eprintln!("second interrupt: exiting; the trainings are finishing their checkpoints");
            std::process::exit(130);
        }
        eprintln!(
            "interrupt: the trainings write their checkpoints and stop (again to exit at once)"
        );
    })
    .context("installing the Ctrl-C handler")?;
    Ok(stop)
}

/// The bar over `trainings` trainings: in episodes when each has a known `per_run`
/// episode budget, else in trainings.
fn progress_bar(per_run: Option<u64>, trainings: u64) -> Result<ProgressBar> {
    Ok(match per_run {
        Some(n) => ProgressBar::new(n * trainings).with_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} episodes  {per_sec}  ETA {eta}  {msg}",
            )?
            .progress_chars("=> "),
        ),
        None => ProgressBar::new(trainings).with_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} trainings  {msg}",
            )?
            .progress_chars("=> "),
        ),
    })
}

/// Tell one training's event above `bar`; `counts_trainings`: the bar advances per
/// finished training (else it follows the episodes).
fn show_event(e: Event<'_>, bar: &ProgressBar, plan: &ExperimentPlan, counts_trainings: bool) {
    match e {
        Event::Skipped(s) => bar.println(format!("{}: already done, skipped", s.name())),
        Event::Started(s) => {
            let how = match s.state {
                RunState::Unfinished => "resuming",
                RunState::NoCheckpoint => {
                    "restarting (no checkpoint to resume; old folder moved to stale/)"
                }
                _ => "starting",
            };
            bar.set_message(s.name());
            bar.println(format!(
                "{}: {how} (log {})",
                s.name(),
                plan.log_path(s).display()
            ));
        }
        Event::Finished(s, rec) => {
            if counts_trainings {
                bar.inc(1);
            }
            let what = match rec.status {
                RunStatus::Done => "done".to_string(),
                _ => format!("{:?}: {}", rec.status, rec.message.as_deref().unwrap_or(""))
                    .to_lowercase(),
            };
            bar.println(format!(
                "{}: {what} after {:.0} s",
                s.name(),
                rec.wall_s.unwrap_or(0.0)
            ));
        }
    }
}
