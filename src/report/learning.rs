//! Learning curves across seeds against wall time and env steps: held-out success of
//! the periodic evaluations of each run, as a step function (the last evaluation at or
//! before each grid point), then the mean and 95 % Student-t band over the seeds.
//!
//! Evaluations of different seeds fall at different times, so every run is read on one
//! common grid; a grid point counts only once every run has been evaluated by then, and
//! none lies past the shortest run.

use super::plot::{self, BandSeries, LegendAt, LinePlot, Size};
use super::stats;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One run's `(x, success rate)` evaluation points, x ascending.
pub type RunCurve = Vec<(f64, f64)>;

/// The value of a step function at `x`: the last point at or before it.
pub fn value_at(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    curve
        .iter()
        .take_while(|(px, _)| *px <= x + 1e-12)
        .last()
        .map(|(_, v)| *v)
}

/// Mean and 95 % band of `runs` on `points` grid points spanning the range where every
/// run has data: `(x, mean, lo, hi)`.
pub fn band(runs: &[RunCurve], points: usize) -> Result<Vec<(f64, f64, f64, f64)>> {
    let start = runs
        .iter()
        .filter_map(|c| c.first().map(|p| p.0))
        .fold(f64::NEG_INFINITY, f64::max);
    let end = runs
        .iter()
        .filter_map(|c| c.last().map(|p| p.0))
        .fold(f64::INFINITY, f64::min);
    if runs.is_empty() || !(start.is_finite() && end.is_finite()) || end < start {
        return Ok(Vec::new());
    }
    let n = points.max(2);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let x = start + (end - start) * k as f64 / (n - 1) as f64;
        let values: Vec<f64> = runs.iter().filter_map(|c| value_at(c, x)).collect();
        if values.len() != runs.len() {
            continue;
        }
        if let Some(s) = stats::mean_ci(&values, 0.95)? {
            out.push((x, s.mean, s.lo(), s.hi()));
        }
    }
    Ok(out)
}

/// The success curves of one run folder against wall minutes and against env steps.
pub fn run_curves(run_dir: &Path) -> Result<(RunCurve, RunCurve)> {
    let rows = super::runs::read_metrics_csv(&run_dir.join(crate::run_dir::METRICS))?;
    Ok(rows
        .iter()
        .filter_map(|r| {
            r.get(crate::run_dir::Metric::EvalSuccess).map(|s| {
                (
                    (r.wall_time_s / 60.0, 100.0 * s),
                    (r.env_steps as f64, 100.0 * s),
                )
            })
        })
        .unzip())
}

/// Draw `success_vs_minutes.png` and `success_vs_steps.png` (mean and 95 % band over the
/// runs of each labelled group) and `learning_curves.csv` into `out_dir`.
pub fn draw(groups: &[(String, Vec<PathBuf>)], out_dir: &Path, size: Size) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io("create folder", out_dir, e))?;
    let mut csv = String::from("group,axis,x,mean_success_pct,lo_pct,hi_pct,runs\n");
    let mut minutes_series = Vec::new();
    let mut steps_series = Vec::new();
    for (i, (label, dirs)) in groups.iter().enumerate() {
        let mut m = Vec::new();
        let mut s = Vec::new();
        for d in dirs {
            let (a, b) = run_curves(d)?;
            // A band needs every run at every point: one run without an evaluation
            // would leave the whole group an empty legend entry.
            if a.is_empty() {
                return Err(Error::Run {
                    path: d.clone(),
                    reason: format!(
                        "has no periodic evaluation yet (no eval/success_rate in its {}): leave it out of group `{label}`",
                        crate::run_dir::METRICS
                    ),
                });
            }
            m.push(a);
            s.push(b);
        }
        let label_n = format!("{label} ({} runs)", dirs.len());
        let label_csv = format!("\"{}\"", label.replace('"', "\"\""));
        for (axis, runs, series) in [
            ("minutes", &m, &mut minutes_series),
            ("env_steps", &s, &mut steps_series),
        ] {
            let points = band(runs, 200)?;
            for (x, mean, lo, hi) in &points {
                let _ = writeln!(
                    csv,
                    "{label_csv},{axis},{x},{mean},{lo},{hi},{}",
                    dirs.len()
                );
            }
            series.push(BandSeries {
                label: label_n.clone(),
                color: plot::color(i),
                points,
            });
        }
    }
    let mut written = Vec::new();
    for (name, x_label, series) in [
        (
            "success_vs_minutes.png",
            "training wall time (minutes)",
            minutes_series,
        ),
        ("success_vs_steps.png", "env steps", steps_series),
    ] {
        let lp = LinePlot {
            title: "Held-out success of the deterministic policy".into(),
            x_label: x_label.into(),
            y_label: "success rate (%)".into(),
            note: "periodic evaluations (validation poses), last value carried forward; mean and 95 % t band over seeds".into(),
            y_range: Some((0.0, 100.0)),
            legend: LegendAt::LowerRight,
            series,
        };
        let path = out_dir.join(name);
        let png = plot::render_lines(&lp, size, &path)?;
        write_atomic(&path, &png)?;
        written.push(path);
    }
    let path = out_dir.join("learning_curves.csv");
    write_atomic(&path, csv.as_bytes())?;
    written.push(path);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_functions_are_read_on_a_common_grid() {
        let a: RunCurve = vec![(1.0, 0.0), (2.0, 50.0), (4.0, 100.0)];
        let b: RunCurve = vec![(1.5, 20.0), (3.0, 60.0), (5.0, 90.0)];
        assert_eq!(value_at(&a, 0.5), None);
        assert_eq!(value_at(&a, 2.0), Some(50.0));
        assert_eq!(value_at(&a, 3.9), Some(50.0));
        let pts = band(&[a, b], 6).expect("band");
        // From the later first evaluation (1.5) to the earlier last one (4.0).
        assert!((pts[0].0 - 1.5).abs() < 1e-12 && (pts.last().expect("p").0 - 4.0).abs() < 1e-12);
        // At 1.5: a = 0, b = 20 -> mean 10, a band around it.
        assert!((pts[0].1 - 10.0).abs() < 1e-12 && pts[0].2 < 10.0 && pts[0].3 > 10.0);
        // At 4.0: a = 100, b = 60.
        assert!((pts.last().expect("p").1 - 80.0).abs() < 1e-12);
        assert!(band(&[], 5).expect("empty").is_empty());
    }
}
