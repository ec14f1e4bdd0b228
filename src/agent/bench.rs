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

/// Which implementation of the update to time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateImpl {
    /// [`Sac::update`].
    Fused,
    /// [`Sac::update_autograd`], the reference.
    Autograd,
}

/// Nanoseconds the calling thread has spent on a CPU (Linux), if known.
pub fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Per-update times of [`update_times`].
#[derive(Clone, Debug, Default)]
pub struct UpdateTimes {
    /// Wall-clock milliseconds of each update.
    pub wall_ms: Vec<f64>,
    /// Milliseconds the calling thread was on a CPU during each update (empty where
    /// unknown). With one thread this is the update's cost without the time spent
    /// waiting for a core on a loaded machine.
    pub cpu_ms: Vec<f64>,
}

/// Times of each of `iters` updates (batch sampling included) after `warmup`, on
/// `threads` threads.
pub fn update_times(
    cfg: &AgentConfig,
    obs_dim: usize,
    act_dim: usize,
    imp: UpdateImpl,
    threads: usize,
    warmup: usize,
    iters: usize,
) -> Result<UpdateTimes> {
    let (mut sac, mut replay, norm) = setup(cfg, obs_dim, act_dim, 10_000)?;
    sac.set_threads(threads)?;
    let b = cfg.batch_size;
    let mut out = UpdateTimes::default();
    for i in 0..warmup + iters {
        let c0 = thread_cpu_ns();
        let t0 = Instant::now();
        let batch = replay.sample(&mut sac.rng, b, &norm)?;
        match imp {
            UpdateImpl::Fused => sac.update(&batch, cfg.lr_start)?,
            UpdateImpl::Autograd => sac.update_autograd(&batch, cfg.lr_start)?,
        };
        let wall = t0.elapsed().as_secs_f64() * 1000.0;
        if i >= warmup {
            out.wall_ms.push(wall);
            if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
                out.cpu_ms.push(b.saturating_sub(a) as f64 / 1e6);
            }
        }
    }
    Ok(out)
}
