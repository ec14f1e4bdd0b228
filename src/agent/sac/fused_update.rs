//! [`Sac::update`] on the fused kernels: hand-written forward and backward passes over
//! `gemm`, only the gradients in use, independent networks as tasks on the agent's pool.
//! Each phase is a method of its own; they pass their results through the agent's
//! [`Workspace`].

use super::*;
use crate::agent::adam::polyak_on;

/// The batch as flat slices and the scalars every phase of one update reads.
struct UpdateInput<'a> {
    /// Rows of the batch.
    b: usize,
    /// Length of a `[obs | action]` batch.
    sa_len: usize,
    obs: &'a [f32],
    actions: &'a [f32],
    rewards: &'a [f32],
    next_obs: &'a [f32],
    not_done: &'a [f32],
    /// The teacher's actions on `obs`, where the batch has them.
    teacher: Option<&'a [f32]>,
    /// The temperature of this update (its own step comes last, as SB3).
    alpha: f32,
    /// `1 / b`: every loss is a mean over the batch.
    inv_b: f32,
    /// This update's number, for the divergence errors.
    update_no: u64,
}

impl Sac {
    /// One gradient update on `batch` with learning rate `lr`, in the order of SB3 / cleanrl:
    /// temperature loss, critic (and V) step, actor step on the updated critics,
    /// temperature step, polyak. A non-finite loss stops the update where it is found:
    /// the temperature's or the critics' before any step, V's or the actor's after the
    /// critics' step (the error then says so).
    pub fn update(&mut self, batch: &Batch, lr: f64) -> Result<UpdateStats> {
        let b = batch.obs.dim(0)?;
        let (od, ad) = (self.obs_dim, self.act_dim);
        let alpha = self.alpha();
        fill_noise(&mut self.rng, &mut self.work.eps_now, b * ad);
        fill_noise(&mut self.rng, &mut self.work.eps_next, b * ad);
        let obs = View::of_len(&batch.obs, b * od, "batch obs")?;
        let actions = View::of_len(&batch.actions, b * ad, "batch actions")?;
        let rewards = View::of_len(&batch.rewards, b, "batch rewards")?;
        let next_obs = View::of_len(&batch.next_obs, b * od, "batch next_obs")?;
        let not_done = View::of_len(&batch.not_done, b, "batch not_done")?;
        let teacher = match &batch.teacher {
            Some(t) => Some(View::of_len(t, b * ad, "batch teacher")?),
            None => None,
        };
        let input = UpdateInput {
            b,
            sa_len: b * (od + ad),
            obs: obs.slice(),
            actions: actions.slice(),
            rewards: rewards.slice(),
            next_obs: next_obs.slice(),
            not_done: not_done.slice(),
            teacher: teacher.as_ref().map(|t| t.slice()),
            alpha: alpha as f32,
            inv_b: (1.0 / b as f64) as f32,
            update_no: self.updates + 1,
        };

        self.policy_phase(&input)?;
        let logp_mean = mean_f64(&self.work.actor_now.logp[..b]) as f32;
        let logp_mean = finite(input.update_no, "log pi", logp_mean)?;
        // d/d(log alpha) of -(log alpha * (log pi + target entropy)).
        let alpha_grad = -(f64::from(logp_mean) + self.target_entropy);
        let alpha_loss = (self.log_alpha * alpha_grad) as f32;
        self.td_target_phase(&input);
        self.value_target_phase(&input)?;
        let qf_loss = self.critic_step(&input, lr)?;
        let vf_loss = self.value_step(&input, lr)?;
        let actor_loss = self.actor_step(&input, lr)?;
        // Phase 7, temperature (the update above used the old alpha, as SB3).
        self.log_alpha = self
            .alpha_opt
            .step(&self.hp, self.log_alpha, alpha_grad, lr);
        self.polyak_phase()?;
        self.updates += 1;
        Ok(UpdateStats::of(
            actor_loss, qf_loss, vf_loss, alpha, alpha_loss, logp_mean,
        ))
    }

