//! The whole pick (`task.kind = "grasp"`): the reach task's world and target sampling
//! with a dynamic brick in its support ([`crate::sim`]), and five phases:
//!
//! 1. **reach** the pre-grasp pose: over the brick's centre, `pregrasp_height_mm` above
//!    its base face along its z axis, the tool pointing into the large face and the
//!    fingers across the width (the reach task's target, moved over the centre); done
//!    within the reach task's success thresholds;
//! 2. **approach** along the tool axis to the grasp frame, `grasp_depth_mm` below the
//!    top face (the fingers straddle the 102.5 mm width); done within
//!    `approach_tolerance_mm` / `_deg`;
//! 3. **close**: done when both fingers push with `closed_force_fraction` of the grip
//!    force;
//! 4. **lift** the grasp frame `lift_mm` along world z; done when the *brick* is within
//!    `lift_tolerance_mm` of where the grip holds it at that pose (from the lift on the
//!    distance cost is the brick's too, so lifting without it earns nothing);
//! 5. **hold** there for `hold_s`; then the episode ends: success when the brick's centre
//!    is `success_lift_mm` above its start and moved less than `max_slip_mm` relative to
//!    the fingers (the TCP frame) during the hold.
//!
//! Observation: the reach task's (joint angles, then the goal block of
//! `task.observation` towards the *current phase's target*), then the phase one-hot
//! (5), how far the fingers have closed (fraction of the stroke) and the mean pad force
//! (fraction of the grip force). A policy trained on the reach task reads the first
//! block unchanged during phase 1. Action (the arm's joints + 1): the reach task's joint
//! actions, one per arm joint (7 on the bundled arm: six joints and the gripper), then
//! the gripper (> 0 closes, else opens).
//!
//! Reward: the reach task's cost ([`crate::task::reward::cost_parts`], never negative)
//! towards the *current phase's target*, made a reward by `grasp.reward`
//! ([`objective`]): by default minus the cost; the ladder puts each phase in its own
//! band, so every step of a later phase earns more than any step of an earlier one, and
//! hovering short of any phase's end is never worth more than going on.
//! Then the penalties (joint range, contact when `task.collision` asks; `"terminate"`
//! also ends the episode), plus `task.success_reward` for each phase completed and
//! again for a successful pick; -1 when the physics blows up. The references are
//! scripted; the reward is there for a learned whole pick.

mod bounds;
pub mod objective;
mod policy;
mod randomize;
mod record;
mod summary;

pub use policy::GraspPolicy;
pub use randomize::Randomizer;
pub use record::support_visual;
pub use summary::GraspSummary;

use super::perceive::{perceive, Perceived};
use super::phase::phase_enum;
use super::reach::{Drive, StepEnd};
use super::{
    goal_observation, reward, rotation_error, PhaseSequence, ReachEnv, Target, Task, TaskOutcome,
};
use crate::config::{Config, PhaseObjective, TaskKind};
use crate::env::{Env, Step};
use crate::error::Result;
use crate::perception::DepthSensor;
use crate::robot::Robot;
use crate::sim::{GraspContacts, GripperCommand, World};
use crate::task::Drawn;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Length of the grasp task's observation after the reach block.
pub const GRASP_EXTRA_OBS: usize = Phase::COUNT + 2;

phase_enum! {
    /// The phases of a pick, in order; `Done` = the hold was completed.
    pub enum Phase {
        Reach => "reach",
        Approach => "approach",
        Close => "close",
        Lift => "lift",
        Hold => "hold",
        Done => "done",
    }
}

/// What one grasp episode did (filled in as it runs; final when it ends).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspEpisode {
    /// The phase the episode ended in (`done` = the hold was completed).
    pub phase: Phase,
    pub success: bool,
    pub steps: usize,
    /// Rise of the brick's centre above its start, mm (at the end).
    pub rise_mm: f64,
    /// Largest move of the brick relative to the TCP during the hold, mm.
    pub hold_slip_mm: f64,
    /// Largest move of the brick relative to the TCP from the grip to the end, mm.
    pub grip_slip_mm: f64,
    /// Deepest finger-brick penetration seen at a control step, mm.
    pub max_penetration_mm: f64,
    /// Largest mean pad force, N.
    pub max_grip_n: f64,
    /// A robot body other than the fingers touched the brick or the support, or the
    /// robot touched the ground or itself.
    pub collided: bool,
    pub unstable: bool,
}

