//! `mobivis bake cubemap` (a static local cubemap of colour and opacity for
//! soft shadows, Bala & Lopez Mendez 2016) and `mobivis render room` (the
//! built-in room or a scene with its light's soft shadows).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use glam::Vec3;
use mobivis_bake::local_cubemap::{
    CpuShadows, LocalCubemap, RoomView, SceneTracer, bake_local_cubemap, occluders, render_room_cpu,
};
use mobivis_data::Scene;
use serde_json::json;

use crate::errors::bad;
use crate::view::{parse_list, parse_vec3};

/// The name of the built-in room (`mobivis_data::synthetic::shadow_room`).
pub(crate) const BUILTIN_ROOM: &str = "room";

/// A scene to shadow: what is static, what moves, the box and capture
/// point, the light.
struct RoomScene {
    statics: Scene,
    dynamics: Vec<mobivis_data::Mesh>,
    bbox: (Vec3, Vec3),
    capture: Vec3,
    light: Vec3,
    light_radius: f32,
    name: String,
}

/// The built-in room, or a model file (all static; its bounds as the box,
/// the box's centre as the capture point, a light above a corner).
fn load(scene: &Option<String>) -> Result<RoomScene> {
    match scene.as_deref() {
        None | Some(BUILTIN_ROOM) => {
            let r = mobivis_data::synthetic::shadow_room(true, false);
            Ok(RoomScene {
                statics: r.statics,
                dynamics: r.dynamics,
                bbox: r.bbox,
                capture: r.capture,
                light: r.light,
                light_radius: r.light_radius,
                name: BUILTIN_ROOM.into(),
            })
        }
        Some(path) => {
            let s = crate::scene::load_model_file(path, 16, "auto")?;
            let b = s.bounds();
            if !(b.min.is_finite() && b.max.is_finite()) || (b.max - b.min).min_element() <= 0.0 {
                return Err(bad(format!("{path}: the scene has no volume (flat or empty bounds)")));
            }
            let size = b.max - b.min;
            Ok(RoomScene {
                statics: s,
                dynamics: Vec::new(),
                bbox: (b.min, b.max),
                capture: 0.5 * (b.min + b.max),
                light: Vec3::new(b.min.x + 0.25 * size.x, b.max.y - 0.1 * size.y, b.min.z + 0.25 * size.z),
                light_radius: 0.03 * size.length(),
                name: path.into(),
            })
        }
    }
}

/// `mobivis bake cubemap`.
#[derive(Debug, Args)]
pub(crate) struct BakeCubemapArgs {
    /// Scene: glTF, OBJ, PLY, OFF, or `room` (the built-in room with windows, the default).
    pub(crate) scene: Option<String>,
    /// Capture position X,Y,Z inside the box (default: the built-in room's centre, or the box's).
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) at: Option<String>,
    /// The proxy box MIN_X,MIN_Y,MIN_Z,MAX_X,MAX_Y,MAX_Z (default: the room's walls, or the scene's bounds).
    #[arg(long, value_name = "MIN,MAX")]
    pub(crate) bbox: Option<String>,
    /// Texels per face side at mip 0 (the full tent-filtered mip chain follows).
    #[arg(long, default_value_t = 256)]
    pub(crate) size: u32,
    /// Output folder: cubemap.ktx2 (RGBA16F: colour, alpha = opacity) and manifest.json, written atomically.
    #[arg(short, long, value_name = "DIR")]
    pub(crate) output: PathBuf,
}

