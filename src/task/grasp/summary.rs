//! What the pick adds to an evaluation's record: each episode's CSV columns, and the
//! summary over a set of episodes (the common fields, success among them, are
//! [`crate::eval::EvalSummary`]'s).

use super::{GraspEpisode, Phase};
use crate::distribution::Distribution;
use crate::task::outcome::PhaseTables;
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
    /// done = completed the hold but missed the rise or the slip criterion), and those
    /// that reached each phase or a later one (reach = all).
    #[serde(flatten)]
    pub phases: PhaseTables,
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
        GraspSummary {
            phases: PhaseTables::of(eps, &Phase::ALL, Phase::name, |e| (e.phase, e.success)),
            rise_mm: col(&|e| Some(e.rise_mm)),
            hold_slip_mm: col(&|e| (e.phase == Phase::Done).then_some(e.hold_slip_mm)),
            grip_slip_mm: col(&|e| (e.phase >= Phase::Lift).then_some(e.grip_slip_mm)),
            max_penetration_mm: col(&|e| Some(e.max_penetration_mm)),
            max_grip_n: col(&|e| Some(e.max_grip_n)),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let figures = [
            ("brick rise (mm):", &self.rise_mm),
            ("slip in hold (mm):", &self.hold_slip_mm),
            ("slip grip..end (mm):", &self.grip_slip_mm),
            ("max penetration (mm):", &self.max_penetration_mm),
            ("max grip force (N):", &self.max_grip_n),
        ];
        self.phases.text_with("pick", &figures)
    }
}
