//! The scripted reference policy: damped least squares on the kinematic Jacobian.
//!
//! It reads nothing but the observation (joint angles, target position, target angles),
//! so it runs behind the same [`Policy`] interface as the learned actor. It shows the
//! sampled targets are reachable and gives the best-case success figure.

use super::Target;
use crate::config::{ObservationMode, TaskConfig};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::robot::Robot;
use nalgebra::{DVector, Isometry3, Matrix6, Vector6};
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
    /// Arms with more than 6 joints: gain of the null-space pull towards the home pose
    /// (`task.initial_joints_deg`), per solver iteration (0..1). Default 0.1.
    pub null_space_gain: f64,
    /// Also seed every solve from the home pose turned about the base towards the
    /// target (always done for a redundant arm): a far target, as the lay's carry has,
    /// then finds a solution with the wrist unwound. Default false.
    pub seed_from_home: bool,
    /// Solved goals by target (the 6 target floats of the observation).
    goals: HashMap<[u32; 6], Option<Vec<f64>>>,
    observation: ObservationMode,
    /// The home pose, rad: the redundant arm's null-space reference and an extra seed.
    home: Vec<f64>,
}

/// Solver tolerances: well inside the task's 10 mm / 15 deg.
const SOLVE_POSITION_TOL: f64 = 2e-4;
const SOLVE_ROTATION_TOL: f64 = 1e-3;
const SOLVE_ITERATIONS: usize = 300;
/// Seeds spread over the joint ranges (a Halton sequence) once the near seeds fail, and
/// how many of their solutions to choose the nearest from.
const SPREAD_SEEDS: usize = 48;
const SPREAD_SOLUTIONS: usize = 4;
/// Bases of the Halton sequence, one per joint.
const PRIMES: [usize; 8] = [2, 3, 5, 7, 11, 13, 17, 19];

/// The range seeds are spread over for a joint of range `(lo, hi)`, rad: a continuous
/// joint's infinite range becomes one turn about its zero.
fn seed_span((lo, hi): (f64, f64)) -> (f64, f64) {
    use std::f64::consts::PI;
    let lo = if lo.is_finite() { lo } else { -PI };
    let hi = if hi.is_finite() { hi } else { PI };
    (lo, hi.max(lo))
}

/// The van der Corput radical inverse of `k` in `base`, in [0, 1).
fn radical_inverse(mut k: usize, base: usize) -> f64 {
    let (mut x, mut f) = (0.0, 1.0 / base as f64);
    while k > 0 {
        x += (k % base) as f64 * f;
        k /= base;
        f /= base as f64;
    }
    x
}

impl IkPolicy {
    pub fn new(robot: Arc<Robot>, task: &TaskConfig) -> Self {
        IkPolicy {
            home: task.initial_joints_rad(),
            robot,
            task: task.clone(),
            action_scale: task.action_scale_deg.to_radians(),
            damping: 0.01,
            rotation_weight: 0.5,
            null_space_gain: 0.1,
            seed_from_home: false,
            goals: HashMap::new(),
            observation: task.observation,
        }
    }

    fn dof(&self) -> usize {
        self.robot.dof()
    }

    /// Weighted pose error and Jacobian at `q` for `target` (a 6-joint arm).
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

    /// One damped-least-squares step (rad), unclamped (a 6-joint arm).
    fn dls_step(&self, e: &Vector6<f64>, jac: &Matrix6<f64>) -> Vector6<f64> {
        let jjt = jac * jac.transpose() + Matrix6::identity() * (self.damping * self.damping);
        jjt.cholesky()
            .map_or_else(Vector6::zeros, |ch| jac.transpose() * ch.solve(e))
    }

