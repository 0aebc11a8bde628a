//! `mobivis capture synth` (virtual phone frames from a panorama) and
//! `mobivis capture MANIFEST` (frames → one HDR environment map).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand};
use mobivis_bake::capture::synth::{SynthOptions, synth_capture};
use mobivis_bake::capture::{
    CaptureFrame, CaptureOptions, CaptureResult, Photometric, ResponseMode, capture_environment, highlight_ratio,
    irradiance_error, median_log2_error, resample_equirect, scaled, sh9_band_energy,
};
use mobivis_data::HdrImage;
use mobivis_data::capture::{FrameCamera, Response, orientation_error_deg};
use mobivis_io::{CaptureManifest, LdrImage, ManifestFrame, ReadOptions};
use serde_json::json;

use crate::errors::bad;
use crate::view::parse_size;

/// `mobivis capture …`
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct CaptureArgs {
    #[command(subcommand)]
    pub(crate) synth: Option<CaptureWhat>,
    #[command(flatten)]
    pub(crate) merge: MergeArgs,
}

#[derive(Debug, Subcommand)]
pub(crate) enum CaptureWhat {
    /// Render virtual phone frames from an HDR panorama along a scanning path (yaw rings × pitch), with IMU noise
    /// and drift, auto-exposure, a camera response, clipping and sensor noise; writes DIR/capture.json + frames.
    Synth(Box<SynthArgs>),
}

/// Merge a capture: `mobivis capture MANIFEST -o ENV.exr`.
#[derive(Debug, Args)]
pub(crate) struct MergeArgs {
    /// The capture manifest (JSON: {"frames": [{"image", "orientation": [w,x,y,z], "fx", "fy", "cx", "cy",
    /// "exposure"?, "time"?}]}), see docs/capture.md.
    pub(crate) manifest: Option<PathBuf>,
    /// Output OpenEXR (float RGB, equirectangular); the coverage mask goes beside it as NAME.coverage.png.
    #[arg(short, long, value_name = "ENV.exr")]
    pub(crate) output: Option<PathBuf>,
    /// Map size WxH (2:1).
    #[arg(long, default_value = "1024x512")]
    pub(crate) size: String,
    /// Camera response: srgb, gamma2.2 (any gammaG), linear, filmic, or recover (Debevec–Malik from the overlaps).
    #[arg(long, default_value = "srgb")]
    pub(crate) response: String,
    /// Orientation refinement: auto (features, then the frames without any, such as clear sky, photometrically
    /// outwards from the feature-aligned ones: Gauss-Newton on the image itself), features (FAST + BRIEF + RANSAC
    /// on a rotation, nothing else), photometric (features, else photometric, frame by frame in capture order: for
    /// scans with next to no features; on blank walls one wrong fit spreads) or none (trust the IMU).
    #[arg(long, default_value = "auto")]
    pub(crate) align: String,
    /// Per-frame report (refined orientation, estimated exposure, residual_px) and totals (coverage) as JSON.
    #[arg(long, value_name = "REPORT.json")]
    pub(crate) report: Option<PathBuf>,
    /// Ground truth to compare with (the panorama `capture synth` rendered): median |log2 error| over covered
    /// directions and SH9 irradiance error, printed and added to the report.
    #[arg(long, value_name = "ENV")]
    pub(crate) truth: Option<PathBuf>,
    /// Largest decoded size of all frames together, MiB.
    #[arg(long, default_value_t = 4096)]
    pub(crate) max_mib: u64,
}

