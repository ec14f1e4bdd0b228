use super::*;
use crate::config::{Bond, TaskKind};

/// The default config with the lay task, and the bundled robot.
fn lay_setup() -> (Config, Arc<Robot>) {
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Lay;
    (cfg, Arc::new(Robot::load_default().expect("robot")))
}

#[test]
fn the_default_wall_is_three_courses_in_running_bond_clear_of_the_source() {
    let (cfg, _) = lay_setup();
    let layout = WallLayout::new(&cfg.lay, cfg.task.brick_size_mm);
    // 5 + 4 + 3: racked back, a brick fewer a course.
    assert_eq!(layout.slots.len(), 12);
    assert_eq!(cfg.lay.wall_size(), 12);
    let at = |i: usize| layout.slots[i].pose.translation.vector * 1000.0;
    // Head joints: a pitch of 215 + 10 mm; bed joints: 65 + 10 mm, the first on the footing.
    assert!((at(1).x - at(0).x - 225.0).abs() < 1e-9);
    assert!((at(0).z - 210.0).abs() < 1e-9, "{}", at(0));
    assert_eq!(layout.slots[5].course, 1);
    assert!((at(5).x - at(0).x - 112.5).abs() < 1e-9, "half a pitch");
    assert!((at(5).z - at(0).z - 75.0).abs() < 1e-9);
    assert_eq!(layout.slots[9].course, 2);
    assert!((at(9).z - at(0).z - 150.0).abs() < 1e-9);
    assert!((at(9).x - at(0).x - 225.0).abs() < 1e-9, "a full pitch in");
    // Apart from the source region (y >= 400 mm) by more than a metre.
    for s in &layout.slots {
        assert!(s.pose.translation.y < -0.6);
    }
    let mut stack = cfg.lay.clone();
    stack.bond = Bond::Stack;
    let layout = WallLayout::new(&stack, cfg.task.brick_size_mm);
    assert_eq!(layout.slots.len(), 15);
    assert!(
        (layout.slots[5].pose.translation.x - layout.slots[0].pose.translation.x).abs() < 1e-12
    );
}

#[test]
fn placement_error_sees_the_bricks_symmetries_and_nothing_else() {
    let (cfg, _) = lay_setup();
    let layout = WallLayout::new(&cfg.lay, cfg.task.brick_size_mm);
    let slot = layout.slots[3].pose;
    let half = layout.brick_half_extents;
    let (d, r) = placement_error(&layout.turned(&slot), &slot, &half);
    assert!(d < 1e-9 && r < 1e-9, "{d} {r}");
    let moved = Isometry3::translation(0.002, 0.0, 0.0) * slot;
    let (d, r) = placement_error(&moved, &slot, &half);
    assert!((d - 0.002).abs() < 1e-9 && r < 1e-9);
    // Turned 2 deg about the vertical through its corner: rotation 2 deg, and the centre
    // swings by about |c| * 2 deg.
    let turned = slot * Isometry3::rotation(Vector3::z() * 2f64.to_radians());
    let (d, r) = placement_error(&turned, &slot, &half);
    assert!((r.to_degrees() - 2.0).abs() < 1e-6, "{}", r.to_degrees());
    assert!(d > 0.003, "{d}");
}

/// One episode laid with the scripted policy in a world of `seed` on a wall of `laid`
/// exact bricks (the episode's own random count when `None`).
fn lay_one(seed: u64, laid: Option<usize>) -> (LayEnv, LayEpisode) {
    let (cfg, robot) = lay_setup();
    let mut env = LayEnv::new(robot.clone(), &cfg, seed).expect("env");
    if let Some(n) = laid {
        let slots: Vec<_> = env.layout().slots[..n].iter().map(|s| s.pose).collect();
        env.set_next_wall(slots);
    }
    let mut policy = LayPolicy::new(robot, &cfg);
    let ep = run_episode(&mut env, &mut policy, None).expect("episode");
    (env, ep)
}

