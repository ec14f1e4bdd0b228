//! The run-folder contract, in one place: what a training run writes into its folder
//! and every reader (`eval`, `render`, `report`, `experiment`) expects.
//!
//! ```text
//! config.toml                 the resolved configuration
//! metrics.csv                 one row per evaluation period (HEADER)
//! checkpoint/agent.safetensors, checkpoint/meta.json
//! checkpoint/replay.safetensors   the replay buffer's stored transitions (optional)
//! final_eval.csv, final_eval.json   the held-out evaluation after training
//! done.json                   written last: the run finished its budget
//! ```

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const CONFIG: &str = "config.toml";
pub const METRICS: &str = "metrics.csv";
pub const FINAL_EVAL_CSV: &str = "final_eval.csv";
pub const FINAL_EVAL_JSON: &str = "final_eval.json";
pub const DONE: &str = "done.json";
/// Folder of a run that holds the latest checkpoint.
pub const CHECKPOINT_DIR: &str = "checkpoint";
pub const CHECKPOINT_TENSORS: &str = "agent.safetensors";
pub const CHECKPOINT_META: &str = "meta.json";
pub const CHECKPOINT_REPLAY: &str = "replay.safetensors";

pub fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join(CHECKPOINT_DIR)
}

pub fn checkpoint_tensors(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_TENSORS)
}

pub fn checkpoint_meta(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_META)
}

pub fn checkpoint_replay(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_REPLAY)
}

/// Split a run folder name `<algo>-s<seed>` into its parts.
pub fn parse_run_name(name: &str) -> Option<(String, u64)> {
    let (algo, seed) = name.rsplit_once("-s")?;
    if algo.is_empty() || seed.is_empty() || !seed.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((algo.to_string(), seed.parse().ok()?))
}

/// The folder name of the run of `algo` with `seed`.
pub fn run_name(algo: &str, seed: u64) -> String {
    format!("{algo}-s{seed}")
}

/// Where a run folder stands, from the files it holds (nothing is parsed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunState {
    /// No folder yet: start it.
    Absent,
    /// A checkpoint but no `done.json`: resume it.
    Unfinished,
    /// A folder with neither (the training died before its first checkpoint): nothing
    /// to resume, and `train` will not start over a folder holding a run.
    NoCheckpoint,
    /// `done.json` present: the budget was used up and the final evaluation written.
    Done,
}

impl RunState {
    /// The state of the run folder `run`. The checkpoint's `meta.json` is written
    /// last, so its presence makes a run resumable.
    pub fn of(run: &Path) -> Self {
        if run.join(DONE).is_file() {
            RunState::Done
        } else if checkpoint_meta(run).is_file() {
            RunState::Unfinished
        } else if run.exists() {
            RunState::NoCheckpoint
        } else {
            RunState::Absent
        }
    }
}

/// The optional per-period columns of `metrics.csv` (empty field = not available).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    TrainReturn,
    TrainLength,
    TrainSuccess,
    EvalReturn,
    EvalSteps,
    EvalSuccess,
    ActorLoss,
    QfLoss,
    Alpha,
    Sps,
}

impl Metric {
    /// All metrics, in column order.
    pub const ALL: [Metric; 10] = [
        Metric::TrainReturn,
        Metric::TrainLength,
        Metric::TrainSuccess,
        Metric::EvalReturn,
        Metric::EvalSteps,
        Metric::EvalSuccess,
        Metric::ActorLoss,
        Metric::QfLoss,
        Metric::Alpha,
        Metric::Sps,
    ];

