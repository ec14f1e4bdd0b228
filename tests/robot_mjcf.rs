//! MJCF robots: the bundled KR 50 from its MJCF twin (`assets/kr50_r2500.xml`) is the
//! same robot as from its URDF; joints with anchors, `ref`, several joints on a body,
//! default classes, meshes and mass from geoms; and bad MJCF input as one-line errors.

use brickgrasp::config::{MeshCollision, RobotConfig};
use brickgrasp::robot::Robot;
use brickgrasp::trajectory::Geometry;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

const KR50_MJCF: &str = "assets/kr50_r2500.xml";

fn assert_same_pose(a: &Isometry3<f64>, b: &Isometry3<f64>, what: &str) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    assert!(dt < 1e-9 && dr < 1e-9, "{what}: {dt} m, {dr} rad apart");
}

/// Random arm angles within `robot`'s limits.
fn samples(robot: &Robot, n: usize) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    (0..n)
        .map(|_| {
            robot
                .arm_limits()
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo.max(-3.0)..hi.min(3.0)))
                .collect()
        })
        .collect()
}

#[test]
fn the_kr50_from_mjcf_is_the_kr50_from_urdf() {
    let urdf = Robot::from_urdf_str(brickgrasp::robot::DEFAULT_ARM_URDF, "tool0").expect("urdf");
    let mjcf = Robot::from_mjcf_file(
        std::path::Path::new(KR50_MJCF),
        "tool0",
        &[],
        MeshCollision::ConvexHull,
    )
    .expect("mjcf");
    assert_eq!(mjcf.dof(), 6);
    assert_eq!(mjcf.bodies.len(), urdf.bodies.len());
    assert_eq!(mjcf.joints.len(), urdf.joints.len());
    for (a, b) in mjcf.joints.iter().zip(&urdf.joints) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.kind, b.kind);
        // The URDF's limits are its degrees rounded to 6 decimals of a radian.
        assert!(
            (a.lower - b.lower).abs() < 1e-6,
            "{}: {} vs {}",
            a.name,
            a.lower,
            b.lower
        );
        assert!(
            (a.upper - b.upper).abs() < 1e-6,
            "{}: {} vs {}",
            a.name,
            a.upper,
            b.upper
        );
        assert!(
            (a.axis.into_inner() - b.axis.into_inner()).norm() < 1e-12,
            "{}",
            a.name
        );
    }
    for (a, b) in mjcf.bodies.iter().zip(&urdf.bodies) {
        assert_eq!(a.name, b.name);
        assert!((a.mass - b.mass).abs() < 1e-9, "{}", a.name);
        assert!((a.com - b.com).norm() < 1e-9, "{}", a.name);
        assert!((a.inertia - b.inertia).norm() < 1e-9, "{}", a.name);
        assert_eq!(a.shapes.len(), b.shapes.len(), "{}", a.name);
        for (s, t) in a.shapes.iter().zip(&b.shapes) {
            assert_same_pose(&s.local, &t.local, &format!("{} shape", a.name));
            assert_eq!(s.geometry, t.geometry, "{}", a.name);
        }
        for (s, t) in a.visuals.iter().zip(&b.visuals) {
            assert_eq!(s.color, t.color, "{} colour", a.name);
        }
    }
    for q in samples(&urdf, 200) {
        assert_same_pose(
            &mjcf.tcp_pose(&q),
            &urdf.tcp_pose(&q),
            &format!("TCP at {q:?}"),
        );
        for (a, b) in mjcf
            .body_isometries(&q)
            .iter()
            .zip(urdf.body_isometries(&q))
        {
            assert_same_pose(a, &b, "body");
        }
    }
}

#[test]
fn the_kr50_from_mjcf_mounts_the_bundled_gripper_as_the_default_robot_does() {
    let cfg = RobotConfig {
        mjcf: KR50_MJCF.into(),
        gripper: brickgrasp::config::GripperMountConfig {
            mount: Some("tool0".into()),
            ..Default::default()
        },
        ..RobotConfig::default()
    };
    let mjcf = Robot::from_config(&cfg).expect("mjcf + gripper");
    let default = Robot::load_default().expect("default");
    assert_eq!(mjcf.finger_joints().len(), default.finger_joints().len());
    assert_eq!(mjcf.bodies.len(), default.bodies.len());
    for q in samples(&default, 50) {
        assert_same_pose(&mjcf.tcp_pose(&q), &default.tcp_pose(&q), "TCP");
    }
}

