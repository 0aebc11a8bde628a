//! `mobivis bake cubemap` (a static local cubemap of colour and opacity for
//! soft shadows, Bala & Lopez Mendez 2016) and `mobivis render room` (the
//! built-in room or a scene with its light's soft shadows).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use glam::Vec3;
use mobivis_bake::local_cubemap::{
    BakeLight, CpuShadows, LocalCubemap, RoomView, SceneTracer, bake_local_cubemap_lit, occluders, render_room_cpu,
};
use mobivis_data::Scene;
use serde_json::json;

use crate::errors::bad;
use crate::view::{parse_list, parse_vec3};

/// The name of the built-in room (`mobivis_data::synthetic::shadow_room`).
pub(crate) const BUILTIN_ROOM: &str = "room";

/// A scene to shadow: what is static, what moves, the box and capture
/// point, the light.
#[derive(Clone)]
struct RoomScene {
    statics: Scene,
    dynamics: Vec<mobivis_data::Mesh>,
    bbox: (Vec3, Vec3),
    capture: Vec3,
    light: Vec3,
    light_radius: f32,
    name: String,
}

/// The name of the second built-in interior (`mobivis_data::synthetic::shadow_gallery`).
pub(crate) const BUILTIN_GALLERY: &str = "gallery";

impl RoomScene {
    fn from_synthetic(r: mobivis_data::synthetic::ShadowRoom, name: &str) -> RoomScene {
        RoomScene {
            statics: r.statics,
            dynamics: r.dynamics,
            bbox: r.bbox,
            capture: r.capture,
            light: r.light,
            light_radius: r.light_radius,
            name: name.into(),
        }
    }

    /// A bad-input error where `technique` has a shadow map whose light is
    /// inside its casters' bounding sphere (one frustum cannot hold them).
    fn check_frustum(&self, technique: Technique) -> Result<()> {
        let bounds = match technique {
            Technique::Pcf | Technique::Pcss => {
                self.dynamics.iter().fold(self.statics.bounds(), |b, m| b.union(m.bounds()))
            }
            Technique::Hybrid => self.dynamics.iter().fold(mobivis_data::mesh::Aabb::EMPTY, |b, m| b.union(m.bounds())),
            _ => return Ok(()),
        };
        if bounds.is_empty() || mobivis_render::scene::light_frustum(self.light, &bounds).is_some() {
            return Ok(());
        }
        Err(bad(format!(
            "{}: --shadows {} needs the light ({}) outside the bounding sphere of what casts into its shadow map (centre {}, radius {:.2}); move --light or use cubemap",
            self.name,
            technique.name(),
            self.light,
            bounds.center(),
            bounds.size().length() * 0.5
        )))
    }

    /// The local cubemap of the static scene at `at` in `bbox`, its colour
    /// the radiance under the room's light and fill (for reflections).
    fn bake(&self, at: Vec3, bbox: (Vec3, Vec3), size: u32) -> LocalCubemap {
        let v = room_view(self);
        let light = BakeLight { light: v.light, radius: v.light_radius, intensity: v.intensity, ambient: v.ambient };
        bake_local_cubemap_lit(&self.statics, at, bbox, size, Some(&light))
    }

    /// Sets the roughness of every material named `…floor…` (exit 2 where
    /// there is none).
    fn polish_floor(&mut self, roughness: f32) -> Result<()> {
        if !(0.0..=1.0).contains(&roughness) {
            return Err(bad(format!("--floor-roughness {roughness}: expected 0 to 1")));
        }
        let mut found = false;
        for m in self.statics.materials.iter_mut().filter(|m| m.name.to_ascii_lowercase().contains("floor")) {
            m.roughness = roughness;
            found = true;
        }
        if !found {
            return Err(bad(format!("{}: --floor-roughness: no material named …floor…", self.name)));
        }
        Ok(())
    }

    /// Every mesh, the static ones first, and the indices of the moving ones.
    fn all_meshes(&self) -> (Scene, Vec<usize>) {
        let mut scene = self.statics.clone();
        let first = scene.meshes.len();
        scene.meshes.extend(self.dynamics.iter().cloned());
        (scene, (first..first + self.dynamics.len()).collect())
    }
}

