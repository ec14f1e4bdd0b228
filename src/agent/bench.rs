//! Timing of the gradient update and of training, for `brickgrasp bench --train` and
//! `benches/update.rs`.

use super::replay::Acted;
use super::{AgentConfig, Normalizer, ReplayBuffer, Sac};
use crate::env::{Env, VecEnv, VecStep};
use crate::error::{Error, Result};
use crate::seed;
use rand::Rng as _;
use serde::Serialize;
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
    let labelled = cfg.teacher_weight > 0.0;
    if labelled {
        replay = replay.with_teacher();
    }
    let mut rng = seed::rng(0, "bench", 0);
    // Random teacher labels from a stream of their own: the same transitions with and
    // without them. They time the update's term, not what it teaches.
    let mut teacher_rng = seed::rng(0, "bench teacher", 0);
    let draw = |rng: &mut seed::Rng, n: usize| -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    };
    for i in 0..fill {
        let (o, a, n) = (
            draw(&mut rng, obs_dim),
            draw(&mut rng, act_dim),
            draw(&mut rng, obs_dim),
        );
        let r = draw(&mut rng, 1);
        let terminated = i % 50 == 49;
        if !labelled {
            replay.push(&o, &a, r[0], &n, terminated)?;
            continue;
        }
        let t = draw(&mut teacher_rng, act_dim);
        let step = VecStep {
            next_obs: n,
            rewards: r,
            terminated: vec![terminated],
            truncated: vec![false],
            ..Default::default()
        };
        let acted = Acted {
            obs: &o,
            actions: &a,
            teacher: Some(&t),
        };
        replay.push_acted(acted, &step)?;
    }
    Ok((sac, replay, Normalizer::new(obs_dim, Some(10.0))))
}

/// Milliseconds per update (batch sampling included), mean over `iters` after `warmup`,
/// on the agent's default threads.
pub fn update_ms(
    cfg: &AgentConfig,
    obs_dim: usize,
    act_dim: usize,
    warmup: usize,
    iters: usize,
) -> Result<f64> {
    let threads = super::sac::default_threads();
    let t = update_times(
        cfg,
        obs_dim,
        act_dim,
        UpdateImpl::Fused,
        threads,
        warmup,
        iters,
    )?;
    Ok(t.wall_ms.iter().sum::<f64>() / t.wall_ms.len().max(1) as f64)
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
    /// Mean milliseconds per update that the calling thread was on a CPU, over all
    /// timed updates (Linux; the counter advances at scheduler ticks, so only a long
    /// span is exact). With one thread this is the update's cost without the time spent
    /// waiting for a core on a loaded machine.
    pub cpu_ms_mean: Option<f64>,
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
    let mut cpu0 = None;
    for i in 0..warmup + iters {
        if i == warmup {
            cpu0 = thread_cpu_ns();
        }
        let t0 = Instant::now();
        let batch = replay.sample(&mut sac.rng, b, &norm)?;
        match imp {
            UpdateImpl::Fused => sac.update(&batch, cfg.lr_start)?,
            UpdateImpl::Autograd => sac.update_autograd(&batch, cfg.lr_start)?,
        };
        if i >= warmup {
            out.wall_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
        }
    }
    if let (Some(a), Some(b)) = (cpu0, thread_cpu_ns()) {
        out.cpu_ms_mean = Some(b.saturating_sub(a) as f64 / 1e6 / iters.max(1) as f64);
    }
    Ok(out)
}

/// Training throughput of one agent configuration on one environment.
#[derive(Clone, Debug, Serialize)]
pub struct TrainFigures {
    /// Median milliseconds per gradient update (batch sampling included).
    pub ms_per_update: f64,
    /// Environment steps per second with one update per environment step: acting,
    /// stepping the worlds, storing, normalising and updating, all included.
    pub sps: f64,
    /// Threads of the update.
    pub threads: usize,
    /// Worlds and the threads stepping them.
    pub worlds: usize,
    pub env_threads: usize,
    pub critics: usize,
    /// Environment steps timed.
    pub steps: usize,
    /// Share of the timed wall time spent in updates.
    pub update_share: f64,
}