    /// One damped-least-squares step of an arm of any joint count, with `pull` (rad,
    /// per joint) projected into the Jacobian's null space; position and rotation error.
    fn dls_step_n(
        &self,
        q: &[f64],
        target: &Isometry3<f64>,
        pull: Option<&[f64]>,
    ) -> (Vec<f64>, f64, f64) {
        let (tcp, mut jac) = self.robot.kinematics.jacobian_n(q);
        let dp = target.translation.vector - tcp.translation.vector;
        let dr = (target.rotation * tcp.rotation.inverse()).scaled_axis();
        let w = self.rotation_weight;
        for r in 3..6 {
            for c in 0..jac.ncols() {
                jac[(r, c)] *= w;
            }
        }
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x * w, dr.y * w, dr.z * w);
        let jjt = &jac * jac.transpose() + Matrix6::identity() * (self.damping * self.damping);
        let Some(ch) = jjt.cholesky() else {
            return (vec![0.0; q.len()], dp.norm(), dr.norm());
        };
        let mut dq = jac.transpose() * ch.solve(&e);
        if let Some(pull) = pull {
            // (I - J+ J) pull with the damped pseudo-inverse J+ = J^T (J J^T + l^2)^-1:
            // moves along the self-motion of a redundant arm without moving the tool.
            let z = DVector::from_column_slice(pull);
            let jz = &jac * &z;
            dq += z - jac.transpose() * ch.solve(&jz);
        }
        (dq.iter().copied().collect(), dp.norm(), dr.norm())
    }

    /// The null-space pull towards home at `q` (redundant arms only).
    fn home_pull(&self, q: &[f64]) -> Option<Vec<f64>> {
        (self.dof() > 6 && self.null_space_gain > 0.0).then(|| {
            q.iter()
                .zip(&self.home)
                .map(|(a, h)| self.null_space_gain * (h - a))
                .collect()
        })
    }

    /// Iterate DLS from `seed`, staying inside the joint ranges; `Some` if it converges.
    pub fn solve(&self, target: &Isometry3<f64>, seed: &[f64]) -> Option<Vec<f64>> {
        let limits = self.robot.arm_limits();
        let mut q = seed.to_vec();
        let n = self.dof();
        for _ in 0..SOLVE_ITERATIONS {
            let (dq, dp, dr) = if n == 6 {
                let (e, jac, dp, dr) = self.error(&q, target);
                (self.dls_step(&e, &jac).iter().copied().collect(), dp, dr)
            } else {
                let pull = self.home_pull(&q);
                self.dls_step_n(&q, target, pull.as_deref())
            };
            if dp < SOLVE_POSITION_TOL && dr < SOLVE_ROTATION_TOL {
                return Some(q);
            }
            let biggest = dq.iter().fold(0.0f64, |m: f64, v| m.max(v.abs()));
            let shrink = if biggest > 0.2 { 0.2 / biggest } else { 1.0 };
            for i in 0..n {
                q[i] = (q[i] + dq[i] * shrink).clamp(limits[i].0, limits[i].1);
            }
        }
        None
    }

    /// The goal configuration for `target` nearest `q`: seeds are `q` and its wrist flip
    /// (the last three joints), and for a redundant arm the home pose too.
    fn goal(&self, target: &Isometry3<f64>, q: &[f64]) -> Option<Vec<f64>> {
        let n = q.len();
        let flip = |q: &[f64], turn: f64| {
            let mut f = q.to_vec();
            f[n - 3] += turn;
            f[n - 2] = -f[n - 2];
            f[n - 1] += turn;
            f
        };
        let mut seeds = vec![q.to_vec()];
        // The flips assume a wrist of three joints; an arm of fewer has none to flip.
        if n >= 3 {
            seeds.push(flip(q, std::f64::consts::PI));
            seeds.push(flip(q, -std::f64::consts::PI));
        }
        if n > 6 || self.seed_from_home {
            // The home pose, and the home pose turned about the base towards the target:
            // a redundant arm's elbow then starts where it should end.
            let home_tcp = self.robot.tcp_pose(&self.home).translation.vector;
            let t = target.translation.vector;
            let mut turned = self.home.clone();
            turned[0] += t.y.atan2(t.x) - home_tcp.y.atan2(home_tcp.x);
            seeds.push(self.home.clone());
            seeds.push(turned);
        }
        let limits = self.robot.arm_limits();
        let clamp = |mut s: Vec<f64>| {
            for i in 0..n {
                s[i] = s[i].clamp(limits[i].0, limits[i].1);
            }
            s
        };
        let nearest = |a: &Vec<f64>, b: &Vec<f64>| {
            let dist = |g: &[f64]| g.iter().zip(q).map(|(x, y)| (x - y).abs()).sum::<f64>();
            dist(a).total_cmp(&dist(b))
        };
        let near = seeds
            .into_iter()
            .map(clamp)
            .filter_map(|s| self.solve(target, &s))
            .min_by(nearest);
        if near.is_some() || n <= 6 {
            return near;
        }
        // A redundant arm none of whose near seeds converged: the solve fell into a
        // local minimum (a short arm carrying a long tool meets them often) rather than
        // proving the target unreachable. Spread seeds over the joint ranges, the same for
        // every target, and keep the first few solutions' nearest. (A 6-joint arm has
        // its few solutions among the near seeds and their wrist flips.)
        let mut found = Vec::new();
        for k in 1..=SPREAD_SEEDS {
            let seed: Vec<f64> = (0..n)
                .map(|i| {
                    let (lo, hi) = seed_span(limits[i]);
                    lo + (hi - lo) * radical_inverse(k, PRIMES[i % PRIMES.len()])
                })
                .collect();
            if let Some(g) = self.solve(target, &seed) {
                found.push(g);
                if found.len() >= SPREAD_SOLUTIONS {
                    break;
                }
            }
        }
        found.into_iter().min_by(nearest)
    }

    /// Joint change (rad) for one observation.
    pub fn joint_step(&mut self, obs: &[f32]) -> Vec<f64> {
        let o: Vec<f64> = obs.iter().map(|v| f64::from(*v)).collect();
        let n = self.dof();
        let q = o[0..n].to_vec();
        let g = &o[n..];
        let target = match self.observation {
            ObservationMode::Study => {
                Target::grasp_from_observation([g[0], g[1], g[2]], [g[3], g[4], g[5]])
            }
            // The relative layout carries the error from the TCP: undo it with the FK.
            ObservationMode::Relative => {
                let tcp = self.robot.tcp_pose(&q);
                let dp = nalgebra::Vector3::new(g[0], g[1], g[2]);
                let rv = nalgebra::Vector3::new(g[3], g[4], g[5]);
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
            Some(g) => g.clone(),
            None => {
                let g = self.goal(&target, &q);
                // One entry per live target is all that is needed; bound the cache.
                if self.goals.len() >= 4096 {
                    self.goals.clear();
                }
                self.goals.insert(key, g.clone());
                g
            }
        };
        let dq: Vec<f64> = match goal {
            Some(g) => g.iter().zip(&q).map(|(a, b)| a - b).collect(),
            None if n == 6 => {
                let (e, jac, _, _) = self.error(&q, &target);
                self.dls_step(&e, &jac).iter().copied().collect()
            }
            None => self.dls_step_n(&q, &target, None).0,
        };
        // Scale the whole step down together so its direction is kept.
        let biggest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let shrink = if biggest > self.action_scale {
            self.action_scale / biggest
        } else {
            1.0
        };
        dq.iter().map(|v| v * shrink).collect()
    }
}

