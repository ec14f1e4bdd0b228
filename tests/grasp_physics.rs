//! Physics of the grasp world: the brick rests in its support, a grip holds it by
//! friction (and a weak one lets it slip), fingers do not sink into it, nothing blows up.

use brickgrasp::config::{Config, GraspConfig};
use brickgrasp::robot::Robot;
use brickgrasp::sim::{GripperCommand, World};
use brickgrasp::task::IkPolicy;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

const HALF: [f32; 3] = [0.1075, 0.05125, 0.0325];
use std::f64::consts::FRAC_PI_2;
const HOME: [f64; 6] = [0.0, -FRAC_PI_2, FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];

fn brick_pose(corner: [f64; 3], az_deg: f64, alt_deg: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), az_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alt_deg.to_radians());
    Isometry3::from_parts(Translation3::new(corner[0], corner[1], corner[2]), r)
}

/// The TCP pose that grasps the brick at `brick` (centre, `depth` below the top face).
fn grasp_frame(brick: &Isometry3<f64>, depth: f64) -> Isometry3<f64> {
    let h = Vector3::new(HALF[0] as f64, HALF[1] as f64, HALF[2] as f64);
    brick
        * Isometry3::from_parts(
            Translation3::new(h.x, h.y, 2.0 * h.z - depth),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        )
}

struct Rig {
    robot: Arc<Robot>,
    ik: IkPolicy,
    world: World,
    q: Vec<f64>,
}

fn rig(grasp: &GraspConfig, brick: &Isometry3<f64>) -> Rig {
    let cfg = Config::default();
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let ik = IkPolicy::new(robot.clone(), &cfg.task);
    let g = grasp_frame(brick, grasp.grasp_depth_mm / 1000.0);
    let q = ik.solve(&g, &HOME).expect("grasp pose reachable");
    let world = World::new(&robot, &cfg.sim, &q, brick, HALF, Some(grasp)).expect("grasp world");
    Rig {
        robot,
        ik,
        world,
        q,
    }
}

/// The brick's pose in the TCP frame.
fn brick_in_tcp(r: &Rig) -> Isometry3<f64> {
    let tcp = r.world.body_poses()[r.robot.tcp_body] * r.robot.tcp_offset;
    tcp.inverse()
        * Isometry3::from_parts(
            Translation3::from(r.world.brick_centre()),
            r.world.brick_pose().rotation,
        )
}

#[test]
fn brick_rests_in_its_support_at_the_extreme_poses() {
    let grasp = GraspConfig::default();
    let robot = Robot::load_default().expect("robot");
    let cfg = Config::default();
    for (az, alt) in [
        (0.0, 0.0),
        (-90.0, 0.0),
        (0.0, 90.0),
        (-90.0, 90.0),
        (-45.0, 45.0),
    ] {
        let brick = brick_pose([1.4, 0.9, 0.2], az, alt);
        let mut w = World::new(&robot, &cfg.sim, &HOME, &brick, HALF, Some(&grasp)).expect("world");
        let start = w.brick_centre();
        let mut unstable = false;
        for _ in 0..100 {
            // 5 s in control steps of 12 physics steps.
            unstable |= w.step(&HOME, 12).unstable;
        }
        let drift = (w.brick_centre() - start).norm();
        println!("az {az} alt {alt}: drift {:.4} mm", drift * 1e3);
        assert!(!unstable);
        assert!(
            drift < 1e-3,
            "az {az} alt {alt}: drift {:.3} mm",
            drift * 1e3
        );
    }
}

/// What a grip-and-lift did.
#[derive(Debug)]
struct Lift {
    /// Largest move of the brick's centre relative to the TCP from the grip on, mm.
    slip_mm: f64,
    /// Rise of the brick's centre, mm.
    rise_mm: f64,
    /// Largest upward acceleration of the brick over a control step, m/s^2.
    peak_accel: f64,
    /// Deepest finger-brick penetration at any physics step, mm.
    max_penetration_mm: f64,
    /// Mean pad force once gripped, N.
    grip_n: f64,
    unstable: bool,
}

