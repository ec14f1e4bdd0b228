//! The replay buffer on disk: its stored transitions in one safetensors file, so a
//! resumed run goes on learning from the data it had instead of re-warming an empty
//! buffer.
//!
//! What is written is the ring itself (and, for a hindsight buffer, the goals, step flags
//! and episode bounds of every slot), with the write position and the insertion count
//! in the header. Steps of episodes still running (a hindsight buffer's staging lists,
//! an n-step buffer's queues) are not: a resumed run's worlds start new episodes, so
//! those steps would never be completed.
//!
//! Tensors (n = stored transitions, o / a / g = observation / action / goal length):
//!
//! ```text
//! obs, next_obs [n, o] F32   actions [n, a] F32   rewards, terminated, discount [n, 1] F32
//! hindsight only: achieved_before, achieved_after, desired [n, g] F32,
//!   info_flags [n, 4] U8 (success, collision, joint_limit, unstable),
//!   info_errors [n, 2] F32 (distance_mm, rotation_deg), inserted, episode_end [n, 1] U64
//! ```

use super::{Hindsight, ReplayBuffer};
use crate::agent::checkpoint::{read_stamped_header, stamped_header};
use crate::env::StepInfo;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use bytemuck::cast_slice;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use std::path::Path;

/// Value of the `format` entry in the file's header.
pub const REPLAY_FORMAT: &str = "brickgrasp-replay-1";

// The file holds the host's bytes as they are; safetensors is little-endian.
const _: () = assert!(cfg!(target_endian = "little"));

/// Flags of a [`StepInfo`], in the order of the `info_flags` columns.
fn info_flags(i: &StepInfo) -> [u8; 4] {
    [i.success, i.collision, i.joint_limit, i.unstable].map(u8::from)
}

/// A step info from its `info_flags` row and `info_errors` row.
fn step_info(flags: &[u8], errors: &[f32]) -> StepInfo {
    StepInfo {
        success: flags[0] != 0,
        collision: flags[1] != 0,
        joint_limit: flags[2] != 0,
        unstable: flags[3] != 0,
        distance_mm: errors[0],
        rotation_deg: errors[1],
    }
}

/// The values of a little-endian F32 tensor's bytes.
fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// The values of a little-endian U64 tensor's bytes.
fn u64s(bytes: &[u8]) -> Vec<u64> {
    bytes
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect()
}

/// One column of the file as it is written: every column is `[transitions, width]`.
struct Column<'a> {
    name: &'static str,
    dtype: Dtype,
    shape: [usize; 2],
    bytes: &'a [u8],
}

impl<'a> Column<'a> {
    fn bytes(name: &'static str, dtype: Dtype, shape: [usize; 2], bytes: &'a [u8]) -> Self {
        Column {
            name,
            dtype,
            shape,
            bytes,
        }
    }

    /// `n` rows of `width` f32 values.
    fn f32(name: &'static str, n: usize, width: usize, values: &'a [f32]) -> Self {
        Column::bytes(name, Dtype::F32, [n, width], cast_slice(values))
    }
}

/// What [`ReplayBuffer::restore`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Restored {
    /// The buffer now holds this many transitions from the file.
    Loaded(usize),
    /// The file belongs to another save (its stamp differs, e.g. the last checkpoint's
    /// write was cut between the agent and the replay file): the buffer is unchanged.
    /// The text says which entry differs.
    OtherSave(String),
}

