//! The images the scene pass draws into.

use super::pass::{image_texture, whole_view};
use super::{COLOR_FORMAT, DEPTH_FORMAT};

/// Colour and depth targets of the scene pass at the image size.
pub(super) struct ColourTargets {
    /// Multisampled colour, resolved into `resolve`; none when single-sampled.
    msaa_view: Option<wgpu::TextureView>,
    pub(super) depth_view: wgpu::TextureView,
    /// The single-sampled image that is read back.
    pub(super) resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
}

impl ColourTargets {
    pub(super) fn new(device: &wgpu::Device, size: (u32, u32), samples: u32) -> ColourTargets {
        let target = |label, format, samples, usage| {
            image_texture(device, label, size, format, samples, usage)
        };
        // Single-sampled: draw straight into the texture that is read back.
        let msaa = (samples > 1).then(|| {
            target(
                "msaa colour",
                COLOR_FORMAT,
                samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
        });
        let depth = target(
            "depth",
            DEPTH_FORMAT,
            samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolve = target(
            "resolved colour",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        ColourTargets {
            msaa_view: msaa.as_ref().map(whole_view),
            depth_view: whole_view(&depth),
            resolve_view: whole_view(&resolve),
            resolve,
        }
    }

    /// The colour attachment of the scene pass, cleared to `clear`; multisampled, only
    /// the resolve is kept.
    pub(super) fn colour_attachment(
        &self,
        clear: wgpu::Color,
    ) -> wgpu::RenderPassColorAttachment<'_> {
        wgpu::RenderPassColorAttachment {
            view: self.msaa_view.as_ref().unwrap_or(&self.resolve_view),
            depth_slice: None,
            resolve_target: self.msaa_view.as_ref().map(|_| &self.resolve_view),
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(clear),
                store: if self.msaa_view.is_some() {
                    wgpu::StoreOp::Discard
                } else {
                    wgpu::StoreOp::Store
                },
            },
        }
    }
}