/// Runs `mobivis bake cubemap`.
pub(crate) fn run_bake(a: &BakeCubemapArgs) -> Result<()> {
    if !(8..=2048).contains(&a.size) {
        return Err(bad(format!("--size {}: expected 8 to 2048 texels", a.size)));
    }
    let room = load(&a.scene)?;
    let bbox = match &a.bbox {
        Some(s) => {
            let v = parse_list("--bbox", s, 6, 6)?;
            (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]))
        }
        None => room.bbox,
    };
    if !(bbox.0.cmplt(bbox.1).all()) {
        return Err(bad("--bbox: every MIN must be below its MAX"));
    }
    let at = match &a.at {
        Some(s) => parse_vec3("--at", s)?,
        None => room.capture,
    };
    if !(at.cmpgt(bbox.0).all() && at.cmplt(bbox.1).all()) {
        return Err(bad(format!("--at {at}: the capture point must be inside the box {} … {}", bbox.0, bbox.1)));
    }
    let t = Instant::now();
    let cube = bake_local_cubemap(&room.statics, at, bbox, a.size);
    let seconds = t.elapsed().as_secs_f64();
    let manifest = crate::outdir::write_folder(&a.output, "manifest.json", "a local cubemap", |tmp| {
        let bytes = mobivis_io::write_ktx2_cubemap_rgba(&tmp.join("cubemap.ktx2"), &cube.colour, &cube.alpha)?;
        let m = json!({
            "mobivis_local_cubemap": 1,
            "scene": room.name,
            "position": at.to_array(),
            "bbox": {"min": bbox.0.to_array(), "max": bbox.1.to_array()},
            "size": a.size,
            "mips": cube.alpha.mip_count(),
            "file": "cubemap.ktx2",
            "format": "R16G16B16A16_SFLOAT",
            "bytes": bytes,
            "channels": "rgb: colour of the first static surface (black through openings); a: opacity, 1 wall, 0 opening",
            "mip_filter": "tent [1,3,3,1]/8 per axis, clamped at face edges",
            "lod_rule": "log2(t_hit * R / |L - p| / (theta_texel * |H - c|)), theta_texel = 2/size * m^2",
            "light": {"position": room.light.to_array(), "radius": room.light_radius},
            "seconds": seconds,
        });
        mobivis_io::atomic_write(&tmp.join("manifest.json"), serde_json::to_string_pretty(&m)?.as_bytes())?;
        Ok(m)
    })?;
    println!(
        "{}: local cubemap {}² × 6, {} mips, at {at} in {} … {}, baked in {seconds:.2} s → {} ({} KB)",
        room.name,
        a.size,
        cube.alpha.mip_count(),
        bbox.0,
        bbox.1,
        a.output.display(),
        manifest["bytes"].as_u64().unwrap_or(0) / 1024
    );
    Ok(())
}

/// `mobivis render room`.
#[derive(Debug, Args)]
pub(crate) struct RenderRoomArgs {
    /// Scene: glTF, OBJ, PLY, OFF, or `room` (the built-in room with windows, the default).
    pub(crate) scene: Option<String>,
    /// The spherical light's centre X,Y,Z (default: outside the built-in room's windows, or above the scene).
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) light: Option<String>,
    /// The light's radius (default 0.6 for the room, 3 % of the scene's diagonal otherwise).
    #[arg(long)]
    pub(crate) light_radius: Option<f32>,
    /// Shadows: cubemap (one corrected fetch of the static local cubemap per pixel, softened by the mip rule, on
    /// the GPU in the deferred lighting pass) or raytraced (the reference on the CPU, many rays per pixel against
    /// every mesh); pcf, pcss and hybrid are not built yet.
    #[arg(long, default_value = "cubemap")]
    pub(crate) shadows: String,
    /// Render the cubemap's shadows with the CPU twin of the lookup instead of the GPU.
    #[arg(long)]
    pub(crate) cpu: bool,
    /// A `bake cubemap` folder to use (default: baked now, 256², at the scene's capture point).
    #[arg(long, value_name = "DIR")]
    pub(crate) cubemap: Option<PathBuf>,
    /// Rays per pixel of the ray-traced shadows.
    #[arg(long, default_value_t = 256)]
    pub(crate) rays: u32,
    /// Leave out what moves (the built-in room's ball): only the static scene, whose shadows the cubemap holds.
    #[arg(long)]
    pub(crate) static_only: bool,
    /// Image size WxH.
    #[arg(long, default_value = "640x400")]
    pub(crate) size: String,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
}

