//! Known-answer tests of the environment bake (closed forms where they exist).

use glam::Vec3;
use mobivis_data::env::{Cubemap, Face, HdrImage, equirect_direction, texel_solid_angle};

use super::*;

const L: [f32; 3] = [1.5, 0.7, 3.0];

fn fib_dirs(n: u32) -> impl Iterator<Item = Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n).map(move |i| {
        let z = 1.0 - (2.0 * i as f32 + 1.0) / n as f32;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * i as f32;
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    })
}

fn all_texels(cube: &Cubemap, m: usize) -> impl Iterator<Item = (Vec3, [f32; 3])> + '_ {
    let n = cube.level_size(m);
    Face::ALL
        .into_iter()
        .flat_map(move |f| (0..n * n).map(move |i| (texel_dir(f, i % n, i / n, n), cube.face(m, f)[i as usize])))
}

fn max_rel(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]).abs() / b[k].abs()).fold(0.0, f32::max)
}

/// Relative RMSE `√(Σ|a − b|² / Σ|b|²)` over every texel and channel of
/// level `ma` of `a` and level `mb` of `b`.
fn rel_rmse(a: &Cubemap, ma: usize, b: &Cubemap, mb: usize) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for f in Face::ALL {
        for (x, y) in a.face(ma, f).iter().zip(b.face(mb, f)) {
            for k in 0..3 {
                num += (x[k] as f64 - y[k] as f64).powi(2);
                den += (y[k] as f64).powi(2);
            }
        }
    }
    (num / den).sqrt()
}

#[test]
fn furnace_sh_irradiance_is_pi_l() {
    let cube = Cubemap::from_fn(16, |_| L);
    let sh = project_sh9(&cube);
    let want = L.map(|l| std::f32::consts::PI * l);
    let worst = fib_dirs(500).map(|d| max_rel(eval_irradiance(&sh, d), want)).fold(0.0, f32::max);
    println!("furnace: SH9 irradiance vs πL {worst:.2e}");
    assert!(worst <= 1e-4, "{worst}");
    // The auto window leaves a non-negative expansion alone.
    let (irr, cutoff) = bake_irradiance_sh9(&cube, &EnvBakeOptions::default());
    assert_eq!(cutoff, f32::INFINITY);
    assert_eq!(irr, irradiance_sh9(&sh));
}

#[test]
fn furnace_lambert_phong_ggx() {
    let cube = Cubemap::from_fn(64, |_| L);
    let pi_l = L.map(|l| std::f32::consts::PI * l);
    let worst = all_texels(&lambert_irradiance(&cube, 8), 0).map(|(_, e)| max_rel(e, pi_l)).fold(0.0, f32::max);
    println!("furnace: brute-force Lambert (32² source) vs πL {worst:.2e}");
    assert!(worst <= 1e-3, "lambert {worst}");
    let exps = [0.0, 1.0, 8.0, 64.0];
    for (n, lobe) in exps.iter().zip(phong_lobes(&cube, 8, &exps)) {
        let worst = all_texels(&lobe, 0).map(|(_, p)| max_rel(p, L)).fold(0.0, f32::max);
        println!("phong n = {n}: furnace error {worst:.2e}");
        assert!(worst <= 1e-3, "phong n = {n}: {worst}");
    }
    for mode in [GgxMode::Fis, GgxMode::Reference] {
        let opts = EnvBakeOptions { ggx_mode: mode, ..Default::default() };
        let pre = ggx_prefilter_with(&cube, 16, 5, 64, &opts);
        assert_eq!(pre.mip_count(), 5);
        let worst = (0..5).flat_map(|m| all_texels(&pre, m).map(|(_, p)| max_rel(p, L))).fold(0.0, f32::max);
        println!("furnace: GGX {mode:?}, all mips, vs L {worst:.2e}");
        assert!(worst <= 1e-3, "ggx {mode:?}: {worst}");
    }
}

