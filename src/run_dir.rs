//! The run-folder contract, in one place: what a training run writes into its folder
//! and every reader (`eval`, `render`, `report`, `experiment`) expects.
//!
//! ```text
//! config.toml                 the resolved configuration
//! metrics.csv                 one row per evaluation period (the columns: `Metric`)
//! events.out.tfevents.*       the same rows as TensorBoard scalars (`train.tensorboard`)
//! checkpoint/agent.safetensors, checkpoint/meta.json
//! checkpoint/agent.previous.safetensors   only while a save is under way (or was cut)
//! checkpoint/replay.safetensors   the replay buffer's stored transitions (optional)
//! final_eval.csv, final_eval.json   the held-out evaluation after training
//! done.json                   written last: the run finished its budget
//! ```

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const CONFIG: &str = "config.toml";
/// Locked by the training writing to the folder, so a second one (a resume started twice,
/// two experiments over one folder) stops before it touches anything.
pub const LOCK: &str = ".lock";
pub const METRICS: &str = "metrics.csv";
pub const FINAL_EVAL_CSV: &str = "final_eval.csv";
/// The columns of `final_eval.csv`, one row per held-out episode (flags as 0 / 1).
pub const FINAL_EVAL_COLUMNS: [&str; 8] = [
    "episode",
    "success",
    "steps",
    "return",
    "distance_mm",
    "rotation_deg",
    "collided",
    "unstable",
];
pub const FINAL_EVAL_JSON: &str = "final_eval.json";
pub const DONE: &str = "done.json";
/// Folder of a run that holds the latest checkpoint.
pub const CHECKPOINT_DIR: &str = "checkpoint";
pub const CHECKPOINT_TENSORS: &str = "agent.safetensors";
/// The last complete save's tensors, kept while a new save is replacing them.
pub const CHECKPOINT_PREVIOUS_TENSORS: &str = "agent.previous.safetensors";
pub const CHECKPOINT_META: &str = "meta.json";
pub const CHECKPOINT_REPLAY: &str = "replay.safetensors";

pub fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join(CHECKPOINT_DIR)
}

pub fn checkpoint_tensors(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_TENSORS)
}

pub fn checkpoint_previous_tensors(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_PREVIOUS_TENSORS)
}

pub fn checkpoint_meta(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_META)
}

pub fn checkpoint_replay(run: &Path) -> PathBuf {
    checkpoint_dir(run).join(CHECKPOINT_REPLAY)
}

