//! Timing of the gradient update, for `brickgrasp bench` and `benches/update.rs`.

use super::{AgentConfig, Normalizer, ReplayBuffer, Sac};
use crate::error::Result;
use crate::seed;
use rand::Rng as _;
use std::time::Instant;

/// An agent of `critics` critics (reducer of `algo`'s preset otherwise) and a replay
/// buffer of `fill` random transitions, ready for timing updates.
pub fn setup(
    cfg: &AgentConfig,
    obs_dim: usize,
    act_dim: usize,
    fill: usize,
) -> Result<(Sac, ReplayBuffer, Normalizer)> {
    let sac = Sac::new(cfg, obs_dim, act_dim, 0)?;
    let mut replay = ReplayBuffer::new(fill, obs_dim, act_dim);
    let mut rng = seed::rng(0, "bench", 0);
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    for i in 0..fill {
        let (o, a, n) = (v(obs_dim), v(act_dim), v(obs_dim));
        replay.push(&o, &a, v(1)[0], &n, i % 50 == 49)?;
    }
    Ok((sac, replay, Normalizer::new(obs_dim, Some(10.0))))
}

/// Milliseconds per update (batch sampling included), mean over `iters` after `warmup`.
pub fn update_ms(
    cfg: &AgentConfig,
    obs_dim: usize,
    act_dim: usize,
    warmup: usize,
    iters: usize,
) -> Result<f64> {
    let (mut sac, mut replay, norm) = setup(cfg, obs_dim, act_dim, 10_000)?;
    let b = cfg.batch_size;
    let mut step = |sac: &mut Sac| -> Result<()> {
        let batch = replay.sample(&mut sac.rng, b, &norm)?;
        sac.update(&batch, cfg.lr_start)?;
        Ok(())
    };
    for _ in 0..warmup {
        step(&mut sac)?;
    }
    let t0 = Instant::now();
    for _ in 0..iters {
        step(&mut sac)?;
    }
    Ok(t0.elapsed().as_secs_f64() * 1000.0 / iters.max(1) as f64)
}
