//! The world-space vertices of one frame on the device, from meshes kept while the
//! bodies stay the same.

use super::grow_buffer::GrowBuffer;
use crate::error::{Error, Result};
use crate::render::mesh::{FrameRanges, SceneMeshes, SceneVertex};
use crate::trajectory::{BodyVisual, Frame};

/// The scene vertex buffer of a renderer and the meshes behind it.
pub(super) struct SceneVertices {
    pub(super) buffer: GrowBuffer,
    /// Meshes of the last trajectory drawn, kept while its bodies stay the same.
    cache: Option<(Vec<BodyVisual>, SceneMeshes)>,
    scratch: Vec<SceneVertex>,
}

impl SceneVertices {
    pub(super) fn new(device: &wgpu::Device) -> SceneVertices {
        SceneVertices {
            buffer: GrowBuffer::new(device, "scene vertices", 1 << 20),
            cache: None,
            scratch: Vec::new(),
        }
    }

    /// World-space vertices of `frame` in the vertex buffer; the meshes are kept while
    /// the bodies stay the same.
    pub(super) fn upload(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bodies: &[BodyVisual],
        frame: &Frame,
    ) -> Result<FrameRanges> {
        let fresh = !matches!(&self.cache, Some((b, _)) if b.as_slice() == bodies);
        if fresh {
            self.cache = Some((bodies.to_vec(), SceneMeshes::new(bodies)?));
        }
        let mut verts = std::mem::take(&mut self.scratch);
        let ranges = match &self.cache {
            Some((_, meshes)) => meshes.build_frame(frame, &mut verts),
            None => Err(Error::Render("scene meshes missing".into())),
        };
        if ranges.is_ok() {
            self.buffer
                .write(device, queue, bytemuck::cast_slice(&verts));
        }
        self.scratch = verts;
        ranges
    }

    /// World positions of the last uploaded frame's vertices in `range`.
    pub(super) fn positions(
        &self,
        range: std::ops::Range<u32>,
    ) -> impl Iterator<Item = [f32; 3]> + '_ {
        let (a, b) = (range.start as usize, range.end as usize);
        self.scratch
            .get(a..b)
            .unwrap_or_default()
            .iter()
            .map(|v| v.pos)
    }
}
