//! The study's reach task on the simulated workcell.
//!
//! * **Target.** A brick's base corner is sampled uniformly in the configured box; the
//!   brick is turned by `azimuth` about the world z axis and `altitude` about its own x
//!   axis: `R_brick = Rz(azimuth) * Rx(altitude)`. The target grasp pose is
//!   `corner * Translation(grasp_offset) * Ry(180 deg)`: by default 200 mm from the corner
//!   along the brick's z axis (the normal of its large face), with the tool's approach
//!   axis (TCP z) pointing into that face and the fingers closing across the brick's
//!   width (TCP y along brick y). At azimuth = altitude = 0 the target orientation equals
//!   the TCP orientation of the initial configuration.
//! * **Observation (12).** Joint angles A1..A6 (rad), target position (m, world), and the
//!   target rotation as three angles (rad) `(rx, ry, rz)` with `R_brick = Rz(rz) Ry(ry) Rx(rx)`;
//!   for the study's sampling `rx` = altitude, `ry` = 0, `rz` = azimuth.
//!   `observation = "relative"` gives 18 values instead (see [`ObservationMode`]).
//! * **Action (6).** In `[-1, 1]`, times `action_scale_deg` = joint-target change per
//!   control step (default 2 deg per 50 ms), clipped to each joint's speed limit times the
//!   period; a target leaving the joint range is clamped and penalised.
//! * **Reward.** `task.reward` names the objective ([`reward`]): by default a cost that is
//!   never positive plus a terminal success reward, so success is the optimum; `"study"`
//!   is the study's exponential reward, kept as a preset.
//! * **Episode.** Starts at `initial_joints_deg`; terminated on success, truncated at
//!   `max_steps` (a time-out is not a terminal state).

pub mod bounds;
mod factory;
pub mod grasp;
mod ik;
mod perceive;
pub mod record;
pub mod reward;
pub mod scenes;

pub use factory::{env_factory, TaskEnv, POINT_DIM, POINT_MAX_STEPS};
pub use ik::IkPolicy;
pub use perceive::{measure_perception, PerceptionOutcome, PerceptionSummary};
pub use record::record_episode;
pub use reward::{is_success, reward, RewardTerms};

use crate::config::{CollisionResponse, Config, ObservationMode, RotationMetric, TaskConfig};
use crate::env::{Env, Step, StepInfo};
use crate::error::{Error, Result};
use crate::robot::Robot;
use crate::seed::Rng;
use crate::sim::World;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use std::f64::consts::PI;
use std::sync::Arc;

/// Observation length of the study's layout for the KR 50 (other arms: the DoF + 6).
pub const OBS_DIM: usize = 12;
/// Action length for the KR 50 (other arms: one per arm joint).
pub const ACT_DIM: usize = 6;

/// The grasp frame relative to the brick frame, after the offset: turned 180 deg about y
/// so the approach axis points into the brick.
pub fn grasp_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI)
}

/// Scale of the fine rotation channels of the relative observation, rad.
pub const RELATIVE_FINE_ROTATION: f64 = 0.1;

/// Target position minus TCP position, and the rotation vector taking the TCP's
/// orientation to the target's, both in the base frame.
pub fn relative_error(
    tcp: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let dp = target.translation.vector - tcp.translation.vector;
    let rv = (target.rotation * tcp.rotation.inverse()).scaled_axis();
    (dp, rv)
}

/// A sampled brick and its target grasp pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Brick base-corner pose.
    pub brick: Isometry3<f64>,
    /// Rotation angles of the brick (rx, ry, rz), rad: `R = Rz(rz) Ry(ry) Rx(rx)`.
    pub angles: [f64; 3],
    /// The grasp pose the TCP must reach.
    pub grasp: Isometry3<f64>,
}

