//! Small statistics for the comparison across seeds: Student-t quantiles (through the
//! regularised incomplete beta function, so no statistics crate is needed), mean with a
//! t confidence interval, medians, and trailing-window smoothing.

use crate::error::{Error, Result};
use serde::Serialize;

/// `ln Γ(x)` for `x > 0` (Lanczos approximation, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection keeps the series in its accurate range.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + G + 0.5;
    let mut a = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised incomplete beta `I_x(a, b)`; `y` must be `1 - x`, passed separately so
/// callers can compute it without cancellation.
fn beta_inc(a: f64, b: f64, x: f64, y: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if y <= 0.0 {
        return 1.0;
    }
    // The continued fraction converges fast only below the mean; use the symmetry
    // I_x(a, b) = 1 - I_{1-x}(b, a) above it.
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - beta_inc(b, a, y, x);
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * y.ln();
    let front = ln_front.exp() / a;
    // Modified Lentz evaluation of the continued fraction 1/(1+ d1/(1+ d2/(1+ ...))).
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-15;
    let mut f = 1.0;
    let mut c = 1.0;
    let mut d = 0.0;
    for i in 0..=400u32 {
        let num = if i == 0 {
            1.0
        } else {
            let m = f64::from(i / 2);
            if i % 2 == 0 {
                m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m))
            } else {
                -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))
            }
        };
        d = 1.0 + num * d;
        if d.abs() < TINY {
            d = TINY;
        }
        d = 1.0 / d;
        c = 1.0 + num / c;
        if c.abs() < TINY {
            c = TINY;
        }
        let cd = c * d;
        f *= cd;
        if (1.0 - cd).abs() < EPS {
            break;
        }
    }
    front * (f - 1.0)
}

/// Cumulative distribution function of Student's t with `df` degrees of freedom.
pub fn t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t.is_infinite() {
        return if t > 0.0 { 1.0 } else { 0.0 };
    }
    let t2 = t * t;
    // P(|T| > |t|) = I_{df/(df+t²)}(df/2, 1/2).
    let tail = 0.5 * beta_inc(0.5 * df, 0.5, df / (df + t2), t2 / (df + t2));
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The `p` quantile of Student's t with `df` degrees of freedom (`df` need not be an
/// integer). Exact closed forms for df 1 and 2, otherwise the CDF is inverted by
/// bisection to about 1e-12 relative.
pub fn t_quantile(p: f64, df: f64) -> Result<f64> {
    if !(p > 0.0 && p < 1.0) {
        return Err(Error::InvalidArgument {
            name: "p",
            reason: format!("probability {p} is not in (0, 1)"),
        });
    }
    if !(df.is_finite() && df > 0.0) {
        return Err(Error::InvalidArgument {
            name: "df",
            reason: format!("degrees of freedom {df} must be positive and finite"),
        });
    }
    if p == 0.5 {
        return Ok(0.0);
    }
    if df == 1.0 {
        return Ok((std::f64::consts::PI * (p - 0.5)).tan());
    }
    if df == 2.0 {
        return Ok((2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt());
    }
    // Solve on the upper half and mirror: the distribution is symmetric.
    let q = p.max(1.0 - p);
    let mut hi = 1.0;
    while t_cdf(hi, df) < q {
        hi *= 2.0;
        if hi > 1e300 {
            break;
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < q {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    let t = 0.5 * (lo + hi);
    Ok(if p > 0.5 { t } else { -t })
}

/// Mean of a sample with a two-sided Student-t confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MeanCi {
    /// Sample size.
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator); NaN for n < 2.
    pub std: f64,
    /// Half width of the interval; NaN when n < 2 (no interval from one value).
    pub half_width: f64,
}

impl MeanCi {
    /// Lower end (the mean itself when there is no interval).
    pub fn lo(&self) -> f64 {
        if self.half_width.is_finite() {
            self.mean - self.half_width
        } else {
            self.mean
        }
    }

    /// Upper end (the mean itself when there is no interval).
    pub fn hi(&self) -> f64 {
        if self.half_width.is_finite() {
            self.mean + self.half_width
        } else {
            self.mean
        }
    }

    /// Whether an interval exists (n >= 2).
    pub fn has_interval(&self) -> bool {
        self.half_width.is_finite()
    }
}

/// Mean and `level` (e.g. 0.95) t interval of `values`: mean ± t_{(1+level)/2, n-1} s/√n.
/// `None` for an empty sample.
pub fn mean_ci(values: &[f64], level: f64) -> Result<Option<MeanCi>> {
    if !(level > 0.0 && level < 1.0) {
        return Err(Error::InvalidArgument {
            name: "level",
            reason: format!("confidence level {level} is not in (0, 1)"),
        });
    }
    let n = values.len();
    if n == 0 {
        return Ok(None);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Ok(Some(MeanCi {
            n,
            mean,
            std: f64::NAN,
            half_width: f64::NAN,
        }));
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let std = var.sqrt();
    let t = t_quantile(0.5 + 0.5 * level, (n - 1) as f64)?;
    Ok(Some(MeanCi {
        n,
        mean,
        std,
        half_width: t * std / (n as f64).sqrt(),
    }))
}

/// Median (mean of the two middle values for even sizes); `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// Trailing sliding-window mean: point `i` becomes the mean of the available values among
/// points `i-window+1 ..= i` (fewer at the start). Missing points stay missing. A window of
/// 0 or 1 returns the series unchanged.
pub fn smooth_trailing(values: &[Option<f64>], window: usize) -> Vec<Option<f64>> {
    if window <= 1 {
        return values.to_vec();
    }
    (0..values.len())
        .map(|i| {
            values[i]?;
            let start = (i + 1).saturating_sub(window);
            let window_vals: Vec<f64> = values[start..=i].iter().flatten().copied().collect();
            Some(window_vals.iter().sum::<f64>() / window_vals.len() as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials() {
        for (x, f) in [(1.0, 1.0f64), (2.0, 1.0), (5.0, 24.0), (11.0, 3_628_800.0)] {
            assert!((ln_gamma(x) - f.ln()).abs() < 1e-12, "x = {x}");
        }
        // Γ(1/2) = √π
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    }

    #[test]
    fn t_cdf_is_symmetric_and_centred() {
        assert!((t_cdf(0.0, 3.0) - 0.5).abs() < 1e-15);
        for df in [1.5, 3.0, 10.0, 100.0] {
            let s = t_cdf(1.3, df) + t_cdf(-1.3, df);
            assert!((s - 1.0).abs() < 1e-13, "df {df}: {s}");
        }
    }
}
