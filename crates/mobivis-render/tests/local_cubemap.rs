//! The GPU's local-cubemap shadows against their CPU twin
//! (`mobivis_data::local_cubemap`): the built-in room rendered with and
//! without the cubemap; their ratio is the light's visibility per pixel,
//! which must match the CPU lookup at the surface point the pixel shows,
//! forward and deferred alike.

#[path = "support/room.rs"]
mod support;

use glam::Vec3;
use mobivis_bake::local_cubemap::{SceneTracer, bake_local_cubemap};
use mobivis_data::gbuffer::{GBufferLayout, NormalEncoding};
use mobivis_gpu::test_gpu;
use mobivis_render::scene::{PointLight, SceneFrame, SceneRenderer, ShadingPath, ToneMap};
use support::{room_camera, srgb_to_linear};

const W: u32 = 160;
const H: u32 = 100;

#[test]
fn gpu_lookup_matches_the_cpu_twin() {
    let Some(gpu) = test_gpu() else { return };
    let room = mobivis_data::synthetic::shadow_room(true, false);
    let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 64);
    let (view, camera) = room_camera(&room);
    // Dim enough that nothing clips: the ratio of the two renders is then
    // the visibility.
    let points = [PointLight {
        position: room.light,
        intensity: Vec3::splat(0.5 * (room.light - room.capture).length_squared()),
        radius: room.light_radius,
    }];
    let frame = SceneFrame { view, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
    let plain = SceneRenderer::new(&gpu, &room.statics, None).unwrap();
    let mut shadowed = SceneRenderer::new(&gpu, &room.statics, None).unwrap();
    shadowed.set_local_cubemap(&gpu, &cube).unwrap();
    // The CPU twin at the surface point behind each pixel centre.
    let tracer = SceneTracer::new(&room.statics, &[]);
    let want: Vec<Option<f32>> = camera
        .pixel_rays(W, H)
        .into_iter()
        .map(|d| {
            let (t, _, _) = tracer.nearest(view.eye, d)?;
            Some(cube.visibility(view.eye + t * d, room.light, room.light_radius))
        })
        .collect();
    for path in [
        ShadingPath::Forward,
        ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals: NormalEncoding::Oct },
    ] {
        let (pa, pb) = (plain.pipelines(&gpu, path).unwrap(), shadowed.pipelines(&gpu, path).unwrap());
        let a = plain.render(&gpu, &pa, &frame, W, H).unwrap();
        let b = shadowed.render(&gpu, &pb, &frame, W, H).unwrap();
        let mut errs = Vec::new();
        let (mut lit, mut dark) = (0, 0);
        for (i, w) in want.iter().enumerate() {
            let (Some(w), true) = (w, a[4 * i + 1] > 60) else { continue };
            let ratio = srgb_to_linear(b[4 * i + 1]) / srgb_to_linear(a[4 * i + 1]);
            errs.push((ratio - w).abs());
            if *w > 0.9 {
                lit += 1;
            } else if *w < 0.1 {
                dark += 1;
            }
        }
        errs.sort_by(f32::total_cmp);
        let mean = errs.iter().sum::<f32>() / errs.len() as f32;
        let p95 = errs[errs.len() * 95 / 100];
        println!(
            "{path}: {} pixels ({lit} lit, {dark} shadowed): |GPU − CPU| mean {mean:.4}, p95 {p95:.4}",
            errs.len()
        );
        assert!(lit > 200 && dark > 200, "{path}: the view must show light and shadow ({lit} lit, {dark} dark)");
        assert!(mean < 0.01 && p95 < 0.05, "{path}: |GPU − CPU| mean {mean}, p95 {p95}");
    }
}

/// Local-corrected reflections on a mirror floor (white metal, roughness
/// 0) against the CPU twin's lookup at the surface point of each floor
/// pixel, forward and deferred: no light and no environment, so the floor's
/// colour is the reflection alone.
#[test]
fn gpu_reflections_match_the_cpu_twin() {
    let Some(gpu) = test_gpu() else { return };
    let room = mobivis_data::synthetic::shadow_room(true, false);
    let mut scene = room.statics.clone();
    let floor = &mut scene.materials[1];
    floor.base_color = glam::Vec4::ONE;
    floor.metallic = 1.0;
    floor.roughness = 0.0;
    let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 64);
    let (view, camera) = room_camera(&room);
    let frame = SceneFrame { view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
    let mut r = SceneRenderer::new(&gpu, &scene, None).unwrap();
    r.set_local_cubemap(&gpu, &cube).unwrap();
    r.set_local_reflections(true);
    let tracer = SceneTracer::new(&room.statics, &[]);
    // The shader clamps roughness to 0.03.
    let lod = cube.reflection_lod(0.03);
    let want: Vec<Option<f32>> = camera
        .pixel_rays(W, H)
        .into_iter()
        .map(|d| {
            let h = tracer.hit(view.eye, d, f32::INFINITY).filter(|h| h.normal.y > 0.99)?;
            let p = view.eye + h.t * d;
            let r = d - 2.0 * d.dot(h.normal) * h.normal;
            Some(cube.reflection(p, r, lod)?.0[1])
        })
        .collect();
    for path in [
        ShadingPath::Forward,
        ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals: NormalEncoding::Oct },
    ] {
        let pipes = r.pipelines(&gpu, path).unwrap();
        let got = r.render(&gpu, &pipes, &frame, W, H).unwrap();
        let mut errs: Vec<f32> =
            want.iter().enumerate().filter_map(|(i, w)| Some((srgb_to_linear(got[4 * i + 1]) - (*w)?).abs())).collect();
        errs.sort_by(f32::total_cmp);
        let mean = errs.iter().sum::<f32>() / errs.len() as f32;
        let p95 = errs[errs.len() * 95 / 100];
        let bright = want.iter().flatten().filter(|&&v| v > 0.3).count();
        println!(
            "{path}: {} floor pixels ({bright} reflect a wall): |GPU − CPU| mean {mean:.4}, p95 {p95:.4}",
            errs.len()
        );
        assert!(errs.len() > 3000 && bright > 1000, "{path}: the view must show the floor reflecting the walls");
        assert!(mean < 0.01 && p95 < 0.05, "{path}: |GPU − CPU| mean {mean}, p95 {p95}");
    }
}
