//! `[agent]`: the Soft Actor-Critic's hyperparameters, and the named variants ([`Algo`])
//! and critic reducers ([`Reducer`]) they choose from.

use super::{
    check, check_at_least, check_at_most, check_finite, check_positive, check_range, check_within,
    limits, parse_named,
};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// How the Q values of the ensemble are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reducer {
    /// Minimum (clipped double Q for two critics).
    Min,
    /// Arithmetic mean.
    Mean,
    /// Median; for an even count, the mean of the two middle values.
    Median,
}

impl Reducer {
    pub fn name(self) -> &'static str {
        match self {
            Reducer::Min => "min",
            Reducer::Mean => "mean",
            Reducer::Median => "median",
        }
    }
}

/// Which action of the actor the teacher's imitation term (`agent.teacher_weight`)
/// compares with the teacher's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TeacherAction {
    /// The deterministic action `tanh(mean)`, the one evaluations run: the term leaves
    /// the policy's spread to the entropy bonus and its temperature.
    #[default]
    Mean,
    /// The reparameterised sample the SAC loss uses: the term also pulls the spread
    /// towards zero, against the entropy target, and the temperature climbs.
    Sample,
}

/// A named SAC variant: a preset of critic count and reducer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Two critics, minimum (the study's baseline).
    #[default]
    Sac,
    /// Five critics, mean.
    SacMean,
    /// Five critics, median.
    SacMedian,
}

impl Algo {
    /// All named algorithms.
    pub const ALL: [Algo; 3] = [Algo::Sac, Algo::SacMean, Algo::SacMedian];

    /// The name used on the command line and in run names.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::SacMean => "sac-mean",
            Algo::SacMedian => "sac-median",
        }
    }

    /// Parse a command-line name.
    pub fn parse(s: &str) -> Result<Self> {
        parse_named(&Algo::ALL, Algo::name, s, "algo")
    }

    /// Critic count of the preset.
    pub fn critics(self) -> usize {
        match self {
            Algo::Sac => 2,
            Algo::SacMean | Algo::SacMedian => 5,
        }
    }

    /// Reducer of the preset.
    pub fn reducer(self) -> Reducer {
        match self {
            Algo::Sac => Reducer::Min,
            Algo::SacMean => Reducer::Mean,
            Algo::SacMedian => Reducer::Median,
        }
    }
}

