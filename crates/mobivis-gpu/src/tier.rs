//! Capability tiers: what a renderer may assume about the device.

use serde::Serialize;

/// The capability tier a renderer targets. `Full` is whatever the adapter
/// offers; `Mobile` clamps to WebGL2 / GLES 3 class devices; `Minimal`
/// removes 3D textures too (GLES 2 class phones of the 2012 papers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Tier {
    /// Everything the adapter offers.
    Full,
    /// `wgpu::Limits::downlevel_webgl2_defaults()`: 3D textures ≤ 256 per
    /// axis, 2D ≤ 2048, no compute, no storage buffers or textures.
    Mobile,
    /// `Mobile` without 3D textures.
    Minimal,
}

impl std::str::FromStr for Tier {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "full" | "auto" | "" => Ok(Tier::Full),
            "mobile" => Ok(Tier::Mobile),
            "minimal" => Ok(Tier::Minimal),
            other => Err(format!("unknown tier '{other}' (use auto, full, mobile or minimal)")),
        }
    }
}

impl std::fmt::Display for Tier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Tier::Full => "full",
            Tier::Mobile => "mobile",
            Tier::Minimal => "minimal",
        })
    }
}

impl Tier {
    /// The device limits this tier requests from an adapter with `adapter` limits.
    pub fn limits(self, adapter: &wgpu::Limits) -> wgpu::Limits {
        match self {
            Tier::Full => adapter.clone(),
            Tier::Mobile | Tier::Minimal => wgpu::Limits::downlevel_webgl2_defaults(),
        }
    }

    /// The optional features this tier may use, among those the adapter has.
    /// Timestamps are instrumentation, not a capability, and stay on where
    /// the adapter has them; compressed formats follow the adapter.
    pub fn features(self, adapter: wgpu::Features) -> wgpu::Features {
        use wgpu::Features as F;
        let mut wanted = F::TIMESTAMP_QUERY
            | F::TEXTURE_COMPRESSION_BC
            | F::TEXTURE_COMPRESSION_BC_SLICED_3D
            | F::TEXTURE_COMPRESSION_ETC2
            | F::TEXTURE_COMPRESSION_ASTC
            | F::TEXTURE_COMPRESSION_ASTC_SLICED_3D;
        if self == Tier::Full {
            wanted |= F::TEXTURE_FORMAT_16BIT_NORM | F::FLOAT32_FILTERABLE;
        }
        adapter & wanted
    }

    /// Whether 3D textures may be used.
    pub fn has_3d_textures(self) -> bool {
        self != Tier::Minimal
    }

    /// Whether compute shaders may be used.
    pub fn has_compute(self) -> bool {
        self == Tier::Full
    }
}
