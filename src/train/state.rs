//! The run's training state on disk: the schedule counters and `checkpoint/meta.json`
//! (format version, config, counters, the agent's meta block). The agent's tensors are
//! written first and stamped with the update and step counters, so a pair from two
//! different saves (a crash between the two renames) is detected on load instead of
//! silently mixed; the previous save's tensors are kept until the new `meta.json` is in
//! place, so such a cut falls back to the last complete save instead of losing the run.

use crate::agent::checkpoint::{write_tensors, AgentMeta, AgentTensors};
use crate::agent::{ActorPolicy, Normalizer, Sac};
use crate::config::{Config, Layout, TrainConfig};
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::policy::Policy;
use crate::run_dir;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Version of the checkpoint layout; bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;

/// Progress counters and schedule of a run.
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
    /// Level of the success-threshold curriculum (`train.curriculum`); 0 without one.
    #[serde(default)]
    pub curriculum_level: u32,
}

impl Counters {
    /// The counters of a new run under `t`.
    pub fn start(t: &TrainConfig) -> Self {
        Counters {
            next_eval_episode: t.eval_every_episodes,
            next_checkpoint_episode: t.checkpoint_every_episodes,
            ..Counters::default()
        }
    }

    /// Fraction of the episode and step budget of `t` done (the larger of the two),
    /// 0..1; 0 when neither is set. It drives the learning-rate schedule, so it never
    /// reads the clock.
    pub fn schedule_progress(&self, t: &TrainConfig) -> f64 {
        let mut f: f64 = 0.0;
        if t.episodes > 0 {
            f = f.max(self.episodes as f64 / t.episodes as f64);
        }
        if t.steps > 0 {
            f = f.max(self.env_steps as f64 / t.steps as f64);
        }
        f.min(1.0)
    }

    /// Fraction of the whole budget done, the time budget included, 0..1 (for display).
    pub fn progress(&self, t: &TrainConfig) -> f64 {
        let mut f = self.schedule_progress(t);
        if t.minutes > 0.0 {
            f = f.max(self.wall_time_s / (t.minutes * 60.0));
        }
        f.min(1.0)
    }

    /// Whether the budget of `t` is used up.
    pub fn finished(&self, t: &TrainConfig) -> bool {
        (t.episodes > 0 && self.episodes >= t.episodes)
            || (t.steps > 0 && self.env_steps >= t.steps)
            || (t.minutes > 0.0 && self.wall_time_s >= t.minutes * 60.0)
    }

    /// The stamp the tensor file carries, to be matched with `meta.json` on load.
    pub(crate) fn stamp(&self) -> Vec<(&'static str, String)> {
        vec![
            ("format_version", FORMAT_VERSION.to_string()),
            ("updates", self.updates.to_string()),
            ("env_steps", self.env_steps.to_string()),
        ]
    }
}

/// `checkpoint/meta.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub format_version: u32,
    /// The run's resolved configuration.
    pub config: Config,
    pub counters: Counters,
    /// Joints of the arm the agent acts on (the reach task: one action per joint);
    /// `None` for tasks without an arm and for checkpoints written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_dof: Option<usize>,
    #[serde(flatten)]
    pub resume: ResumeState,
    #[serde(flatten)]
    pub agent: AgentMeta,
}

/// The layout of the config a `meta.json` stores ([`Meta::config`]).
#[derive(Deserialize)]
struct StoredConfigLayout {
    config: Layout,
}

/// What the trainer holds beyond its counters that a resumed run needs to go on as
/// if it had not stopped. Each key is optional in `meta.json` (older checkpoints lack
/// them; the windows then start empty).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResumeState {
    /// The `metrics.csv` row (as its line, evaluation fields still empty) of a periodic
    /// evaluation that was running on its own thread when this checkpoint was written,
    /// of the agent saved here. A resume whose `metrics.csv` lacks that row (the process
    /// was killed before writing it) runs the evaluation again: same weights, same
    /// episodes, the same row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pending_eval_row: Option<String>,
    /// The sums of the evaluation period the checkpoint fell in, so far: a resume adds to
    /// them, and that period's row still covers its episodes from before the stop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<Period>,
    /// Outcomes of the run's last training episodes (the progress line's success rate).
    #[serde(default)]
    pub recent_successes: SuccessWindow,
    /// Outcomes of the last training episodes at the current curriculum level: the
    /// window that decides the next promotion.
    #[serde(default)]
    pub level_successes: SuccessWindow,
    /// Steps each training world's running episode had played: a resume carries those
    /// episodes on, so an episode budget ends where it would have without the stop.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub episode_steps: Vec<usize>,
    /// With `train.demo_handover_steps`: the step of its running episode at which each
    /// demonstration world hands over to the actor.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub handover_at: Vec<usize>,
}

