//! `mobivis render ar`: a virtual object lit by a captured environment,
//! composited over a photograph with differential rendering.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use glam::{Vec2, Vec3};
use mobivis_bake::ao_bake::{AoBakeOptions, GroundAo, ground_shadow, vertex_ao};
use mobivis_bake::bvh::Bvh;
use mobivis_data::{Cubemap, HdrImage, Scene};
use mobivis_gpu::Gpu;
use mobivis_render::scene::{SceneEnvironment, SceneFrame, SceneRenderer, SceneView, ShadingPath, ToneMap};

use crate::errors::bad;
use crate::view::parse_vec3;

/// `mobivis render ar`.
#[derive(Debug, Args)]
pub(crate) struct RenderArArgs {
    /// The camera image to composite over (PNG or JPEG); the output has its size.
    #[arg(long, value_name = "PHOTO")]
    pub(crate) background: PathBuf,
    /// The light: a captured equirectangular .exr / .hdr (`mobivis capture`) or a `mobivis bake env` folder.
    #[arg(long, value_name = "ENV_OR_BAKED_DIR")]
    pub(crate) env: PathBuf,
    /// The virtual object (glTF, OBJ, PLY, OFF, Bézier teapot).
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// A `mobivis bake ao --per-vertex` folder for this model (else AO is traced now with --rays rays).
    #[arg(long, value_name = "BAKED_AO")]
    pub(crate) ao: Option<PathBuf>,
    /// Horizontal field of view of the photograph's camera, degrees.
    #[arg(long, default_value_t = 60.0)]
    pub(crate) camera_fov: f32,
    /// Where the object's base (the centre of its footprint) stands, in the camera frame (camera at the origin
    /// looking down −Z, +Y up); the ground plane is y = Y.
    #[arg(long, default_value = "0,-1,-3", allow_hyphen_values = true)]
    pub(crate) place: String,
    /// The object's largest side, in the same units.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) scale: f32,
    /// Exposure of the photograph relative to the environment's radiance.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) exposure: f32,
    /// Rays per vertex of AO traced now (without --ao) and per ground texel.
    #[arg(long, default_value_t = 128)]
    pub(crate) rays: u32,
    /// Output PNG.
    #[arg(short, long)]
    pub(crate) output: PathBuf,
}

/// The image-based light of an environment file or bake folder, its
/// radiance cube (for the ground's shadow) and, for a file, the panorama.
pub(crate) fn ar_environment(path: &Path) -> Result<(SceneEnvironment, Cubemap, Option<HdrImage>)> {
    if path.is_dir() {
        let env = crate::scene::load_environment(path)?;
        let radiance = env.ggx.level_cube(0);
        return Ok((env, radiance, None));
    }
    let img = crate::capture::read_panorama(path)?;
    let (env, radiance) = environment_of_panorama(&img);
    Ok((env, radiance, Some(img)))
}

/// The image-based light of a panorama baked on the CPU (SH9, GGX on a 64²
/// cube, the DFG table) and its radiance cube.
fn environment_of_panorama(img: &HdrImage) -> (SceneEnvironment, Cubemap) {
    use mobivis_bake::env as cpu;
    let cube = cpu::build_mips(&cpu::equirect_to_cubemap(img, 64));
    let env = SceneEnvironment {
        sh9: cpu::project_sh9_equirect(img),
        ggx: cpu::ggx_prefilter(&cube, 64, 5, 128),
        dfg: (64, cpu::dfg_lut(64, 128)),
    };
    (env, cube.level_cube(0))
}

/// What the AR showcase of `mobivis demo` measured.
pub(crate) struct DemoAr {
    /// Frames of the virtual scan (bursts included).
    pub(crate) frames: usize,
    /// Mean orientation error of the IMU and after the capture's alignment, degrees.
    pub(crate) orientation_deg: (f32, f32),
    /// Median |log2 error| of the captured map against the room.
    pub(crate) median_log2: f32,
    /// The files written: photograph, captured map, composite (and the
    /// room's true panorama, `ar-room-panorama.exr`).
    pub(crate) files: [PathBuf; 3],
}

