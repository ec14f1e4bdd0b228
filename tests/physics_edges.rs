//! Bad input at the edges of physics (issue 28): extreme time steps, solver iterations,
//! brick masses, grip forces, a zero-mass link and a joint range wider than a turn. Each
//! case is either refused in one line naming its key, or runs with every observation
//! finite (a blow-up is flagged `unstable` and cuts the episode); never a NaN, never a
//! panic. docs/reliability.md tabulates what each gives (the lines this test prints
//! with `--nocapture`).

use brickgrasp::config::{Config, TaskKind};
use brickgrasp::env::Env;

/// What a case gave.
#[derive(Debug)]
enum Outcome {
    /// Refused by the config check or the world's construction: the one-line message.
    Refused(String),
    /// Ran: control steps, steps flagged unstable, whether the episode succeeded.
    Ran {
        steps: usize,
        unstable: usize,
        success: bool,
    },
}

/// The reference policy of `cfg`'s task on held-out episode 0, for at most `max_steps`
/// control steps; panics on a non-finite observation.
fn run(cfg: &Config, max_steps: usize) -> Outcome {
    let refused = |e: brickgrasp::Error| {
        let msg = e.to_string();
        assert!(!msg.contains('\n'), "one line: {msg}");
        Outcome::Refused(msg)
    };
    if let Err(e) = cfg.validate() {
        return refused(e);
    }
    let make = match brickgrasp::task::env_factory(cfg) {
        Ok(m) => m,
        Err(e) => return refused(e),
    };
    let mut env = match make(brickgrasp::seed::episode_seed(cfg.train.eval_seed, 0)) {
        Ok(env) => env,
        Err(e) => return refused(e),
    };
    let mut policy = match brickgrasp::task::reference_policy(cfg) {
        Ok(p) => p,
        Err(e) => return refused(e),
    };
    let mut obs = env.reset();
    assert!(obs.iter().all(|v| v.is_finite()), "reset: {obs:?}");
    let (mut steps, mut unstable, mut success) = (0, 0, false);
    while steps < max_steps {
        let action = policy.act(&obs, 1, true).expect("act");
        assert!(action.iter().all(|v| v.is_finite()), "action {action:?}");
        let s = env.step(&action);
        steps += 1;
        assert!(
            s.obs.iter().all(|v| v.is_finite()),
            "step {steps}: a non-finite observation {:?}",
            s.obs
        );
        assert!(s.reward.is_finite(), "step {steps}: reward {}", s.reward);
        unstable += usize::from(s.info.unstable);
        success |= s.info.success;
        if s.terminated || s.truncated {
            break;
        }
        obs = s.obs;
    }
    Outcome::Ran {
        steps,
        unstable,
        success,
    }
}

fn reach() -> Config {
    Config::default()
}

fn grasp() -> Config {
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Grasp;
    cfg
}

/// The brick's density for a brick of `kg`.
fn density_for(cfg: &Config, kg: f64) -> f64 {
    kg / cfg.grasp.brick_mass_kg(cfg.task.brick_size_mm) * cfg.grasp.brick_density_kg_m3
}

/// `cfg` with its robot read from a copy of the bundled URDF edited by `edit`.
fn with_urdf(mut cfg: Config, dir: &std::path::Path, edit: impl Fn(String) -> String) -> Config {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("assets/kr50_r2500.urdf")).expect("urdf");
    let edited = edit(text.clone());
    assert_ne!(edited, text, "the edit changed nothing");
    let path = dir.join("edited.urdf");
    std::fs::write(&path, edited).expect("write");
    cfg.robot.urdf = path.display().to_string();
    // A URDF of one's own mounts the gripper only where told.
    cfg.robot.gripper.mount = Some("tool0".into());
    cfg
}

/// Print the case's table row and return its outcome.
fn case(name: &str, cfg: &Config, max_steps: usize) -> Outcome {
    let out = run(cfg, max_steps);
    let what = match &out {
        Outcome::Refused(msg) => format!("refused: `{msg}`"),
        Outcome::Ran {
            steps,
            unstable,
            success,
        } => format!(
            "runs: {steps} steps, {unstable} flagged unstable, {}",
            if *success { "success" } else { "no success" }
        ),
    };
    println!("| {name} | {} | {what} |", cfg.task.kind.name());
    out
}

