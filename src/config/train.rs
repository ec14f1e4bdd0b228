//! `[train]`: the training schedule, its budget, evaluations, checkpoints and
//! demonstrations, and the curriculum on the success threshold.

use super::{
    check, check_at_least, check_at_most, check_non_negative, check_positive, limits, AgentConfig,
};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Root seed of the held-out evaluation set unless configured otherwise (`train.eval_seed`,
/// which `train`, and `eval` and `render` without `--seed`, use). It is not the training
/// seed, so every run is measured on the same poses.
pub const DEFAULT_EVAL_SEED: u64 = 20_240_601;

/// Training schedule (`[train]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Stop after this many training episodes (all worlds); 0 = no episode limit.
    /// Default 0 (the default budget is `minutes`). The study's protocol is 15000.
    pub episodes: u64,
    /// Stop after this many environment steps; 0 = no step limit. Default 0.
    pub steps: u64,
    /// Stop after this much training wall time (summed over resumed sessions), minutes;
    /// 0 = no time limit. The run then writes its checkpoint and final evaluation as at
    /// any other budget. The learning-rate schedule follows `episodes`/`steps` only (a
    /// wall-clock budget would make it depend on the machine); with neither set the rate
    /// stays at `agent.lr_start`. Default 10 (docs/learning.md, "What the default gives").
    pub minutes: f64,
    /// Uniform random actions, and no updates, for the first this many environment
    /// steps. Default 10000.
    pub learning_starts: u64,
    /// Gradient updates per environment transition (UTD ratio); fractions accumulate.
    /// Default 0.25 (docs/learning.md, recipes I and O).
    pub updates_per_step: f64,
    /// Evaluation period, training episodes. Default 25 (the study's).
    pub eval_every_episodes: u64,
    /// Deterministic episodes per periodic evaluation; 0 = none. Default 20.
    pub eval_episodes: usize,
    /// Deterministic held-out episodes after training. Default 100.
    pub final_eval_episodes: usize,
    /// Checkpoint period, training episodes. Default 100.
    pub checkpoint_every_episodes: u64,
    /// Also write a checkpoint once this many minutes of wall time have passed since the
    /// last one (or since the session started), so that a kill loses at most that much
    /// work however slow the episodes are; a checkpoint is written when either period
    /// is due. It only decides when the state is saved, never what the run computes:
    /// the same seed and config give the same run whatever the timing. 0 = episode
    /// checkpoints only. Default 2.
    pub checkpoint_minutes: f64,
    /// Also write the replay buffer's stored transitions with each checkpoint
    /// (`checkpoint/replay.safetensors`), so that `--resume` goes on learning from them
    /// instead of re-warming an empty buffer. Costs disk: 292 bytes per
    /// transition with the default task, up to `agent.buffer_size` transitions.
    /// Default true.
    pub checkpoint_replay: bool,
    /// Root seed of the held-out evaluation set. Default 20240601.
    pub eval_seed: u64,
    /// Threads of the tensor kernels in the update (`RAYON_NUM_THREADS` /
    /// `CANDLE_NUM_THREADS`, set by the command line before any tensor work); 0 = all
    /// cores. Default 1 (docs/figures.md, the update's tensor kernels on 2 threads).
    pub update_threads: usize,
    /// Step the worlds on their own threads while the gradient updates run (the results
    /// are bitwise the same either way). Default true.
    pub overlap: bool,
    /// Run each periodic evaluation on its own thread, on a snapshot of the policy,
    /// while training goes on (the rows are the same either way; they appear one
    /// period later). Default true.
    pub background_eval: bool,
    /// A curriculum on the success threshold (`[train.curriculum]`). Default: none
    /// (`levels = 0`).
    pub curriculum: CurriculumConfig,
    /// Demonstrations: the first `demo_worlds` worlds act with the task's scripted
    /// reference policy instead of the actor, so its episodes fill the replay buffer
    /// beside the agent's own (the pick's first successes come from them). Their episodes
    /// count in the budget, not in the training return and success. Must be fewer than
    /// `env.worlds`; 0 = none. Default 0.
    pub demo_worlds: usize,
    /// Env steps (all worlds) after which the demonstration worlds hand over to the
    /// actor; 0 = demonstrate for the whole run. Default 0.
    pub demo_steps: u64,
    /// Demonstrations that hand over mid-episode: each episode of a demonstration world
    /// is driven by the reference for a number of steps drawn uniformly from
    /// `0..=demo_handover_steps`, then by the actor, so the actor practises every later
    /// phase from the states the reference leads to (the reset-to-demonstration lever).
    /// Those episodes still count as demonstrations (not in the training success).
    /// Needs `demo_worlds > 0`; 0 = the reference drives whole episodes. Default 0.
    pub demo_handover_steps: usize,
    /// A run folder whose trained agent starts this one (`train --init-from RUN`): the
    /// same robot and observation layout, and its task the same or one this task builds
    /// on (a reach agent starts the pick). Read when the run starts, not on resume.
    /// Unset by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
    /// With `init_from`: the critics learn this many updates before the actor takes a
    /// step, so the started policy is not steered by values of the old task. Default 0.
    pub init_critic_updates: u64,
    /// Keep the observation statistics as the run starts with them (an `init_from`
    /// run's, or the identity) instead of folding in every batch: a started policy then
    /// keeps seeing its inputs as it learnt them, where the new task's states would
    /// shift them (the pick's spend their time near the brick). Default false.
    pub freeze_normalizer: bool,
    /// Also write the rows of `metrics.csv` as TensorBoard scalars into the run folder
    /// (`events.out.tfevents.*`, flushed after each row: `tensorboard --logdir runs`
    /// shows a training live). `train --no-tensorboard` turns it off. Default true.
    pub tensorboard: bool,
}

