use super::*;
use approx_eq::*;

mod approx_eq {
    pub fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }
}

fn robot() -> Robot {
    Robot::load_default().expect("bundled URDF loads")
}

/// Wrist centre = origin of the A5 joint frame (A4, A5, A6 axes meet there).
fn wrist_centre(r: &Robot, q: &[f64]) -> Vector3<f64> {
    r.kinematics.joint_frames(q).0[4].translation.vector
}

#[test]
fn bundled_robot_has_six_arm_joints_two_fingers_and_limits_from_the_datasheet() {
    let r = robot();
    assert_eq!(r.dof(), 6);
    let fingers = r
        .joints
        .iter()
        .filter(|j| j.kind == JointKind::Prismatic)
        .count();
    assert_eq!(fingers, 2);
    let deg = |(lo, hi): (f64, f64)| (lo.to_degrees().round(), hi.to_degrees().round());
    let limits: Vec<_> = r.arm_limits().into_iter().map(deg).collect();
    assert_eq!(
        limits,
        vec![
            (-185.0, 185.0),
            (-175.0, 60.0),
            (-120.0, 170.0),
            (-180.0, 180.0),
            (-125.0, 125.0),
            (-350.0, 350.0)
        ]
    );
    let speeds: Vec<f64> = (0..6)
        .map(|i| r.arm_joint(i).max_velocity.to_degrees().round())
        .collect();
    assert_eq!(speeds, vec![175.0, 158.0, 175.0, 250.0, 250.0, 360.0]);
    let arm_mass: f64 = r.bodies.iter().map(|b| b.mass).sum();
    assert!((500.0..600.0).contains(&arm_mass), "total mass {arm_mass}");
}

#[test]
fn wrist_centre_at_zero_joints_is_2500_out_and_625_up() {
    let r = robot();
    let w = wrist_centre(&r, &[0.0; 6]);
    assert!(
        close(w.x, 2.5, 1e-9) && close(w.y, 0.0, 1e-9) && close(w.z, 0.625, 1e-9),
        "{w:?}"
    );
    // Flange 185 mm further along x, TCP 150 mm beyond the flange along the tool axis.
    let tcp = r.tcp_pose(&[0.0; 6]);
    assert!(
        close(tcp.translation.x, 2.5 + 0.185 + 0.15, 1e-9),
        "{tcp:?}"
    );
    let tool_z = tcp.rotation * Vector3::z();
    assert!(
        close(tool_z.x, 1.0, 1e-9),
        "tool z points out of the flange: {tool_z:?}"
    );
}

