//! The study's comparison, once its trainings have run ([`crate::experiment`] runs
//! them): read their run folders ([`runs`]), aggregate across seeds with 95 % Student-t intervals ([`aggregate`],
//! [`stats`]), and write a results table ([`table`]) and PNG plots ([`plot`]).
//!
//! [`build_report`] turns an experiment folder (`<algo>-s<seed>/` run folders) into
//! `report/`: `results.md`, `results.csv`, `curves.csv` and the figures.

pub mod aggregate;
pub mod learning;
pub mod plot;
pub mod runs;
pub mod stats;
pub mod table;

use crate::error::Result;
use crate::fsutil::write_atomic;
use crate::run_dir::Metric;
use aggregate::{Aggregate, CI_LEVEL};
use plot::{BandSeries, HistogramPlot, LegendAt, LinePlot, Size};
use std::path::{Path, PathBuf};

/// How to build a report.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportOptions {
    /// Trailing smoothing window, evaluation points (1 = none). Default 1.
    pub smooth: usize,
    /// Figure size, pixels. Default 1200 x 750.
    pub size: Size,
    /// Algorithm order (first = baseline); empty = the manifest's, else the study's.
    pub algos: Vec<String>,
    /// Histogram bins for the final distance and rotation. Default 20.
    pub bins: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            smooth: 1,
            size: Size::default(),
            algos: Vec::new(),
            bins: 20,
        }
    }
}

/// What [`build_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportOutput {
    /// The report folder.
    pub dir: PathBuf,
    /// Every file written, tables first.
    pub files: Vec<PathBuf>,
    /// Metrics with no data in any run (no figure drawn).
    pub empty_metrics: Vec<Metric>,
    pub aggregate: Aggregate,
}

/// The evaluation periods of the runs, in episodes (usually just one).
fn eval_periods(set: &runs::RunSet) -> Vec<u64> {
    let mut v: Vec<u64> = set.runs.iter().map(|r| r.eval_every).collect();
    v.sort_unstable();
    v.dedup();
    v
}

fn band_note(agg: &Aggregate) -> String {
    let smooth = if agg.smooth <= 1 {
        "no smoothing".to_string()
    } else {
        format!(
            "smoothed per run: trailing mean of {} evaluation points",
            agg.smooth
        )
    };
    format!(
        "Line: mean over seeds; band: {:.0} % Student-t interval over the seeds that reached each point; {smooth}.",
        CI_LEVEL * 100.0
    )
}

/// The curve figures: metric, file, against env steps (else episodes), legend corner.
const CURVE_FIGURES: [(Metric, &str, bool, LegendAt); 9] = [
    (
        Metric::EvalReturn,
        "eval_return.png",
        false,
        LegendAt::LowerRight,
    ),
    (
        Metric::EvalSteps,
        "eval_steps.png",
        false,
        LegendAt::UpperRight,
    ),
    (
        Metric::EvalSuccess,
        "eval_success.png",
        false,
        LegendAt::UpperLeft,
    ),
    (
        Metric::TrainReturn,
        "train_return.png",
        false,
        LegendAt::LowerRight,
    ),
    (
        Metric::TrainLength,
        "train_length.png",
        false,
        LegendAt::UpperRight,
    ),
    (
        Metric::TrainSuccess,
        "train_success.png",
        false,
        LegendAt::UpperLeft,
    ),
    (
        Metric::ActorLoss,
        "actor_loss.png",
        true,
        LegendAt::UpperRight,
    ),
    (
        Metric::QfLoss,
        "critic_loss.png",
        true,
        LegendAt::UpperRight,
    ),
    (Metric::Alpha, "alpha.png", true, LegendAt::UpperRight),
];

/// The report folder being written, and every file written to it so far.
struct ReportFiles<'a> {
    dir: &'a Path,
    files: Vec<PathBuf>,
}

impl ReportFiles<'_> {
    /// Write `bytes` as `name` in the report folder.
    fn put(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let p = self.dir.join(name);
        write_atomic(&p, bytes)?;
        self.files.push(p);
        Ok(())
    }
}

/// Build the report for the run folders under `runs_dir` into `out_dir`.
pub fn build_report(runs_dir: &Path, out_dir: &Path, opts: &ReportOptions) -> Result<ReportOutput> {
    let set = runs::load_runs(runs_dir)?;
    let manifest = crate::experiment::Manifest::read(runs_dir).ok();
    let preferred = if opts.algos.is_empty() {
        manifest
            .as_ref()
            .map(|m| m.algorithms.clone())
            .unwrap_or_default()
    } else {
        opts.algos.clone()
    };
    let agg = aggregate::aggregate(&set, &preferred, opts.smooth)?;
    let planned = manifest
        .as_ref()
        .and_then(|m| m.budget.limits.episode_limit());
    let mut budget = agg.budget.describe();
    if let Some(p) = planned.filter(|&p| p != agg.budget.episodes) {
        budget.push_str(&format!(" (planned {p})"));
    }

    let mut out = ReportFiles {
        dir: out_dir,
        files: Vec::new(),
    };
    out.put("results.md", table::markdown(&agg).as_bytes())?;
    out.put("results.csv", table::results_csv(&agg).as_bytes())?;
    out.put("curves.csv", table::curves_csv(&agg).as_bytes())?;
    let empty_metrics = write_curve_figures(&agg, &budget, &period_note(&set), opts, &mut out)?;
    write_histograms(&agg, &budget, opts, &mut out)?;
    Ok(ReportOutput {
        dir: out_dir.to_path_buf(),
        files: out.files,
        empty_metrics,
        aggregate: agg,
    })
}

