use super::*;
use crate::config::SimConfig;

fn far_brick() -> Isometry3<f64> {
    Isometry3::translation(-2.0, -2.0, 0.0)
}

fn world(q0: &[f64]) -> (Robot, World) {
    let robot = Robot::load_default().expect("robot");
    let w = World::new(
        &robot,
        &SimConfig::default(),
        q0,
        &far_brick(),
        [0.1075, 0.05125, 0.0325],
        None,
    )
    .expect("world");
    (robot, w)
}

const HOME: [f64; 6] = [
    0.0,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_2,
    0.0,
    std::f64::consts::FRAC_PI_2,
    0.0,
];

#[test]
fn arm_starts_at_q0_and_holds_it_under_gravity() {
    let (robot, mut w) = world(&HOME);
    let q = w.joint_angles();
    for (a, b) in q.iter().zip(&HOME) {
        assert!((a - b).abs() < 1e-5, "{q:?}");
    }
    let report = w.step(&HOME, 240);
    assert!(!report.unstable);
    assert!(!report.contacts.any(), "{report:?}");
    let q = w.joint_angles();
    let err = q
        .iter()
        .zip(&HOME)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 2e-3, "holding error {err} rad: {q:?}");
    // Simulated body poses agree with the kinematic model at the measured angles.
    let sim_tcp = w.body_poses()[robot.tcp_body] * robot.tcp_offset;
    let fk_tcp = robot.tcp_pose(&q);
    assert!((sim_tcp.translation.vector - fk_tcp.translation.vector).norm() < 2e-3);
}

#[test]
fn motors_track_a_ramp_of_targets() {
    let (_, mut w) = world(&HOME);
    let mut target = HOME;
    for _ in 0..20 {
        target[0] += 0.02;
        target[1] += 0.01;
        w.step(&target, 12);
    }
    w.step(&target, 24);
    let q = w.joint_angles();
    assert!(
        (q[0] - target[0]).abs() < 5e-3 && (q[1] - target[1]).abs() < 5e-3,
        "{q:?} vs {target:?}"
    );
}

#[test]
fn driving_the_tool_into_the_ground_reports_a_ground_contact() {
    let (_, mut w) = world(&HOME);
    // Stretch the arm forward and down until the gripper hits the floor.
    let mut target = HOME;
    let mut hit = false;
    for _ in 0..120 {
        target[1] = (target[1] + 0.03).min(0.9);
        target[2] = (target[2] - 0.01).max(0.0);
        let r = w.step(&target, 12);
        assert!(!r.unstable);
        if r.contacts.ground {
            hit = true;
            break;
        }
    }
    assert!(hit, "never touched the ground: {:?}", w.joint_angles());
}

#[test]
fn same_inputs_give_bitwise_identical_states() {
    let run = || {
        let (_, mut w) = world(&HOME);
        let mut t = HOME;
        for k in 0..30 {
            t[0] += 0.01 * (k as f64).sin();
            t[4] -= 0.01;
            w.step(&t, 12);
        }
        w.joint_angles()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}
