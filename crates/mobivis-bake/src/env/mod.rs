//! Image-based lighting precompute: the CPU side (and CPU references) of
//! environment-map baking, in the style of Filament's `libs/ibl` — plain
//! functions plus one [`EnvBakeOptions`] struct with a [`Default`].
//!
//! All conventions (faces, texel directions, equirect layout, SH order) are
//! those of [`mobivis_data::env`]. Texel `(x, y)` of a face of side `n` looks
//! along `face_direction(face, (x + ½)/n, (y + ½)/n)` and covers the exact
//! solid angle [`texel_solid_angle`]`(x, y, n)`; every integral over the
//! sphere below is the sum over texels of `f(texel direction) · solid angle`.
//!
//! | step | functions |
//! |---|---|
//! | conversions (area-preserving) | [`equirect_to_cubemap`], [`cubemap_resample`], [`cubemap_to_equirect`], [`build_mips`] |
//! | diffuse SH9 | [`project_sh9`], [`project_sh9_equirect`], [`irradiance_sh9`], [`eval_irradiance`], [`window_sh9`], [`bake_irradiance_sh9`], [`min_irradiance`] |
//! | brute-force references | [`lambert_irradiance`], [`phong_lobes`] |
//! | specular split sum | [`ggx_prefilter`] ([`GgxMode::Fis`] or [`GgxMode::Reference`]), [`dfg_lut`] |
//!
//! Determinism: every parallel loop (rayon) produces one value per output
//! texel or per (face, row) and the results are collected and reduced in a
//! fixed order, so the same input gives the same bits whatever the thread
//! count or scheduling.

mod brute;
mod convert;
mod dfg;
mod prefilter;
mod sh;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_sizes;

pub use brute::{lambert_irradiance, lambert_irradiance_with, phong_lobes, phong_lobes_with, phong_source_size};
#[cfg(test)]
use convert::equirect_gather;
pub(crate) use convert::equirect_sample;
pub use convert::{
    BRIGHT_OVER_MEAN, build_mips, cubemap_mean, cubemap_resample, cubemap_to_equirect, equirect_mean,
    equirect_supersample, equirect_to_cubemap, equirect_to_cubemap_with,
};
pub use dfg::{dfg_lut, dfg_texel};
pub use mobivis_data::env::brute_force_side;
pub use mobivis_data::env::{ggx_lobe_integral, ggx_output_supersample};
#[cfg(test)]
pub(crate) use prefilter::build_level_supersampled;
pub use prefilter::{fis_lod, ggx_prefilter, ggx_prefilter_with, ggx_roughness, hammersley, split_lights};
pub use sh::{
    IRRADIANCE_BAND_FACTORS, bake_irradiance_sh9, eval_irradiance, irradiance_sh9, min_irradiance, project_sh9,
    project_sh9_equirect, sinc4_window, window_sh9,
};

use glam::Vec3;
use mobivis_data::env::{Cubemap, Face, direction_face, face_direction, texel_solid_angle};
use rayon::prelude::*;

/// Ringing control for SH9 irradiance ([`window_sh9`]).
///
/// The window is Sloan's / Filament's σ⁴-sinc: band `l` is scaled by
/// `w_l = (sin(πl/c) / (πl/c))⁴` for `l < c` and 0 for `l ≥ c` (`w_0 = 1`),
/// where `c` is the cutoff in band units. Larger `c` = weaker smoothing;
/// `c → ∞` is no window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ShWindow {
    /// No windowing: the plain Ramamoorthi–Hanrahan irradiance (may ring
    /// negative opposite a strong sun).
    None,
    /// The σ⁴-sinc window with a fixed cutoff `c` (bands).
    Sinc4 {
        /// Cutoff in band units (> 2 keeps some of every band of SH9).
        cutoff: f32,
    },
    /// The σ⁴-sinc window with the *weakest* cutoff that makes the minimum
    /// irradiance of every colour channel non-negative (found by 24 steps of
    /// bisection on `c ∈ [3, 64]`, the minimum measured by [`min_irradiance`]
    /// with [`EnvBakeOptions::min_irradiance_samples`] directions); no window
    /// at all when the unwindowed irradiance is already non-negative. `c = 3`
    /// always suffices for a non-negative environment, so this never fails.
    #[default]
    Auto,
}

