//! Adam (no weight decay) whose moments live in plain vectors, so a checkpoint can save
//! and restore them exactly; the parameter is updated in place (one fused, vectorised
//! loop per tensor, no temporaries). Also the polyak update of target networks.

use super::fused::kernels::multiversion;
use super::fused::storage::{f32_slice, f32_slice_mut, write, View};
use super::nets::Linear;
use crate::error::{Error, Result};
use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, InplaceOp2, Layout, Tensor, Var};
use rayon::prelude::*;

/// Adam hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamParams {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

/// Adam over one group of named variables.
pub struct Adam {
    hp: AdamParams,
    params: Vec<(String, Var)>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    step: u64,
}

/// Where each layer's weight and bias sit in an optimiser group ([`Adam::params`]), in
/// the order the layers were given to [`Adam::slots_of`].
#[derive(Clone, Debug, Default)]
pub struct LayerSlots(Vec<(usize, usize)>);

/// Plain gradients for one [`Adam::step_with`], in the order of the group's parameters;
/// a parameter without one is left alone.
pub struct GroupGrads<'a>(Vec<Option<&'a [f32]>>);

impl<'a> GroupGrads<'a> {
    /// Place the `(weight, bias)` gradients of the layers at `slots`, in their order.
    pub fn put(
        &mut self,
        slots: &LayerSlots,
        grads: impl IntoIterator<Item = (&'a [f32], &'a [f32])>,
    ) -> Result<()> {
        let mut placed = 0;
        for (&(wi, bi), (gw, gb)) in slots.0.iter().zip(grads) {
            for (i, g) in [(wi, gw), (bi, gb)] {
                let len = self.0.len();
                let slot = self.0.get_mut(i).ok_or(Error::Shape {
                    context: "gradient slot",
                    expected: len,
                    got: i,
                })?;
                *slot = Some(g);
            }
            placed += 1;
        }
        if placed != slots.0.len() {
            return Err(Error::Shape {
                context: "layer gradients",
                expected: slots.0.len(),
                got: placed,
            });
        }
        Ok(())
    }
}

/// The constants of one Adam step.
#[derive(Clone, Copy)]
struct AdamConsts {
    beta1: f32,
    beta2: f32,
    step_size: f32,
    /// sqrt(1 - beta2^t): the bias correction of v, applied to its square root.
    sqrt_bc2: f32,
    eps: f32,
}

multiversion! {
    fn adam_kernel(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamConsts) {
        let (b1, b2) = (k.beta1, k.beta2);
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= k.step_size * *m / (v.sqrt() / k.sqrt_bc2 + k.eps);
        }
    }
}

/// Apply one step to `var` with gradient `g`.
fn adam_one(var: &Var, g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamConsts) -> Result<()> {
    if g.len() != m.len() || m.len() != v.len() || var.elem_count() != g.len() {
        return Err(Error::Shape {
            context: "adam gradient",
            expected: var.elem_count(),
            got: g.len(),
        });
    }
    write(var.as_tensor(), |p| {
        adam_kernel(p, g, m, v, k);
        Ok(())
    })
}

impl Adam {
    pub fn new(params: Vec<(String, Var)>, hp: AdamParams) -> Self {
        let m = params
            .iter()
            .map(|(_, v)| vec![0.0; v.elem_count()])
            .collect();
        let v = params
            .iter()
            .map(|(_, v)| vec![0.0; v.elem_count()])
            .collect();
        Adam {
            hp,
            params,
            m,
            v,
            step: 0,
        }
    }

    /// Steps taken so far.
    /// Whether every first and second moment is finite.
    pub fn moments_finite(&self) -> bool {
        self.m
            .iter()
            .chain(&self.v)
            .all(|x| x.iter().all(|v| v.is_finite()))
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The named variables of the group.
    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    /// Index of `var` in [`Adam::params`].
    pub fn index_of(&self, var: &Var) -> Option<usize> {
        let id = var.as_tensor().id();
        self.params
            .iter()
            .position(|(_, v)| v.as_tensor().id() == id)
    }

    /// The slots of `layers` (each one's weight and bias) in this group.
    pub fn slots_of<'l>(&self, layers: impl IntoIterator<Item = &'l Linear>) -> Result<LayerSlots> {
        let find = |v: &Var| {
            self.index_of(v).ok_or_else(|| Error::InvalidArgument {
                name: "optimiser",
                reason: "a network variable is missing from its optimiser group".into(),
            })
        };
        layers
            .into_iter()
            .map(|l| Ok((find(&l.weight)?, find(&l.bias)?)))
            .collect::<Result<_>>()
            .map(LayerSlots)
    }