/// A curriculum on the success threshold (`[train.curriculum]`): the training worlds
/// start with a looser threshold and tighten it geometrically, in `levels` steps, to the
/// task's own (`task.success_distance_mm` / `success_rotation_deg`), each time the success
/// rate of the last 100 training episodes at the current level reaches `promote_at`.
/// Evaluations always use the task's threshold. Transitions already in the replay buffer
/// keep the rewards of the level they were collected at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// Steps from the start threshold to the task's; 0 = no curriculum. Default 0.
    pub levels: u32,
    /// Distance threshold of level 0, mm. Default 10 (the study's bar).
    pub start_distance_mm: f64,
    /// Rotation threshold of level 0, deg. Default 15 (the study's bar).
    pub start_rotation_deg: f64,
    /// Training success rate (last 100 episodes at the level) that moves to the next
    /// level, 0..1. Default 0.9.
    pub promote_at: f64,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        CurriculumConfig {
            levels: 0,
            start_distance_mm: 10.0,
            start_rotation_deg: 15.0,
            promote_at: 0.9,
        }
    }
}

impl CurriculumConfig {
    /// The (distance mm, rotation deg) threshold of `level` for a task whose own is
    /// `target`: geometric from the start to `target`, which it reaches at `levels`.
    pub fn threshold(&self, level: u32, target: (f64, f64)) -> (f64, f64) {
        if self.levels == 0 {
            return target;
        }
        let f = f64::from(level.min(self.levels)) / f64::from(self.levels);
        let geo = |start: f64, end: f64| start * (end / start).powf(f);
        (
            geo(self.start_distance_mm, target.0),
            geo(self.start_rotation_deg, target.1),
        )
    }

