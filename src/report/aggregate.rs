//! Aggregation across seeds: learning curves per algorithm (mean and 95 % t interval at
//! every evaluation point) and the final results per algorithm.
//!
//! Evaluation points: each run's rows are put on the grid of its evaluation period
//! (`RunData::period_episode`: the episode count floored to a multiple of the period), as
//! runs with several worlds evaluate at slightly different episode counts per seed.
//!
//! Runs of different lengths: each evaluation point is aggregated over the runs that
//! reached it, so late points of an unfinished comparison rest on fewer seeds; every
//! point carries its own `n`, and the interval uses that `n`.

use super::runs::{RunData, RunSet, Skipped};
use super::stats::{self, MeanCi};
use crate::error::Result;
use crate::run_dir::Metric;
use std::collections::BTreeMap;

/// Confidence level of every interval in the report.
pub const CI_LEVEL: f64 = 0.95;

/// Algorithms in the order the study presents them; the first is the baseline. Others
/// follow alphabetically.
pub const ALGO_ORDER: [&str; 3] = ["sac", "sac-mean", "sac-median"];

/// One aggregated evaluation point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// The evaluation period, as its nominal episode count (25, 50, ...).
    pub episode: u64,
    /// Mean env steps at this evaluation over the runs that contributed.
    pub env_steps: f64,
    pub stats: MeanCi,
}

/// One metric of one algorithm over training.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub algo: String,
    pub metric: Metric,
    pub points: Vec<CurvePoint>,
}

/// Aggregate `metric` over `runs` (one algorithm), after smoothing each run with a
/// trailing window of `smooth` evaluation points.
pub fn curve(algo: &str, runs: &[&RunData], metric: Metric, smooth: usize) -> Result<Curve> {
    let mut at: BTreeMap<u64, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for run in runs {
        let raw: Vec<Option<f64>> = run.metrics.iter().map(|r| r.get(metric)).collect();
        let smoothed = stats::smooth_trailing(&raw, smooth);
        // One value per run and period: should two rows share a period (more episodes
        // finishing in one step than the period is long), the later one stands.
        let mut per_period: BTreeMap<u64, (f64, f64)> = BTreeMap::new();
        for (row, v) in run.metrics.iter().zip(smoothed) {
            if let Some(v) = v {
                per_period.insert(run.period_episode(row), (v, row.env_steps as f64));
            }
        }
        for (period, (v, steps)) in per_period {
            let e = at.entry(period).or_default();
            e.0.push(v);
            e.1.push(steps);
        }
    }
    let mut points = Vec::with_capacity(at.len());
    for (episode, (values, steps)) in at {
        if let Some(s) = stats::mean_ci(&values, CI_LEVEL)? {
            points.push(CurvePoint {
                episode,
                env_steps: steps.iter().sum::<f64>() / steps.len() as f64,
                stats: s,
            });
        }
    }
    Ok(Curve {
        algo: algo.to_string(),
        metric,
        points,
    })
}

/// Final results of one algorithm across its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct AlgoResult {
    pub algo: String,
    /// Seeds with a readable run.
    pub seeds: Vec<u64>,
    /// Runs that wrote done.json.
    pub done_runs: usize,
    /// Longest run, training episodes.
    pub episodes: u64,
    /// Final deterministic-eval success rate (fraction) per run, over runs with a final
    /// eval: mean and interval across seeds.
    pub final_success: Option<MeanCi>,
    /// Runs that contributed to `final_success`.
    pub final_runs: usize,
    /// Success rate of each run's last periodic evaluation, across seeds.
    pub last_eval_success: Option<MeanCi>,
    /// Final errors of the test rollouts, all seeds pooled.
    pub errors: FinalErrors,
    /// Test rollouts over all seeds.
    pub test_rollouts: usize,
    /// Env steps per run, across seeds.
    pub env_steps: Option<MeanCi>,
    /// Wall time per run, s, across seeds.
    pub wall_time_s: Option<MeanCi>,
}

/// The final errors of test rollouts: distance, mm, and rotation, deg, one entry a
/// rollout, of the successful ones and of all of them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FinalErrors {
    pub success_mm: Vec<f64>,
    pub success_deg: Vec<f64>,
    pub all_mm: Vec<f64>,
    pub all_deg: Vec<f64>,
}

impl FinalErrors {
    /// Add a rollout's errors.
    pub fn push(&mut self, distance_mm: f64, rotation_deg: f64, success: bool) {
        if success {
            self.success_mm.push(distance_mm);
            self.success_deg.push(rotation_deg);
        }
        self.all_mm.push(distance_mm);
        self.all_deg.push(rotation_deg);
    }

    /// Successful rollouts.
    pub fn successes(&self) -> usize {
        self.success_mm.len()
    }

    /// Medians over the successful rollouts, (mm, deg).
    pub fn success_medians(&self) -> (Option<f64>, Option<f64>) {
        (
            stats::median(&self.success_mm),
            stats::median(&self.success_deg),
        )
    }

    /// Medians over every rollout, (mm, deg).
    pub fn all_medians(&self) -> (Option<f64>, Option<f64>) {
        (stats::median(&self.all_mm), stats::median(&self.all_deg))
    }

    /// The medians the table shows, (mm, deg, over all rollouts): of the successful
    /// rollouts, or of all of them where none succeeded (a blank says nothing about how
    /// far off the failures ended).
    pub fn shown_medians(&self) -> (Option<f64>, Option<f64>, bool) {
        if self.success_mm.is_empty() && !self.all_mm.is_empty() {
            let (mm, deg) = self.all_medians();
            (mm, deg, true)
        } else {
            let (mm, deg) = self.success_medians();
            (mm, deg, false)
        }
    }
}