fn assert_refused(out: &Outcome, key: &str) {
    match out {
        Outcome::Refused(msg) => assert!(msg.contains(key), "{msg}"),
        other => panic!("{key}: expected a refusal, got {other:?}"),
    }
}

fn assert_runs(out: &Outcome) {
    assert!(matches!(out, Outcome::Ran { .. }), "{out:?}");
}

#[test]
fn extreme_time_steps_are_refused_by_key_or_run_finite() {
    let mut tiny = reach();
    tiny.sim.dt = 1e-5;
    // 5000 physics steps per control step: a few control steps say enough.
    assert_runs(&case("sim.dt = 1e-5 s", &tiny, 5));
    let mut coarse = reach();
    coarse.sim.dt = 0.1;
    assert_refused(
        &case("sim.dt = 0.1 s", &coarse, 50),
        "task.control_period_s",
    );
    coarse.task.control_period_s = 0.1;
    assert_runs(&case(
        "sim.dt = 0.1 s, task.control_period_s = 0.1",
        &coarse,
        400,
    ));
    let mut coarse_pick = grasp();
    coarse_pick.sim.dt = 0.1;
    coarse_pick.task.control_period_s = 0.1;
    assert_runs(&case(
        "sim.dt = 0.1 s, task.control_period_s = 0.1",
        &coarse_pick,
        600,
    ));
}

#[test]
fn extreme_solver_iterations_run_finite() {
    for n in [1, 64] {
        let mut r = reach();
        r.sim.solver_iterations = n;
        assert_runs(&case(&format!("sim.solver_iterations = {n}"), &r, 400));
        let mut g = grasp();
        g.sim.solver_iterations = n;
        assert_runs(&case(&format!("sim.solver_iterations = {n}"), &g, 600));
    }
    let mut zero = reach();
    zero.sim.solver_iterations = 0;
    assert_refused(
        &case("sim.solver_iterations = 0", &zero, 1),
        "sim.solver_iterations",
    );
}

#[test]
fn extreme_brick_masses_run_finite() {
    for kg in [0.01, 100.0] {
        let mut g = grasp();
        g.grasp.brick_density_kg_m3 = density_for(&g, kg);
        assert_runs(&case(&format!("brick mass {kg} kg"), &g, 600));
    }
}

#[test]
fn extreme_grip_forces_are_refused_by_key_or_run_finite() {
    let mut none = grasp();
    none.grasp.grip_force_n = 0.0;
    assert_refused(
        &case("grasp.grip_force_n = 0", &none, 600),
        "grasp.grip_force_n",
    );
    let mut crushing = grasp();
    crushing.grasp.grip_force_n = 10_000.0;
    assert_runs(&case("grasp.grip_force_n = 10000", &crushing, 600));
}

#[test]
fn a_zero_mass_link_and_a_joint_range_past_a_turn_are_refused_by_key_or_run_finite() {
    let dir = tempfile::tempdir().expect("tmp");
    let massless = with_urdf(reach(), dir.path(), |t| {
        t.replacen("<mass value=\"80.0\"/>", "<mass value=\"0\"/>", 1)
    });
    assert_runs(&case("URDF: link_3 of zero mass", &massless, 400));
    let massless_pick = with_urdf(grasp(), dir.path(), |t| {
        t.replacen("<mass value=\"80.0\"/>", "<mass value=\"0\"/>", 1)
    });
    assert_runs(&case("URDF: link_3 of zero mass", &massless_pick, 600));
    let wide = with_urdf(reach(), dir.path(), |t| {
        t.replacen(
            "lower=\"-3.228859\" upper=\"3.228859\"",
            "lower=\"-4.5\" upper=\"4.5\"",
            1,
        )
    });
    assert_runs(&case("URDF: joint_a1 range 9 rad (> 2 pi)", &wide, 400));
}