impl Target {
    /// The brick at `corner` (m) turned by `azimuth` about z and `altitude` about its x (rad).
    pub fn new(
        corner: Vector3<f64>,
        azimuth: f64,
        altitude: f64,
        grasp_offset: Vector3<f64>,
    ) -> Self {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), azimuth)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), altitude);
        let brick = Isometry3::from_parts(Translation3::from(corner), rot);
        let grasp =
            brick * Isometry3::from_parts(Translation3::from(grasp_offset), grasp_rotation());
        Target {
            brick,
            // Wrapped to (-pi, pi] as the relabelled goals' angles are (`euler_angles`),
            // so one pose has one encoding whatever range `task.azimuth_deg` samples.
            angles: [altitude, 0.0, wrap_angle(azimuth)],
            grasp,
        }
    }

    /// Rebuild from the observation's target block (position m, angles rad).
    pub fn grasp_from_observation(position: [f64; 3], angles: [f64; 3]) -> Isometry3<f64> {
        let [rx, ry, rz] = angles;
        let rot = UnitQuaternion::from_euler_angles(rx, ry, rz) * grasp_rotation();
        Isometry3::from_parts(
            Translation3::new(position[0], position[1], position[2]),
            rot,
        )
    }

    /// Draw a target from the configured ranges.
    pub fn sample(cfg: &TaskConfig, rng: &mut Rng) -> Self {
        let mut u = |r: [f64; 2]| {
            if r[1] > r[0] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let corner =
            Vector3::new(u(cfg.corner_x_mm), u(cfg.corner_y_mm), u(cfg.corner_z_mm)) / 1000.0;
        let azimuth = u(cfg.azimuth_deg).to_radians();
        let altitude = u(cfg.altitude_deg).to_radians();
        Target::new(
            corner,
            azimuth,
            altitude,
            Vector3::from(cfg.grasp_offset_mm) / 1000.0,
        )
    }
}

/// Orientation error (rad) between the TCP and the target by `metric`.
pub fn rotation_error(
    metric: RotationMetric,
    tcp: &UnitQuaternion<f64>,
    target: &UnitQuaternion<f64>,
) -> f64 {
    match metric {
        // 2 atan2(|v|, |w|) of q_target * q_tcp^-1: q and -q are the same rotation.
        RotationMetric::Geodesic => {
            let d = target * tcp.inverse();
            let q = d.quaternion();
            2.0 * q.imag().norm().atan2(q.w.abs())
        }
        RotationMetric::StudyAzimuthAltitude => {
            let az_alt = |r: &UnitQuaternion<f64>| {
                let z = r * Vector3::z();
                (z.y.atan2(z.x), z.z.clamp(-1.0, 1.0).asin())
            };
            let (a1, h1) = az_alt(tcp);
            let (a2, h2) = az_alt(target);
            let mut da = (a1 - a2).abs() % (2.0 * PI);
            if da > PI {
                da = 2.0 * PI - da;
            }
            da + (h1 - h2).abs()
        }
    }
}

/// A necessary condition for reachability: the target lies within the arm's reach
/// (shoulder to wrist) plus the tool length from the shoulder circle. The reach is an
/// upper bound, the lengths of the links between shoulder and wrist, so that an arm
/// whose zero pose is bent (an L-shaped upper and forearm, the Panda's elbow offsets) is
/// not refused targets it can reach; the IK finds out the rest.
fn check_reachable(robot: &Robot, cfg: &TaskConfig) -> Result<()> {
    let (frames, tcp) = robot.kinematics.joint_frames(&vec![0.0; robot.dof()]);
    if frames.len() < 5 {
        return Ok(());
    }
    let shoulder = frames[1].translation.vector;
    // The wrist: the second joint from the tip (A5 of the KR 50).
    let wrist = frames[frames.len() - 2].translation.vector;
    let links: f64 = frames[1..frames.len() - 1]
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    let reach = links + (tcp.translation.vector - wrist).norm();
    let offset = Vector3::from(cfg.grasp_offset_mm).norm() / 1000.0;
    let radial = shoulder.xy().norm();
    for &x in &cfg.corner_x_mm {
        for &y in &cfg.corner_y_mm {
            for &z in &cfg.corner_z_mm {
                let p = Vector3::new(x, y, z) / 1000.0;
                let horizontal = (p.xy().norm() - radial).abs();
                let dist = (horizontal * horizontal + (p.z - shoulder.z).powi(2)).sqrt() - offset;
                if dist > reach {
                    return Err(Error::Unreachable(format!(
                        "brick corner ({x}, {y}, {z}) mm is {:.0} mm from the shoulder, beyond the arm's {:.0} mm reach",
                        dist * 1000.0,
                        reach * 1000.0
                    )));
                }
            }
        }
    }
    Ok(())
}