/// One world of the grasp task.
pub struct GraspEnv {
    reach: ReachEnv,
    phase: Phase,
    hold_steps: usize,
    pregrasp: Isometry3<f64>,
    grasp_frame: Isometry3<f64>,
    lift_pose: Isometry3<f64>,
    brick_start: Vector3<f64>,
    /// The brick's centre in the TCP frame when the grip closed / the hold began.
    grip_ref: Option<Vector3<f64>>,
    hold_ref: Option<Vector3<f64>>,
    contacts: GraspContacts,
    episode: GraspEpisode,
    last_obs: Vec<f32>,
    /// The depth camera whose estimate sets the phase targets instead of the true brick
    /// (`perception.source = "depth"`); see [`GraspEnv::set_sensor`].
    sensor: Option<Arc<DepthSensor>>,
    /// What the sensor found at the start of this episode (its `observed` pose is the
    /// pre-grasp pose the episode aims at).
    perceived: Option<Perceived>,
    /// The episode's perturbations with `[randomize]` on.
    randomizer: Option<Randomizer>,
}

/// The config a grasp env's inner reach env runs: the pre-grasp pose as its target, the
/// grasp task's episode length.
fn inner_config(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    let s = cfg.task.brick_size_mm;
    c.task.kind = TaskKind::Grasp;
    c.task.grasp_offset_mm = [s[0] / 2.0, s[1] / 2.0, cfg.grasp.pregrasp_height_mm];
    c.task.max_steps = cfg.grasp.max_steps;
    c
}

impl GraspEnv {
    /// A world sharing `robot`, with its own random stream (the same brick poses as the
    /// reach task for the same seed).
    pub fn new(robot: Arc<Robot>, cfg: &Config, seed: u64) -> Result<Self> {
        robot.check_parallel_gripper(cfg.grasp.stroke_mm / 1000.0)?;
        let reach = ReachEnv::new(robot, &inner_config(cfg), seed)?;
        let mut env = GraspEnv {
            reach,
            phase: Phase::Reach,
            hold_steps: 0,
            pregrasp: Isometry3::identity(),
            grasp_frame: Isometry3::identity(),
            lift_pose: Isometry3::identity(),
            brick_start: Vector3::zeros(),
            grip_ref: None,
            hold_ref: None,
            contacts: GraspContacts::default(),
            episode: GraspEpisode::default(),
            last_obs: Vec::new(),
            sensor: None,
            perceived: None,
            randomizer: Randomizer::new(&cfg.randomize, seed),
        };
        if env.randomizer.is_some() {
            // The first episode is perturbed too: rebuild its world at its target.
            env.perturb_next_episode();
            let target = *env.reach.target();
            env.reach.reset_to(target)?;
        }
        env.start_episode();
        Ok(env)
    }

    /// Start an episode at a given brick pose (the target's grasp offset is replaced by
    /// the pre-grasp pose).
    pub fn reset_to(&mut self, target: &Target) -> Result<Vec<f32>> {
        let g = &self.reach.config().task.grasp_offset_mm;
        let t = Target::new(
            target.brick.translation.vector,
            target.angles[2],
            target.angles[0],
            Vector3::new(g[0], g[1], g[2]) / 1000.0,
        );
        self.perturb_next_episode();
        self.reach.reset_to(t)?;
        self.start_episode();
        Ok(self.last_obs.clone())
    }

    /// With `[randomize]` on, draw the joint-angle noise of the next observation.
    fn draw_joint_noise(&mut self) {
        let dof = self.reach.robot().dof();
        if let Some(r) = self.randomizer.as_mut() {
            r.draw_joint_noise(dof);
        }
    }

    /// With `[randomize]` on, draw the next episode's brick, gripper and latency.
    fn perturb_next_episode(&mut self) {
        if let Some(r) = self.randomizer.as_mut() {
            let physical = r.next_episode(self.reach.config());
            self.reach.set_physical(Some(physical));
        }
    }

    /// From the next episode on, set the phase targets from the brick as `sensor` sees
    /// it at the start (brick, support and arm at home in view) instead of the true pose.
    pub fn set_sensor(&mut self, sensor: Arc<DepthSensor>) {
        self.sensor = Some(sensor);
    }