#[test]
fn each_joint_moves_about_its_documented_axis_and_sign() {
    let r = robot();
    let d = 0.1;
    // A1 about -z: positive A1 swings the arm towards -y (clockwise seen from above).
    let w = wrist_centre(&r, &[d, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(w.y < -0.2 && close(w.z, 0.625, 1e-9), "A1: {w:?}");
    // A2 about +y: positive A2 lowers the outstretched arm.
    let w = wrist_centre(&r, &[0.0, d, 0.0, 0.0, 0.0, 0.0]);
    assert!(w.z < 0.625 - 0.1 && close(w.y, 0.0, 1e-9), "A2: {w:?}");
    // A3 about +y: positive A3 lowers the forearm; A2 joint stays where it is.
    let w = wrist_centre(&r, &[0.0, 0.0, d, 0.0, 0.0, 0.0]);
    assert!(w.z < 0.625 - 0.05, "A3: {w:?}");
    // A4 about -x and A6 about -x roll the tool about the forearm axis; the wrist centre stays.
    for (i, sign) in [(3usize, -1.0), (5usize, -1.0)] {
        let mut q = [0.0; 6];
        q[i] = d;
        let w = wrist_centre(&r, &q);
        assert!(
            (w - Vector3::new(2.5, 0.0, 0.625)).norm() < 1e-9,
            "A{}: {w:?}",
            i + 1
        );
        let axis = r.kinematics.world_axes(&q)[i];
        assert!(close(axis.x, sign, 1e-9), "A{} axis {axis:?}", i + 1);
    }
    // A5 about +y: positive A5 tips the tool down.
    let tool_z = r.tcp_pose(&[0.0, 0.0, 0.0, 0.0, d, 0.0]).rotation * Vector3::z();
    assert!(tool_z.z < -0.05, "A5: {tool_z:?}");
}

#[test]
fn jacobian_matches_finite_differences() {
    let r = robot();
    let q = [0.3, -1.2, 1.1, 0.4, 0.9, -0.7];
    let (tcp, jac) = r.kinematics.jacobian(&q);
    let h = 1e-6;
    for i in 0..6 {
        let mut qp = q;
        qp[i] += h;
        let tp = r.tcp_pose(&qp);
        let dv = (tp.translation.vector - tcp.translation.vector) / h;
        let dr = (tp.rotation * tcp.rotation.inverse()).scaled_axis() / h;
        for k in 0..3 {
            assert!(
                close(jac[(k, i)], dv[k], 1e-4),
                "linear col {i} row {k}: {} vs {}",
                jac[(k, i)],
                dv[k]
            );
            assert!(
                close(jac[(k + 3, i)], dr[k], 1e-4),
                "angular col {i} row {k}"
            );
        }
    }
}

#[test]
fn body_poses_agree_with_the_kinematic_chain() {
    let r = robot();
    let q = [0.2, -1.0, 1.3, -0.5, 0.7, 0.3];
    let poses = r.body_isometries(&q);
    let tcp = poses[r.tcp_body] * r.tcp_offset;
    assert!((tcp.translation.vector - r.tcp_pose(&q).translation.vector).norm() < 1e-12);
    assert_eq!(r.visual_bodies().len(), r.bodies.len());
}

const MINIMAL: &str = r#"<robot name="two_link">
  <link name="base"/>
  <link name="l1"><collision><geometry><box size="0.1 0.1 0.5"/></geometry></collision></link>
  <link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/></joint>
</robot>"#;

#[test]
fn any_serial_urdf_loads() {
    let r = Robot::from_urdf_str(MINIMAL, "l2").expect("loads");
    assert_eq!(r.dof(), 2);
    assert!(r.arm_joint(1).upper.is_infinite());
    assert!(close(r.tcp_pose(&[0.0, 0.0]).translation.z, 0.5, 1e-12));
}

/// The one-line error `Robot::from_urdf_str(text, "l2")` must give.
fn refusal(text: &str) -> String {
    match Robot::from_urdf_str(text, "l2") {
        Ok(_) => panic!("loaded, but must be refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_or_unsupported_urdf_names_the_element() {
    let cases = [
        ("<robot name=\"x\"><link name=\"a\"/>", "malformed"),
        (
            &MINIMAL.replace("<box size=\"0.1 0.1 0.5\"/>", "<mesh filename=\"l1.stl\"/>") as &str,
            "link `l1` collision 0",
        ),
        (
            &MINIMAL.replace("<parent link=\"l1\"/>", "<parent link=\"nope\"/>"),
            "joint `j2`",
        ),
        (
            &MINIMAL.replace("type=\"continuous\"", "type=\"floating\""),
            "joint `j2`",
        ),
        (
            &MINIMAL.replace("lower=\"-1\" upper=\"1\"", "lower=\"1\" upper=\"-1\""),
            "joint `j1`",
        ),
        (
            &MINIMAL.replace("axis xyz=\"0 0 1\"", "axis xyz=\"0 0 0\""),
            "joint `j1`",
        ),
        // Two joints of one name: a <mimic> naming it could follow either.
        (
            &MINIMAL.replace("joint name=\"j2\"", "joint name=\"j1\""),
            "joint `j1`: defined twice",
        ),
    ];
    for (text, needle) in cases {
        let e = refusal(text);
        assert!(e.contains(needle), "expected `{needle}` in: {e}");
    }
    let e = Robot::from_urdf_str(MINIMAL, "missing")
        .expect_err("no tcp")
        .to_string();
    assert!(e.contains("link `missing`"), "{e}");
}

#[test]
fn regression_a_revolute_joint_without_limits_is_refused_not_frozen() {
    // A missing <limit> reads as lower = upper = 0: the joint counted as an arm joint
    // that could never move.
    let text = MINIMAL.replace(
        "<limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/>",
        "",
    );
    let e = refusal(&text);
    assert!(
        e.contains("joint `j1`") && e.contains("no range of motion"),
        "{e}"
    );
}

/// [`MINIMAL`] with link `l1` given mass `mass` and the inertia `ixy`, `izz` (the other
/// moments 1e-4, the other products 0).
fn with_l1_inertia(mass: &str, ixy: &str, izz: &str) -> String {
    MINIMAL.replace(
        "<link name=\"l1\">",
        &format!("<link name=\"l1\"><inertial><mass value=\"{mass}\"/><inertia ixx=\"1e-4\" ixy=\"{ixy}\" ixz=\"0\" iyy=\"1e-4\" iyz=\"0\" izz=\"{izz}\"/></inertial>"),
    )
}

#[test]
fn regression_an_inertia_that_is_not_positive_definite_is_refused() {
    // Positive diagonals, but the products make one principal moment negative
    // (eigenvalues 3e-4, 1e-4 and -1e-4): the physics would have clamped it to zero.
    let inertial = |ixy: &str| with_l1_inertia("1", ixy, "1e-4");
    let e = refusal(&inertial("2e-4"));
    assert!(
        e.contains("link `l1`") && e.contains("not positive definite"),
        "{e}"
    );
    let e = refusal(&inertial("nan"));
    assert!(e.contains("link `l1`"), "{e}");
    Robot::from_urdf_str(&inertial("5e-5"), "l2").expect("a valid tensor with products");
}

#[test]
fn regression_links_on_a_cycle_off_the_tcp_path_are_refused_not_dropped() {
    let text = MINIMAL.replace(
        "</robot>",
        r#"<link name="b"/><link name="c"/>
  <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
  <joint name="cb" type="fixed"><parent link="c"/><child link="b"/></joint>
</robot>"#,
    );
    let e = refusal(&text);
    assert!(
        e.contains("cycle") && (e.contains("link `b`") || e.contains("link `c`")),
        "{e}"
    );
}

#[test]
fn regression_the_grasp_task_refuses_grippers_it_would_drive_the_wrong_way() {
    robot()
        .check_parallel_gripper(0.04)
        .expect("the bundled gripper: open at 0, closing with positive travel");
    // The Panda's kind of hand: fingers together at 0, opening with positive travel.
    // The task used to run it, its "close" opening the hand.
    let hand = MINIMAL.replace(
        "</robot>",
        r#"<link name="left"/><link name="right"/>
  <joint name="left_finger" type="prismatic"><parent link="l2"/><child link="left"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="right_finger" type="prismatic"><parent link="l2"/><child link="right"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
</robot>"#,
    );
    let r = Robot::from_urdf_str(&hand, "l2").expect("loads");
    assert_eq!(r.finger_joints().len(), 2);
    let e = r
        .check_parallel_gripper(0.04)
        .expect_err("inverted")
        .to_string();
    assert!(e.contains("task.kind") && e.contains("left_finger"), "{e}");
    // No fingers at all: the pick could never close on the brick.
    let bare = Robot::from_urdf_str(MINIMAL, "l2").expect("loads");
    let e = bare
        .check_parallel_gripper(0.04)
        .expect_err("no fingers")
        .to_string();
    assert!(e.contains("0 prismatic finger joints"), "{e}");
}

#[test]
fn regression_zero_inertia_of_a_massive_link_is_rejected_not_simulated_into_nan() {
    let e = refusal(&with_l1_inertia("0.15", "0", "0.0"));
    assert!(e.contains("link `l1`") && e.contains("inertia"), "{e}");
}

/// [`MINIMAL`] with a link `pointer` on `l1`, off the arm, turned by `pointer_joint`
/// (about z, +-2 rad) whose element ends with `mimic` (XML, or "").
fn with_pointer(mimic: &str) -> String {
    MINIMAL.replace(
        "</robot>",
        &format!(
            r#"<link name="pointer"/>
  <joint name="pointer_joint" type="revolute"><parent link="l1"/><child link="pointer"/>
    <origin xyz="0.1 0 0.25"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>{mimic}</joint>
</robot>"#
        ),
    )
}

#[test]
fn a_joint_off_the_arm_with_mimic_follows_its_leader() {
    let text = with_pointer(r#"<mimic joint="j2" multiplier="-0.5" offset="0.25"/>"#);
    let r = Robot::from_urdf_str(&text, "l2").expect("loads");
    assert_eq!(r.dof(), 2, "a follower is no degree of freedom of the arm");
    let p = r
        .joints
        .iter()
        .position(|j| j.name == "pointer_joint")
        .expect("pointer");
    let mimic = Mimic {
        leader: r.arm_joints[1],
        multiplier: -0.5,
        offset: 0.25,
    };
    assert_eq!(r.joints[p].mimic, Some(mimic));
    assert!(close(
        r.joint_values(&[0.3, 0.8])[p],
        -0.5 * 0.8 + 0.25,
        1e-12
    ));
    // Within its own limits: -0.5 * -5 + 0.25 = 2.75 is held at the upper limit, 2.
    assert!(close(r.joint_values(&[0.0, -5.0])[p], 2.0, 1e-12));
    // The URDF's defaults: multiplier 1, offset 0. The pointer turns about z on a link
    // turned about z: the body poses add the two angles.
    let r = Robot::from_urdf_str(&with_pointer(r#"<mimic joint="j1"/>"#), "l2").expect("loads");
    let p = r
        .joints
        .iter()
        .position(|j| j.name == "pointer_joint")
        .expect("pointer");
    assert_eq!(
        r.joints[p].mimic.map(|m| (m.multiplier, m.offset)),
        Some((1.0, 0.0))
    );
    let pointer = r.body_isometries(&[0.3, 0.0])[r.joints[p].child];
    assert!(close(pointer.rotation.angle(), 0.6, 1e-12), "{pointer}");
}

#[test]
fn a_mimic_that_cannot_be_followed_is_refused_by_name() {
    let second_follower = |of: &str| {
        with_pointer(r#"<mimic joint="j1"/>"#).replace(
            "</robot>",
            &format!(
                r#"<link name="p2"/><joint name="p2_joint" type="revolute"><parent link="l1"/>
    <child link="p2"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/>
    <mimic joint="{of}"/></joint>
  <link name="plate"/><joint name="plate_fixed" type="fixed"><parent link="l1"/><child link="plate"/></joint>
</robot>"#
            ),
        )
    };
    let cases = [
        (
            with_pointer(r#"<mimic joint="nope"/>"#),
            "pointer_joint",
            "no joint has that name",
        ),
        (
            with_pointer(r#"<mimic joint="pointer_joint"/>"#),
            "pointer_joint",
            "itself",
        ),
        (
            with_pointer(r#"<mimic joint="j1" multiplier="nan"/>"#),
            "pointer_joint",
            "not finite",
        ),
        (
            second_follower("pointer_joint"),
            "p2_joint",
            "chains of <mimic>",
        ),
        (second_follower("plate_fixed"), "p2_joint", "fixed"),
        // An arm joint that follows another: the arm would have a degree of freedom
        // the policy could not move on its own.
        (
            MINIMAL.replace(
                r#"<axis xyz="0 1 0"/></joint>"#,
                r#"<axis xyz="0 1 0"/><mimic joint="j1"/></joint>"#,
            ),
            "j2",
            "coupled arm joints",
        ),
    ];
    for (text, joint, needle) in cases {
        let e = refusal(&text);
        assert!(
            e.contains(&format!("joint `{joint}`")) && e.contains(needle),
            "expected joint `{joint}` and `{needle}` in: {e}"
        );
    }
    Robot::from_urdf_str(&second_follower("j1"), "l2").expect("two followers of one leader");
}

/// MINIMAL with a hand below `l2`: a palm, two fingers closed at 0 (the Panda's kind)
/// and a grasp frame, all of which a mounted gripper replaces.
fn arm_with_hand() -> String {
    MINIMAL.replace(
        "</robot>",
        r#"<link name="palm"><inertial><mass value="0.5"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
  <link name="left"/><link name="right"/><link name="grasp_frame"/>
  <joint name="palm_fixed" type="fixed"><parent link="l2"/><child link="palm"/></joint>
  <joint name="left_finger" type="prismatic"><parent link="palm"/><child link="left"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="right_finger" type="prismatic"><parent link="palm"/><child link="right"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="grasp_fixed" type="fixed"><parent link="palm"/><child link="grasp_frame"/>
    <origin xyz="0 0 0.1"/></joint>
</robot>"#,
    )
}

fn mount_at(link: &str, z_m: f64) -> Mount<'_> {
    Mount {
        link,
        xyz_m: [0.0, 0.0, z_m],
        rpy_rad: [0.0; 3],
    }
}

#[test]
fn a_mounted_gripper_replaces_the_arms_own_hand() {
    let arm = arm_with_hand();
    let hand = Robot::from_urdf_str(&arm, "grasp_frame").expect("the arm with its hand");
    assert!(hand.check_parallel_gripper(0.04).is_err(), "closed at 0");
    let r = Robot::from_urdf_parts(&arm, DEFAULT_GRIPPER_URDF, &mount_at("l2", 0.02), "tcp")
        .expect("mounts");
    let links: Vec<&str> = r
        .bodies
        .iter()
        .flat_map(|b| b.merged_links.iter().map(String::as_str))
        .collect();
    for gone in ["palm", "left", "right", "grasp_frame"] {
        assert!(!links.contains(&gone), "{gone} is still there: {links:?}");
    }
    let fingers: Vec<&str> = r
        .finger_joints()
        .iter()
        .map(|&j| r.joints[j].name.as_str())
        .collect();
    assert_eq!(fingers, ["finger_left_joint", "finger_right_joint"]);
    r.check_parallel_gripper(0.04)
        .expect("the 2FGP20 closes with positive travel");
    assert_eq!(r.dof(), 2, "the gripper adds no arm joint");
    // l2 is 0.5 m up at zero angles; the mount adds 20 mm and the gripper's TCP 150 mm.
    let tcp = r.tcp_pose(&[0.0, 0.0]).translation.vector;
    assert!(close(tcp.z, 0.5 + 0.02 + 0.15, 1e-12), "{tcp}");
    // The mass moved with the hand: the palm's 0.5 kg is gone, the gripper's 2.8 kg came.
    let mass: f64 = r.bodies.iter().map(|b| b.mass).sum();
    assert!(close(mass, 2.8, 1e-9), "{mass}");
}

#[test]
fn a_gripper_that_cannot_be_mounted_is_refused_by_name() {
    let arm = arm_with_hand();
    let refused =
        |gripper: &str, mount: Mount| match Robot::from_urdf_parts(&arm, gripper, &mount, "tcp") {
            Ok(_) => panic!("mounted, but must be refused"),
            Err(e) => e.to_string(),
        };
    let e = refused(DEFAULT_GRIPPER_URDF, mount_at("flange", 0.0));
    assert!(
        e.contains("robot.gripper.mount") && e.contains("`flange`") && e.contains("l2"),
        "{e}"
    );
    let e = refused(DEFAULT_GRIPPER_URDF, mount_at("l2", f64::NAN));
    assert!(e.contains("finite"), "{e}");
    // A gripper link named as one of the arm's.
    let clash = DEFAULT_GRIPPER_URDF.replace("\"finger_left\"", "\"l1\"");
    let e = refused(&clash, mount_at("l2", 0.0));
    assert!(e.contains("`l1` is also a link of the arm"), "{e}");
    // Two roots: a gripper that does not hang together.
    let loose = DEFAULT_GRIPPER_URDF.replace("</robot>", "<link name=\"spare\"/></robot>");
    let e = refused(&loose, mount_at("l2", 0.0));
    assert!(e.contains("one root link") && e.contains("spare"), "{e}");
}

#[test]
fn a_gripper_of_its_own_file_finds_its_meshes_beside_it() {
    let dir = std::env::temp_dir().join(format!("brickgrasp-mount-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("meshes")).expect("dir");
    // A unit tetrahedron as the palm's collision mesh, beside the gripper's file.
    std::fs::write(
        dir.join("meshes/palm.obj"),
        "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .expect("mesh");
    let gripper = DEFAULT_GRIPPER_URDF.replace(
        "<collision>\n      <origin xyz=\"0 0 0.045\" rpy=\"0 0 0\"/>\n      <geometry><box size=\"0.1 0.16 0.09\"/></geometry>",
        "<collision>\n      <origin xyz=\"0 0 0.045\" rpy=\"0 0 0\"/>\n      <geometry><mesh filename=\"meshes/palm.obj\"/></geometry>",
    );
    assert_ne!(gripper, DEFAULT_GRIPPER_URDF, "the palm's collision box");
    std::fs::write(dir.join("gripper.urdf"), &gripper).expect("gripper");
    let cfg = crate::config::RobotConfig {
        gripper: crate::config::GripperMountConfig {
            urdf: dir.join("gripper.urdf").display().to_string(),
            ..Default::default()
        },
        ..Default::default()
    };
    // Run from another folder: the mesh path is relative to the gripper's file.
    let r = Robot::from_config(&cfg).expect("the mesh resolves from the gripper's folder");
    let palm = r
        .bodies
        .iter()
        .find(|b| b.merged_links.iter().any(|l| l == "gripper_body"))
        .expect("palm");
    assert!(palm
        .shapes
        .iter()
        .any(|s| matches!(s.geometry, Geometry::Mesh { .. })));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_bundled_arm_carries_the_gripper_on_its_flange_unless_told_otherwise() {
    let with = robot();
    assert_eq!(with.finger_joints().len(), 2);
    assert_eq!(with.name, "kuka_kr50_r2500+onrobot_2fgp20");
    let bare = Robot::from_config(&crate::config::RobotConfig {
        tcp_link: "tool0".into(),
        gripper: crate::config::GripperMountConfig {
            mount: Some(String::new()),
            ..Default::default()
        },
        ..Default::default()
    })
    .expect("the arm alone");
    assert!(bare.finger_joints().is_empty());
    let q = [0.1, -0.7, 0.9, 0.2, 0.6, -0.3];
    // The TCP is 150 mm out along the flange's z.
    let (flange, tcp) = (bare.tcp_pose(&q), with.tcp_pose(&q));
    let expected = flange * Isometry3::translation(0.0, 0.0, 0.15);
    assert!((tcp.translation.vector - expected.translation.vector).norm() < 1e-12);
}
