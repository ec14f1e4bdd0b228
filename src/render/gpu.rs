//! The off-screen wgpu renderer: no window, no surface. A shadow pass from the key
//! light, a 4x multisampled scene pass with the caption on top, a resolve, and a copy
//! into a mappable buffer (rows padded to 256 bytes) read back as an RGBA image.

use super::camera::{orthographic, Camera};
use super::font::{layout_line, BitmapFont, Span, TextVertex};
use super::mesh::{FrameRanges, SceneMeshes, SceneVertex, GROUND_CENTRE, GROUND_HALF};
use crate::error::{Error, Result};
use crate::trajectory::{BodyVisual, Frame, Trajectory};
use nalgebra::{Matrix4, Point3, Vector3};

mod depth;
pub use depth::{camera_basis, DepthImage, DepthRenderer};

/// Image quality against speed. Multisampling triples the frame time on a software
/// rasteriser while a GPU does it almost for free, hence [`Quality::Auto`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// `High` on a GPU, `Fast` on a CPU (software) adapter. The default.
    #[default]
    Auto,
    /// One sample per pixel, 1024-texel shadow map, 4 shadow taps.
    Fast,
    /// 4x multisampling, 2048-texel shadow map, 16 shadow taps.
    High,
}

/// What a quality level means in numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Profile {
    /// Samples per pixel of the scene pass (1 or 4).
    samples: u32,
    /// Shadow map size, texels (square).
    shadow_size: u32,
    /// Shadow taps per side (taps = side^2) and their spacing, texels.
    taps: u32,
    spacing: f32,
}

impl Quality {
    fn profile(self, device_type: wgpu::DeviceType) -> Profile {
        let high = match self {
            Quality::Auto => device_type != wgpu::DeviceType::Cpu,
            Quality::Fast => false,
            Quality::High => true,
        };
        if high {
            Profile {
                samples: 4,
                shadow_size: 2048,
                taps: 4,
                spacing: 1.5,
            }
        } else {
            Profile {
                samples: 1,
                shadow_size: 1024,
                taps: 2,
                spacing: 1.0,
            }
        }
    }
}
/// The shadow map covers a square of this half size (m) around the work cell centre.
const SHADOW_HALF: f32 = 3.6;
/// Centre of the region that casts and receives shadows, m.
const SHADOW_CENTRE: [f32; 3] = [GROUND_CENTRE[0], GROUND_CENTRE[1], 1.0];
/// Unit-less direction towards the key light (normalised at use): high, from the
/// camera's left, so shadows fall behind and to the right of the arm.
const LIGHT_DIR: [f32; 3] = [0.15, -0.55, 1.0];
/// Background colour, linear RGB.
const SKY: [f32; 3] = [0.60, 0.66, 0.74];
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Uniforms shared by the scene shaders; layout mirrors `Globals` in scene.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    view_proj: [f32; 16],
    light_view_proj: [f32; 16],
    eye: [f32; 4],
    light_dir: [f32; 4],
    shadow: [f32; 4],
    ground: [f32; 4],
    sky: [f32; 4],
    quality: [f32; 4],
}

/// The graphics adapter a renderer runs on, as wgpu reports it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AdapterSummary {
    pub name: String,
    /// "vulkan", "gl", "metal", "dx12", ...
    pub backend: String,
    /// "cpu", "discrete_gpu", "integrated_gpu", ...
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}, {}; driver {} {})",
            self.name, self.backend, self.device_type, self.driver, self.driver_info
        )
    }
}

