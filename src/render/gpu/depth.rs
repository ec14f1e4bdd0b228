//! A depth camera on the renderer: metric depth (float metres along the optical axis,
//! written by the fragment shader as the bits of an f32 into an `Rg32Uint` target and read
//! back as floats) with the cosine of the incidence angle per pixel. The aligned colour
//! image of the same view is a [`Renderer`](super::Renderer) on the same
//! [`GpuContext`] drawing [`Overlays::None`](super::Overlays::None).
//!
//! Pixel `(u, v)` (column, row from the top) samples the ray through its centre
//! `(u + 0.5, v + 0.5)`; [`camera_basis`] and the field of view give that ray, so a depth
//! value back-projects to the exact surface point that was drawn there.

use super::depth_image::DepthImage;
use super::pass::{begin_pass, cleared_depth, image_texture, whole_view};
use super::pipeline_spec::{
    depth_test, scene_vertex_layout, shader, triangles, uniform_buffer, uniform_only, PipelineSpec,
};
use super::readback::ReadBack;
use super::scene_vertices::SceneVertices;
use super::DEPTH_FORMAT;
use crate::error::{Error, Result};
use crate::render::camera::{perspective, Camera};
use crate::render::context::{check_nonzero_size, AdapterSummary, GpuContext};
use crate::render::mesh::FrameRanges;
use crate::trajectory::{BodyVisual, Frame};
use nalgebra::{Matrix4, Point3, Vector3};
use std::sync::Arc;

/// Two 32-bit channels holding f32 bits: 32-bit integer targets are renderable on every
/// backend, `Rg32Float` is not (GL without `EXT_color_buffer_float`, as Mesa's llvmpipe
/// offers it, refuses it).
const DEPTH_TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Uint;
/// Bytes per pixel of the depth target (two f32).
const DEPTH_TEXEL: u32 = 8;

/// Unit optical axis, image right and image up of `camera`, as the projection uses them
/// (world z up; straight up or down, y is taken as up instead).
pub fn camera_basis(camera: &Camera) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let eye = Vector3::from(camera.eye.map(f64::from));
    let at = Vector3::from(camera.look_at.map(f64::from));
    let forward = (at - eye).normalize();
    let up0 = if forward.cross(&Vector3::z()).norm() < 1e-3 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let right = forward.cross(&up0).normalize();
    let up = right.cross(&forward);
    (forward, right, up)
}

/// Uniforms of `depth.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct DepthGlobals {
    /// Column-major, as WGSL's `mat4x4<f32>`.
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    forward: [f32; 4],
}

impl DepthGlobals {
    /// `camera`'s view of an image of `aspect` (width / height), clipped to
    /// `near_m..far_m`.
    fn new(camera: &Camera, aspect: f32, near_m: f32, far_m: f32) -> DepthGlobals {
        let (forward, _, _) = camera_basis(camera);
        let eye = Point3::from(camera.eye);
        let up = if forward.cross(&Vector3::z()).norm() < 1e-3 {
            Vector3::y()
        } else {
            Vector3::z()
        };
        let view = Matrix4::look_at_rh(&eye, &Point3::from(camera.look_at), &up);
        let proj = perspective(camera.fov_y_deg.to_radians(), aspect, near_m, far_m);
        let f = forward.map(|x| x as f32);
        DepthGlobals {
            view_proj: (proj * view).into(),
            eye: [camera.eye[0], camera.eye[1], camera.eye[2], 1.0],
            forward: [f.x, f.y, f.z, 0.0],
        }
    }
}

/// A depth camera at a fixed image size.
pub struct DepthRenderer {
    context: Arc<GpuContext>,
    width: u32,
    height: u32,
    pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind: wgpu::BindGroup,
    target: wgpu::Texture,
    target_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: ReadBack,
    vertices: SceneVertices,
}

impl DepthRenderer {
    /// Open an adapter (as [`Renderer::new`](super::Renderer::new) does) for `width` x
    /// `height` depth images.
    pub fn new(width: u32, height: u32) -> Result<DepthRenderer> {
        check_nonzero_size(width, height)?;
        Self::with_context(Arc::new(GpuContext::new()?), width, height)
    }

