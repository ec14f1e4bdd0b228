//! The camera and the projection matrices (right-handed, z up, depth 0..1 as wgpu wants).

use crate::error::{Error, Result};
use nalgebra::{Matrix4, Point3, Vector3};

/// A pinhole camera looking from `eye` at `look_at`, world z up.
///
/// The default is a three-quarter view from the front right of the robot that frames the
/// arm (base at the origin, about 2 m tall, 2.5 m reach), the brick and the target region
/// (x 0.8..2.0 m, y 0.4..1.6 m, z 0.2..0.9 m).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    /// Camera position, m. Default `[4.1, -2.6, 2.3]`.
    pub eye: [f32; 3],
    /// Point the camera looks at, m. Default `[0.8, 0.55, 0.85]`.
    pub look_at: [f32; 3],
    /// Vertical field of view, degrees (0 < fov < 180). Default 36.
    pub fov_y_deg: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            eye: [4.1, -2.6, 2.3],
            look_at: [0.8, 0.55, 0.85],
            fov_y_deg: 36.0,
        }
    }
}

/// Near and far clip distances, m.
const NEAR: f32 = 0.05;
const FAR: f32 = 60.0;

impl Camera {
    /// The default view scaled about the robot's base to the task's target region: the
    /// same three-quarter view of a smaller (or larger) work cell. The factor is the
    /// distance of the region's far corner from the base over that of the default
    /// region, so the default task gets exactly the default camera.
    pub fn framing(task: &crate::config::TaskConfig) -> Camera {
        let far = |x: [f64; 2], y: [f64; 2], z: [f64; 2]| {
            let m = |r: [f64; 2]| r[0].abs().max(r[1].abs());
            (m(x).powi(2) + m(y).powi(2) + m(z).powi(2)).sqrt()
        };
        let d = crate::config::TaskConfig::default();
        let reference = far(d.corner_x_mm, d.corner_y_mm, d.corner_z_mm);
        let here = far(task.corner_x_mm, task.corner_y_mm, task.corner_z_mm);
        let s = here / reference;
        let cam = Camera::default();
        if !(s.is_finite() && s > 0.0) || s == 1.0 {
            return cam;
        }
        let s = s as f32;
        Camera {
            eye: cam.eye.map(|v| v * s),
            look_at: cam.look_at.map(|v| v * s),
            ..cam
        }
    }

    /// Checks the camera can produce an image: finite, eye away from the target, a
    /// field of view strictly between 0 and 180 degrees.
    pub fn validate(&self) -> Result<()> {
        let finite = self.eye.iter().chain(&self.look_at).all(|v| v.is_finite());
        if !finite {
            return Err(Error::InvalidArgument {
                name: "camera",
                reason: format!(
                    "eye {:?} and look_at {:?} must be finite",
                    self.eye, self.look_at
                ),
            });
        }
        let d = Vector3::from(self.look_at) - Vector3::from(self.eye);
        if d.norm() < 1e-4 {
            return Err(Error::InvalidArgument {
                name: "camera",
                reason: format!("eye {:?} coincides with look_at", self.eye),
            });
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(Error::InvalidArgument {
                name: "camera.fov_y_deg",
                reason: format!("{} is not in (0, 180) degrees", self.fov_y_deg),
            });
        }
        Ok(())
    }

    /// World-to-clip matrix for an image of the given aspect ratio (width / height).
    pub fn view_proj(&self, aspect: f32) -> Matrix4<f32> {
        let eye = Point3::from(self.eye);
        let at = Point3::from(self.look_at);
        let dir = (at - eye).normalize();
        // Looking straight up or down: z cannot be "up", take y.
        let up = if dir.cross(&Vector3::z()).norm() < 1e-3 {
            Vector3::y()
        } else {
            Vector3::z()
        };
        let view = Matrix4::look_at_rh(&eye, &at, &up);
        perspective(self.fov_y_deg.to_radians(), aspect, NEAR, FAR) * view
    }
}

/// Right-handed perspective projection mapping view depth `near..far` to 0..1.
#[rustfmt::skip]
pub fn perspective(fov_y: f32, aspect: f32, near: f32, far: f32) -> Matrix4<f32> {
    let f = 1.0 / (fov_y * 0.5).tan();
    Matrix4::new(
        f / aspect, 0.0, 0.0, 0.0,
        0.0, f, 0.0, 0.0,
        0.0, 0.0, far / (near - far), near * far / (near - far),
        0.0, 0.0, -1.0, 0.0,
    )
}

