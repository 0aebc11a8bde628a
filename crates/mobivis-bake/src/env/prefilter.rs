//! GGX prefiltered radiance for the split-sum approximation (Karis 2013),
//! with filtered importance sampling (Křivánek & Colbert 2008).

use glam::Vec3;
use mobivis_data::env::{
    Cubemap, EnvLight, Face, MAX_ENV_LIGHTS, brute_force_side, extract_lights, ggx_lobe_integral,
    ggx_output_supersample,
};

use super::{SourceTexels, build_mips};

use super::convert::face_rect_solid_angle;
use super::{EnvBakeOptions, GgxMode, build_level, sample_lod, texel_dir, with_full_mips};

/// Level of side `n` whose texel `(x, y)` of `face` is the solid-angle-weighted
/// mean of `f` at `k × k` sub-directions across the texel.
pub(crate) fn build_level_supersampled(n: u32, k: u32, f: impl Fn(Vec3) -> [f32; 3] + Sync) -> [Vec<[f32; 3]>; 6] {
    if k <= 1 {
        return build_level(n, |face, x, y| f(texel_dir(face, x, y, n)));
    }
    let edge = |i: f64| 2.0 * i / (n * k) as f64 - 1.0;
    build_level(n, |face, x, y| {
        let mut acc = [0.0f64; 3];
        let mut wsum = 0.0f64;
        for j in 0..k {
            for i in 0..k {
                let (sx, sy) = ((x * k + i) as f64, (y * k + j) as f64);
                let w = face_rect_solid_angle(edge(sx), edge(sy), edge(sx + 1.0), edge(sy + 1.0));
                let d = texel_dir(face, x * k + i, y * k + j, n * k);
                let v = f(d);
                for c in 0..3 {
                    acc[c] += v[c] as f64 * w;
                }
                wsum += w;
            }
        }
        acc.map(|a| (a / wsum) as f32)
    })
}

/// Point `i` of the `n`-point Hammersley set: `(i / n, radical_inverse₂(i))`,
/// both in `[0, 1)`.
pub fn hammersley(i: u32, n: u32) -> (f32, f32) {
    (i as f32 / n.max(1) as f32, (i.reverse_bits() as f64 / 4_294_967_296.0) as f32)
}

/// Perceptual roughness of prefiltered level `mip` of `mips`: `mip / (mips − 1)`
/// (0 when there is a single level). GGX `α = roughness²`.
pub fn ggx_roughness(mip: usize, mips: usize) -> f32 {
    if mips <= 1 { 0.0 } else { mip as f32 / (mips - 1) as f32 }
}

/// Filtered-importance-sampling source LOD of a sample with density `pdf`
/// (per steradian) out of `samples`, on a source cube of side `source_size`:
///
/// `lod = max(0, ½·log2(Ωs / Ωp) + ½)`, `Ωs = 1 / (samples · pdf)` (the solid
/// angle the sample stands for), `Ωp = 4π / (6 · source_size²)` (the mean
/// solid angle of a level-0 texel). The `+ ½` biases towards a blurrier mip
/// against aliasing. Křivánek & Colbert (and Filament) use `+ 1`; on a
/// structured test environment with 1024 samples that bias alone costs 2.6 %
/// relative RMSE at roughness 1 against the no-FIS reference, `+ ½` 1.3 % and
/// `+ 0` 0.7 % (`mobivis-render/tests/env_prefilter.rs` prints them), so
/// mobivis takes the middle: the 2 % bar with margin, half the blur bias.
pub fn fis_lod(pdf: f32, samples: u32, source_size: u32) -> f32 {
    let omega_s = 1.0 / (samples.max(1) as f32 * pdf.max(1e-30));
    let omega_p = 4.0 * std::f32::consts::PI / (6.0 * (source_size.max(1) as f32).powi(2));
    (0.5 * (omega_s / omega_p).log2() + 0.5).max(0.0)
}

/// The source for importance sampling and the bright texels to sum exactly:
/// [`extract_lights`] (at most [`MAX_ENV_LIGHTS`]) with the residual's mip
/// chain rebuilt. The GPU pass is given the same split.
pub fn split_lights(cube: &Cubemap) -> (Cubemap, Vec<EnvLight>) {
    let (residual, lights) = extract_lights(cube, MAX_ENV_LIGHTS);
    (build_mips(&residual), lights)
}

