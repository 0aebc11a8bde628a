//! `mobivis render ao` and `mobivis bench ao`: screen-space ambient
//! occlusion of a mesh, every algorithm and optimization as a switch, judged
//! against ray-traced AO of the same view.

use std::path::PathBuf;

use anyhow::Result;
use mobivis_bake::ao::{AccessError, access_error, ray_traced_ao};
use mobivis_data::mesh::Scene;
use mobivis_gpu::{Gpu, OffscreenTarget};
use mobivis_render::ao::{
    AoAlgorithm, AoBlur, AoDepth, AoKernel, AoKernels, AoNormals, AoRenderer, AoResolution, AoSettings, Reconstruction,
};
use mobivis_render::scene::{SceneRenderer, SceneView};

use crate::bench::percentile;
use crate::errors::bad;
use crate::scene::{load_model_file, parse_camera};
use crate::view::parse_size;

/// The model and the view, shared by `render ao` and `bench ao`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct AoModelArgs {
    /// The model: glTF (.gltf/.glb), OBJ, PLY (.ply, .ply.gz), OFF, Bézier patches (.bez), builtin:spheres, or
    /// builtin:corner (three planes meeting: the closed-form scene of AO).
    pub(crate) model: String,
    /// Camera: azimuth and elevation in degrees, and distance as a multiple of the distance that fits the model.
    #[arg(long, value_name = "AZ,EL[,DIST]", default_value = "35,25,1.1")]
    pub(crate) camera: String,
    /// AO radius in world units (default: 5 % of the model's bounding-box diagonal).
    #[arg(long)]
    pub(crate) radius: Option<f32>,
    /// Rays per pixel of the ray-traced reference (cosine-weighted, same radius).
    #[arg(long, default_value_t = 256)]
    pub(crate) rays: u32,
    /// Quads per side of each Bézier patch (.bez models).
    #[arg(long, default_value_t = 16)]
    pub(crate) subdivisions: u32,
    /// The model's up axis: y, z, or auto (z for Bézier patch files).
    #[arg(long, default_value = "auto")]
    pub(crate) up: String,
}

/// The AO switches of `render ao`; each overrides the preset.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct AoSwitches {
    /// Algorithm: crytek, alchemy, hbao, sc2 or gtao.
    #[arg(long, default_value = "gtao")]
    pub(crate) algo: String,
    /// Starting point of the switches below: naive, optimized or progressive.
    #[arg(long, default_value = "optimized")]
    pub(crate) preset: String,
    /// Depth taps per pixel and frame, 4–32.
    #[arg(long)]
    pub(crate) samples: Option<u32>,
    /// Sample placement: poisson (precomputed, rotated per pixel), random (noise) or fixed (banding).
    #[arg(long)]
    pub(crate) kernel: Option<String>,
    /// Resolution of the AO pass: full, half or quarter (depth-aware upsampling).
    #[arg(long)]
    pub(crate) res: Option<String>,
    /// Filter: none, box, bilateral (full 2D) or bilateral-sep (separable).
    #[arg(long)]
    pub(crate) blur: Option<String>,
    /// Filter radius in AO texels, 1–8.
    #[arg(long)]
    pub(crate) blur_radius: Option<u32>,
    /// Progressive AO: accumulate this many frames of a rotating kernel (the camera stays still here).
    #[arg(long, value_name = "FRAMES")]
    pub(crate) progressive: Option<u32>,
    /// Depth input: r32f, r16f (linear depth), d32 (the depth buffer) or position (stored view positions).
    #[arg(long)]
    pub(crate) depth: Option<String>,
    /// Normal input: rgb (RGBA8), oct (RG8 octahedral) or rgb16f (RGBA16F, as the fat G-buffer).
    #[arg(long)]
    pub(crate) normals: Option<String>,
    /// Position reconstruction: similar (similar triangles) or inverse (inverse projection).
    #[arg(long)]
    pub(crate) reconstruct: Option<String>,
}

/// Options of `mobivis render ao`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct RenderAoArgs {
    #[command(flatten)]
    pub(crate) model: AoModelArgs,
    #[command(flatten)]
    pub(crate) ao: AoSwitches,
    /// Write the ray-traced reference AO instead (CPU, no GPU needed).
    #[arg(long)]
    pub(crate) reference: bool,
    /// Also compute the reference and print the error against it.
    #[arg(long)]
    pub(crate) compare: bool,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    pub(crate) size: String,
    /// Output PNG (grey: the ambient access, white = open).
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
}

