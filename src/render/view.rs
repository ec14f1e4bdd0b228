//! What each image of a clip shows: the main camera (fixed, or following the TCP) and
//! the close-up inset of the TCP, the target frame and the brick. Pure functions of the
//! recorded trajectory, so a clip and a still of the same frame agree.

use super::camera::Camera;
use crate::error::{Error, Result};
use crate::trajectory::Trajectory;
use nalgebra::Vector3;

/// How the main camera moves through a clip.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraMode {
    /// The given camera, still. The default.
    #[default]
    Fixed,
    /// The given camera's direction, closer ([`FOLLOW_DISTANCE`] of its distance),
    /// looking at the TCP's position averaged over [`FOLLOW_WINDOW_S`] either side of
    /// the frame: the TCP stays framed without the jitter of every step.
    Follow,
}

impl CameraMode {
    /// `fixed` or `follow`.
    pub fn parse(text: &str) -> Result<CameraMode> {
        match text {
            "fixed" => Ok(CameraMode::Fixed),
            "follow" => Ok(CameraMode::Follow),
            other => Err(Error::InvalidArgument {
                name: "camera",
                reason: format!("`{other}` is not a camera mode (fixed, follow)"),
            }),
        }
    }
}

/// The follow camera's distance to the TCP over the given camera's to its look-at point.
pub const FOLLOW_DISTANCE: f32 = 0.55;
/// Half the window the follow camera averages the TCP's position over, seconds.
pub const FOLLOW_WINDOW_S: f32 = 0.5;
/// Height of the scene the inset shows at the target, m: the 215 mm brick and the
/// 200 mm target triad with room around them.
pub const INSET_SPAN_M: f32 = 0.42;
/// The inset's vertical field of view, degrees.
const INSET_FOV_DEG: f32 = 30.0;

/// The cameras of one image: the main view and, for the close-up inset, its camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shot {
    pub camera: Camera,
    pub inset: Option<Camera>,
}

impl Shot {
    /// `camera` alone, no inset.
    pub fn plain(camera: Camera) -> Shot {
        Shot {
            camera,
            inset: None,
        }
    }
}

/// The shot of frame `frame_index` of `traj`: `camera` moved by `mode`, and with
/// `inset` the close-up camera.
pub fn shot(
    traj: &Trajectory,
    frame_index: usize,
    camera: &Camera,
    mode: CameraMode,
    inset: bool,
) -> Result<Shot> {
    super::check_trajectory(traj)?;
    let i = frame_index.min(traj.frames.len() - 1);
    let main = match mode {
        CameraMode::Fixed => *camera,
        CameraMode::Follow => follow_camera(traj, i, camera),
    };
    Ok(Shot {
        camera: main,
        inset: inset.then(|| inset_camera(traj, i, camera)),
    })
}

/// The follow camera of frame `i` (see [`CameraMode::Follow`]).
fn follow_camera(traj: &Trajectory, i: usize, camera: &Camera) -> Camera {
    let half = (FOLLOW_WINDOW_S / traj.frame_dt).round().max(0.0) as usize;
    let lo = i.saturating_sub(half);
    let hi = (i + half).min(traj.frames.len() - 1);
    let mut sum = Vector3::zeros();
    for f in &traj.frames[lo..=hi] {
        sum += Vector3::from(f.tcp.translation);
    }
    let at = sum / (hi - lo + 1) as f32;
    let offset = (Vector3::from(camera.eye) - Vector3::from(camera.look_at)) * FOLLOW_DISTANCE;
    Camera {
        eye: (at + offset).into(),
        look_at: at.into(),
        fov_y_deg: camera.fov_y_deg,
    }
}

/// The inset's camera of frame `i`: along the main camera's direction, at the distance
/// that shows [`INSET_SPAN_M`] at the target, looking at the target's origin (where the
/// TCP must arrive; in the grasp task, the brick's grasp frame).
fn inset_camera(traj: &Trajectory, i: usize, camera: &Camera) -> Camera {
    let at = Vector3::from(traj.frames[i].target.translation);
    let dir = (Vector3::from(camera.eye) - Vector3::from(camera.look_at))
        .try_normalize(1e-6)
        .unwrap_or_else(|| Vector3::new(0.7, -0.5, 0.5).normalize());
    let distance = 0.5 * INSET_SPAN_M / (0.5 * INSET_FOV_DEG.to_radians()).tan();
    Camera {
        eye: (at + dir * distance).into(),
        look_at: at.into(),
        fov_y_deg: INSET_FOV_DEG,
    }
}

