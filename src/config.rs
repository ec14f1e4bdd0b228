//! The configuration, read from TOML. `Config::default()` is the study's setup; every
//! section rejects unknown keys, and [`Config::validate`] rejects values out of range.
//! Each section's field docs give the default and the unit.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Root of the configuration file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Root seed: every random stream of a run derives from it. Default 0.
    pub seed: u64,
    pub robot: RobotConfig,
    pub sim: SimConfig,
    pub task: TaskConfig,
    pub env: EnvConfig,
    pub agent: crate::agent::AgentConfig,
    pub train: crate::train::TrainConfig,
}

/// Which robot to load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF path; empty = the bundled KR 50 R2500 + 2FGP20-like gripper. Default "".
    pub urdf: String,
    /// Name of the tool-centre-point link. Default "tcp".
    pub tcp_link: String,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tcp_link: "tcp".into(),
        }
    }
}

/// Physics parameters.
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

/// How orientation error is measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RotationMetric {
    /// Geodesic angle on SO(3) between TCP and target orientation.
    #[default]
    Geodesic,
    /// The study's measure: |azimuth difference| + |altitude difference| of the approach axis.
    StudyAzimuthAltitude,
}

/// What the agent observes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationMode {
    /// The study's 12 values: joint angles, target position, target rotation angles.
    Study,
    /// 18 values: joint angles; target position minus TCP position (m) and the rotation
    /// vector from TCP to target orientation (rad), both in the base frame; and the same
    /// six through `tanh(x / 50 mm)` and `tanh(x / 0.1 rad)`, which resolve the last
    /// centimetres the success thresholds are about. The default.
    #[default]
    Relative,
}

impl ObservationMode {
    /// Length of the observation vector.
    pub fn dim(self) -> usize {
        match self {
            ObservationMode::Study => 12,
            ObservationMode::Relative => 18,
        }
    }
}

/// Which objective the reach task pays (`task.reward`); see `task::reward`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// A never-positive cost of distance and rotation on a coarse (linear) and a fine
    /// (exponential) scale, plus a terminal success reward: success is the optimum. The
    /// default.
    #[default]
    Cost,
    /// The study's exponential reward with its near and success bonuses (a preset for
    /// reproducing the study; its optimum is hovering near the target, not success).
    Study,
}

/// What to do when the arm touches something.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CollisionResponse {
    /// Report it in the step info only (the study's behaviour).
    #[default]
    Ignore,
    /// Subtract `collision_penalty` from the reward.
    Penalty,
    /// Subtract the penalty and end the episode (terminated).
    Terminate,
}

