//! The configuration, read from TOML. `Config::default()` is the study's task set-up and
//! network with this project's objective, observation and learning defaults (the study's own setup
//! is the preset `assets/configs/study.toml`); every section rejects unknown keys, and
//! [`Config::validate`] rejects values out of range.
//! Each section's field docs give the default and the unit.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod grasp;
pub use grasp::GraspConfig;

/// Root seed of the held-out evaluation set unless configured otherwise (`train.eval_seed`,
/// which `train`, and `eval` and `render` without `--seed`, use). It is not the training
/// seed, so every run is measured on the same poses.
pub const DEFAULT_EVAL_SEED: u64 = 20_240_601;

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
    pub agent: AgentConfig,
    pub train: TrainConfig,
    /// The whole pick (`task.kind = "grasp"`); other tasks read none of it.
    pub grasp: GraspConfig,
    pub perception: PerceptionConfig,
}

/// Which robot to load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF path of the arm; empty = the bundled KR 50 R2500. Default "".
    pub urdf: String,
    /// Name of the tool-centre-point link. Default "tcp".
    pub tcp_link: String,
    /// Folders searched for `package://NAME/...` mesh paths, before `ROS_PACKAGE_PATH`,
    /// `AMENT_PREFIX_PATH` and the URDF's own folder; each holds a folder `NAME`, is that
    /// folder, or holds the package named `NAME` deeper down (a workspace). Default [].
    pub package_paths: Vec<String>,
    /// How a collision mesh becomes colliders. Default "convex-hull".
    pub mesh_collision: MeshCollision,
    /// Pairs of link names that never collide with each other nor count as
    /// self-collision (joined links never do). Default [].
    pub ignore_collision_pairs: Vec<[String; 2]>,
    /// The gripper fixed to the arm (`[robot.gripper]`).
    pub gripper: GripperMountConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tcp_link: "tcp".into(),
            package_paths: Vec::new(),
            mesh_collision: MeshCollision::default(),
            ignore_collision_pairs: Vec::new(),
            gripper: GripperMountConfig::default(),
        }
    }
}

/// A gripper description mounted on a link of the arm (`[robot.gripper]`): its root link
/// is fixed there, and whatever hung below that link (the arm's own hand) is taken off.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperMountConfig {
    /// URDF of the gripper (one root link); empty = the bundled 2FGP20-like gripper, whose
    /// TCP link is `tcp`. Default "".
    pub urdf: String,
    /// The arm's link the gripper is fixed to; "" = no gripper (the arm's URDF as it is).
    /// Unset (the default): `tool0` on the bundled arm, no gripper on an arm of your own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mount: Option<String>,
    /// Gripper root in the mount link's frame: translation, mm. Default [0, 0, 0].
    pub xyz_mm: [f64; 3],
    /// Gripper root in the mount link's frame: roll, pitch, yaw (URDF order), deg.
    /// Default [0, 0, 0].
    pub rpy_deg: [f64; 3],
}

impl GripperMountConfig {
    /// The link the gripper mounts on, if one is mounted, for the bundled arm
    /// (`bundled_arm`) or an arm of the user's.
    pub fn mount_link(&self, bundled_arm: bool) -> Option<&str> {
        match self.mount.as_deref() {
            Some("") => None,
            Some(link) => Some(link),
            None => bundled_arm.then_some(crate::robot::DEFAULT_MOUNT_LINK),
        }
    }
}

/// Collider of a URDF collision mesh (`robot.mesh_collision`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeshCollision {
    /// The mesh's convex hull (parry): one convex piece per mesh, fast. The default.
    #[default]
    ConvexHull,
    /// A convex decomposition (parry's VHACD) for concave links: several pieces that
    /// follow the hollows, slower to build.
    ConvexDecomposition,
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
    /// six through `tanh(x / s)` (s = `task.observation_fine_mm`, 50 mm) and
    /// `tanh(x / 0.1 rad)`, which resolve the last centimetres the success thresholds are
    /// about. The default.
    #[default]
    Relative,
}

impl ObservationMode {
    /// Length of the observation vector of a 6-joint arm (the KR 50).
    pub fn dim(self) -> usize {
        self.dim_for(6)
    }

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
}

impl TaskKind {
    /// Every task, in the order the command line lists them.
    pub const ALL: [TaskKind; 3] = [TaskKind::Reach, TaskKind::Grasp, TaskKind::Point];
    /// The names `--task` and `task.kind` take.
    pub const NAMES: [&'static str; 3] = ["reach", "grasp", "point"];

    /// The name used on the command line and in the config.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Reach => Self::NAMES[0],
            TaskKind::Grasp => Self::NAMES[1],
            TaskKind::Point => Self::NAMES[2],
        }
    }

    /// Parse a command-line name.
    pub fn parse(s: &str) -> Result<Self> {
        parse_named(&TaskKind::ALL, TaskKind::name, s, "task")
    }
}

/// The one of `all` whose `name` is `s`, or an error naming `flag` and every choice.
fn parse_named<T: Copy>(
    all: &[T],
    name: fn(T) -> &'static str,
    s: &str,
    flag: &'static str,
) -> Result<T> {
    all.iter()
        .copied()
        .find(|v| name(*v) == s)
        .ok_or_else(|| Error::InvalidArgument {
            name: flag,
            reason: format!(
                "`{s}` is not one of {}",
                all.iter().map(|v| name(*v)).collect::<Vec<_>>().join(", ")
            ),
        })
}

/// The study's reach task. Angles in degrees, lengths in millimetres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Task: "reach" | "point" | "grasp". Default "reach".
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
}

