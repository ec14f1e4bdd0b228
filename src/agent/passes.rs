//! Forward and backward passes of the networks for the fused update ([`super::fused`]).
//! Every network is a [`Trunk`] of ReLU [`Dense`] layers under a head: the scalar head of
//! the critics and V ([`ScalarNet`]) or the actor's Gaussian head ([`ActorNet`]). The
//! parameters are read in place; each layer keeps its output and its gradients in its
//! own [`LayerCache`], reused from update to update.

use super::fused::kernels::{
    add_bias, bias_relu, colsum, ensure_len, head_dot, head_weight_grad, matmul, outer,
    relu_mask_colsum, relu_mask_rows, Mat,
};
use super::fused::pool::join;
use super::fused::storage::View;
use super::nets::{Actor, GaussianHead, Linear, Mlp, LAYER_NORM_EPS, LOG_SQRT_2PI, SQUASH_EPS};
use crate::error::{Error, Result};

type Pool<'p> = Option<&'p rayon::ThreadPool>;

/// A dense layer `z = x W + b` (`W: n_in x n_out`, row-major), read in place.
pub struct Dense<'a> {
    weight: View<'a>,
    bias: View<'a>,
    n_in: usize,
    n_out: usize,
}

/// What one layer keeps of a pass.
#[derive(Default)]
pub struct LayerCache {
    /// Output, `rows x n_out` (after the ReLU in a trunk).
    out: Vec<f32>,
    /// Gradient at the output; the layer's own backward turns it into the gradient at
    /// the pre-activation `z`.
    dz: Vec<f32>,
    /// Weight and bias gradients.
    gw: Vec<f32>,
    gb: Vec<f32>,
    /// With layer normalisation: the normalised pre-activation, `rows x n_out`, and each
    /// row's `1 / sqrt(var + eps)`.
    norm: Vec<f32>,
    inv_std: Vec<f32>,
}

/// `v` resized to exactly `n` elements (contents unspecified; every user overwrites).
fn exact(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.resize(n, 0.0);
    v
}

impl LayerCache {
    /// The weight and bias gradients of the last backward pass.
    pub fn grads(&self) -> (&[f32], &[f32]) {
        (&self.gw, &self.gb)
    }

    /// Backward through the ReLU (and the normalisation before it, with `layer_norm`),
    /// `rows x n`: `dz *= relu'(out)`, then through the normalisation, `gb = colsum(dz)`.
    fn relu_backward(&mut self, rows: usize, n: usize, layer_norm: bool) {
        let gb = exact(&mut self.gb, n);
        let (dz, out) = (&mut self.dz[..rows * n], &self.out[..rows * n]);
        if layer_norm {
            // The bias gradient is taken below the normalisation, so mask only here.
            for (d, &o) in dz.iter_mut().zip(out) {
                if o <= 0.0 {
                    *d = 0.0;
                }
            }
            layer_norm_backward(dz, &self.norm, &self.inv_std, n, 0..rows);
            colsum(dz, gb);
        } else {
            relu_mask_colsum(dz, out, gb);
        }
    }

    /// `out = relu(layer_norm(z))` for the pre-activation `z` (`rows x n`) in `norm`.
    fn layer_norm_relu(&mut self, rows: usize, n: usize) {
        ensure_len(&mut self.inv_std, rows);
        ensure_len(&mut self.out, rows * n);
        let norm = self.norm[..rows * n].chunks_exact_mut(n);
        let out = self.out[..rows * n].chunks_exact_mut(n);
        for ((z, out), inv_std) in norm.zip(out).zip(&mut self.inv_std) {
            let mean = z.iter().sum::<f32>() / n as f32;
            let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n as f32;
            *inv_std = 1.0 / (var + LAYER_NORM_EPS as f32).sqrt();
            for (y, o) in z.iter_mut().zip(out) {
                *y = (*y - mean) * *inv_std;
                *o = y.max(0.0);
            }
        }
    }
}

/// Backward of the normalisation `y = (z - mean z) / sqrt(var z + eps)` on gradient rows
/// `d` (`n` columns each, the gradient at `y` in, at `z` out), whose forward values are
/// rows `cache_rows` of `norm` (`y`) and `inv_std`:
/// `dz = inv_std (dy - mean(dy) - y mean(dy y))`.
fn layer_norm_backward(
    d: &mut [f32],
    norm: &[f32],
    inv_std: &[f32],
    n: usize,
    cache_rows: impl Iterator<Item = usize>,
) {
    for (dy, r) in d.chunks_exact_mut(n).zip(cache_rows) {
        let y = &norm[r * n..(r + 1) * n];
        let mean_dy = dy.iter().sum::<f32>() / n as f32;
        let mean_dy_y = dy.iter().zip(y).map(|(a, b)| a * b).sum::<f32>() / n as f32;
        for (g, y) in dy.iter_mut().zip(y) {
            *g = inv_std[r] * (*g - mean_dy - y * mean_dy_y);
        }
    }
}

