//! Laying the brick (`task.kind = "lay"`): the whole pick of [`crate::task::grasp`] (the
//! source support, the complex brick pose, reach, approach, close, lift), then the brick
//! is carried to the next slot of a wall and laid there. Five phases:
//!
//! 1. **pick**: the grasp task's reach, approach, close and lift (its hold is skipped);
//!    done when the lift is;
//! 2. **carry** to the pre-place pose: first out of the support, `withdraw_mm` along its
//!    normal (the pick's lift runs along world z, which on a tipped support slides the
//!    brick along its bottom plate), then to the TCP where the brick, as it lies in the
//!    hand now, is `preplace_height_mm` above its slot; each done within
//!    `carry_tolerance_mm`;
//! 3. **place**: descend until the brick is `release_height_mm` above its slot (the
//!    target is planned again from the brick in the hand as the carry ends, and with
//!    `place_tracks_brick` at every step of the descent, as a machine that measures the
//!    brick in its hand would); done within `place_tolerance_mm` / `_deg`;
//! 4. **release**: open; done when both fingers have opened `release_open_mm`;
//! 5. **settle**: the TCP retreats `retreat_mm` up while the brick settles; after
//!    `settle_s` the episode ends and the brick is judged.
//!
//! **Success** of a brick: the settle was reached and ended (released, `settle_s` later),
//! the brick at rest (speed under `rest_speed_mm_s`), its centre within
//! `success_distance_mm` and its rotation within `success_rotation_deg` of its slot's
//! (over the box's symmetries), and no brick already laid moved more than
//! `max_wall_disturbance_mm`.
//!
//! **The wall.** Each episode lays one brick on a wall that already holds a random number
//! (0 .. size - 1, uniform) of laid, dynamic bricks at their slots, so every slot is
//! practised; [`LayEnv::set_next_wall`] starts the next episode from given poses instead
//! (the whole wall, brick by brick: [`lay_wall`]).
//!
//! Observation: the grasp task's (its goal block towards the current lay phase's target),
//! then the lay phase one-hot (5). Action: the grasp task's (the arm's joints, then the
//! gripper: > 0 closes). Reward: the pick's during the pick; then, as there, minus the
//! cost objective's terms towards the phase's target and its penalties, plus
//! `task.success_reward` for each phase completed and again for a laid brick.

mod policy;
mod record;
mod run;
mod summary;
pub mod wall;

pub use policy::LayPolicy;
pub use run::{lay_wall, record_wall, run_episode, WallBrick, WallReport};
pub use summary::LaySummary;
pub use wall::{placement_error, Slot, WallLayout};

use super::grasp::{GraspEnv, Phase as PickPhase};
use super::phase::phase_enum;
use super::reach::{Drive, StepEnd};
use super::{reward, rotation_error, Perceived, PhaseSequence, Target, Task, TaskOutcome};
use crate::config::Config;
use crate::env::{Env, Step};
use crate::error::Result;
use crate::perception::DepthSensor;
use crate::robot::Robot;
use crate::seed::Rng;
use crate::sim::GripperCommand;
use nalgebra::{Isometry3, Vector3};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

phase_enum! {
    /// The phases of a lay, in order; `Done` = the settle was completed.
    pub enum LayPhase {
        Pick => "pick",
        Carry => "carry",
        Place => "place",
        Release => "release",
        Settle => "settle",
        Done => "done",
    }
}

/// What one lay episode did (final once it has ended).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LayEpisode {
    /// The phase the episode ended in (`done` = the settle was completed).
    pub phase: LayPhase,
    pub success: bool,
    pub steps: usize,
    /// The slot laid (laying order; also the number of bricks in the wall before it).
    pub slot: usize,
    /// The brick's centre from its slot's at the end, mm.
    pub placement_mm: f64,
    /// The brick's rotation from its slot's at the end (over the box's symmetries), deg.
    pub placement_deg: f64,
    /// Largest move of a brick already laid, from the start to the end, mm.
    pub wall_disturbance_mm: f64,
    /// The brick's speed at the end, mm/s.
    pub brick_speed_mm_s: f64,
    /// The phase the pick reached.
    pub pick_phase: PickPhase,
    /// The robot touched the wall or its footing, or the ground or itself.
    pub collided: bool,
    pub unstable: bool,
    /// The brick left the hand in the carry or the place ([`DROPPED_STEPS`]): the
    /// episode ended there.
    #[serde(default)]
    pub dropped: bool,
}

