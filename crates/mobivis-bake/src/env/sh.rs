//! Order-2 spherical harmonics (SH9) of an environment: radiance projection,
//! Ramamoorthi–Hanrahan irradiance, ringing windows and the minimum
//! irradiance over the sphere.

use glam::Vec3;
use mobivis_data::env::{Cubemap, Face, Sh9, sh9_basis, texel_solid_angle};
use rayon::prelude::*;

use super::{EnvBakeOptions, ShWindow, texel_dir};

/// Ramamoorthi & Hanrahan's cosine-lobe band factors `Â_l` for l = 0, 1, 2:
/// `π, 2π/3, π/4`. Irradiance `E(n) = Σ_lm Â_l · L_lm · Y_lm(n)`.
pub const IRRADIANCE_BAND_FACTORS: [f32; 3] =
    [std::f32::consts::PI, 2.0 * std::f32::consts::PI / 3.0, std::f32::consts::PI / 4.0];

/// Band `l` of SH9 coefficient `i` (0; 1, 1, 1; 2 × 5).
fn band(i: usize) -> usize {
    match i {
        0 => 0,
        1..=3 => 1,
        _ => 2,
    }
}

/// Radiance SH9 of level 0 of `cube`:
/// `L_lm = Σ_texels L(ω_t) · Y_lm(ω_t) · Ω_t` with `ω_t` the texel-centre
/// direction and `Ω_t` its exact solid angle ([`texel_solid_angle`]).
///
/// Rayon over (face, row); each row is summed in f64 in order, rows are then
/// summed in storage order, so the result does not depend on scheduling.
/// For a constant radiance `L` the result is exactly `L·√(4π)` in
/// coefficient 0 and zero (to rounding) elsewhere, by the cube's symmetry.
pub fn project_sh9(cube: &Cubemap) -> Sh9 {
    let n = cube.size();
    let rows: Vec<[[f64; 3]; 9]> = (0..6 * n)
        .into_par_iter()
        .map(|r| {
            let face = Face::ALL[(r / n) as usize];
            let y = r % n;
            let texels = cube.face(0, face);
            let mut acc = [[0.0f64; 3]; 9];
            for x in 0..n {
                let w = texel_solid_angle(x, y, n) as f64;
                let l = texels[(y * n + x) as usize];
                add_sh9(&mut acc, texel_dir(face, x, y, n), l, w);
            }
            acc
        })
        .collect();
    sum_rows(&rows)
}

/// Adds radiance `l` from direction `d` over solid angle `w` to `acc`.
fn add_sh9(acc: &mut [[f64; 3]; 9], d: Vec3, l: [f32; 3], w: f64) {
    for (a, bi) in acc.iter_mut().zip(sh9_basis(d)) {
        let bw = bi as f64 * w;
        for c in 0..3 {
            a[c] += l[c] as f64 * bw;
        }
    }
}

/// The sum of per-row projections, in row order.
fn sum_rows(rows: &[[[f64; 3]; 9]]) -> Sh9 {
    let mut sum = [[0.0f64; 3]; 9];
    for row in rows {
        for (s, r) in sum.iter_mut().zip(row) {
            for c in 0..3 {
                s[c] += r[c];
            }
        }
    }
    Sh9 { coeffs: sum.map(|c| c.map(|v| v as f32)) }
}

/// Radiance SH9 of an equirectangular image, projected from its own pixels
/// (not from a resampled cube, whose size would then change the result):
/// `L_lm = Σ_pixels L · Y_lm(ω_p) · Ω_p`, with `Ω_p = 2π/W·(cos θ₀ − cos θ₁)`
/// the exact solid angle of the pixel's latitude band and `ω_p` its centre
/// of solid angle (longitude at the pixel's centre, `cos θ` the band's mean).
/// Rayon over rows, summed in f64 in row order (deterministic).
pub fn project_sh9_equirect(img: &mobivis_data::HdrImage) -> Sh9 {
    let (w, h) = (img.width(), img.height());
    let pi = std::f64::consts::PI;
    let rows: Vec<[[f64; 3]; 9]> = (0..h)
        .into_par_iter()
        .map(|y| {
            let (ca, cb) = ((pi * y as f64 / h as f64).cos(), (pi * (y + 1) as f64 / h as f64).cos());
            let omega = std::f64::consts::TAU / w as f64 * (ca - cb);
            let cos_c = 0.5 * (ca + cb);
            let sin_c = (1.0 - cos_c * cos_c).max(0.0).sqrt();
            let mut acc = [[0.0f64; 3]; 9];
            for (x, l) in img.pixels()[(y * w) as usize..((y + 1) * w) as usize].iter().enumerate() {
                let phi = ((x as f64 + 0.5) / w as f64 - 0.5) * std::f64::consts::TAU;
                let d = Vec3::new((sin_c * phi.sin()) as f32, cos_c as f32, (-sin_c * phi.cos()) as f32);
                add_sh9(&mut acc, d, *l, omega);
            }
            acc
        })
        .collect();
    sum_rows(&rows)
}

