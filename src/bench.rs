//! Measured figures for `brickgrasp bench` and the criterion benches: physics cost per
//! step, environment throughput, and the machine they ran on. Medians of repeats.

use crate::config::Config;
use crate::env::{Env, VecEnv};
use crate::error::Result;
use crate::robot::Robot;
use crate::sim::World;
use crate::task::ReachEnv;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// Where a figure was measured.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    pub cpu: String,
    pub logical_cores: usize,
    pub os: String,
}

impl Machine {
    pub fn detect() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|s| s.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        Machine {
            cpu,
            logical_cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            os: std::env::consts::OS.to_string(),
        }
    }
}

pub use crate::distribution::median;

/// What loading the configured robot costs and gives.
#[derive(Clone, Debug, Serialize)]
pub struct RobotFigures {
    /// The URDF's robot name.
    pub name: String,
    /// Arm joints (root to TCP).
    pub dof: usize,
    /// Rigid bodies (links merged through fixed joints).
    pub bodies: usize,
    /// Collision shapes over all bodies (a collision mesh counts its convex pieces).
    pub colliders: usize,
    /// Vertices of the convex mesh colliders.
    pub collider_vertices: usize,
    /// Triangles of the visual meshes.
    pub visual_triangles: usize,
    /// Median milliseconds to read the URDF, its meshes and build the colliders.
    pub load_ms: f64,
}

