//! The slice renderers (2D axis-aligned stacks, 3D view-aligned slices)
//! against the CPU reference ray caster, and the MPR pass against its CPU
//! twin and against the voxels themselves, on the backend and tier chosen
//! by `MOBIVIS_BACKEND` / `MOBIVIS_TIER` (3D textures where the tier has
//! them, mosaics everywhere).

use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_data::slices::MprPlane;
use mobivis_data::{Camera, Orbit, RaycastSettings, RenderMode, ViewAxis, Volume, synthetic};
use mobivis_gpu::{Gpu, OffscreenTarget, test_gpu};
use mobivis_render::VolumeTexture;
use mobivis_render::volume::{SliceRenderer, SliceVolume, VolumePath};

#[path = "support/settings.rs"]
mod settings;
use settings::settings;

/// The slice volumes of `vol` this tier has: the three stacks, and view-aligned slices through each layout.
fn slice_volumes(gpu: &Gpu, vol: &Volume) -> Vec<(&'static str, SliceVolume)> {
    let mut v = vec![(
        "slices2d",
        SliceVolume::stacks(vol, |t| VolumeTexture::upload_path(gpu, t, VolumePath::Mosaic)).unwrap(),
    )];
    v.push((
        "slices3d-mosaic",
        SliceVolume::ViewAligned(Box::new(VolumeTexture::upload_path(gpu, vol, VolumePath::Mosaic).unwrap())),
    ));
    if gpu.tier().has_3d_textures() {
        v.push((
            "slices3d-3d",
            SliceVolume::ViewAligned(Box::new(VolumeTexture::upload_path(gpu, vol, VolumePath::Texture3d).unwrap())),
        ));
    }
    v
}

fn frame(gpu: &Gpu, r: &SliceRenderer, v: &SliceVolume, s: &RaycastSettings) -> Vec<u8> {
    let target = OffscreenTarget::new(gpu, s.width, s.height, "test frame").unwrap();
    r.render(gpu, v, s, &target).unwrap();
    target.read(gpu).unwrap()
}

#[test]
fn slice_renderers_match_the_ray_casting_reference() {
    let Some(gpu) = test_gpu() else { return };
    let r = SliceRenderer::new(&gpu).unwrap();
    let mut worst = [f64::INFINITY; 3];
    for (vname, vol) in [("shepp-logan", synthetic::shepp_logan(40)), ("sphere", synthetic::sphere(24, 0.7, 220, 10))] {
        for (name, sv) in slice_volumes(&gpu, &vol) {
            for (az, el, ortho) in [(35.0, 20.0, false), (120.0, -30.0, true), (0.0, 80.0, false)] {
                let orbit = Orbit { azimuth_deg: az, elevation_deg: el, distance: 1.0 };
                let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, ortho, 1.0);
                for (i, mode) in [RenderMode::Composite, RenderMode::Mip, RenderMode::MinIp].into_iter().enumerate() {
                    let mut s = settings(&vol, mode, cam, 64, false);
                    // Slices blend the plain minimum over the box: the ray
                    // caster's with no object threshold.
                    s.iso = f32::MIN;
                    let got = frame(&gpu, &r, &sv, &s);
                    let want = mobivis_bake::raycast::render(&vol, &s);
                    let db = psnr_rgb8(&got, &want);
                    eprintln!("{vname} {name} {} {az}/{el}: {db:.1} dB", mode.name());
                    worst[i] = worst[i].min(db);
                    // Slices sample other points than the rays (planes, not
                    // per-ray steps; 2D stacks one voxel apart without
                    // interpolation between slices), so the floors are below
                    // the ray caster's 35 dB: measured worst 27.6 dB (stacks)
                    // and 34.4 dB (view-aligned) on lavapipe and llvmpipe.
                    let floor = if name == "slices2d" { 26.0 } else { 33.0 };
                    assert!(db >= floor, "{vname} {name} {} {az}/{el}: {db:.1} dB < {floor}", mode.name());
                }
            }
        }
    }
    eprintln!("worst: composite {:.1}, mip {:.1}, minip {:.1} dB", worst[0], worst[1], worst[2]);
    // The ray caster's other modes are refused, not approximated.
    let vol = synthetic::sphere(8, 0.5, 200, 0);
    let sv = SliceVolume::ViewAligned(Box::new(VolumeTexture::upload_path(&gpu, &vol, VolumePath::Mosaic).unwrap()));
    let cam = Camera::axis_view(ViewAxis::PosZ, vol.extent(), true, 1.0);
    for mode in [RenderMode::Average, RenderMode::Iso] {
        let target = OffscreenTarget::new(&gpu, 8, 8, "refused").unwrap();
        let e = r.render(&gpu, &sv, &settings(&vol, mode, cam, 8, false), &target).unwrap_err();
        assert!(e.to_string().contains("ray caster"), "{e}");
    }
}

