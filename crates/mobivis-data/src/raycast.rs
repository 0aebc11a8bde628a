//! Parameters of a volume ray cast, shared by the GPU caster and the CPU
//! reference so both compute the same image.
//!
//! # The math both implement
//!
//! - The volume occupies the box `±extent / 2` of the volume frame; a point
//!   `p` samples texture coordinate `p / extent + 0.5` with trilinear
//!   filtering and clamp-to-edge (voxel centres at `(i + 0.5) / dims`).
//! - A ray enters at `t0 = max(t_near, 0)`, leaves at `t1`; it takes
//!   `n = floor((t1 − t0) / step + 0.5)` samples at `t0 + (k + j) · step`,
//!   `j = 0.5` or, with jitter, a per-pixel hash in `[0, 1)` ([`jitter`]).
//! - A sample's colour and opacity: the transfer function in closed form
//!   (`transfer::AnalyticTf`, at most `MAX_ANALYTIC_POINTS` points), else
//!   its lookup table ([`LUT_SIZE`] entries, linear between them), at
//!   `u = (v − lo) / (hi − lo)` over the value range; a 2D function reads
//!   its table at `u` and the gradient magnitude (`transfer2d`).
//! - Composite: front-to-back `C += (1 − A)·a·c`, `A += (1 − A)·a`, stop at
//!   `A ≥ 0.99`; `c` is shaded with two-sided Blinn–Phong from a headlight
//!   when the transfer function asks for shading and the central-difference
//!   gradient is not negligible.
//! - MIP / average: the max / mean of the samples, mapped through the
//!   window to grey. Rays that miss the box are black.
//! - MinIP: the minimum of the samples *inside the object* — from the first
//!   to the last sample at or above `iso` (the object threshold), so the
//!   air around a body does not hide the airways within; rays that never
//!   meet the object show the background. With `iso` at or below the value
//!   range it is the plain minimum of every sample.
//! - Iso: the first sample at or above the iso value, refined by 8
//!   bisection steps between it and the previous sample, shaded with the
//!   gradient there.

use crate::{Camera, TransferFunction};

/// What a ray computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum RenderMode {
    /// Front-to-back emission–absorption through the transfer function.
    #[default]
    Composite,
    /// Maximum intensity projection.
    Mip,
    /// Minimum intensity projection.
    MinIp,
    /// Mean of the samples along the ray (a radiograph-like projection).
    Average,
    /// Shaded isosurface at a value.
    Iso,
}

impl RenderMode {
    /// Every mode, in the order the CLI lists them.
    pub const ALL: [RenderMode; 5] =
        [RenderMode::Composite, RenderMode::Mip, RenderMode::MinIp, RenderMode::Average, RenderMode::Iso];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            RenderMode::Composite => "composite",
            RenderMode::Mip => "mip",
            RenderMode::MinIp => "minip",
            RenderMode::Average => "average",
            RenderMode::Iso => "iso",
        }
    }

    /// Index used by the shader.
    pub fn index(self) -> u32 {
        match self {
            RenderMode::Composite => 0,
            RenderMode::Mip => 1,
            RenderMode::MinIp => 2,
            RenderMode::Average => 3,
            RenderMode::Iso => 4,
        }
    }

    /// Whether the output is a greyscale projection through the window.
    pub fn is_greyscale(self) -> bool {
        matches!(self, RenderMode::Mip | RenderMode::MinIp | RenderMode::Average)
    }
}

impl std::str::FromStr for RenderMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        RenderMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown mode '{s}' (use composite, mip, minip, average or iso)"))
    }
}

/// Blinn–Phong coefficients of the headlight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Ambient.
    pub ambient: f32,
    /// Diffuse.
    pub diffuse: f32,
    /// Specular.
    pub specular: f32,
    /// Specular exponent.
    pub shininess: f32,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { ambient: 0.25, diffuse: 0.7, specular: 0.25, shininess: 24.0 }
    }
}

/// Number of entries of the transfer-function lookup table.
pub const LUT_SIZE: usize = 1024;

