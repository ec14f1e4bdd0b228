//! `brickgrasp eval`: deterministic episodes on the held-out target set.

use anyhow::{bail, Context, Result};
use brickgrasp::config::Config;
use brickgrasp::eval::{self, EvalSummary};
use brickgrasp::fsutil::write_atomic;
use brickgrasp::policy::Policy;
use brickgrasp::robot::Robot;
use brickgrasp::task::IkPolicy;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub source: PolicyArgs,
    /// Number of held-out episodes (episode indices 0..N).
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Folder for eval.csv / eval.json (default: <run>/eval, or runs/eval-<policy>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Which policy plays the held-out episodes, with which config, task and perception:
/// the flags `eval` and `render` share.
#[derive(clap::Args)]
pub struct PolicyArgs {
    /// Run folder with a trained agent (`render`'s default without --policy or --config:
    /// the latest run under runs/).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Scripted policy instead of a trained agent (`ik`).
    #[arg(long, value_parser = ["ik"], conflicts_with = "run")]
    pub policy: Option<String>,
    /// TOML config for the IK (a run plays under its own saved config).
    #[arg(long, conflicts_with = "run")]
    pub config: Option<PathBuf>,
    /// Root seed of the held-out target set. Default: a run's own `train.eval_seed` (the
    /// set its final evaluation used), else the config's (20240601 unless configured).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Task: `grasp` runs the whole pick (a `--run`'s reach policy, or the IK, reaches the
    /// pre-grasp pose; the scripted grasp does the rest). Default: the config's
    /// `task.kind`.
    #[arg(long, value_parser = ["reach", "grasp"])]
    pub task: Option<String>,
    /// Target the policy observes: `truth`, or `depth` (the pose fitted to the depth
    /// camera's image). Overrides the config's `perception.source`. With `depth`, `eval`
    /// also writes perception.csv / perception.json, and `render` to a .png writes what
    /// the camera saw at the start of the episode: colour beside depth, the fitted box
    /// outlined.
    #[arg(long, value_parser = ["truth", "depth"])]
    pub perception: Option<String>,
}

impl PolicyArgs {
    /// The held-out set's root seed: `--seed`, else `cfg`'s `train.eval_seed`.
    pub fn eval_seed(&self, cfg: &Config) -> u64 {
        self.seed.unwrap_or(cfg.train.eval_seed)
    }
}

/// Apply a `--perception` flag to the config.
pub fn set_perception(cfg: &mut Config, flag: Option<&str>) {
    use brickgrasp::config::PerceptionSource;
    match flag {
        Some("depth") => cfg.perception.source = PerceptionSource::Depth,
        Some("truth") => cfg.perception.source = PerceptionSource::Truth,
        _ => {}
    }
}

/// Load the policy named by the flags, with the config its episodes run under.
pub fn load_policy(
    policy: Option<&str>,
    run: Option<&std::path::Path>,
    config: Option<&std::path::Path>,
) -> Result<(Config, Box<dyn Policy>, String)> {
    if let Some(run) = run {
        let (cfg, policy) = crate::cli::runs::load_trained(run)?;
        return Ok((cfg, policy, run.display().to_string()));
    }
    let cfg = crate::cli::config::load(config)?;
    match policy {
        Some("ik") | None => {
            let robot = Arc::new(Robot::from_config(&cfg.robot)?);
            let ik = IkPolicy::new(robot, &cfg.task);
            Ok((cfg, Box::new(ik), "ik".into()))
        }
        Some(other) => bail!("unknown policy `{other}` (expected `ik`)"),
    }
}

pub fn run(args: &EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (mut cfg, policy, name) = load_policy(
        args.source.policy.as_deref(),
        args.source.run.as_deref(),
        args.source.config.as_deref(),
    )?;
    set_perception(&mut cfg, args.source.perception.as_deref());
    if crate::cli::grasp::wants_grasp(args.source.task.as_deref(), &mut cfg) {
        return crate::cli::grasp::eval(args, &cfg, policy, &name);
    }
    let mut policy = policy;
    let seed = args.source.eval_seed(&cfg);
    let make = brickgrasp::task::env_factory(&cfg)?;
    let outcomes = in_batches(args, "eval", |range| {
        Ok(eval::run_episodes(policy.as_mut(), &make, seed, range)?)
    })?;
    let summary = EvalSummary::from_outcomes(&name, seed, &outcomes);
    // Estimated poses write beside, not over, the true-pose evaluation.
    let depth = cfg.perception.source == brickgrasp::config::PerceptionSource::Depth;
    let out = out_dir(args, &name, if depth { "-depth" } else { "" });
    eval::write_outcomes_csv(&out.join("eval.csv"), &outcomes)?;
    let mut lines = vec![summary.to_text()];
    if depth {
        let seen = crate::cli::perception::measure(&cfg, seed, args.episodes, &out)?;
        lines.push(seen.to_text());
    }
    report(args, &out, &summary, &lines, &summary.failed_episodes)
}

/// Run held-out episodes `0..args.episodes` through `run`, 50 at a time (memory stays
/// flat and the progress bar, labelled `what`, moves).
pub fn in_batches<T>(
    args: &EvalArgs,
    what: &str,
    mut run: impl FnMut(std::ops::Range<usize>) -> Result<Vec<T>>,
) -> Result<Vec<T>> {
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.episodes as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{what} {{bar:30}} {{pos}}/{{len}} episodes  {{per_sec}}  eta {{eta}}"
        ))
        .context("progress template")?,
    );
    // Not sized up front: the count is the user's, and may be more than fits.
    let mut done = Vec::new();
    let batch = 50;
    let mut start = 0;
    while start < args.episodes {
        let end = (start + batch).min(args.episodes);
        done.extend(run(start..end)?);
        bar.set_position(end as u64);
        start = end;
    }
    bar.finish_and_clear();
    Ok(done)
}

/// The evaluation's folder: `--out`, else `<run>/eval<tag>`, else `runs/eval-<name><tag>`.
pub fn out_dir(args: &EvalArgs, name: &str, tag: &str) -> PathBuf {
    args.out.clone().unwrap_or_else(|| match &args.source.run {
        Some(r) => r.join(format!("eval{tag}")),
        None => PathBuf::from(format!("runs/eval-{name}{tag}")),
    })
}

/// Write `summary` to `out/eval.json` and print it (`lines`, then the failed episodes
/// and the files written), or one JSON line with `--json`.
pub fn report(
    args: &EvalArgs,
    out: &std::path::Path,
    summary: &impl serde::Serialize,
    lines: &[String],
    failed: &[usize],
) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    write_atomic(&out.join("eval.json"), json.as_bytes())?;
    if args.json {
        println!("{}", serde_json::to_string(summary)?);
        return Ok(());
    }
    for line in lines {
        println!("{line}");
    }
    if !failed.is_empty() {
        println!("  failed episodes: {failed:?}");
    }
    println!(
        "  wrote {} and {}",
        out.join("eval.csv").display(),
        out.join("eval.json").display()
    );
    Ok(())
}
