//! `[randomize]`: per-episode perturbations of the pick's physics and sensing, for
//! training and evaluation alike (domain randomisation, towards a real cell). Off by
//! default: the study's task is the nominal one. Each episode draws its own values from
//! the episode's seed, so an evaluation's episode `k` is perturbed the same way every
//! time.
//!
//! The plan the policy observes stays nominal: the targets come from the configured
//! brick size, as a real cell plans for the catalogue brick, while the physics gets the
//! drawn one.

use super::{check, check_non_negative, check_range};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// What `[randomize]` perturbs, and by how much. Scales are factors on the `[grasp]`
/// values; ranges are `[low, high]`, drawn uniformly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeConfig {
    /// Turn the perturbations on (`train --randomize`, `eval --randomize`). Default false.
    pub enabled: bool,
    /// Factor on the pad-brick friction, drawn per episode: pads wear and get dusty, and
    /// the polyurethane-on-clay figure is itself an estimate. Default [0.5, 1.5].
    pub pad_friction_scale: [f64; 2],
    /// Factor on the support-brick friction, drawn apart from the pad's: a steel support
    /// is oiled, rusty or dusty. Default [0.5, 1.5].
    pub support_friction_scale: [f64; 2],
    /// Factor on the brick's mass (through its density): clay bricks vary with the clay,
    /// the firing and the moisture they hold. Default [0.7, 1.3].
    pub brick_mass_scale: [f64; 2],
    /// Each side of the brick changes by up to this much, mm, drawn per side: about the
    /// dimensional tolerance of a fired-clay facing brick of this size. Default 2.
    pub brick_size_mm: f64,
    /// Factor on the grip force: a gripper's force setting holds to some 10-20 %.
    /// Default [0.8, 1.2].
    pub grip_force_scale: [f64; 2],
    /// Control latency in control steps (50 ms each), drawn per episode from
    /// `[low, high]`: the action applied at a step is the one chosen that many steps
    /// before (the arm holds still until the first arrives). Default [0, 2].
    pub latency_steps: [usize; 2],
    /// Standard deviation of the noise on each observed joint angle, deg, drawn every
    /// step: encoder noise and backlash. Default 0.1.
    pub joint_noise_deg: f64,
}

impl Default for RandomizeConfig {
    fn default() -> Self {
        RandomizeConfig {
            enabled: false,
            pad_friction_scale: [0.5, 1.5],
            support_friction_scale: [0.5, 1.5],
            brick_mass_scale: [0.7, 1.3],
            brick_size_mm: 2.0,
            grip_force_scale: [0.8, 1.2],
            latency_steps: [0, 2],
            joint_noise_deg: 0.1,
        }
    }
}

/// The largest latency a config may ask for, control steps (5 s): a typo is an error,
/// not a queue of thousands of actions.
pub const MAX_LATENCY_STEPS: usize = 100;

impl RandomizeConfig {
    /// Reject values out of range with the key that is wrong (checked whether or not
    /// the section is enabled, so a config that turns it on later is already sound).
    pub fn validate(&self) -> Result<()> {
        for (key, r) in [
            ("randomize.pad_friction_scale", self.pad_friction_scale),
            (
                "randomize.support_friction_scale",
                self.support_friction_scale,
            ),
            ("randomize.brick_mass_scale", self.brick_mass_scale),
            ("randomize.grip_force_scale", self.grip_force_scale),
        ] {
            check_range(key, r)?;
            check(r[0] > 0.0, key, || {
                format!("factor {} must be positive", r[0])
            })?;
        }
        check_non_negative("randomize.brick_size_mm", self.brick_size_mm)?;
        check_non_negative("randomize.joint_noise_deg", self.joint_noise_deg)?;
        let [lo, hi] = self.latency_steps;
        check(
            lo <= hi && hi <= MAX_LATENCY_STEPS,
            "randomize.latency_steps",
            || format!("[{lo}, {hi}] must be a range within [0, {MAX_LATENCY_STEPS}]"),
        )
    }
}
