//! Start an agent from another's weights (`train --init-from RUN`): a policy trained on
//! the reach starts the pick knowing how to reach. The source's observation and action
//! must be prefixes of this agent's (the pick's observation is the reach's followed by
//! the phase block, its action the reach's six joints followed by the gripper): each
//! tensor is copied where the shapes agree and embedded where they grow, the new input
//! columns and output rows starting at zero, so the new agent first acts exactly as the
//! source does on the joints and holds the new outputs at zero.

use super::checkpoint::AgentTensors;
use super::{Normalizer, Sac};
use crate::error::{Error, Result};
use candle_core::{DType, Tensor};

/// The observation and action lengths of the source agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SourceDims {
    pub obs: usize,
    pub act: usize,
}

/// How one axis of a tensor maps from the source to this agent: indices `0..len` of the
/// source keep their place, except those at or after `split`, which move by `shift`.
#[derive(Clone, Copy, Debug)]
struct AxisMap {
    len: usize,
    split: usize,
    shift: usize,
}

impl AxisMap {
    fn identity(len: usize) -> Self {
        AxisMap {
            len,
            split: len,
            shift: 0,
        }
    }

    fn target(&self, i: usize) -> usize {
        if i < self.split {
            i
        } else {
            i + self.shift
        }
    }
}

/// The map of an axis of length `from` (source) onto one of length `to`: equal lengths
/// map to themselves; an observation grows at its end; an observation-action input
/// grows at the end of each part.
fn axis_map(from: usize, to: usize, src: SourceDims, obs: usize, act: usize) -> Option<AxisMap> {
    if from == to {
        return Some(AxisMap::identity(from));
    }
    if (from, to) == (src.obs, obs) || (from, to) == (src.act, act) {
        return Some(AxisMap::identity(from));
    }
    if (from, to) == (src.obs + src.act, obs + act) {
        return Some(AxisMap {
            len: from,
            split: src.obs,
            shift: obs - src.obs,
        });
    }
    None
}

/// Copy every network tensor of `from` (an agent of dimensions `src`) into `sac`, and
/// the source's observation statistics into the first dimensions of `norm`; the
/// temperature is [`log_alpha`]'s to take. The optimiser states start fresh.
pub fn embed(sac: &Sac, norm: &mut Normalizer, from: &AgentTensors, src: SourceDims) -> Result<()> {
    let (obs, act) = (sac.obs_dim, sac.act_dim);
    let refuse = |reason: String| Error::Checkpoint {
        path: from.path.clone(),
        reason,
    };
    if src.obs > obs || src.act > act {
        return Err(refuse(format!(
            "its agent observes {} values and acts on {}, more than this task's {obs} and {act}: only a smaller task's agent can start a larger one",
            src.obs, src.act
        )));
    }
    let data = sac
        .vars
        .data()
        .lock()
        .map_err(|_| Error::Tensor(candle_core::Error::Msg("var map lock poisoned".into())))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let old = from
            .tensors
            .get(name.as_str())
            .ok_or_else(|| refuse(format!("tensor `{name}` is missing: the networks differ (agent.hidden, critics, value network)")))?;
        let (old_dims, new_dims) = (old.dims().to_vec(), var.dims().to_vec());
        let maps: Option<Vec<AxisMap>> = (old_dims.len() == new_dims.len())
            .then(|| {
                old_dims
                    .iter()
                    .zip(&new_dims)
                    .map(|(&f, &t)| axis_map(f, t, src, obs, act))
                    .collect()
            })
            .flatten();
        let Some(maps) = maps else {
            return Err(refuse(format!(
                "tensor `{name}` is {old_dims:?} there and {new_dims:?} here: the networks differ (agent.hidden, critics)"
            )));
        };
        let values = old.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
        let t = match maps.as_slice() {
            [rows] => {
                let mut out = vec![0.0f32; new_dims[0]];
                for (i, v) in values.iter().enumerate().take(rows.len) {
                    out[rows.target(i)] = *v;
                }
                Tensor::from_vec(out, new_dims[0], &super::device())?
            }
            [rows, cols] => {
                let mut out = vec![0.0f32; new_dims[0] * new_dims[1]];
                for i in 0..rows.len {
                    for j in 0..cols.len {
                        out[rows.target(i) * new_dims[1] + cols.target(j)] =
                            values[i * cols.len + j];
                    }
                }
                Tensor::from_vec(out, (new_dims[0], new_dims[1]), &super::device())?
            }
            _ => {
                return Err(refuse(format!(
                    "tensor `{name}` has {} axes; layers have one or two",
                    new_dims.len()
                )))
            }
        };
        var.set(&t)?;
    }
    drop(data);
    // The stored statistics, read as a checkpoint's are (the clip is this agent's).
    let stored = from.normalizer(src.obs, &sac.cfg)?;
    norm.mean[..src.obs].copy_from_slice(&stored.mean);
    norm.var[..src.obs].copy_from_slice(&stored.var);
    norm.count = stored.count;
    Ok(())
}

/// The temperature stored in `from` (`log_alpha`).
pub fn log_alpha(from: &AgentTensors) -> Result<f64> {
    from.scalar("log_alpha")
}
