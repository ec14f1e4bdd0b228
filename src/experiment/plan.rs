//! What an experiment runs: algorithms, seeds, one [`RunSpec`] per run and the `train`
//! arguments of each.

use super::*;
use crate::error::{Error, Result};
use crate::run_dir::{run_name, RunState};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The study's comparison: the baseline and the two variants.
pub const DEFAULT_ALGOS: &str = "sac,sac-mean,sac-median";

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

/// The most seeds one experiment takes (one training per algorithm and seed).
pub const MAX_SEEDS: u64 = 10_000;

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
        if b - a > MAX_SEEDS {
            return Err(bad(format!(
                "range {a}..{b} holds {} seeds, more than {MAX_SEEDS}",
                b - a
            )));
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
        if n > MAX_SEEDS {
            return Err(bad(format!("{n} seeds is more than {MAX_SEEDS}")));
        }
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

/// The experiment folder's copy of its config file, the one every fresh run is handed.
pub const CONFIG_COPY: &str = "config.toml";
/// Locked by the `experiment` process using the folder.
pub const EXPERIMENT_LOCK: &str = ".lock";

/// What every training of an experiment is handed: its budget, worlds and task; `None`
/// leaves `train`'s own (the config's, the study's reach task). Also the experiment's
/// flags and, flattened, part of its manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct RunBudget {
    /// Episodes, steps or minutes per run.
    #[command(flatten)]
    #[serde(flatten)]
    pub limits: crate::train::Budget,
    /// Parallel worlds per training (default: the config's).
    #[arg(long)]
    #[serde(default)]
    pub worlds: Option<usize>,
    /// Task handed to `train --task` (default: the config's, the study's reach task).
    #[arg(long, value_parser = crate::config::TaskKind::NAMES)]
    #[serde(default)]
    pub task: Option<String>,
}

/// One training of the experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    pub algo: String,
    pub seed: u64,
    /// The run folder, `<out>/<algo>-s<seed>`.
    pub dir: PathBuf,
    pub budget: RunBudget,
    /// Threads the training may use.
    pub threads: usize,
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
    a.extend(spec.budget.train_flags());
    a.extend(["--threads".into(), threads.to_string()]);
    a
}

impl RunBudget {
    /// The `train` flags that hand this budget on (none for `train`'s own).
    pub fn train_flags(&self) -> Vec<String> {
        let mut a = self.limits.flags();
        if let Some(w) = self.worlds {
            a.extend(["--worlds".into(), w.to_string()]);
        }
        if let Some(t) = &self.task {
            a.extend(["--task".into(), t.clone()]);
        }
        a
    }

    /// The flags as one phrase for messages.
    pub(super) fn describe(&self) -> String {
        match self.train_flags() {
            f if f.is_empty() => "train's own budget".into(),
            f => f.join(" "),
        }
    }
}

/// What an experiment is to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentPlan {
    /// The experiment folder.
    pub out: PathBuf,
    pub algos: Vec<String>,
    pub seeds: Vec<u64>,
    pub budget: RunBudget,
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
                    budget: self.budget.clone(),
                    threads: self.threads_per_job,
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
        if self.budget.worlds == Some(0) {
            return Err(Error::InvalidArgument {
                name: "worlds",
                reason: "must be at least 1".into(),
            });
        }
        self.budget.limits.validate()?;
        Ok(())
    }

    /// Write `config_toml` (the text the manifest records) to the experiment folder's
    /// [`CONFIG_COPY`] and return that path for the runs, if the plan has a config file.
    /// A run launched hours later, or by a scheduler, then trains with the config the
    /// manifest records, whatever has happened to the file it came from since.
    pub(super) fn pin_config(&self, config_toml: &str) -> Result<Option<PathBuf>> {
        if self.config.is_none() {
            return Ok(None);
        }
        let copy = self.out.join(CONFIG_COPY);
        crate::fsutil::write_atomic(&copy, config_toml.as_bytes())?;
        Ok(Some(copy))
    }

    /// Hold the experiment folder's lock ([`EXPERIMENT_LOCK`]) while it lives: a second
    /// invocation on the same folder would train the same runs twice at once.
    pub(super) fn lock(&self) -> Result<crate::fsutil::Lock> {
        std::fs::create_dir_all(&self.out).map_err(|e| Error::io("create folder", &self.out, e))?;
        crate::fsutil::lock_or_else(&self.out.join(EXPERIMENT_LOCK), || {
            Error::InvalidArgument {
                name: "experiment",
                reason: format!(
                    "{} is in use by another experiment (it holds {EXPERIMENT_LOCK}): wait for it to end, or use another --out",
                    self.out.display()
                ),
            }
        })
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
