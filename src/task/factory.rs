//! The one place that knows every task: the world a config asks for (`task.kind`), its
//! scripted reference policy, and how a trained policy plays it. `train`, `eval`,
//! `render`, `experiment`, `bench` and the Python envs go through here and the [`Task`]
//! trait, so a run is trained, evaluated and drawn on the task it names. A new task adds
//! a [`TaskKind`], a [`TaskEnv`] variant and its arms in the matches below.

use super::grasp::{GraspEnv, GraspPolicy};
use super::lay::{LayEnv, LayPolicy};
use super::{Drawn, IkPolicy, Perceived, ReachEnv, Target, Task, TaskOutcome};
use crate::config::{Config, PerceptionSource, TaskKind};
use crate::env::point::PointReach;
use crate::env::{Env, Step, StepInfo};
use crate::error::{Error, Result};
use crate::perception::DepthSensor;
use crate::policy::Policy;
use crate::robot::Robot;
use crate::trajectory::{BodyVisual, Frame};
use std::sync::Arc;

/// Dimension of the point task's space.
pub const POINT_DIM: usize = 2;
/// Episode length of the point task, steps.
pub const POINT_MAX_STEPS: usize = 50;

/// One world of any task.
// A run holds one kind only, so the size of the small variant does not matter.
#[allow(clippy::large_enum_variant)]
pub enum TaskEnv {
    Reach(ReachEnv),
    Point(PointReach),
    Grasp(GraspEnv),
    Lay(LayEnv),
}

impl TaskEnv {
    fn inner(&self) -> &dyn Env {
        self.task()
    }

    fn inner_mut(&mut self) -> &mut dyn Env {
        match self {
            TaskEnv::Reach(e) => e,
            TaskEnv::Point(e) => e,
            TaskEnv::Grasp(e) => e,
            TaskEnv::Lay(e) => e,
        }
    }

    fn task(&self) -> &dyn Task {
        match self {
            TaskEnv::Reach(e) => e,
            TaskEnv::Point(e) => e,
            TaskEnv::Grasp(e) => e,
            TaskEnv::Lay(e) => e,
        }
    }
}

impl Env for TaskEnv {
    fn obs_dim(&self) -> usize {
        self.inner().obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.inner().act_dim()
    }
    fn reset(&mut self) -> Vec<f32> {
        self.inner_mut().reset()
    }
    fn step(&mut self, action: &[f32]) -> Step {
        self.inner_mut().step(action)
    }
    fn goal_dim(&self) -> usize {
        self.inner().goal_dim()
    }
    fn achieved_goal(&self) -> Vec<f32> {
        self.inner().achieved_goal()
    }
    fn desired_goal(&self) -> Vec<f32> {
        self.inner().desired_goal()
    }
    fn relabel_observation(&self, obs: &mut [f32], achieved: &[f32], desired: &[f32]) {
        self.inner().relabel_observation(obs, achieved, desired)
    }
    fn goal_reward(&self, achieved: &[f32], desired: &[f32], info: &StepInfo) -> (f32, bool) {
        self.inner().goal_reward(achieved, desired, info)
    }
    fn set_success_threshold(&mut self, distance_mm: f64, rotation_deg: f64) {
        self.inner_mut()
            .set_success_threshold(distance_mm, rotation_deg)
    }
}

impl Drawn for TaskEnv {
    fn visual_bodies(&self) -> Vec<BodyVisual> {
        self.task().visual_bodies()
    }
    fn frame(&self, collision: bool) -> Frame {
        self.task().frame(collision)
    }
}

impl Task for TaskEnv {
    fn outcome(&self) -> TaskOutcome {
        self.task().outcome()
    }
    fn perceived(&self) -> Option<&Perceived> {
        self.task().perceived()
    }
    fn target(&self) -> Option<&Target> {
        self.task().target()
    }
    fn brick_half_extents_m(&self) -> Option<[f64; 3]> {
        self.task().brick_half_extents_m()
    }
    fn space_bounds(&self) -> Option<super::bounds::SpaceBounds> {
        self.task().space_bounds()
    }
    fn max_steps(&self) -> usize {
        self.task().max_steps()
    }
}

/// The point task draws nothing and adds nothing to the outcome record.
impl Drawn for PointReach {}

impl Task for PointReach {
    fn max_steps(&self) -> usize {
        PointReach::max_steps(self)
    }
}

