//! A depth camera on the renderer: metric depth (float metres along the optical axis,
//! written by the fragment shader as the bits of an f32 into an `Rg32Uint` target and read
//! back as floats)
//! with the cosine of the incidence angle per pixel, and an aligned colour image of the
//! same view without the overlays (no triads, no caption), as a camera would see it.
//!
//! Pixel `(u, v)` (column, row from the top) samples the ray through its centre
//! `(u + 0.5, v + 0.5)`; [`camera_basis`] and the field of view give that ray, so a depth
//! value back-projects to the exact surface point that was drawn there.

use super::{
    begin_pass, cleared_depth, copy_to_buffer, create_pipeline, depth_test, image_texture,
    map_rows, scene_vertex_layout, triangles, uniform_only, PipelineSpec, Renderer, DEPTH_FORMAT,
};
use crate::error::{Error, Result};
use crate::render::camera::{perspective, Camera};
use crate::render::Quality;
use crate::trajectory::{BodyVisual, Frame};
use nalgebra::{Matrix4, Point3, Vector3};

/// Two 32-bit channels holding f32 bits: 32-bit integer targets are renderable on every
/// backend, `Rg32Float` is not (GL without `EXT_color_buffer_float`, as Mesa's llvmpipe
/// offers it, refuses it).
const DEPTH_TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Uint;
/// Bytes per pixel of the depth target (two f32).
const DEPTH_TEXEL: u32 = 8;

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
}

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

/// A renderer with a depth camera pass, at a fixed image size.
pub struct DepthRenderer {
    renderer: Renderer,
    pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind: wgpu::BindGroup,
    target: wgpu::Texture,
    target_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl DepthRenderer {
    /// Open an adapter (as [`Renderer::new`] does, single-sampled) for `width` x `height`.
    pub fn new(width: u32, height: u32) -> Result<DepthRenderer> {
        let renderer = Renderer::with_quality(width, height, Quality::Fast)?;
        let device = &renderer.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("depth.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                concat!(
                    include_str!("../../../shaders/vertex.wgsl"),
                    include_str!("../../../shaders/depth.wgsl")
                )
                .into(),
            ),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth globals"),
            size: std::mem::size_of::<DepthGlobals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (bind, pipeline_layout) = uniform_only(device, "depth camera", &globals);
        let targets = [Some(wgpu::ColorTargetState {
            format: DEPTH_TARGET_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = create_pipeline(
            device,
            PipelineSpec {
                label: "depth camera",
                layout: &pipeline_layout,
                module: &module,
                vertex_entry: "vs_depth",
                buffers: &[Some(scene_vertex_layout())],
                // Closed, outward-wound bodies and an upward ground, as in the scene pass.
                primitive: triangles(Some(wgpu::Face::Back)),
                depth: depth_test(wgpu::CompareFunction::Less, true, Default::default()),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(("fs_depth", &targets)),
            },
        );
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
        let padded_row = (width * DEPTH_TEXEL).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth read-back"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        let (target_view, depth_view) = (view(&target), view(&zbuf));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Render(format!(
                "setting up the depth camera on {}: {e}",
                renderer.adapter
            )));
        }
        Ok(DepthRenderer {
            renderer,
            pipeline,
            globals,
            bind,
            target,
            target_view,
            depth_view,
            readback,
            padded_row,
        })
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &super::AdapterSummary {
        self.renderer.adapter()
    }

    /// Image width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        self.renderer.size()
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
        let ranges = self.renderer.upload(bodies, frame)?;
        let (width, height) = self.size();
        let (forward, _, _) = camera_basis(camera);
        let eye = Point3::from(camera.eye);
        let up = if forward.cross(&Vector3::z()).norm() < 1e-3 {
            Vector3::y()
        } else {
            Vector3::z()
        };
        let view = Matrix4::look_at_rh(&eye, &Point3::from(camera.look_at), &up);
        let proj = perspective(
            camera.fov_y_deg.to_radians(),
            width as f32 / height as f32,
            near_m,
            far_m,
        );
        let f = forward.map(|x| x as f32);
        let globals = DepthGlobals {
            view_proj: (proj * view).into(),
            eye: [camera.eye[0], camera.eye[1], camera.eye[2], 1.0],
            forward: [f.x, f.y, f.z, 0.0],
        };
        let r = &self.renderer;
        r.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        r.submit("depth pass", |enc| {
            {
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
                pass.set_vertex_buffer(0, r.vertices.buf.slice(..));
                pass.draw(ranges.ground.start..ranges.bodies.end, 0..1);
            }
            copy_to_buffer(
                enc,
                &self.target,
                &self.readback,
                self.padded_row,
                (width, height),
            );
        })?;
        let bytes = map_rows(
            &r.device,
            &self.readback,
            self.padded_row,
            width * DEPTH_TEXEL,
            height,
        )?;
        // The target holds the bits of f32s: read them as such.
        let texels: &[f32] = bytemuck::try_cast_slice(&bytes)
            .map_err(|e| Error::Render(format!("depth read-back layout: {e}")))?;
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
        Ok(DepthImage {
            width,
            height,
            depth_m,
            cos_incidence,
        })
    }

    /// The colour renderer of the same size: [`Renderer::render`] with
    /// [`Overlays::None`](super::Overlays::None) gives the colour image aligned with the
    /// depth.
    pub fn colour(&mut self) -> &mut Renderer {
        &mut self.renderer
    }
}
