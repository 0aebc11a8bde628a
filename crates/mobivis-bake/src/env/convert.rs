//! Equirectangular ↔ cubemap conversion, box-filtered mip chains, and
//! solid-angle-weighted means of both layouts.

use glam::Vec3;
use mobivis_data::env::{
    Cubemap, Face, HdrImage, bilerp, direction_face, equirect_direction, equirect_uv, face_direction, texel_solid_angle,
};
use rayon::prelude::*;

use super::{EnvBakeOptions, build_level, full_mip_count};

/// Bilinear lookup of an equirectangular image at `(u, v)` ∈ 0…1: pixel
/// centres at `((x + ½)/W, (y + ½)/H)`, wrapping horizontally (the ±180°
/// seam) and clamping vertically (the poles).
pub(crate) fn equirect_sample(img: &HdrImage, u: f32, v: f32) -> [f32; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let fx = u * w as f32 - 0.5;
    let fy = v * h as f32 - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let px = img.pixels();
    let at = |x: i64, y: i64| {
        let x = x.rem_euclid(w) as usize;
        let y = y.clamp(0, h - 1) as usize;
        px[y * w as usize + x]
    };
    bilerp([at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1)], ax, ay)
}

/// Sub-samples per axis per cube texel that [`equirect_to_cubemap_with`]
/// takes from an equirect `width` pixels wide: `clamp(⌈width / (4·size)⌉, 1,
/// max)`. A face spans a quarter of the equator, so `width / (4·size)` is the
/// number of source pixels per cube texel along the equator; one bilinear tap
/// per source pixel (2×2 taps when the source is twice as fine, …) keeps a
/// large source from aliasing into a small cube.
pub fn equirect_supersample(width: u32, size: u32, max: u32) -> u32 {
    width.div_ceil(4 * size.max(1)).clamp(1, max.max(1))
}

/// [`equirect_to_cubemap_with`] with the default options.
pub fn equirect_to_cubemap(img: &HdrImage, size: u32) -> Cubemap {
    equirect_to_cubemap_with(img, size, &EnvBakeOptions::default())
}

/// Solid angle of the rectangle `[a0, a1] × [b0, b1]` of a face's plane
/// (face coordinates −1…1 at distance 1) projected onto the unit sphere.
pub(crate) fn face_rect_solid_angle(a0: f64, b0: f64, a1: f64, b1: f64) -> f64 {
    fn area(a: f64, b: f64) -> f64 {
        (a * b).atan2((a * a + b * b + 1.0).sqrt())
    }
    area(a0, b0) - area(a0, b1) - area(a1, b0) + area(a1, b1)
}

/// Pixels brighter than this many times the map's mean (largest channel)
/// are resampled exactly by [`equirect_to_cubemap_with`].
pub const BRIGHT_OVER_MEAN: f32 = 16.0;

/// Resamples an equirectangular image (conventions of
/// [`mobivis_data::env::equirect_uv`]) into a one-level cubemap of side
/// `size`, keeping the energy of small bright sources at every side.
///
/// The map is split at [`BRIGHT_OVER_MEAN`] × its mean (largest channel):
///
/// - **The rest** (every pixel scaled down to at most that level): each
///   texel is the bilinear lookup along its centre or, when the source is
///   finer than the cube, the mean of `k × k` stratified bilinear taps
///   across the texel (`k` from [`equirect_supersample`] with
///   [`EnvBakeOptions::max_supersample`]), each weighted by its differential
///   solid angle `dΩ ∝ (1 + s'² + t'²)^(−3/2)`: the mean radiance over the
///   texel's patch of the sphere, smooth.
/// - **The excess of the bright pixels** (a sun, lamps) is splatted: each
///   pixel is cut into sub-pixels of at most a sixth of the smallest
///   texel's width, each with its exact share of the pixel's solid angle
///   (`2π/W·(cos θ₀ − cos θ₁)` of its latitude band), and each adds its
///   radiance × solid angle to the texel its centre falls in (then over the
///   texel's exact solid angle). Its `Σ L·Ω` is kept exactly, where point
///   taps of a source pixel gain or lose up to a third of it at one tap per
///   pixel — a sun of a few pixels made the whole map 24 % brighter or
///   darker depending on the side.
///
/// [`EnvBakeOptions::max_supersample`] = 1 is the plain point lookup along
/// each texel's centre, with no split (it aliases; for comparisons).
pub fn equirect_to_cubemap_with(img: &HdrImage, size: u32, opts: &EnvBakeOptions) -> Cubemap {
    let n = size.max(1);
    if opts.max_supersample <= 1 {
        let level = build_level(n, |face, x, y| {
            let (u, v) = equirect_uv(face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32));
            equirect_sample(img, u, v)
        });
        return Cubemap::from_levels(n, vec![level]).expect("sizes are consistent");
    }
    let mean = equirect_mean(img);
    let limit = BRIGHT_OVER_MEAN * mean[0].max(mean[1]).max(mean[2]) as f32;
    let bright: Vec<(u32, [f32; 3])> = img
        .pixels()
        .iter()
        .enumerate()
        .filter_map(|(i, l)| {
            let m = l[0].max(l[1]).max(l[2]);
            (limit > 0.0 && m > limit).then(|| (i as u32, l.map(|c| c * (1.0 - limit / m))))
        })
        .collect();
    let mut level = if bright.is_empty() {
        equirect_gather(img, n, opts.max_supersample)
    } else {
        let mut rest = img.clone();
        for &(i, e) in &bright {
            let p = &mut rest.pixels_mut()[i as usize];
            *p = [p[0] - e[0], p[1] - e[1], p[2] - e[2]];
        }
        equirect_gather(&rest, n, opts.max_supersample)
    };
    splat_pixels(img.width(), img.height(), &bright, n, &mut level);
    Cubemap::from_levels(n, vec![level]).expect("sizes are consistent")
}