/// Vectorised environment settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Number of parallel worlds. Default 8 (README, recipe W: 16 reached 90 % a little
    /// sooner but ended no higher on the 2-core machine).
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

    /// The first key of the sections that define the problem a run learns (`[task]`,
    /// `[sim]`, `[grasp]`, `[perception]`) whose value differs between `self` and
    /// `other`: `(key, self's value, other's)`; `None` when they agree. A resumed run must keep them
    /// (its budget, worlds, threads and robot files may change).
    pub fn problem_difference(&self, other: &Config) -> Option<(String, String, String)> {
        let (this, other) = (self.resolved(), other.resolved());
        let sections = [
            (
                "task",
                toml::Value::try_from(&this.task),
                toml::Value::try_from(&other.task),
            ),
            (
                "sim",
                toml::Value::try_from(this.sim),
                toml::Value::try_from(other.sim),
            ),
            (
                "grasp",
                toml::Value::try_from(&this.grasp),
                toml::Value::try_from(&other.grasp),
            ),
            (
                "perception",
                toml::Value::try_from(&this.perception),
                toml::Value::try_from(&other.perception),
            ),
        ];
        sections.into_iter().find_map(|(name, a, b)| match (a, b) {
            (Ok(a), Ok(b)) => first_difference(name, &a, &b),
            // Plain data always serialises; were it ever not to, that section is not compared.
            _ => None,
        })
    }

    /// The first key (dotted, sections in order) whose value differs between `self` and
    /// `other`: `(key, value here, value there)`, `None` when the two are the same config.
    pub fn difference(&self, other: &Config) -> Option<(String, String, String)> {
        let (this, other) = (self.resolved(), other.resolved());
        match (toml::Value::try_from(&this), toml::Value::try_from(&other)) {
            (Ok(a), Ok(b)) => first_difference("", &a, &b),
            // Plain data always serialises; were it ever not to, nothing is compared.
            _ => None,
        }
    }

    /// A run's saved configuration (`text`, TOML or JSON) as it ran: a key its build did
    /// not have yet takes the value that build behaved with, not today's default. Today:
    /// `agent.actor_average_rate` (0 before the averaged actor existed).
    pub fn as_saved_by_an_older_build(mut self, text: &str) -> Self {
        if !text.contains("actor_average_rate") {
            self.agent.actor_average_rate = 0.0;
        }
        self
    }

    /// This config with the values it derives from other keys written out: today the
    /// depth camera's pose, framed to the task's region where not given. What is saved
    /// and compared, so that a run keeps the pose it ran with whatever a later build
    /// would frame, and a pose given equal to the framed one is the same config.
    pub fn resolved(&self) -> Config {
        let mut c = self.clone();
        let (eye, look_at) = c.perception.camera.pose(&c.task);
        c.perception.camera.eye = Some(eye);
        c.perception.camera.look_at = Some(look_at);
        c
    }

    /// The configuration as TOML, [resolved](Config::resolved) (what a run folder saves).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(&self.resolved()).map_err(|e| Error::ConfigParse {
            path: "<serialise>".into(),
            message: e.to_string(),
        })
    }

    /// Reject values out of range with the key that is wrong.
    pub fn validate(&self) -> Result<()> {
        let s = &self.sim;
        check_positive("sim.dt", f64::from(s.dt))?;
        check_at_least("sim.solver_iterations", s.solver_iterations, 1)?;
        check_at_most(
            "sim.solver_iterations",
            s.solver_iterations,
            limits::SOLVER_ITERATIONS,
        )?;
        check_positive("sim.motor_stiffness", f64::from(s.motor_stiffness))?;
        check_non_negative("sim.motor_damping", f64::from(s.motor_damping))?;
        check_finite("sim.gravity", f64::from(s.gravity))?;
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
            check_finite(&format!("task.grasp_offset_mm[{i}]"), *v)?;
        }
        check_at_least("task.max_steps", t.max_steps, 1)?;
        check_positive("task.control_period_s", t.control_period_s)?;
        check(
            t.control_period_s >= f64::from(s.dt) * 0.999,
            "task.control_period_s",
            || format!("{} is shorter than sim.dt = {}", t.control_period_s, s.dt),
        )?;
        // The physics runs whole steps: another period would be rounded to a whole
        // number of them while the speed limits, holds and clips used the period asked.
        let steps = t.control_period_s / f64::from(s.dt);
        check(
            (steps - steps.round()).abs() <= 1e-3 * steps.round().max(1.0),
            "task.control_period_s",
            || {
                format!(
                    "{} is not a whole number of sim.dt = {} steps ({steps:.3})",
                    t.control_period_s, s.dt
                )
            },
        )?;
        check_within("task.action_exponent", t.action_exponent, [1.0, 4.0])?;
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
        // (key, value, whether 0 is allowed): rates, scales and lengths are positive,
        // weights, bonuses and penalties only non-negative.
        for (key, v, zero_ok) in [
            ("task.success_distance_mm", t.success_distance_mm, false),
            ("task.success_rotation_deg", t.success_rotation_deg, false),
            ("task.action_scale_deg", t.action_scale_deg, false),
            (
                "task.cost_coarse_distance_mm",
                t.cost_coarse_distance_mm,
                false,
            ),
            (
                "task.cost_coarse_rotation_deg",
                t.cost_coarse_rotation_deg,
                false,
            ),
            ("task.cost_fine_distance_mm", t.cost_fine_distance_mm, false),
            (
                "task.cost_fine_rotation_deg",
                t.cost_fine_rotation_deg,
                false,
            ),
            (
                "task.reward_distance_scale_mm",
                t.reward_distance_scale_mm,
                false,
            ),
            (
                "task.reward_rotation_scale_deg",
                t.reward_rotation_scale_deg,
                false,
            ),
            ("task.success_bonus", t.success_bonus, true),
            ("task.success_reward", t.success_reward, true),
            (
                "task.success_precision_reward",
                t.success_precision_reward,
                true,
            ),
            ("task.action_scale_near_mm", t.action_scale_near_mm, false),
            ("task.observation_fine_mm", t.observation_fine_mm, false),
            ("task.cost_coarse_weight", t.cost_coarse_weight, true),
            ("task.cost_fine_weight", t.cost_fine_weight, true),
            ("task.near_bonus", t.near_bonus, true),
            ("task.joint_limit_penalty", t.joint_limit_penalty, true),
            ("task.collision_penalty", t.collision_penalty, true),
        ] {
            if zero_ok {
                check_non_negative(key, v)?;
            } else {
                check_positive(key, v)?;
            }
        }
        for (i, v) in t.initial_joints_deg.iter().enumerate() {
            check_finite(&format!("task.initial_joints_deg[{i}]"), *v)?;
        }
        check_at_least("env.worlds", self.env.worlds, 1)?;
        check_at_most("env.worlds", self.env.worlds, limits::WORLDS)?;
        check_at_most("env.threads", self.env.threads, limits::THREADS)?;
        self.perception.validate(&self.task)?;
        if self.perception.source == PerceptionSource::Depth {
            // The pose fit tells the brick's axes apart by their lengths: with two sides
            // alike it can pick a frame a quarter turn off and still fit perfectly.
            let s = t.brick_size_mm;
            let closest = [
                (s[0] - s[1]).abs(),
                (s[1] - s[2]).abs(),
                (s[0] - s[2]).abs(),
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
            check(
                closest >= MIN_BRICK_SIDE_DIFFERENCE_MM,
                "task.brick_size_mm",
                || {
                    format!(
                        "{s:?}: with perception.source = \"depth\" the three sides must differ by at least {} mm each (the pose fit tells the axes apart by length)",
                        MIN_BRICK_SIDE_DIFFERENCE_MM
                    )
                },
            )?;
        }
        self.agent.validate()?;
        self.grasp.validate()?;
        self.train.validate()?;
        // Updates start once the buffer holds learning_starts transitions: a smaller
        // buffer never gets there and the run would train without a single update.
        check(
            self.agent.buffer_size as u64 >= self.train.learning_starts,
            "agent.buffer_size",
            || {
                format!(
                    "{} is smaller than train.learning_starts = {}: no update would ever run",
                    self.agent.buffer_size, self.train.learning_starts
                )
            },
        )
    }

    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        ((self.task.control_period_s / f64::from(self.sim.dt)).round() as usize).max(1)
    }
}

