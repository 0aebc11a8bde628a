//! Deferred shading (every G-buffer layout × normal encoding the tier
//! holds) against the forward reference with the same material model and
//! the same shading code: PSNR ≥ 40 dB on the built-in spheres and on the
//! real models of `$MOBIVIS_DATA/meshes` (skipped without them, required
//! when `CI=true`). Failures write both images and the difference to
//! `target/test-failures/`.

use std::path::PathBuf;

use glam::Vec3;
use mobivis_data::gbuffer::{GBufferLayout, NormalEncoding};
use mobivis_data::mesh::Scene;
use mobivis_gpu::{GpuError, test_gpu};
use mobivis_render::scene::{
    DirectionalLight, SceneEnvironment, SceneFrame, SceneRenderer, SceneView, ShadingPath, ToneMap,
};

#[path = "support/data.rs"]
mod data;
use data::data_dir;

const W: u32 = 192;
const H: u32 = 144;

/// The procedural sky, baked small on the CPU (GGX 32², 5 mips; DFG 32²).
fn environment() -> SceneEnvironment {
    use mobivis_bake::env as cpu;
    let cube = cpu::build_mips(&cpu::equirect_to_cubemap(&mobivis_data::synthetic::sky(256), 32));
    SceneEnvironment {
        sh9: cpu::project_sh9(&cube),
        ggx: cpu::ggx_prefilter(&cube, 32, 5, 64),
        dfg: (32, cpu::dfg_lut(32, 64)),
    }
}

fn models() -> Vec<(String, Scene)> {
    let mut out = vec![("spheres".to_string(), mobivis_data::synthetic::material_spheres())];
    if let Some(dir) = data_dir("meshes") {
        let m = dir.join("meshes");
        let opts = mobivis_io::MeshOptions { teapot_subdivisions: 8, ..Default::default() };
        for f in [
            "dragon_vrip_res3.ply.gz",
            "teapot.bez",
            "gltf/BoxTextured-glTF/BoxTextured.gltf",
            "gltf/2CylinderEngine-glTF-Binary/2CylinderEngine.glb",
        ] {
            let scene = mobivis_io::read_mesh(&m.join(f), &opts).unwrap_or_else(|e| panic!("{e}"));
            out.push((f.to_string(), scene));
        }
    }
    out
}

fn write_failure(name: &str, a: &[u8], b: &[u8]) {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../target/test-failures"));
    let _ = std::fs::create_dir_all(&dir);
    let safe = name.replace(['/', ' '], "_");
    for (suffix, px) in
        [("forward", a.to_vec()), ("deferred", b.to_vec()), ("diff", mobivis_bake::metrics::diff_image(a, b, 8))]
    {
        let _ = mobivis_io::write_png(&dir.join(format!("{safe}-{suffix}.png")), W, H, &px);
    }
}