/// `mobivis capture synth ENV -o DIR`.
#[derive(Debug, Args)]
pub(crate) struct SynthArgs {
    /// HDR panorama (.hdr / .exr, equirectangular).
    pub(crate) env: PathBuf,
    /// Output folder: capture.json and frame_NNN.png (written atomically through a sibling folder).
    #[arg(short, long, value_name = "DIR")]
    pub(crate) output: PathBuf,
    /// Number of frames (default: enough rings to cover the sphere with 40 % overlap).
    #[arg(long)]
    pub(crate) frames: Option<usize>,
    /// An explicit scan path instead: rings PITCH:FRAMES in capture order, comma-separated (e.g.
    /// "-67.5:12,-22.5:12,22.5:12,67.5:12", four rings of 12); overrides --frames.
    #[arg(long, value_name = "PITCH:N,...", allow_hyphen_values = true)]
    pub(crate) rings: Option<String>,
    /// Meter every frame on its own (with --auto-exposure; by default the metering is smoothed over time like
    /// a phone's preview).
    #[arg(long)]
    pub(crate) meter_each_frame: bool,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 60.0)]
    pub(crate) fov: f32,
    /// Frame size WxH.
    #[arg(long, default_value = "640x480")]
    pub(crate) size: String,
    /// RMS orientation noise of the IMU per frame, degrees.
    #[arg(long, default_value_t = 2.0)]
    pub(crate) imu_noise: f32,
    /// IMU drift about the vertical accumulated over the scan, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) drift: f32,
    /// Meter every frame like a phone (else one exposure for the whole scan).
    #[arg(long)]
    pub(crate) auto_exposure: bool,
    /// Camera response: srgb, gamma2.2 (any gammaG), linear, filmic.
    #[arg(long, default_value = "srgb")]
    pub(crate) response: String,
    /// Sensor noise, standard deviation in linear units of white.
    #[arg(long, default_value_t = 0.002)]
    pub(crate) noise: f32,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// A phone's HDR burst: after a frame with clipped highlights, up to N darker frames from the same pose
    /// (one IMU reading), --burst-step stops apart, until nothing clips. 0: no bursts.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub(crate) hdr_burst: usize,
    /// Exposure step of the HDR burst, stops.
    #[arg(long, default_value_t = 3.0, value_name = "EV")]
    pub(crate) burst_step: f32,
    /// Also write each frame's exposure into the manifest (as a phone reporting its exposure time would);
    /// by default the capture must estimate it.
    #[arg(long)]
    pub(crate) write_exposure: bool,
}

/// Dispatches `mobivis capture`.
pub(crate) fn run(a: &CaptureArgs) -> Result<()> {
    match &a.synth {
        Some(CaptureWhat::Synth(s)) => run_synth(s),
        None => run_merge(&a.merge),
    }
}

/// An equirectangular HDR panorama (.hdr / .exr), checked to be 2:1.
pub(crate) fn read_panorama(path: &Path) -> Result<HdrImage> {
    let img = mobivis_io::read_env_image(path, &ReadOptions::default())?;
    if img.width() != 2 * img.height() {
        return Err(bad(format!(
            "{}: a {}×{} image is not an equirectangular panorama (2:1)",
            path.display(),
            img.width(),
            img.height()
        )));
    }
    Ok(img)
}

fn parse_response(flag: &str, s: &str) -> Result<Response> {
    Response::parse(s)
        .ok_or_else(|| bad(format!("{flag} '{s}': expected srgb, linear, filmic or gammaG (e.g. gamma2.2)")))
}

/// `--rings PITCH:N,...`: pitches within ±90°, at least one frame a ring,
/// at most [`mobivis_io::MAX_FRAMES`] in all.
fn parse_rings(s: &str) -> Result<Vec<(f32, usize)>> {
    let err = |why: &str| bad(format!("--rings '{s}': {why} (expected PITCH:FRAMES,..., e.g. -30:12,30:12)"));
    let rings = s
        .split(',')
        .map(|r| {
            let (p, n) = r.trim().split_once(':').ok_or_else(|| err("a ring without ':'"))?;
            let p: f32 = p.trim().parse().map_err(|_| err("a pitch is not a number"))?;
            let n: usize = n.trim().parse().map_err(|_| err("a frame count is not a whole number"))?;
            if !(-90.0..=90.0).contains(&p) || n == 0 {
                return Err(err("pitches are −90…90 degrees, rings at least one frame"));
            }
            Ok((p, n))
        })
        .collect::<Result<Vec<_>>>()?;
    if rings.iter().map(|r| r.1).sum::<usize>() > mobivis_io::MAX_FRAMES {
        return Err(err(&format!("more than {} frames", mobivis_io::MAX_FRAMES)));
    }
    Ok(rings)
}