/// A vertex buffer that grows to fit.
struct GrowBuffer {
    buf: wgpu::Buffer,
    cap: u64,
    label: &'static str,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, label: &'static str, cap: u64) -> Self {
        let buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: cap,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        GrowBuffer { buf, cap, label }
    }

    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        let need = bytes.len() as u64;
        if need > self.cap {
            *self = GrowBuffer::new(device, self.label, need.next_power_of_two());
        }
        if need > 0 {
            queue.write_buffer(&self.buf, 0, bytes);
        }
    }
}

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
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterSummary,
    width: u32,
    height: u32,
    padded_row: u32,
    scene_pipeline: wgpu::RenderPipeline,
    xray_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    text_pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    scene_bind: wgpu::BindGroup,
    shadow_bind: wgpu::BindGroup,
    text_bind: wgpu::BindGroup,
    profile: Profile,
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    shadow_view: wgpu::TextureView,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    vertices: GrowBuffer,
    text_vertices: GrowBuffer,
    font: BitmapFont,
    /// Meshes of the last trajectory drawn, kept while its bodies stay the same.
    cache: Option<(Vec<BodyVisual>, SceneMeshes)>,
    scratch: Vec<SceneVertex>,
}

impl Renderer {
    /// Open a graphics adapter and build everything for `width` x `height` images.
    ///
    /// Picks a GPU when there is one, otherwise Mesa's software rasterisers (lavapipe
    /// Vulkan or llvmpipe GL). `WGPU_BACKEND=vulkan|gl` restricts the choice.
    pub fn new(width: u32, height: u32) -> Result<Renderer> {
        Self::with_quality(width, height, Quality::Auto)
    }

    /// Like [`Renderer::new`] with a chosen [`Quality`] (golden-image tests use
    /// `Fast` so that every adapter draws the same way).
    pub fn with_quality(width: u32, height: u32, quality: Quality) -> Result<Renderer> {
        if width == 0 || height == 0 {
            return Err(Error::InvalidArgument {
                name: "size",
                reason: format!("{width}x{height}: width and height must be at least 1"),
            });
        }
        pollster::block_on(Self::new_async(width, height, quality))
    }

