//! `mobivis bench volume`: frame times of the ray caster, a table for people
//! and the bench JSON of DESIGN.md for machines.

use std::path::PathBuf;

use anyhow::Result;
use mobivis_data::{Camera, Orbit, RenderMode, Volume, synthetic};
use mobivis_gpu::Gpu;
use serde_json::json;

use mobivis_bake::raycast::Skip;
use mobivis_data::gpu_volume::{Compress, TexelFormat, VolumeAsset, VolumeCodec, VolumeRequest};
use mobivis_render::volume::{VolumeLayout, VolumePath, volume_caps};

use crate::errors::bad;
use crate::render::{GpuVolume, InputArgs, Renderer, VolumeGpuArgs, describe, load_input};
use crate::view::{Geometry, ViewArgs, orbit, prepare};

/// Options of `mobivis bench volume`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchVolumeArgs {
    /// Volume to render (default: the CT of the datasets — $MOBIVIS_DATA, else the nearest shared/data above — else a 256³ Shepp–Logan phantom).
    #[arg(long)]
    pub(crate) input: Option<PathBuf>,
    /// Timed frames [default: 50; --protocol vtk: 100].
    #[arg(long)]
    pub(crate) frames: Option<u32>,
    /// Untimed frames first [default: 5; --protocol vtk: 20].
    #[arg(long)]
    pub(crate) warmup: Option<u32>,
    /// A published benchmark's scene: `vtk` is VTK's TestGPURayCastMapperBenchmark — its 256³ wavelet
    /// (vtkRTAnalyticSource), the cool-to-warm transfer function `vtk-wavelet`, 900×900, 20 warm-up and 100 timed
    /// frames rotating 1° per frame, one sample per voxel — run with and without skipping (implies --compare-skip).
    /// --size, --frames, --warmup, --step and --preset still override it.
    #[arg(long, value_name = "vtk", conflicts_with_all = ["input", "compare_paths"])]
    pub(crate) protocol: Option<String>,
    /// Simulate a drag: this many interactive frames (2° of azimuth each, the elevation swinging ±10°) under the
    /// quality controller, then the still image refined until converged; runs `mobivis/interactive` and
    /// `mobivis/still`.
    #[arg(long, value_name = "FRAMES", conflicts_with_all = ["compare_paths", "compare_skip", "protocol"])]
    pub(crate) drag: Option<u32>,
    /// Frame-time target of interactive frames (--drag), milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 50.0)]
    pub(crate) target_ms: f64,
    /// Also time the transfer-function rebuild (the brick occupancy) of an N³ wavelet, e.g. 512: run
    /// `mobivis/tf-rebuild`.
    #[arg(long, value_name = "N")]
    pub(crate) tf_rebuild: Option<u32>,
    /// Write the CPU reference of the first timed frame here (PNG), e.g. to score a peer's image.
    #[arg(long, value_name = "FILE.png")]
    pub(crate) save_reference: Option<PathBuf>,
    /// Write the bench JSON here.
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
    /// Skip the PSNR of the first frame against the CPU reference.
    #[arg(long)]
    pub(crate) no_reference: bool,
    #[command(flatten)]
    pub(crate) gpu: VolumeGpuArgs,
    /// Sample every step: no empty-space skipping.
    #[arg(long)]
    pub(crate) no_skip: bool,
    /// Two runs, `mobivis/skip` and `mobivis/noskip`: frame times, and the samples the rays take at the first frame
    /// (counted by the CPU twin), with and without empty-space skipping, and the first frames' max difference
    /// (`max_diff_vs_noskip` on `mobivis/skip`: skipping must not change the image).
    #[arg(long, conflicts_with = "compare_paths")]
    pub(crate) compare_skip: bool,
    /// Measure every path the adapter has (3d, mosaic) × every texel format it samples there (uncompressed and each
    /// block format), each against the CPU reference and the uncompressed 3D path.
    #[arg(long)]
    pub(crate) compare_paths: bool,
    #[command(flatten)]
    pub(crate) view: ViewArgs,
}

fn default_input() -> Result<Option<PathBuf>> {
    let p = crate::errors::datasets()?.map(|r| r.join("volumes/cranium_ct.nhdr"));
    Ok(p.filter(|p| p.exists()))
}

/// The `q` quantile of `sorted` (nearest rank); NaN when empty.
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

impl BenchVolumeArgs {
    pub(crate) fn frames(&self) -> u32 {
        self.frames.unwrap_or(50)
    }

    pub(crate) fn warmup(&self) -> u32 {
        self.warmup.unwrap_or(5)
    }