/// Close on the brick at `brick` with grip force `force` (N), lift the TCP 100 mm
/// straight up in `lift_steps` control steps (linear in joint space), hold 2 s.
fn grip_and_lift(brick: &Isometry3<f64>, force: f64, lift_steps: usize) -> Lift {
    let grasp = GraspConfig {
        grip_force_n: force,
        ..GraspConfig::default()
    };
    let mut r = rig(&grasp, brick);
    let q = r.q.clone();
    let start = r.world.brick_centre();
    let mut out = Lift {
        slip_mm: 0.0,
        rise_mm: 0.0,
        peak_accel: 0.0,
        max_penetration_mm: 0.0,
        grip_n: 0.0,
        unstable: false,
    };
    let physics_step = |r: &mut Rig, t: &[f64], out: &mut Lift| {
        out.unstable |= r.world.step(t, 1).unstable;
        let c = r.world.grasp_contacts();
        out.max_penetration_mm = out.max_penetration_mm.max(c.pad_penetration_m * 1e3);
    };
    r.world.set_gripper(GripperCommand::Close);
    for _ in 0..20 * 12 {
        physics_step(&mut r, &q, &mut out);
    }
    let f = r.world.grasp_contacts().pad_force_n;
    out.grip_n = (f[0] + f[1]) / 2.0;
    let gripped = brick_in_tcp(&r).translation.vector;
    let g = grasp_frame(brick, grasp.grasp_depth_mm / 1000.0);
    let up = Isometry3::translation(0.0, 0.0, 0.1) * g;
    let q_up = r.ik.solve(&up, &q).expect("lift pose reachable");
    // Acceleration from the second difference of the centre's height over control steps.
    let mut z = [r.world.brick_centre().z; 2];
    for k in 0..lift_steps + 40 {
        let s = ((k + 1) as f64 / lift_steps as f64).min(1.0);
        let t: Vec<f64> = q.iter().zip(&q_up).map(|(a, b)| a + (b - a) * s).collect();
        for _ in 0..12 {
            physics_step(&mut r, &t, &mut out);
        }
        let z_now = r.world.brick_centre().z;
        out.peak_accel = out
            .peak_accel
            .max((z_now - 2.0 * z[1] + z[0]) / (0.05 * 0.05));
        z = [z[1], z_now];
        let slip = (brick_in_tcp(&r).translation.vector - gripped).norm() * 1e3;
        out.slip_mm = out.slip_mm.max(slip);
    }
    out.rise_mm = (r.world.brick_centre().z - start.z) * 1e3;
    out
}

/// The force below which two pads of friction `mu` cannot carry the brick's weight.
fn slip_force(grasp: &GraspConfig) -> f64 {
    let m = grasp.brick_mass_kg([215.0, 102.5, 65.0]);
    m * 9.81 / (2.0 * grasp.pad_brick_friction)
}

#[test]
fn default_grip_holds_the_brick_against_gravity_and_the_lift() {
    // Flat brick: the pads are vertical, so friction alone carries the weight.
    let brick = brick_pose([1.4, 0.5, 0.3], -30.0, 0.0);
    // The scripted lift's speed: 100 mm in 25 control steps (80 mm/s).
    {
        let lift = grip_and_lift(&brick, GraspConfig::default().grip_force_n, 25);
        println!("lift in 25 steps: {lift:?}");
        assert!(!lift.unstable, "{lift:?}");
        assert!((lift.grip_n - 100.0).abs() < 10.0, "{lift:?}");
        assert!(lift.rise_mm > 95.0 && lift.rise_mm < 105.0, "{lift:?}");
        assert!(lift.slip_mm < 2.0, "{lift:?}");
        // The ramp starts at full speed: the brick sees about 1.6 m/s^2.
        assert!(
            lift.peak_accel > 1.0,
            "the lift accelerated the brick: {lift:?}"
        );
    }
}

