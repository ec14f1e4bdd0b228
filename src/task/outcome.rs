//! A task's part of an episode's outcome record: the fields it adds to the common ones
//! of [`crate::eval::EpisodeOutcome`], their columns in `eval.csv` / `final_eval.csv`,
//! and their summary in `eval.json`.

use super::grasp::{GraspEpisode, GraspSummary};
use super::lay::{LayEpisode, LaySummary};
use serde::{Deserialize, Serialize};

/// The fields a task adds to an episode's outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "task", rename_all = "kebab-case")]
pub enum TaskOutcome {
    /// Nothing beyond the common fields (the reach and the point task).
    #[default]
    None,
    /// The whole pick: the phase reached, the brick's rise and slip, the grip.
    Grasp(GraspEpisode),
    /// The lay: the phase reached, the placement error, the wall's disturbance.
    Lay(LayEpisode),
}

impl TaskOutcome {
    /// The columns this outcome adds to an outcome CSV, after the common ones.
    pub fn columns(&self) -> &'static [&'static str] {
        match self {
            TaskOutcome::None => &[],
            TaskOutcome::Grasp(_) => GraspEpisode::COLUMNS,
            TaskOutcome::Lay(_) => LayEpisode::COLUMNS,
        }
    }

    /// The values of [`TaskOutcome::columns`], formatted for CSV.
    pub fn values(&self) -> Vec<String> {
        match self {
            TaskOutcome::None => Vec::new(),
            TaskOutcome::Grasp(e) => e.csv_values(),
            TaskOutcome::Lay(e) => e.csv_values(),
        }
    }
}

/// What a task adds to the summary of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskSummary {
    Grasp(GraspSummary),
    Lay(LaySummary),
}

impl TaskSummary {
    /// The summary of the task's outcomes (`None` for a task that adds nothing).
    pub fn of(outcomes: &[TaskOutcome]) -> Option<TaskSummary> {
        let (mut grasp, mut lay) = (Vec::<GraspEpisode>::new(), Vec::<LayEpisode>::new());
        for o in outcomes {
            match o {
                TaskOutcome::Grasp(e) => grasp.push(*e),
                TaskOutcome::Lay(e) => lay.push(*e),
                TaskOutcome::None => {}
            }
        }
        if !lay.is_empty() {
            return Some(TaskSummary::Lay(LaySummary::of(&lay)));
        }
        (!grasp.is_empty()).then(|| TaskSummary::Grasp(GraspSummary::of(&grasp)))
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        match self {
            TaskSummary::Grasp(s) => s.to_text(),
            TaskSummary::Lay(s) => s.to_text(),
        }
    }
}

/// For each of `phases` (by `name`), how many of `eps` satisfy `f`: the phase tables
/// of a task's summary (failures by phase, episodes that reached each phase).
pub(crate) fn count_by_phase<E, P: Copy>(
    eps: &[E],
    phases: &[P],
    name: impl Fn(P) -> &'static str,
    f: impl Fn(&E, P) -> bool,
) -> Vec<(String, usize)> {
    phases
        .iter()
        .map(|&p| (name(p).to_string(), eps.iter().filter(|e| f(e, p)).count()))
        .collect()
}

/// A phase table as one line, `reach 4, close 3`, leaving out the empty phases
/// (`none` when all are).
pub(crate) fn phase_counts_text(v: &[(String, usize)]) -> String {
    let parts: Vec<String> = v
        .iter()
        .filter(|(_, k)| *k > 0)
        .map(|(p, k)| format!("{p} {k}"))
        .collect();
    if parts.is_empty() {
        "none".to_string()
    } else {
        parts.join(", ")
    }
}