/// Everything a ray cast needs besides the volume.
#[derive(Debug, Clone, PartialEq)]
pub struct RaycastSettings {
    /// What each ray computes.
    pub mode: RenderMode,
    /// The camera (volume frame).
    pub camera: Camera,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Distance between samples, world units (volume frame).
    pub step: f32,
    /// The same step in voxels of the smallest spacing (opacity correction).
    pub step_voxels: f32,
    /// Per-pixel jittered ray starts (against wood-grain artefacts).
    pub jitter: bool,
    /// Greyscale window `(lo, hi)` in voxel values.
    pub window: (f32, f32),
    /// Isosurface value; for MinIP, the object threshold (see the top of
    /// this module).
    pub iso: f32,
    /// Colour of the isosurface.
    pub iso_color: [f32; 3],
    /// Transfer function for composite.
    pub tf: TransferFunction,
    /// Headlight.
    pub lighting: Lighting,
    /// Crop box and clip planes.
    pub clip: Clip,
    /// Which pass of a progressive refinement this frame is ([`Sampling`]).
    pub sampling: Sampling,
}

impl RaycastSettings {
    /// The lookup table for a volume of value range `range`.
    pub fn lut(&self, range: (f32, f32)) -> Vec<[f32; 4]> {
        self.tf.lut(range, LUT_SIZE, self.step_voxels)
    }

    /// The transfer function in closed form for a volume of value range
    /// `range`, where composite evaluates it so (at most
    /// [`crate::transfer::MAX_ANALYTIC_POINTS`] points, no 2D function);
    /// else the lookup table serves.
    pub fn analytic(&self, range: (f32, f32)) -> Option<crate::transfer::AnalyticTf> {
        if self.mode != RenderMode::Composite {
            return None;
        }
        self.tf.analytic(range, self.step_voxels)
    }

    /// The 2D transfer-function table ([`crate::transfer2d`]) for a volume
    /// of value range `range`, when the function has one.
    pub fn table2d(&self, range: (f32, f32)) -> Option<crate::transfer2d::Table2d> {
        self.tf.table2d(range, self.step_voxels)
    }

    /// The 1D table whose opacity decides which bricks composite may skip:
    /// the lookup table, or for a 2D function each value's largest opacity
    /// over all gradient magnitudes.
    pub fn occupancy_lut(&self, range: (f32, f32)) -> Vec<[f32; 4]> {
        match self.table2d(range) {
            Some(t) => t.max_over_gradients(),
            None => self.lut(range),
        }
    }
}

/// The hash both casters use for jitter: PCG (O'Neill), as in Jarzynski &
/// Olano 2020, on `x ^ pcg(y)`; returns a value in `[0, 1)` with 24 bits.
pub fn jitter(px: u32, py: u32) -> f32 {
    fn pcg(v: u32) -> u32 {
        let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
        let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
        (word >> 22) ^ word
    }
    (pcg(px ^ pcg(py)) >> 8) as f32 / 16_777_216.0
}

/// The most clip planes a ray cast takes (VTK's GPU ray caster takes six too).
pub const MAX_CLIP_PLANES: usize = 6;

/// A clip plane of the volume frame: keeps the points `p` with
/// `normal · p ≥ offset`, the side the normal points to (as VTK's clipping
/// planes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipPlane {
    /// Unit normal (volume frame).
    pub normal: glam::Vec3,
    /// `normal · p` of the plane's points.
    pub offset: f32,
}

impl ClipPlane {
    /// The plane through `point` keeping the side `normal` points to; `None`
    /// for a zero or non-finite normal.
    pub fn through(point: glam::Vec3, normal: glam::Vec3) -> Option<Self> {
        let n = normal.try_normalize()?;
        point.is_finite().then(|| ClipPlane { normal: n, offset: n.dot(point) })
    }
}

/// Clipping of a ray cast: an axis-aligned crop box and up to
/// [`MAX_CLIP_PLANES`] planes, all in the volume frame. A ray samples only
/// where it is inside the crop box and on the kept side of every plane —
/// one interval along the ray, since all of these are convex. Samples stay
/// on the lattice of the unclipped ray (moving a plane does not shift them).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Clip {
    /// The crop box `(min, max)`, volume frame.
    pub crop: Option<(glam::Vec3, glam::Vec3)>,
    /// The clip planes (at most [`MAX_CLIP_PLANES`]).
    pub planes: Vec<ClipPlane>,
}