    async fn new_async(width: u32, height: u32, quality: Quality) -> Result<Renderer> {
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        };
        let instance = |backends| {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = backends;
            wgpu::Instance::new(desc.with_env())
        };
        // Vulkan (or Metal) first; GL only when that finds nothing, because probing EGL
        // platforms prints warnings on a machine without a display. WGPU_BACKEND wins.
        // The drivers' probes write to stderr ("error: XDG_RUNTIME_DIR is invalid ..."
        // from the Wayland client on a headless machine): that text is kept back and
        // shown only when no adapter is found.
        let (found, probe_log) = quiet_stderr(|| {
            pollster::block_on(async {
                let mut found = instance(wgpu::Backends::VULKAN | wgpu::Backends::METAL)
                    .request_adapter(&options)
                    .await;
                if found.is_err() {
                    found = instance(wgpu::Backends::GL).request_adapter(&options).await;
                }
                found
            })
        });
        let adapter = found.map_err(|e| {
            Error::Render(format!(
                "no graphics adapter ({e}); without a GPU install Mesa \
                     (Debian: mesa-vulkan-drivers libvulkan1, or libegl1 libgl1-mesa-dri){}",
                if probe_log.trim().is_empty() {
                    String::new()
                } else {
                    format!("; the drivers said: {}", probe_log.trim())
                }
            ))
        })?;
        let info = adapter.get_info();
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: info.backend.to_string(),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        };
        let limits = adapter.limits();
        let max = limits.max_texture_dimension_2d;
        if width > max || height > max {
            return Err(Error::InvalidArgument {
                name: "size",
                reason: format!("{width}x{height} exceeds this adapter's limit of {max} pixels"),
            });
        }
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("brickgrasp renderer"),
                required_limits: limits,
                ..Default::default()
            })
            .await
            .map_err(|e| Error::Render(format!("cannot open device on {summary}: {e}")))?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let profile = quality.profile(info.device_type);
        let renderer = Self::build(device, queue, summary, profile, width, height)?;
        if let Some(e) = scope.pop().await {
            return Err(Error::Render(format!(
                "setting up on {}: {e}",
                renderer.adapter
            )));
        }
        Ok(renderer)
    }

    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter: AdapterSummary,
        profile: Profile,
        width: u32,
        height: u32,
    ) -> Result<Renderer> {
        let font = BitmapFont::builtin()?;
        let scene_src = concat!(
            include_str!("../../shaders/vertex.wgsl"),
            include_str!("../../shaders/scene.wgsl")
        );
        let text_src = include_str!("../../shaders/text.wgsl");
        let scene_mod = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(scene_src.into()),
        });
        let text_mod = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("text.wgsl"),
            source: wgpu::ShaderSource::Wgsl(text_src.into()),
        });

        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_entry = UNIFORM_ENTRY;
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene layout"),
            entries: &[
                uniform_entry,
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let text_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("text layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });

        // Render targets.
        let target = |label, format, samples, usage| {
            image_texture(&device, label, (width, height), format, samples, usage)
        };
        // Single-sampled: draw straight into the texture that is read back.
        let msaa = (profile.samples > 1).then(|| {
            target(
                "msaa colour",
                COLOR_FORMAT,
                profile.samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
        });
        let depth = target(
            "depth",
            DEPTH_FORMAT,
            profile.samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolve = target(
            "resolved colour",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let shadow = image_texture(
            &device,
            "shadow map",
            (profile.shadow_size, profile.shadow_size),
            DEPTH_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let view = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        let msaa_view = msaa.as_ref().map(view);
        let (depth_view, resolve_view, shadow_view) = (view(&depth), view(&resolve), view(&shadow));

        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });

        // Font atlas.
        let font_tex = image_texture(
            &device,
            "font atlas",
            (font.atlas_w, font.atlas_h),
            wgpu::TextureFormat::R8Unorm,
            1,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        );
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &font_tex,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &font.atlas,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(font.atlas_w),
                rows_per_image: Some(font.atlas_h),
            },
            wgpu::Extent3d {
                width: font.atlas_w,
                height: font.atlas_h,
                depth_or_array_layers: 1,
            },
        );
        let font_view = view(&font_tex);

        let scene_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene bind"),
            layout: &scene_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&shadow_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&shadow_sampler),
                },
            ],
        });
        let (shadow_bind, shadow_pl) = uniform_only(&device, "shadow", &globals);
        let text_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("text bind"),
            layout: &text_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&font_view),
            }],
        });

        // Pipelines.
        let scene_vb = [Some(scene_vertex_layout())];
        let text_attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Float32x4];
        let text_vb = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<TextVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &text_attrs,
        })];
        let layout = |l: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(l)],
                immediate_size: 0,
            })
        };
        let scene_pl = layout(&scene_layout);
        let text_pl = layout(&text_layout);
        let msaa_state = wgpu::MultisampleState {
            count: profile.samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        let opaque = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let blended = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let scene = PipelineSpec {
            label: "scene",
            layout: &scene_pl,
            module: &scene_mod,
            vertex_entry: "vs_main",
            buffers: &scene_vb,
            // Every primitive is closed and wound outwards, and the ground faces up:
            // culling back faces halves the work and keeps faces lying on the ground
            // (the bottom of the base, of a brick) from showing through it.
            primitive: triangles(Some(wgpu::Face::Back)),
            depth: depth_test(wgpu::CompareFunction::Less, true, Default::default()),
            multisample: msaa_state,
            fragment: Some(("fs_main", &opaque)),
        };
        let xray = PipelineSpec {
            label: "triads x-ray",
            depth: depth_test(wgpu::CompareFunction::Greater, false, Default::default()),
            fragment: Some(("fs_xray", &blended)),
            ..scene.clone()
        };
        let shadow_bias = wgpu::DepthBiasState {
            constant: 2,
            slope_scale: 2.0,
            clamp: 0.0,
        };
        let shadow = PipelineSpec {
            label: "shadow",
            layout: &shadow_pl,
            vertex_entry: "vs_shadow",
            primitive: triangles(None),
            depth: depth_test(wgpu::CompareFunction::Less, true, shadow_bias),
            multisample: wgpu::MultisampleState::default(),
            fragment: None,
            ..scene.clone()
        };
        let text = PipelineSpec {
            label: "text",
            layout: &text_pl,
            module: &text_mod,
            vertex_entry: "vs_text",
            buffers: &text_vb,
            primitive: triangles(None),
            depth: depth_test(wgpu::CompareFunction::Always, false, Default::default()),
            fragment: Some(("fs_text", &blended)),
            ..scene.clone()
        };
        let scene_pipeline = create_pipeline(&device, scene);
        let xray_pipeline = create_pipeline(&device, xray);
        let shadow_pipeline = create_pipeline(&device, shadow);
        let text_pipeline = create_pipeline(&device, text);

        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let vertices = GrowBuffer::new(&device, "scene vertices", 1 << 20);
        let text_vertices = GrowBuffer::new(&device, "text vertices", 1 << 14);
        Ok(Renderer {
            device,
            queue,
            adapter,
            width,
            height,
            padded_row,
            profile,
            scene_pipeline,
            xray_pipeline,
            shadow_pipeline,
            text_pipeline,
            globals,
            scene_bind,
            shadow_bind,
            text_bind,
            msaa_view,
            depth_view,
            shadow_view,
            resolve,
            resolve_view,
            readback,
            vertices,
            text_vertices,
            font,
            cache: None,
            scratch: Vec::new(),
        })
    }

    /// The adapter in use: name, backend, device type, driver, driver info.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.adapter
    }

    /// The adapter in use as one line.
    pub fn adapter_summary(&self) -> String {
        self.adapter.to_string()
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
        let ranges = self.upload(bodies, frame)?;
        if overlays == Overlays::None {
            self.draw_colour(&ranges, camera, None, "colour image")?;
            return self.read_back();
        }
        let caption = frame.caption();
        let (main, tail) = match caption.find("SUCCESS") {
            Some(i) => caption.split_at(i),
            None => (caption.as_str(), ""),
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
        if frame.collision {
            spans.push(Span {
                text: "  CONTACT",
                color: [1.0, 0.25, 0.2, 1.0],
            });
        }
        let text = layout_line(&self.font, &spans, self.width, self.height);
        self.text_vertices
            .write(&self.device, &self.queue, bytemuck::cast_slice(&text));
        self.draw_colour(&ranges, camera, Some(text.len() as u32), "frame")?;
        self.read_back()
    }

    /// World-space vertices of `frame` in the vertex buffer; the meshes are kept while
    /// the bodies stay the same.
    fn upload(&mut self, bodies: &[BodyVisual], frame: &Frame) -> Result<FrameRanges> {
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
            self.vertices
                .write(&self.device, &self.queue, bytemuck::cast_slice(&verts));
        }
        self.scratch = verts;
        ranges
    }

    /// Encode with `encode`, submit, and turn a validation error into one naming `what`.
    fn submit(&self, what: &str, encode: impl FnOnce(&mut wgpu::CommandEncoder)) -> Result<()> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(what) });
        encode(&mut enc);
        self.queue.submit([enc.finish()]);
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(Error::Render(format!("{what} on {}: {e}", self.adapter))),
            None => Ok(()),
        }
    }

    /// The shadow pass and the lit scene pass of the uploaded frame into `resolve`, then
    /// its copy into the read-back buffer. `overlay` = the caption's vertex count: with
    /// it the triads and the caption are drawn too (the clip), without it only the bodies
    /// and the ground (what a camera sees).
    fn draw_colour(
        &self,
        ranges: &FrameRanges,
        camera: &Camera,
        overlay: Option<u32>,
        what: &str,
    ) -> Result<()> {
        let globals = self.globals_for(camera);
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        self.submit(what, |enc| {
            {
                let mut pass = begin_pass(
                    enc,
                    "shadow pass",
                    None,
                    cleared_depth(&self.shadow_view, true),
                );
                pass.set_pipeline(&self.shadow_pipeline);
                pass.set_bind_group(0, &self.shadow_bind, &[]);
                pass.set_vertex_buffer(0, self.vertices.buf.slice(..));
                // The ground and the triads cast no shadow.
                pass.draw(ranges.bodies.clone(), 0..1);
            }
            {
                let [r, g, b] = SKY.map(f64::from);
                let colour = wgpu::RenderPassColorAttachment {
                    view: self.msaa_view.as_ref().unwrap_or(&self.resolve_view),
                    depth_slice: None,
                    resolve_target: self.msaa_view.as_ref().map(|_| &self.resolve_view),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                        // Multisampled: only the resolve is kept.
                        store: if self.msaa_view.is_some() {
                            wgpu::StoreOp::Discard
                        } else {
                            wgpu::StoreOp::Store
                        },
                    },
                };
                let depth = cleared_depth(&self.depth_view, false);
                let mut pass = begin_pass(enc, "scene pass", Some(colour), depth);
                pass.set_vertex_buffer(0, self.vertices.buf.slice(..));
                pass.set_pipeline(&self.scene_pipeline);
                pass.set_bind_group(0, &self.scene_bind, &[]);
                // Bodies before the ground: the depth test then skips shading the ground
                // behind them (shading dominates on a software rasteriser).
                let solid_end = match overlay {
                    Some(_) => ranges.triads.end,
                    None => ranges.bodies.end,
                };
                pass.draw(ranges.bodies.start..solid_end, 0..1);
                pass.draw(ranges.ground.clone(), 0..1);
                if let Some(text_len) = overlay {
                    pass.set_pipeline(&self.xray_pipeline);
                    pass.draw(ranges.triads.clone(), 0..1);
                    if text_len > 0 {
                        pass.set_pipeline(&self.text_pipeline);
                        pass.set_bind_group(0, &self.text_bind, &[]);
                        pass.set_vertex_buffer(0, self.text_vertices.buf.slice(..));
                        pass.draw(0..text_len, 0..1);
                    }
                }
            }
            copy_to_buffer(
                enc,
                &self.resolve,
                &self.readback,
                self.padded_row,
                (self.width, self.height),
            );
        })
    }

    fn read_back(&self) -> Result<image::RgbaImage> {
        let pixels = map_rows(
            &self.device,
            &self.readback,
            self.padded_row,
            self.width * 4,
            self.height,
        )?;
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| Error::Render("read-back size mismatch".into()))
    }
    fn globals_for(&self, camera: &Camera) -> Globals {
        let p = self.profile;
        let aspect = self.width as f32 / self.height as f32;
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

/// What differs between the renderer's pipelines.
#[derive(Clone)]
struct PipelineSpec<'a> {
    label: &'a str,
    layout: &'a wgpu::PipelineLayout,
    module: &'a wgpu::ShaderModule,
    vertex_entry: &'a str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    primitive: wgpu::PrimitiveState,
    depth: wgpu::DepthStencilState,
    multisample: wgpu::MultisampleState,
    /// Fragment entry point (in `module`) and colour targets; `None` renders depth only.
    fragment: Option<(&'a str, &'a [Option<wgpu::ColorTargetState>])>,
}