/// Adds the radiance `l` of equirect pixels `(index, l)` of a `w × h` map to
/// `level` (side `n`), area-preservingly (see [`equirect_to_cubemap_with`]).
/// Rayon over pixels, added in pixel order (deterministic).
fn splat_pixels(w: u32, h: u32, pixels: &[(u32, [f32; 3])], n: u32, level: &mut [Vec<[f32; 3]>; 6]) {
    let pi = std::f64::consts::PI;
    // The smallest texel (at a face's corner) is a third of 2/n wide.
    let sub = 1.0 / (9.0 * n as f64);
    let deposits: Vec<Vec<(u8, u32, [f64; 3])>> = pixels
        .par_iter()
        .map(|&(i, l)| {
            let (x, y) = (i % w, i / w);
            let (t0, t1) = (pi * y as f64 / h as f64, pi * (y + 1) as f64 / h as f64);
            let sin_max = if t0 <= pi / 2.0 && t1 >= pi / 2.0 { 1.0 } else { t0.sin().max(t1.sin()) };
            let sy = (((t1 - t0) / sub).ceil() as u32).clamp(1, 4096);
            let sx = ((std::f64::consts::TAU / w as f64 * sin_max / sub).ceil() as u32).clamp(1, 4096);
            let mut out: Vec<(u8, u32, [f64; 3])> = Vec::new();
            for j in 0..sy {
                let ta = t0 + (t1 - t0) * j as f64 / sy as f64;
                let tb = t0 + (t1 - t0) * (j + 1) as f64 / sy as f64;
                let (ca, cb) = (ta.cos(), tb.cos());
                let omega = std::f64::consts::TAU / (w as f64 * sx as f64) * (ca - cb);
                let e = [l[0] as f64 * omega, l[1] as f64 * omega, l[2] as f64 * omega];
                // The sub-band's centre of solid angle: the mean of its cosines.
                let cos_c = 0.5 * (ca + cb);
                let sin_c = (1.0 - cos_c * cos_c).max(0.0).sqrt();
                for k in 0..sx {
                    let u = (x as f64 + (k as f64 + 0.5) / sx as f64) / w as f64;
                    let phi = (u - 0.5) * std::f64::consts::TAU;
                    let d = Vec3::new((sin_c * phi.sin()) as f32, cos_c as f32, (-sin_c * phi.cos()) as f32);
                    let (face, s, t) = direction_face(d);
                    let tx = ((s * n as f32) as u32).min(n - 1);
                    let ty = ((t * n as f32) as u32).min(n - 1);
                    let (f, idx) = (face.index() as u8, ty * n + tx);
                    match out.last_mut() {
                        Some((lf, li, acc)) if *lf == f && *li == idx => {
                            for c in 0..3 {
                                acc[c] += e[c];
                            }
                        }
                        _ => out.push((f, idx, e)),
                    }
                }
            }
            out
        })
        .collect();
    for (f, idx, e) in deposits.iter().flatten() {
        let om = texel_solid_angle(idx % n, idx / n, n) as f64;
        let t = &mut level[*f as usize][*idx as usize];
        for c in 0..3 {
            t[c] = (t[c] as f64 + e[c] / om) as f32;
        }
    }
}

