//! What the lay adds to an evaluation's record: each episode's CSV columns, and the
//! summary over a set of episodes.

use super::{LayEpisode, LayPhase};
use crate::distribution::Distribution;
use crate::task::outcome::PhaseTables;
use serde::{Deserialize, Serialize};

impl LayEpisode {
    /// The columns the lay adds to an outcome CSV.
    pub const COLUMNS: &'static [&'static str] = &[
        "phase",
        "slot",
        "placement_mm",
        "placement_deg",
        "wall_disturbance_mm",
        "brick_speed_mm_s",
        "pick_phase",
        "dropped",
    ];

    /// The values of [`LayEpisode::COLUMNS`].
    pub fn csv_values(&self) -> Vec<String> {
        vec![
            self.phase.name().to_string(),
            self.slot.to_string(),
            format!("{:.3}", self.placement_mm),
            format!("{:.3}", self.placement_deg),
            format!("{:.4}", self.wall_disturbance_mm),
            format!("{:.3}", self.brick_speed_mm_s),
            self.pick_phase.name().to_string(),
            self.dropped.to_string(),
        ]
    }
}

/// The lay's figures over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaySummary {
    /// Failed episodes by the phase they ended in (pick, carry, place, release, settle;
    /// done = completed the settle but missed a tolerance), and those that reached each
    /// phase or a later one (pick = all).
    #[serde(flatten)]
    pub phases: PhaseTables,
    /// The brick's centre from its slot, mm, over the episodes that completed the settle.
    pub placement_mm: Distribution,
    /// The brick's rotation from its slot, deg, over the same episodes.
    pub placement_deg: Distribution,
    /// Largest move of a brick already laid, mm, over the same episodes.
    pub wall_disturbance_mm: Distribution,
}

impl LaySummary {
    pub fn of(eps: &[LayEpisode]) -> Self {
        let settled = |f: &dyn Fn(&LayEpisode) -> f64| -> Distribution {
            Distribution::of(
                &eps.iter()
                    .filter(|e| e.phase == LayPhase::Done)
                    .map(f)
                    .collect::<Vec<_>>(),
            )
        };
        LaySummary {
            phases: PhaseTables::of(eps, &LayPhase::ALL, LayPhase::name, |e| {
                (e.phase, e.success)
            }),
            placement_mm: settled(&|e| e.placement_mm),
            placement_deg: settled(&|e| e.placement_deg),
            wall_disturbance_mm: settled(&|e| e.wall_disturbance_mm),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let figures = [
            ("placement (mm):", &self.placement_mm),
            ("placement (deg):", &self.placement_deg),
            ("wall disturbance (mm):", &self.wall_disturbance_mm),
        ];
        self.phases.text_with("lay", &figures)
    }
}