fn create_pipeline(device: &wgpu::Device, s: PipelineSpec<'_>) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(s.label),
        layout: Some(s.layout),
        vertex: wgpu::VertexState {
            module: s.module,
            entry_point: Some(s.vertex_entry),
            compilation_options: Default::default(),
            buffers: s.buffers,
        },
        primitive: s.primitive,
        depth_stencil: Some(s.depth),
        multisample: s.multisample,
        fragment: s.fragment.map(|(entry, targets)| wgpu::FragmentState {
            module: s.module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// Binding 0 of every pass: the uniforms, seen by both shader stages.
const UNIFORM_ENTRY: wgpu::BindGroupLayoutEntry = wgpu::BindGroupLayoutEntry {
    binding: 0,
    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
    ty: wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Uniform,
        has_dynamic_offset: false,
        min_binding_size: None,
    },
    count: None,
};

/// Position, normal, colour and flags of a [`SceneVertex`], as the WGSL reads them.
const SCENE_ATTRS: [wgpu::VertexAttribute; 4] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Uint32];

fn scene_vertex_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<SceneVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &SCENE_ATTRS,
    }
}

/// A 2-D, single-mip image of `size` (width, height) pixels.
fn image_texture(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    samples: u32,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: samples,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// A uniform-only bind group (binding 0 = `globals`) and the pipeline layout over it.
fn uniform_only(
    device: &wgpu::Device,
    label: &str,
    globals: &wgpu::Buffer,
) -> (wgpu::BindGroup, wgpu::PipelineLayout) {
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[UNIFORM_ENTRY],
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: globals.as_entire_binding(),
        }],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    (bind, pipeline_layout)
}