/// The agent's hyperparameters (`[agent]`). Defaults follow the study (SB3 SAC) except
/// where a field's doc says otherwise: the entropy target, hindsight relabelling and the
/// averaged actor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Named variant: "sac" | "sac-mean" | "sac-median". Default "sac".
    pub algo: Algo,
    /// Number of critics; unset = the algorithm's (2 or 5). Explicit values win over `algo`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub critics: Option<usize>,
    /// Reducer of the critic ensemble where the TD (or V) target is formed:
    /// "min" | "mean" | "median"; unset = the algorithm's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reducer: Option<Reducer>,
    /// Reducer in the actor loss; unset = the same as `reducer`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actor_reducer: Option<Reducer>,
    /// Use a state-value network V with a target copy (original SAC). Default false.
    pub value_network: bool,
    /// Hidden layer widths of every network. Default [256, 256].
    pub hidden: Vec<usize>,
    /// Learning rate at the start of training; decays linearly to `lr_end`. Default 8e-4.
    pub lr_start: f64,
    /// Learning rate at the end of the budget. Default 3e-4.
    pub lr_end: f64,
    /// Minibatch size, transitions. Default 256.
    pub batch_size: usize,
    /// Replay capacity, transitions. Default 1000000.
    pub buffer_size: usize,
    /// Discount factor. Default 0.99.
    pub gamma: f64,
    /// Polyak coefficient of the target networks, per update. Default 0.005.
    pub tau: f64,
    /// Initial entropy temperature alpha. Default 1.0.
    pub init_alpha: f64,
    /// Target entropy; unset = `target_entropy_per_dim` * dim(A).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_entropy: Option<f64>,
    /// Target entropy per action dimension when `target_entropy` is unset: the target
    /// is this times dim(A). Default -3: a narrower policy than SB3's -1, so the
    /// deterministic policy (the mean) does what the sampled one learned to do
    /// (docs/learning.md, recipe H).
    pub target_entropy_per_dim: f64,
    /// Lower clamp of the actor's log standard deviation. Default -20.
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation. Default 2.
    pub log_std_max: f64,
    /// Adam first-moment decay. Default 0.9.
    pub adam_beta1: f64,
    /// Adam second-moment decay. Default 0.999.
    pub adam_beta2: f64,
    /// Adam epsilon. Default 1e-8.
    pub adam_eps: f64,
    /// Normalise observations with running mean/variance. Default true.
    pub normalize_obs: bool,
    /// Clip of normalised observations (absolute value). Default 10.
    pub obs_clip: f64,
    /// Hindsight relabelling (HER, `future` strategy): relabel `her_k` of every
    /// `her_k + 1` drawn transitions with a goal achieved later in their episode;
    /// 0 = off. Needs a goal-conditioned env (reach and point are; the pick is not).
    /// Unset (the default): 4 on a goal-conditioned task (docs/learning.md, recipe L), 0 on
    /// the others and with n-step returns; a training saves the value it used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub her_k: Option<usize>,
    /// n-step returns: each stored transition sums up to `n_step` discounted rewards
    /// and bootstraps `n_step` steps later; 1 = one-step TD (SAC's). Not with `her_k`.
    /// Default 1.
    pub n_step: usize,
    /// Polyak rate of an averaged copy of the actor, the policy every evaluation runs
    /// (periodic, final, `eval`, `render`): after each update `average <- (1 - rate)
    /// average + rate actor`. The actor itself still acts in training. 0 = off (the
    /// evaluations run the actor). Default 0.001 (docs/learning.md, recipe M).
    pub actor_average_rate: f64,
    /// Layer normalisation (no gain or bias) before every hidden ReLU of the critics and
    /// of V, as in DroQ and CrossQ: it bounds the features the Q values are read from.
    /// Default false (docs/learning.md, recipe N).
    pub critic_layer_norm: bool,
    /// Weight of the Q-filtered behaviour-cloning term in the actor's loss: the actor is
    /// also pulled towards a batch transition's own action wherever the critics rate
    /// that action above the actor's, `bc_weight * mean|Q(s, a_pi)| * |a_pi - a|^2` on
    /// those rows (the `mean|Q|` factor makes the weight independent of the reward's
    /// scale). It lets the scripted pick's transitions (`train.demo_worlds`) teach the
    /// actor directly, not only through the critics, and stops where the actor does
    /// better. 0 = off. Default 0 (docs/grasp.md).
    pub bc_weight: f64,
    /// Weight of the teacher's imitation term in the actor's loss (DAgger's labels under
    /// SAC): the task's scripted reference labels every stored transition with the
    /// action it would take on that observation, whoever acted, and the actor is pulled
    /// towards it on every batch row, `teacher_weight * mean|Q(s, a_pi)| * |a_pi -
    /// a_teacher|^2`. The reference only labels: the actor acts in its own worlds, so
    /// the labels cover the states the actor reaches, not only the reference's. Needs a
    /// task with a scripted reference. 0 = off. Default 0 (docs/grasp.md).
    pub teacher_weight: f64,
    /// The actor's action the teacher's term compares, `"mean"` or `"sample"`
    /// ([`TeacherAction`]). Default `"mean"`.
    pub teacher_action: TeacherAction,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            algo: Algo::Sac,
            critics: None,
            reducer: None,
            actor_reducer: None,
            value_network: false,
            hidden: vec![256, 256],
            lr_start: 8e-4,
            lr_end: 3e-4,
            batch_size: 256,
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            init_alpha: 1.0,
            target_entropy: None,
            target_entropy_per_dim: -3.0,
            log_std_min: -20.0,
            log_std_max: 2.0,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            normalize_obs: true,
            obs_clip: 10.0,
            her_k: None,
            n_step: 1,
            actor_average_rate: 0.001,
            critic_layer_norm: false,
            bc_weight: 0.0,
            teacher_weight: 0.0,
            teacher_action: TeacherAction::Mean,
        }
    }
}

impl AgentConfig {
    /// Hindsight relabelling's `k` on a task whose goals have `goal_dim` values:
    /// `agent.her_k` where it is set, else 4 on a goal-conditioned task without n-step
    /// returns and 0 otherwise.
    pub fn her_k_for(&self, goal_dim: usize) -> usize {
        self.her_k.unwrap_or(if goal_dim > 0 && self.n_step == 1 {
            4
        } else {
            0
        })
    }

    /// The preset of `algo` with everything else at its default.
    pub fn for_algo(algo: Algo) -> Self {
        AgentConfig {
            algo,
            ..AgentConfig::default()
        }
    }

    /// Number of critics in effect.
    pub fn n_critics(&self) -> usize {
        self.critics.unwrap_or_else(|| self.algo.critics())
    }