/// Load the configured robot `repeats` times (each from scratch: files read, hulls or
/// decompositions built) and count what it is made of.
pub fn robot_load(cfg: &Config, repeats: usize) -> Result<RobotFigures> {
    let start = Instant::now();
    let robot = Robot::from_config(&cfg.robot)?;
    let mut times = vec![start.elapsed().as_secs_f64() * 1e3];
    for _ in 1..repeats {
        let start = Instant::now();
        Robot::from_config(&cfg.robot)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let mesh_sizes = |shapes: &[crate::robot::LinkShape]| -> (usize, usize) {
        shapes.iter().fold((0, 0), |(v, t), s| match &s.geometry {
            crate::trajectory::Geometry::Mesh { mesh } => {
                (v + mesh.vertices.len(), t + mesh.triangles.len())
            }
            _ => (v, t),
        })
    };
    Ok(RobotFigures {
        name: robot.name.clone(),
        dof: robot.dof(),
        bodies: robot.bodies.len(),
        colliders: robot.bodies.iter().map(|b| b.shapes.len()).sum(),
        collider_vertices: robot.bodies.iter().map(|b| mesh_sizes(&b.shapes).0).sum(),
        visual_triangles: robot.bodies.iter().map(|b| mesh_sizes(&b.visuals).1).sum(),
        load_ms: median(&mut times),
    })
}

/// Physics cost of one world.
#[derive(Clone, Debug, Serialize)]
pub struct PhysicsFigures {
    pub dt_s: f32,
    pub solver_iterations: usize,
    /// Median microseconds per physics step with the arm moving.
    pub us_per_physics_step: f64,
    /// Worst absolute joint tracking error over the measured motion, deg.
    pub max_tracking_error_deg: f64,
    /// Median absolute tracking error, deg.
    pub median_tracking_error_deg: f64,
}

/// The world the physics figures time (also `cargo bench --bench physics`): the arm at the
/// task's initial angles and the task's brick out of its way at (1.5, 1.0, 0.3) m.
pub fn sweep_world(robot: &Robot, cfg: &Config) -> Result<World> {
    let brick = nalgebra::Isometry3::translation(1.5, 1.0, 0.3);
    let half = cfg.task.brick_half_extents_m().map(|h| h as f32);
    World::new(
        robot,
        &cfg.sim,
        &cfg.task.initial_joints_rad(),
        &brick,
        half,
        None,
    )
}

/// The motor targets of physics step `k` of the sweep, from those of step `k - 1`: every
/// joint at 20 deg/s (at 240 Hz), reversing each second, a +-20 deg sweep clear of contacts.
pub fn sweep_targets(target: &mut [f64], limits: &[(f64, f64)], k: usize) {
    let dir = if (k / 240).is_multiple_of(2) {
        1.0
    } else {
        -1.0
    };
    for (t, (lo, hi)) in target.iter_mut().zip(limits) {
        *t = (*t + dir * (1.0f64 / 12.0).to_radians()).clamp(*lo, *hi);
    }
}

/// Time physics steps of one world while the arm sweeps through a motion; also measure
/// how far the measured angles lag the motor targets.
pub fn physics(cfg: &Config, steps: usize, repeats: usize) -> Result<PhysicsFigures> {
    let robot = Robot::from_config(&cfg.robot)?;
    let limits = robot.arm_limits();
    let mut times = Vec::with_capacity(repeats);
    let mut errors = Vec::new();
    for _ in 0..repeats.max(1) {
        let mut world = sweep_world(&robot, cfg)?;
        let mut target = cfg.task.initial_joints_rad();
        let start = Instant::now();
        for k in 0..steps {
            sweep_targets(&mut target, &limits, k);
            world.step(&target, 1);
            if k % 12 == 11 {
                let q = world.joint_angles();
                errors.extend(
                    q.iter()
                        .zip(&target)
                        .map(|(a, b)| (a - b).abs().to_degrees()),
                );
            }
        }
        times.push(start.elapsed().as_secs_f64() * 1e6 / steps as f64);
    }
    let max_err = errors.iter().copied().fold(0.0, f64::max);
    Ok(PhysicsFigures {
        dt_s: cfg.sim.dt,
        solver_iterations: cfg.sim.solver_iterations,
        us_per_physics_step: median(&mut times),
        max_tracking_error_deg: max_err,
        median_tracking_error_deg: median(&mut errors),
    })
}

/// Throughput of a VecEnv of the reach task.
#[derive(Clone, Debug, Serialize)]
pub struct EnvFigures {
    pub worlds: usize,
    pub threads: usize,
    /// Median environment (control) steps per second, summed over worlds.
    pub env_steps_per_s: f64,
    pub physics_steps_per_control_step: usize,
}

/// Step `worlds` reach envs with pseudo-random actions for `steps` control steps.
pub fn env_throughput(
    cfg: &Config,
    worlds: usize,
    threads: usize,
    steps: usize,
    repeats: usize,
) -> Result<EnvFigures> {
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let mut rates = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let envs = (0..worlds)
            .map(|i| {
                ReachEnv::new(
                    robot.clone(),
                    cfg,
                    crate::seed::derive(cfg.seed, crate::seed::stream::WORLD, i as u64),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let act_dim = envs[0].act_dim();
        let mut v = VecEnv::new(envs, threads)?;
        v.reset();
        let start = Instant::now();
        for k in 0..steps {
            let actions: Vec<f32> = (0..worlds * act_dim)
                .map(|j| (((k * 31 + j * 17) % 97) as f32 / 48.5 - 1.0) * 0.5)
                .collect();
            v.step(&actions)?;
        }
        rates.push((steps * worlds) as f64 / start.elapsed().as_secs_f64());
    }
    Ok(EnvFigures {
        worlds,
        threads: if threads == 0 {
            rayon::current_num_threads()
        } else {
            threads
        },
        env_steps_per_s: median(&mut rates),
        physics_steps_per_control_step: cfg.substeps(),
    })
}

/// Physics cost of the grasp task's world against the reach world's, on the same motion.
#[derive(Clone, Debug, Serialize)]
pub struct GraspPhysicsFigures {
    pub dt_s: f32,
    pub solver_iterations: usize,
    /// Held-out episode whose scripted pick was replayed.
    pub episode: usize,
    /// Physics steps replayed per repeat.
    pub physics_steps: usize,
    /// Median microseconds per physics step: the reach world (fixed brick, no support)
    /// driven through the pick's joint targets.
    pub reach_world_us: f64,
    /// The same for the grasp world (dynamic brick, support, gripping fingers).
    pub grasp_world_us: f64,
    /// The grasp world over the steps with the fingers closed (close, lift, hold).
    pub grasp_world_gripping_us: f64,
}

/// Replay a recorded motion (each control step's motor targets and gripper command) in
/// `world`, the gripper commands too where `gripper`; the microseconds per physics step.
fn replay_us(
    world: &mut World,
    script: &[(Vec<f64>, crate::sim::GripperCommand)],
    substeps: usize,
    gripper: bool,
) -> f64 {
    let start = Instant::now();
    for (targets, command) in script {
        if gripper {
            world.set_gripper(*command);
        }
        world.step(targets, substeps);
    }
    start.elapsed().as_secs_f64() * 1e6 / (script.len() * substeps).max(1) as f64
}

/// Replay one scripted pick (the first of held-out episodes 0..10 that completes the hold)
/// in a reach world and in a grasp world built at the same brick pose, with the same dt
/// and solver iterations, and time every physics step.
pub fn grasp_physics(cfg: &Config, repeats: usize) -> Result<GraspPhysicsFigures> {
    use crate::sim::GripperCommand;
    use crate::task::grasp::{GraspEnv, GraspPolicy, Phase};
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let half = cfg.task.brick_half_extents_m().map(|h| h as f32);
    let substeps = cfg.substeps();
    // The motion: each control step's motor targets and gripper command.
    let mut script = Vec::new();
    let mut chosen = None;
    for k in 0..10 {
        let mut env = GraspEnv::new(
            robot.clone(),
            cfg,
            crate::seed::episode_seed(cfg.train.eval_seed, k),
        )?;
        let mut policy = GraspPolicy::new(robot.clone(), cfg, None);
        let mut obs = env.reset();
        let q0 = env.world().joint_angles();
        let brick = env.target().brick;
        let mut steps = Vec::new();
        loop {
            let action = crate::policy::Policy::act(&mut policy, &obs, 1, true)?;
            let step = env.step(&action);
            steps.push((
                env.world().joint_targets().to_vec(),
                env.world().gripper_command(),
            ));
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        if env.episode().phase == Phase::Done {
            script = steps;
            chosen = Some((k, q0, brick));
            break;
        }
    }
    let Some((episode, q0, brick)) = chosen else {
        return Err(crate::Error::Unreachable(
            "no scripted pick of held-out episodes 0..10 completed its hold".into(),
        ));
    };
    let (mut reach, mut grasp, mut gripping) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let mut world = World::new(&robot, &cfg.sim, &q0, &brick, half, None)?;
        reach.push(replay_us(&mut world, &script, substeps, false));

        let mut world = World::new(&robot, &cfg.sim, &q0, &brick, half, Some(&cfg.grasp))?;
        let (mut closed_s, mut closed_n) = (0.0, 0usize);
        let start = Instant::now();
        for (targets, command) in &script {
            world.set_gripper(*command);
            let t = Instant::now();
            world.step(targets, substeps);
            if *command == GripperCommand::Close {
                closed_s += t.elapsed().as_secs_f64();
                closed_n += substeps;
            }
        }
        grasp.push(start.elapsed().as_secs_f64() * 1e6 / (script.len() * substeps) as f64);
        gripping.push(closed_s * 1e6 / closed_n.max(1) as f64);
    }
    Ok(GraspPhysicsFigures {
        dt_s: cfg.sim.dt,
        solver_iterations: cfg.sim.solver_iterations,
        episode,
        physics_steps: script.len() * substeps,
        reach_world_us: median(&mut reach),
        grasp_world_us: median(&mut grasp),
        grasp_world_gripping_us: median(&mut gripping),
    })
}

/// Timings of the lay's world with its wall full but for the slot laid, against the
/// reach world over the same motion.
#[derive(Clone, Debug, Serialize)]
pub struct LayPhysicsFigures {
    pub dt_s: f32,
    pub solver_iterations: usize,
    /// Held-out episode whose scripted lay was replayed.
    pub episode: usize,
    /// Bricks already in the wall (every slot but the one laid).
    pub laid_bricks: usize,
    /// Physics steps replayed per repeat.
    pub physics_steps: usize,
    /// Median microseconds per physics step: the reach world (fixed brick, no support, no
    /// wall) driven through the lay's joint targets.
    pub reach_world_us: f64,
    /// The same for the lay world (the grasp world with the footing and the laid,
    /// dynamic bricks on their mortar beds, the fingers gripping the carried brick).
    pub lay_world_us: f64,
}

/// Replay one scripted lay of the last slot, the wall full but for it (the first of
/// held-out episodes 0..10 that lays its brick), in a reach world and in the lay's world
/// built as the episode was, with the same dt and solver iterations; time every step.
pub fn lay_physics(cfg: &Config, repeats: usize) -> Result<LayPhysicsFigures> {
    use crate::task::lay::{LayEnv, LayPolicy, WallLayout};
    let mut cfg = cfg.clone();
    cfg.task.kind = crate::config::TaskKind::Lay;
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let half = cfg.task.brick_half_extents_m().map(|h| h as f32);
    let substeps = cfg.substeps();
    let layout = WallLayout::new(&cfg.lay, cfg.task.brick_size_mm);
    let full: Vec<_> = layout
        .slots
        .iter()
        .take(layout.slots.len().saturating_sub(1))
        .map(|s| s.pose)
        .collect();
    // The lay's world at the start of episode `k`, as the whole-wall run builds it.
    let start = |k: usize| -> Result<(LayEnv, Vec<f32>)> {
        let mut env = LayEnv::new(
            robot.clone(),
            &cfg,
            crate::seed::episode_seed(cfg.train.eval_seed, k),
        )?;
        env.set_next_wall(full.clone());
        let obs = env.reset();
        Ok((env, obs))
    };
    let mut chosen = None;
    for k in 0..10 {
        let (mut env, mut obs) = start(k)?;
        let mut policy = LayPolicy::new(robot.clone(), &cfg);
        let q0 = env.grasp().world().joint_angles();
        let brick = env.grasp().target().brick;
        let mut script = Vec::new();
        loop {
            let action = crate::policy::Policy::act(&mut policy, &obs, 1, true)?;
            let step = env.step(&action);
            let world = env.grasp().world();
            script.push((world.joint_targets().to_vec(), world.gripper_command()));
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        if env.episode().success {
            chosen = Some((k, q0, brick, script));
            break;
        }
    }
    let Some((episode, q0, brick, script)) = chosen else {
        return Err(crate::Error::Unreachable(
            "no scripted lay of held-out episodes 0..10 laid the wall's last brick".into(),
        ));
    };
    let (mut reach, mut lay) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let mut world = World::new(&robot, &cfg.sim, &q0, &brick, half, None)?;
        reach.push(replay_us(&mut world, &script, substeps, false));

        let (mut env, _) = start(episode)?;
        lay.push(replay_us(env.world_mut(), &script, substeps, true));
    }
    Ok(LayPhysicsFigures {
        dt_s: cfg.sim.dt,
        solver_iterations: cfg.sim.solver_iterations,
        episode,
        laid_bricks: full.len(),
        physics_steps: script.len() * substeps,
        reach_world_us: median(&mut reach),
        lay_world_us: median(&mut lay),
    })
}

/// Whether a larger value of a figure is better (a rate) or worse (a time), read from
/// its name; `None` for a count or a setting.
fn larger_is_better(name: &str) -> Option<bool> {
    let leaf = name.rsplit('.').next().unwrap_or(name);
    let parts: Vec<&str> = leaf.split('_').collect();
    let has = |words: &[&str]| parts.iter().any(|p| words.contains(p));
    if leaf == "dt_s" {
        // The physics step, a setting.
        None
    } else if leaf.ends_with("per_s") || has(&["fps", "sps"]) {
        Some(true)
    } else if has(&["us", "ms", "s"]) {
        Some(false)
    } else {
        None
    }
}

/// One figure of a new `bench --json` beside the same figure of an earlier one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Where the figure sits in the JSON, e.g. `physics.us_per_physics_step` or
    /// `env.1.env_steps_per_s` (arrays by index).
    pub figure: String,
    pub old: f64,
    pub new: f64,
    /// `new / old`.
    pub ratio: f64,
    /// How many times faster the new figure is (above 1) or slower (below 1): the ratio
    /// for a rate, its inverse for a time; `None` for a count or a setting.
    pub speedup: Option<f64>,
}

/// Every timed figure (a rate or a time, by its name: see [`Comparison::speedup`])
/// present as a number in both `old` and `new`, in the order of `new`'s keys.
pub fn compare(old: &serde_json::Value, new: &serde_json::Value) -> Vec<Comparison> {
    fn walk(
        prefix: &str,
        old: &serde_json::Value,
        new: &serde_json::Value,
        out: &mut Vec<Comparison>,
    ) {
        use serde_json::Value;
        let key = |k: &str| {
            if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            }
        };
        match (old, new) {
            (Value::Object(a), Value::Object(b)) => {
                for (k, vb) in b {
                    if let Some(va) = a.get(k) {
                        walk(&key(k), va, vb, out);
                    }
                }
            }
            (Value::Array(a), Value::Array(b)) => {
                for (i, (va, vb)) in a.iter().zip(b).enumerate() {
                    walk(&key(&i.to_string()), va, vb, out);
                }
            }
            (Value::Number(a), Value::Number(b)) => {
                let (Some(a), Some(b)) = (a.as_f64(), b.as_f64()) else {
                    return;
                };
                let Some(larger_better) = larger_is_better(prefix) else {
                    return;
                };
                if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
                    return;
                }
                let ratio = b / a;
                out.push(Comparison {
                    figure: prefix.to_string(),
                    old: a,
                    new: b,
                    ratio,
                    speedup: Some(if larger_better { ratio } else { 1.0 / ratio }),
                });
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", old, new, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_told_apart_by_name() {
        assert_eq!(larger_is_better("physics.us_per_physics_step"), Some(false));
        assert_eq!(larger_is_better("env.0.env_steps_per_s"), Some(true));
        assert_eq!(larger_is_better("render.render_fps_640x480"), Some(true));
        assert_eq!(
            larger_is_better("render.stages_640x480.shadow_ms"),
            Some(false)
        );
        assert_eq!(larger_is_better("render.episode_s"), Some(false));
        assert_eq!(
            larger_is_better("grasp_physics.reach_world_us"),
            Some(false)
        );
        assert_eq!(larger_is_better("env.0.worlds"), None);
        assert_eq!(larger_is_better("robot.load_ms"), Some(false));
        assert_eq!(larger_is_better("render.clip_10s_frames"), None);
        assert_eq!(larger_is_better("physics.dt_s"), None);
        assert_eq!(
            larger_is_better("env.0.physics_steps_per_control_step"),
            None
        );
        assert_eq!(larger_is_better("update.ms_per_update"), Some(false));
    }

    #[test]
    fn comparison_pairs_figures_and_turns_times_into_speedups() {
        let old = serde_json::json!({
            "physics": {"us_per_physics_step": 40.0, "solver_iterations": 2},
            "env": [{"worlds": 1, "env_steps_per_s": 1000.0}, {"worlds": 8, "env_steps_per_s": 2000.0}],
            "render": null,
            "only_old": {"x_ms": 1.0},
        });
        let new = serde_json::json!({
            "physics": {"us_per_physics_step": 20.0, "solver_iterations": 2},
            "env": [{"worlds": 1, "env_steps_per_s": 1500.0}],
            "render": {"render_fps_640x480": 100.0},
        });
        let c = compare(&old, &new);
        let mut names: Vec<&str> = c.iter().map(|c| c.figure.as_str()).collect();
        names.sort_unstable();
        assert_eq!(
            names,
            ["env.0.env_steps_per_s", "physics.us_per_physics_step"]
        );
        let row = |name: &str| c.iter().find(|c| c.figure == name).expect(name);
        assert!((row("physics.us_per_physics_step").ratio - 0.5).abs() < 1e-12);
        assert_eq!(row("physics.us_per_physics_step").speedup, Some(2.0));
        assert_eq!(row("env.0.env_steps_per_s").speedup, Some(1.5));
    }
}