fn run_synth(a: &SynthArgs) -> Result<()> {
    let (w, h) = parse_size(&a.size)?;
    if !(10.0..=170.0).contains(&a.fov) {
        return Err(bad(format!("--fov {}: expected 10 to 170 degrees", a.fov)));
    }
    if !(0.0..=45.0).contains(&a.imu_noise) || !(-180.0..=180.0).contains(&a.drift) {
        return Err(bad("--imu-noise must be 0…45 degrees and --drift −180…180 degrees"));
    }
    if !(0.0..=0.5).contains(&a.noise) {
        return Err(bad(format!("--noise {}: expected 0 to 0.5", a.noise)));
    }
    if a.frames.is_some_and(|n| n == 0 || n > mobivis_io::MAX_FRAMES) {
        return Err(bad(format!("--frames: expected 1 to {}", mobivis_io::MAX_FRAMES)));
    }
    if a.hdr_burst > 8 || !(0.5..=8.0).contains(&a.burst_step) {
        return Err(bad("--hdr-burst must be 0…8 frames and --burst-step 0.5…8 stops"));
    }
    let response = parse_response("--response", &a.response)?;
    let rings = a.rings.as_deref().map(parse_rings).transpose()?.unwrap_or_default();
    let env = read_panorama(&a.env)?;
    let opts = SynthOptions {
        rings,
        meter_each_frame: a.meter_each_frame,
        frames: a.frames,
        hfov_deg: a.fov,
        width: w,
        height: h,
        imu_noise_deg: a.imu_noise,
        drift_deg: a.drift,
        auto_exposure: a.auto_exposure,
        response,
        noise_sigma: a.noise,
        seed: a.seed,
        burst_max: a.hdr_burst,
        burst_step_ev: a.burst_step,
        ..SynthOptions::default()
    };
    let t0 = Instant::now();
    let frames = synth_capture(&env, &opts);
    let out = &a.output;
    crate::outdir::write_folder(out, "capture.json", "a capture folder", |tmp| {
        let mut entries = Vec::with_capacity(frames.len());
        for (i, f) in frames.iter().enumerate() {
            let name = format!("frame_{i:03}.png");
            let img = LdrImage { width: f.frame.width, height: f.frame.height, rgb: f.frame.rgb.clone() };
            let path = tmp.join(&name);
            mobivis_io::atomic_write(&path, &mobivis_io::encode_png_rgb(&path, &img)?)?;
            entries.push(ManifestFrame {
                image: name,
                orientation: f.frame.camera.orientation,
                pinhole: f.frame.camera.pinhole,
                exposure: a.write_exposure.then_some(f.true_exposure / frames[0].true_exposure),
                time: Some(f.time),
                true_orientation: Some(f.true_orientation),
                true_exposure: Some(f.true_exposure),
            });
        }
        mobivis_io::write_capture_manifest(&tmp.join("capture.json"), &entries)?;
        Ok(())
    })?;
    let imu: f32 =
        frames.iter().map(|f| orientation_error_deg(f.true_orientation, f.frame.camera.orientation)).sum::<f32>()
            / frames.len() as f32;
    let (emin, emax) =
        frames.iter().fold((f32::MAX, 0f32), |(lo, hi), f| (lo.min(f.true_exposure), hi.max(f.true_exposure)));
    println!(
        "{} frames {w}×{h} ({:.0}° fov) → {}  in {:.2} s; mean IMU error {imu:.2}°, exposure range {:.2} stops",
        frames.len(),
        a.fov,
        out.join("capture.json").display(),
        t0.elapsed().as_secs_f64(),
        (emax / emin).log2()
    );
    Ok(())
}

