//! The networks: plain structs with `forward`. Every weight is registered in a
//! [`VarMap`] through `VarBuilder::pp`, so its name (`critic.3.l1.weight`) is its
//! safetensors key. Initialisation draws from a ChaCha8 stream named after the weight,
//! so it is reproducible and independent of construction order.

use crate::error::{Error, Result};
use crate::seed;
use candle_core::{DType, Tensor, Var};
use candle_nn::{Init, VarBuilder, VarMap};
use rand::Rng as _;

/// Whether a forward pass records gradients for the layer's weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grad {
    /// Weights are variables of the graph (they will be trained from this pass).
    Track,
    /// Weights enter as constants (target networks, the critics inside the actor loss,
    /// acting): no gradient is accumulated for them.
    Frozen,
}

/// Fetch the variable that `vb.get` just registered in `vm`.
fn var_of(vm: &VarMap, name: &str) -> Result<Var> {
    let data = vm
        .data()
        .lock()
        .map_err(|_| Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into())))?;
    data.get(name).cloned().ok_or_else(|| {
        Error::Tensor(candle_core::Error::Msg(format!(
            "variable {name} missing after creation"
        )))
    })
}

/// A fully connected layer `y = x W + b`, `W: [in, out]` (row-major x, no transpose).
#[derive(Clone, Debug)]
pub struct Linear {
    pub weight: Var,
    pub bias: Var,
}

impl Linear {
    /// Create `in_dim -> out_dim` under `vb`'s prefix, initialised like PyTorch's
    /// default (uniform in +-1/sqrt(in_dim) for weight and bias) from `init_seed`.
    pub fn new(
        vm: &VarMap,
        vb: &VarBuilder,
        in_dim: usize,
        out_dim: usize,
        init_seed: u64,
    ) -> Result<Self> {
        let bound = 1.0 / (in_dim as f32).sqrt();
        let make = |name: &str, shape: (usize, usize)| -> Result<Var> {
            vb.get_with_hints(shape, name, Init::Const(0.0))?;
            let full = format!("{}.{name}", vb.prefix());
            let var = var_of(vm, &full)?;
            let mut rng = seed::rng(init_seed, &full, 0);
            let values: Vec<f32> = (0..shape.0 * shape.1)
                .map(|_| rng.random_range(-bound..bound))
                .collect();
            var.set(&Tensor::from_vec(values, shape, vb.device())?)?;
            Ok(var)
        };
        let weight = make("weight", (in_dim, out_dim))?;
        let bias = make("bias", (1, out_dim))?;
        Ok(Linear { weight, bias })
    }

    pub fn forward(&self, x: &Tensor, grad: Grad) -> Result<Tensor> {
        let (w, b) = match grad {
            Grad::Track => (
                self.weight.as_tensor().clone(),
                self.bias.as_tensor().clone(),
            ),
            Grad::Frozen => (
                self.weight.as_detached_tensor(),
                self.bias.as_detached_tensor(),
            ),
        };
        Ok(x.matmul(&w)?.broadcast_add(&b)?)
    }

    pub fn in_dim(&self) -> usize {
        self.weight.dims()[0]
    }
    pub fn out_dim(&self) -> usize {
        self.weight.dims()[1]
    }
}

/// Added to the variance inside layer normalisation's square root.
pub const LAYER_NORM_EPS: f64 = 1e-5;

/// A ReLU multilayer perceptron; `relu_last` adds a ReLU after the last layer too. With
/// `layer_norm`, every layer that a ReLU follows is normalised first, per row and
/// without gain or bias: `relu((z - mean z) / sqrt(var z + eps))`.
#[derive(Clone, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    relu_last: bool,
    layer_norm: bool,
}