/// GGX prefiltered radiance at `n` by an exact sum over the texels of
/// `src`'s level `k`: `Σ L D(h) max(0, n·ω) Ω / Σ D(h) max(0, n·ω) Ω`,
/// `h = normalize(ω + n)` — what the sampler converges to (V = N).
fn brute_force_texel(texels: &SourceTexels, a2: f32, n: Vec3) -> [f32; 3] {
    let mut acc = [0.0f64; 3];
    let mut wsum = 0.0f64;
    for ((d, lw), om) in texels.dirs.iter().zip(&texels.lw).zip(&texels.omega) {
        let ndl = n.dot(*d);
        if ndl <= 0.0 {
            continue;
        }
        let noh = n.dot((*d + n).normalize());
        let den = noh * noh * (a2 - 1.0) + 1.0;
        let k = (a2 / (std::f32::consts::PI * den * den) * ndl) as f64;
        for (a, l) in acc.iter_mut().zip(lw) {
            *a += l * k;
        }
        wsum += k * om;
    }
    if wsum > 0.0 { acc.map(|a| (a / wsum) as f32) } else { [0.0; 3] }
}

/// [`ggx_prefilter_with`] with the default options ([`GgxMode::Fis`]).
pub fn ggx_prefilter(cube: &Cubemap, size: u32, mips: usize, samples: u32) -> Cubemap {
    ggx_prefilter_with(cube, size, mips, samples, &EnvBakeOptions::default())
}

/// One GGX sample in the tangent frame of `N = V = R = +Z`.
struct Tap {
    l: Vec3,
    weight: f32,
    lod: f32,
}

/// The taps of one roughness level: Hammersley points mapped to GGX half
/// vectors, reflected about `V = N`, those below the horizon dropped.
fn taps(roughness: f32, samples: u32, source_size: u32, mode: GgxMode) -> Vec<Tap> {
    let a2 = roughness.powi(4); // α², α = roughness²
    (0..samples)
        .filter_map(|i| {
            let (u1, u2) = hammersley(i, samples);
            let cos2 = ((1.0 - u1) / (1.0 + (a2 - 1.0) * u1)).clamp(0.0, 1.0);
            let (cos_h, sin_h) = (cos2.sqrt(), (1.0 - cos2).sqrt());
            let phi = std::f32::consts::TAU * u2;
            let h = Vec3::new(sin_h * phi.cos(), sin_h * phi.sin(), cos_h);
            let l = 2.0 * cos_h * h - Vec3::Z;
            if l.z <= 0.0 {
                return None;
            }
            let denom = cos2 * (a2 - 1.0) + 1.0;
            let d = a2 / (std::f32::consts::PI * denom * denom);
            let lod = match mode {
                GgxMode::Fis => fis_lod(d / 4.0, samples, source_size),
                GgxMode::Reference => 0.0,
            };
            Some(Tap { l, weight: l.z, lod })
        })
        .collect()
}

