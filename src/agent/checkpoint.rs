//! Checkpoints: `checkpoint/agent.safetensors` (every network, the target networks, the
//! Adam moments of every group, log alpha and its Adam state, the normaliser) and
//! `checkpoint/meta.json` (format version, config, counters, RNG state, optimiser step
//! counts). Each file is written atomically, tensors first; both carry the update and
//! step counters, so a pair from two different saves (a crash between the two renames)
//! is detected on load instead of silently mixed.

use super::normalizer::Normalizer;
use super::sac::Sac;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::seed::Rng;
use candle_core::{DType, Tensor};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Version of the checkpoint layout; bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;
/// Value of the `format` entry in the safetensors header.
pub const FORMAT_NAME: &str = "brickgrasp-sac";
/// Folder of a run that holds the latest checkpoint.
pub const DIR: &str = "checkpoint";
pub const TENSORS_FILE: &str = "agent.safetensors";
pub const META_FILE: &str = "meta.json";

/// Progress counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Training episodes finished (all worlds).
    pub episodes: u64,
    /// Environment transitions collected (all worlds).
    pub env_steps: u64,
    /// Gradient updates done.
    pub updates: u64,
    /// Training wall time so far, seconds (summed over resumed sessions).
    pub wall_time_s: f64,
    /// Fractional update credit carried to the next step (updates per step < 1).
    pub update_credit: f64,
    /// Episode count at which the next periodic evaluation happens.
    pub next_eval_episode: u64,
    /// Episode count at which the next periodic checkpoint is written.
    pub next_checkpoint_episode: u64,
}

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

/// `meta.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub format_version: u32,
    /// The run's resolved configuration.
    pub config: Config,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub counters: Counters,
    /// The agent's random stream (policy noise, replay sampling).
    pub rng: RngState,
    pub optim_steps: OptimSteps,
}

/// A checkpoint read from disk.
pub struct Checkpoint {
    pub dir: PathBuf,
    pub meta: Meta,
    pub tensors: HashMap<String, Tensor>,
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

/// The meta block of `sac` with the run's `config` and `counters`.
pub fn meta_of(sac: &Sac, config: &Config, counters: Counters) -> Meta {
    Meta {
        format_version: FORMAT_VERSION,
        config: config.clone(),
        obs_dim: sac.obs_dim,
        act_dim: sac.act_dim,
        counters,
        rng: RngState::of(&sac.rng),
        optim_steps: OptimSteps {
            actor: sac.actor_opt.steps(),
            critic: sac.critic_opt.steps(),
            value: sac.value.as_ref().map(|v| v.opt.steps()),
            alpha: sac.alpha_opt.step,
        },
    }
}

fn header(meta: &Meta) -> HashMap<String, String> {
    HashMap::from([
        ("format".to_string(), FORMAT_NAME.to_string()),
        (
            "format_version".to_string(),
            meta.format_version.to_string(),
        ),
        ("updates".to_string(), meta.counters.updates.to_string()),
        ("env_steps".to_string(), meta.counters.env_steps.to_string()),
    ])
}

/// Write the checkpoint of `sac` + `norm` into `run_dir/checkpoint/`.
pub fn save(run_dir: &Path, sac: &Sac, norm: &Normalizer, meta: &Meta) -> Result<()> {
    let dir = run_dir.join(DIR);
    let tensors = state_tensors(sac, norm)?;
    let bytes = safetensors::serialize(
        tensors.iter().map(|(k, t)| (k.as_str(), t)),
        Some(header(meta)),
    )
    .map_err(|e| Error::Checkpoint {
        path: dir.join(TENSORS_FILE),
        reason: format!("serialise: {e}"),
    })?;
    write_atomic(&dir.join(TENSORS_FILE), &bytes)?;
    let json = serde_json::to_vec_pretty(meta).map_err(|e| Error::Json {
        path: dir.join(META_FILE).display().to_string(),
        message: e.to_string(),
    })?;
    write_atomic(&dir.join(META_FILE), &json)
}

impl Checkpoint {
    /// Read `run_dir/checkpoint/`, checking the format and that both files belong together.
    pub fn load(run_dir: &Path) -> Result<Self> {
        let dir = run_dir.join(DIR);
        let err = |path: &Path, reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let meta_path = dir.join(META_FILE);
        let tensors_path = dir.join(TENSORS_FILE);
        for p in [&meta_path, &tensors_path] {
            if !p.is_file() {
                return Err(err(
                    p,
                    "missing (no checkpoint has been written to this run)".into(),
                ));
            }
        }
        let meta_text = std::fs::read(&meta_path).map_err(|e| Error::io("read", &meta_path, e))?;
        let meta: Meta = serde_json::from_slice(&meta_text)
            .map_err(|e| err(&meta_path, format!("not a valid checkpoint meta file: {e}")))?;
        if meta.format_version != FORMAT_VERSION {
            return Err(err(
                &meta_path,
                format!(
                    "format version {} is not supported (this build reads {FORMAT_VERSION})",
                    meta.format_version
                ),
            ));
        }
        meta.config
            .validate()
            .map_err(|e| err(&meta_path, format!("stored config is invalid: {e}")))?;
        let bytes =
            std::fs::read(&tensors_path).map_err(|e| Error::io("read", &tensors_path, e))?;
        let (_, st_meta) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| err(&tensors_path, format!("not a valid safetensors file: {e}")))?;
        let info = st_meta.metadata().clone().unwrap_or_default();
        if info.get("format").map(String::as_str) != Some(FORMAT_NAME) {
            return Err(err(
                &tensors_path,
                format!("not a {FORMAT_NAME} checkpoint"),
            ));
        }
        let expect = header(&meta);
        for key in ["format_version", "updates", "env_steps"] {
            if info.get(key) != expect.get(key) {
                return Err(err(
                    &dir,
                    format!(
                        "{TENSORS_FILE} and {META_FILE} come from different saves ({key}: {:?} vs {:?}); the last write was interrupted",
                        info.get(key),
                        expect.get(key)
                    ),
                ));
            }
        }
        let tensors = candle_core::safetensors::load_buffer(&bytes, &super::device())
            .map_err(|e| err(&tensors_path, format!("cannot read tensors: {e}")))?;
        Ok(Checkpoint { dir, meta, tensors })
    }

