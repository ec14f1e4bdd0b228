//! The depth camera's geometry: pixel rays, back-projection to a point cloud, and
//! projection of world points into the image (for drawing the fitted box).

use crate::config::{DepthCameraConfig, TaskConfig};
use crate::render::{camera_basis, Camera, DepthImage};
use nalgebra::{Point3, Vector3};

/// A pinhole camera at a fixed pose: the renderer's [`Camera`] plus the image size and
/// the clipping range of the sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthCamera {
    pub view: Camera,
    pub width: u32,
    pub height: u32,
    /// Clipping range, m.
    pub near_m: f64,
    pub far_m: f64,
    eye: Vector3<f64>,
    forward: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    /// tan(fov_y / 2) and the same times the aspect ratio.
    tan_y: f64,
    tan_x: f64,
}

impl DepthCamera {
    /// The camera of `cfg`, posed where `cfg` says or framed to `task`'s region
    /// ([`crate::config::framing::framed_pose`]).
    pub fn new(cfg: &DepthCameraConfig, task: &TaskConfig) -> DepthCamera {
        let (eye, look_at) = cfg.pose(task);
        let view = Camera {
            eye: eye.map(|v| v as f32),
            look_at: look_at.map(|v| v as f32),
            fov_y_deg: cfg.fov_y_deg as f32,
        };
        let (forward, right, up) = camera_basis(&view);
        // The renderer works in f32: use the same rounded values here.
        let tan_y = (f64::from(view.fov_y_deg).to_radians() * 0.5).tan();
        DepthCamera {
            eye: Vector3::from(view.eye.map(f64::from)),
            view,
            width: cfg.width,
            height: cfg.height,
            near_m: cfg.near_m,
            far_m: cfg.far_m,
            forward,
            right,
            up,
            tan_y,
            tan_x: tan_y * f64::from(cfg.width) / f64::from(cfg.height),
        }
    }

    /// Camera position, m.
    pub fn eye(&self) -> Vector3<f64> {
        self.eye
    }

    /// Direction through the centre of pixel (u, v), scaled so that its component along
    /// the optical axis is 1 (a depth z lands at `eye + z * ray`).
    pub fn ray(&self, u: u32, v: u32) -> Vector3<f64> {
        let x = (2.0 * (f64::from(u) + 0.5) / f64::from(self.width) - 1.0) * self.tan_x;
        let y = (1.0 - 2.0 * (f64::from(v) + 0.5) / f64::from(self.height)) * self.tan_y;
        self.forward + self.right * x + self.up * y
    }

    /// The world point seen at pixel (u, v) at depth `z` (m along the optical axis).
    pub fn point(&self, u: u32, v: u32, z: f64) -> Vector3<f64> {
        self.eye + self.ray(u, v) * z
    }

