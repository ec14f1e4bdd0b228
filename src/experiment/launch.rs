//! Running the trainings on this machine: child processes of the same binary, `jobs`
//! at a time, the manifest updated after every change.

use super::*;
use crate::error::{Error, Result};
use crate::run_dir::RunState;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// The state of the run folder `dir`.
pub fn run_state(dir: &Path) -> RunState {
    RunState::of(dir)
}

/// Move a run folder without a checkpoint to `<out>/stale/<name>-<unix time>` and
/// return the new place. A folder a training still writes to (in its first checkpoint
/// period, its lock held) is left where it is: the error says so.
pub fn move_stale(out: &Path, dir: &Path) -> Result<PathBuf> {
    // Taken only to see that it is free: released before the move.
    let busy = || Error::Run {
        path: dir.to_path_buf(),
        reason: format!(
            "has no checkpoint, but a training writes to it (it holds {}): left alone",
            crate::run_dir::LOCK
        ),
    };
    drop(crate::fsutil::lock_or_else(
        &dir.join(crate::run_dir::LOCK),
        busy,
    )?);
    let stale = out.join("stale");
    std::fs::create_dir_all(&stale).map_err(|e| Error::io("create folder", &stale, e))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut to = stale.join(format!("{name}-{secs}"));
    let mut k = 1;
    while to.exists() {
        to = stale.join(format!("{name}-{secs}-{k}"));
        k += 1;
    }
    std::fs::rename(dir, &to).map_err(|e| Error::io("move aside", dir, e))?;
    Ok(to)
}

/// Starts one training and waits for it. `Err` means the training failed; its message
/// goes into the manifest. `stop` turns true when the experiment is asked to stop
/// (Ctrl-C, SIGTERM): the training should then checkpoint and end.
pub trait Launcher: Sync {
    fn launch(&self, spec: &RunSpec, args: &[String], log: &Path, stop: &AtomicBool) -> Result<()>;
    /// The program named in the manifest.
    fn program(&self) -> String;
}

/// Runs `program train ...` as a child process, stdout and stderr appended to the log.
/// On Unix the child has its own process group, so a Ctrl-C at the terminal reaches the
/// experiment alone, and the experiment hands it on as one SIGTERM (which `train` answers
/// with a checkpoint): a signal sent to the experiment's process reaches its trainings,
/// and no training gets two (its second interrupt would exit without a checkpoint).
#[derive(Clone, Debug)]
pub struct ProcessLauncher {
    pub program: PathBuf,
}

impl ProcessLauncher {
    /// The running binary itself.
    pub fn current_exe() -> Result<Self> {
        let program = std::env::current_exe().map_err(|e| Error::io("locate", "current exe", e))?;
        Ok(ProcessLauncher { program })
    }
}

impl Launcher for ProcessLauncher {
    fn launch(&self, spec: &RunSpec, args: &[String], log: &Path, stop: &AtomicBool) -> Result<()> {
        if let Some(dir) = log.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io("create folder", dir, e))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .map_err(|e| Error::io("open log", log, e))?;
        let err_file = file
            .try_clone()
            .map_err(|e| Error::io("open log", log, e))?;
        let mut command = std::process::Command::new(&self.program);
        command
            .args(args)
            .stdin(std::process::Stdio::null())
            .stdout(file)
            .stderr(err_file);
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let mut child = command
            .spawn()
            .map_err(|e| Error::io("start", &self.program, e))?;
        let mut told = false;
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) => {}
                Err(e) => return Err(Error::io("wait for", &self.program, e)),
            }
            if !told && stop.load(Ordering::SeqCst) {
                told = true;
                terminate(&child);
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        };
        // 128 + SIGHUP, SIGINT, SIGTERM: `train` stopped by that signal, checkpoint written.
        let stopped = matches!(status.code(), Some(129 | 130 | EXIT_SIGTERM));
        if status.success() {
            return Ok(());
        }
        let reason = if stopped {
            format!(
                "training stopped by a signal ({status}); resume from its checkpoint; see {}",
                log.display()
            )
        } else {
            format!("training exited with {status}; see {}", log.display())
        };
        Err(Error::Run {
            path: spec.dir.clone(),
            reason,
        })
    }

    fn program(&self) -> String {
        self.program.display().to_string()
    }
}

/// Ask a training to checkpoint and end: SIGTERM to the child's process group, so that a
/// training under a wrapper script (`--train-bin`) is told too. Elsewhere than on Unix
/// there is no such signal to send: the training runs to the end of its budget.
fn terminate(child: &std::process::Child) {
    #[cfg(unix)]
    if let Ok(pid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: kill(2) on the group the child leads (process_group(0)); the child is
        // not yet reaped (try_wait saw it running), so its pid is not reused.
        unsafe {
            libc::kill(-pid, libc::SIGTERM);
        }
    }
    #[cfg(not(unix))]
    let _ = child;
}

