//! The configuration, read from TOML. `Config::default()` is the study's task set-up and
//! network with this project's objective, observation and learning defaults (the study's own setup
//! is the preset `assets/configs/study.toml`); every section rejects unknown keys, and
//! [`Config::validate`] rejects values out of range, each section checking its own keys.
//! Each section's field docs give the meaning, the unit and the default.
//!
//! One file per section: `robot`, `sim`, `task`, `env`, `agent`, `train`, `grasp`, `lay`, `randomize`,
//! `perception` (with `framing`, the camera pose it derives from the task's region when
//! none is given); `version` is the file's layout (`config_version`) and how a config saved
//! in an older layout loads.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod agent;
mod env;
pub mod framing;
mod grasp;
mod lay;
mod perception;
mod randomize;
mod robot;
mod sim;
mod task;
mod train;
mod version;

pub use agent::{AgentConfig, Algo, Reducer, TeacherAction};
pub use env::EnvConfig;
pub use grasp::{GraspConfig, PhaseObjective};
pub use lay::{Bond, LayConfig};
pub use perception::{
    DepthCameraConfig, DepthNoiseConfig, PerceptionConfig, PerceptionSource,
    MIN_BRICK_SIDE_DIFFERENCE_MM,
};
pub use randomize::RandomizeConfig;
pub use robot::{GripperMountConfig, MeshCollision, RobotConfig, DEFAULT_MOUNT_LINK};
pub use sim::SimConfig;
pub use task::{
    CollisionResponse, Objective, ObservationMode, RotationMetric, TaskConfig, TaskKind,
};
pub use train::{CurriculumConfig, TrainConfig, DEFAULT_EVAL_SEED};
pub use version::{Layout, CONFIG_VERSION};

/// Root of the configuration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Layout version of the file: every saved config carries this build's
    /// ([`CONFIG_VERSION`]); absent = 0, a file from before the key. A version newer than
    /// this build's is refused. A loaded config holds this build's version whatever its
    /// file said (a run's saved config in an older layout is migrated as it loads,
    /// [`Config::from_saved_toml`]). Default [`CONFIG_VERSION`].
    pub config_version: u32,
    /// Root seed: every random stream of a run derives from it. Default 0.
    pub seed: u64,
    /// `[robot]`: the arm and its collision meshes.
    pub robot: RobotConfig,
    /// `[sim]`: the physics.
    pub sim: SimConfig,
    /// `[task]`: which task, its target region, objective and observation.
    pub task: TaskConfig,
    /// `[env]`: the parallel worlds.
    pub env: EnvConfig,
    /// `[agent]`: the SAC agent's hyperparameters.
    pub agent: AgentConfig,
    /// `[train]`: the training schedule and budget.
    pub train: TrainConfig,
    /// `[grasp]`: the whole pick (`task.kind = "grasp"`); other tasks read none of it.
    pub grasp: GraspConfig,
    /// `[lay]`: the wall the lay task builds (`task.kind = "lay"`); other tasks read none of it.
    pub lay: LayConfig,
    /// `[perception]`: where the target pose comes from, the depth camera and its noise.
    pub perception: PerceptionConfig,
    /// `[randomize]`: per-episode perturbations of the pick's physics and sensing (off by
    /// default).
    pub randomize: RandomizeConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            config_version: CONFIG_VERSION,
            seed: 0,
            robot: RobotConfig::default(),
            sim: SimConfig::default(),
            task: TaskConfig::default(),
            env: EnvConfig::default(),
            agent: AgentConfig::default(),
            train: TrainConfig::default(),
            grasp: GraspConfig::default(),
            lay: LayConfig::default(),
            perception: PerceptionConfig::default(),
            randomize: RandomizeConfig::default(),
        }
    }
}