/// The supersampled bilinear gather of [`equirect_to_cubemap_with`] (alone,
/// with no split of the bright pixels, it was the whole conversion before).
pub(super) fn equirect_gather(img: &HdrImage, n: u32, max: u32) -> [Vec<[f32; 3]>; 6] {
    let k = equirect_supersample(img.width(), n, max);
    build_level(n, |face, x, y| {
        let lookup = |d: Vec3| {
            let (u, v) = equirect_uv(d);
            equirect_sample(img, u, v)
        };
        texel_mean(face, x, y, n, k, lookup)
    })
}

/// The mean of `f` over texel `(x, y)` of `face` (side `n`): `k × k`
/// stratified directions across the texel, each weighted by its
/// differential solid angle `dΩ ∝ (1 + s'² + t'²)^(−3/2)`; the centre's
/// value when `k` is 1.
fn texel_mean(face: Face, x: u32, y: u32, n: u32, k: u32, f: impl Fn(Vec3) -> [f32; 3]) -> [f32; 3] {
    if k <= 1 {
        return f(face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32));
    }
    let mut acc = [0.0f64; 3];
    let mut wsum = 0.0f64;
    for j in 0..k {
        for i in 0..k {
            let s = (x as f32 + (i as f32 + 0.5) / k as f32) / n as f32;
            let t = (y as f32 + (j as f32 + 0.5) / k as f32) / n as f32;
            let d = face_direction(face, s, t);
            let w = (d.length_squared() as f64).powf(-1.5);
            let l = f(d);
            for c in 0..3 {
                acc[c] += l[c] as f64 * w;
            }
            wsum += w;
        }
    }
    acc.map(|a| (a / wsum) as f32)
}

/// Level 0 of `cube` resampled to side `size` (one level), area-preservingly.
/// Both cubes share their faces, so a target texel and a source texel
/// overlap in a rectangle of the face's plane: a smaller side is the exact
/// box filter, each target texel `Σ L_src·Ω(overlap) / Ω_target` with the
/// overlaps' exact solid angles (the total `Σ L·Ω` kept to rounding); a
/// larger side is the mean of stratified seamless bilinear taps across each
/// texel (six per source texel along each axis, solid-angle weighted),
/// smooth like a bilinear magnification.
pub fn cubemap_resample(cube: &Cubemap, size: u32) -> Cubemap {
    let (n, src) = (size.max(1), cube.size());
    if n == src {
        return cube.level_cube(0);
    }
    let level = if n < src {
        let ratio = src as f64 / n as f64;
        let edge = |i: f64| 2.0 * i / src as f64 - 1.0;
        build_level(n, |face, x, y| {
            let texels = cube.face(0, face);
            let (a0, a1) = (x as f64 * ratio, (x + 1) as f64 * ratio);
            let (b0, b1) = (y as f64 * ratio, (y + 1) as f64 * ratio);
            let mut acc = [0.0f64; 3];
            for yy in (b0.floor() as u32)..(b1.ceil() as u32).min(src) {
                let (t0, t1) = (b0.max(yy as f64), b1.min(yy as f64 + 1.0));
                for xx in (a0.floor() as u32)..(a1.ceil() as u32).min(src) {
                    let (s0, s1) = (a0.max(xx as f64), a1.min(xx as f64 + 1.0));
                    if s1 <= s0 || t1 <= t0 {
                        continue;
                    }
                    let om = face_rect_solid_angle(edge(s0), edge(t0), edge(s1), edge(t1));
                    let l = texels[(yy * src + xx) as usize];
                    for c in 0..3 {
                        acc[c] += l[c] as f64 * om;
                    }
                }
            }
            let om = texel_solid_angle(x, y, n) as f64;
            acc.map(|a| (a / om) as f32)
        })
    } else {
        let k = (6 * src).div_ceil(n).max(1);
        build_level(n, |face, x, y| texel_mean(face, x, y, n, k, |d| super::sample_seamless(cube, 0, d)))
    };
    Cubemap::from_levels(n, vec![level]).expect("sizes are consistent")
}

/// Resamples mip `mip` of a cubemap into a `width × height` equirectangular
/// image: pixel `(x, y)` is [`Cubemap::sample`] (bilinear within the face,
/// edges clamped) along `equirect_direction((x + ½)/W, (y + ½)/H)`.
pub fn cubemap_to_equirect(cube: &Cubemap, mip: usize, width: u32, height: u32) -> HdrImage {
    let (w, h) = (width.max(1), height.max(1));
    let mip = mip.min(cube.mip_count() - 1);
    let pixels: Vec<[f32; 3]> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let d = equirect_direction((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                cube.sample(mip, d)
            })
        })
        .collect();
    HdrImage::new(w, h, pixels).expect("sizes are consistent")
}

