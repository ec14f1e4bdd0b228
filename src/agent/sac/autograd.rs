//! [`Sac::update_autograd`]: the update through Candle's autograd, the reference the
//! fused update is tested against.

use super::*;
use crate::agent::adam::polyak;

impl Sac {
    /// The same update as [`Sac::update`] through Candle's autograd: the straightforward
    /// implementation, several times slower. It consumes the agent's random stream in
    /// the same way, so the two agree up to float rounding.
    pub fn update_autograd(&mut self, batch: &Batch, lr: f64) -> Result<UpdateStats> {
        let b = batch.obs.dim(0)?;
        let alpha = self.alpha();
        let eps_now = self.noise(b)?;
        let eps_next = self.noise(b)?;

        // Phase 1, policy: pi at s; the graph through the actor is kept for the actor loss.
        let (a_pi, logp_pi) = self.actor.sample(&batch.obs, &eps_now, Grad::Track)?;
        let logp_mean = self.finite("log pi", logp_pi.detach().mean_all()?.to_scalar::<f32>()?)?;
        // d/d(log alpha) of -(log alpha * (log pi + target entropy)).
        let alpha_grad = -(f64::from(logp_mean) + self.target_entropy);
        let alpha_loss = (self.log_alpha * alpha_grad) as f32;

        // Phase 2, target.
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

        // Phase 3, value target (before the critic step, as in the original SAC).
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

        // Phase 4, critics.
        let sa = Tensor::cat(&[&batch.obs, &batch.actions], 1)?;
        let q = self.critics.forward(&sa, Grad::Track)?;
        let qf_loss = (q.broadcast_sub(&y)?.sqr()?.sum_all()? * (0.5 / b as f64))?;
        let qf = self.finite("qf_loss", qf_loss.to_scalar::<f32>()?)?;
        let grads = qf_loss.backward()?;
        self.critic_opt.step(&grads, lr)?;

        // Phase 5, value step.
        let vf_loss = match (&mut self.value, v_target) {
            (Some(v), Some(vt)) => {
                let pred = v.online.forward(&batch.obs, Grad::Track)?;
                let loss = (pred.sub(&vt)?.sqr()?.mean_all()? * 0.5)?;
                let l = finite_after_critic_step(
                    self.updates + 1,
                    "vf_loss",
                    loss.to_scalar::<f32>()?,
                )?;
                v.opt.step(&loss.backward()?, lr)?;
                Some(l)
            }
            _ => None,
        };

        // Phase 6, actor: the critics enter frozen, the gradient reaches the actor via a_pi.
        let sa_pi = Tensor::cat(&[&batch.obs, &a_pi], 1)?;
        let q_pi = self
            .actor_reducer
            .reduce(&self.critics.forward(&sa_pi, Grad::Frozen)?)?;
        let mut actor_loss = ((logp_pi * alpha)? - &q_pi)?.mean_all()?;
        if self.cfg.bc_weight > 0.0 {
            // The Q-filtered behaviour cloning of the fused update's `behaviour_cloning`.
            let q_pi = q_pi.detach();
            let q_batch = self
                .actor_reducer
                .reduce(&self.critics.forward(&sa, Grad::Frozen)?)?;
            let better = q_batch.gt(&q_pi)?.to_dtype(candle_core::DType::F32)?;
            let c = self.cfg.bc_weight * f64::from(q_pi.abs()?.mean_all()?.to_scalar::<f32>()?);
            let sq = (&a_pi - &batch.actions)?.sqr()?.sum_keepdim(1)?;
            let bc = (sq.mul(&better)?.mean_all()? * c)?;
            actor_loss = (actor_loss + bc)?;
        }
        if let Some(teacher) = batch
            .teacher
            .as_ref()
            .filter(|_| self.cfg.teacher_weight > 0.0)
        {
            // The teacher's imitation of the fused update's `teacher_imitation`.
            let q_pi = q_pi.detach();
            let c =
                self.cfg.teacher_weight * f64::from(q_pi.abs()?.mean_all()?.to_scalar::<f32>()?);
            let x = match self.cfg.teacher_action {
                TeacherAction::Mean => self.actor.forward(&batch.obs, Grad::Track)?.0.tanh()?,
                TeacherAction::Sample => a_pi.clone(),
            };
            let sq = (&x - teacher)?.sqr()?.sum_keepdim(1)?;
            actor_loss = (actor_loss + (sq.mean_all()? * c)?)?;
        }
        let al = finite_after_critic_step(
            self.updates + 1,
            "actor_loss",
            actor_loss.to_scalar::<f32>()?,
        )?;
        let grads = actor_loss.backward()?;
        if self.updates >= self.hold_actor_until {
            self.actor_opt.step(&grads, lr)?;
        }

        // Phase 7, temperature (the update above used the old alpha, as SB3).
        self.log_alpha = self
            .alpha_opt
            .step(&self.hp, self.log_alpha, alpha_grad, lr);

        // Phase 8, polyak.
        let tau = self.cfg.tau;
        if self.critics_target.is_some() {
            polyak(&self.critic_vars, &self.critic_target_vars, tau)?;
        }
        if let Some(v) = &self.value {
            polyak(&v.online_vars, &v.target_vars, tau)?;
        }
        self.average_actor(None)?;
        self.updates += 1;
        Ok(UpdateStats::of(
            al, qf, vf_loss, alpha, alpha_loss, logp_mean,
        ))
    }
}
