//! The pick's reward of one step from the reach task's cost towards the current phase's
//! target (`grasp.reward`, [`PhaseObjective`]).
//!
//! Under the ladder, a step of phase `k` (of `P = Phase::COUNT`) earns
//! `-((P - 1 - k) + c / (1 + c))` for the phase's cost `c >= 0`: each phase has a band of
//! width 1, `(-(P - k), -(P - 1 - k)]`, and the bands do not overlap, so every step of a
//! later phase is worth more than any step of an earlier one. Hovering anywhere short
//! of a phase's end then costs more per step than any state of the next phase, which
//! the plain cost does not promise (its approach starts 185 mm from the grasp frame and
//! costs more per step than the end of the reach).

use super::Phase;
use crate::config::PhaseObjective;

/// The phases still to complete after `phase` (0 in the hold and once done).
pub fn phases_after(phase: Phase) -> usize {
    (Phase::COUNT - 1).saturating_sub(phase.index())
}

/// The reward of a step in `phase` whose cost towards the phase's target is `cost`
/// (>= 0; penalties and completion rewards are added by the caller).
pub fn phase_reward(objective: PhaseObjective, phase: Phase, cost: f64) -> f64 {
    match objective {
        PhaseObjective::Cost => -cost,
        PhaseObjective::Ladder => {
            let c = cost.max(0.0);
            -(phases_after(phase) as f64 + c / (1.0 + c))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_ladder_step_of_a_later_phase_beats_any_step_of_an_earlier_one() {
        let costs = [0.0, 1e-6, 0.01, 0.45, 1.0, 3.0, 50.0, 1e9];
        for (k, early) in Phase::ALL.iter().enumerate() {
            for late in &Phase::ALL[k + 1..] {
                if phases_after(*late) == phases_after(*early) {
                    continue; // the hold and done share the last band
                }
                for &a in &costs {
                    for &b in &costs {
                        let (lo, hi) = (
                            phase_reward(PhaseObjective::Ladder, *early, a),
                            phase_reward(PhaseObjective::Ladder, *late, b),
                        );
                        assert!(
                            hi > lo,
                            "{late:?} at cost {b} ({hi}) vs {early:?} at {a} ({lo})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_ladder_is_never_positive_and_falls_with_the_cost_inside_a_phase() {
        for phase in Phase::ALL {
            let mut last = f64::INFINITY;
            for c in [0.0, 0.1, 0.5, 2.0, 10.0] {
                let r = phase_reward(PhaseObjective::Ladder, phase, c);
                assert!(r <= 0.0 && r < last, "{phase:?} at {c}: {r}");
                last = r;
            }
        }
        // The plain cost is the cost, whatever the phase.
        assert_eq!(phase_reward(PhaseObjective::Cost, Phase::Reach, 0.7), -0.7);
        assert_eq!(phase_reward(PhaseObjective::Cost, Phase::Hold, 0.7), -0.7);
    }
}