/// The AR showcase of `mobivis demo`, with no files: a phone's scan of the
/// procedural room ([`mobivis_data::synthetic::room_panorama`]: 320×240
/// frames, 2° IMU noise, auto-exposure, HDR bursts), captured into a 512×256
/// map, then a generated cup on the room's floor lit by that map over a
/// "photograph" of the room taken at the first frame's exposure.
pub(crate) fn demo(gpu: &Gpu, out: &Path) -> Result<DemoAr> {
    use mobivis_bake::capture::synth::{SynthOptions, render_view, synth_capture};
    use mobivis_bake::capture::{CaptureOptions, capture_environment, median_log2_error, resample_equirect, scaled};
    use mobivis_data::capture::{FrameCamera, Pinhole, Response, orientation_error_deg};
    let room = mobivis_data::synthetic::room_panorama(2048);
    let synth = SynthOptions { width: 320, height: 240, burst_max: 6, ..SynthOptions::default() };
    let scan = synth_capture(&room, &synth);
    let frames: Vec<_> = scan.iter().map(|f| f.frame.clone()).collect();
    let r = capture_environment(&frames, &CaptureOptions { width: 512, height: 256, ..CaptureOptions::default() });
    let mean = |f: &dyn Fn(usize) -> f32| (0..scan.len()).map(f).sum::<f32>() / scan.len() as f32;
    let before = mean(&|j| orientation_error_deg(scan[j].true_orientation, scan[j].frame.camera.orientation));
    let after = mean(&|j| orientation_error_deg(scan[j].true_orientation, r.frames[j].orientation));
    // The capture is relative to its first frame's exposure.
    let e0 = scan[0].true_exposure / r.frames[0].exposure;
    let truth = resample_equirect(&room, 512, 256);
    let (median_log2, _) = median_log2_error(&scaled(&r.map, e0), &truth, Some(&r.coverage));
    let map_file = out.join("ar-room-captured.exr");
    mobivis_io::write_exr_rgb(&map_file, &r.map)?;
    mobivis_io::write_exr_rgb(&out.join("ar-room-panorama.exr"), &room)?;
    // The "photograph": the room from the capture point, level, exposed
    // like the first frame.
    let (w, h) = (640u32, 480u32);
    let camera = FrameCamera { orientation: glam::Quat::IDENTITY, pinhole: Pinhole::from_fov(w, h, 90.0) };
    let photo: Vec<u8> = render_view(&room, &camera, w, h)
        .iter()
        .flat_map(|c| {
            let [r, g, b] = c.map(|v| (Response::Srgb.encode((v * e0).clamp(0.0, 1.0)) * 255.0).round() as u8);
            [r, g, b, 255]
        })
        .collect();
    let photo_file = out.join("ar-room-photo.png");
    mobivis_io::write_png(&photo_file, w, h, &photo)?;
    let (env, radiance) = environment_of_panorama(&r.map);
    let fov_y = 2.0 * ((90f32.to_radians() * 0.5).tan() * h as f32 / w as f32).atan().to_degrees();
    let at = Placement {
        place: Vec3::new(0.3, mobivis_data::synthetic::ROOM_FLOOR_Y, -2.3),
        size: 0.8,
        fov_y_deg: fov_y,
        rays: 64,
    };
    let ar = prepare_ar(gpu, mobivis_data::synthetic::cup(96, 49), &env, &radiance, None, &at)?;
    let pipes = ar.renderer.pipelines(gpu, ShadingPath::Forward)?;
    let frame = SceneFrame { view: ar.view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
    let rendered = ar.renderer.render(gpu, &pipes, &frame, w, h)?;
    let composite_file = out.join("ar-room.png");
    mobivis_io::write_png(&composite_file, w, h, &ar.composite(&photo, &rendered, w, h))?;
    Ok(DemoAr {
        frames: frames.len(),
        orientation_deg: (before, after),
        median_log2,
        files: [photo_file, map_file, composite_file],
    })
}

/// Per-vertex AO of a `bake ao --per-vertex` folder, checked against the scene.
fn read_vertex_ao(dir: &Path, scene: &Scene) -> Result<Vec<Vec<f32>>> {
    let manifest_path = dir.join("manifest.json");
    let text = std::fs::read(&manifest_path).map_err(|e| bad(format!("{}: {e}", manifest_path.display())))?;
    let m: serde_json::Value =
        serde_json::from_slice(&text).map_err(|e| bad(format!("{}: not an AO bake: {e}", manifest_path.display())))?;
    if m["mode"] != "per-vertex" {
        return Err(bad(format!("{}: not a per-vertex AO bake (mode {})", manifest_path.display(), m["mode"])));
    }
    let bin = dir.join("vertex_ao.bin");
    let bytes = std::fs::read(&bin).map_err(|e| bad(format!("{}: {e}", bin.display())))?;
    let want: usize = scene.meshes.iter().map(|x| x.positions.len()).sum();
    if bytes.len() != 4 * want {
        return Err(bad(format!(
            "{}: holds {} values but the model has {want} vertices (baked for another model?)",
            bin.display(),
            bytes.len() / 4
        )));
    }
    let all: Vec<f32> =
        bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]).clamp(0.0, 1.0)).collect();
    let mut out = Vec::new();
    let mut at = 0;
    for mesh in &scene.meshes {
        out.push(all[at..at + mesh.positions.len()].to_vec());
        at += mesh.positions.len();
    }
    Ok(out)
}