/// The inset's rectangle in an image of `width` x `height` pixels: its left and top
/// edges, width and height, in the bottom-right corner with a margin.
pub fn inset_rect(width: u32, height: u32) -> (u32, u32, u32, u32) {
    let w = ((width as f32) * 0.36).round().max(1.0) as u32;
    let h = ((w as f32) * height as f32 / width as f32).round().max(1.0) as u32;
    let margin = (width.min(height) / 60).max(1);
    let w = w.min(width.saturating_sub(2 * margin).max(1));
    let h = h.min(height.saturating_sub(2 * margin).max(1));
    (
        width.saturating_sub(w + margin),
        height.saturating_sub(h + margin),
        w,
        h,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Frame, Pose};

    fn traj() -> Trajectory {
        Trajectory {
            frame_dt: 0.05,
            bodies: vec![],
            frames: (0..40)
                .map(|k| Frame {
                    tcp: Pose {
                        translation: [0.02 * k as f32, 1.0, 0.5],
                        ..Pose::IDENTITY
                    },
                    target: Pose {
                        translation: [1.4, 0.8, 0.55],
                        ..Pose::IDENTITY
                    },
                    ..Frame::empty(k)
                })
                .collect(),
        }
    }

    fn project(cam: &Camera, p: [f32; 3]) -> nalgebra::Vector3<f32> {
        let m = cam.view_proj(4.0 / 3.0);
        let c = m * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
        c.xyz() / c.w
    }

    #[test]
    fn fixed_keeps_the_camera_and_follow_frames_the_tcp() {
        let t = traj();
        let cam = Camera::default();
        let s = shot(&t, 5, &cam, CameraMode::Fixed, false).expect("shot");
        assert_eq!(s, Shot::plain(cam));
        for i in [0, 20, 39] {
            let s = shot(&t, i, &cam, CameraMode::Follow, false).expect("follow");
            let tcp = t.frames[i].tcp.translation;
            let p = project(&s.camera, tcp);
            // Within the middle half of the picture, and nearer than the fixed camera.
            assert!(p.x.abs() < 0.5 && p.y.abs() < 0.5, "frame {i}: {p:?}");
            let d = |c: &Camera| (Vector3::from(c.eye) - Vector3::from(tcp)).norm();
            assert!(d(&s.camera) < d(&cam), "frame {i}");
        }
        // Smoothed: the look-at point of the middle frame is the window's mean, which
        // on a straight constant-speed path is the TCP itself.
        let s = shot(&t, 20, &cam, CameraMode::Follow, false).expect("follow");
        assert!((s.camera.look_at[0] - 0.4).abs() < 1e-5, "{:?}", s.camera);
        assert!(CameraMode::parse("orbit").is_err());
        assert_eq!(
            CameraMode::parse("follow").expect("follow"),
            CameraMode::Follow
        );
    }

    #[test]
    fn inset_looks_at_the_target_and_spans_the_brick() {
        let t = traj();
        let s = shot(&t, 3, &Camera::default(), CameraMode::Fixed, true).expect("shot");
        let inset = s.inset.expect("inset");
        let c = project(&inset, t.frames[3].target.translation);
        assert!(c.x.abs() < 1e-4 && c.y.abs() < 1e-4, "{c:?}");
        // A point INSET_SPAN_M / 2 above the target lands at the top edge (about).
        let [x, y, z] = t.frames[3].target.translation;
        let (_, _, up) = crate::render::camera_basis(&inset);
        let top = project(
            &inset,
            [
                x + up.x as f32 * INSET_SPAN_M / 2.0,
                y + up.y as f32 * INSET_SPAN_M / 2.0,
                z + up.z as f32 * INSET_SPAN_M / 2.0,
            ],
        );
        assert!((top.y - 1.0).abs() < 0.02, "{top:?}");
        let (x0, y0, w, h) = inset_rect(640, 480);
        assert!(
            x0 + w < 640 && y0 + h < 480 && w > 200 && h > 150,
            "{x0} {y0} {w} {h}"
        );
        let (x0, y0, w, h) = inset_rect(2, 2);
        assert!(x0 + w <= 2 && y0 + h <= 2 && w >= 1 && h >= 1);
    }
}
