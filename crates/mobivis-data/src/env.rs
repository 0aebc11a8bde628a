//! Environment lighting data: HDR images, cubemaps and SH9 coefficients.
//!
//! # Conventions (shared by every reader, bake and pass)
//!
//! - World: right-handed, +Y up. Radiance is linear RGB (no sRGB curve).
//! - Equirectangular maps put row 0 at +Y and the image centre at −Z:
//!   `u = 0.5 + atan2(d.x, −d.z) / 2π`, `v = acos(d.y) / π` ([`equirect_uv`]).
//! - Cubemap faces are in the order +X, −X, +Y, −Y, +Z, −Z, and a texel
//!   `(s, t)` of a face (s to the right, t down, both 0…1) looks along the
//!   direction of the Vulkan / OpenGL / KTX2 cube-map rule ([`face_direction`]).
//! - SH9 is the real orthonormal basis in the order (l, m) = (0,0), (1,−1),
//!   (1,0), (1,1), (2,−2), (2,−1), (2,0), (2,1), (2,2), evaluated on the world
//!   direction `(x, y, z)` ([`sh9_basis`]).

use glam::Vec3;

/// Why environment data could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum EnvError {
    /// Pixel count does not match the size.
    #[error("image {width}×{height} needs {expected} pixels, got {got}")]
    WrongPixelCount {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Pixels needed.
        expected: u64,
        /// Pixels given.
        got: u64,
    },
    /// A zero size.
    #[error("image size {0}×{1} contains a zero")]
    ZeroSize(u32, u32),
}

/// A linear-RGB HDR image, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct HdrImage {
    width: u32,
    height: u32,
    pixels: Vec<[f32; 3]>,
}

impl HdrImage {
    /// Builds an image; the pixel count must match.
    pub fn new(width: u32, height: u32, pixels: Vec<[f32; 3]>) -> Result<Self, EnvError> {
        if width == 0 || height == 0 {
            return Err(EnvError::ZeroSize(width, height));
        }
        let expected = width as u64 * height as u64;
        if expected != pixels.len() as u64 {
            return Err(EnvError::WrongPixelCount { width, height, expected, got: pixels.len() as u64 });
        }
        Ok(HdrImage { width, height, pixels })
    }

    /// A constant image (the white-furnace test input).
    pub fn constant(width: u32, height: u32, rgb: [f32; 3]) -> Self {
        HdrImage {
            width: width.max(1),
            height: height.max(1),
            pixels: vec![rgb; (width.max(1) * height.max(1)) as usize],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, row-major, top row first.
    pub fn pixels(&self) -> &[[f32; 3]] {
        &self.pixels
    }

    /// Mutable pixels.
    pub fn pixels_mut(&mut self) -> &mut [[f32; 3]] {
        &mut self.pixels
    }

    /// Pixel at `(x, y)`, clamped to the image.
    pub fn get(&self, x: i64, y: i64) -> [f32; 3] {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.pixels[y * self.width as usize + x]
    }
}

/// A cube face, in KTX2 / Vulkan order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Face {
    /// +X.
    PosX,
    /// −X.
    NegX,
    /// +Y.
    PosY,
    /// −Y.
    NegY,
    /// +Z.
    PosZ,
    /// −Z.
    NegZ,
}

impl Face {
    /// The six faces in storage order.
    pub const ALL: [Face; 6] = [Face::PosX, Face::NegX, Face::PosY, Face::NegY, Face::PosZ, Face::NegZ];

