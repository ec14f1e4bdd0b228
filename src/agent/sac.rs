//! The SAC agent: networks, optimisers, temperature, and the whole gradient update in
//! one place ([`Sac::update`]).
//!
//! The update runs on fused kernels ([`super::fused`], [`super::passes`]): hand-written
//! forward and backward passes over `gemm`, computing only the gradients in use.
//! [`Sac::update_autograd`] is the same update through Candle's autograd, kept as the
//! reference the fused one is tested against.
//!
//! Threads: the update runs the critics (and the two actor passes, and the optimiser's
//! tensors) as independent tasks on a private pool of [`default_threads`] workers
//! ([`Sac::set_threads`] changes it); every matrix product inside a task is
//! single-threaded. No sum is ever split between threads, so the result is bitwise the
//! same for any thread count.

use super::adam::{polyak, polyak_on, Adam, AdamParams, ScalarAdam};
use super::fused::{concat_cols, ensure_len, for_each, join, View};
use super::nets::{builder, copy_vars, vars_under, Actor, Critics, Grad, Linear, Mlp};
use super::passes::{self, actor_layers, dims_of, ActorWork, NetView, NetWork};
use super::reduce::Reducer;
use super::replay::Batch;
use super::AgentConfig;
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

fn make_pool(threads: usize) -> Result<Option<rayon::ThreadPool>> {
    if threads <= 1 {
        return Ok(None);
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("sac-update-{i}"))
        .build()
        .map(Some)
        .map_err(|e| Error::InvalidArgument {
            name: "update threads",
            reason: format!("cannot start {threads} threads: {e}"),
        })
}

/// Indices `(weight, bias)` of each layer's variables in the optimiser group.
fn index_pairs(opt: &Adam, layers: &[&Linear]) -> Result<Vec<(usize, usize)>> {
    let find = |v: &Var| {
        opt.index_of(v).ok_or_else(|| Error::InvalidArgument {
            name: "optimiser",
            reason: "a network variable is missing from its optimiser group".into(),
        })
    };
    layers
        .iter()
        .map(|l| Ok((find(&l.weight)?, find(&l.bias)?)))
        .collect()
}

/// Gradients of `layers` (`(index pair, weight grad, bias grad)` per layer, lengths
/// from `dims`) placed at their optimiser indices.
fn place_grads<'a>(
    slots: &mut [Option<&'a [f32]>],
    index: &[(usize, usize)],
    gw: &'a [Vec<f32>],
    gb: &'a [Vec<f32>],
    sizes: impl Iterator<Item = (usize, usize)>,
) {
    for (((&(wi, bi), gw), gb), (nw, nb)) in index.iter().zip(gw).zip(gb).zip(sizes) {
        slots[wi] = Some(&gw[..nw]);
        slots[bi] = Some(&gb[..nb]);
    }
}

/// Layer sizes `(weights, biases)` of an MLP with widths `dims`.
fn layer_sizes(dims: &[usize]) -> impl Iterator<Item = (usize, usize)> + '_ {
    dims.windows(2).map(|w| (w[0] * w[1], w[1]))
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
    critics: Vec<NetWork>,
    value: NetWork,
    value_target: NetWork,
    /// Q values `[batch, critics]`, their reduction, and its weights.
    q: Vec<f32>,
    red: Vec<f32>,
    weights: Vec<f32>,
    y: Vec<f32>,
    v_target: Vec<f32>,
    da: Vec<f32>,
}

