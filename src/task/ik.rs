//! The scripted reference policy: damped least squares on the kinematic Jacobian.
//!
//! It reads nothing but the observation (joint angles, target position, target angles),
//! so it runs behind the same [`Policy`] interface as the learned actor. It shows the
//! sampled targets are reachable and gives the best-case success figure.

use super::{Target, ACT_DIM};
use crate::config::{ObservationMode, TaskConfig};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use nalgebra::{Isometry3, Matrix6, Vector6};
use std::collections::HashMap;
use std::sync::Arc;

/// Reference controller: solve the target's joint configuration by damped least squares
/// on the kinematic model (trying both wrist configurations, keeping the solution inside
/// the joint ranges nearest the current angles), then move towards it in joint space at
/// up to the action scale per step. Closing the loop on the *measured* angles removes the
/// motors' sag under gravity. A target with no valid solution falls back to one DLS step
/// per control step and is reported by its final error like any other failure.
pub struct IkPolicy {
    robot: Arc<Robot>,
    /// The task whose action scale (possibly finer near the target) maps joint changes
    /// to actions.
    task: TaskConfig,
    /// Joint change at action 1.0 at the last target seen, rad.
    action_scale: f64,
    /// Damping of the least-squares solve (m).
    pub damping: f64,
    /// Weight of rotation error (m per rad) against position error.
    pub rotation_weight: f64,
    /// Solved goals by target (the 6 target floats of the observation).
    goals: HashMap<[u32; 6], Option<[f64; ACT_DIM]>>,
    observation: ObservationMode,
}

/// Solver tolerances: well inside the task's 10 mm / 15 deg.
const SOLVE_POSITION_TOL: f64 = 2e-4;
const SOLVE_ROTATION_TOL: f64 = 1e-3;
const SOLVE_ITERATIONS: usize = 300;

impl IkPolicy {
    pub fn new(robot: Arc<Robot>, task: &TaskConfig) -> Self {
        IkPolicy {
            robot,
            task: task.clone(),
            action_scale: task.action_scale_deg.to_radians(),
            damping: 0.01,
            rotation_weight: 0.5,
            goals: HashMap::new(),
            observation: task.observation,
        }
    }

    /// Weighted pose error and Jacobian at `q` for `target`.
    fn error(&self, q: &[f64], target: &Isometry3<f64>) -> (Vector6<f64>, Matrix6<f64>, f64, f64) {
        let (tcp, mut jac) = self.robot.kinematics.jacobian(q);
        let dp = target.translation.vector - tcp.translation.vector;
        let dr = (target.rotation * tcp.rotation.inverse()).scaled_axis();
        let w = self.rotation_weight;
        for r in 3..6 {
            for c in 0..6 {
                jac[(r, c)] *= w;
            }
        }
        (
            Vector6::new(dp.x, dp.y, dp.z, dr.x * w, dr.y * w, dr.z * w),
            jac,
            dp.norm(),
            dr.norm(),
        )
    }

    /// One damped-least-squares step (rad), unclamped.
    fn dls_step(&self, e: &Vector6<f64>, jac: &Matrix6<f64>) -> Vector6<f64> {
        let jjt = jac * jac.transpose() + Matrix6::identity() * (self.damping * self.damping);
        jjt.cholesky()
            .map_or_else(Vector6::zeros, |ch| jac.transpose() * ch.solve(e))
    }

    /// Iterate DLS from `seed`, staying inside the joint ranges; `Some` if it converges.
    pub fn solve(&self, target: &Isometry3<f64>, seed: &[f64; ACT_DIM]) -> Option<[f64; ACT_DIM]> {
        let limits = self.robot.arm_limits();
        let mut q = *seed;
        for _ in 0..SOLVE_ITERATIONS {
            let (e, jac, dp, dr) = self.error(&q, target);
            if dp < SOLVE_POSITION_TOL && dr < SOLVE_ROTATION_TOL {
                return Some(q);
            }
            let dq = self.dls_step(&e, &jac);
            let biggest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let shrink = if biggest > 0.2 { 0.2 / biggest } else { 1.0 };
            for i in 0..ACT_DIM {
                q[i] = (q[i] + dq[i] * shrink).clamp(limits[i].0, limits[i].1);
            }
        }
        None
    }

