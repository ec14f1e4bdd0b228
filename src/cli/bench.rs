//! `brickgrasp bench`: every figure the README quotes, measured on this machine:
//! physics (reach and grasp world), env throughput, the SAC update, rendering and
//! encoding; `--compare OLD.json` sets them beside an earlier `--json`. With `--train`,
//! training throughput (ms per update, env steps per second) of each named algorithm
//! instead.

use anyhow::{Context, Result};
use brickgrasp::agent::{self, AgentConfig, Algo};
use brickgrasp::bench::{self, Machine};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// TOML config (sim and task settings to measure).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// World counts to measure env throughput for.
    #[arg(long, value_delimiter = ',', default_value = "1,8,64")]
    pub worlds: Vec<usize>,
    /// Threads stepping the worlds (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Control steps per env measurement.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Repeats per figure (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Figures to leave out, a comma list of: grasp, lay, env, update, render.
    #[arg(long, value_delimiter = ',')]
    pub skip: Vec<String>,
    /// An earlier `bench --json` output: print each timed figure of this run beside it
    /// with the ratio (run old and new interleaved on a noisy machine, and compare).
    #[arg(long, value_name = "OLD.json")]
    pub compare: Option<PathBuf>,
    /// Frames per render measurement.
    #[arg(long, default_value_t = 30)]
    pub render_frames: usize,
    /// Measure training instead: ms per update and env steps per second with one
    /// update per env step, for each algorithm of --algos.
    #[arg(long)]
    pub train: bool,
    /// Algorithms for --train.
    #[arg(long, value_delimiter = ',', default_value = "sac,sac-mean,sac-median")]
    pub algos: Vec<String>,
    /// Threads of the update for --train (0 = all cores; default: the config's
    /// train.update_threads).
    #[arg(long)]
    pub update_threads: Option<usize>,
    /// Worlds for --train (default: the config's env.worlds).
    #[arg(long)]
    pub train_worlds: Option<usize>,
    /// Timed env steps per algorithm for --train.
    #[arg(long, default_value_t = 300)]
    pub train_steps: usize,
}

fn run_train(args: &BenchArgs, cfg: &brickgrasp::config::Config) -> Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let update_threads = match args.update_threads.unwrap_or(cfg.train.update_threads) {
        0 => cores,
        t => t,
    };
    let worlds = args.train_worlds.unwrap_or(cfg.env.worlds);
    if worlds == 0 || args.train_steps == 0 {
        anyhow::bail!("--train-worlds and --train-steps must be at least 1");
    }
    let env_threads = match cfg.env.threads {
        0 => cores,
        t => t,
    }
    .min(worlds);
    let algos = args
        .algos
        .iter()
        .map(|a| Algo::parse(a.trim()))
        .collect::<brickgrasp::Result<Vec<_>>>()?;
    let make_env = |seed: u64| brickgrasp::task::make_env(cfg, seed);
    let mut out = serde_json::Map::new();
    if !args.json {
        println!(
            "train: {worlds} world{} on {env_threads} thread{}, one update per env step, batch {}, update threads {update_threads}",
            if worlds == 1 { "" } else { "s" },
            if env_threads == 1 { "" } else { "s" },
            cfg.agent.batch_size
        );
    }
    for algo in algos {
        // The preset of each algorithm, with the rest of [agent] from the config.
        let a = AgentConfig {
            algo,
            critics: None,
            reducer: None,
            actor_reducer: None,
            ..cfg.agent.clone()
        };
        let f = agent::bench::train_throughput(
            &a,
            &make_env,
            worlds,
            env_threads,
            update_threads,
            args.train_steps,
        )
        .with_context(|| format!("training benchmark of {}", algo.name()))?;
        if args.json {
            out.insert(algo.name().to_string(), serde_json::to_value(&f)?);
        } else {
            println!(
                "{:<11} ({} critics): {:7.2} ms/update {:8.1} env steps/s (updates {:.0}% of the time, {} steps)",
                algo.name(),
                f.critics,
                f.ms_per_update,
                f.sps,
                100.0 * f.update_share,
                f.steps
            );
        }
    }
    if args.json {
        println!("{}", serde_json::Value::Object(out));
    }
    Ok(())
}

/// The parts of the plain bench that `--skip` can leave out.
const SKIPPABLE: [&str; 5] = ["grasp", "lay", "env", "update", "render"];