fn parse<T: std::str::FromStr<Err = String>>(flag: &str, v: &str) -> Result<T> {
    v.parse().map_err(|e: String| bad(format!("{flag}: {e}")))
}

impl AoSwitches {
    /// The settings these switches select, for an AO radius.
    pub(crate) fn settings(&self, radius: f32) -> Result<AoSettings> {
        let algo: AoAlgorithm = parse("--algo", &self.algo)?;
        let mut s = match self.preset.as_str() {
            "naive" => AoSettings::naive(algo, radius),
            "optimized" => AoSettings::optimized(algo, radius),
            "progressive" => AoSettings::progressive(algo, radius, PROGRESSIVE_FRAMES),
            other => return Err(bad(format!("--preset '{other}': use naive, optimized or progressive"))),
        };
        if let Some(n) = self.samples {
            s.samples = n;
        }
        if let Some(k) = &self.kernel {
            s.kernel = parse::<AoKernel>("--kernel", k)?;
        }
        if let Some(r) = &self.res {
            s = s.at_resolution(parse::<AoResolution>("--res", r)?);
        }
        if let Some(b) = &self.blur {
            s.blur = parse::<AoBlur>("--blur", b)?;
        }
        if let Some(r) = self.blur_radius {
            s.blur_radius = r;
        }
        if let Some(p) = self.progressive {
            s.progressive = p;
        }
        if let Some(d) = &self.depth {
            s.depth = parse::<AoDepth>("--depth", d)?;
        }
        if let Some(n) = &self.normals {
            s.normals = parse::<AoNormals>("--normals", n)?;
        }
        if let Some(r) = &self.reconstruct {
            s.reconstruction = parse::<Reconstruction>("--reconstruct", r)?;
        }
        s.validate().map_err(bad)?;
        Ok(s)
    }
}

/// Frames the `progressive` preset accumulates.
pub(crate) const PROGRESSIVE_FRAMES: u32 = 8;

/// The precomputed kernel data of `s` (`mobivis_bake::ao`).
pub(crate) fn kernels_for(s: &AoSettings) -> AoKernels {
    mobivis_bake::ao::kernel(s.kernel, s.kernel_points())
}

/// The loaded model, its view and the AO radius.
pub(crate) struct AoScene {
    pub(crate) scene: Scene,
    pub(crate) view: SceneView,
    pub(crate) radius: f32,
}

pub(crate) fn load(a: &AoModelArgs) -> Result<AoScene> {
    if !(16..=65536).contains(&a.rays) {
        return Err(bad(format!("--rays {}: expected 16 to 65536", a.rays)));
    }
    let (az, el, dist) = parse_camera(&a.camera)?;
    let scene = load_model_file(&a.model, a.subdivisions, &a.up)?;
    let bounds = scene.bounds();
    let radius = a.radius.unwrap_or(0.05 * bounds.size().length());
    if !(radius.is_finite() && radius > 0.0) {
        return Err(bad(format!("--radius {radius}: expected a positive number")));
    }
    Ok(AoScene { view: SceneView::orbit(&bounds, az, el, dist), scene, radius })
}

/// The ray-traced reference of the view (CPU, all cores).
pub(crate) fn reference(s: &AoScene, w: u32, h: u32, rays: u32) -> Vec<Option<f32>> {
    let bvh = mobivis_bake::lightmap::scene_bvh(&s.scene);
    let vp = s.view.projection(w as f32 / h as f32) * s.view.view_matrix();
    ray_traced_ao(&bvh, s.view.eye, vp, w, h, s.radius, rays)
}

/// Grey RGBA8 pixels of access values.
pub(crate) fn grey(values: impl Iterator<Item = f32>) -> Vec<u8> {
    values
        .flat_map(|a| {
            let g = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
            [g, g, g, 255]
        })
        .collect()
}