/// The room showcase of `mobivis demo`: the built-in room's soft shadows
/// from its local cubemap (baked now, 128²) on the GPU, and ray traced (64
/// rays per pixel) on the CPU, 320 × 200: the two files and the
/// milliseconds of each render (the GPU's with its pipelines and upload).
pub(crate) fn demo(gpu: &mobivis_gpu::Gpu, out: &std::path::Path) -> Result<(PathBuf, PathBuf, f64, f64)> {
    let room = load(&None)?;
    let view = room_view(&room);
    let tracer = SceneTracer::new(&room.statics, &room.dynamics);
    let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 128);
    let (w, h) = (320, 200);
    let t = Instant::now();
    let a = render_room_gpu(gpu, &room, &view, &cube, w, h)?;
    let ms_cube = t.elapsed().as_secs_f64() * 1e3;
    let occ = occluders(&room.statics, &room.dynamics);
    let t = Instant::now();
    let (b, _) = render_room_cpu(&tracer, &view, &CpuShadows::RayTraced { occluders: &occ, rays: 64 }, w, h);
    let ms_traced = t.elapsed().as_secs_f64() * 1e3;
    let (fa, fb) = (out.join("room-cubemap.png"), out.join("room-raytraced.png"));
    mobivis_io::write_png(&fa, w, h, &a)?;
    mobivis_io::write_png(&fb, w, h, &b)?;
    Ok((fa, fb, ms_cube, ms_traced))
}

/// The camera of `render room`: from near the +Z wall towards the −Z one,
/// and the light, bright enough for its patch to reach about white.
fn room_view(room: &RoomScene) -> RoomView {
    let (lo, hi) = room.bbox;
    let size = hi - lo;
    let centre = 0.5 * (lo + hi);
    RoomView {
        eye: centre + Vec3::new(0.1 * size.x, 0.1 * size.y, 0.42 * size.z),
        target: centre + Vec3::new(0.0, -0.25 * size.y, -0.3 * size.z),
        fov_y_deg: 60.0,
        light: room.light,
        light_radius: room.light_radius,
        intensity: 6.0 * (room.light - centre).length_squared(),
        ambient: 0.25,
    }
}

/// A `bake cubemap` folder read back.
fn read_cubemap(dir: &std::path::Path) -> Result<LocalCubemap> {
    let mpath = dir.join("manifest.json");
    let text = std::fs::read_to_string(&mpath).map_err(|e| bad(format!("{}: cannot read: {e}", mpath.display())))?;
    let m: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("{}: not JSON: {e}", mpath.display())))?;
    let v3 = |v: &serde_json::Value| -> Option<Vec3> {
        let a = v.as_array().filter(|a| a.len() == 3)?;
        Some(Vec3::new(a[0].as_f64()? as f32, a[1].as_f64()? as f32, a[2].as_f64()? as f32))
    };
    let (Some(position), Some(lo), Some(hi)) = (v3(&m["position"]), v3(&m["bbox"]["min"]), v3(&m["bbox"]["max"]))
    else {
        return Err(bad(format!("{}: needs position and bbox.min / bbox.max as [x, y, z]", mpath.display())));
    };
    let (colour, alpha) = mobivis_io::read_ktx2_cubemap_rgba(&dir.join("cubemap.ktx2"))?;
    Ok(LocalCubemap { position, bbox_min: lo, bbox_max: hi, colour, alpha })
}

