//! A recorded rollout: static body geometry plus one pose per body per frame.
//!
//! This is the only thing the renderer sees. It is plain data (serde), in metres and
//! unit quaternions, world frame z-up, so a trajectory can be saved, loaded, or written
//! by hand for a golden-image test without any physics.

use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A rigid transform: translation in metres, rotation as a unit quaternion `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub translation: [f32; 3],
    pub rotation: [f32; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// No translation, no rotation.
    pub const IDENTITY: Pose = Pose {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// From a nalgebra isometry (f64).
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Pose {
            translation: [t.x as f32, t.y as f32, t.z as f32],
            rotation: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        }
    }

    /// To a nalgebra isometry (f64).
    pub fn to_isometry(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z] = self.translation;
        let [qx, qy, qz, qw] = self.rotation;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(f64::from(x), f64::from(y), f64::from(z)),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f64::from(qw),
                f64::from(qx),
                f64::from(qy),
                f64::from(qz),
            )),
        )
    }
}

/// A shape in its body's frame: a primitive, or a triangle mesh. Cylinders and capsules
/// run along local z (as in URDF).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Geometry {
    Box {
        half_extents: [f32; 3],
    },
    Cylinder {
        radius: f32,
        half_length: f32,
    },
    Capsule {
        radius: f32,
        half_length: f32,
    },
    Sphere {
        radius: f32,
    },
    /// Triangles in the shape's frame, m, any URDF `<mesh scale>` already applied.
    Mesh {
        mesh: MeshData,
    },
}

/// Triangles of a mesh: vertex positions (m) and counter-clockwise index triples.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriangleMesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// A shared [`TriangleMesh`]: cloning a shape (every recorded trajectory, every world)
/// does not copy its vertices. Serialised as the plain mesh.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(from = "TriangleMesh", into = "TriangleMesh")]
pub struct MeshData(pub Arc<TriangleMesh>);

impl MeshData {
    pub fn new(mesh: TriangleMesh) -> Self {
        MeshData(Arc::new(mesh))
    }
}

impl std::ops::Deref for MeshData {
    type Target = TriangleMesh;
    fn deref(&self) -> &TriangleMesh {
        &self.0
    }
}

impl PartialEq for MeshData {
    // The same allocation is the common case (the renderer's cache check each frame).
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || *self.0 == *other.0
    }
}

impl From<TriangleMesh> for MeshData {
    fn from(mesh: TriangleMesh) -> Self {
        MeshData::new(mesh)
    }
}

impl From<MeshData> for TriangleMesh {
    fn from(mesh: MeshData) -> Self {
        Arc::unwrap_or_clone(mesh.0)
    }
}

/// What a body is, so the renderer can pick a material.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    /// The fixed base / pedestal.
    Base,
    /// A moving arm link.
    Link,
    /// Gripper body or finger.
    Gripper,
    /// The brick to grasp.
    Brick,
}

/// One shape of a body with its placement and colour (linear RGB, 0..1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisualShape {
    pub local: Pose,
    pub geometry: Geometry,
    pub color: [f32; 3],
}

/// A rigid body's name, kind and shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyVisual {
    pub name: String,
    pub kind: BodyKind,
    pub shapes: Vec<VisualShape>,
}

/// The state of the scene at one control step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Control step index within the episode (0 = after reset).
    pub step: usize,
    /// World pose of each body, in the order of [`Trajectory::bodies`].
    pub body_poses: Vec<Pose>,
    /// Target grasp pose (drawn as an axis triad).
    pub target: Pose,
    /// Tool centre point (drawn as an axis triad).
    pub tcp: Pose,
    /// Distance TCP to target, millimetres.
    pub distance_mm: f32,
    /// Orientation error TCP to target, degrees.
    pub rotation_deg: f32,
    /// Within the success thresholds at this step.
    pub success: bool,
    /// Any contact of the arm or gripper with the ground, the brick or itself.
    pub collision: bool,
    /// Task-specific caption text after the standard one (the grasp task's phase and
    /// grip force); empty for the reach task.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

/// A whole recorded episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Seconds between consecutive frames as played (the control period; a sped-up
    /// trajectory keeps it and skips frames).
    pub frame_dt: f32,
    pub bodies: Vec<BodyVisual>,
    pub frames: Vec<Frame>,
}

impl Trajectory {
    /// Every `n`-th frame and the last, still [`Trajectory::frame_dt`] apart: the clip
    /// runs `n` times faster than the episode (`n` <= 1 keeps every frame).
    pub fn sped_up(mut self, n: usize) -> Trajectory {
        if n <= 1 {
            return self;
        }
        let last = self.frames.len().saturating_sub(1);
        let mut i = 0usize;
        self.frames.retain(|_| {
            let keep = i.is_multiple_of(n) || i == last;
            i += 1;
            keep
        });
        self
    }
}

impl Frame {
    /// Step `step` with no bodies, both triads at the origin and nothing reached (a
    /// placeholder to fill in).
    pub fn empty(step: usize) -> Frame {
        Frame {
            step,
            body_poses: Vec::new(),
            target: Pose::IDENTITY,
            tcp: Pose::IDENTITY,
            distance_mm: 0.0,
            rotation_deg: 0.0,
            success: false,
            collision: false,
            note: String::new(),
        }
    }

    /// The caption in one line: [`Frame::status`], then the task's note.
    pub fn caption(&self) -> String {
        let text = self.status();
        if self.note.is_empty() {
            text
        } else {
            format!("{}  {}", text.trim_end(), self.note)
        }
    }

    /// The caption's first line as drawn: step, distance and rotation to the target,
    /// SUCCESS (the task's note is drawn on a second line below it).
    pub fn status(&self) -> String {
        format!(
            "step {:3}  dist {:7.1} mm  rot {:6.1} deg  {}",
            self.step,
            self.distance_mm,
            self.rotation_deg,
            if self.success { "SUCCESS" } else { "" }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sped_up_trajectory_keeps_every_nth_frame_and_the_last() {
        let traj = Trajectory {
            frame_dt: 0.05,
            bodies: Vec::new(),
            frames: (0..10).map(Frame::empty).collect(),
        };
        let steps = |t: &Trajectory| t.frames.iter().map(|f| f.step).collect::<Vec<_>>();
        let fast = traj.clone().sped_up(4);
        assert_eq!(steps(&fast), [0, 4, 8, 9]);
        assert_eq!(fast.frame_dt, 0.05, "played at the same rate, so 4x faster");
        assert_eq!(steps(&traj.clone().sped_up(1)), steps(&traj));
        assert_eq!(steps(&traj.sped_up(20)), [0, 9]);
    }
}
