//! The Python extension module `brickgrasp._brickgrasp` (cargo feature `python`, built
//! by maturin from `pyproject.toml`). It holds the worlds; the Gymnasium classes around
//! it live in `python/brickgrasp/`. Nothing here changes a number: a world stepped from
//! Python runs the same [`TaskEnv`] code (the reach or the grasp task), seeded the same
//! way, as a training world.
//!
//! World `i` of a Python env with seed `s` is seeded with `seed::derive(s, "world", i)`,
//! exactly as world `i` of `brickgrasp train --seed s`.

mod vec;

use crate::config::{Config, TaskKind};
use crate::env::{Env, StepInfo};
use crate::error::Error;
use crate::render::{Camera, Overlays, Renderer};
use crate::task::bounds::Bounds;
use crate::task::{env_factory, Drawn, Task, TaskEnv, GOAL_DIM};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A one-dimensional NumPy array handed to Python.
pub(crate) type Array1Py<'py, T> = Bound<'py, PyArray1<T>>;
/// A two-dimensional NumPy array handed to Python (one row a world or a sample).
pub(crate) type Array2Py<'py, T> = Bound<'py, PyArray2<T>>;
/// What a Gymnasium `step` returns: `(obs, reward, terminated, truncated, info)`.
type StepOut<'py> = (Array1Py<'py, f32>, f32, bool, bool, Bound<'py, PyDict>);

/// A seeded world, built the way `train` builds its worlds.
pub(crate) type WorldMaker = Box<dyn Fn(u64) -> crate::Result<TaskEnv> + Send + Sync>;

/// A library error as the Python exception a caller expects: bad input is a
/// `ValueError`, a file problem an `OSError`, anything else a `RuntimeError`.
pub(crate) fn py_err(e: Error) -> PyErr {
    let mut msg = e.to_string();
    let mut source = std::error::Error::source(&e);
    while let Some(s) = source {
        msg.push_str(": ");
        msg.push_str(&s.to_string());
        source = s.source();
    }
    match e {
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::ConfigParse { .. }
        | Error::ConfigValue { .. }
        | Error::InvalidArgument { .. }
        | Error::Shape { .. }
        | Error::Unreachable(_)
        | Error::Urdf { .. }
        | Error::Mjcf { .. } => PyValueError::new_err(msg),
        _ => PyRuntimeError::new_err(msg),
    }
}

/// The config from TOML text (`None` = the defaults) for the task `kind` of the Python
/// class ("reach": `task.kind` must be "reach"; "grasp": it becomes "grasp", as
/// `--task grasp` makes it), and the maker of its worlds.
pub(crate) fn world_maker(
    toml: Option<&str>,
    origin: &str,
    kind: &str,
) -> PyResult<(Config, WorldMaker)> {
    let mut cfg = match toml {
        Some(text) => Config::from_toml_str(text, origin).map_err(py_err)?,
        None => Config::default(),
    };
    let wanted = TaskKind::parse(kind).map_err(py_err)?;
    // A config that names no other task runs this env's; one that names another task is
    // sent to that task's classes (`brickgrasp.<Kind>Env`), where it has them.
    if cfg.task.kind == TaskKind::default() {
        cfg.task.kind = wanted;
    }
    let make = env_factory(&cfg).map_err(py_err)?;
    // The Python envs need the bounds of their spaces, which only the brick tasks have.
    if make(0).map_err(py_err)?.space_bounds().is_none() {
        return Err(PyValueError::new_err(format!(
            "config {origin}: task.kind = {:?}: that task has no Python env (no bounded spaces)",
            cfg.task.kind.name()
        )));
    }
    if cfg.task.kind != wanted {
        let name = cfg.task.kind.name();
        let class = name[..1].to_uppercase() + &name[1..];
        return Err(PyValueError::new_err(format!(
            "config {origin}: task.kind = {name:?}: use brickgrasp.{class}Env or Vec{class}Env (\"brickgrasp/{class}-v0\"), not the {} task's env",
            wanted.name()
        )));
    }
    Ok((cfg, Box::new(make)))
}

