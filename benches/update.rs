//! ms per SAC gradient update at batch 256 (hidden 256x256, obs 12, act 6) for 2 and 5
//! critics. Threads of the update: `RAYON_NUM_THREADS` (default 1 here), e.g.
//! `RAYON_NUM_THREADS=2 cargo bench --bench update`.
//!
//! Quick figures without criterion (medians of 40 updates after 10, both
//! implementations, several thread counts in one run):
//! `UPDATE_QUICK=2,5,10 UPDATE_THREADS=1,2 UPDATE_AUTOGRAD=1 cargo bench --bench update`;
//! `UPDATE_MM=1` times single matrix products of the update's shapes instead.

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
    if std::env::var_os("UPDATE_MM").is_some() {
        use candle_core::{Device, Tensor};
        let dev = Device::Cpu;
        for (m, k, n, tl, tr) in [
            (256, 256, 256, false, false),
            (256, 256, 256, true, false),
            (256, 256, 256, false, true),
            (256, 18, 256, false, false),
            (256, 256, 1, false, false),
            (256, 256, 1280, false, false),
        ] {
            let a = Tensor::randn(0f32, 1.0, if tl { (k, m) } else { (m, k) }, &dev).expect("a");
            let b = Tensor::randn(0f32, 1.0, if tr { (n, k) } else { (k, n) }, &dev).expect("b");
            let a = if tl { a.t().expect("t") } else { a };
            let b = if tr { b.t().expect("t") } else { b };
            let mut t = Vec::new();
            for _ in 0..200 {
                let t0 = std::time::Instant::now();
                let c = a.matmul(&b).expect("mm");
                std::hint::black_box(c);
                t.push(t0.elapsed().as_secs_f64());
            }
            let med = brickgrasp::bench::median(&mut t);
            println!(
                "{m}x{k}x{n} tl={tl} tr={tr}: {:.1} us, {:.1} GFLOP/s (best {:.1})",
                med * 1e6,
                2.0 * (m * k * n) as f64 / med / 1e9,
                2.0 * (m * k * n) as f64 / t[0] / 1e9
            );
        }
        return;
    }
    if let Ok(spec) = std::env::var("UPDATE_QUICK") {
        // UPDATE_QUICK=2,5,10 [UPDATE_THREADS=1,2] [UPDATE_AUTOGRAD=1]: median ms of 40
        // updates after 10, per critic count and thread count.
        let threads: Vec<usize> = std::env::var("UPDATE_THREADS")
            .unwrap_or_else(|_| "1".into())
            .split(',')
            .filter_map(|s| s.parse().ok())
            .collect();
        let mut imps = vec![bench::UpdateImpl::Fused];
        if std::env::var_os("UPDATE_AUTOGRAD").is_some() {
            imps.push(bench::UpdateImpl::Autograd);
        }
        for n in spec.split(',').filter_map(|s| s.parse::<usize>().ok()) {
            for &imp in &imps {
                for &t in &threads {
                    let cfg = AgentConfig {
                        critics: Some(n),
                        ..AgentConfig::for_algo(Algo::SacMean)
                    };
                    let mut v = bench::update_times(&cfg, 12, 6, imp, t, 10, 40).expect("times");
                    let med = brickgrasp::bench::median(&mut v.wall_ms);
                    let cpu = v.cpu_ms_mean.unwrap_or(f64::NAN);
                    println!(
                        "critics {n:2} {imp:?} threads {t}: wall median {med:7.2} ms min {:7.2} ms | calling-thread cpu mean {cpu:7.2} ms",
                        v.wall_ms[0]
                    );
                }
            }
        }
        return;
    }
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