impl Mlp {
    /// Layers `dims[0] -> dims[1] -> ...`, named `l0`, `l1`, ... under `vb`.
    pub fn new(
        vm: &VarMap,
        vb: &VarBuilder,
        dims: &[usize],
        relu_last: bool,
        init_seed: u64,
    ) -> Result<Self> {
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(i, w)| Linear::new(vm, &vb.pp(format!("l{i}")), w[0], w[1], init_seed))
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp {
            layers,
            relu_last,
            layer_norm: false,
        })
    }

    /// The same network with layer normalisation before each ReLU (`on`) or without.
    pub fn with_layer_norm(self, on: bool) -> Self {
        Mlp {
            layer_norm: on,
            ..self
        }
    }

    /// Whether each ReLU layer is normalised first.
    pub fn layer_norm(&self) -> bool {
        self.layer_norm
    }

    pub fn forward(&self, x: &Tensor, grad: Grad) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(&h, grad)?;
            if i < last || self.relu_last {
                if self.layer_norm {
                    h = layer_norm(&h)?;
                }
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}

/// Each row of `h` (`[batch, n]`) at zero mean and unit variance (population variance,
/// [`LAYER_NORM_EPS`] added).
fn layer_norm(h: &Tensor) -> Result<Tensor> {
    let centred = h.broadcast_sub(&h.mean_keepdim(1)?)?;
    let var = centred.sqr()?.mean_keepdim(1)?;
    Ok(centred.broadcast_div(&var.affine(1.0, LAYER_NORM_EPS)?.sqrt()?)?)
}

/// ln(sqrt(2 pi)).
pub(crate) const LOG_SQRT_2PI: f64 = 0.918_938_533_204_672_7;
/// Added inside the log of the tanh correction, `ln(1 - a^2 + SQUASH_EPS)` (as SB3).
pub(crate) const SQUASH_EPS: f64 = 1e-6;

/// The actor's head, one `T` per output: the mean and the log-std of the pre-squash
/// Gaussian. Its layers, their read views and the fused passes' buffers all have this
/// type, so the head's layout is defined here only.
#[derive(Clone, Debug, Default)]
pub struct GaussianHead<T> {
    pub mean: T,
    pub log_std: T,
}

impl<T> GaussianHead<T> {
    /// Both parts, mean first: the order of the head's layers after the trunk, for
    /// gradients and optimiser slots alike.
    pub fn parts(&self) -> [&T; 2] {
        [&self.mean, &self.log_std]
    }

    /// Both parts through `f`.
    pub fn try_map<'s, U>(
        &'s self,
        mut f: impl FnMut(&'s T) -> Result<U>,
    ) -> Result<GaussianHead<U>> {
        Ok(GaussianHead {
            mean: f(&self.mean)?,
            log_std: f(&self.log_std)?,
        })
    }
}

/// Tanh-squashed diagonal Gaussian policy.
#[derive(Clone, Debug)]
pub struct Actor {
    pub(crate) trunk: Mlp,
    pub(crate) head: GaussianHead<Linear>,
    pub(crate) log_std_min: f64,
    pub(crate) log_std_max: f64,
}

