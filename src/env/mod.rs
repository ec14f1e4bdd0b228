//! Environments: the [`Env`] interface every task implements, and [`VecEnv`], N
//! independent worlds stepped in parallel with auto-reset.

pub mod point;

use crate::error::{Error, Result};

/// Per-step diagnostics. Fields a task has no use for stay at their defaults.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// Within the success thresholds (distance and rotation).
    pub success: bool,
    /// Distance from the end effector to the target, millimetres.
    pub distance_mm: f32,
    /// Orientation error, degrees.
    pub rotation_deg: f32,
    /// A contact of the arm/gripper with ground, brick or another link occurred.
    pub collision: bool,
    /// A joint target was pushed outside its range (and clamped).
    pub joint_limit: bool,
    /// The physics state blew up (NaN or runaway velocity); the episode was cut.
    pub unstable: bool,
}

/// The result of one step of one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Observation after the step (the final observation if the episode ended).
    pub obs: Vec<f32>,
    pub reward: f32,
    /// The episode reached a terminal state (success, or a configured failure):
    /// no bootstrapping past it.
    pub terminated: bool,
    /// The episode hit its time limit: not a terminal state, bootstrap through it.
    pub truncated: bool,
    pub info: StepInfo,
}

/// A single-world episodic task with continuous observations and actions.
pub trait Env: Send {
    /// Length of the observation vector.
    fn obs_dim(&self) -> usize;
    /// Length of the action vector; actions live in `[-1, 1]`.
    fn act_dim(&self) -> usize;
    /// Start a new episode, drawing its randomness from the env's own seeded stream.
    fn reset(&mut self) -> Vec<f32>;
    /// Apply one action (clipped to `[-1, 1]`).
    fn step(&mut self, action: &[f32]) -> Step;

    // The goal-conditioned view, for hindsight relabelling (HER). A task that has a
    // goal reports what the current state achieved and what the episode asks for, and
    // can recompute an observation and a reward for any other goal. The defaults say
    // "no goals" (`goal_dim() == 0`).

    /// Length of a goal vector; 0 = the task is not goal-conditioned.
    fn goal_dim(&self) -> usize {
        0
    }
    /// The goal the current state achieves (`[goal_dim]`).
    fn achieved_goal(&self) -> Vec<f32> {
        Vec::new()
    }
    /// The goal of the current episode (`[goal_dim]`).
    fn desired_goal(&self) -> Vec<f32> {
        Vec::new()
    }
    /// Rewrite `obs`, observed in a state that achieved `achieved`, as if the episode's
    /// goal were `desired`.
    fn relabel_observation(&self, _obs: &mut [f32], _achieved: &[f32], _desired: &[f32]) {}
    /// The reward, and whether it is a success, of a step that reached `achieved` with
    /// the diagnostics `info` (joint limit, contact) when `desired` was asked.
    fn goal_reward(&self, _achieved: &[f32], _desired: &[f32], _info: &StepInfo) -> (f32, bool) {
        (0.0, false)
    }

    /// Move the success threshold (mm, deg) from the next step on, for a curriculum
    /// (`train.curriculum`). A task without a threshold of that kind ignores it.
    fn set_success_threshold(&mut self, _distance_mm: f64, _rotation_deg: f64) {}
}

/// Return and length of a finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the episode's rewards, undiscounted.
    pub episode_return: f32,
    /// Control steps the episode lasted.
    pub length: usize,
    /// Whether it ended inside the success threshold.
    pub success: bool,
    /// The info of its last step (final distance and rotation, contact, ...).
    pub info: StepInfo,
}

/// The result of stepping every world once.
#[derive(Clone, Debug, Default)]
pub struct VecStep {
    /// Observations to act on next, `[num_envs * obs_dim]`; for a world whose episode
    /// just ended this is the first observation of its new episode.
    pub obs: Vec<f32>,
    /// For each world, the true next observation of this transition, `[num_envs * obs_dim]`
    /// (equal to `obs` except where an episode ended; store this in replay).
    pub next_obs: Vec<f32>,
    /// Reward of each world's transition.
    pub rewards: Vec<f32>,
    /// Each world's transition reached a terminal state (success, a contact that ends the
    /// episode): its value does not bootstrap.
    pub terminated: Vec<bool>,
    /// Each world's episode was cut: by the time limit, or because its physics blew up
    /// (then with reward -1 and the last good observation as the next one, a step the
    /// replay buffer does not store). Not terminal: its value bootstraps.
    pub truncated: Vec<bool>,
    /// Each world's step info.
    pub infos: Vec<StepInfo>,
    /// `Some` for each world whose episode ended on this step.
    pub finished: Vec<Option<EpisodeStats>>,
    /// Goal-conditioned envs only (else empty), `[num_envs * goal_dim]` each: the goal
    /// achieved where the transition started, where it ended, and the episode's goal.
    pub achieved_before: Vec<f32>,
    pub achieved_after: Vec<f32>,
    pub desired: Vec<f32>,
}