impl Config {
    /// Parse a config as written (`origin` names it in errors) and validate it: a key it
    /// leaves out takes this build's default. A run's saved config reads through
    /// [`Config::from_saved_toml`] instead.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let (_, cfg) = Self::parse_toml(text, origin)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Parse a config a run saved (its `config.toml`, a manifest's write-out of the
    /// defaults) and validate it, as the build that saved it ran it: an older layout is
    /// migrated ([`Config::as_saved`]).
    pub fn from_saved_toml(text: &str, origin: &str) -> Result<Self> {
        let (layout, cfg) = Self::parse_toml(text, origin)?;
        let cfg = cfg.as_saved(&layout, origin)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The layout `text` declares (refused when newer than this build's) and the config,
    /// unvalidated, holding this build's version.
    fn parse_toml(text: &str, origin: &str) -> Result<(Layout, Config)> {
        let parse_error = |e: toml::de::Error| Error::ConfigParse {
            path: origin.to_string(),
            message: crate::error::one_line(e.message()),
        };
        // The version first: a later build's file may hold keys this one does not know.
        let layout: Layout = toml::from_str(text).map_err(parse_error)?;
        layout.check(origin)?;
        let mut cfg: Config = toml::from_str(text).map_err(parse_error)?;
        cfg.config_version = CONFIG_VERSION;
        Ok((layout, cfg))
    }

    /// Read and validate a TOML file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("read config", path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// This config, read from a saved document of `layout` (`origin` names it in errors),
    /// as the build that saved it ran: the keys an older layout may lack take the values
    /// that build behaved with (see [`Layout`]). The result holds this build's version.
    pub fn as_saved(mut self, layout: &Layout, origin: &str) -> Result<Self> {
        layout.check(origin)?;
        version::migrate(&mut self, layout);
        self.config_version = CONFIG_VERSION;
        Ok(self)
    }

    /// The first key of the sections that define the problem a run learns (`[task]`,
    /// `[sim]`, `[grasp]`, `[lay]`, `[perception]`) whose value differs between `self` and
    /// `other`: `(key, self's value, other's)`; `None` when they agree. A resumed run must keep them
    /// (its budget, worlds, threads and robot files may change).
    pub fn problem_difference(&self, other: &Config) -> Option<(String, String, String)> {
        let (this, other) = (self.resolved(), other.resolved());
        let sections = [
            (
                "task",
                toml::Value::try_from(&this.task),
                toml::Value::try_from(&other.task),
            ),
            (
                "sim",
                toml::Value::try_from(this.sim),
                toml::Value::try_from(other.sim),
            ),
            (
                "grasp",
                toml::Value::try_from(&this.grasp),
                toml::Value::try_from(&other.grasp),
            ),
            (
                "lay",
                toml::Value::try_from(&this.lay),
                toml::Value::try_from(&other.lay),
            ),
            (
                "perception",
                toml::Value::try_from(&this.perception),
                toml::Value::try_from(&other.perception),
            ),
        ];
        sections.into_iter().find_map(|(name, a, b)| match (a, b) {
            (Ok(a), Ok(b)) => first_difference(name, &a, &b),
            // Plain data always serialises; were it ever not to, that section is not compared.
            _ => None,
        })
    }

    /// The first key (dotted, sections in order) whose value differs between `self` and
    /// `other`: `(key, value here, value there)`, `None` when the two are the same config.
    pub fn difference(&self, other: &Config) -> Option<(String, String, String)> {
        let (this, other) = (self.resolved(), other.resolved());
        match (toml::Value::try_from(&this), toml::Value::try_from(&other)) {
            (Ok(a), Ok(b)) => first_difference("", &a, &b),
            // Plain data always serialises; were it ever not to, nothing is compared.
            _ => None,
        }
    }

    /// This config with the values it derives from other keys written out: today the
    /// depth camera's pose, framed to the task's region where not given. What is saved
    /// and compared, so that a run keeps the pose it ran with whatever a later build
    /// would frame, and a pose given equal to the framed one is the same config.
    pub fn resolved(&self) -> Config {
        let mut c = self.clone();
        let (eye, look_at) = c.perception.camera.pose(&c.task);
        c.perception.camera.eye = Some(eye);
        c.perception.camera.look_at = Some(look_at);
        c
    }

    /// The configuration as TOML, [resolved](Config::resolved) (what a run folder saves).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(&self.resolved()).map_err(|e| Error::ConfigParse {
            path: "<serialise>".into(),
            message: e.to_string(),
        })
    }

    /// Reject values out of range with the key that is wrong: each section checks its
    /// own keys, given what it depends on in the others.
    pub fn validate(&self) -> Result<()> {
        self.sim.validate()?;
        self.task.validate(&self.sim)?;
        self.env.validate()?;
        self.perception.validate(&self.task)?;
        self.agent.validate()?;
        self.grasp.validate()?;
        self.lay.validate()?;
        self.randomize.validate()?;
        self.train.validate(&self.agent)
    }

    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        ((self.task.control_period_s / f64::from(self.sim.dt)).round() as usize).max(1)
    }
}