#[test]
fn exact_axis_views_give_the_voxel_maximum_through_the_slices() {
    let Some(gpu) = test_gpu() else { return };
    let r = SliceRenderer::new(&gpu).unwrap();
    // A smooth field without a constant background, so the minimum is not trivially 0.
    for vol in [synthetic::shepp_logan(24), synthetic::marschner_lobb(21)] {
        for view in [ViewAxis::PosZ, ViewAxis::NegX, ViewAxis::PosY] {
            let (ca, ra) = view.image_axes();
            let d = vol.dims();
            for mode in [RenderMode::Mip, RenderMode::MinIp] {
                let mut s = settings(&vol, mode, Camera::exact_view(view, vol.extent()), 1, false);
                s.width = d[ca];
                s.height = d[ra];
                s.step = vol.spacing()[view.axis()];
                s.step_voxels = 1.0;
                s.iso = f32::MIN;
                for (name, sv) in slice_volumes(&gpu, &vol) {
                    let got = frame(&gpu, &r, &sv, &s);
                    let want = mobivis_bake::raycast::render(&vol, &s);
                    let m = max_diff_rgb8(&got, &want);
                    assert!(
                        m <= 1,
                        "{name} {view:?} {}: the exact projection differs from the reference by {m}",
                        mode.name()
                    );
                }
            }
        }
    }
}

#[test]
fn mpr_planes_sample_the_voxels() {
    let Some(gpu) = test_gpu() else { return };
    let r = SliceRenderer::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(40);
    let (lo, hi) = vol.range();
    let mut paths = vec![VolumePath::Mosaic];
    if gpu.tier().has_3d_textures() {
        paths.push(VolumePath::Texture3d);
    }
    for path in paths {
        let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
        // Axis planes: each pixel is one voxel, windowed.
        for (view, slice) in [(ViewAxis::PosZ, 17), (ViewAxis::NegX, 3), (ViewAxis::PosY, 39)] {
            let plane = MprPlane::axis(view, vol.dims(), vol.extent(), slice);
            let target = OffscreenTarget::new(&gpu, plane.width, plane.height, "mpr").unwrap();
            r.mpr(&gpu, &tex, &plane, (lo, hi), &target).unwrap();
            let got = target.read(&gpu).unwrap();
            let (_, up, right) = view.basis();
            let (ca, ra) = view.image_axes();
            let d = vol.dims();
            let mut worst = 0u8;
            for py in 0..plane.height {
                for px in 0..plane.width {
                    let mut idx = [0i64; 3];
                    idx[view.axis()] = slice as i64;
                    idx[ca] = if right[ca] > 0.0 { px as i64 } else { (d[ca] - 1 - px) as i64 };
                    idx[ra] = if up[ra] > 0.0 { (d[ra] - 1 - py) as i64 } else { py as i64 };
                    let v = vol.voxel(idx[0], idx[1], idx[2]);
                    let want = (((v - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0).round() as u8;
                    worst = worst.max(got[((py * plane.width + px) * 4) as usize].abs_diff(want));
                }
            }
            assert!(worst <= 1, "{path:?} {view:?} slice {slice}: MPR differs from the voxels by {worst}");
        }
        // Oblique planes against the CPU twin, partly outside the volume.
        for (n, at) in [
            (glam::Vec3::new(0.0, 1.0, 1.0), glam::Vec3::ZERO),
            (glam::Vec3::new(0.3, -0.4, 0.85), vol.extent() * glam::Vec3::new(0.1, -0.05, 0.15)),
        ] {
            let plane = MprPlane::oblique(at, n, glam::Vec3::Z, 0.7 * vol.spacing().min_element(), 80, 72);
            let target = OffscreenTarget::new(&gpu, plane.width, plane.height, "mpr").unwrap();
            r.mpr(&gpu, &tex, &plane, (lo, hi), &target).unwrap();
            let got = target.read(&gpu).unwrap();
            let want = mobivis_bake::raycast::mpr(&vol, &plane, (lo, hi));
            let mut levels: Vec<u8> = want.iter().step_by(4).copied().collect();
            levels.sort_unstable();
            levels.dedup();
            assert!(levels.len() > 8, "{n}: the plane shows {} grey levels: not through the phantom?", levels.len());
            let db = psnr_rgb8(&got, &want);
            eprintln!("{path:?} oblique {n}: {db:.1} dB, max diff {}", max_diff_rgb8(&got, &want));
            assert!(db >= 45.0, "{path:?} oblique {n}: {db:.1} dB against the CPU twin");
        }
    }
}