/// How the Q values of the ensemble are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reducer {
    /// Minimum (clipped double Q for two critics).
    Min,
    /// Arithmetic mean.
    Mean,
    /// Median; for an even count, the mean of the two middle values.
    Median,
}

impl Reducer {
    pub fn name(self) -> &'static str {
        match self {
            Reducer::Min => "min",
            Reducer::Mean => "mean",
            Reducer::Median => "median",
        }
    }
}

/// A named SAC variant: a preset of critic count and reducer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Two critics, minimum (the study's baseline).
    #[default]
    Sac,
    /// Five critics, mean.
    SacMean,
    /// Five critics, median.
    SacMedian,
}

impl Algo {
    /// All named algorithms.
    pub const ALL: [Algo; 3] = [Algo::Sac, Algo::SacMean, Algo::SacMedian];

    /// The name used on the command line and in run names.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::SacMean => "sac-mean",
            Algo::SacMedian => "sac-median",
        }
    }

    /// Parse a command-line name.
    pub fn parse(s: &str) -> Result<Self> {
        parse_named(&Algo::ALL, Algo::name, s, "algo")
    }

    /// Critic count of the preset.
    pub fn critics(self) -> usize {
        match self {
            Algo::Sac => 2,
            Algo::SacMean | Algo::SacMedian => 5,
        }
    }

    /// Reducer of the preset.
    pub fn reducer(self) -> Reducer {
        match self {
            Algo::Sac => Reducer::Min,
            Algo::SacMean => Reducer::Mean,
            Algo::SacMedian => Reducer::Median,
        }
    }
}

/// The agent's hyperparameters (`[agent]`). Defaults follow the study (SB3 SAC) except
/// where a field's doc says otherwise: the entropy target, hindsight relabelling and the
/// averaged actor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Named variant: "sac" | "sac-mean" | "sac-median". Default "sac".
    pub algo: Algo,
    /// Number of critics; unset = the algorithm's (2 or 5). Explicit values win over `algo`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub critics: Option<usize>,
    /// Reducer of the critic ensemble where the TD (or V) target is formed:
    /// "min" | "mean" | "median"; unset = the algorithm's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reducer: Option<Reducer>,
    /// Reducer in the actor loss; unset = the same as `reducer`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actor_reducer: Option<Reducer>,
    /// Use a state-value network V with a target copy (original SAC). Default false.
    pub value_network: bool,
    /// Hidden layer widths of every network. Default [256, 256].
    pub hidden: Vec<usize>,
    /// Learning rate at the start of training; decays linearly to `lr_end`. Default 8e-4.
    pub lr_start: f64,
    /// Learning rate at the end of the budget. Default 3e-4.
    pub lr_end: f64,
    /// Minibatch size, transitions. Default 256.
    pub batch_size: usize,
    /// Replay capacity, transitions. Default 1000000.
    pub buffer_size: usize,
    /// Discount factor. Default 0.99.
    pub gamma: f64,
    /// Polyak coefficient of the target networks, per update. Default 0.005.
    pub tau: f64,
    /// Initial entropy temperature alpha. Default 1.0.
    pub init_alpha: f64,
    /// Target entropy; unset = `target_entropy_per_dim` * dim(A).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_entropy: Option<f64>,
    /// Target entropy per action dimension when `target_entropy` is unset: the target
    /// is this times dim(A). Default -3: a narrower policy than SB3's -1, so the
    /// deterministic policy (the mean) does what the sampled one learned to do
    /// (measured in README: 99 % held-out success against 73-91 % with -1).
    pub target_entropy_per_dim: f64,
    /// Lower clamp of the actor's log standard deviation. Default -20.
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation. Default 2.
    pub log_std_max: f64,
    /// Adam first-moment decay. Default 0.9.
    pub adam_beta1: f64,
    /// Adam second-moment decay. Default 0.999.
    pub adam_beta2: f64,
    /// Adam epsilon. Default 1e-8.
    pub adam_eps: f64,
    /// Normalise observations with running mean/variance. Default true.
    pub normalize_obs: bool,
    /// Clip of normalised observations (absolute value). Default 10.
    pub obs_clip: f64,
    /// Hindsight relabelling (HER, `future` strategy): relabel `her_k` of every
    /// `her_k + 1` drawn transitions with a goal achieved later in their episode;
    /// 0 = off. Needs a goal-conditioned env (reach and point are; the pick is not).
    /// Unset (the default): 4 on a goal-conditioned task (docs/learning.md, recipe L:
    /// 94 % held-out success after 8 minutes against 79 % without it), 0 on the others
    /// and with n-step returns; a training saves the value it used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub her_k: Option<usize>,
    /// n-step returns: each stored transition sums up to `n_step` discounted rewards
    /// and bootstraps `n_step` steps later; 1 = one-step TD (SAC's). Not with `her_k`.
    /// Default 1.
    pub n_step: usize,
    /// Polyak rate of an averaged copy of the actor, the policy every evaluation runs
    /// (periodic, final, `eval`, `render`): after each update `average <- (1 - rate)
    /// average + rate actor`. The actor itself still acts in training. 0 = off (the
    /// evaluations run the actor). Default 0.001 (README, recipe M: 99-100 % held-out
    /// success after 10 minutes where the actor itself of the same training gave 83-99 %).
    pub actor_average_rate: f64,
    /// Layer normalisation (no gain or bias) before every hidden ReLU of the critics and
    /// of V, as in DroQ and CrossQ: it bounds the features the Q values are read from.
    /// Default false (README, recipe N: 99 / 95 / 95 % against the default's 100 / 99 / 99
    /// % in 10 minutes on 3 seeds, each update about a quarter slower).
    pub critic_layer_norm: bool,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            algo: Algo::Sac,
            critics: None,
            reducer: None,
            actor_reducer: None,
            value_network: false,
            hidden: vec![256, 256],
            lr_start: 8e-4,
            lr_end: 3e-4,
            batch_size: 256,
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            init_alpha: 1.0,
            target_entropy: None,
            target_entropy_per_dim: -3.0,
            log_std_min: -20.0,
            log_std_max: 2.0,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            normalize_obs: true,
            obs_clip: 10.0,
            her_k: None,
            n_step: 1,
            actor_average_rate: 0.001,
            critic_layer_norm: false,
        }
    }
}