    /// The column name in `metrics.csv`.
    pub fn column(self) -> &'static str {
        match self {
            Metric::TrainReturn => "train/episodic_return",
            Metric::TrainLength => "train/episodic_length",
            Metric::TrainSuccess => "train/success_rate",
            Metric::EvalReturn => "eval/mean_return",
            Metric::EvalSteps => "eval/mean_steps",
            Metric::EvalSuccess => "eval/success_rate",
            Metric::ActorLoss => "losses/actor_loss",
            Metric::QfLoss => "losses/qf_loss",
            Metric::Alpha => "losses/alpha",
            Metric::Sps => "charts/SPS",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The header of `metrics.csv`.
pub const HEADER: &str = "episode,env_steps,wall_time_s,train/episodic_return,train/episodic_length,train/success_rate,eval/mean_return,eval/mean_steps,eval/success_rate,losses/actor_loss,losses/qf_loss,losses/alpha,charts/SPS";

/// One evaluation period. `None` = not available (written as an empty field).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MetricsRow {
    /// Training episodes finished so far.
    pub episode: u64,
    /// Environment steps so far, all worlds together.
    pub env_steps: u64,
    /// Training wall time so far, s (a resumed run goes on from its checkpoint's count).
    pub wall_time_s: f64,
    /// Means over the training episodes that finished in the period.
    pub train_return: Option<f64>,
    pub train_length: Option<f64>,
    pub train_success: Option<f64>,
    /// The period's deterministic evaluation.
    pub eval_return: Option<f64>,
    pub eval_steps: Option<f64>,
    pub eval_success: Option<f64>,
    /// Means over the period's updates: `losses/actor_loss`, the actor's loss.
    pub actor_loss: Option<f64>,
    /// `losses/qf_loss`: half the squared TD error, summed over the critics.
    pub qf_loss: Option<f64>,
    /// `losses/alpha`: the entropy temperature.
    pub alpha: Option<f64>,
    /// Environment steps per second over the period (always written by `train`).
    pub sps: Option<f64>,
}

fn field(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

impl MetricsRow {
    pub fn to_csv(&self) -> String {
        format!(
            "{},{},{:.3},{},{},{},{},{},{},{},{},{},{}",
            self.episode,
            self.env_steps,
            self.wall_time_s,
            field(self.train_return),
            field(self.train_length),
            field(self.train_success),
            field(self.eval_return),
            field(self.eval_steps),
            field(self.eval_success),
            field(self.actor_loss),
            field(self.qf_loss),
            field(self.alpha),
            self.sps.map(|x| format!("{x:.1}")).unwrap_or_default()
        )
    }
}

impl MetricsRow {
    /// Parse one line written by [`MetricsRow::to_csv`].
    pub fn from_csv(line: &str) -> Option<Self> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != HEADER.split(',').count() {
            return None;
        }
        let opt = |i: usize| -> Option<Option<f64>> {
            let v = f[i].trim();
            if v.is_empty() {
                Some(None)
            } else {
                v.parse().ok().map(Some)
            }
        };
        Some(MetricsRow {
            episode: f[0].trim().parse().ok()?,
            env_steps: f[1].trim().parse().ok()?,
            wall_time_s: f[2].trim().parse().ok()?,
            train_return: opt(3)?,
            train_length: opt(4)?,
            train_success: opt(5)?,
            eval_return: opt(6)?,
            eval_steps: opt(7)?,
            eval_success: opt(8)?,
            actor_loss: opt(9)?,
            qf_loss: opt(10)?,
            alpha: opt(11)?,
            sps: opt(12)?,
        })
    }
}

impl MetricsRow {
    /// A row from its parts (`values` in [`Metric::ALL`] order).
    pub fn new(episode: u64, env_steps: u64, wall_time_s: f64, values: [Option<f64>; 10]) -> Self {
        let [train_return, train_length, train_success, eval_return, eval_steps, eval_success, actor_loss, qf_loss, alpha, sps] =
            values;
        MetricsRow {
            episode,
            env_steps,
            wall_time_s,
            train_return,
            train_length,
            train_success,
            eval_return,
            eval_steps,
            eval_success,
            actor_loss,
            qf_loss,
            alpha,
            sps,
        }
    }

    /// The values in [`Metric::ALL`] order.
    pub fn values(&self) -> [Option<f64>; 10] {
        [
            self.train_return,
            self.train_length,
            self.train_success,
            self.eval_return,
            self.eval_steps,
            self.eval_success,
            self.actor_loss,
            self.qf_loss,
            self.alpha,
            self.sps,
        ]
    }

    /// The value of `metric`, if the period had one.
    pub fn get(&self, metric: Metric) -> Option<f64> {
        self.values()[metric.index()]
    }
}

/// Column names every `metrics.csv` must have, in the order `train` writes them.
pub fn metrics_header() -> Vec<&'static str> {
    let mut h = vec!["episode", "env_steps", "wall_time_s"];
    h.extend(Metric::ALL.iter().map(|m| m.column()));
    h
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
    /// The level reached (a fraction, one of [`MILESTONES`]).
    pub success_rate: f64,
    /// Training episodes, environment steps and wall time (s) at that evaluation.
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

impl Done {
    /// Write `run/done.json` atomically (the last file a finished run writes).
    pub fn write(&self, run: &Path) -> Result<()> {
        write_json(&run.join(DONE), self)
    }

    /// Read `run/done.json`, `None` when absent.
    pub fn read(run: &Path) -> Result<Option<Done>> {
        let path = run.join(DONE);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io("read", &path, e))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| Error::Json {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    }
}

/// Write `value` as pretty JSON with a final newline, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::Json {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_lists_the_metric_columns_in_order() {
        assert_eq!(HEADER, metrics_header().join(","));
    }

    #[test]
    fn a_row_round_trips_through_csv() {
        let row = MetricsRow {
            episode: 25,
            env_steps: 9600,
            wall_time_s: 12.5,
            eval_success: Some(0.95),
            sps: Some(800.0),
            ..MetricsRow::default()
        };
        assert_eq!(MetricsRow::from_csv(&row.to_csv()), Some(row));
    }
}