#[test]
fn deferred_matches_forward_on_every_layout() {
    let Some(gpu) = test_gpu() else { return };
    let env = environment();
    let lights =
        [DirectionalLight { direction: Vec3::new(0.5, 0.8, 0.3).normalize(), color: Vec3::new(2.0, 1.9, 1.7) }];
    let mut ran = 0;
    let mut all: Vec<(String, Scene, Vec<Option<mobivis_data::mesh::Lightmap>>)> =
        models().into_iter().map(|(n, s)| (n, s, Vec::new())).collect();
    // The spheres again with baked lightmaps (static diffuse through the light accumulation).
    let spheres = mobivis_data::synthetic::material_spheres();
    let sky = env.ggx.level_cube(0);
    let suns = [mobivis_bake::lightmap::BakeSun { direction: lights[0].direction, color: lights[0].color }];
    let opts = mobivis_bake::lightmap::LightmapOptions { size: 16, samples: 32, ..Default::default() };
    let maps = mobivis_bake::lightmap::bake_lightmaps(&spheres, &sky, &suns, &opts);
    all.push(("spheres with lightmaps".into(), spheres, maps));
    for (name, scene, maps) in all {
        let r = SceneRenderer::with_lightmaps(&gpu, &scene, Some(&env), &maps, Default::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let view = SceneView::orbit(&scene.bounds(), 35.0, 25.0, 1.1);
        // A warm point light above and in front of the model, as bright at the model as the key light.
        let b = scene.bounds();
        let points = [mobivis_render::scene::PointLight {
            position: b.center() + Vec3::new(-0.3, 0.6, 0.5) * b.size().length(),
            intensity: Vec3::new(1.5, 1.0, 0.6) * b.size().length_squared() * 0.5,
            radius: 0.0,
        }];
        let forward = r.pipelines(&gpu, ShadingPath::Forward).unwrap();
        let frame = SceneFrame { view, lights: &lights, points: &points, tonemap: ToneMap::Aces, exposure: 1.0 };
        let reference = r.render(&gpu, &forward, &frame, W, H).unwrap();
        let lit = reference.chunks(4).filter(|p| p[0] > 8 || p[1] > 8 || p[2] > 8).count();
        assert!(lit > (W * H / 4) as usize, "{name}: the forward image is mostly black ({lit} lit pixels)");
        for layout in GBufferLayout::ALL {
            for normals in [NormalEncoding::Rgb, NormalEncoding::Oct] {
                let path = ShadingPath::Deferred { layout, normals };
                let pipes = match r.pipelines(&gpu, path) {
                    Ok(p) => p,
                    Err(GpuError::Unsupported(why)) => {
                        println!("{name}: {path} skipped: {why}");
                        continue;
                    }
                    Err(e) => panic!("{name}: {path}: {e}"),
                };
                let img = r.render(&gpu, &pipes, &frame, W, H).unwrap();
                let psnr = mobivis_bake::metrics::psnr_rgb8(&reference, &img);
                println!("{name}: {path}: PSNR {psnr:.1} dB vs forward ({} triangles)", r.triangles);
                if psnr < 40.0 {
                    write_failure(&format!("{name}-{layout}-{normals}"), &reference, &img);
                }
                assert!(psnr >= 40.0, "{name}: {path}: PSNR {psnr:.1} dB < 40 dB against the forward reference");
                ran += 1;
            }
        }
    }
    assert!(ran >= 4, "only {ran} deferred configurations ran");
}

/// A square facing the camera, at depth `z`, covering the whole view.
fn wall(z: f32) -> mobivis_data::mesh::Mesh {
    let p =
        [Vec3::new(-50.0, -50.0, z), Vec3::new(50.0, -50.0, z), Vec3::new(50.0, 50.0, z), Vec3::new(-50.0, 50.0, z)];
    let mut m = mobivis_data::mesh::Mesh::new("wall", p.to_vec(), vec![0, 1, 2, 0, 2, 3]);
    m.normals = vec![Vec3::Z; 4];
    m
}

/// The counting pass against closed forms: two full-screen walls cover
/// every pixel; drawn far first, both write (overdraw 2); drawn near
/// first, the far one fails the depth test (overdraw 1); both are
/// rasterized either way. And the traffic model adds up per pass.
#[test]
fn coverage_counts_fragments_and_overdraw_exactly() {
    let Some(gpu) = test_gpu() else { return };
    let view = SceneView {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: 0.1,
        far: 100.0,
    };
    let (w, h) = (64u32, 48u32);
    let px = (w * h) as u64;
    for (order, written) in [([-1.0f32, 1.0], 2 * px), ([1.0, -1.0], px)] {
        let scene =
            Scene { meshes: order.iter().map(|&z| wall(z)).collect(), materials: Vec::new(), textures: Vec::new() };
        let r = SceneRenderer::new(&gpu, &scene, None).unwrap();
        let c = r.coverage(&gpu, &view, w, h).unwrap();
        assert_eq!((c.covered, c.fragments, c.rasterized), (px, written, 2 * px), "walls at z = {order:?}");
        let pipes = r
            .pipelines(&gpu, ShadingPath::Deferred { layout: GBufferLayout::Fat, normals: NormalEncoding::Oct })
            .unwrap();
        let t = mobivis_render::scene::traffic(&pipes, &c);
        let written_bytes: u64 = t.iter().map(|p| p.bytes_written).sum();
        // geometry: 24 colour bytes + 4 depth per written fragment; lighting 8 and tonemap 4 per pixel.
        assert_eq!(written_bytes, 28 * written + 12 * px, "{t:?}");
    }
}

/// Lightmaps on the GPU against the closed form: a floor facing the camera
/// with a constant lightmap of irradiance E, base colour 0.5, no
/// environment and no lights reflects exactly 0.5 / π · E; with no tone
/// mapping the pixel is its sRGB encoding. Every path and both lightmap
/// encodings (RGBM's alpha quantization adds at most one step).
#[test]
fn lightmaps_decode_to_the_closed_form_on_every_path() {
    use mobivis_data::mesh::{Lightmap, Material};
    use mobivis_render::scene::LightmapFormat;
    let Some(gpu) = test_gpu() else { return };
    let mut floor = wall(0.0);
    floor.uv1 = Some(vec![glam::Vec2::ZERO, glam::Vec2::X, glam::Vec2::ONE, glam::Vec2::Y]);
    let material = Material {
        base_color: glam::Vec4::new(0.5, 0.5, 0.5, 1.0),
        metallic: 0.0,
        roughness: 0.6,
        ..Default::default()
    };
    floor.material = Some(0);
    let scene = Scene { meshes: vec![floor], materials: vec![material], textures: Vec::new() };
    let e = [0.8 * std::f32::consts::PI, 0.4 * std::f32::consts::PI, 0.1 * std::f32::consts::PI];
    let maps = vec![Some(Lightmap { width: 4, height: 4, texels: vec![e; 16] })];
    let view = SceneView {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: 0.1,
        far: 100.0,
    };
    let frame = SceneFrame { view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
    let want = [0.4f32, 0.2, 0.05].map(|c| (mobivis_bake::gbuffer::linear_to_srgb(c) * 255.0).round() as i32);
    for format in [LightmapFormat::Rgbm, LightmapFormat::Rgb9e5] {
        let r = SceneRenderer::with_lightmaps(&gpu, &scene, None, &maps, format).unwrap();
        assert_eq!(r.lightmapped, 1);
        let mut paths = vec![ShadingPath::Forward];
        for layout in GBufferLayout::ALL {
            paths.push(ShadingPath::Deferred { layout, normals: NormalEncoding::Oct });
        }
        for path in paths {
            let pipes = match r.pipelines(&gpu, path) {
                Ok(p) => p,
                Err(GpuError::Unsupported(why)) => {
                    println!("{path}: skipped: {why}");
                    continue;
                }
                Err(e) => panic!("{path}: {e}"),
            };
            let px = r.render(&gpu, &pipes, &frame, 32, 24).unwrap();
            for p in px.chunks(4) {
                // ≤ 2 codes: one from RGBM's or RGB9E5's quantization, one from the
                // 10-bit light accumulation of the compact layouts.
                for c in 0..3 {
                    assert!((p[c] as i32 - want[c]).abs() <= 2, "{format:?} {path}: pixel {p:?}, want {want:?}");
                }
            }
        }
    }
}
