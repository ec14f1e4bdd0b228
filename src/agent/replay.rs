//! A ring replay buffer of raw (unnormalised) transitions. Observations are normalised
//! when a batch is drawn, with the statistics of that moment (as SB3 does with
//! `VecNormalize`), so old transitions never carry stale statistics.

use super::normalizer::Normalizer;
use crate::env::VecStep;
use crate::error::{Error, Result};
use crate::seed::Rng;
use candle_core::Tensor;
use rand::Rng as _;

/// Transitions `(obs, action, reward, next_obs, terminated)`. Truncation is not stored:
/// a time-out is bootstrapped through like any other step.
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    /// Next slot to write once the buffer is full.
    pos: usize,
    // Reused host buffers for sampling (no allocation per batch).
    scratch_obs: Vec<f32>,
    scratch_next: Vec<f32>,
    scratch_act: Vec<f32>,
    scratch_rew: Vec<f32>,
    scratch_not_done: Vec<f32>,
}

/// A minibatch on the agent device.
pub struct Batch {
    /// Normalised observations `[b, obs_dim]`.
    pub obs: Tensor,
    /// Actions `[b, act_dim]`.
    pub actions: Tensor,
    /// Rewards `[b, 1]`.
    pub rewards: Tensor,
    /// Normalised next observations `[b, obs_dim]`.
    pub next_obs: Tensor,
    /// `1 - terminated`, `[b, 1]`.
    pub not_done: Tensor,
}

impl ReplayBuffer {
    /// An empty buffer; storage grows with use up to `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        ReplayBuffer {
            capacity: capacity.max(1),
            obs_dim,
            act_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            pos: 0,
            scratch_obs: Vec::new(),
            scratch_next: Vec::new(),
            scratch_act: Vec::new(),
            scratch_rew: Vec::new(),
            scratch_not_done: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Add one transition.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        for (what, got, expected) in [
            ("replay obs", obs.len(), self.obs_dim),
            ("replay next_obs", next_obs.len(), self.obs_dim),
            ("replay action", action.len(), self.act_dim),
        ] {
            if got != expected {
                return Err(Error::Shape {
                    context: what,
                    expected,
                    got,
                });
            }
        }
        let t = if terminated { 1.0 } else { 0.0 };
        if self.len() < self.capacity {
            self.obs.extend_from_slice(obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.terminated.push(t);
        } else {
            let i = self.pos;
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
            self.actions[i * a..(i + 1) * a].copy_from_slice(action);
            self.rewards[i] = reward;
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
            self.terminated[i] = t;
            self.pos = (self.pos + 1) % self.capacity;
        }
        Ok(())
    }

    /// Add the transitions of one step of every world: `obs` are the observations acted
    /// on, `actions` the actions taken. The stored next observation is the true one
    /// (`step.next_obs`, the final observation where an episode ended), and only
    /// `terminated` stops bootstrapping: a truncated (timed-out) transition keeps
    /// `not_done = 1`.
    pub fn push_step(&mut self, obs: &[f32], actions: &[f32], step: &VecStep) -> Result<()> {
        let (o, a) = (self.obs_dim, self.act_dim);
        let n = step.rewards.len();
        if obs.len() != n * o || actions.len() != n * a || step.next_obs.len() != n * o {
            return Err(Error::Shape {
                context: "replay push_step worlds",
                expected: n,
                got: obs.len() / o.max(1),
            });
        }
        for i in 0..n {
            self.push(
                &obs[i * o..(i + 1) * o],
                &actions[i * a..(i + 1) * a],
                step.rewards[i],
                &step.next_obs[i * o..(i + 1) * o],
                step.terminated[i],
            )?;
        }
        Ok(())
    }

    /// Draw `batch` transitions uniformly (with replacement) and normalise them with `norm`.
    pub fn sample(&mut self, rng: &mut Rng, batch: usize, norm: &Normalizer) -> Result<Batch> {
        let n = self.len();
        if n == 0 {
            return Err(Error::InvalidArgument {
                name: "replay",
                reason: "cannot sample from an empty buffer".into(),
            });
        }
        let (o, a) = (self.obs_dim, self.act_dim);
        self.scratch_obs.clear();
        self.scratch_next.clear();
        self.scratch_act.clear();
        self.scratch_rew.clear();
        self.scratch_not_done.clear();
        for _ in 0..batch {
            let i = rng.random_range(0..n);
            self.scratch_obs
                .extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            self.scratch_next
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            self.scratch_act
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            self.scratch_rew.push(self.rewards[i]);
            self.scratch_not_done.push(1.0 - self.terminated[i]);
        }
        norm.normalize_in_place(&mut self.scratch_obs);
        norm.normalize_in_place(&mut self.scratch_next);
        let dev = super::device();
        Ok(Batch {
            obs: Tensor::from_slice(&self.scratch_obs, (batch, o), &dev)?,
            actions: Tensor::from_slice(&self.scratch_act, (batch, a), &dev)?,
            rewards: Tensor::from_slice(&self.scratch_rew, (batch, 1), &dev)?,
            next_obs: Tensor::from_slice(&self.scratch_next, (batch, o), &dev)?,
            not_done: Tensor::from_slice(&self.scratch_not_done, (batch, 1), &dev)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_overwrites_the_oldest_and_keeps_terminal_flags() {
        let mut rb = ReplayBuffer::new(3, 1, 1);
        for i in 0..5 {
            let x = i as f32;
            rb.push(&[x], &[x], x, &[x + 0.5], i == 4).expect("push");
        }
        assert_eq!(rb.len(), 3);
        // Slots hold transitions 3, 4, 2 (0 and 1 overwritten).
        let mut seen = std::collections::BTreeSet::new();
        let mut rng = Rng::seed_from_u64(1);
        let norm = Normalizer::new(1, None);
        for _ in 0..20 {
            let b = rb.sample(&mut rng, 4, &norm).expect("sample");
            let r: Vec<f32> = b.rewards.flatten_all().expect("f").to_vec1().expect("v");
            let nd: Vec<f32> = b.not_done.flatten_all().expect("f").to_vec1().expect("v");
            let next: Vec<f32> = b.next_obs.flatten_all().expect("f").to_vec1().expect("v");
            for k in 0..4 {
                seen.insert(r[k] as i32);
                assert_eq!(nd[k], if r[k] == 4.0 { 0.0 } else { 1.0 });
                assert_eq!(next[k], r[k] + 0.5);
            }
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![2, 3, 4]);
        assert!(rb.push(&[0.0, 1.0], &[0.0], 0.0, &[0.0], false).is_err());
    }
}
