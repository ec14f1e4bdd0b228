//! The SAC agent: networks, optimisers, temperature, and the whole gradient update in
//! one place ([`Sac::update`]).

use super::adam::{polyak, Adam, AdamParams, ScalarAdam};
use super::nets::{builder, copy_vars, vars_under, Actor, Critics, Grad, Mlp};
use super::reduce::Reducer;
use super::replay::Batch;
use super::AgentConfig;
use crate::error::{Error, Result};
use crate::seed::{self, Rng};
use candle_core::{Tensor, Var};
use candle_nn::VarMap;
use rand::Rng as _;
use rand_distr::StandardNormal;

/// Variable-name prefixes, which are also the safetensors key prefixes.
pub mod names {
    pub const ACTOR: &str = "actor";
    pub const CRITIC: &str = "critic";
    pub const CRITIC_TARGET: &str = "critic_target";
    pub const VALUE: &str = "value";
    pub const VALUE_TARGET: &str = "value_target";
}

/// What one update measured (losses before the step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub actor_loss: f32,
    /// `0.5 * sum over critics of the mean squared TD error` (as SB3).
    pub qf_loss: f32,
    /// State-value loss, when the agent has V.
    pub vf_loss: Option<f32>,
    /// Temperature used in this update.
    pub alpha: f32,
    pub alpha_loss: f32,
    /// `-mean log pi(a|s)` of the batch.
    pub entropy: f32,
}

/// The state-value network and its target (original SAC).
pub struct ValueNets {
    pub online: Mlp,
    pub target: Mlp,
    pub opt: Adam,
    online_vars: Vec<(String, Var)>,
    target_vars: Vec<(String, Var)>,
}

/// A Soft Actor-Critic agent with `n` critics.
pub struct Sac {
    pub cfg: AgentConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Every network variable, by name.
    pub vars: VarMap,
    pub actor: Actor,
    pub critics: Critics,
    /// Target critics; absent when the agent bootstraps from a target V instead.
    pub critics_target: Option<Critics>,
    pub value: Option<ValueNets>,
    pub actor_opt: Adam,
    pub critic_opt: Adam,
    pub log_alpha: f64,
    pub alpha_opt: ScalarAdam,
    pub hp: AdamParams,
    pub target_entropy: f64,
    target_reducer: Reducer,
    actor_reducer: Reducer,
    critic_vars: Vec<(String, Var)>,
    critic_target_vars: Vec<(String, Var)>,
    /// Policy noise, replay sampling and warm-up actions.
    pub rng: Rng,
    /// Gradient updates done.
    pub updates: u64,
}

impl Sac {
    /// A fresh agent. Weights come from stream `nets` of `root_seed`, the agent's noise
    /// from stream `agent`.
    pub fn new(cfg: &AgentConfig, obs_dim: usize, act_dim: usize, root_seed: u64) -> Result<Self> {
        cfg.validate()?;
        if obs_dim == 0 || act_dim == 0 {
            return Err(Error::InvalidArgument {
                name: "obs_dim/act_dim",
                reason: format!("{obs_dim}/{act_dim}: both must be positive"),
            });
        }
        let cfg = cfg.resolved();
        let init = seed::derive(root_seed, seed::stream::NETS, 0);
        let vars = VarMap::new();
        let vb = builder(&vars);
        let actor = Actor::new(
            &vars,
            &vb.pp(names::ACTOR),
            obs_dim,
            act_dim,
            &cfg.hidden,
            (cfg.log_std_min, cfg.log_std_max),
            init,
        )?;
        let n = cfg.n_critics();
        let sa = obs_dim + act_dim;
        let critics = Critics::new(&vars, &vb.pp(names::CRITIC), n, sa, &cfg.hidden, init)?;
        let critics_target = if cfg.value_network {
            None
        } else {
            let t = Critics::new(
                &vars,
                &vb.pp(names::CRITIC_TARGET),
                n,
                sa,
                &cfg.hidden,
                init,
            )?;
            copy_vars(&vars, names::CRITIC, names::CRITIC_TARGET)?;
            Some(t)
        };
        let hp = AdamParams {
            beta1: cfg.adam_beta1,
            beta2: cfg.adam_beta2,
            eps: cfg.adam_eps,
        };
        let value = if cfg.value_network {
            let mut dims = vec![obs_dim];
            dims.extend_from_slice(&cfg.hidden);
            dims.push(1);
            let online = Mlp::new(&vars, &vb.pp(names::VALUE), &dims, false, init)?;
            let target = Mlp::new(&vars, &vb.pp(names::VALUE_TARGET), &dims, false, init)?;
            copy_vars(&vars, names::VALUE, names::VALUE_TARGET)?;
            let online_vars = vars_under(&vars, names::VALUE)?;
            let target_vars = vars_under(&vars, names::VALUE_TARGET)?;
            Some(ValueNets {
                online,
                target,
                opt: Adam::new(online_vars.clone(), hp),
                online_vars,
                target_vars,
            })
        } else {
            None
        };
        let critic_vars = vars_under(&vars, names::CRITIC)?;
        let critic_target_vars = if critics_target.is_some() {
            vars_under(&vars, names::CRITIC_TARGET)?
        } else {
            Vec::new()
        };
        Ok(Sac {
            obs_dim,
            act_dim,
            actor_opt: Adam::new(vars_under(&vars, names::ACTOR)?, hp),
            critic_opt: Adam::new(critic_vars.clone(), hp),
            vars,
            actor,
            critics,
            critics_target,
            value,
            log_alpha: cfg.init_alpha.ln(),
            alpha_opt: ScalarAdam::new(),
            hp,
            target_entropy: cfg.target_entropy_for(act_dim),
            target_reducer: cfg.target_reducer(),
            actor_reducer: cfg.actor_loss_reducer(),
            critic_vars,
            critic_target_vars,
            rng: seed::rng(root_seed, seed::stream::AGENT, 0),
            updates: 0,
            cfg,
        })
    }