/// How [`ggx_prefilter_with`] integrates each roughness level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GgxMode {
    /// GGX importance sampling with filtered importance sampling: each sample
    /// reads the source mip chain (trilinear) at the LOD of [`fis_lod`]. What
    /// the GPU pass implements; a few dozen samples suffice.
    #[default]
    Fis,
    /// The same estimator without FIS: every sample reads source level 0
    /// bilinearly. Needs many samples (thousands); the ground truth the FIS
    /// path (CPU and GPU) is tested against.
    Reference,
}

/// Knobs of the environment bake. The plain functions
/// ([`equirect_to_cubemap`], [`lambert_irradiance`], …) use
/// `EnvBakeOptions::default()`; their `_with` twins take one of these.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvBakeOptions {
    /// Largest number of sub-samples per axis per cube texel in
    /// [`equirect_to_cubemap_with`] (see [`equirect_supersample`]); 1 turns
    /// supersampling off. Default 64 (the taps then number about ¾ of the
    /// source pixels whatever the cube size, so this costs little).
    pub max_supersample: u32,
    /// SH ringing window of [`bake_irradiance_sh9`]. Default [`ShWindow::Auto`].
    pub sh_window: ShWindow,
    /// Directions [`ShWindow::Auto`] searches for the minimum irradiance.
    /// Default 4096.
    pub min_irradiance_samples: u32,
    /// [`lambert_irradiance_with`] integrates over the first source mip level
    /// whose side is ≤ this (the cosine lobe is smooth: 32² is converged to
    /// ≈ 1e-4 for smooth environments; see the function for suns). Default 32.
    pub lambert_source_size: u32,
    /// [`phong_lobes_with`]: source texels per lobe width, `k` in
    /// [`phong_source_size`]. Default 3.
    pub phong_texels_per_lobe: f32,
    /// Integration mode of [`ggx_prefilter_with`]. Default [`GgxMode::Fis`].
    pub ggx_mode: GgxMode,
}

impl Default for EnvBakeOptions {
    fn default() -> Self {
        EnvBakeOptions {
            max_supersample: 64,
            sh_window: ShWindow::Auto,
            min_irradiance_samples: 4096,
            lambert_source_size: 32,
            phong_texels_per_lobe: 3.0,
            ggx_mode: GgxMode::Fis,
        }
    }
}

/// Unit direction through the centre of texel `(x, y)` of a face of side `n`.
pub(crate) fn texel_dir(face: Face, x: u32, y: u32, n: u32) -> Vec3 {
    face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32).normalize()
}

/// One level of six faces of side `n`, each texel `f(face, x, y)`; rayon over
/// (face, row), collected in storage order.
pub(crate) fn build_level(n: u32, f: impl Fn(Face, u32, u32) -> [f32; 3] + Sync) -> [Vec<[f32; 3]>; 6] {
    let rows: Vec<Vec<[f32; 3]>> = (0..6 * n)
        .into_par_iter()
        .map(|r| {
            let face = Face::ALL[(r / n) as usize];
            let y = r % n;
            (0..n).map(|x| f(face, x, y)).collect()
        })
        .collect();
    let mut it = rows.into_iter();
    std::array::from_fn(|_| {
        let mut face = Vec::with_capacity((n * n) as usize);
        for _ in 0..n {
            face.extend(it.next().expect("6·n rows"));
        }
        face
    })
}

/// A one-level cubemap of side `n` whose texels are `f(texel direction)`.
pub(crate) fn cube_from_dirs(n: u32, f: impl Fn(Vec3) -> [f32; 3] + Sync) -> Cubemap {
    let n = n.max(1);
    let level = build_level(n, |face, x, y| f(texel_dir(face, x, y, n)));
    Cubemap::from_levels(n, vec![level]).expect("sizes are consistent")
}

/// The texels of one level as a flat list for brute-force integrals:
/// direction, solid angle and `radiance · solid angle` (f64 for the sums).
pub(crate) struct SourceTexels {
    /// Unit texel-centre directions.
    pub(crate) dirs: Vec<Vec3>,
    /// The texels' exact solid angles.
    pub(crate) omega: Vec<f64>,
    /// Radiance times the texel's exact solid angle.
    pub(crate) lw: Vec<[f64; 3]>,
}