/// Irradiance SH9 of a radiance SH9: each coefficient times its band factor
/// ([`IRRADIANCE_BAND_FACTORS`]). Evaluate it with [`Sh9::eval`]; a constant
/// radiance `L` gives `E = π·L` in every direction (white furnace). No window.
pub fn irradiance_sh9(radiance: &Sh9) -> Sh9 {
    let mut out = *radiance;
    for (i, c) in out.coeffs.iter_mut().enumerate() {
        let a = IRRADIANCE_BAND_FACTORS[band(i)];
        *c = c.map(|v| v * a);
    }
    out
}

/// Irradiance `E(n) = ∫ L(ω) max(0, n·ω) dω` of the SH9 radiance
/// `radiance` at unit normal `n`, unwindowed: `irradiance_sh9(radiance).eval(n)`.
pub fn eval_irradiance(radiance: &Sh9, n: Vec3) -> [f32; 3] {
    irradiance_sh9(radiance).eval(n)
}

/// The σ⁴-sinc window factor of band `l` for cutoff `c` (see [`ShWindow`]):
/// 1 for `l = 0`, 0 for `l ≥ c`, else `(sin(πl/c) / (πl/c))⁴`.
pub fn sinc4_window(l: usize, cutoff: f32) -> f32 {
    if l == 0 {
        return 1.0;
    }
    if l as f32 >= cutoff {
        return 0.0;
    }
    let x = std::f32::consts::PI * l as f32 / cutoff;
    (x.sin() / x).powi(4)
}

fn apply_window(sh: &Sh9, cutoff: f32) -> Sh9 {
    let mut out = *sh;
    for (i, c) in out.coeffs.iter_mut().enumerate() {
        let w = sinc4_window(band(i), cutoff);
        *c = c.map(|v| v * w);
    }
    out
}

/// Windows an SH9 expansion (radiance or irradiance: the window is a
/// per-band scale, so it commutes with the band factors) against ringing.
/// Returns the windowed expansion and the cutoff used (`f32::INFINITY` when
/// no window was applied). [`ShWindow::Auto`] measures minima with `samples`
/// directions ([`min_irradiance`]), per colour channel, and applies the
/// smallest channel cutoff to all three channels (as Filament does).
pub fn window_sh9(sh: &Sh9, window: ShWindow, samples: u32) -> (Sh9, f32) {
    match window {
        ShWindow::None => (*sh, f32::INFINITY),
        ShWindow::Sinc4 { cutoff } => (apply_window(sh, cutoff), cutoff),
        ShWindow::Auto => {
            let mut cutoff = f32::INFINITY;
            for c in 0..3 {
                let min_c = |s: &Sh9| min_on_sphere(|d| s.eval(d)[c], samples).0;
                if min_c(sh) >= 0.0 {
                    continue;
                }
                let (mut lo, mut hi) = (3.0f32, 64.0f32);
                for _ in 0..24 {
                    let mid = 0.5 * (lo + hi);
                    if min_c(&apply_window(sh, mid)) >= 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                cutoff = cutoff.min(lo);
            }
            if cutoff.is_finite() { (apply_window(sh, cutoff), cutoff) } else { (*sh, cutoff) }
        }
    }
}

/// The whole diffuse bake: [`project_sh9`] → [`irradiance_sh9`] →
/// [`window_sh9`] with [`EnvBakeOptions::sh_window`]. Returns the irradiance
/// SH9 (evaluate with [`Sh9::eval`]; divide by π for the Lambertian
/// radiance of albedo 1) and the window cutoff used (`f32::INFINITY` = none).
pub fn bake_irradiance_sh9(cube: &Cubemap, opts: &EnvBakeOptions) -> (Sh9, f32) {
    let irr = irradiance_sh9(&project_sh9(cube));
    window_sh9(&irr, opts.sh_window, opts.min_irradiance_samples)
}

/// Minimum over the sphere of an SH9 expansion (pass the *irradiance*
/// expansion) and the direction where it occurs; the value is the smallest
/// of the three colour channels. Searched on a Fibonacci sphere of `samples`
/// directions (at least 64), then refined around the best one by a
/// shrinking pattern search, so the minimum is accurate far below the
/// sample spacing.
pub fn min_irradiance(sh: &Sh9, samples: u32) -> (f32, Vec3) {
    min_on_sphere(
        |d| {
            let e = sh.eval(d);
            e[0].min(e[1]).min(e[2])
        },
        samples,
    )
}

/// Minimum of `f` on the unit sphere: Fibonacci lattice, then pattern search.
fn min_on_sphere(f: impl Fn(Vec3) -> f32, samples: u32) -> (f32, Vec3) {
    let n = samples.max(64);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let (mut best, mut dir) = (f32::INFINITY, Vec3::Z);
    for i in 0..n {
        let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * i as f64;
        let d = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
        let v = f(d);
        if v < best {
            (best, dir) = (v, d);
        }
    }
    let mut step = 2.0 * (4.0 * std::f32::consts::PI / n as f32).sqrt();
    for _ in 0..48 {
        let (t1, t2) = dir.any_orthonormal_pair();
        let mut moved = false;
        for off in [t1, -t1, t2, -t2] {
            let d = (dir + off * step).normalize();
            let v = f(d);
            if v < best {
                (best, dir, moved) = (v, d, true);
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    (best, dir)
}
