//! The whole wall: every slot laid in order, brick by brick, each from a new source pose,
//! the wall carried over between bricks as the poses the bricks came to rest at; and the
//! wall's figures (each brick's error, level, plumb, bricks per simulated hour).

use super::{placement_error, LayEnv, LayEpisode};
use crate::config::Config;
use crate::env::Env;
use crate::error::Result;
use crate::policy::Policy;
use crate::robot::Robot;
use crate::task::Drawn;
use crate::trajectory::{Frame, Trajectory};
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One brick of the wall as laid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallBrick {
    pub slot: usize,
    pub course: usize,
    /// The episode's own record (its placement is right after its settle).
    pub episode: LayEpisode,
    /// Its final error from its slot, once the whole wall stands, mm and deg.
    pub final_mm: f64,
    pub final_deg: f64,
}

/// The whole wall's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallReport {
    pub bricks: Vec<WallBrick>,
    /// Bricks laid successfully.
    pub laid_ok: usize,
    /// Level: the largest spread of the bricks' top-face centre heights within a course,
    /// mm (0 = every course dead level).
    pub level_mm: f64,
    /// Plumb: the spread of the bricks' face (centre) offsets across the wall's
    /// thickness over the whole wall, mm (0 = a plane face).
    pub plumb_mm: f64,
    /// Simulated time of all the bricks' episodes, s.
    pub simulated_s: f64,
    /// Bricks laid per simulated hour (Hadrian X: 174-300 blocks an hour).
    pub bricks_per_hour: f64,
}

impl WallReport {
    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "wall: {} of {} bricks laid within tolerance; level {:.2} mm, plumb {:.2} mm; {:.0} s simulated, {:.0} bricks per simulated hour\n  slot course  phase    placed mm  deg   final mm  deg   wall moved mm",
            self.laid_ok,
            self.bricks.len(),
            self.level_mm,
            self.plumb_mm,
            self.simulated_s,
            self.bricks_per_hour
        );
        for b in &self.bricks {
            s += &format!(
                "\n  {:4} {:6}  {:8} {:9.2} {:5.2} {:9.2} {:5.2} {:10.3}",
                b.slot,
                b.course,
                b.episode.phase.name(),
                b.episode.placement_mm,
                b.episode.placement_deg,
                b.final_mm,
                b.final_deg,
                b.episode.wall_disturbance_mm
            );
        }
        s
    }
}

