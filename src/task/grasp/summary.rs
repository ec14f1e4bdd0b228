//! What the pick adds to an evaluation's record: each episode's CSV columns, and the
//! summary over a set of episodes (the common fields, success among them, are
//! [`crate::eval::EvalSummary`]'s).

use super::{GraspEpisode, Phase};
use crate::distribution::Distribution;
use crate::task::outcome::{count_by_phase, phase_counts_text};
use serde::{Deserialize, Serialize};

impl GraspEpisode {
    /// The columns the pick adds to an outcome CSV.
    pub const COLUMNS: &'static [&'static str] = &[
        "phase",
        "rise_mm",
        "hold_slip_mm",
        "grip_slip_mm",
        "max_penetration_mm",
        "max_grip_n",
    ];

    /// The values of [`GraspEpisode::COLUMNS`].
    pub fn csv_values(&self) -> Vec<String> {
        vec![
            self.phase.name().to_string(),
            format!("{:.3}", self.rise_mm),
            format!("{:.3}", self.hold_slip_mm),
            format!("{:.3}", self.grip_slip_mm),
            format!("{:.4}", self.max_penetration_mm),
            format!("{:.2}", self.max_grip_n),
        ]
    }
}

/// The pick's figures over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSummary {
    /// Failed episodes by the phase they ended in (reach, approach, close, lift, hold,
    /// done = completed the hold but missed the rise or the slip criterion).
    pub failures_by_phase: Vec<(String, usize)>,
    /// Episodes that reached each phase or a later one (reach = all).
    pub reached_phase: Vec<(String, usize)>,
    /// Rise of the brick at the end, mm, over all episodes.
    pub rise_mm: Distribution,
    /// Slip during the hold, mm, over episodes that reached the end of it.
    pub hold_slip_mm: Distribution,
    /// Slip from the grip to the end, mm, over episodes that gripped.
    pub grip_slip_mm: Distribution,
    /// Deepest finger-brick penetration of each episode, mm.
    pub max_penetration_mm: Distribution,
    /// Largest mean pad force of each episode, N.
    pub max_grip_n: Distribution,
}

impl GraspSummary {
    pub fn of(eps: &[GraspEpisode]) -> Self {
        let col = |f: &dyn Fn(&GraspEpisode) -> Option<f64>| -> Distribution {
            Distribution::of(&eps.iter().filter_map(f).collect::<Vec<_>>())
        };
        let count = |f: &dyn Fn(&GraspEpisode, Phase) -> bool| {
            count_by_phase(eps, &Phase::ALL, Phase::name, f)
        };
        GraspSummary {
            failures_by_phase: count(&|e, p| !e.success && e.phase == p),
            reached_phase: count(&|e, p| e.phase >= p),
            rise_mm: col(&|e| Some(e.rise_mm)),
            hold_slip_mm: col(&|e| (e.phase == Phase::Done).then_some(e.hold_slip_mm)),
            grip_slip_mm: col(&|e| (e.phase >= Phase::Lift).then_some(e.grip_slip_mm)),
            max_penetration_mm: col(&|e| Some(e.max_penetration_mm)),
            max_grip_n: col(&|e| Some(e.max_grip_n)),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let d = Distribution::median_p90_max;
        let listed = phase_counts_text;
        format!(
            "  pick: failures by phase: {}\n  episodes that reached each phase: {}\n  brick rise (mm):        {}\n  slip in hold (mm):      {}\n  slip grip..end (mm):    {}\n  max penetration (mm):   {}\n  max grip force (N):     {}",
            listed(&self.failures_by_phase),
            listed(&self.reached_phase),
            d(&self.rise_mm),
            d(&self.hold_slip_mm),
            d(&self.grip_slip_mm),
            d(&self.max_penetration_mm),
            d(&self.max_grip_n),
        )
    }
}
