//! `[task]`: the study's reach task (and which task the worlds run), its objectives and
//! what the agent observes.

use super::{
    check, check_at_least, check_fields, check_finite, check_non_negative, check_positive,
    check_range, check_within, parse_named, SimConfig,
};
use crate::error::Result;
use serde::{Deserialize, Serialize};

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
    /// six through `tanh(x / s)` (s = `task.observation_fine_mm`, 50 mm) and
    /// `tanh(x / 0.1 rad)`, which resolve the last centimetres the success thresholds are
    /// about. The default.
    #[default]
    Relative,
}

impl ObservationMode {
    /// Length of the observation vector of an arm with `dof` joints: the joint angles,
    /// then the goal block (6 values, or 12 for the relative layout).
    pub fn dim_for(self, dof: usize) -> usize {
        dof + match self {
            ObservationMode::Study => 6,
            ObservationMode::Relative => 12,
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

/// Which task the worlds run (`task.kind`); `task::env_factory` builds it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// The study's reach task (the robot, the brick and every key of `[task]`).
    #[default]
    Reach,
    /// A 2-D point-reaching toy task (seconds to learn; for smoke tests). It reads no
    /// other key of `[task]`.
    Point,
    /// The whole pick: reach the pre-grasp pose, approach, close, lift, hold (the
    /// reach task's keys plus `[grasp]`).
    Grasp,
    /// The pick, then carry the brick to the next slot of a wall and lay it there (the
    /// grasp task's keys plus `[lay]`).
    Lay,
}

impl TaskKind {
    /// Every task, in the order the command line lists them.
    pub const ALL: [TaskKind; 4] = [
        TaskKind::Reach,
        TaskKind::Grasp,
        TaskKind::Lay,
        TaskKind::Point,
    ];
    /// The names `--task` and `task.kind` take.
    pub const NAMES: [&'static str; 4] = ["reach", "grasp", "lay", "point"];

    /// The name used on the command line and in the config.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Reach => Self::NAMES[0],
            TaskKind::Grasp => Self::NAMES[1],
            TaskKind::Lay => Self::NAMES[2],
            TaskKind::Point => Self::NAMES[3],
        }
    }

    /// Parse a command-line name.
    pub fn parse(s: &str) -> Result<Self> {
        parse_named(&TaskKind::ALL, TaskKind::name, s, "task")
    }
}

/// The study's reach task. Angles in degrees, lengths in millimetres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Task: "reach" | "point" | "grasp" | "lay". Default "reach".
    pub kind: TaskKind,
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
    /// Initial joint angles, deg, one per arm joint (root to tip). Default
    /// [0, -90, 90, 0, 90, 0] (the KR 50's A1..A6).
    pub initial_joints_deg: Vec<f64>,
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
    /// Relative observation: length scale of the fine distance channels
    /// `tanh(dp / s)`, mm. Default 50.
    pub observation_fine_mm: f64,
    /// Response to contacts. Default "ignore".
    pub collision: CollisionResponse,
    /// Penalty used by `collision = "penalty" | "terminate"`. Default 1.
    pub collision_penalty: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            kind: TaskKind::Reach,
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
            initial_joints_deg: vec![0.0, -90.0, 90.0, 0.0, 90.0, 0.0],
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
            observation_fine_mm: 50.0,
            collision: CollisionResponse::Ignore,
            collision_penalty: 1.0,
        }
    }
}

impl TaskConfig {
    /// `initial_joints_deg` in radians, the unit the robot works in.
    pub fn initial_joints_rad(&self) -> Vec<f64> {
        self.initial_joints_deg
            .iter()
            .map(|d| d.to_radians())
            .collect()
    }

    /// Half the brick's size (x, y, z), m: the extents of its collider and of its box in
    /// every picture and estimate.
    pub fn brick_half_extents_m(&self) -> [f64; 3] {
        self.brick_size_mm.map(|s| s / 2000.0)
    }

    /// Reject values out of range, naming the key (`sim`: the control period must be a
    /// whole number of its steps).
    pub fn validate(&self, sim: &SimConfig) -> Result<()> {
        check_range("task.corner_x_mm", self.corner_x_mm)?;
        check_range("task.corner_y_mm", self.corner_y_mm)?;
        check_range("task.corner_z_mm", self.corner_z_mm)?;
        check_range("task.azimuth_deg", self.azimuth_deg)?;
        check_range("task.altitude_deg", self.altitude_deg)?;
        for (i, v) in self.brick_size_mm.iter().enumerate() {
            check_positive(&format!("task.brick_size_mm[{i}]"), *v)?;
        }
        for (i, v) in self.grasp_offset_mm.iter().enumerate() {
            check_finite(&format!("task.grasp_offset_mm[{i}]"), *v)?;
        }
        check_at_least("task.max_steps", self.max_steps, 1)?;
        check_positive("task.control_period_s", self.control_period_s)?;
        check(
            self.control_period_s >= f64::from(sim.dt) * 0.999,
            "task.control_period_s",
            || {
                format!(
                    "{} is shorter than sim.dt = {}",
                    self.control_period_s, sim.dt
                )
            },
        )?;
        // The physics runs whole steps: another period would be rounded to a whole
        // number of them while the speed limits, holds and clips used the period asked.
        let steps = self.control_period_s / f64::from(sim.dt);
        check(
            (steps - steps.round()).abs() <= 1e-3 * steps.round().max(1.0),
            "task.control_period_s",
            || {
                format!(
                    "{} is not a whole number of sim.dt = {} steps ({steps:.3})",
                    self.control_period_s, sim.dt
                )
            },
        )?;
        check_within("task.action_exponent", self.action_exponent, [1.0, 4.0])?;
        check(
            self.action_scale_near_deg.is_finite()
                && self.action_scale_near_deg >= 0.0
                && self.action_scale_near_deg <= self.action_scale_deg,
            "task.action_scale_near_deg",
            || {
                format!(
                    "{} must be in [0, action_scale_deg = {}]",
                    self.action_scale_near_deg, self.action_scale_deg
                )
            },
        )?;
        // Rates, scales and lengths are positive; weights, bonuses and penalties only
        // non-negative (in this order, so a config with several bad values names the same
        // one first as it did).
        check_fields!(
            check_positive,
            self,
            "task",
            [
                success_distance_mm,
                success_rotation_deg,
                action_scale_deg,
                cost_coarse_distance_mm,
                cost_coarse_rotation_deg,
                cost_fine_distance_mm,
                cost_fine_rotation_deg,
                reward_distance_scale_mm,
                reward_rotation_scale_deg,
            ]
        )?;
        check_fields!(
            check_non_negative,
            self,
            "task",
            [success_bonus, success_reward, success_precision_reward]
        )?;
        check_fields!(
            check_positive,
            self,
            "task",
            [action_scale_near_mm, observation_fine_mm]
        )?;
        check_fields!(
            check_non_negative,
            self,
            "task",
            [
                cost_coarse_weight,
                cost_fine_weight,
                near_bonus,
                joint_limit_penalty,
                collision_penalty,
            ]
        )?;
        for (i, v) in self.initial_joints_deg.iter().enumerate() {
            check_finite(&format!("task.initial_joints_deg[{i}]"), *v)?;
        }
        Ok(())
    }
}