#[test]
fn the_scripted_lay_lays_a_brick_on_the_second_course_within_tolerance() {
    let (env, ep) = lay_one(5, Some(6));
    assert_eq!(ep.slot, 6);
    assert!(ep.success, "{ep:?}");
    assert!(ep.placement_mm <= 3.0 && ep.placement_deg <= 1.0, "{ep:?}");
    assert!(ep.wall_disturbance_mm <= 1.0, "{ep:?}");
    assert!(!ep.unstable);
    // The outcome record carries it.
    assert_eq!(env.outcome(), TaskOutcome::Lay(ep));
}

#[test]
fn episodes_are_deterministic_and_draw_their_wall_from_the_seed() {
    let (_, a) = lay_one(21, None);
    let (_, b) = lay_one(21, None);
    assert_eq!(a, b);
    let (cfg, robot) = lay_setup();
    let slots: Vec<usize> = (0..40)
        .map(|s| {
            let mut env = LayEnv::new(robot.clone(), &cfg, s).expect("env");
            env.reset();
            env.episode().slot
        })
        .collect();
    // Every count 0..size-1 is drawn, never the full wall.
    assert!(slots.iter().all(|s| *s < 12));
    assert!(
        slots.contains(&0) && slots.iter().any(|s| *s >= 10),
        "{slots:?}"
    );
}

#[test]
fn the_success_rule_needs_rest_tolerance_and_an_undisturbed_wall() {
    let (cfg, robot) = lay_setup();
    let lay = &cfg.lay;
    let good = LayEpisode {
        phase: LayPhase::Done,
        placement_mm: 2.9,
        placement_deg: 0.9,
        wall_disturbance_mm: 0.9,
        brick_speed_mm_s: 1.0,
        ..LayEpisode::default()
    };
    assert!(is_laid(lay, &good));
    for bad in [
        LayEpisode {
            placement_mm: 3.1,
            ..good
        },
        LayEpisode {
            placement_deg: 1.1,
            ..good
        },
        LayEpisode {
            wall_disturbance_mm: 1.1,
            ..good
        },
        LayEpisode {
            brick_speed_mm_s: 2.5,
            ..good
        },
        LayEpisode {
            phase: LayPhase::Settle,
            ..good
        },
        LayEpisode {
            unstable: true,
            ..good
        },
    ] {
        assert!(!is_laid(lay, &bad), "{bad:?}");
    }
    // finish() measures the brick where it is: still in the source, far from its slot.
    let mut env = LayEnv::new(robot, &cfg, 3).expect("env");
    env.phase = LayPhase::Done;
    env.finish();
    assert!(!env.episode().success);
    assert!(env.episode().placement_mm > 500.0, "{:?}", env.episode());
}

#[test]
fn bad_lay_config_is_one_line_naming_the_key() {
    for (text, key) in [
        ("[lay]\njoint_mm = -1\n", "lay.joint_mm"),
        ("[lay]\ncourses = 0\n", "lay.courses"),
        (
            "[lay]\ncourses = 4\nbricks_per_course = 3\n",
            "lay.bricks_per_course",
        ),
        ("[lay]\nrelease_height_mm = 200\n", "lay.release_height_mm"),
        (
            "[lay]\nmortar_restitution = 1.5\n",
            "lay.mortar_restitution",
        ),
        ("[lay]\nbond = \"english\"\n", "english"),
        ("[lay]\nwall_height = 3\n", "wall_height"),
    ] {
        let e = Config::from_toml_str(text, "t.toml")
            .expect_err(text)
            .to_string();
        assert!(e.contains(key), "{text}: {e}");
        assert!(!e.trim().contains('\n'), "{text}: {e}");
    }
    let ok = Config::from_toml_str("[lay]\nbond = \"stack\"\ncourses = 2\n", "t.toml").expect("ok");
    assert_eq!(ok.lay.wall_size(), 10);
}