/// The frames of a manifest, loaded.
pub(crate) fn load_frames(manifest: &CaptureManifest, max_bytes: u64) -> Result<Vec<CaptureFrame>> {
    let images = manifest.load_images(max_bytes)?;
    Ok(manifest
        .frames
        .iter()
        .zip(images)
        .map(|(f, img)| CaptureFrame {
            width: img.width,
            height: img.height,
            rgb: img.rgb,
            camera: FrameCamera { orientation: f.orientation, pinhole: f.pinhole },
            exposure: f.exposure,
        })
        .collect())
}

/// The output size of `--size`, checked to be 2:1.
fn map_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = parse_size(s)?;
    if w != 2 * h || h < 8 {
        return Err(bad(format!("--size '{s}': an equirectangular map is 2:1, at least 16x8 (e.g. 1024x512)")));
    }
    Ok((w, h))
}

/// Errors of a capture against its ground truth.
pub(crate) struct TruthErrors {
    pub(crate) median_log2: f32,
    pub(crate) median_log2_256: f32,
    pub(crate) irradiance_max: f32,
    pub(crate) irradiance_rms: f32,
    pub(crate) orientation_before_deg: Option<f32>,
    pub(crate) orientation_after_deg: Option<f32>,
    pub(crate) exposure_error_max: Option<f32>,
    /// Mean radiance (solid-angle weighted luminance) of the capture over the truth's.
    pub(crate) energy_ratio: f32,
    /// The radiance the capture gives back of the truth's pixels ≥ 100× its median, and their count.
    pub(crate) highlights: Option<(f32, usize)>,
    /// SH bands 0, 1, 2: the capture's energy over the truth's.
    pub(crate) band_energy_ratio: [f32; 3],
    /// The largest orientation error after refinement, degrees.
    pub(crate) orientation_max_deg: Option<f32>,
}

/// Compares a capture with the panorama it was synthesized from (scaled by
/// frame 0's true exposure, which a capture cannot know).
pub(crate) fn truth_errors(manifest: &CaptureManifest, r: &CaptureResult, truth: &HdrImage) -> TruthErrors {
    let scale = manifest.frames[0].true_exposure.unwrap_or(1.0) / r.frames[0].exposure;
    let map = scaled(&r.map, scale);
    let reference = resample_equirect(truth, map.width(), map.height());
    let (median_log2, _) = median_log2_error(&map, &reference, Some(&r.coverage));
    // At 256 × 128 too: texture finer than the registration error (foliage)
    // dominates the per-pixel error at full size.
    let coarse = |img: &HdrImage| resample_equirect(img, 256, 128);
    let coverage_coarse: Vec<u8> = {
        let (w, h) = (map.width() as usize, map.height() as usize);
        (0..256 * 128)
            .map(|i| {
                let (x, y) = (i % 256 * w / 256, i / 256 * h / 128);
                r.coverage[y * w + x]
            })
            .collect()
    };
    let (median_log2_256, _) =
        median_log2_error(&coarse(&map), &resample_equirect(truth, 256, 128), Some(&coverage_coarse));
    let (irradiance_max, irradiance_rms) = irradiance_error(&map, &reference);
    let mean = |v: Vec<f32>| (!v.is_empty()).then(|| v.iter().sum::<f32>() / v.len() as f32);
    let before = mean(
        manifest
            .frames
            .iter()
            .filter_map(|f| f.true_orientation.map(|t| orientation_error_deg(t, f.orientation)))
            .collect(),
    );
    let errors_after: Vec<f32> = manifest
        .frames
        .iter()
        .zip(&r.frames)
        .filter_map(|(f, rep)| f.true_orientation.map(|t| orientation_error_deg(t, rep.orientation)))
        .collect();
    let orientation_max_deg = errors_after.iter().copied().reduce(f32::max);
    let after = mean(errors_after);
    let e0 = manifest.frames[0].true_exposure;
    let exposure_error_max = e0.map(|e0| {
        manifest
            .frames
            .iter()
            .zip(&r.frames)
            .filter_map(|(f, rep)| {
                f.true_exposure.map(|t| (rep.exposure / r.frames[0].exposure / (t / e0) - 1.0).abs())
            })
            .fold(0f32, f32::max)
    });
    let mean_lum = |img: &HdrImage| {
        let m = mobivis_bake::env::equirect_mean(img);
        mobivis_data::capture::luminance([m[0] as f32, m[1] as f32, m[2] as f32])
    };
    let energy_ratio = mean_lum(&map) / mean_lum(&reference).max(1e-12);
    let (bm, bt) = (sh9_band_energy(&map), sh9_band_energy(&reference));
    let band_energy_ratio = std::array::from_fn(|b| (bm[b] / bt[b].max(1e-30)) as f32);
    TruthErrors {
        energy_ratio,
        highlights: highlight_ratio(&map, &reference, 100.0),
        band_energy_ratio,
        orientation_max_deg,
        median_log2,
        median_log2_256,
        irradiance_max,
        irradiance_rms,
        orientation_before_deg: before,
        orientation_after_deg: after,
        exposure_error_max,
    }
}