    /// These options with `--protocol`'s scene filled in where not given.
    fn resolved(&self) -> Result<Self> {
        let mut r = self.clone();
        match self.protocol.as_deref().map(str::to_ascii_lowercase).as_deref() {
            None => {}
            Some("vtk") => {
                r.frames.get_or_insert(100);
                r.warmup.get_or_insert(20);
                r.view.size.get_or_insert_with(|| "900x900".into());
                r.view.step.get_or_insert(1.0);
                if r.view.tf.is_none() && r.view.tf_value.is_none() {
                    r.view.preset.get_or_insert_with(|| "vtk-wavelet".into());
                }
                if r.view.view.is_none() {
                    r.view.camera.get_or_insert_with(|| "0,0".into());
                }
                r.compare_skip = true;
            }
            Some(p) => return Err(bad(format!("--protocol '{p}': the one protocol is 'vtk'"))),
        }
        Ok(r)
    }
}

pub(crate) fn run(a: &BenchVolumeArgs) -> Result<()> {
    let a = &a.resolved()?;
    if a.frames() == 0 || a.frames() > 100_000 || a.warmup() > 100_000 {
        return Err(bad("--frames must be between 1 and 100000, --warmup at most 100000"));
    }
    if !(a.target_ms.is_finite() && (1.0..=60_000.0).contains(&a.target_ms)) {
        return Err(bad(format!("--target-ms {}: expected 1 to 60000 ms", a.target_ms)));
    }
    if a.drag.is_some_and(|n| n == 0 || n > 100_000) {
        return Err(bad("--drag must be between 1 and 100000 frames"));
    }
    if a.tf_rebuild.is_some_and(|n| !(8..=1024).contains(&n)) {
        return Err(bad("--tf-rebuild N: N must be between 8 and 1024"));
    }
    let input = if a.protocol.is_some() {
        None
    } else {
        match &a.input {
            Some(p) => Some(p.clone()),
            None => default_input()?,
        }
    };
    let (name, vol, asset): (String, Volume, Option<VolumeAsset>) = match input {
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
            let (vol, asset) = load_input(&input)?;
            (p.display().to_string(), vol, asset)
        }
        None if a.protocol.is_some() => ("vtk-wavelet-256".into(), synthetic::wavelet(256), None),
        None => {
            println!("no --input and no CT in the datasets: using a 256³ Shepp–Logan phantom");
            ("shepp-logan-256".into(), synthetic::shepp_logan(256), None)
        }
    };
    if asset.is_some() && a.compare_paths {
        return Err(bad("--compare-paths plans the source volume every way: give the source, not a baked .mvol"));
    }
    println!("{}", describe(&name, &vol));
    // Check the view options before opening the GPU.
    prepare(&vol, Geometry::of(&vol), &a.view)?;
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let asked = a.gpu.request()?;
    if let Some(n) = a.drag {
        return crate::drag::run(&gpu, &name, &vol, asset.as_ref(), &asked, n, a);
    }
    let requests: Vec<(VolumeRequest, Renderer, bool)> = if a.compare_skip {
        vec![(asked, Renderer::Raycast, true), (asked, Renderer::Raycast, false)]
    } else if a.compare_paths {
        let vc = volume_caps(&gpu);
        let mut paths = vec![VolumePath::Mosaic];
        if gpu.tier().has_3d_textures() {
            paths.insert(0, VolumePath::Texture3d);
        }
        let mut v = vec![];
        for path in paths {
            let (ray, sk) = (Renderer::Raycast, !a.no_skip);
            v.push((VolumeRequest { path, compress: Compress::None, pack: false, ..asked }, ray, sk));
            if path == VolumePath::Mosaic {
                v.push((VolumeRequest { path, compress: Compress::None, pack: true, ..asked }, ray, sk));
            }
            for c in VolumeCodec::ALL {
                let ok = if path == VolumePath::Mosaic { vc.has(c) } else { vc.has_3d(c) };
                if ok {
                    v.push((VolumeRequest { path, compress: Compress::Codec(c), pack: false, ..asked }, ray, sk));
                }
            }
        }
        // The slice renderers, uncompressed (composite, MIP and MinIP only).
        if matches!(a.view.mode, RenderMode::Composite | RenderMode::Mip | RenderMode::MinIp) {
            let plain = VolumeRequest { compress: Compress::None, pack: false, ..asked };
            v.push((VolumeRequest { path: VolumePath::Mosaic, ..plain }, Renderer::Slices2d, false));
            v.push((VolumeRequest { path: VolumePath::Auto, ..plain }, Renderer::Slices3d, false));
        }
        v
    } else {
        vec![(asked, a.gpu.renderer()?, !a.no_skip)]
    };
    println!(
        "\n{:<26} {:>9} {:>9} {:>11} {:>12} {:>8} {:>9} {:>8} {:>8} {:>6}",
        "run", "ms p50", "ms p95", "GPU ms p50", "samples/fr", "PSNR dB", "vs 3d dB", "vs unc.", "GPU MB", "ratio"
    );
    let mut runs = Vec::new();
    // The first frame of the uncompressed 3D-texture path, and of each
    // path's uncompressed run: the references of the others.
    let mut first_3d: Option<Vec<u8>> = None;
    let mut first_plain: Option<Vec<u8>> = None;
    let mut reference = None;
    let mut footer = String::new();
    // --compare-skip: the first frames and median times of both runs.
    let mut skip_pair: Vec<(Option<Vec<u8>>, f64, f64)> = Vec::new();
    for (req, renderer, skip) in &requests {
        let m = measure(&gpu, &vol, asset.as_ref(), req, (*renderer, *skip), a, &mut reference)?;
        // Runs against their path's uncompressed full-precision run: block
        // formats and packed slices.
        let block = matches!(m.format, TexelFormat::Block(_) | TexelFormat::Rgba8Unorm);
        let psnr_to = |r: &Option<Vec<u8>>| match (r, &m.first) {
            (Some(r), Some(f)) => Some(mobivis_bake::metrics::psnr_rgb8(f, r)),
            _ => None,
        };
        let vs_3d = if m.layout == "3d" && !block { None } else { psnr_to(&first_3d) };
        let vs_plain = if block { psnr_to(&first_plain) } else { None };
        if !block && *renderer == Renderer::Raycast {
            first_plain = m.first.clone();
            if m.layout == "3d" {
                first_3d = m.first.clone();
            }
        }
        let db = |v: Option<f64>| v.map(|v| if v.is_finite() { format!("{v:.1}") } else { "inf".into() });
        let ratio = vol.byte_size() as f64 / m.gpu_bytes as f64;
        println!(
            "{:<26} {:>9.2} {:>9.2} {:>11} {:>12.3e} {:>8} {:>9} {:>8} {:>8.1} {:>6.2}",
            m.name,
            percentile(&m.wall, 0.5),
            percentile(&m.wall, 0.95),
            if m.gpu_ms.is_empty() { "–".to_string() } else { format!("{:.2}", percentile(&m.gpu_ms, 0.5)) },
            m.samples_per_frame,
            db(m.psnr).unwrap_or_else(|| "–".into()),
            db(vs_3d).unwrap_or_else(|| "–".into()),
            db(vs_plain).unwrap_or_else(|| "–".into()),
            m.gpu_bytes as f64 / 1e6,
            ratio
        );
        println!("  path: {}", m.choice);
        for n in &m.notes {
            println!("  note: {n}");
        }
        footer = m.footer.clone();
        if a.compare_skip {
            skip_pair.push((m.first.clone(), percentile(&m.wall, 0.5), m.samples_per_frame));
        }
        let finite = |v: Option<f64>| v.map(|v| if v.is_finite() { v } else { 99.0 });
        let mut run = m.json;
        run["psnr_vs_3d"] = json!(finite(vs_3d));
        run["psnr_vs_uncompressed"] = json!(finite(vs_plain));
        run["compression_ratio"] = json!(ratio);
        runs.push(run);
    }
    println!("{footer}, {} ({}, tier {})", caps.adapter, caps.backend, caps.tier);
    if let [(Some(with), ms_with, n_with), (Some(without), ms_without, n_without)] = &skip_pair[..] {
        // Skipping must not change the image: its first frame against the
        // one without, in the bench as in the tests.
        let m = mobivis_bake::metrics::max_diff_rgb8(with, without);
        println!(
            "skipping: max difference {m}/255 against no skipping, {:.2}× fewer samples, {:.2}× lower frame time",
            n_without / n_with.max(1.0),
            ms_without / ms_with
        );
        runs[0]["max_diff_vs_noskip"] = json!(m);
    }
    if let Some(n) = a.tf_rebuild {
        runs.push(tf_rebuild(n, &a.view)?);
    }
    if let (Some(path), Some(r)) = (&a.save_reference, &reference) {
        let (w, h) = prepare(&vol, Geometry::of(&vol), &a.view).map(|p| (p.settings.width, p.settings.height))?;
        mobivis_io::write_png(path, w, h, r)?;
        println!("wrote the CPU reference of the first timed frame to {}", path.display());
    }
    write_json(a, &caps, &name, runs)
}

