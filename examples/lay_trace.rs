//! Trace one held-out episode of the scripted lay: every N control steps, the phase, the
//! TCP's distance to the phase target, the brick's move in the hand since the lift ended
//! (distance, turn, and as a vector in the TCP frame), the finger positions and pad forces,
//! whether the arm or a finger touches, the brick's height, gravity in the TCP frame, and the
//! brick's position in its support's frame (its start: a lift that stays near z = 0 there
//! slides the brick along the support's plate).
//! For finding where and why a brick is lost.
//!
//! ```sh
//! cargo run --release --example lay_trace -- --episode 12 --every 10
//! ```

use brickgrasp::config::Config;
use brickgrasp::env::Env;
use brickgrasp::policy::Policy;
use brickgrasp::robot::Robot;
use brickgrasp::task::lay::{LayEnv, LayPhase, LayPolicy};
use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
struct Args {
    /// TOML config (default: the built-in defaults, with `task.kind = "lay"`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Held-out episode index.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Print every this many control steps (and at every phase change).
    #[arg(long, default_value_t = 10)]
    every: usize,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    cfg.task.kind = brickgrasp::config::TaskKind::Lay;
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let seed = brickgrasp::seed::episode_seed(cfg.train.eval_seed, args.episode);
    let mut env = LayEnv::new(robot.clone(), &cfg, seed)?;
    let mut policy = LayPolicy::new(robot.clone(), &cfg);
    let mut obs = env.reset();
    let mut grip_ref = None;
    let mut last_phase = env.phase();
    println!("step phase    target_mm  in_hand_mm  in_hand_deg   fingers_mm  pad_N     touch  brick_z_mm  gravity_in_tcp       drift_in_tcp_mm          brick_in_support_mm");
    for step in 0.. {
        let action = policy.act(&obs, 1, true)?;
        let out = env.step(&action);
        obs = out.obs;
        let phase = env.phase();
        let tcp = robot.tcp_pose(&env.grasp().world().joint_angles());
        let in_hand = tcp.inverse() * env.grasp().world().brick_pose();
        if phase != LayPhase::Pick && grip_ref.is_none() {
            grip_ref = Some(in_hand);
        }
        let (moved_mm, turned_deg) = grip_ref.map_or((0.0, 0.0), |r| {
            let d = r.inverse() * in_hand;
            (
                d.translation.vector.norm() * 1000.0,
                d.rotation.angle().to_degrees(),
            )
        });
        let ended = out.terminated || out.truncated;
        if step % args.every == 0 || phase != last_phase || ended {
            let fingers: Vec<String> = env
                .grasp()
                .world()
                .finger_positions()
                .iter()
                .map(|q| format!("{:.1}", q * 1000.0))
                .collect();
            let contacts = env.grasp().world().grasp_contacts();
            let brick_z = env.grasp().world().brick_pose().translation.z * 1000.0;
            // The brick in its support's frame (the support is posed at the brick's start).
            let (support, _) = env.grasp().world().support();
            let in_support = (support.inverse() * env.grasp().world().brick_pose())
                .translation
                .vector
                * 1000.0;
            // Gravity and the brick's drift in the hand, in the TCP frame.
            let g = tcp.rotation.inverse() * nalgebra::Vector3::new(0.0, 0.0, -1.0);
            let drift = grip_ref.map_or(nalgebra::Vector3::zeros(), |r| {
                (in_hand.translation.vector - r.translation.vector) * 1000.0
            });
            println!(
                "{step:4} {:8} {:9.1} {:11.2} {:12.2}  {:>11}  {:4.0} {:4.0}  {:5}  {:7.1}  [{:5.2} {:5.2} {:5.2}]  [{:6.1} {:6.1} {:6.1}]  [{:6.1} {:6.1} {:6.1}]",
                phase.name(),
                env.errors().0 * 1000.0,
                moved_mm,
                turned_deg,
                fingers.join(" "),
                contacts.pad_force_n[0],
                contacts.pad_force_n[1],
                contacts.arm_contact || contacts.finger_support_contact,
                brick_z,
                g.x,
                g.y,
                g.z,
                drift.x,
                drift.y,
                drift.z,
                in_support.x,
                in_support.y,
                in_support.z,
            );
        }
        last_phase = phase;
        if ended {
            println!("{:?}", env.episode());
            break;
        }
    }
    Ok(())
}