impl AgentConfig {
    /// Hindsight relabelling's `k` on a task whose goals have `goal_dim` values:
    /// `agent.her_k` where it is set, else 4 on a goal-conditioned task without n-step
    /// returns and 0 otherwise.
    pub fn her_k_for(&self, goal_dim: usize) -> usize {
        self.her_k.unwrap_or(if goal_dim > 0 && self.n_step == 1 {
            4
        } else {
            0
        })
    }

    /// The preset of `algo` with everything else at its default.
    pub fn for_algo(algo: Algo) -> Self {
        AgentConfig {
            algo,
            ..AgentConfig::default()
        }
    }

    /// Number of critics in effect.
    pub fn n_critics(&self) -> usize {
        self.critics.unwrap_or_else(|| self.algo.critics())
    }

    /// Reducer of the TD/V target in effect.
    pub fn target_reducer(&self) -> Reducer {
        self.reducer.unwrap_or_else(|| self.algo.reducer())
    }

    /// Reducer of the actor loss in effect.
    pub fn actor_loss_reducer(&self) -> Reducer {
        self.actor_reducer.unwrap_or_else(|| self.target_reducer())
    }

    /// Whether the agent keeps an averaged actor (and its evaluations run it).
    pub fn averages_actor(&self) -> bool {
        self.actor_average_rate > 0.0
    }

    /// Target entropy in effect for an action space of `act_dim` dimensions.
    pub fn target_entropy_for(&self, act_dim: usize) -> f64 {
        self.target_entropy
            .unwrap_or(self.target_entropy_per_dim * act_dim as f64)
    }

    /// Fill every "unset = preset" field with the value in effect, so a saved config
    /// says exactly what ran.
    pub fn resolved(&self) -> Self {
        AgentConfig {
            critics: Some(self.n_critics()),
            reducer: Some(self.target_reducer()),
            actor_reducer: Some(self.actor_loss_reducer()),
            ..self.clone()
        }
    }

    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        check_at_least("agent.critics", self.n_critics(), 1)?;
        check_at_most("agent.critics", self.n_critics(), limits::CRITICS)?;
        check(
            !self.hidden.is_empty() && !self.hidden.contains(&0),
            "agent.hidden",
            || format!("{:?} must list at least one positive width", self.hidden),
        )?;
        for (i, &w) in self.hidden.iter().enumerate() {
            check_at_most(&format!("agent.hidden[{i}]"), w, limits::HIDDEN_WIDTH)?;
        }
        check_positive("agent.lr_start", self.lr_start)?;
        check_positive("agent.lr_end", self.lr_end)?;
        check_at_least("agent.batch_size", self.batch_size, 1)?;
        check_at_most("agent.batch_size", self.batch_size, limits::BATCH_SIZE)?;
        check_at_least("agent.n_step", self.n_step, 1)?;
        check(
            self.n_step == 1 || self.her_k.unwrap_or(0) == 0,
            "agent.n_step",
            || "n-step returns and hindsight relabelling (agent.her_k) do not combine".into(),
        )?;
        check(
            self.buffer_size >= self.batch_size,
            "agent.buffer_size",
            || {
                format!(
                    "{} is smaller than batch_size {}",
                    self.buffer_size, self.batch_size
                )
            },
        )?;
        check_within("agent.gamma", self.gamma, [0.0, 1.0])?;
        check_within(
            "agent.actor_average_rate",
            self.actor_average_rate,
            [0.0, 1.0],
        )?;
        check(
            self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0,
            "agent.tau",
            || format!("{} must be in (0, 1]", self.tau),
        )?;
        check_positive("agent.init_alpha", self.init_alpha)?;
        check_finite("agent.target_entropy_per_dim", self.target_entropy_per_dim)?;
        if let Some(t) = self.target_entropy {
            check_finite("agent.target_entropy", t)?;
        }
        check_range("agent.log_std_min", [self.log_std_min, self.log_std_max])?;
        check(
            self.log_std_min < self.log_std_max,
            "agent.log_std_min",
            || "log_std_min must be below log_std_max".into(),
        )?;
        for (key, v) in [
            ("agent.adam_beta1", self.adam_beta1),
            ("agent.adam_beta2", self.adam_beta2),
        ] {
            check(v.is_finite() && (0.0..1.0).contains(&v), key, || {
                format!("{v} must be in [0, 1)")
            })?;
        }
        check_positive("agent.adam_eps", self.adam_eps)?;
        check_positive("agent.obs_clip", self.obs_clip)
    }
}

