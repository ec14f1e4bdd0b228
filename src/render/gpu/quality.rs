//! Image quality against speed, and what each level means in numbers.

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
pub(super) struct Profile {
    /// Samples per pixel of the scene pass (1 or 4).
    pub(super) samples: u32,
    /// Shadow map size, texels (square).
    pub(super) shadow_size: u32,
    /// Shadow taps per side (taps = side^2) and their spacing, texels.
    pub(super) taps: u32,
    pub(super) spacing: f32,
}

impl Quality {
    pub(super) fn profile(self, device_type: wgpu::DeviceType) -> Profile {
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