/// The one of `all` whose `name` is `s`, or an error naming `flag` and every choice.
fn parse_named<T: Copy>(
    all: &[T],
    name: fn(T) -> &'static str,
    s: &str,
    flag: &'static str,
) -> Result<T> {
    all.iter()
        .copied()
        .find(|v| name(*v) == s)
        .ok_or_else(|| Error::InvalidArgument {
            name: flag,
            reason: format!(
                "`{s}` is not one of {}",
                all.iter().map(|v| name(*v)).collect::<Vec<_>>().join(", ")
            ),
        })
}

/// The first key under `path` (`""` = the top level) whose values differ, with both
/// values.
fn first_difference(
    path: &str,
    a: &toml::Value,
    b: &toml::Value,
) -> Option<(String, String, String)> {
    match (a, b) {
        (toml::Value::Table(ta), toml::Value::Table(tb)) => {
            let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let sub = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (ta.get(k), tb.get(k)) {
                    (Some(x), Some(y)) => first_difference(&sub, x, y),
                    (x, y) => Some((sub, shown(x), shown(y))),
                }
            })
        }
        _ if a == b => None,
        _ => Some((path.to_string(), a.to_string(), b.to_string())),
    }
}

fn shown(v: Option<&toml::Value>) -> String {
    v.map_or("unset".into(), ToString::to_string)
}

// The check helpers every section's `validate` uses, so that a bad value is always
// reported the same way: the key, then the reason.

/// `$rule` (one of the `check_*` helpers) applied to each field of `$section` named in
/// the list, in order, each keyed `"$prefix.field"`: the key is spelled once, by the field.
macro_rules! check_fields {
    ($rule:ident, $section:expr, $prefix:literal, [$($field:ident),+ $(,)?]) => {
        [$((concat!($prefix, ".", stringify!($field)), $section.$field)),+]
            .into_iter()
            .try_for_each(|(key, v)| $rule(key, v))
    };
}
use check_fields;

fn check(ok: bool, key: &str, reason: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::config(key, reason()))
    }
}

/// `v` is finite and in the closed interval `[lo, hi]`.
fn check_within(key: &str, v: f64, [lo, hi]: [f64; 2]) -> Result<()> {
    check(v.is_finite() && (lo..=hi).contains(&v), key, || {
        format!("{v} must be in [{lo}, {hi}]")
    })
}

fn check_range(key: &str, r: [f64; 2]) -> Result<()> {
    check(
        r[0].is_finite() && r[1].is_finite() && r[0] <= r[1],
        key,
        || format!("range [{}, {}] is empty or not finite", r[0], r[1]),
    )
}

fn check_finite(key: &str, v: f64) -> Result<()> {
    check(v.is_finite(), key, || "must be finite".into())
}

fn check_positive(key: &str, v: f64) -> Result<()> {
    check(v.is_finite() && v > 0.0, key, || {
        format!("{v} must be positive")
    })
}

fn check_non_negative(key: &str, v: f64) -> Result<()> {
    check(v.is_finite() && v >= 0.0, key, || {
        format!("{v} must be >= 0")
    })
}

fn check_at_least<T: PartialOrd + std::fmt::Display>(key: &str, v: T, min: T) -> Result<()> {
    let ok = v >= min;
    check(ok, key, || format!("{v} must be at least {min}"))
}

/// Counts that size memory or threads get a ceiling, so a typo is an error naming the
/// key instead of an allocation abort, the out-of-memory killer or a hang.
fn check_at_most<T: PartialOrd + std::fmt::Display>(key: &str, v: T, max: T) -> Result<()> {
    let ok = v <= max;
    check(ok, key, || {
        format!("{v} is more than the {max} this build allows")
    })
}

