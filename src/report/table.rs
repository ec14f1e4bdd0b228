//! The results table (Markdown for people, CSV for scripts) and the aggregated curves
//! as CSV.

use super::aggregate::{Aggregate, AlgoResult, CI_LEVEL};
use super::stats::MeanCi;
use crate::fsutil::csv_line;

fn opt(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_default()
}

fn pct_ci(s: Option<&MeanCi>) -> String {
    match s {
        None => "n/a".into(),
        Some(s) if s.has_interval() => {
            format!("{:.1} ± {:.1}", 100.0 * s.mean, 100.0 * s.half_width)
        }
        Some(s) => format!("{:.1} (n=1, no CI)", 100.0 * s.mean),
    }
}

/// Say on how many runs a value rests when that is not all of them.
fn with_n(text: String, n: usize, of: usize) -> String {
    if n == of {
        text
    } else {
        format!("{text} ({n} of {of} runs)")
    }
}

fn duration(s: f64) -> String {
    if !s.is_finite() {
        return "n/a".into();
    }
    if s < 120.0 {
        format!("{s:.1} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.2} h", s / 3600.0)
    }
}

fn delta_pp(r: &AlgoResult, base: Option<&AlgoResult>) -> String {
    match (r.final_success, base.and_then(|b| b.final_success)) {
        (Some(a), Some(b)) => format!("{:+.1}", 100.0 * (a.mean - b.mean)),
        _ => "n/a".into(),
    }
}

/// The results as a Markdown document: the table, then how to read it, then the runs
/// that were left out.
pub fn markdown(agg: &Aggregate) -> String {
    let level = (CI_LEVEL * 100.0).round();
    let base = agg.results.first();
    let mut s = format!("# Results: {}\n\n", agg.budget.describe());
    s.push_str(&format!(
        "| algorithm | seeds (done) | final eval success, % (mean ± {level} % CI) | vs baseline, pp | last periodic eval success, % | median final distance, mm | median final rotation, deg | successful / test rollouts | env steps per run | wall time per run |\n"
    ));
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for (i, r) in agg.results.iter().enumerate() {
        let name = if i == 0 {
            format!("{} (baseline)", r.algo)
        } else {
            r.algo.clone()
        };
        let successes = r.errors.successes();
        let (median_mm, median_deg, of_all) = r.errors.shown_medians();
        let of_all = |v: String| {
            if of_all && !v.is_empty() {
                format!("{v} (all rollouts)")
            } else {
                v
            }
        };
        s.push_str(&format!(
            "| {name} | {} ({}) | {} | {} | {} | {} | {} | {successes} / {} | {} | {} |\n",
            r.seeds.len(),
            r.done_runs,
            with_n(
                pct_ci(r.final_success.as_ref()),
                r.final_runs,
                r.seeds.len()
            ),
            if i == 0 {
                "-".into()
            } else {
                delta_pp(r, base)
            },
            pct_ci(r.last_eval_success.as_ref()),
            of_all(opt(median_mm, 2)),
            of_all(opt(median_deg, 2)),
            r.test_rollouts,
            r.env_steps
                .map(|m| format!("{:.0}", m.mean))
                .unwrap_or_default(),
            r.wall_time_s
                .map(|m| duration(m.mean))
                .unwrap_or_else(|| "n/a".into()),
        ));
    }
    s.push_str(&format!(
        "\nHow to read it:\n\n\
         - Success rates: per run, the share of successful episodes of the final deterministic evaluation on the held-out set; then mean and {level} % Student-t interval across seeds (n - 1 degrees of freedom). \"vs baseline\" is the difference of means in percentage points.\n\
         - Last periodic eval success: the last evaluation during training of each run, across seeds.\n\
         - Median distance and rotation: over the successful final-evaluation rollouts of all seeds pooled (the study reports successful rollouts only); where none succeeded, over all of them, marked \"(all rollouts)\".\n\
         - Learning curves: each run's evaluations are placed on its evaluation-period grid (episode count floored to a multiple of the period: with several worlds a seed may evaluate at episode 32 where another does at 25), then each point is aggregated over the runs that reached it, so an unfinished run shortens nothing; `curves.csv` gives n per point.\n\
         - Smoothing of the curves: {}.\n",
        if agg.smooth <= 1 {
            "none".to_string()
        } else {
            format!(
                "trailing mean over {} evaluation points per run, before averaging across seeds",
                agg.smooth
            )
        }
    ));
    if !agg.skipped.is_empty() {
        s.push_str("\nRuns left out:\n\n");
        for k in &agg.skipped {
            s.push_str(&format!("- {}\n", k.reason));
        }
    }
    if !agg.warnings.is_empty() {
        s.push_str("\nWarnings:\n\n");
        for w in &agg.warnings {
            s.push_str(&format!("- {w}\n"));
        }
    }
    s
}

