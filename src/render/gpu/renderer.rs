//! The colour renderer: the lit scene with its caption and triads, read back as RGBA.

use super::bindings::ColourBindings;
use super::globals::{Globals, ShadowWindow, SKY};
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
use crate::render::font::{
    layout_line, layout_line_at, solid_rect, text_scale, BitmapFont, Span, TextVertex,
};
use crate::render::mesh::FrameRanges;
use crate::render::view::{inset_rect, Shot, INSET_SPAN_M};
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

/// Frames in flight in [`Renderer::render_frames`]: one drawn while one is read back.
const IN_FLIGHT: usize = 2;

/// Where the time of one frame goes, milliseconds (medians of repeats), each stage
/// submitted and waited for on its own ([`Renderer::stage_times`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Body vertices moved to the world and the caption laid out, on the CPU, and
    /// written to the device.
    pub build_ms: f64,
    /// The shadow pass from the key light.
    pub shadow_ms: f64,
    /// The lit scene pass with triads and caption (and the resolve when multisampled).
    pub scene_ms: f64,
    /// The copy of the image into the read-back buffer.
    pub copy_ms: f64,
    /// Mapping that buffer and taking the rows out.
    pub map_ms: f64,
    /// The whole frame as [`Renderer::render_frame`] draws it, one submission.
    pub frame_ms: f64,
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
    /// A ring of read-back buffers: frame N+1 is drawn while frame N is copied out.
    readbacks: Vec<ReadBack>,
    vertices: SceneVertices,
    text_vertices: GrowBuffer,
    font: BitmapFont,
    /// Draw only the casters' window of the shadow map ([`ShadowWindow`]); off, the
    /// whole map as before (kept to measure the difference).
    fit_shadow: bool,
    /// The window the last uploaded frame's shadow pass draws.
    shadow_window: ShadowWindow,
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
                readbacks: (0..IN_FLIGHT)
                    .map(|_| ReadBack::new(device, "read-back", (width, height), 4))
                    .collect(),
                vertices: SceneVertices::new(device),
                text_vertices: GrowBuffer::new(device, "text vertices", 1 << 14),
                context: context.clone(),
                width,
                height,
                profile,
                font,
                fit_shadow: true,
                shadow_window: ShadowWindow::new(std::iter::empty(), profile.shadow_size, false),
            }
        })
    }

    /// Draw the whole shadow map each frame instead of the casters' window (off by
    /// default; the images agree within the golden tolerance): to measure what the
    /// window saves.
    pub fn set_whole_shadow_map(&mut self, whole: bool) {
        self.fit_shadow = !whole;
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
        self.render_shot(traj, frame_index, &Shot::plain(*camera))
    }

    /// Draw frame `frame_index` of `traj` as `shot` says: its camera, and the close-up
    /// inset when it has one; with caption and triads.
    pub fn render_shot(
        &mut self,
        traj: &Trajectory,
        frame_index: usize,
        shot: &Shot,
    ) -> Result<image::RgbaImage> {
        let frame = frame_of(traj, frame_index)?;
        let index = self.submit_frame(&traj.bodies, frame, shot, Overlays::CaptionAndTriads, 0)?;
        self.collect(0, index)
    }

    /// Draw one frame whose body poses follow `bodies`, with `overlays` over it.
    pub fn render(
        &mut self,
        bodies: &[BodyVisual],
        frame: &Frame,
        camera: &Camera,
        overlays: Overlays,
    ) -> Result<image::RgbaImage> {
        let index = self.submit_frame(bodies, frame, &Shot::plain(*camera), overlays, 0)?;
        self.collect(0, index)
    }

    /// Draw frames `picks` of `traj` (each an index into its frames), frame i as
    /// `shot(i)` says, with caption and triads, and hand the k-th image to
    /// `sink(k, image)` in order. Frame k+1 is drawn while frame k is read back (and
    /// while `sink` encodes it), which on a software rasteriser overlaps the CPU's
    /// share of one frame with the rasteriser threads' share of the next.
    pub fn render_frames(
        &mut self,
        traj: &Trajectory,
        picks: &[usize],
        shot: &dyn Fn(usize) -> Result<Shot>,
        sink: &mut dyn FnMut(usize, image::RgbaImage) -> Result<()>,
    ) -> Result<()> {
        let mut pending = std::collections::VecDeque::with_capacity(IN_FLIGHT);
        let drawn = self.draw_frames(traj, picks, shot, sink, &mut pending);
        if drawn.is_err() {
            // Leave no buffer waiting for a mapping: the renderer stays usable.
            while let Some((_, s, index)) = pending.pop_front() {
                let _ = self.collect(s, index);
            }
        }
        drawn
    }

    /// The loop of [`Renderer::render_frames`]; `pending` holds the frames in flight
    /// (clip index, read-back slot, submission).
    fn draw_frames(
        &mut self,
        traj: &Trajectory,
        picks: &[usize],
        shot: &dyn Fn(usize) -> Result<Shot>,
        sink: &mut dyn FnMut(usize, image::RgbaImage) -> Result<()>,
        pending: &mut std::collections::VecDeque<(usize, usize, wgpu::SubmissionIndex)>,
    ) -> Result<()> {
        for (k, &i) in picks.iter().enumerate() {
            let frame = frame_of(traj, i)?;
            let slot = k % IN_FLIGHT;
            if pending.len() == IN_FLIGHT {
                if let Some((kk, s, index)) = pending.pop_front() {
                    sink(kk, self.collect(s, index)?)?;
                }
            }
            let index = self.submit_frame(
                &traj.bodies,
                frame,
                &shot(i)?,
                Overlays::CaptionAndTriads,
                slot,
            )?;
            pending.push_back((k, slot, index));
        }
        while let Some((kk, s, index)) = pending.pop_front() {
            sink(kk, self.collect(s, index)?)?;
        }
        Ok(())
    }

    /// Time each stage of frame `frame_index` of `traj` on its own, `repeats` times
    /// after one warm-up (medians): where a frame's milliseconds go.
    pub fn stage_times(
        &mut self,
        traj: &Trajectory,
        frame_index: usize,
        camera: &Camera,
        repeats: usize,
    ) -> Result<StageTimes> {
        let frame = frame_of(traj, frame_index)?;
        camera.validate()?;
        let mut samples: [Vec<f64>; 6] = Default::default();
        let ms = |t: std::time::Instant| t.elapsed().as_secs_f64() * 1e3;
        for rep in 0..repeats.max(1) + 1 {
            let t = std::time::Instant::now();
            let shot = Shot::plain(*camera);
            let (ranges, overlay) = self.upload(&traj.bodies, frame, &shot, true)?;
            let build = ms(t);
            let t = std::time::Instant::now();
            let i = self
                .context
                .submit("shadow", |enc| self.shadow_pass(enc, &ranges))?;
            self.context.wait(Some(i))?;
            let shadow = ms(t);
            let t = std::time::Instant::now();
            let i = self.context.submit("scene", |enc| {
                self.scene_pass(enc, &ranges, overlay.as_ref())
            })?;
            self.context.wait(Some(i))?;
            let scene = ms(t);
            let t = std::time::Instant::now();
            let i = self.context.submit("copy", |enc| {
                self.readbacks[0].copy_from(enc, &self.targets.resolve)
            })?;
            self.context.wait(Some(i))?;
            let copy = ms(t);
            let t = std::time::Instant::now();
            self.readbacks[0].read(self.context.device())?;
            let map = ms(t);
            let t = std::time::Instant::now();
            self.render_frame(traj, frame_index, camera)?;
            let whole = ms(t);
            if rep > 0 {
                for (v, x) in samples
                    .iter_mut()
                    .zip([build, shadow, scene, copy, map, whole])
                {
                    v.push(x);
                }
            }
        }
        let [build, shadow, scene, copy, map, whole] =
            samples.map(|mut v| crate::distribution::median(&mut v));
        Ok(StageTimes {
            build_ms: build,
            shadow_ms: shadow,
            scene_ms: scene,
            copy_ms: copy,
            map_ms: map,
            frame_ms: whole,
        })
    }

    /// The frame's vertices, uniforms and (with `overlay`) caption and inset on the
    /// device; the vertex ranges, and with `overlay` where its parts lie.
    fn upload(
        &mut self,
        bodies: &[BodyVisual],
        frame: &Frame,
        shot: &Shot,
        overlay: bool,
    ) -> Result<(FrameRanges, Option<OverlayRanges>)> {
        let (device, queue) = (self.context.device(), self.context.queue());
        let ranges = self.vertices.upload(device, queue, bodies, frame)?;
        let window = ShadowWindow::new(
            self.vertices.positions(ranges.bodies.clone()),
            self.profile.shadow_size,
            self.fit_shadow,
        );
        self.shadow_window = window;
        let aspect = self.width as f32 / self.height as f32;
        let globals = Globals::new(&shot.camera, aspect, self.profile, window);
        queue.write_buffer(&self.bindings.globals, 0, bytemuck::bytes_of(&globals));
        if !overlay {
            return Ok((ranges, None));
        }
        let (w, h) = (self.width, self.height);
        let mut text: Vec<TextVertex> = Vec::new();
        let inset = match &shot.inset {
            Some(camera) => {
                let rect = inset_rect(w, h);
                let inset_aspect = rect.2 as f32 / rect.3 as f32;
                let g = Globals::new(camera, inset_aspect, self.profile, window);
                queue.write_buffer(&self.bindings.inset_globals, 0, bytemuck::bytes_of(&g));
                let [r, gg, b] = SKY;
                // Under the inset's viewport the whole image maps onto the inset.
                text.extend(solid_rect(
                    (0.0, 0.0, w as f32, h as f32),
                    [r, gg, b, 1.0],
                    w,
                    h,
                ));
                Some(rect)
            }
            None => None,
        };
        let backdrop_end = text.len() as u32;
        if let Some(rect) = inset {
            inset_frame(&self.font, rect, w, h, &mut text);
        }
        let status = frame.status();
        let spans = caption_spans(&status, frame.collision);
        text.extend(layout_line(&self.font, &spans, w, h));
        if !frame.note.is_empty() {
            // The task's note on its own line: on one line a long one ran off the frame.
            let note = [Span {
                text: &frame.note,
                color: [1.0, 1.0, 1.0, 1.0],
            }];
            text.extend(layout_line_at(
                &self.font,
                &note,
                w,
                h,
                second_line_origin(&self.font, w, h),
            ));
        }
        self.text_vertices
            .write(device, queue, bytemuck::cast_slice(&text));
        Ok((
            ranges,
            Some(OverlayRanges {
                inset,
                backdrop: 0..backdrop_end,
                text: backdrop_end..text.len() as u32,
            }),
        ))
    }

    /// Upload one frame and submit its shadow pass, scene pass and copy into read-back
    /// slot `slot`, whose mapping is requested; not waited for.
    fn submit_frame(
        &mut self,
        bodies: &[BodyVisual],
        frame: &Frame,
        shot: &Shot,
        overlays: Overlays,
        slot: usize,
    ) -> Result<wgpu::SubmissionIndex> {
        shot.camera.validate()?;
        if let Some(c) = &shot.inset {
            c.validate()?;
        }
        let overlay = overlays == Overlays::CaptionAndTriads;
        let (ranges, overlay) = self.upload(bodies, frame, shot, overlay)?;
        let what = if overlay.is_some() {
            "frame"
        } else {
            "colour image"
        };
        let index = self.context.submit(what, |enc| {
            self.shadow_pass(enc, &ranges);
            self.scene_pass(enc, &ranges, overlay.as_ref());
            self.readbacks[slot].copy_from(enc, &self.targets.resolve);
        })?;
        self.readbacks[slot].request();
        Ok(index)
    }

    /// The image of read-back slot `slot`, once submission `index` has run.
    fn collect(&mut self, slot: usize, index: wgpu::SubmissionIndex) -> Result<image::RgbaImage> {
        let pixels = self.readbacks[slot].collect(self.context.device(), Some(index))?;
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| Error::Render("read-back size mismatch".into()))
    }

    /// The bodies into the shadow map (the ground and the triads cast no shadow).
    fn shadow_pass(&self, enc: &mut wgpu::CommandEncoder, ranges: &FrameRanges) {
        let depth = cleared_depth(&self.shadow_map.view, true);
        let mut pass = begin_pass(enc, "shadow pass", None, depth);
        let w = self.shadow_window;
        pass.set_viewport(0.0, 0.0, w.cols as f32, w.rows as f32, 0.0, 1.0);
        pass.set_scissor_rect(0, 0, w.cols, w.rows);
        pass.set_pipeline(&self.pipelines.shadow);
        pass.set_bind_group(0, &self.bindings.shadow, &[]);
        pass.set_vertex_buffer(0, self.vertices.buffer.buf.slice(..));
        pass.draw(ranges.bodies.clone(), 0..1);
    }

    /// The lit bodies and ground, and with `overlay` the triads (solid, then faint
    /// where hidden), the inset and the caption.
    fn scene_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        ranges: &FrameRanges,
        overlay: Option<&OverlayRanges>,
    ) {
        let [r, g, b] = SKY.map(f64::from);
        let colour = self
            .targets
            .colour_attachment(wgpu::Color { r, g, b, a: 1.0 });
        let depth = cleared_depth(&self.targets.depth_view, false);
        let mut pass = begin_pass(enc, "scene pass", Some(colour), depth);
        self.draw_scene(&mut pass, ranges, &self.bindings.scene, overlay.is_some());
        let Some(overlay) = overlay else { return };
        if let Some((x, y, w, h)) = overlay.inset {
            // The close-up: a fresh background and depth under it, then the scene again
            // through the inset's camera.
            pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
            pass.set_scissor_rect(x, y, w, h);
            pass.set_pipeline(&self.pipelines.backdrop);
            pass.set_bind_group(0, &self.bindings.text, &[]);
            pass.set_vertex_buffer(0, self.text_vertices.buf.slice(..));
            pass.draw(overlay.backdrop.clone(), 0..1);
            self.draw_scene(&mut pass, ranges, &self.bindings.inset_scene, true);
            pass.set_viewport(0.0, 0.0, self.width as f32, self.height as f32, 0.0, 1.0);
            pass.set_scissor_rect(0, 0, self.width, self.height);
        }
        if !overlay.text.is_empty() {
            pass.set_pipeline(&self.pipelines.text);
            pass.set_bind_group(0, &self.bindings.text, &[]);
            pass.set_vertex_buffer(0, self.text_vertices.buf.slice(..));
            pass.draw(overlay.text.clone(), 0..1);
        }
    }

    /// The lit bodies and the ground through the camera of `scene` (a bind group over
    /// the main or the inset's uniforms), with `triads` the triads too.
    fn draw_scene(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        ranges: &FrameRanges,
        scene: &wgpu::BindGroup,
        triads: bool,
    ) {
        pass.set_vertex_buffer(0, self.vertices.buffer.buf.slice(..));
        pass.set_pipeline(&self.pipelines.scene);
        pass.set_bind_group(0, scene, &[]);
        // Bodies before the ground: the depth test then skips shading the ground
        // behind them (shading dominates on a software rasteriser).
        let solid_end = if triads {
            ranges.triads.end
        } else {
            ranges.bodies.end
        };
        pass.draw(ranges.bodies.start..solid_end, 0..1);
        pass.draw(ranges.ground.clone(), 0..1);
        if triads {
            pass.set_pipeline(&self.pipelines.xray);
            pass.draw(ranges.triads.clone(), 0..1);
        }
    }
}