impl<'a> Dense<'a> {
    pub fn of(layer: &'a Linear) -> Result<Self> {
        let (n_in, n_out) = (layer.in_dim(), layer.out_dim());
        Ok(Dense {
            weight: View::of_len(layer.weight.as_tensor(), n_in * n_out, "layer weight")?,
            bias: View::of_len(layer.bias.as_tensor(), n_out, "layer bias")?,
            n_in,
            n_out,
        })
    }

    fn w(&self) -> Mat<'_> {
        Mat::new(self.weight.slice(), self.n_in, self.n_out)
    }

    /// `out = x W + b`, or `relu(x W + b)`, on the first `rows` rows of `x`.
    fn forward(&self, x: &[f32], rows: usize, relu: bool, out: &mut Vec<f32>) -> Result<()> {
        ensure_len(out, rows * self.n_out);
        let out = &mut out[..rows * self.n_out];
        matmul(out, Mat::new(x, rows, self.n_in), self.w(), false)?;
        if relu {
            bias_relu(out, self.bias.slice());
        } else {
            add_bias(out, self.bias.slice());
        }
        Ok(())
    }

    /// `gw = x^T dz`, for the gradient `dz` at the pre-activation (`rows x n_out`).
    fn weight_grad(&self, x: &[f32], dz: &[f32], rows: usize, gw: &mut Vec<f32>) -> Result<()> {
        matmul(
            exact(gw, self.n_in * self.n_out),
            Mat::new(x, rows, self.n_in).t(),
            Mat::new(dz, rows, self.n_out),
            false,
        )
    }

    /// `dx = dz W^T` (`dx += dz W^T` with `accumulate`): the gradient at the input.
    fn input_grad(&self, dz: &[f32], rows: usize, dx: &mut Vec<f32>, acc: bool) -> Result<()> {
        ensure_len(dx, rows * self.n_in);
        let dst = &mut dx[..rows * self.n_in];
        matmul(dst, Mat::new(dz, rows, self.n_out), self.w().t(), acc)
    }
}

fn top(caches: &mut [LayerCache]) -> Result<&mut LayerCache> {
    caches.last_mut().ok_or_else(|| Error::InvalidArgument {
        name: "network",
        reason: "a backward pass before its forward pass".into(),
    })
}

/// The ReLU layers under a head, shared by every network.
pub struct Trunk<'a> {
    layers: Vec<Dense<'a>>,
    /// Each layer normalised before its ReLU ([`Mlp::layer_norm`]).
    layer_norm: bool,
}

impl<'a> Trunk<'a> {
    fn of(layers: &'a [Linear], layer_norm: bool) -> Result<Self> {
        if layers.is_empty() {
            return Err(Error::InvalidArgument {
                name: "network",
                reason: "a network needs a hidden layer".into(),
            });
        }
        let layers = layers.iter().map(Dense::of).collect::<Result<Vec<_>>>()?;
        Ok(Trunk { layers, layer_norm })
    }

    fn n_in(&self) -> usize {
        self.layers.first().map_or(0, |l| l.n_in)
    }

    /// Width of the top layer.
    fn width(&self) -> usize {
        self.layers.last().map_or(0, |l| l.n_out)
    }

    /// Forward on the first `rows` rows of `x`; each layer's output in its cache.
    fn forward(&self, x: &[f32], rows: usize, caches: &mut Vec<LayerCache>) -> Result<()> {
        if x.len() < rows * self.n_in() {
            return Err(Error::Shape {
                context: "network input",
                expected: rows * self.n_in(),
                got: x.len(),
            });
        }
        caches.resize_with(self.layers.len(), LayerCache::default);
        for (l, layer) in self.layers.iter().enumerate() {
            let (below, here) = caches.split_at_mut(l);
            let input = below.last().map_or(x, |c| &c.out[..]);
            let cache = &mut here[0];
            if self.layer_norm {
                layer.forward(input, rows, false, &mut cache.norm)?;
                cache.layer_norm_relu(rows, layer.n_out);
            } else {
                layer.forward(input, rows, true, &mut cache.out)?;
            }
        }
        Ok(())
    }