    /// Reducer of the TD/V target in effect.
    pub fn target_reducer(&self) -> Reducer {
        self.reducer.unwrap_or_else(|| self.algo.reducer())
    }

    /// Reducer of the actor loss in effect.
    pub fn actor_loss_reducer(&self) -> Reducer {
        self.actor_reducer.unwrap_or_else(|| self.target_reducer())
    }

    /// Whether the agent keeps an averaged actor (and its evaluations run it).
    pub fn averages_actor(&self) -> bool {
        self.actor_average_rate > 0.0
    }

    /// Target entropy in effect for an action space of `act_dim` dimensions.
    pub fn target_entropy_for(&self, act_dim: usize) -> f64 {
        self.target_entropy
            .unwrap_or(self.target_entropy_per_dim * act_dim as f64)
    }

    /// Fill every "unset = preset" field with the value in effect, so a saved config
    /// says exactly what ran.
    pub fn resolved(&self) -> Self {
        AgentConfig {
            critics: Some(self.n_critics()),
            reducer: Some(self.target_reducer()),
            actor_reducer: Some(self.actor_loss_reducer()),
            ..self.clone()
        }
    }

    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        check_at_least("agent.critics", self.n_critics(), 1)?;
        check_at_most("agent.critics", self.n_critics(), limits::CRITICS)?;
        check(
            !self.hidden.is_empty() && !self.hidden.contains(&0),
            "agent.hidden",
            || format!("{:?} must list at least one positive width", self.hidden),
        )?;
        for (i, &w) in self.hidden.iter().enumerate() {
            check_at_most(&format!("agent.hidden[{i}]"), w, limits::HIDDEN_WIDTH)?;
        }
        check_positive("agent.lr_start", self.lr_start)?;
        check_positive("agent.lr_end", self.lr_end)?;
        check_at_least("agent.batch_size", self.batch_size, 1)?;
        check_at_most("agent.batch_size", self.batch_size, limits::BATCH_SIZE)?;
        check_at_least("agent.n_step", self.n_step, 1)?;
        check(
            self.n_step == 1 || self.her_k.unwrap_or(0) == 0,
            "agent.n_step",
            || "n-step returns and hindsight relabelling (agent.her_k) do not combine".into(),
        )?;
        check(
            self.buffer_size >= self.batch_size,
            "agent.buffer_size",
            || {
                format!(
                    "{} is smaller than batch_size {}",
                    self.buffer_size, self.batch_size
                )
            },
        )?;
        check_within("agent.gamma", self.gamma, [0.0, 1.0])?;
        check_within(
            "agent.actor_average_rate",
            self.actor_average_rate,
            [0.0, 1.0],
        )?;
        check(
            self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0,
            "agent.tau",
            || format!("{} must be in (0, 1]", self.tau),
        )?;
        check_positive("agent.init_alpha", self.init_alpha)?;
        check_finite("agent.target_entropy_per_dim", self.target_entropy_per_dim)?;
        if let Some(t) = self.target_entropy {
            check_finite("agent.target_entropy", t)?;
        }
        check_range("agent.log_std_min", [self.log_std_min, self.log_std_max])?;
        check(
            self.log_std_min < self.log_std_max,
            "agent.log_std_min",
            || "log_std_min must be below log_std_max".into(),
        )?;
        for (key, v) in [
            ("agent.adam_beta1", self.adam_beta1),
            ("agent.adam_beta2", self.adam_beta2),
        ] {
            check(v.is_finite() && (0.0..1.0).contains(&v), key, || {
                format!("{v} must be in [0, 1)")
            })?;
        }
        check_positive("agent.adam_eps", self.adam_eps)?;
        for (key, v) in [
            ("agent.bc_weight", self.bc_weight),
            ("agent.teacher_weight", self.teacher_weight),
        ] {
            check(v.is_finite() && v >= 0.0, key, || {
                format!("{v} must be a finite weight >= 0")
            })?;
        }
        check_positive("agent.obs_clip", self.obs_clip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unset_relabelling_is_on_for_goal_tasks_only() {
        let a = AgentConfig::default();
        assert_eq!(a.her_k, None);
        assert_eq!(a.her_k_for(7), 4);
        assert_eq!(a.her_k_for(0), 0);
        let n_step = AgentConfig {
            n_step: 3,
            ..a.clone()
        };
        assert_eq!(n_step.her_k_for(7), 0);
        let set = AgentConfig {
            her_k: Some(2),
            ..a
        };
        assert_eq!((set.her_k_for(7), set.her_k_for(0)), (2, 2));
    }
}