#[test]
fn sh_and_brute_force_lambert_match_closed_form() {
    // L = 1 + max(0, ω·s)²: its irradiance lies entirely in bands 0–2
    // (the odd part of max(0,t)² has no even band > 0 and the cosine kernel
    // kills odd bands > 1), so E(n) = π + π/6 + (π/4)t + (π/24)(3t² − 1), t = n·s.
    let s = Vec3::new(0.3, 0.8, -0.5).normalize();
    let env = |d: Vec3| {
        let c = d.dot(s).max(0.0);
        let v = 1.0 + c * c;
        [v, 0.5 * v, 2.0 * v]
    };
    let exact = |n: Vec3| {
        let t = n.dot(s);
        let pi = std::f32::consts::PI;
        let e = pi + pi / 6.0 + pi / 4.0 * t + pi / 24.0 * (3.0 * t * t - 1.0);
        [e, 0.5 * e, 2.0 * e]
    };
    let cube = Cubemap::from_fn(32, env);
    let sh = project_sh9(&cube);
    let bf = lambert_irradiance(&cube, 16);
    let (mut worst_sh, mut worst_bf, mut worst_pair) = (0.0f32, 0.0f32, 0.0f32);
    for (n, e_bf) in all_texels(&bf, 0) {
        let e_sh = eval_irradiance(&sh, n);
        worst_sh = worst_sh.max(max_rel(e_sh, exact(n)));
        worst_bf = worst_bf.max(max_rel(e_bf, exact(n)));
        worst_pair = worst_pair.max(max_rel(e_sh, e_bf));
    }
    println!("closed form: SH9 {worst_sh:.2e}, brute force {worst_bf:.2e}, SH9 vs brute force {worst_pair:.2e}");
    assert!(worst_sh < 5e-3 && worst_bf < 5e-3 && worst_pair < 5e-3);
}

/// A dim sky with a 5°-radius sun of 10⁴ times its radiance.
fn sun_env(d: Vec3) -> [f32; 3] {
    let sun = Vec3::new(0.4, 0.6, -0.7).normalize();
    let sky = 0.2 + 0.3 * d.y.max(0.0);
    let l = if d.dot(sun) > 5f32.to_radians().cos() { 1e4 } else { sky };
    [l, 0.9 * l, 0.8 * l]
}

#[test]
fn sun_rings_negative_without_window_and_not_with() {
    let cube = Cubemap::from_fn(32, sun_env);
    let irr = irradiance_sh9(&project_sh9(&cube));
    let (raw_min, raw_dir) = min_irradiance(&irr, 4096);
    let (win, cutoff) = window_sh9(&irr, ShWindow::Auto, 4096);
    let (win_min, win_dir) = min_irradiance(&win, 4096);
    let (fixed, _) = window_sh9(&irr, ShWindow::Sinc4 { cutoff: 3.0 }, 0);
    let (fixed_min, _) = min_irradiance(&fixed, 4096);
    println!(
        "sun: E(+Y) = {:.1}; min irradiance unwindowed {raw_min:.3} at {raw_dir}, auto window (cutoff {cutoff:.3}) \
         {win_min:.4} at {win_dir}, cutoff 3: {fixed_min:.3}",
        irr.eval(Vec3::Y)[0]
    );
    assert!(raw_min < 0.0, "a strong sun must ring negative without a window: {raw_min}");
    assert!(cutoff.is_finite() && (3.0..64.0).contains(&cutoff));
    assert!(win_min >= 0.0 && fixed_min >= 0.0);
    // The window keeps the mean (band 0) and only softens the lobe.
    assert_eq!(win.coeffs[0], irr.coeffs[0]);
    // The minimum search is accurate: no direction of a dense lattice is lower.
    let lattice_min = fib_dirs(20_000).map(|d| irr.eval(d)[2]).fold(f32::INFINITY, f32::min);
    assert!(raw_min <= lattice_min + 1e-4 * irr.coeffs[0][2].abs(), "{raw_min} vs {lattice_min}");
}

fn smooth(d: Vec3) -> [f32; 3] {
    let v = 1.0 + 0.5 * d.x + 0.3 * d.y * d.y - 0.2 * d.z;
    [v, 2.0 - v, 0.5 * v + 0.25 * d.x * d.z]
}

