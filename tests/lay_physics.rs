//! Physics of the lay world: a laid wall stands still, a brick dropped on its bed settles
//! in its slot, a push moves a laid brick (the wall is not welded) while a weak one does
//! not, and laying the top course never blows up.

use brickgrasp::config::{Config, TaskKind};
use brickgrasp::env::Env;
use brickgrasp::robot::Robot;
use brickgrasp::task::lay::{placement_error, run_episode, LayEnv, LayPolicy};
use nalgebra::{Isometry3, Vector3};
use std::sync::Arc;

fn setup() -> (Config, Arc<Robot>) {
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Lay;
    (cfg, Arc::new(Robot::load_default().expect("robot")))
}

/// A lay world whose wall holds `laid` (base-corner poses), the arm holding still at
/// home, reset.
fn world_with(laid: Vec<Isometry3<f64>>) -> LayEnv {
    let (cfg, robot) = setup();
    let mut env = LayEnv::new(robot, &cfg, 1).expect("env");
    env.set_next_wall(laid);
    env.reset();
    env
}

/// `seconds` of holding still (control steps of 50 ms with a zero action).
fn hold(env: &mut LayEnv, seconds: f64) {
    let zeros = vec![0.0; env.act_dim()];
    let steps = (seconds / env.config().task.control_period_s).round() as usize;
    for _ in 0..steps {
        let step = env.step(&zeros);
        assert!(!step.info.unstable, "the physics blew up");
    }
}

fn slots(env: &LayEnv, n: usize) -> Vec<Isometry3<f64>> {
    env.layout().slots[..n].iter().map(|s| s.pose).collect()
}

#[test]
fn a_three_course_wall_stands_ten_seconds_with_under_a_tenth_of_a_millimetre_of_drift() {
    let probe = world_with(Vec::new());
    let all = slots(&probe, probe.layout().slots.len());
    assert_eq!(probe.layout().slots.last().map(|s| s.course), Some(2));
    // All but the last slot: the episode's own slot stays empty.
    let mut env = world_with(all[..all.len() - 1].to_vec());
    let start = env.world_mut().laid_brick_centres();
    assert_eq!(start.len(), 11);
    hold(&mut env, 10.0);
    let end = env.world_mut().laid_brick_centres();
    let drift = start
        .iter()
        .zip(&end)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(drift < 1e-4, "drift {:.4} mm", drift * 1000.0);
}

#[test]
fn a_brick_dropped_from_five_millimetres_settles_in_its_slot() {
    let probe = world_with(Vec::new());
    let mut laid = slots(&probe, 6);
    let slot = laid[5];
    laid[5] = Isometry3::translation(0.0, 0.0, 0.005) * slot;
    let mut env = world_with(laid);
    let half = env.layout().brick_half_extents;
    let mut worst_after_contact: f64 = 0.0;
    for _ in 0..40 {
        hold(&mut env, 0.05);
        let pose = env.world_mut().laid_brick_poses()[5];
        let (d, _) = placement_error(&pose, &slot, &half);
        worst_after_contact = worst_after_contact.max(d);
    }
    let pose = env.world_mut().laid_brick_poses()[5];
    let (d, r) = placement_error(&pose, &slot, &half);
    assert!(
        d < 0.003 && r.to_degrees() < 1.0,
        "settled {:.2} mm {:.3} deg",
        d * 1000.0,
        r.to_degrees()
    );
    // It never bounced further than it fell.
    assert!(worst_after_contact <= 0.0051, "{worst_after_contact}");
    // And the course below did not move.
    let below = env.world_mut().laid_brick_centres();
    for (i, c) in below.iter().take(5).enumerate() {
        let want = env.layout().centre(&env.layout().slots[i].pose);
        assert!(
            (c - want).norm() < 2e-4,
            "brick {i} moved {}",
            (c - want).norm()
        );
    }
}

#[test]
fn a_push_of_fifty_newtons_moves_a_laid_brick_and_ten_do_not() {
    for (force, moves) in [(10.0, false), (50.0, true)] {
        let probe = world_with(Vec::new());
        let mut env = world_with(slots(&probe, 5));
        let before = env.world_mut().laid_brick_centres()[2];
        // Across the wall (its face normal), for 0.2 s.
        let push = env.layout().frame.rotation * Vector3::new(0.0, force, 0.0);
        assert!(env.world_mut().push_laid_brick(2, push));
        hold(&mut env, 0.2);
        assert!(env.world_mut().push_laid_brick(2, Vector3::zeros()));
        hold(&mut env, 0.5);
        let moved = (env.world_mut().laid_brick_centres()[2] - before).norm();
        if moves {
            assert!(moved > 0.005, "{force} N moved it {:.3} mm", moved * 1000.0);
        } else {
            assert!(moved < 1e-4, "{force} N moved it {:.3} mm", moved * 1000.0);
        }
    }
}

#[test]
fn laying_the_top_course_never_blows_up() {
    let (cfg, robot) = setup();
    let mut policy = LayPolicy::new(robot.clone(), &cfg);
    for seed in [2, 9] {
        let mut env = LayEnv::new(robot.clone(), &cfg, seed).expect("env");
        let n = env.layout().slots.len() - 1;
        env.set_next_wall(slots(&env, n));
        // Every body stays finite, and under the ground only the hidden slots' bricks.
        let mut watch = |f: brickgrasp::trajectory::Frame| {
            assert!(f
                .body_poses
                .iter()
                .all(|p| p.translation.iter().all(|v| v.is_finite())));
        };
        let ep = run_episode(&mut env, &mut policy, Some(&mut watch)).expect("episode");
        assert!(!ep.unstable, "{ep:?}");
        assert!(ep.wall_disturbance_mm < 1.0, "{ep:?}");
    }
}