impl Clip {
    /// Whether nothing is clipped.
    pub fn is_none(&self) -> bool {
        self.crop.is_none() && self.planes.is_empty()
    }

    /// The part of `[a, b]` of the ray `o + t·dir` that is kept (empty when
    /// the result has `a ≥ b`). The shader's `clip_interval`, same formulas.
    pub fn interval(&self, o: glam::Vec3, dir: glam::Vec3, mut a: f32, mut b: f32) -> (f32, f32) {
        if let Some((lo, hi)) = self.crop {
            let d = safe_dir(dir);
            let t1 = (lo - o) / d;
            let t2 = (hi - o) / d;
            a = a.max(t1.min(t2).max_element());
            b = b.min(t1.max(t2).min_element());
        }
        for pl in &self.planes {
            let f0 = pl.normal.dot(o) - pl.offset;
            let fd = pl.normal.dot(dir);
            if fd.abs() < 1e-12 {
                if f0 < 0.0 {
                    b = a;
                }
            } else if fd > 0.0 {
                a = a.max(-f0 / fd);
            } else {
                b = b.min(-f0 / fd);
            }
        }
        (a, b)
    }
}

/// The sample indices `[k0, k1)` of a ray whose `n` samples lie at
/// `t0 + (k + j)·step`, that fall in `[a, b]`.
pub fn samples_in(t0: f32, step: f32, j: f32, n: u32, a: f32, b: f32) -> (u32, u32) {
    let k0 = ((a - t0) / step - j).ceil().max(0.0);
    let k1 = ((b - t0) / step - j).floor() + 1.0;
    let k0 = (k0.min(n as f32)) as u32;
    let k1 = (k1.clamp(0.0, n as f32)) as u32;
    (k0, k1.max(k0))
}

/// Progressive refinement: frame `pass` of `passes` offsets every ray's
/// samples by `pass / passes` of a step (modulo one step), so after all the
/// passes each pixel has sampled a lattice `passes` times finer, and their
/// mean converges to the render at `step / passes` without its cost in one
/// frame. Pass 0 is the plain image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampling {
    /// This pass, `0 ≤ pass < passes`.
    pub pass: u32,
    /// Passes of the refinement (1: none).
    pub passes: u32,
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling { pass: 0, passes: 1 }
    }
}

impl Sampling {
    /// The offset this pass adds to every ray's first sample, in steps.
    pub fn offset(self) -> f32 {
        (self.pass % self.passes.max(1)) as f32 / self.passes.max(1) as f32
    }
}

/// The offset of the first sample of pixel `(px, py)`'s ray, in steps:
/// `0.5` (or the [`jitter`] hash), plus the [`Sampling`] pass's offset,
/// modulo one step.
pub fn sample_offset(s: &RaycastSettings, px: u32, py: u32) -> f32 {
    let j = if s.jitter { jitter(px, py) } else { 0.5 };
    (j + s.sampling.offset()).fract()
}

/// Opaque geometry a volume is composited with: per pixel, the depth of
/// the nearest opaque surface — its distance from the eye along the view
/// direction (the linear depth a G-buffer stores; `f32::INFINITY` where
/// there is none) — and its colour. Rays stop at the surface and the
/// volume is composited over its colour, `C + (1 − A) · colour`.
#[derive(Debug, Clone, PartialEq)]
pub struct Backdrop {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Linear depth per pixel, rows top to bottom.
    pub depth: Vec<f32>,
    /// RGBA8 colour per pixel (alpha ignored), rows top to bottom.
    pub color: Vec<[u8; 4]>,
}

impl Backdrop {
    /// The texel under pixel `(px, py)` of a `width × height` image (the
    /// backdrop is sampled nearest, so a reduced-resolution frame reads it
    /// at its own pixel centres).
    pub fn texel(&self, px: u32, py: u32, width: u32, height: u32) -> usize {
        let x = (((px as f32 + 0.5) * self.width as f32 / width as f32) as u32).min(self.width - 1);
        let y = (((py as f32 + 0.5) * self.height as f32 / height as f32) as u32).min(self.height - 1);
        (y * self.width + x) as usize
    }