/// The study's reach task. Angles in degrees, lengths in millimetres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Brick base-corner x range, mm. Default [800, 2000].
    pub corner_x_mm: [f64; 2],
    /// Brick base-corner y range, mm. Default [400, 1400].
    pub corner_y_mm: [f64; 2],
    /// Brick base-corner z range, mm. Default [200, 600].
    pub corner_z_mm: [f64; 2],
    /// Brick rotation about world z (azimuth), deg. Default [-90, 0].
    pub azimuth_deg: [f64; 2],
    /// Brick rotation about its x axis (altitude), deg. Default [0, 90].
    pub altitude_deg: [f64; 2],
    /// Grasp point in the brick frame from the base corner, mm. Default [0, 0, 200].
    pub grasp_offset_mm: [f64; 3],
    /// Brick size (x, y, z), mm. Default [215, 102.5, 65].
    pub brick_size_mm: [f64; 3],
    /// Success distance, mm. Default 10.
    pub success_distance_mm: f64,
    /// Success rotation, deg. Default 15.
    pub success_rotation_deg: f64,
    /// Episode length limit, control steps. Default 384.
    pub max_steps: usize,
    /// Control period, seconds (physics steps per control step = period / dt). Default 0.05.
    pub control_period_s: f64,
    /// Joint angle change at action 1.0, deg per control step. Default 2.
    pub action_scale_deg: f64,
    /// Joint angle change at action 1.0 once the TCP is at the target, deg per control
    /// step; between the target and `action_scale_near_mm` the scale grows linearly to
    /// `action_scale_deg`. Finer steps near the target let a deterministic policy land
    /// inside millimetre thresholds (2 deg of A1 moves the tool up to 87 mm). 0 = off
    /// (the same scale everywhere). Default 0.
    pub action_scale_near_deg: f64,
    /// Distance over which the action scale grows from `action_scale_near_deg` to
    /// `action_scale_deg`, mm. Default 200.
    pub action_scale_near_mm: f64,
    /// Shape of the action map: a joint-target change of `scale * sign(a) * |a|^p`. Above
    /// 1 small actions move finely while a full action keeps the full speed; unlike
    /// `action_scale_near_deg` it does not depend on the goal, so hindsight relabelling
    /// stays exact. Default 1 (linear, the study's).
    pub action_exponent: f64,
    /// Initial joint angles A1..A6, deg. Default [0, -90, 90, 0, 90, 0].
    pub initial_joints_deg: [f64; 6],
    /// Objective: "cost" (never-positive cost + success reward) | "study". Default "cost".
    pub reward: Objective,
    /// Cost objective: weight of the linear coarse terms. Default 0.5.
    pub cost_coarse_weight: f64,
    /// Cost objective: distance at which the coarse distance cost reaches its weight, mm.
    /// Default 500.
    pub cost_coarse_distance_mm: f64,
    /// Cost objective: rotation at which the coarse rotation cost reaches its weight, deg.
    /// Default 57.29578 (1 rad).
    pub cost_coarse_rotation_deg: f64,
    /// Cost objective: weight of the exponential fine terms. Default 0.5.
    pub cost_fine_weight: f64,
    /// Cost objective: length scale of the fine distance term `1 - exp(-d / s)`, mm.
    /// Default 20.
    pub cost_fine_distance_mm: f64,
    /// Cost objective: scale of the fine rotation term, deg. Default 5.729578 (0.1 rad).
    pub cost_fine_rotation_deg: f64,
    /// Cost objective: reward of the step that reaches success (which ends the
    /// episode). Default 1.
    pub success_reward: f64,
    /// Cost objective: extra reward of the success step for how deep inside the
    /// thresholds it lands: `p * ((1 - d / d_success) + (1 - theta / theta_success)) / 2`.
    /// It makes the policy aim at the centre of the success region rather than at its
    /// edge. Default 0.
    pub success_precision_reward: f64,
    /// Study objective: distance length scale of the exponential reward, mm. Default 250.
    pub reward_distance_scale_mm: f64,
    /// Study objective: rotation scale of the exponential reward, deg. Default 30.
    pub reward_rotation_scale_deg: f64,
    /// Study objective: bonus within the success thresholds. Default 0.2.
    pub success_bonus: f64,
    /// Study objective: bonus when both the distance and the rotation parts are
    /// positive. Default 1.
    pub near_bonus: f64,
    /// Penalty when a joint command leaves its range. Default 1.
    pub joint_limit_penalty: f64,
    /// Rotation error measure. Default "geodesic".
    pub rotation_metric: RotationMetric,
    /// Observation layout: "relative" | "study". Default "relative".
    pub observation: ObservationMode,
    /// Response to contacts. Default "ignore".
    pub collision: CollisionResponse,
    /// Penalty used by `collision = "penalty" | "terminate"`. Default 1.
    pub collision_penalty: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            corner_x_mm: [800.0, 2000.0],
            corner_y_mm: [400.0, 1400.0],
            corner_z_mm: [200.0, 600.0],
            azimuth_deg: [-90.0, 0.0],
            altitude_deg: [0.0, 90.0],
            grasp_offset_mm: [0.0, 0.0, 200.0],
            brick_size_mm: [215.0, 102.5, 65.0],
            success_distance_mm: 10.0,
            success_rotation_deg: 15.0,
            max_steps: 384,
            control_period_s: 0.05,
            action_scale_deg: 2.0,
            action_scale_near_deg: 0.0,
            action_scale_near_mm: 200.0,
            action_exponent: 1.0,
            initial_joints_deg: [0.0, -90.0, 90.0, 0.0, 90.0, 0.0],
            reward: Objective::Cost,
            cost_coarse_weight: 0.5,
            cost_coarse_distance_mm: 500.0,
            cost_coarse_rotation_deg: 1f64.to_degrees(),
            cost_fine_weight: 0.5,
            cost_fine_distance_mm: 20.0,
            cost_fine_rotation_deg: 0.1f64.to_degrees(),
            success_reward: 1.0,
            success_precision_reward: 0.0,
            reward_distance_scale_mm: 250.0,
            reward_rotation_scale_deg: 30.0,
            success_bonus: 0.2,
            near_bonus: 1.0,
            joint_limit_penalty: 1.0,
            rotation_metric: RotationMetric::Geodesic,
            observation: ObservationMode::Relative,
            collision: CollisionResponse::Ignore,
            collision_penalty: 1.0,
        }
    }
}

