//! `[perception]`: where the policy's target pose comes from, and the workcell's depth
//! camera and its sensor model.

use super::framing::framed_pose;
use super::{check, check_finite, check_non_negative, check_positive, TaskConfig};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// How much each two of the brick's sides must differ, mm, for the depth pose fit: it
/// tells the axes apart by their lengths.
pub const MIN_BRICK_SIDE_DIFFERENCE_MM: f64 = 10.0;

/// Where the policy's target pose comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionSource {
    /// The true target pose (the study's setting). The default.
    #[default]
    Truth,
    /// The pose fitted to the depth camera's image at the start of each episode.
    Depth,
}

/// The workcell's depth camera and what the policy observes (issue 13). Lengths in
/// metres, angles in degrees.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// "truth" | "depth". Default "truth".
    pub source: PerceptionSource,
    /// `[perception.camera]`: the depth camera.
    pub camera: DepthCameraConfig,
    /// `[perception.noise]`: the depth sensor's errors.
    pub noise: DepthNoiseConfig,
}

/// A fixed pinhole depth camera with an aligned colour image. The default pose stands in
/// front of and above the target region on the far side from the arm, so the arm at its
/// home pose never hides a brick, and frames every sampled brick (a test checks it, for
/// the study's region and for the Panda's); see [`framed_pose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthCameraConfig {
    /// Image width, pixels. Default 640.
    pub width: u32,
    /// Image height, pixels. Default 480.
    pub height: u32,
    /// Vertical field of view, deg (square pixels). Default 40.
    pub fov_y_deg: f64,
    /// Camera position, m (world). Default: framed to the task's region, which is
    /// [3.2, 2.8, 2.2] for the study's ([`framed_pose`]).
    pub eye: Option<[f64; 3]>,
    /// Point on the optical axis, m (world). Default: framed to the task's region,
    /// [1.4, 0.9, 0.45] for the study's.
    pub look_at: Option<[f64; 3]>,
    /// Nearest depth the sensor returns, m. Default 0.3.
    pub near_m: f64,
    /// Farthest depth the sensor returns, m. Default 6.
    pub far_m: f64,
}

impl Default for DepthCameraConfig {
    fn default() -> Self {
        DepthCameraConfig {
            width: 640,
            height: 480,
            fov_y_deg: 40.0,
            eye: None,
            look_at: None,
            near_m: 0.3,
            far_m: 6.0,
        }
    }
}

impl DepthCameraConfig {
    /// Eye and look-at point, m: those given, and for those not given the pose framed to
    /// `task`'s region ([`framed_pose`]).
    pub fn pose(&self, task: &TaskConfig) -> ([f64; 3], [f64; 3]) {
        let (eye, look_at) = framed_pose(task, self.near_m);
        (self.eye.unwrap_or(eye), self.look_at.unwrap_or(look_at))
    }
}

/// The depth sensor's errors, applied to the rendered (exact) depth. The defaults are a
/// mid-range structured-light camera: 2.5 mm noise at 2.2 m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoiseConfig {
    /// Apply the model at all (golden tests switch it off). Default true.
    pub enabled: bool,
    /// Depth noise: sigma = k z^2, this is k, 1/m (sigma in m at z in m). Default 0.0005.
    pub sigma_per_m2: f64,
    /// Depth quantisation step, m (0 = none). Default 0.001.
    pub quantisation_m: f64,
    /// Incidence angle (view ray to surface normal) where pixels start to go missing,
    /// deg. Default 70.
    pub grazing_start_deg: f64,
    /// Incidence angle beyond which every pixel is missing, deg (the chance of a
    /// missing pixel grows linearly in between). Default 85.
    pub grazing_end_deg: f64,
    /// Root seed of the noise stream (each episode draws its own stream from it and the
    /// scene). Default 0.
    pub seed: u64,
}

impl Default for DepthNoiseConfig {
    fn default() -> Self {
        DepthNoiseConfig {
            enabled: true,
            sigma_per_m2: 0.0005,
            quantisation_m: 0.001,
            grazing_start_deg: 70.0,
            grazing_end_deg: 85.0,
            seed: 0,
        }
    }
}