/// The success rule of a brick, from its record: the settle completed, no blow-up, at
/// rest, within the placement tolerances, the wall undisturbed.
pub fn is_laid(lay: &crate::config::LayConfig, e: &LayEpisode) -> bool {
    e.phase == LayPhase::Done
        && !e.unstable
        && e.placement_mm <= lay.success_distance_mm
        && e.placement_deg <= lay.success_rotation_deg
        && e.wall_disturbance_mm <= lay.max_wall_disturbance_mm
        && e.brick_speed_mm_s < lay.rest_speed_mm_s
}

/// A brick that no finger has pressed with [`PAD_CONTACT_N`] for this many control steps
/// in a row (0.25 s at 20 Hz) in the carry or the place has been dropped: the episode ends
/// in the phase it was in. Not the brick's move in the hand: a held brick slid 60 mm along
/// the pads in one carry (held-out episode 30) and was laid within tolerance.
pub const DROPPED_STEPS: usize = 5;
/// A finger presses the brick with at least this normal force, N (the grip is 100 N).
pub const PAD_CONTACT_N: f64 = 1.0;

/// One world of the lay task.
pub struct LayEnv {
    grasp: GraspEnv,
    cfg: Config,
    rng: Rng,
    layout: WallLayout,
    /// The laid bricks' poses the next episode starts from (`None`: a random count at
    /// their exact slots).
    next_wall: Option<Vec<Isometry3<f64>>>,
    /// The slot of this episode, and the laid bricks' centres at its start.
    slot: usize,
    laid_start: Vec<Vector3<f64>>,
    phase: LayPhase,
    /// The carry's waypoints before the pre-place pose (out of the support along its
    /// normal, then up), and how many of them have been reached.
    carry_path: Vec<Isometry3<f64>>,
    carry_leg: usize,
    /// Control steps in a row, in the carry or the place, that no finger has pressed the
    /// brick: at [`DROPPED_STEPS`] the hand has dropped it.
    steps_without_grip: usize,
    preplace: Isometry3<f64>,
    place: Isometry3<f64>,
    retreat: Isometry3<f64>,
    /// The slot's pose turned half a turn is the one aimed at (chosen at the carry's start).
    turned: Option<bool>,
    release_fingers: Vec<f64>,
    settle_steps: usize,
    episode: LayEpisode,
    last_obs: Vec<f32>,
}

/// The config the pick inside runs: the grasp task at the lay's grasp depth, its episode
/// as long as the lay's.
fn pick_config(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    c.grasp.max_steps = cfg.lay.max_steps;
    c.grasp.grasp_depth_mm = cfg.lay.grasp_depth_mm;
    c
}

impl LayEnv {
    /// A world sharing `robot`, with its own random streams (the same source poses as the
    /// grasp task for the same seed).
    pub fn new(robot: Arc<Robot>, cfg: &Config, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let grasp = GraspEnv::new(robot, &pick_config(cfg), seed)?;
        let layout = WallLayout::new(&cfg.lay, cfg.task.brick_size_mm);
        let mut env = LayEnv {
            grasp,
            cfg: cfg.clone(),
            rng: crate::seed::rng(seed, "lay-wall", 0),
            layout,
            next_wall: None,
            slot: 0,
            laid_start: Vec::new(),
            phase: LayPhase::Pick,
            carry_path: Vec::new(),
            carry_leg: 0,
            steps_without_grip: 0,
            preplace: Isometry3::identity(),
            place: Isometry3::identity(),
            retreat: Isometry3::identity(),
            turned: None,
            release_fingers: Vec::new(),
            settle_steps: 0,
            episode: LayEpisode::default(),
            last_obs: Vec::new(),
        };
        let obs = env.grasp.observe_towards(&env.grasp.phase_target());
        env.start_episode(obs);
        Ok(env)
    }

    /// From the next reset on, look through `sensor` for the source brick (the pick's).
    pub fn set_sensor(&mut self, sensor: Arc<DepthSensor>) {
        self.grasp.set_sensor(sensor);
    }

    /// Start the next episode (the next reset) with the bricks at `laid` (base-corner
    /// poses, the first `laid.len()` slots) and the slot after them to lay.
    pub fn set_next_wall(&mut self, laid: Vec<Isometry3<f64>>) {
        self.next_wall = Some(laid);
    }