    /// The current temperature.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    /// Standard normal noise `[rows, act_dim]` from the agent's stream.
    fn noise(&mut self, rows: usize) -> Result<Tensor> {
        let v: Vec<f32> = (0..rows * self.act_dim)
            .map(|_| self.rng.sample(StandardNormal))
            .collect();
        Ok(Tensor::from_vec(v, (rows, self.act_dim), &super::device())?)
    }

    /// Actions for `n` already-normalised observations `[n * obs_dim]`: the mean action
    /// (`deterministic`) or a sample.
    pub fn act(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        let x = Tensor::from_slice(obs, (n, self.obs_dim), &super::device())?;
        let a = if deterministic {
            self.actor.deterministic(&x)?
        } else {
            let eps = self.noise(n)?;
            self.actor.sample(&x, &eps, Grad::Frozen)?.0
        };
        Ok(a.flatten_all()?.to_vec1()?)
    }

    /// `n` uniform random actions in `[-1, 1]` (warm-up).
    pub fn random_actions(&mut self, n: usize) -> Vec<f32> {
        (0..n * self.act_dim)
            .map(|_| self.rng.random_range(-1.0f32..=1.0))
            .collect()
    }

    fn finite(&self, what: &str, v: f32) -> Result<f32> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(Error::Diverged {
                update: self.updates + 1,
                what: format!("{what} = {v}"),
            })
        }
    }

    /// The TD target `r + gamma * (1 - terminated) * next_value`, `[b, 1]`, no gradient.
    pub fn td_target(&self, batch: &Batch, next_value: &Tensor) -> Result<Tensor> {
        let gamma = self.cfg.gamma;
        Ok((&batch.rewards + (batch.not_done.broadcast_mul(next_value)? * gamma)?)?.detach())
    }

    /// One gradient update on `batch` with learning rate `lr`, in the order of SB3 / cleanrl:
    /// temperature loss, critic (and V) step, actor step on the updated critics,
    /// temperature step, polyak. A non-finite loss stops before its step is applied.
    pub fn update(&mut self, batch: &Batch, lr: f64) -> Result<UpdateStats> {
        let b = batch.obs.dim(0)?;
        let alpha = self.alpha();
        let eps_now = self.noise(b)?;
        let eps_next = self.noise(b)?;

        // Policy at s: the graph through the actor is kept for the actor loss.
        let (a_pi, logp_pi) = self.actor.sample(&batch.obs, &eps_now, Grad::Track)?;
        let logp_mean = self.finite("log pi", logp_pi.detach().mean_all()?.to_scalar::<f32>()?)?;
        // d/d(log alpha) of -(log alpha * (log pi + target entropy)).
        let alpha_grad = -(f64::from(logp_mean) + self.target_entropy);
        let alpha_loss = (self.log_alpha * alpha_grad) as f32;

        // Target of the critics.
        let next_value = match (&self.value, &self.critics_target) {
            (Some(v), _) => v.target.forward(&batch.next_obs, Grad::Frozen)?,
            (None, Some(targets)) => {
                let (a2, logp2) = self
                    .actor
                    .sample(&batch.next_obs, &eps_next, Grad::Frozen)?;
                let sa2 = Tensor::cat(&[&batch.next_obs, &a2], 1)?;
                let q2 = self
                    .target_reducer
                    .reduce(&targets.forward(&sa2, Grad::Frozen)?)?;
                (q2 - (logp2 * alpha)?)?
            }
            (None, None) => {
                return Err(Error::InvalidArgument {
                    name: "agent",
                    reason: "neither target critics nor a value network".into(),
                })
            }
        };
        let y = self.td_target(batch, &next_value)?;

        // Target of V (before the critic step, as in the original SAC).
        let v_target = match &self.value {
            Some(_) => {
                let sa_pi = Tensor::cat(&[&batch.obs, &a_pi.detach()], 1)?;
                let q = self
                    .target_reducer
                    .reduce(&self.critics.forward(&sa_pi, Grad::Frozen)?)?;
                Some((q - (logp_pi.detach() * alpha)?)?.detach())
            }
            None => None,
        };

        // Critic step.
        let sa = Tensor::cat(&[&batch.obs, &batch.actions], 1)?;
        let q = self.critics.forward(&sa, Grad::Track)?;
        let qf_loss = (q.broadcast_sub(&y)?.sqr()?.sum_all()? * (0.5 / b as f64))?;
        let qf = self.finite("qf_loss", qf_loss.to_scalar::<f32>()?)?;
        let grads = qf_loss.backward()?;
        self.critic_opt.step(&grads, lr)?;

        // V step.
        let vf_loss = match (&mut self.value, v_target) {
            (Some(v), Some(vt)) => {
                let pred = v.online.forward(&batch.obs, Grad::Track)?;
                let loss = (pred.sub(&vt)?.sqr()?.mean_all()? * 0.5)?;
                let l = loss.to_scalar::<f32>()?;
                if !l.is_finite() {
                    return Err(Error::Diverged {
                        update: self.updates + 1,
                        what: format!("vf_loss = {l}"),
                    });
                }
                v.opt.step(&loss.backward()?, lr)?;
                Some(l)
            }
            _ => None,
        };

        // Actor step: the critics enter frozen, the gradient reaches the actor via a_pi.
        let sa_pi = Tensor::cat(&[&batch.obs, &a_pi], 1)?;
        let q_pi = self
            .actor_reducer
            .reduce(&self.critics.forward(&sa_pi, Grad::Frozen)?)?;
        let actor_loss = ((logp_pi * alpha)? - q_pi)?.mean_all()?;
        let al = self.finite("actor_loss", actor_loss.to_scalar::<f32>()?)?;
        let grads = actor_loss.backward()?;
        self.actor_opt.step(&grads, lr)?;

        // Temperature step (the update above used the old alpha, as SB3).
        self.log_alpha = self
            .alpha_opt
            .step(&self.hp, self.log_alpha, alpha_grad, lr);

        // Targets.
        let tau = self.cfg.tau;
        if self.critics_target.is_some() {
            polyak(&self.critic_vars, &self.critic_target_vars, tau)?;
        }
        if let Some(v) = &self.value {
            polyak(&v.online_vars, &v.target_vars, tau)?;
        }
        self.updates += 1;
        Ok(UpdateStats {
            actor_loss: al,
            qf_loss: qf,
            vf_loss,
            alpha: alpha as f32,
            alpha_loss,
            entropy: -logp_mean,
        })
    }
}

impl Sac {
    /// Whether every network parameter and the temperature are finite.
    pub fn all_finite(&self) -> Result<bool> {
        if !self.log_alpha.is_finite() {
            return Ok(false);
        }
        let data =
            self.vars.data().lock().map_err(|_| {
                Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into()))
            })?;
        for var in data.values() {
            let v: Vec<f32> = var.as_tensor().flatten_all()?.to_vec1()?;
            if !v.iter().all(|x| x.is_finite()) {
                return Ok(false);
            }
        }
        Ok(true)
    }
}
