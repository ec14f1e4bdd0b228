//! What the program asks of a task, beyond stepping it ([`Env`]): its part of each
//! episode's outcome record, what it draws, what its sensor saw. `train`, `eval`,
//! `render`, `experiment`, `bench` and the Python envs ask a task only through this
//! trait and the factory ([`super::env_factory`], [`super::reference_policy`],
//! [`super::policy_for`]), so a new task plugs in without a branch in any of them.

use super::{Perceived, Target, TaskOutcome};
use crate::env::Env;
use crate::trajectory::{BodyVisual, Frame};

/// What a task's world shows the renderer: the bodies it draws and their poses at a step.
/// Each task implements it in its `record.rs`; the defaults draw nothing (the point task,
/// a test's wrapper).
pub trait Drawn {
    /// Geometry of every body the renderer draws (empty: nothing to draw).
    fn visual_bodies(&self) -> Vec<BodyVisual> {
        Vec::new()
    }
    /// The current state as a frame, bodies in [`Drawn::visual_bodies`] order.
    fn frame(&self, _collision: bool) -> Frame {
        Frame::default()
    }
}

/// A task's world. Every method has a default, for worlds that have no brick to draw
/// or report on (the point task, a test's wrapper).
pub trait Task: Env + Drawn {
    /// The task's own fields of the current episode's outcome record (final once the
    /// episode has ended): the phase a pick reached, its lift and slip, ...
    fn outcome(&self) -> TaskOutcome {
        TaskOutcome::default()
    }
    /// What the depth camera found at the start of this episode (`None` without one).
    fn perceived(&self) -> Option<&Perceived> {
        None
    }
    /// The episode's brick and the true pose its first phase aims the tool at.
    fn target(&self) -> Option<&Target> {
        None
    }
    /// Half extents of the brick, m.
    fn brick_half_extents_m(&self) -> Option<[f64; 3]> {
        None
    }
    /// Bounds of the observation and goals (the Python envs' spaces).
    fn space_bounds(&self) -> Option<super::bounds::SpaceBounds> {
        None
    }
    /// The episode length limit, control steps.
    fn max_steps(&self) -> usize;
}
