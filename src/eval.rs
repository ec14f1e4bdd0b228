//! Deterministic evaluation on a held-out set of episodes, for any [`Task`] and
//! [`Policy`]: each episode's outcome record (the common fields and the task's own) and
//! its summary. Episode `k` of the set is a fresh env seeded with
//! `seed::derive(eval_seed, "eval", k)` and reset once, so "evaluation episode 12" is the
//! same target pose for `eval`, `render` and the evaluations during training.

use crate::distribution::Distribution;
use crate::env::StepInfo;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::seed::episode_seed;
use crate::task::{Task, TaskOutcome, TaskSummary};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What one evaluation episode ended with: the fields every task has, and the task's own.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    pub episode: usize,
    pub success: bool,
    /// Steps taken (to success, or the limit).
    pub steps: usize,
    pub episode_return: f32,
    /// Final distance TCP to target, mm.
    pub distance_mm: f32,
    /// Final orientation error, deg.
    pub rotation_deg: f32,
    /// Any contact during the episode.
    pub collided: bool,
    /// The physics blew up during the episode.
    pub unstable: bool,
    /// What the task adds (the pick: phase reached, rise, slip, grip).
    #[serde(default)]
    pub task: TaskOutcome,
}

/// Run held-out episodes `episodes` (indices into the set) with `policy`, acting
/// deterministically, all worlds stepped together in one batch and in parallel on every
/// core. The outcomes do not depend on the number of threads.
pub fn run_episodes<E: Task>(
    policy: &mut dyn Policy,
    make_env: &dyn Fn(u64) -> Result<E>,
    eval_seed: u64,
    episodes: std::ops::Range<usize>,
) -> Result<Vec<EpisodeOutcome>> {
    run_episodes_on(policy, make_env, eval_seed, episodes, 0)
}

/// [`run_episodes`] on `threads` worker threads (0 = one per core, 1 = the calling
/// thread). A private pool, so a process-wide `RAYON_NUM_THREADS` (which the command
/// line sets for the update's kernels) does not serialise the evaluation.
pub fn run_episodes_on<E: Task>(
    policy: &mut dyn Policy,
    make_env: &dyn Fn(u64) -> Result<E>,
    eval_seed: u64,
    episodes: std::ops::Range<usize>,
    threads: usize,
) -> Result<Vec<EpisodeOutcome>> {
    let mut envs = Vec::with_capacity(episodes.len());
    for k in episodes.clone() {
        envs.push(make_env(episode_seed(eval_seed, k))?);
    }
    run_built_episodes(policy, envs, episodes.start, threads)
}

/// Run one held-out episode in each of `envs` (already built for episodes
/// `first_episode..`, not yet reset) on `threads` worker threads, as
/// [`run_episodes_on`] does. Envs built on one thread can be evaluated on another.
pub fn run_built_episodes<E: Task>(
    policy: &mut dyn Policy,
    mut envs: Vec<E>,
    first_episode: usize,
    threads: usize,
) -> Result<Vec<EpisodeOutcome>> {
    use rayon::prelude::*;
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.min(envs.len()).max(1))
        .thread_name(|i| format!("brickgrasp-eval-{i}"))
        .build()
        .map_err(|e| Error::InvalidArgument {
            name: "eval threads",
            reason: e.to_string(),
        })?;
    let mut obs = Vec::new();
    for env in envs.iter_mut() {
        obs.extend(env.reset());
    }
    let n = envs.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let (obs_dim, act_dim) = (envs[0].obs_dim(), envs[0].act_dim());
    let mut outcomes: Vec<Option<EpisodeOutcome>> = vec![None; n];
    let mut returns = vec![0.0f32; n];
    let mut steps = vec![0usize; n];
    let mut collided = vec![false; n];
    // Position of each world in the current action batch (None once it has finished).
    let mut slot: Vec<Option<usize>> = (0..n).map(Some).collect();
    let mut active = n;
    while active > 0 {
        let batch: Vec<f32> = (0..n)
            .filter(|&i| slot[i].is_some())
            .flat_map(|i| obs[i * obs_dim..(i + 1) * obs_dim].iter().copied())
            .collect();
        let actions = policy.act(&batch, active, true)?;
        if actions.len() != active * act_dim {
            return Err(Error::Shape {
                context: "policy actions",
                expected: active * act_dim,
                got: actions.len(),
            });
        }
        let results: Vec<(usize, crate::env::Step)> = pool.install(|| {
            envs.par_iter_mut()
                .enumerate()
                .filter_map(|(i, env)| slot[i].map(|j| (i, j, env)))
                .map(|(i, j, env)| (i, env.step(&actions[j * act_dim..(j + 1) * act_dim])))
                .collect()
        });
        for (i, step) in results {
            returns[i] += step.reward;
            steps[i] += 1;
            collided[i] |= step.info.collision;
            obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&step.obs);
            if step.terminated || step.truncated {
                outcomes[i] = Some(EpisodeOutcome {
                    task: envs[i].outcome(),
                    ..outcome(
                        first_episode + i,
                        &step.info,
                        steps[i],
                        returns[i],
                        collided[i],
                    )
                });
                slot[i] = None;
            }
        }
        let mut j = 0;
        for s in slot.iter_mut().flatten() {
            *s = j;
            j += 1;
        }
        active = j;
    }
    Ok(outcomes.into_iter().flatten().collect())
}