    /// Index in storage order.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// The direction (not normalized) through face coordinates `(s, t)` in
/// 0…1 (s right, t down) of `face`, per the Vulkan / OpenGL cube-map rule.
pub fn face_direction(face: Face, s: f32, t: f32) -> Vec3 {
    let sc = 2.0 * s - 1.0;
    let tc = 2.0 * t - 1.0;
    match face {
        Face::PosX => Vec3::new(1.0, -tc, -sc),
        Face::NegX => Vec3::new(-1.0, -tc, sc),
        Face::PosY => Vec3::new(sc, 1.0, tc),
        Face::NegY => Vec3::new(sc, -1.0, -tc),
        Face::PosZ => Vec3::new(sc, -tc, 1.0),
        Face::NegZ => Vec3::new(-sc, -tc, -1.0),
    }
}

/// The face and face coordinates `(s, t)` in 0…1 a direction hits.
pub fn direction_face(d: Vec3) -> (Face, f32, f32) {
    let a = d.abs();
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 { (Face::PosX, -d.z, -d.y, a.x) } else { (Face::NegX, d.z, -d.y, a.x) }
    } else if a.y >= a.z {
        if d.y >= 0.0 { (Face::PosY, d.x, d.z, a.y) } else { (Face::NegY, d.x, -d.z, a.y) }
    } else if d.z >= 0.0 {
        (Face::PosZ, d.x, -d.y, a.z)
    } else {
        (Face::NegZ, -d.x, -d.y, a.z)
    };
    let ma = ma.max(1e-30);
    (face, 0.5 * (sc / ma + 1.0), 0.5 * (tc / ma + 1.0))
}

/// Exact solid angle of texel `(x, y)` of a `size × size` face.
pub fn texel_solid_angle(x: u32, y: u32, size: u32) -> f32 {
    // Area of the projection of [0, a] × [0, b] of the z = 1 plane onto the sphere.
    fn area(a: f64, b: f64) -> f64 {
        (a * b).atan2((a * a + b * b + 1.0).sqrt())
    }
    let inv = 1.0 / size as f64;
    let x0 = (2.0 * x as f64) * inv - 1.0;
    let y0 = (2.0 * y as f64) * inv - 1.0;
    let x1 = x0 + 2.0 * inv;
    let y1 = y0 + 2.0 * inv;
    (area(x0, y0) - area(x0, y1) - area(x1, y0) + area(x1, y1)) as f32
}

/// A cubemap of linear-RGB radiance with a mip chain: `levels[m][face]`
/// holds `size >> m` squared texels, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Cubemap {
    size: u32,
    levels: Vec<[Vec<[f32; 3]>; 6]>,
}

impl Cubemap {
    /// A cubemap with one level whose texels come from `f(direction)`.
    pub fn from_fn(size: u32, f: impl Fn(Vec3) -> [f32; 3]) -> Self {
        let size = size.max(1);
        let faces = Face::ALL.map(|face| {
            let mut v = Vec::with_capacity((size * size) as usize);
            for y in 0..size {
                for x in 0..size {
                    let s = (x as f32 + 0.5) / size as f32;
                    let t = (y as f32 + 0.5) / size as f32;
                    v.push(f(face_direction(face, s, t).normalize()));
                }
            }
            v
        });
        Cubemap { size, levels: vec![faces] }
    }

    /// Builds a cubemap from levels (level `m` must be `(size >> m)²` per face).
    pub fn from_levels(size: u32, levels: Vec<[Vec<[f32; 3]>; 6]>) -> Result<Self, EnvError> {
        for (m, lvl) in levels.iter().enumerate() {
            let s = (size >> m).max(1);
            for face in lvl {
                if face.len() as u64 != s as u64 * s as u64 {
                    return Err(EnvError::WrongPixelCount {
                        width: s,
                        height: s,
                        expected: s as u64 * s as u64,
                        got: face.len() as u64,
                    });
                }
            }
        }
        if size == 0 || levels.is_empty() {
            return Err(EnvError::ZeroSize(size, size));
        }
        Ok(Cubemap { size, levels })
    }

    /// Level `m` alone, as a one-level cubemap (e.g. the mirror level of a
    /// prefiltered chain: the radiance itself).
    pub fn level_cube(&self, m: usize) -> Cubemap {
        Cubemap { size: self.level_size(m), levels: vec![self.levels[m].clone()] }
    }

    /// Side of level 0.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// Number of mip levels.
    pub fn mip_count(&self) -> usize {
        self.levels.len()
    }

    /// Side of level `m`.
    pub fn level_size(&self, m: usize) -> u32 {
        (self.size >> m).max(1)
    }

    /// Texels of one face of one level.
    pub fn face(&self, m: usize, face: Face) -> &[[f32; 3]] {
        &self.levels[m][face.index()]
    }

    /// All levels.
    pub fn levels(&self) -> &[[Vec<[f32; 3]>; 6]] {
        &self.levels
    }