/// Right-handed orthographic projection of the box `l..r`, `b..t`, view depth
/// `near..far` onto x, y in -1..1 and depth 0..1.
#[rustfmt::skip]
pub fn orthographic(l: f32, r: f32, b: f32, t: f32, near: f32, far: f32) -> Matrix4<f32> {
    Matrix4::new(
        2.0 / (r - l), 0.0, 0.0, -(r + l) / (r - l),
        0.0, 2.0 / (t - b), 0.0, -(t + b) / (t - b),
        0.0, 0.0, 1.0 / (near - far), near / (near - far),
        0.0, 0.0, 0.0, 1.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    #[test]
    fn framing_keeps_the_default_view_and_scales_a_smaller_region() {
        let d = crate::config::TaskConfig::default();
        assert_eq!(Camera::framing(&d), Camera::default());
        let small = crate::config::TaskConfig {
            corner_x_mm: [400.0, 600.0],
            corner_y_mm: [150.0, 400.0],
            corner_z_mm: [150.0, 350.0],
            ..d
        };
        let c = Camera::framing(&small);
        let s = c.eye[0] / Camera::default().eye[0];
        // far corner 0.80 m against 2.51 m
        assert!((s - 0.3188).abs() < 1e-3, "{s}");
        for k in 0..3 {
            assert!((c.look_at[k] - s * Camera::default().look_at[k]).abs() < 1e-6);
        }
        // The scaled view still sees the small region's far corner in the image.
        let m = c.view_proj(4.0 / 3.0);
        let p = project(&m, [0.6, 0.4, 0.35]);
        assert!(p.x.abs() < 1.0 && p.y.abs() < 1.0, "{p:?}");
    }

    fn project(m: &Matrix4<f32>, p: [f32; 3]) -> Vector3<f32> {
        let c = m * Vector4::new(p[0], p[1], p[2], 1.0);
        c.xyz() / c.w
    }

    #[test]
    fn look_at_point_lands_in_the_centre_and_depth_is_zero_to_one() {
        let cam = Camera::default();
        let m = cam.view_proj(4.0 / 3.0);
        let c = project(&m, cam.look_at);
        assert!(c.x.abs() < 1e-5 && c.y.abs() < 1e-5, "{c:?}");
        assert!(c.z > 0.0 && c.z < 1.0);
        // Up in the world is up in the image.
        let above = project(&m, [cam.look_at[0], cam.look_at[1], cam.look_at[2] + 0.5]);
        assert!(above.y > 0.1, "{above:?}");
        // Near plane maps to 0, far to 1.
        let p = perspective(1.0, 1.0, 0.1, 10.0);
        assert!((project(&p, [0.0, 0.0, -0.1]).z).abs() < 1e-6);
        assert!((project(&p, [0.0, 0.0, -10.0]).z - 1.0).abs() < 1e-5);
        let o = orthographic(-1.0, 3.0, -2.0, 2.0, 1.0, 5.0);
        let q = project(&o, [3.0, 2.0, -5.0]);
        assert!((q - Vector3::new(1.0, 1.0, 1.0)).norm() < 1e-6, "{q:?}");
    }

    #[test]
    fn default_view_frames_base_top_of_arm_and_targets() {
        let cam = Camera::default();
        let m = cam.view_proj(4.0 / 3.0);
        // The base, the top of the arm, and opposite corners of the target region.
        #[rustfmt::skip]
        let corners = [
            [0.0, 0.0, 0.0], [0.0, 0.0, 2.2],
            [0.8, 0.4, 0.2], [2.0, 1.6, 0.9],
            [2.0, 0.4, 0.2], [0.8, 1.6, 0.9],
        ];
        for p in corners {
            let c = project(&m, p);
            assert!(
                c.x.abs() < 0.95 && c.y.abs() < 0.95,
                "{p:?} -> {c:?} is off-frame"
            );
        }
    }

    #[test]
    fn bad_cameras_are_rejected() {
        let mut c = Camera {
            fov_y_deg: 180.0,
            ..Camera::default()
        };
        assert!(c.validate().is_err());
        c = Camera::default();
        c.look_at = c.eye;
        assert!(c.validate().is_err());
        c = Camera::default();
        c.eye[1] = f32::NAN;
        assert!(c.validate().is_err());
        // Straight down is fine.
        c = Camera {
            eye: [0.0, 0.0, 5.0],
            look_at: [0.0, 0.0, 0.0],
            fov_y_deg: 40.0,
        };
        c.validate().expect("top view");
        assert!(c.view_proj(1.0).iter().all(|v| v.is_finite()));
    }
}
