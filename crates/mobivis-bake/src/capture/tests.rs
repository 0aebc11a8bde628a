use super::synth::{SynthOptions, synth_capture};
use super::*;
use mobivis_data::capture::orientation_error_deg;

/// A textured HDR panorama: multi-octave value noise over a sky gradient
/// with a few bright blobs — corners everywhere, 10+ stops of range.
pub(crate) fn test_panorama(w: u32, h: u32) -> HdrImage {
    let hash = |x: i32, y: i32, o: u32| {
        let mut v =
            (x as u32).wrapping_mul(0x8DA6_B343) ^ (y as u32).wrapping_mul(0xD816_3841) ^ o.wrapping_mul(0xCB1A_B31F);
        v ^= v >> 13;
        v = v.wrapping_mul(0x5BD1_E995);
        v ^= v >> 15;
        (v & 0xFFFF) as f32 / 65535.0
    };
    let noise = |u: f32, v: f32, cells: f32, o: u32| {
        let (x, y) = (u * cells, v * cells * 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let c = cells as i32;
        let at = |i: i32, j: i32| hash(i.rem_euclid(c), j, o);
        let (i, j) = (x0 as i32, y0 as i32);
        let top = at(i, j) + (at(i + 1, j) - at(i, j)) * fx;
        let bot = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * fx;
        top + (bot - top) * fy
    };
    let px = (0..w * h)
        .map(|p| {
            let (u, v) = (((p % w) as f32 + 0.5) / w as f32, ((p / w) as f32 + 0.5) / h as f32);
            // Smooth octaves plus piecewise-constant tiles (sharp corners).
            let tiles = hash((u * 96.0) as i32, (v * 48.0) as i32, 9);
            let n = 0.3 * noise(u, v, 16.0, 1) + 0.2 * noise(u, v, 48.0, 2) + 0.5 * tiles;
            let base = 0.05 + 1.5 * (1.0 - v) * (1.0 - v);
            let d = equirect_direction(u, v);
            let sun = 40.0 * (-(1.0 - d.dot(Vec3::new(0.5, 0.6, -0.62).normalize())) * 400.0).exp();
            let l = base * (0.25 + 1.5 * n * n) + sun;
            [l * 1.1, l, l * (0.8 + 0.4 * n)]
        })
        .collect();
    HdrImage::new(w, h, px).unwrap()
}

fn frames_of(s: &[synth::SynthFrame]) -> Vec<CaptureFrame> {
    s.iter().map(|f| f.frame.clone()).collect()
}

/// Auto-exposure with known ratios, no orientation noise: the estimated
/// exposures (relative to frame 0) match the true ratios within 3 %.
#[test]
fn exposure_ratios_are_recovered() {
    let env = test_panorama(512, 256);
    let opts = SynthOptions {
        frames: None,
        width: 160,
        height: 120,
        imu_noise_deg: 0.0,
        noise_sigma: 0.001,
        ..SynthOptions::default()
    };
    let s = synth_capture(&env, &opts);
    let spread = s.iter().map(|f| f.true_exposure).fold(0f32, f32::max)
        / s.iter().map(|f| f.true_exposure).fold(f32::MAX, f32::min);
    assert!(spread > 2.0, "the auto-exposure must vary (spread {spread})");
    let r = capture_environment(
        &frames_of(&s),
        &CaptureOptions { width: 256, height: 128, align: false, ..Default::default() },
    );
    for (j, (f, rep)) in s.iter().zip(&r.frames).enumerate() {
        let want = f.true_exposure / s[0].true_exposure;
        assert!((rep.exposure / want - 1.0).abs() < 0.03, "frame {j}: exposure {} vs {want}", rep.exposure);
    }
    // The map, scaled by the first frame's exposure, is the panorama.
    let scaled =
        HdrImage::new(256, 128, r.map.pixels().iter().map(|p| p.map(|v| v / s[0].true_exposure)).collect()).unwrap();
    let truth = resample_equirect(&env, 256, 128);
    let (med, n) = median_log2_error(&scaled, &truth, Some(&r.coverage));
    assert!(n > 20_000 && med < 0.1, "median |log2 error| {med} over {n}");
    assert!(r.coverage_fraction > 0.99, "coverage {}", r.coverage_fraction);
}

/// Orientation noise of 2°: alignment brings the mean error under a
/// quarter of the IMU's.
#[test]
fn alignment_reduces_orientation_error() {
    let env = test_panorama(1024, 512);
    let opts = SynthOptions { frames: None, width: 200, height: 150, imu_noise_deg: 2.0, ..SynthOptions::default() };
    let s = synth_capture(&env, &opts);
    let before: f32 =
        s.iter().map(|f| orientation_error_deg(f.true_orientation, f.frame.camera.orientation)).sum::<f32>()
            / s.len() as f32;
    let r = capture_environment(&frames_of(&s), &CaptureOptions { width: 256, height: 128, ..Default::default() });
    let after: f32 =
        s.iter().zip(&r.frames).map(|(f, rep)| orientation_error_deg(f.true_orientation, rep.orientation)).sum::<f32>()
            / s.len() as f32;
    let aligned = r.frames.iter().filter(|f| f.residual_px.is_some()).count();
    eprintln!("mean orientation error {before:.2}° → {after:.2}° ({aligned} of {} aligned)", s.len());
    assert!(after * 4.0 <= before && after <= 0.5, "mean error {before:.2}° → {after:.2}° ({aligned} aligned)");
}

/// Holes are filled from their surroundings and left out of the coverage.
#[test]
fn push_pull_fills_holes_smoothly() {
    let (w, h) = (64u32, 32u32);
    let px: Vec<[f32; 3]> = (0..w * h).map(|p| [(p % w) as f32, 1.0, 2.0]).collect();
    let known: Vec<bool> = (0..w * h).map(|p| !(20..30).contains(&(p % w)) || p / w < 4).collect();
    let out = push_pull(&px, &known, w, h);
    for p in 0..(w * h) as usize {
        if known[p] {
            assert_eq!(out[p], px[p]);
        } else {
            assert!((out[p][1] - 1.0).abs() < 1e-5 && (out[p][2] - 2.0).abs() < 1e-5);
            assert!((14.0..=36.0).contains(&out[p][0]), "{:?}", out[p]);
        }
    }
}

/// A bright sun beyond the 8-bit range of any single frame: with an HDR
/// burst the merge keeps the panorama's energy and its SH9 irradiance.
#[test]
fn bursts_keep_the_sun() {
    let env = test_panorama(512, 256);
    let opts = SynthOptions {
        width: 160,
        height: 120,
        imu_noise_deg: 0.0,
        noise_sigma: 0.0,
        burst_max: 6,
        ..SynthOptions::default()
    };
    let s = synth_capture(&env, &opts);
    let mut frames = frames_of(&s);
    for (f, t) in frames.iter_mut().zip(&s) {
        f.exposure = Some(t.true_exposure / s[0].true_exposure);
    }
    let r =
        capture_environment(&frames, &CaptureOptions { width: 256, height: 128, align: false, ..Default::default() });
    let map = scaled(&r.map, s[0].true_exposure);
    let truth = resample_equirect(&env, 256, 128);
    let m = crate::env::equirect_mean(&map);
    let t = crate::env::equirect_mean(&truth);
    let (emax, erms) = irradiance_error(&map, &truth);
    eprintln!("{} frames: energy ×{:.3}, irradiance max {emax:.3} rms {erms:.3}", s.len(), m[1] / t[1]);
    assert!((m[1] / t[1] - 1.0).abs() < 0.03);
    assert!(emax < 0.05);
}

/// A panorama without corners (smooth gradients, like a clear sky):
/// features find nothing, the photometric alignment still takes out most
/// of the IMU's error.
#[test]
fn featureless_frames_align_photometrically() {
    let (w, h) = (512u32, 256u32);
    let px = (0..w * h)
        .map(|p| {
            let (u, v) = (((p % w) as f32 + 0.5) / w as f32, ((p / w) as f32 + 0.5) / h as f32);
            let d = equirect_direction(u, v);
            let l = 0.3 + 0.25 * (3.0 * d.x + 1.0).sin() * (2.0 * d.y).cos() + 0.2 * (4.0 * d.z).sin();
            [l * 1.1, l, 0.9 * l + 0.05]
        })
        .collect();
    let env = HdrImage::new(w, h, px).unwrap();
    let opts =
        SynthOptions { width: 160, height: 120, imu_noise_deg: 2.0, noise_sigma: 0.001, ..SynthOptions::default() };
    let s = synth_capture(&env, &opts);
    let r = capture_environment(
        &frames_of(&s),
        &CaptureOptions { width: 256, height: 128, photometric: Photometric::InOrder, ..Default::default() },
    );
    let err = |q: &dyn Fn(usize) -> Quat| {
        s.iter().enumerate().map(|(i, f)| orientation_error_deg(f.true_orientation, q(i))).sum::<f32>() / s.len() as f32
    };
    let before = err(&|i| s[i].frame.camera.orientation);
    let after = err(&|i| r.frames[i].orientation);
    let photometric = r.frames.iter().filter(|f| f.method == "photometric").count();
    eprintln!("smooth panorama: {before:.2}° → {after:.2}°, {photometric} of {} photometric", s.len());
    assert!(photometric * 2 > s.len(), "{photometric} photometric");
    assert!(after < 0.6 * before, "{before:.2}° → {after:.2}°");
}