    fn get(&self, name: &str, shape: &[usize], dtype: DType) -> Result<&Tensor> {
        let path = self.dir.join(TENSORS_FILE);
        let t = self.tensors.get(name).ok_or_else(|| Error::Checkpoint {
            path: path.clone(),
            reason: format!("tensor `{name}` is missing"),
        })?;
        if t.dims() != shape || t.dtype() != dtype {
            return Err(Error::Checkpoint {
                path,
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

    fn scalar(&self, name: &str) -> Result<f64> {
        Ok(self.get(name, &[1], DType::F64)?.to_vec1::<f64>()?[0])
    }

    /// The normaliser stored with the model (clip from the stored config).
    pub fn normalizer(&self) -> Result<Normalizer> {
        let d = self.meta.obs_dim;
        let a = &self.meta.config.agent;
        let mut n = Normalizer::new(d, a.normalize_obs.then_some(a.obs_clip));
        n.mean = self.get("normalizer.mean", &[d], DType::F64)?.to_vec1()?;
        n.var = self.get("normalizer.var", &[d], DType::F64)?.to_vec1()?;
        n.count = self.scalar("normalizer.count")?;
        Ok(n)
    }

    /// Copy every variable under `prefix` (all if empty) of `vars` from the checkpoint.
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

    /// A fresh agent (built from the stored config) with every tensor and optimiser state
    /// and the RNG position restored.
    pub fn agent(&self) -> Result<Sac> {
        let m = &self.meta;
        let mut sac = Sac::new(&m.config.agent, m.obs_dim, m.act_dim, m.config.seed)?;
        self.restore_agent(&mut sac)?;
        Ok(sac)
    }

    /// Restore `sac` (built with the same config and dimensions) from the checkpoint.
    pub fn restore_agent(&self, sac: &mut Sac) -> Result<()> {
        let path = self.dir.join(TENSORS_FILE);
        let bad = |reason: String| Error::Checkpoint {
            path: path.clone(),
            reason,
        };
        let m = &self.meta;
        if (sac.obs_dim, sac.act_dim) != (m.obs_dim, m.act_dim) {
            return Err(bad(format!(
                "stored dimensions obs {} / act {} differ from the environment's {} / {}",
                m.obs_dim, m.act_dim, sac.obs_dim, sac.act_dim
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
        sac.rng = m.rng.restore().map_err(|e| Error::Checkpoint {
            path: self.dir.join(META_FILE),
            reason: e,
        })?;
        sac.updates = m.counters.updates;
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