    /// Backward on all `rows` after [`Trunk::forward`] on the same `x`, from the gradient
    /// at the top layer's output (in its cache's `dz`): every layer's weight and bias
    /// gradients. On `pool`, each layer's weight gradient runs beside the gradient it
    /// passes down.
    fn backward(
        &self,
        x: &[f32],
        rows: usize,
        caches: &mut [LayerCache],
        pool: Pool<'_>,
    ) -> Result<()> {
        for (l, layer) in self.layers.iter().enumerate().rev() {
            let (below, here) = caches.split_at_mut(l);
            let here = &mut here[0];
            here.relu_backward(rows, layer.n_out, self.layer_norm);
            let (dz, gw) = (&here.dz[..rows * layer.n_out], &mut here.gw);
            match below.last_mut() {
                None => layer.weight_grad(x, dz, rows, gw)?,
                Some(below) => {
                    let (input, dx) = (&below.out[..], &mut below.dz);
                    let (a, b) = join(
                        pool,
                        || layer.weight_grad(input, dz, rows, gw),
                        || layer.input_grad(dz, rows, dx, false),
                    );
                    a.and(b)?;
                }
            }
        }
        Ok(())
    }

    /// The gradient at input columns `col0..` (into `dx`, `sel.len() x (in - col0)`) on
    /// the rows `sel` only, from the gradient at the top layer's output for those rows
    /// (in its `dz`), after a forward pass on all rows. No parameter gradients.
    fn input_grad_rows(
        &self,
        sel: &[u32],
        col0: usize,
        caches: &mut [LayerCache],
        dx: &mut Vec<f32>,
    ) -> Result<()> {
        let r = sel.len();
        for (l, layer) in self.layers.iter().enumerate().rev() {
            let (below, here) = caches.split_at_mut(l);
            let here = &mut here[0];
            let n = layer.n_out;
            let dz = &mut here.dz[..r * n];
            relu_mask_rows(dz, &here.out, sel, n);
            if self.layer_norm {
                let rows = sel.iter().map(|&s| s as usize);
                layer_norm_backward(dz, &here.norm, &here.inv_std, n, rows);
            }
            match below.last_mut() {
                Some(below) => layer.input_grad(dz, r, &mut below.dz, false)?,
                None => {
                    let width = layer.n_in.saturating_sub(col0);
                    ensure_len(dx, r * width);
                    let w = Mat::new(&layer.weight.slice()[col0 * n..], width, n);
                    matmul(&mut dx[..r * width], Mat::new(dz, r, n), w.t(), false)?;
                }
            }
        }
        Ok(())
    }
}

/// A critic or V: a trunk under the scalar head `q = h w + b`.
pub struct ScalarNet<'a> {
    trunk: Trunk<'a>,
    head: Dense<'a>,
}

/// Buffers of one scalar network (critic or V).
#[derive(Default)]
pub struct ScalarWork {
    trunk: Vec<LayerCache>,
    /// The head's weight and bias gradients.
    head: LayerCache,
    /// Output, `rows`.
    pub out: Vec<f32>,
    /// Gradient of the loss at `out` (weight pass) or, for the input gradient, at the
    /// selected rows' outputs.
    pub dout: Vec<f32>,
    /// Rows that receive gradient in the input pass.
    pub sel: Vec<u32>,
    /// Input gradient of the selected rows, `sel.len() x (in - col0)`.
    pub dx: Vec<f32>,
    /// Loss of the last weight pass (sum of squared errors).
    pub sse: f64,
}

impl ScalarWork {
    /// Weight and bias gradients of every layer, input to output.
    pub fn grads(&self) -> impl Iterator<Item = (&[f32], &[f32])> {
        self.trunk.iter().chain([&self.head]).map(LayerCache::grads)
    }
}

impl<'a> ScalarNet<'a> {
    pub fn of(mlp: &'a Mlp) -> Result<Self> {
        match mlp.layers.split_last() {
            Some((head, trunk)) if head.out_dim() == 1 && !trunk.is_empty() => Ok(ScalarNet {
                trunk: Trunk::of(trunk, mlp.layer_norm())?,
                head: Dense::of(head)?,
            }),
            _ => Err(Error::InvalidArgument {
                name: "network",
                reason: format!(
                    "{} layers: a scalar network needs a hidden layer and one output",
                    mlp.layers.len()
                ),
            }),
        }
    }

    /// Forward on `x` (`rows x in`): the outputs in `w.out`.
    pub fn forward(&self, x: &[f32], rows: usize, w: &mut ScalarWork) -> Result<()> {
        self.trunk.forward(x, rows, &mut w.trunk)?;
        let h = &top(&mut w.trunk)?.out[..rows * self.head.n_in];
        ensure_len(&mut w.out, rows);
        let (weight, bias) = (self.head.weight.slice(), self.head.bias.slice());
        head_dot(h, weight, bias[0], &mut w.out[..rows]);
        Ok(())
    }