/// Measure training as the trainer runs it, with one update per environment step:
/// `worlds` envs from `make_env` (on `env_threads` threads), an agent of `cfg` whose
/// update runs on `update_threads` threads, a replay buffer first filled with
/// `batch_size` random transitions, a few untimed steps, then `steps` timed
/// environment steps (rounded up to whole steps of all worlds).
pub fn train_throughput<E: Env>(
    cfg: &AgentConfig,
    make_env: &dyn Fn(u64) -> Result<E>,
    worlds: usize,
    env_threads: usize,
    update_threads: usize,
    steps: usize,
) -> Result<TrainFigures> {
    if worlds == 0 || steps == 0 {
        return Err(Error::InvalidArgument {
            name: "train bench",
            reason: format!("{worlds} worlds and {steps} steps: both must be at least 1"),
        });
    }
    let root = 0;
    let envs = (0..worlds as u64)
        .map(|i| make_env(seed::derive(root, seed::stream::WORLD, i)))
        .collect::<Result<Vec<_>>>()?;
    let mut vec = VecEnv::new(envs, env_threads)?;
    let (obs_dim, act_dim) = (vec.obs_dim(), vec.act_dim());
    let mut sac = Sac::new(cfg, obs_dim, act_dim, root)?;
    sac.set_threads(update_threads)?;
    let mut replay = ReplayBuffer::new(cfg.buffer_size, obs_dim, act_dim);
    let mut norm = Normalizer::new(obs_dim, cfg.normalize_obs.then_some(cfg.obs_clip));
    let obs = vec.reset().to_vec();
    norm.update(&obs)?;
    let mut buf = Vec::new();
    let mut update_ms = Vec::new();
    let mut update_s = 0.0;
    // One environment step of all worlds; `learn`: act with the policy and update once
    // per transition, else act at random.
    let mut step = |vec: &mut VecEnv<E>,
                    sac: &mut Sac,
                    replay: &mut ReplayBuffer,
                    norm: &mut Normalizer,
                    learn: bool,
                    timed: bool|
     -> Result<()> {
        let obs = vec.observations().to_vec();
        let actions = if learn {
            norm.normalize_into(&obs, &mut buf);
            sac.act(&buf, worlds, false)?
        } else {
            sac.random_actions(worlds)
        };
        let out = vec.step(&actions)?;
        replay.push_step(&obs, &actions, &out)?;
        norm.update(&out.obs)?;
        if learn {
            for _ in 0..worlds {
                let t0 = Instant::now();
                let batch = replay.sample(&mut sac.rng, cfg.batch_size, norm)?;
                sac.update(&batch, cfg.lr_start)?;
                let dt = t0.elapsed().as_secs_f64();
                if timed {
                    update_ms.push(dt * 1000.0);
                    update_s += dt;
                }
            }
        }
        Ok(())
    };
    while replay.len() < cfg.batch_size {
        step(&mut vec, &mut sac, &mut replay, &mut norm, false, false)?;
    }
    for _ in 0..(16usize).div_ceil(worlds) {
        step(&mut vec, &mut sac, &mut replay, &mut norm, true, false)?;
    }
    let vec_steps = steps.div_ceil(worlds);
    let t0 = Instant::now();
    for _ in 0..vec_steps {
        step(&mut vec, &mut sac, &mut replay, &mut norm, true, true)?;
    }
    let wall = t0.elapsed().as_secs_f64();
    let timed_steps = vec_steps * worlds;
    Ok(TrainFigures {
        ms_per_update: crate::bench::median(&mut update_ms),
        sps: timed_steps as f64 / wall,
        threads: sac.threads(),
        worlds,
        env_threads: if env_threads == 0 {
            rayon::current_num_threads()
        } else {
            env_threads
        },
        critics: cfg.n_critics(),
        steps: timed_steps,
        update_share: update_s / wall,
    })
}
