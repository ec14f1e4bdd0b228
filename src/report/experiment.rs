//! The comparison as a set of ordinary `train` runs: one run folder per (algorithm, seed)
//! under the experiment folder, each trained by a child process of the same binary, so a
//! run can be resumed, inspected or re-evaluated like any other. A run with `done.json`
//! is skipped, one with a checkpoint is resumed, a missing one is started, and a folder
//! with neither (killed before its first checkpoint) is moved to `stale/` and restarted.
//!
//! Beyond one machine the same commands are written out as a Slurm array script or a
//! GNU parallel job list ([`emit_jobs`]); scheduling is left to those tools.

use super::runs::run_name;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// The study's comparison: the baseline and the two variants.
pub const DEFAULT_ALGOS: &str = "sac,sac-mean,sac-median";

/// File name of the manifest inside the experiment folder.
pub const MANIFEST: &str = "manifest.json";

/// Parse `sac,sac-mean`: names made of lowercase letters, digits and `-` (they become
/// folder names), no duplicates.
pub fn parse_algos(s: &str) -> Result<Vec<String>> {
    let mut out: Vec<String> = Vec::new();
    for a in s.split(',').map(str::trim).filter(|a| !a.is_empty()) {
        if !a
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        {
            return Err(Error::InvalidArgument {
                name: "algos",
                reason: format!("`{a}` may only use a-z, 0-9 and -"),
            });
        }
        if out.iter().any(|o| o == a) {
            return Err(Error::InvalidArgument {
                name: "algos",
                reason: format!("`{a}` is listed twice"),
            });
        }
        out.push(a.to_string());
    }
    if out.is_empty() {
        return Err(Error::InvalidArgument {
            name: "algos",
            reason: "no algorithm given".into(),
        });
    }
    Ok(out)
}

/// Parse seeds: a count `5` (seeds 0..5), a range `3..8` (3 to 7) or a list `0,4,9`.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let bad = |reason: String| Error::InvalidArgument {
        name: "seeds",
        reason,
    };
    let num = |t: &str| -> Result<u64> {
        t.trim()
            .parse()
            .map_err(|_| bad(format!("`{}` is not a non-negative integer", t.trim())))
    };
    let s = s.trim();
    let seeds: Vec<u64> = if let Some((a, b)) = s.split_once("..") {
        let (a, b) = (num(a)?, num(b)?);
        if b <= a {
            return Err(bad(format!("range {a}..{b} is empty")));
        }
        (a..b).collect()
    } else if s.contains(',') {
        let v: Vec<u64> = s
            .split(',')
            .filter(|t| !t.trim().is_empty())
            .map(num)
            .collect::<Result<_>>()?;
        let mut sorted = v.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != v.len() {
            return Err(bad(format!("`{s}` lists a seed twice")));
        }
        v
    } else {
        let n = num(s)?;
        (0..n).collect()
    };
    if seeds.is_empty() {
        return Err(bad("no seed given".into()));
    }
    Ok(seeds)
}

/// Threads per training when `jobs` run at once on `cores` cores (at least 1).
pub fn threads_per_job(jobs: usize, cores: usize) -> usize {
    (cores / jobs.max(1)).max(1)
}

/// Where a run stands on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunState {
    /// No folder yet: start it.
    Absent,
    /// A checkpoint but no `done.json`: resume it.
    Unfinished,
    /// A folder with neither (the training died before its first checkpoint): nothing
    /// to resume, and `train` will not start over a folder holding a run, so it is moved
    /// to `<out>/stale/` and started afresh.
    NoCheckpoint,
    /// `done.json` present: nothing to do.
    Done,
}

/// The file whose presence makes a run resumable (written last by a checkpoint).
pub const CHECKPOINT_MARKER: &str = "checkpoint/meta.json";

/// The state of the run folder `dir`.
pub fn run_state(dir: &Path) -> RunState {
    if dir.join("done.json").is_file() {
        RunState::Done
    } else if dir.join(CHECKPOINT_MARKER).is_file() {
        RunState::Unfinished
    } else if dir.exists() {
        RunState::NoCheckpoint
    } else {
        RunState::Absent
    }
}