/// Triangle lists wound counter-clockwise, back faces culled or not.
fn triangles(cull: Option<wgpu::Face>) -> wgpu::PrimitiveState {
    wgpu::PrimitiveState {
        topology: wgpu::PrimitiveTopology::TriangleList,
        front_face: wgpu::FrontFace::Ccw,
        cull_mode: cull,
        ..Default::default()
    }
}

fn depth_test(
    compare: wgpu::CompareFunction,
    write: bool,
    bias: wgpu::DepthBiasState,
) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: wgpu::StencilState::default(),
        bias,
    }
}

/// Begin a render pass into `colour` (none for a depth-only pass) and `depth`.
fn begin_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    colour: Option<wgpu::RenderPassColorAttachment<'_>>,
    depth: wgpu::RenderPassDepthStencilAttachment<'_>,
) -> wgpu::RenderPass<'e> {
    let colours = [colour];
    let n = usize::from(colours[0].is_some());
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &colours[..n],
        depth_stencil_attachment: Some(depth),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A depth attachment cleared to the far plane; `keep` stores it (the shadow map, read
/// by the scene pass), otherwise it is discarded after the pass.
fn cleared_depth(
    view: &wgpu::TextureView,
    keep: bool,
) -> wgpu::RenderPassDepthStencilAttachment<'_> {
    wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load: wgpu::LoadOp::Clear(1.0),
            store: if keep {
                wgpu::StoreOp::Store
            } else {
                wgpu::StoreOp::Discard
            },
        }),
        stencil_ops: None,
    }
}

