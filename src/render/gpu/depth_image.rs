//! A metric depth image, as the depth camera returns it.

/// A metric depth image: row-major, `width * height` values, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    /// Depth along the optical axis, m; 0 where nothing was hit inside the clip range
    /// (or, after a sensor model, where the sensor returned nothing).
    pub depth_m: Vec<f32>,
    /// |cos| of the angle between the view ray and the surface normal (1 = facing the
    /// camera, 0 = grazing); 0 where nothing was hit.
    pub cos_incidence: Vec<f32>,
}

impl DepthImage {
    /// Depth at column `u`, row `v`, m (0 = no return).
    pub fn depth(&self, u: u32, v: u32) -> f32 {
        self.depth_m[(v * self.width + u) as usize]
    }

    /// The image from the read-back texels (depth, cosine pairs); depth outside
    /// `near_m..=far_m` counts as no return.
    pub(super) fn from_texels(
        (width, height): (u32, u32),
        texels: &[f32],
        near_m: f32,
        far_m: f32,
    ) -> DepthImage {
        let n = (width * height) as usize;
        let (mut depth_m, mut cos_incidence) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for t in texels.chunks_exact(2) {
            // Outside the clip range counts as no return.
            let z = if t[0] >= near_m && t[0] <= far_m {
                t[0]
            } else {
                0.0
            };
            depth_m.push(z);
            cos_incidence.push(if z > 0.0 { t[1].clamp(0.0, 1.0) } else { 0.0 });
        }
        DepthImage {
            width,
            height,
            depth_m,
            cos_incidence,
        }
    }
}
