//! `mobivis bench volume`: frame times of the ray caster, a table for people
//! and the bench JSON of DESIGN.md for machines.

use std::path::PathBuf;

use anyhow::Result;
use mobivis_data::{Camera, Orbit, Volume, synthetic};
use mobivis_gpu::Gpu;
use serde_json::json;

use crate::errors::bad;
use crate::render::{GpuVolume, InputArgs, describe, load};
use crate::view::{Geometry, ViewArgs, orbit, prepare};

/// Options of `mobivis bench volume`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchVolumeArgs {
    /// Volume to render (default: the CT of $MOBIVIS_DATA, else a 256³ Shepp–Logan phantom).
    #[arg(long)]
    pub(crate) input: Option<PathBuf>,
    /// Timed frames.
    #[arg(long, default_value_t = 50)]
    pub(crate) frames: u32,
    /// Untimed frames first.
    #[arg(long, default_value_t = 5)]
    pub(crate) warmup: u32,
    /// Write the bench JSON here.
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
    /// Skip the PSNR of the first frame against the CPU reference.
    #[arg(long)]
    pub(crate) no_reference: bool,
    /// Texture layout on the GPU: auto, 3d or mosaic.
    #[arg(long, default_value = "auto")]
    pub(crate) path: String,
    #[command(flatten)]
    pub(crate) view: ViewArgs,
}

fn default_input() -> Option<PathBuf> {
    let root = std::env::var_os("MOBIVIS_DATA").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("../shared/data"));
    let p = root.join("volumes/cranium_ct.nhdr");
    p.exists().then_some(p)
}

/// The `q` quantile of `sorted` (nearest rank); NaN when empty.
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

pub(crate) fn run(a: &BenchVolumeArgs) -> Result<()> {
    if a.frames == 0 || a.frames > 100_000 {
        return Err(bad("--frames must be between 1 and 100000"));
    }
    let (name, vol): (String, Volume) = match a.input.clone().or_else(default_input) {
        Some(p) => {
            let input = InputArgs {
                input: p.clone(),
                raw_dims: None,
                raw_type: None,
                raw_spacing: None,
                raw_offset: 0,
                raw_big_endian: false,
                max_memory_mb: 4096,
            };
            (p.display().to_string(), load(&input)?)
        }
        None => {
            println!("no --input and no CT under $MOBIVIS_DATA: using a 256³ Shepp–Logan phantom");
            ("shepp-logan-256".into(), synthetic::shepp_logan(256))
        }
    };
    println!("{}", describe(&name, &vol));
    // Check the view options before opening the GPU.
    prepare(&vol, Geometry::of(&vol), &a.view)?;
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let gv = GpuVolume::new(&gpu, &vol, crate::render::parse_path(&a.path)?)?;
    println!("path: {}", gv.texture.choice);
    for n in &gv.texture.notes {
        println!("note: {n}");
    }
    let geom = gv.geometry();
    let mut p = prepare(&vol, geom, &a.view)?;
    let base = orbit(&a.view)?;
    let aspect = p.settings.width as f32 / p.settings.height as f32;
    let lut = gv.caster.lut_texture(&gpu, &gv.texture, &p.settings)?;
    let target = mobivis_gpu::OffscreenTarget::new(&gpu, p.settings.width, p.settings.height, "bench frame")?;
    let mut wall = Vec::new();
    let mut gpu_ms = Vec::new();
    let mut samples = 0u64;
    let mut psnr = None;
    for i in 0..a.warmup + a.frames {
        // Timed frame k is k° around the superior axis (VTK's benchmarks
        // rotate 1° per frame); warm-up frames stay at the start.
        let o = Orbit { azimuth_deg: base.azimuth_deg + i.saturating_sub(a.warmup) as f32, ..base };
        if a.view.view.is_none() {
            p.settings.camera = Camera::orbit(vol.anatomical_axes(), geom.extent, o, a.view.ortho, aspect);
        }
        let stats = mobivis_render::render_volume_frame(&gpu, &gv.caster, &gv.texture, &lut, &p.settings, &target)?;
        if i == a.warmup && !a.no_reference && gv.texture.notes.iter().all(|n| !n.starts_with("downsampled")) {
            let got = target.read(&gpu)?;
            let want = mobivis_bake::raycast::render(&vol, &p.settings);
            psnr = Some(mobivis_bake::metrics::psnr_rgb8(&got, &want));
        }
        if i >= a.warmup {
            wall.push(stats.wall_ms);
            if let Some(g) = stats.gpu_ms() {
                gpu_ms.push(g);
            }
            samples += stats.samples;
        }
    }
    wall.sort_by(f64::total_cmp);
    gpu_ms.sort_by(f64::total_cmp);
    let spf = samples as f64 / a.frames as f64;
    let s = &p.settings;
    let step_mm = s.step;
    println!(
        "\n{:<14} {:>9} {:>9} {:>11} {:>12} {:>10}",
        "run", "ms p50", "ms p95", "GPU ms p50", "samples/fr", "PSNR dB"
    );
    println!(
        "{:<14} {:>9.2} {:>9.2} {:>11} {:>12.3e} {:>10}",
        match gv.texture.layout {
            mobivis_render::volume::VolumeLayout::Texture3d => "mobivis/3d",
            mobivis_render::volume::VolumeLayout::Mosaic(_) => "mobivis/mosaic",
        },
        percentile(&wall, 0.5),
        percentile(&wall, 0.95),
        if gpu_ms.is_empty() { "–".to_string() } else { format!("{:.2}", percentile(&gpu_ms, 0.5)) },
        spf,
        psnr.map(|v| if v.is_finite() { format!("{v:.1}") } else { "inf".into() }).unwrap_or_else(|| "–".into())
    );
    println!(
        "{}×{} {}, step {:.3} voxels ({step_mm:.4} mm), {} frames after {} warm-up, {} ({}, tier {})",
        s.width,
        s.height,
        s.mode.name(),
        s.step_voxels,
        a.frames,
        a.warmup,
        caps.adapter,
        caps.backend,
        caps.tier
    );
    if let Some(path) = &a.json {
        let doc = json!({
            "bench": "volume",
            "adapter": {"name": caps.adapter, "backend": caps.backend, "tier": caps.tier.to_string()},
            "runs": [{
                "name": match gv.texture.layout {
                    mobivis_render::volume::VolumeLayout::Texture3d => "mobivis/3d",
                    mobivis_render::volume::VolumeLayout::Mosaic(_) => "mobivis/mosaic",
                },
                "ms_p50": percentile(&wall, 0.5),
                "ms_p95": percentile(&wall, 0.95),
                "gpu_ms_p50": (!gpu_ms.is_empty()).then(|| percentile(&gpu_ms, 0.5)),
                "gpu_ms_p95": (!gpu_ms.is_empty()).then(|| percentile(&gpu_ms, 0.95)),
                "frames": a.frames,
                "samples_per_frame": spf,
                "psnr_vs_reference": psnr.map(|v| if v.is_finite() { v } else { 99.0 }),
                "width": s.width,
                "height": s.height,
                "input": name,
                "mode": s.mode.name(),
                "step_voxels": s.step_voxels,
                "step_mm": step_mm,
                "texture_format": format!("{:?}", gv.texture.encoding.format),
                "gpu_bytes": gv.texture.gpu_bytes(),
            }]
        });
        mobivis_io::atomic_write(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
