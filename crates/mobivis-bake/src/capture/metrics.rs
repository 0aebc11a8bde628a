//! How far a capture is from its ground truth: the metrics `mobivis
//! capture --truth` reports and the capture tests assert on.

use glam::Vec3;
use mobivis_data::HdrImage;
use mobivis_data::capture::luminance;
use rayon::prelude::*;

/// Median `|log2(a / b)|` of luminance over pixels where `mask` is set and
/// both are positive, and the count compared.
pub fn median_log2_error(a: &HdrImage, b: &HdrImage, mask: Option<&[u8]>) -> (f32, usize) {
    let mut e: Vec<f32> = a
        .pixels()
        .iter()
        .zip(b.pixels())
        .enumerate()
        .filter(|(i, _)| mask.is_none_or(|m| m[*i] != 0))
        .filter_map(|(_, (x, y))| {
            let (lx, ly) = (luminance(*x), luminance(*y));
            (lx > 0.0 && ly > 0.0).then(|| (lx / ly).log2().abs())
        })
        .collect();
    match super::exposure::median(&mut e) {
        Some(m) => (m, e.len()),
        None => (f32::INFINITY, 0),
    }
}

/// Resamples an equirect to `w × h` by box-averaging (for comparing maps,
/// of different sizes or not): each output pixel the solid-angle weighted
/// mean of the bilinear radiance over its footprint, `k × k` taps with
/// at least 4 per source pixel and per axis. At the source's own size too:
/// the pixel centre alone is not the footprint's mean (a capture, which
/// averages its frames over the footprint, would differ from it by the
/// filter on fine texture).
pub fn resample_equirect(img: &HdrImage, w: u32, h: u32) -> HdrImage {
    let k = (4 * img.width().div_ceil(w.max(1))).clamp(4, 16);
    let px: Vec<[f32; 3]> = (0..w * h)
        .into_par_iter()
        .map(|p| {
            let (x, y) = (p % w, p / w);
            let mut acc = [0f64; 3];
            let mut wsum = 0f64;
            for j in 0..k {
                for i in 0..k {
                    let u = (x as f32 + (i as f32 + 0.5) / k as f32) / w as f32;
                    let v = (y as f32 + (j as f32 + 0.5) / k as f32) / h as f32;
                    let s = f64::from((v * std::f32::consts::PI).sin());
                    let c = crate::env::equirect_sample(img, u, v);
                    for q in 0..3 {
                        acc[q] += s * f64::from(c[q]);
                    }
                    wsum += s;
                }
            }
            acc.map(|a| (a / wsum.max(1e-12)) as f32)
        })
        .collect();
    HdrImage::new(w, h, px).expect("sizes agree")
}

/// How far the SH9 irradiance of `a` is from that of `b`: over 256
/// directions of a Fibonacci sphere, the largest and the RMS of
/// `|E_a − E_b|`, relative to the mean of `E_b` (luminance; both maps
/// projected from their own pixels). Relative to the mean, not to each
/// direction's `E_b`: under a sun the nine coefficients ring down to
/// almost zero on the far side, where a per-direction ratio means nothing.
pub fn irradiance_error(a: &HdrImage, b: &HdrImage) -> (f32, f32) {
    let sh = |img: &HdrImage| crate::env::irradiance_sh9(&crate::env::project_sh9_equirect(img));
    let (ea, eb) = (sh(a), sh(b));
    let n = 256;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let mut diffs = Vec::with_capacity(n);
    let mut mean = 0f64;
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - z * z).sqrt();
        let d = Vec3::new(r * (golden * i as f32).cos(), z, r * (golden * i as f32).sin());
        let (la, lb) = (luminance(ea.eval(d)), luminance(eb.eval(d)));
        diffs.push((la - lb).abs());
        mean += f64::from(lb) / n as f64;
    }
    let mean = (mean as f32).max(1e-12);
    let max = diffs.iter().copied().fold(0f32, f32::max) / mean;
    let rms = (diffs.iter().map(|d| f64::from(d * d)).sum::<f64>() / n as f64).sqrt() as f32 / mean;
    (max, rms)
}

/// The map divided by `scale` (to compare a relative capture with its
/// ground truth).
pub fn scaled(img: &HdrImage, scale: f32) -> HdrImage {
    let px = img.pixels().iter().map(|p| p.map(|v| v / scale)).collect();
    HdrImage::new(img.width(), img.height(), px).expect("sizes agree")
}

/// The energy of each SH band (0, 1, 2) of a map's radiance: the sum of
/// the squared luminance coefficients of the band, projected from the
/// map's own pixels with exact solid angles. Band 1 is the dominant
/// direction of the light: a capture that loses its lamps loses it first.
pub fn sh9_band_energy(img: &HdrImage) -> [f64; 3] {
    let sh = crate::env::project_sh9_equirect(img);
    let mut e = [0f64; 3];
    for (i, c) in sh.coeffs.iter().enumerate() {
        let band = match i {
            0 => 0,
            1..=3 => 1,
            _ => 2,
        };
        e[band] += f64::from(luminance(*c)).powi(2);
    }
    e
}

/// The bright sources of `truth` — its pixels at least `over_median` times
/// the solid-angle weighted median luminance —, and how much of their
/// radiance `map` (same size) gives back: `Σ L_map / Σ L_truth` over those
/// pixels, weighted by solid angle, and their count. `None` when no pixel
/// is that bright.
pub fn highlight_ratio(map: &HdrImage, truth: &HdrImage, over_median: f32) -> Option<(f32, usize)> {
    let (w, h) = (truth.width() as usize, truth.height() as usize);
    let theta = |i: usize| ((i / w) as f64 + 0.5) / h as f64 * std::f64::consts::PI;
    let mut lum: Vec<(f32, f64)> =
        truth.pixels().iter().enumerate().map(|(i, p)| (luminance(*p), theta(i).sin())).collect();
    lum.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = lum.iter().map(|l| l.1).sum();
    let mut acc = 0.0;
    let median = lum.iter().find(|l| {
        acc += l.1;
        acc >= 0.5 * total
    })?;
    let threshold = median.0.max(1e-12) * over_median;
    let (mut got, mut want, mut n) = (0f64, 0f64, 0usize);
    for (i, (m, t)) in map.pixels().iter().zip(truth.pixels()).enumerate() {
        let lt = luminance(*t);
        if lt >= threshold {
            let s = theta(i).sin();
            got += s * f64::from(luminance(*m));
            want += s * f64::from(lt);
            n += 1;
        }
    }
    (n > 0).then(|| ((got / want.max(1e-30)) as f32, n))
}
