//! Summaries of a sample: mean, median, percentiles.

use serde::{Deserialize, Serialize};

/// Median of `samples` (sorted in place).
pub fn median(samples: &mut [f64]) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    samples.sort_by(f64::total_cmp);
    let n = samples.len();
    if n % 2 == 1 {
        samples[n / 2]
    } else {
        0.5 * (samples[n / 2 - 1] + samples[n / 2])
    }
}

/// Mean, median and 90th percentile of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Distribution {
    pub mean: f64,
    pub median: f64,
    pub p90: f64,
    pub min: f64,
    pub max: f64,
}

impl Distribution {
    /// Summary of `values` (all zero when empty). Percentiles interpolate linearly.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Distribution::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        Distribution {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            median: percentile(&v, 0.5),
            p90: percentile(&v, 0.9),
            min: v[0],
            max: v[v.len() - 1],
        }
    }
}

impl Distribution {
    /// `mean .. median .. p90 ..`, fixed width, for text reports.
    pub fn mean_median_p90(&self) -> String {
        format!(
            "mean {:8.2}  median {:8.2}  p90 {:8.2}",
            self.mean, self.median, self.p90
        )
    }

    /// `median .. p90 .. max ..`, fixed width, for text reports.
    pub fn median_p90_max(&self) -> String {
        format!(
            "median {:7.2}  p90 {:7.2}  max {:7.2}",
            self.median, self.p90, self.max
        )
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}