/// Writes the bench JSON of DESIGN.md where `--json` asks.
pub(crate) fn write_json(
    a: &BenchVolumeArgs,
    caps: &mobivis_gpu::Capabilities,
    name: &str,
    runs: Vec<serde_json::Value>,
) -> Result<()> {
    match &a.json {
        Some(path) => write_bench_json(path, "volume", caps, name, runs),
        None => Ok(()),
    }
}

/// Writes the bench JSON every `mobivis bench` shares (DESIGN.md): the
/// bench, the adapter, the input and the runs.
pub(crate) fn write_bench_json(
    path: &std::path::Path,
    bench: &str,
    caps: &mobivis_gpu::Capabilities,
    input: &str,
    runs: Vec<serde_json::Value>,
) -> Result<()> {
    let doc = json!({
        "bench": bench,
        "adapter": {"name": caps.adapter, "backend": caps.backend, "tier": caps.tier.to_string()},
        "input": input,
        "runs": runs,
    });
    mobivis_io::atomic_write(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    println!("wrote {}", path.display());
    Ok(())
}

/// What one path's frames measured.
struct Measured {
    name: String,
    layout: &'static str,
    format: TexelFormat,
    wall: Vec<f64>,
    gpu_ms: Vec<f64>,
    samples_per_frame: f64,
    psnr: Option<f64>,
    first: Option<Vec<u8>>,
    gpu_bytes: u64,
    choice: String,
    notes: Vec<String>,
    footer: String,
    json: serde_json::Value,
}

/// Uploads `vol` along `path` and times the frames of `a` (1° of orbit per frame).
fn measure(
    gpu: &Gpu,
    vol: &Volume,
    asset: Option<&VolumeAsset>,
    req: &VolumeRequest,
    (renderer, skip): (Renderer, bool),
    a: &BenchVolumeArgs,
    reference: &mut Option<Vec<u8>>,
) -> Result<Measured> {
    let gv = GpuVolume::new(gpu, vol, req, renderer, asset)?;
    let geom = gv.geometry();
    let mut p = prepare(vol, geom, &a.view)?;
    let base = orbit(&a.view)?;
    let aspect = p.settings.width as f32 / p.settings.height as f32;
    let inputs = gv.inputs(gpu, vol, &p.settings, skip)?;
    let target = mobivis_gpu::OffscreenTarget::new(gpu, p.settings.width, p.settings.height, "bench frame")?;
    let mut wall = Vec::new();
    let mut gpu_ms = Vec::new();
    let mut samples = 0u64;
    let mut psnr = None;
    let mut first = None;
    let mut first_samples = None;
    let (warmup, frames) = (a.warmup(), a.frames());
    for i in 0..warmup + frames {
        // Timed frame k is k° around the superior axis (VTK's benchmarks
        // rotate 1° per frame); warm-up frames stay at the start.
        let o = Orbit { azimuth_deg: base.azimuth_deg + i.saturating_sub(warmup) as f32, ..base };
        if a.view.view.is_none() {
            p.settings.camera = Camera::orbit(vol.anatomical_axes(), geom.extent, o, a.view.ortho, aspect);
        }
        let stats = gv.frame(gpu, &inputs, &p.settings, &target)?;
        if i == warmup {
            let got = target.read(gpu)?;
            if a.compare_skip {
                // The samples the rays take at this frame, by the CPU twin.
                let occ = inputs.skip.as_ref().and(inputs.occupancy.as_deref());
                let sk = occ.map(|occupancy| Skip { grid: gv.grid(vol), occupancy });
                let range = gv.texture().range;
                first_samples = Some(mobivis_bake::raycast::render_skipping(vol, &p.settings, range, sk).1);
            }
            // The CPU reference of the full-resolution volume, once for every path.
            if !a.no_reference && gv.texture().notes.iter().all(|n| !n.starts_with("downsampled")) {
                let want = reference.get_or_insert_with(|| mobivis_bake::raycast::render(vol, &p.settings));
                psnr = Some(mobivis_bake::metrics::psnr_rgb8(&got, want));
            }
            first = Some(got);
        }
        if i >= warmup {
            wall.push(stats.wall_ms);
            if let Some(g) = stats.gpu_ms() {
                gpu_ms.push(g);
            }
            samples += stats.samples.unwrap_or(0);
        }
    }
    wall.sort_by(f64::total_cmp);
    gpu_ms.sort_by(f64::total_cmp);
    // Frame stats count samples without skipping; with --compare-skip the
    // CPU twin's count of the first frame stands for every frame.
    let spf = first_samples.map_or(samples as f64 / frames as f64, |n| n as f64);
    let s = &p.settings;
    let layout = match (renderer, gv.texture().layout) {
        (Renderer::Slices2d, _) => "slices2d",
        (Renderer::Slices3d, _) => "slices3d",
        (_, VolumeLayout::Texture3d) => "3d",
        (_, VolumeLayout::Mosaic(_)) => "mosaic",
    };
    // With --compare-paths, `mobivis/PATH/FORMAT`; alone, `mobivis/PATH`.
    let name = if a.compare_paths {
        format!("mobivis/{layout}/{}", gv.texture().texel_format.name())
    } else if a.compare_skip {
        format!("mobivis/{}", if skip { "skip" } else { "noskip" })
    } else {
        format!("mobivis/{layout}")
    };
    let footer = format!(
        "{}×{} {}, step {:.3} voxels ({:.4} mm), {} frames after {} warm-up",
        s.width,
        s.height,
        s.mode.name(),
        s.step_voxels,
        s.step,
        frames,
        warmup
    );
    let json = json!({
        "name": name,
        "ms_p50": percentile(&wall, 0.5),
        "ms_p95": percentile(&wall, 0.95),
        "gpu_ms_p50": (!gpu_ms.is_empty()).then(|| percentile(&gpu_ms, 0.5)),
        "gpu_ms_p95": (!gpu_ms.is_empty()).then(|| percentile(&gpu_ms, 0.95)),
        "frames": frames,
        "samples_per_frame": spf,
        "samples_upper_bound": samples as f64 / frames as f64,
        "skip": inputs.skip.is_some(),
        "skip_note": inputs.skip_note,
        "occupancy_ms": inputs.occupancy_ms,
        "psnr_vs_reference": psnr.map(|v| if v.is_finite() { v } else { 99.0 }),
        "width": s.width,
        "height": s.height,
        "mode": s.mode.name(),
        "step_voxels": s.step_voxels,
        "step_mm": s.step,
        "texture_format": format!("{:?}", gv.texture().encoding.format),
        "gpu_bytes": gv.gpu_bytes(),
        "path": gv.choice,
    });
    Ok(Measured {
        name,
        layout,
        format: gv.texture().texel_format,
        wall,
        gpu_ms,
        samples_per_frame: spf,
        psnr,
        first,
        gpu_bytes: gv.gpu_bytes(),
        choice: gv.choice.clone(),
        notes: gv.texture().notes.iter().cloned().chain(inputs.skip_note.clone()).collect(),
        footer,
        json,
    })
}

/// Times the transfer-function rebuild of an `n³` wavelet: the occupancy of
/// its brick grid for a sequence of edited opacity ramps (the work a drag of
/// a transfer-function point costs before the next frame), on the CPU.
fn tf_rebuild(n: u32, view: &ViewArgs) -> Result<serde_json::Value> {
    use mobivis_data::bricks::{BRICK, BrickGrid};
    let t = std::time::Instant::now();
    let vol = synthetic::wavelet(n);
    let made_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = std::time::Instant::now();
    let grid = BrickGrid::build(&vol, BRICK);
    let grid_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut p = prepare(&vol, Geometry::of(&vol), &ViewArgs { size: Some("64x64".into()), ..view.clone() })?;
    let range = vol.range();
    let mut times = Vec::new();
    let mut occupied = 0usize;
    for k in 0..40u32 {
        // Drag the ramp's start across the range, as an editor would.
        let lo = range.0 + (range.1 - range.0) * (0.1 + 0.02 * k as f32);
        p.settings.tf = mobivis_data::TransferFunction::window_ramp(lo, range.1);
        let t = std::time::Instant::now();
        let occ = grid.occupancy(&p.settings, range, 0.0);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        occupied = occ.map_or(0, |o| o.iter().filter(|&&b| b != 0).count());
    }
    times.sort_by(f64::total_cmp);
    let bricks = grid.dims.iter().map(|&d| d as usize).product::<usize>();
    println!(
        "\ntf rebuild, {n}³ wavelet ({bricks} bricks of {BRICK}³): occupancy p50 {:.2} ms, p95 {:.2} ms \
         (grid built once in {grid_ms:.0} ms, volume made in {made_ms:.0} ms; {occupied} bricks occupied at the last edit)",
        percentile(&times, 0.5),
        percentile(&times, 0.95)
    );
    Ok(json!({
        "name": "mobivis/tf-rebuild",
        "ms_p50": percentile(&times, 0.5),
        "ms_p95": percentile(&times, 0.95),
        "edits": times.len(),
        "volume": format!("wavelet {n}³"),
        "bricks": bricks,
        "brick": BRICK,
        "grid_build_ms": grid_ms,
        "where": "cpu",
    }))
}
