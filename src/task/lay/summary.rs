//! What the lay adds to an evaluation's record: each episode's CSV columns, and the
//! summary over a set of episodes.

use super::{LayEpisode, LayPhase};
use crate::distribution::Distribution;
use crate::task::outcome::{count_by_phase, phase_counts_text};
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
        ]
    }
}

/// The lay's figures over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaySummary {
    /// Failed episodes by the phase they ended in (pick, carry, place, release, settle;
    /// done = completed the settle but missed a tolerance).
    pub failures_by_phase: Vec<(String, usize)>,
    /// Episodes that reached each phase or a later one (pick = all).
    pub reached_phase: Vec<(String, usize)>,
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
        let count = |f: &dyn Fn(&LayEpisode, LayPhase) -> bool| {
            count_by_phase(eps, &LayPhase::ALL, LayPhase::name, f)
        };
        LaySummary {
            failures_by_phase: count(&|e, p| !e.success && e.phase == p),
            reached_phase: count(&|e, p| e.phase >= p),
            placement_mm: settled(&|e| e.placement_mm),
            placement_deg: settled(&|e| e.placement_deg),
            wall_disturbance_mm: settled(&|e| e.wall_disturbance_mm),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let d = Distribution::median_p90_max;
        let listed = phase_counts_text;
        format!(
            "  lay: failures by phase: {}\n  episodes that reached each phase: {}\n  placement (mm):         {}\n  placement (deg):        {}\n  wall disturbance (mm):  {}",
            listed(&self.failures_by_phase),
            listed(&self.reached_phase),
            d(&self.placement_mm),
            d(&self.placement_deg),
            d(&self.wall_disturbance_mm),
        )
    }
}