/// Renders `frames` frames (the progressive accumulation of a still
/// camera) and returns the last image's access values and RGBA8 pixels.
pub(crate) fn render_frames(
    gpu: &Gpu,
    scene: &SceneRenderer,
    ao: &AoRenderer,
    view: &SceneView,
    target: &OffscreenTarget,
    frames: u32,
) -> Result<(Vec<f32>, Vec<u8>)> {
    ao.reset();
    for _ in 0..frames.max(1) {
        ao.render_into(gpu, scene, view, target)?;
    }
    let px = target.read(gpu)?;
    Ok((px.chunks_exact(4).map(|p| p[0] as f32 / 255.0).collect(), px))
}

fn check_png(p: &std::path::Path) -> Result<()> {
    if p.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", p.display())));
    }
    Ok(())
}

pub(crate) fn run_render(a: &RenderAoArgs) -> Result<()> {
    check_png(&a.output)?;
    let (w, h) = parse_size(&a.size)?;
    let s = load(&a.model)?;
    let settings = a.ao.settings(s.radius)?;
    if a.reference {
        let t = std::time::Instant::now();
        let r = reference(&s, w, h, a.model.rays);
        mobivis_io::write_png(&a.output, w, h, &grey(r.iter().map(|v| v.unwrap_or(1.0))))?;
        println!(
            "wrote {} ({w}×{h}, ray-traced AO, {} rays per pixel, radius {}, {:.2} s)",
            a.output.display(),
            a.model.rays,
            s.radius,
            t.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let renderer = SceneRenderer::new(&gpu, &s.scene, None)?;
    let ao = AoRenderer::new(&gpu, &renderer, &settings, &kernels_for(&settings))?;
    for n in ao.notes() {
        println!("note: {n}");
    }
    let target = OffscreenTarget::new(&gpu, w, h, "ao frame")?;
    let t = std::time::Instant::now();
    let (values, px) = render_frames(&gpu, &renderer, &ao, &s.view, &target, settings.progressive)?;
    let secs = t.elapsed().as_secs_f64();
    mobivis_io::write_png(&a.output, w, h, &px)?;
    println!(
        "wrote {} ({w}×{h}, {} on {} ({}, tier {}); passes: input, {}; {:.1} ms)",
        a.output.display(),
        ao.settings(),
        caps.adapter,
        caps.backend,
        caps.tier,
        ao.passes().join(", "),
        secs * 1e3
    );
    if a.compare {
        let e = access_error(&values, &reference(&s, w, h, a.model.rays));
        println!(
            "against ray-traced AO ({} rays): PSNR {:.2} dB, MSE {:.5}, MAE {:.4} over {} pixels",
            a.model.rays, e.psnr, e.mse, e.mae, e.pixels
        );
    }
    Ok(())
}

/// Options of `mobivis bench ao`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchAoArgs {
    #[command(flatten)]
    pub(crate) model: AoModelArgs,
    /// Frame size WxH (the reference is traced at this size too).
    #[arg(long, default_value = "640x360")]
    pub(crate) size: String,
    /// Timed frames per run.
    #[arg(long, default_value_t = 10)]
    pub(crate) frames: u32,
    /// Untimed frames first.
    #[arg(long, default_value_t = 2)]
    pub(crate) warmup: u32,
    /// Algorithms, comma-separated (default: all five).
    #[arg(long, default_value = "crytek,alchemy,hbao,sc2,gtao")]
    pub(crate) algos: String,
    /// Frames the progressive runs accumulate.
    #[arg(long, default_value_t = PROGRESSIVE_FRAMES)]
    pub(crate) progressive: u32,
    /// Samples per pixel and frame of the optimized and progressive runs (default: their presets').
    #[arg(long)]
    pub(crate) samples: Option<u32>,
    /// Resolution of the optimized and progressive runs: full, half or quarter (default: their presets').
    #[arg(long)]
    pub(crate) res: Option<String>,
    /// A coverage sweep: for each percentage (of the frame's pixels the model covers, e.g. 5,20,60) the camera's
    /// distance that gives it (same azimuth and elevation), and every run there, named `ALGO/VARIANT@N%`.
    #[arg(long, value_name = "PCT,...")]
    pub(crate) coverage: Option<String>,
    /// The bench JSON: to this file, or to stdout when no file is given.
    #[arg(long, value_name = "OUT.json", num_args = 0..=1)]
    pub(crate) json: Option<Option<PathBuf>>,
}

struct Measured {
    ms: Vec<f64>,
    input_ms: Vec<f64>,
    error: AccessError,
    values: Vec<f32>,
}

/// The camera distance (a multiple of the one that fits the model, as
/// `--camera`'s DIST) at which the model covers the fraction `want` of a
/// `w × h` frame from azimuth `az` and elevation `el` — bisection on the
/// GPU's coverage count, which falls as the camera backs off — and the
/// coverage reached there.
#[allow(clippy::too_many_arguments)]
fn distance_for_coverage(
    gpu: &Gpu,
    renderer: &SceneRenderer,
    bounds: &mobivis_data::mesh::Aabb,
    az: f32,
    el: f32,
    want: f64,
    w: u32,
    h: u32,
) -> Result<(f32, f64)> {
    let cov = |d: f32| -> Result<f64> {
        let c = renderer.coverage(gpu, &SceneView::orbit(bounds, az, el, d), w, h)?;
        Ok(c.covered as f64 / c.pixels().max(1) as f64)
    };
    let (mut lo, mut hi) = (0.2f32, 50.0f32);
    for _ in 0..20 {
        let mid = (lo * hi).sqrt();
        if cov(mid)? > want { lo = mid } else { hi = mid }
    }
    let d = (lo * hi).sqrt();
    Ok((d, cov(d)?))
}

/// What the runs of one view share.
struct ViewRuns<'a, F: Fn(String)> {
    a: &'a BenchAoArgs,
    algos: &'a [AoAlgorithm],
    res: Option<AoResolution>,
    radius: f32,
    suffix: &'a str,
    coverage: f64,
    say: &'a F,
}