/// Everything a frame of the AR composite needs.
pub(crate) struct ArScene {
    pub(crate) renderer: SceneRenderer,
    pub(crate) view: SceneView,
    pub(crate) bvh: Bvh,
    pub(crate) ground: GroundAo,
}

/// Where the object goes and how the frame is set up.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Placement {
    /// The object's base in the camera frame.
    pub(crate) place: Vec3,
    /// Its largest side.
    pub(crate) size: f32,
    /// The camera's vertical field of view, degrees.
    pub(crate) fov_y_deg: f32,
    /// Rays per vertex (AO traced now) and per ground texel.
    pub(crate) rays: u32,
}

/// Prepares the composite: the placed object with its AO on the GPU, its
/// BVH (coverage mask), and the ground's differential factor.
pub(crate) fn prepare_ar(
    gpu: &Gpu,
    mut scene: Scene,
    env: &SceneEnvironment,
    radiance: &Cubemap,
    ao: Option<Vec<Vec<f32>>>,
    at: &Placement,
) -> Result<ArScene> {
    let Placement { place, size, fov_y_deg, rays } = *at;
    mobivis_bake::ar::place_scene(&mut scene, place, size);
    let ao = match ao {
        Some(a) => a,
        None => vertex_ao(&scene, &AoBakeOptions { rays, ..Default::default() }),
    };
    let mut renderer = SceneRenderer::with_vertex_ao(gpu, &scene, Some(env), &ao)?;
    renderer.set_background(false);
    let b = scene.bounds();
    let half = 1.5 * (b.max.x - b.min.x).max(b.max.z - b.min.z);
    let c = Vec2::new(0.5 * (b.min.x + b.max.x), 0.5 * (b.min.z + b.max.z));
    let ground = ground_shadow(&scene, radiance, 128, place.y, c - Vec2::splat(half), c + Vec2::splat(half), rays);
    let view = SceneView { eye: Vec3::ZERO, target: Vec3::NEG_Z, up: Vec3::Y, fov_y_deg, near: 0.01, far: 1000.0 };
    Ok(ArScene { renderer, view, bvh: mobivis_bake::lightmap::scene_bvh(&scene), ground })
}

impl ArScene {
    /// The composite of `rendered` over `photo` ([`mobivis_bake::ar::composite`]).
    pub(crate) fn composite(&self, photo: &[u8], rendered: &[u8], w: u32, h: u32) -> Vec<u8> {
        let vp = self.view.projection(w as f32 / h as f32) * self.view.view_matrix();
        mobivis_bake::ar::composite(photo, rendered, w, h, vp.inverse(), &self.bvh, &self.ground)
    }
}