/// Sums over one evaluation period, whose means make its `metrics.csv` row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Period {
    /// Training episodes finished (those of the demonstration worlds aside).
    pub episodes: u64,
    pub return_sum: f64,
    pub length_sum: f64,
    pub successes: u64,
    /// Gradient updates.
    pub updates: u64,
    pub actor_loss_sum: f64,
    pub qf_loss_sum: f64,
    pub alpha_sum: f64,
    /// Training wall time (summed over sessions, s) and env steps when the period began.
    pub start_wall: f64,
    pub start_steps: u64,
}

/// The outcomes of the last (at most [`SuccessWindow::LEN`]) training episodes, oldest
/// first. Saved as a string of `1` (success) and `0`, one character an episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SuccessWindow(VecDeque<bool>);

impl SuccessWindow {
    /// Episodes kept.
    pub const LEN: usize = 100;

    /// Add an episode's outcome, dropping the oldest once the window is full.
    pub fn push(&mut self, success: bool) {
        if self.0.len() == Self::LEN {
            self.0.pop_front();
        }
        self.0.push_back(success);
    }

    /// Episodes in the window.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Whether the window holds [`SuccessWindow::LEN`] episodes.
    pub fn is_full(&self) -> bool {
        self.0.len() == Self::LEN
    }

    /// Fraction of successes; `None` while empty.
    pub fn rate(&self) -> Option<f64> {
        let successes = self.0.iter().filter(|&&s| s).count();
        (!self.0.is_empty()).then(|| successes as f64 / self.0.len() as f64)
    }

    pub fn clear(&mut self) {
        self.0.clear();
    }
}

impl Serialize for SuccessWindow {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let text: String = self.0.iter().map(|&b| if b { '1' } else { '0' }).collect();
        s.serialize_str(&text)
    }
}

impl<'de> Deserialize<'de> for SuccessWindow {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        if text.len() > Self::LEN {
            return Err(serde::de::Error::custom(format!(
                "a success window holds at most {} episodes, not {}",
                Self::LEN,
                text.len()
            )));
        }
        text.chars()
            .map(|c| match c {
                '1' => Ok(true),
                '0' => Ok(false),
                other => Err(serde::de::Error::custom(format!(
                    "a success window is a string of 0 and 1, not `{other}`"
                ))),
            })
            .collect::<std::result::Result<VecDeque<bool>, _>>()
            .map(SuccessWindow)
    }
}

/// A checkpoint read from disk.
pub struct Checkpoint {
    pub dir: PathBuf,
    pub meta: Meta,
    pub tensors: AgentTensors,
}

/// Write the checkpoint of `sac` + `norm` into `run_dir/checkpoint/`: tensors first,
/// then the metadata.
pub fn save(
    run_dir: &Path,
    sac: &Sac,
    norm: &Normalizer,
    config: &Config,
    counters: Counters,
    resume: &ResumeState,
) -> Result<()> {
    let meta = Meta {
        format_version: FORMAT_VERSION,
        config: config.clone(),
        counters,
        arm_dof: (config.task.kind == crate::config::TaskKind::Reach).then_some(sac.act_dim),
        resume: resume.clone(),
        agent: AgentMeta::of(sac),
    };
    let tensors = run_dir::checkpoint_tensors(run_dir);
    let previous = run_dir::checkpoint_previous_tensors(run_dir);
    set_aside_last_complete_tensors(run_dir)?;
    write_tensors(&tensors, sac, norm, &counters.stamp())?;
    let path = run_dir::checkpoint_meta(run_dir);
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| Error::Json {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    write_atomic(&path, &json)?;
    match std::fs::remove_file(&previous) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(Error::io("remove", &previous, e))
        }
        _ => Ok(()),
    }
}