/// The built-in room (`room`) or gallery (`gallery`), or a model file: the
/// meshes whose name starts with `dynamic` move (the shadow map's casters
/// in the hybrid), the rest is static; the static meshes' bounds are the
/// box, its centre the capture point, and the light sits outside the −Z
/// side above the box where the built-in room has its own (centre + size ×
/// (0.1875, 1, −1.125), radius 5 % of the diagonal).
fn load(scene: &Option<String>) -> Result<RoomScene> {
    match scene.as_deref() {
        None | Some(BUILTIN_ROOM) => {
            Ok(RoomScene::from_synthetic(mobivis_data::synthetic::shadow_room(true, false), BUILTIN_ROOM))
        }
        Some(BUILTIN_GALLERY) => {
            Ok(RoomScene::from_synthetic(mobivis_data::synthetic::shadow_gallery(), BUILTIN_GALLERY))
        }
        Some(path) => {
            let mut s = crate::scene::load_model_file(path, 16, "auto")?;
            let (dynamics, statics): (Vec<_>, Vec<_>) =
                s.meshes.drain(..).partition(|m| m.name.to_ascii_lowercase().starts_with("dynamic"));
            s.meshes = statics;
            let b = s.bounds();
            if !(b.min.is_finite() && b.max.is_finite()) || (b.max - b.min).min_element() <= 0.0 {
                return Err(bad(format!("{path}: the static scene has no volume (flat or empty bounds)")));
            }
            let size = b.max - b.min;
            let centre = 0.5 * (b.min + b.max);
            Ok(RoomScene {
                statics: s,
                dynamics,
                bbox: (b.min, b.max),
                capture: centre,
                light: centre + size * Vec3::new(0.1875, 1.0, -1.125),
                light_radius: 0.05 * size.length(),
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
    let cube = room.bake(at, bbox, a.size);
    let seconds = t.elapsed().as_secs_f64();
    let lit = room_view(&room);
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
            "channels": "rgb: radiance of the first static surface under the light and the fill, premultiplied by opacity (black through openings), for local-corrected reflections; a: opacity, 1 wall, 0 opening",
            "mip_filter": "tent [1,3,3,1]/8 per axis, clamped at face edges",
            "lod_rule": "log2(t_hit * R / |L - p| / (theta_texel * |H - c|)), theta_texel = 2/size * m^2",
            "light": {
                "position": room.light.to_array(),
                "radius": room.light_radius,
                "intensity": lit.intensity,
                "ambient": lit.ambient,
            },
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

/// How `render room` and `bench shadows` shadow the light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Technique {
    /// One corrected fetch of the static local cubemap per pixel (static
    /// shadows only).
    Cubemap,
    /// A shadow map of every mesh, PCF 5 × 5.
    Pcf,
    /// A shadow map of every mesh, PCSS.
    Pcss,
    /// The cubemap for the static scene, a PCSS shadow map of what moves.
    Hybrid,
    /// The CPU reference: many rays per pixel towards the light's disc.
    RayTraced,
}

impl Technique {
    /// The GPU techniques, in the bench's order.
    pub(crate) const GPU: [Technique; 4] = [Technique::Cubemap, Technique::Pcf, Technique::Pcss, Technique::Hybrid];

    /// The name on the command line and in the bench.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Technique::Cubemap => "cubemap",
            Technique::Pcf => "pcf",
            Technique::Pcss => "pcss",
            Technique::Hybrid => "hybrid",
            Technique::RayTraced => "raytraced",
        }
    }

    fn parse(s: &str) -> Result<Technique> {
        [Technique::Cubemap, Technique::Pcf, Technique::Pcss, Technique::Hybrid, Technique::RayTraced]
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| bad(format!("--shadows '{s}': expected cubemap, pcf, pcss, hybrid or raytraced")))
    }

    fn uses_cubemap(self) -> bool {
        matches!(self, Technique::Cubemap | Technique::Hybrid)
    }
}

/// The light and the shadow resources `render room` and `bench shadows` share.
#[derive(Debug, Clone, Args)]
pub(crate) struct ShadowArgs {
    /// The spherical light's centre X,Y,Z (default: outside the built-in scene's windows, or outside a file's −Z
    /// side above it, where the room has its own).
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) light: Option<String>,
    /// The light's radius (default: the built-in scene's, 0.6 in the room and 0.5 in the gallery; 5 % of a file's
    /// diagonal).
    #[arg(long)]
    pub(crate) light_radius: Option<f32>,
    /// A `bake cubemap` folder to use (default: baked now, 256², at the scene's capture point).
    #[arg(long, value_name = "DIR")]
    pub(crate) cubemap: Option<PathBuf>,
    /// Texels per side of the shadow map (pcf, pcss, and hybrid's map of what moves).
    #[arg(long, default_value_t = 1024)]
    pub(crate) shadow_map_size: u32,
    /// Rays per pixel of the ray-traced shadows.
    #[arg(long, default_value_t = 256)]
    pub(crate) rays: u32,
}

