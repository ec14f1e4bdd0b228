//! Fixed scenes of the bundled robot, for golden-image tests and benchmarks, and as a
//! small example of building a [`Trajectory`] by hand (no physics).
//!
//! They are made of the task's own parts: joint angles from the task's IK reference
//! ([`IkPolicy::solve`]), the task's brick ([`record::brick_visual`]), rotation error and
//! success thresholds, so the renderer draws what the task would record and owns no
//! task logic of its own.

use super::ik::IkPolicy;
use super::record;
use super::rotation_error;
use crate::config::{RotationMetric, TaskConfig};
use crate::error::{Error, Result};
use crate::robot::Robot;
use crate::trajectory::{BodyVisual, Frame, Pose, Trajectory};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

/// Half extents of the task's default brick (215 x 102.5 x 65 mm), m.
pub fn brick_half_extents() -> [f32; 3] {
    TaskConfig::default()
        .brick_half_extents_m()
        .map(|h| h as f32)
}

/// Names accepted by [`golden_scene`].
pub const GOLDEN_SCENES: [&str; 5] = [
    "home",
    "reach",
    "ground_contact",
    "closed_grip",
    "laid_course",
];

/// The arm's home angles, rad: upper arm up, forearm forward, tool pointing down.
pub const HOME_Q: [f64; 6] = [0.0, -FRAC_PI_2, FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];

/// The task's brick as a body posed at its centre.
pub fn brick_body() -> BodyVisual {
    record::brick_visual(TaskConfig::default().brick_size_mm, Pose::IDENTITY)
}

/// Geodesic angle between two rotations, degrees (the task's default metric).
fn angle_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    rotation_error(RotationMetric::Geodesic, a, b).to_degrees()
}

/// Grasp pose for a brick posed at its centre: tool z into the top face, fingers across
/// its width.
pub fn grasp_of(brick: &Isometry3<f64>) -> Isometry3<f64> {
    brick
        * Isometry3::from_parts(
            Translation3::new(0.0, 0.0, f64::from(brick_half_extents()[2])),
            UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
        )
}

/// Arm angles that bring the TCP to `goal`, from `start`, by the task's IK reference.
pub fn solve_ik(robot: &Robot, goal: &Isometry3<f64>, start: &[f64]) -> Result<Vec<f64>> {
    let ik = IkPolicy::new(Arc::new(robot.clone()), &TaskConfig::default());
    ik.solve(goal, start).ok_or_else(|| {
        Error::Unreachable("the IK reference did not converge on the scene's pose".into())
    })
}

/// Bodies of the robot plus the brick (last).
pub fn scene_bodies(robot: &Robot) -> Vec<BodyVisual> {
    let mut bodies = robot.visual_bodies();
    bodies.push(brick_body());
    bodies
}

/// One frame: the robot at `q`, the brick at `brick`, the target pose `target`.
pub fn scene_frame(
    robot: &Robot,
    q: &[f64],
    brick: &Isometry3<f64>,
    target: &Isometry3<f64>,
    step: usize,
    collision: bool,
) -> Frame {
    let mut body_poses = robot.body_poses(q);
    body_poses.push(Pose::from_isometry(brick));
    let tcp = robot.tcp_pose(q);
    let distance_mm = ((target.translation.vector - tcp.translation.vector).norm() * 1e3) as f32;
    let rotation_deg = angle_deg(&target.rotation, &tcp.rotation) as f32;
    Frame {
        step,
        body_poses,
        target: Pose::from_isometry(target),
        tcp: Pose::from_isometry(&tcp),
        distance_mm,
        rotation_deg,
        success: {
            let t = TaskConfig::default();
            f64::from(distance_mm) < t.success_distance_mm
                && f64::from(rotation_deg) < t.success_rotation_deg
        },
        collision,
        note: String::new(),
    }
}

fn iso(t: [f64; 3], rz: f64, rx: f64) -> Isometry3<f64> {
    // Rotation about world z after rotation about the brick's x.
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rz)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rx);
    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), r)
}

/// A pose `offset_m` back from `pose` along its own z (the approach direction).
fn backed_off(pose: &Isometry3<f64>, offset_m: f64) -> Isometry3<f64> {
    pose * Translation3::new(0.0, 0.0, -offset_m)
}