    /// Image coordinates (column, row, continuous: pixel centres at +0.5) and depth of a
    /// world point; `None` behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let d = p - self.eye;
        let z = d.dot(&self.forward);
        if z <= 1e-9 {
            return None;
        }
        let x = d.dot(&self.right) / z / self.tan_x;
        let y = d.dot(&self.up) / z / self.tan_y;
        Some((
            (x + 1.0) * 0.5 * f64::from(self.width),
            (1.0 - y) * 0.5 * f64::from(self.height),
            z,
        ))
    }

    /// The points of the pixels where `mask` is set and the depth is valid.
    pub fn back_project(&self, depth: &DepthImage, mask: &[bool]) -> Vec<Point3<f64>> {
        let w = depth.width;
        mask.iter()
            .enumerate()
            .filter(|(i, m)| **m && depth.depth_m[*i] > 0.0)
            .map(|(i, _)| {
                let (u, v) = (i as u32 % w, i as u32 / w);
                Point3::from(self.point(u, v, f64::from(depth.depth_m[i])))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    #[test]
    fn rays_agree_with_the_renderers_projection() {
        let cam = DepthCamera::new(&DepthCameraConfig::default(), &TaskConfig::default());
        let vp = cam
            .view
            .view_proj(cam.width as f32 / cam.height as f32)
            .cast::<f64>();
        for (u, v, z) in [(0, 0, 1.0), (639, 479, 3.0), (320, 17, 2.2), (5, 400, 0.7)] {
            let p = cam.point(u, v, z);
            let c = vp * Vector4::new(p.x, p.y, p.z, 1.0);
            let (nx, ny) = (c.x / c.w, c.y / c.w);
            let px = (nx + 1.0) * 0.5 * 640.0;
            let py = (1.0 - ny) * 0.5 * 480.0;
            assert!((px - (f64::from(u) + 0.5)).abs() < 1e-3, "{px} vs {u}");
            assert!((py - (f64::from(v) + 0.5)).abs() < 1e-3, "{py} vs {v}");
            let (pu, pv, pz) = cam.project(&p).expect("in front");
            assert!((pu - (f64::from(u) + 0.5)).abs() < 1e-9, "{pu} vs {u}");
            assert!((pv - (f64::from(v) + 0.5)).abs() < 1e-9 && (pz - z).abs() < 1e-9);
        }
    }
}

#[cfg(test)]
mod coverage {
    use super::*;
    use crate::config::{framing, Config, TaskConfig};
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

    /// Where the bricks `task` can sample land in `cam`'s image: the eight corners of
    /// bricks at the ends of the corner ranges, over a grid of azimuth and altitude
    /// across their ranges. Returns the pixel bounds `(lo, hi)` after checking every
    /// corner lies inside the depth range.
    fn sampled_brick_span(cam: &DepthCamera, t: &TaskConfig) -> ((f64, f64), (f64, f64)) {
        let s = t.brick_size_mm.map(|v| v / 1000.0);
        let mut checked = 0;
        let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
        let steps = 6;
        let at = |r: [f64; 2], k: usize| r[0] + (r[1] - r[0]) * k as f64 / steps as f64;
        for x in t.corner_x_mm {
            for y in t.corner_y_mm {
                for z in t.corner_z_mm {
                    for i in 0..=steps {
                        for j in 0..=steps {
                            let rot = UnitQuaternion::from_axis_angle(
                                &Vector3::z_axis(),
                                at(t.azimuth_deg, i).to_radians(),
                            ) * UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                at(t.altitude_deg, j).to_radians(),
                            );
                            let brick = Isometry3::from_parts(
                                Translation3::new(x / 1000.0, y / 1000.0, z / 1000.0),
                                rot,
                            );
                            for c in 0..8 {
                                let local = Point3::new(
                                    s[0] * f64::from(c & 1),
                                    s[1] * f64::from((c >> 1) & 1),
                                    s[2] * f64::from((c >> 2) & 1),
                                );
                                let p = (brick * local).coords;
                                let (u, v, d) = cam.project(&p).expect("in front of the camera");
                                lo = (lo.0.min(u), lo.1.min(v));
                                hi = (hi.0.max(u), hi.1.max(v));
                                assert!(d > cam.near_m && d < cam.far_m);
                                checked += 1;
                            }
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 8 * 49 * 8);
        (lo, hi)
    }

    fn inside_with_margin(cam: &DepthCamera, (lo, hi): ((f64, f64), (f64, f64))) -> bool {
        let margin = 10.0;
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        lo.0 > margin && lo.1 > margin && hi.0 < w - margin && hi.1 < h - margin
    }

    #[test]
    fn default_camera_frames_every_sampled_brick() {
        let t = TaskConfig::default();
        let cfg = DepthCameraConfig::default();
        assert_eq!(
            cfg.pose(&t),
            (framing::STUDY_EYE, framing::STUDY_LOOK_AT),
            "the study's task keeps the study's pose exactly"
        );
        let cam = DepthCamera::new(&cfg, &t);
        let span = sampled_brick_span(&cam, &t);
        assert!(inside_with_margin(&cam, span), "bricks span {span:?}");
    }

    #[test]
    fn regression_the_default_camera_follows_a_smaller_arm_s_region() {
        // The camera used to stay at the study's pose for any region: the Panda's bricks
        // were 4 m away, a few pixels each, with the noise of that range.
        for (name, text) in [
            ("panda", include_str!("../../assets/configs/panda.toml")),
            ("iiwa", include_str!("../../assets/configs/iiwa.toml")),
        ] {
            let t = Config::from_toml_str(text, name).expect("config").task;
            let cfg = DepthCameraConfig::default();
            let cam = DepthCamera::new(&cfg, &t);
            let span = sampled_brick_span(&cam, &t);
            assert!(
                inside_with_margin(&cam, span),
                "{name}: bricks span {span:?}"
            );
            // Framed, not merely inside: the bricks fill a good part of the image.
            let (lo, hi) = span;
            assert!(hi.0 - lo.0 > 0.5 * f64::from(cam.width), "{name}: {span:?}");
            let study = DepthCamera::new(&cfg, &TaskConfig::default());
            let range =
                |c: &DepthCamera| (Vector3::from(c.view.look_at.map(f64::from)) - c.eye()).norm();
            assert!(
                range(&cam) < 0.5 * range(&study),
                "{name}: nearer than the study's"
            );
            // A pose given in the config is kept as given.
            let given = DepthCameraConfig {
                eye: Some([3.0, 3.0, 2.0]),
                ..DepthCameraConfig::default()
            };
            assert_eq!(given.pose(&t).0, [3.0, 3.0, 2.0]);
        }
    }

    #[test]
    fn a_framed_camera_stays_on_the_far_side_of_its_region_and_beyond_its_near_plane() {
        let cfg = DepthCameraConfig::default();
        // A region to the arm's right (negative y): the camera turns with it, so it
        // still looks at the region from beyond it, not across the arm.
        let right = TaskConfig {
            corner_x_mm: [400.0, 600.0],
            corner_y_mm: [-400.0, -150.0],
            corner_z_mm: [150.0, 350.0],
            brick_size_mm: [107.5, 51.25, 32.5],
            azimuth_deg: [0.0, 90.0],
            ..TaskConfig::default()
        };
        let cam = DepthCamera::new(&cfg, &right);
        let centre = Vector3::new(0.5, -0.275, 0.25);
        let outward = Vector3::new(centre.x, centre.y, 0.0).normalize();
        let from_centre = cam.eye() - centre;
        let horizontal = Vector3::new(from_centre.x, from_centre.y, 0.0);
        // The study's camera stands 14 deg off the line from the base through its region.
        let off = horizontal.angle(&outward).to_degrees();
        assert!(off < 20.0, "eye {:?} is {off:.0} deg off", cam.eye());
        let span = sampled_brick_span(&cam, &right);
        assert!(inside_with_margin(&cam, span), "bricks span {span:?}");
        // One target and a small brick: scaling by size alone would put the eye within
        // the near plane of the brick; the eye stays near_m beyond the farthest reach.
        let fixed = TaskConfig {
            corner_x_mm: [500.0; 2],
            corner_y_mm: [300.0; 2],
            corner_z_mm: [200.0; 2],
            brick_size_mm: [60.0, 30.0, 20.0],
            ..TaskConfig::default()
        };
        let cam = DepthCamera::new(&cfg, &fixed);
        let reach = (0.06f64.powi(2) + 0.03f64.powi(2) + 0.02f64.powi(2)).sqrt();
        let range = (cam.eye() - Vector3::new(0.5, 0.3, 0.2)).norm();
        assert!(
            range >= cfg.near_m + reach - 1e-6,
            "eye {range} m from the target"
        );
        sampled_brick_span(&cam, &fixed);
    }
}