    /// Start an episode at a given source brick pose (see [`GraspEnv::reset_to`]).
    pub fn reset_to(&mut self, target: &Target) -> Result<Vec<f32>> {
        let obs = self.grasp.reset_to(target)?;
        self.start_episode(obs);
        Ok(self.last_obs.clone())
    }

    fn start_episode(&mut self, pick_obs: Vec<f32>) {
        let size = self.layout.slots.len();
        let laid: Vec<Isometry3<f64>> = match self.next_wall.take() {
            Some(poses) => poses.into_iter().take(size.saturating_sub(1)).collect(),
            None => {
                let n = self.rng.random_range(0..size.max(1));
                self.layout.slots[..n].iter().map(|s| s.pose).collect()
            }
        };
        self.slot = laid.len();
        let spec = self.layout.spec(&laid, self.cfg.grasp.brick_density_kg_m3);
        let mortar = (
            self.cfg.lay.mortar_friction,
            self.cfg.lay.mortar_restitution,
        );
        let world = self.grasp.reach_mut().world_mut();
        world.insert_wall(&spec, mortar);
        self.laid_start = world.laid_brick_centres();
        self.phase = LayPhase::Pick;
        self.turned = None;
        self.release_fingers.clear();
        self.settle_steps = 0;
        self.episode = LayEpisode {
            slot: self.slot,
            ..LayEpisode::default()
        };
        self.last_obs = self.with_phase(pick_obs);
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn grasp(&self) -> &GraspEnv {
        &self.grasp
    }
    pub fn layout(&self) -> &WallLayout {
        &self.layout
    }
    pub fn phase(&self) -> LayPhase {
        self.phase
    }
    /// The slot this episode lays (laying order).
    pub fn slot(&self) -> &Slot {
        &self.layout.slots[self.slot.min(self.layout.slots.len().saturating_sub(1))]
    }
    /// The episode so far (final once it has ended).
    pub fn episode(&self) -> &LayEpisode {
        &self.episode
    }
    /// Mutable access to the world (tests push bricks).
    pub fn world_mut(&mut self) -> &mut crate::sim::World {
        self.grasp.reach_mut().world_mut()
    }

    /// The pose the current phase aims the TCP at.
    pub fn phase_target(&self) -> Isometry3<f64> {
        match self.phase {
            LayPhase::Pick => self.grasp.phase_target(),
            LayPhase::Carry => *self
                .carry_path
                .get(self.carry_leg)
                .unwrap_or(&self.preplace),
            LayPhase::Place | LayPhase::Release => self.place,
            LayPhase::Settle | LayPhase::Done => self.retreat,
        }
    }

    /// Distance (m) and rotation error (rad) of the TCP to the current phase target.
    pub fn errors(&self) -> (f64, f64) {
        let tcp = self.grasp.reach().tcp_pose();
        let t = self.phase_target();
        (
            (tcp.translation.vector - t.translation.vector).norm(),
            rotation_error(self.cfg.task.rotation_metric, &tcp.rotation, &t.rotation),
        )
    }

    /// The brick's error from its slot now: distance (m) and rotation (rad).
    pub fn placement(&self) -> (f64, f64) {
        placement_error(
            &self.grasp.world().brick_pose(),
            &self.slot().pose,
            &self.layout.brick_half_extents,
        )
    }

    /// The TCP poses that lay the brick as it lies in the hand now: release, pre-place
    /// and retreat. The slot or its half-turned twin, whichever needs the smaller turn
    /// of the tool (chosen once, at the carry's start).
    fn plan_place(&mut self) {
        let lay = &self.cfg.lay;
        let tcp = self.grasp.reach().tcp_pose();
        let in_hand = tcp.inverse() * self.grasp.world().brick_pose();
        let up = |mm: f64| Isometry3::translation(0.0, 0.0, mm / 1000.0);
        let slot = self.slot().pose;
        let tcp_for = |s: &Isometry3<f64>| up(lay.release_height_mm) * s * in_hand.inverse();
        let straight = tcp_for(&slot);
        let turned = tcp_for(&self.layout.turned(&slot));
        let use_turned = *self.turned.get_or_insert_with(|| {
            tcp.rotation.angle_to(&turned.rotation) < tcp.rotation.angle_to(&straight.rotation)
        });
        self.place = if use_turned { turned } else { straight };
        self.preplace = up(lay.preplace_height_mm - lay.release_height_mm) * self.place;
        self.retreat = up(lay.retreat_mm) * self.place;
    }

    /// The carry's waypoints before the pre-place pose: the TCP as it is, moved
    /// `withdraw_mm` along the support's normal (the way the approach came in), then
    /// `rise_mm` up, each leg left out where it is zero.
    fn plan_carry_path(&mut self) {
        let lay = &self.cfg.lay;
        let tcp = self.grasp.reach().tcp_pose();
        let (support, _) = self.grasp.world().support();
        let legs = [
            support.rotation * Vector3::z() * (lay.withdraw_mm / 1000.0),
            Vector3::z() * (lay.rise_mm / 1000.0),
        ];
        self.carry_path.clear();
        let mut at = tcp;
        for leg in legs.iter().filter(|v| v.norm() > 0.0) {
            at = Isometry3::translation(leg.x, leg.y, leg.z) * at;
            self.carry_path.push(at);
        }
        self.carry_leg = 0;
        self.steps_without_grip = 0;
    }

    /// Count this step towards a drop (in the carry and the place), and say whether the
    /// brick has been out of the fingers [`DROPPED_STEPS`] steps in a row.
    fn brick_dropped(&mut self) -> bool {
        if !matches!(self.phase, LayPhase::Carry | LayPhase::Place) {
            return false;
        }
        let pads = self.grasp.world().grasp_contacts().pad_force_n;
        let gripped = pads.iter().any(|f| *f >= PAD_CONTACT_N);
        self.steps_without_grip = if gripped {
            0
        } else {
            self.steps_without_grip + 1
        };
        self.steps_without_grip >= DROPPED_STEPS
    }

    fn with_phase(&self, mut obs: Vec<f32>) -> Vec<f32> {
        let mut one_hot = [0.0f32; LayPhase::COUNT];
        if let Some(x) = one_hot.get_mut(self.phase.index()) {
            *x = 1.0;
        }
        obs.extend_from_slice(&one_hot);
        obs
    }

    fn observe(&self) -> Vec<f32> {
        self.with_phase(self.grasp.observe_towards(&self.phase_target()))
    }

    /// Move to the next phase when the current one (after the pick) is done.
    fn advance(&mut self) -> bool {
        let lay = &self.cfg.lay;
        let (d, theta) = self.errors();
        let (d_mm, deg) = (d * 1000.0, theta.to_degrees());
        let done = match self.phase {
            LayPhase::Pick | LayPhase::Done => false,
            LayPhase::Carry if self.carry_leg < self.carry_path.len() => {
                // A waypoint reached: the carry goes on to the next (or the pre-place pose).
                if d_mm < lay.carry_tolerance_mm {
                    self.carry_leg += 1;
                }
                false
            }
            LayPhase::Carry => d_mm < lay.carry_tolerance_mm,
            LayPhase::Place => d_mm < lay.place_tolerance_mm && deg < lay.place_tolerance_deg,
            LayPhase::Release => {
                let now = self.grasp.world().finger_positions();
                let open = lay.release_open_mm / 1000.0;
                now.iter()
                    .zip(&self.release_fingers)
                    .all(|(q, q0)| *q <= (q0 - open).max(0.0) + 1e-4)
            }
            LayPhase::Settle => {
                self.settle_steps as f64 * self.cfg.task.control_period_s >= lay.settle_s - 1e-9
            }
        };
        if !done {
            return false;
        }
        self.phase = self.phase.next();
        match self.phase {
            // The brick as it lies in the hand after the carry.
            LayPhase::Place => self.plan_place(),
            LayPhase::Release => self.release_fingers = self.grasp.world().finger_positions(),
            _ => {}
        }
        true
    }

    fn finish(&mut self) {
        let lay = &self.cfg.lay;
        let (d, theta) = self.placement();
        let world = self.grasp.world();
        let disturbance = world
            .laid_brick_centres()
            .iter()
            .zip(&self.laid_start)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        let e = &mut self.episode;
        e.phase = self.phase;
        e.placement_mm = d * 1000.0;
        e.placement_deg = theta.to_degrees();
        e.wall_disturbance_mm = disturbance * 1000.0;
        e.brick_speed_mm_s = world.brick_speeds().0 * 1000.0;
        e.success = is_laid(lay, e);
    }

    /// A step of the pick (the grasp env's own), until its lift is done.
    fn step_pick(&mut self, action: &[f32]) -> Step {
        let step = self.grasp.step(action);
        self.episode.steps += 1;
        self.episode.pick_phase = self.grasp.phase();
        self.episode.collided |= step.info.collision || self.grasp.world().robot_touches_wall();
        if step.info.unstable {
            self.episode.unstable = true;
            self.finish();
            return Step {
                obs: self.last_obs.clone(),
                ..step
            };
        }
        let mut reward = step.reward;
        let picked = self.grasp.phase() >= PickPhase::Hold;
        let obs = if picked {
            self.phase = LayPhase::Carry;
            self.plan_carry_path();
            self.plan_place();
            reward += self.cfg.task.success_reward as f32;
            self.observe()
        } else {
            self.with_phase(step.obs)
        };
        // The pick ended without a lift (a collision that terminates, the time limit).
        let ended = !picked && (step.terminated || step.truncated);
        if ended {
            self.finish();
        }
        self.last_obs = obs.clone();
        Step {
            obs,
            reward,
            terminated: ended && step.terminated,
            truncated: ended && !step.terminated,
            info: super::step_info(
                self.errors(),
                false,
                step.info.collision,
                step.info.joint_limit,
            ),
        }
    }
}

impl Env for LayEnv {
    fn obs_dim(&self) -> usize {
        self.grasp.obs_dim() + LayPhase::COUNT
    }
    fn act_dim(&self) -> usize {
        self.grasp.act_dim()
    }