impl Actor {
    /// Names: `{prefix}.trunk.l*`, `{prefix}.mean`, `{prefix}.log_std`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        vm: &VarMap,
        vb: &VarBuilder,
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        log_std_range: (f64, f64),
        init_seed: u64,
    ) -> Result<Self> {
        let mut dims = vec![obs_dim];
        dims.extend_from_slice(hidden);
        let last = *dims.last().unwrap_or(&obs_dim);
        Ok(Actor {
            trunk: Mlp::new(vm, &vb.pp("trunk"), &dims, true, init_seed)?,
            head: GaussianHead {
                mean: Linear::new(vm, &vb.pp("mean"), last, act_dim, init_seed)?,
                log_std: Linear::new(vm, &vb.pp("log_std"), last, act_dim, init_seed)?,
            },
            log_std_min: log_std_range.0,
            log_std_max: log_std_range.1,
        })
    }

    pub fn obs_dim(&self) -> usize {
        self.trunk.layers.first().map_or(0, Linear::in_dim)
    }
    pub fn act_dim(&self) -> usize {
        self.head.mean.out_dim()
    }

    /// Every layer: the trunk's, then the head's ([`GaussianHead::parts`]).
    pub fn layers(&self) -> impl Iterator<Item = &Linear> {
        self.trunk.layers.iter().chain(self.head.parts())
    }

    /// Mean and clamped log-std of the pre-squash Gaussian, `[batch, act_dim]` each.
    pub fn forward(&self, obs: &Tensor, grad: Grad) -> Result<(Tensor, Tensor)> {
        let h = self.trunk.forward(obs, grad)?;
        let mean = self.head.mean.forward(&h, grad)?;
        let log_std = self
            .head
            .log_std
            .forward(&h, grad)?
            .clamp(self.log_std_min as f32, self.log_std_max as f32)?;
        Ok((mean, log_std))
    }

    /// A reparameterised sample `tanh(mean + std * eps)` and its log-probability
    /// `[batch, 1]` (Gaussian density of the pre-squash value, corrected for tanh as SB3
    /// does, with [`SQUASH_EPS`] inside the log).
    pub fn sample(&self, obs: &Tensor, eps: &Tensor, grad: Grad) -> Result<(Tensor, Tensor)> {
        let (mean, log_std) = self.forward(obs, grad)?;
        let u = (&mean + (log_std.exp()? * eps)?)?;
        let action = u.tanh()?;
        // (u - mean) / std == eps exactly, also for the gradient.
        let gauss = ((eps.sqr()? * -0.5)? - &log_std)?.affine(1.0, -LOG_SQRT_2PI)?;
        let squash = (action.sqr()?.affine(-1.0, 1.0 + SQUASH_EPS)?).log()?;
        let logp = (gauss - squash)?.sum_keepdim(1)?;
        Ok((action, logp))
    }

    /// The deterministic action `tanh(mean)`.
    pub fn deterministic(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.forward(obs, Grad::Frozen)?.0.tanh()?)
    }
}

/// An ensemble of Q networks `Q_i(s, a)`, named `{prefix}.{i}.l*`.
#[derive(Clone, Debug)]
pub struct Critics {
    pub nets: Vec<Mlp>,
}

impl Critics {
    pub fn new(
        vm: &VarMap,
        vb: &VarBuilder,
        n: usize,
        in_dim: usize,
        hidden: &[usize],
        layer_norm: bool,
        init_seed: u64,
    ) -> Result<Self> {
        let mut dims = vec![in_dim];
        dims.extend_from_slice(hidden);
        dims.push(1);
        let nets = (0..n)
            .map(|i| {
                Mlp::new(vm, &vb.pp(i.to_string()), &dims, false, init_seed)
                    .map(|m| m.with_layer_norm(layer_norm))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Critics { nets })
    }

    pub fn len(&self) -> usize {
        self.nets.len()
    }
    pub fn is_empty(&self) -> bool {
        self.nets.is_empty()
    }

    /// Q values of every critic for `sa = [obs, action]`: `[batch, n]`.
    pub fn forward(&self, sa: &Tensor, grad: Grad) -> Result<Tensor> {
        let qs = self
            .nets
            .iter()
            .map(|net| net.forward(sa, grad))
            .collect::<Result<Vec<_>>>()?;
        Ok(Tensor::cat(&qs, 1)?)
    }
}

/// Every variable of `vm` whose name starts with `prefix` followed by a dot, sorted by name.
pub fn vars_under(vm: &VarMap, prefix: &str) -> Result<Vec<(String, Var)>> {
    let data = vm
        .data()
        .lock()
        .map_err(|_| Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into())))?;
    let dotted = format!("{prefix}.");
    let mut out: Vec<(String, Var)> = data
        .iter()
        .filter(|(k, _)| k.starts_with(&dotted))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// Copy every variable under `from` into the variable of the same suffix under `to`.
