//! Held-out evaluation of the grasp task: the same episodes (seeds, brick poses) as the
//! reach task's `eval`, run by [`crate::eval::run_built_episodes`], with each episode's
//! [`GraspEpisode`] read back from its world.

use super::{GraspEnv, GraspEpisode, Phase};
use crate::config::{Config, PerceptionSource};
use crate::env::{Env, Step};
use crate::error::Result;
use crate::eval::{episode_seed, Distribution};
use crate::perception::DepthSensor;
use crate::policy::Policy;
use crate::robot::Robot;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A grasp env lent to the generic evaluation loop, so its report can be read after.
struct Lent<'a>(&'a mut GraspEnv);

impl Env for Lent<'_> {
    fn obs_dim(&self) -> usize {
        self.0.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.0.act_dim()
    }
    fn reset(&mut self) -> Vec<f32> {
        self.0.reset()
    }
    fn step(&mut self, action: &[f32]) -> Step {
        self.0.step(action)
    }
}

/// Run held-out grasp episodes `episodes` with `policy` on `threads` workers (0 = one
/// per core); returns what each did, in episode order.
pub fn run_grasp_episodes(
    policy: &mut dyn Policy,
    cfg: &Config,
    eval_seed: u64,
    episodes: std::ops::Range<usize>,
    threads: usize,
) -> Result<Vec<(usize, GraspEpisode)>> {
    let robot = Arc::new(Robot::from_config(&cfg.robot)?);
    let sensor = match cfg.perception.source {
        PerceptionSource::Depth => Some(Arc::new(DepthSensor::new(&cfg.perception, &cfg.task)?)),
        PerceptionSource::Truth => None,
    };
    let mut envs = Vec::with_capacity(episodes.len());
    for k in episodes.clone() {
        let mut env = GraspEnv::new(robot.clone(), cfg, episode_seed(eval_seed, k))?;
        if let Some(s) = &sensor {
            env.set_sensor(s.clone());
        }
        envs.push(env);
    }
    let lent: Vec<Lent> = envs.iter_mut().map(Lent).collect();
    crate::eval::run_built_episodes(policy, lent, episodes.start, threads)?;
    Ok(episodes.zip(envs.iter().map(|e| *e.episode())).collect())
}

/// The figures `eval --task grasp` prints and saves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSummary {
    pub policy: String,
    pub episodes: usize,
    pub eval_seed: u64,
    pub success_rate: f64,
    /// Failed episodes by the phase they ended in (reach, approach, close, lift, hold,
    /// done = completed the hold but missed the rise or the slip criterion).
    pub failures_by_phase: Vec<(String, usize)>,
    /// Rise of the brick at the end, mm, over all episodes.
    pub rise_mm: Distribution,
    /// Slip during the hold, mm, over episodes that reached the end of it.
    pub hold_slip_mm: Distribution,
    /// Slip from the grip to the end, mm, over episodes that gripped.
    pub grip_slip_mm: Distribution,
    /// Deepest finger-brick penetration of each episode, mm.
    pub max_penetration_mm: Distribution,
    /// Largest mean pad force of each episode, N.
    pub max_grip_n: Distribution,
    pub steps_to_success: Distribution,
    pub collided_episodes: usize,
    pub unstable_episodes: usize,
    pub failed_episodes: Vec<usize>,
}

impl GraspSummary {
    pub fn from_episodes(policy: &str, eval_seed: u64, eps: &[(usize, GraspEpisode)]) -> Self {
        let col = |f: &dyn Fn(&GraspEpisode) -> Option<f64>| -> Distribution {
            Distribution::of(&eps.iter().filter_map(|(_, e)| f(e)).collect::<Vec<_>>())
        };
        let n = eps.len();
        let ok = eps.iter().filter(|(_, e)| e.success).count();
        GraspSummary {
            policy: policy.to_string(),
            episodes: n,
            eval_seed,
            success_rate: if n == 0 { 0.0 } else { ok as f64 / n as f64 },
            failures_by_phase: Phase::ALL
                .iter()
                .map(|p| {
                    let k = eps
                        .iter()
                        .filter(|(_, e)| !e.success && e.phase == *p)
                        .count();
                    (p.name().to_string(), k)
                })
                .collect(),
            rise_mm: col(&|e| Some(e.rise_mm)),
            hold_slip_mm: col(&|e| (e.phase == Phase::Done).then_some(e.hold_slip_mm)),
            grip_slip_mm: col(&|e| (e.phase >= Phase::Lift).then_some(e.grip_slip_mm)),
            max_penetration_mm: col(&|e| Some(e.max_penetration_mm)),
            max_grip_n: col(&|e| Some(e.max_grip_n)),
            steps_to_success: col(&|e| e.success.then_some(e.steps as f64)),
            collided_episodes: eps.iter().filter(|(_, e)| e.collided).count(),
            unstable_episodes: eps.iter().filter(|(_, e)| e.unstable).count(),
            failed_episodes: eps
                .iter()
                .filter(|(_, e)| !e.success)
                .map(|(k, _)| *k)
                .collect(),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let d = Distribution::median_p90_max;
        let failures: Vec<String> = self
            .failures_by_phase
            .iter()
            .filter(|(_, k)| *k > 0)
            .map(|(p, k)| format!("{p} {k}"))
            .collect();
        format!(
            "policy {} (grasp): {} episodes, success {:.1} %\n  failures by phase: {}\n  brick rise (mm):        {}\n  slip in hold (mm):      {}\n  slip grip..end (mm):    {}\n  max penetration (mm):   {}\n  max grip force (N):     {}\n  steps to success:       {}\n  episodes with contact {}, unstable {}",
            self.policy,
            self.episodes,
            100.0 * self.success_rate,
            if failures.is_empty() {
                "none".to_string()
            } else {
                failures.join(", ")
            },
            d(&self.rise_mm),
            d(&self.hold_slip_mm),
            d(&self.grip_slip_mm),
            d(&self.max_penetration_mm),
            d(&self.max_grip_n),
            d(&self.steps_to_success),
            self.collided_episodes,
            self.unstable_episodes
        )
    }
}

/// Per-episode CSV: `episode,success,phase,steps,rise_mm,hold_slip_mm,grip_slip_mm,
/// max_penetration_mm,max_grip_n,collided,unstable`.
pub fn outcomes_csv(eps: &[(usize, GraspEpisode)]) -> String {
    let mut text = String::from(
        "episode,success,phase,steps,rise_mm,hold_slip_mm,grip_slip_mm,max_penetration_mm,max_grip_n,collided,unstable\n",
    );
    for (k, e) in eps {
        text.push_str(&crate::fsutil::csv_line(&[
            k,
            &u8::from(e.success),
            &e.phase.name(),
            &e.steps,
            &format_args!("{:.3}", e.rise_mm),
            &format_args!("{:.3}", e.hold_slip_mm),
            &format_args!("{:.3}", e.grip_slip_mm),
            &format_args!("{:.4}", e.max_penetration_mm),
            &format_args!("{:.2}", e.max_grip_n),
            &u8::from(e.collided),
            &u8::from(e.unstable),
        ]));
    }
    text
}