    /// No gradients yet for this group, to be filled with [`GroupGrads::put`].
    pub fn grads<'a>(&self) -> GroupGrads<'a> {
        GroupGrads(vec![None; self.params.len()])
    }

    fn next_consts(&mut self, lr: f64) -> AdamConsts {
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.hp.beta1.powi(t);
        let bc2 = 1.0 - self.hp.beta2.powi(t);
        AdamConsts {
            beta1: self.hp.beta1 as f32,
            beta2: self.hp.beta2 as f32,
            step_size: (lr / bc1) as f32,
            sqrt_bc2: bc2.sqrt() as f32,
            eps: self.hp.eps as f32,
        }
    }

    /// Apply one step with learning rate `lr`. Variables without a gradient in `grads`
    /// (not in the graph) are left alone.
    pub fn step(&mut self, grads: &GradStore, lr: f64) -> Result<()> {
        let k = self.next_consts(lr);
        for (i, (_, var)) in self.params.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            let g = g.contiguous()?;
            let gv = View::of(&g)?;
            adam_one(var, gv.slice(), &mut self.m[i], &mut self.v[i], k)?;
        }
        Ok(())
    }

    /// Apply one step with learning rate `lr` from plain gradients (parameters without
    /// one are left alone). On `pool`, parameters are stepped in parallel (each by one
    /// thread, so the result does not depend on it).
    pub fn step_with(
        &mut self,
        grads: &GroupGrads,
        lr: f64,
        pool: Option<&rayon::ThreadPool>,
    ) -> Result<()> {
        let grads = &grads.0;
        if grads.len() != self.params.len() {
            return Err(Error::Shape {
                context: "adam gradient count",
                expected: self.params.len(),
                got: grads.len(),
            });
        }
        let k = self.next_consts(lr);
        let job = |var: &Var, m: &mut Vec<f32>, v: &mut Vec<f32>, g: Option<&[f32]>| match g {
            Some(g) => adam_one(var, g, m, v, k),
            None => Ok(()),
        };
        match pool {
            Some(pool) => pool.install(|| {
                self.params
                    .par_iter()
                    .zip(self.m.par_iter_mut())
                    .zip(self.v.par_iter_mut())
                    .zip(grads.par_iter())
                    .try_for_each(|((((_, var), m), v), g)| job(var, m, v, *g))
            }),
            None => self
                .params
                .iter()
                .zip(self.m.iter_mut())
                .zip(self.v.iter_mut())
                .zip(grads)
                .try_for_each(|((((_, var), m), v), g)| job(var, m, v, *g)),
        }
    }

    /// The moments as tensors `(m, v)` per parameter, in the order of [`Adam::params`].
    pub fn moments(&self) -> Result<Vec<(Tensor, Tensor)>> {
        let dev = super::device();
        self.params
            .iter()
            .zip(self.m.iter().zip(&self.v))
            .map(|((_, var), (m, v))| {
                Ok((
                    Tensor::from_slice(m, var.shape(), &dev)?,
                    Tensor::from_slice(v, var.shape(), &dev)?,
                ))
            })
            .collect()
    }

    /// Restore step count and moments (same order and shapes as [`Adam::params`]).
    pub fn restore(&mut self, step: u64, moments: &[(Tensor, Tensor)]) -> Result<()> {
        if moments.len() != self.params.len() {
            return Err(Error::Shape {
                context: "adam moments",
                expected: self.params.len(),
                got: moments.len(),
            });
        }
        for (i, (m, v)) in moments.iter().enumerate() {
            let n = self.params[i].1.elem_count();
            for t in [m, v] {
                if t.elem_count() != n {
                    return Err(Error::Shape {
                        context: "adam moment size",
                        expected: n,
                        got: t.elem_count(),
                    });
                }
            }
            self.m[i] = m.flatten_all()?.to_vec1()?;
            self.v[i] = v.flatten_all()?.to_vec1()?;
        }
        self.step = step;
        Ok(())
    }
}

/// Adam on one scalar parameter (the log temperature), in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarAdam {
    pub m: f64,
    pub v: f64,
    pub step: u64,
}

impl ScalarAdam {
    pub const fn new() -> Self {
        ScalarAdam {
            m: 0.0,
            v: 0.0,
            step: 0,
        }
    }