/// `angle` (rad) wrapped to (-pi, pi], as the observation's azimuth is.
pub(crate) fn wrap_angle(angle: f64) -> f64 {
    angle.sin().atan2(angle.cos())
}

/// The reward of a step whose physics blew up (`info.unstable`): such a transition is
/// not one to learn from, and the trainer does not store it.
pub const UNSTABLE_REWARD: f32 = -1.0;

/// One world of the reach task.
pub struct ReachEnv {
    robot: Arc<Robot>,
    cfg: Config,
    rng: Rng,
    world: World,
    target: Target,
    q0: Vec<f64>,
    substeps: usize,
    steps: usize,
    last_obs: Vec<f32>,
    /// Distance (m) and rotation error (rad) at the last finite state.
    last_errors: (f64, f64),
    /// Per-joint limit of one step's target change, rad.
    max_delta: Vec<f64>,
    /// The depth camera whose estimate the policy observes instead of the true target
    /// (`perception.source = "depth"`); see [`ReachEnv::set_sensor`].
    sensor: Option<Arc<crate::perception::DepthSensor>>,
    /// The grasp pose the policy observes when it is not the true one, and what the
    /// sensor found at the start of the episode.
    observed_grasp: Option<Isometry3<f64>>,
    /// With the wall time of the estimate (rendering excluded), s.
    /// With the wall and on-CPU time of the estimate (rendering excluded), s.
    perceived: Option<(crate::perception::Located, f64, f64)>,
}

/// Build a reach env for `cfg` seeded with `seed` (loads the configured robot).
pub fn make_env(cfg: &Config, seed: u64) -> Result<ReachEnv> {
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    ReachEnv::new(robot, cfg, seed)
}

impl ReachEnv {
    /// A world sharing `robot`, with its own random stream.
    pub fn new(robot: Arc<Robot>, cfg: &Config, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if cfg.task.initial_joints_deg.len() != robot.dof() {
            return Err(Error::config(
                "task.initial_joints_deg",
                format!(
                    "has {} angles for an arm of {} joints ({})",
                    cfg.task.initial_joints_deg.len(),
                    robot.dof(),
                    robot.name
                ),
            ));
        }
        check_reachable(&robot, &cfg.task)?;
        let q0: Vec<f64> = cfg.task.initial_joints_rad();
        for (i, (lo, hi)) in robot.arm_limits().into_iter().enumerate() {
            if q0[i] < lo || q0[i] > hi {
                return Err(Error::config(
                    format!("task.initial_joints_deg[{i}]"),
                    format!(
                        "{} deg is outside the joint range [{:.1}, {:.1}] deg",
                        cfg.task.initial_joints_deg[i],
                        lo.to_degrees(),
                        hi.to_degrees()
                    ),
                ));
            }
        }
        let mut rng = <Rng as rand::SeedableRng>::seed_from_u64(seed);
        let target = Target::sample(&cfg.task, &mut rng);
        let period = cfg.task.control_period_s;
        let max_delta = (0..robot.dof())
            .map(|i| robot.arm_joint(i).max_velocity * period)
            .collect();
        let world = Self::build_world(&robot, cfg, &q0, &target)?;
        let mut env = ReachEnv {
            substeps: cfg.substeps(),
            robot,
            cfg: cfg.clone(),
            rng,
            world,
            target,
            q0,
            steps: 0,
            last_obs: Vec::new(),
            last_errors: (0.0, 0.0),
            max_delta,
            sensor: None,
            observed_grasp: None,
            perceived: None,
        };
        env.last_obs = env.observe();
        env.last_errors = env.errors();
        Ok(env)
    }

    fn build_world(robot: &Robot, cfg: &Config, q0: &[f64], target: &Target) -> Result<World> {
        let half = cfg.task.brick_half_extents_m().map(|h| h as f32);
        // The whole pick has a dynamic brick in its support (task::grasp).
        let grasp = (cfg.task.kind == crate::config::TaskKind::Grasp).then_some(&cfg.grasp);
        World::new(robot, &cfg.sim, q0, &target.brick, half, grasp)
    }

