//! SH9 irradiance against the brute-force cosine convolution on the real
//! HDR environment maps of `$MOBIVIS_DATA/hdr` (see its README).
//!
//! Both integrate the same 32² cube. By the SH addition theorem the SH9
//! irradiance is *exactly* the convolution of the texels with the
//! band-limited kernel `K9(t) = 1/4 + t/2 + (5/32)(3t² − 1)` (per unit
//! power), while the brute force uses the true kernel `max(0, t)`; they
//! differ by at most `max |K9 − max(0, t)| = 3/32` (at the terminator, t = 0)
//! per unit of total power `Φ = 4·E_avg`, i.e. `|ΔE| ≤ (3/8)·E_avg` for any
//! non-negative map — Ramamoorthi & Hanrahan's "at most 9 %" of a
//! directional source's peak. How close real maps come to that depends on
//! how much of their power sits in small bright sources.

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};
use mobivis_bake::env::{
    ShWindow, equirect_to_cubemap, irradiance_sh9, lambert_irradiance, min_irradiance, project_sh9, window_sh9,
};
use mobivis_data::env::{Cubemap, Face, Sh9, face_direction, texel_solid_angle};
use mobivis_io::{ReadOptions, read_env_image};

fn data_dir() -> Option<PathBuf> {
    mobivis_io::test_data("hdr").map(|r| r.path)
}

