//! The SAC agent: networks, optimisers, temperature and construction here; the gradient
//! update twice, as the same eight named phases (policy, target, value target, critics,
//! value step, actor, temperature, polyak): [`Sac::update`] in `fused_update.rs` and
//! [`Sac::update_autograd`] in `autograd.rs`.
//!
//! The update runs on fused kernels (the crate's own `agent::fused` and `agent::passes`):
//! hand-written forward and backward passes over `gemm`, computing only the gradients in
//! use.
//! [`Sac::update_autograd`] is the same update through Candle's autograd, kept as the
//! reference the fused one is tested against.
//!
//! Threads: the update runs the critics (and the two actor passes, and the optimiser's
//! tensors) as independent tasks on a private pool of [`default_threads`] workers
//! ([`Sac::set_threads`] changes it); every matrix product inside a task is
//! single-threaded. No sum is ever split between threads, so the result is bitwise the
//! same for any thread count.

mod autograd;
mod fused_update;

use super::adam::{Adam, AdamParams, LayerSlots, ScalarAdam};
use super::fused::kernels::{concat_cols, ensure_len};
use super::fused::pool::{for_each, join, make_pool};
use super::fused::storage::View;
use super::nets::{builder, copy_vars, vars_under, Actor, Critics, Grad, Mlp};
use super::passes::{ActorNet, ActorWork, ScalarNet, ScalarWork};
use super::reduce::Reducer;
use super::replay::Batch;
use super::AgentConfig;
use crate::config::TeacherAction;
use crate::error::{Error, Result};
use crate::seed::{self, Rng};
use candle_core::{Tensor, Var};
use candle_nn::VarMap;
use rand::Rng as _;
use rand_distr::StandardNormal;

/// Threads of the update unless set otherwise: `RAYON_NUM_THREADS` if set (the command
/// line sets it from `train.update_threads`), else the physical core count (Candle's
/// own rule, `candle_core::utils::get_num_threads`).
pub fn default_threads() -> usize {
    candle_core::utils::get_num_threads().max(1)
}

fn fill_noise(rng: &mut Rng, v: &mut Vec<f32>, n: usize) {
    v.clear();
    v.extend((0..n).map(|_| rng.sample::<f32, _>(StandardNormal)));
}

/// Sum of squared errors of `pred` against `target`; `grad = (pred - target) * scale`.
fn squared_error(pred: &[f32], target: &[f32], grad: &mut [f32], scale: f32) -> f64 {
    let mut sse = 0.0f64;
    for ((&p, &t), g) in pred.iter().zip(target).zip(grad.iter_mut()) {
        let e = p - t;
        sse += f64::from(e) * f64::from(e);
        *g = e * scale;
    }
    sse
}

/// `v`, or the divergence of update `update` naming `what`.
fn finite(update: u64, what: &str, v: f32) -> Result<f32> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::Diverged {
            update,
            what: format!("{what} = {v}"),
        })
    }
}

/// [`finite`] for a loss computed after update `update` applied the critics' step (and
/// V's): a failure leaves that step in the agent, and the error says so.
fn finite_after_critic_step(update: u64, what: &str, v: f32) -> Result<f32> {
    finite(update, what, v).map_err(|e| match e {
        Error::Diverged { update, what } => Error::Diverged {
            update,
            what: format!("{what}, after this update's critic step was applied"),
        },
        e => e,
    })
}

