//! The depth sensor of the workcell: render, add the sensor's errors, segment, fit, and
//! turn the fit into the task's brick frame; with the gates that refuse a doubtful fit.

use super::boxfit::{fit_box, fit_box_candidates, BoxFit};
use super::camera::DepthCamera;
use super::segment::{segment, Segment};
use super::{noise, symmetry};
use crate::config::{DepthNoiseConfig, PerceptionConfig, TaskConfig};
use crate::error::{Error, Result};
use crate::render::{DepthImage, DepthRenderer, GpuContext, Overlays, Quality, Renderer};
use crate::trajectory::{BodyKind, BodyVisual, Frame, Geometry, Pose};
use nalgebra::{Isometry3, Point3, Vector3};
use std::sync::{Arc, Mutex};

/// Fewest brick pixels worth fitting.
const MIN_PIXELS: usize = 40;
/// Fewest inliers (fraction of the brick's points) of an accepted fit.
const MIN_INLIER_FRACTION: f64 = 0.8;
/// Least overlap (intersection over union) of the fitted box's silhouette, where the
/// static scene does not hide it, with the segmented pixels.
const MIN_SILHOUETTE_IOU: f64 = 0.7;
/// Foreground margin in front of the static scene beyond the noise, m.
const FOREGROUND_MARGIN_M: f64 = 0.01;

/// A found brick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrickEstimate {
    /// The brick body's pose in the task's convention (base corner, `Rz(az) Rx(alt)`).
    pub brick: Isometry3<f64>,
    /// The fitted box's centre pose (axes modulo half turns).
    pub centre: Isometry3<f64>,
    pub fit: BoxFit,
    /// Overlap of the fitted silhouette with the segmented pixels.
    pub silhouette_iou: f64,
}

/// What the sensor made of one scene.
#[derive(Clone, Debug, PartialEq)]
pub enum Located {
    Found(BrickEstimate),
    /// No pose: the reason in words (nothing in view, too few pixels, cut by the border,
    /// a poor fit).
    NotFound(String),
}

/// One look at the scene, with the images (for drawing) and the estimate.
#[derive(Clone, Debug)]
pub struct Observation {
    /// The depth image after the sensor model.
    pub depth: DepthImage,
    /// The brick's pixels (row-major), empty when none were found.
    pub mask: Vec<bool>,
    pub located: Located,
    /// Wall time of segmentation and fitting (rendering excluded), s.
    pub estimate_s: f64,
    /// The same on the CPU: the time the estimating thread ran (Linux schedstat; NaN
    /// where unavailable), s. Unlike the wall time it does not count waits for a core
    /// that other processes hold.
    pub estimate_cpu_s: f64,
}

/// Time the calling thread has run on a CPU, s (Linux `/proc/thread-self/schedstat`,
/// nanosecond resolution); `None` elsewhere.
pub fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// The static scene's depth, kept while the bodies and their poses stay the same.
struct Background {
    bodies: Vec<BodyVisual>,
    poses: Vec<Pose>,
    depth: DepthImage,
}

/// The camera's depth and colour renderers, on one device.
struct SensorRenderers {
    depth: DepthRenderer,
    /// The aligned colour image: the same size and view, single-sampled.
    colour: Renderer,
}

impl SensorRenderers {
    fn new(width: u32, height: u32) -> Result<SensorRenderers> {
        let context = Arc::new(GpuContext::new()?);
        Ok(SensorRenderers {
            depth: DepthRenderer::with_context(context.clone(), width, height)?,
            colour: Renderer::with_context(context, width, height, Quality::Fast)?,
        })
    }
}

/// The workcell's depth camera and pose estimator. Shared by every world of a run: the
/// renderer sits behind a lock.
pub struct DepthSensor {
    camera: DepthCamera,
    noise: DepthNoiseConfig,
    azimuth_deg: [f64; 2],
    altitude_deg: [f64; 2],
    renderer: Mutex<SensorRenderers>,
    background: Mutex<Option<Background>>,
}