    /// The goal configuration for `target` nearest `q`: seeds are `q` and its wrist flip.
    fn goal(&self, target: &Isometry3<f64>, q: &[f64; ACT_DIM]) -> Option<[f64; ACT_DIM]> {
        let flip = |q: &[f64; ACT_DIM], turn: f64| {
            let mut f = *q;
            f[3] += turn;
            f[4] = -f[4];
            f[5] += turn;
            f
        };
        let seeds = [
            *q,
            flip(q, std::f64::consts::PI),
            flip(q, -std::f64::consts::PI),
        ];
        let limits = self.robot.arm_limits();
        seeds
            .iter()
            .map(|s| {
                let mut s = *s;
                for i in 0..ACT_DIM {
                    s[i] = s[i].clamp(limits[i].0, limits[i].1);
                }
                s
            })
            .filter_map(|s| self.solve(target, &s))
            .min_by(|a, b| {
                let dist =
                    |g: &[f64; ACT_DIM]| g.iter().zip(q).map(|(x, y)| (x - y).abs()).sum::<f64>();
                dist(a).total_cmp(&dist(b))
            })
    }

    /// Joint change (rad) for one observation.
    pub fn joint_step(&mut self, obs: &[f32]) -> [f64; ACT_DIM] {
        let o: Vec<f64> = obs.iter().map(|v| f64::from(*v)).collect();
        let mut q = [0.0; ACT_DIM];
        q.copy_from_slice(&o[0..ACT_DIM]);
        let target = match self.observation {
            ObservationMode::Study => {
                Target::grasp_from_observation([o[6], o[7], o[8]], [o[9], o[10], o[11]])
            }
            // The relative layout carries the error from the TCP: undo it with the FK.
            ObservationMode::Relative => {
                let tcp = self.robot.tcp_pose(&q);
                let dp = nalgebra::Vector3::new(o[6], o[7], o[8]);
                let rv = nalgebra::Vector3::new(o[9], o[10], o[11]);
                Isometry3::from_parts(
                    nalgebra::Translation3::from(tcp.translation.vector + dp),
                    nalgebra::UnitQuaternion::from_scaled_axis(rv) * tcp.rotation,
                )
            }
        };
        // The env scales actions by the distance at the last state; so does the policy.
        let d = (target.translation.vector - self.robot.tcp_pose(&q).translation.vector).norm();
        self.action_scale = super::action_scale(&self.task, d);
        // In the relative layout the target moves in the observation as the arm moves,
        // so the cache is keyed by the reconstructed target, rounded to 0.1 mm / 1e-4.
        let mut key = [0u32; 6];
        let t = target.translation.vector;
        let r = target.rotation.scaled_axis();
        for (k, v) in key.iter_mut().zip([t.x, t.y, t.z, r.x, r.y, r.z]) {
            *k = ((v * 1e4).round() as i64) as u32;
        }
        let goal = match self.goals.get(&key) {
            Some(g) => *g,
            None => {
                let g = self.goal(&target, &q);
                // One entry per live target is all that is needed; bound the cache.
                if self.goals.len() >= 4096 {
                    self.goals.clear();
                }
                self.goals.insert(key, g);
                g
            }
        };
        let dq: Vector6<f64> = match goal {
            Some(g) => Vector6::from_iterator(g.iter().zip(&q).map(|(a, b)| a - b)),
            None => {
                let (e, jac, _, _) = self.error(&q, &target);
                self.dls_step(&e, &jac)
            }
        };
        // Scale the whole step down together so its direction is kept.
        let biggest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let shrink = if biggest > self.action_scale {
            self.action_scale / biggest
        } else {
            1.0
        };
        let mut out = [0.0; ACT_DIM];
        for i in 0..ACT_DIM {
            out[i] = dq[i] * shrink;
        }
        out
    }
}

impl Policy for IkPolicy {
    fn act(&mut self, obs: &[f32], n: usize, _deterministic: bool) -> Result<Vec<f32>> {
        let dim = self.observation.dim();
        if obs.len() != n * dim {
            return Err(Error::Shape {
                context: "IK policy observations",
                expected: n * dim,
                got: obs.len(),
            });
        }
        let mut out = Vec::with_capacity(n * ACT_DIM);
        for o in obs.chunks_exact(dim) {
            let dq = self.joint_step(o);
            out.extend(dq.iter().map(|v| {
                let x = (v / self.action_scale).clamp(-1.0, 1.0);
                super::unshape_action(x, self.task.action_exponent) as f32
            }));
        }
        Ok(out)
    }
}
