//! `[grasp]`: the whole pick (`task.kind = "grasp"`): the dynamic brick and its support,
//! the gripper's force-limited fingers, the contact materials and the phases.
//!
//! The gripper defaults follow the OnRobot 2FGP20 where a figure was found (a
//! third-party catalogue entry: grip force 80-400 N, fingers' payload 20 kg); the real
//! gripper's 170-430 mm grip width does not fit a 102.5 mm brick, so the stroke stays the
//! bundled URDF's 40 mm per finger, and the closing speed (not found) is assumed.
//! Friction and restitution are assumed textbook-order values for the material pairs.

use super::{check, check_non_negative, check_positive};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// How the pick's per-step cost of the current phase becomes its reward
/// (`grasp.reward`); see `task::grasp::objective`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PhaseObjective {
    /// Minus the reach task's cost towards the phase's target, whatever the phase. A
    /// phase's first steps can cost more than the last of the one before (the approach
    /// starts 185 mm from its target), so hovering short of a phase's end can be worth
    /// more than entering the next one. The default (the ladder measured no better,
    /// docs/grasp.md).
    #[default]
    Cost,
    /// A ladder: minus (the phases left after this one + the phase's cost squashed into
    /// [0, 1) by `c / (1 + c)`), so every step of a later phase earns more than any step
    /// of an earlier one and completing the pick is the optimum.
    Ladder,
}

/// The grasp task's physics and phases. Lengths in mm, forces in N, times in s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspConfig {
    /// Brick density, kg/m^3: fired clay. Default 2100 (215 x 102.5 x 65 mm -> 3.01 kg).
    pub brick_density_kg_m3: f64,
    /// Grip force each finger's motor may push with, N (2FGP20: 80-400). Default 100.
    pub grip_force_n: f64,
    /// Closing (and opening) speed of each finger, mm/s (assumed). Default 100.
    pub closing_speed_mm_s: f64,
    /// Stroke of each finger from fully open, mm (the URDF's range). Default 40.
    pub stroke_mm: f64,
    /// Damping of the finger velocity motors, N s/m: how stiffly they track the closing
    /// speed below the force limit (1 mm/s behind the speed gives this / 1000 N).
    /// Default 100000.
    pub finger_motor_damping: f64,
    /// Finger synchronisation: each finger's force cap drops by this much per mm it is
    /// ahead of the mean closing (and the other's rises), N/mm, as a gripper with one
    /// drive for both fingers keeps them symmetric. 0 = independent fingers. Default 10.
    pub finger_sync_n_per_mm: f64,
    /// Natural frequency of the contact constraints of the grasp world, Hz (Rapier's
    /// default is 30; contacts with fixed bodies get twice it). Default 240 (docs/grasp.md,
    /// the contact stiffness).
    pub contact_frequency_hz: f64,
    /// Friction coefficient, finger pad (polyurethane) on brick. Default 0.8.
    pub pad_brick_friction: f64,
    /// Restitution, finger pad on brick. Default 0.
    pub pad_brick_restitution: f64,
    /// Friction, steel support on brick. Default 0.5.
    pub support_brick_friction: f64,
    /// Restitution, support on brick. Default 0.05.
    pub support_brick_restitution: f64,
    /// Friction, ground (concrete) on brick. Default 0.6.
    pub ground_brick_friction: f64,
    /// Restitution, ground on brick. Default 0.05.
    pub ground_brick_restitution: f64,
    /// Friction, painted arm links and gripper body on brick. Default 0.4.
    pub arm_brick_friction: f64,
    /// Restitution, arm on brick. Default 0.05.
    pub arm_brick_restitution: f64,
    /// Thickness of the support's plates, mm. Default 20.
    pub support_thickness_mm: f64,
    /// Length along the brick of each of the two back-wall pieces (at the brick's ends;
    /// the gap between them lets a finger pass), mm. Default 60.
    pub support_wall_length_mm: f64,
    /// Gap between the brick's ends and the end stops, mm. Default 1.
    pub support_stop_clearance_mm: f64,
    /// Height of the end stops above the bottom plate, mm. Default 20.
    pub support_stop_height_mm: f64,
    /// Pre-grasp height: the TCP above the brick's base face, over its centre, along the
    /// brick's z axis, mm (the reach task's 200 mm, moved over the centre). Default 200.
    pub pregrasp_height_mm: f64,
    /// Grasp depth: the TCP below the brick's top face at the grasp frame, mm. Default 30.
    pub grasp_depth_mm: f64,
    /// Approach speed along the tool axis of the scripted policy, mm/s. Default 100.
    pub approach_speed_mm_s: f64,
    /// The approach ends within this distance of the grasp frame, mm. Default 5.
    pub approach_tolerance_mm: f64,
    /// ... and within this rotation, deg. Default 3.
    pub approach_tolerance_deg: f64,
    /// The close ends when both pads push with at least this fraction of the grip force.
    /// Default 0.5.
    pub closed_force_fraction: f64,
    /// Lift height of the TCP along world z, mm. Default 100.
    pub lift_mm: f64,
    /// Lift speed of the scripted policy, mm/s. Default 80.
    pub lift_speed_mm_s: f64,
    /// The lift ends within this distance of the lift pose, mm. Default 5.
    pub lift_tolerance_mm: f64,
    /// Hold time at the lift pose, s. Default 2.
    pub hold_s: f64,
    /// Success: the brick's centre at least this far above its start at the end of the
    /// hold, mm. Default 80.
    pub success_lift_mm: f64,
    /// Success: the brick moved less than this relative to the fingers during the hold,
    /// mm. Default 5.
    pub max_slip_mm: f64,
    /// Episode length limit, control steps. Default 600.
    pub max_steps: usize,
    /// The reward of a phase's steps: `"cost"` (the default) or `"ladder"`
    /// ([`PhaseObjective`]).
    pub reward: PhaseObjective,
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            brick_density_kg_m3: 2100.0,
            grip_force_n: 100.0,
            closing_speed_mm_s: 100.0,
            stroke_mm: 40.0,
            finger_motor_damping: 100_000.0,
            finger_sync_n_per_mm: 10.0,
            contact_frequency_hz: 240.0,
            pad_brick_friction: 0.8,
            pad_brick_restitution: 0.0,
            support_brick_friction: 0.5,
            support_brick_restitution: 0.05,
            ground_brick_friction: 0.6,
            ground_brick_restitution: 0.05,
            arm_brick_friction: 0.4,
            arm_brick_restitution: 0.05,
            support_thickness_mm: 20.0,
            support_wall_length_mm: 60.0,
            support_stop_clearance_mm: 1.0,
            support_stop_height_mm: 20.0,
            pregrasp_height_mm: 200.0,
            grasp_depth_mm: 30.0,
            approach_speed_mm_s: 100.0,
            approach_tolerance_mm: 5.0,
            approach_tolerance_deg: 3.0,
            closed_force_fraction: 0.5,
            lift_mm: 100.0,
            lift_speed_mm_s: 80.0,
            lift_tolerance_mm: 5.0,
            hold_s: 2.0,
            success_lift_mm: 80.0,
            max_slip_mm: 5.0,
            max_steps: 600,
            reward: PhaseObjective::default(),
        }
    }
}