/// Training schedule (`[train]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Stop after this many training episodes (all worlds); 0 = no episode limit.
    /// Default 0 (the default budget is `minutes`). The study's protocol is 15000.
    pub episodes: u64,
    /// Stop after this many environment steps; 0 = no step limit. Default 0.
    pub steps: u64,
    /// Stop after this much training wall time (summed over resumed sessions), minutes;
    /// 0 = no time limit. The run then writes its checkpoint and final evaluation as at
    /// any other budget. The learning-rate schedule follows `episodes`/`steps` only (a
    /// wall-clock budget would make it depend on the machine); with neither set the rate
    /// stays at `agent.lr_start`. Default 10: the default recipe's held-out success
    /// passes 95 % within it on the 2-core development machine (README).
    pub minutes: f64,
    /// Uniform random actions, and no updates, for the first this many environment
    /// steps. Default 10000.
    pub learning_starts: u64,
    /// Gradient updates per environment transition (UTD ratio); fractions accumulate.
    /// Default 0.25 (README: 0.5 and 1 learn from fewer env steps but lose on the clock
    /// of the 2-core machine, recipes I and O).
    pub updates_per_step: f64,
    /// Evaluation period, training episodes. Default 25 (the study's).
    pub eval_every_episodes: u64,
    /// Deterministic episodes per periodic evaluation; 0 = none. Default 20.
    pub eval_episodes: usize,
    /// Deterministic held-out episodes after training. Default 100.
    pub final_eval_episodes: usize,
    /// Checkpoint period, training episodes. Default 100.
    pub checkpoint_every_episodes: u64,
    /// Also write the replay buffer's stored transitions with each checkpoint
    /// (`checkpoint/replay.safetensors`), so that `--resume` goes on learning from them
    /// instead of re-warming an empty buffer. Costs disk: 292 bytes per
    /// transition with the default task, up to `agent.buffer_size` transitions.
    /// Default true.
    pub checkpoint_replay: bool,
    /// Root seed of the held-out evaluation set. Default 20240601.
    pub eval_seed: u64,
    /// Threads of the tensor kernels in the update (`RAYON_NUM_THREADS` /
    /// `CANDLE_NUM_THREADS`, set by the command line before any tensor work); 0 = all
    /// cores. Default 1: on a loaded 2-core machine two kernel threads made the update
    /// 4-5x slower (spinning workers), one thread never loses much.
    pub update_threads: usize,
    /// Step the worlds on their own threads while the gradient updates run (the results
    /// are bitwise the same either way). Default true.
    pub overlap: bool,
    /// Run each periodic evaluation on its own thread, on a snapshot of the policy,
    /// while training goes on (the rows are the same either way; they appear one
    /// period later). Default true.
    pub background_eval: bool,
    /// A curriculum on the success threshold (`[train.curriculum]`); off by default.
    pub curriculum: CurriculumConfig,
    /// Demonstrations: the first `demo_worlds` worlds act with the task's scripted
    /// reference policy instead of the actor, so its episodes fill the replay buffer
    /// beside the agent's own (the pick's first successes come from them). Their episodes
    /// count in the budget, not in the training return and success. Must be fewer than
    /// `env.worlds`; 0 = none. Default 0.
    pub demo_worlds: usize,
    /// Env steps (all worlds) after which the demonstration worlds hand over to the
    /// actor; 0 = demonstrate for the whole run. Default 0.
    pub demo_steps: u64,
    /// A run folder whose trained agent starts this one (`train --init-from RUN`): the
    /// same robot and observation layout, and its task the same or one this task builds
    /// on (a reach agent starts the pick). Read when the run starts, not on resume.
    /// Unset by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
    /// With `init_from`: the critics learn this many updates before the actor takes a
    /// step, so the started policy is not steered by values of the old task. Default 0.
    pub init_critic_updates: u64,
}

/// A curriculum on the success threshold (`[train.curriculum]`): the training worlds
/// start with a looser threshold and tighten it geometrically, in `levels` steps, to the
/// task's own (`task.success_distance_mm` / `success_rotation_deg`), each time the success
/// rate of the last 100 training episodes at the current level reaches `promote_at`.
/// Evaluations always use the task's threshold. Transitions already in the replay buffer
/// keep the rewards of the level they were collected at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// Steps from the start threshold to the task's; 0 = no curriculum. Default 0.
    pub levels: u32,
    /// Distance threshold of level 0, mm. Default 10 (the study's bar).
    pub start_distance_mm: f64,
    /// Rotation threshold of level 0, deg. Default 15 (the study's bar).
    pub start_rotation_deg: f64,
    /// Training success rate (last 100 episodes at the level) that moves to the next
    /// level, 0..1. Default 0.9.
    pub promote_at: f64,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        CurriculumConfig {
            levels: 0,
            start_distance_mm: 10.0,
            start_rotation_deg: 15.0,
            promote_at: 0.9,
        }
    }
}

impl CurriculumConfig {
    /// The (distance mm, rotation deg) threshold of `level` for a task whose own is
    /// `target`: geometric from the start to `target`, which it reaches at `levels`.
    pub fn threshold(&self, level: u32, target: (f64, f64)) -> (f64, f64) {
        if self.levels == 0 {
            return target;
        }
        let f = f64::from(level.min(self.levels)) / f64::from(self.levels);
        let geo = |start: f64, end: f64| start * (end / start).powf(f);
        (
            geo(self.start_distance_mm, target.0),
            geo(self.start_rotation_deg, target.1),
        )
    }

    fn validate(&self) -> Result<()> {
        if self.levels == 0 {
            return Ok(());
        }
        check_positive("train.curriculum.start_distance_mm", self.start_distance_mm)?;
        check_positive(
            "train.curriculum.start_rotation_deg",
            self.start_rotation_deg,
        )?;
        check(
            self.promote_at.is_finite() && self.promote_at > 0.0 && self.promote_at <= 1.0,
            "train.curriculum.promote_at",
            || format!("{} must be in (0, 1]", self.promote_at),
        )
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes: 0,
            steps: 0,
            minutes: 10.0,
            learning_starts: 10_000,
            updates_per_step: 0.25,
            eval_every_episodes: 25,
            eval_episodes: 20,
            final_eval_episodes: 100,
            checkpoint_every_episodes: 100,
            checkpoint_replay: true,
            eval_seed: DEFAULT_EVAL_SEED,
            update_threads: 1,
            overlap: true,
            background_eval: true,
            curriculum: CurriculumConfig::default(),
            demo_worlds: 0,
            demo_steps: 0,
            init_from: None,
            init_critic_updates: 0,
        }
    }
}