impl SourceTexels {
    /// Texels of level `m` of `cube`, faces in storage order, rows top down.
    pub(crate) fn new(cube: &Cubemap, m: usize) -> Self {
        let n = cube.level_size(m);
        let cap = 6 * (n * n) as usize;
        let (mut dirs, mut omega, mut lw) = (Vec::with_capacity(cap), Vec::with_capacity(cap), Vec::with_capacity(cap));
        for face in Face::ALL {
            let texels = cube.face(m, face);
            for y in 0..n {
                for x in 0..n {
                    let w = texel_solid_angle(x, y, n) as f64;
                    let l = texels[(y * n + x) as usize];
                    dirs.push(texel_dir(face, x, y, n));
                    omega.push(w);
                    lw.push([l[0] as f64 * w, l[1] as f64 * w, l[2] as f64 * w]);
                }
            }
        }
        SourceTexels { dirs, omega, lw }
    }
}

/// `cube` itself when it has the full mip chain down to 1×1, else a copy
/// with one ([`build_mips`]).
pub(crate) fn with_full_mips(cube: &Cubemap) -> std::borrow::Cow<'_, Cubemap> {
    if cube.mip_count() >= full_mip_count(cube.size()) {
        std::borrow::Cow::Borrowed(cube)
    } else {
        std::borrow::Cow::Owned(build_mips(cube))
    }
}

/// Levels of a full chain from side `size` down to 1: `⌊log2 size⌋ + 1`.
pub(crate) fn full_mip_count(size: u32) -> usize {
    (u32::BITS - size.max(1).leading_zeros()) as usize
}

/// Seamless bilinear lookup of level `m` along `d`, as a GPU samples a cube
/// texture (Vulkan, Metal, D3D, WebGPU and GLES 3 with
/// `TEXTURE_CUBE_MAP_SEAMLESS` filter across face edges): the four taps
/// around the lookup point; a tap that falls off the face is replaced by the
/// texel of the neighbouring face that contains the direction through the
/// tap's (extended) texel centre. Unlike [`Cubemap::sample`] (which clamps
/// within the face) this stays continuous across edges, which matters at
/// the coarse mips filtered importance sampling reads.
pub(crate) fn sample_seamless(cube: &Cubemap, m: usize, d: Vec3) -> [f32; 3] {
    let (face, s, t) = direction_face(d);
    let n = cube.level_size(m);
    let ni = n as i64;
    let fx = s * n as f32 - 0.5;
    let fy = t * n as f32 - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let texel = |x: i64, y: i64| -> [f32; 3] {
        if (0..ni).contains(&x) && (0..ni).contains(&y) {
            return cube.face(m, face)[(y * ni + x) as usize];
        }
        let dir = face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32);
        let (f2, s2, t2) = direction_face(dir);
        let x2 = ((s2 * n as f32) as i64).clamp(0, ni - 1);
        let y2 = ((t2 * n as f32) as i64).clamp(0, ni - 1);
        cube.face(m, f2)[(y2 * ni + x2) as usize]
    };
    let (a, b, c, e) = (texel(x0, y0), texel(x0 + 1, y0), texel(x0, y0 + 1), texel(x0 + 1, y0 + 1));
    [0, 1, 2].map(|k| {
        let top = a[k] + (b[k] - a[k]) * ax;
        let bot = c[k] + (e[k] - c[k]) * ax;
        top + (bot - top) * ay
    })
}

/// Trilinear seamless lookup ([`sample_seamless`] in levels `⌊lod⌋` and
/// `⌊lod⌋ + 1`, blended); `lod` is clamped to the chain.
pub(crate) fn sample_lod(cube: &Cubemap, lod: f32, d: Vec3) -> [f32; 3] {
    let max = (cube.mip_count() - 1) as f32;
    let lod = lod.clamp(0.0, max);
    let l0 = lod.floor();
    let t = lod - l0;
    let a = sample_seamless(cube, l0 as usize, d);
    if t <= 0.0 {
        return a;
    }
    let b = sample_seamless(cube, (l0 as usize + 1).min(cube.mip_count() - 1), d);
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}
