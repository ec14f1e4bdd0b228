//! Statistics of the report: Student-t quantiles, t intervals, smoothing, and curves
//! aggregated over seeds of different lengths.

use brickgrasp::report::aggregate::{algo_result, curve};
use brickgrasp::report::runs::RunData;
use brickgrasp::report::stats::{mean_ci, median, smooth_trailing, t_cdf, t_quantile};
use brickgrasp::run_dir::{Metric, MetricsRow};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn t_quantiles_match_tables() {
    // Two-sided 95 % critical values (p = 0.975) from standard tables, and a few others.
    for (p, df, want) in [
        (0.975, 1.0, 12.706_205),
        (0.975, 2.0, 4.302_653),
        (0.975, 3.0, 3.182_446),
        (0.975, 4.0, 2.776_445),
        (0.975, 10.0, 2.228_139),
        (0.975, 30.0, 2.042_272),
        (0.95, 3.0, 2.353_363),
        (0.995, 5.0, 4.032_143),
    ] {
        let got = t_quantile(p, df).expect("quantile");
        assert!(close(got, want, 2e-6), "t({p}, {df}) = {got}, want {want}");
        // Lower tail mirrors the upper one.
        let lower = t_quantile(1.0 - p, df).expect("quantile");
        assert!(close(lower, -want, 2e-6), "t({}, {df}) = {lower}", 1.0 - p);
        assert!(close(t_cdf(got, df), p, 1e-10), "cdf(t({p}, {df}))");
    }
    // Large df approaches the normal quantile 1.959964.
    let big = t_quantile(0.975, 1e7).expect("quantile");
    assert!(close(big, 1.959_964, 1e-5), "{big}");
}

#[test]
fn t_quantile_rejects_bad_input_with_a_message() {
    for (p, df) in [(0.0, 3.0), (1.0, 3.0), (0.5, 0.0), (0.9, f64::NAN)] {
        let err = t_quantile(p, df).expect_err("must fail");
        assert!(!err.to_string().is_empty());
    }
}

#[test]
fn ci_of_three_seeds_matches_hand_computation() {
    // Mean 0.5; deviations -0.3, -0.1, 0.4; s² = 0.26 / 2 = 0.13;
    // half width = t(0.975, 2) * sqrt(0.13 / 3) = 4.302653 * 0.2081666 = 0.895669.
    let ci = mean_ci(&[0.2, 0.4, 0.9], 0.95)
        .expect("ci")
        .expect("non-empty");
    assert_eq!(ci.n, 3);
    assert!(close(ci.mean, 0.5, 1e-12));
    assert!(close(ci.std, 0.13f64.sqrt(), 1e-12));
    assert!(close(ci.half_width, 0.895_669, 1e-6), "{}", ci.half_width);
    assert!(close(ci.lo(), -0.395_669, 1e-6) && close(ci.hi(), 1.395_669, 1e-6));

    let one = mean_ci(&[0.7], 0.95).expect("ci").expect("non-empty");
    assert!(!one.has_interval() && one.lo() == 0.7 && one.hi() == 0.7);
    assert!(mean_ci(&[], 0.95).expect("ci").is_none());
    assert!(mean_ci(&[1.0, 2.0], 1.5).is_err());
}

#[test]
fn median_and_trailing_smoothing() {
    assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
    assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
    assert_eq!(median(&[]), None);
    let v = [Some(1.0), Some(3.0), None, Some(5.0), Some(7.0)];
    let s = smooth_trailing(&v, 2);
    assert_eq!(s, vec![Some(1.0), Some(2.0), None, Some(5.0), Some(6.0)]);
    let s3 = smooth_trailing(&v, 3);
    assert_eq!(s3[3], Some(4.0)); // mean of 3 and 5 (the gap is skipped)
    assert_eq!(smooth_trailing(&v, 1), v.to_vec());
}

/// A run whose k-th evaluation happens at episode 25 k + `overshoot` (several worlds
/// finishing episodes in the same step push the count past the period boundary).
fn run(seed: u64, success: &[f64]) -> RunData {
    run_at(seed, success, 0)
}

fn run_at(seed: u64, success: &[f64], overshoot: u64) -> RunData {
    let metrics = success
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let (episode, env_steps) = (
                25 * (i as u64 + 1) + overshoot,
                1000 * (i as u64 + 1) + seed,
            );
            MetricsRow::new(episode, env_steps, 1.0).with(Metric::EvalSuccess, Some(s))
        })
        .collect();
    RunData {
        name: format!("sac-s{seed}"),
        algo: "sac".into(),
        seed,
        dir: format!("runs/x/sac-s{seed}").into(),
        metrics,
        eval_every: 25,
        final_eval: None,
        done: None,
    }
}

#[test]
fn curves_aggregate_each_point_over_the_runs_that_reached_it() {
    let runs = [
        run(0, &[0.2, 0.5]),
        run_at(1, &[0.4, 0.7], 7),
        run_at(2, &[0.9], 24),
    ];
    let refs: Vec<&RunData> = runs.iter().collect();
    let c = curve("sac", &refs, Metric::EvalSuccess, 1).expect("curve");
    assert_eq!(c.points.len(), 2);
    let p0 = c.points[0];
    assert_eq!((p0.episode, p0.stats.n), (25, 3));
    assert!(close(p0.stats.half_width, 0.895_669, 1e-6));
    assert!(close(p0.env_steps, 1001.0, 1e-9));
    let p1 = c.points[1];
    assert_eq!((p1.episode, p1.stats.n), (50, 2));
    // Two values 0.5, 0.7: s = 0.141421, half = 12.706205 * 0.141421 / sqrt(2) = 1.270621.
    assert!(close(p1.stats.mean, 0.6, 1e-12));
    assert!(
        close(p1.stats.half_width, 1.270_620_5, 1e-6),
        "{}",
        p1.stats.half_width
    );

    // Smoothing with window 2 applies per run before averaging.
    let s = curve("sac", &refs, Metric::EvalSuccess, 2).expect("curve");
    assert!(close(s.points[1].stats.mean, (0.35 + 0.55) / 2.0, 1e-12));

    let r = algo_result("sac", &refs).expect("result");
    assert_eq!(r.seeds, vec![0, 1, 2]);
    assert!(r.final_success.is_none());
    let last = r.last_eval_success.expect("last eval");
    assert!(close(last.mean, (0.5 + 0.7 + 0.9) / 3.0, 1e-12));
}