/// Run one episode of `env` from its reset under `policy` (deterministic); `frame`, when
/// given, sees the state after the reset and after every step.
pub fn run_episode(
    env: &mut LayEnv,
    policy: &mut dyn Policy,
    mut frame: Option<&mut (dyn FnMut(Frame) + '_)>,
) -> Result<LayEpisode> {
    let mut obs = env.reset();
    if let Some(f) = frame.as_mut() {
        f(env.frame(false));
    }
    loop {
        let action = policy.act(&obs, 1, true)?;
        let step = env.step(&action);
        if let Some(f) = frame.as_mut() {
            f(env.frame(step.info.collision));
        }
        obs = step.obs;
        if step.terminated || step.truncated {
            return Ok(*env.episode());
        }
    }
}

/// Lay the whole wall of `cfg` with `policy`: slot `i` from the source pose of held-out
/// episode `i` of `eval_seed`, on the wall as the bricks before it came to rest (a brick
/// that failed is left where it lies). `frame` sees every step of every brick, with the
/// brick's index.
pub fn lay_wall(
    cfg: &Config,
    policy: &mut dyn Policy,
    eval_seed: u64,
    mut frame: Option<&mut (dyn FnMut(usize, Frame) + '_)>,
) -> Result<WallReport> {
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let mut laid: Vec<Isometry3<f64>> = Vec::new();
    let mut bricks = Vec::new();
    let mut simulated_s = 0.0;
    let mut layout = None;
    let size = super::WallLayout::new(&cfg.lay, cfg.task.brick_size_mm)
        .slots
        .len();
    for i in 0..size {
        let mut env = LayEnv::new(robot.clone(), cfg, crate::seed::episode_seed(eval_seed, i))?;
        env.set_next_wall(laid.clone());
        let episode = match frame.as_deref_mut() {
            Some(f) => run_episode(&mut env, policy, Some(&mut |fr: Frame| f(i, fr)))?,
            None => run_episode(&mut env, policy, None)?,
        };
        simulated_s += episode.steps as f64 * cfg.task.control_period_s;
        let mut now = env.grasp().world().laid_brick_poses();
        now.push(env.grasp().world().brick_pose());
        laid = now;
        bricks.push(WallBrick {
            slot: i,
            course: env.slot().course,
            episode,
            final_mm: 0.0,
            final_deg: 0.0,
        });
        layout = Some(env.layout().clone());
    }
    let Some(layout) = layout else {
        return Ok(WallReport {
            bricks,
            laid_ok: 0,
            level_mm: 0.0,
            plumb_mm: 0.0,
            simulated_s,
            bricks_per_hour: 0.0,
        });
    };
    let half = layout.brick_half_extents;
    let inverse = layout.frame.inverse();
    let mut heights: Vec<Vec<f64>> = vec![Vec::new(); cfg.lay.courses];
    let mut faces = Vec::new();
    for (b, pose) in bricks.iter_mut().zip(&laid) {
        let slot = &layout.slots[b.slot];
        let (d, theta) = placement_error(pose, &slot.pose, &half);
        b.final_mm = d * 1000.0;
        b.final_deg = theta.to_degrees();
        // In the wall's frame: the centre's height and its offset across the wall.
        let c = inverse * nalgebra::Point3::from(layout.centre(pose));
        if let Some(h) = heights.get_mut(b.course) {
            h.push(c.z + half.z);
        }
        faces.push(c.y);
    }
    let spread = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let level_mm = heights
        .iter()
        .filter(|h| !h.is_empty())
        .map(|h| spread(h) * 1000.0)
        .fold(0.0, f64::max);
    let plumb_mm = if faces.is_empty() {
        0.0
    } else {
        spread(&faces) * 1000.0
    };
    Ok(WallReport {
        laid_ok: bricks.iter().filter(|b| b.episode.success).count(),
        bricks_per_hour: if simulated_s > 0.0 {
            bricks.len() as f64 * 3600.0 / simulated_s
        } else {
            0.0
        },
        bricks,
        level_mm,
        plumb_mm,
        simulated_s,
    })
}

/// The whole wall of [`lay_wall`] as one trajectory for the renderer, with its figures:
/// every `speedup`-th control step of every brick, played a control period apart (the
/// clip runs `speedup` times faster than the arm), and the last step of each brick, so
/// every brick's result is seen and the clip ends on the finished wall.
pub fn record_wall(
    cfg: &Config,
    policy: &mut dyn Policy,
    eval_seed: u64,
    speedup: usize,
) -> Result<(Trajectory, WallReport)> {
    let speedup = speedup.max(1);
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    // Every brick's env draws the same bodies (the layout is the config's).
    let bodies = LayEnv::new(robot, cfg, crate::seed::episode_seed(eval_seed, 0))?.visual_bodies();
    let mut frames: Vec<Frame> = Vec::new();
    // The latest frame not drawn, and (brick, frames seen of it).
    let mut pending: Option<Frame> = None;
    let mut at = (usize::MAX, 0usize);
    let report = {
        let mut keep = |brick: usize, frame: Frame| {
            if brick != at.0 {
                frames.extend(pending.take());
                at = (brick, 0);
            }
            if at.1.is_multiple_of(speedup) {
                frames.push(frame);
                pending = None;
            } else {
                pending = Some(frame);
            }
            at.1 += 1;
        };
        lay_wall(cfg, policy, eval_seed, Some(&mut keep))?
    };
    frames.extend(pending);
    Ok((
        Trajectory {
            frame_dt: cfg.task.control_period_s as f32,
            bodies,
            frames,
        },
        report,
    ))
}
