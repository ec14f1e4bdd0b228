//! Which of a task's sampled bricks the arm can reach at all: for each of N targets drawn
//! from the config's ranges, the reach's target or, for the pick (and the lay), its
//! pre-grasp pose (the farthest the tool stands from the brick, and where the scripted
//! pick's misses on a short arm are) is solved by the IK
//! from the home pose, then, where that fails, from up to `--tries` seeds drawn uniformly
//! over the joint ranges. A pose no seed solves is out of the arm's workspace (with its
//! tool and joint limits), not a failure of the controller. The table bins the targets by
//! the brick's azimuth and altitude, where a short arm with a long tool runs out first.
//!
//! ```sh
//! cargo run --release --example reachability -- --config assets/configs/iiwa-2fgp20.toml
//! ```
//!
//! `--ready-over x,y,z [--from deg,...]` instead prints a ready pose for
//! `task.initial_joints_deg`: the angles that put the TCP at that point (m) pointing down.
//! A home over the work, rather than an arm's zero pose, keeps the joint-space moves of the
//! scripted reference short and clear of the arm itself.

use brickgrasp::config::{Config, TaskKind};
use brickgrasp::robot::Robot;
use brickgrasp::task::grasp::GraspEnv;
use brickgrasp::task::{IkPolicy, Target};
use clap::Parser;
use rand::{Rng as _, SeedableRng};
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
struct Args {
    /// TOML config (the robot, its gripper and the task's ranges).
    #[arg(long)]
    config: PathBuf,
    /// Targets to draw.
    #[arg(long, default_value_t = 200)]
    targets: usize,
    /// Seed of the targets (drawn in order from one generator, not `eval`'s episodes).
    #[arg(long, default_value_t = 20240601)]
    seed: u64,
    /// Random IK seeds per pose before it is called unreachable.
    #[arg(long, default_value_t = 3000)]
    tries: usize,
    /// Width of an azimuth / altitude bin, degrees.
    #[arg(long, default_value_t = 15.0)]
    bin_deg: f64,
    /// Instead: print a ready pose, the joint angles (deg) that put the TCP at this point
    /// (x,y,z, m) pointing straight down, for `task.initial_joints_deg`.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    ready_over: Option<Vec<f64>>,
    /// With --ready-over: the joint angles (deg) to solve from (default: the config's
    /// `task.initial_joints_deg`).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    from: Option<Vec<f64>>,
}

/// The angles (deg, to 0.1) that put the TCP at `p` pointing down, solved from `from_deg`.
fn ready_pose(ik: &IkPolicy, p: &[f64], from_deg: &[f64]) -> anyhow::Result<Vec<f64>> {
    let down = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), PI);
    let pose = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(p[0], p[1], p[2]), down);
    let from: Vec<f64> = from_deg.iter().map(|d| d.to_radians()).collect();
    let q = ik
        .solve(&pose, &from)
        .ok_or_else(|| anyhow::anyhow!("no IK solution for the TCP at {p:?} pointing down from {from_deg:?}: try another --from"))?;
    Ok(q.iter()
        .map(|v| (v.to_degrees() * 10.0).round() / 10.0)
        .collect())
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(&args.config)?;
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let reach = cfg.task.kind == TaskKind::Reach;
    let mut env = if reach {
        None
    } else {
        Some(GraspEnv::new(robot.clone(), &cfg, args.seed)?)
    };
    let ik = IkPolicy::new(robot.clone(), &cfg.task);
    let limits = robot.arm_limits();
    let home = cfg.task.initial_joints_rad();
    if let Some(p) = &args.ready_over {
        if p.len() != 3 {
            anyhow::bail!("--ready-over takes x,y,z (m), not {} values", p.len());
        }
        let from = args
            .from
            .clone()
            .unwrap_or_else(|| cfg.task.initial_joints_deg.clone());
        if from.len() != home.len() {
            anyhow::bail!(
                "--from has {} angles; the arm has {} joints",
                from.len(),
                home.len()
            );
        }
        // The redundant arm's null-space pull goes towards `--from` too, so that the
        // pose depends on `--from` alone and not on the config's current home.
        let mut task = cfg.task.clone();
        task.initial_joints_deg.clone_from(&from);
        let ik = IkPolicy::new(robot.clone(), &task);
        println!("initial_joints_deg = {:?}", ready_pose(&ik, p, &from)?);
        return Ok(());
    }
    let mut seeds = brickgrasp::seed::Rng::seed_from_u64(args.seed ^ 0x5eed);
    let mut targets = brickgrasp::seed::Rng::seed_from_u64(args.seed);
    // A solution from `start`, else from random seeds.
    let mut solve = |pose: &nalgebra::Isometry3<f64>, start: &[f64]| {
        ik.solve(pose, start).or_else(|| {
            (0..args.tries).find_map(|_| {
                let s: Vec<f64> = limits
                    .iter()
                    // A continuous joint: one turn about its zero.
                    .map(|(lo, hi)| {
                        seeds.random_range(lo.max(-PI)..hi.min(PI).max(lo.max(-PI) + 1e-9))
                    })
                    .collect();
                ik.solve(pose, &s)
            })
        })
    };
    // (azimuth bin, altitude bin) -> (reachable, not)
    let mut bins: BTreeMap<(i64, i64), (usize, usize)> = BTreeMap::new();
    let mut out = 0;
    for _ in 0..args.targets {
        let target = Target::sample(&cfg.task, &mut targets);
        // The reach's target is the grasp pose itself; the pick's first is the pre-grasp.
        let pose = match env.as_mut() {
            None => target.grasp,
            Some(env) => {
                env.reset_to(&target)?;
                env.phase_target()
            }
        };
        let ok = solve(&pose, &home).is_some();
        let bin = |a: f64| (a.to_degrees() / args.bin_deg).floor() as i64;
        let entry = bins
            .entry((bin(target.angles[2]), bin(target.angles[0])))
            .or_default();
        if ok {
            entry.0 += 1;
        } else {
            entry.1 += 1;
            out += 1;
        }
    }
    println!(
        "{}: {} of {} targets reachable ({:.1} %); out of reach by azimuth and altitude:",
        args.config.display(),
        args.targets - out,
        args.targets,
        100.0 * (args.targets - out) as f64 / args.targets as f64
    );
    println!("| azimuth (deg) | altitude (deg) | reachable | out of reach |");
    println!("|---|---|---|---|");
    for ((az, alt), (ok, not)) in bins {
        let w = args.bin_deg;
        println!(
            "| {:.0} to {:.0} | {:.0} to {:.0} | {ok} | {not} |",
            az as f64 * w,
            (az + 1) as f64 * w,
            alt as f64 * w,
            (alt + 1) as f64 * w
        );
    }
    Ok(())
}
