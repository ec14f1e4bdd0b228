//! The colour renderer: the lit scene with its caption and triads, read back as RGBA.

use super::bindings::ColourBindings;
use super::globals::{Globals, SKY};
use super::grow_buffer::GrowBuffer;
use super::pass::{begin_pass, cleared_depth};
use super::pipelines::ColourPipelines;
use super::quality::{Profile, Quality};
use super::readback::ReadBack;
use super::scene_vertices::SceneVertices;
use super::shadow_map::ShadowMap;
use super::targets::ColourTargets;
use crate::error::{Error, Result};
use crate::render::camera::Camera;
use crate::render::context::{check_nonzero_size, AdapterSummary, GpuContext};
use crate::render::font::{layout_line, BitmapFont, Span};
use crate::render::mesh::FrameRanges;
use crate::trajectory::{BodyVisual, Frame, Trajectory};
use std::sync::Arc;

/// What [`Renderer::render`] draws over the lit scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overlays {
    /// The frame's caption (step, distance, rotation, SUCCESS, CONTACT) and the tool and
    /// target triads: the clips and stills.
    CaptionAndTriads,
    /// Nothing: the bodies and the ground alone (a camera's colour image).
    None,
}

/// A headless renderer at a fixed image size.
pub struct Renderer {
    context: Arc<GpuContext>,
    width: u32,
    height: u32,
    profile: Profile,
    pipelines: ColourPipelines,
    bindings: ColourBindings,
    targets: ColourTargets,
    shadow_map: ShadowMap,
    readback: ReadBack,
    vertices: SceneVertices,
    text_vertices: GrowBuffer,
    font: BitmapFont,
}

impl Renderer {
    /// Open a graphics adapter (see [`GpuContext::new`]) and build everything for
    /// `width` x `height` images.
    pub fn new(width: u32, height: u32) -> Result<Renderer> {
        Self::with_quality(width, height, Quality::Auto)
    }

    /// Like [`Renderer::new`] with a chosen [`Quality`] (golden-image tests use
    /// `Fast` so that every adapter draws the same way).
    pub fn with_quality(width: u32, height: u32, quality: Quality) -> Result<Renderer> {
        check_nonzero_size(width, height)?;
        Self::with_context(Arc::new(GpuContext::new()?), width, height, quality)
    }

    /// A renderer for `width` x `height` images on an open `context`.
    pub fn with_context(
        context: Arc<GpuContext>,
        width: u32,
        height: u32,
        quality: Quality,
    ) -> Result<Renderer> {
        context.check_image_size(width, height)?;
        let profile = quality.profile(context.device_type());
        let font = BitmapFont::builtin()?;
        let (device, queue) = (context.device(), context.queue());
        context.validated("setting up", || {
            let shadow_map = ShadowMap::new(device, profile.shadow_size);
            let (bindings, layouts) = ColourBindings::new(device, queue, &shadow_map, &font);
            Renderer {
                pipelines: ColourPipelines::new(device, &layouts, profile.samples),
                bindings,
                targets: ColourTargets::new(device, (width, height), profile.samples),
                shadow_map,
                readback: ReadBack::new(device, "read-back", (width, height), 4),
                vertices: SceneVertices::new(device),
                text_vertices: GrowBuffer::new(device, "text vertices", 1 << 14),
                context: context.clone(),
                width,
                height,
                profile,
                font,
            }
        })
    }

