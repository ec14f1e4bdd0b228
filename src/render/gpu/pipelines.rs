//! The colour renderer's four pipelines: the shadow pass, the lit scene, the x-ray of
//! hidden triads, and the caption.

use super::pipeline_spec::{depth_test, scene_vertex_layout, shader, triangles, PipelineSpec};
use super::COLOR_FORMAT;
use crate::render::font::TextVertex;

/// The pipeline layouts the pipelines are built on (from [`super::bindings`]).
pub(super) struct PipelineLayouts {
    pub(super) scene: wgpu::PipelineLayout,
    pub(super) shadow: wgpu::PipelineLayout,
    pub(super) text: wgpu::PipelineLayout,
}

pub(super) struct ColourPipelines {
    pub(super) scene: wgpu::RenderPipeline,
    pub(super) xray: wgpu::RenderPipeline,
    pub(super) shadow: wgpu::RenderPipeline,
    pub(super) text: wgpu::RenderPipeline,
    /// The inset's backdrop: sky colour at the far plane, depth written.
    pub(super) backdrop: wgpu::RenderPipeline,
}

const OPAQUE: [Option<wgpu::ColorTargetState>; 1] = [Some(wgpu::ColorTargetState {
    format: COLOR_FORMAT,
    blend: None,
    write_mask: wgpu::ColorWrites::ALL,
})];
const BLENDED: [Option<wgpu::ColorTargetState>; 1] = [Some(wgpu::ColorTargetState {
    format: COLOR_FORMAT,
    blend: Some(wgpu::BlendState::ALPHA_BLENDING),
    write_mask: wgpu::ColorWrites::ALL,
})];

impl ColourPipelines {
    /// The pipelines on `layouts`, the scene pass at `samples` per pixel.
    pub(super) fn new(
        device: &wgpu::Device,
        layouts: &PipelineLayouts,
        samples: u32,
    ) -> ColourPipelines {
        let scene_src = concat!(
            include_str!("../../../shaders/vertex.wgsl"),
            include_str!("../../../shaders/scene.wgsl")
        );
        let module = shader(device, "scene.wgsl", scene_src);
        let buffers = [Some(scene_vertex_layout())];
        let scene = scene_spec(&layouts.scene, &module, &buffers, samples);
        let xray = PipelineSpec {
            label: "triads x-ray",
            depth: depth_test(wgpu::CompareFunction::Greater, false, Default::default()),
            fragment: Some(("fs_xray", &BLENDED)),
            ..scene.clone()
        };
        let shadow = PipelineSpec {
            label: "shadow",
            layout: &layouts.shadow,
            vertex_entry: "vs_shadow",
            primitive: triangles(None),
            depth: depth_test(wgpu::CompareFunction::Less, true, SHADOW_BIAS),
            multisample: wgpu::MultisampleState::default(),
            fragment: None,
            ..scene.clone()
        };
        let text = text_pipeline(device, &layouts.text, scene.multisample, false);
        let backdrop = text_pipeline(device, &layouts.text, scene.multisample, true);
        ColourPipelines {
            scene: scene.create(device),
            xray: xray.create(device),
            shadow: shadow.create(device),
            text,
            backdrop,
        }
    }
}

/// Slope-scaled bias of the shadow pass, against shadow acne.
const SHADOW_BIAS: wgpu::DepthBiasState = wgpu::DepthBiasState {
    constant: 2,
    slope_scale: 2.0,
    clamp: 0.0,
};

/// The lit scene: the one the others vary.
fn scene_spec<'a>(
    layout: &'a wgpu::PipelineLayout,
    module: &'a wgpu::ShaderModule,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    samples: u32,
) -> PipelineSpec<'a> {
    PipelineSpec {
        label: "scene",
        layout,
        module,
        vertex_entry: "vs_main",
        buffers,
        // Every primitive is closed and wound outwards, and the ground faces up:
        // culling back faces halves the work and keeps faces lying on the ground
        // (the bottom of the base, of a brick) from showing through it.
        primitive: triangles(Some(wgpu::Face::Back)),
        depth: depth_test(wgpu::CompareFunction::Less, true, Default::default()),
        multisample: wgpu::MultisampleState {
            count: samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        },
        fragment: Some(("fs_main", &OPAQUE)),
    }
}

/// The caption, blended over the scene in its pass (hence its `multisample`); as the
/// `backdrop`, solid quads at the far plane that write depth (the inset's ground).
fn text_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    multisample: wgpu::MultisampleState,
    backdrop: bool,
) -> wgpu::RenderPipeline {
    let module = shader(
        device,
        "text.wgsl",
        include_str!("../../../shaders/text.wgsl"),
    );
    let attributes = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Float32x4];
    let buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<TextVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &attributes,
    })];
    PipelineSpec {
        label: if backdrop { "inset backdrop" } else { "text" },
        layout,
        module: &module,
        vertex_entry: if backdrop { "vs_backdrop" } else { "vs_text" },
        buffers: &buffers,
        primitive: triangles(None),
        depth: depth_test(wgpu::CompareFunction::Always, backdrop, Default::default()),
        multisample,
        fragment: Some(("fs_text", &BLENDED)),
    }
    .create(device)
}
