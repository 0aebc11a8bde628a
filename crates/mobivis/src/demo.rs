//! `mobivis demo`: the built-in datasets in every mode, with no files at all.

use std::path::Path;

use anyhow::{Context, Result};
use mobivis_data::{RenderMode, TransferFunction, Volume, synthetic};
use mobivis_gpu::Gpu;

use crate::render::GpuVolume;
use crate::view::{ViewArgs, parse_size, prepare};

/// Transfer function of the Shepp–Logan phantom (values in tenths): faint
/// skull and brain, opaque small features.
const SHEPP_LOGAN_TF: &str = r#"{"name": "phantom", "source": "mobivis demo", "units": "value",
  "color": [[0, 0, 0, 0], [200, 0.35, 0.45, 0.8], [300, 1, 0.55, 0.15], [1000, 1, 1, 1]],
  "opacity": [[0, 0], [150, 0], [200, 0.015], [260, 0.015], [300, 0.5], [400, 0.02], [1000, 0.04]]}"#;

/// Transfer function of the Marschner–Lobb signal: a shell around 0.5.
const MARSCHNER_LOBB_TF: &str = r#"{"name": "ml", "source": "mobivis demo", "units": "value",
  "color": [[0, 0.1, 0.2, 0.6], [0.5, 0.9, 0.6, 0.2], [1, 1, 1, 0.9]],
  "opacity": [[0, 0], [0.42, 0], [0.5, 0.35], [1, 0.5]]}"#;

struct Dataset {
    name: &'static str,
    volume: Volume,
    tf: &'static str,
    iso: f32,
}