fn outcome(
    episode: usize,
    info: &StepInfo,
    steps: usize,
    ret: f32,
    collided: bool,
) -> EpisodeOutcome {
    EpisodeOutcome {
        episode,
        success: info.success,
        steps,
        episode_return: ret,
        distance_mm: info.distance_mm,
        rotation_deg: info.rotation_deg,
        collided,
        unstable: info.unstable,
        task: TaskOutcome::None,
    }
}

/// The summary `eval` prints and saves (`--json` prints exactly this object).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub policy: String,
    pub episodes: usize,
    pub eval_seed: u64,
    pub success_rate: f64,
    /// Final distance over all episodes, mm.
    pub distance_mm: Distribution,
    /// Final rotation error over all episodes, deg.
    pub rotation_deg: Distribution,
    /// Final distance over successful episodes, mm.
    pub success_distance_mm: Distribution,
    /// Final rotation error over successful episodes, deg.
    pub success_rotation_deg: Distribution,
    /// Steps to success over successful episodes.
    pub steps_to_success: Distribution,
    pub mean_return: f64,
    /// Episodes with any contact.
    pub collided_episodes: usize,
    /// Episodes cut because the physics blew up.
    pub unstable_episodes: usize,
    /// Indices of the episodes that failed.
    pub failed_episodes: Vec<usize>,
    /// What the task adds (the pick: failures by phase, rise, slip, grip).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskSummary>,
}

impl EvalSummary {
    pub fn from_outcomes(policy: &str, eval_seed: u64, outcomes: &[EpisodeOutcome]) -> Self {
        let col = |f: &dyn Fn(&EpisodeOutcome) -> f64, only_success: bool| -> Vec<f64> {
            outcomes
                .iter()
                .filter(|o| !only_success || o.success)
                .map(f)
                .collect()
        };
        let n = outcomes.len();
        let successes = outcomes.iter().filter(|o| o.success).count();
        EvalSummary {
            policy: policy.to_string(),
            episodes: n,
            eval_seed,
            success_rate: if n == 0 {
                0.0
            } else {
                successes as f64 / n as f64
            },
            distance_mm: Distribution::of(&col(&|o| f64::from(o.distance_mm), false)),
            rotation_deg: Distribution::of(&col(&|o| f64::from(o.rotation_deg), false)),
            success_distance_mm: Distribution::of(&col(&|o| f64::from(o.distance_mm), true)),
            success_rotation_deg: Distribution::of(&col(&|o| f64::from(o.rotation_deg), true)),
            steps_to_success: Distribution::of(&col(&|o| o.steps as f64, true)),
            mean_return: if n == 0 {
                0.0
            } else {
                outcomes
                    .iter()
                    .map(|o| f64::from(o.episode_return))
                    .sum::<f64>()
                    / n as f64
            },
            collided_episodes: outcomes.iter().filter(|o| o.collided).count(),
            unstable_episodes: outcomes.iter().filter(|o| o.unstable).count(),
            failed_episodes: outcomes
                .iter()
                .filter(|o| !o.success)
                .map(|o| o.episode)
                .collect(),
            task: TaskSummary::of(&outcomes.iter().map(|o| o.task).collect::<Vec<_>>()),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let d = Distribution::mean_median_p90;
        format!(
            "policy {}: {} episodes, success {:.1} %\n  final distance (mm): {}\n  final rotation (deg): {}\n  steps to success:    {}\n  mean return {:.2}, episodes with contact {}, unstable {}",
            self.policy,
            self.episodes,
            100.0 * self.success_rate,
            d(&self.distance_mm),
            d(&self.rotation_deg),
            d(&self.steps_to_success),
            self.mean_return,
            self.collided_episodes,
            self.unstable_episodes
        ) + &self
            .task
            .as_ref()
            .map(|t| format!("\n{}", t.to_text()))
            .unwrap_or_default()
    }
}

/// Write per-episode outcomes as CSV: the common columns of
/// [`FINAL_EVAL_COLUMNS`](crate::run_dir::FINAL_EVAL_COLUMNS), then the task's own
/// ([`TaskOutcome::columns`]). The one writer of `eval.csv` and `final_eval.csv`.
pub fn write_outcomes_csv(path: &Path, outcomes: &[EpisodeOutcome]) -> Result<()> {
    let extra = outcomes.first().map_or(&[][..], |o| o.task.columns());
    let mut header: Vec<&str> = crate::run_dir::FINAL_EVAL_COLUMNS.to_vec();
    header.extend_from_slice(extra);
    let mut text = header.join(",") + "\n";
    for o in outcomes {
        let mut fields: Vec<String> = [
            &o.episode as &dyn std::fmt::Display,
            &u8::from(o.success),
            &o.steps,
            &o.episode_return,
            &o.distance_mm,
            &o.rotation_deg,
            &u8::from(o.collided),
            &u8::from(o.unstable),
        ]
        .iter()
        .map(ToString::to_string)
        .collect();
        fields.extend(o.task.values());
        text.push_str(&fields.join(","));
        text.push('\n');
    }
    crate::fsutil::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use crate::distribution::Distribution;

    #[test]
    fn distribution_percentiles_interpolate() {
        let d = Distribution::of(&[4.0, 1.0, 3.0, 2.0, 5.0]);
        assert_eq!(d.median, 3.0);
        assert_eq!(d.mean, 3.0);
        assert!((d.p90 - 4.6).abs() < 1e-12);
        assert_eq!(Distribution::of(&[]), Distribution::default());
    }
}