impl Policy for IkPolicy {
    fn act(&mut self, obs: &[f32], n: usize, _deterministic: bool) -> Result<Vec<f32>> {
        let dim = self.observation.dim_for(self.dof());
        if obs.len() != n * dim {
            return Err(Error::Shape {
                context: "IK policy observations",
                expected: n * dim,
                got: obs.len(),
            });
        }
        let mut out = Vec::with_capacity(n * self.dof());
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_seeds_cover_the_unit_interval_evenly() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(radical_inverse(1, 2), 0.5));
        assert!(close(radical_inverse(2, 2), 0.25));
        assert!(close(radical_inverse(3, 2), 0.75));
        assert!(close(radical_inverse(1, 3), 1.0 / 3.0));
        assert!(close(radical_inverse(3, 3), 1.0 / 9.0));
        // The first 2^k points of base 2 fall one in each of 2^k equal bins.
        let mut bins = [0usize; 16];
        for k in 0..16 {
            bins[(radical_inverse(k, 2) * 16.0) as usize] += 1;
        }
        assert!(bins.iter().all(|n| *n == 1), "{bins:?}");
    }

    #[test]
    fn regression_a_continuous_joint_gets_finite_spread_seeds() {
        // Fetch's roll joints have no limits: spreading seeds over (-inf, inf) gave NaN.
        let (lo, hi) = seed_span((f64::NEG_INFINITY, f64::INFINITY));
        assert!(lo.is_finite() && hi.is_finite() && hi > lo);
        assert_eq!(seed_span((-1.0, 2.0)), (-1.0, 2.0));
        assert_eq!(seed_span((0.5, f64::INFINITY)), (0.5, std::f64::consts::PI));
    }

    #[test]
    fn regression_the_ik_of_an_arm_of_two_joints_does_not_index_past_it() {
        // The wrist-flip seeds read the last three joints: a 2-joint arm panicked.
        let robot = Robot::from_urdf_str(
            r#"<robot name="two">
  <link name="base"/><link name="l1"/><link name="tcp"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="tcp"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"#,
            "tcp",
        )
        .expect("robot");
        let task = TaskConfig {
            initial_joints_deg: vec![0.0, 0.0],
            ..TaskConfig::default()
        };
        let ik = IkPolicy::new(Arc::new(robot), &task);
        let home = ik.robot.tcp_pose(&[0.0, 0.0]);
        let goal = ik.goal(&home, &[0.1, -0.1]).expect("its own pose solves");
        assert_eq!(goal.len(), 2);
    }
}