    /// Weight gradients (in `w`, see [`ScalarWork::grads`]) after [`ScalarNet::forward`]
    /// on the same `x`, for the gradient `w.dout` at the output (`rows`).
    pub fn backward(
        &self,
        x: &[f32],
        rows: usize,
        w: &mut ScalarWork,
        pool: Pool<'_>,
    ) -> Result<()> {
        if w.dout.len() < rows {
            return Err(Error::Shape {
                context: "output gradient",
                expected: rows,
                got: w.dout.len(),
            });
        }
        let (n, dq) = (self.head.n_in, &w.dout[..rows]);
        let t = top(&mut w.trunk)?;
        head_weight_grad(&t.out[..rows * n], dq, exact(&mut w.head.gw, n));
        colsum(dq, exact(&mut w.head.gb, 1));
        ensure_len(&mut t.dz, rows * n);
        outer(dq, self.head.weight.slice(), &mut t.dz[..rows * n]);
        self.trunk.backward(x, rows, &mut w.trunk, pool)
    }

    /// The gradient of the selected outputs at input columns `col0..`, after
    /// [`ScalarNet::forward`]: rows `w.sel`, upstream `w.dout[..sel.len()]`, result in
    /// `w.dx` (`sel.len() x (in - col0)`). No weight gradients.
    pub fn input_grad(&self, col0: usize, w: &mut ScalarWork) -> Result<()> {
        let r = w.sel.len();
        let width = self.trunk.n_in().saturating_sub(col0);
        ensure_len(&mut w.dx, r * width);
        if r == 0 || width == 0 {
            return Ok(());
        }
        let n = self.head.n_in;
        let t = top(&mut w.trunk)?;
        ensure_len(&mut t.dz, r * n);
        outer(&w.dout[..r], self.head.weight.slice(), &mut t.dz[..r * n]);
        self.trunk
            .input_grad_rows(&w.sel, col0, &mut w.trunk, &mut w.dx)
    }
}

/// The actor: a trunk under the Gaussian head, the tanh-squashed sample on top.
pub struct ActorNet<'a> {
    trunk: Trunk<'a>,
    head: GaussianHead<Dense<'a>>,
    /// Clamp range of the log-std.
    log_std_range: (f32, f32),
}

/// Buffers of the actor: per-layer caches, the sample and its log-probability.
#[derive(Default)]
pub struct ActorWork {
    trunk: Vec<LayerCache>,
    /// The head's layers: outputs are the mean and the clamped log-std, `dz` their
    /// gradients.
    head: GaussianHead<LayerCache>,
    /// 1 where the raw log-std lies inside the clamp range (gradient passes), else 0.
    in_range: Vec<f32>,
    std: Vec<f32>,
    /// The squashed action, `rows x act`.
    pub action: Vec<f32>,
    /// log pi(a|s), `rows`.
    pub logp: Vec<f32>,
}

impl ActorWork {
    /// The pre-squash mean of the last forward pass, `rows x act`.
    pub fn mean(&self) -> &[f32] {
        &self.head.mean.out
    }

    /// Weight and bias gradients of every layer, in the order of [`Actor::layers`].
    pub fn grads(&self) -> impl Iterator<Item = (&[f32], &[f32])> {
        self.trunk
            .iter()
            .chain(self.head.parts())
            .map(LayerCache::grads)
    }
}

/// The gradient at a head layer's pre-activation and its parameter gradients, apart.
fn split(c: &mut LayerCache, n: usize) -> (&[f32], &mut Vec<f32>, &mut Vec<f32>) {
    (&c.dz[..n], &mut c.gw, &mut c.gb)
}

impl<'a> ActorNet<'a> {
    pub fn of(actor: &'a Actor) -> Result<Self> {
        Ok(ActorNet {
            trunk: Trunk::of(&actor.trunk.layers, actor.trunk.layer_norm())?,
            head: actor.head.try_map(Dense::of)?,
            log_std_range: (actor.log_std_min as f32, actor.log_std_max as f32),
        })
    }

    fn act_dim(&self) -> usize {
        self.head.mean.n_out
    }

