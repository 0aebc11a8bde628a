//! The bake does not depend on the sizes chosen: small, very bright sources
//! (a sun of a few pixels, small lamps) keep their energy in the cube, its
//! mips and the GGX levels at every side, and SH9 comes from the source.

use mobivis_data::env::{HdrImage, equirect_direction, sh9_basis};
use mobivis_data::synthetic::{lamps_panorama as lamps_map, suns_panorama as sun_map};

use super::*;

/// `Σ L·Ω` of an equirect (the source's energy), per channel.
fn equirect_energy(img: &HdrImage) -> [f64; 3] {
    equirect_mean(img).map(|m| m * 4.0 * std::f64::consts::PI)
}

/// `Σ L·Ω` of level `m`.
fn level_energy(cube: &Cubemap, m: usize) -> [f64; 3] {
    cubemap_mean(cube, m).map(|v| v * 4.0 * std::f64::consts::PI)
}

fn rel(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|c| ((a[c] - b[c]) / b[c]).abs()).fold(0.0, f64::max)
}

/// The reference projection, computed another way: every pixel cut into
/// 4 × 4 sub-pixels, each with its exact solid angle and its own direction.
pub(super) fn sh9_supersampled(img: &HdrImage) -> [[f64; 3]; 9] {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let k = 4usize;
    let mut acc = [[0.0f64; 3]; 9];
    for y in 0..h {
        for j in 0..k {
            let t0 = std::f64::consts::PI * (y as f64 + j as f64 / k as f64) / h as f64;
            let t1 = std::f64::consts::PI * (y as f64 + (j + 1) as f64 / k as f64) / h as f64;
            let om = std::f64::consts::TAU / (w * k) as f64 * (t0.cos() - t1.cos());
            let v = (0.5 * (t0 + t1) / std::f64::consts::PI) as f32;
            for x in 0..w {
                let l = img.pixels()[y * w + x];
                for i in 0..k {
                    let u = ((x as f64 + (i as f64 + 0.5) / k as f64) / w as f64) as f32;
                    for (a, b) in acc.iter_mut().zip(sh9_basis(equirect_direction(u, v))) {
                        for c in 0..3 {
                            a[c] += l[c] as f64 * b as f64 * om;
                        }
                    }
                }
            }
        }
    }
    acc
}

/// The largest coefficient error relative to band 0 (the energy), per channel.
pub(super) fn sh_error(got: &mobivis_data::env::Sh9, want: &[[f64; 3]; 9]) -> f64 {
    (0..9)
        .flat_map(|i| (0..3).map(move |c| (i, c)))
        .map(|(i, c)| (got.coeffs[i][c] as f64 - want[i][c]).abs() / want[0][c].abs())
        .fold(0.0, f64::max)
}

#[test]
fn sh9_from_the_source_matches_an_independent_projection() {
    for (name, img) in [("suns", sun_map()), ("lamps", lamps_map())] {
        let want = sh9_supersampled(&img);
        let direct = sh_error(&project_sh9_equirect(&img), &want);
        // Through a cube of each side, for comparison: today's cube, and
        // what the bake did before (the plain gather).
        let via: Vec<String> = [16u32, 64, 256, 512]
            .iter()
            .map(|&n| {
                let before = Cubemap::from_levels(n, vec![equirect_gather(&img, n, 64)]).unwrap();
                format!(
                    "{n}: {:.2} % (before: {:.2} %)",
                    100.0 * sh_error(&project_sh9(&equirect_to_cubemap(&img, n)), &want),
                    100.0 * sh_error(&project_sh9(&before), &want)
                )
            })
            .collect();
        println!("{name}: SH9 from the source {:.4} % of band 0; through a cube {}", 100.0 * direct, via.join(", "));
        // Measured 0.0030 % (suns) and 0.0024 % (lamps) of band 0: the
        // pixel-centre direction against 16 sub-pixel directions (the
        // issue's bar is 0.5 %, which the old bake missed by up to 6 %).
        assert!(direct < 1e-4, "{name}: {direct}");
    }
}

