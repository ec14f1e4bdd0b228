//! `eval --task grasp` and `render --task grasp`: the whole pick with the scripted
//! grasp, after the IK's or a trained run's reach.

use anyhow::{bail, Result};
use brickgrasp::config::{Config, TaskKind};
use brickgrasp::fsutil::write_atomic;
use brickgrasp::policy::Policy;
use brickgrasp::robot::Robot;
use brickgrasp::task::grasp::{self, GraspPolicy, GraspSummary};
use brickgrasp::trajectory::Trajectory;
use std::sync::Arc;

/// Whether `--task` (or, without it, the config) asks for the grasp task; sets
/// `task.kind` to match.
pub fn wants_grasp(task: Option<&str>, cfg: &mut Config) -> bool {
    match task {
        Some("grasp") => cfg.task.kind = TaskKind::Grasp,
        Some(_) if cfg.task.kind == TaskKind::Grasp => cfg.task.kind = TaskKind::Reach,
        _ => {}
    }
    cfg.task.kind == TaskKind::Grasp
}

/// The scripted grasp, with `loaded` as its reach when it is a trained run's policy
/// (`trained`; else the grasp policy builds its own IK reach). Decided by where the
/// policy came from, not by its name: a run folder may be called `ik`.
fn grasp_policy(cfg: &Config, loaded: Box<dyn Policy>, trained: bool) -> Result<GraspPolicy> {
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let reach = trained.then_some(loaded);
    Ok(GraspPolicy::new(robot, cfg, reach))
}

pub fn eval(
    args: &crate::cli::eval::EvalArgs,
    cfg: &Config,
    loaded: Box<dyn Policy>,
    name: &str,
) -> Result<()> {
    let mut policy = grasp_policy(cfg, loaded, args.source.run.is_some())?;
    let seed = args.source.eval_seed(cfg);
    let episodes = crate::cli::eval::in_batches(args, "eval grasp", |range| {
        Ok(grasp::run_grasp_episodes(&mut policy, cfg, seed, range, 0)?)
    })?;
    let depth = cfg.perception.source == brickgrasp::config::PerceptionSource::Depth;
    let seen = if depth { " (depth camera)" } else { "" };
    let label = match &args.source.run {
        Some(_) => format!("{name} + scripted grasp{seen}"),
        None => format!("ik + scripted grasp{seen}"),
    };
    let summary = GraspSummary::from_episodes(&label, seed, &episodes);
    let tag = if depth { "-grasp-depth" } else { "-grasp" };
    let out = crate::cli::eval::out_dir(args, name, tag);
    write_atomic(
        &out.join("eval.csv"),
        grasp::outcomes_csv(&episodes).as_bytes(),
    )?;
    crate::cli::eval::report(
        args,
        &out,
        &summary,
        &[summary.to_text()],
        &summary.failed_episodes,
    )
}

/// Record held-out episode `episode` of the grasp task (`trained`: `loaded` is a run's
/// reach policy, not the IK).
pub fn record(
    cfg: &Config,
    loaded: Box<dyn Policy>,
    trained: bool,
    seed: u64,
    episode: usize,
) -> Result<Trajectory> {
    if cfg.task.kind != TaskKind::Grasp {
        bail!("internal: record called for task.kind {:?}", cfg.task.kind);
    }
    let mut policy = grasp_policy(cfg, loaded, trained)?;
    Ok(grasp::record_grasp_episode(
        cfg,
        &mut policy,
        seed,
        episode,
    )?)
}
