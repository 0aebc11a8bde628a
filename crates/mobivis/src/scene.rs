//! `mobivis render scene` and `mobivis bench scene`: meshes lit by an
//! environment bake, along the forward path or the deferred path over a
//! G-buffer layout.

use std::path::{Path, PathBuf};

use anyhow::Result;
use glam::Vec3;
use mobivis_data::gbuffer::{GBufferLayout, NormalEncoding};
use mobivis_data::mesh::Scene;
use mobivis_gpu::Gpu;
use mobivis_render::scene::{DirectionalLight, SceneEnvironment, SceneRenderer, SceneView, ShadingPath, ToneMap};

use crate::bench::percentile;
use crate::errors::bad;
use crate::view::{parse_list, parse_size};

/// The model name that selects the built-in scene.
pub(crate) const BUILTIN_SPHERES: &str = "builtin:spheres";

/// The model name of the inside corner of three planes (the closed-form AO scene).
pub(crate) const BUILTIN_CORNER: &str = "builtin:corner";

/// What every scene command shares.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct SceneArgs {
    /// The model: glTF (.gltf/.glb), OBJ, PLY (.ply, .ply.gz), OFF, Bézier patches (.bez), builtin:spheres or builtin:corner.
    pub(crate) model: String,
    /// A folder written by `mobivis bake env` (default: the procedural sky, baked small on the fly).
    #[arg(long, value_name = "BAKED_ENV_DIR")]
    pub(crate) env: Option<PathBuf>,
    /// Camera: azimuth and elevation in degrees, and distance as a multiple of the distance that fits the model.
    #[arg(long, value_name = "AZ,EL[,DIST]", default_value = "35,25,1.1")]
    pub(crate) camera: String,
    /// Tone mapper merged into the shading pass: aces, neutral or none.
    #[arg(long, default_value = "aces")]
    pub(crate) tonemap: String,
    /// Exposure (linear scale before tone mapping).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) exposure: f32,
    /// No directional key light (image-based light only).
    #[arg(long)]
    pub(crate) no_sun: bool,
    /// Quads per side of each Bézier patch (.bez models).
    #[arg(long, default_value_t = 16)]
    pub(crate) subdivisions: u32,
    /// The model's up axis: y, z, or auto (z for Bézier patch files, whose teapot is Z-up; y otherwise, as glTF).
    #[arg(long, default_value = "auto")]
    pub(crate) up: String,
    /// Bake HDR lightmaps (sky light with occlusion and the key light with shadows, per UV1 texel; UV1 generated
    /// where a mesh has none), stored as rgbm or rgb9e5, and take their static diffuse light from them.
    #[arg(long, value_name = "FORMAT")]
    pub(crate) lightmaps: Option<String>,
    /// A point light at X,Y,Z (world units of the model) with intensity I (irradiance at distance 1, default 10)
    /// or colour R,G,B; repeatable (4 lights in all, the key light included).
    #[arg(long, value_name = "X,Y,Z[,I|,R,G,B]")]
    pub(crate) point_light: Vec<String>,
    /// Side of each baked lightmap.
    #[arg(long, default_value_t = 64)]
    pub(crate) lightmap_size: u32,
    /// Rays per lightmap texel.
    #[arg(long, default_value_t = 128)]
    pub(crate) lightmap_samples: u32,
}

/// Options of `mobivis render scene`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct RenderSceneArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// G-buffer layout of the deferred path: fat, specular160 or metallic128.
    #[arg(long, default_value = "metallic128")]
    pub(crate) layout: String,
    /// Normal storage in 8-bit targets: rgb or oct.
    #[arg(long, default_value = "oct")]
    pub(crate) normals: String,
    /// Render with the forward reference path instead of deferred shading.
    #[arg(long)]
    pub(crate) forward: bool,
    /// Image size WxH.
    #[arg(long, default_value = "800x600")]
    pub(crate) size: String,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
}

pub(crate) fn load_model(a: &SceneArgs) -> Result<Scene> {
    load_model_file(&a.model, a.subdivisions, &a.up)
}