struct Slot<E> {
    env: E,
    episode_return: f32,
    length: usize,
    /// Cut the running episode (as a time-out) once `length` reaches this: an episode a
    /// resumed run carries on ([`VecEnv::continue_episodes`]).
    cut_at: Option<usize>,
}

/// N independent worlds stepped in parallel on a dedicated rayon pool.
///
/// Each world owns its seeded random stream, so the results do not depend on the
/// number of threads or on the order in which rayon schedules the worlds.
pub struct VecEnv<E: Env> {
    slots: Vec<Slot<E>>,
    pool: Option<rayon::ThreadPool>,
    obs: Vec<f32>,
    /// The achieved goal of each world's current state (goal-conditioned envs only).
    achieved: Vec<f32>,
    obs_dim: usize,
    act_dim: usize,
    goal_dim: usize,
}

impl<E: Env> VecEnv<E> {
    /// Wrap `envs` (at least one). `threads == 1` steps them on the calling thread;
    /// otherwise a private pool of `threads` workers is built (0 = rayon's default).
    pub fn new(envs: Vec<E>, threads: usize) -> Result<Self> {
        let first = envs
            .first()
            .ok_or_else(|| Error::config("env.worlds", "must be at least 1"))?;
        let (obs_dim, act_dim, goal_dim) = (first.obs_dim(), first.act_dim(), first.goal_dim());
        let pool = if threads == 1 {
            None
        } else {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("brickgrasp-env-{i}"))
                    .build()
                    .map_err(|e| Error::config("env.threads", e.to_string()))?,
            )
        };
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                episode_return: 0.0,
                length: 0,
                cut_at: None,
            })
            .collect::<Vec<_>>();
        Ok(VecEnv {
            obs: vec![0.0; slots.len() * obs_dim],
            achieved: vec![0.0; slots.len() * goal_dim],
            slots,
            pool,
            obs_dim,
            act_dim,
            goal_dim,
        })
    }

    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// Length of a goal vector (0 = not goal-conditioned).
    pub fn goal_dim(&self) -> usize {
        self.goal_dim
    }
    /// The current observations, `[num_envs * obs_dim]`.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }
    /// Access to world `i` (for recording or inspection).
    pub fn env(&self, i: usize) -> Option<&E> {
        self.slots.get(i).map(|s| &s.env)
    }

    fn run<R: Send>(&mut self, f: impl Fn(&mut Slot<E>, usize) -> R + Sync + Send) -> Vec<R> {
        use rayon::prelude::*;
        match &self.pool {
            None => self
                .slots
                .iter_mut()
                .enumerate()
                .map(|(i, s)| f(s, i))
                .collect(),
            Some(pool) => {
                let slots = &mut self.slots;
                pool.install(|| {
                    slots
                        .par_iter_mut()
                        .enumerate()
                        .map(|(i, s)| f(s, i))
                        .collect()
                })
            }
        }
    }

    /// Move the success threshold of every world (see [`Env::set_success_threshold`]).
    pub fn set_success_threshold(&mut self, distance_mm: f64, rotation_deg: f64) {
        for slot in &mut self.slots {
            slot.env.set_success_threshold(distance_mm, rotation_deg);
        }
    }

    /// Reset every world; returns the observations `[num_envs * obs_dim]`.
    pub fn reset(&mut self) -> &[f32] {
        let all = self.run(|slot, _| {
            slot.episode_return = 0.0;
            slot.length = 0;
            slot.cut_at = None;
            let obs = slot.env.reset();
            (obs, slot.env.achieved_goal())
        });
        let g = self.goal_dim;
        for (i, (o, a)) in all.into_iter().enumerate() {
            self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(&o);
            self.achieved[i * g..(i + 1) * g].copy_from_slice(&a);
        }
        &self.obs
    }

    /// Steps each world's running episode has played.
    pub fn episode_lengths(&self) -> Vec<usize> {
        self.slots.iter().map(|s| s.length).collect()
    }

    /// Carry on the episodes a checkpoint interrupted (after [`VecEnv::reset`]): world
    /// `i`'s new episode counts as the one that had played `played[i]` of `max_steps`
    /// steps, so its length includes them and it is cut as a time-out after the rest.
    /// The episodes then end at the same step counts as without the interruption.
    pub fn continue_episodes(&mut self, played: &[usize], max_steps: usize) {
        for (slot, &p) in self.slots.iter_mut().zip(played) {
            if p > 0 && p < max_steps {
                slot.length = p;
                slot.cut_at = Some(max_steps);
            }
        }
    }

    /// Step every world with `actions` (`[num_envs * act_dim]`), resetting those whose
    /// episode ended.
    pub fn step(&mut self, actions: &[f32]) -> Result<VecStep> {
        let expected = self.slots.len() * self.act_dim;
        if actions.len() != expected {
            return Err(Error::Shape {
                context: "VecEnv::step actions",
                expected,
                got: actions.len(),
            });
        }
        let (act_dim, goal_dim) = (self.act_dim, self.goal_dim);
        let results = self.run(|slot, i| {
            let mut step = slot.env.step(&actions[i * act_dim..(i + 1) * act_dim]);
            // The goals of this transition, read before an auto-reset replaces them.
            let goals = (goal_dim > 0).then(|| (slot.env.achieved_goal(), slot.env.desired_goal()));
            slot.episode_return += step.reward;
            slot.length += 1;
            if slot.cut_at.is_some_and(|c| slot.length >= c) {
                step.truncated |= !step.terminated;
            }
            let mut finished = None;
            let mut reset_obs = None;
            if step.terminated || step.truncated {
                finished = Some(EpisodeStats {
                    episode_return: slot.episode_return,
                    length: slot.length,
                    success: step.info.success,
                    info: step.info,
                });
                slot.episode_return = 0.0;
                slot.length = 0;
                slot.cut_at = None;
                reset_obs = Some(slot.env.reset());
            }
            let achieved_now = (goal_dim > 0).then(|| slot.env.achieved_goal());
            (step, finished, reset_obs, goals, achieved_now)
        });
        let n = self.slots.len();
        let mut out = VecStep {
            obs: Vec::with_capacity(n * self.obs_dim),
            next_obs: Vec::with_capacity(n * self.obs_dim),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
            finished: Vec::with_capacity(n),
            achieved_before: std::mem::take(&mut self.achieved),
            achieved_after: Vec::with_capacity(n * goal_dim),
            desired: Vec::with_capacity(n * goal_dim),
        };
        let mut achieved_now_all = Vec::with_capacity(n * goal_dim);
        for (step, finished, reset_obs, goals, achieved_now) in results {
            if let (Some((after, desired)), Some(now)) = (goals, achieved_now) {
                out.achieved_after.extend_from_slice(&after);
                out.desired.extend_from_slice(&desired);
                achieved_now_all.extend_from_slice(&now);
            }
            out.next_obs.extend_from_slice(&step.obs);
            out.obs
                .extend_from_slice(reset_obs.as_deref().unwrap_or(&step.obs));
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            out.infos.push(step.info);
            out.finished.push(finished);
        }
        self.obs.copy_from_slice(&out.obs);
        self.achieved = achieved_now_all;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn continued_episodes_end_where_the_interrupted_ones_would_have() {
        let world = |seed| point::PointReach::new(2, 5, crate::seed::rng(seed, "test", 0));
        let mut first = VecEnv::new(vec![world(1), world(2)], 1).expect("worlds");
        first.reset();
        let still = vec![0.0; 4];
        for _ in 0..3 {
            first.step(&still).expect("step");
        }
        let played = first.episode_lengths();
        assert_eq!(played, [3, 3]);
        // The resumed run: other worlds, the same count.
        let mut resumed = VecEnv::new(vec![world(3), world(4)], 1).expect("worlds");
        resumed.reset();
        resumed.continue_episodes(&played, 5);
        // Which worlds' episodes one more step ends.
        let ends = |env: &mut VecEnv<_>| -> Vec<bool> {
            let step = env.step(&still).expect("step");
            step.finished.iter().map(Option::is_some).collect()
        };
        assert_eq!(ends(&mut resumed), [false, false]);
        let step = resumed.step(&still).expect("step");
        for ended in &step.finished {
            assert_eq!(ended.map(|e| e.length), Some(5));
        }
        assert!(step.truncated.iter().all(|&t| t));
        // The next episodes are whole ones again.
        assert_eq!(resumed.episode_lengths(), [0, 0]);
        for _ in 0..4 {
            resumed.step(&still).expect("step");
        }
        assert_eq!(ends(&mut resumed), [true, true]);
    }
}