/// Move the tensors that pair with the `meta.json` on disk to
/// `agent.previous.safetensors`, so that a save cut before its new `meta.json` is in
/// place still leaves one complete pair, and leave no `agent.safetensors` behind.
///
/// After a complete save only `agent.safetensors` exists and it is the one moved. After
/// a cut save both files may exist, and either may be the good one: the cut came before
/// the new `meta.json` (the set-aside file pairs) or after it (the new file does). The
/// one that does not pair is removed, never moved over the one that does.
pub fn set_aside_last_complete_tensors(run_dir: &Path) -> Result<()> {
    let tensors = run_dir::checkpoint_tensors(run_dir);
    let previous = run_dir::checkpoint_previous_tensors(run_dir);
    if !tensors.is_file() {
        return Ok(());
    }
    let keep_previous =
        previous.is_file() && Checkpoint::load(run_dir).is_ok_and(|ck| ck.tensors.path == previous);
    if keep_previous {
        std::fs::remove_file(&tensors).map_err(|e| Error::io("remove", &tensors, e))
    } else {
        std::fs::rename(&tensors, &previous).map_err(|e| Error::io("rename", &tensors, e))
    }
}

impl Checkpoint {
    /// Read `run_dir/checkpoint/`, checking the format and that both files belong together.
    pub fn load(run_dir: &Path) -> Result<Self> {
        let dir = run_dir::checkpoint_dir(run_dir);
        let err = |path: &Path, reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let meta_path = run_dir::checkpoint_meta(run_dir);
        let tensors_path = run_dir::checkpoint_tensors(run_dir);
        let previous_path = run_dir::checkpoint_previous_tensors(run_dir);
        // Without agent.safetensors a set-aside previous file may still complete the pair.
        let present = |p: &PathBuf| p.is_file() || (p == &tensors_path && previous_path.is_file());
        for p in [&meta_path, &tensors_path] {
            if !present(p) {
                return Err(err(
                    p,
                    "missing (no checkpoint has been written to this run)".into(),
                ));
            }
        }
        let meta_text = std::fs::read(&meta_path).map_err(|e| Error::io("read", &meta_path, e))?;
        let not_meta = |e: serde_json::Error| {
            err(
                &meta_path,
                format!(
                    "not a valid checkpoint meta file: {}",
                    crate::error::one_line(&e.to_string())
                ),
            )
        };
        // The stored config's layout first: a later build's may hold keys this one lacks.
        let layout = serde_json::from_slice::<StoredConfigLayout>(&meta_text)
            .map_err(not_meta)?
            .config;
        let origin = meta_path.display().to_string();
        layout.check(&origin)?;
        let mut meta: Meta = serde_json::from_slice(&meta_text).map_err(not_meta)?;
        meta.config = meta.config.as_saved(&layout, &origin)?;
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
        let stamp = meta.counters.stamp();
        // The first stamp key that differs, with both values.
        let mismatch = |t: &AgentTensors| {
            stamp.iter().find_map(|(key, want)| {
                let got = t.header.get(*key);
                (got != Some(want)).then(|| format!("{key}: {got:?} vs {:?}", Some(want)))
            })
        };
        // A file that does not read (cut, damaged) is no pair either: the set-aside
        // file may still be one, and a save must not set the unreadable one aside over it.
        let current = if tensors_path.is_file() {
            match AgentTensors::read(&tensors_path) {
                Ok(t) => match mismatch(&t) {
                    None => {
                        return Ok(Checkpoint {
                            dir,
                            meta,
                            tensors: t,
                        })
                    }
                    Some(why) => Some(why),
                },
                Err(e) if previous_path.is_file() => Some(e.to_string()),
                Err(e) => return Err(e),
            }
        } else {
            None
        };
        // A save cut between its two renames: the tensors set aside still match.
        if previous_path.is_file() {
            let t = AgentTensors::read(&previous_path)?;
            if mismatch(&t).is_none() {
                return Ok(Checkpoint {
                    dir,
                    meta,
                    tensors: t,
                });
            }
        }
        Err(err(
            &dir,
            format!(
                "{} and {} come from different saves ({}); the last write was interrupted and no earlier pair is left",
                run_dir::CHECKPOINT_TENSORS,
                run_dir::CHECKPOINT_META,
                current.unwrap_or_else(|| "no tensors".into()),
            ),
        ))
    }