pub fn run(args: &BenchArgs) -> Result<()> {
    let cfg = crate::cli::config::load(args.config.as_deref())?;
    if args.train {
        return run_train(args, &cfg);
    }
    for s in &args.skip {
        if !SKIPPABLE.contains(&s.as_str()) {
            anyhow::bail!(
                "--skip {s}: not a part of the bench (parts: {})",
                SKIPPABLE.join(", ")
            );
        }
    }
    let skip = |part: &str| args.skip.iter().any(|s| s == part);
    // Read the old figures first: a bad file fails before minutes of measuring.
    let old = match &args.compare {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--compare {}: cannot read it", path.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text).with_context(|| {
                format!(
                    "--compare {}: not the JSON of `bench --json`",
                    path.display()
                )
            })?;
            if !v.is_object() {
                anyhow::bail!(
                    "--compare {}: not the JSON object of `bench --json`",
                    path.display()
                );
            }
            Some(v)
        }
        None => None,
    };
    let machine = Machine::detect();
    let robot = bench::robot_load(&cfg, args.repeats)?;
    let physics = bench::physics(&cfg, 2400, args.repeats)?;
    // Not every arm can run the pick (an arm without fingers): say why and go on.
    let grasp = if skip("grasp") {
        Err("skipped".to_string())
    } else {
        bench::grasp_physics(&cfg, args.repeats).map_err(|e| e.to_string())
    };
    let lay = if skip("lay") {
        Err("skipped".to_string())
    } else {
        bench::lay_physics(&cfg, args.repeats).map_err(|e| e.to_string())
    };
    let mut envs = Vec::new();
    for &w in args.worlds.iter().filter(|_| !skip("env")) {
        if w == 0 {
            anyhow::bail!("--worlds entries must be at least 1");
        }
        // Fewer control steps for many worlds keep each figure to a few seconds.
        let steps = (args.steps * 8 / w.max(8)).max(100);
        envs.push(bench::env_throughput(
            &cfg,
            w,
            args.threads,
            steps,
            args.repeats,
        )?);
    }
    let update = if skip("update") {
        None
    } else {
        Some(update_figures(&cfg, args.repeats)?)
    };
    // No graphics adapter is no reason to lose the other figures: say why and go on.
    let render = if skip("render") {
        Err("skipped".to_string())
    } else {
        brickgrasp::task::scenes::demo_episode(64)
            .and_then(|traj| {
                brickgrasp::render::bench(&traj, args.render_frames, 384, args.repeats)
            })
            .map_err(|e| e.to_string())
    };
    let report = serde_json::json!({
        "machine": machine,
        "robot": robot,
        "physics": physics,
        "grasp_physics": grasp.as_ref().ok(),
        "lay_physics": lay.as_ref().ok(),
        "env": envs,
        "update": update,
        "render": render.as_ref().ok(),
    });
    if let Some(old) = &old {
        return print_comparison(old, &report, args);
    }
    if args.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "machine: {} ({} logical cores, {})",
        machine.cpu, machine.logical_cores, machine.os
    );
    println!(
        "robot: {} ({} joints, {} bodies, {} colliders with {} hull vertices, {} visual mesh triangles): loaded in {:.1} ms",
        robot.name,
        robot.dof,
        robot.bodies,
        robot.colliders,
        robot.collider_vertices,
        robot.visual_triangles,
        robot.load_ms
    );
    println!(
        "physics: {:.1} us per step (one world, dt {:.5} s, {} solver iterations); motor tracking error median {:.3} deg, max {:.3} deg",
        physics.us_per_physics_step, physics.dt_s, physics.solver_iterations, physics.median_tracking_error_deg, physics.max_tracking_error_deg
    );
    match &grasp {
        Ok(grasp) => println!(
            "physics, the scripted pick of held-out episode {} ({} steps, same dt and iterations): reach world {:.1} us, grasp world {:.1} us per step ({:.2}x; {:.1} us while gripping)",
            grasp.episode,
            grasp.physics_steps,
            grasp.reach_world_us,
            grasp.grasp_world_us,
            grasp.grasp_world_us / grasp.reach_world_us,
            grasp.grasp_world_gripping_us
        ),
        Err(why) => println!("physics, the scripted pick: not measured ({why})"),
    }
    match &lay {
        Ok(lay) => println!(
            "physics, the scripted lay of held-out episode {} on a wall of {} bricks ({} steps): reach world {:.1} us, lay world {:.1} us per step ({:.2}x)",
            lay.episode,
            lay.laid_bricks,
            lay.physics_steps,
            lay.reach_world_us,
            lay.lay_world_us,
            lay.lay_world_us / lay.reach_world_us
        ),
        Err(why) => println!("physics, the scripted lay: not measured ({why})"),
    }
    for e in &envs {
        println!(
            "env: {:4} worlds on {} threads: {:9.0} env steps/s ({} physics steps per env step)",
            e.worlds, e.threads, e.env_steps_per_s, e.physics_steps_per_control_step
        );
    }
    if let Some(u) = &update {
        println!(
            "update: {:.2} ms per fused SAC update ({} critics, batch {}, {} thread, obs {} act {}; median of {} after {})",
            u.ms_per_update, u.critics, u.batch, u.threads, u.obs_dim, u.act_dim, u.updates, UPDATE_WARMUP
        );
    }
    match &render {
        Ok(r) => println!("{r}"),
        Err(why) => println!("render: not measured ({why})"),
    }
    println!("(medians of {} repeats)", args.repeats);
    Ok(())
}