/// A body with two joints about their own anchors, a joint `ref`, a slide finger, a
/// class default, radians, and a site as TCP; against the same chain written by hand.
#[test]
fn joints_with_anchors_and_ref_move_the_body_as_mujoco_does() {
    let text = r#"<mujoco model="twojoint">
      <compiler angle="radian"/>
      <default><default class="arm"><joint range="-2 2" axis="0 1 0"/></default></default>
      <worldbody>
        <body name="base" pos="5 5 5">
          <geom type="box" size="0.1 0.1 0.1"/>
          <body name="upper" pos="0 0 0.5" childclass="arm">
            <joint name="j1" pos="0 0 -0.1" axis="0 0 1"/>
            <joint name="j2" pos="0.2 0 0" ref="0.5"/>
            <geom type="capsule" fromto="0 0 0 0.6 0 0" size="0.05"/>
            <site name="tip" pos="0.6 0 0" euler="0 1.5707963267948966 0"/>
            <body name="finger" pos="0.6 0 0">
              <joint name="f" type="slide" axis="0 1 0" range="0 0.04"/>
              <geom type="box" size="0.01 0.01 0.03"/>
            </body>
          </body>
        </body>
      </worldbody>
    </mujoco>"#;
    let robot = Robot::from_mjcf_str(text, "tip").expect("loads");
    assert_eq!(robot.dof(), 2);
    assert_eq!(robot.finger_joints().len(), 1);
    // j2's range is shifted by its ref: MuJoCo draws the body at qpos = ref.
    let (lo, hi) = robot.arm_limits()[1];
    assert!(
        (lo + 2.5).abs() < 1e-12 && (hi - 1.5).abs() < 1e-12,
        "{lo} {hi}"
    );
    let rot = |axis: Vector3<f64>, a: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a),
        )
    };
    let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
    for (q1, q2) in [(0.0, 0.0), (0.7, -0.3), (-1.2, 1.1)] {
        // The root body's own pos is dropped; each joint turns about its anchor.
        let expected = at(0.0, 0.0, 0.5)
            * at(0.0, 0.0, -0.1)
            * rot(Vector3::z(), q1)
            * at(0.0, 0.0, 0.1)
            * at(0.2, 0.0, 0.0)
            * rot(Vector3::y(), q2)
            * at(-0.2, 0.0, 0.0)
            * at(0.6, 0.0, 0.0)
            * rot(Vector3::y(), std::f64::consts::FRAC_PI_2);
        assert_same_pose(&robot.tcp_pose(&[q1, q2]), &expected, "tip");
    }
}