/// Reads `model` (or the built-in scene): `subdivisions` quads per side of
/// Bézier patches, `up` = y, z or auto.
pub(crate) fn load_model_file(model: &str, subdivisions: u32, up: &str) -> Result<Scene> {
    if model == BUILTIN_SPHERES {
        return Ok(mobivis_data::synthetic::material_spheres());
    }
    if model == BUILTIN_CORNER {
        return Ok(mobivis_data::synthetic::inside_corner());
    }
    if !(1..=256).contains(&subdivisions) {
        return Err(bad(format!("--subdivisions {}: expected 1 to 256", subdivisions)));
    }
    if let Some(hint) = model_hint(model) {
        return Err(bad(hint));
    }
    let opts = mobivis_io::MeshOptions { teapot_subdivisions: subdivisions, ..Default::default() };
    let z_up = match up {
        "y" => Some(false),
        "z" => Some(true),
        "auto" => None,
        other => return Err(bad(format!("--up '{other}': use y, z or auto"))),
    };
    let scene = mobivis_io::read_mesh_y_up(Path::new(model), &opts, z_up)?;
    if scene.triangle_count() == 0 {
        return Err(bad(format!("{}: the model has no triangles", model)));
    }
    Ok(scene)
}

/// The environment of a bake folder: radiance SH9, the GGX cube and the DFG table.
pub(crate) fn load_environment(dir: &Path) -> Result<SceneEnvironment> {
    let bake = crate::env::BakeDir::open(dir)?;
    let ggx = crate::env::read_cube(&bake.required("ggx")?)?;
    let (w, h, dfg) = mobivis_io::read_ktx2_rg16f(&bake.required("ggx-dfg")?)?;
    if w != h {
        return Err(bad(format!("{}: the DFG table is {w}×{h}, not square", dir.display())));
    }
    Ok(SceneEnvironment { sh9: bake.sh9, ggx, dfg: (w, dfg) })
}

/// The procedural sky baked small on the CPU (64² GGX cube with 5 mips, 64² DFG table).
pub(crate) fn default_environment() -> SceneEnvironment {
    mobivis_remote::render::sky_environment()
}

pub(crate) fn parse_camera(s: &str) -> Result<(f32, f32, f32)> {
    let v = parse_list("--camera", s, 2, 3)?;
    let dist = v.get(2).copied().unwrap_or(1.1);
    if !(-90.0..=90.0).contains(&v[1]) || !(0.05..=100.0).contains(&dist) {
        return Err(bad(format!("--camera '{s}': elevation must be within ±90° and distance within 0.05…100")));
    }
    Ok((v[0], v[1], dist))
}

pub(crate) fn parse_path(layout: &str, normals: &str, forward: bool) -> Result<ShadingPath> {
    if forward {
        return Ok(ShadingPath::Forward);
    }
    let layout: GBufferLayout = layout.parse().map_err(|e: String| bad(format!("--layout: {e}")))?;
    let normals: NormalEncoding = normals.parse().map_err(|e: String| bad(format!("--normals: {e}")))?;
    Ok(ShadingPath::Deferred { layout, normals })
}

/// The key light: a warm sun from the upper right (off with `--no-sun`).
pub(crate) fn lights(a: &SceneArgs) -> Vec<DirectionalLight> {
    if a.no_sun {
        return Vec::new();
    }
    vec![DirectionalLight { direction: Vec3::new(0.5, 0.8, 0.3).normalize(), color: Vec3::new(2.0, 1.9, 1.7) }]
}

/// Everything a frame needs, prepared from the shared options.
pub(crate) struct Prepared {
    pub(crate) renderer: SceneRenderer,
    pub(crate) view: SceneView,
    pub(crate) lights: Vec<DirectionalLight>,
    pub(crate) points: Vec<mobivis_render::scene::PointLight>,
    pub(crate) tonemap: ToneMap,
}

impl Prepared {
    /// The frame description for the renderer.
    pub(crate) fn frame(&self, exposure: f32) -> mobivis_render::scene::SceneFrame<'_> {
        mobivis_render::scene::SceneFrame {
            view: self.view,
            lights: &self.lights,
            points: &self.points,
            tonemap: self.tonemap,
            exposure,
        }
    }
}