    /// The open device this renderer draws with: build another renderer on it.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.context
    }

    /// The adapter in use: name, backend, device type, driver, driver info.
    pub fn adapter(&self) -> &AdapterSummary {
        self.context.adapter()
    }

    /// The adapter in use as one line.
    pub fn adapter_summary(&self) -> String {
        self.adapter().to_string()
    }

    /// Image width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Draw frame `frame_index` of `traj` seen by `camera`, with its caption and triads.
    pub fn render_frame(
        &mut self,
        traj: &Trajectory,
        frame_index: usize,
        camera: &Camera,
    ) -> Result<image::RgbaImage> {
        let frame = traj
            .frames
            .get(frame_index)
            .ok_or_else(|| Error::InvalidArgument {
                name: "frame",
                reason: format!(
                    "frame {frame_index} does not exist (the trajectory has {} frames)",
                    traj.frames.len()
                ),
            })?;
        self.render(&traj.bodies, frame, camera, Overlays::CaptionAndTriads)
    }

    /// Draw one frame whose body poses follow `bodies`, with `overlays` over it.
    pub fn render(
        &mut self,
        bodies: &[BodyVisual],
        frame: &Frame,
        camera: &Camera,
        overlays: Overlays,
    ) -> Result<image::RgbaImage> {
        camera.validate()?;
        let (device, queue) = (self.context.device(), self.context.queue());
        let ranges = self.vertices.upload(device, queue, bodies, frame)?;
        if overlays == Overlays::None {
            self.draw_colour(&ranges, camera, None, "colour image")?;
            return self.read_back();
        }
        let caption = frame.caption();
        let spans = caption_spans(&caption, frame.collision);
        let text = layout_line(&self.font, &spans, self.width, self.height);
        self.text_vertices
            .write(device, queue, bytemuck::cast_slice(&text));
        self.draw_colour(&ranges, camera, Some(text.len() as u32), "frame")?;
        self.read_back()
    }

    /// The shadow pass and the lit scene pass of the uploaded frame into the resolved
    /// image, then its copy into the read-back buffer. `overlay` = the caption's vertex
    /// count: with it the triads and the caption are drawn too (the clip), without it
    /// only the bodies and the ground (what a camera sees).
    fn draw_colour(
        &self,
        ranges: &FrameRanges,
        camera: &Camera,
        overlay: Option<u32>,
        what: &str,
    ) -> Result<()> {
        let aspect = self.width as f32 / self.height as f32;
        let globals = Globals::new(camera, aspect, self.profile);
        self.context
            .queue()
            .write_buffer(&self.bindings.globals, 0, bytemuck::bytes_of(&globals));
        self.context.submit(what, |enc| {
            self.shadow_pass(enc, ranges);
            self.scene_pass(enc, ranges, overlay);
            self.readback.copy_from(enc, &self.targets.resolve);
        })
    }

    /// The bodies into the shadow map (the ground and the triads cast no shadow).
    fn shadow_pass(&self, enc: &mut wgpu::CommandEncoder, ranges: &FrameRanges) {
        let depth = cleared_depth(&self.shadow_map.view, true);
        let mut pass = begin_pass(enc, "shadow pass", None, depth);
        pass.set_pipeline(&self.pipelines.shadow);
        pass.set_bind_group(0, &self.bindings.shadow, &[]);
        pass.set_vertex_buffer(0, self.vertices.buffer.buf.slice(..));
        pass.draw(ranges.bodies.clone(), 0..1);
    }

    /// The lit bodies and ground, and with `overlay` the triads (solid, then faint
    /// where hidden) and the caption's `overlay` vertices.
    fn scene_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        ranges: &FrameRanges,
        overlay: Option<u32>,
    ) {
        let [r, g, b] = SKY.map(f64::from);
        let colour = self
            .targets
            .colour_attachment(wgpu::Color { r, g, b, a: 1.0 });
        let depth = cleared_depth(&self.targets.depth_view, false);
        let mut pass = begin_pass(enc, "scene pass", Some(colour), depth);
        pass.set_vertex_buffer(0, self.vertices.buffer.buf.slice(..));
        pass.set_pipeline(&self.pipelines.scene);
        pass.set_bind_group(0, &self.bindings.scene, &[]);
        // Bodies before the ground: the depth test then skips shading the ground
        // behind them (shading dominates on a software rasteriser).
        let solid_end = match overlay {
            Some(_) => ranges.triads.end,
            None => ranges.bodies.end,
        };
        pass.draw(ranges.bodies.start..solid_end, 0..1);
        pass.draw(ranges.ground.clone(), 0..1);
        if let Some(text_len) = overlay {
            pass.set_pipeline(&self.pipelines.xray);
            pass.draw(ranges.triads.clone(), 0..1);
            if text_len > 0 {
                pass.set_pipeline(&self.pipelines.text);
                pass.set_bind_group(0, &self.bindings.text, &[]);
                pass.set_vertex_buffer(0, self.text_vertices.buf.slice(..));
                pass.draw(0..text_len, 0..1);
            }
        }
    }

    fn read_back(&self) -> Result<image::RgbaImage> {
        let pixels = self.readback.read(self.context.device())?;
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| Error::Render("read-back size mismatch".into()))
    }
}

/// The caption in white up to SUCCESS, which is green, and CONTACT in red after it on
/// a `collision`.
fn caption_spans(caption: &str, collision: bool) -> Vec<Span<'_>> {
    let (main, tail) = match caption.find("SUCCESS") {
        Some(i) => caption.split_at(i),
        None => (caption, ""),
    };
    let mut spans = vec![
        Span {
            text: main,
            color: [1.0, 1.0, 1.0, 1.0],
        },
        Span {
            text: tail,
            color: [0.2, 1.0, 0.25, 1.0],
        },
    ];
    if collision {
        spans.push(Span {
            text: "  CONTACT",
            color: [1.0, 0.25, 0.2, 1.0],
        });
    }
    spans
}