/// The bounds of a world's observation and goals.
pub(crate) fn space_bounds(env: &TaskEnv) -> PyResult<crate::task::bounds::SpaceBounds> {
    env.space_bounds()
        .ok_or_else(|| PyValueError::new_err("this task has no bounded spaces"))
}

/// The seed of world `index` of an env seeded with `seed` (the training worlds' rule).
pub(crate) fn world_seed(seed: u64, index: usize) -> u64 {
    crate::seed::derive(seed, crate::seed::stream::WORLD, index as u64)
}

/// A contiguous copy of a 1-D array, or a `ValueError` naming `what` if its length is
/// not `len`.
fn vector<T: numpy::Element + Copy>(
    a: &PyReadonlyArray1<'_, T>,
    len: usize,
    what: &str,
) -> PyResult<Vec<T>> {
    let v = a.as_array();
    if v.len() != len {
        return Err(PyValueError::new_err(format!(
            "{what} has {} values, expected {len}",
            v.len()
        )));
    }
    Ok(v.iter().copied().collect())
}

/// A row-major copy of a 2-D array, or a `ValueError` if it has not `cols` columns
/// (and `rows` rows, when given).
pub(crate) fn matrix(
    a: &PyReadonlyArray2<'_, f32>,
    rows: Option<usize>,
    cols: usize,
    what: &str,
) -> PyResult<(usize, Vec<f32>)> {
    let v = a.as_array();
    let (r, c) = v.dim();
    if c != cols || rows.is_some_and(|n| n != r) {
        let want = rows.map_or(format!("(N, {cols})"), |n| format!("({n}, {cols})"));
        return Err(PyValueError::new_err(format!(
            "{what} has shape ({r}, {c}), expected {want}"
        )));
    }
    Ok((r, v.iter().copied().collect()))
}

pub(crate) fn rows<'py>(
    py: Python<'py>,
    data: Vec<f32>,
    cols: usize,
) -> PyResult<Array2Py<'py, f32>> {
    let n = data.len().checked_div(cols).unwrap_or(0);
    let a = Array2::from_shape_vec((n, cols), data)
        .map_err(|e| PyRuntimeError::new_err(format!("array shape: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// The step diagnostics as the `info` dict of a Gymnasium step.
fn info_dict<'py>(py: Python<'py>, info: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("distance_mm", info.distance_mm)?;
    d.set_item("rotation_deg", info.rotation_deg)?;
    d.set_item("success", info.success)?;
    d.set_item("collision", info.collision)?;
    d.set_item("joint_limit", info.joint_limit)?;
    d.set_item("unstable", info.unstable)?;
    Ok(d)
}

fn bounds_tuple<'py>(py: Python<'py>, b: &Bounds) -> (Array1Py<'py, f32>, Array1Py<'py, f32>) {
    (
        PyArray1::from_slice(py, &b.low),
        PyArray1::from_slice(py, &b.high),
    )
}

/// The bounds of a world's observation and goals as a dict of `(low, high)` arrays
/// (the grasp task's goals are empty).
pub(crate) fn bounds_dict<'py>(py: Python<'py>, env: &TaskEnv) -> PyResult<Bound<'py, PyDict>> {
    let b = space_bounds(env)?;
    let d = PyDict::new(py);
    d.set_item("observation", bounds_tuple(py, &b.observation))?;
    d.set_item("achieved_goal", bounds_tuple(py, &b.achieved_goal))?;
    d.set_item("desired_goal", bounds_tuple(py, &b.desired_goal))?;
    Ok(d)
}

/// Recompute rewards for pairs of goals: `achieved` and `desired` are `(N, 7)`,
/// `joint_limit` and `collision` `(N,)`. Returns the rewards and the success flags.
pub(crate) fn goal_rewards(
    env: &TaskEnv,
    achieved: &[f32],
    desired: &[f32],
    joint_limit: &[bool],
    collision: &[bool],
) -> (Vec<f32>, Vec<bool>) {
    achieved
        .chunks(GOAL_DIM)
        .zip(desired.chunks(GOAL_DIM))
        .enumerate()
        .map(|(i, (a, d))| {
            let info = StepInfo {
                joint_limit: joint_limit.get(i).copied().unwrap_or(false),
                collision: collision.get(i).copied().unwrap_or(false),
                ..StepInfo::default()
            };
            env.goal_reward(a, d, &info)
        })
        .unzip()
}

