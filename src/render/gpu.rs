//! The off-screen wgpu renderers: no window, no surface. [`Renderer`] draws a shadow
//! pass from the key light, a (multisampled) scene pass with the caption on top, a
//! resolve, and a copy into a mappable buffer (rows padded to 256 bytes) read back as an
//! RGBA image; [`DepthRenderer`] draws metric depth. Both are built on a shared
//! [`GpuContext`](super::GpuContext).

mod bindings;
mod depth;
mod depth_image;
mod globals;
mod grow_buffer;
mod pass;
mod pipeline_spec;
mod pipelines;
mod quality;
mod readback;
mod renderer;
mod scene_vertices;
mod shadow_map;
mod targets;

pub use depth::{camera_basis, DepthRenderer};
pub use depth_image::DepthImage;
pub use quality::Quality;
pub use renderer::{Overlays, Renderer, StageTimes};

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