/// Runs `mobivis render ar`.
pub(crate) fn run(a: &RenderArArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    if !(10.0..=170.0).contains(&a.camera_fov) {
        return Err(bad(format!("--camera-fov {}: expected 10 to 170 degrees", a.camera_fov)));
    }
    if !(a.scale.is_finite() && a.scale > 0.0 && a.exposure.is_finite() && a.exposure > 0.0) {
        return Err(bad("--scale and --exposure must be positive"));
    }
    if !(1..=65_536).contains(&a.rays) {
        return Err(bad(format!("--rays {}: expected 1 to 65536", a.rays)));
    }
    let place = parse_vec3("--place", &a.place)?;
    if place.y >= 0.0 || place.z >= 0.0 {
        return Err(bad(format!(
            "--place {}: the object must stand below the camera (Y < 0) and in front of it (Z < 0)",
            a.place
        )));
    }
    let photo = image::open(&a.background)
        .map_err(|e| bad(format!("{}: cannot read the photograph: {e}", a.background.display())))?
        .to_rgba8();
    let (w, h) = photo.dimensions();
    if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
        return Err(bad(format!("{}: a {w}×{h} photograph is not 16 to 8192 pixels per side", a.background.display())));
    }
    let (env, radiance, _) = ar_environment(&a.env)?;
    let model = a.model.to_string_lossy().into_owned();
    let scene = crate::scene::load_model_file(&model, 16, "auto")?;
    let ao = match &a.ao {
        Some(dir) => Some(read_vertex_ao(dir, &scene)?),
        None => None,
    };
    let gpu = Gpu::from_env()?;
    let t_prep = Instant::now();
    let fov_y = 2.0 * ((a.camera_fov.to_radians() * 0.5).tan() * h as f32 / w as f32).atan().to_degrees();
    let at = Placement { place, size: a.scale, fov_y_deg: fov_y, rays: a.rays };
    let ar = prepare_ar(&gpu, scene, &env, &radiance, ao, &at)?;
    let prep_s = t_prep.elapsed().as_secs_f64();
    let pipes = ar.renderer.pipelines(&gpu, ShadingPath::Forward)?;
    let frame = SceneFrame { view: ar.view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: a.exposure };
    let t = Instant::now();
    let rendered = ar.renderer.render(&gpu, &pipes, &frame, w, h)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let out = ar.composite(photo.as_raw(), &rendered, w, h);
    mobivis_io::write_png(&a.output, w, h, &out)?;
    println!(
        "{}: {} triangles over {} ({w}×{h}) lit by {}: frame {ms:.1} ms, prepare (AO, ground shadow) {prep_s:.2} s; wrote {}",
        a.model.display(),
        ar.renderer.triangles,
        a.background.display(),
        a.env.display(),
        a.output.display()
    );
    Ok(())
}

/// `mobivis bench ar`.
#[derive(Debug, Args)]
pub(crate) struct BenchArArgs {
    /// Frame size WxH.
    #[arg(long, default_value = "1280x720")]
    pub(crate) size: String,
    /// Timed frames per model.
    #[arg(long, default_value_t = 10)]
    pub(crate) frames: u32,
    /// The light (a captured .exr / .hdr or a bake folder); default the procedural sky.
    #[arg(long)]
    pub(crate) env: Option<PathBuf>,
    /// Rays per vertex of the AO bake.
    #[arg(long, default_value_t = 64)]
    pub(crate) rays: u32,
    /// Frames of the capture timing (synth at 640×480 of the environment, then capture).
    #[arg(long, default_value_t = 24)]
    pub(crate) capture_frames: usize,
    /// The bench JSON (DESIGN.md) to this file.
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
}