/// Split a run folder name `<algo>-s<seed>` into its parts (the seed written as
/// [`run_name`] writes it: `s03` is not seed 3, so two folders cannot name one run).
pub fn parse_run_name(name: &str) -> Option<(String, u64)> {
    let (algo, seed) = name.rsplit_once("-s")?;
    let canonical = !seed.is_empty()
        && seed.bytes().all(|b| b.is_ascii_digit())
        && (seed == "0" || !seed.starts_with('0'));
    if algo.is_empty() || !canonical {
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

/// The optional per-period columns of `metrics.csv`, in the order `train` writes them
/// (an empty field = not available). This enum is the schema: the header, the writer,
/// the reader and the report all go through it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// Mean return of the training episodes that finished in the period.
    TrainReturn,
    /// Their mean length, control steps.
    TrainLength,
    /// Their success rate (fraction).
    TrainSuccess,
    /// The period's deterministic evaluation: mean return,
    EvalReturn,
    /// mean episode length, control steps,
    EvalSteps,
    /// and success rate (fraction).
    EvalSuccess,
    /// Mean over the period's updates of the actor's loss.
    ActorLoss,
    /// Half the squared TD error, summed over the critics (mean over the updates).
    QfLoss,
    /// The entropy temperature (mean over the updates).
    Alpha,
    /// Environment steps per second over the period (always written by `train`).
    Sps,
}

impl Metric {
    /// How many metrics a row holds.
    pub const COUNT: usize = 10;

    /// All metrics, in column order.
    pub const ALL: [Metric; Metric::COUNT] = [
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

    /// The field as `train` writes it: steps per second to 0.1, the rest in full.
    fn format(self, value: f64) -> String {
        match self {
            Metric::Sps => format!("{value:.1}"),
            _ => format!("{value}"),
        }
    }
}

/// One evaluation period: where training stood, and each [`Metric`] the period had.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MetricsRow {
    /// Training episodes finished so far.
    pub episode: u64,
    /// Environment steps so far, all worlds together.
    pub env_steps: u64,
    /// Training wall time so far, s (a resumed run goes on from its checkpoint's count).
    pub wall_time_s: f64,
    /// In [`Metric::ALL`] order; `None` = not available (written as an empty field).
    values: [Option<f64>; Metric::COUNT],
}

impl MetricsRow {
    /// A row with no metric yet.
    pub fn new(episode: u64, env_steps: u64, wall_time_s: f64) -> Self {
        MetricsRow {
            episode,
            env_steps,
            wall_time_s,
            values: [None; Metric::COUNT],
        }
    }

    /// The value of `metric`, if the period had one.
    pub fn get(&self, metric: Metric) -> Option<f64> {
        self.values[metric.index()]
    }

    /// Set (or clear, with `None`) the value of `metric`.
    pub fn set(&mut self, metric: Metric, value: Option<f64>) {
        self.values[metric.index()] = value;
    }

    /// This row with `metric` set: `MetricsRow::new(..).with(Metric::EvalSuccess, s)`.
    pub fn with(mut self, metric: Metric, value: Option<f64>) -> Self {
        self.set(metric, value);
        self
    }

    /// The line `train` writes (no newline), in [`metrics_header`] order.
    pub fn to_csv(&self) -> String {
        let mut line = format!(
            "{},{},{:.3}",
            self.episode, self.env_steps, self.wall_time_s
        );
        for m in Metric::ALL {
            line.push(',');
            if let Some(v) = self.get(m) {
                line.push_str(&m.format(v));
            }
        }
        line
    }

    /// Parse one line written by [`MetricsRow::to_csv`]; `None` if it has the wrong number
    /// of fields or a field that is not a number.
    pub fn from_csv(line: &str) -> Option<Self> {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let [episode, env_steps, wall_time_s, metrics @ ..] = fields.as_slice() else {
            return None;
        };
        if metrics.len() != Metric::COUNT {
            return None;
        }
        let mut row = MetricsRow::new(
            episode.parse().ok()?,
            env_steps.parse().ok()?,
            wall_time_s.parse().ok()?,
        );
        for (m, text) in Metric::ALL.into_iter().zip(metrics) {
            if !text.is_empty() {
                row.set(m, Some(text.parse().ok()?));
            }
        }
        Some(row)
    }
}

/// Column names every `metrics.csv` must have, in the order `train` writes them.
pub fn metrics_header() -> Vec<&'static str> {
    let mut h = vec!["episode", "env_steps", "wall_time_s"];
    h.extend(Metric::ALL.iter().map(|m| m.column()));
    h
}

/// The first line of `metrics.csv`: [`metrics_header`] joined by commas.
pub fn metrics_header_line() -> String {
    metrics_header().join(",")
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
    /// The build that finished the run ([`crate::version::code_version`]); empty in
    /// records written before it was kept.
    #[serde(default)]
    pub code_version: String,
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
        let Some(s) = row.get(Metric::EvalSuccess) else {
            continue;
        };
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
    fn a_done_record_from_before_milestones_and_code_version_still_reads() {
        let done: Done = serde_json::from_str(r#"{"episodes":1,"env_steps":2,"wall_time_s":3.0}"#)
            .expect("old done.json");
        assert_eq!((done.episodes, done.env_steps), (1, 2));
        assert!(done.milestones.is_empty() && done.code_version.is_empty());
    }

    #[test]
    fn header_lists_the_metric_columns_in_order() {
        // The file format is a contract with every reader of old runs: pin it.
        assert_eq!(
            metrics_header_line(),
            "episode,env_steps,wall_time_s,train/episodic_return,train/episodic_length,\
             train/success_rate,eval/mean_return,eval/mean_steps,eval/success_rate,\
             losses/actor_loss,losses/qf_loss,losses/alpha,charts/SPS"
        );
    }

    #[test]
    fn a_row_round_trips_through_csv() {
        let row = MetricsRow::new(25, 9600, 12.5)
            .with(Metric::EvalSuccess, Some(0.95))
            .with(Metric::QfLoss, Some(-1.25e-3))
            .with(Metric::Sps, Some(800.0));
        assert_eq!(MetricsRow::from_csv(&row.to_csv()), Some(row));
        assert_eq!(row.to_csv(), "25,9600,12.500,,,,,,0.95,,-0.00125,,800.0");
    }

    #[test]
    fn a_line_with_a_missing_or_bad_field_is_not_a_row() {
        let good = MetricsRow::new(25, 9600, 12.5).to_csv();
        assert!(MetricsRow::from_csv(&good).is_some());
        assert_eq!(MetricsRow::from_csv(&good[..good.len() - 1]), None);
        assert_eq!(MetricsRow::from_csv(&good.replace(",,,", ",x,,")), None);
        assert_eq!(MetricsRow::from_csv(&format!("{good},")), None);
    }
}
