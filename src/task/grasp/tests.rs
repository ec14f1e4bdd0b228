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
    assert_eq!(env.obs_dim(), cfg.task.observation.dim_for(6) + GRASP_EXTRA_OBS);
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
