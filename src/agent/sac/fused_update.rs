//! [`Sac::update`] on the fused kernels: hand-written forward and backward passes over
//! `gemm`, only the gradients in use, independent networks as tasks on the agent's pool.

use super::*;
use crate::agent::adam::polyak_on;

impl Sac {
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
        let finite = |what: &str, v: f32| finite(update_no, what, v);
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

        // Phase 1, policy: pi at s (kept for the actor step), beside the target side:
        // pi at s' and the target critics there (or the target V).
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

        // Phase 2, target: next_value in `red`, then y.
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
        // Phase 3, value target (before the critic step, as in the original SAC).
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

        // Phase 4, critics: forward, loss and weight gradients of each critic as one task.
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

        // Phase 5, value step.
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

        // Phase 6, actor: the updated critics at (s, a_pi), their input gradients on the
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
        self.updates += 1;
        Ok(UpdateStats::of(
            al, qf, vf_loss, alpha, alpha_loss, logp_mean,
        ))
    }
}