/// Final results of `runs` (one algorithm).
pub fn algo_result(algo: &str, runs: &[&RunData]) -> Result<AlgoResult> {
    let mut final_rates = Vec::new();
    let mut errors = FinalErrors::default();
    let mut test_rollouts = 0;
    for run in runs {
        if let Some(outcomes) = run.final_eval.as_ref().filter(|o| !o.is_empty()) {
            let ok = outcomes.iter().filter(|o| o.success).count();
            final_rates.push(ok as f64 / outcomes.len() as f64);
            test_rollouts += outcomes.len();
            for o in outcomes.iter() {
                let (d, r) = (f64::from(o.distance_mm), f64::from(o.rotation_deg));
                errors.push(d, r, o.success);
            }
        }
    }
    let last_eval: Vec<f64> = runs
        .iter()
        .filter_map(|r| {
            r.metrics
                .iter()
                .rev()
                .find_map(|m| m.get(Metric::EvalSuccess))
        })
        .collect();
    let steps: Vec<f64> = runs.iter().map(|r| r.env_steps() as f64).collect();
    let wall: Vec<f64> = runs.iter().map(|r| r.wall_time_s()).collect();
    Ok(AlgoResult {
        algo: algo.to_string(),
        seeds: runs.iter().map(|r| r.seed).collect(),
        done_runs: runs.iter().filter(|r| r.done.is_some()).count(),
        episodes: runs.iter().map(|r| r.episodes()).max().unwrap_or(0),
        final_success: stats::mean_ci(&final_rates, CI_LEVEL)?,
        final_runs: final_rates.len(),
        last_eval_success: stats::mean_ci(&last_eval, CI_LEVEL)?,
        errors,
        test_rollouts,
        env_steps: stats::mean_ci(&steps, CI_LEVEL)?,
        wall_time_s: stats::mean_ci(&wall, CI_LEVEL)?,
    })
}

/// The budget a comparison ran with, for titles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Longest run, episodes.
    pub episodes: u64,
    /// Fewest and most seeds of any algorithm.
    pub min_seeds: usize,
    pub max_seeds: usize,
}

impl Budget {
    /// E.g. "15000 episodes x 5 seeds" (or "3-5 seeds" when algorithms differ).
    pub fn describe(&self) -> String {
        let seeds = if self.min_seeds == self.max_seeds {
            format!(
                "{} seed{}",
                self.max_seeds,
                if self.max_seeds == 1 { "" } else { "s" }
            )
        } else {
            format!("{}-{} seeds", self.min_seeds, self.max_seeds)
        };
        format!("{} episodes x {seeds}", self.episodes)
    }
}

/// Everything the report shows.
#[derive(Clone, Debug)]
pub struct Aggregate {
    /// Algorithms in presentation order; the first is the baseline.
    pub algos: Vec<String>,
    pub results: Vec<AlgoResult>,
    /// One curve per (algorithm, metric), algorithms in `algos` order.
    pub curves: Vec<Curve>,
    /// Trailing smoothing window, evaluation points (1 = none).
    pub smooth: usize,
    pub budget: Budget,
    pub skipped: Vec<Skipped>,
    pub warnings: Vec<String>,
}

impl Aggregate {
    /// The curve of `metric` for `algo`.
    pub fn curve(&self, algo: &str, metric: Metric) -> Option<&Curve> {
        self.curves
            .iter()
            .find(|c| c.algo == algo && c.metric == metric)
    }

    /// The baseline algorithm (first in order).
    pub fn baseline(&self) -> Option<&str> {
        self.algos.first().map(String::as_str)
    }
}

/// Order algorithm names: those in `preferred` first (in that order), then the study's
/// order, then the rest alphabetically.
pub fn order_algos(found: &[String], preferred: &[String]) -> Vec<String> {
    let rank = |a: &String| -> (usize, usize, String) {
        if let Some(i) = preferred.iter().position(|p| p == a) {
            (0, i, String::new())
        } else if let Some(i) = ALGO_ORDER.iter().position(|p| p == a) {
            (1, i, String::new())
        } else {
            (2, 0, a.clone())
        }
    };
    let mut v: Vec<String> = found.to_vec();
    v.sort_by_key(rank);
    v.dedup();
    v
}

/// Aggregate a set of runs. `preferred` orders the algorithms (e.g. the manifest's list);
/// `smooth` is the trailing window in evaluation points.
pub fn aggregate(set: &RunSet, preferred: &[String], smooth: usize) -> Result<Aggregate> {
    let found: Vec<String> = set.runs.iter().map(|r| r.algo.clone()).collect();
    let algos = order_algos(&found, preferred);
    let mut results = Vec::new();
    let mut curves = Vec::new();
    for algo in &algos {
        let runs: Vec<&RunData> = set.runs.iter().filter(|r| &r.algo == algo).collect();
        results.push(algo_result(algo, &runs)?);
        for metric in Metric::ALL {
            curves.push(curve(algo, &runs, metric, smooth.max(1))?);
        }
    }
    let seeds: Vec<usize> = results.iter().map(|r| r.seeds.len()).collect();
    let budget = Budget {
        episodes: results.iter().map(|r| r.episodes).max().unwrap_or(0),
        min_seeds: seeds.iter().copied().min().unwrap_or(0),
        max_seeds: seeds.iter().copied().max().unwrap_or(0),
    };
    Ok(Aggregate {
        algos,
        results,
        curves,
        smooth: smooth.max(1),
        budget,
        skipped: set.skipped.clone(),
        warnings: set.warnings.clone(),
    })
}
