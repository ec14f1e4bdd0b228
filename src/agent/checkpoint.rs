//! The agent's own state on disk: every network, the target networks, the Adam moments
//! of every group, log alpha and its Adam state, and the normaliser, in one safetensors
//! file; plus [`AgentMeta`] (dimensions, RNG position, optimiser step counts), which the
//! run's metadata file embeds. What a run adds around it (config, counters, the
//! file names) lives in [`crate::train::state`] and [`crate::run_dir`].

use super::normalizer::Normalizer;
use super::sac::Sac;
use crate::config::AgentConfig;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::seed::Rng;
use candle_core::{DType, Tensor};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Value of the `format` entry in the safetensors header.
pub const FORMAT_NAME: &str = "brickgrasp-sac";

/// A serialisable ChaCha8 position.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte key, hex.
    pub seed: String,
    pub stream: u64,
    /// Word position (u128, decimal string: JSON numbers stop at 2^53).
    pub word_pos: String,
}

impl RngState {
    pub fn of(rng: &Rng) -> Self {
        RngState {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    pub fn restore(&self) -> std::result::Result<Rng, String> {
        use rand::SeedableRng;
        if self.seed.len() != 64 {
            return Err(format!(
                "rng seed has {} hex digits, expected 64",
                self.seed.len()
            ));
        }
        let mut key = [0u8; 32];
        for (i, k) in key.iter_mut().enumerate() {
            *k = u8::from_str_radix(&self.seed[2 * i..2 * i + 2], 16)
                .map_err(|e| format!("rng seed is not hex: {e}"))?;
        }
        let pos: u128 = self
            .word_pos
            .parse()
            .map_err(|e| format!("rng word_pos `{}`: {e}", self.word_pos))?;
        let mut rng = Rng::from_seed(key);
        rng.set_stream(self.stream);
        rng.set_word_pos(pos);
        Ok(rng)
    }
}

/// Step counts of every optimiser.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OptimSteps {
    pub actor: u64,
    pub critic: u64,
    pub value: Option<u64>,
    pub alpha: u64,
}

/// What the agent stores beside its tensors (flattened into the run's `meta.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentMeta {
    pub obs_dim: usize,
    pub act_dim: usize,
    /// The agent's random stream (policy noise, replay sampling).
    pub rng: RngState,
    pub optim_steps: OptimSteps,
}

impl AgentMeta {
    /// The meta block of `sac`.
    pub fn of(sac: &Sac) -> Self {
        AgentMeta {
            obs_dim: sac.obs_dim,
            act_dim: sac.act_dim,
            rng: RngState::of(&sac.rng),
            optim_steps: OptimSteps {
                actor: sac.actor_opt.steps(),
                critic: sac.critic_opt.steps(),
                value: sac.value.as_ref().map(|v| v.opt.steps()),
                alpha: sac.alpha_opt.step,
            },
        }
    }
}

fn optim_key(group: &str, moment: &str, name: &str) -> String {
    format!("optim.{group}.{moment}.{name}")
}

fn scalar_f64(v: f64) -> Result<Tensor> {
    Ok(Tensor::from_vec(vec![v], 1, &super::device())?)
}

/// Every tensor of the agent and the normaliser, by safetensors key.
pub fn state_tensors(sac: &Sac, norm: &Normalizer) -> Result<Vec<(String, Tensor)>> {
    let mut out = Vec::new();
    {
        let data =
            sac.vars.data().lock().map_err(|_| {
                Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into()))
            })?;
        for (name, var) in data.iter() {
            out.push((name.clone(), var.as_tensor().copy()?));
        }
    }
    let mut groups = vec![("actor", &sac.actor_opt), ("critic", &sac.critic_opt)];
    if let Some(v) = &sac.value {
        groups.push(("value", &v.opt));
    }
    for (group, opt) in groups {
        for ((name, _), (m, v)) in opt.params().iter().zip(opt.moments()?) {
            out.push((optim_key(group, "m", name), m));
            out.push((optim_key(group, "v", name), v));
        }
    }
    out.push(("log_alpha".into(), scalar_f64(sac.log_alpha)?));
    out.push(("optim.alpha.m".into(), scalar_f64(sac.alpha_opt.m)?));
    out.push(("optim.alpha.v".into(), scalar_f64(sac.alpha_opt.v)?));
    let dev = super::device();
    out.push((
        "normalizer.mean".into(),
        Tensor::from_slice(&norm.mean, norm.dim(), &dev)?,
    ));
    out.push((
        "normalizer.var".into(),
        Tensor::from_slice(&norm.var, norm.dim(), &dev)?,
    ));
    out.push(("normalizer.count".into(), scalar_f64(norm.count)?));
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// The header of a brickgrasp safetensors file: its `format` name and the writer's
/// `stamp` (counters that tie it to the checkpoint it was written with).
pub(crate) fn stamped_header(format: &str, stamp: &[(&str, String)]) -> HashMap<String, String> {
    let mut header = HashMap::from([("format".to_string(), format.to_string())]);
    header.extend(stamp.iter().map(|(k, v)| (k.to_string(), v.clone())));
    header
}

