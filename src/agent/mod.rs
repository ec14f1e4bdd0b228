//! Soft Actor-Critic with an ensemble of critics whose Q values are reduced by
//! `min`, `mean` or `median`, in Candle (CPU).
//!
//! * [`nets`]: the layers, the tanh-squashed Gaussian actor, the critics and V.
//! * [`reduce`]: the ensemble reducers.
//! * [`adam`]: Adam with state that can be checkpointed, and the polyak update.
//! * [`replay`]: the replay buffer. [`normalizer`]: running observation statistics.
//! * [`sac`]: the agent and its update (all of the update lives in [`sac::Sac::update`]).
//! * `fused` (kernels, tensor storage access, the update's thread pool) and `passes`
//!   (dense layers, one MLP trunk under the scalar or the Gaussian head): the
//!   hand-written forward and backward passes the update runs on (matrix products
//!   through `gemm`, only the gradients in use);
//!   [`sac::Sac::update_autograd`] is the same update through Candle's autograd, the
//!   reference the fused one is tested against.
//! * [`mod@bench`]: timing of updates and of training (`brickgrasp bench --train`).
//! * [`checkpoint`]: the agent's tensors and optimiser state (safetensors) and its meta
//!   block; the run around it is [`crate::train::state`]. [`policy`]: a trained actor as
//!   a [`crate::policy::Policy`].
//!
//! Named algorithms ([`Algo`]): `sac` (2 critics, min: the study's baseline), `sac-mean`
//! (5 critics, mean), `sac-median` (5 critics, median). None of them uses the state-value
//! network by default (like Stable-Baselines3, which the study used); `value_network = true`
//! switches to the original SAC formulation with V and a target V.
//!
//! Where the reducer is used:
//! * without V: in the TD target, over the target critics at `(s', a' ~ pi(s'))`;
//! * with V: in the target of V, over the online critics at `(s, a ~ pi(s))` (the Q
//!   target is then `r + gamma * V_target(s')`);
//! * in the actor loss, over the online critics at `(s, a ~ pi(s))`: by default the same
//!   reducer (`actor_reducer` unset), as Stable-Baselines3 does with `min` for any number
//!   of critics; set `actor_reducer` to decouple them.

pub mod adam;
pub mod bench;
pub mod checkpoint;
pub(crate) mod fused;
pub mod nets;
pub mod normalizer;
pub(crate) mod passes;
pub mod policy;
pub mod reduce;
pub mod replay;
pub mod sac;
pub mod transfer;

pub use normalizer::Normalizer;
pub use policy::ActorPolicy;
pub use reduce::Reducer;
pub use replay::ReplayBuffer;
pub use sac::{Sac, UpdateStats};

pub use crate::config::{AgentConfig, Algo};

/// The tensor device of the agent (CPU; the project has no GPU path).
pub fn device() -> candle_core::Device {
    candle_core::Device::Cpu
}