/// The ceilings of [`check_at_most`].
pub mod limits {
    /// `sim.solver_iterations`.
    pub const SOLVER_ITERATIONS: usize = 1000;
    /// `env.worlds`.
    pub const WORLDS: usize = 4096;
    /// `env.threads`, `train.update_threads`.
    pub const THREADS: usize = 1024;
    /// Each width of `agent.hidden`.
    pub const HIDDEN_WIDTH: usize = 16_384;
    /// `agent.critics`.
    pub const CRITICS: usize = 64;
    /// `agent.batch_size`.
    pub const BATCH_SIZE: usize = 65_536;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn study_preset_is_the_study() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/configs/study.toml");
        let cfg = Config::load(&path).expect("study preset");
        assert_eq!(cfg.task.reward, Objective::Study);
        assert_eq!(cfg.task.observation, ObservationMode::Study);
        assert_eq!(cfg.agent.target_entropy_for(6), -6.0);
        assert_eq!((cfg.train.episodes, cfg.train.minutes), (15_000, 0.0));
        // Everything else is the study's as the defaults give it.
        let d = Config::default();
        assert_eq!(cfg.task.reward_distance_scale_mm, 250.0);
        assert_eq!((cfg.task.success_bonus, cfg.task.near_bonus), (0.2, 1.0));
        assert_eq!(cfg.agent.lr_start, d.agent.lr_start);
    }

    #[test]
    fn every_shipped_config_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/configs");
        let mut seen = 0;
        for dir in [root.clone(), root.join("recipes")] {
            for entry in std::fs::read_dir(&dir).expect("configs") {
                let p = entry.expect("entry").path();
                if p.extension().is_some_and(|e| e == "toml") {
                    Config::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    seen += 1;
                }
            }
        }
        assert!(seen >= 10, "{seen} configs");
    }

    #[test]
    fn default_round_trips_through_toml() {
        let cfg = Config::default();
        let text = cfg.to_toml().expect("serialise");
        let back = Config::from_toml_str(&text, "test").expect("parse");
        // What is saved is the resolved config (the camera pose written out).
        assert_eq!(cfg.resolved(), back);
        assert_eq!(back.resolved(), back);
    }

    #[test]
    fn unknown_key_is_rejected_with_its_name() {
        let err = Config::from_toml_str("[task]\nmax_stepz = 3\n", "t.toml").unwrap_err();
        assert!(err.to_string().contains("max_stepz"), "{err}");
    }

    #[test]
    fn bad_values_name_their_key() {
        for (text, key) in [
            (
                "[task]\nsuccess_distance_mm = -1.0\n",
                "task.success_distance_mm",
            ),
            (
                "[task]\ncorner_x_mm = [2000.0, 800.0]\n",
                "task.corner_x_mm",
            ),
            ("[env]\nworlds = 0\n", "env.worlds"),
            ("[sim]\ndt = 0.0\n", "sim.dt"),
            // Sizes that used to abort on allocation or hang.
            ("[env]\nworlds = 100000000\n", "env.worlds"),
            ("[env]\nthreads = 100000\n", "env.threads"),
            ("[agent]\nhidden = [4000000000, 8]\n", "agent.hidden[0]"),
            (
                "[sim]\nsolver_iterations = 4000000000\n",
                "sim.solver_iterations",
            ),
            ("[train]\nupdate_threads = 100000\n", "train.update_threads"),
            // It reported a made-up 0 % of no episodes.
            (
                "[train]\nfinal_eval_episodes = 0\n",
                "train.final_eval_episodes",
            ),
            (
                "[train.curriculum]\nlevels = 3\npromote_at = 0.0\n",
                "train.curriculum.promote_at",
            ),
            (
                "[train.curriculum]\nlevels = 3\nstart_distance_mm = -5.0\n",
                "train.curriculum.start_distance_mm",
            ),
            // Keyed by `check_fields!`, with each list's rule.
            (
                "[lay]\njoint_mm = 0.0\n",
                "`lay.joint_mm` is invalid: 0 must be positive",
            ),
            (
                "[lay]\nsettle_s = -1.0\n",
                "`lay.settle_s` is invalid: -1 must be >= 0",
            ),
            (
                "[task]\nobservation_fine_mm = 0.0\n",
                "`task.observation_fine_mm` is invalid: 0 must be positive",
            ),
            (
                "[task]\ncollision_penalty = -2.0\n",
                "`task.collision_penalty` is invalid: -2 must be >= 0",
            ),
        ] {
            let err = Config::from_toml_str(text, "t.toml").unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
    }
}