    /// Reparameterised sample on `obs` (`rows x obs_dim`) with noise `eps`
    /// (`rows x act_dim`): `w.action`, `w.logp`, and what [`ActorNet::backward`] needs.
    pub fn forward(&self, obs: &[f32], rows: usize, eps: &[f32], w: &mut ActorWork) -> Result<()> {
        let a = self.act_dim();
        if eps.len() < rows * a {
            return Err(Error::Shape {
                context: "actor noise",
                expected: rows * a,
                got: eps.len(),
            });
        }
        self.trunk.forward(obs, rows, &mut w.trunk)?;
        let h = &top(&mut w.trunk)?.out;
        let GaussianHead { mean, log_std } = &mut w.head;
        self.head.mean.forward(h, rows, false, &mut mean.out)?;
        self.head
            .log_std
            .forward(h, rows, false, &mut log_std.out)?;
        let n = rows * a;
        for v in [&mut w.in_range, &mut w.std, &mut w.action] {
            ensure_len(v, n);
        }
        ensure_len(&mut w.logp, rows);
        let (mean, log_std) = (&mean.out, &mut log_std.out);
        let (lo, hi) = self.log_std_range;
        let c = -LOG_SQRT_2PI as f32;
        let one_eps = (1.0 + SQUASH_EPS) as f32;
        for r in 0..rows {
            let mut lp = 0.0f32;
            #[allow(clippy::needless_range_loop)]
            for k in r * a..(r + 1) * a {
                let raw = log_std[k];
                w.in_range[k] = if raw >= lo && raw <= hi { 1.0 } else { 0.0 };
                let ls = raw.clamp(lo, hi);
                log_std[k] = ls;
                let std = ls.exp();
                w.std[k] = std;
                let e = eps[k];
                let act = (mean[k] + std * e).tanh();
                w.action[k] = act;
                let gauss = (e * e * -0.5 - ls) + c;
                let squash = (one_eps - act * act).ln();
                lp += gauss - squash;
            }
            w.logp[r] = lp;
        }
        Ok(())
    }

    /// Gradients of `J = mean_r(alpha logp_r) + sum_r <da_r, a_r> + K(mean)` (the caller
    /// folds the critics' part into `da`, `rows x act`, and passes `dmean`, the gradient
    /// of a term `K` of the pre-squash mean, or an empty slice) with respect to every
    /// actor parameter (in `w`, see [`ActorWork::grads`]), after [`ActorNet::forward`] on
    /// the same `obs`, `eps`. `c_logp` is `alpha / rows`. On `pool`, independent products
    /// run side by side.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        obs: &[f32],
        rows: usize,
        eps: &[f32],
        da: &[f32],
        dmean: &[f32],
        c_logp: f32,
        w: &mut ActorWork,
        pool: Pool<'_>,
    ) -> Result<()> {
        let a = self.act_dim();
        let n = rows * a;
        if da.len() < n || eps.len() < n || w.action.len() < n {
            return Err(Error::Shape {
                context: "actor action gradient",
                expected: n,
                got: da.len().min(eps.len()).min(w.action.len()),
            });
        }
        let GaussianHead { mean, log_std } = &mut w.head;
        ensure_len(&mut mean.dz, n);
        ensure_len(&mut log_std.dz, n);
        let one_eps = (1.0 + SQUASH_EPS) as f32;
        for k in 0..n {
            let act = w.action[k];
            let a2 = act * act;
            // d(-ln(1 - a^2 + 1e-6))/da, then through tanh.
            let ga = da[k] + c_logp * (2.0 * act / (one_eps - a2));
            let gu = ga * (1.0 - a2);
            mean.dz[k] = gu + dmean.get(k).copied().unwrap_or(0.0);
            // u = mean + exp(ls) eps, and logp has -ls directly.
            log_std.dz[k] = (gu * w.std[k] * eps[k] - c_logp) * w.in_range[k];
        }
        let ((dmean, gwm, gbm), (dls, gws, gbs)) = (split(mean, n), split(log_std, n));
        let LayerCache { out: h, dz: dh, .. } = top(&mut w.trunk)?;
        let h = &h[..rows * self.trunk.width()];
        // The head's parameter gradients beside the gradient reaching the trunk.
        let params = || -> Result<()> {
            for (layer, dz, gw, gb) in [
                (&self.head.mean, dmean, gwm, gbm),
                (&self.head.log_std, dls, gws, gbs),
            ] {
                layer.weight_grad(h, dz, rows, gw)?;
                colsum(dz, exact(gb, a));
            }
            Ok(())
        };
        let input = || -> Result<()> {
            self.head.mean.input_grad(dmean, rows, dh, false)?;
            self.head.log_std.input_grad(dls, rows, dh, true)
        };
        let (r1, r2) = join(pool, params, input);
        r1.and(r2)?;
        self.trunk.backward(obs, rows, &mut w.trunk, pool)
    }
}
