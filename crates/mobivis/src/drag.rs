//! `mobivis bench volume --drag N`: a scripted drag under the interaction
//! quality controller ([`mobivis_data::quality`]), then the still image
//! refined until converged — what a user feels when they grab the volume.

use anyhow::Result;
use mobivis_data::gpu_volume::{VolumeAsset, VolumeRequest};
use mobivis_data::{Orbit, RaycastSettings, Volume};
use mobivis_gpu::{Gpu, OffscreenTarget};
use mobivis_render::volume::{FrameInputs, LoadedVolume, VolumeShow};
use mobivis_render::{VolumeRaycaster, count_samples, render_volume_frame};
use serde_json::json;

use crate::bench::{BenchVolumeArgs, percentile, write_json};
use crate::errors::bad;
use crate::render::{Renderer, codecs};
use crate::view::orbit;

/// Degrees of azimuth per interactive frame of the drag.
const DRAG_DEG_PER_FRAME: f32 = 2.0;
/// Amplitude of the elevation's swing over the drag, degrees.
const DRAG_SWING_DEG: f32 = 10.0;

/// Runs the drag of `frames` interactive frames on `vol`; see the module
/// docs. The frames go through the library's [`VolumeShow`] — the one
/// orchestration of a view the server and the page use too.
pub(crate) fn run(
    gpu: &Gpu,
    name: &str,
    vol: &Volume,
    asset: Option<&VolumeAsset>,
    req: &VolumeRequest,
    frames: u32,
    a: &BenchVolumeArgs,
) -> Result<()> {
    if a.gpu.renderer()? != Renderer::Raycast {
        return Err(bad("--drag: adaptive and progressive frames need the ray caster (--path auto, 3d or mosaic)"));
    }
    let caster = VolumeRaycaster::new(gpu)?;
    let loaded = match asset {
        Some(asset) => LoadedVolume::from_asset(gpu, name, asset, vol.clone(), req, &codecs)?,
        None => LoadedVolume::upload(gpu, name, vol.clone(), req, &codecs)?,
    };
    let mut view = crate::view::view(vol, &a.view)?;
    view.target_ms = a.target_ms as f32;
    let base = orbit(&a.view)?;
    let skip = !a.no_skip;
    let mut show = VolumeShow::default();
    show.set_skipping(skip);
    show.apply(gpu, &caster, &loaded, &view)?;
    let p_settings = settings_of(&show)?;
    let (w, h) = (p_settings.width, p_settings.height);
    println!("path: {}", loaded.texture.choice);
    if let Some(n) = show.inputs().and_then(|i| i.skip_note.as_ref()) {
        println!("note: {n}");
    }
    // Warm-up: the converged still image at the start pose, as a viewer shows
    // it before the user grabs the volume (pipelines compile; the frames seed
    // the controller's cost per pixel).
    for _ in 0..a.warmup().max(1) {
        show.redo();
        while let Some(f) = show.render_next(gpu, &caster, &loaded)? {
            show.report(&f.plan, f.stats.wall_ms);
        }
    }
    // The drag: every frame the camera moved.
    let (mut ms, mut scales, mut samples) = (Vec::new(), Vec::new(), 0u64);
    for i in 0..frames {
        let phase = (i + 1) as f32 / frames as f32 * std::f32::consts::TAU;
        view.orbit = Some(Orbit {
            azimuth_deg: base.azimuth_deg + DRAG_DEG_PER_FRAME * (i + 1) as f32,
            elevation_deg: (base.elevation_deg + DRAG_SWING_DEG * phase.sin()).clamp(-89.0, 89.0),
            ..base
        });
        show.apply(gpu, &caster, &loaded, &view)?;
        let f = show.render_next(gpu, &caster, &loaded)?.ok_or_else(|| bad("a changed image has a frame"))?;
        show.report(&f.plan, f.stats.wall_ms);
        ms.push(f.stats.wall_ms);
        scales.push(f.plan.scale as f64);
        let at_plan = RaycastSettings { width: f.plan.width, height: f.plan.height, ..settings_of(&show)? };
        samples += count_samples(loaded.texture.extent, &at_plan);
    }
    let output =
        |show: &VolumeShow| show.output().ok_or_else(|| bad("no frame rendered")).and_then(|o| Ok(o.read(gpu)?));
    let last_interactive = output(&show)?;
    // Release: refinement passes until converged.
    let mut pass_ms = Vec::new();
    let mut converged = false;
    while let Some(f) = show.render_next(gpu, &caster, &loaded)? {
        show.report(&f.plan, f.stats.wall_ms);
        pass_ms.push(f.stats.wall_ms);
        converged = f.converged;
    }
    let still = output(&show)?;
    let p_settings = settings_of(&show)?;
    // Full quality: one full-resolution pass at step / passes (the lattice
    // the passes sample together), on the GPU; and the plain one-pass frame.
    let passes = mobivis_data::quality::MAX_PASSES as f32;
    let fine = RaycastSettings {
        step: p_settings.step / passes,
        step_voxels: p_settings.step_voxels / passes,
        ..p_settings.clone()
    };
    let one = |s: &RaycastSettings| -> Result<Vec<u8>> {
        let grid = skip.then_some(&loaded.grid);
        let inputs = FrameInputs::build(gpu, &caster, &loaded.texture, s, grid)?;
        let target = OffscreenTarget::new(gpu, s.width, s.height, "drag bench frame")?;
        render_volume_frame(gpu, &caster, &inputs.for_volume(&loaded.texture), s, &target)?;
        Ok(target.read(gpu)?)
    };
    let full = one(&fine)?;
    let one_pass = one(&p_settings)?;
    let psnr = |x: &[u8], y: &[u8]| {
        let v = mobivis_bake::metrics::psnr_rgb8(x, y);
        if v.is_finite() { v } else { 99.0 }
    };
    let reference = (!a.no_reference).then(|| mobivis_bake::raycast::render(vol, &p_settings));
    let over = ms.iter().filter(|&&m| m > a.target_ms).count();
    let total: f64 = pass_ms.iter().sum();
    let mut sorted_ms = ms.clone();
    sorted_ms.sort_by(f64::total_cmp);
    let mut sorted_scales = scales.clone();
    sorted_scales.sort_by(f64::total_cmp);
    let mut sorted_pass = pass_ms.clone();
    sorted_pass.sort_by(f64::total_cmp);
    let s = &p_settings;
    let inputs_skip = show.inputs().is_some_and(|i| i.skip.is_some());
    println!(
        "\n{w}×{h} {}, step {:.3} voxels, target {:.1} ms, drag of {frames} frames ({DRAG_DEG_PER_FRAME}° each, \
         elevation ±{DRAG_SWING_DEG}°), skipping {}",
        s.mode.name(),
        s.step_voxels,
        a.target_ms,
        if inputs_skip { "on" } else { "off" }
    );
    println!(
        "interactive: ms p50 {:.2}, p95 {:.2}, max {:.2}; {over} of {frames} frames over the target; \
         scale p50 {:.3} (min {:.3}, max {:.3}); last frame {:.1} dB vs full quality",
        percentile(&sorted_ms, 0.5),
        percentile(&sorted_ms, 0.95),
        sorted_ms.last().copied().unwrap_or(f64::NAN),
        percentile(&sorted_scales, 0.5),
        sorted_scales.first().copied().unwrap_or(f64::NAN),
        sorted_scales.last().copied().unwrap_or(f64::NAN),
        psnr(&last_interactive, &full)
    );
    println!(
        "still: {} passes, {:.1} ms to converge (p50 {:.2} ms per pass), converged {converged}; \
         {:.1} dB vs full quality (one pass: {:.1} dB){}",
        pass_ms.len(),
        total,
        percentile(&sorted_pass, 0.5),
        psnr(&still, &full),
        psnr(&one_pass, &full),
        reference.as_ref().map_or(String::new(), |r| format!(", {:.1} dB vs the CPU reference", psnr(&still, r)))
    );
    let interactive = json!({
        "name": "mobivis/interactive",
        "ms_p50": percentile(&sorted_ms, 0.5),
        "ms_p95": percentile(&sorted_ms, 0.95),
        "ms_max": sorted_ms.last(),
        "target_ms": a.target_ms,
        "frames": frames,
        "frames_over_target": over,
        "scale_p50": percentile(&sorted_scales, 0.5),
        "scale_min": sorted_scales.first(),
        "scale_max": sorted_scales.last(),
        "samples_per_frame": samples as f64 / frames as f64,
        "psnr_vs_full_quality": psnr(&last_interactive, &full),
        "skip": inputs_skip,
        "width": w,
        "height": h,
        "mode": s.mode.name(),
        "step_voxels": s.step_voxels,
        "path": loaded.texture.choice,
    });
    let still_run = json!({
        "name": "mobivis/still",
        "ms_p50": percentile(&sorted_pass, 0.5),
        "ms_p95": percentile(&sorted_pass, 0.95),
        "passes": pass_ms.len(),
        "converge_ms": total,
        "converged": converged,
        "psnr_vs_full_quality": psnr(&still, &full),
        "psnr_one_pass_vs_full_quality": psnr(&one_pass, &full),
        "psnr_vs_reference": reference.as_ref().map(|r| psnr(&still, r)),
        "full_quality": format!("one pass at step {:.4} voxels", fine.step_voxels),
        "width": w,
        "height": h,
        "mode": s.mode.name(),
        "step_voxels": s.step_voxels,
    });
    let caps = gpu.capabilities();
    println!("{} ({}, tier {}), input {name}", caps.adapter, caps.backend, caps.tier);
    write_json(a, caps, name, vec![interactive, still_run])
}

/// The settings of the view `show` holds.
fn settings_of(show: &VolumeShow) -> Result<RaycastSettings> {
    show.settings().cloned().ok_or_else(|| bad("no view applied"))
}
