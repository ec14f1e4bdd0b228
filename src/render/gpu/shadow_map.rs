//! The key light's shadow map: drawn by the shadow pass, sampled by the scene pass.

use super::pass::{image_texture, whole_view};
use super::DEPTH_FORMAT;

/// A square depth texture and the comparison sampler that filters it.
pub(super) struct ShadowMap {
    pub(super) view: wgpu::TextureView,
    pub(super) sampler: wgpu::Sampler,
}

impl ShadowMap {
    /// A map of `size` x `size` texels.
    pub(super) fn new(device: &wgpu::Device, size: u32) -> ShadowMap {
        let texture = image_texture(
            device,
            "shadow map",
            (size, size),
            DEPTH_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        ShadowMap {
            view: whole_view(&texture),
            sampler,
        }
    }
}