    /// Return `x` after one step with gradient `g`.
    pub fn step(&mut self, hp: &AdamParams, x: f64, g: f64, lr: f64) -> f64 {
        self.step += 1;
        let t = self.step as i32;
        self.m = hp.beta1 * self.m + (1.0 - hp.beta1) * g;
        self.v = hp.beta2 * self.v + (1.0 - hp.beta2) * g * g;
        let m_hat = self.m / (1.0 - hp.beta1.powi(t));
        let v_hat = self.v / (1.0 - hp.beta2.powi(t));
        x - lr * m_hat / (v_hat.sqrt() + hp.eps)
    }
}

impl Default for ScalarAdam {
    fn default() -> Self {
        Self::new()
    }
}

multiversion! {
    /// `t <- tau * s + (1 - tau) * t`.
    fn polyak_kernel(t: &mut [f32], s: &[f32], tau: f32) {
        let keep = 1.0 - tau;
        for (t, &s) in t.iter_mut().zip(s) {
            *t = tau * s + keep * *t;
        }
    }
}

/// `target <- tau * source + (1 - tau) * target`, in place.
struct Polyak {
    tau: f32,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "polyak"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<()> {
        let t = f32_slice_mut(s1, l1, "polyak target")?;
        let s = f32_slice(s2, l2, "polyak source")?;
        if t.len() != s.len() {
            candle_core::bail!("polyak: source and target differ in length");
        }
        polyak_kernel(t, s, self.tau);
        Ok(())
    }
}

/// Polyak-average every `source` variable into the `target` variable at the same index.
pub fn polyak(source: &[(String, Var)], target: &[(String, Var)], tau: f64) -> Result<()> {
    polyak_on(None, source, target, tau)
}

/// [`polyak`], with the variables spread over `pool` when there is one.
pub fn polyak_on(
    pool: Option<&rayon::ThreadPool>,
    source: &[(String, Var)],
    target: &[(String, Var)],
    tau: f64,
) -> Result<()> {
    if source.len() != target.len() {
        return Err(Error::Shape {
            context: "polyak variable count",
            expected: source.len(),
            got: target.len(),
        });
    }
    let op = Polyak { tau: tau as f32 };
    let one = |((_, s), (_, t)): (&(String, Var), &(String, Var))| -> Result<()> {
        Ok(t.as_tensor().inplace_op2(s.as_tensor(), &op)?)
    };
    match pool {
        Some(pool) => pool.install(|| source.par_iter().zip(target).try_for_each(one)),
        None => source.iter().zip(target).try_for_each(one),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn adam_matches_the_textbook_formula_for_two_steps() {
        let var = Var::from_vec(vec![1.0f32, -2.0], 2, &Device::Cpu).expect("var");
        let hp = AdamParams {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        let mut adam = Adam::new(vec![("x".into(), var.clone())], hp);
        let mut scalar = [ScalarAdam::new(), ScalarAdam::new()];
        let mut expect = [1.0f64, -2.0];
        for _ in 0..2 {
            // loss = sum(x^2 * [3, 1]) -> grad = [6 x0, 2 x1]
            let w = Tensor::new(&[3.0f32, 1.0], &Device::Cpu).expect("w");
            let loss = (var.as_tensor().sqr().expect("sqr") * &w)
                .expect("mul")
                .sum_all()
                .expect("sum");
            let grads = loss.backward().expect("backward");
            adam.step(&grads, 0.1).expect("step");
            for i in 0..2 {
                let g = [6.0, 2.0][i] * expect[i];
                expect[i] = scalar[i].step(&hp, expect[i], g, 0.1);
            }
        }
        let got: Vec<f32> = var.as_tensor().to_vec1().expect("vec");
        for i in 0..2 {
            assert!(
                (f64::from(got[i]) - expect[i]).abs() < 1e-5,
                "{got:?} {expect:?}"
            );
        }
        assert_eq!(adam.steps(), 2);
        // First step of Adam moves every coordinate by lr against its gradient's sign.
        assert!(got[0] < 1.0 - 0.19 && got[1] > -2.0 + 0.19, "{got:?}");
    }

    #[test]
    fn polyak_moves_target_by_tau() {
        let s = Var::from_vec(vec![1.0f32, 2.0], 2, &Device::Cpu).expect("var");
        let t = Var::from_vec(vec![0.0f32, 4.0], 2, &Device::Cpu).expect("var");
        polyak(&[("s".into(), s)], &[("t".into(), t.clone())], 0.25).expect("polyak");
        let got: Vec<f32> = t.as_tensor().to_vec1().expect("vec");
        assert_eq!(got, vec![0.25, 3.5]);
    }
}