    /// Refuse an arm with another joint count than the one the agent was trained on.
    pub fn check_arm(&self, robot: &crate::robot::Robot) -> Result<()> {
        match self.meta.arm_dof {
            Some(dof) if dof != robot.dof() => Err(Error::Checkpoint {
                path: self.dir.clone(),
                reason: format!(
                    "the agent was trained on an arm with {dof} joints; the robot `{}` has {}: a checkpoint only loads into the arm it was trained on",
                    robot.name,
                    robot.dof()
                ),
            }),
            _ => Ok(()),
        }
    }

    /// The normaliser stored with the model (clip from the stored config).
    pub fn normalizer(&self) -> Result<Normalizer> {
        self.tensors
            .normalizer(self.meta.agent.obs_dim, &self.meta.config.agent)
    }

    /// A fresh agent (built from the stored config) with every tensor and optimiser state
    /// and the RNG position restored.
    pub fn agent(&self) -> Result<Sac> {
        let m = &self.meta;
        let mut sac = Sac::new(
            &m.config.agent,
            m.agent.obs_dim,
            m.agent.act_dim,
            m.config.seed,
        )?;
        self.restore_agent(&mut sac)?;
        Ok(sac)
    }

    /// Restore `sac` (built with the same config and dimensions) from the checkpoint.
    pub fn restore_agent(&self, sac: &mut Sac) -> Result<()> {
        self.tensors
            .restore_agent(sac, &self.meta.agent, self.meta.counters.updates)
    }
}

impl ActorPolicy {
    /// Load the actor and normaliser of the latest checkpoint of a run folder.
    pub fn from_run(run_dir: &Path) -> Result<(Config, Self)> {
        if !run_dir.is_dir() {
            return Err(Error::Run {
                path: run_dir.to_path_buf(),
                reason: "no such run folder".into(),
            });
        }
        let ck = Checkpoint::load(run_dir)?;
        // The stored config names the robot; its file may have changed since.
        if ck.meta.arm_dof.is_some() {
            ck.check_arm(&crate::robot::Robot::from_config(&ck.meta.config.robot)?)?;
        }
        let cfg = ck.meta.config;
        let dims = (ck.meta.agent.obs_dim, ck.meta.agent.act_dim);
        let policy = ActorPolicy::from_tensors(&ck.tensors, &cfg.agent, dims, cfg.seed)?;
        Ok((cfg, policy))
    }
}

/// Load the trained policy of `run_dir` (its latest checkpoint) and the run's config.
/// The policy takes raw observations and normalises them with the statistics saved
/// with the model (frozen).
pub fn load_policy(run_dir: &Path) -> Result<(Config, Box<dyn Policy>)> {
    let (cfg, p) = ActorPolicy::from_run(run_dir)?;
    Ok((cfg, Box::new(p)))
}

#[cfg(test)]
mod tests {
    use super::SuccessWindow;

    #[test]
    fn a_success_window_keeps_the_last_hundred_and_reads_back_what_it_wrote() {
        let mut w = SuccessWindow::default();
        assert_eq!(w.rate(), None);
        for i in 0..150 {
            w.push(i % 4 == 0);
        }
        assert!(w.is_full() && w.len() == SuccessWindow::LEN);
        // Episodes 50..150: 25 of them are multiples of 4.
        assert_eq!(w.rate(), Some(0.25));
        let json = serde_json::to_string(&w).expect("json");
        assert_eq!(json.len(), SuccessWindow::LEN + 2);
        assert_eq!(
            serde_json::from_str::<SuccessWindow>(&json).expect("back"),
            w
        );
    }

    #[test]
    fn a_malformed_success_window_is_refused_by_what_is_wrong() {
        let err = serde_json::from_str::<SuccessWindow>("\"01x\"").expect_err("x");
        assert!(err.to_string().contains("not `x`"), "{err}");
        let long = format!("\"{}\"", "1".repeat(101));
        let err = serde_json::from_str::<SuccessWindow>(&long).expect_err("too long");
        assert!(err.to_string().contains("at most 100"), "{err}");
    }
}