/// Copy the whole of `texture` (`size` = width, height in pixels) into `buffer`, rows
/// padded to `padded_row` bytes.
fn copy_to_buffer(
    enc: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    padded_row: u32,
    (width, height): (u32, u32),
) {
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
}

/// Map `buffer` and copy out `height` rows of `row` bytes from rows padded to `padded`.
fn map_rows(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    padded: u32,
    row: u32,
    height: u32,
) -> Result<Vec<u8>> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        // The receiver outlives the poll below; a send failure cannot happen.
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Render(format!("waiting for the image: {e}")))?;
    rx.recv()
        .map_err(|_| Error::Render("read-back callback never ran".into()))?
        .map_err(|e| Error::Render(format!("mapping the read-back buffer: {e}")))?;
    let mut out = Vec::with_capacity((row * height) as usize);
    {
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::Render(format!("reading the mapped image: {e}")))?;
        for y in 0..height as usize {
            let start = y * padded as usize;
            out.extend_from_slice(&data[start..start + row as usize]);
        }
    }
    buffer.unmap();
    Ok(out)
}

/// Held while fd 2 is swapped for a probe.
#[cfg(unix)]
static PROBE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Run `f` with the process's stderr (fd 2) sent to a temporary file; return its result
/// and what was written there. Only the drivers' adapter probe runs under it, briefly.
/// Calls are serialised: fd 2 is one per process, and two renderers set up on two
/// threads at once used to interleave the swaps, which showed one probe's text and left
/// stderr pointing at the other's deleted file.
#[cfg(unix)]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> (T, String) {
    use std::io::Read;
    use std::os::fd::AsRawFd;
    /// Puts the saved descriptor back as fd 2 when dropped, also when `f` panics.
    struct Restore(libc::c_int);
    impl Drop for Restore {
        fn drop(&mut self) {
            // SAFETY: `self.0` is the duplicate of fd 2 this function made and owns.
            unsafe {
                libc::dup2(self.0, 2);
                libc::close(self.0);
            }
        }
    }
    // A probe that panicked has had fd 2 restored by its `Restore`: the lock's data is
    // sound, go on.
    let _probe = PROBE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let path = std::env::temp_dir().join(format!("brickgrasp-probe-{}.log", std::process::id()));
    let Ok(mut file) = std::fs::File::options()
        .create(true)
        .truncate(true)
        .read(true)
        .write(true)
        .open(&path)
    else {
        return (f(), String::new());
    };
    let _ = std::fs::remove_file(&path);
    // SAFETY: plain descriptor calls on fds this function owns (the duplicate of 2 and
    // the open file).
    let saved = unsafe { libc::dup(2) };
    if saved < 0 {
        return (f(), String::new());
    }
    let restore = Restore(saved);
    if unsafe { libc::dup2(file.as_raw_fd(), 2) } < 0 {
        drop(restore);
        return (f(), String::new());
    }
    let out = f();
    drop(restore);
    let mut text = String::new();
    use std::io::Seek;
    if file.seek(std::io::SeekFrom::Start(0)).is_ok() {
        let _ = file.read_to_string(&mut text);
    }
    (out, text)
}