/// The ends of the confidence interval, where there is one (n >= 2).
fn interval(m: Option<MeanCi>) -> Option<(f64, f64)> {
    m.filter(MeanCi::has_interval).map(|m| (m.lo(), m.hi()))
}

/// Header of [`results_csv`].
pub const RESULTS_CSV_HEADER: &str = "algo,seeds,done_runs,episodes,final_runs,final_success_mean,final_success_ci_half,final_success_ci_lo,final_success_ci_hi,last_eval_success_mean,last_eval_success_ci_half,successful_rollouts,test_rollouts,median_distance_mm,median_rotation_deg,env_steps_mean,wall_time_s_mean,median_distance_all_mm,median_rotation_all_deg";

/// The results as CSV, one row per algorithm; rates as fractions; empty = not available.
/// The medians are of the successful rollouts; the last two columns, of all of them.
pub fn results_csv(agg: &Aggregate) -> String {
    let mut s = format!("{RESULTS_CSV_HEADER}\n");
    for r in &agg.results {
        let cells: Vec<String> = results_row(r).into_iter().map(|(_, cell)| cell).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

/// One algorithm's cells of [`results_csv`], each beside the name of its column in
/// [`RESULTS_CSV_HEADER`] (a test holds the two together).
fn results_row(r: &AlgoResult) -> Vec<(&'static str, String)> {
    let fs = r.final_success;
    let hw = |m: Option<MeanCi>| m.map(|m| m.half_width).filter(|h| h.is_finite());
    let (lo, hi) = interval(fs).unzip();
    let (median_mm, median_deg) = r.errors.success_medians();
    let (median_all_mm, median_all_deg) = r.errors.all_medians();
    vec![
        ("algo", r.algo.clone()),
        ("seeds", r.seeds.len().to_string()),
        ("done_runs", r.done_runs.to_string()),
        ("episodes", r.episodes.to_string()),
        ("final_runs", r.final_runs.to_string()),
        ("final_success_mean", opt(fs.map(|m| m.mean), 6)),
        ("final_success_ci_half", opt(hw(fs), 6)),
        ("final_success_ci_lo", opt(lo, 6)),
        ("final_success_ci_hi", opt(hi, 6)),
        (
            "last_eval_success_mean",
            opt(r.last_eval_success.map(|m| m.mean), 6),
        ),
        ("last_eval_success_ci_half", opt(hw(r.last_eval_success), 6)),
        ("successful_rollouts", r.errors.successes().to_string()),
        ("test_rollouts", r.test_rollouts.to_string()),
        ("median_distance_mm", opt(median_mm, 4)),
        ("median_rotation_deg", opt(median_deg, 4)),
        ("env_steps_mean", opt(r.env_steps.map(|m| m.mean), 1)),
        ("wall_time_s_mean", opt(r.wall_time_s.map(|m| m.mean), 3)),
        ("median_distance_all_mm", opt(median_all_mm, 4)),
        ("median_rotation_all_deg", opt(median_all_deg, 4)),
    ]
}

/// Header of [`curves_csv`].
pub const CURVES_CSV_HEADER: &str = "algo,metric,episode,env_steps_mean,n,mean,ci_lo,ci_hi";

/// Every aggregated curve point as CSV (interval ends empty where n < 2).
pub fn curves_csv(agg: &Aggregate) -> String {
    let mut s = format!("{CURVES_CSV_HEADER}\n");
    for c in &agg.curves {
        for p in &c.points {
            let st = p.stats;
            let (lo, hi) = interval(Some(st))
                .map(|(lo, hi)| (lo.to_string(), hi.to_string()))
                .unwrap_or_default();
            s.push_str(&csv_line(&[
                &c.algo,
                &c.metric.column(),
                &p.episode,
                &p.env_steps,
                &st.n,
                &st.mean,
                &lo,
                &hi,
            ]));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::aggregate::FinalErrors;

    #[test]
    fn results_rows_fill_the_header_columns_in_order() {
        let r = AlgoResult {
            algo: "sac".into(),
            seeds: vec![1, 2],
            done_runs: 2,
            episodes: 40,
            final_success: None,
            final_runs: 0,
            last_eval_success: None,
            errors: FinalErrors {
                success_mm: vec![3.0],
                success_deg: vec![1.0],
                all_mm: vec![3.0, 50.0],
                all_deg: vec![1.0, 9.0],
            },
            test_rollouts: 2,
            env_steps: None,
            wall_time_s: None,
        };
        let row = results_row(&r);
        let names: Vec<&str> = row.iter().map(|(name, _)| *name).collect();
        assert_eq!(names.join(","), RESULTS_CSV_HEADER);
        let cells: Vec<&str> = row.iter().map(|(_, cell)| cell.as_str()).collect();
        let line = cells.join(",");
        // Blank where there is no value; the last two, over all rollouts.
        assert_eq!(
            line,
            "sac,2,2,40,0,,,,,,,1,2,3.0000,1.0000,,,26.5000,5.0000"
        );
    }
}
