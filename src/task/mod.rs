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

mod action;
pub mod bounds;
mod factory;
mod goal;
pub mod grasp;
mod ik;
pub mod lay;
mod observation;
mod outcome;
mod perceive;
mod phase;
mod plugin;
mod reach;
pub mod record;
pub mod reward;
mod rotation;
pub mod scenes;
mod target;

pub use action::{action_scale, shape_action, unshape_action};
pub use factory::{
    builds_on, env_factory, policy_for, reference_policy, TaskEnv, POINT_DIM, POINT_MAX_STEPS,
};
pub use goal::{goal_to_pose, pose_to_goal, GOAL_DIM};
pub use ik::IkPolicy;
pub(crate) use observation::goal_observation;
pub use observation::RELATIVE_FINE_ROTATION;
pub use outcome::{PhaseTables, TaskOutcome, TaskSummary};
pub use perceive::Perceived;
pub use perceive::{measure_perception, PerceptionOutcome, PerceptionSummary};
pub use phase::PhaseSequence;
pub use plugin::{Drawn, Task};
pub(crate) use reach::step_info;
pub use reach::{make_env, ReachEnv, UNSTABLE_REWARD};
pub use record::record_episode;
pub use reward::{is_success, reward, RewardTerms};
pub use rotation::{relative_error, rotation_error};
pub(crate) use target::{check_reachable, wrap_angle};
pub use target::{grasp_rotation, Target};

#[cfg(test)]
mod tests;