/// Move a run folder without a checkpoint to `<out>/stale/<name>-<unix time>` and
/// return the new place.
pub fn move_stale(out: &Path, dir: &Path) -> Result<PathBuf> {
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

/// One training of the experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    pub algo: String,
    pub seed: u64,
    /// The run folder, `<out>/<algo>-s<seed>`.
    pub dir: PathBuf,
    /// Training budget in episodes; `None` = the config's (or `steps`).
    pub episodes: Option<u64>,
    /// Training budget in env steps instead of episodes.
    pub steps: Option<u64>,
    /// Threads the training may use.
    pub threads: usize,
    /// Parallel worlds per training; `None` = the config's.
    pub worlds: Option<usize>,
    /// `train --task` (the environment); `None` = train's default, the study's task.
    pub task: Option<String>,
    /// Config file for a fresh run (a resumed run keeps its own).
    pub config: Option<PathBuf>,
    /// What the folder looked like when the experiment started.
    pub state: RunState,
}

impl RunSpec {
    /// Folder name, `<algo>-s<seed>`.
    pub fn name(&self) -> String {
        run_name(&self.algo, self.seed)
    }
}

/// The `train` arguments for `spec` (without the program): a fresh run with
/// `--algo --seed --out`, an unfinished one with `--resume` (which keeps the run's own
/// algorithm, seed and config). `threads` is passed as text so job scripts can put a
/// shell variable there.
pub fn train_args(spec: &RunSpec, threads: &str) -> Vec<String> {
    let dir = spec.dir.display().to_string();
    let mut a: Vec<String> = vec!["train".into()];
    match spec.state {
        RunState::Unfinished => {
            a.extend(["--resume".into(), dir]);
        }
        RunState::Absent | RunState::NoCheckpoint | RunState::Done => {
            a.extend([
                "--algo".into(),
                spec.algo.clone(),
                "--seed".into(),
                spec.seed.to_string(),
                "--out".into(),
                dir,
            ]);
            if let Some(c) = &spec.config {
                a.extend(["--config".into(), c.display().to_string()]);
            }
        }
    }
    if let Some(n) = spec.episodes {
        a.extend(["--episodes".into(), n.to_string()]);
    }
    if let Some(n) = spec.steps {
        a.extend(["--steps".into(), n.to_string()]);
    }
    if let Some(w) = spec.worlds {
        a.extend(["--worlds".into(), w.to_string()]);
    }
    if let Some(t) = &spec.task {
        a.extend(["--task".into(), t.clone()]);
    }
    a.extend(["--threads".into(), threads.to_string()]);
    a
}

/// What an experiment is to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentPlan {
    /// The experiment folder.
    pub out: PathBuf,
    pub algos: Vec<String>,
    pub seeds: Vec<u64>,
    /// Training episodes per run; `None` = the config's.
    pub episodes: Option<u64>,
    /// Training env steps per run instead of episodes.
    pub steps: Option<u64>,
    /// Parallel worlds per training; `None` = the config's.
    pub worlds: Option<usize>,
    /// `train --task`; `None` = the study's task.
    pub task: Option<String>,
    /// Config file handed to every fresh run.
    pub config: Option<PathBuf>,
    /// Trainings at once.
    pub jobs: usize,
    /// Threads per training.
    pub threads_per_job: usize,
}

impl ExperimentPlan {
    /// One spec per (algorithm, seed), algorithm-major, with the state found on disk.
    pub fn specs(&self) -> Vec<RunSpec> {
        let mut v = Vec::new();
        for algo in &self.algos {
            for &seed in &self.seeds {
                let dir = self.out.join(run_name(algo, seed));
                v.push(RunSpec {
                    algo: algo.clone(),
                    seed,
                    state: run_state(&dir),
                    dir,
                    episodes: self.episodes,
                    steps: self.steps,
                    threads: self.threads_per_job,
                    worlds: self.worlds,
                    task: self.task.clone(),
                    config: self.config.clone(),
                });
            }
        }
        v
    }