impl ReplayBuffer {
    /// Write the stored transitions to `path` atomically (temp file, then rename), with
    /// `stamp` in the header so a reader can tell which checkpoint they belong to.
    /// Staged or queued steps of running episodes are left out (see the module docs).
    pub fn save(&self, path: &Path, stamp: &[(&str, String)]) -> Result<()> {
        let n = self.len();
        let (o, a) = (self.obs_dim, self.act_dim);
        let goal_dim = self.hindsight.as_ref().map_or(0, |h| h.goal_dim);
        let mut header = stamped_header(REPLAY_FORMAT, stamp);
        header.extend([
            ("capacity".to_string(), self.capacity.to_string()),
            ("obs_dim".to_string(), o.to_string()),
            ("act_dim".to_string(), a.to_string()),
            ("goal_dim".to_string(), goal_dim.to_string()),
            ("pos".to_string(), self.pos.to_string()),
        ]);
        let err = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let flags: Vec<u8>;
        let errors: Vec<f32>;
        let mut columns = vec![
            Column::f32("obs", n, o, &self.obs),
            Column::f32("next_obs", n, o, &self.next_obs),
            Column::f32("actions", n, a, &self.actions),
            Column::f32("rewards", n, 1, &self.rewards),
            Column::f32("terminated", n, 1, &self.terminated),
            Column::f32("discount", n, 1, &self.discount),
        ];
        if let Some(labels) = &self.teacher {
            columns.push(Column::f32("teacher", n, a, labels));
        }
        if let Some(h) = &self.hindsight {
            header.insert("written".into(), h.written.to_string());
            flags = h.infos.iter().flat_map(info_flags).collect();
            errors = h
                .infos
                .iter()
                .flat_map(|i| [i.distance_mm, i.rotation_deg])
                .collect();
            let g = h.goal_dim;
            columns.extend([
                Column::f32("achieved_before", n, g, &h.achieved_before),
                Column::f32("achieved_after", n, g, &h.achieved_after),
                Column::f32("desired", n, g, &h.desired),
                Column::bytes("info_flags", Dtype::U8, [n, 4], &flags),
                Column::f32("info_errors", n, 2, &errors),
                Column::bytes("inserted", Dtype::U64, [n, 1], cast_slice(&h.inserted)),
                Column::bytes(
                    "episode_end",
                    Dtype::U64,
                    [n, 1],
                    cast_slice(&h.episode_end),
                ),
            ]);
        }
        let views = columns
            .into_iter()
            .map(|c| {
                TensorView::new(c.dtype, c.shape.to_vec(), c.bytes)
                    .map(|v| (c.name, v))
                    .map_err(|e| err(format!("replay column `{}`: {e}", c.name)))
            })
            .collect::<Result<Vec<_>>>()?;
        let bytes = safetensors::serialize(views, Some(header))
            .map_err(|e| err(format!("serialise the replay buffer: {e}")))?;
        write_atomic(path, &bytes)
    }

    /// Replace this buffer's contents with those saved at `path`, if the file carries
    /// `stamp` (it was written with the checkpoint being resumed); otherwise leave the
    /// buffer as it is and say so. The buffer must have been built as the saved one was
    /// (capacity, observation, action and goal lengths); anything else, or a damaged
    /// file, is an [`Error::Checkpoint`] naming the file. Staged and queued steps are
    /// cleared.
    pub fn restore(&mut self, path: &Path, stamp: &[(&str, String)]) -> Result<Restored> {
        let err = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
        let header = read_stamped_header(&bytes, path, REPLAY_FORMAT, "file")?;
        if let Some((key, want)) = stamp.iter().find(|(k, v)| header.get(*k) != Some(v)) {
            return Ok(Restored::OtherSave(format!(
                "{key} {} here, {want} in the checkpoint",
                header.get(*key).map_or("missing", String::as_str)
            )));
        }
        let number = |key: &str| -> Result<u64> {
            header
                .get(key)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| err(format!("header entry `{key}` is missing or not a number")))
        };
        let goal_dim = self.hindsight.as_ref().map_or(0, |h| h.goal_dim);
        for (key, want) in [
            ("capacity", self.capacity),
            ("obs_dim", self.obs_dim),
            ("act_dim", self.act_dim),
            ("goal_dim", goal_dim),
        ] {
            let got = number(key)?;
            if got != want as u64 {
                return Err(err(format!(
                    "saved with {key} = {got}, this buffer has {want}"
                )));
            }
        }
        let pos = number("pos")? as usize;
        let tensors = SafeTensors::deserialize(&bytes)
            .map_err(|e| err(format!("cannot read tensors: {e}")))?;
        let n = tensors
            .tensor("rewards")
            .map_err(|e| err(format!("column `rewards`: {e}")))?
            .shape()
            .first()
            .copied()
            .unwrap_or(0);
        if n > self.capacity || pos >= self.capacity.max(1) || (n < self.capacity && pos != 0) {
            return Err(err(format!(
                "{n} transitions at position {pos} do not fit a ring of {}",
                self.capacity
            )));
        }
        let column = |name: &str, dtype: Dtype, shape: &[usize]| -> Result<&[u8]> {
            let t = tensors
                .tensor(name)
                .map_err(|e| err(format!("column `{name}`: {e}")))?;
            if t.dtype() != dtype || t.shape() != shape {
                return Err(err(format!(
                    "column `{name}` is {:?} {:?}, expected {dtype:?} {shape:?}",
                    t.dtype(),
                    t.shape()
                )));
            }
            Ok(t.data())
        };
        let (o, a) = (self.obs_dim, self.act_dim);
        let obs = f32s(column("obs", Dtype::F32, &[n, o])?);
        let next_obs = f32s(column("next_obs", Dtype::F32, &[n, o])?);
        let actions = f32s(column("actions", Dtype::F32, &[n, a])?);
        let rewards = f32s(column("rewards", Dtype::F32, &[n, 1])?);
        let terminated = f32s(column("terminated", Dtype::F32, &[n, 1])?);
        let discount = f32s(column("discount", Dtype::F32, &[n, 1])?);
        let teacher = match &self.teacher {
            Some(_) => Some(f32s(column("teacher", Dtype::F32, &[n, a])?)),
            None => None,
        };
        let hindsight = match &self.hindsight {
            None => None,
            Some(h) => Some(read_hindsight(h, n, self.capacity, &number, &column, &err)?),
        };
        // Everything is read and checked: only now replace the contents.
        self.obs = obs;
        self.next_obs = next_obs;
        self.actions = actions;
        self.rewards = rewards;
        self.terminated = terminated;
        self.discount = discount;
        if teacher.is_some() {
            self.teacher = teacher;
        }
        self.pos = pos;
        if hindsight.is_some() {
            self.hindsight = hindsight;
        }
        if let Some(ns) = self.n_step.as_mut() {
            ns.queues.clear();
        }
        Ok(Restored::Loaded(n))
    }
}

