//! A task's part of an episode's outcome record: the fields it adds to the common ones
//! of [`crate::eval::EpisodeOutcome`], their columns in `eval.csv` / `final_eval.csv`,
//! and their summary in `eval.json`.

use super::grasp::{GraspEpisode, GraspSummary};
use super::lay::{LayEpisode, LaySummary};
use crate::distribution::Distribution;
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

/// The phase tables of a task's summary: counts of episodes per phase, in phase order,
/// each phase by its name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseTables {
    /// Failed episodes by the phase they ended in (in the last phase, done: completed
    /// every phase but missed a criterion of success).
    pub failures_by_phase: Vec<(String, usize)>,
    /// Episodes that reached each phase or a later one (the first phase: all).
    pub reached_phase: Vec<(String, usize)>,
}

impl PhaseTables {
    /// The tables of `eps` over `phases` (named by `name`), `ended` giving the phase
    /// each episode ended in and whether it succeeded.
    pub(crate) fn of<E, P: Copy + PartialOrd>(
        eps: &[E],
        phases: &[P],
        name: impl Fn(P) -> &'static str,
        ended: impl Fn(&E) -> (P, bool),
    ) -> Self {
        let count = |f: &dyn Fn((P, bool), P) -> bool| -> Vec<(String, usize)> {
            phases
                .iter()
                .map(|&p| {
                    let n = eps.iter().filter(|e| f(ended(e), p)).count();
                    (name(p).to_string(), n)
                })
                .collect()
        };
        PhaseTables {
            failures_by_phase: count(&|(at, success), p| !success && at == p),
            reached_phase: count(&|(at, _), p| at >= p),
        }
    }

    /// A task's summary text: these tables, then a line per figure (label, median, p90
    /// and max), the figures' values aligned.
    pub(crate) fn text_with(&self, task: &str, figures: &[(&str, &Distribution)]) -> String {
        let mut lines = vec![
            format!(
                "  {task}: failures by phase: {}",
                phase_counts_text(&self.failures_by_phase)
            ),
            format!(
                "  episodes that reached each phase: {}",
                phase_counts_text(&self.reached_phase)
            ),
        ];
        for (label, d) in figures {
            lines.push(format!("  {label:<24}{}", d.median_p90_max()));
        }
        lines.join("\n")
    }
}

/// A phase table as one line, `reach 4, close 3`, leaving out the empty phases
/// (`none` when all are).
fn phase_counts_text(v: &[(String, usize)]) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::grasp::Phase;
    use crate::task::lay::LayPhase;

    /// A task's episodes: one that succeeded, one that failed in `early`, one that ended
    /// `done` but failed; `ended` makes one of its phase, success and a figure.
    fn episodes<E, P: Copy>(done: P, early: P, ended: impl Fn(P, bool, f64) -> E) -> Vec<E> {
        vec![
            ended(done, true, 0.4),
            ended(early, false, 90.0),
            ended(done, false, 4.0),
        ]
    }

    fn picks() -> GraspSummary {
        let ended = |phase, success, rise_mm| GraspEpisode {
            phase,
            success,
            rise_mm,
            max_grip_n: 80.0,
            ..GraspEpisode::default()
        };
        GraspSummary::of(&episodes(Phase::Done, Phase::Close, ended))
    }

    fn lays() -> LaySummary {
        let ended = |phase, success, placement_mm| LayEpisode {
            phase,
            success,
            placement_mm,
            ..LayEpisode::default()
        };
        LaySummary::of(&episodes(LayPhase::Done, LayPhase::Carry, ended))
    }

    #[test]
    fn the_summaries_read_as_they_always_have() {
        let (p, l) = (picks(), lays());
        let d = Distribution::median_p90_max;
        let pick = format!(
            "  pick: failures by phase: close 1, done 1\n  episodes that reached each phase: reach 3, approach 3, close 3, lift 2, hold 2, done 2\n  brick rise (mm):        {}\n  slip in hold (mm):      {}\n  slip grip..end (mm):    {}\n  max penetration (mm):   {}\n  max grip force (N):     {}",
            d(&p.rise_mm),
            d(&p.hold_slip_mm),
            d(&p.grip_slip_mm),
            d(&p.max_penetration_mm),
            d(&p.max_grip_n),
        );
        let lay = format!(
            "  lay: failures by phase: carry 1, done 1\n  episodes that reached each phase: pick 3, carry 3, place 2, release 2, settle 2, done 2\n  placement (mm):         {}\n  placement (deg):        {}\n  wall disturbance (mm):  {}",
            d(&l.placement_mm),
            d(&l.placement_deg),
            d(&l.wall_disturbance_mm),
        );
        assert_eq!([p.to_text(), l.to_text()], [pick, lay]);
    }

    #[test]
    fn the_phase_tables_stand_in_the_summary_json_as_its_own_fields() {
        let s = TaskSummary::Grasp(picks());
        let json = serde_json::to_value(&s).expect("json");
        let fields = &json["grasp"];
        assert_eq!(
            fields["failures_by_phase"][0],
            serde_json::json!(["reach", 0])
        );
        assert_eq!(fields["reached_phase"][5], serde_json::json!(["done", 2]));
        assert!(fields.get("phases").is_none(), "{json}");
        let back: TaskSummary = serde_json::from_value(json).expect("reads back");
        assert_eq!(back, s);
        let s = TaskSummary::Lay(lays());
        let text = serde_json::to_string(&s).expect("json");
        assert!(
            text.starts_with(r#"{"lay":{"failures_by_phase":[["pick",0],"#),
            "{text}"
        );
        assert_eq!(
            serde_json::from_str::<TaskSummary>(&text).expect("reads back"),
            s
        );
    }
}