pub(crate) fn run(out: &Path, size: &str) -> Result<()> {
    parse_size(size)?;
    let gpu = Gpu::from_env()?;
    let c = gpu.capabilities();
    println!("mobivis demo on {} ({}, tier {})", c.adapter, c.backend, c.tier);
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    let sets = [
        Dataset { name: "shepp-logan", volume: synthetic::shepp_logan(128), tf: SHEPP_LOGAN_TF, iso: 250.0 },
        Dataset { name: "marschner-lobb", volume: synthetic::marschner_lobb(64), tf: MARSCHNER_LOBB_TF, iso: 0.5 },
    ];
    println!(
        "\n{:<16} {:<10} {:>9} {:>9} {:>9} {:>10}  file",
        "dataset", "mode", "size", "GPU ms", "wall ms", "samples"
    );
    for d in &sets {
        let gv = GpuVolume::new(&gpu, &d.volume, &Default::default(), crate::render::Renderer::Raycast, None)?;
        let tf = TransferFunction::from_json(d.tf).map_err(|e| anyhow::anyhow!("built-in {}: {e}", d.name))?;
        for mode in RenderMode::ALL {
            let args = ViewArgs {
                mode,
                tf_value: (!mode.is_greyscale()).then(|| tf.clone()),
                preset: mode.is_greyscale().then(|| "mip-grey".to_string()),
                // MinIP keeps its object threshold (Otsu's): the built-in
                // iso value is the surface the iso image shows.
                iso: (mode == RenderMode::Iso).then_some(d.iso),
                size: Some(size.to_string()),
                ..Default::default()
            };
            let p = prepare(&d.volume, gv.geometry(), &args)?;
            let (px, stats) = gv.render(&gpu, &d.volume, &p.settings, true)?;
            let file = out.join(format!("{}-{}.png", d.name, mode.name()));
            mobivis_io::write_png(&file, p.settings.width, p.settings.height, &px)?;
            let gpu_ms = stats.gpu_ms().map(|m| format!("{m:.1}")).unwrap_or_else(|| "–".into());
            println!(
                "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10.2e}  {}",
                d.name,
                mode.name(),
                format!("{}x{}", p.settings.width, p.settings.height),
                gpu_ms,
                stats.wall_ms,
                stats.samples.unwrap_or(0) as f64,
                file.display()
            );
        }
    }
    // Image-based lighting: bake the procedural sky on the GPU, then the
    // sphere check image lit by what was written.
    let t = std::time::Instant::now();
    let params = crate::env::BakeParams {
        size: 128,
        mips: 5,
        samples: 256,
        phong: vec![1.0, 8.0, 32.0, 128.0, 512.0],
        ggx: true,
        lambert: true,
        sh_window: true,
        irradiance_size: 32,
        dfg_size: 64,
    };
    let input = crate::env::cube_of(mobivis_io::EnvSource::Equirect(crate::env::demo_sky()), params.size);
    let baked = crate::env::bake(&input, &params, Some(&gpu))?;
    let env_dir = out.join("env-sky");
    crate::env::write(&env_dir, &baked, &params, mobivis_io::Ktx2Format::Rgba16Float, "procedural sky")?;
    let (w, h, px) = crate::env::render_bake_dir(&env_dir, 768)?;
    let spheres = out.join("env-sky-spheres.png");
    mobivis_io::write_png(&spheres, w, h, &px)?;
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} (+ {})",
        "sky (IBL bake)",
        "spheres",
        format!("{w}x{h}"),
        "–",
        t.elapsed().as_secs_f64() * 1e3,
        "–",
        spheres.display(),
        env_dir.display()
    );
    // A lit model: the built-in spheres, deferred (metallic128) and forward,
    // lit by the sky just baked.
    let t = std::time::Instant::now();
    let scene = synthetic::material_spheres();
    let env = crate::scene::load_environment(&env_dir)?;
    let renderer = mobivis_render::scene::SceneRenderer::new(&gpu, &scene, Some(&env))?;
    let view = mobivis_render::scene::SceneView::orbit(&scene.bounds(), 20.0, 18.0, 0.8);
    let lights = crate::scene::lights(&crate::scene::SceneArgs {
        model: crate::scene::BUILTIN_SPHERES.into(),
        env: None,
        camera: String::new(),
        tonemap: "aces".into(),
        exposure: 1.0,
        no_sun: false,
        subdivisions: 16,
        up: "auto".into(),
        lightmaps: None,
        point_light: Vec::new(),
        lightmap_size: 64,
        lightmap_samples: 128,
    });
    let (sw, sh) = (768, 432);
    let mut images = Vec::new();
    for (name, path) in [
        (
            "deferred-metallic128",
            mobivis_render::scene::ShadingPath::Deferred {
                layout: mobivis_data::GBufferLayout::Metallic128,
                normals: mobivis_data::NormalEncoding::Oct,
            },
        ),
        ("forward", mobivis_render::scene::ShadingPath::Forward),
    ] {
        let pipes = renderer.pipelines(&gpu, path)?;
        let frame = mobivis_render::scene::SceneFrame {
            view,
            lights: &lights,
            points: &[],
            tonemap: mobivis_render::scene::ToneMap::Aces,
            exposure: 1.0,
        };
        let px = renderer.render(&gpu, &pipes, &frame, sw, sh)?;
        let file = out.join(format!("scene-spheres-{name}.png"));
        mobivis_io::write_png(&file, sw, sh, &px)?;
        images.push((file, px));
    }
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} (PSNR {:.1} dB vs {})",
        "spheres (mesh)",
        "deferred",
        format!("{sw}x{sh}"),
        "–",
        t.elapsed().as_secs_f64() * 1e3,
        renderer.triangles,
        images[0].0.display(),
        mobivis_bake::metrics::psnr_rgb8(&images[0].1, &images[1].1),
        images[1].0.display()
    );
    // Ambient occlusion of the same view: the ray-traced reference, then
    // each algorithm optimized for a phone (half resolution, 8–16 Poisson
    // samples, separable bilateral filter), with its error.
    let (aw, ah) = (384, 216);
    let t = std::time::Instant::now();
    let radius = 0.05 * scene.bounds().size().length();
    let ao_scene = crate::ao::AoScene { scene, view, radius };
    let reference = crate::ao::reference(&ao_scene, aw, ah, 256);
    let file = out.join("ao-spheres-reference.png");
    mobivis_io::write_png(&file, aw, ah, &crate::ao::grey(reference.iter().map(|v| v.unwrap_or(1.0))))?;
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {}",
        "spheres (AO)",
        "ray-traced",
        format!("{aw}x{ah}"),
        "–",
        t.elapsed().as_secs_f64() * 1e3,
        renderer.triangles,
        file.display()
    );
    let target = mobivis_gpu::OffscreenTarget::new(&gpu, aw, ah, "demo ao frame")?;
    let algos = mobivis_render::ao::AoAlgorithm::ALL;
    for &algo in algos {
        let t = std::time::Instant::now();
        let settings = mobivis_render::ao::AoSettings::optimized(algo, radius);
        let ao = mobivis_render::ao::AoRenderer::new(&gpu, &renderer, &settings, &crate::ao::kernels_for(&settings))?;
        let (values, px) = crate::ao::render_frames(&gpu, &renderer, &ao, &ao_scene.view, &target, 1)?;
        let file = out.join(format!("ao-spheres-{algo}.png"));
        mobivis_io::write_png(&file, aw, ah, &px)?;
        println!(
            "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} (PSNR {:.1} dB vs the reference)",
            "spheres (AO)",
            algo.name(),
            format!("{aw}x{ah}"),
            "–",
            t.elapsed().as_secs_f64() * 1e3,
            renderer.triangles,
            file.display(),
            mobivis_bake::ao::access_error(&values, &reference).psnr
        );
    }
    // AR: a phone's scan of a procedural room captured into an HDR map,
    // then a cup lit by it, composited over a photograph of the room.
    let t = std::time::Instant::now();
    let ar = crate::ar::demo(&gpu, out)?;
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} (scan of {} frames: orientation {:.2}° → {:.2}°, map median |log2 error| {:.3}; {}, {})",
        "room (AR)",
        "composite",
        "640x480",
        "–",
        t.elapsed().as_secs_f64() * 1e3,
        "–",
        ar.files[2].display(),
        ar.frames,
        ar.orientation_deg.0,
        ar.orientation_deg.1,
        ar.median_log2,
        ar.files[0].display(),
        ar.files[1].display()
    );
    // Soft shadows in the built-in room: each technique, and the ray-traced light.
    let room = crate::room::demo(&gpu, out)?;
    for (t, file, ms) in &room.files {
        let what = match t {
            crate::room::Technique::Cubemap => "static local cubemap, one fetch: the moving ball casts nothing",
            crate::room::Technique::Pcf => "shadow map of every mesh, PCF 5×5",
            crate::room::Technique::Pcss => "shadow map of every mesh, PCSS",
            crate::room::Technique::Hybrid => "cubemap for the room, PCSS shadow map of the ball",
            crate::room::Technique::RayTraced => "the reference: 64 rays per pixel on the CPU",
        };
        println!(
            "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} ({what})",
            "room (shadows)",
            t.name(),
            "320x200",
            "–",
            ms,
            "–",
            file.display()
        );
    }
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9.1} {:>10}  {} (hybrid on a polished floor, local-corrected reflections from the same cubemap)",
        "room (shadows)",
        "reflect",
        "320x200",
        "–",
        room.reflections.1,
        "–",
        room.reflections.0.display()
    );
    println!(
        "{:<16} {:<10} {:>9} {:>9} {:>9} {:>10}  {} (a second interior for render room / bench shadows)",
        "gallery",
        "glTF",
        "–",
        "–",
        "–",
        "–",
        room.gallery.display()
    );
    println!("\nwrote {} images to {}", sets.len() * RenderMode::ALL.len() + 13 + algos.len(), out.display());
    Ok(())
}
