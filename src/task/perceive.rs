//! How well the depth camera sees the held-out targets: the pose error of each
//! episode's estimate against the true brick, without running a policy.

use super::{grasp_rotation, rotation_error, Task};
use crate::config::{Config, PerceptionSource, RotationMetric};
use crate::distribution::Distribution;
use crate::env::Env;
use crate::error::Result;
use crate::perception::{symmetry, DepthSensor, Located};
use crate::seed::episode_seed;
use crate::trajectory::{BodyVisual, Frame};
use nalgebra::{Isometry3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

/// What the depth camera found at the start of an episode, and the pose the task aims
/// the tool at because of it.
#[derive(Clone, Debug)]
pub struct Perceived {
    pub located: Located,
    /// The target pose the policy observes: the grasp offset on the estimated brick, or
    /// (brick not found) the tool's own pose, so no episode aims at a made-up pose.
    pub observed: Isometry3<f64>,
    /// Wall time of the estimate, s (rendering excluded).
    pub seconds: f64,
    /// Time the estimating thread ran on its core, s.
    pub cpu_seconds: f64,
}

impl Perceived {
    pub fn found(&self) -> bool {
        matches!(self.located, Located::Found(_))
    }
}

/// The one depth-camera reader of every task: `sensor` looks at `bodies` posed as in
/// `frame`; the target is `offset` (m, brick frame) on the brick it found, turned as the
/// grasp frame is, else `blind` (the tool's pose).
pub(crate) fn perceive(
    sensor: &DepthSensor,
    bodies: &[BodyVisual],
    frame: &Frame,
    offset: &Vector3<f64>,
    blind: Isometry3<f64>,
) -> Perceived {
    let (located, seconds, cpu_seconds) = sensor.locate(bodies, frame);
    let observed = match &located {
        Located::Found(est) => {
            est.brick * Isometry3::from_parts(Translation3::from(*offset), grasp_rotation())
        }
        Located::NotFound(_) => blind,
    };
    Perceived {
        located,
        observed,
        seconds,
        cpu_seconds,
    }
}

/// The estimate of one held-out episode against the truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerceptionOutcome {
    pub episode: usize,
    pub found: bool,
    /// Why nothing was found (empty when found).
    pub reason: String,
    /// Target grasp pose the policy observes against the true one: distance, mm, and
    /// geodesic angle, deg (after the task's symmetry resolution).
    pub grasp_mm: f64,
    pub grasp_deg: f64,
    /// The box itself, independent of its symmetries: centre distance, mm, and the
    /// angle between its axes modulo the half turns, deg.
    pub centre_mm: f64,
    pub axes_deg: f64,
    /// Segmentation and fit, ms (rendering excluded): wall time, and the time the
    /// estimating thread ran on its core.
    pub estimate_ms: f64,
    pub estimate_cpu_ms: f64,
}

impl PerceptionOutcome {
    /// From an env that has just been reset with a sensor attached (`None` without one).
    pub fn of(env: &dyn Task, episode: usize) -> Option<PerceptionOutcome> {
        let perceived = env.perceived()?;
        let (located, seconds, cpu_seconds) =
            (&perceived.located, perceived.seconds, perceived.cpu_seconds);
        let truth = env.target()?;
        let half_extents = env.brick_half_extents_m()?;
        let nan = f64::NAN;
        Some(match located {
            Located::NotFound(why) => PerceptionOutcome {
                episode,
                found: false,
                reason: why.clone(),
                grasp_mm: nan,
                grasp_deg: nan,
                centre_mm: nan,
                axes_deg: nan,
                estimate_ms: seconds * 1e3,
                estimate_cpu_ms: cpu_seconds * 1e3,
            },
            Located::Found(est) => {
                let grasp = perceived.observed;
                let half = Vector3::from(half_extents);
                let true_centre = truth.brick * nalgebra::Point3::from(half);
                PerceptionOutcome {
                    episode,
                    found: true,
                    reason: String::new(),
                    grasp_mm: (grasp.translation.vector - truth.grasp.translation.vector).norm()
                        * 1e3,
                    grasp_deg: rotation_error(
                        RotationMetric::Geodesic,
                        &grasp.rotation,
                        &truth.grasp.rotation,
                    )
                    .to_degrees(),
                    centre_mm: (est.centre.translation.vector - true_centre.coords).norm() * 1e3,
                    axes_deg: symmetry::angle_modulo_symmetry(
                        &est.centre.rotation,
                        &truth.brick.rotation,
                    )
                    .to_degrees(),
                    estimate_ms: seconds * 1e3,
                    estimate_cpu_ms: cpu_seconds * 1e3,
                }
            }
        })
    }
}

/// Pose errors over a set of episodes (found ones only) and how many were not found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerceptionSummary {
    pub episodes: usize,
    pub not_found: usize,
    pub grasp_mm: Distribution,
    pub grasp_deg: Distribution,
    pub centre_mm: Distribution,
    pub axes_deg: Distribution,
    pub estimate_ms: Distribution,
    pub estimate_cpu_ms: Distribution,
}

impl PerceptionSummary {
    pub fn from_outcomes(outcomes: &[PerceptionOutcome]) -> Self {
        let col = |f: &dyn Fn(&PerceptionOutcome) -> f64| -> Distribution {
            let v: Vec<f64> = outcomes.iter().filter(|o| o.found).map(f).collect();
            Distribution::of(&v)
        };
        PerceptionSummary {
            episodes: outcomes.len(),
            not_found: outcomes.iter().filter(|o| !o.found).count(),
            grasp_mm: col(&|o| o.grasp_mm),
            grasp_deg: col(&|o| o.grasp_deg),
            centre_mm: col(&|o| o.centre_mm),
            axes_deg: col(&|o| o.axes_deg),
            estimate_ms: Distribution::of(
                &outcomes.iter().map(|o| o.estimate_ms).collect::<Vec<_>>(),
            ),
            estimate_cpu_ms: Distribution::of(
                &outcomes
                    .iter()
                    .map(|o| o.estimate_cpu_ms)
                    .filter(|t| t.is_finite())
                    .collect::<Vec<_>>(),
            ),
        }
    }

    /// A few human-readable lines.
    pub fn to_text(&self) -> String {
        let d = Distribution::median_p90_max;
        format!(
            "perception (depth camera): {} episodes, brick not found in {}\n  target position error (mm): {}\n  target rotation error (deg): {}\n  box centre error (mm):      {}\n  box axes error, modulo symmetry (deg): {}\n  estimate time (ms, rendering excluded), wall: {}\n  estimate time (ms, rendering excluded), on the CPU: {}",
            self.episodes,
            self.not_found,
            d(&self.grasp_mm),
            d(&self.grasp_deg),
            d(&self.centre_mm),
            d(&self.axes_deg),
            d(&self.estimate_ms),
            d(&self.estimate_cpu_ms)
        )
    }
}

/// The depth camera's estimate on held-out episodes `episodes` of `eval_seed`, with
/// `cfg`'s perception settings (source forced to depth), one env at a time.
pub fn measure_perception(
    cfg: &Config,
    eval_seed: u64,
    episodes: std::ops::Range<usize>,
) -> Result<Vec<PerceptionOutcome>> {
    let mut cfg = cfg.clone();
    cfg.perception.source = PerceptionSource::Depth;
    let make = super::env_factory(&cfg)?;
    let mut out = Vec::with_capacity(episodes.len());
    for k in episodes {
        let mut env = make(episode_seed(eval_seed, k))?;
        env.reset();
        if let Some(o) = PerceptionOutcome::of(&env, k) {
            out.push(o);
        }
    }
    Ok(out)
}