impl ShadowArgs {
    /// The scene with the light of these options, checked.
    fn scene(&self, scene: &Option<String>) -> Result<RoomScene> {
        if !(1..=65_536).contains(&self.rays) {
            return Err(bad(format!("--rays {}: expected 1 to 65536", self.rays)));
        }
        if !(16..=8192).contains(&self.shadow_map_size) {
            return Err(bad(format!("--shadow-map-size {}: expected 16 to 8192 texels", self.shadow_map_size)));
        }
        let mut room = load(scene)?;
        if let Some(l) = &self.light {
            room.light = parse_vec3("--light", l)?;
        }
        if let Some(r) = self.light_radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(bad(format!("--light-radius {r}: expected a positive length")));
            }
            room.light_radius = r;
        }
        Ok(room)
    }

    fn cube(&self, room: &RoomScene) -> Result<LocalCubemap> {
        match &self.cubemap {
            Some(dir) => read_cubemap(dir),
            None => Ok(room.bake(room.capture, room.bbox, 256)),
        }
    }
}

/// `mobivis render room`.
#[derive(Debug, Args)]
pub(crate) struct RenderRoomArgs {
    /// Scene: glTF, OBJ, PLY, OFF, or `room` (the built-in room with windows, the default) or `gallery` (a second
    /// built-in interior). In a file, meshes named `dynamic…` move.
    pub(crate) scene: Option<String>,
    /// Shadows: cubemap (one corrected fetch of the static local cubemap per pixel, softened by the mip rule: the
    /// static scene's shadows only), pcf (a shadow map of every mesh, 5×5 PCF), pcss (the same map, PCSS), hybrid
    /// (the cubemap for the static scene times a PCSS shadow map of what moves), all on the GPU in the deferred
    /// lighting pass; or raytraced (the reference on the CPU, many rays per pixel against every mesh).
    #[arg(long, default_value = "cubemap")]
    pub(crate) shadows: String,
    /// Render the cubemap's shadows with the CPU twin of the lookup instead of the GPU.
    #[arg(long)]
    pub(crate) cpu: bool,
    /// Leave out what moves (the built-in room's ball): only the static scene, whose shadows the cubemap holds.
    #[arg(long)]
    pub(crate) static_only: bool,
    /// Local-corrected reflections of the static scene from the same cubemap (cubemap and hybrid): every surface's
    /// specular light looks up the cube along its box-corrected reflected ray.
    #[arg(long)]
    pub(crate) reflections: bool,
    /// The roughness of the materials named …floor… (the built-in scenes' floors are 0.9; 0.1–0.3 to see the
    /// reflections).
    #[arg(long, value_name = "R")]
    pub(crate) floor_roughness: Option<f32>,
    #[command(flatten)]
    pub(crate) shadow: ShadowArgs,
    /// Image size WxH.
    #[arg(long, default_value = "640x400")]
    pub(crate) size: String,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
}