/// The scripted reference policy of `cfg`'s task: the IK for the reach, the IK's reach
/// and the scripted grasp for the pick, the scripted pick and lay for the lay.
pub fn reference_policy(cfg: &Config) -> Result<Box<dyn Policy>> {
    let robot = || Robot::from_config(&cfg.robot).map(Arc::new);
    Ok(match cfg.task.kind {
        TaskKind::Reach => Box::new(IkPolicy::new(robot()?, &cfg.task)),
        TaskKind::Grasp => Box::new(GraspPolicy::new(robot()?, cfg, None)),
        TaskKind::Lay => Box::new(LayPolicy::new(robot()?, cfg)),
        TaskKind::Point => {
            return Err(Error::config(
                "task.kind",
                "the point task has no scripted reference policy",
            ))
        }
    })
}

/// Whether what an agent learnt on `from` carries over to `to` as its start: the same
/// task, or a task whose observation and action extend `from`'s at their ends: the reach
/// into the pick (the pick adds its phase block and the gripper), the reach or the pick
/// into the lay (which adds its phase one-hot to the pick's).
pub fn builds_on(from: TaskKind, to: TaskKind) -> bool {
    use TaskKind::{Grasp, Lay, Reach};
    from == to || matches!((from, to), (Reach, Grasp) | (Reach, Lay) | (Grasp, Lay))
}

/// `policy`, trained on `trained_on`, as a player of `cfg`'s task. A policy plays the
/// task it was trained on as it is; a reach policy plays the pick's reach, the scripted
/// grasp doing the rest; anything else is refused by name.
pub fn policy_for(
    cfg: &Config,
    trained_on: TaskKind,
    policy: Box<dyn Policy>,
) -> Result<Box<dyn Policy>> {
    match (trained_on, cfg.task.kind) {
        (a, b) if a == b => Ok(policy),
        (TaskKind::Reach, TaskKind::Grasp) => {
            let robot = Arc::new(Robot::from_config(&cfg.robot)?);
            Ok(Box::new(GraspPolicy::new(robot, cfg, Some(policy))))
        }
        (a, b) => Err(Error::config(
            "task.kind",
            format!(
                "a policy trained on the {} task cannot play the {} task",
                a.name(),
                b.name()
            ),
        )),
    }
}

/// A factory of seeded worlds of `cfg.task.kind`. The robot is parsed once here and
/// shared by every world it makes.
pub fn env_factory(cfg: &Config) -> Result<impl Fn(u64) -> Result<TaskEnv> + Sync> {
    let robot = match cfg.task.kind {
        TaskKind::Reach | TaskKind::Grasp | TaskKind::Lay => {
            Some(Arc::new(Robot::from_config(&cfg.robot)?))
        }
        TaskKind::Point => None,
    };
    // One depth camera for all worlds, opened here so a missing adapter fails at once.
    let sensor = match (cfg.task.kind, cfg.perception.source) {
        (TaskKind::Reach | TaskKind::Grasp | TaskKind::Lay, PerceptionSource::Depth) => {
            Some(Arc::new(DepthSensor::new(&cfg.perception, &cfg.task)?))
        }
        _ => None,
    };
    let cfg = cfg.clone();
    Ok(move |seed: u64| match &robot {
        Some(robot) if cfg.task.kind == TaskKind::Grasp => {
            let mut env = GraspEnv::new(robot.clone(), &cfg, seed)?;
            if let Some(s) = &sensor {
                env.set_sensor(s.clone());
            }
            Ok(TaskEnv::Grasp(env))
        }
        Some(robot) if cfg.task.kind == TaskKind::Lay => {
            let mut env = LayEnv::new(robot.clone(), &cfg, seed)?;
            if let Some(s) = &sensor {
                env.set_sensor(s.clone());
            }
            Ok(TaskEnv::Lay(env))
        }
        Some(robot) => {
            let mut env = ReachEnv::new(robot.clone(), &cfg, seed)?;
            if let Some(s) = &sensor {
                env.set_sensor(s.clone());
            }
            Ok(TaskEnv::Reach(env))
        }
        None => Ok(TaskEnv::Point(PointReach::new(
            POINT_DIM,
            POINT_MAX_STEPS,
            <crate::seed::Rng as rand::SeedableRng>::seed_from_u64(seed),
        ))),
    })
}
