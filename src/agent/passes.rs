//! Forward and backward passes of the networks for the fused update ([`super::fused`]):
//! scalar ReLU networks (critics, V) and the tanh-Gaussian actor. Each pass reads the
//! parameters through a [`NetView`] and keeps its activations and gradients in a
//! workspace that is reused from update to update.

use super::fused::{
    bias_relu, colsum, ensure_len, head_backward, head_backward_rows, head_dot, join, matmul,
    relu_mask_colsum, relu_mask_rows, Mat, View,
};
use super::nets::{Actor, Linear, Mlp};
use crate::error::{Error, Result};

/// ln(sqrt(2 pi)).
const LOG_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// Read views of the weights and biases of a stack of layers.
pub struct NetView<'a> {
    layers: Vec<(View<'a>, View<'a>)>,
}

impl<'a> NetView<'a> {
    pub fn of_layers(layers: impl IntoIterator<Item = &'a Linear>) -> Result<Self> {
        let layers = layers
            .into_iter()
            .map(|l| {
                Ok((
                    View::of(l.weight.as_tensor())?,
                    View::of(l.bias.as_tensor())?,
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(NetView { layers })
    }

    pub fn of(mlp: &'a Mlp) -> Result<Self> {
        Self::of_layers(&mlp.layers)
    }

    fn w(&self, l: usize) -> &[f32] {
        self.layers[l].0.slice()
    }
    fn b(&self, l: usize) -> &[f32] {
        self.layers[l].1.slice()
    }
}

/// Layer widths `[in, hidden..., out]` of an MLP.
pub fn dims_of(layers: &[Linear]) -> Vec<usize> {
    let mut d: Vec<usize> = layers.first().map(Linear::in_dim).into_iter().collect();
    d.extend(layers.iter().map(Linear::out_dim));
    d
}

fn check_dims(dims: &[usize], x: &[f32], rows: usize) -> Result<()> {
    if dims.len() < 3 || *dims.last().unwrap_or(&0) != 1 {
        return Err(Error::InvalidArgument {
            name: "network",
            reason: format!("{dims:?}: a scalar network needs a hidden layer and one output"),
        });
    }
    if x.len() < rows * dims[0] {
        return Err(Error::Shape {
            context: "network input",
            expected: rows * dims[0],
            got: x.len(),
        });
    }
    Ok(())
}

/// Buffers of one scalar network (critic or V): activations, output, gradients.
#[derive(Default)]
pub struct NetWork {
    /// Hidden activations (after ReLU), one per hidden layer, `rows x width`.
    pub acts: Vec<Vec<f32>>,
    /// Output, `rows`.
    pub out: Vec<f32>,
    /// Backward ping-pong buffers.
    d: [Vec<f32>; 2],
    /// Gradient of the loss with respect to `out` (weight pass) or, for the input
    /// gradient, with respect to the selected rows' outputs.
    pub dout: Vec<f32>,
    /// Weight and bias gradients per layer.
    pub gw: Vec<Vec<f32>>,
    pub gb: Vec<Vec<f32>>,
    /// Rows that receive gradient in the input pass.
    pub sel: Vec<u32>,
    /// Input gradient of the selected rows, `sel.len() x (in - col0)`.
    pub dx: Vec<f32>,
    /// Loss of the last weight pass (sum of squared errors).
    pub sse: f64,
}

/// Forward of a scalar network `dims = [in, hidden..., 1]` on `x` (`rows x in`).
pub fn scalar_forward(
    net: &NetView,
    dims: &[usize],
    x: &[f32],
    rows: usize,
    w: &mut NetWork,
) -> Result<()> {
    check_dims(dims, x, rows)?;
    let nh = dims.len() - 2;
    if w.acts.len() < nh {
        w.acts.resize_with(nh, Vec::new);
    }
    for l in 0..nh {
        let (lo, hi) = w.acts.split_at_mut(l);
        let out = &mut hi[0];
        ensure_len(out, rows * dims[l + 1]);
        let out = &mut out[..rows * dims[l + 1]];
        let input = if l == 0 {
            &x[..rows * dims[0]]
        } else {
            &lo[l - 1][..rows * dims[l]]
        };
        matmul(
            out,
            Mat::new(input, rows, dims[l]),
            Mat::new(net.w(l), dims[l], dims[l + 1]),
            false,
        )?;
        bias_relu(out, net.b(l));
    }
    ensure_len(&mut w.out, rows);
    head_dot(
        &w.acts[nh - 1][..rows * dims[nh]],
        net.w(nh),
        net.b(nh)[0],
        &mut w.out[..rows],
    );
    Ok(())
}

/// Weight gradients of a scalar network after [`scalar_forward`] on the same `x`, for
/// the upstream gradient `w.dout` (`rows`). Fills `w.gw`, `w.gb`. On `pool`, the weight
/// gradient and the input gradient of each layer are computed side by side.
pub fn scalar_backward(
    net: &NetView,
    dims: &[usize],
    x: &[f32],
    rows: usize,
    w: &mut NetWork,
    pool: Option<&rayon::ThreadPool>,
) -> Result<()> {
    check_dims(dims, x, rows)?;
    let nl = dims.len() - 1;
    let nh = nl - 1;
    let widest = dims[1..nl].iter().copied().max().unwrap_or(0);
    w.gw.resize_with(nl, Vec::new);
    w.gb.resize_with(nl, Vec::new);
    for l in 0..nl {
        ensure_len(&mut w.gw[l], dims[l] * dims[l + 1]);
        ensure_len(&mut w.gb[l], dims[l + 1]);
    }
    let [d0, d1] = &mut w.d;
    ensure_len(d0, rows * widest);
    ensure_len(d1, rows * widest);
    let (mut cur, mut nxt) = (d0, d1);
    let dq = &w.dout[..rows];
    let top = dims[nh];
    head_backward(
        &w.acts[nh - 1][..rows * top],
        net.w(nh),
        dq,
        &mut cur[..rows * top],
        &mut w.gw[nh][..top],
        &mut w.gb[nh - 1][..top],
    );
    let mut s = 0.0f32;
    for &g in dq {
        s += g;
    }
    w.gb[nh][0] = s;
    for l in (0..nh).rev() {
        let input = if l == 0 {
            &x[..rows * dims[0]]
        } else {
            &w.acts[l - 1][..rows * dims[l]]
        };
        let gb_below = if l > 0 {
            Some(&mut w.gb[l - 1][..dims[l]])
        } else {
            None
        };
        layer_backward(
            pool,
            dims[l],
            dims[l + 1],
            rows,
            input,
            net.w(l),
            &cur[..rows * dims[l + 1]],
            &mut w.gw[l][..dims[l] * dims[l + 1]],
            gb_below.map(|gb| (&mut nxt[..rows * dims[l]], gb)),
        )?;
        std::mem::swap(&mut cur, &mut nxt);
    }
    Ok(())
}

/// One layer of a backward pass: `gw = input^T dz` and, with `below = (dh, gb)`,
/// `dh = (dz W^T) * relu'(input)` and `gb = colsum(dh)` (the gradients of the layer
/// underneath, whose output is `input`). The two products run side by side on `pool`.
#[allow(clippy::too_many_arguments)]
fn layer_backward(
    pool: Option<&rayon::ThreadPool>,
    n_in: usize,
    n_out: usize,
    rows: usize,
    input: &[f32],
    weight: &[f32],
    dz: &[f32],
    gw: &mut [f32],
    below: Option<(&mut [f32], &mut [f32])>,
) -> Result<()> {
    let mut weight_grad = move || {
        matmul(
            gw,
            Mat::new(input, rows, n_in).t(),
            Mat::new(dz, rows, n_out),
            false,
        )
    };
    match below {
        None => weight_grad(),
        Some((dh, gb)) => {
            let input_grad = move || -> Result<()> {
                matmul(
                    dh,
                    Mat::new(dz, rows, n_out),
                    Mat::new(weight, n_in, n_out).t(),
                    false,
                )?;
                relu_mask_colsum(dh, input, gb);
                Ok(())
            };
            let (a, b) = join(pool, weight_grad, input_grad);
            a.and(b)
        }
    }
}

/// Gradient of the selected outputs with respect to input columns `col0..in`, after
/// [`scalar_forward`]: rows `w.sel`, upstream `w.dout[..sel.len()]`, result in `w.dx`
/// (`sel.len() x (in - col0)`). No weight gradients.
pub fn scalar_input_grad(
    net: &NetView,
    dims: &[usize],
    col0: usize,
    w: &mut NetWork,
) -> Result<()> {
    let nl = dims.len() - 1;
    let nh = nl - 1;
    let r = w.sel.len();
    let width = dims[0].saturating_sub(col0);
    ensure_len(&mut w.dx, r * width);
    if r == 0 || width == 0 {
        return Ok(());
    }
    let widest = dims[1..nl].iter().copied().max().unwrap_or(0);
    let [d0, d1] = &mut w.d;
    ensure_len(d0, r * widest);
    ensure_len(d1, r * widest);
    let (mut cur, mut nxt) = (d0, d1);
    let top = dims[nh];
    head_backward_rows(
        &w.acts[nh - 1],
        net.w(nh),
        &w.dout[..r],
        &w.sel,
        &mut cur[..r * top],
    );
    for l in (1..nh).rev() {
        let (n_in, n_out) = (dims[l], dims[l + 1]);
        let dh = &mut nxt[..r * n_in];
        matmul(
            dh,
            Mat::new(&cur[..r * n_out], r, n_out),
            Mat::new(net.w(l), n_in, n_out).t(),
            false,
        )?;
        relu_mask_rows(dh, &w.acts[l - 1], &w.sel, n_in);
        std::mem::swap(&mut cur, &mut nxt);
    }
    let h1 = dims[1];
    let w0 = net.w(0);
    matmul(
        &mut w.dx[..r * width],
        Mat::new(&cur[..r * h1], r, h1),
        Mat::new(&w0[col0 * h1..], width, h1).t(),
        false,
    )?;
    Ok(())
}

/// Buffers of the actor: activations, the sample and its log-probability, gradients.
#[derive(Default)]
pub struct ActorWork {
    pub acts: Vec<Vec<f32>>,
    mean: Vec<f32>,
    /// Clamped log-std.
    log_std: Vec<f32>,
    /// 1 where the raw log-std lies inside the clamp range (gradient passes), else 0.
    in_range: Vec<f32>,
    std: Vec<f32>,
    /// The squashed action, `rows x act`.
    pub action: Vec<f32>,
    /// log pi(a|s), `rows`.
    pub logp: Vec<f32>,
    d: [Vec<f32>; 2],
    dmean: Vec<f32>,
    dls: Vec<f32>,
    /// Gradients: trunk layers, then the mean head, then the log-std head.
    pub gw: Vec<Vec<f32>>,
    pub gb: Vec<Vec<f32>>,
}

/// The actor's layers in gradient order: trunk, mean head, log-std head.
pub fn actor_layers(actor: &Actor) -> Vec<&Linear> {
    let mut v: Vec<&Linear> = actor.trunk.layers.iter().collect();
    v.push(&actor.mean);
    v.push(&actor.log_std);
    v
}

/// Reparameterised sample of the actor on `obs` (`rows x obs_dim`) with noise `eps`
/// (`rows x act_dim`); keeps what [`actor_backward`] needs.
pub fn actor_forward(
    actor: &Actor,
    obs: &[f32],
    rows: usize,
    eps: &[f32],
    w: &mut ActorWork,
) -> Result<()> {
    let net = NetView::of_layers(actor_layers(actor))?;
    let dims = dims_of(&actor.trunk.layers);
    let nh = dims.len() - 1;
    let a = actor.act_dim();
    if nh == 0 || obs.len() < rows * dims[0] || eps.len() < rows * a {
        return Err(Error::Shape {
            context: "actor pass input",
            expected: rows * dims.first().copied().unwrap_or(0),
            got: obs.len(),
        });
    }
    if w.acts.len() < nh {
        w.acts.resize_with(nh, Vec::new);
    }
    for l in 0..nh {
        let (lo, hi) = w.acts.split_at_mut(l);
        let out = &mut hi[0];
        ensure_len(out, rows * dims[l + 1]);
        let out = &mut out[..rows * dims[l + 1]];
        let input = if l == 0 {
            &obs[..rows * dims[0]]
        } else {
            &lo[l - 1][..rows * dims[l]]
        };
        matmul(
            out,
            Mat::new(input, rows, dims[l]),
            Mat::new(net.w(l), dims[l], dims[l + 1]),
            false,
        )?;
        bias_relu(out, net.b(l));
    }
    let top = dims[nh];
    let h = &w.acts[nh - 1][..rows * top];
    let n = rows * a;
    for v in [
        &mut w.mean,
        &mut w.log_std,
        &mut w.in_range,
        &mut w.std,
        &mut w.action,
    ] {
        ensure_len(v, n);
    }
    ensure_len(&mut w.logp, rows);
    matmul(
        &mut w.mean[..n],
        Mat::new(h, rows, top),
        Mat::new(net.w(nh), top, a),
        false,
    )?;
    super::fused::add_bias(&mut w.mean[..n], net.b(nh));
    matmul(
        &mut w.log_std[..n],
        Mat::new(h, rows, top),
        Mat::new(net.w(nh + 1), top, a),
        false,
    )?;
    super::fused::add_bias(&mut w.log_std[..n], net.b(nh + 1));
    let (lo, hi) = (actor.log_std_min as f32, actor.log_std_max as f32);
    let c = -LOG_SQRT_2PI as f32;
    let one_eps = (1.0 + 1e-6) as f32;
    for r in 0..rows {
        let mut lp = 0.0f32;
        #[allow(clippy::needless_range_loop)]
        for k in r * a..(r + 1) * a {
            let raw = w.log_std[k];
            w.in_range[k] = if raw >= lo && raw <= hi { 1.0 } else { 0.0 };
            let ls = raw.clamp(lo, hi);
            w.log_std[k] = ls;
            let std = ls.exp();
            w.std[k] = std;
            let e = eps[k];
            let act = (w.mean[k] + std * e).tanh();
            w.action[k] = act;
            let gauss = (e * e * -0.5 - ls) + c;
            let squash = (one_eps - act * act).ln();
            lp += gauss - squash;
        }
        w.logp[r] = lp;
    }
    Ok(())
}

/// Gradients of `J = mean_r(alpha logp_r) + sum_r <da_r, a_r>` (the caller folds the
/// critics' part into `da`, `rows x act`) with respect to every actor parameter, after
/// [`actor_forward`] on the same `obs`, `eps`. `c_logp` is `alpha / rows`. On `pool`,
/// independent products run side by side.
#[allow(clippy::too_many_arguments)]
pub fn actor_backward(
    actor: &Actor,
    obs: &[f32],
    rows: usize,
    eps: &[f32],
    da: &[f32],
    c_logp: f32,
    w: &mut ActorWork,
    pool: Option<&rayon::ThreadPool>,
) -> Result<()> {
    let net = NetView::of_layers(actor_layers(actor))?;
    let dims = dims_of(&actor.trunk.layers);
    let nh = dims.len() - 1;
    let a = actor.act_dim();
    let n = rows * a;
    if da.len() < n {
        return Err(Error::Shape {
            context: "actor action gradient",
            expected: n,
            got: da.len(),
        });
    }
    ensure_len(&mut w.dmean, n);
    ensure_len(&mut w.dls, n);
    let one_eps = (1.0 + 1e-6) as f32;
    for k in 0..n {
        let act = w.action[k];
        let a2 = act * act;
        // d(-ln(1 - a^2 + 1e-6))/da, then through tanh.
        let ga = da[k] + c_logp * (2.0 * act / (one_eps - a2));
        let gu = ga * (1.0 - a2);
        w.dmean[k] = gu;
        // u = mean + exp(ls) eps, and logp has -ls directly.
        w.dls[k] = (gu * w.std[k] * eps[k] - c_logp) * w.in_range[k];
    }
    let nl = nh + 2;
    w.gw.resize_with(nl, Vec::new);
    w.gb.resize_with(nl, Vec::new);
    for l in 0..nh {
        ensure_len(&mut w.gw[l], dims[l] * dims[l + 1]);
        ensure_len(&mut w.gb[l], dims[l + 1]);
    }
    let top = dims[nh];
    for l in [nh, nh + 1] {
        ensure_len(&mut w.gw[l], top * a);
        ensure_len(&mut w.gb[l], a);
    }
    let widest = dims[1..].iter().copied().max().unwrap_or(0);
    let [d0, d1] = &mut w.d;
    ensure_len(d0, rows * widest);
    ensure_len(d1, rows * widest);
    let (mut cur, mut nxt) = (d0, d1);
    let h = &w.acts[nh - 1][..rows * top];
    let (dmean, dls) = (&w.dmean[..n], &w.dls[..n]);
    let (wm, ws) = (net.w(nh), net.w(nh + 1));
    {
        // Head weight gradients beside the gradient reaching the trunk.
        let (gw_trunk, gw_heads) = w.gw.split_at_mut(nh);
        let (gb_trunk, gb_heads) = w.gb.split_at_mut(nh);
        let (gwm, gws) = gw_heads.split_at_mut(1);
        let (gbm, gbs) = gb_heads.split_at_mut(1);
        let _ = gw_trunk;
        let heads = || -> Result<()> {
            for (gw, gb, g) in [
                (&mut gwm[0], &mut gbm[0], dmean),
                (&mut gws[0], &mut gbs[0], dls),
            ] {
                matmul(
                    &mut gw[..top * a],
                    Mat::new(h, rows, top).t(),
                    Mat::new(g, rows, a),
                    false,
                )?;
                colsum(g, &mut gb[..a]);
            }
            Ok(())
        };
        let dh = &mut cur[..rows * top];
        let gb_top = &mut gb_trunk[nh - 1][..top];
        let trunk = || -> Result<()> {
            matmul(
                dh,
                Mat::new(dmean, rows, a),
                Mat::new(wm, top, a).t(),
                false,
            )?;
            matmul(dh, Mat::new(dls, rows, a), Mat::new(ws, top, a).t(), true)?;
            relu_mask_colsum(dh, h, gb_top);
            Ok(())
        };
        let (r1, r2) = join(pool, heads, trunk);
        r1?;
        r2?;
    }
    for l in (0..nh).rev() {
        let input = if l == 0 {
            &obs[..rows * dims[0]]
        } else {
            &w.acts[l - 1][..rows * dims[l]]
        };
        let gb_below = if l > 0 {
            Some(&mut w.gb[l - 1][..dims[l]])
        } else {
            None
        };
        layer_backward(
            pool,
            dims[l],
            dims[l + 1],
            rows,
            input,
            net.w(l),
            &cur[..rows * dims[l + 1]],
            &mut w.gw[l][..dims[l] * dims[l + 1]],
            gb_below.map(|gb| (&mut nxt[..rows * dims[l]], gb)),
        )?;
        std::mem::swap(&mut cur, &mut nxt);
    }
    Ok(())
}