    /// Phase 1, policy: pi at s (kept for the actor step), beside the target side: pi at
    /// s' and the target critics there (or the target V). Then `[obs | a_pi]`, for the
    /// target of V and for the actor step.
    fn policy_phase(&mut self, input: &UpdateInput) -> Result<()> {
        let (b, od, ad) = (input.b, self.obs_dim, self.act_dim);
        let sa_len = input.sa_len;
        let pool = self.pool.as_ref();
        let actor = &self.actor;
        let (value, targets) = (&self.value, &self.critics_target);
        ensure_len(&mut self.work.s2a2, sa_len);
        let Workspace {
            eps_now,
            eps_next,
            actor_now,
            actor_next,
            s2a2,
            critics: cws,
            value_target,
            sapi,
            ..
        } = &mut self.work;
        let eps_now = &eps_now[..];
        let next_obs = input.next_obs;
        let target_side = || -> Result<()> {
            match (value, targets) {
                (Some(v), _) => ScalarNet::of(&v.target)?.forward(next_obs, b, value_target),
                (None, Some(targets)) => {
                    ActorNet::of(actor)?.forward(next_obs, b, eps_next, actor_next)?;
                    let s2a2 = &mut s2a2[..sa_len];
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
        let (now, target) = join(
            pool,
            || ActorNet::of(actor)?.forward(input.obs, b, eps_now, actor_now),
            target_side,
        );
        now?;
        target?;
        ensure_len(sapi, sa_len);
        concat_cols(
            &mut sapi[..sa_len],
            input.obs,
            od,
            &actor_now.action[..b * ad],
            ad,
        );
        Ok(())
    }

    /// Phase 2, target: the next state's value in `work.red`, then the TD target
    /// `y = r + gamma * not_done * next_value` in `work.y`.
    fn td_target_phase(&mut self, input: &UpdateInput) {
        let b = input.b;
        let w = &mut self.work;
        ensure_len(&mut w.red, b);
        if self.value.is_some() {
            w.red[..b].copy_from_slice(&w.value_target.out[..b]);
        } else {
            let (q, cs, lp) = (&mut w.q, &w.critics, &w.actor_next.logp[..b]);
            soft_value(&self.target_reducer, q, cs, lp, input.alpha, &mut w.red);
        }
        let gamma = self.cfg.gamma as f32;
        ensure_len(&mut w.y, b);
        for r in 0..b {
            w.y[r] = input.rewards[r] + (input.not_done[r] * w.red[r]) * gamma;
        }
    }

    /// Phase 3, value target (before the critic step, as in the original SAC): the soft
    /// value of the online critics at `(s, a_pi)` in `work.v_target`. Nothing without V.
    fn value_target_phase(&mut self, input: &UpdateInput) -> Result<()> {
        if self.value.is_none() {
            return Ok(());
        }
        let (b, critics, w) = (input.b, &self.critics, &mut self.work);
        let sapi = &w.sapi[..input.sa_len];
        for_each(self.pool.as_ref(), &mut w.critics, |i, cw| {
            ScalarNet::of(&critics.nets[i])?.forward(sapi, b, cw)
        })?;
        let (q, cs, lp) = (&mut w.q, &w.critics, &w.actor_now.logp[..b]);
        soft_value(
            &self.target_reducer,
            q,
            cs,
            lp,
            input.alpha,
            &mut w.v_target,
        );
        Ok(())
    }

    /// Phase 4, critics: forward, loss and weight gradients of each critic as one task,
    /// then one optimiser step over all of them. Returns the critics' loss.
    fn critic_step(&mut self, input: &UpdateInput, lr: f64) -> Result<f32> {
        let (b, pool) = (input.b, self.pool.as_ref());
        let sa_len = input.sa_len;
        let (critics, w) = (&self.critics, &mut self.work);
        ensure_len(&mut w.sa, sa_len);
        concat_cols(
            &mut w.sa[..sa_len],
            input.obs,
            self.obs_dim,
            input.actions,
            self.act_dim,
        );
        let (sa, y) = (&w.sa[..sa_len], &w.y[..b]);
        for_each(pool, &mut w.critics, |i, cw| {
            let net = ScalarNet::of(&critics.nets[i])?;
            net.forward(sa, b, cw)?;
            ensure_len(&mut cw.dout, b);
            cw.sse = squared_error(&cw.out[..b], y, &mut cw.dout[..b], input.inv_b);
            net.backward(sa, b, cw, pool)
        })?;
        let qf = (w.critics.iter().map(|c| c.sse).sum::<f64>() * (0.5 / b as f64)) as f32;
        let qf = finite(input.update_no, "qf_loss", qf)?;
        let mut grads = self.critic_opt.grads();
        for (cw, slots) in w.critics.iter().zip(&self.critic_slots) {
            grads.put(slots, cw.grads())?;
        }
        self.critic_opt.step_with(&grads, lr, pool)?;
        Ok(qf)
    }

    /// Phase 5, value step: V towards the target of phase 3. Returns V's loss, `None`
    /// without V.
    fn value_step(&mut self, input: &UpdateInput, lr: f64) -> Result<Option<f32>> {
        let Some(v) = &mut self.value else {
            return Ok(None);
        };
        let (b, pool) = (input.b, self.pool.as_ref());
        let w = &mut self.work;
        let vw = &mut w.value;
        // The net holds V's weights for reading: it is gone before the step writes them.
        let loss = {
            let net = ScalarNet::of(&v.online)?;
            net.forward(input.obs, b, vw)?;
            ensure_len(&mut vw.dout, b);
            let sse = squared_error(
                &vw.out[..b],
                &w.v_target[..b],
                &mut vw.dout[..b],
                input.inv_b,
            );
            let loss = (0.5 * sse / b as f64) as f32;
            let loss = finite_after_critic_step(input.update_no, "vf_loss", loss)?;
            net.backward(input.obs, b, vw, pool)?;
            loss
        };
        vw.sse = f64::from(loss);
        let mut grads = v.opt.grads();
        grads.put(&v.slots, vw.grads())?;
        v.opt.step_with(&grads, lr, pool)?;
        Ok(Some(vw.sse as f32))
    }

    /// Phase 6, actor: the loss on the updated critics and its gradient with respect to
    /// the action ([`Sac::actor_action_grad`]), then the actor's own backward pass and
    /// step (none while the actor is held). Returns the actor's loss.
    fn actor_step(&mut self, input: &UpdateInput, lr: f64) -> Result<f32> {
        let loss = self.actor_action_grad(input)?;
        let pool = self.pool.as_ref();
        let w = &mut self.work;
        ActorNet::of(&self.actor)?.backward(
            input.obs,
            input.b,
            &w.eps_now,
            &w.da,
            &w.dmean,
            input.alpha * input.inv_b,
            &mut w.actor_now,
            pool,
        )?;
        if self.updates >= self.hold_actor_until {
            let mut grads = self.actor_opt.grads();
            grads.put(&self.actor_slots, w.actor_now.grads())?;
            self.actor_opt.step_with(&grads, lr, pool)?;
        }
        Ok(loss)
    }

    /// The actor's loss `mean(alpha log pi - reduce_i Q_i(s, a_pi))` on the updated
    /// critics, and its gradient with respect to `a_pi` in `work.da`: the critics' input
    /// gradients on the rows where the reducer passes gradient, summed.
    fn actor_action_grad(&mut self, input: &UpdateInput) -> Result<f32> {
        let (b, od, ad, inv_b) = (input.b, self.obs_dim, self.act_dim, input.inv_b);
        let n_critics = self.critics.len();
        let bc_weight = self.cfg.bc_weight as f32;
        let (pool, critics, w) = (self.pool.as_ref(), &self.critics, &mut self.work);
        if bc_weight > 0.0 {
            // The batch's own actions on the updated critics, before `a_pi` takes the
            // critics' caches for the input gradient.
            let sa = &w.sa[..input.sa_len];
            for_each(pool, &mut w.critics, |i, cw| {
                ScalarNet::of(&critics.nets[i])?.forward(sa, b, cw)
            })?;
            gather_q(&mut w.q, &w.critics, b);
            ensure_len(&mut w.q_batch, b);
            self.actor_reducer.reduce_rows(
                &w.q[..b * n_critics],
                n_critics,
                &mut w.q_batch[..b],
                None,
            );
        }
        let sapi = &w.sapi[..input.sa_len];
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
            loss += f64::from(w.actor_now.logp[r] * input.alpha - w.red[r]);
        }
        let teacher = (self.cfg.teacher_weight as f32, self.cfg.teacher_action);
        let bc_loss =
            behaviour_cloning(bc_weight, input, ad, w) + teacher_imitation(teacher, input, ad, w);
        let loss = finite_after_critic_step(
            input.update_no,
            "actor_loss",
            (loss / b as f64) as f32 + bc_loss,
        )?;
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
        // `behaviour_cloning` and `teacher_imitation` left their part of the gradient in
        // `da` (and `dmean`).
        for cw in &w.critics {
            for (j, &r) in cw.sel.iter().enumerate() {
                let r = r as usize;
                for k in 0..ad {
                    w.da[r * ad + k] += cw.dx[j * ad + k];
                }
            }
        }
        Ok(loss)
    }

    /// Phase 8, polyak: the target critics (or the target V) and the averaged actor
    /// towards their online networks.
    fn polyak_phase(&self) -> Result<()> {
        let (pool, tau) = (self.pool.as_ref(), self.cfg.tau);
        if self.critics_target.is_some() {
            polyak_on(pool, &self.critic_vars, &self.critic_target_vars, tau)?;
        }
        if let Some(v) = &self.value {
            polyak_on(pool, &v.online_vars, &v.target_vars, tau)?;
        }
        self.average_actor(pool)
    }
}

/// The Q-filtered behaviour-cloning term of the actor's loss (`agent.bc_weight`):
/// `c * mean_r(m_r |a_pi_r - a_r|^2)` with `c = bc_weight * mean_r |Q(s, a_pi)|` held
/// constant and `m_r = 1` where the batch's action scores above the actor's
/// (`work.q_batch` against `work.red`). Resets `work.da` to this term's gradient with
/// respect to `a_pi` and returns the term (0, and a zero gradient, when off).
fn behaviour_cloning(bc_weight: f32, input: &UpdateInput, ad: usize, w: &mut Workspace) -> f32 {
    let b = input.b;
    w.da.clear();
    w.da.resize(b * ad, 0.0);
    if bc_weight <= 0.0 {
        return 0.0;
    }
    let mean_abs_q = w.red[..b].iter().map(|q| f64::from(q.abs())).sum::<f64>() / b as f64;
    let c = bc_weight * mean_abs_q as f32;
    let mut sum = 0.0f64;
    for r in 0..b {
        if w.q_batch[r] <= w.red[r] {
            continue;
        }
        for k in r * ad..(r + 1) * ad {
            let diff = w.actor_now.action[k] - input.actions[k];
            sum += f64::from(diff * diff);
            w.da[k] = 2.0 * c * diff * input.inv_b;
        }
    }
    c * (sum / b as f64) as f32
}

/// The teacher's imitation term of the actor's loss (`agent.teacher_weight`):
/// `c * mean_r |x_r - t_r|^2` over every row, with `c = teacher_weight * mean_r
/// |Q(s, a_pi)|` held constant, `t` the batch's teacher actions and `x` the actor's
/// deterministic action `tanh(mean)` or its sample `a_pi` (`agent.teacher_action`).
/// Leaves its gradient in `work.dmean` (with respect to the pre-squash mean) or adds it
/// to `work.da` (which `behaviour_cloning` has reset), and returns the term (0 when off
/// or when the batch has no labels).
fn teacher_imitation(
    (weight, action): (f32, TeacherAction),
    input: &UpdateInput,
    ad: usize,
    w: &mut Workspace,
) -> f32 {
    let b = input.b;
    w.dmean.clear();
    let Some(teacher) = input.teacher.filter(|_| weight > 0.0) else {
        return 0.0;
    };
    let mean_abs_q = w.red[..b].iter().map(|q| f64::from(q.abs())).sum::<f64>() / b as f64;
    let c = weight * mean_abs_q as f32;
    let g = 2.0 * c * input.inv_b;
    let mut sum = 0.0f64;
    match action {
        TeacherAction::Mean => {
            w.dmean.resize(b * ad, 0.0);
            let means = &w.actor_now.mean()[..b * ad];
            for ((d, &m), &t) in w.dmean.iter_mut().zip(means).zip(&teacher[..b * ad]) {
                let x = m.tanh();
                let diff = x - t;
                sum += f64::from(diff * diff);
                *d = g * diff * (1.0 - x * x);
            }
        }
        TeacherAction::Sample => {
            let actions = &w.actor_now.action[..b * ad];
            for ((d, &a), &t) in w.da.iter_mut().zip(actions).zip(&teacher[..b * ad]) {
                let diff = a - t;
                sum += f64::from(diff * diff);
                *d += g * diff;
            }
        }
    }
    c * (sum / b as f64) as f32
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
