//! Bounds of every value the reach task can hand out: the observation, the achieved goal
//! (the TCP pose) and the desired goal (the grasp pose). The Python binding declares its
//! Gymnasium spaces with them; a test checks that long random rollouts stay inside.

use super::{ReachEnv, GOAL_DIM};
use crate::config::{ObservationMode, TaskConfig};
use crate::robot::Robot;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// How far a measured joint angle may pass its range, rad. The range is a constraint of
/// the physics solver, which lets a joint driven against it overshoot by a little; 2 deg
/// is well above what the bounds test measures.
pub const JOINT_RANGE_SLACK: f64 = 2.0 * PI / 180.0;

/// Lower and upper bounds of one vector, element by element.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    pub low: Vec<f32>,
    pub high: Vec<f32>,
}

impl Bounds {
    /// Append the bounds of one more element.
    pub fn push(&mut self, low: f64, high: f64) {
        // Rounding to f32 outwards keeps every f32 value of a quantity inside.
        self.low.push(round_down(low));
        self.high.push(round_up(high));
    }

    /// Whether `v` lies inside (same length, every element within its bounds).
    pub fn contains(&self, v: &[f32]) -> bool {
        v.len() == self.low.len()
            && v.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(x, (lo, hi))| lo <= x && x <= hi)
    }
}

/// The next f32 towards +inf (`f32::next_up` needs a newer Rust than the crate's 1.85).
fn step_up(f: f32) -> f32 {
    if f.is_nan() || f == f32::INFINITY {
        f
    } else if f == 0.0 {
        f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() + 1)
    } else {
        f32::from_bits(f.to_bits() - 1)
    }
}

fn round_down(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x {
        -step_up(-f)
    } else {
        f
    }
}

fn round_up(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x {
        step_up(f)
    } else {
        f
    }
}

/// The bounds of the observation, the achieved goal and the desired goal of a world.
#[derive(Clone, Debug, PartialEq)]
pub struct SpaceBounds {
    pub observation: Bounds,
    pub achieved_goal: Bounds,
    pub desired_goal: Bounds,
}

/// A box holding every TCP position the arm can reach: around the first joint (fixed in
/// the base), the sum of the distances between consecutive joint frames and to the TCP
/// (each distance is the same in every configuration, so no pose gets farther).
fn tcp_box(robot: &Robot) -> ([f64; 3], [f64; 3]) {
    let q = vec![0.0; robot.dof()];
    let (frames, tcp) = robot.kinematics.joint_frames(&q);
    let origin = frames
        .first()
        .map_or(Vector3::zeros(), |f| f.translation.vector);
    let mut reach = 0.0;
    let mut prev = origin;
    for f in frames.iter().skip(1) {
        reach += (f.translation.vector - prev).norm();
        prev = f.translation.vector;
    }
    reach += (tcp.translation.vector - prev).norm();
    // A millimetre for the simulated bodies' float32 poses.
    let reach = reach + 1e-3;
    (
        [origin.x - reach, origin.y - reach, origin.z - reach],
        [origin.x + reach, origin.y + reach, origin.z + reach],
    )
}

/// A box holding every grasp position: the corner's range widened by the grasp offset's
/// length in every direction (the brick's rotation points the offset anywhere).
fn target_box(cfg: &TaskConfig) -> ([f64; 3], [f64; 3]) {
    corner_box(cfg, Vector3::from(cfg.grasp_offset_mm).norm())
}

/// The brick corner's range widened by `radius_mm` in every direction, m.
pub(crate) fn corner_box(cfg: &TaskConfig, radius_mm: f64) -> ([f64; 3], [f64; 3]) {
    let offset = radius_mm / 1000.0 + 1e-6;
    let r = [cfg.corner_x_mm, cfg.corner_y_mm, cfg.corner_z_mm];
    let lo = r.map(|[a, b]| a.min(b) / 1000.0 - offset);
    let hi = r.map(|[a, b]| a.max(b) / 1000.0 + offset);
    (lo, hi)
}

/// Quaternion components are unit-bounded.
fn push_quaternion(b: &mut Bounds) {
    for _ in 0..4 {
        b.push(-1.0, 1.0);
    }
}

impl ReachEnv {
    /// Bounds that every observation and goal of this world lies within.
    pub fn space_bounds(&self) -> SpaceBounds {
        self.space_bounds_for(target_box(&self.config().task))
    }