fn flags(a: &Option<PyReadonlyArray1<'_, bool>>, n: usize, what: &str) -> PyResult<Vec<bool>> {
    match a {
        None => Ok(vec![false; n]),
        // One flag per goal pair.
        Some(a) => vector(a, n, what),
    }
}

/// One world of the reach or the grasp task (the core of `brickgrasp.ReachEnv` and
/// `brickgrasp.GraspEnv`).
#[pyclass(module = "brickgrasp._brickgrasp")]
pub struct ReachCore {
    make: WorldMaker,
    cfg: Config,
    env: TaskEnv,
    /// Observation, action and goal lengths (fixed by the config: a reset's new world
    /// has the same).
    #[pyo3(get)]
    obs_dim: usize,
    #[pyo3(get)]
    act_dim: usize,
    #[pyo3(get)]
    goal_dim: usize,
    /// Episode length limit, control steps (the env truncates there itself).
    #[pyo3(get)]
    max_steps: usize,
    /// Control period, seconds.
    #[pyo3(get)]
    control_period_s: f64,
    /// Contact in the last step, drawn by `render`.
    last_collision: bool,
    renderer: Option<Renderer>,
}

#[pymethods]
impl ReachCore {
    /// `config_toml`: the TOML text of a config (`None` = the defaults); `origin` names
    /// it in errors; `seed`: the env's root seed; `kind`: "reach" or "grasp".
    #[new]
    #[pyo3(signature = (config_toml=None, origin="<config>", seed=0, kind="reach"))]
    fn new(config_toml: Option<&str>, origin: &str, seed: u64, kind: &str) -> PyResult<Self> {
        let (cfg, make) = world_maker(config_toml, origin, kind)?;
        let env = make(world_seed(seed, 0)).map_err(py_err)?;
        Ok(ReachCore {
            make,
            obs_dim: env.obs_dim(),
            act_dim: env.act_dim(),
            goal_dim: env.goal_dim(),
            max_steps: env.max_steps(),
            control_period_s: cfg.task.control_period_s,
            cfg,
            env,
            last_collision: false,
            renderer: None,
        })
    }

    /// The resolved configuration as TOML.
    fn config_toml(&self) -> PyResult<String> {
        self.cfg.to_toml().map_err(py_err)
    }