impl TrainConfig {
    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("train.minutes", self.minutes)?;
        check(
            self.episodes > 0 || self.steps > 0 || self.minutes > 0.0,
            "train.episodes",
            || "episodes, steps and minutes are all 0: training would never stop".into(),
        )?;
        check_non_negative("train.updates_per_step", self.updates_per_step)?;
        check_at_least("train.eval_every_episodes", self.eval_every_episodes, 1)?;
        // A run's result is its final evaluation: none would report 0 % of nothing.
        check_at_least("train.final_eval_episodes", self.final_eval_episodes, 1)?;
        check_at_most("train.update_threads", self.update_threads, limits::THREADS)?;
        check_at_least(
            "train.checkpoint_every_episodes",
            self.checkpoint_every_episodes,
            1,
        )?;
        self.curriculum.validate()
    }

    /// The seed of the validation set used by the periodic evaluations.
    pub fn validation_seed(&self) -> u64 {
        crate::seed::derive(self.eval_seed, "validation", 0)
    }
}

/// The first key under `path` (`""` = the top level) whose values differ, with both
/// values.
fn first_difference(
    path: &str,
    a: &toml::Value,
    b: &toml::Value,
) -> Option<(String, String, String)> {
    match (a, b) {
        (toml::Value::Table(ta), toml::Value::Table(tb)) => {
            let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let sub = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (ta.get(k), tb.get(k)) {
                    (Some(x), Some(y)) => first_difference(&sub, x, y),
                    (x, y) => Some((sub, shown(x), shown(y))),
                }
            })
        }
        _ if a == b => None,
        _ => Some((path.to_string(), a.to_string(), b.to_string())),
    }
}

fn shown(v: Option<&toml::Value>) -> String {
    v.map_or("unset".into(), ToString::to_string)
}

// The check helpers every section's `validate` uses, so that a bad value is always
// reported the same way: the key, then the reason.

fn check(ok: bool, key: &str, reason: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::config(key, reason()))
    }
}

/// `v` is finite and in the closed interval `[lo, hi]`.
fn check_within(key: &str, v: f64, [lo, hi]: [f64; 2]) -> Result<()> {
    check(v.is_finite() && (lo..=hi).contains(&v), key, || {
        format!("{v} must be in [{lo}, {hi}]")
    })
}

fn check_range(key: &str, r: [f64; 2]) -> Result<()> {
    check(
        r[0].is_finite() && r[1].is_finite() && r[0] <= r[1],
        key,
        || format!("range [{}, {}] is empty or not finite", r[0], r[1]),
    )
}

fn check_finite(key: &str, v: f64) -> Result<()> {
    check(v.is_finite(), key, || "must be finite".into())
}

fn check_positive(key: &str, v: f64) -> Result<()> {
    check(v.is_finite() && v > 0.0, key, || {
        format!("{v} must be positive")
    })
}

fn check_non_negative(key: &str, v: f64) -> Result<()> {
    check(v.is_finite() && v >= 0.0, key, || {
        format!("{v} must be >= 0")
    })
}

fn check_at_least<T: PartialOrd + std::fmt::Display>(key: &str, v: T, min: T) -> Result<()> {
    let ok = v >= min;
    check(ok, key, || format!("{v} must be at least {min}"))
}

/// Counts that size memory or threads get a ceiling, so a typo is an error naming the
/// key instead of an allocation abort, the out-of-memory killer or a hang.
fn check_at_most<T: PartialOrd + std::fmt::Display>(key: &str, v: T, max: T) -> Result<()> {
    let ok = v <= max;
    check(ok, key, || {
        format!("{v} is more than the {max} this build allows")
    })
}

/// The ceilings of [`check_at_most`].
pub mod limits {
    /// `sim.solver_iterations`.
    pub const SOLVER_ITERATIONS: usize = 1000;
    /// `env.worlds`.
    pub const WORLDS: usize = 4096;
    /// `env.threads`, `train.update_threads`.
    pub const THREADS: usize = 1024;
    /// Each width of `agent.hidden`.
    pub const HIDDEN_WIDTH: usize = 16_384;
    /// `agent.critics`.
    pub const CRITICS: usize = 64;
    /// `agent.batch_size`.
    pub const BATCH_SIZE: usize = 65_536;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unset_relabelling_is_on_for_goal_tasks_only() {
        let a = AgentConfig::default();
        assert_eq!(a.her_k, None);
        assert_eq!(a.her_k_for(7), 4);
        assert_eq!(a.her_k_for(0), 0);
        let n_step = AgentConfig {
            n_step: 3,
            ..a.clone()
        };
        assert_eq!(n_step.her_k_for(7), 0);
        let set = AgentConfig {
            her_k: Some(2),
            ..a
        };
        assert_eq!((set.her_k_for(7), set.her_k_for(0)), (2, 2));
    }

    #[test]
    fn regression_a_camera_pose_written_out_by_an_older_build_is_the_same_config() {
        // Older builds wrote the study's pose key by key; once the pose became optional
        // (framed when absent), the defaults read as "`perception.camera.eye` is unset,
        // the runs had [3.2, 2.8, 2.2]" and an experiment folder was refused.
        let old = Config::from_toml_str(
            "[perception.camera]\neye = [3.2, 2.8, 2.2]\nlook_at = [1.4, 0.9, 0.45]\n",
            "old",
        )
        .expect("parses");
        assert_eq!(Config::default().difference(&old), None);
        assert_eq!(Config::default().problem_difference(&old), None);
        // A saved config keeps the pose it ran with, written out: a later edit of the
        // region in the saved file would not move the camera of that run.
        let mut small = Config::default();
        small.task.corner_x_mm = [400.0, 600.0];
        let saved = Config::from_toml_str(&small.to_toml().expect("toml"), "saved").expect("reads");
        let pose = small.perception.camera.pose(&small.task);
        assert_eq!(saved.perception.camera.eye, Some(pose.0));
        assert_eq!(saved.perception.camera.look_at, Some(pose.1));
        assert_eq!(saved.difference(&small), None);
        let mut moved = saved.clone();
        moved.task.corner_x_mm = [800.0, 2000.0];
        assert_eq!(moved.perception.camera.pose(&moved.task), pose);
    }