/// The grasp task's closed grip, posed by kinematics: a brick turned -35 deg about z and
/// 40 deg about x in its L support (the grasp world's boxes, [`crate::sim::support_boxes`]),
/// the TCP at the grasp frame (over the centre, 30 mm below the top face, tool axis
/// into it) and both fingers closed 13.75 mm onto the 102.5 mm width. The caption names
/// the phase and the grip force as `render --task grasp` does.
fn closed_grip() -> Result<Trajectory> {
    let robot = Robot::load_default()?;
    let grasp = crate::config::GraspConfig::default();
    let h = brick_half_extents().map(f64::from);
    let corner = iso([1.3, 0.7, 0.35], (-35f64).to_radians(), 40f64.to_radians());
    let centre = corner * Translation3::new(h[0], h[1], h[2]);
    let frame_in_brick = Isometry3::from_parts(
        Translation3::new(h[0], h[1], 2.0 * h[2] - grasp.grasp_depth_mm / 1000.0),
        crate::task::grasp_rotation(),
    );
    let target = corner * frame_in_brick;
    let q = solve_ik(&robot, &target, &HOME_Q)?;
    // Every joint's value: the arm's angles, and each finger closed until its pad meets
    // the brick (open, the pads are 130 mm apart).
    let mut values = robot.joint_values(&q);
    let closing = (0.130 - 2.0 * h[1]) / 2.0;
    let fingers = robot.finger_joints();
    for &j in &fingers {
        values[j] = closing;
    }
    robot.apply_mimics(&mut values, &fingers);
    let mut body_poses: Vec<Pose> = robot
        .body_isometries_all(&values)
        .iter()
        .map(Pose::from_isometry)
        .collect();
    body_poses.push(Pose::from_isometry(&centre));
    body_poses.push(Pose::from_isometry(&corner));
    let mut bodies = scene_bodies(&robot);
    let boxes = crate::sim::support_boxes(&grasp, nalgebra::Vector3::new(h[0], h[1], h[2]));
    bodies.push(super::grasp::support_visual(&boxes));
    let tcp = robot.tcp_pose(&q);
    Ok(Trajectory {
        frame_dt: 0.05,
        bodies,
        frames: vec![Frame {
            step: 212,
            body_poses,
            target: Pose::from_isometry(&target),
            tcp: Pose::from_isometry(&tcp),
            distance_mm: ((target.translation.vector - tcp.translation.vector).norm() * 1e3) as f32,
            rotation_deg: angle_deg(&target.rotation, &tcp.rotation) as f32,
            success: false,
            collision: false,
            note: format!("CLOSE  grip {:3.0} N", grasp.grip_force_n),
        }],
    })
}

/// The camera a golden scene is drawn with: the default view, for `closed_grip` a
/// close-up of the fingers on the brick, for `laid_course` a close view of the wall's first course.
pub fn golden_camera(name: &str) -> crate::render::Camera {
    match name {
        "closed_grip" => crate::render::Camera {
            // Along the brick's long axis from its far end, a little above: the two
            // fingers on its sides, the support below.
            eye: [1.95, 0.12, 0.62],
            look_at: [1.40, 0.65, 0.42],
            fov_y_deg: 32.0,
        },
        "laid_course" => {
            let cfg = lay_config();
            super::lay::WallLayout::new(&cfg.lay, cfg.task.brick_size_mm).course_view(0)
        }
        _ => crate::render::Camera::default(),
    }
}

/// The default config with the lay task.
fn lay_config() -> crate::config::Config {
    let mut cfg = crate::config::Config::default();
    cfg.task.kind = crate::config::TaskKind::Lay;
    cfg
}

/// The lay task's world as an episode starts, the first course of the default wall laid
/// at its slots (the footing, five bricks, the sixth to lay next), the arm at home and
/// the source brick at the pose of world seed 0.
fn laid_course() -> Result<Trajectory> {
    let cfg = lay_config();
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let mut env = super::lay::LayEnv::new(robot, &cfg, 0)?;
    let first_course: Vec<Isometry3<f64>> = env
        .layout()
        .slots
        .iter()
        .filter(|s| s.course == 0)
        .map(|s| s.pose)
        .collect();
    env.set_next_wall(first_course);
    crate::env::Env::reset(&mut env);
    use super::Drawn;
    Ok(Trajectory {
        frame_dt: cfg.task.control_period_s as f32,
        bodies: env.visual_bodies(),
        frames: vec![env.frame(false)],
    })
}

