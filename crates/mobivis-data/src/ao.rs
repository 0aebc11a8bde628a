//! The sampling kernels of screen-space ambient occlusion as data: how the
//! points are placed ([`KernelKind`]) and the points themselves
//! ([`AoKernels`], computed offline by `mobivis_bake::ao`, uploaded by
//! `mobivis_render::ao`).

use glam::{Vec2, Vec3};

/// How a kernel's points are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum KernelKind {
    /// The Poisson-disc set (and its Malley lift), rotated by a 4 × 4 tile.
    #[default]
    Poisson,
    /// Independent uniform points, fresh at every pixel (noise).
    Random,
    /// A regular spiral, one pattern everywhere (banding).
    Fixed,
}

impl KernelKind {
    /// Every kind, in order.
    pub const ALL: &'static [KernelKind] = &[KernelKind::Poisson, KernelKind::Random, KernelKind::Fixed];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::Poisson => "poisson",
            KernelKind::Random => "random",
            KernelKind::Fixed => "fixed",
        }
    }
}

impl std::fmt::Display for KernelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for KernelKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim().to_ascii_lowercase();
        KernelKind::ALL
            .iter()
            .copied()
            .find(|k| k.name() == t)
            .ok_or_else(|| format!("unknown kernel '{s}' (expected poisson, random, fixed)"))
    }
}

/// Sampling kernels computed offline and uploaded as data.
#[derive(Debug, Clone, PartialEq)]
pub struct AoKernels {
    /// Unit directions around +Z (cosine-distributed: Malley's lift of a disc set).
    pub hemisphere: Vec<Vec3>,
    /// Points of the unit disc.
    pub disc: Vec<Vec2>,
    /// The 16 angles (radians) of the 4 × 4 rotation tile, row by row.
    pub rotations: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_parse_back() {
        for &k in KernelKind::ALL {
            assert_eq!(k.name().parse::<KernelKind>(), Ok(k));
        }
        assert!("halton".parse::<KernelKind>().unwrap_err().contains("poisson, random, fixed"));
    }
}
