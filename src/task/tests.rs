use super::*;
use crate::config::{CollisionResponse, Config, ObservationMode, RotationMetric, TaskConfig};
use crate::env::VecEnv;
use crate::env::{Env, Step, StepInfo};
use crate::eval;
use crate::robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

fn cfg() -> Config {
    Config::default()
}

/// The default config observing in `mode`, an env of it at `seed`, and its first
/// observation.
fn first_observation(mode: ObservationMode, seed: u64) -> (Config, ReachEnv, Vec<f32>) {
    let mut c = cfg();
    c.task.observation = mode;
    let mut env = make_env(&c, seed).expect("env");
    let obs = env.reset();
    (c, env, obs)
}

#[test]
fn target_at_zero_angles_matches_the_initial_tool_orientation() {
    let c = cfg();
    let robot = Robot::load_default().expect("robot");
    let q0: Vec<f64> = c.task.initial_joints_rad();
    let tcp = robot.tcp_pose(&q0);
    let t = Target::new(
        Vector3::new(1.0, 0.5, 0.3),
        0.0,
        0.0,
        Vector3::new(0.0, 0.0, 0.2),
    );
    let err = rotation_error(RotationMetric::Geodesic, &tcp.rotation, &t.grasp.rotation);
    assert!(err < 1e-9, "{err}");
    // 200 mm along the brick's z (up, for a flat brick) from the corner.
    assert!((t.grasp.translation.vector - Vector3::new(1.0, 0.5, 0.5)).norm() < 1e-12);
    // The approach axis points into the brick.
    let approach = t.grasp.rotation * Vector3::z();
    assert!((approach - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
}

#[test]
fn altitude_turns_the_brick_about_its_x_axis_after_azimuth_about_z() {
    let t = Target::new(
        Vector3::zeros(),
        -std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_2,
        Vector3::new(0.0, 0.0, 0.2),
    );
    // Brick z = Rz(-90) Rx(90) z = Rz(-90) (0,-1,0) = (-1, 0, 0).
    let bz = t.brick.rotation * Vector3::z();
    assert!((bz - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12, "{bz:?}");
    let back = Target::grasp_from_observation([0.0; 3], t.angles);
    assert!(rotation_error(RotationMetric::Geodesic, &back.rotation, &t.grasp.rotation) < 1e-12);
}

#[test]
fn geodesic_error_treats_q_and_minus_q_alike_and_study_metric_ignores_roll() {
    let a = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let neg = UnitQuaternion::new_unchecked(-a.into_inner());
    assert!(rotation_error(RotationMetric::Geodesic, &a, &neg) < 1e-7);
    let roll = a * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5);
    assert!((rotation_error(RotationMetric::Geodesic, &a, &roll) - 0.5).abs() < 1e-9);
    assert!(rotation_error(RotationMetric::StudyAzimuthAltitude, &a, &roll) < 1e-9);
}

fn study_task() -> TaskConfig {
    TaskConfig {
        reward: crate::config::Objective::Study,
        ..TaskConfig::default()
    }
}

#[test]
fn reward_has_the_studys_bonuses_and_penalty() {
    let t = study_task();
    let far = reward(&t, 2.0, 1.0, false, false);
    assert!(far.total < 0.0 && !far.success);
    let near = reward(&t, 0.05, 5f64.to_radians(), false, false);
    assert!(near.distance > 0.0 && near.rotation > 0.0);
    let at = reward(&t, 0.005, 5f64.to_radians(), false, false);
    assert!(at.success);
    assert!((at.total - (0.5 * (at.distance + at.rotation) + 0.2 + 1.0)).abs() < 1e-12);
    let limit = reward(&t, 0.005, 5f64.to_radians(), true, false);
    assert!((at.total - limit.total - 1.0).abs() < 1e-12);
    // Reward grows as the tool nears the target.
    assert!(reward(&t, 0.1, 0.1, false, false).total > reward(&t, 0.2, 0.1, false, false).total);
    assert!(reward(&t, 0.1, 0.1, false, false).total > reward(&t, 0.1, 0.2, false, false).total);
}

#[test]
fn cost_objective_is_never_positive_before_success_and_pays_success() {
    let t = TaskConfig::default();
    assert_eq!(t.reward, crate::config::Objective::Cost);
    // Not positive anywhere outside the success region, from 3 m / 180 deg down to it.
    for d_mm in [3000.0, 2000.0, 500.0, 100.0, 20.0, 10.5, 10.0] {
        for t_deg in [180.0, 90.0, 15.0, 1.0, 0.0] {
            let r = reward(&t, d_mm / 1000.0, f64::to_radians(t_deg), false, false);
            if !r.success {
                assert!(r.total <= 0.0, "{d_mm} mm {t_deg} deg: {}", r.total);
            }
        }
    }
    // Success beats hovering: the success step alone is worth more than 0, which is
    // more than any discounted sum of non-positive steps.
    let worst_success = reward(&t, 0.00999, f64::to_radians(14.99), false, false);
    assert!(worst_success.success);
    assert!(worst_success.total > 0.15, "{}", worst_success.total);
    assert!(reward::max_cost_at_success(&t) < t.success_reward);
    // A useful gradient at both ends: 2 m vs 1.9 m, 2 mm vs 1 mm, 180 vs 170 deg, 2 vs 1 deg.
    let r =
        |d_mm: f64, t_deg: f64| reward(&t, d_mm / 1000.0, t_deg.to_radians(), false, false).total;
    assert!(r(1900.0, 90.0) - r(2000.0, 90.0) > 0.09);
    assert!(r(11.0, 16.0) - r(12.0, 16.0) > 0.01);
    assert!(r(500.0, 170.0) - r(500.0, 180.0) > 0.08);
    // Inside the success region the fine terms still pay precision.
    assert!(r(1.0, 1.0) - r(2.0, 2.0) > 0.02);
    // A precision reward pays landing deep inside the thresholds.
    let precise = TaskConfig {
        success_precision_reward: 2.0,
        ..t.clone()
    };
    let edge = reward(&precise, 0.0099, f64::to_radians(14.9), false, false).total;
    let centre = reward(&precise, 0.001, f64::to_radians(1.0), false, false).total;
    let plain_centre = reward(&t, 0.001, f64::to_radians(1.0), false, false).total;
    assert!(
        centre - plain_centre > 1.8 && centre - edge > 2.0,
        "{edge} {centre}"
    );
    // The joint-limit penalty applies under both objectives.
    let free = reward(&t, 0.3, 0.3, false, false).total;
    let limit = reward(&t, 0.3, 0.3, true, false).total;
    assert!((free - limit - t.joint_limit_penalty).abs() < 1e-12);
}

/// Regression for the study objective's trap: near the target, a discounted stream of
/// hovering steps is worth far more than succeeding, while the cost objective reverses it.
#[test]
fn study_objective_pays_hovering_more_than_success_and_cost_does_not() {
    let gamma: f64 = 0.99;
    let hover_value = |t: &TaskConfig| {
        let r = reward(t, 0.012, 5f64.to_radians(), false, false);
        assert!(!r.success);
        r.total * (1.0 - gamma.powi(300)) / (1.0 - gamma)
    };
    let success_value = |t: &TaskConfig| reward(t, 0.009, 5f64.to_radians(), false, false).total;
    let study = study_task();
    assert!(hover_value(&study) > 50.0 * success_value(&study));
    let cost = TaskConfig::default();
    assert!(success_value(&cost) > 0.0 && hover_value(&cost) < 0.0);
}

#[test]
fn observation_holds_angles_target_position_and_rotation() {
    let (c, env, obs) = first_observation(ObservationMode::Study, 5);
    assert_eq!(
        obs.len(),
        12,
        "the study's layout on the KR 50: 6 angles, 6 goal values"
    );
    for (o, d) in obs[..6].iter().zip(c.task.initial_joints_deg) {
        assert!((f64::from(*o) - d.to_radians()).abs() < 1e-4);
    }
    let g = env.target().grasp.translation.vector;
    assert!((f64::from(obs[6]) - g.x).abs() < 1e-6 && (f64::from(obs[8]) - g.z).abs() < 1e-6);
    let [rx, ry, rz] = env.target().angles;
    assert!(
        (0.0..=std::f64::consts::FRAC_PI_2 + 1e-9).contains(&rx)
            && ry == 0.0
            && (-std::f64::consts::FRAC_PI_2 - 1e-9..=0.0).contains(&rz)
    );
}

#[test]
fn time_limit_truncates_without_terminating() {
    let mut c = cfg();
    c.task.max_steps = 3;
    let mut env = make_env(&c, 1).expect("env");
    env.reset();
    let mut last = None;
    for _ in 0..3 {
        last = Some(env.step(&[0.0; 6]));
    }
    let s = last.expect("stepped");
    assert!(s.truncated && !s.terminated);
}

#[test]
fn leaving_a_joint_range_is_clamped_and_penalised() {
    let mut c = cfg();
    c.task.initial_joints_deg[4] = 124.0;
    let mut env = make_env(&c, 1).expect("env");
    env.reset();
    let s = env.step(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    assert!(s.info.joint_limit);
    assert!(env.world().joint_targets()[4] <= env.robot().arm_limits()[4].1);
    let mut fresh = make_env(&c, 1).expect("env");
    fresh.reset();
    let free = fresh.step(&[0.0; 6]);
    assert!(
        (free.reward - s.reward - 1.0).abs() < 0.05,
        "{} vs {}",
        free.reward,
        s.reward
    );
}

/// Step two worlds in the same state, one with `a`, the other with `b`, three times:
/// every bit of the outcome must agree.
fn assert_same_steps(a: &[f32], b: &[f32]) {
    let mut world_a = make_env(&cfg(), 2).expect("env");
    let mut world_b = make_env(&cfg(), 2).expect("env");
    world_a.reset();
    world_b.reset();
    let bits = |s: &Step| {
        s.obs
            .iter()
            .chain(std::iter::once(&s.reward))
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    for _ in 0..3 {
        let (sa, sb) = (world_a.step(a), world_b.step(b));
        assert!(sa.obs.iter().all(|v| v.is_finite()) && !sa.info.unstable);
        assert_eq!(bits(&sa), bits(&sb));
        assert_eq!(sa.info, sb.info);
    }
}

#[test]
fn nan_actions_are_treated_as_zero() {
    let mut nan_action = [f32::NAN; 6];
    nan_action[3] = f32::INFINITY * 0.0;
    assert_same_steps(&nan_action, &[0.0; 6]);
}

#[test]
fn regression_infinite_actions_are_clamped_like_any_other_out_of_range_action() {
    // An infinity used to count as NaN (zero) while 1e30 counted as 1.
    assert_same_steps(
        &[f32::INFINITY, f32::NEG_INFINITY, 0.0, 0.0, 0.0, 0.0],
        &[1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
    );
}

/// Six revolute joints, bent at zero like most industrial arms' descriptions: the upper
/// arm stands up from the shoulder (0.6 m), the forearm points forward (0.6 m), then a
/// 0.1 m wrist and a 0.2 m tool.
const L_SHAPED_ARM: &str = r#"<robot name="l_arm">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>
  <link name="l4"/><link name="l5"/><link name="l6"/><link name="tcp"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.6"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.6 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="flange" type="fixed"><parent link="l6"/><child link="tcp"/><origin xyz="0.1 0 0"/></joint>
</robot>"#;

#[test]
fn regression_a_six_joint_arm_bent_at_zero_is_not_refused_targets_it_reaches() {
    // The reach of a 6-joint arm was its shoulder-to-wrist distance at zero, 0.92 m
    // here instead of the 1.3 m its links stretch to, so a reachable range was refused.
    let robot = crate::robot::Robot::from_urdf_str(L_SHAPED_ARM, "tcp").expect("robot");
    let mut task = cfg().task;
    // 1.4 m out at shoulder height: 1.2 m from the shoulder once the 0.2 m grasp offset
    // is taken off, within 1.3 m of links plus the 0.2 m tool.
    task.corner_x_mm = [1400.0, 1400.0];
    task.corner_y_mm = [0.0, 0.0];
    task.corner_z_mm = [400.0, 400.0];
    check_reachable(&robot, &task).expect("within the stretched arm's reach");
    task.corner_x_mm = [1800.0, 1800.0];
    let e = check_reachable(&robot, &task)
        .expect_err("beyond")
        .to_string();
    assert!(e.contains("1800") && e.contains("1500 mm reach"), "{e}");
}

#[test]
fn unreachable_ranges_and_targets_are_reported() {
    let mut c = cfg();
    c.task.corner_x_mm = [800.0, 4000.0];
    let e = make_env(&c, 0).err().expect("unreachable").to_string();
    assert!(e.contains("unreachable") && e.contains("4000"), "{e}");
    let mut env = make_env(&cfg(), 0).expect("env");
    let far = Target::new(
        Vector3::new(3.5, 0.0, 0.3),
        0.0,
        0.0,
        Vector3::new(0.0, 0.0, 0.2),
    );
    assert!(env.reset_to(far).is_err());
}

#[test]
fn ik_reference_policy_reaches_sampled_targets() {
    let c = cfg();
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let mut ik = IkPolicy::new(robot.clone(), &c.task);
    let make = |seed: u64| ReachEnv::new(robot.clone(), &c, seed);
    let outcomes =
        eval::run_episodes(&mut ik, &make, crate::config::DEFAULT_EVAL_SEED, 0..8).expect("eval");
    let ok = outcomes.iter().filter(|o| o.success).count();
    assert_eq!(ok, 8, "IK reached {ok}/8: {outcomes:?}");
}

#[test]
fn vec_env_is_deterministic_and_equals_single_envs() {
    let c = cfg();
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let seeds: Vec<u64> = (0..3).map(|i| crate::seed::derive(9, "world", i)).collect();
    let actions = |k: usize| -> Vec<f32> {
        (0..18)
            .map(|j| ((k * 7 + j * 3) as f32 * 0.37).sin())
            .collect()
    };
    let run_vec = |threads: usize| {
        let envs = seeds
            .iter()
            .map(|s| ReachEnv::new(robot.clone(), &c, *s).expect("env"))
            .collect();
        let mut v = VecEnv::new(envs, threads).expect("vec");
        let mut trace: Vec<u32> = v.reset().iter().map(|x| x.to_bits()).collect();
        for k in 0..10 {
            let s = v.step(&actions(k)).expect("step");
            trace.extend(s.obs.iter().chain(&s.rewards).map(|x| x.to_bits()));
        }
        trace
    };
    let one = run_vec(1);
    assert_eq!(one, run_vec(1));
    assert_eq!(one, run_vec(2), "thread count must not change results");
    // World i of the VecEnv equals a single env with the same seed stepped alone.
    let mut single: Vec<u32> = Vec::new();
    let mut per_world: Vec<Vec<u32>> = Vec::new();
    for (i, s) in seeds.iter().enumerate() {
        let mut e = ReachEnv::new(robot.clone(), &c, *s).expect("env");
        let mut t: Vec<u32> = e.reset().iter().map(|x| x.to_bits()).collect();
        for k in 0..10 {
            let st = e.step(&actions(k)[i * 6..(i + 1) * 6]);
            t.extend(
                st.obs
                    .iter()
                    .chain(std::iter::once(&st.reward))
                    .map(|x| x.to_bits()),
            );
        }
        per_world.push(t);
    }
    // Re-interleave the single-env traces in VecEnv order.
    let d = c.task.observation.dim_for(6);
    for w in &per_world {
        single.extend_from_slice(&w[..d]);
    }
    for k in 0..10 {
        let base = d + k * (d + 1);
        for w in &per_world {
            single.extend_from_slice(&w[base..base + d]);
        }
        for w in &per_world {
            single.push(w[base + d]);
        }
    }
    assert_eq!(one, single);
}

#[test]
fn relative_observation_carries_the_pose_error_and_ik_still_reaches() {
    let (c, env, obs) = first_observation(ObservationMode::Relative, 3);
    assert_eq!(obs.len(), 18);
    let (dp, rv) = relative_error(&env.tcp_pose(), &env.target().grasp);
    assert!((f64::from(obs[6]) - dp.x).abs() < 1e-5 && (f64::from(obs[11]) - rv.z).abs() < 1e-5);
    assert!(
        (f64::from(obs[12]) - (dp.x / (c.task.observation_fine_mm / 1000.0)).tanh()).abs() < 1e-5
    );
    ik_reaches_four_held_out_targets(&c);
}

#[test]
fn an_exploding_world_is_flagged_and_cut_without_touching_its_neighbours() {
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let good = cfg();
    let mut fragile = cfg();
    // Any motion at all counts as a blow-up in this world.
    fragile.sim.max_link_speed = 1e-6;
    let envs = vec![
        ReachEnv::new(robot.clone(), &fragile, 1).expect("env"),
        ReachEnv::new(robot.clone(), &good, 1).expect("env"),
    ];
    let mut v = VecEnv::new(envs, 1).expect("vec");
    v.reset();
    let s = v.step(&[0.5; 12]).expect("step");
    assert!(s.infos[0].unstable && s.truncated[0] && !s.terminated[0]);
    assert!(s.next_obs.iter().all(|x| x.is_finite()));
    assert!(s.infos[0].distance_mm.is_finite());
    assert!(
        s.finished[0].is_some(),
        "the unstable episode ends and the world resets"
    );
    assert!(!s.infos[1].unstable && s.finished[1].is_none());
    // The healthy world matches a single env stepped alone.
    let mut alone = ReachEnv::new(robot, &good, 1).expect("env");
    alone.reset();
    let a = alone.step(&[0.5; 6]);
    let d = good.task.observation.dim_for(6);
    assert_eq!(a.obs, s.next_obs[d..2 * d].to_vec());
}

#[test]
fn collision_response_penalty_and_terminate_act_on_contact() {
    let drive_down = |response: CollisionResponse| {
        let mut c = cfg();
        c.task.collision = response;
        let mut env = make_env(&c, 4).expect("env");
        env.reset();
        for _ in 0..300 {
            let s = env.step(&[0.0, 1.0, -0.3, 0.0, 0.0, 0.0]);
            if s.info.collision {
                return Some(s);
            }
        }
        None
    };
    let ignored = drive_down(CollisionResponse::Ignore).expect("reaches the ground");
    assert!(!ignored.terminated);
    let penalised = drive_down(CollisionResponse::Penalty).expect("reaches the ground");
    assert!(!penalised.terminated && (ignored.reward - penalised.reward - 1.0).abs() < 1e-4);
    let ended = drive_down(CollisionResponse::Terminate).expect("reaches the ground");
    assert!(ended.terminated && !ended.info.success);
}

#[test]
fn relabelling_with_the_episodes_own_goal_reproduces_observation_and_reward() {
    for mode in [ObservationMode::Relative, ObservationMode::Study] {
        let mut c = cfg();
        c.task.observation = mode;
        let robot = Arc::new(Robot::load_default().expect("robot"));
        let mut env = ReachEnv::new(robot.clone(), &c, 11).expect("env");
        let mut ik = IkPolicy::new(robot, &c.task);
        let mut obs = env.reset();
        for _ in 0..40 {
            let a = crate::policy::Policy::act(&mut ik, &obs, 1, true).expect("act");
            let step = env.step(&a);
            let (achieved, desired) = (env.achieved_goal(), env.desired_goal());
            let mut relabelled = step.obs.clone();
            relabelled[6..].iter_mut().for_each(|v| *v = 0.0);
            env.relabel_observation(&mut relabelled, &achieved, &desired);
            for (a, b) in relabelled.iter().zip(&step.obs) {
                assert!(
                    (a - b).abs() < 2e-4,
                    "{mode:?}: {relabelled:?} vs {:?}",
                    step.obs
                );
            }
            let (r, success) = env.goal_reward(&achieved, &desired, &step.info);
            assert!((r - step.reward).abs() < 1e-3, "{r} vs {}", step.reward);
            assert_eq!(success, step.info.success);
            obs = step.obs;
            if step.terminated {
                break;
            }
        }
        // Asking for the achieved pose itself is a success.
        let here = env.achieved_goal();
        let (r, success) = env.goal_reward(&here, &here, &StepInfo::default());
        assert!(success && r > 0.0, "{r}");
    }
}

#[test]
fn action_scale_shrinks_near_the_target_and_ik_still_reaches() {
    let mut c = cfg();
    assert_eq!(
        action_scale(&c.task, 0.0),
        2f64.to_radians(),
        "off by default"
    );
    c.task.action_scale_near_deg = 0.5;
    c.task.action_scale_near_mm = 200.0;
    let s = |d_mm: f64| action_scale(&c.task, d_mm / 1000.0).to_degrees();
    assert!((s(0.0) - 0.5).abs() < 1e-12);
    assert!((s(100.0) - 1.25).abs() < 1e-12);
    assert!((s(200.0) - 2.0).abs() < 1e-12 && (s(2000.0) - 2.0).abs() < 1e-12);
    // A full action at the target moves A1 by the near scale only.
    let mut env = make_env(&c, 4).expect("env");
    env.reset();
    let before = env.world().joint_targets()[0];
    let far = env.errors().0;
    env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let moved = (env.world().joint_targets()[0] - before).to_degrees();
    let expected = action_scale(&c.task, far).to_degrees();
    assert!((moved - expected).abs() < 1e-9, "{moved} vs {expected}");
    ik_reaches_four_held_out_targets(&c);
    // A near scale above the far one is refused by name.
    c.task.action_scale_near_deg = 3.0;
    let err = c.validate().expect_err("bad scale").to_string();
    assert!(err.contains("task.action_scale_near_deg"), "{err}");
}

#[test]
fn action_exponent_moves_finely_near_zero_and_ik_inverts_it() {
    for (a, p, x) in [
        (0.5, 2.0, 0.25),
        (-0.5, 2.0, -0.25),
        (1.0, 3.0, 1.0),
        (0.3, 1.0, 0.3),
    ] {
        assert!((shape_action(a, p) - x).abs() < 1e-12);
        assert!((unshape_action(x, p) - a).abs() < 1e-12);
    }
    let mut c = cfg();
    c.task.action_exponent = 2.0;
    let mut env = make_env(&c, 4).expect("env");
    env.reset();
    let before = env.world().joint_targets()[1];
    env.step(&[0.0, 0.5, 0.0, 0.0, 0.0, 0.0]);
    let moved = (env.world().joint_targets()[1] - before).to_degrees();
    assert!((moved - 0.5).abs() < 1e-9, "{moved}");
    ik_reaches_four_held_out_targets(&c);
    c.task.action_exponent = 0.5;
    assert!(c.validate().is_err());
}

/// The IK reference succeeds on held-out episodes 0..4 under `c` (it inverts the action
/// map, so a change to the map that it cannot follow fails here).
fn ik_reaches_four_held_out_targets(c: &Config) {
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let mut ik = IkPolicy::new(robot.clone(), &c.task);
    let make = |seed: u64| ReachEnv::new(robot.clone(), c, seed);
    let outcomes =
        eval::run_episodes(&mut ik, &make, crate::config::DEFAULT_EVAL_SEED, 0..4).expect("eval");
    assert!(outcomes.iter().all(|o| o.success), "{outcomes:?}");
}