    /// Start an episode at a given target instead of a sampled one.
    pub fn reset_to(&mut self, target: Target) -> Result<Vec<f32>> {
        let reach_cfg = TaskConfig {
            corner_x_mm: [target.brick.translation.x * 1000.0; 2],
            corner_y_mm: [target.brick.translation.y * 1000.0; 2],
            corner_z_mm: [target.brick.translation.z * 1000.0; 2],
            ..self.cfg.task.clone()
        };
        check_reachable(&self.robot, &reach_cfg)?;
        self.world = Self::build_world(&self.robot, &self.cfg, &self.q0, &target)?;
        self.target = target;
        self.steps = 0;
        self.perceive();
        self.last_obs = self.observe();
        self.last_errors = self.errors();
        Ok(self.last_obs.clone())
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn target(&self) -> &Target {
        &self.target
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    /// Control steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// TCP pose from the simulated bodies.
    pub fn tcp_pose(&self) -> Isometry3<f64> {
        self.world.body_poses()[self.robot.tcp_body] * self.robot.tcp_offset
    }

    /// Distance (m) and rotation error (rad) of the TCP to the target.
    pub fn errors(&self) -> (f64, f64) {
        let tcp = self.tcp_pose();
        let d = (tcp.translation.vector - self.target.grasp.translation.vector).norm();
        let theta = rotation_error(
            self.cfg.task.rotation_metric,
            &tcp.rotation,
            &self.target.grasp.rotation,
        );
        (d, theta)
    }

    /// The arm's next motor targets for `action` (clipped to `[-1, 1]`, scaled at the
    /// TCP distance `d` (m) from the target, rate- and range-limited), and whether a
    /// target left its range.
    fn joint_targets_for(&self, action: &[f32], d: f64) -> (Vec<f64>, bool) {
        let scale = action_scale(&self.cfg.task, d);
        let p = self.cfg.task.action_exponent;
        let limits = self.robot.arm_limits();
        let mut joint_limit = false;
        let targets: Vec<f64> = self
            .world
            .joint_targets()
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let a = action
                    .get(i)
                    .copied()
                    // NaN means nothing: hold still. An infinity is as far as it goes.
                    .filter(|a| !a.is_nan())
                    .unwrap_or(0.0)
                    .clamp(-1.0, 1.0);
                let delta = (shape_action(f64::from(a), p) * scale)
                    .clamp(-self.max_delta[i], self.max_delta[i]);
                let (lo, hi) = limits[i];
                let next = t + delta;
                if next < lo || next > hi {
                    joint_limit = true;
                }
                next.clamp(lo, hi)
            })
            .collect();
        (targets, joint_limit)
    }

    /// From the next episode on, observe the target through `sensor` (the episode's
    /// brick as its depth camera sees it at the start) instead of the true pose.
    pub fn set_sensor(&mut self, sensor: Arc<crate::perception::DepthSensor>) {
        self.sensor = Some(sensor);
    }

    /// What the sensor found at the start of this episode and how long the estimate
    /// took (s, rendering excluded); `None` without a sensor.
    /// (The two times: wall, and on the CPU; see [`crate::perception::Observation`].)
    pub fn perceived(&self) -> Option<&(crate::perception::Located, f64, f64)> {
        self.perceived.as_ref()
    }

    /// Look at the new episode's brick. A brick that is not found (or a sensor that
    /// fails) gives no made-up target: the policy observes its own TCP as the target,
    /// so it holds still and the episode fails.
    fn perceive(&mut self) {
        use crate::perception::Located;
        let Some(sensor) = self.sensor.clone() else {
            return;
        };
        let (located, seconds, cpu_seconds) =
            sensor.locate(&self.visual_bodies(), &self.frame(false));
        let offset = Vector3::from(self.cfg.task.grasp_offset_mm) / 1000.0;
        self.observed_grasp = Some(match &located {
            Located::Found(est) => {
                est.brick * Isometry3::from_parts(Translation3::from(offset), grasp_rotation())
            }
            Located::NotFound(_) => self.tcp_pose(),
        });
        self.perceived = Some((located, seconds, cpu_seconds));
    }

