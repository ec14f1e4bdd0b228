//! `brickgrasp eval`: deterministic episodes on the held-out target set.

use anyhow::{bail, Context, Result};
use brickgrasp::config::{Config, PerceptionSource, TaskKind};
use brickgrasp::eval::{self, EvalSummary};
use brickgrasp::fsutil::write_atomic;
use brickgrasp::policy::Policy;
use brickgrasp::task;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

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
    /// The lay task's whole wall instead of held-out episodes: every slot laid in
    /// order, brick `i` from the source pose of held-out episode `i`, on the wall as the
    /// bricks before it came to rest; writes wall.json (each brick's error, level, plumb,
    /// bricks per simulated hour).
    #[arg(long)]
    pub wall: bool,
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
    /// Task to play (default: the config's `task.kind`, a run's own). A run plays the
    /// task it was trained on; a reach run plays the pick's reach, the scripted grasp
    /// doing the rest (`--task grasp`).
    #[arg(long, value_parser = TaskKind::NAMES)]
    pub task: Option<String>,
    /// Target the policy observes: `truth`, or `depth` (the pose fitted to the depth
    /// camera's image). Overrides the config's `perception.source`. With `depth`, `eval`
    /// also writes perception.csv / perception.json, and `render` to a .png writes what
    /// the camera saw at the start of the episode: colour beside depth, the fitted box
    /// outlined.
    #[arg(long, value_parser = ["truth", "depth"])]
    pub perception: Option<String>,
    /// Perturb each episode's physics and sensing (`randomize.enabled = true`, the
    /// config's `[randomize]` ranges; a run's own when it was trained with them): the
    /// evaluation folder gets the suffix `-randomized`.
    #[arg(long)]
    pub randomize: bool,
}

impl PolicyArgs {
    /// The held-out set's root seed: `--seed`, else `cfg`'s `train.eval_seed`.
    pub fn eval_seed(&self, cfg: &Config) -> u64 {
        self.seed.unwrap_or(cfg.train.eval_seed)
    }
}

/// Apply a `--perception` flag to the config.
pub fn set_perception(cfg: &mut Config, flag: Option<&str>) {
    match flag {
        Some("depth") => cfg.perception.source = PerceptionSource::Depth,
        Some("truth") => cfg.perception.source = PerceptionSource::Truth,
        _ => {}
    }
}

/// A policy ready to play held-out episodes, with the config they run under.
pub struct Player {
    /// The run's config (or `--config`, or the defaults) with `--task` and
    /// `--perception` applied.
    pub cfg: Config,
    pub policy: Box<dyn Policy>,
    /// The run folder, or `ik` for the scripted reference.
    pub name: String,
    /// What plays, for reports: the name, and what the task adds to a policy trained on
    /// another (`runs/r + scripted grasp`), and the depth camera where it is used.
    pub label: String,
    /// The evaluation folder's suffix: `-<task>` when the policy plays another task
    /// than its own (the reference's own is the default task), `-depth` with the camera.
    pub tag: String,
}

/// The policy the flags name (a run's, or the task's scripted reference), playing the
/// task `--task` names.
pub fn load_player(source: &PolicyArgs, run: Option<&Path>) -> Result<Player> {
    let (mut cfg, trained, name) = match run {
        Some(run) => {
            let (cfg, policy) = crate::cli::runs::load_trained(run)?;
            (cfg, Some(policy), run.display().to_string())
        }
        None => match source.policy.as_deref() {
            Some("ik") | None => (
                crate::cli::config::load(source.config.as_deref())?,
                None,
                "ik".to_string(),
            ),
            Some(other) => bail!("unknown policy `{other}` (expected `ik`)"),
        },
    };
    // The reference policy's own task is the default one: its other tasks are tagged.
    let own = if trained.is_some() {
        cfg.task.kind
    } else {
        TaskKind::default()
    };
    if let Some(t) = &source.task {
        cfg.task.kind = TaskKind::parse(t)?;
    }
    set_perception(&mut cfg, source.perception.as_deref());
    if source.randomize {
        cfg.randomize.enabled = true;
    }
    let kind = cfg.task.kind;
    let policy = match trained {
        Some(p) => task::policy_for(&cfg, own, p)?,
        None => task::reference_policy(&cfg)?,
    };
    let depth = cfg.perception.source == PerceptionSource::Depth;
    let mut label = name.clone();
    let mut tag = String::new();
    if kind != own {
        label += &format!(" + scripted {}", kind.name());
        tag += &format!("-{}", kind.name());
    }
    if depth {
        label += " (depth camera)";
        tag += "-depth";
    }
    if cfg.randomize.enabled {
        label += " (randomized)";
        tag += "-randomized";
    }
    Ok(Player {
        cfg,
        policy,
        name,
        label,
        tag,
    })
}

pub fn run(args: &EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let Player {
        cfg,
        mut policy,
        name,
        label,
        tag,
    } = load_player(&args.source, args.source.run.as_deref())?;
    let seed = args.source.eval_seed(&cfg);
    if args.wall {
        return wall(args, &cfg, policy.as_mut(), seed, &name, &tag);
    }
    let make = task::env_factory(&cfg)?;
    let outcomes = in_batches(args, "eval", |range| {
        Ok(eval::run_episodes(policy.as_mut(), &make, seed, range)?)
    })?;
    let summary = EvalSummary::from_outcomes(&label, seed, &outcomes);
    // Another task or estimated poses write beside, not over, the run's own evaluation.
    let out = out_dir(args, &name, &tag);
    eval::write_outcomes_csv(&out.join("eval.csv"), &outcomes)?;
    let mut lines = vec![summary.to_text()];
    if cfg.perception.source == PerceptionSource::Depth {
        let seen = crate::cli::perception::measure(&cfg, seed, args.episodes, &out)?;
        lines.push(seen.to_text());
    }
    report(args, &out, &summary, &lines, &summary.failed_episodes)
}

/// `eval --wall`: the whole wall of the lay task, brick by brick.
fn wall(
    args: &EvalArgs,
    cfg: &Config,
    policy: &mut dyn Policy,
    seed: u64,
    name: &str,
    tag: &str,
) -> Result<()> {
    if cfg.task.kind != TaskKind::Lay {
        bail!(
            "--wall lays the lay task's wall: add --task lay (this is the {} task)",
            cfg.task.kind.name()
        );
    }
    let report = task::lay::lay_wall(cfg, policy, seed, None)?;
    let out = out_dir(args, name, &format!("{tag}-wall"));
    let json = serde_json::to_string_pretty(&report)?;
    write_atomic(&out.join("wall.json"), json.as_bytes())?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.to_text());
        println!("  wrote {}", out.join("wall.json").display());
    }
    Ok(())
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