/// The header of the safetensors `bytes` read from `path`, if its `format` is `format`;
/// otherwise an [`Error::Checkpoint`] saying it is not a `format` `what`.
pub(crate) fn read_stamped_header(
    bytes: &[u8],
    path: &Path,
    format: &str,
    what: &str,
) -> Result<HashMap<String, String>> {
    let err = |reason: String| Error::Checkpoint {
        path: path.to_path_buf(),
        reason,
    };
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| err(format!("not a valid safetensors file: {e}")))?;
    let header = meta.metadata().clone().unwrap_or_default();
    if header.get("format").map(String::as_str) != Some(format) {
        return Err(err(format!("not a {format} {what}")));
    }
    Ok(header)
}

/// Write the tensors of `sac` + `norm` to `path` atomically. `stamp` goes into the
/// safetensors header beside the format name (the caller's counters, so that a tensor
/// file can be matched with the metadata written after it).
pub fn write_tensors(
    path: &Path,
    sac: &Sac,
    norm: &Normalizer,
    stamp: &[(&str, String)],
) -> Result<()> {
    let tensors = state_tensors(sac, norm)?;
    let header = stamped_header(FORMAT_NAME, stamp);
    let bytes = safetensors::serialize(tensors.iter().map(|(k, t)| (k.as_str(), t)), Some(header))
        .map_err(|e| Error::Checkpoint {
            path: path.to_path_buf(),
            reason: format!("serialise: {e}"),
        })?;
    write_atomic(path, &bytes)
}

/// A tensor file read back, with its header.
pub struct AgentTensors {
    pub path: PathBuf,
    /// The safetensors header (`format` and the writer's stamp).
    pub header: HashMap<String, String>,
    pub tensors: HashMap<String, Tensor>,
}