/// Vectorised environment settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Number of parallel worlds. Default 8.
    pub worlds: usize,
    /// Threads stepping the worlds (0 = all cores). Default 0.
    pub threads: usize,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            worlds: 8,
            threads: 0,
        }
    }
}

fn check(ok: bool, key: &str, reason: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::config(key, reason()))
    }
}

fn check_range(key: &str, r: [f64; 2]) -> Result<()> {
    check(
        r[0].is_finite() && r[1].is_finite() && r[0] <= r[1],
        key,
        || format!("range [{}, {}] is empty or not finite", r[0], r[1]),
    )
}

fn check_positive(key: &str, v: f64) -> Result<()> {
    check(v.is_finite() && v > 0.0, key, || {
        format!("{v} must be positive")
    })
}

impl Config {
    /// Parse a TOML string (`origin` names it in errors) and validate it.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let cfg: Config = toml::from_str(text).map_err(|e| Error::ConfigParse {
            path: origin.to_string(),
            message: e.message().to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Read and validate a TOML file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("read config", path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The configuration as TOML (what a run folder saves).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::ConfigParse {
            path: "<serialise>".into(),
            message: e.to_string(),
        })
    }

    /// Reject values out of range with the key that is wrong.
    pub fn validate(&self) -> Result<()> {
        let s = &self.sim;
        check_positive("sim.dt", f64::from(s.dt))?;
        check(s.solver_iterations >= 1, "sim.solver_iterations", || {
            "must be at least 1".into()
        })?;
        check_positive("sim.motor_stiffness", f64::from(s.motor_stiffness))?;
        check(
            s.motor_damping >= 0.0 && s.motor_damping.is_finite(),
            "sim.motor_damping",
            || format!("{} must be >= 0", s.motor_damping),
        )?;
        check(s.gravity.is_finite(), "sim.gravity", || {
            "must be finite".into()
        })?;
        check_positive("sim.max_link_speed", f64::from(s.max_link_speed))?;
        let t = &self.task;
        check_range("task.corner_x_mm", t.corner_x_mm)?;
        check_range("task.corner_y_mm", t.corner_y_mm)?;
        check_range("task.corner_z_mm", t.corner_z_mm)?;
        check_range("task.azimuth_deg", t.azimuth_deg)?;
        check_range("task.altitude_deg", t.altitude_deg)?;
        for (i, v) in t.brick_size_mm.iter().enumerate() {
            check_positive(&format!("task.brick_size_mm[{i}]"), *v)?;
        }
        for (i, v) in t.grasp_offset_mm.iter().enumerate() {
            check(v.is_finite(), &format!("task.grasp_offset_mm[{i}]"), || {
                "must be finite".into()
            })?;
        }
        check_positive("task.success_distance_mm", t.success_distance_mm)?;
        check_positive("task.success_rotation_deg", t.success_rotation_deg)?;
        check(t.max_steps >= 1, "task.max_steps", || {
            "must be at least 1".into()
        })?;
        check_positive("task.control_period_s", t.control_period_s)?;
        check(
            t.control_period_s >= f64::from(s.dt) * 0.999,
            "task.control_period_s",
            || format!("{} is shorter than sim.dt = {}", t.control_period_s, s.dt),
        )?;
        check_positive("task.action_scale_deg", t.action_scale_deg)?;
        check_positive("task.action_scale_near_mm", t.action_scale_near_mm)?;
        check(
            t.action_exponent.is_finite() && (1.0..=4.0).contains(&t.action_exponent),
            "task.action_exponent",
            || format!("{} must be in [1, 4]", t.action_exponent),
        )?;
        check(
            t.action_scale_near_deg.is_finite()
                && t.action_scale_near_deg >= 0.0
                && t.action_scale_near_deg <= t.action_scale_deg,
            "task.action_scale_near_deg",
            || {
                format!(
                    "{} must be in [0, action_scale_deg = {}]",
                    t.action_scale_near_deg, t.action_scale_deg
                )
            },
        )?;
        for (key, v) in [
            ("task.cost_coarse_distance_mm", t.cost_coarse_distance_mm),
            ("task.cost_coarse_rotation_deg", t.cost_coarse_rotation_deg),
            ("task.cost_fine_distance_mm", t.cost_fine_distance_mm),
            ("task.cost_fine_rotation_deg", t.cost_fine_rotation_deg),
        ] {
            check_positive(key, v)?;
        }
        check_positive("task.reward_distance_scale_mm", t.reward_distance_scale_mm)?;
        check_positive(
            "task.reward_rotation_scale_deg",
            t.reward_rotation_scale_deg,
        )?;
        for (key, v) in [
            ("task.success_bonus", t.success_bonus),
            ("task.success_reward", t.success_reward),
            ("task.success_precision_reward", t.success_precision_reward),
            ("task.cost_coarse_weight", t.cost_coarse_weight),
            ("task.cost_fine_weight", t.cost_fine_weight),
            ("task.near_bonus", t.near_bonus),
            ("task.joint_limit_penalty", t.joint_limit_penalty),
            ("task.collision_penalty", t.collision_penalty),
        ] {
            check(v.is_finite() && v >= 0.0, key, || {
                format!("{v} must be >= 0")
            })?;
        }
        for (i, v) in t.initial_joints_deg.iter().enumerate() {
            check(
                v.is_finite(),
                &format!("task.initial_joints_deg[{i}]"),
                || "must be finite".into(),
            )?;
        }
        check(self.env.worlds >= 1, "env.worlds", || {
            "must be at least 1".into()
        })?;
        self.agent.validate()?;
        self.train.validate()?;
        Ok(())
    }

    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        ((self.task.control_period_s / f64::from(self.sim.dt)).round() as usize).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_round_trips_through_toml() {
        let cfg = Config::default();
        let text = cfg.to_toml().expect("serialise");
        let back = Config::from_toml_str(&text, "test").expect("parse");
        assert_eq!(cfg, back);
    }

    #[test]
    fn unknown_key_is_rejected_with_its_name() {
        let err = Config::from_toml_str("[task]\nmax_stepz = 3\n", "t.toml").unwrap_err();
        assert!(err.to_string().contains("max_stepz"), "{err}");
    }

    #[test]
    fn bad_values_name_their_key() {
        for (text, key) in [
            (
                "[task]\nsuccess_distance_mm = -1.0\n",
                "task.success_distance_mm",
            ),
            (
                "[task]\ncorner_x_mm = [2000.0, 800.0]\n",
                "task.corner_x_mm",
            ),
            ("[env]\nworlds = 0\n", "env.worlds"),
            ("[sim]\ndt = 0.0\n", "sim.dt"),
        ] {
            let err = Config::from_toml_str(text, "t.toml").unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
    }
}