    /// The step that ends an episode whose physics blew up. Never hand a NaN to the
    /// learner: it repeats the last good observation and errors, truncated, reward
    /// [`UNSTABLE_REWARD`].
    pub(crate) fn unstable_step(&self, collision: bool, joint_limit: bool) -> Step {
        Step {
            obs: self.last_obs.clone(),
            reward: UNSTABLE_REWARD,
            terminated: false,
            truncated: true,
            info: StepInfo {
                unstable: true,
                ..step_info(self.last_errors, false, collision, joint_limit)
            },
        }
    }

    fn observe(&self) -> Vec<f32> {
        let q = self.world.joint_angles();
        let (grasp, angles) = match &self.observed_grasp {
            Some(g) if self.sensor.is_some() => (g, None),
            _ => (&self.target.grasp, Some(self.target.angles)),
        };
        let tail = goal_observation(&self.cfg.task, &self.tcp_pose(), grasp, angles);
        q.iter().chain(tail.iter()).map(|v| *v as f32).collect()
    }
}

/// A stable step's info from its errors `(d, theta)` (m, rad) and events.
pub(crate) fn step_info(
    (d, theta): (f64, f64),
    success: bool,
    collision: bool,
    joint_limit: bool,
) -> StepInfo {
    StepInfo {
        success,
        distance_mm: (d * 1000.0) as f32,
        rotation_deg: theta.to_degrees() as f32,
        collision,
        joint_limit,
        unstable: false,
    }
}

/// Joint-target change at action 1.0 (rad) with the TCP `d` (m) from the target.
pub fn action_scale(cfg: &TaskConfig, d: f64) -> f64 {
    let far = cfg.action_scale_deg;
    if cfg.action_scale_near_deg <= 0.0 {
        return far.to_radians();
    }
    let near = cfg.action_scale_near_deg;
    let f = (d * 1000.0 / cfg.action_scale_near_mm).clamp(0.0, 1.0);
    (near + (far - near) * f).to_radians()
}

/// The action map's shape: `sign(a) |a|^p` (the identity for `p = 1`).
pub fn shape_action(a: f64, p: f64) -> f64 {
    if p == 1.0 {
        a
    } else {
        a.signum() * a.abs().powf(p)
    }
}

/// The inverse of [`shape_action`]: the action that moves by the fraction `x` of the scale.
pub fn unshape_action(x: f64, p: f64) -> f64 {
    if p == 1.0 {
        x
    } else {
        x.signum() * x.abs().powf(1.0 / p)
    }
}

/// Length of the reach task's goal: a pose, position (m) then unit quaternion
/// `(i, j, k, w)`, in the base frame.
pub const GOAL_DIM: usize = 7;

/// A pose as a goal vector.
pub fn pose_to_goal(p: &Isometry3<f64>) -> Vec<f32> {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        .iter()
        .map(|v| *v as f32)
        .collect()
}

