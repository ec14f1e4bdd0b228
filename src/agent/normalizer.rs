//! Running observation statistics (parallel mean/variance update, as SB3's
//! `VecNormalize`): updated from every observation batch during collection, frozen at
//! evaluation, saved with the model.

use crate::error::{Error, Result};

/// Per-dimension running mean and variance in f64.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Number of observations seen (starts at a tiny epsilon like SB3's, so the first
    /// batch dominates without a division by zero).
    pub count: f64,
    /// Clip of the normalised values; `None` disables normalisation (identity).
    pub clip: Option<f64>,
}

impl Normalizer {
    /// Added to the variance before the square root.
    pub const EPS: f64 = 1e-8;
    const INITIAL_COUNT: f64 = 1e-4;

    /// Statistics of `dim` dimensions; `clip = None` makes `normalize` the identity.
    pub fn new(dim: usize, clip: Option<f64>) -> Self {
        Normalizer {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: Self::INITIAL_COUNT,
            clip,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Fold in a batch `[n * dim]`.
    pub fn update(&mut self, batch: &[f32]) -> Result<()> {
        let d = self.dim();
        if d == 0 || !batch.len().is_multiple_of(d) {
            return Err(Error::Shape {
                context: "normaliser batch",
                expected: d,
                got: batch.len(),
            });
        }
        if self.clip.is_none() {
            return Ok(());
        }
        let n = (batch.len() / d) as f64;
        if n == 0.0 {
            return Ok(());
        }
        for j in 0..d {
            let col = batch.iter().skip(j).step_by(d).map(|&x| f64::from(x));
            let bmean = col.clone().sum::<f64>() / n;
            let bvar = col.map(|x| (x - bmean) * (x - bmean)).sum::<f64>() / n;
            let delta = bmean - self.mean[j];
            let total = self.count + n;
            let m2 = self.var[j] * self.count + bvar * n + delta * delta * self.count * n / total;
            self.mean[j] += delta * n / total;
            self.var[j] = m2 / total;
        }
        self.count += n;
        Ok(())
    }

    /// Normalise `obs` (`[n * dim]`) into `out` (resized).
    pub fn normalize_into(&self, obs: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(obs);
        self.normalize_in_place(out);
    }

    /// Normalise `[n * dim]` in place.
    pub fn normalize_in_place(&self, x: &mut [f32]) {
        let Some(clip) = self.clip else {
            return;
        };
        let d = self.dim();
        if d == 0 {
            return;
        }
        for row in x.chunks_mut(d) {
            for (j, v) in row.iter_mut().enumerate() {
                let z = (f64::from(*v) - self.mean[j]) / (self.var[j] + Self::EPS).sqrt();
                *v = z.clamp(-clip, clip) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_the_whole_sample() {
        let data: Vec<f32> = (0..40)
            .map(|i| ((i * 7919) % 23) as f32 * 0.5 - 3.0)
            .collect();
        let mut a = Normalizer::new(2, Some(10.0));
        a.update(&data[..16]).expect("update");
        a.update(&data[16..]).expect("update");
        for j in 0..2 {
            let col: Vec<f64> = data
                .iter()
                .skip(j)
                .step_by(2)
                .map(|&x| f64::from(x))
                .collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / col.len() as f64;
            assert!((a.mean[j] - mean).abs() < 1e-4, "{} vs {mean}", a.mean[j]);
            assert!((a.var[j] - var).abs() < 1e-3, "{} vs {var}", a.var[j]);
        }
    }

    #[test]
    fn normalised_values_are_clipped() {
        let mut n = Normalizer::new(1, Some(2.0));
        n.update(&[0.0, 1.0, 0.0, 1.0]).expect("update");
        let mut x = vec![100.0, 0.5];
        n.normalize_in_place(&mut x);
        assert_eq!(x[0], 2.0);
        assert!(x[1].abs() < 1e-3);
        let mut off = Normalizer::new(1, None);
        off.update(&[5.0]).expect("update");
        let mut y = vec![100.0];
        off.normalize_in_place(&mut y);
        assert_eq!(y, vec![100.0]);
    }
}