/// Updates before the timed ones (allocations, caches).
const UPDATE_WARMUP: usize = 10;

/// What one gradient update of the default agent costs.
#[derive(serde::Serialize)]
struct UpdateFigures {
    /// Median wall milliseconds per fused update, batch sampling included.
    ms_per_update: f64,
    critics: usize,
    batch: usize,
    threads: usize,
    obs_dim: usize,
    act_dim: usize,
    /// Timed updates.
    updates: usize,
}

/// The fused update of `sac` (the configured agent's other settings) on one thread, at
/// the reach task's observation and action sizes.
fn update_figures(cfg: &brickgrasp::config::Config, repeats: usize) -> Result<UpdateFigures> {
    use brickgrasp::env::Env as _;
    let env = brickgrasp::task::make_env(cfg, 0)?;
    let (obs_dim, act_dim) = (env.obs_dim(), env.act_dim());
    let a = AgentConfig {
        algo: Algo::Sac,
        critics: None,
        reducer: None,
        actor_reducer: None,
        ..cfg.agent.clone()
    };
    let updates = 8 * repeats.max(1);
    let mut t = agent::bench::update_times(
        &a,
        obs_dim,
        act_dim,
        agent::bench::UpdateImpl::Fused,
        1,
        UPDATE_WARMUP,
        updates,
    )?;
    Ok(UpdateFigures {
        ms_per_update: bench::median(&mut t.wall_ms),
        critics: a.n_critics(),
        batch: a.batch_size,
        threads: 1,
        obs_dim,
        act_dim,
        updates,
    })
}

/// Each timed figure of `new` beside the same figure of `old` (`bench --compare`), as
/// text or (with `--json`) a JSON object with both runs and the comparisons.
fn print_comparison(
    old: &serde_json::Value,
    new: &serde_json::Value,
    args: &BenchArgs,
) -> Result<()> {
    let rows = bench::compare(old, new);
    if args.json {
        let v = serde_json::json!({ "old": old, "new": new, "comparison": rows });
        println!("{v}");
        return Ok(());
    }
    let cpu = |v: &serde_json::Value| v["machine"]["cpu"].as_str().unwrap_or("?").to_string();
    let path = args.compare.as_deref().unwrap_or(std::path::Path::new("?"));
    println!("this run against {}", path.display());
    if cpu(old) != cpu(new) {
        println!(
            "note: measured on another CPU ({} against {})",
            cpu(old),
            cpu(new)
        );
    }
    if rows.is_empty() {
        println!("no timed figure in common");
        return Ok(());
    }
    let width = rows.iter().map(|r| r.figure.len()).max().unwrap_or(0);
    println!(
        "{:width$}  {:>12} {:>12} {:>8}  speed",
        "figure", "old", "new", "new/old"
    );
    for r in &rows {
        let speed = match r.speedup {
            Some(x) if x >= 1.0 => format!("{x:.2}x faster"),
            Some(x) => format!("{:.2}x slower", 1.0 / x),
            None => String::new(),
        };
        println!(
            "{:width$}  {:>12.4} {:>12.4} {:>8.3}  {speed}",
            r.figure, r.old, r.new, r.ratio
        );
    }
    Ok(())
}
