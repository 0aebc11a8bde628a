//! Adaptive and progressive frames on the GPU: an interactive frame is the
//! bilinear upsampling of the reduced-resolution render (against the CPU
//! reference at that resolution, upsampled the same way); the converged
//! still image is the mean of the offset passes (against the CPU mean) and
//! matches the full-quality render at a quarter of the step (≥ 40 dB).

use mobivis_bake::metrics::psnr_rgb8;
use mobivis_bake::raycast::render;
use mobivis_data::quality::QualityController;
use mobivis_data::raycast::Sampling;
use mobivis_data::{RaycastSettings, RenderMode, TransferFunction, Volume, synthetic};
use mobivis_gpu::{Gpu, test_gpu};
use mobivis_render::volume::{ProgressiveRenderer, VolumePath};
use mobivis_render::{VolumeInputs, VolumeRaycaster, VolumeTexture};

#[path = "support/settings.rs"]
mod settings;
use settings::{orbit_camera, settings};

#[path = "support/data.rs"]
mod data;

/// Bilinear upsampling with clamp-to-edge at texel centres (what the
/// present pass's sampler does), RGBA8.
fn upsample(src: &[u8], sw: u32, sh: u32, w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((w * h * 4) as usize);
    let at = |x: i64, y: i64, c: usize| {
        let x = x.clamp(0, sw as i64 - 1) as usize;
        let y = y.clamp(0, sh as i64 - 1) as usize;
        src[(y * sw as usize + x) * 4 + c] as f32
    };
    for py in 0..h {
        for px in 0..w {
            let fx = (px as f32 + 0.5) / w as f32 * sw as f32 - 0.5;
            let fy = (py as f32 + 0.5) / h as f32 * sh as f32 - 0.5;
            let (x0, y0) = (fx.floor(), fy.floor());
            let (tx, ty) = (fx - x0, fy - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            for c in 0..3 {
                let top = at(x0, y0, c) * (1.0 - tx) + at(x0 + 1, y0, c) * tx;
                let bottom = at(x0, y0 + 1, c) * (1.0 - tx) + at(x0 + 1, y0 + 1, c) * tx;
                out.push((top * (1.0 - ty) + bottom * ty).round() as u8);
            }
            out.push(255);
        }
    }
    out
}

/// The mean of the CPU renders of every pass of `passes`.
fn cpu_mean(vol: &Volume, s: &RaycastSettings, passes: u32) -> Vec<u8> {
    let mut acc = vec![0f32; (s.width * s.height * 4) as usize];
    for pass in 0..passes {
        let img = render(vol, &RaycastSettings { sampling: Sampling { pass, passes }, ..s.clone() });
        for (a, &v) in acc.iter_mut().zip(&img) {
            *a += v as f32 / passes as f32;
        }
    }
    acc.iter().map(|v| v.round() as u8).collect()
}

/// The full-quality render: one pass at `1/passes` of the step.
fn fine(vol: &Volume, s: &RaycastSettings, passes: u32) -> Vec<u8> {
    let k = passes as f32;
    render(vol, &RaycastSettings { step: s.step / k, step_voxels: s.step_voxels / k, ..s.clone() })
}

fn check(gpu: &Gpu, c: &VolumeRaycaster, name: &str, vol: &Volume, s: &RaycastSettings) {
    for path in [VolumePath::Mosaic, VolumePath::Texture3d] {
        if path == VolumePath::Texture3d && !gpu.tier().has_3d_textures() {
            continue;
        }
        let tex = VolumeTexture::upload_path(gpu, vol, path).unwrap();
        let lut = c.lut_table(gpu, &tex, s).unwrap();
        let inputs = VolumeInputs { vol: &tex, lut: &lut, skip: None, backdrop: None, shadow: None };
        let mut pr = ProgressiveRenderer::new(gpu, s.width, s.height).unwrap();
        let mut q = QualityController::new(s.width, s.height, 1000.0);
        // No measurement yet: the first interactive frame is at half resolution.
        let plan = q.next_frame().unwrap();
        assert!(plan.interactive && plan.scale == 0.5, "{plan:?}");
        let f = pr.render(gpu, c, &inputs, s, &plan).unwrap();
        q.report(&plan, f.stats.wall_ms);
        let low = render(vol, &RaycastSettings { width: plan.width, height: plan.height, ..s.clone() });
        let want = upsample(&low, plan.width, plan.height, s.width, s.height);
        let got = pr.output.read(gpu).unwrap();
        let psnr = psnr_rgb8(&got, &want);
        assert!(psnr >= 35.0, "{name} {path:?}: interactive frame vs upsampled CPU {psnr:.1} dB");
        // Still: the passes, then nothing.
        let mut passes = 0;
        while let Some(plan) = q.next_frame() {
            let f = pr.render(gpu, c, &inputs, s, &plan).unwrap();
            q.report(&plan, f.stats.wall_ms);
            passes += 1;
            assert_eq!(f.converged, q.converged());
        }
        assert_eq!(passes, 4);
        let got = pr.output.read(gpu).unwrap();
        let mean = psnr_rgb8(&got, &cpu_mean(vol, s, 4));
        let full = psnr_rgb8(&got, &fine(vol, s, 4));
        let single = psnr_rgb8(&render(vol, s), &fine(vol, s, 4));
        eprintln!(
            "{name} {path:?}: converged vs CPU mean {mean:.1} dB, vs full quality (step/4) {full:.1} dB; \
             one pass vs full quality {single:.1} dB"
        );
        assert!(mean >= 40.0, "{name} {path:?}: converged image vs the CPU mean of the passes {mean:.1} dB");
        assert!(full >= 40.0, "{name} {path:?}: converged image vs the full-quality render {full:.1} dB");
    }
}

#[test]
fn interactive_frames_upsample_and_still_frames_converge() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(48);
    let cam = orbit_camera(&vol, 30.0, 15.0, 1.0, false);
    check(&gpu, &c, "shepp-logan", &vol, &settings(&vol, RenderMode::Composite, cam, 64, false));
}

#[test]
fn the_real_ct_converges_to_the_full_quality_render() {
    let Some(gpu) = test_gpu() else { return };
    let Some(dir) = data::data_dir("volumes") else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = mobivis_io::read_volume(&dir.join("volumes/cranium_ct.nhdr"), &Default::default()).unwrap();
    let cam = orbit_camera(&vol, 30.0, 15.0, 1.0, false);
    let mut s = settings(&vol, RenderMode::Composite, cam, 96, false);
    s.tf = TransferFunction::preset("ct-bone").unwrap();
    check(&gpu, &c, "ct ct-bone", &vol, &s);
}
