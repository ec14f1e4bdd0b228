//! The scripted pick behind the [`Policy`] interface: the IK reference (or a learned
//! reach policy) in phase 1, then straight-line waypoints solved by the same IK: down
//! the tool axis to the grasp frame, close, straight up by the lift, hold.
//!
//! It reads nothing but the observation: the phase one-hot says what to do, the goal
//! block says where the phase's target is.

use super::Phase;
use crate::config::{Config, ObservationMode, TaskConfig};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use crate::task::{goal_observation, IkPolicy, PhaseSequence, Target};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

/// The scripted grasp: IK reach (or `reach`, a policy of the reach task), approach,
/// close, lift, hold.
pub struct GraspPolicy {
    robot: Arc<Robot>,
    ik: IkPolicy,
    reach: Option<Box<dyn Policy>>,
    /// The task whose observation layout the reach policy reads.
    task: TaskConfig,
    /// Waypoint spacing along the approach and the lift, m per control step.
    approach_step: f64,
    lift_step: f64,
}

impl GraspPolicy {
    /// The scripted pick for `cfg`; `reach` (if any) drives phase 1 instead of the IK.
    pub fn new(robot: Arc<Robot>, cfg: &Config, reach: Option<Box<dyn Policy>>) -> Self {
        let period = cfg.task.control_period_s;
        GraspPolicy {
            ik: IkPolicy::new(robot.clone(), &cfg.task),
            robot,
            reach,
            task: cfg.task.clone(),
            approach_step: cfg.grasp.approach_speed_mm_s / 1000.0 * period,
            lift_step: cfg.grasp.lift_speed_mm_s / 1000.0 * period,
        }
    }

    /// The phase target the observation's goal block describes, for arm angles `q`.
    pub(crate) fn target(&self, q: &[f64], goal: &[f64]) -> Isometry3<f64> {
        match self.task.observation {
            ObservationMode::Study => Target::grasp_from_observation(
                [goal[0], goal[1], goal[2]],
                [goal[3], goal[4], goal[5]],
            ),
            ObservationMode::Relative => {
                let tcp = self.robot.tcp_pose(q);
                Isometry3::from_parts(
                    Translation3::from(
                        tcp.translation.vector + Vector3::new(goal[0], goal[1], goal[2]),
                    ),
                    UnitQuaternion::from_scaled_axis(Vector3::new(goal[3], goal[4], goal[5]))
                        * tcp.rotation,
                )
            }
        }
    }

    /// The IK's joint actions towards `pose` from angles `q`.
    pub(crate) fn ik_towards(&mut self, q: &[f64], pose: &Isometry3<f64>) -> Result<Vec<f32>> {
        let tcp = self.robot.tcp_pose(q);
        let block = goal_observation(&self.task, &tcp, pose, None);
        let obs: Vec<f32> = q.iter().chain(block.iter()).map(|v| *v as f32).collect();
        self.ik.act(&obs, 1, true)
    }

    /// A waypoint `step` along the line that ends at `end` with direction `axis` (unit,
    /// pointing towards `end`), from the TCP's position projected on that line.
    pub(crate) fn waypoint(
        tcp: &Vector3<f64>,
        end: &Isometry3<f64>,
        axis: &Vector3<f64>,
        step: f64,
    ) -> Isometry3<f64> {
        let remaining = (end.translation.vector - tcp).dot(axis);
        let next = (remaining - step).max(0.0);
        Isometry3::from_parts(
            Translation3::from(end.translation.vector - axis * next),
            end.rotation,
        )
    }
}

impl Policy for GraspPolicy {
    fn act(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        // The arm's joint actions, then the gripper's.
        let dof = self.robot.dof();
        let act_dim = dof + 1;
        let reach_dim = self.task.observation.dim_for(dof);
        let dim = reach_dim + super::GRASP_EXTRA_OBS;
        if obs.len() != n * dim {
            return Err(Error::Shape {
                context: "grasp policy observations",
                expected: n * dim,
                got: obs.len(),
            });
        }
        let mut out = vec![0.0f32; n * act_dim];
        // Phase-1 rows of a learned reach go through it as one batch.
        let mut learned_rows = Vec::new();
        for (i, o) in obs.chunks_exact(dim).enumerate() {
            let phase = Phase::from_one_hot(&o[reach_dim..]);
            let q: Vec<f64> = o[..dof].iter().map(|v| f64::from(*v)).collect();
            let goal: Vec<f64> = o[dof..reach_dim].iter().map(|v| f64::from(*v)).collect();
            let target = self.target(&q, &goal);
            let tcp = self.robot.tcp_pose(&q).translation.vector;
            let (joints, close) = match phase {
                Phase::Reach if self.reach.is_some() => {
                    learned_rows.push(i);
                    continue;
                }
                Phase::Reach => (self.ik.act(&o[..reach_dim], 1, true)?, false),
                Phase::Approach => {
                    let axis = target.rotation * Vector3::z();
                    let wp = Self::waypoint(&tcp, &target, &axis, self.approach_step);
                    (self.ik_towards(&q, &wp)?, false)
                }
                Phase::Close => (self.ik_towards(&q, &target)?, true),
                Phase::Lift => {
                    let wp = Self::waypoint(&tcp, &target, &Vector3::z(), self.lift_step);
                    (self.ik_towards(&q, &wp)?, true)
                }
                Phase::Hold | Phase::Done => (self.ik_towards(&q, &target)?, true),
            };
            let row = &mut out[i * act_dim..(i + 1) * act_dim];
            row[..dof].copy_from_slice(&joints[..dof]);
            row[dof] = if close { 1.0 } else { -1.0 };
        }
        if let Some(reach) = self.reach.as_mut() {
            if !learned_rows.is_empty() {
                let batch: Vec<f32> = learned_rows
                    .iter()
                    .flat_map(|&i| obs[i * dim..i * dim + reach_dim].iter().copied())
                    .collect();
                let actions = reach.act(&batch, learned_rows.len(), deterministic)?;
                if actions.len() != learned_rows.len() * dof {
                    return Err(Error::Shape {
                        context: "reach policy actions in the grasp task",
                        expected: learned_rows.len() * dof,
                        got: actions.len(),
                    });
                }
                for (k, &i) in learned_rows.iter().enumerate() {
                    let row = &mut out[i * act_dim..(i + 1) * act_dim];
                    row[..dof].copy_from_slice(&actions[k * dof..(k + 1) * dof]);
                    row[dof] = -1.0;
                }
            }
        }
        Ok(out)
    }
}