/// Gather the outputs of the critics into `q` (`rows x n`).
fn gather_q(q: &mut Vec<f32>, critics: &[NetWork], rows: usize) {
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
    index: Vec<(usize, usize)>,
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
    threads: usize,
    pool: Option<rayon::ThreadPool>,
    critic_dims: Vec<usize>,
    value_dims: Vec<usize>,
    /// Optimiser indices of every critic layer, `[critic][layer]`, and of the actor's
    /// layers in [`actor_layers`] order.
    critic_index: Vec<Vec<(usize, usize)>>,
    actor_index: Vec<(usize, usize)>,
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
            let opt = Adam::new(online_vars.clone(), hp);
            let index = index_pairs(&opt, &online.layers.iter().collect::<Vec<_>>())?;
            Some(ValueNets {
                online,
                target,
                opt,
                online_vars,
                target_vars,
                index,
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
        let actor_opt = Adam::new(vars_under(&vars, names::ACTOR)?, hp);
        let critic_opt = Adam::new(critic_vars.clone(), hp);
        let actor_index = index_pairs(&actor_opt, &actor_layers(&actor))?;
        let critic_index = critics
            .nets
            .iter()
            .map(|net| index_pairs(&critic_opt, &net.layers.iter().collect::<Vec<_>>()))
            .collect::<Result<Vec<_>>>()?;
        let critic_dims = critics
            .nets
            .first()
            .map_or(Vec::new(), |n| dims_of(&n.layers));
        let value_dims = value
            .as_ref()
            .map_or(Vec::new(), |v| dims_of(&v.online.layers));
        let threads = default_threads();
        Ok(Sac {
            obs_dim,
            act_dim,
            actor_opt,
            critic_opt,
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
            pool: make_pool(threads)?,
            threads,
            critic_dims,
            value_dims,
            critic_index,
            actor_index,
            work: Workspace {
                critics: (0..n).map(|_| NetWork::default()).collect(),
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
        let (od, ad) = (self.obs_dim, self.act_dim);
        let sa_dim = od + ad;
        let alpha = self.alpha();
        let alpha32 = alpha as f32;
        let gamma32 = self.cfg.gamma as f32;
        let inv_b = (1.0 / b as f64) as f32;
        let update_no = self.updates + 1;
        let finite = |what: &str, v: f32| -> Result<f32> {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Error::Diverged {
                    update: update_no,
                    what: format!("{what} = {v}"),
                })
            }
        };
        let pool = self.pool.as_ref();
        let w = &mut self.work;
        fill_noise(&mut self.rng, &mut w.eps_now, b * ad);
        fill_noise(&mut self.rng, &mut w.eps_next, b * ad);

        let views = [
            (&batch.obs, b * od, "batch obs"),
            (&batch.actions, b * ad, "batch actions"),
            (&batch.rewards, b, "batch rewards"),
            (&batch.next_obs, b * od, "batch next_obs"),
            (&batch.not_done, b, "batch not_done"),
        ]
        .map(|(t, n, what)| {
            let v = View::of(t)?;
            if v.slice().len() != n {
                return Err(Error::Shape {
                    context: what,
                    expected: n,
                    got: v.slice().len(),
                });
            }
            Ok(v)
        });
        let [obs, actions, rewards, next_obs, not_done] = views;
        let (obs, actions, rewards, next_obs, not_done) =
            (obs?, actions?, rewards?, next_obs?, not_done?);
        let (obs, actions, rewards, next_obs, not_done) = (
            obs.slice(),
            actions.slice(),
            rewards.slice(),
            next_obs.slice(),
            not_done.slice(),
        );
        let n_critics = self.critics.len();
        let critics = &self.critics;
        let dims = &self.critic_dims[..];

        // The policy at s (kept for the actor step) beside the target side: the policy
        // at s' and the target critics there (or the target V).
        ensure_len(&mut w.s2a2, b * sa_dim);
        {
            let actor = &self.actor;
            let (value, targets) = (&self.value, &self.critics_target);
            let value_dims = &self.value_dims[..];
            let Workspace {
                eps_now,
                eps_next,
                actor_now,
                actor_next,
                s2a2,
                critics: cws,
                value_target,
                ..
            } = &mut *w;
            let eps_now = &eps_now[..];
            let target_side = || -> Result<()> {
                match (value, targets) {
                    (Some(v), _) => passes::scalar_forward(
                        &NetView::of(&v.target)?,
                        value_dims,
                        next_obs,
                        b,
                        value_target,
                    ),
                    (None, Some(targets)) => {
                        passes::actor_forward(actor, next_obs, b, eps_next, actor_next)?;
                        let s2a2 = &mut s2a2[..b * sa_dim];
                        concat_cols(s2a2, next_obs, od, &actor_next.action[..b * ad], ad);
                        let s2a2 = &*s2a2;
                        for_each(pool, cws, |i, cw| {
                            passes::scalar_forward(
                                &NetView::of(&targets.nets[i])?,
                                dims,
                                s2a2,
                                b,
                                cw,
                            )
                        })
                    }
                    (None, None) => Err(Error::InvalidArgument {
                        name: "agent",
                        reason: "neither target critics nor a value network".into(),
                    }),
                }
            };
            let (r1, r2) = join(
                pool,
                || passes::actor_forward(actor, obs, b, eps_now, actor_now),
                target_side,
            );
            r1?;
            r2?;
        }
        let logp_mean = finite("log pi", mean_f64(&w.actor_now.logp[..b]) as f32)?;
        // d/d(log alpha) of -(log alpha * (log pi + target entropy)).
        let alpha_grad = -(f64::from(logp_mean) + self.target_entropy);
        let alpha_loss = (self.log_alpha * alpha_grad) as f32;

        // Target of the critics: next_value in `red`, then y.
        ensure_len(&mut w.red, b);
        if self.value.is_some() {
            w.red[..b].copy_from_slice(&w.value_target.out[..b]);
        } else {
            gather_q(&mut w.q, &w.critics, b);
            self.target_reducer.reduce_rows(
                &w.q[..b * n_critics],
                n_critics,
                &mut w.red[..b],
                None,
            );
            for (v, &lp) in w.red[..b].iter_mut().zip(&w.actor_next.logp) {
                *v -= lp * alpha32;
            }
        }
        ensure_len(&mut w.y, b);
        for r in 0..b {
            w.y[r] = rewards[r] + (not_done[r] * w.red[r]) * gamma32;
        }

        // [obs | a_pi]: for the target of V now and for the actor step later.
        ensure_len(&mut w.sapi, b * sa_dim);
        concat_cols(
            &mut w.sapi[..b * sa_dim],
            obs,
            od,
            &w.actor_now.action[..b * ad],
            ad,
        );
        // Target of V (before the critic step, as in the original SAC).
        if self.value.is_some() {
            let sapi = &w.sapi[..b * sa_dim];
            for_each(pool, &mut w.critics, |i, cw| {
                passes::scalar_forward(&NetView::of(&critics.nets[i])?, dims, sapi, b, cw)
            })?;
            gather_q(&mut w.q, &w.critics, b);
            ensure_len(&mut w.v_target, b);
            self.target_reducer.reduce_rows(
                &w.q[..b * n_critics],
                n_critics,
                &mut w.v_target[..b],
                None,
            );
            for (v, &lp) in w.v_target[..b].iter_mut().zip(&w.actor_now.logp) {
                *v -= lp * alpha32;
            }
        }

        // Critic step: forward, loss and weight gradients of each critic as one task.
        ensure_len(&mut w.sa, b * sa_dim);
        concat_cols(&mut w.sa[..b * sa_dim], obs, od, actions, ad);
        {
            let (sa, y) = (&w.sa[..b * sa_dim], &w.y[..b]);
            for_each(pool, &mut w.critics, |i, cw| {
                let net = NetView::of(&critics.nets[i])?;
                passes::scalar_forward(&net, dims, sa, b, cw)?;
                ensure_len(&mut cw.dout, b);
                cw.sse = squared_error(&cw.out[..b], y, &mut cw.dout[..b], inv_b);
                passes::scalar_backward(&net, dims, sa, b, cw, pool)
            })?;
        }
        let qf = (w.critics.iter().map(|c| c.sse).sum::<f64>() * (0.5 / b as f64)) as f32;
        let qf = finite("qf_loss", qf)?;
        {
            let mut slots: Vec<Option<&[f32]>> = vec![None; self.critic_opt.params().len()];
            for (cw, index) in w.critics.iter().zip(&self.critic_index) {
                place_grads(&mut slots, index, &cw.gw, &cw.gb, layer_sizes(dims));
            }
            self.critic_opt.step_slices(&slots, lr, pool)?;
        }

        // V step.
        let vf_loss = match &mut self.value {
            Some(v) => {
                let vw = &mut w.value;
                {
                    let net = NetView::of(&v.online)?;
                    passes::scalar_forward(&net, &self.value_dims, obs, b, vw)?;
                    ensure_len(&mut vw.dout, b);
                    let sse =
                        squared_error(&vw.out[..b], &w.v_target[..b], &mut vw.dout[..b], inv_b);
                    let l = finite("vf_loss", (0.5 * sse / b as f64) as f32)?;
                    passes::scalar_backward(&net, &self.value_dims, obs, b, vw, pool)?;
                    vw.sse = f64::from(l);
                }
                let mut slots: Vec<Option<&[f32]>> = vec![None; v.opt.params().len()];
                place_grads(
                    &mut slots,
                    &v.index,
                    &vw.gw,
                    &vw.gb,
                    layer_sizes(&self.value_dims),
                );
                v.opt.step_slices(&slots, lr, pool)?;
                Some(vw.sse as f32)
            }
            None => None,
        };

        // Actor step: the updated critics at (s, a_pi), their input gradients on the
        // rows where the reducer passes gradient, then the actor's own backward pass.
        let sapi = &w.sapi[..b * sa_dim];
        for_each(pool, &mut w.critics, |i, cw| {
            passes::scalar_forward(&NetView::of(&critics.nets[i])?, dims, sapi, b, cw)
        })?;
        gather_q(&mut w.q, &w.critics, b);
        ensure_len(&mut w.weights, b * n_critics);
        self.actor_reducer.reduce_rows(
            &w.q[..b * n_critics],
            n_critics,
            &mut w.red[..b],
            Some(&mut w.weights[..b * n_critics]),
        );
        let mut loss = 0.0f64;
        for r in 0..b {
            loss += f64::from(w.actor_now.logp[r] * alpha32 - w.red[r]);
        }
        let al = finite("actor_loss", (loss / b as f64) as f32)?;
        {
            let weights = &w.weights[..b * n_critics];
            for_each(pool, &mut w.critics, |i, cw| {
                cw.sel.clear();
                cw.dout.clear();
                for r in 0..b {
                    let wt = weights[r * n_critics + i];
                    if wt != 0.0 {
                        cw.sel.push(r as u32);
                        cw.dout.push(-wt * inv_b);
                    }
                }
                passes::scalar_input_grad(&NetView::of(&critics.nets[i])?, dims, od, cw)
            })?;
        }
        w.da.clear();
        w.da.resize(b * ad, 0.0);
        for cw in &w.critics {
            for (j, &r) in cw.sel.iter().enumerate() {
                let r = r as usize;
                for k in 0..ad {
                    w.da[r * ad + k] += cw.dx[j * ad + k];
                }
            }
        }
        passes::actor_backward(
            &self.actor,
            obs,
            b,
            &w.eps_now,
            &w.da,
            alpha32 * inv_b,
            &mut w.actor_now,
            pool,
        )?;
        {
            let mut slots: Vec<Option<&[f32]>> = vec![None; self.actor_opt.params().len()];
            let trunk = dims_of(&self.actor.trunk.layers);
            let top = *trunk.last().unwrap_or(&0);
            let sizes = layer_sizes(&trunk).chain([(top * ad, ad), (top * ad, ad)]);
            place_grads(
                &mut slots,
                &self.actor_index,
                &w.actor_now.gw,
                &w.actor_now.gb,
                sizes,
            );
            self.actor_opt.step_slices(&slots, lr, pool)?;
        }

        // Temperature step (the update above used the old alpha, as SB3).
        self.log_alpha = self
            .alpha_opt
            .step(&self.hp, self.log_alpha, alpha_grad, lr);

        // Targets.
        let tau = self.cfg.tau;
        if self.critics_target.is_some() {
            polyak_on(pool, &self.critic_vars, &self.critic_target_vars, tau)?;
        }
        if let Some(v) = &self.value {
            polyak_on(pool, &v.online_vars, &v.target_vars, tau)?;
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

    /// The same update as [`Sac::update`] through Candle's autograd: the straightforward
    /// implementation, several times slower. It consumes the agent's random stream in
    /// the same way, so the two agree up to float rounding.
    pub fn update_autograd(&mut self, batch: &Batch, lr: f64) -> Result<UpdateStats> {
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