    /// The pre-grasp pose the episode aims at: the true one, or the one of the brick the
    /// sensor found. A brick not found gives the TCP's own pose and no phase ever
    /// completes (see [`GraspEnv::advance`]): no grasp at a made-up pose.
    fn look(&mut self) -> Isometry3<f64> {
        self.perceived = self.sensor.clone().map(|sensor| {
            let offset = Vector3::from(self.reach.config().task.grasp_offset_mm) / 1000.0;
            perceive(
                &sensor,
                &self.visual_bodies(),
                &self.frame(false),
                &offset,
                self.reach.tcp_pose(),
            )
        });
        self.perceived
            .as_ref()
            .map_or(self.reach.target().grasp, |p| p.observed)
    }

    /// The sensor looked and found nothing this episode.
    fn blind(&self) -> bool {
        self.perceived.as_ref().is_some_and(|p| !p.found())
    }

    fn start_episode(&mut self) {
        self.pregrasp = self.look();
        let cfg = self.reach.config();
        let depth = (cfg.grasp.pregrasp_height_mm - cfg.task.brick_size_mm[2]
            + cfg.grasp.grasp_depth_mm)
            / 1000.0;
        // Along the tool axis (TCP z, into the brick) from the pre-grasp pose.
        self.grasp_frame = self.pregrasp * Isometry3::translation(0.0, 0.0, depth);
        self.lift_pose =
            Isometry3::translation(0.0, 0.0, cfg.grasp.lift_mm / 1000.0) * self.grasp_frame;
        self.brick_start = self.reach.world().brick_centre();
        self.phase = Phase::Reach;
        self.hold_steps = 0;
        self.grip_ref = None;
        self.hold_ref = None;
        self.contacts = self.reach.world().grasp_contacts();
        self.episode = GraspEpisode::default();
        self.draw_joint_noise();
        self.last_obs = self.observe();
    }

    pub fn robot(&self) -> &Robot {
        self.reach.robot()
    }
    pub fn config(&self) -> &Config {
        self.reach.config()
    }
    pub fn world(&self) -> &World {
        self.reach.world()
    }
    /// The reach env inside (the lay task drives the arm itself after the pick).
    pub(crate) fn reach_mut(&mut self) -> &mut ReachEnv {
        &mut self.reach
    }
    pub(crate) fn reach(&self) -> &ReachEnv {
        &self.reach
    }
    pub fn target(&self) -> &Target {
        self.reach.target()
    }
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The episode so far (final once it has ended).
    pub fn episode(&self) -> &GraspEpisode {
        &self.episode
    }
    /// The current finger-brick contact.
    pub fn contacts(&self) -> &GraspContacts {
        &self.contacts
    }
    /// The pose the current phase aims the TCP at.
    pub fn phase_target(&self) -> Isometry3<f64> {
        match self.phase {
            Phase::Reach => self.pregrasp,
            Phase::Approach | Phase::Close => self.grasp_frame,
            Phase::Lift | Phase::Hold | Phase::Done => self.lift_pose,
        }
    }
    pub fn grasp_frame(&self) -> Isometry3<f64> {
        self.grasp_frame
    }

    /// Distance (m) and rotation error (rad) of the TCP to the current phase target.
    /// From the lift on, the distance is the brick's: from its centre to where the grip
    /// would hold it at the lift pose ([`GraspEnv::lift_error`]), so a lift or hold with
    /// the brick left behind is no closer to done than not lifting at all.
    pub fn errors(&self) -> (f64, f64) {
        let tcp = self.reach.tcp_pose();
        let t = self.phase_target();
        let d = self
            .lift_error()
            .unwrap_or_else(|| (tcp.translation.vector - t.translation.vector).norm());
        (
            d,
            rotation_error(
                self.reach.config().task.rotation_metric,
                &tcp.rotation,
                &t.rotation,
            ),
        )
    }