impl DepthSensor {
    /// Open a graphics adapter for the configured camera; `task` gives the sampling
    /// ranges that resolve the box's symmetry.
    pub fn new(cfg: &PerceptionConfig, task: &TaskConfig) -> Result<DepthSensor> {
        cfg.validate(task)?;
        let camera = DepthCamera::new(&cfg.camera, task);
        let renderer = SensorRenderers::new(camera.width, camera.height).map_err(|e| {
            Error::Render(format!(
                "perception.source = \"depth\" needs a renderer: {e}"
            ))
        })?;
        Ok(DepthSensor {
            camera,
            noise: cfg.noise.clone(),
            azimuth_deg: task.azimuth_deg,
            altitude_deg: task.altitude_deg,
            renderer: Mutex::new(renderer),
            background: Mutex::new(None),
        })
    }

    pub fn camera(&self) -> &DepthCamera {
        &self.camera
    }

    fn renderer(&self) -> Result<std::sync::MutexGuard<'_, SensorRenderers>> {
        self.renderer
            .lock()
            .map_err(|_| Error::Render("the depth renderer's lock was poisoned".into()))
    }

    /// Exact (noise-free) depth of `frame`.
    pub fn exact_depth(&self, bodies: &[BodyVisual], frame: &Frame) -> Result<DepthImage> {
        let c = &self.camera;
        self.renderer()?
            .depth
            .render_depth(bodies, frame, &c.view, c.near_m as f32, c.far_m as f32)
    }

    /// The aligned colour image of `frame` (no overlays).
    pub fn rgb(&self, bodies: &[BodyVisual], frame: &Frame) -> Result<image::RgbaImage> {
        let view = &self.camera.view;
        self.renderer()?
            .colour
            .render(bodies, frame, view, Overlays::None)
    }

    /// Depth of the scene without the brick, from the cache when it is the same scene.
    fn background(&self, bodies: &[BodyVisual], poses: &[Pose]) -> Result<DepthImage> {
        let mut cache = self
            .background
            .lock()
            .map_err(|_| Error::Render("the background cache's lock was poisoned".into()))?;
        if let Some(b) = cache.as_ref() {
            if b.bodies == bodies && b.poses == poses {
                return Ok(b.depth.clone());
            }
        }
        let frame = Frame {
            body_poses: poses.to_vec(),
            ..Frame::empty(0)
        };
        let depth = self.exact_depth(bodies, &frame)?;
        *cache = Some(Background {
            bodies: bodies.to_vec(),
            poses: poses.to_vec(),
            depth: depth.clone(),
        });
        Ok(depth)
    }

    /// Look at `frame` (its brick body is the one of kind [`BodyKind::Brick`]): render,
    /// apply the sensor model with a stream seeded by the noise seed and the scene, and
    /// estimate the brick's pose.
    pub fn observe(&self, bodies: &[BodyVisual], frame: &Frame) -> Result<Observation> {
        let (brick_index, half, local) = brick_body(bodies)?;
        if frame.body_poses.len() != bodies.len() {
            return Err(Error::InvalidArgument {
                name: "frame",
                reason: format!(
                    "{} body poses for {} bodies",
                    frame.body_poses.len(),
                    bodies.len()
                ),
            });
        }
        let mut depth = self.exact_depth(bodies, frame)?;
        let seed = crate::seed::derive(
            self.noise.seed,
            "depth-noise",
            pose_key(&frame.body_poses[brick_index]),
        );
        noise::apply(
            &mut depth,
            &self.noise,
            self.camera.near_m,
            self.camera.far_m,
            seed,
        );
        let mut static_bodies = bodies.to_vec();
        static_bodies.remove(brick_index);
        let mut static_poses = frame.body_poses.clone();
        static_poses.remove(brick_index);
        let background = self.background(&static_bodies, &static_poses)?;
        let cpu = thread_cpu_s();
        let t = std::time::Instant::now();
        let (mask, located) = self.estimate(&depth, &background, &half, &local);
        let estimate_s = t.elapsed().as_secs_f64();
        let estimate_cpu_s = match (cpu, thread_cpu_s()) {
            (Some(a), Some(b)) => b - a,
            _ => f64::NAN,
        };
        Ok(Observation {
            depth,
            mask,
            located,
            estimate_s,
            estimate_cpu_s,
        })
    }

    /// [`DepthSensor::observe`] for a task: what was located with the wall and CPU times of
    /// the estimate (s); a sensor that fails locates nothing, saying why.
    pub fn locate(&self, bodies: &[BodyVisual], frame: &Frame) -> (Located, f64, f64) {
        match self.observe(bodies, frame) {
            Ok(o) => (o.located, o.estimate_s, o.estimate_cpu_s),
            Err(e) => (
                Located::NotFound(format!("the sensor failed: {e}")),
                0.0,
                0.0,
            ),
        }
    }

    /// Segment and fit: the brick's mask and what was found. `local` is the brick
    /// shape's placement in the brick body's frame.
    pub fn estimate(
        &self,
        depth: &DepthImage,
        background: &DepthImage,
        half: &Vector3<f64>,
        local: &Isometry3<f64>,
    ) -> (Vec<bool>, Located) {
        let sigma = |z: f64| noise::sigma_at(&self.noise, z);
        let quant = if self.noise.enabled {
            self.noise.quantisation_m
        } else {
            0.0
        };
        let margin = |z: f64| FOREGROUND_MARGIN_M + 4.0 * sigma(z) + quant;
        let (mask, pixels) = match segment(depth, background, &margin, MIN_PIXELS) {
            Segment::Found { mask, pixels } => (mask, pixels),
            Segment::NotFound(why) => return (Vec::new(), Located::NotFound(why)),
        };
        let points = self.camera.back_project(depth, &mask);
        let mut zs: Vec<f64> = points
            .iter()
            .map(|p| (p.coords - self.camera.eye()).norm())
            .collect();
        zs.sort_by(f64::total_cmp);
        let z_med = zs.get(zs.len() / 2).copied().unwrap_or(1.0);
        let tolerance = 0.001 + 3.0 * sigma(z_med) + quant;
        let eye = self.camera.eye();
        let Some(fit) = fit_box(&points, &eye, half, tolerance) else {
            return (
                mask,
                Located::NotFound(format!("no box fits the {pixels} brick pixels")),
            );
        };
        let (fit, iou) = match self.check(&fit, half, &mask, background) {
            Ok(iou) => (fit, iou),
            Err(why) => {
                // The best-ranked assignment of the box's axes to the seen faces can be
                // the wrong one (a thin or grazing face): refine all six and keep the
                // one whose silhouette matches best among those that pass the checks.
                let others = fit_box_candidates(&points, &eye, half, tolerance, 6)
                    .unwrap_or_default()
                    .into_iter()
                    .filter_map(|f| self.check(&f, half, &mask, background).ok().map(|i| (f, i)))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                match others {
                    Some(best) => best,
                    None => return (mask, Located::NotFound(why)),
                }
            }
        };
        // The fit is of the shape; the body frame sits `local` away from it.
        let (rotation, ambiguous) =
            symmetry::task_frame(&fit.centre.rotation, self.azimuth_deg, self.altitude_deg);
        if ambiguous {
            // Two of the box's frames fit the task's ranges equally well: any choice
            // between them would be a guess.
            return (
                mask,
                Located::NotFound(format!(
                    "the box is seen, but the task's ranges (azimuth {:?}, altitude {:?} deg) cannot tell its frames apart",
                    self.azimuth_deg, self.altitude_deg
                )),
            );
        }
        let brick = Isometry3::from_parts(fit.centre.translation, rotation) * local.inverse();
        (
            mask,
            Located::Found(BrickEstimate {
                brick,
                centre: fit.centre,
                fit,
                silhouette_iou: iou,
            }),
        )
    }

    /// The gates of an accepted fit: enough of the points on the box, and its silhouette
    /// over the brick's pixels. The overlap, or why the fit is refused.
    fn check(
        &self,
        fit: &BoxFit,
        half: &Vector3<f64>,
        mask: &[bool],
        background: &DepthImage,
    ) -> std::result::Result<f64, String> {
        if fit.inlier_fraction < MIN_INLIER_FRACTION {
            return Err(format!(
                "only {:.0} % of the brick's points lie on the fitted box (at least {:.0} % needed)",
                100.0 * fit.inlier_fraction,
                100.0 * MIN_INLIER_FRACTION
            ));
        }
        let iou = self.silhouette_iou(&fit.centre, half, mask, background);
        if iou < MIN_SILHOUETTE_IOU {
            return Err(format!(
                "the fitted box covers the brick's pixels poorly (overlap {iou:.2}, at least {MIN_SILHOUETTE_IOU} needed): partly hidden?"
            ));
        }
        Ok(iou)
    }

    /// Intersection over union of the fitted box's silhouette (where the static scene
    /// would not hide it) and the segmented pixels.
    fn silhouette_iou(
        &self,
        centre: &Isometry3<f64>,
        half: &Vector3<f64>,
        mask: &[bool],
        background: &DepthImage,
    ) -> f64 {
        let cam = &self.camera;
        let (w, h) = (cam.width as i64, cam.height as i64);
        let (mut u0, mut v0, mut u1, mut v1) = (w, h, -1i64, -1i64);
        for corner in box_corners(centre, half) {
            if let Some((u, v, _)) = cam.project(&corner.coords) {
                u0 = u0.min(u.floor() as i64 - 1);
                v0 = v0.min(v.floor() as i64 - 1);
                u1 = u1.max(u.ceil() as i64 + 1);
                v1 = v1.max(v.ceil() as i64 + 1);
            }
        }
        let inv = centre.inverse();
        let eye_l = inv * Point3::from(cam.eye());
        let (mut hits, mut inter) = (0usize, 0usize);
        for v in v0.max(0)..=v1.min(h - 1) {
            for u in u0.max(0)..=u1.min(w - 1) {
                let i = (v * w + u) as usize;
                let ray = inv.rotation * cam.ray(u as u32, v as u32);
                let seen = ray_box(&eye_l.coords, &ray, half).is_some_and(|z| {
                    let b = f64::from(background.depth_m[i]);
                    b <= 0.0 || b > z
                });
                if seen {
                    hits += 1;
                    inter += usize::from(mask[i]);
                }
            }
        }
        // Brick pixels outside the box's bounding rectangle are misses as well.
        let union = hits + mask.iter().filter(|m| **m).count() - inter;
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }
}

