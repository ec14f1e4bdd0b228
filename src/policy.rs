//! The interface every controller implements: the learned actor, the scripted
//! reference (IK) policy, and anything a user brings.

use crate::error::Result;

/// Maps a batch of raw (unnormalised) observations to actions in `[-1, 1]`.
pub trait Policy {
    /// `obs` is `[n * obs_dim]`; returns `[n * act_dim]`. `deterministic` selects the
    /// mean action of a stochastic policy (evaluation) instead of a sample.
    fn act(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>>;
}