    /// The same with `target` (lower and upper corner, m) as the box holding every target
    /// position the observation is taken towards.
    pub(crate) fn space_bounds_for(&self, target: ([f64; 3], [f64; 3])) -> SpaceBounds {
        let task = &self.config().task;
        let empty = || Bounds {
            low: Vec::new(),
            high: Vec::new(),
        };
        let mut obs = empty();
        for (lo, hi) in self.robot().arm_limits() {
            obs.push(lo - JOINT_RANGE_SLACK, hi + JOINT_RANGE_SLACK);
        }
        let (t_lo, t_hi) = target;
        let (p_lo, p_hi) = tcp_box(self.robot());
        match task.observation {
            ObservationMode::Study => {
                for i in 0..3 {
                    obs.push(t_lo[i], t_hi[i]);
                }
                // The sampled target's angles are (altitude, 0, azimuth).
                let deg = |[a, b]: [f64; 2]| (a.min(b).to_radians(), a.max(b).to_radians());
                let (alt_lo, alt_hi) = deg(task.altitude_deg);
                let (az_lo, az_hi) = deg(task.azimuth_deg);
                obs.push(alt_lo, alt_hi);
                obs.push(0.0, 0.0);
                // The observed azimuth is wrapped to (-pi, pi]: so is its range, which is
                // all of it when the sampled range passes the wrap.
                let (lo, hi) = (super::wrap_angle(az_lo), super::wrap_angle(az_hi));
                if az_hi - az_lo >= 2.0 * PI || lo > hi {
                    obs.push(-PI, PI);
                } else {
                    obs.push(lo, hi);
                }
            }
            ObservationMode::Relative => {
                for i in 0..3 {
                    obs.push(t_lo[i] - p_hi[i], t_hi[i] - p_lo[i]);
                }
                // A rotation vector's length is the angle, at most pi.
                for _ in 0..3 {
                    obs.push(-PI, PI);
                }
                for _ in 0..6 {
                    obs.push(-1.0, 1.0);
                }
            }
        }
        let mut achieved = empty();
        let mut desired = empty();
        for i in 0..3 {
            achieved.push(p_lo[i], p_hi[i]);
            desired.push(t_lo[i], t_hi[i]);
        }
        push_quaternion(&mut achieved);
        push_quaternion(&mut desired);
        debug_assert_eq!(achieved.low.len(), GOAL_DIM);
        SpaceBounds {
            observation: obs,
            achieved_goal: achieved,
            desired_goal: desired,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::Config;
    use crate::env::Env;
    use rand::{Rng as _, SeedableRng};

    /// `steps` steps of full actions, +1 with probability 0.8 (long pushes in one
    /// direction reach the joint stops), resetting at episode ends; `check` sees every
    /// observation before it is acted on.
    pub(crate) fn random_pushes<E: Env>(
        env: &mut E,
        steps: usize,
        seed: u64,
        mut check: impl FnMut(&E, &[f32]),
    ) {
        let mut rng = crate::seed::Rng::seed_from_u64(seed);
        let mut obs = env.reset();
        for _ in 0..steps {
            check(env, &obs);
            let action: Vec<f32> = (0..env.act_dim())
                .map(|_| if rng.random_bool(0.8) { 1.0 } else { -1.0 })
                .collect();
            let step = env.step(&action);
            obs = if step.terminated || step.truncated {
                env.reset()
            } else {
                step.obs
            };
        }
    }

    /// Full random actions drive joints into their ranges and the tool into the ground:
    /// every value must stay inside the declared bounds. Reports the largest joint
    /// overshoot so the slack can be judged.
    fn check_rollouts(cfg: &Config, steps: usize) {
        let mut env = super::super::make_env(cfg, 7).expect("env");
        let b = env.space_bounds();
        assert_eq!(b.observation.low.len(), env.obs_dim());
        let limits = env.robot().arm_limits();
        let mut worst = 0.0f64;
        random_pushes(&mut env, steps, 3, |env, obs| {
            assert!(b.observation.contains(obs), "observation {obs:?} outside");
            assert!(b.achieved_goal.contains(&env.achieved_goal()));
            assert!(b.desired_goal.contains(&env.desired_goal()));
            for (q, (lo, hi)) in obs.iter().zip(&limits) {
                let q = f64::from(*q);
                worst = worst.max(lo - q).max(q - hi);
            }
        });
        eprintln!("largest joint overshoot {:.4} deg", worst.to_degrees());
        assert!(worst < JOINT_RANGE_SLACK);
    }

    #[test]
    fn random_rollouts_stay_inside_the_bounds() {
        let mut cfg = Config::default();
        cfg.task.max_steps = 200;
        check_rollouts(&cfg, 400);
        cfg.task.observation = ObservationMode::Study;
        check_rollouts(&cfg, 200);
    }

    #[test]
    fn regression_a_study_azimuth_range_past_180_deg_bounds_the_wrapped_azimuth() {
        // The bound was the configured range, [90, 270] deg here, while the observed
        // azimuth of 180..270 deg comes wrapped to -180..-90.
        let mut cfg = Config::default();
        cfg.task.observation = ObservationMode::Study;
        cfg.task.azimuth_deg = [90.0, 270.0];
        let b = super::super::make_env(&cfg, 7).expect("env").space_bounds();
        let az = b.observation.low.len() - 1;
        let pi = std::f32::consts::PI;
        assert!(b.observation.low[az] <= -pi + 1e-6 && b.observation.high[az] >= pi - 1e-6);
        let mut env = super::super::make_env(&cfg, 7).expect("env");
        for _ in 0..64 {
            let obs = env.reset();
            assert!(b.observation.contains(&obs), "{obs:?}");
        }
        // A range inside (-180, 180] keeps its own bound, wrapped: 200..250 deg is
        // -160..-110.
        cfg.task.azimuth_deg = [200.0, 250.0];
        let b = super::super::make_env(&cfg, 7).expect("env").space_bounds();
        let (lo, hi) = (b.observation.low[az], b.observation.high[az]);
        assert!((f64::from(lo) + 160f64.to_radians()).abs() < 1e-5, "{lo}");
        assert!((f64::from(hi) + 110f64.to_radians()).abs() < 1e-5, "{hi}");
    }

    #[test]
    fn bounds_round_outwards() {
        let x = 0.1f64;
        assert!(f64::from(round_down(x)) <= x && f64::from(round_up(x)) >= x);
        assert!(round_down(x) < round_up(x));
        assert_eq!(round_down(0.5), 0.5);
        assert_eq!(round_up(0.5), 0.5);
    }
}