/// Reads a saved column by name, checking its dtype and shape.
type ColumnReader<'a> = dyn Fn(&str, Dtype, &[usize]) -> Result<&'a [u8]> + 'a;

/// The hindsight columns of a saved buffer of `n` transitions in a ring of `capacity`,
/// for the buffer whose relabelling settings are `h`; `number` reads a header entry,
/// `column` a checked column, `err` names the file in an error.
fn read_hindsight<'a>(
    h: &Hindsight,
    n: usize,
    capacity: usize,
    number: &dyn Fn(&str) -> Result<u64>,
    column: &ColumnReader<'a>,
    err: &dyn Fn(String) -> Error,
) -> Result<Hindsight> {
    let g = h.goal_dim;
    let written = number("written")?;
    let inserted = u64s(column("inserted", Dtype::U64, &[n, 1])?);
    let episode_end = u64s(column("episode_end", Dtype::U64, &[n, 1])?);
    // Relabelling draws from `inserted..episode_end`: a bad pair would index
    // past the episode, so check every slot.
    let cap = capacity as u64;
    let bad = (0..n).find(|&i| {
        let (from, end) = (inserted[i], episode_end[i]);
        from % cap != i as u64 || end <= from || end > written
    });
    if let Some(i) = bad {
        return Err(err(format!(
            "slot {i}: episode bounds {}..{} do not fit {written} insertions",
            inserted[i], episode_end[i]
        )));
    }
    let flags = column("info_flags", Dtype::U8, &[n, 4])?;
    let errors = f32s(column("info_errors", Dtype::F32, &[n, 2])?);
    Ok(Hindsight {
        goal_dim: g,
        k: h.k,
        achieved_before: f32s(column("achieved_before", Dtype::F32, &[n, g])?),
        achieved_after: f32s(column("achieved_after", Dtype::F32, &[n, g])?),
        desired: f32s(column("desired", Dtype::F32, &[n, g])?),
        infos: flags
            .chunks_exact(4)
            .zip(errors.chunks_exact(2))
            .map(|(f, e)| step_info(f, e))
            .collect(),
        inserted,
        episode_end,
        written,
        staging: Vec::new(),
        scratch_goal: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::replay::Acted;
    use crate::agent::Normalizer;
    use crate::env::point::PointReach;
    use crate::env::{Env, VecStep};
    use crate::seed::Rng;
    use rand::SeedableRng;

    fn stamp(updates: u64) -> Vec<(&'static str, String)> {
        vec![("updates", updates.to_string())]
    }

    /// Every column of `n` batches of 16 drawn with a fresh RNG of seed 7.
    fn draws(rb: &mut ReplayBuffer, env: Option<&dyn Env>, n: usize) -> Vec<Vec<f32>> {
        let norm = Normalizer::new(rb.obs_dim, None);
        let mut rng = Rng::seed_from_u64(7);
        let mut out = Vec::new();
        for _ in 0..n {
            let b = match env {
                Some(env) => rb.sample_relabelled(&mut rng, 16, &norm, env),
                None => rb.sample(&mut rng, 16, &norm),
            }
            .expect("sample");
            for t in [&b.obs, &b.actions, &b.rewards, &b.next_obs, &b.not_done] {
                out.push(t.flatten_all().expect("f").to_vec1().expect("v"));
            }
        }
        out
    }

    /// One step of `worlds` 2-D point worlds; world `w` at step `t` is at `x = t + w / 10`,
    /// its goal at 5; episodes of world `w` last `3 + w` steps.
    fn point_steps(worlds: usize, t: usize) -> (Vec<f32>, Vec<f32>, VecStep) {
        let mut obs = Vec::new();
        let mut step = VecStep::default();
        for w in 0..worlds {
            let x = t as f32 + w as f32 / 10.0;
            obs.extend([x, 5.0]);
            step.next_obs.extend([x + 1.0, 5.0]);
            step.rewards.push(-(5.0 - x - 1.0f32).abs());
            step.terminated.push(false);
            step.truncated.push((t + 1).is_multiple_of(3 + w));
            step.infos.push(StepInfo {
                distance_mm: x * 3.0,
                rotation_deg: x,
                joint_limit: t.is_multiple_of(2),
                ..StepInfo::default()
            });
            step.finished.push(None);
            step.achieved_before.push(x);
            step.achieved_after.push(x + 1.0);
            step.desired.push(5.0);
        }
        step.obs = step.next_obs.clone();
        let actions = (0..worlds).map(|w| w as f32).collect();
        (obs, actions, step)
    }

    /// A plain buffer of `capacity` 2-D transitions after `pushes` distinct ones.
    fn ring(capacity: usize, pushes: usize) -> ReplayBuffer {
        let mut rb = ReplayBuffer::new(capacity, 2, 1);
        for i in 0..pushes {
            let x = i as f32;
            rb.push(&[x, -x], &[x / 2.0], x, &[x + 1.0, 0.0], i % 7 == 0)
                .expect("push");
        }
        rb
    }

    #[test]
    fn a_saved_teacher_buffer_keeps_its_labels_and_an_unlabelled_file_is_refused() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("replay.safetensors");
        let mut rb = ReplayBuffer::new(6, 2, 1).with_teacher();
        for t in 0..9 {
            let (obs, actions, step) = point_steps(1, t);
            let labels = [-(t as f32)];
            let acted = Acted {
                obs: &obs,
                actions: &actions,
                teacher: Some(&labels),
            };
            rb.push_acted(acted, &step).expect("push");
        }
        rb.save(&path, &stamp(2)).expect("save");
        let mut back = ReplayBuffer::new(6, 2, 1).with_teacher();
        back.restore(&path, &stamp(2)).expect("restore");
        let labels = |rb: &mut ReplayBuffer| -> Vec<f32> {
            let norm = Normalizer::new(2, None);
            let b = rb
                .sample(&mut Rng::seed_from_u64(3), 16, &norm)
                .expect("sample");
            b.teacher
                .expect("labels")
                .flatten_all()
                .expect("f")
                .to_vec1()
                .expect("v")
        };
        assert_eq!(labels(&mut back), labels(&mut rb));
        // A file saved without labels cannot fill a buffer that needs them.
        ring(6, 9).save(&path, &stamp(2)).expect("save");
        let e = back
            .restore(&path, &stamp(2))
            .expect_err("no labels")
            .to_string();
        assert!(e.contains("column `teacher`"), "{e}");
    }

    #[test]
    fn a_saved_ring_draws_the_same_batches_after_restore() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("replay.safetensors");
        // Wrapped around: 25 transitions into 10 slots.
        let mut rb = ring(10, 25);
        rb.save(&path, &stamp(3)).expect("save");
        let mut back = ReplayBuffer::new(10, 2, 1);
        assert_eq!(
            back.restore(&path, &stamp(3)).expect("restore"),
            Restored::Loaded(10)
        );
        assert_eq!((back.len(), back.pos), (rb.len(), rb.pos));
        assert_eq!(draws(&mut back, None, 4), draws(&mut rb, None, 4));
        // An empty buffer saves and restores too.
        let empty = ReplayBuffer::new(10, 2, 1);
        empty.save(&path, &stamp(0)).expect("save empty");
        let mut back = ReplayBuffer::new(10, 2, 1);
        assert_eq!(
            back.restore(&path, &stamp(0)).expect("restore"),
            Restored::Loaded(0)
        );
        assert!(back.is_empty());
    }

    #[test]
    fn a_saved_hindsight_buffer_relabels_the_same_way_and_drops_running_episodes() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("replay.safetensors");
        let env = PointReach::new(1, 50, Rng::seed_from_u64(0));
        let mut rb = ReplayBuffer::with_hindsight(40, 2, 1, 1, 4);
        for t in 0..30 {
            let (obs, actions, step) = point_steps(3, t);
            rb.push_step(&obs, &actions, &step).expect("push");
        }
        assert!(
            rb.staged() > 0 && rb.len() == 40,
            "wrapped, with episodes running"
        );
        rb.save(&path, &stamp(9)).expect("save");
        let mut back = ReplayBuffer::with_hindsight(40, 2, 1, 1, 4);
        assert_eq!(
            back.restore(&path, &stamp(9)).expect("restore"),
            Restored::Loaded(40)
        );
        assert_eq!(back.staged(), 0);
        let bookkeeping = |rb: &ReplayBuffer| {
            let h = rb.hindsight.as_ref().expect("hindsight");
            (
                h.inserted.clone(),
                h.episode_end.clone(),
                h.written,
                h.infos.clone(),
            )
        };
        assert_eq!(bookkeeping(&back), bookkeeping(&rb));
        assert_eq!(
            draws(&mut back, Some(&env), 6),
            draws(&mut rb, Some(&env), 6)
        );
        // The restored buffer goes on: the next episodes land after the saved ones.
        let written = bookkeeping(&back).2;
        for t in 30..40 {
            let (obs, actions, step) = point_steps(3, t);
            back.push_step(&obs, &actions, &step)
                .expect("push after restore");
        }
        assert!(bookkeeping(&back).2 > written);
        assert_eq!(
            draws(&mut back, Some(&env), 1).len(),
            5,
            "still draws after the ring moved on"
        );
    }

    #[test]
    fn another_save_leaves_the_buffer_and_a_bad_file_is_one_line_naming_it() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("replay.safetensors");
        ring(8, 5).save(&path, &stamp(3)).expect("save");
        let mut other = ring(8, 1);
        match other.restore(&path, &stamp(4)).expect("read") {
            Restored::OtherSave(why) => assert!(why.contains("updates 3"), "{why}"),
            r => panic!("{r:?}"),
        }
        assert_eq!(other.len(), 1, "left as it was");
        // Built otherwise than the saved buffer.
        for (mut wrong, key) in [
            (ReplayBuffer::new(8, 3, 1), "obs_dim"),
            (ReplayBuffer::new(9, 2, 1), "capacity"),
            (ReplayBuffer::with_hindsight(8, 2, 1, 1, 4), "goal_dim"),
        ] {
            let e = wrong.restore(&path, &stamp(3)).expect_err(key).to_string();
            assert!(e.contains(key) && e.contains("replay.safetensors"), "{e}");
        }
        // Cut off, or not a replay file at all.
        let bytes = std::fs::read(&path).expect("read");
        for damaged in [&bytes[..bytes.len() - 7], &bytes[..5], b"junk".as_slice()] {
            std::fs::write(&path, damaged).expect("write");
            let e = other.restore(&path, &stamp(3)).expect_err("damaged");
            let text = e.to_string();
            assert!(matches!(e, Error::Checkpoint { .. }), "{text}");
            assert!(
                text.contains("replay.safetensors") && !text.contains('\n'),
                "{text}"
            );
        }
        assert_eq!(other.len(), 1);
    }
}