    /// `{"observation" | "achieved_goal" | "desired_goal": (low, high)}`.
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        bounds_dict(py, &self.env)
    }

    /// Start an episode; with `seed`, first rebuild the world from that root seed.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Array1Py<'py, f32>> {
        if let Some(s) = seed {
            self.env = (self.make)(world_seed(s, 0)).map_err(py_err)?;
        }
        let env = &mut self.env;
        let obs = py.detach(move || env.reset());
        self.last_collision = false;
        Ok(PyArray1::from_vec(py, obs))
    }

    /// Start held-out evaluation episode `episode`: the world `brickgrasp eval` builds
    /// for its episode of that index (seeded from `train.eval_seed`), reset once.
    fn reset_eval<'py>(&mut self, py: Python<'py>, episode: usize) -> PyResult<Array1Py<'py, f32>> {
        let seed = crate::seed::episode_seed(self.cfg.train.eval_seed, episode);
        self.env = (self.make)(seed).map_err(py_err)?;
        self.reset(py, None)
    }

    /// One control step: `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepOut<'py>> {
        let a = vector(&action, self.env.act_dim(), "action")?;
        let env = &mut self.env;
        let step = py.detach(move || env.step(&a));
        self.last_collision = step.info.collision;
        let info = info_dict(py, &step.info)?;
        Ok((
            PyArray1::from_vec(py, step.obs),
            step.reward,
            step.terminated,
            step.truncated,
            info,
        ))
    }

    /// The TCP pose now, `[x, y, z, qx, qy, qz, qw]` (m, base frame).
    fn achieved_goal<'py>(&self, py: Python<'py>) -> Array1Py<'py, f32> {
        PyArray1::from_vec(py, self.env.achieved_goal())
    }

    /// The episode's grasp pose, `[x, y, z, qx, qy, qz, qw]`.
    fn desired_goal<'py>(&self, py: Python<'py>) -> Array1Py<'py, f32> {
        PyArray1::from_vec(py, self.env.desired_goal())
    }

    /// Rewards and success flags of `(N, 7)` goal pairs, with the step flags that the
    /// objective also charges (`None` = not set).
    #[pyo3(signature = (achieved, desired, joint_limit=None, collision=None))]
    fn goal_reward<'py>(
        &self,
        py: Python<'py>,
        achieved: PyReadonlyArray2<'py, f32>,
        desired: PyReadonlyArray2<'py, f32>,
        joint_limit: Option<PyReadonlyArray1<'py, bool>>,
        collision: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<(Array1Py<'py, f32>, Array1Py<'py, bool>)> {
        let (n, a) = matrix(&achieved, None, GOAL_DIM, "achieved_goal")?;
        let (_, d) = matrix(&desired, Some(n), GOAL_DIM, "desired_goal")?;
        let jl = flags(&joint_limit, n, "joint_limit")?;
        let co = flags(&collision, n, "collision")?;
        let (r, s) = goal_rewards(&self.env, &a, &d, &jl, &co);
        Ok((PyArray1::from_vec(py, r), PyArray1::from_vec(py, s)))
    }

    /// The task observations `(N, obs_dim)` rewritten as if each had been observed with
    /// goals `achieved` and `desired` (`(N, 7)` each), as hindsight relabelling needs.
    fn relabel_observation<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        achieved: PyReadonlyArray2<'py, f32>,
        desired: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Array2Py<'py, f32>> {
        let dim = self.env.obs_dim();
        let (n, mut o) = matrix(&obs, None, dim, "observation")?;
        let (_, a) = matrix(&achieved, Some(n), GOAL_DIM, "achieved_goal")?;
        let (_, d) = matrix(&desired, Some(n), GOAL_DIM, "desired_goal")?;
        for ((o, a), d) in o
            .chunks_mut(dim)
            .zip(a.chunks(GOAL_DIM))
            .zip(d.chunks(GOAL_DIM))
        {
            self.env.relabel_observation(o, a, d);
        }
        rows(py, o, dim)
    }

    /// The current state drawn by the wgpu renderer: `(height, width, 3)` uint8 RGB.
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if self
            .renderer
            .as_ref()
            .is_none_or(|r| r.size() != (width, height))
        {
            self.renderer = Some(Renderer::new(width, height).map_err(py_err)?);
        }
        let (bodies, frame) = (
            self.env.visual_bodies(),
            self.env.frame(self.last_collision),
        );
        if bodies.is_empty() {
            return Err(PyValueError::new_err("this task has nothing to draw"));
        }
        let renderer = self
            .renderer
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("renderer missing"))?;
        let img = py
            .detach(move || {
                renderer.render(
                    &bodies,
                    &frame,
                    &Camera::default(),
                    Overlays::CaptionAndTriads,
                )
            })
            .map_err(py_err)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let rgb: Vec<u8> = img
            .into_raw()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let a = numpy::ndarray::Array3::from_shape_vec((h, w, 3), rgb)
            .map_err(|e| PyRuntimeError::new_err(format!("image shape: {e}")))?;
        Ok(a.into_pyarray(py))
    }

    /// The adapter the renderer runs on (`None` before the first `render`).
    fn render_adapter(&self) -> Option<String> {
        self.renderer.as_ref().map(|r| r.adapter_summary())
    }
}

/// The extension module.
#[pymodule]
fn _brickgrasp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ReachCore>()?;
    m.add_class::<vec::VecReachCore>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("UNSTABLE_REWARD", crate::task::UNSTABLE_REWARD)?;
    Ok(())
}