/// The capture options of the merge flags.
pub(crate) fn capture_options(size: &str, response: &str, align: &str) -> Result<CaptureOptions> {
    let (w, h) = map_size(size)?;
    let response = match response {
        "recover" => ResponseMode::Recover,
        s => ResponseMode::Known(parse_response("--response", s).map_err(|_| {
            bad(format!("--response '{s}': expected srgb, linear, filmic, gammaG (e.g. gamma2.2) or recover"))
        })?),
    };
    let (align, photometric) = match align {
        "auto" => (true, Photometric::After),
        "photometric" => (true, Photometric::InOrder),
        "features" => (true, Photometric::Off),
        "none" => (false, Photometric::Off),
        s => return Err(bad(format!("--align '{s}': expected auto, features, photometric or none"))),
    };
    Ok(CaptureOptions { width: w, height: h, response, align, photometric, ..CaptureOptions::default() })
}

/// `NAME.coverage.png` beside `NAME.exr`.
fn coverage_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "env".into());
    out.with_file_name(format!("{stem}.coverage.png"))
}

fn run_merge(a: &MergeArgs) -> Result<()> {
    let (Some(manifest_path), Some(out)) = (&a.manifest, &a.output) else {
        return Err(bad("capture: give a MANIFEST and -o ENV.exr, or `capture synth ENV -o DIR`"));
    };
    let opts = capture_options(&a.size, &a.response, &a.align)?;
    if out.extension().and_then(|e| e.to_str()).is_none_or(|e| !e.eq_ignore_ascii_case("exr")) {
        return Err(bad(format!("{}: the output must be an OpenEXR file (.exr)", out.display())));
    }
    let truth = a.truth.as_deref().map(read_panorama).transpose()?;
    let manifest = mobivis_io::read_capture_manifest(manifest_path)?;
    let t0 = Instant::now();
    let frames = load_frames(&manifest, a.max_mib.saturating_mul(1 << 20))?;
    let t_load = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let r = capture_environment(&frames, &opts);
    let t_capture = t1.elapsed().as_secs_f64();
    let errors = truth.as_ref().map(|t| truth_errors(&manifest, &r, t));
    mobivis_io::write_exr_rgb(out, &r.map)?;
    let cov = coverage_path(out);
    let rgba: Vec<u8> = r.coverage.iter().flat_map(|&c| [c, c, c, 255]).collect();
    mobivis_io::write_png(&cov, r.map.width(), r.map.height(), &rgba)?;
    let aligned = r.frames.iter().filter(|f| matches!(f.method, "features" | "photometric")).count();
    let photometric = r.frames.iter().filter(|f| f.method == "photometric").count();
    let estimated = r.frames.iter().filter(|f| f.exposure_estimated).count();
    let rejected = r.frames.iter().filter(|f| f.rejected.is_some()).count();
    if let Some(rp) = &a.report {
        let frames_json: Vec<_> = manifest
            .frames
            .iter()
            .zip(&r.frames)
            .map(|(m, f)| {
                let q = f.orientation;
                json!({"image": m.image, "orientation": [q.w, q.x, q.y, q.z], "exposure": f.exposure,
                       "exposure_estimated": f.exposure_estimated, "residual_px": f.residual_px, "method": f.method,
                       "correction_deg": f.correction_deg, "matches": f.matches, "inliers": f.inliers, "rejected": f.rejected,
                       "true_orientation_error_deg": m.true_orientation.map(|t| orientation_error_deg(t, q))})
            })
            .collect();
        let mut report = json!({
            "manifest": manifest_path.display().to_string(),
            "output": out.display().to_string(),
            "coverage_mask": cov.display().to_string(),
            "size": [r.map.width(), r.map.height()],
            "response": r.response.name(),
            "align": a.align,
            "frames": frames_json,
            "totals": {"frames": r.frames.len(), "aligned": aligned, "rejected": rejected, "aligned_photometric": photometric, "exposures_estimated": estimated,
                       "coverage": r.coverage_fraction, "seconds": t_capture, "load_seconds": t_load,
                       "ms_per_frame": 1000.0 * t_capture / r.frames.len() as f64},
        });
        if let Some(e) = &errors {
            report["truth"] = json!({"median_abs_log2_error": e.median_log2, "median_abs_log2_error_256x128": e.median_log2_256, "sh9_irradiance_error_max": e.irradiance_max,
                "sh9_irradiance_error_rms": e.irradiance_rms, "energy_ratio": e.energy_ratio, "orientation_error_deg_before": e.orientation_before_deg,
                "orientation_error_deg_after": e.orientation_after_deg, "orientation_error_deg_max_after": e.orientation_max_deg,
                "exposure_error_max": e.exposure_error_max, "sh9_band_energy_ratio": e.band_energy_ratio,
                "highlight_ratio": e.highlights.map(|h| h.0), "highlight_pixels": e.highlights.map_or(0, |h| h.1)});
        }
        mobivis_io::atomic_write(rp, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    println!(
        "{} frames → {} ({}×{}), coverage {:.1} %, {aligned} aligned ({photometric} photometric, {rejected} alignments rejected), {estimated} exposures estimated, {:.2} s ({:.0} ms/frame)",
        r.frames.len(),
        out.display(),
        r.map.width(),
        r.map.height(),
        100.0 * r.coverage_fraction,
        t_capture,
        1000.0 * t_capture / r.frames.len() as f64
    );
    if let Some(e) = &errors {
        println!(
            "against the truth: median |log2 error| {:.3} ({:.3} at 256×128), SH9 irradiance error max {:.1} % (rms {:.1} %), energy ×{:.3}, SH band energy ×{:.3} ×{:.3} ×{:.3}{}{}{}",
            e.median_log2,
            e.median_log2_256,
            100.0 * e.irradiance_max,
            100.0 * e.irradiance_rms,
            e.energy_ratio,
            e.band_energy_ratio[0],
            e.band_energy_ratio[1],
            e.band_energy_ratio[2],
            e.highlights.map(|(h, n)| format!(", highlights (≥ 100× median, {n} px) ×{h:.3}")).unwrap_or_default(),
            match (e.orientation_before_deg, e.orientation_after_deg, e.orientation_max_deg) {
                (Some(b), Some(af), Some(mx)) => format!(", mean orientation error {b:.2}° → {af:.2}° (max {mx:.2}°)"),
                _ => String::new(),
            },
            e.exposure_error_max.map(|x| format!(", exposure error max {:.1} %", 100.0 * x)).unwrap_or_default()
        );
    }
    Ok(())
}