    fn validate(&self) -> Result<()> {
        if self.levels == 0 {
            return Ok(());
        }
        check_positive("train.curriculum.start_distance_mm", self.start_distance_mm)?;
        check_positive(
            "train.curriculum.start_rotation_deg",
            self.start_rotation_deg,
        )?;
        check(
            self.promote_at.is_finite() && self.promote_at > 0.0 && self.promote_at <= 1.0,
            "train.curriculum.promote_at",
            || format!("{} must be in (0, 1]", self.promote_at),
        )
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes: 0,
            steps: 0,
            minutes: 10.0,
            learning_starts: 10_000,
            updates_per_step: 0.25,
            eval_every_episodes: 25,
            eval_episodes: 20,
            final_eval_episodes: 100,
            checkpoint_every_episodes: 100,
            checkpoint_minutes: 2.0,
            checkpoint_replay: true,
            eval_seed: DEFAULT_EVAL_SEED,
            update_threads: 1,
            overlap: true,
            background_eval: true,
            curriculum: CurriculumConfig::default(),
            demo_worlds: 0,
            demo_steps: 0,
            demo_handover_steps: 0,
            init_from: None,
            init_critic_updates: 0,
            freeze_normalizer: false,
            tensorboard: true,
        }
    }
}

impl TrainConfig {
    /// Reject values out of range, naming the key (`agent`: its buffer must reach
    /// `learning_starts`).
    pub fn validate(&self, agent: &AgentConfig) -> Result<()> {
        check_non_negative("train.minutes", self.minutes)?;
        check(
            self.episodes > 0 || self.steps > 0 || self.minutes > 0.0,
            "train.episodes",
            || "episodes, steps and minutes are all 0: training would never stop".into(),
        )?;
        check_non_negative("train.updates_per_step", self.updates_per_step)?;
        check_at_least("train.eval_every_episodes", self.eval_every_episodes, 1)?;
        // A run's result is its final evaluation: none would report 0 % of nothing.
        check_at_least("train.final_eval_episodes", self.final_eval_episodes, 1)?;
        check_at_most("train.update_threads", self.update_threads, limits::THREADS)?;
        check_at_least(
            "train.checkpoint_every_episodes",
            self.checkpoint_every_episodes,
            1,
        )?;
        check_non_negative("train.checkpoint_minutes", self.checkpoint_minutes)?;
        self.curriculum.validate()?;
        check(
            self.demo_handover_steps == 0 || self.demo_worlds > 0,
            "train.demo_handover_steps",
            || {
                format!(
                    "{} hands demonstrations over, but train.demo_worlds is 0: no world demonstrates",
                    self.demo_handover_steps
                )
            },
        )?;
        // Updates start once the buffer holds learning_starts transitions: a smaller
        // buffer never gets there and the run would train without a single update.
        check(
            agent.buffer_size as u64 >= self.learning_starts,
            "agent.buffer_size",
            || {
                format!(
                    "{} is smaller than train.learning_starts = {}: no update would ever run",
                    agent.buffer_size, self.learning_starts
                )
            },
        )
    }

    /// The seed of the validation set used by the periodic evaluations.
    pub fn validation_seed(&self) -> u64 {
        crate::seed::derive(self.eval_seed, "validation", 0)
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    #[test]
    fn a_buffer_smaller_than_learning_starts_is_refused() {
        // It used to train for its whole budget without one gradient update.
        let text = "[agent]\nbuffer_size = 5000\n[train]\nlearning_starts = 10000\n";
        let err = Config::from_toml_str(text, "t.toml").expect_err("never updates");
        let msg = err.to_string();
        assert!(
            msg.contains("agent.buffer_size") && msg.contains("learning_starts"),
            "{msg}"
        );
        let ok = "[agent]\nbuffer_size = 10000\n[train]\nlearning_starts = 10000\n";
        Config::from_toml_str(ok, "t.toml").expect("as large as learning_starts");
    }

    #[test]
    fn a_negative_or_non_finite_checkpoint_period_in_minutes_is_refused_by_name() {
        for bad in ["-1.0", "nan", "inf"] {
            let text = format!("[train]\ncheckpoint_minutes = {bad}\n");
            let err = Config::from_toml_str(&text, "t.toml").expect_err(bad);
            let msg = err.to_string();
            assert!(
                msg.contains("train.checkpoint_minutes") && !msg.contains('\n'),
                "{bad}: {msg}"
            );
        }
        for good in ["0.0", "0.5", "2"] {
            let text = format!("[train]\ncheckpoint_minutes = {good}\n");
            Config::from_toml_str(&text, "t.toml").expect(good);
        }
    }
}