/// A goal vector as a pose (`None` if it is not 7 finite values).
pub fn goal_to_pose(g: &[f32]) -> Option<Isometry3<f64>> {
    if g.len() != GOAL_DIM || g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let v: Vec<f64> = g.iter().map(|x| f64::from(*x)).collect();
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    if q.norm() < 1e-6 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The observation's goal block after the joint angles: for the study's layout the
/// target position and its brick angles (`angles`, or recovered from the grasp pose),
/// for the relative layout the pose error and its fine channels.
fn goal_observation(
    task: &TaskConfig,
    tcp: &Isometry3<f64>,
    grasp: &Isometry3<f64>,
    angles: Option<[f64; 3]>,
) -> Vec<f64> {
    match task.observation {
        ObservationMode::Study => {
            let p = grasp.translation.vector;
            let a = angles.unwrap_or_else(|| {
                let (rx, ry, rz) = (grasp.rotation * grasp_rotation().inverse()).euler_angles();
                [rx, ry, rz]
            });
            vec![p.x, p.y, p.z, a[0], a[1], a[2]]
        }
        ObservationMode::Relative => {
            let (dp, rv) = relative_error(tcp, grasp);
            let mut v = vec![dp.x, dp.y, dp.z, rv.x, rv.y, rv.z];
            let fine_m = task.observation_fine_mm / 1000.0;
            v.extend(dp.iter().map(|x| (x / fine_m).tanh()));
            v.extend(rv.iter().map(|x| (x / RELATIVE_FINE_ROTATION).tanh()));
            v
        }
    }
}

impl Env for ReachEnv {
    fn obs_dim(&self) -> usize {
        self.cfg.task.observation.dim_for(self.robot.dof())
    }
    fn act_dim(&self) -> usize {
        self.robot.dof()
    }

    fn reset(&mut self) -> Vec<f32> {
        let target = Target::sample(&self.cfg.task, &mut self.rng);
        match Self::build_world(&self.robot, &self.cfg, &self.q0, &target) {
            Ok(world) => {
                self.world = world;
                self.target = target;
            }
            // The config was validated when the env was built; a failure here would be a
            // bug, and the previous world is still a valid place to continue from.
            Err(_) => debug_assert!(false, "world rebuild failed after validation"),
        }
        self.steps = 0;
        self.perceive();
        self.last_obs = self.observe();
        self.last_errors = self.errors();
        self.last_obs.clone()
    }

    fn goal_dim(&self) -> usize {
        GOAL_DIM
    }

    fn achieved_goal(&self) -> Vec<f32> {
        let tcp = self.tcp_pose();
        if tcp.translation.vector.iter().all(|v| v.is_finite()) {
            pose_to_goal(&tcp)
        } else {
            // A blown-up state: report the target itself (such steps are never relabelled).
            pose_to_goal(&self.target.grasp)
        }
    }

    fn desired_goal(&self) -> Vec<f32> {
        pose_to_goal(&self.target.grasp)
    }

    fn relabel_observation(&self, obs: &mut [f32], achieved: &[f32], desired: &[f32]) {
        let (Some(tcp), Some(grasp)) = (goal_to_pose(achieved), goal_to_pose(desired)) else {
            return;
        };
        let tail = goal_observation(&self.cfg.task, &tcp, &grasp, None);
        let start = obs.len().saturating_sub(tail.len());
        for (o, v) in obs[start..].iter_mut().zip(tail) {
            *o = v as f32;
        }
    }

    fn goal_reward(&self, achieved: &[f32], desired: &[f32], info: &StepInfo) -> (f32, bool) {
        let (Some(tcp), Some(grasp)) = (goal_to_pose(achieved), goal_to_pose(desired)) else {
            return (0.0, false);
        };
        let d = (tcp.translation.vector - grasp.translation.vector).norm();
        let theta = rotation_error(
            self.cfg.task.rotation_metric,
            &tcp.rotation,
            &grasp.rotation,
        );
        let terms = reward(&self.cfg.task, d, theta, info.joint_limit, info.collision);
        (terms.total as f32, terms.success)
    }

    fn set_success_threshold(&mut self, distance_mm: f64, rotation_deg: f64) {
        // The world's own copy of the config: the reward and the recorder read it.
        self.cfg.task.success_distance_mm = distance_mm;
        self.cfg.task.success_rotation_deg = rotation_deg;
    }

    fn step(&mut self, action: &[f32]) -> Step {
        let (targets, joint_limit) = self.joint_targets_for(action, self.last_errors.0);
        let report = self.world.step(&targets, self.substeps);
        self.steps += 1;
        let collision = report.contacts.any();
        let obs = self.observe();
        let (d, theta) = self.errors();
        let unstable = report.unstable || !d.is_finite() || obs.iter().any(|v| !v.is_finite());
        if unstable {
            return self.unstable_step(collision, joint_limit);
        }
        let terms = reward(&self.cfg.task, d, theta, joint_limit, collision);
        let collision_ends = collision && self.cfg.task.collision == CollisionResponse::Terminate;
        let terminated = terms.success || collision_ends;
        self.last_obs = obs.clone();
        self.last_errors = (d, theta);
        Step {
            obs,
            reward: terms.total as f32,
            terminated,
            truncated: !terminated && self.steps >= self.cfg.task.max_steps,
            info: step_info((d, theta), terms.success, collision, joint_limit),
        }
    }
}

#[cfg(test)]
mod tests;