/// Runs `mobivis bench ar`: the seed's table (cup ≈ 25.6K, teapot ≈ 15.7K,
/// dragon ≈ 200K triangles) as frame times of the AR composite's GPU pass
/// here, with the AO bake's time, and the capture's time per frame.
pub(crate) fn run_bench(a: &BenchArArgs) -> Result<()> {
    let (w, h) = crate::view::parse_size(&a.size)?;
    if !(1..=10_000).contains(&a.frames) || !(1..=65_536).contains(&a.rays) || !(2..=1000).contains(&a.capture_frames) {
        return Err(bad("--frames 1…10000, --rays 1…65536, --capture-frames 2…1000"));
    }
    let (env, radiance, pano) = match &a.env {
        Some(p) => ar_environment(p)?,
        None => {
            let sky = mobivis_data::synthetic::sky(512);
            let e = crate::scene::default_environment();
            let r = e.ggx.level_cube(0);
            (e, r, Some(sky))
        }
    };
    let data = crate::errors::datasets()?;
    let mut models: Vec<(String, Scene)> = vec![("cup".into(), mobivis_data::synthetic::cup(160, 81))];
    for (name, file) in [("teapot", "meshes/teapot.bez"), ("dragon", "meshes/dragon_vrip_res2.ply.gz")] {
        match data.as_ref().map(|d| d.join(file)) {
            Some(p) if p.exists() => {
                models.push((name.into(), crate::scene::load_model_file(&p.to_string_lossy(), 16, "auto")?))
            }
            Some(p) => eprintln!("{name}: skipped ({} not found)", p.display()),
            None => eprintln!("{name}: skipped (no datasets; set MOBIVIS_DATA)"),
        }
    }
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities();
    let photo = vec![128u8; (w * h * 4) as usize];
    let fov_y = 2.0 * ((60f32.to_radians() * 0.5).tan() * h as f32 / w as f32).atan().to_degrees();
    let target = mobivis_gpu::OffscreenTarget::new(&gpu, w, h, "bench ar frame")?;
    let mut runs = Vec::new();
    println!(
        "{:<8} {:>10} {:>9} {:>9} {:>10} {:>12}",
        "model", "triangles", "ms p50", "fps", "bake AO s", "composite ms"
    );
    for (name, scene) in models {
        let t = Instant::now();
        let mut placed = scene.clone();
        mobivis_bake::ar::place_scene(&mut placed, Vec3::new(0.0, -1.0, -3.0), 1.0);
        let ao = vertex_ao(&placed, &AoBakeOptions { rays: a.rays, ..Default::default() });
        let bake_s = t.elapsed().as_secs_f64();
        let at = Placement { place: Vec3::new(0.0, -1.0, -3.0), size: 1.0, fov_y_deg: fov_y, rays: a.rays };
        let ar = prepare_ar(&gpu, scene, &env, &radiance, Some(ao), &at)?;
        let pipes = ar.renderer.pipelines(&gpu, ShadingPath::Forward)?;
        let frame = SceneFrame { view: ar.view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
        for _ in 0..2 {
            ar.renderer.render_into(&gpu, &pipes, &frame, &target)?;
            gpu.wait()?;
        }
        let mut ms = Vec::new();
        for _ in 0..a.frames {
            let t = Instant::now();
            ar.renderer.render_into(&gpu, &pipes, &frame, &target)?;
            gpu.wait()?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        let rendered = ar.renderer.render(&gpu, &pipes, &frame, w, h)?;
        let t = Instant::now();
        let _ = ar.composite(&photo, &rendered, w, h);
        let composite_ms = t.elapsed().as_secs_f64() * 1e3;
        let p50 = crate::bench::percentile(&ms, 0.5);
        println!(
            "{name:<8} {:>10} {p50:>9.1} {:>9.1} {bake_s:>10.2} {composite_ms:>12.0}",
            ar.renderer.triangles,
            1000.0 / p50
        );
        runs.push(serde_json::json!({"name": format!("mobivis/{name}"), "triangles": ar.renderer.triangles,
            "ms_p50": p50, "ms_p95": crate::bench::percentile(&ms, 0.95), "fps": 1000.0 / p50, "frames": a.frames,
            "bake_ao_s": bake_s, "ao_rays": a.rays, "composite_cpu_ms": composite_ms}));
    }
    if let Some(pano) = pano {
        use mobivis_bake::capture::synth::{SynthOptions, synth_capture};
        let s = synth_capture(&pano, &SynthOptions { frames: Some(a.capture_frames), ..SynthOptions::default() });
        let frames: Vec<_> = s.into_iter().map(|f| f.frame).collect();
        let t = Instant::now();
        let r = mobivis_bake::capture::capture_environment(&frames, &mobivis_bake::capture::CaptureOptions::default());
        let ms = t.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
        println!(
            "capture: {} frames of 640×480 → 1024×512 in {ms:.0} ms per frame (coverage {:.0} %)",
            frames.len(),
            100.0 * r.coverage_fraction
        );
        runs.push(serde_json::json!({"name": "mobivis/capture", "ms_per_frame": ms, "frames": frames.len(),
            "frame_size": [640, 480], "map_size": [1024, 512], "coverage": r.coverage_fraction}));
    }
    println!("seed (Kán et al. 2015, a 2015 phone): cup 25.6K 29 fps, teapot 15.7K 30 fps, dragon 229K 13 fps");
    if let Some(p) = &a.json {
        crate::bench::write_bench_json(p, "ar", caps, "cup, teapot, dragon", runs)?;
    }
    Ok(())
}
