//! `[sim]`: the physics parameters.

use super::limits;
use super::{check_at_least, check_at_most, check_finite, check_non_negative, check_positive};
use crate::error::Result;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics time step, seconds. Default 1/240.
    pub dt: f32,
    /// Solver iterations per physics step. Default 2.
    pub solver_iterations: usize,
    /// Position-motor stiffness (acceleration based, 1/s^2). Default 20000.
    pub motor_stiffness: f32,
    /// Position-motor damping (1/s); 0 = critical, 2*sqrt(stiffness). Default 0.
    pub motor_damping: f32,
    /// Gravity along -z, m/s^2. Default 9.81.
    pub gravity: f32,
    /// A link speed above this (m/s) means the state blew up. Default 50.
    pub max_link_speed: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt: 1.0 / 240.0,
            solver_iterations: 2,
            motor_stiffness: 20_000.0,
            motor_damping: 0.0,
            gravity: 9.81,
            max_link_speed: 50.0,
        }
    }
}

impl SimConfig {
    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        check_positive("sim.dt", f64::from(self.dt))?;
        check_at_least("sim.solver_iterations", self.solver_iterations, 1)?;
        check_at_most(
            "sim.solver_iterations",
            self.solver_iterations,
            limits::SOLVER_ITERATIONS,
        )?;
        check_positive("sim.motor_stiffness", f64::from(self.motor_stiffness))?;
        check_non_negative("sim.motor_damping", f64::from(self.motor_damping))?;
        check_finite("sim.gravity", f64::from(self.gravity))?;
        check_positive("sim.max_link_speed", f64::from(self.max_link_speed))
    }
}