/// How often the runs evaluated, for the episode axis: empty when no run says.
fn period_note(set: &runs::RunSet) -> String {
    match eval_periods(set).as_slice() {
        [] => String::new(),
        [p] => format!(" (evaluation every {p})"),
        ps => format!(
            " (evaluation every {} episodes)",
            ps.iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(" or ")
        ),
    }
}

/// One line plot per [`CURVE_FIGURES`] entry with data, titled with `budget`; the
/// episode axes name `period`. Returns the metrics no run has data for (no figure).
fn write_curve_figures(
    agg: &Aggregate,
    budget: &str,
    period: &str,
    opts: &ReportOptions,
    out: &mut ReportFiles,
) -> Result<Vec<Metric>> {
    let note = band_note(agg);
    let mut empty_metrics = Vec::new();
    for (metric, name, vs_steps, legend) in CURVE_FIGURES {
        let series = curve_series(agg, metric, vs_steps);
        if series.is_empty() {
            empty_metrics.push(metric);
            continue;
        }
        let x_label = if vs_steps {
            "env steps (mean over seeds at each evaluation)".to_string()
        } else {
            format!("training episodes{period}")
        };
        let lp = LinePlot {
            title: format!("{} - {budget}", metric.title()),
            x_label,
            y_label: metric.label().to_string(),
            note: note.clone(),
            y_range: metric.is_rate().then_some((0.0, 100.0)),
            legend,
            series,
        };
        let path = out.dir.join(name);
        let png = plot::render_lines(&lp, opts.size, &path)?;
        out.put(name, &png)?;
    }
    Ok(empty_metrics)
}

/// The band of every algorithm with points of `metric`, against env steps
/// (`vs_steps`) or episodes; rates in percent.
fn curve_series(agg: &Aggregate, metric: Metric, vs_steps: bool) -> Vec<BandSeries> {
    let scale = if metric.is_rate() { 100.0 } else { 1.0 };
    agg.algos
        .iter()
        .enumerate()
        .filter_map(|(i, algo)| {
            let c = agg.curve(algo, metric)?;
            if c.points.is_empty() {
                return None;
            }
            let points = c
                .points
                .iter()
                .map(|p| {
                    let x = if vs_steps {
                        p.env_steps
                    } else {
                        p.episode as f64
                    };
                    let s = p.stats;
                    (x, scale * s.mean, scale * s.lo(), scale * s.hi())
                })
                .collect();
            Some(BandSeries {
                label: algo.clone(),
                color: plot::color(i),
                points,
            })
        })
        .collect()
}

/// The histograms of the final distance and rotation of the successful test rollouts,
/// titled with `budget`.
fn write_histograms(
    agg: &Aggregate,
    budget: &str,
    opts: &ReportOptions,
    out: &mut ReportFiles,
) -> Result<()> {
    for (name, what, unit, pick) in [
        (
            "final_distance.png",
            "Final distance to target",
            "mm",
            (|r: &aggregate::AlgoResult| &r.errors.success_mm)
                as fn(&aggregate::AlgoResult) -> &Vec<f64>,
        ),
        (
            "final_rotation.png",
            "Final rotation error",
            "deg",
            |r: &aggregate::AlgoResult| &r.errors.success_deg,
        ),
    ] {
        let groups = agg
            .results
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let v = pick(r);
                let label = match stats::median(v) {
                    Some(m) => format!(
                        "{}: {} successful rollouts, median {m:.2} {unit} (black line)",
                        r.algo,
                        v.len()
                    ),
                    None => r.algo.clone(),
                };
                (label, plot::color(i), v.clone())
            })
            .collect();
        let hp = HistogramPlot {
            title: format!("{what}, successful test rollouts - {budget}"),
            x_label: format!("{} ({unit})", what.to_lowercase()),
            note: "Final deterministic evaluation on the held-out poses; successful rollouts of all seeds pooled, each algorithm normalised to 100 %.".into(),
            bins: opts.bins,
            groups,
        };
        let path = out.dir.join(name);
        let png = plot::render_histogram(&hp, opts.size, &path)?;
        out.put(name, &png)?;
    }

    Ok(())
}
