//! Volume shadows: the GPU against the CPU reference with a baked shadow
//! grid (3D texture and mosaic, ≥ 35 dB), a fully lit grid with the light
//! at the headlight drawing exactly the unshadowed image, and a baked grid
//! darkening what lies behind an occluder.

use glam::Vec3;
use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_bake::raycast::render_lit;
use mobivis_bake::shadow::shadow_grid;
use mobivis_data::raycast::ShadowGrid;
use mobivis_data::{Camera, RaycastSettings, RenderMode, ViewAxis, Volume, synthetic};
use mobivis_gpu::test_gpu;
use mobivis_render::volume::ShadowTexture;
use mobivis_render::{VolumeRaycaster, VolumeTexture};

#[path = "support/settings.rs"]
mod settings;
use settings::{Extra, gpu_frame, orbit_camera, paths, settings};

fn cpu_frame(vol: &Volume, s: &RaycastSettings, g: Option<&ShadowGrid>) -> Vec<u8> {
    render_lit(vol, s, vol.range(), None, None, g).0
}

fn mean(img: &[u8]) -> f64 {
    img.chunks(4).map(|p| p[..3].iter().map(|&v| v as f64).sum::<f64>()).sum::<f64>() / img.len() as f64
}

#[test]
fn a_lit_grid_with_the_headlight_draws_the_unshadowed_image() {
    let vol = synthetic::shepp_logan(40);
    let cam = Camera::exact_view(ViewAxis::PosZ, vol.extent());
    let s = settings(&vol, RenderMode::Composite, cam, 48, false);
    let dir = cam.ray(24.0, 24.0, 48, 48).1;
    let lit = ShadowGrid { dims: [4; 3], light: -dir, transmittance: vec![255; 64] };
    let (plain, with) = (cpu_frame(&vol, &s, None), cpu_frame(&vol, &s, Some(&lit)));
    let m = max_diff_rgb8(&plain, &with);
    assert!(m <= 1, "a lit grid at the headlight changed the CPU image by {m}/255");
    let Some(gpu) = test_gpu() else { return };
    if !gpu.tier().has_3d_textures() {
        assert!(ShadowTexture::new(&gpu, &lit).is_err(), "the minimal tier refuses shadows");
        return;
    }
    let c = VolumeRaycaster::new(&gpu).unwrap();
    for path in paths(&gpu) {
        let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
        let lit_tex = ShadowTexture::new(&gpu, &lit).unwrap();
        let a = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
        let b = gpu_frame(&gpu, &c, &tex, &s, Extra { shadow: Some(&lit_tex), ..Default::default() });
        let m = max_diff_rgb8(&a, &b);
        assert!(m <= 2, "{path:?}: a lit grid at the headlight changed the GPU image by {m}/255");
    }
}

#[test]
fn baked_shadows_darken_behind_an_occluder_and_match_the_cpu_reference() {
    let vol = synthetic::shepp_logan(48);
    let cam = orbit_camera(&vol, 30.0, 20.0, 1.0, false);
    let s = settings(&vol, RenderMode::Composite, cam, 64, true);
    // Light from above and behind: the skull's top shadows the inside.
    let light = Vec3::new(0.3, 0.4, 1.0);
    let g = shadow_grid(&vol, &s, vol.range(), light, 2);
    assert_eq!(g.dims, [24; 3]);
    let dark = g.transmittance.iter().filter(|&&t| t < 128).count();
    assert!(dark * 10 > g.transmittance.len(), "only {dark} of {} grid points in shadow", g.transmittance.len());
    let plain = cpu_frame(&vol, &s, None);
    // The same light unshadowed (a lit grid) against the baked grid: darker.
    let lit = ShadowGrid { transmittance: vec![255; g.transmittance.len()], ..g.clone() };
    let (bright, cpu) = (cpu_frame(&vol, &s, Some(&lit)), cpu_frame(&vol, &s, Some(&g)));
    assert!(mean(&cpu) < 0.9 * mean(&bright), "shadows darken: {:.1} vs {:.1}", mean(&cpu), mean(&bright));
    assert!(psnr_rgb8(&cpu, &plain) < 40.0, "the shadowed image differs from the headlit one");
    let Some(gpu) = test_gpu() else { return };
    if !gpu.tier().has_3d_textures() {
        return;
    }
    let c = VolumeRaycaster::new(&gpu).unwrap();
    for path in paths(&gpu) {
        let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
        let st = ShadowTexture::new(&gpu, &g).unwrap();
        let got = gpu_frame(&gpu, &c, &tex, &s, Extra { shadow: Some(&st), ..Default::default() });
        let psnr = psnr_rgb8(&got, &cpu);
        eprintln!("shadows {path:?}: GPU vs CPU {psnr:.1} dB");
        assert!(psnr >= 35.0, "{path:?}: shadowed GPU vs CPU {psnr:.1} dB");
    }
}
