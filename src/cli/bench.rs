//! `brickgrasp bench`: physics and environment figures on this machine.

use anyhow::Result;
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
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let cfg = crate::cli::config::load(args.config.as_deref())?;
    let machine = Machine::detect();
    let physics = bench::physics(&cfg, 2400, args.repeats)?;
    let mut envs = Vec::new();
    for &w in &args.worlds {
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
    if args.json {
        let v = serde_json::json!({ "machine": machine, "physics": physics, "env": envs });
        println!("{v}");
        return Ok(());
    }
    println!(
        "machine: {} ({} logical cores, {})",
        machine.cpu, machine.logical_cores, machine.os
    );
    println!(
        "physics: {:.1} us per step (one world, dt {:.5} s, {} solver iterations); motor tracking error median {:.3} deg, max {:.3} deg",
        physics.us_per_physics_step, physics.dt_s, physics.solver_iterations, physics.median_tracking_error_deg, physics.max_tracking_error_deg
    );
    for e in &envs {
        println!(
            "env: {:4} worlds on {} threads: {:9.0} env steps/s ({} physics steps per env step)",
            e.worlds, e.threads, e.env_steps_per_s, e.physics_steps_per_control_step
        );
    }
    println!("(medians of {} repeats)", args.repeats);
    Ok(())
}