impl AgentTensors {
    /// Read `path`, checking that it is a brickgrasp agent file.
    pub fn read(path: &Path) -> Result<Self> {
        let err = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
        let header = read_stamped_header(&bytes, path, FORMAT_NAME, "checkpoint")?;
        let tensors = candle_core::safetensors::load_buffer(&bytes, &super::device())
            .map_err(|e| err(format!("cannot read tensors: {e}")))?;
        // Training saves only finite states: a NaN or inf here is damage, and would
        // otherwise evaluate and render as a policy that merely fails.
        let mut names: Vec<&String> = tensors.keys().collect();
        names.sort();
        for name in names {
            let values = tensors[name]
                .flatten_all()
                .and_then(|t| t.to_dtype(candle_core::DType::F64))
                .and_then(|t| t.to_vec1::<f64>())
                .map_err(|e| err(format!("cannot read tensor `{name}`: {e}")))?;
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return Err(err(format!(
                    "tensor `{name}` holds {v}: the file is damaged (training never saves a non-finite state)"
                )));
            }
        }
        Ok(AgentTensors {
            path: path.to_path_buf(),
            header,
            tensors,
        })
    }

    fn get(&self, name: &str, shape: &[usize], dtype: DType) -> Result<&Tensor> {
        let t = self.tensors.get(name).ok_or_else(|| Error::Checkpoint {
            path: self.path.clone(),
            reason: format!("tensor `{name}` is missing"),
        })?;
        if t.dims() != shape || t.dtype() != dtype {
            return Err(Error::Checkpoint {
                path: self.path.clone(),
                reason: format!(
                    "tensor `{name}` is {:?} {:?}, expected {:?} {:?}",
                    t.dtype(),
                    t.dims(),
                    dtype,
                    shape
                ),
            });
        }
        Ok(t)
    }

    pub(crate) fn scalar(&self, name: &str) -> Result<f64> {
        Ok(self.get(name, &[1], DType::F64)?.to_vec1::<f64>()?[0])
    }

    /// The normaliser stored with the model (`cfg` gives its clip).
    pub fn normalizer(&self, obs_dim: usize, cfg: &AgentConfig) -> Result<Normalizer> {
        let d = obs_dim;
        let mut n = Normalizer::new(d, cfg.normalize_obs.then_some(cfg.obs_clip));
        n.mean = self.get("normalizer.mean", &[d], DType::F64)?.to_vec1()?;
        n.var = self.get("normalizer.var", &[d], DType::F64)?.to_vec1()?;
        n.count = self.scalar("normalizer.count")?;
        Ok(n)
    }

    /// Copy every variable under `prefix` (all if empty) of `vars` from the file.
    pub fn restore_vars(&self, vars: &candle_nn::VarMap, prefix: &str) -> Result<()> {
        let data = vars
            .data()
            .lock()
            .map_err(|_| Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into())))?;
        for (name, var) in data.iter().filter(|(k, _)| k.starts_with(prefix)) {
            let t = self.get(name, var.dims(), DType::F32)?;
            var.set(t)?;
        }
        Ok(())
    }

    /// Restore `sac` (built with the same config and dimensions): every tensor, the
    /// optimiser states, the RNG position (from `meta`) and the update count `updates`.
    pub fn restore_agent(&self, sac: &mut Sac, meta: &AgentMeta, updates: u64) -> Result<()> {
        let bad = |reason: String| Error::Checkpoint {
            path: self.path.clone(),
            reason,
        };
        let m = meta;
        if (sac.obs_dim, sac.act_dim) != (m.obs_dim, m.act_dim) {
            return Err(bad(format!(
                "stored dimensions obs {} / act {} differ from the environment's {} / {}{}",
                m.obs_dim,
                m.act_dim,
                sac.obs_dim,
                sac.act_dim,
                if m.act_dim != sac.act_dim {
                    " (another arm's joint count: a checkpoint only loads into the arm it was trained on)"
                } else {
                    ""
                }
            )));
        }
        let n_net = names_count(&sac.vars)?;
        let stored_net = self
            .tensors
            .keys()
            .filter(|k| {
                !k.starts_with("optim.") && !k.starts_with("normalizer.") && *k != "log_alpha"
            })
            .count();
        if stored_net != n_net {
            return Err(bad(format!(
                "holds {stored_net} network tensors, the configured agent has {n_net}"
            )));
        }
        self.restore_vars(&sac.vars, "")?;
        let value_opt = sac.value.as_mut().map(|v| &mut v.opt);
        let mut groups = vec![
            ("actor", &mut sac.actor_opt, m.optim_steps.actor),
            ("critic", &mut sac.critic_opt, m.optim_steps.critic),
        ];
        match (value_opt, m.optim_steps.value) {
            (Some(opt), Some(step)) => groups.push(("value", opt, step)),
            (None, None) => {}
            _ => {
                return Err(bad(
                    "value network presence differs from the stored optimiser state".into(),
                ))
            }
        }
        for (group, opt, step) in groups {
            let moments = opt
                .params()
                .iter()
                .map(|(name, var)| {
                    Ok((
                        self.get(&optim_key(group, "m", name), var.dims(), DType::F32)?
                            .clone(),
                        self.get(&optim_key(group, "v", name), var.dims(), DType::F32)?
                            .clone(),
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            opt.restore(step, &moments)?;
        }
        sac.log_alpha = self.scalar("log_alpha")?;
        sac.alpha_opt.m = self.scalar("optim.alpha.m")?;
        sac.alpha_opt.v = self.scalar("optim.alpha.v")?;
        sac.alpha_opt.step = m.optim_steps.alpha;
        sac.rng = m.rng.restore().map_err(bad)?;
        sac.updates = updates;
        Ok(())
    }
}

fn names_count(vars: &candle_nn::VarMap) -> Result<usize> {
    Ok(vars
        .data()
        .lock()
        .map_err(|_| Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into())))?
        .len())
}