/// Progress of an experiment, for the command line to show.
#[derive(Debug)]
pub enum Event<'a> {
    /// Already finished; not launched.
    Skipped(&'a RunSpec),
    Started(&'a RunSpec),
    Finished(&'a RunSpec, &'a RunRecord),
}

/// The manifest of a new invocation of `plan`. The folder's runs were trained with the
/// budget and config of the manifest already there, if one is: an invocation with others
/// is refused, since it would skip those runs as if trained so and record its settings
/// for them. More algorithms or seeds, other jobs or threads are fine, and the earlier
/// manifest's algorithms (its baseline first), seeds and runs outside this plan are kept.
pub(super) fn new_manifest(
    plan: &ExperimentPlan,
    specs: &[RunSpec],
    launcher: &str,
    program: String,
) -> Result<Manifest> {
    let config_toml = plan.config_toml()?;
    let before = if plan.out.join(super::MANIFEST).is_file() {
        Some(Manifest::read(&plan.out)?)
    } else {
        None
    };
    if let Some(before) = &before {
        let before_budget = budget_as_run(before);
        let differs = if before_budget != plan.budget {
            Some(format!(
                "{} (now {})",
                before_budget.describe(),
                plan.budget.describe()
            ))
        } else if before.config_toml != config_toml {
            let defaults = before.config_path.is_none();
            config_difference(&before.config_toml, defaults, &config_toml).map(|what| {
                format!(
                    "another config ({}; now {}: {what})",
                    before.config_path.as_deref().unwrap_or("the defaults"),
                    plan.config
                        .as_ref()
                        .map_or("the defaults".into(), |p| p.display().to_string())
                )
            })
        } else {
            None
        };
        if let Some(what) = differs {
            return Err(Error::InvalidArgument {
                name: "experiment",
                reason: format!(
                    "{} was run with {what}: use another --out, or the same budget and config to go on",
                    plan.out.display()
                ),
            });
        }
    }
    let runs: Vec<RunRecord> = specs
        .iter()
        .map(|s| RunRecord {
            algo: s.algo.clone(),
            seed: s.seed,
            dir: s.name(),
            status: if s.state == RunState::Done {
                RunStatus::AlreadyDone
            } else {
                RunStatus::Pending
            },
            resumed: false,
            started_at: None,
            finished_at: None,
            wall_s: None,
            message: None,
        })
        .collect();
    let (mut algorithms, mut seeds) = (plan.algos.clone(), plan.seeds.clone());
    let mut earlier_runs = Vec::new();
    if let Some(before) = before {
        // The first invocation's order stays: its first algorithm is the report's baseline.
        algorithms = union(before.algorithms, &plan.algos);
        seeds = union(before.seeds, &plan.seeds);
        let planned: Vec<String> = specs.iter().map(RunSpec::name).collect();
        earlier_runs = (before.runs.into_iter().chain(before.earlier_runs))
            .filter(|r| !planned.contains(&r.dir))
            .collect();
    }
    Ok(Manifest {
        format: MANIFEST_FORMAT,
        algorithms,
        seeds,
        budget: plan.budget.clone(),
        config_path: plan.config.as_ref().map(|p| p.display().to_string()),
        config_toml,
        code_version: crate::version::code_version(),
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        launcher: launcher.to_string(),
        program,
        jobs: plan.jobs,
        threads_per_job: plan.threads_per_job,
        started_at: now(),
        finished_at: None,
        status: None,
        runs,
        earlier_runs,
    })
}

/// What differs in meaning between the config the folder's runs were trained with
/// (`before`, as the manifest holds it) and `now`; `None` when only the text does (a
/// comment, the order of keys). The defaults are written out key by key, so a default
/// that changed between builds is named as such; `before_is_defaults` says `before` is
/// such a full write-out (a key missing from it is one its build did not have yet).
fn config_difference(before: &str, before_is_defaults: bool, now: &str) -> Option<String> {
    use crate::config::Config;
    let origin = "manifest.json config_toml";
    let parsed = (
        if before_is_defaults {
            Config::from_saved_toml(before, origin)
        } else {
            Config::from_toml_str(before, origin)
        },
        Config::from_toml_str(now, "the config"),
    );
    let (Ok(before_cfg), Ok(now_cfg)) = parsed else {
        return Some("its text differs".into());
    };
    now_cfg
        .difference(&before_cfg)
        .map(|(key, now, was)| format!("`{key}` is {now}, the runs had {was}"))
}

/// The budget the folder's runs actually had. Before [`MANIFEST_FORMAT`] 1, `--episodes`
/// or `--steps` kept the config's time budget beside them: those runs had `--minutes` of
/// the config too, and going on with the same budget means passing it.
fn budget_as_run(before: &Manifest) -> RunBudget {
    let mut b = before.budget.clone();
    let l = &mut b.limits;
    if before.format == 0 && l.minutes.is_none() && (l.episodes.is_some() || l.steps.is_some()) {
        let minutes = crate::config::Config::from_toml_str(&before.config_toml, "manifest.json")
            .map_or(0.0, |c| c.train.minutes);
        if minutes > 0.0 {
            l.minutes = Some(minutes);
        }
    }
    b
}

/// `first`, then the items of `more` it lacks, in their order.
fn union<T: Clone + PartialEq>(mut first: Vec<T>, more: &[T]) -> Vec<T> {
    for x in more {
        if !first.contains(x) {
            first.push(x.clone());
        }
    }
    first
}

/// Run every unfinished training of `plan`, `plan.jobs` at a time, through `launcher`.
/// Finished runs are skipped, unfinished ones resumed. When `stop` becomes true no new
/// training starts and the launcher tells the running ones to checkpoint and end. A
/// failed training does not stop the others: check the returned manifest. Nor does a
/// failed manifest write stop them: no new training starts, and the error is returned.
pub fn run_experiment(
    plan: &ExperimentPlan,
    launcher: &dyn Launcher,
    stop: &AtomicBool,
    on_event: &(dyn Fn(Event<'_>) + Sync),
) -> Result<Manifest> {
    plan.validate()?;
    let _lock = plan.lock()?;
    let mut specs = plan.specs();
    let mut manifest = new_manifest(plan, &specs, "local", launcher.program())?;
    manifest.status = Some(ExperimentStatus::Running);
    let config = plan.pin_config(&manifest.config_toml)?;
    for s in &mut specs {
        s.config.clone_from(&config);
    }
    manifest.write(&plan.out)?;
    for s in specs.iter().filter(|s| s.state == RunState::Done) {
        on_event(Event::Skipped(s));
    }
    let todo: Vec<usize> = (0..specs.len())
        .filter(|&i| specs[i].state != RunState::Done)
        .collect();
    let manifest = Mutex::new(manifest);
    // The first write error stops new launches (not the running ones) and is returned.
    let write_error: Mutex<Option<Error>> = Mutex::new(None);
    let no_more = AtomicBool::new(false);
    let update = |i: usize, f: &dyn Fn(&mut RunRecord)| -> RunRecord {
        let mut m = manifest.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut m.runs[i]);
        if let Err(e) = m.write(&plan.out) {
            write_error
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(e);
            no_more.store(true, Ordering::SeqCst);
        }
        m.runs[i].clone()
    };
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..plan.jobs.min(todo.len()) {
            scope.spawn(|| loop {
                if stop.load(Ordering::SeqCst) || no_more.load(Ordering::SeqCst) {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(&i) = todo.get(k) else { break };
                let spec = &specs[i];
                let args = train_args(spec, &spec.threads.to_string());
                let moved = if spec.state == RunState::NoCheckpoint {
                    Some(move_stale(&plan.out, &spec.dir))
                } else {
                    None
                };
                update(i, &|r| {
                    r.status = RunStatus::Running;
                    r.resumed = spec.state == RunState::Unfinished;
                    r.started_at = Some(now());
                    r.message = Some(match &moved {
                        Some(Ok(to)) => format!(
                            "{} (a folder without checkpoint was moved to {})",
                            args.join(" "),
                            to.display()
                        ),
                        _ => args.join(" "),
                    });
                });
                on_event(Event::Started(spec));
                let t0 = Instant::now();
                let result = match moved {
                    Some(Err(e)) => Err(e),
                    _ => launcher.launch(spec, &args, &plan.log_path(spec), stop),
                }
                .and_then(|()| {
                    // A stand-in trainer may exit cleanly without finishing: only
                    // done.json says the run is complete.
                    if run_state(&spec.dir) == RunState::Done {
                        Ok(())
                    } else {
                        Err(Error::Run {
                            path: spec.dir.clone(),
                            reason: "training exited without writing done.json (stopped early?)"
                                .into(),
                        })
                    }
                });
                let wall = t0.elapsed().as_secs_f64();
                let rec = update(i, &|r| {
                    r.finished_at = Some(now());
                    r.wall_s = Some(wall);
                    match &result {
                        Ok(()) => r.status = RunStatus::Done,
                        Err(e) => {
                            r.status = if stop.load(Ordering::SeqCst) {
                                RunStatus::Interrupted
                            } else {
                                RunStatus::Failed
                            };
                            r.message = Some(e.to_string());
                        }
                    }
                });
                on_event(Event::Finished(spec, &rec));
            });
        }
    });
    let mut m = manifest.into_inner().unwrap_or_else(|p| p.into_inner());
    if let Some(e) = write_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    m.finished_at = Some(now());
    m.status = Some(m.outcome());
    m.write(&plan.out)?;
    Ok(m)
}