    /// The ray parameter of the surface under pixel `(px, py)` for a ray of
    /// unit direction `dir`, with the camera looking along `forward`.
    pub fn ray_t(&self, i: usize, dir: glam::Vec3, forward: glam::Vec3) -> f32 {
        let z = self.depth[i];
        if z.is_finite() { z / dir.dot(forward).max(1e-6) } else { f32::INFINITY }
    }
}

/// Volume shadows: the transmittance toward a directional light at the
/// points of a grid over the volume box (Behrens & Ratering 1998; the
/// light-propagation sweep of Kniss et al. 2003, precomputed), baked on the
/// CPU whenever the transfer function or the light changes
/// (`mobivis_bake::shadow::shadow_grid`) and read trilinearly by both ray
/// casters.
///
/// - Grid point `(i, j, k)` sits at `((i + 0.5) / dims − 0.5) · extent`, so
///   it is sampled with the volume's texture coordinates (`p / extent +
///   0.5`, clamp to edge), like a voxel.
/// - With a shadow grid, composite shading lights each sample from `light`
///   (two-sided Blinn–Phong, `H = normalize(L + V)`) instead of the
///   headlight, and multiplies its diffuse and specular terms by the
///   transmittance there; ambient stays unshadowed.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowGrid {
    /// Grid points per axis.
    pub dims: [u32; 3],
    /// Unit direction toward the light, volume frame.
    pub light: glam::Vec3,
    /// Transmittance 0…255 (255 = fully lit), x fastest.
    pub transmittance: Vec<u8>,
}

impl ShadowGrid {
    /// The transmittance (0…1) at volume-frame point `p` of a box of
    /// `extent`: trilinear between grid points, clamped to the edge.
    pub fn sample(&self, p: glam::Vec3, extent: glam::Vec3) -> f32 {
        let tc = p / extent + 0.5;
        let [nx, ny, nz] = self.dims;
        let axis = |c: f32, n: u32| {
            let x = c * n as f32 - 0.5;
            let x0 = x.floor();
            let i0 = (x0 as i64).clamp(0, n as i64 - 1) as usize;
            let i1 = (x0 as i64 + 1).clamp(0, n as i64 - 1) as usize;
            (i0, i1, x - x0)
        };
        let (x0, x1, fx) = axis(tc.x, nx);
        let (y0, y1, fy) = axis(tc.y, ny);
        let (z0, z1, fz) = axis(tc.z, nz);
        let at =
            |x: usize, y: usize, z: usize| self.transmittance[(z * ny as usize + y) * nx as usize + x] as f32 / 255.0;
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let c0 = lerp(lerp(at(x0, y0, z0), at(x1, y0, z0), fx), lerp(at(x0, y1, z0), at(x1, y1, z0), fx), fy);
        let c1 = lerp(lerp(at(x0, y0, z1), at(x1, y0, z1), fx), lerp(at(x0, y1, z1), at(x1, y1, z1), fx), fy);
        lerp(c0, c1, fz)
    }
}

fn safe_dir(dir: glam::Vec3) -> glam::Vec3 {
    glam::Vec3::from_array(dir.to_array().map(|c| if c.abs() < 1e-8 { if c < 0.0 { -1e-8 } else { 1e-8 } } else { c }))
}

/// Slab intersection of a ray with the box `±half`: `(t_near, t_far)`;
/// direction components are kept away from zero by `1e-8` as in the shader.
pub fn intersect_box(origin: glam::Vec3, dir: glam::Vec3, half: glam::Vec3) -> (f32, f32) {
    let d = safe_dir(dir);
    let t1 = (-half - origin) / d;
    let t2 = (half - origin) / d;
    let tmin = t1.min(t2);
    let tmax = t1.max(t2);
    (tmin.max_element(), tmax.min_element())
}

/// Number of samples of a ray segment `[t0, t1]` with sample distance `step`.
pub fn sample_count(t0: f32, t1: f32, step: f32) -> u32 {
    ((t1 - t0) / step + 0.5).floor().max(0.0) as u32
}

/// Gradient magnitudes at or below this (data units per world unit) count
/// as flat, so they are not shaded: `1e-4 · value span / smallest spacing`.
pub fn gradient_epsilon(range: (f32, f32), min_spacing: f32) -> f32 {
    (range.1 - range.0).max(1e-20) * 1e-4 / min_spacing
}