/// The eight corners of a box.
pub fn box_corners(centre: &Isometry3<f64>, half: &Vector3<f64>) -> Vec<Point3<f64>> {
    let mut out = Vec::with_capacity(8);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                out.push(centre * Point3::new(sx * half.x, sy * half.y, sz * half.z));
            }
        }
    }
    out
}

/// Depth parameter (ray scaled to unit optical-axis component) of the first hit of the
/// ray `origin + t * dir` with the axis-aligned box `[-half, half]`, if any.
fn ray_box(origin: &Vector3<f64>, dir: &Vector3<f64>, half: &Vector3<f64>) -> Option<f64> {
    // A ray that starts inside hits at its origin.
    let (t_near, t_far, _) = super::boxfit::ray_slabs(origin, dir, half)?;
    let t0 = t_near.max(0.0);
    (t0 <= t_far).then_some(t0)
}

/// The brick body: its index, half extents (m) and the shape's placement in the body.
fn brick_body(bodies: &[BodyVisual]) -> Result<(usize, Vector3<f64>, Isometry3<f64>)> {
    let (i, body) = bodies
        .iter()
        .enumerate()
        .find(|(_, b)| b.kind == BodyKind::Brick)
        .ok_or_else(|| Error::InvalidArgument {
            name: "scene",
            reason: "it has no brick body to look for".into(),
        })?;
    match body.shapes.as_slice() {
        [shape] => match &shape.geometry {
            Geometry::Box { half_extents } => Ok((
                i,
                Vector3::from(half_extents.map(f64::from)),
                shape.local.to_isometry(),
            )),
            other => Err(Error::InvalidArgument {
                name: "scene",
                reason: format!("the brick is a {other:?}, the estimator fits boxes"),
            }),
        },
        shapes => Err(Error::InvalidArgument {
            name: "scene",
            reason: format!(
                "the brick has {} shapes, the estimator fits one box",
                shapes.len()
            ),
        }),
    }
}

/// A stable 64-bit key of a pose's exact values (the noise stream of a scene).
fn pose_key(p: &Pose) -> u64 {
    p.translation
        .iter()
        .chain(&p.rotation)
        .fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
            (h ^ u64::from(v.to_bits())).wrapping_mul(0x0000_0100_0000_01b3)
        })
}