#[test]
fn equirect_cube_round_trip_orientation_and_means() {
    let (w, h) = (256, 128);
    let px = (0..w * h)
        .map(|i| smooth(equirect_direction(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32)))
        .collect();
    let img = HdrImage::new(w, h, px).unwrap();
    let cube = equirect_to_cubemap(&img, 32);
    let (mut cube_err, mut back_err) = (0.0f32, 0.0f32);
    for (d, t) in all_texels(&cube, 0) {
        cube_err = cube_err.max(max_abs(t, smooth(d)));
    }
    let back = cubemap_to_equirect(&cube, 0, 64, 32);
    for (i, p) in back.pixels().iter().enumerate() {
        let d = equirect_direction(((i % 64) as f32 + 0.5) / 64.0, ((i / 64) as f32 + 0.5) / 32.0);
        back_err = back_err.max(max_abs(*p, smooth(d)));
    }
    let (mc, me) = (cubemap_mean(&cube, 0), equirect_mean(&img));
    println!("round trip: cube max err {cube_err:.2e}, back max err {back_err:.2e}; means {mc:?} vs {me:?}");
    assert!(cube_err < 2e-3, "{cube_err}");
    assert!(back_err < 2e-2, "{back_err}");
    for k in 0..3 {
        assert!((mc[k] - me[k]).abs() < 1e-3 * me[k].abs(), "{mc:?} vs {me:?}");
    }
    // A feature in a known direction lands on the right face (+X bright).
    let px = (0..w * h)
        .map(|i| {
            let d = equirect_direction(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            [d.x.max(0.0), d.y.max(0.0), (-d.z).max(0.0)]
        })
        .collect();
    let c = equirect_to_cubemap(&HdrImage::new(w, h, px).unwrap(), 8);
    let centre = |f: Face| c.face(0, f)[4 * 8 + 4];
    assert!(centre(Face::PosX)[0] > 0.9 && centre(Face::PosY)[1] > 0.9 && centre(Face::NegZ)[2] > 0.9);
    assert!(centre(Face::NegX)[0] < 0.2 && centre(Face::NegY)[1] < 0.2 && centre(Face::PosZ)[2] < 0.2);
}

fn max_abs(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max)
}

