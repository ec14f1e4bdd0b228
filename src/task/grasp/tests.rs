use super::*;

/// The default config with the grasp task, and the bundled robot.
fn grasp_setup() -> (Config, Arc<Robot>) {
    let cfg = Config {
        task: crate::config::TaskConfig {
            kind: TaskKind::Grasp,
            ..Default::default()
        },
        ..Default::default()
    };
    (cfg, Arc::new(Robot::load_default().expect("robot")))
}

#[test]
fn phase_round_trips_through_the_one_hot_block() {
    for p in &Phase::ALL[..Phase::COUNT] {
        let mut v = [0.0f32; Phase::COUNT];
        v[p.index()] = 1.0;
        assert_eq!(Phase::from_one_hot(&v), *p);
    }
    assert_eq!(Phase::Reach.next(), Phase::Approach);
    assert_eq!(Phase::Hold.next(), Phase::Done);
}

#[test]
fn grasp_frame_is_on_the_tool_axis_of_the_pregrasp_at_the_configured_depth() {
    let (cfg, robot) = grasp_setup();
    let env = GraspEnv::new(robot, &cfg, 7).expect("env");
    let brick = env.target().brick;
    // In the brick frame: the pre-grasp over the centre at 200 mm, the grasp frame at
    // the top face (65 mm) minus the 30 mm depth.
    let pre = (brick.inverse() * env.pregrasp).translation.vector * 1000.0;
    let grasp = (brick.inverse() * env.grasp_frame).translation.vector * 1000.0;
    assert!(
        (pre - Vector3::new(107.5, 51.25, 200.0)).norm() < 1e-6,
        "{pre}"
    );
    assert!(
        (grasp - Vector3::new(107.5, 51.25, 35.0)).norm() < 1e-6,
        "{grasp}"
    );
    // The lift pose is the grasp frame 100 mm higher in the world.
    let lift = env.lift_pose.translation.vector - env.grasp_frame.translation.vector;
    assert!((lift - Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-9);
    assert_eq!(
        env.obs_dim(),
        cfg.task.observation.dim_for(6) + GRASP_EXTRA_OBS
    );
    assert_eq!(env.act_dim(), 7);
    // The brick is dynamic and weighs what the density says.
    let mass = env.world().brick_mass();
    let expected = cfg.grasp.brick_mass_kg(cfg.task.brick_size_mm);
    assert!(
        (mass - expected).abs() < 1e-3 && (2.9..3.3).contains(&mass),
        "{mass}"
    );
}

#[test]
fn the_reward_is_the_reach_tasks_cost_towards_the_phase_target() {
    let (cfg, robot) = grasp_setup();
    let mut env = GraspEnv::new(robot, &cfg, 11).expect("env");
    let step = env.step(&vec![0.0; env.act_dim()]);
    assert_eq!(env.phase(), Phase::Reach);
    let (d, theta) = env.errors();
    let (cd, cr) = reward::cost_parts(&cfg.task, d, theta);
    assert!(
        (f64::from(step.reward) + cd + cr).abs() < 1e-5,
        "{} vs {}",
        step.reward,
        -(cd + cr)
    );
    // Far from the pre-grasp pose the cost is well below zero.
    assert!(step.reward < -0.5, "{}", step.reward);
}

#[test]
fn regression_the_pick_reads_the_arms_dof_from_the_robot_not_six() {
    // The bundled arm with a seventh joint: the flange turns about its own axis (a
    // redundant roll, as a 7-joint arm has one to spare), the gripper mounted after it.
    let flange = r#"<joint name="flange_tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>"#;
    assert!(crate::robot::DEFAULT_ARM_URDF.contains(flange));
    let arm = crate::robot::DEFAULT_ARM_URDF.replace(
        flange,
        &flange
            .replace("type=\"fixed\"", "type=\"revolute\"")
            .replace(
                "</joint>",
                "<axis xyz=\"0 0 1\"/><limit lower=\"-3\" upper=\"3\" effort=\"100\" velocity=\"6\"/></joint>",
            ),
    );
    let mount = crate::robot::Mount {
        link: crate::config::DEFAULT_MOUNT_LINK,
        xyz_m: [0.0; 3],
        rpy_rad: [0.0; 3],
    };
    let robot = Arc::new(
        Robot::from_urdf_parts(&arm, crate::robot::DEFAULT_GRIPPER_URDF, &mount, "tcp")
            .expect("seven joints"),
    );
    assert_eq!(robot.dof(), 7);
    let (mut cfg, _) = grasp_setup();
    cfg.task.initial_joints_deg.push(0.0);
    let mut env = GraspEnv::new(robot.clone(), &cfg, 3).expect("env");
    // It used to take six joint actions and read the seventh joint as the gripper.
    assert_eq!(env.act_dim(), 8);
    assert_eq!(
        env.obs_dim(),
        cfg.task.observation.dim_for(7) + GRASP_EXTRA_OBS
    );
    use crate::policy::Policy;
    let mut policy = GraspPolicy::new(robot, &cfg, None);
    let mut obs = env.reset();
    for _ in 0..cfg.grasp.max_steps {
        let action = policy.act(&obs, 1, true).expect("act");
        assert_eq!(action.len(), 8);
        let step = env.step(&action);
        obs = step.obs;
        if step.terminated || step.truncated {
            break;
        }
    }
    assert!(
        env.episode().success,
        "the scripted pick on seven joints: {:?}",
        env.episode()
    );
}

#[test]
fn regression_a_lift_that_leaves_the_brick_behind_is_not_done() {
    // The lift used to be judged on the TCP alone, so an arm that let go of the brick
    // and rose to the lift pose completed the lift and the hold, and was paid for both.
    use crate::policy::Policy;
    let (cfg, robot) = grasp_setup();
    let mut env = GraspEnv::new(robot.clone(), &cfg, 5).expect("env");
    let mut policy = GraspPolicy::new(robot, &cfg, None);
    let mut obs = env.reset();
    let gripper = env.act_dim() - 1;
    let (mut tcp_mm, mut brick_mm) = (f64::MAX, 0.0);
    for _ in 0..cfg.grasp.max_steps {
        let mut action = policy.act(&obs, 1, true).expect("act");
        if env.phase() == Phase::Lift {
            // The scripted arm goes on to the lift pose with the fingers open.
            action[gripper] = -1.0;
            let tcp = env.reach.tcp_pose().translation.vector;
            tcp_mm = (tcp - env.lift_pose.translation.vector).norm() * 1000.0;
            brick_mm = env.lift_error().expect("lifting") * 1000.0;
        }
        let step = env.step(&action);
        obs = step.obs;
        if step.terminated || step.truncated {
            break;
        }
    }
    assert!(
        tcp_mm < cfg.grasp.lift_tolerance_mm,
        "the TCP got there: {tcp_mm} mm"
    );
    // The fingers take a moment to open, so the brick rises a little and falls back.
    assert!(
        brick_mm > 4.0 * cfg.grasp.lift_tolerance_mm,
        "the brick stayed behind: {brick_mm} mm"
    );
    assert_eq!(env.episode().phase, Phase::Lift, "{:?}", env.episode());
    assert!(!env.episode().success);
}

#[test]
fn randomized_episodes_get_their_own_brick_but_keep_the_nominal_plan() {
    let (cfg, robot) = grasp_setup();
    let mut on = cfg.clone();
    on.randomize.enabled = true;
    let nominal = GraspEnv::new(robot.clone(), &cfg, 11).expect("env");
    let mut env = GraspEnv::new(robot, &on, 11).expect("env");
    // The same target and plan as the nominal world of the same seed.
    assert_eq!(env.target().brick, nominal.target().brick);
    assert_eq!(env.pregrasp, nominal.pregrasp);
    let nominal_mass = nominal.world().brick_mass();
    let mut masses = vec![env.world().brick_mass()];
    for _ in 0..4 {
        env.reset();
        masses.push(env.world().brick_mass());
    }
    for m in &masses {
        let x = m / nominal_mass;
        assert!((0.7 - 1e-3..=1.3 + 1e-3).contains(&x), "mass x{x}");
    }
    // Every episode its own brick, the first one included.
    assert!((masses[0] - nominal_mass).abs() > 1e-6, "{masses:?}");
    assert!(
        masses.windows(2).all(|w| (w[0] - w[1]).abs() > 1e-6),
        "{masses:?}"
    );
    // The observed joint angles carry noise; the nominal world's are the true ones.
    let dof = 6;
    let q_true = env.world().joint_angles();
    let obs = env.observe();
    let off: Vec<f64> = (0..dof).map(|i| f64::from(obs[i]) - q_true[i]).collect();
    assert!(off.iter().any(|d| d.abs() > 1e-7), "{off:?}");
    assert!(off.iter().all(|d| d.abs() < 1f64.to_radians()), "{off:?}");
    let obs = nominal.observe();
    let q = nominal.world().joint_angles();
    assert!((0..dof).all(|i| (f64::from(obs[i]) - q[i]).abs() < 1e-6));
}