pub(crate) fn prepare(gpu: &Gpu, a: &SceneArgs, scene: &Scene) -> Result<Prepared> {
    let tonemap: ToneMap = a.tonemap.parse().map_err(|e: String| bad(format!("--tonemap: {e}")))?;
    if !(a.exposure.is_finite() && a.exposure > 0.0) {
        return Err(bad(format!("--exposure {}: expected a positive number", a.exposure)));
    }
    let (az, el, dist) = parse_camera(&a.camera)?;
    let env = match &a.env {
        Some(dir) => load_environment(dir)?,
        None => default_environment(),
    };
    let lights = lights(a);
    let mut unwrapped = None;
    let (maps, format) = match &a.lightmaps {
        None => (Vec::new(), mobivis_render::scene::LightmapFormat::default()),
        Some(f) => {
            let format = match f.as_str() {
                "rgbm" => mobivis_render::scene::LightmapFormat::Rgbm,
                "rgb9e5" => mobivis_render::scene::LightmapFormat::Rgb9e5,
                other => return Err(bad(format!("--lightmaps '{other}': use rgbm or rgb9e5"))),
            };
            if !(4..=2048).contains(&a.lightmap_size) || !(1..=65536).contains(&a.lightmap_samples) {
                return Err(bad("--lightmap-size must be 4 to 2048 and --lightmap-samples 1 to 65536"));
            }
            let t = std::time::Instant::now();
            // Meshes without UV1 get a generated one (uvunwrap).
            unwrapped = mobivis_bake::lightmap::with_generated_uv1(scene, a.lightmap_size).map_err(bad)?;
            let scene = unwrapped.as_ref().map_or(scene, |u| &u.0);
            let suns: Vec<mobivis_bake::lightmap::BakeSun> = lights
                .iter()
                .map(|l| mobivis_bake::lightmap::BakeSun { direction: l.direction, color: l.color })
                .collect();
            // The environment's radiance: the GGX chain's mirror level.
            let sky = env.ggx.level_cube(0);
            let opts = mobivis_bake::lightmap::LightmapOptions {
                size: a.lightmap_size,
                samples: a.lightmap_samples,
                ..Default::default()
            };
            let maps = mobivis_bake::lightmap::bake_lightmaps(scene, &sky, &suns, &opts);
            let n = maps.iter().flatten().count();
            let made = unwrapped.as_ref().map_or(0, |u| u.1.iter().filter(|&&g| g).count());
            eprintln!(
                "lightmaps: {n} of {} meshes ({made} with a generated UV1), {}² at {} rays per texel, baked in {:.2} s",
                scene.meshes.len(),
                a.lightmap_size,
                a.lightmap_samples,
                t.elapsed().as_secs_f64()
            );
            (maps, format)
        }
    };
    let scene = unwrapped.as_ref().map_or(scene, |u| &u.0);
    let renderer = SceneRenderer::with_lightmaps(gpu, scene, Some(&env), &maps, format)?;
    let mut points = Vec::new();
    for s in &a.point_light {
        let v = parse_list("--point-light", s, 3, 6)?;
        let color = match v.len() {
            3 => Vec3::splat(10.0),
            4 => Vec3::splat(v[3]),
            6 => Vec3::new(v[3], v[4], v[5]),
            _ => return Err(bad(format!("--point-light '{s}': expected X,Y,Z[,I] or X,Y,Z,R,G,B"))),
        };
        if color.min_element() < 0.0 {
            return Err(bad(format!("--point-light '{s}': the intensity must not be negative")));
        }
        points.push(mobivis_render::scene::PointLight {
            position: Vec3::new(v[0], v[1], v[2]),
            intensity: color,
            radius: 0.0,
        });
    }
    if lights.len() + points.len() > 4 {
        return Err(bad("at most 4 lights: the key light (unless --no-sun) and up to 3 or 4 --point-light"));
    }
    Ok(Prepared { renderer, view: SceneView::orbit(&scene.bounds(), az, el, dist), lights, points, tonemap })
}