impl PerceptionConfig {
    /// Reject values out of range with the key that is wrong (`task` frames the camera
    /// where its pose is not given, and its brick must suit the depth pose fit).
    pub fn validate(&self, task: &TaskConfig) -> Result<()> {
        let c = &self.camera;
        check(
            (1..=8192).contains(&c.width) && (1..=8192).contains(&c.height),
            "perception.camera.width",
            || format!("{}x{} must be 1..8192 pixels each", c.width, c.height),
        )?;
        check(
            c.fov_y_deg.is_finite() && c.fov_y_deg > 0.0 && c.fov_y_deg < 170.0,
            "perception.camera.fov_y_deg",
            || format!("{} must be in (0, 170) deg", c.fov_y_deg),
        )?;
        let (eye, look_at) = c.pose(task);
        for (i, v) in eye.iter().chain(&look_at).enumerate() {
            let key = if i < 3 { "eye" } else { "look_at" };
            check_finite(&format!("perception.camera.{key}[{}]", i % 3), *v)?;
        }
        let d: f64 = (0..3).map(|i| (look_at[i] - eye[i]).powi(2)).sum();
        check(d.sqrt() > 1e-3, "perception.camera.look_at", || {
            "must differ from eye".into()
        })?;
        check_positive("perception.camera.near_m", c.near_m)?;
        check(
            c.far_m.is_finite() && c.far_m > c.near_m,
            "perception.camera.far_m",
            || format!("{} must exceed near_m = {}", c.far_m, c.near_m),
        )?;
        let n = &self.noise;
        check_non_negative("perception.noise.sigma_per_m2", n.sigma_per_m2)?;
        check_non_negative("perception.noise.quantisation_m", n.quantisation_m)?;
        check(
            n.grazing_start_deg.is_finite()
                && n.grazing_end_deg.is_finite()
                && 0.0 <= n.grazing_start_deg
                && n.grazing_start_deg <= n.grazing_end_deg
                && n.grazing_end_deg <= 90.0,
            "perception.noise.grazing_start_deg",
            || {
                format!(
                    "{}..{} must satisfy 0 <= start <= end <= 90 deg",
                    n.grazing_start_deg, n.grazing_end_deg
                )
            },
        )?;
        if self.source == PerceptionSource::Depth {
            // The pose fit tells the brick's axes apart by their lengths: with two sides
            // alike it can pick a frame a quarter turn off and still fit perfectly.
            let s = task.brick_size_mm;
            let closest = [
                (s[0] - s[1]).abs(),
                (s[1] - s[2]).abs(),
                (s[0] - s[2]).abs(),
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
            check(
                closest >= MIN_BRICK_SIDE_DIFFERENCE_MM,
                "task.brick_size_mm",
                || {
                    format!(
                        "{s:?}: with perception.source = \"depth\" the three sides must differ by at least {} mm each (the pose fit tells the axes apart by length)",
                        MIN_BRICK_SIDE_DIFFERENCE_MM
                    )
                },
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn regression_a_camera_pose_written_out_by_an_older_build_is_the_same_config() {
        // Older builds wrote the study's pose key by key; once the pose became optional
        // (framed when absent), the defaults read as "`perception.camera.eye` is unset,
        // the runs had [3.2, 2.8, 2.2]" and an experiment folder was refused.
        let old = Config::from_toml_str(
            "[perception.camera]\neye = [3.2, 2.8, 2.2]\nlook_at = [1.4, 0.9, 0.45]\n",
            "old",
        )
        .expect("parses");
        assert_eq!(Config::default().difference(&old), None);
        assert_eq!(Config::default().problem_difference(&old), None);
        // A saved config keeps the pose it ran with, written out: a later edit of the
        // region in the saved file would not move the camera of that run.
        let mut small = Config::default();
        small.task.corner_x_mm = [400.0, 600.0];
        let saved = Config::from_toml_str(&small.to_toml().expect("toml"), "saved").expect("reads");
        let pose = small.perception.camera.pose(&small.task);
        assert_eq!(saved.perception.camera.eye, Some(pose.0));
        assert_eq!(saved.perception.camera.look_at, Some(pose.1));
        assert_eq!(saved.difference(&small), None);
        let mut moved = saved.clone();
        moved.task.corner_x_mm = [800.0, 2000.0];
        assert_eq!(moved.perception.camera.pose(&moved.task), pose);
    }

    #[test]
    fn regression_a_brick_with_two_equal_sides_is_refused_for_depth_perception() {
        // The fit could then return a frame a quarter turn off, reported as found.
        let mut cfg = Config::default();
        cfg.task.brick_size_mm = [200.0, 100.0, 100.0];
        cfg.validate().expect("fine with the true pose");
        cfg.perception.source = PerceptionSource::Depth;
        let e = cfg.validate().expect_err("equal sides").to_string();
        assert!(
            e.contains("task.brick_size_mm") && e.contains("differ"),
            "{e}"
        );
        cfg.task.brick_size_mm = [200.0, 100.0, 80.0];
        cfg.validate().expect("three distinct sides");
    }
}
