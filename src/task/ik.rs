//! The scripted reference policy: damped least squares on the kinematic Jacobian.
//!
//! It reads nothing but the observation (joint angles, target position, target angles),
//! so it runs behind the same [`Policy`] interface as the learned actor. It shows the
//! sampled targets are reachable and gives the best-case success figure.

use super::{Target, ACT_DIM, OBS_DIM};
use crate::config::TaskConfig;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use nalgebra::{Matrix6, Vector6};
use std::sync::Arc;

/// Damped-least-squares IK controller.
pub struct IkPolicy {
    robot: Arc<Robot>,
    /// Joint change at action 1.0, rad.
    action_scale: f64,
    /// Damping (m): keeps steps bounded near singularities.
    pub damping: f64,
    /// Fraction of the remaining error corrected per step.
    pub gain: f64,
    /// Weight of rotation error (m per rad) against position error.
    pub rotation_weight: f64,
    /// Pull towards the middle of each joint range, in the null space (rad per step per rad).
    pub centering: f64,
}

impl IkPolicy {
    pub fn new(robot: Arc<Robot>, task: &TaskConfig) -> Self {
        IkPolicy {
            robot,
            action_scale: task.action_scale_deg.to_radians(),
            damping: 0.02,
            gain: 0.8,
            rotation_weight: 0.5,
            centering: 0.02,
        }
    }

    /// Joint change (rad) for one observation.
    pub fn joint_step(&self, obs: &[f32]) -> [f64; ACT_DIM] {
        let o: Vec<f64> = obs.iter().map(|v| f64::from(*v)).collect();
        let q = &o[0..6];
        let target = Target::grasp_from_observation([o[6], o[7], o[8]], [o[9], o[10], o[11]]);
        let (tcp, jac) = self.robot.kinematics.jacobian(q);
        let dp = target.translation.vector - tcp.translation.vector;
        let dr = (target.rotation * tcp.rotation.inverse()).scaled_axis() * self.rotation_weight;
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z) * self.gain;
        let mut jw = jac;
        for r in 3..6 {
            for c in 0..6 {
                jw[(r, c)] *= self.rotation_weight;
            }
        }
        let lambda2 = self.damping * self.damping;
        let jjt = jw * jw.transpose() + Matrix6::identity() * lambda2;
        let dq_task = match jjt.cholesky() {
            Some(ch) => jw.transpose() * ch.solve(&e),
            None => Vector6::zeros(),
        };
        // Null-space pull to mid-range keeps the wrist away from its limits.
        let limits = self.robot.arm_limits();
        let mut centre = Vector6::zeros();
        for i in 0..6 {
            let (lo, hi) = limits[i];
            if lo.is_finite() && hi.is_finite() {
                centre[i] = ((lo + hi) / 2.0 - q[i]) * self.centering;
            }
        }
        let pinv_j = match jjt.cholesky() {
            Some(ch) => jw.transpose() * ch.solve(&Matrix6::identity()) * jw,
            None => Matrix6::zeros(),
        };
        let dq = dq_task + (Matrix6::identity() - pinv_j) * centre;
        let mut out = [0.0; ACT_DIM];
        // Scale the whole step down together so its direction is kept.
        let biggest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let shrink = if biggest > self.action_scale {
            self.action_scale / biggest
        } else {
            1.0
        };
        for i in 0..ACT_DIM {
            out[i] = dq[i] * shrink;
        }
        out
    }
}

impl Policy for IkPolicy {
    fn act(&mut self, obs: &[f32], n: usize, _deterministic: bool) -> Result<Vec<f32>> {
        if obs.len() != n * OBS_DIM {
            return Err(Error::Shape {
                context: "IK policy observations",
                expected: n * OBS_DIM,
                got: obs.len(),
            });
        }
        let mut out = Vec::with_capacity(n * ACT_DIM);
        for o in obs.chunks_exact(OBS_DIM) {
            let dq = self.joint_step(o);
            out.extend(
                dq.iter()
                    .map(|v| (v / self.action_scale).clamp(-1.0, 1.0) as f32),
            );
        }
        Ok(out)
    }
}
