//! Record an episode of the reach task as a [`Trajectory`] for the renderer.

use super::ReachEnv;
use crate::config::Config;
use crate::env::Env;
use crate::error::Result;
use crate::policy::Policy;
use crate::trajectory::{BodyKind, BodyVisual, Frame, Geometry, Pose, Trajectory, VisualShape};

/// Brick colour (linear RGB): fired clay.
const BRICK_COLOR: [f32; 3] = [0.55, 0.16, 0.08];

/// The brick as a body of `size_mm`, its box placed at `local` in the body frame (the
/// task's brick frame is its base corner; a body posed at the centre passes identity).
pub fn brick_visual(size_mm: [f64; 3], local: Pose) -> BodyVisual {
    let half = size_mm.map(|s| (s / 2000.0) as f32);
    BodyVisual {
        name: "brick".into(),
        kind: BodyKind::Brick,
        shapes: vec![VisualShape {
            local,
            geometry: Geometry::Box { half_extents: half },
            color: BRICK_COLOR,
        }],
    }
}

impl ReachEnv {
    /// Geometry of every body this env draws: the robot's, then the brick.
    pub fn visual_bodies(&self) -> Vec<BodyVisual> {
        let mut bodies = self.robot.visual_bodies();
        // The brick frame is its base corner: the box sits half its size away.
        let local = Pose {
            translation: self.cfg.task.brick_half_extents_m().map(|v| v as f32),
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        bodies.push(brick_visual(self.cfg.task.brick_size_mm, local));
        bodies
    }

    /// The current state as a frame (bodies in [`ReachEnv::visual_bodies`] order).
    pub fn frame(&self, collision: bool) -> Frame {
        let mut body_poses: Vec<Pose> = self
            .world
            .body_poses()
            .iter()
            .map(Pose::from_isometry)
            .collect();
        body_poses.push(Pose::from_isometry(&self.world.brick_pose()));
        let (d, theta) = self.errors();
        let d_mm = d * 1000.0;
        let deg = theta.to_degrees();
        Frame {
            step: self.steps,
            body_poses,
            target: Pose::from_isometry(&self.target.grasp),
            tcp: Pose::from_isometry(&self.tcp_pose()),
            distance_mm: d_mm as f32,
            rotation_deg: deg as f32,
            success: d_mm < self.cfg.task.success_distance_mm
                && deg < self.cfg.task.success_rotation_deg,
            collision,
            note: String::new(),
        }
    }
}

/// Run held-out evaluation episode `episode` (same target as `eval`'s episode of that
/// index) with `policy`, deterministically, recording every control step.
pub fn record_episode(
    cfg: &Config,
    policy: &mut dyn Policy,
    eval_seed: u64,
    episode: usize,
) -> Result<Trajectory> {
    // Only the reach task has frames to draw; other kinds fail here by name.
    let make = super::env_factory(cfg)?;
    let mut env = make(crate::eval::episode_seed(eval_seed, episode))?.reach()?;
    let frames = record_frames(&mut env, policy, ReachEnv::frame)?;
    Ok(Trajectory {
        frame_dt: cfg.task.control_period_s as f32,
        bodies: env.visual_bodies(),
        frames,
    })
}

/// One episode of `env` under `policy` (deterministic), from its reset to its end: the
/// frame after the reset and after every control step (`frame(env, collision)`).
pub fn record_frames<E: Env>(
    env: &mut E,
    policy: &mut dyn Policy,
    frame: impl Fn(&E, bool) -> Frame,
) -> Result<Vec<Frame>> {
    let mut obs = env.reset();
    let mut frames = vec![frame(env, false)];
    loop {
        let action = policy.act(&obs, 1, true)?;
        let step = env.step(&action);
        frames.push(frame(env, step.info.collision));
        obs = step.obs;
        if step.terminated || step.truncated {
            return Ok(frames);
        }
    }
}