pub(crate) fn run_render(a: &RenderSceneArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    let (w, h) = parse_size(&a.size)?;
    let path = parse_path(&a.layout, &a.normals, a.forward)?;
    let scene = load_model(&a.scene)?;
    let gpu = Gpu::from_env()?;
    let p = prepare(&gpu, &a.scene, &scene)?;
    let pipes = p.renderer.pipelines(&gpu, path)?;
    let t = std::time::Instant::now();
    let px = p.renderer.render(&gpu, &pipes, &p.frame(a.scene.exposure), w, h)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    mobivis_io::write_png(&a.output, w, h, &px)?;
    let used: Vec<String> = pipes.attachments().iter().map(|x| format!("{} {:?}", x.name, x.format)).collect();
    println!(
        "{}: {} triangles, {path}{} at {w}x{h} in {ms:.1} ms; wrote {}",
        a.scene.model,
        p.renderer.triangles,
        if used.is_empty() { String::new() } else { format!(" ({})", used.join(", ")) },
        a.output.display()
    );
    Ok(())
}

/// A hint when the model does not exist and looks like a built-in name.
pub(crate) fn model_hint(model: &str) -> Option<String> {
    (!Path::new(model).exists() && !model.contains('.'))
        .then(|| format!("{model}: no such file (the built-in models are {BUILTIN_SPHERES} and {BUILTIN_CORNER})"))
}

/// Options of `mobivis bench scene`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchSceneArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Frame size WxH (bytes are also reported scaled to 1920×1080).
    #[arg(long, default_value = "1920x1080")]
    pub(crate) size: String,
    /// Timed frames per variant.
    #[arg(long, default_value_t = 10)]
    pub(crate) frames: u32,
    /// Untimed frames first.
    #[arg(long, default_value_t = 2)]
    pub(crate) warmup: u32,
    /// Normal storage of the deferred variants: rgb or oct.
    #[arg(long, default_value = "oct")]
    pub(crate) normals: String,
    /// The bench JSON: to this file, or to stdout when no file is given.
    #[arg(long, value_name = "OUT.json", num_args = 0..=1)]
    pub(crate) json: Option<Option<PathBuf>>,
}