    /// Once lifting (the phase is lift, hold or done), the distance (m) of the brick's
    /// centre from the lift pose's hold of it: the brick where the grip held it when
    /// the close ended, carried to the lift pose. With the brick fast in the fingers it
    /// is the TCP's own error at that point; a slip adds to it, a drop keeps it near
    /// the lift height. `None` before the lift.
    pub fn lift_error(&self) -> Option<f64> {
        let held = self.grip_ref?;
        let lifting = matches!(self.phase, Phase::Lift | Phase::Hold | Phase::Done);
        lifting.then(|| {
            let goal = self.lift_pose * Point3::from(held);
            (self.reach.world().brick_centre() - goal.coords).norm()
        })
    }

    /// Mean pad force, N.
    pub fn grip_force(&self) -> f64 {
        let f = self.contacts.pad_force_n;
        (f[0] + f[1]) / 2.0
    }

    fn brick_in_tcp(&self) -> Vector3<f64> {
        (self.reach.tcp_pose().inverse() * Point3::from(self.reach.world().brick_centre())).coords
    }

    fn observe(&self) -> Vec<f32> {
        self.observe_towards(&self.phase_target())
    }

    /// The observation with the goal block towards `target` instead of the phase's (the
    /// lay task's phases after the pick aim elsewhere).
    pub(crate) fn observe_towards(&self, target: &Isometry3<f64>) -> Vec<f32> {
        let cfg = self.reach.config();
        let mut q = self.reach.world().joint_angles();
        if let Some(r) = &self.randomizer {
            for (q, n) in q.iter_mut().zip(r.joint_noise()) {
                *q += n;
            }
        }
        // The true brick angles only when the targets are the true ones.
        let angles = self.sensor.is_none().then_some(self.reach.target().angles);
        let tail = goal_observation(&cfg.task, &self.reach.tcp_pose(), target, angles);
        let mut one_hot = [0.0; Phase::COUNT];
        if let Some(x) = one_hot.get_mut(self.phase.index()) {
            *x = 1.0;
        }
        let stroke = self.reach.world().finger_stroke().max(1e-9);
        let fingers = self.reach.world().finger_positions();
        let closed = fingers.iter().sum::<f64>() / fingers.len().max(1) as f64 / stroke;
        let grip = self.grip_force() / self.reach.world().grip_force().max(1e-9);
        q.iter()
            .chain(tail.iter())
            .chain(one_hot.iter())
            .chain([closed, grip].iter())
            .map(|v| *v as f32)
            .collect()
    }

    /// Move to the next phase when the current one is done; returns whether it moved.
    fn advance(&mut self) -> bool {
        if self.blind() {
            return false;
        }
        let g = &self.reach.config().grasp;
        let t = &self.reach.config().task;
        let (d, theta) = self.errors();
        let (d_mm, deg) = (d * 1000.0, theta.to_degrees());
        let done = match self.phase {
            Phase::Reach => d_mm < t.success_distance_mm && deg < t.success_rotation_deg,
            Phase::Approach => d_mm < g.approach_tolerance_mm && deg < g.approach_tolerance_deg,
            Phase::Close => self
                .contacts
                .both_pads_at_least(g.closed_force_fraction * g.grip_force_n),
            Phase::Lift => d_mm < g.lift_tolerance_mm,
            Phase::Hold => self.hold_steps as f64 * t.control_period_s >= g.hold_s - 1e-9,
            Phase::Done => false,
        };
        if !done {
            return false;
        }
        self.phase = self.phase.next();
        match self.phase {
            Phase::Lift => self.grip_ref = Some(self.brick_in_tcp()),
            Phase::Hold => self.hold_ref = Some(self.brick_in_tcp()),
            _ => {}
        }
        true
    }

    fn finish(&mut self) {
        let g = &self.reach.config().grasp;
        self.episode.phase = self.phase;
        self.episode.success = self.phase == Phase::Done
            && self.episode.rise_mm >= g.success_lift_mm
            && self.episode.hold_slip_mm < g.max_slip_mm;
    }
}

impl Env for GraspEnv {
    fn obs_dim(&self) -> usize {
        self.reach.obs_dim() + GRASP_EXTRA_OBS
    }
    fn act_dim(&self) -> usize {
        self.reach.act_dim() + 1
    }

    fn reset(&mut self) -> Vec<f32> {
        self.perturb_next_episode();
        self.reach.reset();
        self.start_episode();
        self.last_obs.clone()
    }

