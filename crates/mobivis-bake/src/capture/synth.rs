//! Virtual phone frames from a real HDR panorama: the ground truth of the
//! capture pipeline's tests and benchmarks.
//!
//! The phone turns on the spot along a scan path of yaw rings at several
//! pitches (the motion Kán et al. ask of the user), with a little roll; each
//! frame sees the panorama through a pinhole camera (2 × 2 supersampled
//! bilinear taps per pixel), times the frame's exposure, plus Gaussian
//! sensor noise, clipped at white, through the camera response and
//! quantized to 8 bits. The orientation the "IMU" reports is the true one
//! with random per-frame noise and a slow drift about the vertical.

use glam::{Quat, Vec3};
use mobivis_data::HdrImage;
use mobivis_data::capture::{FrameCamera, Pinhole, Response, luminance};
use mobivis_data::env::equirect_uv;
use rayon::prelude::*;

use super::{CaptureFrame, Rng};
use crate::env::equirect_sample;

/// How the virtual phone captures.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    /// Frame count; `None` picks the count that covers the sphere with
    /// 40 % overlap between neighbours.
    pub frames: Option<usize>,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// RMS angle of the per-frame orientation noise, degrees.
    pub imu_noise_deg: f32,
    /// Drift of the reported orientation about the vertical, accumulated
    /// linearly over the whole scan, degrees.
    pub drift_deg: f32,
    /// Meter every frame (centre-weighted log-average, smoothed over time
    /// like a phone's auto-exposure); otherwise one exposure metered over
    /// the whole panorama is kept for every frame.
    pub auto_exposure: bool,
    /// The camera response applied before quantization.
    pub response: Response,
    /// Standard deviation of the additive sensor noise, in linear units of
    /// the white point.
    pub noise_sigma: f32,
    /// Random seed (noise, roll, IMU errors).
    pub seed: u64,
    /// Seconds between frames.
    pub frame_interval_s: f64,
    /// A phone's HDR burst: after a frame with clipped highlights (more
    /// at white), darker frames `burst_step_ev`
    /// apart from the same pose and IMU reading, until nothing clips or
    /// `burst_max` extra frames were taken.
    pub burst_max: usize,
    /// Exposure step of the burst, stops.
    pub burst_step_ev: f32,
    /// An explicit scan path: `(pitch°, frames)` per yaw ring, in capture
    /// order (each ring one continuous turn, alternating direction);
    /// overrides `frames`. Empty: [`scan_path`]'s rings.
    pub rings: Vec<(f32, usize)>,
    /// Meter each frame on its own (no smoothing over time, as a phone
    /// that settles between shots).
    pub meter_each_frame: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            frames: None,
            hfov_deg: 60.0,
            width: 640,
            height: 480,
            imu_noise_deg: 2.0,
            drift_deg: 0.0,
            auto_exposure: true,
            response: Response::Srgb,
            noise_sigma: 0.002,
            seed: 1,
            frame_interval_s: 0.1,
            burst_max: 0,
            burst_step_ev: 3.0,
            rings: Vec::new(),
            meter_each_frame: false,
        }
    }
}

/// A synthesized frame: what the phone stores (image, reported camera) and
/// the truth (orientation, exposure).
#[derive(Debug, Clone)]
pub struct SynthFrame {
    /// The image and the reported (noisy) camera, no exposure.
    pub frame: CaptureFrame,
    /// The orientation the image was rendered with.
    pub true_orientation: Quat,
    /// The linear factor the panorama was multiplied by.
    pub true_exposure: f32,
    /// Seconds since the first frame.
    pub time: f64,
}

/// The vertical field of view, degrees, of a `width × height` pinhole with
/// horizontal field `hfov_deg`.
pub fn vfov_deg(width: u32, height: u32, hfov_deg: f32) -> f32 {
    let t = (hfov_deg.to_radians() * 0.5).tan() * height as f32 / width.max(1) as f32;
    2.0 * t.atan().to_degrees()
}

/// The yaw / pitch rings (degrees) of a scan: the horizon first, then rings
/// alternately above and below, then the zenith and the nadir. Each ring
/// is one continuous turn, alternating direction. With `frames`, the ring
/// counts are scaled to that total (at least one frame per ring).
pub fn scan_path(frames: Option<usize>, hfov_deg: f32, vfov_deg: f32) -> Vec<(f32, f32)> {
    let step = 0.6 * vfov_deg;
    let mut pitches = vec![0.0f32];
    let mut k = 1;
    while k as f32 * step < 90.0 - 0.3 * vfov_deg {
        pitches.push(k as f32 * step);
        pitches.push(-(k as f32) * step);
        k += 1;
    }
    pitches.push(90.0);
    pitches.push(-90.0);
    let natural: Vec<usize> = pitches
        .iter()
        .map(|&p| {
            if p.abs() >= 90.0 {
                return 1;
            }
            // The ring's edge nearest the equator must close up.
            let edge = (p.abs() - 0.5 * vfov_deg).max(0.0).to_radians();
            ((360.0 * edge.cos()) / (0.6 * hfov_deg)).ceil().max(1.0) as usize
        })
        .collect();
    let counts: Vec<usize> = match frames {
        None => natural,
        Some(n) => {
            let total: usize = natural.iter().sum();
            let scale = n as f32 / total as f32;
            let mut c: Vec<usize> = natural
                .iter()
                .map(|&m| if m == 1 { 1 } else { ((m as f32 * scale).round() as usize).max(1) })
                .collect();
            // Fix the rounding on the horizon ring.
            let sum: usize = c.iter().sum();
            if sum < n {
                c[0] += n - sum;
            } else if sum > n {
                c[0] = c[0].saturating_sub(sum - n).max(1);
            }
            c
        }
    };
    ring_path(&pitches.iter().copied().zip(counts).collect::<Vec<_>>())
}