/// Split-sum prefiltered radiance: a cubemap of side `size` with `mips`
/// levels (level `m` has side `size >> m`), level `m` prefiltered for
/// perceptual roughness `r = m / (mips − 1)` ([`ggx_roughness`]), GGX
/// `α = r²`, under Karis's `N = V = R` assumption (texel direction = `R`):
///
/// `P(R) = Σ_k L(l_k) · (n·l_k) / Σ_k (n·l_k)`
///
/// over `samples` half vectors `h_k` drawn from `D_GGX(h)·(n·h)` with the
/// Hammersley set ([`hammersley`]: `cos²θ_h = (1 − u₁) / (1 + (α² − 1)·u₁)`,
/// `φ = 2π·u₂`), `l_k = 2(v·h_k)h_k − v`, those with `n·l ≤ 0` dropped. As
/// `samples → ∞` this converges to
/// `∫ L(ω) D(h(ω)) max(0, n·ω) dω / ∫ D(h(ω)) max(0, n·ω) dω`
/// (`h(ω) = normalize(ω + n)`); the ratio makes a constant environment stay
/// exactly constant (white furnace).
///
/// Lookups are seamless (bilinear across face edges, as GPUs filter cube
/// maps). [`GgxMode::Fis`] reads each sample from the source's box-filtered
/// mip chain, trilinearly, at [`fis_lod`] of its density `pdf(l) = D(h)/4` (the
/// GGX density of `l` for `v = n`: `D·(n·h) / (4·v·h)`), `Ωp` from the
/// source's level-0 side. [`GgxMode::Reference`] reads level 0 bilinearly
/// (no FIS) and needs many samples; it is the ground truth for the FIS pass.
///
/// Level 0 (roughness 0) is the mirror: a copy of the source's level 0 when
/// `size` equals the source side, else the source chain sampled at
/// `lod = log2(source side / size)`. The same tap pattern is used for every
/// texel of a level (in the frame `t = normalize(up × n)`, `b = n × t`,
/// `up = +Z` unless `|n.z| ≥ 0.999`, then `+X`), so the output is
/// deterministic; its error is structured, not noise.
pub fn ggx_prefilter_with(cube: &Cubemap, size: u32, mips: usize, samples: u32, opts: &EnvBakeOptions) -> Cubemap {
    let size = size.max(1);
    let mips = mips.max(1);
    let src = with_full_mips(cube);
    let src_size = src.size();
    let split = (opts.ggx_mode == GgxMode::Fis).then(|| split_lights(&src));
    let mut levels = Vec::with_capacity(mips);
    for m in 0..mips {
        let n = (size >> m).max(1);
        let roughness = ggx_roughness(m, mips);
        if roughness == 0.0 {
            if n == src_size {
                levels.push(Face::ALL.map(|f| src.face(0, f).to_vec()));
            } else {
                let lod = (src_size as f32 / n as f32).log2().max(0.0);
                levels.push(build_level(n, |face, x, y| sample_lod(&src, lod, texel_dir(face, x, y, n))));
            }
            continue;
        }
        if opts.ggx_mode == GgxMode::Fis
            && let Some(side) = brute_force_side(roughness, samples, src_size)
        {
            let k = (src_size / side).ilog2() as usize;
            let texels = SourceTexels::new(&src, k);
            let a2 = roughness.powi(4);
            let sub = ggx_output_supersample(roughness, n);
            levels.push(build_level_supersampled(n, sub, |d| brute_force_texel(&texels, a2, d)));
            continue;
        }
        let taps = taps(roughness, samples.max(1), src_size, opts.ggx_mode);
        // FIS reads the residual (peaks taken out); the lights are summed exactly.
        let (sampled, lights): (&Cubemap, &[EnvLight]) = match &split {
            Some((res, lights)) => (res, lights),
            None => (&src, &[]),
        };
        let a2 = roughness.powi(4);
        let w_total = ggx_lobe_integral(a2) as f64;
        let sub = ggx_output_supersample(roughness, n);
        levels.push(build_level_supersampled(n, sub, |nrm| {
            let up = if nrm.z.abs() < 0.999 { Vec3::Z } else { Vec3::X };
            let t = up.cross(nrm).normalize();
            let b = nrm.cross(t);
            let mut acc = [0.0f64; 3];
            let mut wsum = 0.0f64;
            for tap in &taps {
                let l = t * tap.l.x + b * tap.l.y + nrm * tap.l.z;
                let c = sample_lod(sampled, tap.lod, l);
                let w = tap.weight as f64;
                for k in 0..3 {
                    acc[k] += c[k] as f64 * w;
                }
                wsum += w;
            }
            if wsum <= 0.0 {
                return sample_lod(&src, 0.0, nrm);
            }
            // The lights, exactly, over ∫ D max(0, n·ω) dω itself (not its
            // estimate from the taps, which varies with their number).
            let mut out = acc.map(|a| a / wsum);
            for light in lights {
                let ndl = nrm.dot(light.dir);
                if ndl > 0.0 {
                    let noh = nrm.dot((light.dir + nrm).normalize());
                    let den = noh * noh * (a2 - 1.0) + 1.0;
                    let w = (a2 / (std::f32::consts::PI * den * den) * ndl) as f64 / w_total;
                    for (o, p) in out.iter_mut().zip(light.power) {
                        *o += p as f64 * w;
                    }
                }
            }
            out.map(|v| v as f32)
        }));
    }
    Cubemap::from_levels(size, levels).expect("sizes are consistent")
}