    fn step(&mut self, action: &[f32]) -> Step {
        let (d_prev, _) = self.errors();
        // With a control latency the arm gets an action chosen steps before.
        let delayed = self.randomizer.as_mut().map(|r| r.delay(action));
        let action = delayed.as_deref().unwrap_or(action);
        // The gripper's action follows the arm's, one per joint.
        let gripper = GripperCommand::from_action(action, self.reach.act_dim());
        let Drive {
            report,
            joint_limit,
        } = self.reach.drive(action, d_prev, Some(gripper));
        self.episode.steps = self.reach.steps();
        self.contacts = self.reach.world().grasp_contacts();
        let c = &report.contacts;
        let collision = c.ground || c.self_collision || self.contacts.arm_contact;
        self.episode.collided |= collision;
        self.draw_joint_noise();
        let obs = self.observe();
        let (d, theta) = self.errors();
        let unstable = report.unstable || !d.is_finite() || obs.iter().any(|v| !v.is_finite());
        if unstable {
            self.episode.unstable = true;
            self.finish();
            return Step {
                obs: self.last_obs.clone(),
                ..self.reach.unstable_step(collision, joint_limit)
            };
        }
        self.reach.keep_errors((d, theta));
        let grip = self.grip_force();
        let in_tcp = self.brick_in_tcp();
        let e = &mut self.episode;
        e.rise_mm = (self.reach.world().brick_centre().z - self.brick_start.z) * 1000.0;
        e.max_penetration_mm = e
            .max_penetration_mm
            .max(self.contacts.pad_penetration_m * 1000.0);
        e.max_grip_n = e.max_grip_n.max(grip);
        if let Some(r) = self.grip_ref {
            e.grip_slip_mm = e.grip_slip_mm.max((in_tcp - r).norm() * 1000.0);
        }
        if self.phase == Phase::Hold {
            self.hold_steps += 1;
            if let Some(r) = self.hold_ref {
                e.hold_slip_mm = e.hold_slip_mm.max((in_tcp - r).norm() * 1000.0);
            }
        }
        let advanced = self.advance();
        let task = &self.reach.config().task;
        // The cost of where the step ended: towards the new phase's target once it moved
        // on, so a ladder step that completes a phase already sits on the next rung.
        let objective = self.reach.config().grasp.reward;
        let (d_now, theta_now) = if advanced && objective == PhaseObjective::Ladder {
            self.errors()
        } else {
            (d, theta)
        };
        let (cost_d, cost_r) = reward::cost_parts(task, d_now, theta_now);
        let reward = objective::phase_reward(objective, self.phase, cost_d + cost_r)
            - reward::penalties(task, joint_limit, collision)
            + if advanced { task.success_reward } else { 0.0 };
        let success_reward = task.success_reward;
        // As in the reach task, `task.collision = "terminate"` ends the episode at a
        // contact of the arm (it used to only subtract the penalty here).
        let collision_ends =
            collision && task.collision == crate::config::CollisionResponse::Terminate;
        let terminated = self.phase == Phase::Done || collision_ends;
        let truncated = !terminated && self.reach.steps() >= self.reach.config().grasp.max_steps;
        if terminated || truncated {
            self.finish();
        }
        // The observation after the phase change, so the policy sees the new target.
        let obs = if advanced { self.observe() } else { obs };
        self.last_obs = obs.clone();
        let end = StepEnd {
            reward,
            terminated,
            truncated,
            collision,
            joint_limit,
        };
        let ended_well = (terminated || truncated) && self.episode.success;
        end.into_step(obs, self.errors(), ended_well, success_reward)
    }
}

impl Task for GraspEnv {
    fn outcome(&self) -> TaskOutcome {
        TaskOutcome::Grasp(self.episode)
    }
    fn perceived(&self) -> Option<&Perceived> {
        self.perceived.as_ref()
    }
    fn target(&self) -> Option<&Target> {
        Some(self.reach.target())
    }
    fn brick_half_extents_m(&self) -> Option<[f64; 3]> {
        Some(self.reach.config().task.brick_half_extents_m())
    }
    fn space_bounds(&self) -> Option<crate::task::bounds::SpaceBounds> {
        Some(GraspEnv::space_bounds(self))
    }
    fn max_steps(&self) -> usize {
        self.reach.config().grasp.max_steps
    }
}

#[cfg(test)]
mod tests;