#[cfg(not(unix))]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> (T, String) {
    (f(), String::new())
}

#[cfg(all(test, unix))]
mod tests {
    #[test]
    fn probe_output_is_kept_back_and_returned() {
        let msg = b"error: XDG_RUNTIME_DIR is invalid or not set in the environment.\n";
        // SAFETY: writes a valid buffer to fd 2.
        let (n, text) =
            super::quiet_stderr(|| unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) });
        assert_eq!(n, msg.len() as isize);
        assert!(text.contains("XDG_RUNTIME_DIR"), "{text:?}");
    }

    /// The identity of the file behind fd 2 (outside any probe).
    fn stderr_file() -> (u64, u64) {
        let _probe = super::PROBE
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // SAFETY: fstat fills the zeroed struct it is given.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::fstat(2, &mut st) }, 0);
        (st.st_dev as u64, st.st_ino as u64)
    }

    #[test]
    fn probes_on_several_threads_keep_their_own_text_and_restore_stderr() {
        let before = stderr_file();
        let texts: Vec<(String, String)> = std::thread::scope(|scope| {
            let probes: Vec<_> = (0..4)
                .map(|k| {
                    scope.spawn(move || {
                        let msg = format!("probe {k} says hello\n");
                        let ((), text) = super::quiet_stderr(|| {
                            // SAFETY: writes a valid buffer to fd 2.
                            unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) };
                            // Long enough that unserialised probes would overlap.
                            std::thread::sleep(std::time::Duration::from_millis(30));
                        });
                        (msg, text)
                    })
                })
                .collect();
            probes
                .into_iter()
                .map(|p| p.join().expect("probe"))
                .collect()
        });
        for (msg, text) in &texts {
            assert_eq!(text, msg);
        }
        assert_eq!(stderr_file(), before, "fd 2 no longer points where it did");
    }

    #[test]
    fn a_probe_that_panics_still_restores_stderr() {
        let before = stderr_file();
        let caught = std::panic::catch_unwind(|| super::quiet_stderr(|| panic!("driver")));
        assert!(caught.is_err());
        assert_eq!(stderr_file(), before, "fd 2 no longer points where it did");
        // The lock is usable again.
        let ((), text) = super::quiet_stderr(|| ());
        assert_eq!(text, "");
    }
}
