//! `manifest.json`: what an experiment ran and how each run ended, and the source
//! version it ran.

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::run_dir::RunState;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::SystemTime;

/// File name of the manifest inside the experiment folder.
pub const MANIFEST: &str = "manifest.json";
/// [`Manifest::format`] of this build: a budget flag alone is the whole budget.
pub const MANIFEST_FORMAT: u32 = 1;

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
    /// The training was stopped by Ctrl-C or SIGTERM; resumable.
    Interrupted,
    /// Written into a job script for an external scheduler.
    Emitted,
}

/// Where the experiment as a whole stands, in the manifest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExperimentStatus {
    /// `experiment` is training the runs on this machine.
    Running,
    /// Written into job files for a scheduler; the runs are (to be) trained there.
    Submitted,
    /// Every run is done.
    Done,
    /// The runs have ended (or the experiment stopped), some not done: failed,
    /// interrupted, or never started.
    Incomplete,
}

/// One run as recorded in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Algorithm name (`sac`, `sac-mean`, `sac-median`).
    pub algo: String,
    /// The run's root seed.
    pub seed: u64,
    /// Folder name inside the experiment folder.
    pub dir: String,
    pub status: RunStatus,
    /// Launched with `--resume`.
    pub resumed: bool,
    /// When this invocation started the run, UTC (RFC 3339).
    pub started_at: Option<String>,
    /// When it ended (done, failed or interrupted), UTC (RFC 3339).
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
    /// Version of the manifest's meaning; 0 (absent) for manifests written before it.
    /// Under 0, `--episodes`/`--steps` kept the config's time budget beside them.
    #[serde(default)]
    pub format: u32,
    /// Algorithms compared, baseline first.
    pub algorithms: Vec<String>,
    /// Root seeds of every invocation in this folder. Each invocation runs every pair of
    /// its own algorithms and seeds, so not every pair of these lists need have a run.
    pub seeds: Vec<u64>,
    /// Episodes, steps, worlds and task handed to every run (`None` = train's own).
    #[serde(flatten)]
    pub budget: super::RunBudget,
    /// The config file given, if any.
    pub config_path: Option<String>,
    /// The config as TOML text (the file's text, or the defaults).
    pub config_toml: String,
    /// The source the experiment's binary was built from ([`crate::version::code_version`]).
    pub code_version: String,
    /// The crate's version (Cargo.toml).
    pub crate_version: String,
    /// "local", "slurm" or "parallel".
    pub launcher: String,
    /// The binary that trains.
    pub program: String,
    /// Trainings run at once.
    pub jobs: usize,
    /// Threads per training.
    pub threads_per_job: usize,
    /// When the experiment started, UTC (RFC 3339).
    pub started_at: String,
    /// When the experiment ended (for job files: when the report job closed the
    /// manifest); `None` while it runs (or when its process was killed).
    pub finished_at: Option<String>,
    /// Where it stands; absent in manifests written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<ExperimentStatus>,
    /// Every run of this invocation's plan, in launch order.
    pub runs: Vec<RunRecord>,
    /// The runs of earlier invocations in this folder that this one did not plan, as
    /// they were last recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub earlier_runs: Vec<RunRecord>,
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

    /// [`ExperimentStatus::Done`] when every run is done (now or before), else
    /// [`ExperimentStatus::Incomplete`].
    pub fn outcome(&self) -> ExperimentStatus {
        let done = |r: &RunRecord| matches!(r.status, RunStatus::Done | RunStatus::AlreadyDone);
        if self.runs.iter().all(done) {
            ExperimentStatus::Done
        } else {
            ExperimentStatus::Incomplete
        }
    }

    /// Record how each run not yet recorded as done ended, from its folder under `out`
    /// (done.json: done, at that file's time; a checkpoint: interrupted; a folder with
    /// neither, or none at all for a run handed to a scheduler: failed), then the
    /// experiment's status and finish time. For runs trained elsewhere (job files), once
    /// they have all ended.
    pub fn close_from_folders(&mut self, out: &Path) {
        for r in &mut self.runs {
            if matches!(r.status, RunStatus::Done | RunStatus::AlreadyDone) {
                continue;
            }
            let dir = out.join(&r.dir);
            let (status, message) = match RunState::of(&dir) {
                RunState::Done => {
                    r.finished_at = std::fs::metadata(dir.join(crate::run_dir::DONE))
                        .and_then(|m| m.modified())
                        .map(utc_rfc3339)
                        .ok()
                        .or_else(|| r.finished_at.take());
                    (RunStatus::Done, None)
                }
                RunState::Unfinished => (
                    RunStatus::Interrupted,
                    Some("stopped with a checkpoint before its budget: submit (or run) again to resume"),
                ),
                RunState::NoCheckpoint => (
                    RunStatus::Failed,
                    Some("ended before its first checkpoint (see its log in logs/)"),
                ),
                // Not started by a local experiment that was stopped: still to come.
                RunState::Absent if r.status == RunStatus::Pending => continue,
                RunState::Absent => (
                    RunStatus::Failed,
                    Some("no run folder: the training never started (see logs/)"),
                ),
            };
            if status != r.status {
                r.status = status;
                r.message = message.map(String::from).or(r.message.take());
            }
        }
        self.finished_at = Some(now());
        self.status = Some(self.outcome());
    }
}

/// The experiment folder `out`'s manifest with every run's end recorded
/// ([`Manifest::close_from_folders`]), written back; `None` where there is no manifest.
/// Refused while an `experiment` uses the folder (it writes the manifest itself).
pub fn close_manifest(out: &Path) -> Result<Option<Manifest>> {
    if !out.join(MANIFEST).is_file() {
        return Ok(None);
    }
    let _lock = crate::fsutil::lock_or_else(&out.join(super::EXPERIMENT_LOCK), || {
        Error::InvalidArgument {
            name: "experiment",
            reason: format!(
                "{} is in use by an experiment, which records its runs itself",
                out.display()
            ),
        }
    })?;
    let mut m = Manifest::read(out)?;
    m.close_from_folders(out);
    m.write(out)?;
    Ok(Some(m))
}

use crate::civil_time::utc_rfc3339;

pub(super) fn now() -> String {
    utc_rfc3339(SystemTime::now())
}