#[test]
fn a_brick_lifted_along_a_tipped_support_is_withdrawn_before_the_carry() {
    // Held-out episode 12: the support is tipped so far that the pick's lift (world z)
    // slid the brick along its bottom plate, and the carry, turning from there, pushed it
    // out of the fingers; the place then aimed at a brick on the ground.
    let (mut cfg, robot) = lay_setup();
    let laid = lay_held_out(&cfg, &robot, 12);
    assert!(laid.success, "{laid:?}");
    // The rise after the withdrawal takes the brick out along world z, the way that
    // slid it: both left out, the carry turns straight from the support.
    cfg.lay.withdraw_mm = 0.0;
    cfg.lay.rise_mm = 0.0;
    let lost = lay_held_out(&cfg, &robot, 12);
    assert!(!lost.success && lost.placement_mm > 100.0, "{lost:?}");
}

/// Held-out episode `k` of the scripted lay under `cfg`.
fn lay_held_out(cfg: &Config, robot: &Arc<Robot>, k: usize) -> LayEpisode {
    let seed = crate::seed::episode_seed(cfg.train.eval_seed, k);
    let mut env = LayEnv::new(robot.clone(), cfg, seed).expect("env");
    let mut policy = LayPolicy::new(robot.clone(), cfg);
    run_episode(&mut env, &mut policy, None).expect("episode")
}

#[test]
fn a_brick_that_turns_in_the_hand_during_the_descent_is_laid_square() {
    // Held-out episode 10: the brick turns in the grip as the carry stops and the
    // descent starts, after a place target planned once has been fixed; it was laid
    // 2.3 deg off (the tolerance is 1; seen first on episode 15, 4.6 deg in the descent's
    // first 8 steps). Planned again at every step, the target follows the brick.
    let (mut cfg, robot) = lay_setup();
    let tracked = lay_held_out(&cfg, &robot, 10);
    assert!(
        tracked.success && tracked.placement_deg < 0.2,
        "{tracked:?}"
    );
    cfg.lay.place_tracks_brick = false;
    let once = lay_held_out(&cfg, &robot, 10);
    assert!(
        once.phase == LayPhase::Done && once.placement_deg > 1.0,
        "{once:?}"
    );
}

#[test]
fn a_carry_from_a_sideways_grip_rises_clear_of_the_support_and_a_dropped_brick_ends_it() {
    // Held-out episode 0 (the top course): the tool held sideways, the joint-space carry
    // from the withdrawn pose swept the brick back into its support and out of the
    // fingers; the place then chased a brick on the ground until the time limit.
    let (mut cfg, robot) = lay_setup();
    let risen = lay_held_out(&cfg, &robot, 0);
    assert!(risen.success && !risen.dropped, "{risen:?}");
    cfg.lay.rise_mm = 0.0;
    let lost = lay_held_out(&cfg, &robot, 0);
    assert!(lost.dropped && lost.phase == LayPhase::Carry, "{lost:?}");
    assert!(lost.steps < cfg.lay.max_steps, "ends at the drop: {lost:?}");
}

#[test]
fn the_recorded_wall_shows_every_brick_sped_up_and_ends_on_the_finished_wall() {
    let (cfg, robot) = lay_setup();
    let mut policy = LayPolicy::new(robot, &cfg);
    let speedup = 8;
    let (traj, report) =
        record_wall(&cfg, &mut policy, cfg.train.eval_seed, speedup).expect("wall");
    let steps: usize = report.bricks.iter().map(|b| b.episode.steps + 1).sum();
    // Every 8th frame of each brick's episode (its reset included), and its last.
    let most = report
        .bricks
        .iter()
        .map(|b| (b.episode.steps + 1).div_ceil(speedup) + 1)
        .sum::<usize>();
    assert!(
        traj.frames.len() <= most && traj.frames.len() >= steps / speedup,
        "{}",
        traj.frames.len()
    );
    for k in 1..=report.bricks.len() {
        let tag = format!("BRICK {k}/{}", report.bricks.len());
        assert!(
            traj.frames.iter().any(|f| f.note.starts_with(&tag)),
            "{tag}"
        );
    }
    let last = traj.frames.last().expect("frames");
    assert!(last.note.starts_with("BRICK 12/12  DONE"), "{}", last.note);
    assert_eq!(last.success, report.bricks[11].episode.success);
    assert_eq!(traj.bodies.len(), last.body_poses.len());
}