fn mean_f64(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

/// Reused buffers of the fused update.
#[derive(Default)]
struct Workspace {
    eps_now: Vec<f32>,
    eps_next: Vec<f32>,
    /// `[obs | action]` of the batch, of the next state with `a'`, of the state with `a_pi`.
    sa: Vec<f32>,
    s2a2: Vec<f32>,
    sapi: Vec<f32>,
    actor_now: ActorWork,
    actor_next: ActorWork,
    critics: Vec<ScalarWork>,
    value: ScalarWork,
    value_target: ScalarWork,
    /// Q values `[batch, critics]`, their reduction, and its weights.
    q: Vec<f32>,
    red: Vec<f32>,
    weights: Vec<f32>,
    y: Vec<f32>,
    v_target: Vec<f32>,
    da: Vec<f32>,
    /// The actor loss's gradient with respect to the pre-squash mean, where a term of
    /// the deterministic action has one (empty otherwise).
    dmean: Vec<f32>,
    /// The reduced Q of the batch's own actions, for the behaviour-cloning filter.
    q_batch: Vec<f32>,
}

/// Gather the outputs of the critics into `q` (`rows x n`).
fn gather_q(q: &mut Vec<f32>, critics: &[ScalarWork], rows: usize) {
    let n = critics.len();
    ensure_len(q, rows * n);
    for (i, cw) in critics.iter().enumerate() {
        for r in 0..rows {
            q[r * n + i] = cw.out[r];
        }
    }
}

/// Variable-name prefixes, which are also the safetensors key prefixes.
pub mod names {
    pub const ACTOR: &str = "actor";
    pub const ACTOR_AVERAGE: &str = "actor_average";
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

impl UpdateStats {
    /// The stats of an update from its losses, the temperature it used and the batch's
    /// mean log-probability (both updates report through this).
    fn of(
        actor_loss: f32,
        qf_loss: f32,
        vf_loss: Option<f32>,
        alpha: f64,
        alpha_loss: f32,
        logp_mean: f32,
    ) -> Self {
        UpdateStats {
            actor_loss,
            qf_loss,
            vf_loss,
            alpha: alpha as f32,
            alpha_loss,
            entropy: -logp_mean,
        }
    }
}

/// The state-value network and its target (original SAC).
pub struct ValueNets {
    pub online: Mlp,
    pub target: Mlp,
    pub opt: Adam,
    online_vars: Vec<(String, Var)>,
    target_vars: Vec<(String, Var)>,
    slots: LayerSlots,
}

impl ValueNets {
    /// V and its target (a copy of it) under [`names::VALUE`] and [`names::VALUE_TARGET`]
    /// in `vars`, weights from the stream `init`, with V's optimiser.
    fn new(
        vars: &VarMap,
        cfg: &AgentConfig,
        obs_dim: usize,
        init: u64,
        hp: AdamParams,
    ) -> Result<Self> {
        let vb = builder(vars);
        let ln = cfg.critic_layer_norm;
        let mut dims = vec![obs_dim];
        dims.extend_from_slice(&cfg.hidden);
        dims.push(1);
        let new_value = |prefix: &str| {
            Mlp::new(vars, &vb.pp(prefix), &dims, false, init).map(|m| m.with_layer_norm(ln))
        };
        let online = new_value(names::VALUE)?;
        let target = new_value(names::VALUE_TARGET)?;
        copy_vars(vars, names::VALUE, names::VALUE_TARGET)?;
        let online_vars = vars_under(vars, names::VALUE)?;
        let target_vars = vars_under(vars, names::VALUE_TARGET)?;
        let opt = Adam::new(online_vars.clone(), hp);
        let slots = opt.slots_of(&online.layers)?;
        Ok(ValueNets {
            online,
            target,
            opt,
            online_vars,
            target_vars,
            slots,
        })
    }
}

/// A Soft Actor-Critic agent with `n` critics.
pub struct Sac {
    pub cfg: AgentConfig,
    /// Observation length (network input).
    pub obs_dim: usize,
    /// Action length (the arm's joints).
    pub act_dim: usize,
    /// Every network variable, by name.
    pub vars: VarMap,
    pub actor: Actor,
    /// The Polyak-averaged actor the evaluations run (`agent.actor_average_rate` > 0).
    pub actor_average: Option<Actor>,
    /// The online critics (`critic.0`, `critic.1`, ...).
    pub critics: Critics,
    /// Target critics; absent when the agent bootstraps from a target V instead.
    pub critics_target: Option<Critics>,
    /// State-value network and its target (`agent.value_network`).
    pub value: Option<ValueNets>,
    /// Adam state of the actor's variables.
    pub actor_opt: Adam,
    /// The actor takes no step before this many updates (the critics learn a new task's
    /// values first when an agent starts from another's, `train.init_critic_updates`).
    /// 0 by default.
    pub hold_actor_until: u64,
    /// Adam state of the critics' (and V's) variables.
    pub critic_opt: Adam,
    /// Log of the entropy temperature (learned, so it stays positive).
    pub log_alpha: f64,
    /// Adam state of `log_alpha`.
    pub alpha_opt: ScalarAdam,
    /// Adam's betas and epsilon, shared by the three optimisers.
    pub hp: AdamParams,
    /// The entropy the temperature steers the policy towards, nats.
    pub target_entropy: f64,
    target_reducer: Reducer,
    actor_reducer: Reducer,
    critic_vars: Vec<(String, Var)>,
    critic_target_vars: Vec<(String, Var)>,
    /// The actor's variables and the averaged actor's, in the same order (empty without
    /// an average).
    actor_vars: Vec<(String, Var)>,
    actor_average_vars: Vec<(String, Var)>,
    /// Policy noise, replay sampling and warm-up actions.
    pub rng: Rng,
    /// Gradient updates done.
    pub updates: u64,
    threads: usize,
    pool: Option<rayon::ThreadPool>,
    /// Optimiser slots of every critic's layers, and of the actor's ([`Actor::layers`]).
    critic_slots: Vec<LayerSlots>,
    actor_slots: LayerSlots,
    work: Workspace,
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
        let new_actor = |prefix: &str| {
            Actor::new(
                &vars,
                &vb.pp(prefix),
                obs_dim,
                act_dim,
                &cfg.hidden,
                (cfg.log_std_min, cfg.log_std_max),
                init,
            )
        };
        let actor = new_actor(names::ACTOR)?;
        let n = cfg.n_critics();
        let sa = obs_dim + act_dim;
        let ln = cfg.critic_layer_norm;
        let new_critics =
            |prefix: &str| Critics::new(&vars, &vb.pp(prefix), n, sa, &cfg.hidden, ln, init);
        let critics = new_critics(names::CRITIC)?;
        let critics_target = if cfg.value_network {
            None
        } else {
            let t = new_critics(names::CRITIC_TARGET)?;
            copy_vars(&vars, names::CRITIC, names::CRITIC_TARGET)?;
            Some(t)
        };
        let hp = AdamParams {
            beta1: cfg.adam_beta1,
            beta2: cfg.adam_beta2,
            eps: cfg.adam_eps,
        };
        let value = if cfg.value_network {
            Some(ValueNets::new(&vars, &cfg, obs_dim, init, hp)?)
        } else {
            None
        };
        let critic_vars = vars_under(&vars, names::CRITIC)?;
        let critic_target_vars = if critics_target.is_some() {
            vars_under(&vars, names::CRITIC_TARGET)?
        } else {
            Vec::new()
        };
        let actor_vars = vars_under(&vars, names::ACTOR)?;
        // Built last, so an agent without it draws the same initial weights.
        let (actor_average, actor_average_vars) = if cfg.averages_actor() {
            let average = new_actor(names::ACTOR_AVERAGE)?;
            copy_vars(&vars, names::ACTOR, names::ACTOR_AVERAGE)?;
            (Some(average), vars_under(&vars, names::ACTOR_AVERAGE)?)
        } else {
            (None, Vec::new())
        };
        let actor_opt = Adam::new(actor_vars.clone(), hp);
        let critic_opt = Adam::new(critic_vars.clone(), hp);
        let actor_slots = actor_opt.slots_of(actor.layers())?;
        let critic_slots = critics
            .nets
            .iter()
            .map(|net| critic_opt.slots_of(&net.layers))
            .collect::<Result<Vec<_>>>()?;
        let threads = default_threads();
        Ok(Sac {
            obs_dim,
            act_dim,
            actor_opt,
            hold_actor_until: 0,
            critic_opt,
            vars,
            actor,
            actor_average,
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
            actor_vars,
            actor_average_vars,
            rng: seed::rng(root_seed, seed::stream::AGENT, 0),
            updates: 0,
            pool: make_pool(threads)?,
            threads,
            critic_slots,
            actor_slots,
            work: Workspace {
                critics: (0..n).map(|_| ScalarWork::default()).collect(),
                ..Workspace::default()
            },
            cfg,
        })
    }

    /// Threads of the update.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Run the update on `threads` threads (1 = on the calling thread only). The
    /// result does not depend on it.
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        let threads = threads.max(1);
        if threads != self.threads {
            self.pool = make_pool(threads)?;
            self.threads = threads;
        }
        Ok(())
    }

    /// The actor the evaluations run: the averaged one where there is one.
    pub fn evaluation_actor(&self) -> &Actor {
        self.actor_average.as_ref().unwrap_or(&self.actor)
    }

    /// Move the averaged actor towards the actor (phase 8, after the targets).
    fn average_actor(&self, pool: Option<&rayon::ThreadPool>) -> Result<()> {
        if self.actor_average.is_some() {
            let rate = self.cfg.actor_average_rate;
            super::adam::polyak_on(pool, &self.actor_vars, &self.actor_average_vars, rate)?;
        }
        Ok(())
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
        finite(self.updates + 1, what, v)
    }

    /// The TD target `r + gamma * (1 - terminated) * next_value`, `[b, 1]`, no gradient.
    pub fn td_target(&self, batch: &Batch, next_value: &Tensor) -> Result<Tensor> {
        let gamma = self.cfg.gamma;
        Ok((&batch.rewards + (batch.not_done.broadcast_mul(next_value)? * gamma)?)?.detach())
    }
}

impl Sac {
    /// Whether every network parameter, optimiser moment and the temperature are finite.
    pub fn all_finite(&self) -> Result<bool> {
        // Everything a checkpoint holds: its loader refuses a non-finite value.
        let optimisers = [Some(&self.actor_opt), Some(&self.critic_opt)]
            .into_iter()
            .chain([self.value.as_ref().map(|v| &v.opt)])
            .flatten()
            .all(Adam::moments_finite);
        let temperature = [self.log_alpha, self.alpha_opt.m, self.alpha_opt.v]
            .iter()
            .all(|x| x.is_finite());
        if !(optimisers && temperature) {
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
