//! Reducers of a critic ensemble: `[batch, critics]` Q values -> `[batch, 1]`.

use crate::error::Result;
use candle_core::Tensor;

pub use crate::config::Reducer;

impl Reducer {
    /// Reduce `q` (`[batch, critics]`) along the critics to `[batch, 1]`. Differentiable.
    pub fn reduce(self, q: &Tensor) -> Result<Tensor> {
        let n = q.dim(1)?;
        Ok(match self {
            Reducer::Min => q.min_keepdim(1)?,
            Reducer::Mean => q.mean_keepdim(1)?,
            Reducer::Median if n == 1 => q.clone(),
            Reducer::Median => {
                // sort is arg-sort + gather, so the gradient reaches the chosen critics.
                let (sorted, _) = q.contiguous()?.sort_last_dim(true)?;
                if n % 2 == 1 {
                    sorted.narrow(1, n / 2, 1)?
                } else {
                    ((sorted.narrow(1, n / 2 - 1, 1)? + sorted.narrow(1, n / 2, 1)?)? * 0.5)?
                }
            }
        })
    }
}

impl Reducer {
    /// Reduce every row of `q` (`rows x n`, row-major) into `out[r]`, as
    /// [`Reducer::reduce`] does. With `weights` (`rows x n`), also write the derivative
    /// of `out[r]` with respect to each `q[r, i]`: 1 for the (first) minimum, `1/n` for
    /// the mean, 1 for the middle value of an odd count, 1/2 for each of the two middle
    /// values of an even count; 0 elsewhere.
    pub fn reduce_rows(self, q: &[f32], n: usize, out: &mut [f32], weights: Option<&mut [f32]>) {
        let mut order: Vec<usize> = (0..n).collect();
        let mut weights = weights;
        for (r, (row, o)) in q.chunks_exact(n).zip(out.iter_mut()).enumerate() {
            let mut wrow = weights.as_deref_mut().map(|w| {
                let wr = &mut w[r * n..(r + 1) * n];
                wr.fill(0.0);
                wr
            });
            match self {
                Reducer::Min => {
                    let mut best = 0;
                    for i in 1..n {
                        if row[i] < row[best] {
                            best = i;
                        }
                    }
                    *o = row[best];
                    if let Some(w) = &mut wrow {
                        w[best] = 1.0;
                    }
                }
                Reducer::Mean => {
                    let mut s = 0.0f32;
                    for &v in row {
                        s += v;
                    }
                    let inv = (1.0 / n as f64) as f32;
                    *o = s * inv;
                    if let Some(w) = &mut wrow {
                        w.fill(inv);
                    }
                }
                Reducer::Median => {
                    for (i, k) in order.iter_mut().enumerate() {
                        *k = i;
                    }
                    // Stable, so ties keep critic order (as an ascending stable sort).
                    order.sort_by(|&a, &b| row[a].total_cmp(&row[b]));
                    if n % 2 == 1 {
                        let m = order[n / 2];
                        *o = row[m];
                        if let Some(w) = &mut wrow {
                            w[m] = 1.0;
                        }
                    } else {
                        let (a, b) = (order[n / 2 - 1], order[n / 2]);
                        *o = (row[a] + row[b]) * 0.5;
                        if let Some(w) = &mut wrow {
                            w[a] += 0.5;
                            w[b] += 0.5;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn reduce(r: Reducer, rows: &[&[f32]]) -> Vec<f32> {
        let n = rows[0].len();
        let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        let q = Tensor::from_vec(flat, (rows.len(), n), &Device::Cpu).expect("tensor");
        let out = r.reduce(&q).expect("reduce");
        assert_eq!(out.dims(), &[rows.len(), 1]);
        out.flatten_all().expect("flat").to_vec1().expect("vec")
    }

    #[test]
    fn reducers_on_two_critics() {
        let rows: &[&[f32]] = &[&[1.0, 3.0], &[-2.0, -5.0]];
        assert_eq!(reduce(Reducer::Min, rows), vec![1.0, -5.0]);
        assert_eq!(reduce(Reducer::Mean, rows), vec![2.0, -3.5]);
        assert_eq!(reduce(Reducer::Median, rows), vec![2.0, -3.5]);
    }

    #[test]
    fn reducers_on_five_critics() {
        let rows: &[&[f32]] = &[&[5.0, 1.0, 4.0, 2.0, 100.0], &[-1.0, -1.0, 0.0, 7.0, -9.0]];
        assert_eq!(reduce(Reducer::Min, rows), vec![1.0, -9.0]);
        assert_eq!(reduce(Reducer::Mean, rows), vec![22.4, -0.8]);
        assert_eq!(reduce(Reducer::Median, rows), vec![4.0, -1.0]);
    }

    #[test]
    fn median_of_four_averages_the_middle_pair() {
        let rows: &[&[f32]] = &[&[10.0, 1.0, 3.0, 2.0]];
        assert_eq!(reduce(Reducer::Median, rows), vec![2.5]);
        assert_eq!(reduce(Reducer::Median, &[&[7.0]]), vec![7.0]);
    }

    #[test]
    fn row_reducers_agree_with_the_tensor_reducers_and_give_their_gradients() {
        let rows: &[&[f32]] = &[&[5.0, 1.0, 4.0, 2.0, 100.0], &[-1.0, -3.0, 0.0, 7.0, -9.0]];
        let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        for r in [Reducer::Min, Reducer::Mean, Reducer::Median] {
            let mut out = vec![0.0; 2];
            let mut w = vec![9.0; 10];
            r.reduce_rows(&flat, 5, &mut out, Some(&mut w));
            assert_eq!(out, reduce(r, rows), "{}", r.name());
            let expect: Vec<f32> = match r {
                Reducer::Min => vec![0., 1., 0., 0., 0., 0., 0., 0., 0., 1.],
                Reducer::Mean => vec![0.2; 10],
                Reducer::Median => vec![0., 0., 1., 0., 0., 1., 0., 0., 0., 0.],
            };
            assert_eq!(w, expect, "{}", r.name());
        }
        let mut out = vec![0.0];
        let mut w = vec![0.0; 4];
        Reducer::Median.reduce_rows(&[10.0, 1.0, 3.0, 2.0], 4, &mut out, Some(&mut w));
        assert_eq!((out[0], w), (2.5, vec![0.0, 0.0, 0.5, 0.5]));
    }

    #[test]
    fn median_gradient_reaches_only_the_middle_critic() {
        let q =
            candle_core::Var::from_vec(vec![3.0f32, 9.0, 1.0], (1, 3), &Device::Cpu).expect("var");
        let y = Reducer::Median.reduce(q.as_tensor()).expect("median");
        let grads = y.sum_all().expect("sum").backward().expect("backward");
        let g: Vec<f32> = grads
            .get(q.as_tensor())
            .expect("grad")
            .flatten_all()
            .expect("flat")
            .to_vec1()
            .expect("vec");
        assert_eq!(g, vec![1.0, 0.0, 0.0]);
    }
}