#[test]
fn mass_comes_from_the_geoms_where_a_body_has_no_inertial() {
    let text = r#"<mujoco>
      <worldbody>
        <body name="base">
          <body name="link">
            <joint name="j" axis="0 0 1" range="-90 90"/>
            <geom type="box" size="0.1 0.2 0.3" pos="1 0 0"/>
            <geom type="sphere" size="0.1" mass="2" pos="-1 0 0"/>
            <site name="tcp"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"#;
    let robot = Robot::from_mjcf_str(text, "tcp").expect("loads");
    let link = &robot.bodies[1];
    // The box at 1000 kg/m^3 (0.2 x 0.4 x 0.6 m = 48 kg), the sphere as given.
    assert!((link.mass - 50.0).abs() < 1e-9, "{}", link.mass);
    assert!(
        (link.com.x - (48.0 - 2.0) / 50.0).abs() < 1e-9,
        "{}",
        link.com
    );
    // About z: the box's own m(a^2+b^2)/3 with half sizes, the sphere's 2/5 m r^2, both
    // moved to the common centre.
    let c = link.com.x;
    let izz = 48.0 * (0.01 + 0.04) / 3.0
        + 48.0 * (1.0 - c).powi(2)
        + 0.4 * 2.0 * 0.01
        + 2.0 * (1.0 + c).powi(2);
    assert!(
        (link.inertia[(2, 2)] - izz).abs() < 1e-9,
        "{} vs {izz}",
        link.inertia[(2, 2)]
    );
    // The range read in degrees (MJCF's default unit).
    let (lo, hi) = robot.arm_limits()[0];
    assert!((hi - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && lo == -hi);
}

#[test]
fn mesh_geoms_load_with_meshdir_and_scale() {
    let dir = tempfile::tempdir().expect("tmp");
    let meshes = std::fs::canonicalize("tests/fixtures/toy7_description/meshes").expect("fixture");
    let text = format!(
        r#"<mujoco>
      <compiler meshdir="{}"/>
      <asset><mesh name="link" file="link.stl" scale="1 1 0.5"/></asset>
      <worldbody>
        <body name="base">
          <body name="link">
            <joint name="j" axis="0 0 1" range="-90 90"/>
            <geom type="mesh" mesh="link" rgba="0 0 1 1"/>
            <geom type="mesh" mesh="link" contype="0" conaffinity="0"/>
            <site name="tcp" pos="0 0 0.2"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"#,
        meshes.display()
    );
    let path = dir.path().join("arm.xml");
    std::fs::write(&path, text).expect("write");
    let robot = Robot::from_mjcf_file(&path, "tcp", &[], MeshCollision::ConvexHull).expect("loads");
    let link = &robot.bodies[1];
    assert_eq!(link.visuals.len(), 2, "both geoms are drawn");
    assert_eq!(
        link.shapes.len(),
        1,
        "the contype=conaffinity=0 geom does not collide"
    );
    assert!(matches!(link.shapes[0].geometry, Geometry::Mesh { .. }));
    assert_eq!(link.visuals[0].color, [0.0, 0.0, 1.0]);
    assert!(link.mass > 0.0, "mass from the hull's volume");
    assert!(link.inertia.symmetric_eigenvalues().min() > 0.0);
}

#[test]
fn a_held_joint_is_fixed_and_a_mobile_base_is_not_the_arm() {
    let text = r#"<mujoco>
      <worldbody>
        <body name="base">
          <joint name="x" type="slide" axis="1 0 0"/>
          <freejoint name="float"/>
          <geom type="box" size="0.1 0.1 0.1"/>
          <body name="link" pos="0 0 0.2">
            <joint name="j" axis="0 0 1" range="-90 90"/>
            <geom type="sphere" size="0.05"/>
            <site name="tcp" pos="0.3 0 0"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"#;
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("base.xml");
    std::fs::write(&path, text).expect("write");
    let cfg = |fixed: &[&str]| RobotConfig {
        mjcf: path.display().to_string(),
        fixed_joints: fixed.iter().map(|s| s.to_string()).collect(),
        ..RobotConfig::default()
    };
    let robot = Robot::from_config(&cfg(&["x", "float"])).expect("held");
    assert_eq!(robot.dof(), 1);
    let e = Robot::from_config(&cfg(&["float"])).expect_err("slide without range");
    let msg = e.to_string();
    assert!(
        msg.contains("MJCF joint `x`") && msg.contains("robot.fixed_joints"),
        "{msg}"
    );
    let e = Robot::from_config(&cfg(&["x"]))
        .expect_err("free joint")
        .to_string();
    assert!(e.contains("joint `float`") && e.contains("Free"), "{e}");
    let e = Robot::from_config(&cfg(&["x", "float", "nope"])).expect_err("no such joint");
    assert!(e.to_string().contains("robot.fixed_joints[2]"), "{e}");
}

/// Bad input is one line naming the problem.
#[test]
fn bad_mjcf_is_a_one_line_error_naming_the_element() {
    let arm = |body: &str| {
        format!(
            r#"<mujoco><worldbody><body name="base"><body name="link">
            <joint name="j" axis="0 0 1" range="-90 90"/>{body}<site name="tcp"/>
            </body></body></worldbody></mujoco>"#
        )
    };
    let cases: Vec<(String, &str, &[&str])> =
        vec![
        ("<mujoco><worldbody>".into(), "tcp", &["MJCF model", "XML"]),
        (arm(""), "tool", &["MJCF body `tool`", "the TCP link does not exist"]),
        (
            arm(r#"<geom type="ellipsoid" size="0.1 0.2 0.3"/>"#),
            "tcp",
            &["body `link` geom 0", "Ellipsoid geoms are not supported"],
        ),
        (
            arm(r#"<geom type="box" size="0.1 -0.2 0.3"/>"#),
            "tcp",
            &["body `link` geom 0", "box half size y -0.2 must be positive"],
        ),
        (
            arm(r#"<geom name="g" type="mesh" mesh="nothing"/>"#),
            "tcp",
            &["geom `g`", "mesh `nothing` is not an <asset> mesh"],
        ),
        (
            r#"<mujoco><asset><mesh name="m" file="missing.stl"/></asset><worldbody><body name="b">
               <joint name="j" range="-1 1"/><geom type="mesh" mesh="m"/><site name="tcp"/>
               </body></worldbody></mujoco>"#
                .into(),
            "tcp",
            &["MJCF mesh `m`", "missing.stl", "does not exist"],
        ),
        (
            arm(r#"<body name="ball"><joint name="b" type="ball"/><geom size="0.1"/></body>"#),
            "tcp",
            &["joint `b`", "Ball joints are not supported"],
        ),
        (
            r#"<mujoco><worldbody><body name="b"><joint name="j" limited="true"/>
               <geom size="0.1"/><site name="tcp"/></body></worldbody></mujoco>"#
                .into(),
            "tcp",
            &["joint `j`", "limited but has no range"],
        ),
        (
            r#"<mujoco><worldbody><body name="b"><joint name="j" range="1 1"/>
               <geom size="0.1"/><site name="tcp"/></body></worldbody></mujoco>"#
                .into(),
            "tcp",
            &["MJCF joint `j`", "leaves it no motion"],
        ),
    ];
    for (text, tcp, wanted) in cases {
        let e = Robot::from_mjcf_str(&text, tcp)
            .expect_err(&text)
            .to_string();
        assert!(!e.contains('\n'), "{e}");
        for w in wanted {
            assert!(e.contains(w), "{text}\n  gave: {e}\n  without: {w}");
        }
    }
    let both = RobotConfig {
        urdf: "a.urdf".into(),
        mjcf: "a.xml".into(),
        ..RobotConfig::default()
    };
    let e = Robot::from_config(&both).expect_err("both").to_string();
    assert!(
        e.contains("robot.mjcf") && e.contains("set one of the two"),
        "{e}"
    );
    let missing = RobotConfig {
        mjcf: "no/such/arm.xml".into(),
        ..RobotConfig::default()
    };
    let e = Robot::from_config(&missing)
        .expect_err("missing")
        .to_string();
    assert!(e.contains("read MJCF no/such/arm.xml"), "{e}");
}