/// The runs' JSON, the filters' comparisons, and the smallest speed-ups of
/// the optimized and progressive forms over the naive one.
type ViewResult = (Vec<serde_json::Value>, Vec<serde_json::Value>, (f64, f64));

/// Every algorithm's naive, optimized and progressive runs at one view:
/// their JSON, the filters' comparisons, and the smallest speed-ups of the
/// optimized and progressive forms over the naive one.
fn bench_view<F: Fn(String)>(bench: &BenchFrame<'_>, c: &ViewRuns<'_, F>) -> Result<ViewResult> {
    let (a, say, gpu, renderer, target, reference) =
        (c.a, c.say, bench.gpu, bench.renderer, bench.target, bench.reference);
    let (res, suffix) = (c.res, c.suffix);
    let mut runs = Vec::new();
    let mut filters = Vec::new();
    let mut worst = (f64::INFINITY, f64::INFINITY);
    say(format!(
        "{:<24} {:>9} {:>9} {:>10} {:>9} {:>9} {:>9} {:>9}",
        "run", "AO ms p50", "AO ms p95", "input ms", "speed-up", "faster %", "PSNR dB", "MSE"
    ));
    for &algo in c.algos {
        let tune = |mut x: AoSettings| -> Result<AoSettings> {
            if let Some(n) = a.samples {
                x.samples = n;
            }
            if let Some(r) = res {
                x = x.at_resolution(r);
            }
            x.validate().map_err(bad)?;
            Ok(x)
        };
        let variants = [
            ("naive", AoSettings::naive(algo, c.radius)),
            ("optimized", tune(AoSettings::optimized(algo, c.radius))?),
            ("progressive", tune(AoSettings::progressive(algo, c.radius, a.progressive))?),
        ];
        let mut naive_ms = None;
        for (variant, settings) in variants {
            let name = format!("{algo}/{variant}{suffix}");
            let ao = AoRenderer::new(gpu, renderer, &settings, &kernels_for(&settings))?;
            // Progressive runs accumulate over the warm-up and timed frames
            // (at least the accumulation length), the camera still.
            let warmup = if settings.progressive > 1 { a.warmup.max(settings.progressive) } else { a.warmup };
            let m = measure(bench, &ao, warmup, a.frames)?;
            let p50 = percentile(&m.ms, 0.5);
            let base = *naive_ms.get_or_insert(p50);
            match variant {
                "optimized" => worst.0 = worst.0.min(base / p50),
                "progressive" => worst.1 = worst.1.min(base / p50),
                _ => {}
            }
            say(format!(
                "{name:<24} {:>9.2} {:>9.2} {:>10.2} {:>8.2}× {:>9.1} {:>9.2} {:>9.5}",
                p50,
                percentile(&m.ms, 0.95),
                percentile(&m.input_ms, 0.5),
                base / p50,
                100.0 * (1.0 - p50 / base),
                m.error.psnr,
                m.error.mse
            ));
            for n in ao.notes() {
                say(format!("  note: {n}"));
            }
            let st = ao.settings();
            runs.push(serde_json::json!({
                "name": name, "ms_p50": p50, "ms_p95": percentile(&m.ms, 0.95),
                "input_ms_p50": percentile(&m.input_ms, 0.5),
                "frame_ms_p50": p50 + percentile(&m.input_ms, 0.5),
                "frames": a.frames, "warmup": warmup,
                "psnr_vs_reference": m.error.psnr, "mse_vs_reference": m.error.mse, "mae_vs_reference": m.error.mae,
                "speedup_vs_naive": base / p50, "faster_pct": 100.0 * (1.0 - p50 / base),
                "coverage": c.coverage, "eye": bench.view.eye.to_array(),
                "samples_per_pixel": st.samples, "passes": ao.passes(), "notes": ao.notes(),
                "settings": {
                    "algo": st.algorithm.name(), "samples": st.samples, "kernel": st.kernel.name(),
                    "res": st.resolution.name(), "blur": st.blur.name(), "blur_radius": st.blur_radius,
                    "progressive": st.progressive, "depth": st.depth.name(), "normals": st.normals.name(),
                    "reconstruct": st.reconstruction.name(), "radius": st.radius,
                },
            }));
            if variant == "optimized" {
                // The separable filter against the full 2D one, same input.
                let full = AoSettings { blur: AoBlur::Bilateral, ..*st };
                let fa = AoRenderer::new(gpu, renderer, &full, &kernels_for(&full))?;
                let (fv, _) = render_frames(gpu, renderer, &fa, bench.view, target, 1)?;
                let fr: Vec<Option<f32>> = fv.iter().zip(reference).map(|(v, r)| r.map(|_| *v)).collect();
                let sep = access_error(&m.values, &fr);
                let full_err = access_error(&fv, reference);
                filters.push(serde_json::json!({
                    "algo": algo.name(), "coverage": c.coverage, "separable_vs_full_psnr": sep.psnr,
                    "full_psnr_vs_reference": full_err.psnr, "separable_psnr_vs_reference": m.error.psnr,
                }));
                say(format!(
                    "  separable vs full bilateral: {:.1} dB apart; against the reference {:.2} dB (full {:.2} dB)",
                    sep.psnr, m.error.psnr, full_err.psnr
                ));
            }
        }
    }
    Ok((runs, filters, worst))
}