    /// Bilinear lookup of level `m` along direction `d` (within the face; edges clamp).
    pub fn sample(&self, m: usize, d: Vec3) -> [f32; 3] {
        let (face, s, t) = direction_face(d);
        let n = self.level_size(m);
        let texels = self.face(m, face);
        let fx = s * n as f32 - 0.5;
        let fy = t * n as f32 - 0.5;
        let x0 = fx.floor();
        let y0 = fy.floor();
        let (ax, ay) = (fx - x0, fy - y0);
        let at = |x: f32, y: f32| {
            let xi = (x as i64).clamp(0, n as i64 - 1) as usize;
            let yi = (y as i64).clamp(0, n as i64 - 1) as usize;
            texels[yi * n as usize + xi]
        };
        bilerp([at(x0, y0), at(x0 + 1.0, y0), at(x0, y0 + 1.0), at(x0 + 1.0, y0 + 1.0)], ax, ay)
    }
}

/// Bilinear blend of four RGB texels `[top-left, top-right, bottom-left,
/// bottom-right]` at fractions `ax` (right) and `ay` (down).
pub fn bilerp(t: [[f32; 3]; 4], ax: f32, ay: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| {
        let top = t[0][k] + (t[1][k] - t[0][k]) * ax;
        let bot = t[2][k] + (t[3][k] - t[2][k]) * ax;
        top + (bot - top) * ay
    })
}

/// Equirectangular coordinates `(u, v)` in 0…1 of direction `d`.
pub fn equirect_uv(d: Vec3) -> (f32, f32) {
    let d = d.normalize_or(Vec3::NEG_Z);
    let u = 0.5 + d.x.atan2(-d.z) / std::f32::consts::TAU;
    let v = d.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
    (u, v)
}

/// Direction of equirectangular coordinates `(u, v)` in 0…1.
pub fn equirect_direction(u: f32, v: f32) -> Vec3 {
    let phi = (u - 0.5) * std::f32::consts::TAU;
    let theta = v * std::f32::consts::PI;
    let st = theta.sin();
    Vec3::new(st * phi.sin(), theta.cos(), -st * phi.cos())
}

/// The source mip side a rough level is convolved over by brute force, or
/// `None` when the level uses importance sampling: the smallest power of two
/// `s ≥ 4 / α` (four texels per lobe width, `α = roughness²`), at most the
/// source side, used when `6·s² ≤ 4·samples` (no more work than the
/// sampler would do). Wide lobes are where a fixed sample pattern hits or
/// misses a sun; an exact sum over a coarse mip has no such error. The CPU
/// bake and the GPU pass both make their choice here.
pub fn brute_force_side(roughness: f32, samples: u32, source_size: u32) -> Option<u32> {
    if roughness <= 0.0 {
        return None;
    }
    let alpha = roughness * roughness;
    let s = ((32.0 / alpha).ceil() as u32).next_power_of_two().min(source_size.max(1));
    (6 * (s as u64).pow(2) <= 16 * samples as u64).then_some(s)
}

/// Sub-directions per axis at which a GGX level of side `side` evaluates
/// each output texel (their solid-angle-weighted mean is the texel):
/// `clamp(⌈2 · (2/side) / α⌉, 1, 8)`, `α = roughness²` — two per lobe
/// width across a texel wider than the lobe, one where the lobe covers the
/// texel (every level of a 256² bake but the smallest). A texel is then the
/// mean of the prefiltered radiance over its solid angle, not its value at
/// the centre, so a sun whose lobe is narrower than a texel keeps its
/// energy at every side (point values gained or lost 3 % at 8² and 1²).
/// The CPU bake and the GPU pass both take it from here.
pub fn ggx_output_supersample(roughness: f32, side: u32) -> u32 {
    if roughness <= 0.0 {
        return 1; // the mirror level is the source itself
    }
    let alpha = (roughness * roughness).max(1e-4);
    ((4.0 / (side.max(1) as f32 * alpha)).ceil() as u32).clamp(1, 8)
}

/// `∫ D(h) max(0, n·ω) dω` for GGX `α² = a2` with `V = N`, `h` the half
/// vector of `ω` and `n`: `4·E[max(0, n·l)]` over `h ~ D(h)(n·h)`, i.e.
/// `4·∫₀¹ max(0, 2c²(u) − 1) du` with `c²(u) = (1 − u)/(1 + (α² − 1)u)`
/// (midpoint rule on the 4096 intervals of `[0, u₀]`, `u₀ = 1/(1 + α²)`
/// where the integrand reaches 0). What the bright texels taken out of the
/// residual are normalized by, in the CPU bake and the GPU pass.
pub fn ggx_lobe_integral(a2: f32) -> f32 {
    let b = a2 as f64 - 1.0;
    let u0 = 1.0 / (2.0 + b);
    let n = 4096;
    let mut sum = 0.0f64;
    for i in 0..n {
        let u = u0 * (i as f64 + 0.5) / n as f64;
        let c2 = (1.0 - u) / (1.0 + b * u);
        sum += (2.0 * c2 - 1.0).max(0.0);
    }
    (4.0 * sum * u0 / n as f64) as f32
}