/// Where the overlay's parts lie in the text vertex buffer.
struct OverlayRanges {
    /// The inset's rectangle (left, top, width, height), if there is one.
    inset: Option<(u32, u32, u32, u32)>,
    /// The inset's backdrop (empty without an inset).
    backdrop: std::ops::Range<u32>,
    /// The inset's frame, label and scale bar, and the caption.
    text: std::ops::Range<u32>,
}

/// Length of the inset's scale bar, m.
const SCALE_BAR_M: f32 = 0.05;

/// The inset's frame, its label and a 50 mm scale bar (true at the target's depth).
fn inset_frame(
    font: &BitmapFont,
    (x, y, w, h): (u32, u32, u32, u32),
    width: u32,
    height: u32,
    out: &mut Vec<TextVertex>,
) {
    let s = text_scale(width, height) as f32;
    let (x0, y0, x1, y1) = (x as f32, y as f32, (x + w) as f32, (y + h) as f32);
    let t = s.max(1.0);
    let edge = [0.06, 0.06, 0.07, 1.0];
    for r in [
        (x0 - t, y0 - t, x1 + t, y0),
        (x0 - t, y1, x1 + t, y1 + t),
        (x0 - t, y0, x0, y1),
        (x1, y0, x1 + t, y1),
    ] {
        out.extend(solid_rect(r, edge, width, height));
    }
    let white = [1.0, 1.0, 1.0, 1.0];
    let label = [Span {
        text: "close-up",
        color: white,
    }];
    out.extend(layout_line_at(
        font,
        &label,
        width,
        height,
        (x0 + 2.0 * s, y0 + 2.0 * s),
    ));
    let bar = SCALE_BAR_M / INSET_SPAN_M * h as f32;
    let (bx, by) = (x0 + 4.0 * s, y1 - 4.0 * s);
    out.extend(solid_rect(
        (bx - s, by - 3.0 * s, bx + bar + s, by + s),
        [0.0, 0.0, 0.0, 0.55],
        width,
        height,
    ));
    out.extend(solid_rect(
        (bx, by - 2.0 * s, bx + bar, by),
        white,
        width,
        height,
    ));
    let tag = [Span {
        text: "50 mm",
        color: white,
    }];
    let gh = font.glyph_h as f32 * s + 6.0 * s;
    out.extend(layout_line_at(
        font,
        &tag,
        width,
        height,
        (bx - 3.0 * s, by - 3.0 * s - gh),
    ));
}

/// Frame `frame_index` of `traj`, or an error naming it.
fn frame_of(traj: &Trajectory, frame_index: usize) -> Result<&Frame> {
    traj.frames
        .get(frame_index)
        .ok_or_else(|| Error::InvalidArgument {
            name: "frame",
            reason: format!(
                "frame {frame_index} does not exist (the trajectory has {} frames)",
                traj.frames.len()
            ),
        })
}

/// Where the caption's second line (the task's note) starts: under the first line's
/// panel (3 px of padding a side at scale 1), pixels, y down.
fn second_line_origin(font: &BitmapFont, width: u32, height: u32) -> (f32, f32) {
    let s = text_scale(width, height) as f32;
    (
        4.0 * s,
        4.0 * s + font.glyph_h as f32 * s + 6.0 * s + 2.0 * s,
    )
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
