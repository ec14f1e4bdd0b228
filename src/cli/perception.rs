//! `--perception depth` in `eval` (the pose errors of the held-out set) and `render`
//! (what the camera saw, as a still).

use anyhow::{Context, Result};
use brickgrasp::config::{Config, PerceptionSource};
use brickgrasp::env::Env;
use brickgrasp::fsutil::write_atomic;
use brickgrasp::perception::{visual, DepthSensor, Located};
use brickgrasp::task::{self, Drawn, PerceptionSummary, Task};
use std::path::Path;

/// The depth camera's pose errors on held-out episodes `0..episodes`, written to
/// `out/perception.csv` and `out/perception.json`.
pub fn measure(cfg: &Config, seed: u64, episodes: usize, out: &Path) -> Result<PerceptionSummary> {
    let outcomes = task::measure_perception(cfg, seed, 0..episodes)?;
    let summary = PerceptionSummary::from_outcomes(&outcomes);
    let mut csv = String::from(
        "episode,found,grasp_mm,grasp_deg,centre_mm,axes_deg,estimate_ms,estimate_cpu_ms,reason\n",
    );
    for o in &outcomes {
        csv.push_str(&brickgrasp::fsutil::csv_line(&[
            &o.episode,
            &u8::from(o.found),
            &o.grasp_mm,
            &o.grasp_deg,
            &o.centre_mm,
            &o.axes_deg,
            &o.estimate_ms,
            &o.estimate_cpu_ms,
            &format_args!("\"{}\"", o.reason.replace('"', "'")),
        ]));
    }
    write_atomic(&out.join("perception.csv"), csv.as_bytes())?;
    let json = serde_json::to_string_pretty(&summary)?;
    write_atomic(&out.join("perception.json"), json.as_bytes())?;
    Ok(summary)
}

/// Held-out episode `episode` as the depth camera sees it at the start: the colour
/// image beside the colour-mapped depth with the fitted box drawn over it.
pub fn seen(cfg: &Config, seed: u64, episode: usize, out: &Path) -> Result<()> {
    // The caller switched the source to depth: what that asks of the task is checked here.
    cfg.validate()?;
    let sensor = DepthSensor::new(&cfg.perception, &cfg.task)?;
    let mut truth_cfg = cfg.clone();
    truth_cfg.perception.source = PerceptionSource::Truth;
    let make = task::env_factory(&truth_cfg)?;
    let mut env = make(brickgrasp::seed::episode_seed(seed, episode))?;
    env.reset();
    let Some(truth) = env.target().copied() else {
        anyhow::bail!("the {} task has no brick to look at", cfg.task.kind.name());
    };
    let (bodies, frame) = (env.visual_bodies(), env.frame(false));
    let obs = sensor.observe(&bodies, &frame)?;
    let rgb = sensor.rgb(&bodies, &frame)?;
    let half = nalgebra::Vector3::from(cfg.task.brick_half_extents_m());
    let img = visual::seen_image(&rgb, &obs.depth, sensor.camera(), &obs.located, &half);
    brickgrasp::render::write_png(out, &img)
        .with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({}x{}: colour | depth with the fitted box)",
        out.display(),
        img.width(),
        img.height()
    );
    match &obs.located {
        Located::Found(est) => {
            // The task's aim on the estimated brick, as it is on the true one.
            let grasp = est.brick * (truth.brick.inverse() * truth.grasp);
            println!(
                "  episode {episode}: brick found ({} points, silhouette overlap {:.2}, {:.1} ms wall, {:.1} ms on the CPU); target off by {:.2} mm and {:.2} deg",
                est.fit.points,
                est.silhouette_iou,
                obs.estimate_s * 1e3,
                obs.estimate_cpu_s * 1e3,
                (grasp.translation.vector - truth.grasp.translation.vector).norm() * 1e3,
                grasp.rotation.angle_to(&truth.grasp.rotation).to_degrees()
            );
        }
        Located::NotFound(why) => println!("  episode {episode}: brick not found: {why}"),
    }
    Ok(())
}