/// At most this many bright texels are taken out of an environment before
/// importance sampling ([`extract_lights`]); the CPU bake and the GPU pass
/// use the same number.
pub const MAX_ENV_LIGHTS: usize = 256;

/// A bright texel taken out of an environment to be integrated exactly: its
/// direction and its power (the radiance above the threshold × solid angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvLight {
    /// Unit direction of the texel centre.
    pub dir: Vec3,
    /// Radiance above the residual × the texel's solid angle, per channel.
    pub power: [f32; 3],
}

/// Splits level 0 of `cube` into a residual and up to `max_lights` bright
/// texels (a sun, small lamps), so importance sampling sees a smooth map
/// and the peaks are summed exactly. A texel is a light when its luminance
/// exceeds `16 ×` the solid-angle-weighted mean luminance; its residual is
/// scaled down to that threshold (colour kept), the rest becomes the light's
/// power. The brightest `max_lights` qualify; others stay in the residual.
/// Returns the residual (one level: rebuild mips) and the lights.
pub fn extract_lights(cube: &Cubemap, max_lights: usize) -> (Cubemap, Vec<EnvLight>) {
    let n = cube.size();
    let lum = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let (mut sum, mut wsum) = (0.0f64, 0.0f64);
    for face in Face::ALL {
        for (i, c) in cube.face(0, face).iter().enumerate() {
            let w = texel_solid_angle(i as u32 % n, i as u32 / n, n) as f64;
            sum += lum(*c) as f64 * w;
            wsum += w;
        }
    }
    let threshold = (16.0 * sum / wsum.max(1e-30)) as f32;
    let mut candidates: Vec<(f32, Face, usize)> = Vec::new();
    for face in Face::ALL {
        for (i, c) in cube.face(0, face).iter().enumerate() {
            let l = lum(*c);
            if l > threshold && threshold > 0.0 {
                candidates.push((l, face, i));
            }
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.index().cmp(&b.1.index())).then(a.2.cmp(&b.2)));
    candidates.truncate(max_lights);
    let mut faces: [Vec<[f32; 3]>; 6] = Face::ALL.map(|f| cube.face(0, f).to_vec());
    let mut lights = Vec::with_capacity(candidates.len());
    for &(l, face, i) in &candidates {
        let (x, y) = (i as u32 % n, i as u32 / n);
        let c = faces[face.index()][i];
        let keep = threshold / l;
        let residual = c.map(|v| v * keep);
        let om = texel_solid_angle(x, y, n);
        let dir = face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32).normalize();
        lights.push(EnvLight { dir, power: [0, 1, 2].map(|k| (c[k] - residual[k]) * om) });
        faces[face.index()][i] = residual;
    }
    (Cubemap { size: n, levels: vec![faces] }, lights)
}

/// Nine SH coefficients per colour channel (real orthonormal basis, order
/// documented on this module).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Sh9 {
    /// `coeffs[i]` is the RGB coefficient of basis function `i`.
    pub coeffs: [[f32; 3]; 9],
}

/// The nine real SH basis functions at unit direction `d`.
pub fn sh9_basis(d: Vec3) -> [f32; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_094_8,
        0.488_602_5 * y,
        0.488_602_5 * z,
        0.488_602_5 * x,
        1.092_548_4 * x * y,
        1.092_548_4 * y * z,
        0.315_391_57 * (3.0 * z * z - 1.0),
        1.092_548_4 * x * z,
        0.546_274_2 * (x * x - y * y),
    ]
}

