//! N worlds behind one call (the core of `brickgrasp.VecReachEnv` and `VecGraspEnv`):
//! the crate's [`VecEnv`], stepped on its own threads while the GIL is released.

use super::{
    bounds_dict, matrix, py_err, rows, world_maker, world_seed, Array1Py, Array2Py, WorldMaker,
};
use crate::env::VecEnv;
use crate::task::{TaskEnv, GOAL_DIM};
use numpy::{PyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// What a vector `step` returns: `(obs, rewards, terminated, truncated, final_obs, info)`.
type VecStepOut<'py> = (
    Array2Py<'py, f32>,
    Array1Py<'py, f32>,
    Array1Py<'py, bool>,
    Array1Py<'py, bool>,
    Array2Py<'py, f32>,
    Bound<'py, PyDict>,
);

/// N worlds of one task with auto-reset: a world whose episode ends starts the next one in
/// the same step (Gymnasium's "same-step" autoreset).
#[pyclass(module = "brickgrasp._brickgrasp")]
pub struct VecReachCore {
    make: WorldMaker,
    vec: VecEnv<TaskEnv>,
    threads: usize,
    /// Worlds, and one world's observation and action lengths (fixed at construction).
    #[pyo3(get)]
    num_envs: usize,
    #[pyo3(get)]
    obs_dim: usize,
    #[pyo3(get)]
    act_dim: usize,
}

fn build(make: &WorldMaker, n: usize, seed: u64, threads: usize) -> PyResult<VecEnv<TaskEnv>> {
    let envs = (0..n)
        .map(|i| make(world_seed(seed, i)))
        .collect::<crate::Result<Vec<_>>>()
        .map_err(super::py_err)?;
    VecEnv::new(envs, threads).map_err(py_err)
}

#[pymethods]
impl VecReachCore {
    /// `n` worlds (world `i` seeded as training world `i` of `seed`), stepped by
    /// `threads` workers (0 = one per core, 1 = on the calling thread); `kind`: "reach"
    /// or "grasp".
    #[new]
    #[pyo3(signature = (n, config_toml=None, origin="<config>", seed=0, threads=0, kind="reach"))]
    fn new(
        n: usize,
        config_toml: Option<&str>,
        origin: &str,
        seed: u64,
        threads: usize,
        kind: &str,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("n: at least one world is needed"));
        }
        let most = crate::config::limits::WORLDS;
        if n > most {
            return Err(PyValueError::new_err(format!(
                "n: {n} worlds is more than the {most} this build allows (env.worlds)"
            )));
        }
        let (_, make) = world_maker(config_toml, origin, kind)?;
        let vec = build(&make, n, seed, threads)?;
        Ok(VecReachCore {
            make,
            num_envs: vec.num_envs(),
            obs_dim: vec.obs_dim(),
            act_dim: vec.act_dim(),
            vec,
            threads,
        })
    }

    /// The bounds of one world's observation and goals (see `ReachCore.bounds`).
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        match self.vec.env(0) {
            Some(env) => bounds_dict(py, env),
            None => Err(PyValueError::new_err("no worlds")),
        }
    }

    /// Reset every world; with `seed`, first rebuild them from that root seed.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Array2Py<'py, f32>> {
        if let Some(s) = seed {
            self.vec = build(&self.make, self.vec.num_envs(), s, self.threads)?;
        }
        let dim = self.vec.obs_dim();
        let vec = &mut self.vec;
        let obs = py.detach(move || vec.reset().to_vec());
        rows(py, obs, dim)
    }

    /// Step every world with `actions` `(n, act_dim)`. Returns `(obs, rewards,
    /// terminated, truncated, final_obs, info)`: `obs` is what to act on next (the first
    /// observation of the new episode where one ended), `final_obs` the true next
    /// observation of each transition, and `info` a dict of `(n,)` arrays (distance_mm,
    /// rotation_deg, success, collision, joint_limit, unstable) plus the goals of the
    /// transition, `achieved_goal` and `desired_goal` `(n, 7)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<VecStepOut<'py>> {
        let n = self.vec.num_envs();
        let (_, acts) = matrix(&actions, Some(n), self.vec.act_dim(), "actions")?;
        let dim = self.vec.obs_dim();
        let vec = &mut self.vec;
        let out = py.detach(move || vec.step(&acts)).map_err(py_err)?;
        let info = PyDict::new(py);
        let col =
            |f: fn(&crate::env::StepInfo) -> f32| -> Vec<f32> { out.infos.iter().map(f).collect() };
        let flag = |f: fn(&crate::env::StepInfo) -> bool| -> Vec<bool> {
            out.infos.iter().map(f).collect()
        };
        info.set_item(
            "distance_mm",
            PyArray1::from_vec(py, col(|i| i.distance_mm)),
        )?;
        info.set_item(
            "rotation_deg",
            PyArray1::from_vec(py, col(|i| i.rotation_deg)),
        )?;
        info.set_item("success", PyArray1::from_vec(py, flag(|i| i.success)))?;
        info.set_item("collision", PyArray1::from_vec(py, flag(|i| i.collision)))?;
        info.set_item(
            "joint_limit",
            PyArray1::from_vec(py, flag(|i| i.joint_limit)),
        )?;
        info.set_item("unstable", PyArray1::from_vec(py, flag(|i| i.unstable)))?;
        // The reach task's goals (the grasp task has none).
        if self.vec.goal_dim() == GOAL_DIM {
            info.set_item("achieved_goal", rows(py, out.achieved_after, GOAL_DIM)?)?;
            info.set_item("desired_goal", rows(py, out.desired, GOAL_DIM)?)?;
        }
        Ok((
            rows(py, out.obs, dim)?,
            PyArray1::from_vec(py, out.rewards),
            PyArray1::from_vec(py, out.terminated),
            PyArray1::from_vec(py, out.truncated),
            rows(py, out.next_obs, dim)?,
            info,
        ))
    }
}
