//! Record an episode of the reach task as a [`Trajectory`] for the renderer.

use super::{Drawn, ReachEnv, Task};
use crate::config::Config;
use crate::error::{Error, Result};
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

impl Drawn for ReachEnv {
    /// Geometry of every body this env draws: the robot's, then the brick.
    fn visual_bodies(&self) -> Vec<BodyVisual> {
        let mut bodies = self.robot().visual_bodies();
        // The brick frame is its base corner: the box sits half its size away.
        let local = Pose {
            translation: self.config().task.brick_half_extents_m().map(|v| v as f32),
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        bodies.push(brick_visual(self.config().task.brick_size_mm, local));
        bodies
    }

    /// The current state as a frame (bodies in [`ReachEnv::visual_bodies`] order).
    fn frame(&self, collision: bool) -> Frame {
        let mut body_poses: Vec<Pose> = self
            .world()
            .body_poses()
            .iter()
            .map(Pose::from_isometry)
            .collect();
        body_poses.push(Pose::from_isometry(&self.world().brick_pose()));
        let (d, theta) = self.errors();
        let d_mm = d * 1000.0;
        let deg = theta.to_degrees();
        Frame {
            step: self.steps(),
            body_poses,
            target: Pose::from_isometry(&self.target().grasp),
            tcp: Pose::from_isometry(&self.tcp_pose()),
            distance_mm: d_mm as f32,
            rotation_deg: deg as f32,
            success: d_mm < self.config().task.success_distance_mm
                && deg < self.config().task.success_rotation_deg,
            collision,
            note: String::new(),
        }
    }
}

/// Run held-out evaluation episode `episode` of `cfg`'s task (the brick pose of `eval`'s
/// episode of that index, seen as the task sees it: through the depth camera with
/// `perception.source = "depth"`) with `policy`, deterministically, recording every
/// control step.
pub fn record_episode(
    cfg: &Config,
    policy: &mut dyn Policy,
    eval_seed: u64,
    episode: usize,
) -> Result<Trajectory> {
    let make = super::env_factory(cfg)?;
    let mut env = make(crate::seed::episode_seed(eval_seed, episode))?;
    let bodies = env.visual_bodies();
    if bodies.is_empty() {
        return Err(Error::config(
            "task.kind",
            format!("the {} task has nothing to draw", cfg.task.kind.name()),
        ));
    }
    let frames = record_frames(&mut env, policy)?;
    Ok(Trajectory {
        frame_dt: cfg.task.control_period_s as f32,
        bodies,
        frames,
    })
}

/// One episode of `env` under `policy` (deterministic), from its reset to its end: the
/// frame after the reset and after every control step.
pub fn record_frames<E: Task>(env: &mut E, policy: &mut dyn Policy) -> Result<Vec<Frame>> {
    let mut obs = env.reset();
    let mut frames = vec![env.frame(false)];
    loop {
        let action = policy.act(&obs, 1, true)?;
        let step = env.step(&action);
        frames.push(env.frame(step.info.collision));
        obs = step.obs;
        if step.terminated || step.truncated {
            return Ok(frames);
        }
    }
}
