//! The scripted lay behind the [`Policy`] interface: the scripted pick while the lay
//! phase is the pick, then waypoints solved by the same IK: a straight line to the
//! pre-place pose, straight down to the release pose, open there, straight up.
//!
//! Like the scripted pick it reads nothing but the observation: the lay phase one-hot
//! says what to do, the goal block where the phase's target is.

use super::LayPhase;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use crate::task::grasp::GraspPolicy;
use nalgebra::{Isometry3, Translation3, Vector3};
use std::sync::Arc;

/// The scripted lay: pick, carry, place, release, retreat.
pub struct LayPolicy {
    robot: Arc<Robot>,
    pick: GraspPolicy,
    /// Length of the grasp task's observation (the lay's adds the phase one-hot).
    pick_dim: usize,
    /// Waypoint spacing of the carry and of the descent and retreat, m per control step.
    carry_step: f64,
    place_step: f64,
}

impl LayPolicy {
    pub fn new(robot: Arc<Robot>, cfg: &Config) -> Self {
        let period = cfg.task.control_period_s;
        let dof = robot.dof();
        LayPolicy {
            pick: GraspPolicy::new(robot.clone(), cfg, None),
            pick_dim: cfg.task.observation.dim_for(dof) + crate::task::grasp::GRASP_EXTRA_OBS,
            robot,
            carry_step: cfg.lay.carry_speed_mm_s / 1000.0 * period,
            place_step: cfg.lay.place_speed_mm_s / 1000.0 * period,
        }
    }

    /// `step` along the straight line from `tcp` to `end`, at `end`'s orientation.
    fn towards(tcp: &Vector3<f64>, end: &Isometry3<f64>, step: f64) -> Isometry3<f64> {
        let delta = end.translation.vector - tcp;
        let dist = delta.norm();
        let position = if dist <= step {
            end.translation.vector
        } else {
            tcp + delta * (step / dist)
        };
        Isometry3::from_parts(Translation3::from(position), end.rotation)
    }
}

impl Policy for LayPolicy {
    fn act(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        let dof = self.robot.dof();
        let act_dim = dof + 1;
        let dim = self.pick_dim + LayPhase::COUNT;
        if obs.len() != n * dim {
            return Err(Error::Shape {
                context: "lay policy observations",
                expected: n * dim,
                got: obs.len(),
            });
        }
        let reach_dim = self.pick_dim - crate::task::grasp::GRASP_EXTRA_OBS;
        let mut out = vec![0.0f32; n * act_dim];
        for (i, o) in obs.chunks_exact(dim).enumerate() {
            let row = &mut out[i * act_dim..(i + 1) * act_dim];
            let phase = LayPhase::from_one_hot(&o[self.pick_dim..]);
            if phase == LayPhase::Pick {
                let a = self.pick.act(&o[..self.pick_dim], 1, deterministic)?;
                row.copy_from_slice(&a[..act_dim]);
                continue;
            }
            let q: Vec<f64> = o[..dof].iter().map(|v| f64::from(*v)).collect();
            let goal: Vec<f64> = o[dof..reach_dim].iter().map(|v| f64::from(*v)).collect();
            let target = self.pick.target(&q, &goal);
            let tcp = self.robot.tcp_pose(&q).translation.vector;
            let (waypoint, close) = match phase {
                LayPhase::Pick | LayPhase::Carry => {
                    (Self::towards(&tcp, &target, self.carry_step), true)
                }
                LayPhase::Place => (
                    GraspPolicy::waypoint(&tcp, &target, &-Vector3::z(), self.place_step),
                    true,
                ),
                LayPhase::Release => (target, false),
                LayPhase::Settle | LayPhase::Done => (
                    GraspPolicy::waypoint(&tcp, &target, &Vector3::z(), self.place_step),
                    false,
                ),
            };
            let joints = self.pick.ik_towards(&q, &waypoint)?;
            row[..dof].copy_from_slice(&joints[..dof]);
            row[dof] = if close { 1.0 } else { -1.0 };
        }
        Ok(out)
    }
}