pub(crate) fn run_bench(a: &BenchSceneArgs) -> Result<()> {
    use mobivis_render::scene::traffic;
    let (w, h) = parse_size(&a.size)?;
    if a.frames == 0 || a.frames > 10_000 || a.warmup > 1000 {
        return Err(bad("--frames must be 1 to 10000 and --warmup at most 1000"));
    }
    let normals: NormalEncoding = a.normals.parse().map_err(|e: String| bad(format!("--normals: {e}")))?;
    let scene = load_model(&a.scene)?;
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let p = prepare(&gpu, &a.scene, &scene)?;
    let quiet = matches!(a.json, Some(None));
    let say = |s: String| {
        if quiet { eprintln!("{s}") } else { println!("{s}") }
    };
    let cov = p.renderer.coverage(&gpu, &p.view, w, h)?;
    let hd = cov.scaled_to(1920, 1080);
    say(format!(
        "{}: {} triangles at {w}x{h} on {} ({}, tier {}); coverage {:.1} %, overdraw {:.2}, {:.2} fragments rasterized per covered pixel",
        a.scene.model,
        p.renderer.triangles,
        caps.adapter,
        caps.backend,
        caps.tier,
        100.0 * cov.covered as f64 / cov.pixels() as f64,
        cov.overdraw(),
        cov.rasterized as f64 / cov.covered.max(1) as f64
    ));
    let variants: [(&str, ShadingPath, bool); 5] = [
        ("mobivis/fat", ShadingPath::Deferred { layout: GBufferLayout::Fat, normals }, false),
        ("mobivis/specular160", ShadingPath::Deferred { layout: GBufferLayout::Specular160, normals }, false),
        ("mobivis/metallic128", ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals }, false),
        ("mobivis/transient", ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals }, true),
        ("mobivis/forward-lightmap", ShadingPath::Forward, true),
    ];
    say(format!(
        "\n{:<26} {:>9} {:>9} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
        "variant", "ms p50", "ms p95", "MB read", "MB written", "MB read HD", "MB writ. HD", "read/fat", "writ/fat"
    ));
    let target = mobivis_gpu::OffscreenTarget::new(&gpu, w, h, "bench scene frame")?;
    let mut runs = Vec::new();
    let mut fat: Option<(u64, u64)> = None;
    for (name, path, transient) in variants {
        let pipes = match p.renderer.pipelines_with(&gpu, path, transient) {
            Ok(x) => x,
            Err(mobivis_gpu::GpuError::Unsupported(why)) => {
                say(format!("{name:<26} skipped: {why}"));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let frame = || -> Result<f64> {
            let t = std::time::Instant::now();
            p.renderer.render_into(&gpu, &pipes, &p.frame(a.scene.exposure), &target)?;
            gpu.wait()?;
            Ok(t.elapsed().as_secs_f64() * 1e3)
        };
        for _ in 0..a.warmup {
            frame()?;
        }
        let mut ms: Vec<f64> = (0..a.frames).map(|_| frame()).collect::<Result<_>>()?;
        ms.sort_by(f64::total_cmp);
        let passes = traffic(&pipes, &cov);
        let passes_hd = traffic(&pipes, &hd);
        let sum = |v: &[mobivis_render::scene::PassTraffic]| {
            (v.iter().map(|t| t.bytes_read).sum::<u64>(), v.iter().map(|t| t.bytes_written).sum::<u64>())
        };
        let (r, wr) = sum(&passes);
        let (rh, wh) = sum(&passes_hd);
        if name == "mobivis/fat" {
            fat = Some((rh, wh));
        }
        let vs = |x: u64, base: Option<u64>| {
            base.map(|b| format!("{:.2}", x as f64 / b as f64)).unwrap_or_else(|| "–".into())
        };
        say(format!(
            "{name:<26} {:>9.2} {:>9.2} {:>12.2} {:>12.2} {:>12.2} {:>12.2} {:>9} {:>9}",
            percentile(&ms, 0.5),
            percentile(&ms, 0.95),
            r as f64 / 1e6,
            wr as f64 / 1e6,
            rh as f64 / 1e6,
            wh as f64 / 1e6,
            vs(rh, fat.map(|f| f.0)),
            vs(wh, fat.map(|f| f.1)),
        ));
        let attachments: Vec<serde_json::Value> = pipes
            .attachments()
            .iter()
            .map(|x| serde_json::json!({"name": x.name, "format": format!("{:?}", x.format), "bytes_per_pixel": x.format.bytes()}))
            .collect();
        runs.push(serde_json::json!({
            "name": name, "ms_p50": percentile(&ms, 0.5), "ms_p95": percentile(&ms, 0.95), "frames": a.frames,
            "bytes_read": r, "bytes_written": wr, "bytes_read_1080p": rh, "bytes_written_1080p": wh,
            "path": pipes.path().to_string(), "transient_depth": transient, "attachments": attachments,
            "passes": passes.iter().map(|t| serde_json::json!({"pass": t.pass, "bytes_read": t.bytes_read, "bytes_written": t.bytes_written})).collect::<Vec<_>>(),
        }));
    }
    if let Some((fr, fw)) = fat
        && let Some(m) = runs.iter().find(|r| r["name"] == "mobivis/metallic128")
    {
        let (mr, mw) = (m["bytes_read_1080p"].as_u64().unwrap_or(0), m["bytes_written_1080p"].as_u64().unwrap_or(0));
        say(format!(
            "\nmetallic128 vs fat at 1920x1080: {:.0} % fewer bytes read, {:.0} % fewer written (the seed: 53 % and 54 %)",
            100.0 * (1.0 - mr as f64 / fr as f64),
            100.0 * (1.0 - mw as f64 / fw as f64)
        ));
    }
    let doc = serde_json::json!({
        "bench": "scene",
        "adapter": {"name": caps.adapter, "backend": caps.backend, "tier": caps.tier.to_string()},
        "model": a.scene.model, "triangles": p.renderer.triangles, "width": w, "height": h,
        "coverage": {"pixels": cov.pixels(), "covered": cov.covered, "fragments": cov.fragments, "rasterized": cov.rasterized, "overdraw": cov.overdraw()},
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