/// Level 0 of `cube` with an area-preserving mip chain down to 1×1
/// (`⌊log2 size⌋ + 1` levels): each texel of level `m + 1` is the
/// solid-angle-weighted mean of the texels of level `m` it covers,
/// `Σ L·Ω / Σ Ω` — for power-of-two sides its four children exactly. So
/// every level has the same `Σ L·Ω` as level 0 (to rounding), which a plain
/// mean of the children (what a GPU's 2×2 box downsample does) does not
/// keep: a bright texel near a face's edge, where texels are smaller, would
/// gain energy in its parent. Other sides weigh each child by the fraction
/// of it the parent covers (index ranges `[x·s/d, (x+1)·s/d)`), which keeps
/// the total to the change of texel size across one child. Existing levels
/// other than 0 are replaced.
pub fn build_mips(cube: &Cubemap) -> Cubemap {
    let size = cube.size();
    let mut levels: Vec<[Vec<[f32; 3]>; 6]> = vec![Face::ALL.map(|f| cube.face(0, f).to_vec())];
    for m in 1..full_mip_count(size) {
        let s = (size >> (m - 1)).max(1);
        let d = (size >> m).max(1);
        let prev = levels.last().expect("level 0 exists");
        let ratio = s as f64 / d as f64;
        let child_omega: Vec<f64> = (0..s * s).map(|i| texel_solid_angle(i % s, i / s, s) as f64).collect();
        let next = build_level(d, |face, x, y| {
            let src = &prev[face.index()];
            let (a0, a1) = (x as f64 * ratio, (x + 1) as f64 * ratio);
            let (b0, b1) = (y as f64 * ratio, (y + 1) as f64 * ratio);
            let mut acc = [0.0f64; 3];
            let mut wsum = 0.0f64;
            for yy in (b0.floor() as u32)..(b1.ceil() as u32).min(s) {
                let fy = (b1.min(yy as f64 + 1.0) - b0.max(yy as f64)).max(0.0);
                for xx in (a0.floor() as u32)..(a1.ceil() as u32).min(s) {
                    let fx = (a1.min(xx as f64 + 1.0) - a0.max(xx as f64)).max(0.0);
                    let i = (yy * s + xx) as usize;
                    let w = fx * fy * child_omega[i];
                    let t = src[i];
                    for c in 0..3 {
                        acc[c] += t[c] as f64 * w;
                    }
                    wsum += w;
                }
            }
            acc.map(|a| (a / wsum) as f32)
        });
        levels.push(next);
    }
    Cubemap::from_levels(size, levels).expect("sizes are consistent")
}

/// Solid-angle-weighted mean radiance of mip `mip`: `Σ L·Ω_texel / Σ Ω_texel`
/// (`Σ Ω = 4π` up to rounding), faces and rows summed in storage order.
pub fn cubemap_mean(cube: &Cubemap, mip: usize) -> [f64; 3] {
    let n = cube.level_size(mip);
    let mut acc = [0.0f64; 3];
    let mut wsum = 0.0f64;
    for face in Face::ALL {
        let texels = cube.face(mip, face);
        for y in 0..n {
            for x in 0..n {
                let w = texel_solid_angle(x, y, n) as f64;
                let l = texels[(y * n + x) as usize];
                for c in 0..3 {
                    acc[c] += l[c] as f64 * w;
                }
                wsum += w;
            }
        }
    }
    acc.map(|a| a / wsum)
}

/// Solid-angle-weighted mean radiance of an equirectangular image: pixel row
/// `y` covers `Ω = (2π / W)·(cos θ₀ − cos θ₁)` with `θ₀ = πy/H`,
/// `θ₁ = π(y+1)/H`.
pub fn equirect_mean(img: &HdrImage) -> [f64; 3] {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut acc = [0.0f64; 3];
    let mut wsum = 0.0f64;
    for y in 0..h {
        let t0 = std::f64::consts::PI * y as f64 / h as f64;
        let t1 = std::f64::consts::PI * (y + 1) as f64 / h as f64;
        let om = std::f64::consts::TAU / w as f64 * (t0.cos() - t1.cos());
        for p in &img.pixels()[y * w..(y + 1) * w] {
            for c in 0..3 {
                acc[c] += p[c] as f64 * om;
            }
            wsum += om;
        }
    }
    acc.map(|a| a / wsum)
}