/// A one-frame trajectory for a golden-image test: `home` (arm at [`HOME_Q`], brick on
/// the ground), `reach` (gripper 60 mm short of the grasp of a brick in the air, turned
/// 35 deg about z and 25 deg about x), `ground_contact` (fingers pressed 15 mm into
/// the ground, marked as a collision), `closed_grip` (the grasp task's fingers closed
/// on a brick in its support), or `laid_course` (the lay's first course laid at its
/// slots).
pub fn golden_scene(name: &str) -> Result<Trajectory> {
    let robot = Robot::load_default()?;
    let frame = match name {
        "closed_grip" => return closed_grip(),
        "laid_course" => return laid_course(),
        "home" => {
            let brick = iso([1.5, 0.9, f64::from(brick_half_extents()[2])], 0.5, 0.0);
            scene_frame(&robot, &HOME_Q, &brick, &grasp_of(&brick), 0, false)
        }
        "reach" => {
            let brick = iso([1.35, 0.85, 0.55], 35f64.to_radians(), 25f64.to_radians());
            let target = grasp_of(&brick);
            let q = solve_ik(&robot, &backed_off(&target, 0.06), &HOME_Q)?;
            scene_frame(&robot, &q, &brick, &target, 137, false)
        }
        "ground_contact" => {
            let brick = iso([1.25, 0.55, f64::from(brick_half_extents()[2])], -0.3, 0.0);
            let target = grasp_of(&brick);
            // TCP 5 mm above the ground: the finger tips (20 mm past it) dig in by 15 mm.
            let press = iso([1.45, 1.05, 0.005], 0.9, PI);
            let q = solve_ik(&robot, &press, &HOME_Q)?;
            scene_frame(&robot, &q, &brick, &target, 251, true)
        }
        other => {
            return Err(Error::InvalidArgument {
                name: "scene",
                reason: format!(
                    "unknown scene `{other}` (known: {})",
                    GOLDEN_SCENES.join(", ")
                ),
            })
        }
    };
    Ok(Trajectory {
        frame_dt: 0.05,
        bodies: scene_bodies(&robot),
        frames: vec![frame],
    })
}

/// A smooth `frames`-frame episode at 20 fps: the arm moves from home to the grasp of
/// the `reach` scene's brick (joint-space blend), for benchmarks and sample clips.
pub fn demo_episode(frames: usize) -> Result<Trajectory> {
    let robot = Robot::load_default()?;
    let brick = iso([1.35, 0.85, 0.55], 35f64.to_radians(), 25f64.to_radians());
    let target = grasp_of(&brick);
    let goal = solve_ik(&robot, &target, &HOME_Q)?;
    let n = frames.max(1);
    let frames = (0..n)
        .map(|k| {
            let s = if n == 1 {
                1.0
            } else {
                k as f64 / (n - 1) as f64
            };
            // Ease in and out, and settle for the last fifth.
            let t = (s / 0.8).min(1.0);
            let w = t * t * (3.0 - 2.0 * t);
            let q: Vec<f64> = HOME_Q
                .iter()
                .zip(&goal)
                .map(|(a, b)| a + (b - a) * w)
                .collect();
            scene_frame(&robot, &q, &brick, &target, k, false)
        })
        .collect();
    Ok(Trajectory {
        frame_dt: 0.05,
        bodies: scene_bodies(&robot),
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_have_the_advertised_state() {
        let reach = golden_scene("reach").expect("reach");
        let f = &reach.frames[0];
        assert!((f.distance_mm - 60.0).abs() < 1.5, "{}", f.distance_mm);
        assert!(f.rotation_deg < 0.5 && !f.success && !f.collision);
        assert_eq!(f.body_poses.len(), reach.bodies.len());
        let contact = golden_scene("ground_contact").expect("contact");
        assert!(contact.frames[0].collision);
        assert!(contact.frames[0].tcp.translation[2] < 0.01);
        assert!(golden_scene("nope").is_err());
        // The closed grip: the TCP on its grasp frame, the two fingers' centres 117.5 mm
        // apart (pads 102.5 mm apart, each finger 15 mm thick), brick and support drawn.
        let grip = golden_scene("closed_grip").expect("closed grip");
        let f = &grip.frames[0];
        assert!(f.distance_mm < 1.0 && f.rotation_deg < 0.5, "{f:?}");
        assert_eq!(f.body_poses.len(), grip.bodies.len());
        assert!(f.note.contains("grip"));
        let finger = |name: &str| {
            let i = grip
                .bodies
                .iter()
                .position(|b| b.name == name)
                .expect("finger body");
            nalgebra::Vector3::from(f.body_poses[i].translation)
        };
        let gap = (finger("finger_left") - finger("finger_right")).norm() * 1000.0;
        assert!((gap - 117.5).abs() < 0.01, "{gap}");
        let ep = demo_episode(40).expect("demo");
        assert_eq!(ep.frames.len(), 40);
        let last = ep.frames.last().expect("last");
        assert!(
            last.success,
            "{} mm {} deg",
            last.distance_mm, last.rotation_deg
        );
    }
}