pub fn copy_vars(vm: &VarMap, from: &str, to: &str) -> Result<()> {
    let src = vars_under(vm, from)?;
    let dst = vars_under(vm, to)?;
    if src.len() != dst.len() {
        return Err(Error::Shape {
            context: "copy_vars variable count",
            expected: src.len(),
            got: dst.len(),
        });
    }
    for ((_, s), (_, d)) in src.iter().zip(&dst) {
        d.set(s.as_tensor())?;
    }
    Ok(())
}

/// A VarBuilder writing into `vm`, f32 on the agent device.
pub fn builder(vm: &VarMap) -> VarBuilder<'static> {
    VarBuilder::from_varmap(vm, DType::F32, &super::device())
}

// Deep copies: a `Var` clone shares its storage, which the fused update overwrites in
// place; a policy evaluated on another thread while training goes on needs its own.

impl Linear {
    /// A copy with its own storage.
    pub fn deep_copy(&self) -> Result<Self> {
        Ok(Linear {
            weight: Var::from_tensor(&self.weight.as_tensor().copy()?)?,
            bias: Var::from_tensor(&self.bias.as_tensor().copy()?)?,
        })
    }
}

impl Mlp {
    /// A copy with its own storage.
    pub fn deep_copy(&self) -> Result<Self> {
        Ok(Mlp {
            layers: self
                .layers
                .iter()
                .map(Linear::deep_copy)
                .collect::<Result<Vec<_>>>()?,
            relu_last: self.relu_last,
            layer_norm: self.layer_norm,
        })
    }
}

impl Actor {
    /// A copy with its own storage, unaffected by later updates of this one.
    pub fn deep_copy(&self) -> Result<Self> {
        Ok(Actor {
            trunk: self.trunk.deep_copy()?,
            head: self.head.try_map(Linear::deep_copy)?,
            log_std_min: self.log_std_min,
            log_std_max: self.log_std_max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn mlp(layer_norm: bool) -> (VarMap, Mlp) {
        let vm = VarMap::new();
        let net = Mlp::new(&vm, &builder(&vm).pp("q"), &[5, 16, 12, 1], false, 7)
            .expect("mlp")
            .with_layer_norm(layer_norm);
        (vm, net)
    }

    fn input() -> Tensor {
        let x: Vec<f32> = (0..20)
            .map(|i| ((i * 37 % 11) as f32 - 5.0) / 3.0)
            .collect();
        Tensor::from_vec(x, (4, 5), &Device::Cpu).expect("x")
    }

    fn out(net: &Mlp) -> Vec<f32> {
        let y = net.forward(&input(), Grad::Frozen).expect("forward");
        y.flatten_all().expect("flat").to_vec1().expect("vec")
    }

    /// Multiply the first layer's weight and bias by `c`.
    fn scale_first_layer(net: &Mlp, c: f64) {
        let l = &net.layers[0];
        for v in [&l.weight, &l.bias] {
            v.set(&v.as_tensor().affine(c, 0.0).expect("scale"))
                .expect("set");
        }
    }

    #[test]
    fn a_layer_normalised_network_ignores_the_scale_of_a_layer_below() {
        // Normalisation divides out a positive scale of the pre-activation; without it
        // the ReLU network is positively homogeneous only layer by layer, so its output
        // moves with the scale (the bias of the next layer does not scale).
        let (_vm, normed) = mlp(true);
        let before = out(&normed);
        scale_first_layer(&normed, 7.5);
        let after = out(&normed);
        for (a, b) in before.iter().zip(&after) {
            assert!((a - b).abs() < 1e-3 * (1.0 + b.abs()), "{a} vs {b}");
        }
        let (_vm, plain) = mlp(false);
        let before = out(&plain);
        scale_first_layer(&plain, 7.5);
        let moved = before
            .iter()
            .zip(out(&plain))
            .any(|(a, b)| (a - b).abs() > 1e-2);
        assert!(moved, "the plain network should change with the scale");
    }

    #[test]
    fn layer_norm_survives_a_deep_copy() {
        let (_vm, net) = mlp(true);
        let copy = net.deep_copy().expect("copy");
        assert!(copy.layer_norm());
        assert_eq!(out(&net), out(&copy));
    }
}