impl Sh9 {
    /// Value of the SH expansion at unit direction `d`.
    pub fn eval(&self, d: Vec3) -> [f32; 3] {
        let b = sh9_basis(d);
        let mut out = [0.0; 3];
        for (bi, c) in b.iter().zip(&self.coeffs) {
            for k in 0..3 {
                out[k] += bi * c[k];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_mapping_round_trips() {
        for face in Face::ALL {
            for (s, t) in [(0.1, 0.2), (0.5, 0.5), (0.9, 0.7)] {
                let d = face_direction(face, s, t);
                let (f2, s2, t2) = direction_face(d);
                assert_eq!(f2, face);
                assert!((s - s2).abs() < 1e-5 && (t - t2).abs() < 1e-5, "{face:?} {s} {t} → {s2} {t2}");
            }
        }
        // The centre of +Z looks along +Z; top row of +Z looks up.
        assert_eq!(face_direction(Face::PosZ, 0.5, 0.5), Vec3::Z);
        assert!(face_direction(Face::PosZ, 0.5, 0.0).y > 0.0);
    }

    #[test]
    fn texel_solid_angles_sum_to_the_sphere() {
        let n = 16;
        let total: f64 = (0..n).flat_map(|y| (0..n).map(move |x| texel_solid_angle(x, y, n) as f64)).sum::<f64>() * 6.0;
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-4, "{total}");
    }

    #[test]
    fn equirect_conventions() {
        let (u, v) = equirect_uv(Vec3::NEG_Z);
        assert!((u - 0.5).abs() < 1e-6 && (v - 0.5).abs() < 1e-6);
        let (_, v) = equirect_uv(Vec3::Y);
        assert!(v.abs() < 1e-6, "row 0 is +Y");
        for (u, v) in [(0.3, 0.4), (0.8, 0.9), (0.1, 0.05)] {
            let (u2, v2) = equirect_uv(equirect_direction(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
        }
    }

    #[test]
    fn extracted_lights_keep_the_total_power() {
        // A dim sky with one texel 10⁴ brighter: it becomes a light, and
        // residual + light power equals the original integral.
        let mut cube = Cubemap::from_fn(8, |_| [1.0, 1.0, 1.0]);
        cube.levels[0][Face::PosY.index()][27] = [1e4, 9e3, 8e3];
        let (res, lights) = extract_lights(&cube, 16);
        assert_eq!(lights.len(), 1);
        assert!(lights[0].dir.y > 0.9);
        let total = |c: &Cubemap| -> f64 {
            Face::ALL
                .iter()
                .flat_map(|&f| {
                    c.face(0, f)
                        .iter()
                        .enumerate()
                        .map(move |(i, t)| t[0] as f64 * texel_solid_angle(i as u32 % 8, i as u32 / 8, 8) as f64)
                })
                .sum()
        };
        let with_light = total(&res) + lights[0].power[0] as f64;
        assert!((with_light - total(&cube)).abs() < 1e-3 * total(&cube), "{with_light} vs {}", total(&cube));
        // A constant map has no lights.
        assert!(extract_lights(&Cubemap::from_fn(4, |_| [2.0; 3]), 16).1.is_empty());
    }

    #[test]
    fn brute_force_only_for_wide_lobes_within_budget() {
        // roughness 1: α = 1 → 32 texels per side, 6 · 32² = 6144 ≤ 16 · 1024.
        assert_eq!(brute_force_side(1.0, 1024, 256), Some(32));
        assert_eq!(brute_force_side(1.0, 1024, 16), Some(16), "never finer than the source");
        // roughness 0.5: α = 0.25 → 128 per side: too much work, importance sampling.
        assert_eq!(brute_force_side(0.5, 1024, 256), None);
        assert_eq!(brute_force_side(0.0, 1024, 256), None, "the mirror is a lookup");
        assert_eq!(brute_force_side(1.0, 64, 256), None, "few samples: FIS is cheaper");
    }

    #[test]
    fn sh9_basis_is_orthonormal() {
        // Monte Carlo-free check on a fine cube: ∫ Yi Yj dΩ = δij.
        let n = 32;
        let mut gram = [[0.0f64; 9]; 9];
        for face in Face::ALL {
            for y in 0..n {
                for x in 0..n {
                    let d = face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32).normalize();
                    let w = texel_solid_angle(x, y, n) as f64;
                    let b = sh9_basis(d);
                    for i in 0..9 {
                        for j in 0..9 {
                            gram[i][j] += b[i] as f64 * b[j] as f64 * w;
                        }
                    }
                }
            }
        }
        for (i, row) in gram.iter().enumerate() {
            for (j, &g) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 2e-3, "gram[{i}][{j}] = {g}");
            }
        }
    }
}
