//! ms per SAC gradient update at batch 256 (hidden 256x256, obs 12, act 6) for 2 and 5
//! critics. Threads: `RAYON_NUM_THREADS` / `CANDLE_NUM_THREADS` (default 1 here), e.g.
//! `RAYON_NUM_THREADS=2 CANDLE_NUM_THREADS=2 cargo bench --bench update`.

use brickgrasp::agent::{bench, AgentConfig, Algo};
use criterion::Criterion;
use std::time::Duration;

fn main() {
    for var in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(var).is_none() {
            std::env::set_var(var, "1");
        }
    }
    println!(
        "threads: RAYON_NUM_THREADS={:?} CANDLE_NUM_THREADS={:?}",
        std::env::var("RAYON_NUM_THREADS").ok(),
        std::env::var("CANDLE_NUM_THREADS").ok()
    );
    let mut c = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(8))
        .configure_from_args();
    for algo in [Algo::Sac, Algo::SacMean] {
        let cfg = AgentConfig::for_algo(algo);
        let (mut sac, mut replay, norm) = bench::setup(&cfg, 12, 6, 10_000).expect("setup");
        let name = format!("update/{}-critics/batch{}", cfg.n_critics(), cfg.batch_size);
        c.bench_function(&name, |b| {
            b.iter(|| {
                let batch = replay
                    .sample(&mut sac.rng, cfg.batch_size, &norm)
                    .expect("sample");
                sac.update(&batch, cfg.lr_start).expect("update")
            })
        });
    }
    c.final_summary();
}
