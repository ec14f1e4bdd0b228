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
    shadow_window: [f32; 4],
}

/// The part of the shadow map a frame draws: the texels, on the grid of the whole map
/// over its [`SHADOW_HALF`] square, that the casters cover seen from the light, with a
/// margin for the filter. Drawn into the map's top-left corner at the same texel size,
/// it holds the same depths as the whole map would, and the scene shader takes any
/// point outside it as lit without sampling (most of the ground): the cheap shadow pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct ShadowWindow {
    /// First column and row of the whole map's grid (row 0 at the top).
    pub(super) col: u32,
    pub(super) row: u32,
    /// Columns and rows, at least 1.
    pub(super) cols: u32,
    pub(super) rows: u32,
}

/// Texels around the casters' outline: the filter's reach (taps, bilinear footprint,
/// normal offset) with room to spare.
const WINDOW_MARGIN: f32 = 6.0;

/// The key light's view: from `SHADOW_CENTRE` towards the light, 10 m away.
fn light_view() -> Matrix4<f32> {
    let l = Vector3::from(LIGHT_DIR).normalize();
    let centre = Point3::from(SHADOW_CENTRE);
    Matrix4::look_at_rh(&(centre + l * LIGHT_DISTANCE), &centre, &Vector3::x())
}

/// Distance from the shadow centre to the light's eye, m.
const LIGHT_DISTANCE: f32 = 10.0;

impl ShadowWindow {
    /// The window of a map of `size` texels around `casters` (world positions, m);
    /// the whole map when `fit` is off.
    pub(super) fn new(casters: impl Iterator<Item = [f32; 3]>, size: u32, fit: bool) -> Self {
        let whole = ShadowWindow {
            col: 0,
            row: 0,
            cols: size,
            rows: size,
        };
        if !fit {
            return whole;
        }
        let view = light_view();
        let texel = 2.0 * SHADOW_HALF / size as f32;
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in casters {
            let q = view.transform_point(&Point3::from(p));
            // Column grows with light-space x, row with -y (row 0 at the top).
            let c = [(q.x + SHADOW_HALF) / texel, (SHADOW_HALF - q.y) / texel];
            for k in 0..2 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        if !(lo[0].is_finite() && hi[0].is_finite() && lo[1].is_finite() && hi[1].is_finite()) {
            // No casters: one texel, nothing in it.
            return ShadowWindow {
                cols: 1,
                rows: 1,
                ..whole
            };
        }
        let span = |k: usize| {
            let a = (lo[k] - WINDOW_MARGIN)
                .floor()
                .clamp(0.0, size as f32 - 1.0) as u32;
            let b = (hi[k] + WINDOW_MARGIN)
                .ceil()
                .clamp(a as f32 + 1.0, size as f32) as u32;
            (a, b - a)
        };
        let ((col, cols), (row, rows)) = (span(0), span(1));
        ShadowWindow {
            col,
            row,
            cols,
            rows,
        }
    }
}

impl Globals {
    /// The uniforms of `camera`'s view of an image of `aspect` (width / height), with
    /// the shadow filtering of `profile` and the shadow map drawn over `window`.
    pub(super) fn new(
        camera: &Camera,
        aspect: f32,
        profile: Profile,
        window: ShadowWindow,
    ) -> Globals {
        let p = profile;
        let vp = camera.view_proj(aspect);
        let l = Vector3::from(LIGHT_DIR).normalize();
        let dist = LIGHT_DISTANCE;
        let h = SHADOW_HALF;
        let texel = 2.0 * h / p.shadow_size as f32;
        let w = window;
        let (left, right) = (
            w.col as f32 * texel - h,
            (w.col + w.cols) as f32 * texel - h,
        );
        let (top, bottom) = (
            h - w.row as f32 * texel,
            h - (w.row + w.rows) as f32 * texel,
        );
        let light_proj = orthographic(left, right, bottom, top, dist - 5.0, dist + 5.0);
        let lvp = light_proj * light_view();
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
            shadow_window: [
                w.cols as f32 / p.shadow_size as f32,
                w.rows as f32 / p.shadow_size as f32,
                0.0,
                0.0,
            ],
        }
    }
}