    #[test]
    fn regression_a_brick_with_two_equal_sides_is_refused_for_depth_perception() {
        // The fit could then return a frame a quarter turn off, reported as found.
        let mut cfg = Config::default();
        cfg.task.brick_size_mm = [200.0, 100.0, 100.0];
        cfg.validate().expect("fine with the true pose");
        cfg.perception.source = PerceptionSource::Depth;
        let e = cfg.validate().expect_err("equal sides").to_string();
        assert!(
            e.contains("task.brick_size_mm") && e.contains("differ"),
            "{e}"
        );
        cfg.task.brick_size_mm = [200.0, 100.0, 80.0];
        cfg.validate().expect("three distinct sides");
    }

    #[test]
    fn study_preset_is_the_study() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/configs/study.toml");
        let cfg = Config::load(&path).expect("study preset");
        assert_eq!(cfg.task.reward, Objective::Study);
        assert_eq!(cfg.task.observation, ObservationMode::Study);
        assert_eq!(cfg.agent.target_entropy_for(6), -6.0);
        assert_eq!((cfg.train.episodes, cfg.train.minutes), (15_000, 0.0));
        // Everything else is the study's as the defaults give it.
        let d = Config::default();
        assert_eq!(cfg.task.reward_distance_scale_mm, 250.0);
        assert_eq!((cfg.task.success_bonus, cfg.task.near_bonus), (0.2, 1.0));
        assert_eq!(cfg.agent.lr_start, d.agent.lr_start);
    }

    #[test]
    fn every_shipped_config_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/configs");
        let mut seen = 0;
        for dir in [root.clone(), root.join("recipes")] {
            for entry in std::fs::read_dir(&dir).expect("configs") {
                let p = entry.expect("entry").path();
                if p.extension().is_some_and(|e| e == "toml") {
                    Config::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    seen += 1;
                }
            }
        }
        assert!(seen >= 10, "{seen} configs");
    }

    #[test]
    fn default_round_trips_through_toml() {
        let cfg = Config::default();
        let text = cfg.to_toml().expect("serialise");
        let back = Config::from_toml_str(&text, "test").expect("parse");
        // What is saved is the resolved config (the camera pose written out).
        assert_eq!(cfg.resolved(), back);
        assert_eq!(back.resolved(), back);
    }

    #[test]
    fn a_buffer_smaller_than_learning_starts_is_refused() {
        // It used to train for its whole budget without one gradient update.
        let text = "[agent]\nbuffer_size = 5000\n[train]\nlearning_starts = 10000\n";
        let err = Config::from_toml_str(text, "t.toml").expect_err("never updates");
        let msg = err.to_string();
        assert!(
            msg.contains("agent.buffer_size") && msg.contains("learning_starts"),
            "{msg}"
        );
        let ok = "[agent]\nbuffer_size = 10000\n[train]\nlearning_starts = 10000\n";
        Config::from_toml_str(ok, "t.toml").expect("as large as learning_starts");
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
            // Sizes that used to abort on allocation or hang.
            ("[env]\nworlds = 100000000\n", "env.worlds"),
            ("[env]\nthreads = 100000\n", "env.threads"),
            ("[agent]\nhidden = [4000000000, 8]\n", "agent.hidden[0]"),
            (
                "[sim]\nsolver_iterations = 4000000000\n",
                "sim.solver_iterations",
            ),
            ("[train]\nupdate_threads = 100000\n", "train.update_threads"),
            // It reported a made-up 0 % of no episodes.
            (
                "[train]\nfinal_eval_episodes = 0\n",
                "train.final_eval_episodes",
            ),
            (
                "[train.curriculum]\nlevels = 3\npromote_at = 0.0\n",
                "train.curriculum.promote_at",
            ),
            (
                "[train.curriculum]\nlevels = 3\nstart_distance_mm = -5.0\n",
                "train.curriculum.start_distance_mm",
            ),
        ] {
            let err = Config::from_toml_str(text, "t.toml").unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
    }
}

/// How much each two of the brick's sides must differ, mm, for the depth pose fit: it
/// tells the axes apart by their lengths.
pub const MIN_BRICK_SIDE_DIFFERENCE_MM: f64 = 10.0;

/// Where the policy's target pose comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionSource {
    /// The true target pose (the study's setting). The default.
    #[default]
    Truth,
    /// The pose fitted to the depth camera's image at the start of each episode.
    Depth,
}

/// The workcell's depth camera and what the policy observes (issue 13). Lengths in
/// metres, angles in degrees.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// "truth" | "depth". Default "truth".
    pub source: PerceptionSource,
    pub camera: DepthCameraConfig,
    pub noise: DepthNoiseConfig,
}

/// A fixed pinhole depth camera with an aligned colour image. The default pose stands in
/// front of and above the target region on the far side from the arm, so the arm at its
/// home pose never hides a brick, and frames every sampled brick (a test checks it, for
/// the study's region and for the Panda's); see [`DepthCameraConfig::pose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthCameraConfig {
    /// Image width, pixels. Default 640.
    pub width: u32,
    /// Image height, pixels. Default 480.
    pub height: u32,
    /// Vertical field of view, deg (square pixels). Default 40.
    pub fov_y_deg: f64,
    /// Camera position, m (world). Default: framed to the task's region, which is
    /// [3.2, 2.8, 2.2] for the study's ([`DepthCameraConfig::pose`]).
    pub eye: Option<[f64; 3]>,
    /// Point on the optical axis, m (world). Default: framed to the task's region,
    /// [1.4, 0.9, 0.45] for the study's.
    pub look_at: Option<[f64; 3]>,
    /// Nearest depth the sensor returns, m. Default 0.3.
    pub near_m: f64,
    /// Farthest depth the sensor returns, m. Default 6.
    pub far_m: f64,
}

impl Default for DepthCameraConfig {
    fn default() -> Self {
        DepthCameraConfig {
            width: 640,
            height: 480,
            fov_y_deg: 40.0,
            eye: None,
            look_at: None,
            near_m: 0.3,
            far_m: 6.0,
        }
    }
}

impl DepthCameraConfig {
    /// The pose that frames the study's target region.
    pub const STUDY_EYE: [f64; 3] = [3.2, 2.8, 2.2];
    pub const STUDY_LOOK_AT: [f64; 3] = [1.4, 0.9, 0.45];