#[test]
fn a_grip_below_the_friction_limit_lets_the_brick_slip() {
    let grasp = GraspConfig::default();
    let limit = slip_force(&grasp);
    let brick = brick_pose([1.4, 0.5, 0.3], -30.0, 0.0);
    let weak = grip_and_lift(&brick, 0.5 * limit, 25);
    println!("half the limit ({:.1} N): {weak:?}", 0.5 * limit);
    assert!(!weak.unstable);
    assert!(
        weak.slip_mm > 20.0 && weak.rise_mm < 80.0,
        "a {:.1} N grip held: {weak:?}",
        0.5 * limit
    );
    // The same lift with a friction-free pad never carries it, whatever the force: the
    // grip is friction, not a weld.
    let brick_rig = GraspConfig {
        pad_brick_friction: 0.0,
        ..GraspConfig::default()
    };
    let mut r = rig(&brick_rig, &brick);
    let q = r.q.clone();
    let start = r.world.brick_centre();
    r.world.set_gripper(GripperCommand::Close);
    r.world.step(&q, 240);
    let g = grasp_frame(&brick, brick_rig.grasp_depth_mm / 1000.0);
    let q_up =
        r.ik.solve(&(Isometry3::translation(0.0, 0.0, 0.1) * g), &q)
            .expect("lift pose");
    for k in 0..65 {
        let s = ((k + 1) as f64 / 25.0).min(1.0);
        let t: Vec<f64> = q.iter().zip(&q_up).map(|(a, b)| a + (b - a) * s).collect();
        r.world.step(&t, 12);
    }
    let rise = (r.world.brick_centre().z - start.z) * 1e3;
    println!("frictionless pads at 100 N: rise {rise:.2} mm");
    assert!(
        rise < 5.0,
        "frictionless pads lifted the brick {rise:.1} mm"
    );
}

#[test]
fn finger_brick_penetration_stays_under_1_mm_up_to_the_largest_grip() {
    // The 2FGP20's force range is 80..400 N.
    for (force, alt) in [(100.0, 0.0), (400.0, 0.0), (400.0, 60.0)] {
        let brick = brick_pose([1.4, 0.5, 0.3], -30.0, alt);
        let lift = grip_and_lift(&brick, force, 25);
        println!("{force} N at altitude {alt}: {lift:?}");
        assert!(!lift.unstable);
        assert!(lift.max_penetration_mm < 1.0, "{force} N: {lift:?}");
        assert!(lift.max_penetration_mm > 0.0, "no contact at all: {lift:?}");
    }
}

#[test]
fn scripted_picks_at_the_extreme_poses_never_blow_up() {
    use brickgrasp::config::TaskKind;
    use brickgrasp::env::Env;
    use brickgrasp::policy::Policy;
    use brickgrasp::task::grasp::{GraspEnv, GraspPolicy, Phase};
    use brickgrasp::task::Target;
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Grasp;
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let mut env = GraspEnv::new(robot.clone(), &cfg, 3).expect("env");
    for (az, alt) in [(0.0, 0.0), (-90.0, 0.0), (0.0, 90.0), (-90.0, 90.0)] {
        let target = Target::new(
            Vector3::new(1.4, 0.9, 0.4),
            f64::to_radians(az),
            f64::to_radians(alt),
            Vector3::zeros(),
        );
        let mut policy = GraspPolicy::new(robot.clone(), &cfg, None);
        let mut obs = env.reset_to(&target).expect("reset");
        let mut unstable = false;
        loop {
            let action = policy.act(&obs, 1, true).expect("act");
            let step = env.step(&action);
            unstable |= step.info.unstable;
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        let e = *env.episode();
        println!("az {az} alt {alt}: {e:?}");
        assert!(!unstable && !e.unstable, "az {az} alt {alt}: {e:?}");
        if (az, alt) == (-90.0, 90.0) {
            // A known failure of the scripted pick, not of the physics: the brick stands
            // on its side facing the robot's base, and the gripper knocks it out of the
            // support before the close (the eval counts such episodes under "close").
            continue;
        }
        // The whole pick ran, so the grip's contacts were exercised.
        assert!(
            e.success && e.phase == Phase::Done,
            "az {az} alt {alt}: {e:?}"
        );
        assert!(e.max_penetration_mm < 1.0, "az {az} alt {alt}: {e:?}");
    }
}