/// Runs `mobivis render room`.
pub(crate) fn run_render(a: &RenderRoomArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    let (w, h) = crate::view::parse_size(&a.size)?;
    if !(1..=65_536).contains(&a.rays) {
        return Err(bad(format!("--rays {}: expected 1 to 65536", a.rays)));
    }
    match a.shadows.as_str() {
        "raytraced" | "cubemap" => {}
        "pcf" | "pcss" | "hybrid" => {
            return Err(bad(format!("--shadows {}: not built yet (raytraced and cubemap are)", a.shadows)));
        }
        s => return Err(bad(format!("--shadows '{s}': expected cubemap, pcf, pcss, hybrid or raytraced"))),
    }
    let mut room = load(&a.scene)?;
    if a.static_only {
        room.dynamics.clear();
    }
    if let Some(l) = &a.light {
        room.light = parse_vec3("--light", l)?;
    }
    if let Some(r) = a.light_radius {
        if !(r.is_finite() && r > 0.0) {
            return Err(bad(format!("--light-radius {r}: expected a positive length")));
        }
        room.light_radius = r;
    }
    let view = room_view(&room);
    let tracer = SceneTracer::new(&room.statics, &room.dynamics);
    let t = Instant::now();
    let (px, on) = if a.shadows == "raytraced" {
        let occ = occluders(&room.statics, &room.dynamics);
        (render_room_cpu(&tracer, &view, &CpuShadows::RayTraced { occluders: &occ, rays: a.rays }, w, h).0, "CPU")
    } else {
        let cube = match &a.cubemap {
            Some(dir) => read_cubemap(dir)?,
            None => bake_local_cubemap(&room.statics, room.capture, room.bbox, 256),
        };
        if a.cpu {
            (render_room_cpu(&tracer, &view, &CpuShadows::Cubemap(&cube), w, h).0, "CPU")
        } else {
            let gpu = mobivis_gpu::Gpu::from_env()?;
            let px = render_room_gpu(&gpu, &room, &view, &cube, w, h)?;
            (px, "GPU, deferred metallic128")
        }
    };
    let ms = t.elapsed().as_secs_f64() * 1e3;
    mobivis_io::write_png(&a.output, w, h, &px)?;
    println!(
        "{}: {w}×{h}, {} shadows of a light r = {} at {} ({on}) in {ms:.0} ms → {}",
        room.name,
        a.shadows,
        room.light_radius,
        room.light,
        a.output.display()
    );
    Ok(())
}

/// The room on the GPU: every mesh (static and moving) through the
/// deferred metallic128 path, the spherical light as a point light of its
/// radius shadowed by the local cubemap, the fill light as a constant
/// environment (the CPU renders' shading, plus GGX specular).
fn render_room_gpu(
    gpu: &mobivis_gpu::Gpu,
    room: &RoomScene,
    view: &RoomView,
    cube: &LocalCubemap,
    w: u32,
    h: u32,
) -> Result<Vec<u8>> {
    use mobivis_render::scene::{PointLight, SceneFrame, SceneRenderer, SceneView, ShadingPath, ToneMap};
    let mut scene = room.statics.clone();
    scene.meshes.extend(room.dynamics.iter().cloned());
    let env = constant_environment(view.ambient / std::f32::consts::PI);
    let mut r = SceneRenderer::new(gpu, &scene, Some(&env))?;
    r.set_local_cubemap(gpu, cube)?;
    let path = ShadingPath::Deferred {
        layout: mobivis_data::GBufferLayout::Metallic128,
        normals: mobivis_data::NormalEncoding::Oct,
    };
    let pipes = r.pipelines(gpu, path)?;
    let points =
        [PointLight { position: view.light, intensity: Vec3::splat(view.intensity), radius: view.light_radius }];
    let sv = SceneView {
        eye: view.eye,
        target: view.target,
        up: Vec3::Y,
        fov_y_deg: view.fov_y_deg,
        near: 0.05,
        far: 1000.0,
    };
    let frame = SceneFrame { view: sv, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
    Ok(r.render(gpu, &pipes, &frame, w, h)?)
}

/// A constant environment of radiance `l` (irradiance `π·l` everywhere),
/// baked small on the CPU.
fn constant_environment(l: f32) -> mobivis_render::scene::SceneEnvironment {
    use mobivis_bake::env as cpu;
    let cube = cpu::build_mips(&mobivis_data::Cubemap::from_fn(16, |_| [l; 3]));
    mobivis_render::scene::SceneEnvironment {
        sh9: cpu::project_sh9(&cube),
        ggx: cpu::ggx_prefilter(&cube, 16, 3, 16),
        dfg: (32, cpu::dfg_lut(32, 64)),
    }
}