#[test]
fn supersampling_keeps_a_small_sun() {
    // A 2048-wide map with a sun of a few pixels: the cube keeps its energy.
    let (w, h) = (2048, 1024);
    let sun = Vec3::new(0.3, 0.5, -0.8).normalize();
    let px = (0..w * h)
        .map(|i| {
            let d = equirect_direction(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            if d.dot(sun) > 0.9999 { [1e4; 3] } else { [0.1; 3] }
        })
        .collect();
    let img = HdrImage::new(w, h, px).unwrap();
    assert_eq!(equirect_supersample(w, 16, 64), 32);
    let (me, mc) = (equirect_mean(&img)[0], cubemap_mean(&equirect_to_cubemap(&img, 16), 0)[0]);
    let one = EnvBakeOptions { max_supersample: 1, ..Default::default() };
    let m1 = cubemap_mean(&equirect_to_cubemap_with(&img, 16, &one), 0)[0];
    println!("small sun: equirect mean {me:.4}, cube mean {mc:.4} (supersampled), {m1:.4} (one tap)");
    assert!((mc - me).abs() < 0.02 * me, "{mc} vs {me}");
}

#[test]
fn mips_are_solid_angle_weighted_means_of_their_children() {
    let cube = Cubemap::from_fn(16, smooth);
    let mips = build_mips(&cube);
    assert_eq!(mips.mip_count(), 5);
    assert_eq!(mips.level_size(4), 1);
    for m in 1..5 {
        let (n, c) = (mips.level_size(m) as usize, mips.level_size(m - 1) as usize);
        for f in Face::ALL {
            let (p, ch) = (mips.face(m, f), mips.face(m - 1, f));
            for y in 0..n {
                for x in 0..n {
                    // The solid-angle-weighted mean of the four children.
                    let kids = [(2 * x, 2 * y), (2 * x + 1, 2 * y), (2 * x, 2 * y + 1), (2 * x + 1, 2 * y + 1)];
                    let om = |(i, j): (usize, usize)| texel_solid_angle(i as u32, j as u32, c as u32) as f64;
                    let wsum: f64 = kids.iter().map(|&k| om(k)).sum();
                    for k in 0..3 {
                        let mean = kids.iter().map(|&(i, j)| ch[j * c + i][k] as f64 * om((i, j))).sum::<f64>() / wsum;
                        assert!((p[y * n + x][k] as f64 - mean).abs() <= 1e-6 * mean.abs().max(1.0), "mip {m}");
                    }
                }
            }
        }
    }
    // Non-power-of-two sides: the chain still ends at 1×1 and keeps a constant.
    let odd = build_mips(&Cubemap::from_fn(6, |_| L));
    assert_eq!(odd.mip_count(), 3);
    assert!(max_rel(odd.face(2, Face::NegY)[0], L) < 1e-6);
}

/// Smooth sky, stripes and three bright soft blobs: a structured HDR scene.
pub(super) fn structured(d: Vec3) -> [f32; 3] {
    let sky = 0.3 + 0.7 * d.y.max(0.0);
    let stripes = 0.5 + 0.5 * (8.0 * d.z.atan2(d.x)).sin() * (1.0 - d.y * d.y);
    let blob = |c: Vec3, w: f32| ((d.dot(c.normalize()) - 1.0) / (w * w)).exp();
    let b1 = 20.0 * blob(Vec3::new(0.5, 0.6, -0.6), 0.15);
    let b2 = 8.0 * blob(Vec3::new(-0.7, 0.1, 0.7), 0.25);
    let b3 = 5.0 * blob(Vec3::new(0.1, -0.9, 0.3), 0.2);
    [sky + stripes + b1 + b3, 0.8 * sky + 0.5 * stripes + b1 + b2, 1.2 * sky + 0.3 * stripes + 0.5 * b1 + b2]
}

/// FIS blurs on purpose (Křivánek's `+1` LOD bias), so its error against the
/// tight reference is a bias that shrinks with the sample count (each
/// doubling lowers every LOD by ½): the 2 % bar — the one the GPU pass is
/// held to — needs about 1024 samples on this scene; fewer are printed for
/// the record.
#[test]
fn ggx_fis_matches_the_reference() {
    let src = Cubemap::from_fn(64, structured);
    let (size, mips) = (32, 6);
    let ref_opts = EnvBakeOptions { ggx_mode: GgxMode::Reference, ..Default::default() };
    let reference = ggx_prefilter_with(&src, size, mips, 4096, &ref_opts);
    // The mirror level is the source itself when the sides match.
    assert_eq!(ggx_prefilter(&src, 64, 2, 8).face(0, Face::PosZ), src.face(0, Face::PosZ));
    for samples in [64, 256, 1024] {
        let fis = ggx_prefilter(&src, size, mips, samples);
        let errs: Vec<f64> = (1..mips).map(|m| rel_rmse(&fis, m, &reference, m)).collect();
        let shown: Vec<String> = errs.iter().map(|e| format!("{:.2} %", e * 100.0)).collect();
        println!(
            "GGX FIS {samples:4} samples vs reference (4096, no FIS), relative RMSE for roughness 0.2…1: {shown:?}"
        );
        if samples == 1024 {
            for (m, e) in errs.iter().enumerate() {
                assert!(*e <= 0.02, "mip {}: {e}", m + 1);
            }
        }
    }
}

/// `∫ L D(h) (n·ω)⁺ dω / ∫ D(h) (n·ω)⁺ dω` by brute force over source texels.
fn ggx_brute(src: &Cubemap, r: Vec3, roughness: f32) -> [f32; 3] {
    let a2 = roughness.powi(4) as f64;
    let n = src.size();
    let (mut acc, mut wsum) = ([0.0f64; 3], 0.0f64);
    for f in Face::ALL {
        for y in 0..n {
            for x in 0..n {
                let d = texel_dir(f, x, y, n);
                let nol = r.dot(d) as f64;
                if nol <= 0.0 {
                    continue;
                }
                let noh = (d + r).normalize().dot(r) as f64;
                let den = noh * noh * (a2 - 1.0) + 1.0;
                let w = a2 / (den * den) * nol * texel_solid_angle(x, y, n) as f64;
                let l = src.face(0, f)[(y * n + x) as usize];
                for k in 0..3 {
                    acc[k] += l[k] as f64 * w;
                }
                wsum += w;
            }
        }
    }
    acc.map(|a| (a / wsum) as f32)
}

#[test]
fn ggx_reference_is_tight() {
    // The no-FIS reference converges to the GGX kernel integral.
    let src = Cubemap::from_fn(32, structured);
    let (size, mips) = (8, 5);
    let opts = EnvBakeOptions { ggx_mode: GgxMode::Reference, ..Default::default() };
    let reference = ggx_prefilter_with(&src, size, mips, 4096, &opts);
    for m in 1..mips {
        let n = reference.level_size(m);
        // Each texel is its mean over its solid angle, at the bake's sub-directions.
        let rough = ggx_roughness(m, mips);
        let level = build_level_supersampled(n, ggx_output_supersample(rough, n), |r| ggx_brute(&src, r, rough));
        let brute = Cubemap::from_levels(n, vec![level]).unwrap();
        let e = rel_rmse(&reference, m, &brute, 0);
        println!("GGX mip {m}: reference (4096 samples) vs kernel brute force, relative RMSE {:.3} %", e * 100.0);
        assert!(e <= 0.005, "mip {m}: {e}");
    }
}

#[test]
fn bakes_are_deterministic_across_thread_counts() {
    let src = Cubemap::from_fn(16, structured);
    let run = || {
        (
            project_sh9(&src),
            lambert_irradiance(&src, 4),
            ggx_prefilter(&src, 8, 4, 32),
            equirect_to_cubemap(&cubemap_to_equirect(&src, 0, 64, 32), 8),
            phong_lobes(&src, 4, &[4.0]),
            dfg_lut(8, 16),
        )
    };
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(run);
    let two = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap().install(run);
    assert!(one == two, "same input must give the same bits");
}
