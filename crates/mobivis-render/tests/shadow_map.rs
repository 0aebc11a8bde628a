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

/// No light leaks along the seams where walls meet walls, the floor and the
/// ceiling: within 2 pixels of a seam (a neighbour on another plane), no
/// pixel is brighter than the ray-traced visibility by more than 0.1, for
/// PCF, PCSS and the hybrid, in the room and the gallery. (The demo's
/// room-pcf.png and room-pcss.png showed rows of bright dots there: the
/// taps past a seam compared the receiver's plane, extended in front of
/// the wall it meets, with that wall.)
///
/// Not fixed yet (issue 22, item 4), so off by default: measured here at
/// 256×160 the brightest excess is 0.30 (room, PCSS), 0.21 (gallery, PCF)
/// and 0.12 (gallery, hybrid); at the demo's 640×400, 0.26 / 0.42 (room PCF
/// / PCSS) and 0.38 (gallery PCF). A 1×1 PCF does not leak: the wide
/// kernels' taps do. Leaving out the taps where the light sees nothing
/// (past the room's outline) halves the room's PCF leak but breaks the
/// hybrid, whose map holds only what moves; leaving out the taps whose
/// texel lies well behind the receiver's plane breaks PCSS's penumbrae
/// (0.028 → 0.17 against the area light). Both together, the first only
/// when the map holds every mesh (not the hybrid's) and the second in PCF
/// only, with a tolerance of one texel, brought 640×400 to 0.14 (room PCF),
/// 0.29 (room PCSS) and 0.22 (gallery PCF), with PCF against the point
/// light 0.014 → 0.023 and the hybrid unchanged: better, not fixed, not
/// landed. The hybrid's excess (0.12) comes from the local cubemap. Run it
/// with `cargo test -p mobivis-render --test shadow_map -- --ignored`.
#[test]
#[ignore = "issue 22 item 4: the seam leaks are measured, not fixed yet"]
fn no_light_leaks_along_the_seams() {
    let Some(gpu) = test_gpu() else { return };
    let gallery = mobivis_data::synthetic::shadow_gallery();
    let room = mobivis_data::synthetic::shadow_room(true, false);
    // `render room`'s camera: from near the +Z wall towards the −Z one.
    let view_of = |r: &mobivis_data::synthetic::ShadowRoom| {
        let (lo, hi) = r.bbox;
        let (size, centre) = (hi - lo, 0.5 * (lo + hi));
        mobivis_render::scene::SceneView {
            eye: centre + Vec3::new(0.1 * size.x, 0.1 * size.y, 0.42 * size.z),
            target: centre + Vec3::new(0.0, -0.25 * size.y, -0.3 * size.z),
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.05,
            far: 100.0,
        }
    };
    let (room_view, gallery_view) = (view_of(&room), view_of(&gallery));
    // Finer than the other tests: a leak is a line of one or two pixels.
    const W: u32 = 256;
    const H: u32 = 160;
    let mut report = Vec::new();
    for (name, r, view) in [("room", &room, room_view), ("gallery", &gallery, gallery_view)] {
        let mut scene = r.statics.clone();
        let first_dynamic = scene.meshes.len();
        scene.meshes.extend(r.dynamics.iter().cloned());
        let camera = mobivis_bake::local_cubemap::RoomView {
            eye: view.eye,
            target: view.target,
            fov_y_deg: view.fov_y_deg,
            light: r.light,
            light_radius: r.light_radius,
            intensity: 0.0,
            ambient: 0.0,
        };
        let tracer = SceneTracer::new(&r.statics, &r.dynamics);
        let occ = occluders(&r.statics, &r.dynamics);
        let rays: Vec<Vec3> = camera.pixel_rays(W, H);
        let hits: Vec<_> = rays.iter().map(|&d| tracer.hit(view.eye, d, f32::INFINITY)).collect();
        let normal = |i: usize| hits[i].map(|h| h.normal);
        // Seams: a pixel on a plane with a neighbour on another plane within
        // 3 pixels (the ones right at the edge, whose centre may fall on
        // either plane on the GPU and the CPU, are left out).
        let near_other = |i: usize, r: i64, same: f32| -> bool {
            let Some(n) = normal(i) else { return false };
            let (x, y) = ((i % W as usize) as i64, (i / W as usize) as i64);
            (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    (0..W as i64).contains(&u)
                        && (0..H as i64).contains(&v)
                        && normal((v * W as i64 + u) as usize).is_none_or(|m| m.dot(n) < same)
                })
            })
        };
        // On a plane (its neighbours share its normal: not the ball), near another.
        let seam = |i: usize| near_other(i, 3, 0.9) && !near_other(i, 1, 0.9999);
        // The brightest the light really makes it near each pixel: the
        // larger of the point light's and the area light's visibility, the
        // largest within 2 pixels — so a filter's penumbra of another shape
        // (PCF's is the point light's, blurred) is not a leak, and light
        // where the true light leaves everything near dark is.
        let mut truth = vec![None; rays.len()];
        for (i, d) in rays.iter().enumerate() {
            let Some(h) = hits[i] else { continue };
            let p = view.eye + h.t * *d;
            if h.normal.dot(r.light - p) > 0.0 {
                let hard = area_light_visibility(&occ, p, h.normal, r.light, 1e-4, 1);
                let soft = area_light_visibility(&occ, p, h.normal, r.light, r.light_radius, 256);
                truth[i] = Some(hard.max(soft));
            }
        }
        let mut want = vec![None; rays.len()];
        let mut seams = 0;
        for i in 0..rays.len() {
            if truth[i].is_none() || !seam(i) {
                continue;
            }
            let (x, y) = ((i % W as usize) as i64, (i / W as usize) as i64);
            let mut m = 0.0f32;
            for v in (y - 2).max(0)..=(y + 2).min(H as i64 - 1) {
                for u in (x - 2).max(0)..=(x + 2).min(W as i64 - 1) {
                    m = m.max(truth[(v * W as i64 + u) as usize].unwrap_or(0.0));
                }
            }
            want[i] = Some(m);
            seams += 1;
        }
        assert!(seams > 200, "{name}: {seams} seam pixels face the light");
        let points = [PointLight { position: r.light, intensity: Vec3::ONE, radius: r.light_radius }];
        let frame = SceneFrame { view, lights: &[], points: &points, tonemap: ToneMap::None, exposure: 1.0 };
        let deferred = ShadingPath::Deferred { layout: GBufferLayout::Metallic128, normals: NormalEncoding::Oct };
        let all: Vec<usize> = (0..scene.meshes.len()).collect();
        let moving: Vec<usize> = (first_dynamic..scene.meshes.len()).collect();
        for (method, filter, casters, cube) in [
            ("pcf", ShadowFilter::PCF5, &all, false),
            ("pcss", ShadowFilter::PCSS, &all, false),
            ("hybrid", ShadowFilter::PCSS, &moving, true),
        ] {
            let mut rr = SceneRenderer::new(&gpu, &scene, None).unwrap();
            rr.set_visibility_output(true);
            if cube {
                rr.set_local_cubemap(&gpu, &bake_local_cubemap(&r.statics, r.capture, r.bbox, 64)).unwrap();
            }
            let s = ShadowMapSettings { size: 1024, filter, casters: casters.clone() };
            rr.set_shadow_map(&gpu, Some(&s)).unwrap();
            let pipes = rr.pipelines(&gpu, deferred).unwrap();
            let px = rr.render(&gpu, &pipes, &frame, W, H).unwrap();
            let excess: Vec<f32> =
                want.iter().enumerate().filter_map(|(i, w)| w.map(|w| srgb_to_linear(px[4 * i]) - w)).collect();
            let worst = excess.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let over = excess.iter().filter(|&&e| e > 0.1).count();
            println!("{name} {method}: {seams} seam pixels, brightest excess {worst:.3}, {over} over 0.1");
            report.push((format!("{name} {method}"), worst, over));
        }
    }
    let bad: Vec<_> = report.iter().filter(|(_, w, _)| *w > 0.1).collect();
    assert!(bad.is_empty(), "light leaks along seams: {bad:?}");
}
