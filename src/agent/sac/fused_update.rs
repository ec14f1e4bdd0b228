//! [`Sac::update`] on the fused kernels: hand-written forward and backward passes over
//! `gemm`, only the gradients in use, independent networks as tasks on the agent's pool.

use super::*;
use crate::agent::adam::polyak_on;

impl Sac {
    /// One gradient update on `batch` with learning rate `lr`, in the order of SB3 / cleanrl:
    /// temperature loss, critic (and V) step, actor step on the updated critics,
    /// temperature step, polyak. A non-finite loss stops the update where it is found:
    /// the temperature's or the critics' before any step, V's or the actor's after the
    /// critics' step (the error then says so).
    pub fn update(&mut self, batch: &Batch, lr: f64) -> Result<UpdateStats> {
        let b = batch.obs.dim(0)?;
        let (od, ad) = (self.obs_dim, self.act_dim);
        let sa_dim = od + ad;
        let alpha = self.alpha();
        let alpha32 = alpha as f32;
        let gamma32 = self.cfg.gamma as f32;
        let inv_b = (1.0 / b as f64) as f32;
        let update_no = self.updates + 1;
        let finite = |what: &str, v: f32| finite(update_no, what, v);
        let pool = self.pool.as_ref();
        let w = &mut self.work;
        fill_noise(&mut self.rng, &mut w.eps_now, b * ad);
        fill_noise(&mut self.rng, &mut w.eps_next, b * ad);

        let obs = View::of_len(&batch.obs, b * od, "batch obs")?;
        let actions = View::of_len(&batch.actions, b * ad, "batch actions")?;
        let rewards = View::of_len(&batch.rewards, b, "batch rewards")?;
        let next_obs = View::of_len(&batch.next_obs, b * od, "batch next_obs")?;
        let not_done = View::of_len(&batch.not_done, b, "batch not_done")?;
        let (obs, actions, rewards, next_obs, not_done) = (
            obs.slice(),
            actions.slice(),
            rewards.slice(),
            next_obs.slice(),
            not_done.slice(),
        );
        let n_critics = self.critics.len();
        let critics = &self.critics;

        // Phase 1, policy: pi at s (kept for the actor step), beside the target side:
        // pi at s' and the target critics there (or the target V).
        ensure_len(&mut w.s2a2, b * sa_dim);
        {
            let actor = &self.actor;
            let (value, targets) = (&self.value, &self.critics_target);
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
                    (Some(v), _) => ScalarNet::of(&v.target)?.forward(next_obs, b, value_target),
                    (None, Some(targets)) => {
                        ActorNet::of(actor)?.forward(next_obs, b, eps_next, actor_next)?;
                        let s2a2 = &mut s2a2[..b * sa_dim];
                        concat_cols(s2a2, next_obs, od, &actor_next.action[..b * ad], ad);
                        let s2a2 = &*s2a2;
                        for_each(pool, cws, |i, cw| {
                            ScalarNet::of(&targets.nets[i])?.forward(s2a2, b, cw)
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
                || ActorNet::of(actor)?.forward(obs, b, eps_now, actor_now),
                target_side,
            );
            r1?;
            r2?;
        }
        let logp_mean = finite("log pi", mean_f64(&w.actor_now.logp[..b]) as f32)?;
        // d/d(log alpha) of -(log alpha * (log pi + target entropy)).
        let alpha_grad = -(f64::from(logp_mean) + self.target_entropy);
        let alpha_loss = (self.log_alpha * alpha_grad) as f32;

        // Phase 2, target: next_value in `red`, then y.
        ensure_len(&mut w.red, b);
        if self.value.is_some() {
            w.red[..b].copy_from_slice(&w.value_target.out[..b]);
        } else {
            let (q, cs, lp) = (&mut w.q, &w.critics, &w.actor_next.logp[..b]);
            soft_value(&self.target_reducer, q, cs, lp, alpha32, &mut w.red);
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
        // Phase 3, value target (before the critic step, as in the original SAC).
        if self.value.is_some() {
            let sapi = &w.sapi[..b * sa_dim];
            for_each(pool, &mut w.critics, |i, cw| {
                ScalarNet::of(&critics.nets[i])?.forward(sapi, b, cw)
            })?;
            let (q, cs, lp) = (&mut w.q, &w.critics, &w.actor_now.logp[..b]);
            soft_value(&self.target_reducer, q, cs, lp, alpha32, &mut w.v_target);
        }

        // Phase 4, critics: forward, loss and weight gradients of each critic as one task.
        ensure_len(&mut w.sa, b * sa_dim);
        concat_cols(&mut w.sa[..b * sa_dim], obs, od, actions, ad);
        {
            let (sa, y) = (&w.sa[..b * sa_dim], &w.y[..b]);
            for_each(pool, &mut w.critics, |i, cw| {
                let net = ScalarNet::of(&critics.nets[i])?;
                net.forward(sa, b, cw)?;
                ensure_len(&mut cw.dout, b);
                cw.sse = squared_error(&cw.out[..b], y, &mut cw.dout[..b], inv_b);
                net.backward(sa, b, cw, pool)
            })?;
        }
        let qf = (w.critics.iter().map(|c| c.sse).sum::<f64>() * (0.5 / b as f64)) as f32;
        let qf = finite("qf_loss", qf)?;
        let mut grads = self.critic_opt.grads();
        for (cw, slots) in w.critics.iter().zip(&self.critic_slots) {
            grads.put(slots, cw.grads())?;
        }
        self.critic_opt.step_with(&grads, lr, pool)?;

        // Phase 5, value step.
        let vf_loss = match &mut self.value {
            Some(v) => {
                let vw = &mut w.value;
                {
                    let net = ScalarNet::of(&v.online)?;
                    net.forward(obs, b, vw)?;
                    ensure_len(&mut vw.dout, b);
                    let sse =
                        squared_error(&vw.out[..b], &w.v_target[..b], &mut vw.dout[..b], inv_b);
                    let l = finite_after_critic_step(
                        update_no,
                        "vf_loss",
                        (0.5 * sse / b as f64) as f32,
                    )?;
                    net.backward(obs, b, vw, pool)?;
                    vw.sse = f64::from(l);
                }
                let mut grads = v.opt.grads();
                grads.put(&v.slots, vw.grads())?;
                v.opt.step_with(&grads, lr, pool)?;
                Some(vw.sse as f32)
            }
            None => None,
        };

        // Phase 6, actor: the updated critics at (s, a_pi), their input gradients on the
        // rows where the reducer passes gradient, then the actor's own backward pass.
        let sapi = &w.sapi[..b * sa_dim];
        for_each(pool, &mut w.critics, |i, cw| {
            ScalarNet::of(&critics.nets[i])?.forward(sapi, b, cw)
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
        let al = finite_after_critic_step(update_no, "actor_loss", (loss / b as f64) as f32)?;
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
                ScalarNet::of(&critics.nets[i])?.input_grad(od, cw)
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
        ActorNet::of(&self.actor)?.backward(
            obs,
            b,
            &w.eps_now,
            &w.da,
            alpha32 * inv_b,
            &mut w.actor_now,
            pool,
        )?;
        if self.updates >= self.hold_actor_until {
            let mut grads = self.actor_opt.grads();
            grads.put(&self.actor_slots, w.actor_now.grads())?;
            self.actor_opt.step_with(&grads, lr, pool)?;
        }

        // Phase 7, temperature (the update above used the old alpha, as SB3).
        self.log_alpha = self
            .alpha_opt
            .step(&self.hp, self.log_alpha, alpha_grad, lr);

        // Phase 8, polyak.
        let tau = self.cfg.tau;
        if self.critics_target.is_some() {
            polyak_on(pool, &self.critic_vars, &self.critic_target_vars, tau)?;
        }
        if let Some(v) = &self.value {
            polyak_on(pool, &v.online_vars, &v.target_vars, tau)?;
        }
        self.average_actor(pool)?;
        self.updates += 1;
        Ok(UpdateStats::of(
            al, qf, vf_loss, alpha, alpha_loss, logp_mean,
        ))
    }
}

/// The soft value `reduce_i(Q_i) - alpha logp` per row into `out`, from the outputs of
/// `critics` (gathered into `q`).
fn soft_value(
    reducer: &Reducer,
    q: &mut Vec<f32>,
    critics: &[ScalarWork],
    logp: &[f32],
    alpha: f32,
    out: &mut Vec<f32>,
) {
    let (rows, n) = (logp.len(), critics.len());
    gather_q(q, critics, rows);
    ensure_len(out, rows);
    reducer.reduce_rows(&q[..rows * n], n, &mut out[..rows], None);
    for (v, &lp) in out[..rows].iter_mut().zip(logp) {
        *v -= lp * alpha;
    }
}
