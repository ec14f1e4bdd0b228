//! The scene shaders' uniforms: the camera, the key light and its shadow map, the
//! ground and the sky.

use super::quality::Profile;
use crate::render::camera::{orthographic, Camera};
use crate::render::mesh::{GROUND_CENTRE, GROUND_HALF};
use nalgebra::{Matrix4, Point3, Vector3};

/// The shadow map covers a square of this half size (m) around the work cell centre.
const SHADOW_HALF: f32 = 3.6;
/// Centre of the region that casts and receives shadows, m.
const SHADOW_CENTRE: [f32; 3] = [GROUND_CENTRE[0], GROUND_CENTRE[1], 1.0];
/// Unit-less direction towards the key light (normalised at use): high, from the
/// camera's left, so shadows fall behind and to the right of the arm.
const LIGHT_DIR: [f32; 3] = [0.15, -0.55, 1.0];
/// Background colour, linear RGB.
pub(super) const SKY: [f32; 3] = [0.60, 0.66, 0.74];

/// Uniforms shared by the scene shaders; layout mirrors `Globals` in scene.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Globals {
    view_proj: [f32; 16],
    light_view_proj: [f32; 16],
    eye: [f32; 4],
    light_dir: [f32; 4],
    shadow: [f32; 4],
    ground: [f32; 4],
    sky: [f32; 4],
    quality: [f32; 4],
}

impl Globals {
    /// The uniforms of `camera`'s view of an image of `aspect` (width / height), with
    /// the shadow filtering of `profile`.
    pub(super) fn new(camera: &Camera, aspect: f32, profile: Profile) -> Globals {
        let p = profile;
        let vp = camera.view_proj(aspect);
        let l = Vector3::from(LIGHT_DIR).normalize();
        let centre = Point3::from(SHADOW_CENTRE);
        let dist = 10.0;
        let light_view = Matrix4::look_at_rh(&(centre + l * dist), &centre, &Vector3::x());
        let h = SHADOW_HALF;
        let light_proj = orthographic(-h, h, -h, h, dist - 5.0, dist + 5.0);
        let lvp = light_proj * light_view;
        let mat = |m: Matrix4<f32>| {
            let mut a = [0.0f32; 16];
            a.copy_from_slice(m.as_slice());
            a
        };
        Globals {
            view_proj: mat(vp),
            light_view_proj: mat(lvp),
            eye: [camera.eye[0], camera.eye[1], camera.eye[2], 1.0],
            light_dir: [l.x, l.y, l.z, 0.0],
            // Depth bias 0.4 mm (of the 10 m range); normal offset 1.2 texels, so that
            // lit faces do not shadow themselves.
            shadow: [
                1.0 / p.shadow_size as f32,
                0.00004,
                1.2 * 2.0 * SHADOW_HALF / p.shadow_size as f32,
                p.spacing,
            ],
            quality: [p.taps as f32, 0.0, 0.0, 0.0],
            ground: [
                GROUND_CENTRE[0],
                GROUND_CENTRE[1],
                GROUND_HALF * 0.45,
                GROUND_HALF * 0.95,
            ],
            sky: [SKY[0], SKY[1], SKY[2], 1.0],
        }
    }
}
