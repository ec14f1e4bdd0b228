//! Soft Actor-Critic with an ensemble of critics whose Q values are reduced by
//! `min`, `mean` or `median`, in Candle (CPU).
//!
//! * [`nets`]: the layers, the tanh-squashed Gaussian actor, the critics and V.
//! * [`reduce`]: the ensemble reducers.
//! * [`adam`]: Adam with state that can be checkpointed, and the polyak update.
//! * [`replay`]: the replay buffer. [`normalizer`]: running observation statistics.
//! * [`sac`]: the agent and its update (all of the update lives in [`sac::Sac::update`]).
//! * [`fused`], [`passes`]: the kernels and the hand-written forward and backward passes
//!   the update runs on (matrix products through `gemm`, only the gradients in use);
//!   [`sac::Sac::update_autograd`] is the same update through Candle's autograd, the
//!   reference the fused one is tested against.
//! * [`mod@bench`]: timing of updates and of training (`brickgrasp bench --train`).
//! * [`checkpoint`]: safetensors + meta JSON. [`policy`]: a trained actor as a [`crate::policy::Policy`].
//!
//! Named algorithms ([`Algo`]): `sac` (2 critics, min: the study's baseline), `sac-mean`
//! (5 critics, mean), `sac-median` (5 critics, median). None of them uses the state-value
//! network by default (like Stable-Baselines3, which the study used); `value_network = true`
//! switches to the original SAC formulation with V and a target V.
//!
//! Where the reducer is used:
//! * without V: in the TD target, over the target critics at `(s', a' ~ pi(s'))`;
//! * with V: in the target of V, over the online critics at `(s, a ~ pi(s))` (the Q
//!   target is then `r + gamma * V_target(s')`);
//! * in the actor loss, over the online critics at `(s, a ~ pi(s))`: by default the same
//!   reducer (`actor_reducer` unset), as Stable-Baselines3 does with `min` for any number
//!   of critics; set `actor_reducer` to decouple them.

pub mod adam;
pub mod bench;
pub mod checkpoint;
pub mod fused;
pub mod nets;
pub mod normalizer;
pub mod passes;
pub mod policy;
pub mod reduce;
pub mod replay;
pub mod sac;

pub use checkpoint::{Checkpoint, Counters, Meta};
pub use normalizer::Normalizer;
pub use policy::{load_policy, ActorPolicy};
pub use reduce::Reducer;
pub use replay::ReplayBuffer;
pub use sac::{Sac, UpdateStats};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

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
        Algo::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| Error::InvalidArgument {
                name: "algo",
                reason: format!("`{s}` is not one of sac, sac-mean, sac-median"),
            })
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

/// The agent's hyperparameters (`[agent]`). Defaults follow the study (SB3 SAC).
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
    /// Target entropy; unset = -dim(A).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_entropy: Option<f64>,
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
    /// 0 = off. Needs a goal-conditioned env. Default 0.
    pub her_k: usize,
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
            log_std_min: -20.0,
            log_std_max: 2.0,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            normalize_obs: true,
            obs_clip: 10.0,
            her_k: 0,
        }
    }
}

impl AgentConfig {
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

    /// Target entropy in effect for an action space of `act_dim` dimensions.
    pub fn target_entropy_for(&self, act_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(act_dim as f64))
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
        let bad = |key: &str, reason: String| Err(Error::config(format!("agent.{key}"), reason));
        let n = self.n_critics();
        if n == 0 {
            return bad("critics", "must be at least 1".into());
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                format!("{:?} must list at least one positive width", self.hidden),
            );
        }
        for (key, v) in [("lr_start", self.lr_start), ("lr_end", self.lr_end)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("{v} must be positive"));
            }
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be at least 1".into());
        }
        if self.buffer_size < self.batch_size {
            return bad(
                "buffer_size",
                format!(
                    "{} is smaller than batch_size {}",
                    self.buffer_size, self.batch_size
                ),
            );
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return bad("gamma", format!("{} must be in [0, 1]", self.gamma));
        }
        if !(self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", format!("{} must be in (0, 1]", self.tau));
        }
        if !(self.init_alpha.is_finite() && self.init_alpha > 0.0) {
            return bad(
                "init_alpha",
                format!("{} must be positive", self.init_alpha),
            );
        }
        if let Some(t) = self.target_entropy {
            if !t.is_finite() {
                return bad("target_entropy", "must be finite".into());
            }
        }
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return bad(
                "log_std_min",
                format!(
                    "[{}, {}] is not a non-empty finite range",
                    self.log_std_min, self.log_std_max
                ),
            );
        }
        for (key, v) in [
            ("adam_beta1", self.adam_beta1),
            ("adam_beta2", self.adam_beta2),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return bad(key, format!("{v} must be in [0, 1)"));
            }
        }
        if !(self.adam_eps.is_finite() && self.adam_eps > 0.0) {
            return bad("adam_eps", format!("{} must be positive", self.adam_eps));
        }
        if !(self.obs_clip.is_finite() && self.obs_clip > 0.0) {
            return bad("obs_clip", format!("{} must be positive", self.obs_clip));
        }
        Ok(())
    }
}

/// The tensor device of the agent (CPU; the project has no GPU path).
pub fn device() -> candle_core::Device {
    candle_core::Device::Cpu
}