    /// A depth camera for `width` x `height` images on an open `context`.
    pub fn with_context(
        context: Arc<GpuContext>,
        width: u32,
        height: u32,
    ) -> Result<DepthRenderer> {
        context.check_image_size(width, height)?;
        let device = context.device();
        context.validated("setting up the depth camera", || {
            let globals =
                uniform_buffer(device, "depth globals", std::mem::size_of::<DepthGlobals>());
            let (bind, pipeline_layout) = uniform_only(device, "depth camera", &globals);
            let size = (width, height);
            let target = image_texture(
                device,
                "depth camera target",
                size,
                DEPTH_TARGET_FORMAT,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            );
            let zbuf = image_texture(
                device,
                "depth camera z-buffer",
                size,
                DEPTH_FORMAT,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            );
            DepthRenderer {
                pipeline: depth_pipeline(device, &pipeline_layout),
                globals,
                bind,
                target_view: whole_view(&target),
                depth_view: whole_view(&zbuf),
                target,
                readback: ReadBack::new(device, "depth read-back", size, DEPTH_TEXEL),
                vertices: SceneVertices::new(device),
                context: context.clone(),
                width,
                height,
            }
        })
    }

    /// The open device this camera draws with: build its colour renderer on it.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.context
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterSummary {
        self.context.adapter()
    }

    /// Image width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Metric depth of the ground and the bodies of `frame` (no triads) seen by `camera`,
    /// clipped to `near_m..far_m` (m, 0 < near < far).
    pub fn render_depth(
        &mut self,
        bodies: &[BodyVisual],
        frame: &Frame,
        camera: &Camera,
        near_m: f32,
        far_m: f32,
    ) -> Result<DepthImage> {
        camera.validate()?;
        if !(near_m > 0.0 && far_m > near_m && far_m.is_finite()) {
            return Err(Error::InvalidArgument {
                name: "clip range",
                reason: format!("near {near_m} m and far {far_m} m need 0 < near < far"),
            });
        }
        let (device, queue) = (self.context.device(), self.context.queue());
        let ranges = self.vertices.upload(device, queue, bodies, frame)?;
        let aspect = self.width as f32 / self.height as f32;
        let globals = DepthGlobals::new(camera, aspect, near_m, far_m);
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        self.context.submit("depth pass", |enc| {
            self.depth_pass(enc, &ranges);
            self.readback.copy_from(enc, &self.target);
        })?;
        let bytes = self.readback.read(device)?;
        // The target holds the bits of f32s: read them as such.
        let texels: &[f32] = bytemuck::try_cast_slice(&bytes)
            .map_err(|e| Error::Render(format!("depth read-back layout: {e}")))?;
        Ok(DepthImage::from_texels(self.size(), texels, near_m, far_m))
    }

    /// The ground and the bodies into the depth target.
    fn depth_pass(&self, enc: &mut wgpu::CommandEncoder, ranges: &FrameRanges) {
        let colour = wgpu::RenderPassColorAttachment {
            view: &self.target_view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                store: wgpu::StoreOp::Store,
            },
        };
        let depth = cleared_depth(&self.depth_view, false);
        let mut pass = begin_pass(enc, "depth pass", Some(colour), depth);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind, &[]);
        pass.set_vertex_buffer(0, self.vertices.buffer.buf.slice(..));
        pass.draw(ranges.ground.start..ranges.bodies.end, 0..1);
    }
}

/// Depth and incidence of the ground and the bodies, single-sampled.
fn depth_pipeline(device: &wgpu::Device, layout: &wgpu::PipelineLayout) -> wgpu::RenderPipeline {
    let source = concat!(
        include_str!("../../../shaders/vertex.wgsl"),
        include_str!("../../../shaders/depth.wgsl")
    );
    let module = shader(device, "depth.wgsl", source);
    let targets = [Some(wgpu::ColorTargetState {
        format: DEPTH_TARGET_FORMAT,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    })];
    PipelineSpec {
        label: "depth camera",
        layout,
        module: &module,
        vertex_entry: "vs_depth",
        buffers: &[Some(scene_vertex_layout())],
        // Closed, outward-wound bodies and an upward ground, as in the scene pass.
        primitive: triangles(Some(wgpu::Face::Back)),
        depth: depth_test(wgpu::CompareFunction::Less, true, Default::default()),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(("fs_depth", &targets)),
    }
    .create(device)
}