/// What every run of a bench shares.
struct BenchFrame<'a> {
    gpu: &'a Gpu,
    renderer: &'a SceneRenderer,
    view: &'a SceneView,
    target: &'a OffscreenTarget,
    reference: &'a [Option<f32>],
}

fn measure(b: &BenchFrame<'_>, ao: &AoRenderer, warmup: u32, frames: u32) -> Result<Measured> {
    ao.reset();
    let (mut ms, mut input_ms) = (Vec::new(), Vec::new());
    for i in 0..warmup + frames {
        let t = ao.render_into(b.gpu, b.renderer, b.view, b.target)?;
        if i >= warmup {
            ms.push(t.ao_ms);
            input_ms.push(t.input_ms);
        }
    }
    ms.sort_by(f64::total_cmp);
    input_ms.sort_by(f64::total_cmp);
    let values: Vec<f32> = b.target.read(b.gpu)?.chunks_exact(4).map(|p| p[0] as f32 / 255.0).collect();
    Ok(Measured { ms, input_ms, error: access_error(&values, b.reference), values })
}

pub(crate) fn run_bench(a: &BenchAoArgs) -> Result<()> {
    let (w, h) = parse_size(&a.size)?;
    if a.frames == 0 || a.frames > 10_000 || a.warmup > 1000 {
        return Err(bad("--frames must be 1 to 10000 and --warmup at most 1000"));
    }
    if !(2..=1024).contains(&a.progressive) {
        return Err(bad(format!("--progressive {}: expected 2 to 1024 frames", a.progressive)));
    }
    let algos: Vec<AoAlgorithm> =
        a.algos.split(',').map(|s| parse::<AoAlgorithm>("--algos", s)).collect::<Result<_>>()?;
    let res: Option<AoResolution> = a.res.as_deref().map(|r| parse("--res", r)).transpose()?;
    let targets: Vec<f64> = match &a.coverage {
        None => Vec::new(),
        Some(list) => list
            .split(',')
            .map(|t| match t.trim().trim_end_matches('%').parse::<f64>() {
                Ok(v) if v > 0.0 && v < 100.0 => Ok(v),
                _ => Err(bad(format!("--coverage {list}: expected percentages between 0 and 100, e.g. 5,20,60"))),
            })
            .collect::<Result<_>>()?,
    };
    let mut s = load(&a.model)?;
    let quiet = matches!(a.json, Some(None));
    let say = |m: String| {
        if quiet { eprintln!("{m}") } else { println!("{m}") }
    };
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let renderer = SceneRenderer::new(&gpu, &s.scene, None)?;
    let target = OffscreenTarget::new(&gpu, w, h, "bench ao frame")?;
    // The views: the one asked for, or one per coverage of the sweep.
    let mut views: Vec<(String, SceneView)> = Vec::new();
    if targets.is_empty() {
        views.push((String::new(), s.view));
    } else {
        let (az, el, _) = parse_camera(&a.model.camera)?;
        let bounds = s.scene.bounds();
        for &t in &targets {
            let (d, got) = distance_for_coverage(&gpu, &renderer, &bounds, az, el, t / 100.0, w, h)?;
            say(format!("coverage {t}%: distance {d:.3} covers {:.1} % of the frame", 100.0 * got));
            views.push((format!("@{t}%"), SceneView::orbit(&bounds, az, el, d)));
        }
    }
    let mut runs = Vec::new();
    let mut filters = Vec::new();
    let mut summary = Vec::new();
    for (suffix, view) in views {
        s.view = view;
        let t = std::time::Instant::now();
        let reference = reference(&s, w, h, a.model.rays);
        let reference_s = t.elapsed().as_secs_f64();
        let covered = reference.iter().flatten().count();
        let coverage = covered as f64 / (w as f64 * h as f64);
        say(format!(
            "\n{}{suffix}: {} triangles at {w}x{h} on {} ({}, tier {}); radius {:.4}; {:.1} % of the frame covered; reference: {} rays per pixel over {covered} pixels in {reference_s:.1} s",
            a.model.model,
            renderer.triangles,
            caps.adapter,
            caps.backend,
            caps.tier,
            s.radius,
            100.0 * coverage,
            a.model.rays
        ));
        let bench =
            BenchFrame { gpu: &gpu, renderer: &renderer, view: &s.view, target: &target, reference: &reference };
        let ctx = ViewRuns { a, algos: &algos, res, radius: s.radius, suffix: &suffix, coverage, say: &say };
        let (r, f, worst) = bench_view(&bench, &ctx)?;
        runs.extend(r);
        filters.extend(f);
        summary.push(format!(
            "{:.1} %: optimized / naive ≥ {:.2}×, progressive / naive ≥ {:.2}×",
            100.0 * coverage,
            worst.0,
            worst.1
        ));
    }
    if summary.len() > 1 {
        say("\nthe slowest algorithm's speed-up at each coverage:".into());
        for l in &summary {
            say(format!("  {l}"));
        }
    }
    let doc = serde_json::json!({
        "bench": "ao",
        "adapter": {"name": caps.adapter, "backend": caps.backend, "tier": caps.tier.to_string()},
        "model": a.model.model, "triangles": renderer.triangles, "width": w, "height": h, "radius": s.radius,
        "reference": {"rays_per_pixel": a.model.rays},
        "filters": filters,
        "runs": runs,
    });
    match &a.json {
        Some(Some(path)) => {
            mobivis_io::atomic_write(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
            println!("wrote {}", path.display());
        }
        Some(None) => println!("{}", serde_json::to_string_pretty(&doc)?),
        None => {}
    }
    Ok(())
}