/// The yaw / pitch of `(pitch°, frames)` rings, in order, each one
/// continuous turn, alternating direction (a ring of one frame looks at
/// yaw 0).
pub fn ring_path(rings: &[(f32, usize)]) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    for (r, &(p, n)) in rings.iter().enumerate() {
        for i in 0..n {
            let t = i as f32 / n as f32;
            out.push((if r % 2 == 0 { 360.0 * t } else { -360.0 * t }, p));
        }
    }
    out
}

/// The camera-to-world rotation of yaw (about +Y), pitch (about the
/// camera's +X, up positive) and roll (about the viewing axis), degrees.
pub fn yaw_pitch_roll(yaw: f32, pitch: f32, roll: f32) -> Quat {
    Quat::from_rotation_y(yaw.to_radians())
        * Quat::from_rotation_x(pitch.to_radians())
        * Quat::from_rotation_z(roll.to_radians())
}

/// Log-average luminance (geometric mean, floor 1e-4) of a panorama,
/// weighted by solid angle.
fn panorama_log_average(env: &HdrImage) -> f32 {
    let (w, h) = (env.width() as usize, env.height() as usize);
    let mut acc = 0.0f64;
    let mut wsum = 0.0f64;
    for y in 0..h {
        let s = ((y as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin();
        for x in 0..w {
            acc += s * f64::from(luminance(env.pixels()[y * w + x]).max(1e-4)).ln();
            wsum += s;
        }
    }
    (acc / wsum).exp() as f32
}

/// Renders the frames of a scan of `env`.
pub fn synth_capture(env: &HdrImage, opts: &SynthOptions) -> Vec<SynthFrame> {
    let (w, h) = (opts.width.max(1), opts.height.max(1));
    let pinhole = Pinhole::from_fov(w, h, opts.hfov_deg);
    let path = if opts.rings.is_empty() {
        scan_path(opts.frames, opts.hfov_deg, vfov_deg(w, h, opts.hfov_deg))
    } else {
        ring_path(&opts.rings)
    };
    let n = path.len();
    let mut rng = Rng::new(opts.seed);
    // Middle grey of the metered scene maps to 18 % of white.
    let key = 0.18;
    let fixed = key / panorama_log_average(env);
    let drift_axis = (Vec3::Y + 0.1 * Vec3::new(rng.normal(), 0.0, rng.normal())).normalize();
    let mut smoothed_log_e: Option<f32> = None;
    let mut out = Vec::with_capacity(n);
    for (i, &(yaw, pitch)) in path.iter().enumerate() {
        let roll = rng.uniform(-3.0, 3.0);
        let truth = yaw_pitch_roll(yaw, pitch, roll).normalize();
        let camera = FrameCamera { orientation: truth, pinhole };
        let linear = render_view(env, &camera, w, h);
        let exposure = if opts.auto_exposure {
            let metered = key / centre_weighted_log_average(&linear, w, h);
            let target = metered.ln().clamp(fixed.ln() - 8.0, fixed.ln() + 8.0);
            let e = match smoothed_log_e {
                None => target,
                Some(_) if opts.meter_each_frame => target,
                Some(prev) => 0.5 * prev + 0.5 * target,
            };
            smoothed_log_e = Some(e);
            e.exp()
        } else {
            fixed
        };
        // The IMU: drift about the vertical, then per-frame noise.
        let t = if n > 1 { i as f32 / (n - 1) as f32 } else { 0.0 };
        let drift = Quat::from_axis_angle(drift_axis, (opts.drift_deg * t).to_radians());
        let s = opts.imu_noise_deg.to_radians() / 3f32.sqrt();
        let rv = Vec3::new(rng.normal() * s, rng.normal() * s, rng.normal() * s);
        let noise_rot = if rv.length() > 0.0 { Quat::from_scaled_axis(rv) } else { Quat::IDENTITY };
        let reported = (drift * truth * noise_rot).normalize();
        let time = i as f64 * opts.frame_interval_s;
        let mut e = exposure;
        for b in 0..=opts.burst_max {
            let (rgb, clipped) = expose(&linear, e, opts, &mut rng);
            out.push(SynthFrame {
                frame: CaptureFrame {
                    width: w,
                    height: h,
                    rgb,
                    camera: FrameCamera { orientation: reported, pinhole },
                    exposure: None,
                },
                true_orientation: truth,
                true_exposure: e,
                time: time + b as f64 * 0.01,
            });
            if clipped == 0 {
                break;
            }
            e *= 2f32.powf(-opts.burst_step_ev);
        }
    }
    out
}

/// Exposes a linear view: times `exposure`, plus sensor noise, clipped,
/// through the response, quantized; and how many pixels clip.
fn expose(linear: &[[f32; 3]], exposure: f32, opts: &SynthOptions, rng: &mut Rng) -> (Vec<[u8; 3]>, usize) {
    let sigma = opts.noise_sigma.max(0.0);
    let noise: Vec<[f32; 3]> = (0..linear.len())
        .map(|_| if sigma > 0.0 { [rng.normal(), rng.normal(), rng.normal()] } else { [0.0; 3] })
        .collect();
    let rgb: Vec<[u8; 3]> = linear
        .par_iter()
        .zip(&noise)
        .map(|(l, nz)| {
            std::array::from_fn(|c| {
                let x = (l[c] * exposure + sigma * nz[c]).clamp(0.0, 1.0);
                (opts.response.encode(x) * 255.0).round().clamp(0.0, 255.0) as u8
            })
        })
        .collect();
    let clipped = rgb.iter().filter(|p| p.contains(&255)).count();
    (rgb, clipped)
}

/// The linear radiance a camera sees: the mean of 2 × 2 bilinear taps of
/// the panorama per pixel.
pub fn render_view(env: &HdrImage, camera: &FrameCamera, w: u32, h: u32) -> Vec<[f32; 3]> {
    (0..w * h)
        .into_par_iter()
        .map(|p| {
            let (x, y) = ((p % w) as f32, (p / w) as f32);
            let mut acc = [0.0f32; 3];
            for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let d = camera.world_ray(x + dx, y + dy);
                let (u, v) = equirect_uv(d);
                let c = equirect_sample(env, u, v);
                for k in 0..3 {
                    acc[k] += 0.25 * c[k];
                }
            }
            acc
        })
        .collect()
}

/// Centre-weighted log-average luminance of a linear frame (weight falls
/// off as a Gaussian of the distance to the centre, σ = a third of the
/// diagonal).
fn centre_weighted_log_average(px: &[[f32; 3]], w: u32, h: u32) -> f32 {
    let (cx, cy) = (w as f32 * 0.5, h as f32 * 0.5);
    let s2 = ((cx * cx + cy * cy) / 9.0).max(1.0);
    let mut acc = 0.0f64;
    let mut wsum = 0.0f64;
    for (i, c) in px.iter().enumerate() {
        let (x, y) = ((i as u32 % w) as f32 + 0.5 - cx, (i as u32 / w) as f32 + 0.5 - cy);
        let wt = (-(x * x + y * y) / (2.0 * s2)).exp() as f64;
        acc += wt * f64::from(luminance(*c).max(1e-4)).ln();
        wsum += wt;
    }
    (acc / wsum.max(1e-12)).exp() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scan_covers_the_sphere() {
        let path = scan_path(None, 60.0, vfov_deg(640, 480, 60.0));
        // Every direction of a coarse grid lies inside some frame.
        let p = Pinhole::from_fov(640, 480, 60.0);
        let cams: Vec<FrameCamera> =
            path.iter().map(|&(y, pi)| FrameCamera { orientation: yaw_pitch_roll(y, pi, 0.0), pinhole: p }).collect();
        for j in 0..18 {
            for i in 0..36 {
                let d = mobivis_data::env::equirect_direction((i as f32 + 0.5) / 36.0, (j as f32 + 0.5) / 18.0);
                let seen = cams.iter().any(|c| {
                    c.project_world(d).is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x <= 639.0 && q.y <= 479.0)
                });
                assert!(seen, "direction {d} unseen by {} frames", path.len());
            }
        }
        let scaled = scan_path(Some(40), 60.0, vfov_deg(640, 480, 60.0));
        assert_eq!(scaled.len(), 40);
    }

    #[test]
    fn a_constant_panorama_gives_its_exposed_value() {
        let env = HdrImage::constant(64, 32, [0.5, 0.5, 0.5]);
        let opts = SynthOptions {
            frames: Some(6),
            width: 32,
            height: 24,
            noise_sigma: 0.0,
            response: Response::Linear,
            ..SynthOptions::default()
        };
        let frames = synth_capture(&env, &opts);
        for f in &frames {
            // Metering a grey of 0.5 to 18 % grey.
            assert!((f.true_exposure - 0.36).abs() < 1e-3, "{}", f.true_exposure);
            let want = (0.18f32 * 255.0).round() as u8;
            assert!(f.frame.rgb.iter().all(|p| p[0].abs_diff(want) <= 1), "{:?}", &f.frame.rgb[..3]);
            let err = mobivis_data::capture::orientation_error_deg(f.true_orientation, f.frame.camera.orientation);
            assert!(err < 10.0);
        }
    }
}