/// What the room showcase of `mobivis demo` wrote.
pub(crate) struct RoomDemo {
    /// One image per technique (GPU ones, then the ray-traced reference) and its render's milliseconds.
    pub(crate) files: Vec<(Technique, PathBuf, f64)>,
    /// The hybrid on a polished floor with local-corrected reflections, and its milliseconds.
    pub(crate) reflections: (PathBuf, f64),
    /// The second interior as a glTF file, for `render room` and `bench shadows`.
    pub(crate) gallery: PathBuf,
}

/// The room showcase of `mobivis demo`: the built-in room with its ball,
/// 320 × 200, shadowed by each GPU technique (local cubemap 128², shadow
/// maps 1024²) and ray traced on the CPU (64 rays per pixel), the hybrid
/// on a polished floor with local-corrected reflections, and the gallery
/// written as `gallery.glb`.
pub(crate) fn demo(gpu: &mobivis_gpu::Gpu, out: &std::path::Path) -> Result<RoomDemo> {
    let room = load(&None)?;
    let view = room_view(&room);
    let cube = room.bake(room.capture, room.bbox, 128);
    let (w, h) = (320, 200);
    let mut files = Vec::new();
    for t in Technique::GPU {
        let start = Instant::now();
        let mut r = RoomGpu::new(gpu, &room, t, Some(&cube), 1024, false)?;
        let px = r.render(gpu, &view, w, h, false)?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let f = out.join(format!("room-{}.png", t.name()));
        mobivis_io::write_png(&f, w, h, &px)?;
        files.push((t, f, ms));
    }
    // The hybrid again, on a polished floor with local-corrected reflections.
    let start = Instant::now();
    let mut polished = room.clone();
    polished.polish_floor(0.15)?;
    let mut r = RoomGpu::new(gpu, &polished, Technique::Hybrid, Some(&cube), 1024, true)?;
    let px = r.render(gpu, &view, w, h, false)?;
    let reflections = out.join("room-reflections.png");
    mobivis_io::write_png(&reflections, w, h, &px)?;
    let reflections = (reflections, start.elapsed().as_secs_f64() * 1e3);
    let tracer = SceneTracer::new(&room.statics, &room.dynamics);
    let occ = occluders(&room.statics, &room.dynamics);
    let start = Instant::now();
    let (b, _) = render_room_cpu(&tracer, &view, &CpuShadows::RayTraced { occluders: &occ, rays: 64 }, w, h);
    let f = out.join("room-raytraced.png");
    mobivis_io::write_png(&f, w, h, &b)?;
    files.push((Technique::RayTraced, f, start.elapsed().as_secs_f64() * 1e3));
    let g = RoomScene::from_synthetic(mobivis_data::synthetic::shadow_gallery(), BUILTIN_GALLERY);
    let gallery = out.join("gallery.glb");
    mobivis_io::write_glb(&gallery, &g.all_meshes().0)?;
    Ok(RoomDemo { files, reflections, gallery })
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
    let technique = Technique::parse(&a.shadows)?;
    if a.cpu && technique != Technique::Cubemap {
        return Err(bad(format!("--cpu: only the cubemap has a CPU twin (--shadows {})", a.shadows)));
    }
    if a.reflections && (a.cpu || !technique.uses_cubemap()) {
        return Err(bad(format!(
            "--reflections: on the GPU with the cubemap's shadows (cubemap or hybrid), not --shadows {}{}",
            a.shadows,
            if a.cpu { " --cpu" } else { "" }
        )));
    }
    let mut room = a.shadow.scene(&a.scene)?;
    if let Some(r) = a.floor_roughness {
        room.polish_floor(r)?;
    }
    if a.static_only {
        room.dynamics.clear();
    }
    room.check_frustum(technique)?;
    let view = room_view(&room);
    let t = Instant::now();
    let (px, on) = match technique {
        Technique::RayTraced => {
            let tracer = SceneTracer::new(&room.statics, &room.dynamics);
            let occ = occluders(&room.statics, &room.dynamics);
            let rays = a.shadow.rays;
            (render_room_cpu(&tracer, &view, &CpuShadows::RayTraced { occluders: &occ, rays }, w, h).0, "CPU")
        }
        Technique::Cubemap if a.cpu => {
            let tracer = SceneTracer::new(&room.statics, &room.dynamics);
            let cube = a.shadow.cube(&room)?;
            (render_room_cpu(&tracer, &view, &CpuShadows::Cubemap(&cube), w, h).0, "CPU")
        }
        t => {
            let cube = if t.uses_cubemap() { Some(a.shadow.cube(&room)?) } else { None };
            let gpu = mobivis_gpu::Gpu::from_env()?;
            let mut r = RoomGpu::new(&gpu, &room, t, cube.as_ref(), a.shadow.shadow_map_size, a.reflections)?;
            (r.render(&gpu, &view, w, h, false)?, "GPU, deferred metallic128")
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

/// GPU milliseconds of each frame by pass label.
type PassTimes = std::collections::BTreeMap<String, Vec<f64>>;

/// A room on the GPU with one technique's shadows: every mesh (static and
/// moving) through the deferred metallic128 path, the spherical light as a
/// point light of its radius, the fill light as a constant environment
/// (the CPU renders' shading, plus GGX specular).
struct RoomGpu {
    renderer: mobivis_render::scene::SceneRenderer,
    pipes: mobivis_render::scene::PathPipelines,
}

impl RoomGpu {
    /// `cube` is needed by the cubemap and the hybrid, and by their
    /// local-corrected `reflections`; `map_size` is the shadow map's side.
    fn new(
        gpu: &mobivis_gpu::Gpu,
        room: &RoomScene,
        technique: Technique,
        cube: Option<&LocalCubemap>,
        map_size: u32,
        reflections: bool,
    ) -> Result<RoomGpu> {
        use mobivis_render::scene::{SceneRenderer, ShadingPath, ShadowFilter, ShadowMapSettings};
        // The renderer refuses a light inside its casters (exit 2); the
        // commands check that before they open the GPU.
        let (scene, moving) = room.all_meshes();
        let env = constant_environment(room_view(room).ambient / std::f32::consts::PI);
        let mut renderer = SceneRenderer::new(gpu, &scene, Some(&env))?;
        if technique.uses_cubemap() {
            renderer.set_local_cubemap(
                gpu,
                cube.ok_or_else(|| anyhow::anyhow!("the {} needs a cubemap", technique.name()))?,
            )?;
        }
        let (filter, casters) = match technique {
            Technique::Pcf => (ShadowFilter::PCF5, (0..scene.meshes.len()).collect()),
            Technique::Pcss => (ShadowFilter::PCSS, (0..scene.meshes.len()).collect()),
            Technique::Hybrid => (ShadowFilter::PCSS, moving),
            _ => (ShadowFilter::PCF5, Vec::new()),
        };
        renderer.set_local_reflections(reflections && technique.uses_cubemap());
        if !casters.is_empty() {
            renderer.set_shadow_map(gpu, Some(&ShadowMapSettings { size: map_size, filter, casters }))?;
        }
        let path = ShadingPath::Deferred {
            layout: mobivis_data::GBufferLayout::Metallic128,
            normals: mobivis_data::NormalEncoding::Oct,
        };
        let pipes = renderer.pipelines(gpu, path)?;
        Ok(RoomGpu { renderer, pipes })
    }

    fn frame_parts(view: &RoomView) -> ([mobivis_render::scene::PointLight; 1], mobivis_render::scene::SceneView) {
        use mobivis_render::scene::{PointLight, SceneView};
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
        (points, sv)
    }

    /// One frame's RGBA8 pixels: colour, or with `visibility` the light's
    /// visibility (sRGB encoded).
    fn render(&mut self, gpu: &mobivis_gpu::Gpu, view: &RoomView, w: u32, h: u32, visibility: bool) -> Result<Vec<u8>> {
        use mobivis_render::scene::{SceneFrame, ToneMap};
        self.renderer.set_visibility_output(visibility);
        let (points, sv) = Self::frame_parts(view);
        let frame = SceneFrame { view: sv, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
        Ok(self.renderer.render(gpu, &self.pipes, &frame, w, h)?)
    }

    /// One frame into `target`: the wall milliseconds from submit to the
    /// GPU being idle (the shadow map's pass, when there is one, included)
    /// and the GPU time of each pass.
    fn time_frame(
        &mut self,
        gpu: &mobivis_gpu::Gpu,
        view: &RoomView,
        target: &mobivis_gpu::OffscreenTarget,
    ) -> Result<(f64, Vec<mobivis_gpu::PassTime>)> {
        use mobivis_render::scene::{SceneFrame, ToneMap};
        self.renderer.set_visibility_output(false);
        let (points, sv) = Self::frame_parts(view);
        let frame = SceneFrame { view: sv, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
        let t = Instant::now();
        let times = self.renderer.render_timed(gpu, &self.pipes, &frame, target)?;
        Ok((t.elapsed().as_secs_f64() * 1e3, times))
    }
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

/// `mobivis bench shadows`.
#[derive(Debug, Args)]
pub(crate) struct BenchShadowsArgs {
    /// Scene: glTF, OBJ, PLY, OFF, or `room` (the built-in room, the default) or `gallery`. In a file, meshes named
    /// `dynamic…` move.
    pub(crate) scene: Option<String>,
    #[command(flatten)]
    pub(crate) shadow: ShadowArgs,
    /// Frame size of the timed frames WxH.
    #[arg(long, default_value = "960x600")]
    pub(crate) size: String,
    /// Image size of the error measurement against the ray-traced reference (traced on the CPU).
    #[arg(long, default_value = "320x200")]
    pub(crate) psnr_size: String,
    /// Timed frames per technique.
    #[arg(long, default_value_t = 30)]
    pub(crate) frames: u32,
    /// Untimed frames first.
    #[arg(long, default_value_t = 3)]
    pub(crate) warmup: u32,
    /// Write the bench JSON here: runs mobivis/none, mobivis/cubemap, mobivis/pcf, mobivis/pcss, mobivis/hybrid
    /// (ms_p50, psnr_vs_reference, …) and mobivis/raytraced (the reference's CPU time).
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
}

/// The light's visibility the ray-traced reference gives at the surface
/// point behind each pixel centre of `view` (`None`: no surface, or one
/// facing away from the light), with every mesh of `room` occluding.
fn reference_visibility(room: &RoomScene, view: &RoomView, w: u32, h: u32, rays: u32) -> Vec<Option<f32>> {
    use mobivis_bake::local_cubemap::area_light_visibility;
    let tracer = SceneTracer::new(&room.statics, &room.dynamics);
    let occ = occluders(&room.statics, &room.dynamics);
    view.pixel_rays(w, h)
        .into_iter()
        .map(|d| {
            let hit = tracer.hit(view.eye, d, f32::INFINITY)?;
            let p = view.eye + hit.t * d;
            (hit.normal.dot(view.light - p) > 0.0)
                .then(|| area_light_visibility(&occ, p, hit.normal, view.light, view.light_radius, rays))
        })
        .collect()
}

/// PSNR (dB, peak 1) of the visibility decoded from `got` (sRGB RGBA8)
/// against `want` over the pixels `want` has, all of them and those in the
/// reference's penumbra (0.02 < v < 0.98); and the two pixel counts.
fn visibility_psnr(got: &[u8], want: &[Option<f32>]) -> ((f64, usize), (f64, usize)) {
    let decode = |c: u8| -> f64 {
        let v = c as f64 / 255.0;
        if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
    };
    let (mut all, mut pen) = ((0.0f64, 0usize), (0.0f64, 0usize));
    for (i, w) in want.iter().enumerate() {
        let Some(w) = *w else { continue };
        let e = (decode(got[4 * i]) - w as f64).powi(2);
        all = (all.0 + e, all.1 + 1);
        if w > 0.02 && w < 0.98 {
            pen = (pen.0 + e, pen.1 + 1);
        }
    }
    let db = |(sum, n): (f64, usize)| {
        let mse = sum / n.max(1) as f64;
        if n == 0 {
            f64::NAN
        } else if mse <= 0.0 {
            99.0
        } else {
            (10.0 * (1.0 / mse).log10()).min(99.0)
        }
    };
    ((db(all), all.1), (db(pen), pen.1))
}

/// Runs `mobivis bench shadows`.
pub(crate) fn run_bench(a: &BenchShadowsArgs) -> Result<()> {
    let (w, h) = crate::view::parse_size(&a.size)?;
    let (pw, ph) = crate::view::parse_size(&a.psnr_size)?;
    if !(1..=10_000).contains(&a.frames) {
        return Err(bad(format!("--frames {}: expected 1 to 10000", a.frames)));
    }
    let room = a.shadow.scene(&a.scene)?;
    for t in Technique::GPU {
        room.check_frustum(t)?;
    }
    let mut still = room.clone();
    still.dynamics.clear();
    let view = room_view(&room);
    let t = Instant::now();
    let cube = a.shadow.cube(&room)?;
    let bake_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let want = reference_visibility(&room, &view, pw, ph, a.shadow.rays);
    let traced_ms = t.elapsed().as_secs_f64() * 1e3;
    let want_still = reference_visibility(&still, &view, pw, ph, a.shadow.rays);
    let gpu = mobivis_gpu::Gpu::from_env()?;
    let caps = gpu.capabilities();
    let target = mobivis_gpu::OffscreenTarget::new(&gpu, w, h, "bench shadows target")?;
    println!(
        "{}: {} static + {} moving meshes, light r = {} at {}; {w}×{h} on {} ({}), {} frames after {} warm-up; error at {pw}×{ph} against {} rays per pixel",
        room.name,
        room.statics.meshes.len(),
        room.dynamics.len(),
        room.light_radius,
        room.light,
        caps.adapter,
        caps.backend,
        a.frames,
        a.warmup,
        a.shadow.rays
    );
    println!(
        "{:<18} {:>8} {:>8} {:>9} {:>9} {:>6} {:>8} {:>9} {:>8} {:>10}",
        "run", "ms_p50", "ms_p95", "map GPU", "light GPU", "taps", "PSNR", "penumbra", "static", "static pen"
    );
    let mut runs = Vec::new();
    let mut p50 = std::collections::BTreeMap::new();
    let techniques: Vec<Option<Technique>> = [None].into_iter().chain(Technique::GPU.map(Some)).collect();
    let build = |r: &RoomScene, t: Option<Technique>| -> Result<RoomGpu> {
        let mut g = RoomGpu::new(&gpu, r, t.unwrap_or(Technique::Pcf), Some(&cube), a.shadow.shadow_map_size, false)?;
        if t.is_none() {
            g.renderer.set_shadow_map(&gpu, None)?;
        }
        Ok(g)
    };
    let mut gpus: Vec<RoomGpu> = techniques.iter().map(|&t| build(&room, t)).collect::<Result<_>>()?;
    // The techniques' frames interleaved, one of each in turn, so that
    // what else the machine does weighs on them alike.
    let mut timed: Vec<(Vec<f64>, PassTimes)> = vec![Default::default(); gpus.len()];
    for i in 0..a.warmup + a.frames {
        for (g, (ms, passes)) in gpus.iter_mut().zip(&mut timed) {
            let (wall, times) = g.time_frame(&gpu, &view, &target)?;
            if i >= a.warmup {
                ms.push(wall);
                for p in times {
                    if let Some(v) = p.gpu_ms {
                        passes.entry(p.label).or_default().push(v);
                    }
                }
            }
        }
    }
    for (ms, passes) in &mut timed {
        ms.sort_by(f64::total_cmp);
        passes.values_mut().for_each(|v| v.sort_by(f64::total_cmp));
    }
    for ((t, mut g), (ms, passes)) in techniques.into_iter().zip(gpus).zip(timed) {
        let name = t.map_or("none", Technique::name);
        let pass_p50 = |label: &str| passes.get(label).map(|v| crate::bench::percentile(v, 0.5));
        // The shadows' GPU cost: the shadow map's pass and the lighting pass that reads it.
        let (map_ms, light_ms) = (pass_p50("shadow map pass"), pass_p50("scene lighting pass"));
        let shadow_gpu = light_ms.map(|l| l + map_ms.unwrap_or(0.0));
        let ((psnr, pixels), (pen, pen_pixels)) = visibility_psnr(&g.render(&gpu, &view, pw, ph, true)?, &want);
        let mut gs = build(&still, t)?;
        let ((psnr_s, _), (pen_s, pen_pixels_s)) = visibility_psnr(&gs.render(&gpu, &view, pw, ph, true)?, &want_still);
        let taps = match t {
            None => 0,
            Some(Technique::Cubemap) => 1,
            Some(Technique::Pcf) => mobivis_render::scene::ShadowFilter::PCF5.taps(),
            Some(Technique::Pcss) => mobivis_render::scene::ShadowFilter::PCSS.taps(),
            Some(_) => 1 + mobivis_render::scene::ShadowFilter::PCSS.taps() * (!room.dynamics.is_empty()) as u32,
        };
        let (m50, m95) = (crate::bench::percentile(&ms, 0.5), crate::bench::percentile(&ms, 0.95));
        p50.insert(name, (m50, shadow_gpu));
        let opt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
        println!(
            "{:<18} {m50:>8.2} {m95:>8.2} {:>9} {:>9} {taps:>6} {psnr:>8.2} {pen:>9.2} {psnr_s:>8.2} {pen_s:>10.2}",
            format!("mobivis/{name}"),
            opt(map_ms),
            opt(light_ms)
        );
        runs.push(json!({
            "name": format!("mobivis/{name}"),
            "ms_p50": m50,
            "ms_p95": m95,
            "shadow_map_pass_gpu_ms_p50": map_ms,
            "lighting_pass_gpu_ms_p50": light_ms,
            "geometry_pass_gpu_ms_p50": pass_p50("scene geometry pass"),
            "frames": a.frames,
            "width": w,
            "height": h,
            "fetches_per_pixel": taps,
            "psnr_vs_reference": psnr,
            "psnr_penumbra": pen,
            "psnr_static": psnr_s,
            "psnr_static_penumbra": pen_s,
            "pixels_compared": pixels,
            "penumbra_pixels": pen_pixels,
            "static_penumbra_pixels": pen_pixels_s,
            "psnr_width": pw,
            "psnr_height": ph,
            "shadow_map_size": matches!(t, Some(Technique::Pcf | Technique::Pcss | Technique::Hybrid)).then_some(a.shadow.shadow_map_size),
            "cubemap_size": t.is_some_and(Technique::uses_cubemap).then(|| cube.alpha.size()),
        }));
    }
    println!(
        "{:<18} {traced_ms:>8.0} {:>8} {:>9} {:>9} {:>6} {:>8} {:>9} {:>8} {:>10}",
        "mobivis/raytraced", "", "CPU", "", a.shadow.rays, "ref", "ref", "ref", "ref"
    );
    runs.push(json!({
        "name": "mobivis/raytraced",
        "ms_p50": traced_ms,
        "frames": 1,
        "on": "CPU",
        "width": pw,
        "height": ph,
        "rays_per_pixel": a.shadow.rays,
    }));
    let ((c, cg), (p, pg)) = (p50["cubemap"], p50["pcf"]);
    let (base, base_g) = p50["none"];
    println!(
        "cubemap / pcf frame time: {:.3} (over no shadows: cubemap +{:.2} ms, pcf +{:.2} ms); cubemap baked in {bake_ms:.0} ms",
        c / p,
        c - base,
        p - base
    );
    if let (Some(cg), Some(pg), Some(bg)) = (cg, pg, base_g) {
        println!(
            "GPU time of the shadows (map pass + lighting pass): cubemap / pcf {:.3} (over no shadows: cubemap +{:.2} ms, pcf +{:.2} ms)",
            cg / pg,
            cg - bg,
            pg - bg
        );
    }
    match &a.json {
        Some(path) => crate::bench::write_bench_json(path, "shadows", caps, &room.name, runs),
        None => Ok(()),
    }
}
