//! The GPU's shadow maps (PCF, PCSS, and the hybrid with the local cubemap)
//! against ray-traced visibility on the CPU: the built-in room with its
//! ball, rendered with the renderer's visibility output, compared pixel by
//! pixel with the fraction of the light each pixel's surface point sees.

#[path = "support/room.rs"]
mod support;

use glam::Vec3;
use mobivis_bake::local_cubemap::{SceneTracer, area_light_visibility, bake_local_cubemap, occluders};
use mobivis_data::gbuffer::{GBufferLayout, NormalEncoding};
use mobivis_gpu::test_gpu;
use mobivis_render::scene::{
    PointLight, SceneFrame, SceneRenderer, ShadingPath, ShadowFilter, ShadowMapSettings, ToneMap,
};
use support::{room_camera, srgb_to_linear};

const W: u32 = 160;
const H: u32 = 100;

/// Mean |GPU − reference| over the pixels with a reference, and the
/// fraction of them off by more than a half.
fn compare(gpu_px: &[u8], want: &[Option<f32>]) -> (f32, f32) {
    let (mut sum, mut bad, mut n) = (0.0f32, 0usize, 0usize);
    for (i, w) in want.iter().enumerate() {
        let Some(w) = w else { continue };
        let e = (srgb_to_linear(gpu_px[4 * i]) - w).abs();
        sum += e;
        bad += (e > 0.5) as usize;
        n += 1;
    }
    (sum / n as f32, bad as f32 / n as f32)
}

#[test]
fn shadow_maps_match_ray_traced_visibility() {
    let Some(gpu) = test_gpu() else { return };
    let room = mobivis_data::synthetic::shadow_room(true, false);
    let mut scene = room.statics.clone();
    let ball = scene.meshes.len();
    scene.meshes.extend(room.dynamics.iter().cloned());
    let (view, camera) = room_camera(&room);
    // The references at the surface point behind each pixel centre that
    // faces the light: a point light's visibility (one ray) and the
    // spherical light's (256 rays).
    let tracer = SceneTracer::new(&room.statics, &room.dynamics);
    let occ = occluders(&room.statics, &room.dynamics);
    let (mut hard, mut soft) = (Vec::new(), Vec::new());
    for d in camera.pixel_rays(W, H) {
        let hit =
            tracer.hit(view.eye, d, f32::INFINITY).filter(|h| h.normal.dot(room.light - (view.eye + h.t * d)) > 0.0);
        let Some(h) = hit else {
            hard.push(None);
            soft.push(None);
            continue;
        };
        let p = view.eye + h.t * d;
        hard.push(Some(area_light_visibility(&occ, p, h.normal, room.light, 1e-4, 1)));
        soft.push(Some(area_light_visibility(&occ, p, h.normal, room.light, room.light_radius, 256)));
    }
    let lit = hard.iter().flatten().filter(|&&v| v > 0.5).count();
    let dark = hard.iter().flatten().filter(|&&v| v < 0.5).count();
    assert!(lit > 1000 && dark > 1000, "the view must show light and shadow ({lit} lit, {dark} dark)");

    let points = [PointLight { position: room.light, intensity: Vec3::ONE, radius: room.light_radius }];
    let frame = SceneFrame { view, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
    let deferred = ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals: NormalEncoding::Oct };
    let all: Vec<usize> = (0..scene.meshes.len()).collect();
    let render = |filter: ShadowFilter, casters: &[usize], cube: bool, path: ShadingPath| -> Vec<u8> {
        let mut r = SceneRenderer::new(&gpu, &scene, None).unwrap();
        r.set_visibility_output(true);
        if cube {
            r.set_local_cubemap(&gpu, &bake_local_cubemap(&room.statics, room.capture, room.bbox, 64)).unwrap();
        }
        if !casters.is_empty() {
            let s = ShadowMapSettings { size: 1024, filter, casters: casters.to_vec() };
            r.set_shadow_map(&gpu, Some(&s)).unwrap();
        }
        let pipes = r.pipelines(&gpu, path).unwrap();
        r.render(&gpu, &pipes, &frame, W, H).unwrap()
    };

    // A 1-tap PCF is a hard shadow: wrong only along the edges.
    for path in [ShadingPath::Forward, deferred] {
        let (mean, off) = compare(&render(ShadowFilter::Pcf { kernel: 1 }, &all, false, path), &hard);
        println!("{path}: PCF 1×1 vs a point light: mean |Δ| {mean:.4}, {:.2} % off by > ½", 100.0 * off);
        assert!(mean < 0.03 && off < 0.02, "{path}: PCF 1×1 vs a point light: mean {mean}, off {off}");
    }
    // PCF 5×5 stays close to the hard shadow; PCSS follows the area light
    // much better than any fixed kernel.
    let pcf = render(ShadowFilter::PCF5, &all, false, deferred);
    let (pcf_hard, _) = compare(&pcf, &hard);
    let (pcf_soft, _) = compare(&pcf, &soft);
    let pcss = render(ShadowFilter::PCSS, &all, false, deferred);
    let (pcss_soft, _) = compare(&pcss, &soft);
    println!("PCF 5×5: vs point {pcf_hard:.4}, vs area {pcf_soft:.4}; PCSS vs area {pcss_soft:.4}");
    assert!(pcf_hard < 0.04, "PCF 5×5 vs a point light: mean {pcf_hard}");
    assert!(pcss_soft < 0.04 && pcss_soft < 0.7 * pcf_soft, "PCSS vs the area light: {pcss_soft} (PCF: {pcf_soft})");
    // The hybrid: the cubemap's static shadows times the ball's shadow map.
    let hybrid = render(ShadowFilter::PCSS, &[ball], true, deferred);
    let cube_only = render(ShadowFilter::PCSS, &[], true, deferred);
    let (hybrid_soft, _) = compare(&hybrid, &soft);
    let (cube_soft, _) = compare(&cube_only, &soft);
    println!("hybrid vs area {hybrid_soft:.4}; the cubemap alone (no ball) {cube_soft:.4}");
    assert!(hybrid_soft < 0.035 && hybrid_soft < cube_soft, "hybrid {hybrid_soft}, cubemap alone {cube_soft}");
}

#[test]
fn a_light_inside_its_casters_is_refused() {
    let Some(gpu) = test_gpu() else { return };
    let room = mobivis_data::synthetic::shadow_room(true, false);
    let mut r = SceneRenderer::new(&gpu, &room.statics, None).unwrap();
    let all: Vec<usize> = (0..room.statics.meshes.len()).collect();
    r.set_shadow_map(&gpu, Some(&ShadowMapSettings { size: 256, filter: ShadowFilter::PCF5, casters: all })).unwrap();
    let points = [PointLight { position: room.capture, intensity: Vec3::ONE, radius: 0.1 }];
    let view = mobivis_render::scene::SceneView::orbit(&room.statics.bounds(), 30.0, 20.0, 1.0);
    let frame = SceneFrame { view, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
    let pipes = r.pipelines(&gpu, ShadingPath::Forward).unwrap();
    let e = r.render(&gpu, &pipes, &frame, 32, 32).unwrap_err().to_string();
    assert!(e.contains("inside its casters"), "{e}");
    let bad = ShadowMapSettings { size: 256, filter: ShadowFilter::Pcf { kernel: 4 }, casters: vec![0] };
    assert!(r.set_shadow_map(&gpu, Some(&bad)).is_err(), "an even PCF kernel is refused");
}