    /// Check the plan before anything is launched.
    pub fn validate(&self) -> Result<()> {
        if self.algos.is_empty() || self.seeds.is_empty() {
            return Err(Error::InvalidArgument {
                name: "algos/seeds",
                reason: "the experiment has no runs".into(),
            });
        }
        if self.jobs == 0 {
            return Err(Error::InvalidArgument {
                name: "jobs",
                reason: "must be at least 1".into(),
            });
        }
        if self.threads_per_job == 0 {
            return Err(Error::InvalidArgument {
                name: "threads",
                reason: "must be at least 1".into(),
            });
        }
        if self.episodes == Some(0) || self.steps == Some(0) || self.worlds == Some(0) {
            return Err(Error::InvalidArgument {
                name: "episodes/steps/worlds",
                reason: "must be at least 1".into(),
            });
        }
        if self.episodes.is_some() && self.steps.is_some() {
            return Err(Error::InvalidArgument {
                name: "episodes/steps",
                reason: "give the budget in episodes or in steps, not both".into(),
            });
        }
        Ok(())
    }

    /// The config as TOML text: the file's own text, or the defaults.
    pub fn config_toml(&self) -> Result<String> {
        match &self.config {
            Some(p) => {
                // Parse it now so a bad file fails before any run starts.
                crate::config::Config::load(p)?;
                std::fs::read_to_string(p).map_err(|e| Error::io("read config", p, e))
            }
            None => crate::config::Config::default().to_toml(),
        }
    }

    /// Log file of a run (outside the run folder, which belongs to `train`).
    pub fn log_path(&self, spec: &RunSpec) -> PathBuf {
        self.out.join("logs").join(format!("{}.log", spec.name()))
    }
}

/// Status of one run in the manifest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunStatus {
    /// Not started (yet, or the experiment was stopped first).
    Pending,
    Running,
    /// Trained by this invocation.
    Done,
    /// Already finished before this invocation; skipped.
    AlreadyDone,
    /// The training exited with an error.
    Failed,
    /// The training was stopped by Ctrl-C; resumable.
    Interrupted,
    /// Written into a job script for an external scheduler.
    Emitted,
}

/// One run as recorded in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub algo: String,
    pub seed: u64,
    /// Folder name inside the experiment folder.
    pub dir: String,
    pub status: RunStatus,
    /// Launched with `--resume`.
    pub resumed: bool,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// Wall time of this invocation's training, s.
    pub wall_s: Option<f64>,
    /// Why it failed, or the command it was given.
    pub message: Option<String>,
}

/// What an experiment ran: written to `<out>/manifest.json` at the start and after every
/// change, so an interrupted experiment still says what happened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub algorithms: Vec<String>,
    pub seeds: Vec<u64>,
    /// Episodes per run; `None` = the config's.
    pub episodes: Option<u64>,
    /// Env steps per run, when the budget is in steps.
    #[serde(default)]
    pub steps: Option<u64>,
    /// Worlds per training, when overridden.
    #[serde(default)]
    pub worlds: Option<usize>,
    /// `train --task`, when given.
    #[serde(default)]
    pub task: Option<String>,
    /// The config file given, if any.
    pub config_path: Option<String>,
    /// The config as TOML text (the file's text, or the defaults).
    pub config_toml: String,
    /// `git describe --always --dirty` of the source tree, or the crate version.
    pub code_version: String,
    pub crate_version: String,
    /// "local", "slurm" or "parallel".
    pub launcher: String,
    /// The binary that trains.
    pub program: String,
    pub jobs: usize,
    pub threads_per_job: usize,
    pub started_at: String,
    pub finished_at: Option<String>,
    pub runs: Vec<RunRecord>,
}

impl Manifest {
    /// Read `<dir>/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io("read", &path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Json {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// Write `<dir>/manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(MANIFEST);
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Json {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        write_atomic(&path, text.as_bytes())
    }

    /// Runs with `status`.
    pub fn count(&self, status: RunStatus) -> usize {
        self.runs.iter().filter(|r| r.status == status).count()
    }
}

/// The source version: `git describe --always --dirty` in the source tree when git and
/// the tree are there, else the crate version.
pub fn code_version() -> String {
    let out = std::process::Command::new("git")
        .args([
            "-C",
            env!("CARGO_MANIFEST_DIR"),
            "describe",
            "--always",
            "--dirty",
        ])
        .stderr(std::process::Stdio::null())
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let s = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if s.is_empty() {
                format!("brickgrasp {}", env!("CARGO_PKG_VERSION"))
            } else {
                format!("git {s}")
            }
        }
        _ => format!("brickgrasp {}", env!("CARGO_PKG_VERSION")),
    }
}