impl GraspConfig {
    /// Brick mass, kg, for a brick of `size_mm`.
    pub fn brick_mass_kg(&self, size_mm: [f64; 3]) -> f64 {
        self.brick_density_kg_m3 * size_mm.iter().product::<f64>() * 1e-9
    }

    /// Reject values out of range with the key that is wrong.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("grasp.brick_density_kg_m3", self.brick_density_kg_m3),
            ("grasp.grip_force_n", self.grip_force_n),
            ("grasp.closing_speed_mm_s", self.closing_speed_mm_s),
            ("grasp.stroke_mm", self.stroke_mm),
            ("grasp.finger_motor_damping", self.finger_motor_damping),
            ("grasp.contact_frequency_hz", self.contact_frequency_hz),
            ("grasp.support_thickness_mm", self.support_thickness_mm),
            ("grasp.support_wall_length_mm", self.support_wall_length_mm),
            ("grasp.support_stop_height_mm", self.support_stop_height_mm),
            ("grasp.pregrasp_height_mm", self.pregrasp_height_mm),
            ("grasp.approach_speed_mm_s", self.approach_speed_mm_s),
            ("grasp.approach_tolerance_mm", self.approach_tolerance_mm),
            ("grasp.approach_tolerance_deg", self.approach_tolerance_deg),
            ("grasp.closed_force_fraction", self.closed_force_fraction),
            ("grasp.lift_mm", self.lift_mm),
            ("grasp.lift_speed_mm_s", self.lift_speed_mm_s),
            ("grasp.lift_tolerance_mm", self.lift_tolerance_mm),
            ("grasp.max_slip_mm", self.max_slip_mm),
        ] {
            check_positive(key, v)?;
        }
        for (key, v) in [
            ("grasp.pad_brick_friction", self.pad_brick_friction),
            ("grasp.pad_brick_restitution", self.pad_brick_restitution),
            ("grasp.support_brick_friction", self.support_brick_friction),
            (
                "grasp.support_brick_restitution",
                self.support_brick_restitution,
            ),
            ("grasp.ground_brick_friction", self.ground_brick_friction),
            (
                "grasp.ground_brick_restitution",
                self.ground_brick_restitution,
            ),
            ("grasp.arm_brick_friction", self.arm_brick_friction),
            ("grasp.arm_brick_restitution", self.arm_brick_restitution),
            (
                "grasp.support_stop_clearance_mm",
                self.support_stop_clearance_mm,
            ),
            ("grasp.finger_sync_n_per_mm", self.finger_sync_n_per_mm),
            ("grasp.grasp_depth_mm", self.grasp_depth_mm),
            ("grasp.hold_s", self.hold_s),
            ("grasp.success_lift_mm", self.success_lift_mm),
        ] {
            check_non_negative(key, v)?;
        }
        for key_v in [
            ("grasp.pad_brick_restitution", self.pad_brick_restitution),
            (
                "grasp.support_brick_restitution",
                self.support_brick_restitution,
            ),
            (
                "grasp.ground_brick_restitution",
                self.ground_brick_restitution,
            ),
            ("grasp.arm_brick_restitution", self.arm_brick_restitution),
        ] {
            let (key, v) = key_v;
            check(v <= 1.0, key, || format!("{v} must be in [0, 1]"))?;
        }
        check(
            self.closed_force_fraction <= 1.0,
            "grasp.closed_force_fraction",
            || format!("{} must be in (0, 1]", self.closed_force_fraction),
        )?;
        check(self.max_steps >= 1, "grasp.max_steps", || {
            format!("{} must be at least 1", self.max_steps)
        })
    }
}
