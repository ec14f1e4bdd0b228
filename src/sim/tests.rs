use super::*;
use crate::config::SimConfig;

fn far_brick() -> Isometry3<f64> {
    Isometry3::translation(-2.0, -2.0, 0.0)
}

fn world(q0: &[f64]) -> (Robot, World) {
    let robot = Robot::load_default().expect("robot");
    let w = world_of(&robot, q0, None);
    (robot, w)
}

/// `robot`'s world at `q0` with the study's brick far away (a grasp world with `grasp`).
fn world_of(robot: &Robot, q0: &[f64], grasp: Option<&crate::config::GraspConfig>) -> World {
    World::new(
        robot,
        &SimConfig::default(),
        q0,
        &far_brick(),
        [0.1075, 0.05125, 0.0325],
        grasp,
    )
    .expect("world")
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

/// The bundled robot with a pointer on link 1 whose joint ends with `mimic` (XML), and
/// `finger_right_joint` ending with `finger_mimic` (XML, or ""); the pointer's joint index.
fn robot_with_followers(mimic: &str, finger_mimic: &str) -> (Robot, usize) {
    let right = "<limit lower=\"0\" upper=\"0.04\" effort=\"140\" velocity=\"0.1\"/>\n  </joint>\n  <joint name=\"gripper_tcp\"";
    assert!(
        crate::robot::DEFAULT_GRIPPER_URDF.contains(right),
        "the right finger's limit"
    );
    let gripper = crate::robot::DEFAULT_GRIPPER_URDF.replace(
        right,
        &right.replace("/>\n  </joint>", &format!("/>{finger_mimic}\n  </joint>")),
    );
    let arm = crate::robot::DEFAULT_ARM_URDF.replace(
        "</robot>",
        &format!(
            r#"<link name="pointer"><inertial><mass value="0.5"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
  <joint name="pointer_joint" type="revolute"><parent link="link_1"/><child link="pointer"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="2"/>
    {mimic}</joint>
</robot>"#
        ),
    );
    let mount = crate::robot::Mount {
        link: crate::config::DEFAULT_MOUNT_LINK,
        xyz_m: [0.0; 3],
        rpy_rad: [0.0; 3],
    };
    let robot = Robot::from_urdf_parts(&arm, &gripper, &mount, "tcp").expect("robot");
    let p = (robot.joints.iter().position(|j| j.name == "pointer_joint")).expect("pointer");
    (robot, p)
}

#[test]
fn a_mimic_joint_tracks_its_arm_leaders_command_in_the_simulation() {
    let mimic = r#"<mimic joint="joint_a2" multiplier="-0.5" offset="0.25"/>"#;
    let (robot, p) = robot_with_followers(mimic, "");
    let mut w = world_of(&robot, &HOME, None);
    let follows = |q2: f64| -0.5 * q2 + 0.25;
    assert!((w.joint_coordinate(p, 3) - follows(HOME[1])).abs() < 1e-5);
    // A2 moves 0.3 rad over 10 steps, then holds for 20.
    let mut target = HOME;
    for k in 1..=30 {
        target[1] = HOME[1] + 0.3 * (f64::from(k.min(10)) / 10.0);
        assert!(!w.step(&target, 12).unstable);
    }
    let (q, pointer) = (w.joint_angles(), w.joint_coordinate(p, 3));
    assert!((q[1] - target[1]).abs() < 1e-3, "A2 at {q:?}");
    assert!(
        (pointer - follows(q[1])).abs() < 1e-3,
        "pointer at {pointer}, A2 at {}",
        q[1]
    );
    // The recorded body poses and the robot's kinematics agree on where it is.
    let body = robot.joints[p].child;
    let (sim, fk) = (w.body_poses()[body], robot.body_isometries(&q)[body]);
    assert!(sim.rotation.angle_to(&fk.rotation) < 2e-3, "{sim} vs {fk}");
}

#[test]
fn in_the_grasp_world_a_follower_of_a_finger_follows_where_it_is() {
    // The pointer follows the left finger (40 rad per m); the right finger's own mimic
    // (an offset of 10 mm) is the grasp world's to override: the fingers start open.
    let mimic = r#"<mimic joint="finger_left_joint" multiplier="40" offset="-0.5"/>"#;
    let finger_mimic = r#"<mimic joint="finger_left_joint" offset="0.01"/>"#;
    let (robot, p) = robot_with_followers(mimic, finger_mimic);
    let grasp = crate::config::GraspConfig::default();
    let mut w = world_of(&robot, &HOME, Some(&grasp));
    let fingers = w.finger_positions();
    assert!(fingers.iter().all(|f| f.abs() < 1e-6), "{fingers:?}");
    assert!((w.joint_coordinate(p, 3) + 0.5).abs() < 1e-5);
    // Nothing between the fingers: they close to their limit, the pointer with them.
    w.set_gripper(GripperCommand::Close);
    for _ in 0..60 {
        assert!(!w.step(&HOME, 12).unstable);
    }
    let (fingers, pointer) = (w.finger_positions(), w.joint_coordinate(p, 3));
    assert!(fingers[0] > 0.02, "the fingers closed: {fingers:?}");
    assert!(
        (fingers[0] - fingers[1]).abs() < 2e-3,
        "together: {fingers:?}"
    );
    assert!(
        (pointer - (40.0 * fingers[0] - 0.5)).abs() < 0.02,
        "pointer {pointer}, {fingers:?}"
    );
}
