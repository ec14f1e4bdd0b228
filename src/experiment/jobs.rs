//! Slurm array scripts and GNU parallel job lists, for running an experiment beyond
//! one machine.

use super::*;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::run_dir::{self, RunState};
use std::path::{Path, PathBuf};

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
    /// The other files written beside it (Slurm: `report.slurm`, `submit.sh`).
    pub also: Vec<PathBuf>,
}

/// Shell-quote a word unless it is plainly safe. `"$THREADS"` passes through.
pub(super) fn sq(s: &str) -> String {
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

pub(super) const THREADS_VAR: &str = "\"$THREADS\"";

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).map_err(|e| Error::io("resolve", p, e))
}

/// The fresh and the resume command of a run, quoted for the shell.
pub(super) fn resumable_command(
    program: &str,
    spec: &RunSpec,
    threads: &str,
) -> (Vec<String>, Vec<String>) {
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
    emit_jobs_with(plan, format, program, &SlurmOptions::default())
}

/// [`emit_jobs`] with the resources the Slurm jobs ask for (`slurm`, checked first;
/// ignored by the parallel list). Slurm also gets `report.slurm` (the report as a job
/// depending on the whole array) and `submit.sh` (submits both).
pub fn emit_jobs_with(
    plan: &ExperimentPlan,
    format: JobsFormat,
    program: &Path,
    slurm: &SlurmOptions,
) -> Result<EmittedJobs> {
    plan.validate()?;
    slurm.validate()?;
    let out = absolute(&plan.out)?;
    let program = absolute(program)?.display().to_string();
    let config = plan.config.as_deref().map(absolute).transpose()?;
    let abs_plan = ExperimentPlan {
        out: out.clone(),
        config,
        ..plan.clone()
    };
    let _lock = abs_plan.lock()?;
    std::fs::create_dir_all(out.join("logs"))
        .map_err(|e| Error::io("create folder", out.join("logs"), e))?;
    let mut specs = abs_plan.specs();
    let launcher = match format {
        JobsFormat::Slurm => "slurm",
        JobsFormat::Parallel => "parallel",
    };
    // Checked (config, an earlier manifest) before anything is written.
    let mut m = new_manifest(&abs_plan, &specs, launcher, program.clone())?;
    let config = abs_plan.pin_config(&m.config_toml)?;
    for s in &mut specs {
        s.config.clone_from(&config);
    }
    let n = specs.len();
    let t = plan.threads_per_job;
    let (path, instructions, also) = match format {
        JobsFormat::Slurm => {
            let (files, how) = super::slurm::write_slurm(&specs, &out, &program, t, slurm)?;
            (files.array, how, vec![files.report, files.submit])
        }
        JobsFormat::Parallel => {
            let (path, text, how) = parallel_list(&specs, &out, &program, t, plan.jobs);
            write_atomic(&path, text.as_bytes())?;
            (path, how, Vec::new())
        }
    };
    for r in m.runs.iter_mut().filter(|r| r.status == RunStatus::Pending) {
        r.status = RunStatus::Emitted;
    }
    m.status = Some(ExperimentStatus::Submitted);
    m.write(&out)?;
    Ok(EmittedJobs {
        path,
        runs: n,
        instructions,
        also,
    })
}

/// The GNU parallel job list of `specs` (`threads` threads per training, `jobs` at once)
/// in the experiment folder `out`, training with `program`: its path, its text, and how
/// to run it.
fn parallel_list(
    specs: &[RunSpec],
    out: &Path,
    program: &str,
    threads: usize,
    jobs: usize,
) -> (PathBuf, String, String) {
    let t = threads;
    let outq = sq(&out.display().to_string());
    let mut s = String::new();
    for spec in specs {
        let t = t.to_string();
        let (fresh, resume) = resumable_command(program, spec, &t);
        let dir = sq(&spec.dir.display().to_string());
        let done = sq(&spec.dir.join(run_dir::DONE).display().to_string());
        let ck = sq(&run_dir::checkpoint_meta(&spec.dir).display().to_string());
        let stale = sq(&out.join("stale").display().to_string());
        let aside = sq(&out.join("stale").join(spec.name()).display().to_string());
        let lock = sq(&spec.dir.join(run_dir::LOCK).display().to_string());
        // A folder whose training still writes to it (its lock held) is left alone.
        let busy =
            format!("[ -f {lock} ] && command -v flock >/dev/null && ! flock -n {lock} true");
        s.push_str(&format!(
            "if [ -f {done} ]; then echo {dir} is done; elif [ -f {ck} ]; then {}; elif {busy}; then echo {dir}: a training is writing to it >&2; exit 1; else if [ -e {dir} ]; then mkdir -p {stale} && mv {dir} {aside}-$(date +%s); fi; {}; fi\n",
            resume.join(" "),
            fresh.join(" ")
        ));
    }
    let path = out.join("jobs.txt");
    let how = format!(
        "run:      parallel --jobs {} --joblog {}/logs/parallel.joblog < {}\n\
         (several machines sharing this folder: add --sshloginfile HOSTS)\n\
         afterwards: {} experiment --aggregate-only --out {outq}",
        jobs,
        out.display(),
        sq(&path.display().to_string()),
        sq(program)
    );
    (path, s, how)
}