    /// Eye and look-at point, m: those given, and for those not given the study's pose
    /// carried over to `task`'s region: turned about the vertical through the base by the
    /// azimuth from the study's region to this one (so the camera keeps its side of the
    /// region, away from the arm), moved with the region's centre and scaled about it by
    /// the region's size (half its diagonal plus the brick's diagonal, as the brick
    /// reaches that far from its sampled corner), but never so near that the region's
    /// nearest brick comes closer than `near_m`. So the study's task gets the study's
    /// pose exactly, and a smaller arm's region the same view from nearer, where the
    /// depth noise (growing with the square of the range) is smaller too.
    pub fn pose(&self, task: &TaskConfig) -> ([f64; 3], [f64; 3]) {
        let study = TaskConfig::default();
        let same_region = task.corner_x_mm == study.corner_x_mm
            && task.corner_y_mm == study.corner_y_mm
            && task.corner_z_mm == study.corner_z_mm
            && task.brick_size_mm == study.brick_size_mm;
        let (from, to) = (region_centre(&study), region_centre(task));
        let eye_range = (0..3)
            .map(|i| (Self::STUDY_EYE[i] - from[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let size = region_size(task);
        let s = (size / region_size(&study)).max((self.near_m + size) / eye_range);
        let azimuth = |c: [f64; 3]| c[1].atan2(c[0]);
        let turn = if to[0].hypot(to[1]) > 1e-9 {
            azimuth(to) - azimuth(from)
        } else {
            0.0
        };
        let framed = !same_region && s.is_finite() && s > 0.0 && turn.is_finite();
        let carried = |p: [f64; 3]| -> [f64; 3] {
            if !framed {
                return p;
            }
            let d = [p[0] - from[0], p[1] - from[1], p[2] - from[2]];
            let (sin, cos) = turn.sin_cos();
            let turned = [d[0] * cos - d[1] * sin, d[0] * sin + d[1] * cos, d[2]];
            std::array::from_fn(|i| to[i] + turned[i] * s)
        };
        (
            self.eye.unwrap_or_else(|| carried(Self::STUDY_EYE)),
            self.look_at.unwrap_or_else(|| carried(Self::STUDY_LOOK_AT)),
        )
    }
}

/// Centre of the task's corner region, m.
fn region_centre(task: &TaskConfig) -> [f64; 3] {
    let mid = |r: [f64; 2]| (r[0] + r[1]) * 0.5e-3;
    [
        mid(task.corner_x_mm),
        mid(task.corner_y_mm),
        mid(task.corner_z_mm),
    ]
}

/// How far a brick can reach from the centre of the task's region, m: half the region's
/// diagonal plus the brick's diagonal.
fn region_size(task: &TaskConfig) -> f64 {
    let span = |r: [f64; 2]| (r[1] - r[0]) * 1e-3;
    let diagonal = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let region = [
        span(task.corner_x_mm),
        span(task.corner_y_mm),
        span(task.corner_z_mm),
    ];
    0.5 * diagonal(region) + diagonal(task.brick_size_mm.map(|v| v * 1e-3))
}

/// The depth sensor's errors, applied to the rendered (exact) depth. The defaults are a
/// mid-range structured-light camera: 2.5 mm noise at 2.2 m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoiseConfig {
    /// Apply the model at all (golden tests switch it off). Default true.
    pub enabled: bool,
    /// Depth noise: sigma = k z^2, this is k, 1/m (sigma in m at z in m). Default 0.0005.
    pub sigma_per_m2: f64,
    /// Depth quantisation step, m (0 = none). Default 0.001.
    pub quantisation_m: f64,
    /// Incidence angle (view ray to surface normal) where pixels start to go missing,
    /// deg. Default 70.
    pub grazing_start_deg: f64,
    /// Incidence angle beyond which every pixel is missing, deg (the chance of a
    /// missing pixel grows linearly in between). Default 85.
    pub grazing_end_deg: f64,
    /// Root seed of the noise stream (each episode draws its own stream from it and the
    /// scene). Default 0.
    pub seed: u64,
}

impl Default for DepthNoiseConfig {
    fn default() -> Self {
        DepthNoiseConfig {
            enabled: true,
            sigma_per_m2: 0.0005,
            quantisation_m: 0.001,
            grazing_start_deg: 70.0,
            grazing_end_deg: 85.0,
            seed: 0,
        }
    }
}

impl PerceptionConfig {
    /// Reject values out of range with the key that is wrong (`task` frames the camera
    /// where its pose is not given).
    pub fn validate(&self, task: &TaskConfig) -> Result<()> {
        let c = &self.camera;
        check(
            (1..=8192).contains(&c.width) && (1..=8192).contains(&c.height),
            "perception.camera.width",
            || format!("{}x{} must be 1..8192 pixels each", c.width, c.height),
        )?;
        check(
            c.fov_y_deg.is_finite() && c.fov_y_deg > 0.0 && c.fov_y_deg < 170.0,
            "perception.camera.fov_y_deg",
            || format!("{} must be in (0, 170) deg", c.fov_y_deg),
        )?;
        let (eye, look_at) = c.pose(task);
        for (i, v) in eye.iter().chain(&look_at).enumerate() {
            let key = if i < 3 { "eye" } else { "look_at" };
            check_finite(&format!("perception.camera.{key}[{}]", i % 3), *v)?;
        }
        let d: f64 = (0..3).map(|i| (look_at[i] - eye[i]).powi(2)).sum();
        check(d.sqrt() > 1e-3, "perception.camera.look_at", || {
            "must differ from eye".into()
        })?;
        check_positive("perception.camera.near_m", c.near_m)?;
        check(
            c.far_m.is_finite() && c.far_m > c.near_m,
            "perception.camera.far_m",
            || format!("{} must exceed near_m = {}", c.far_m, c.near_m),
        )?;
        let n = &self.noise;
        check_non_negative("perception.noise.sigma_per_m2", n.sigma_per_m2)?;
        check_non_negative("perception.noise.quantisation_m", n.quantisation_m)?;
        check(
            n.grazing_start_deg.is_finite()
                && n.grazing_end_deg.is_finite()
                && 0.0 <= n.grazing_start_deg
                && n.grazing_start_deg <= n.grazing_end_deg
                && n.grazing_end_deg <= 90.0,
            "perception.noise.grazing_start_deg",
            || {
                format!(
                    "{}..{} must satisfy 0 <= start <= end <= 90 deg",
                    n.grazing_start_deg, n.grazing_end_deg
                )
            },
        )
    }
}