#[test]
fn every_side_keeps_the_energy_of_small_bright_sources() {
    for (name, img) in [("suns", sun_map()), ("lamps", lamps_map())] {
        let want = equirect_energy(&img);
        let mut worst = (0.0f64, 0.0f64, 0.0f64);
        for n in [16u32, 24, 32, 64, 128, 256, 512] {
            let cube = build_mips(&equirect_to_cubemap(&img, n));
            let e0 = rel(level_energy(&cube, 0), want);
            let em = (1..cube.mip_count()).map(|m| rel(level_energy(&cube, m), want)).fold(0.0, f64::max);
            let point = rel(
                level_energy(
                    &equirect_to_cubemap_with(&img, n, &EnvBakeOptions { max_supersample: 1, ..Default::default() }),
                    0,
                ),
                want,
            );
            let before =
                rel(level_energy(&Cubemap::from_levels(n, vec![equirect_gather(&img, n, 64)]).unwrap(), 0), want);
            println!(
                "{name} {n}: level 0 {:.3} %, mips {:.3} % (before, the gather alone: {:.2} %; point lookups: {:.1} %)",
                100.0 * e0,
                100.0 * em,
                100.0 * before,
                100.0 * point
            );
            worst = (worst.0.max(e0), worst.1.max(em), worst.2.max(point));
        }
        println!(
            "{name}: worst level 0 {:.3} %, mips {:.3} %, point lookups {:.1} %",
            100.0 * worst.0,
            100.0 * worst.1,
            100.0 * worst.2
        );
        // Measured ≤ 0.001 % (rounding): the bright excess is kept exactly,
        // the rest is at most 16× the mean. 0.1 % leaves room for rounding.
        assert!(worst.0 < 1e-3 && worst.1 < 1e-3, "{name}: {worst:?}");
    }
}

#[test]
fn ggx_levels_keep_the_energy_at_every_side() {
    for (name, img) in [("suns", sun_map()), ("lamps", lamps_map())] {
        let want = equirect_energy(&img);
        for n in [16u32, 32, 64, 128] {
            let cube = build_mips(&equirect_to_cubemap(&img, n));
            let mips = (full_mip_count(n)).min(5);
            let g = ggx_prefilter(&cube, n, mips, 64);
            let errs: Vec<f64> = (0..g.mip_count()).map(|m| rel(level_energy(&g, m), want)).collect();
            println!("{name} {n}: GGX mips {:?} %", errs.iter().map(|e| (e * 1e4).round() / 1e2).collect::<Vec<_>>());
            // The bar, 1 %: measured worst 0.48 % (suns, 64², the
            // 1² level); point values at texel centres were 2.9–3.2 % off.
            let worst = errs.iter().copied().fold(0.0, f64::max);
            assert!(worst < 0.01, "{name} {n}: {errs:?}");
        }
    }
}

#[test]
fn cube_sources_resample_area_preservingly() {
    // A 48² cube (not a power of two) of the suns map, resampled down to
    // 32² and 16² (the exact box filter) and up to 96² (bilinear taps).
    let src = equirect_to_cubemap(&sun_map(), 48);
    let want = level_energy(&src, 0);
    for n in [16u32, 32, 96] {
        let got = rel(level_energy(&cubemap_resample(&src, n), 0), want);
        println!("48² → {n}²: Σ L·Ω off by {:.4} %", 100.0 * got);
        // Measured 0.0000 % down (rounding), 0.085 % up (a 4-pixel sun
        // through bilinear taps, six per source texel).
        let bound = if n < 48 { 1e-6 } else { 2e-3 };
        assert!(got < bound, "48 → {n}: {got}");
    }
    // The same side is the source itself.
    assert_eq!(cubemap_resample(&src, 48), src.level_cube(0));
}