/// Every `.hdr` / `.exr` under `dir`, sorted.
fn maps(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            let ext = p.extension().map(|x| x.to_string_lossy().to_ascii_lowercase());
            if p.is_dir() {
                stack.push(p);
            } else if matches!(ext.as_deref(), Some("hdr" | "exr")) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

const SRC: u32 = 32;
const OUT: u32 = 16;

/// What one map measures.
struct Figures {
    name: String,
    /// Mean and max over normals of `|ΔE| / |E|` (RGB norms).
    local: (f64, f64),
    /// Mean and max of `|ΔE| / max_n |E|` (RH's normalization).
    peak: (f64, f64),
    /// `Σ|ΔE| / Σ|E|` over the normals.
    aggregate: f64,
    /// Relative L2 error over the sphere, `sqrt(∫|ΔE|² dω / ∫|E|² dω)`:
    /// the normalization of Ramamoorthi & Hanrahan's "under 1 % on average".
    l2: f64,
}

/// Texel-centre directions of an `n²` cube, storage order.
fn dirs(n: u32) -> Vec<Vec3> {
    Face::ALL
        .iter()
        .flat_map(|&f| {
            (0..n * n).map(move |i| {
                face_direction(f, ((i % n) as f32 + 0.5) / n as f32, ((i / n) as f32 + 0.5) / n as f32).normalize()
            })
        })
        .collect()
}

/// `Σ_t L_t Ω_t K9(n·ω_t)`: the band-limited brute force the SH9 must equal.
fn k9_convolution(cube: &Cubemap, normals: &[Vec3]) -> Vec<DVec3> {
    let n = cube.size();
    let texels: Vec<(Vec3, DVec3)> = Face::ALL
        .iter()
        .flat_map(|&f| {
            (0..n * n).map(move |i| {
                let (x, y) = (i % n, i / n);
                let d = face_direction(f, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32).normalize();
                (d, Vec3::from(cube.face(0, f)[i as usize]).as_dvec3() * texel_solid_angle(x, y, n) as f64)
            })
        })
        .collect();
    normals
        .iter()
        .map(|nrm| {
            texels
                .iter()
                .map(|(d, lw)| {
                    let t = nrm.dot(*d) as f64;
                    *lw * (0.25 + 0.5 * t + 5.0 / 32.0 * (3.0 * t * t - 1.0))
                })
                .sum()
        })
        .collect()
}

/// Loads every map, checks what must hold exactly, and returns the figures.
fn measure() -> Option<Vec<Figures>> {
    let dir = data_dir()?;
    let maps = maps(&dir.join("hdr"));
    assert!(!maps.is_empty(), "no .hdr / .exr under {}", dir.join("hdr").display());
    let normals = dirs(OUT);
    let mut all = Vec::new();
    println!("SH9 (unwindowed) vs brute-force cosine convolution of the same {SRC}² cube, at {OUT}² normals:");
    for path in &maps {
        let name = path.strip_prefix(&dir).unwrap_or(path).display().to_string();
        let img = read_env_image(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let cube = equirect_to_cubemap(&img, SRC);
        let irr: Sh9 = irradiance_sh9(&project_sh9(&cube));
        let lambert = lambert_irradiance(&cube, OUT);
        let brute: Vec<DVec3> =
            Face::ALL.iter().flat_map(|&f| lambert.face(0, f).iter().map(|e| Vec3::from(*e).as_dvec3())).collect();
        let sh: Vec<DVec3> = normals.iter().map(|&n| Vec3::from(irr.eval(n)).as_dvec3()).collect();
        let e_avg = Vec3::from(irr.coeffs[0]).as_dvec3() * 0.282_094_8;
        // Exact: SH9 = the K9 convolution; the error bound (3/8)·E_avg per channel.
        for ((s, k9), b) in sh.iter().zip(k9_convolution(&cube, &normals)).zip(&brute) {
            let tol = 1e-4 * e_avg.max_element();
            assert!((*s - k9).abs().max_element() <= tol, "{name}: SH9 {s} vs K9 convolution {k9}");
            let slack = DVec3::splat(tol);
            assert!((*s - *b).abs().cmple(e_avg * 0.375 + slack).all(), "{name}: |{s} − {b}| > 3/8·{e_avg}");
        }
        let peak = brute.iter().map(|e| e.length()).fold(0.0, f64::max);
        let diffs: Vec<f64> = sh.iter().zip(&brute).map(|(s, b)| (*s - *b).length()).collect();
        let count = diffs.len() as f64;
        let omega: Vec<f64> =
            (0..6).flat_map(|_| (0..OUT * OUT).map(|i| texel_solid_angle(i % OUT, i / OUT, OUT) as f64)).collect();
        let l2 = (diffs.iter().zip(&omega).map(|(d, w)| d * d * w).sum::<f64>()
            / brute.iter().zip(&omega).map(|(b, w)| b.length_squared() * w).sum::<f64>())
        .sqrt();
        let local: Vec<f64> = diffs.iter().zip(&brute).map(|(d, b)| d / b.length().max(1e-30)).collect();
        let f = Figures {
            local: (local.iter().sum::<f64>() / count, local.iter().copied().fold(0.0, f64::max)),
            peak: (diffs.iter().sum::<f64>() / count / peak, diffs.iter().copied().fold(0.0, f64::max) / peak),
            aggregate: diffs.iter().sum::<f64>() / brute.iter().map(|b| b.length()).sum::<f64>(),
            l2,
            name,
        };
        let (raw_min, _) = min_irradiance(&irr, 4096);
        let (win, cutoff) = window_sh9(&irr, ShWindow::Auto, 4096);
        let (win_min, _) = min_irradiance(&win, 4096);
        println!(
            "  {}: {}×{}; |ΔE|/|E| mean {:.2} % max {:.1} %; |ΔE|/peak E mean {:.2} % max {:.2} %; Σ|ΔE|/Σ|E| {:.2} %; L2 {:.2} % (energy {:.3} %); \
             E_avg {:.3}; min E {raw_min:.4} unwindowed, {win_min:.4} windowed (cutoff {cutoff:.2})",
            f.name,
            img.width(),
            img.height(),
            f.local.0 * 100.0,
            f.local.1 * 100.0,
            f.peak.0 * 100.0,
            f.peak.1 * 100.0,
            f.aggregate * 100.0,
            f.l2 * 100.0,
            f.l2 * f.l2 * 100.0,
            e_avg.y,
        );
        assert!(win_min >= 0.0, "{}: windowed minimum {win_min}", f.name);
        // Ramamoorthi & Hanrahan's measure: the error energy ∫|ΔE|²/∫|E|².
        // Nine coefficients keep 99.2 % of the clamped-cosine kernel's energy
        // (0.8 % lost for a point light); Basri & Jacobs bound the loss by
        // 2 % for any non-negative lighting. We hold real maps to 1 %.
        assert!(f.l2 * f.l2 <= 0.01, "{}: SH9 error energy {:.3} % > 1 %", f.name, f.l2 * f.l2 * 100.0);
        all.push(f);
    }
    Some(all)
}

/// The SH9 criterion (issue 3's, restated: a per-direction bound is not
/// reachable by nine coefficients — the old "mean |ΔE|/|E| ≤ 1 %, max ≤ 5 %"
/// failed on every real map, mean 2–27 %, max 9–616 %): on every shared
/// HDR map, the error energy `∫|ΔE|² / ∫|E|²` ≤ 1 % (measured worst 0.56 %,
/// `pmndrs/studio.exr`; 0.009–0.56 % over the 17 maps) and
/// `max |ΔE| ≤ ⅜·E_avg` at every normal (the band-limited kernel's bound);
/// also SH9 = the K9 convolution to 1e-4 and a windowed minimum ≥ 0.
#[test]
fn sh9_meets_the_error_energy_and_bound_on_every_real_map() {
    let Some(all) = measure() else { return };
    // Every map of the folder, the pmndrs set (CC0) included.
    assert!(all.len() >= 17, "{} maps", all.len());
    assert!(all.iter().filter(|f| f.name.contains("pmndrs")).count() >= 8, "the pmndrs maps are measured");
}
