//! A trained actor with its frozen normaliser, as a [`Policy`] for `eval`, `render`
//! and the evaluations during training.

use super::checkpoint::AgentTensors;
use super::nets::{builder, Actor, Grad};
use super::normalizer::Normalizer;
use super::sac::names;
use crate::config::AgentConfig;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::seed::{self, Rng};
use candle_core::Tensor;
use candle_nn::VarMap;
use rand::Rng as _;
use rand_distr::StandardNormal;

/// Actor + normaliser. Raw observations in, actions in `[-1, 1]` out.
pub struct ActorPolicy {
    actor: Actor,
    norm: Normalizer,
    /// Noise for `deterministic = false` (seeded, so sampled rollouts repeat too).
    rng: Rng,
    buf: Vec<f32>,
}

impl ActorPolicy {
    /// Wrap an actor and a normaliser (both are cheap handles; weights are shared).
    pub fn new(actor: Actor, norm: Normalizer, noise_seed: u64) -> Self {
        ActorPolicy {
            actor,
            norm,
            rng: seed::rng(noise_seed, seed::stream::AGENT, 1),
            buf: Vec::new(),
        }
    }

    /// The actor and normaliser stored in an agent tensor file, for an agent of `cfg`
    /// with these dimensions (noise seeded by `noise_seed`).
    pub fn from_tensors(
        tensors: &AgentTensors,
        cfg: &AgentConfig,
        (obs_dim, act_dim): (usize, usize),
        noise_seed: u64,
    ) -> Result<Self> {
        let vars = VarMap::new();
        // The policy of a run is its averaged actor where it kept one.
        let prefix = if cfg.averages_actor() {
            names::ACTOR_AVERAGE
        } else {
            names::ACTOR
        };
        let actor = Actor::new(
            &vars,
            &builder(&vars).pp(prefix),
            obs_dim,
            act_dim,
            &cfg.hidden,
            (cfg.log_std_min, cfg.log_std_max),
            0,
        )?;
        tensors.restore_vars(&vars, &format!("{prefix}."))?;
        let norm = tensors.normalizer(obs_dim, cfg)?;
        Ok(ActorPolicy::new(actor, norm, noise_seed))
    }

    pub fn obs_dim(&self) -> usize {
        self.actor.obs_dim()
    }
    pub fn act_dim(&self) -> usize {
        self.actor.act_dim()
    }

    /// The actor (its deterministic action is `tanh` of its mean).
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// The frozen observation normaliser in front of the actor.
    pub fn normalizer(&self) -> &Normalizer {
        &self.norm
    }
}

impl Policy for ActorPolicy {
    fn act(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        let d = self.obs_dim();
        if obs.len() != n * d {
            return Err(Error::Shape {
                context: "policy observations",
                expected: n * d,
                got: obs.len(),
            });
        }
        self.norm.normalize_into(obs, &mut self.buf);
        let x = Tensor::from_slice(&self.buf, (n, d), &super::device())?;
        let a = if deterministic {
            self.actor.deterministic(&x)?
        } else {
            let k = self.act_dim();
            let eps: Vec<f32> = (0..n * k)
                .map(|_| self.rng.sample(StandardNormal))
                .collect();
            let eps = Tensor::from_vec(eps, (n, k), &super::device())?;
            self.actor.sample(&x, &eps, Grad::Frozen)?.0
        };
        Ok(a.flatten_all()?.to_vec1()?)
    }
}
