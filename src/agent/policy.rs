//! A trained actor with its frozen normaliser, as a [`Policy`] for `eval`, `render`
//! and the evaluations during training.

use super::checkpoint::Checkpoint;
use super::nets::{builder, Actor, Grad};
use super::normalizer::Normalizer;
use super::sac::names;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::seed::{self, Rng};
use candle_core::Tensor;
use candle_nn::VarMap;
use rand::Rng as _;
use rand_distr::StandardNormal;
use std::path::Path;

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

    /// Load the actor and normaliser of the latest checkpoint of a run folder.
    pub fn from_run(run_dir: &Path) -> Result<(Config, Self)> {
        if !run_dir.is_dir() {
            return Err(Error::Run {
                path: run_dir.to_path_buf(),
                reason: "no such run folder".into(),
            });
        }
        let ck = Checkpoint::load(run_dir)?;
        let cfg = ck.meta.config.clone();
        let vars = VarMap::new();
        let actor = Actor::new(
            &vars,
            &builder(&vars).pp(names::ACTOR),
            ck.meta.obs_dim,
            ck.meta.act_dim,
            &cfg.agent.hidden,
            (cfg.agent.log_std_min, cfg.agent.log_std_max),
            0,
        )?;
        ck.restore_vars(&vars, &format!("{}.", names::ACTOR))?;
        let norm = ck.normalizer()?;
        Ok((cfg.clone(), ActorPolicy::new(actor, norm, cfg.seed)))
    }

    pub fn obs_dim(&self) -> usize {
        self.actor.obs_dim()
    }
    pub fn act_dim(&self) -> usize {
        self.actor.act_dim()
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

/// Load the trained policy of `run_dir` (its latest checkpoint) and the run's config.
/// The policy takes raw observations and normalises them with the statistics saved
/// with the model (frozen).
pub fn load_policy(run_dir: &Path) -> Result<(Config, Box<dyn Policy>)> {
    let (cfg, p) = ActorPolicy::from_run(run_dir)?;
    Ok((cfg, Box::new(p)))
}
