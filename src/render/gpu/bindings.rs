//! What the colour renderer's shaders read: the uniforms, the shadow map and the font
//! atlas, bound for the shadow, scene and caption pipelines.

use super::globals::Globals;
use super::pass::{image_texture, whole_view};
use super::pipeline_spec::{single_group_layout, uniform_buffer, uniform_only, UNIFORM_ENTRY};
use super::pipelines::PipelineLayouts;
use super::shadow_map::ShadowMap;
use crate::render::font::BitmapFont;

/// The uniform buffer and the bind groups of the three pipeline layouts over it.
pub(super) struct ColourBindings {
    /// [`Globals`], written before each frame.
    pub(super) globals: wgpu::Buffer,
    pub(super) scene: wgpu::BindGroup,
    /// The inset's [`Globals`] (its camera) and the scene bind group over them.
    pub(super) inset_globals: wgpu::Buffer,
    pub(super) inset_scene: wgpu::BindGroup,
    pub(super) shadow: wgpu::BindGroup,
    pub(super) text: wgpu::BindGroup,
}

impl ColourBindings {
    /// The bind groups, and the pipeline layouts the pipelines are built on.
    pub(super) fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        shadow_map: &ShadowMap,
        font: &BitmapFont,
    ) -> (ColourBindings, PipelineLayouts) {
        let globals = uniform_buffer(device, "globals", std::mem::size_of::<Globals>());
        let scene_group = scene_layout(device);
        let scene = scene_bind(device, &scene_group, &globals, shadow_map);
        let inset_globals = uniform_buffer(device, "inset globals", std::mem::size_of::<Globals>());
        let inset_scene = scene_bind(device, &scene_group, &inset_globals, shadow_map);
        let (shadow, shadow_layout) = uniform_only(device, "shadow", &globals);
        let (text_group, text) = text_group(device, &font_atlas(device, queue, font));
        let layouts = PipelineLayouts {
            scene: single_group_layout(device, &scene_group),
            shadow: shadow_layout,
            text: single_group_layout(device, &text_group),
        };
        let bindings = ColourBindings {
            globals,
            scene,
            inset_globals,
            inset_scene,
            shadow,
            text,
        };
        (bindings, layouts)
    }
}

/// Uniforms, the shadow map and its comparison sampler: the scene and x-ray pipelines.
fn scene_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("scene layout"),
        entries: &[
            UNIFORM_ENTRY,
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
    })
}

/// The scene bind group of `layout` over `globals` and the shadow map.
fn scene_bind(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    globals: &wgpu::Buffer,
    shadow_map: &ShadowMap,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("scene bind"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&shadow_map.view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(&shadow_map.sampler),
            },
        ],
    })
}

/// The font atlas: the caption pipeline.
fn text_group(
    device: &wgpu::Device,
    font_view: &wgpu::TextureView,
) -> (wgpu::BindGroupLayout, wgpu::BindGroup) {
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("text bind"),
        layout: &layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::TextureView(font_view),
        }],
    });
    (layout, bind)
}

/// `font`'s coverage atlas on the device.
fn font_atlas(device: &wgpu::Device, queue: &wgpu::Queue, font: &BitmapFont) -> wgpu::TextureView {
    let texture = image_texture(
        device,
        "font atlas",
        (font.atlas_w, font.atlas_h),
        wgpu::TextureFormat::R8Unorm,
        1,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    );
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &texture,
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
    whole_view(&texture)
}
