//! Bounds of the grasp task's observation (the Python binding declares its Gymnasium
//! space with them): the reach block towards every phase target, then the phase one-hot,
//! the fingers' closing and the pad force. A test runs the scripted pick and random
//! actions and checks that every observation stays inside.
//!
//! The fingers' closing has no bound: the stroke's ends are joint limits of the physics
//! solver, and random actions that slam the arm into the ground were measured to push
//! the fingers to -0.73 and 3.9 strokes. During the scripted picks it stays within
//! [`CLOSING_SLACK`] of [0, 1] (tested).

use super::{GraspEnv, Phase};
use crate::task::bounds::{corner_box, Bounds, SpaceBounds};
use nalgebra::Vector3;

/// How far the fingers' closing (a fraction of the stroke) passes [0, 1] at most during a
/// scripted pick (the solver's joint limits give a little).
#[cfg(test)]
const CLOSING_SLACK: f64 = 0.05;

impl GraspEnv {
    /// Bounds that every observation of this world lies within (no goals: the grasp
    /// task is not goal-conditioned, so those bounds are empty).
    pub fn space_bounds(&self) -> SpaceBounds {
        let cfg = self.reach.config();
        let (task, g) = (&cfg.task, &cfg.grasp);
        // The phase targets, as offsets from the brick's corner in its own frame: the
        // pre-grasp pose (the inner reach task's grasp offset) and the grasp frame,
        // `depth` nearer the brick along its z axis; the lift pose is the grasp frame
        // raised along world z.
        let pregrasp = Vector3::from(task.grasp_offset_mm);
        let depth = g.pregrasp_height_mm - task.brick_size_mm[2] + g.grasp_depth_mm;
        let grasp = pregrasp - Vector3::new(0.0, 0.0, depth);
        let radius = pregrasp.norm().max(grasp.norm());
        let (lo, mut hi) = corner_box(task, radius);
        hi[2] += g.lift_mm.max(0.0) / 1000.0;
        let mut b = self.reach.space_bounds_for((lo, hi));
        for _ in 0..Phase::COUNT {
            b.observation.push(0.0, 1.0);
        }
        b.observation.push(f64::NEG_INFINITY, f64::INFINITY);
        // Contact forces are not capped by the finger motors' limit.
        b.observation.push(0.0, f64::INFINITY);
        let empty = || Bounds {
            low: Vec::new(),
            high: Vec::new(),
        };
        b.achieved_goal = empty();
        b.desired_goal = empty();
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, ObservationMode, TaskKind};
    use crate::env::Env;
    use crate::policy::Policy;
    use crate::robot::Robot;
    use crate::task::grasp::GraspPolicy;
    use std::sync::Arc;

    /// Whole picks by the scripted policy (every phase, the brick lifted) and random
    /// actions (joints against their stops, the gripper opening and closing) stay inside
    /// the bounds. Returns the phases reached.
    fn check(cfg: &Config, picks: usize, random_steps: usize) -> Vec<Phase> {
        let robot = Arc::new(Robot::from_config(&cfg.robot).expect("robot"));
        let mut env = GraspEnv::new(robot.clone(), cfg, 5).expect("env");
        let b = env.space_bounds();
        assert_eq!(b.observation.low.len(), env.obs_dim());
        assert!(b.achieved_goal.low.is_empty() && b.desired_goal.low.is_empty());
        let mut policy = GraspPolicy::new(robot, cfg, None);
        let mut phases = Vec::new();
        for _ in 0..picks {
            let mut obs = env.reset();
            loop {
                assert!(b.observation.contains(&obs), "observation {obs:?} outside");
                let closing = f64::from(obs[obs.len() - 2]);
                assert!(
                    (-CLOSING_SLACK..=1.0 + CLOSING_SLACK).contains(&closing),
                    "closing {closing} in a scripted pick"
                );
                let action = policy.act(&obs, 1, true).expect("act");
                let step = env.step(&action);
                obs = step.obs;
                if step.terminated || step.truncated {
                    assert!(
                        b.observation.contains(&obs),
                        "last observation {obs:?} outside"
                    );
                    phases.push(env.episode().phase);
                    break;
                }
            }
        }
        crate::task::bounds::tests::random_pushes(&mut env, random_steps, 9, |_, obs| {
            assert!(b.observation.contains(obs), "observation {obs:?} outside");
        });
        phases
    }

    #[test]
    fn scripted_picks_and_random_actions_stay_inside_the_bounds() {
        let mut cfg = Config::default();
        cfg.task.kind = TaskKind::Grasp;
        let phases = check(&cfg, 2, 300);
        // The picks went past the close (a lifted brick is in the observed range).
        assert!(
            phases.iter().any(|p| *p >= Phase::Lift),
            "phases {phases:?}"
        );
        cfg.task.observation = ObservationMode::Study;
        check(&cfg, 1, 150);
    }
}
