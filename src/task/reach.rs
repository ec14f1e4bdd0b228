//! One world of the reach task: the arm driven to the target grasp pose. Other tasks
//! that move the arm (the pick) build on it through its stepping API: [`ReachEnv::drive`]
//! moves the arm one control step, [`ReachEnv::keep_errors`] records a finite state.

use super::perceive::{perceive, Perceived};
use super::{action_scale, goal_to_pose, pose_to_goal, shape_action, GOAL_DIM};
use super::{check_reachable, goal_observation, reward, rotation_error, Drawn, Target};
use crate::config::{CollisionResponse, Config, TaskConfig};
use crate::env::{Env, Step, StepInfo};
use crate::error::{Error, Result};
use crate::perception::DepthSensor;
use crate::robot::Robot;
use crate::seed::Rng;
use crate::sim::{GripperCommand, StepReport, World};
use nalgebra::{Isometry3, Vector3};
use std::sync::Arc;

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
    sensor: Option<Arc<DepthSensor>>,
    /// What the sensor found at the start of the episode, and the grasp pose the policy
    /// observes in place of the true one.
    perceived: Option<Perceived>,
    /// The brick and gripper the next worlds are built with where they differ from the
    /// config's (the pick's `[randomize]`); see [`ReachEnv::set_physical`].
    physical: Option<PhysicalBrick>,
}

/// The physical brick and gripper of a grasp world, when an episode's differ from the
/// configured ones: the `[grasp]` values it is built with, and the brick's size, mm.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalBrick {
    pub grasp: crate::config::GraspConfig,
    pub size_mm: [f64; 3],
}

/// What one control step of the arm did: [`ReachEnv::drive`].
#[derive(Clone, Debug)]
pub struct Drive {
    /// The physics' report (contacts, instability).
    pub report: StepReport,
    /// A joint target was pushed outside its range (and clamped).
    pub joint_limit: bool,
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
        let world = Self::build_world(&robot, cfg, &q0, &target, None)?;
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
            perceived: None,
            physical: None,
        };
        env.last_obs = env.observe();
        env.last_errors = env.errors();
        Ok(env)
    }

    fn build_world(
        robot: &Robot,
        cfg: &Config,
        q0: &[f64],
        target: &Target,
        physical: Option<&PhysicalBrick>,
    ) -> Result<World> {
        let half = match physical {
            Some(p) => p.size_mm.map(|s| (s / 2000.0) as f32),
            None => cfg.task.brick_half_extents_m().map(|h| h as f32),
        };
        // The whole pick has a dynamic brick in its support (task::grasp).
        let grasp = (cfg.task.kind == crate::config::TaskKind::Grasp)
            .then_some(physical.map_or(&cfg.grasp, |p| &p.grasp));
        World::new(robot, &cfg.sim, q0, &target.brick, half, grasp)
    }

    /// Build the next worlds (from the next reset on) with `physical`'s brick and
    /// gripper instead of the config's; `None` goes back to the config's. The targets
    /// stay the configured brick's: the plan is for the nominal brick.
    pub(crate) fn set_physical(&mut self, physical: Option<PhysicalBrick>) {
        self.physical = physical;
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
        self.world = Self::build_world(
            &self.robot,
            &self.cfg,
            &self.q0,
            &target,
            self.physical.as_ref(),
        )?;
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
    /// The world, to add to it (the lay task's wall).
    pub(crate) fn world_mut(&mut self) -> &mut World {
        &mut self.world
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

    /// One control step of the arm: the motor targets of `action` (scaled at the TCP
    /// distance `d` (m) from the aim of the step), the gripper command if there is one,
    /// and the physics substeps; counts the step.
    pub fn drive(&mut self, action: &[f32], d: f64, gripper: Option<GripperCommand>) -> Drive {
        let (targets, joint_limit) = self.joint_targets_for(action, d);
        if let Some(command) = gripper {
            self.world.set_gripper(command);
        }
        let report = self.world.step(&targets, self.substeps);
        self.steps += 1;
        Drive {
            report,
            joint_limit,
        }
    }

    /// Record the errors (m, rad) of a finite state: an unstable step later repeats them.
    pub fn keep_errors(&mut self, errors: (f64, f64)) {
        self.last_errors = errors;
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
    pub fn set_sensor(&mut self, sensor: Arc<DepthSensor>) {
        self.sensor = Some(sensor);
    }

    /// Look at the new episode's brick (with a sensor attached).
    fn perceive(&mut self) {
        self.perceived = self.sensor.clone().map(|sensor| {
            let offset = Vector3::from(self.cfg.task.grasp_offset_mm) / 1000.0;
            perceive(
                &sensor,
                &self.visual_bodies(),
                &self.frame(false),
                &offset,
                self.tcp_pose(),
            )
        });
    }

    /// The step that ends an episode whose physics blew up. Never hand a NaN to the
    /// learner: it repeats the last good observation and errors, truncated, reward
    /// [`UNSTABLE_REWARD`].
    pub fn unstable_step(&self, collision: bool, joint_limit: bool) -> Step {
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
        let (grasp, angles) = match &self.perceived {
            Some(p) => (&p.observed, None),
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

/// What a phased task's step (the pick's, the lay's) has settled before its episode's
/// outcome is final: the step's reward so far, how the episode stands, and its events.
pub(crate) struct StepEnd {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub collision: bool,
    pub joint_limit: bool,
}

impl StepEnd {
    /// The step, once the episode is finished where it ended: `success` (true only on an
    /// ended, successful episode) earns `success_reward` once more, so completing the
    /// task outweighs any route that stops one phase short; `errors` are `(d, theta)`.
    pub(crate) fn into_step(
        self,
        obs: Vec<f32>,
        errors: (f64, f64),
        success: bool,
        success_reward: f64,
    ) -> Step {
        let bonus = if success { success_reward } else { 0.0 };
        Step {
            obs,
            reward: (self.reward + bonus) as f32,
            terminated: self.terminated,
            truncated: self.truncated,
            info: step_info(
                errors,
                self.terminated && success,
                self.collision,
                self.joint_limit,
            ),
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
        match Self::build_world(
            &self.robot,
            &self.cfg,
            &self.q0,
            &target,
            self.physical.as_ref(),
        ) {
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
        let Drive {
            report,
            joint_limit,
        } = self.drive(action, self.last_errors.0, None);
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

impl super::Task for ReachEnv {
    fn perceived(&self) -> Option<&Perceived> {
        self.perceived.as_ref()
    }
    fn target(&self) -> Option<&Target> {
        Some(&self.target)
    }
    fn brick_half_extents_m(&self) -> Option<[f64; 3]> {
        Some(self.cfg.task.brick_half_extents_m())
    }
    fn space_bounds(&self) -> Option<super::bounds::SpaceBounds> {
        Some(ReachEnv::space_bounds(self))
    }
    fn max_steps(&self) -> usize {
        self.cfg.task.max_steps
    }
}