/// UTC time as RFC 3339, e.g. `2024-06-01T12:00:00Z`.
pub fn utc_rfc3339(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian, 400-year eras).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn now() -> String {
    utc_rfc3339(SystemTime::now())
}

/// Starts one training and waits for it. `Err` means the training failed; its message
/// goes into the manifest.
pub trait Launcher: Sync {
    fn launch(&self, spec: &RunSpec, args: &[String], log: &Path) -> Result<()>;
    /// The program named in the manifest.
    fn program(&self) -> String;
}

/// Runs `program train ...` as a child process, stdout and stderr appended to the log.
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
    fn launch(&self, spec: &RunSpec, args: &[String], log: &Path) -> Result<()> {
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
        let status = std::process::Command::new(&self.program)
            .args(args)
            .stdin(std::process::Stdio::null())
            .stdout(file)
            .stderr(err_file)
            .status()
            .map_err(|e| Error::io("start", &self.program, e))?;
        if status.success() {
            Ok(())
        } else {
            Err(Error::Run {
                path: spec.dir.clone(),
                reason: format!("training exited with {status}; see {}", log.display()),
            })
        }
    }

    fn program(&self) -> String {
        self.program.display().to_string()
    }
}

/// Progress of an experiment, for the command line to show.
#[derive(Debug)]
pub enum Event<'a> {
    /// Already finished; not launched.
    Skipped(&'a RunSpec),
    Started(&'a RunSpec),
    Finished(&'a RunSpec, &'a RunRecord),
}

fn new_manifest(
    plan: &ExperimentPlan,
    specs: &[RunSpec],
    launcher: &str,
    program: String,
) -> Result<Manifest> {
    Ok(Manifest {
        algorithms: plan.algos.clone(),
        seeds: plan.seeds.clone(),
        episodes: plan.episodes,
        steps: plan.steps,
        worlds: plan.worlds,
        task: plan.task.clone(),
        config_path: plan.config.as_ref().map(|p| p.display().to_string()),
        config_toml: plan.config_toml()?,
        code_version: code_version(),
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        launcher: launcher.to_string(),
        program,
        jobs: plan.jobs,
        threads_per_job: plan.threads_per_job,
        started_at: now(),
        finished_at: None,
        runs: specs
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
            .collect(),
    })
}

/// Run every unfinished training of `plan`, `plan.jobs` at a time, through `launcher`.
/// Finished runs are skipped, unfinished ones resumed. When `stop` becomes true no new
/// training starts (running ones are left to finish or checkpoint). A failed training does
/// not stop the others: check the returned manifest.
pub fn run_experiment(
    plan: &ExperimentPlan,
    launcher: &dyn Launcher,
    stop: &AtomicBool,
    on_event: &(dyn Fn(Event<'_>) + Sync),
) -> Result<Manifest> {
    plan.validate()?;
    std::fs::create_dir_all(&plan.out).map_err(|e| Error::io("create folder", &plan.out, e))?;
    let specs = plan.specs();
    let manifest = new_manifest(plan, &specs, "local", launcher.program())?;
    manifest.write(&plan.out)?;
    for s in specs.iter().filter(|s| s.state == RunState::Done) {
        on_event(Event::Skipped(s));
    }
    let todo: Vec<usize> = (0..specs.len())
        .filter(|&i| specs[i].state != RunState::Done)
        .collect();
    let manifest = Mutex::new(manifest);
    // The first write error stops new launches and is returned at the end.
    let write_error: Mutex<Option<Error>> = Mutex::new(None);
    let update = |i: usize, f: &dyn Fn(&mut RunRecord)| -> RunRecord {
        let mut m = manifest.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut m.runs[i]);
        if let Err(e) = m.write(&plan.out) {
            write_error
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(e);
            stop.store(true, Ordering::SeqCst);
        }
        m.runs[i].clone()
    };
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..plan.jobs.min(todo.len()) {
            scope.spawn(|| loop {
                if stop.load(Ordering::SeqCst) {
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
                    _ => launcher.launch(spec, &args, &plan.log_path(spec)),
                }
                .and_then(|()| {
                    // `train` also exits cleanly when stopped early (checkpoint written):
                    // only done.json says the run is complete.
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
    m.write(&plan.out)?;
    Ok(m)
}

/// Job-list formats for external schedulers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobsFormat {
    /// A Slurm array script, one array task per (algorithm, seed).
    Slurm,
    /// A GNU parallel job list, one command per line.
    Parallel,
}

/// What [`emit_jobs`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct EmittedJobs {
    pub path: PathBuf,
    /// How many runs the file covers (finished ones included: they exit at once).
    pub runs: usize,
    /// How to submit it and then build the report, for the user.
    pub instructions: String,
}

/// Shell-quote a word unless it is plainly safe. `"$THREADS"` passes through.
fn sq(s: &str) -> String {
    if s == THREADS_VAR {
        return s.to_string();
    }
    let safe = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_./:=+-@%,".contains(&b));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

const THREADS_VAR: &str = "\"$THREADS\"";

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).map_err(|e| Error::io("resolve", p, e))
}

/// The fresh and the resume command of a run, quoted for the shell.
fn resumable_command(program: &str, spec: &RunSpec, threads: &str) -> (Vec<String>, Vec<String>) {
    let mut fresh = spec.clone();
    fresh.state = RunState::Absent;
    let mut resume = spec.clone();
    resume.state = RunState::Unfinished;
    let q = |s: &RunSpec| {
        let mut v = vec![sq(program)];
        v.extend(train_args(s, threads).iter().map(|a| sq(a)));
        v
    };
    (q(&fresh), q(&resume))
}

/// Write a Slurm array script (`jobs.slurm`) or a GNU parallel job list (`jobs.txt`) for
/// `plan` into its folder, with absolute paths so it runs from anywhere on a shared file
/// system, plus the manifest. Every command skips a finished run and resumes an unfinished
/// one, so the whole file can be resubmitted.
pub fn emit_jobs(plan: &ExperimentPlan, format: JobsFormat, program: &Path) -> Result<EmittedJobs> {
    plan.validate()?;
    let out = absolute(&plan.out)?;
    let program = absolute(program)?.display().to_string();
    let config = plan.config.as_deref().map(absolute).transpose()?;
    let abs_plan = ExperimentPlan {
        out: out.clone(),
        config,
        ..plan.clone()
    };
    std::fs::create_dir_all(out.join("logs"))
        .map_err(|e| Error::io("create folder", out.join("logs"), e))?;
    let specs = abs_plan.specs();
    let n = specs.len();
    let t = plan.threads_per_job;
    let outq = sq(&out.display().to_string());
    let (path, text, instructions, launcher) = match format {
        JobsFormat::Slurm => {
            let mut s = String::from("#!/bin/bash\n");
            s.push_str(&format!(
                "#SBATCH --job-name=brickgrasp-experiment\n#SBATCH --array=0-{}\n#SBATCH --cpus-per-task={t}\n#SBATCH --output={}/logs/slurm-%A_%a.log\n",
                n - 1,
                out.display()
            ));
            s.push_str(&format!(
                "# {n} trainings of the experiment in {}: one array task per (algorithm, seed).\n\
                 # A task does nothing for a finished run (done.json) and resumes an unfinished\n\
                 # one, so the array can be resubmitted after a time limit or preemption.\n\
                 set -euo pipefail\n\
                 STALE={outq}/stale\n\
                 BRICKGRASP=\"${{BRICKGRASP:-{}}}\"\n\
                 THREADS=\"${{SLURM_CPUS_PER_TASK:-{t}}}\"\n\
                 case \"${{SLURM_ARRAY_TASK_ID:?submit with sbatch}}\" in\n",
                out.display(),
                program
            ));
            for (i, spec) in specs.iter().enumerate() {
                let (fresh, resume) = resumable_command("$BRICKGRASP", spec, THREADS_VAR);
                s.push_str(&format!(
                    "  {i}) DIR={}\n     FRESH=({})\n     RESUME=({}) ;;\n",
                    sq(&spec.dir.display().to_string()),
                    fresh[1..].join(" "),
                    resume[1..].join(" ")
                ));
            }
            s.push_str(
                "  *) echo \"no run for array index $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;\nesac\n\
                 if [ -f \"$DIR/done.json\" ]; then echo \"$DIR is done\"; exit 0; fi\n\
                 if [ -f \"$DIR/checkpoint/meta.json\" ]; then exec \"$BRICKGRASP\" \"${RESUME[@]}\"; fi\n\
                 # Died before its first checkpoint: keep it aside, start over.\n\
                 if [ -e \"$DIR\" ]; then mkdir -p \"$STALE\"; mv \"$DIR\" \"$STALE/$(basename \"$DIR\")-$(date +%s)\"; fi\n\
                 exec \"$BRICKGRASP\" \"${FRESH[@]}\"\n",
            );
            let path = out.join("jobs.slurm");
            let how = format!(
                "submit:   sbatch {}\nafterwards: {} experiment --aggregate-only --out {outq}",
                sq(&path.display().to_string()),
                sq(&program)
            );
            (path, s, how, "slurm")
        }
        JobsFormat::Parallel => {
            let mut s = String::new();
            for spec in &specs {
                let t = t.to_string();
                let (fresh, resume) = resumable_command(&program, spec, &t);
                let dir = sq(&spec.dir.display().to_string());
                let done = sq(&spec.dir.join("done.json").display().to_string());
                let ck = sq(&spec.dir.join(CHECKPOINT_MARKER).display().to_string());
                let stale = sq(&out.join("stale").display().to_string());
                let aside = sq(&out.join("stale").join(spec.name()).display().to_string());
                s.push_str(&format!(
                    "if [ -f {done} ]; then echo {dir} is done; elif [ -f {ck} ]; then {}; else if [ -e {dir} ]; then mkdir -p {stale} && mv {dir} {aside}-$(date +%s); fi; {}; fi\n",
                    resume.join(" "),
                    fresh.join(" ")
                ));
            }
            let path = out.join("jobs.txt");
            let how = format!(
                "run:      parallel --jobs {} --joblog {}/logs/parallel.joblog < {}\n\
                 (several machines sharing this folder: add --sshloginfile HOSTS)\n\
                 afterwards: {} experiment --aggregate-only --out {outq}",
                plan.jobs,
                out.display(),
                sq(&path.display().to_string()),
                sq(&program)
            );
            (path, s, how, "parallel")
        }
    };
    write_atomic(&path, text.as_bytes())?;
    #[cfg(unix)]
    if format == JobsFormat::Slurm {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755));
    }
    let mut m = new_manifest(&abs_plan, &specs, launcher, program)?;
    for r in m.runs.iter_mut().filter(|r| r.status == RunStatus::Pending) {
        r.status = RunStatus::Emitted;
    }
    m.write(&out)?;
    Ok(EmittedJobs {
        path,
        runs: n,
        instructions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_as_count_range_or_list() {
        assert_eq!(parse_seeds("3").expect("count"), vec![0, 1, 2]);
        assert_eq!(parse_seeds("2..5").expect("range"), vec![2, 3, 4]);
        assert_eq!(parse_seeds("7,1").expect("list"), vec![7, 1]);
        for bad in ["0", "5..5", "1,1", "x", "-1"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn algos_are_folder_safe_and_unique() {
        assert_eq!(
            parse_algos(DEFAULT_ALGOS).expect("default"),
            vec!["sac", "sac-mean", "sac-median"]
        );
        for bad in ["", "sac,sac", "SAC", "sac/../x"] {
            assert!(parse_algos(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn rfc3339_of_known_instants() {
        let t = |s: u64| utc_rfc3339(UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(t(0), "1970-01-01T00:00:00Z");
        assert_eq!(t(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(t(1_717_243_199), "2024-06-01T11:59:59Z");
    }

    #[test]
    fn threads_split_the_cores() {
        assert_eq!(threads_per_job(3, 16), 5);
        assert_eq!(threads_per_job(4, 2), 1);
        assert_eq!(threads_per_job(0, 8), 8);
    }

    #[test]
    fn quoting_is_shell_safe() {
        assert_eq!(sq("runs/exp-a"), "runs/exp-a");
        assert_eq!(sq("my dir"), "'my dir'");
        assert_eq!(sq("it's"), r"'it'\''s'");
    }
}
