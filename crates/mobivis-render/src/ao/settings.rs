//! The switches of the AO chain: algorithms, kernels, resolutions,
//! filters, inputs ([`AoSettings`] and the names the CLI parses).

use std::fmt;
use std::str::FromStr;

/// Declares a closed set of names parsed from and printed to the command line.
macro_rules! named {
    ($(#[$m:meta])* $name:ident, $what:literal { $($(#[$vm:meta])* $v:ident => $s:literal $(| $alias:literal)*),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $v),+ }

        impl $name {
            /// Every value, in order.
            pub const ALL: &'static [$name] = &[$($name::$v),+];

            /// The name on the command line.
            pub fn name(self) -> &'static str {
                match self { $($name::$v => $s),+ }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl FromStr for $name {
            type Err = String;

            fn from_str(s: &str) -> Result<Self, String> {
                let t = s.trim().to_ascii_lowercase();
                $(if t == $s $(|| t == $alias)* { return Ok($name::$v); })+
                Err(format!("unknown {} '{s}' (expected {})", $what, [$($s),+].join(", ")))
            }
        }
    };
}

named! {
    /// The AO algorithm.
    AoAlgorithm, "AO algorithm" {
        /// Crytek (Mittring 2007): sphere samples compared with the depth buffer.
        Crytek => "crytek",
        /// Alchemy (McGuire et al. 2011): the obscurance estimator over a screen-space disc.
        Alchemy => "alchemy",
        /// HBAO (Bavoil et al. 2008): horizon search, directions × steps.
        Hbao => "hbao",
        /// StarCraft II (Filion & McNaughton 2008): normal-oriented hemisphere with a range check.
        Sc2 => "sc2" | "starcraft2",
        /// GTAO (Jimenez et al. 2016): two horizons per slice, cosine-weighted visibility in closed form.
        Gtao => "gtao",
    }
}

/// Sampling kernels computed offline (`mobivis_bake::ao::kernel`) and uploaded as data.
pub use mobivis_data::ao::AoKernels;
/// How sample points are placed (the kernel kinds of `mobivis_bake::ao`).
pub use mobivis_data::ao::KernelKind as AoKernel;

named! {
    /// The resolution AO is computed at.
    AoResolution, "resolution" {
        /// Every pixel.
        Full => "full",
        /// Half the width and height, upsampled with a joint bilateral filter.
        Half => "half",
        /// A quarter of the width and height, upsampled likewise.
        Quarter => "quarter",
    }
}

impl AoResolution {
    /// Full-resolution pixels per AO texel along each axis.
    pub fn scale(self) -> u32 {
        match self {
            AoResolution::Full => 1,
            AoResolution::Half => 2,
            AoResolution::Quarter => 4,
        }
    }
}

named! {
    /// The filter after the AO pass.
    AoBlur, "blur" {
        /// No filter.
        None => "none",
        /// A 4 × 4 box (the size of the rotation tile).
        Box => "box",
        /// The full 2D bilateral filter, depth- and normal-aware, (2r+1)² taps.
        Bilateral => "bilateral",
        /// The separable bilateral filter: a horizontal and a vertical pass of 2r+1 taps.
        BilateralSeparable => "bilateral-sep" | "separable",
    }
}

named! {
    /// Where the AO passes read depth from.
    AoDepth, "depth input" {
        /// Linear depth in an R32F target.
        R32f => "r32f",
        /// Linear depth in an R16F target.
        R16f => "r16f",
        /// The hardware depth buffer (D32F, non-linear).
        D32 => "d32" | "hw",
        /// View-space positions stored in an RGBA16F target (no reconstruction).
        Position => "position",
    }
}

named! {
    /// How normals are stored for the AO passes.
    AoNormals, "normal encoding" {
        /// RGBA8: n/2 + 1/2 (32 bits).
        Rgb => "rgb",
        /// RG8 octahedral (16 bits).
        Oct => "oct",
        /// RGBA16F: xyz (64 bits, the normal target of the `fat` G-buffer).
        Rgb16f => "rgb16f" | "fat",
    }
}

named! {
    /// How view positions are rebuilt from depth.
    Reconstruction, "reconstruction" {
        /// The view ray through the pixel times the linear depth.
        Similar => "similar",
        /// The inverse projection of (x, y, depth) and a divide.
        Inverse => "inverse",
    }
}

/// One AO configuration: the algorithm and every optimization switch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AoSettings {
    /// The algorithm.
    pub algorithm: AoAlgorithm,
    /// Depth taps per pixel and frame (4–32): points for Crytek, Alchemy and
    /// StarCraft II; 4 directions × steps for HBAO; 2 slices × 2 sides × steps for GTAO.
    pub samples: u32,
    /// Sample placement.
    pub kernel: AoKernel,
    /// Resolution of the AO pass.
    pub resolution: AoResolution,
    /// The filter.
    pub blur: AoBlur,
    /// Filter radius in AO texels.
    pub blur_radius: u32,
    /// Frames accumulated by progressive AO (0 or 1: off).
    pub progressive: u32,
    /// Depth input.
    pub depth: AoDepth,
    /// Normal input.
    pub normals: AoNormals,
    /// Position reconstruction.
    pub reconstruction: Reconstruction,
    /// The AO radius in world units.
    pub radius: f32,
}

impl AoSettings {
    /// The study's naive form: full resolution, 16 per-pixel random samples,
    /// the full 2D bilateral filter, inverse projection of the hardware
    /// depth, the `fat` G-buffer's RGBA16F normals.
    pub fn naive(algorithm: AoAlgorithm, radius: f32) -> Self {
        AoSettings {
            algorithm,
            samples: 16,
            kernel: AoKernel::Random,
            resolution: AoResolution::Full,
            blur: AoBlur::Bilateral,
            blur_radius: Self::default_blur_radius(AoResolution::Full),
            progressive: 0,
            depth: AoDepth::D32,
            normals: AoNormals::Rgb16f,
            reconstruction: Reconstruction::Inverse,
            radius,
        }
    }

    /// Every optimization: half resolution with joint bilateral upsampling,
    /// precomputed Poisson / Malley samples rotated by the 4 × 4 tile (8 for
    /// Crytek and StarCraft II; 16 for HBAO and GTAO, whose horizon searches
    /// need 4 steps per direction, and for Alchemy, whose 1/|v| estimator is
    /// the noisiest at 8 — measured with `mobivis bench ao`), the separable bilateral
    /// filter, similar triangles on R16F linear depth, RG8 octahedral normals.
    pub fn optimized(algorithm: AoAlgorithm, radius: f32) -> Self {
        AoSettings {
            algorithm,
            samples: match algorithm {
                AoAlgorithm::Alchemy | AoAlgorithm::Hbao | AoAlgorithm::Gtao => 16,
                _ => 8,
            },
            kernel: AoKernel::Poisson,
            resolution: AoResolution::Half,
            blur: AoBlur::BilateralSeparable,
            blur_radius: Self::default_blur_radius(AoResolution::Half),
            progressive: 0,
            depth: AoDepth::R16f,
            normals: AoNormals::Oct,
            reconstruction: Reconstruction::Similar,
            radius,
        }
    }

    /// [`Self::optimized`] with progressive AO: `frames` frames accumulated
    /// at full resolution (a still camera converges to `frames × samples`
    /// samples, and the pixel each AO texel reads cycles through its block),
    /// so the filter can be narrower (radius 1; 2 for Alchemy, whose 1/|v|
    /// estimator is the noisiest). The kernel changes every frame: fresh
    /// per-pixel random points, which once accumulated measured closer to
    /// the ray-traced reference than the rotated Poisson set on the dragon
    /// and the 2CylinderEngine (`--kernel poisson` turns that set by the
    /// golden angle each frame instead).
    pub fn progressive(algorithm: AoAlgorithm, radius: f32, frames: u32) -> Self {
        AoSettings {
            progressive: frames,
            kernel: AoKernel::Random,
            blur_radius: if algorithm == AoAlgorithm::Alchemy { 2 } else { 1 },
            ..Self::optimized(algorithm, radius)
        }
    }

    /// These settings at `resolution`, with that resolution's filter radius.
    pub fn at_resolution(self, resolution: AoResolution) -> Self {
        AoSettings { resolution, blur_radius: Self::default_blur_radius(resolution), ..self }
    }

    /// The filter radius of each resolution: the naive full-resolution
    /// filter's, and at reduced resolution the one that measured closest to
    /// the ray-traced reference (`mobivis bench ao`).
    pub fn default_blur_radius(resolution: AoResolution) -> u32 {
        match resolution {
            AoResolution::Full => 4,
            AoResolution::Half => 2,
            AoResolution::Quarter => 1,
        }
    }

    /// Checks the ranges; the message names the offending option.
    pub fn validate(&self) -> Result<(), String> {
        if !(4..=32).contains(&self.samples) {
            return Err(format!("--samples {}: expected 4 to 32", self.samples));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!("--radius {}: expected a positive number", self.radius));
        }
        if !(1..=8).contains(&self.blur_radius) {
            return Err(format!("--blur-radius {}: expected 1 to 8", self.blur_radius));
        }
        if self.progressive > 1024 {
            return Err(format!("--progressive {}: expected at most 1024 frames", self.progressive));
        }
        Ok(())
    }

    /// Points the kernel data must hold: Crytek mirrors `samples / 2` points
    /// in pairs; HBAO and GTAO step along directions and use none.
    pub fn kernel_points(&self) -> usize {
        match self.algorithm {
            AoAlgorithm::Crytek => (self.samples / 2).max(1) as usize,
            _ => self.samples as usize,
        }
    }

    pub(super) fn is_progressive(&self) -> bool {
        self.progressive > 1
    }
}

impl fmt::Display for AoSettings {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} {} samples, {} res, blur {} r{}, depth {}, normals {}, {} reconstruction, radius {}",
            self.algorithm,
            self.kernel,
            self.samples,
            self.resolution,
            self.blur,
            self.blur_radius,
            self.depth,
            self.normals,
            self.reconstruction,
            self.radius
        )?;
        if self.is_progressive() {
            write!(f, ", progressive over {} frames", self.progressive)?;
        }
        Ok(())
    }
}

/// The most kernel points the uniform holds.
pub const MAX_KERNEL: usize = 32;

/// How long the two submissions of one AO frame took (wall clock, waited for).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AoTiming {
    /// The input (geometry) pass.
    pub input_ms: f64,
    /// The AO passes: AO, accumulation, filter, upsampling.
    pub ao_ms: f64,
}