    fn reset(&mut self) -> Vec<f32> {
        let obs = self.grasp.reset();
        self.start_episode(obs);
        self.last_obs.clone()
    }

    fn step(&mut self, action: &[f32]) -> Step {
        if self.phase == LayPhase::Pick {
            return self.step_pick(action);
        }
        let (d_prev, _) = self.errors();
        let gripper = GripperCommand::from_action(action, self.grasp.reach().act_dim());
        let Drive {
            report,
            joint_limit,
        } = self.grasp.reach_mut().drive(action, d_prev, Some(gripper));
        self.episode.steps += 1;
        let c = &report.contacts;
        let collision = c.ground || c.self_collision || self.grasp.world().robot_touches_wall();
        self.episode.collided |= collision;
        if self.phase == LayPhase::Place && self.cfg.lay.place_tracks_brick {
            self.plan_place();
        }
        let (d, theta) = self.errors();
        if report.unstable || !d.is_finite() {
            self.episode.unstable = true;
            self.finish();
            return Step {
                obs: self.last_obs.clone(),
                ..self.grasp.reach().unstable_step(collision, joint_limit)
            };
        }
        self.grasp.reach_mut().keep_errors((d, theta));
        if self.phase == LayPhase::Settle {
            self.settle_steps += 1;
        }
        let advanced = self.advance();
        let task = &self.cfg.task;
        let (cost_d, cost_r) = reward::cost_parts(task, d, theta);
        let reward = -cost_d - cost_r - reward::penalties(task, joint_limit, collision)
            + if advanced { task.success_reward } else { 0.0 };
        let dropped = self.brick_dropped();
        self.episode.dropped |= dropped;
        let terminated = self.phase == LayPhase::Done || dropped;
        let truncated = !terminated && self.episode.steps >= self.cfg.lay.max_steps;
        let ended = terminated || truncated;
        if ended {
            self.finish();
        }
        let obs = self.observe();
        self.last_obs = obs.clone();
        StepEnd {
            reward,
            terminated,
            truncated,
            collision,
            joint_limit,
        }
        .into_step(
            obs,
            self.errors(),
            ended && self.episode.success,
            self.cfg.task.success_reward,
        )
    }
}

impl Task for LayEnv {
    fn outcome(&self) -> TaskOutcome {
        TaskOutcome::Lay(self.episode)
    }
    fn perceived(&self) -> Option<&Perceived> {
        Task::perceived(&self.grasp)
    }
    // The brick the lay carries is the one its pick grasps.
    fn target(&self) -> Option<&Target> {
        Task::target(&self.grasp)
    }
    fn brick_half_extents_m(&self) -> Option<[f64; 3]> {
        Task::brick_half_extents_m(&self.grasp)
    }
    fn max_steps(&self) -> usize {
        self.cfg.lay.max_steps
    }
}

#[cfg(test)]
mod tests;
