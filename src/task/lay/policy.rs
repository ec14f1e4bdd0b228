//! The scripted lay behind the [`Policy`] interface: the scripted pick while the lay
//! phase is the pick, then the IK: in joint space to the pre-place pose (its solve
//! also seeded from the home pose, so the wrist unwinds), then waypoints straight down to the release pose, open there, straight up.
//!
//! Like the scripted pick it reads nothing but the observation: the lay phase one-hot
//! says what to do, the goal block where the phase's target is.

use super::LayPhase;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use crate::task::grasp::GraspPolicy;
use crate::task::{goal_observation, IkPolicy, PhaseSequence};
use nalgebra::{Isometry3, Vector3};
use std::sync::Arc;

/// The scripted lay: pick, carry, place, release, retreat.
pub struct LayPolicy {
    robot: Arc<Robot>,
    pick: GraspPolicy,
    /// The IK after the pick, its solves also seeded from the home pose.
    ik: IkPolicy,
    task: crate::config::TaskConfig,
    /// Length of the grasp task's observation (the lay's adds the phase one-hot).
    pick_dim: usize,
    /// Waypoint spacing of the descent and the retreat, m per control step.
    place_step: f64,
}

impl LayPolicy {
    pub fn new(robot: Arc<Robot>, cfg: &Config) -> Self {
        let period = cfg.task.control_period_s;
        let dof = robot.dof();
        let mut ik = IkPolicy::new(robot.clone(), &cfg.task);
        ik.seed_from_home = true;
        LayPolicy {
            pick: GraspPolicy::new(robot.clone(), cfg, None),
            ik,
            task: cfg.task.clone(),
            pick_dim: cfg.task.observation.dim_for(dof) + crate::task::grasp::GRASP_EXTRA_OBS,
            robot,
            place_step: cfg.lay.place_speed_mm_s / 1000.0 * period,
        }
    }

    /// The IK's joint actions towards `pose` from angles `q`.
    fn ik_towards(&mut self, q: &[f64], pose: &Isometry3<f64>) -> Result<Vec<f32>> {
        let tcp = self.robot.tcp_pose(q);
        let block = goal_observation(&self.task, &tcp, pose, None);
        let obs: Vec<f32> = q.iter().chain(block.iter()).map(|v| *v as f32).collect();
        self.ik.act(&obs, 1, true)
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
                // In joint space: a Cartesian line from a complex pose can run the
                // wrist into its limits.
                LayPhase::Pick | LayPhase::Carry => (target, true),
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
            let joints = self.ik_towards(&q, &waypoint)?;
            row[..dof].copy_from_slice(&joints[..dof]);
            row[dof] = if close { 1.0 } else { -1.0 };
        }
        Ok(out)
    }
}
