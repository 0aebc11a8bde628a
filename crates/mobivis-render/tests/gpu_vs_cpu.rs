//! The GPU ray caster against the CPU reference, every mode, along the 3D
//! texture path (where the tier has 3D textures) and the mosaic path, on the
//! backend and tier chosen by `MOBIVIS_BACKEND` / `MOBIVIS_TIER`; the mosaic
//! against the 3D texture (≥ 40 dB), its tile borders and its exact mode. A
//! failing case writes actual / expected / diff PNGs under
//! `target/test-failures/`.

use mobivis_bake::metrics::{diff_image, max_diff_rgb8, psnr_rgb8};
use mobivis_data::{Camera, Orbit, RaycastSettings, RenderMode, ViewAxis, Volume, synthetic};
use mobivis_gpu::{Gpu, OffscreenTarget, test_gpu};
use mobivis_render::volume::VolumePath;
use mobivis_render::{VolumeRaycaster, VolumeTexture, render_volume_frame};

#[path = "support/settings.rs"]
mod settings;
use settings::settings;

#[path = "support/data.rs"]
mod data;

const PSNR_MIN: f64 = 35.0;

fn save(name: &str, w: u32, h: u32, rgba: &[u8]) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/test-failures");
    let _ = std::fs::create_dir_all(&dir);
    let _ = image::save_buffer(dir.join(name), rgba, w, h, image::ExtendedColorType::Rgba8);
}

/// Renders `vol` along `path` with `s`.
fn render(gpu: &Gpu, caster: &VolumeRaycaster, vol: &Volume, s: &RaycastSettings, path: VolumePath) -> Vec<u8> {
    let tex = VolumeTexture::upload_path(gpu, vol, path).unwrap();
    let lut = caster.lut_table(gpu, &tex, s).unwrap();
    let target = OffscreenTarget::new(gpu, s.width, s.height, "test frame").unwrap();
    render_volume_frame(gpu, caster, &mobivis_render::VolumeInputs::new(&tex, &lut), s, &target).unwrap();
    target.read(gpu).unwrap()
}

/// The paths this tier has: the mosaic always, the 3D texture where it exists.
fn paths(gpu: &Gpu) -> Vec<VolumePath> {
    let mut v = vec![VolumePath::Mosaic];
    if gpu.tier().has_3d_textures() {
        v.insert(0, VolumePath::Texture3d);
    }
    v
}

fn compare(
    gpu: &Gpu,
    caster: &VolumeRaycaster,
    name: &str,
    vol: &Volume,
    s: &RaycastSettings,
    path: VolumePath,
) -> f64 {
    let got = render(gpu, caster, vol, s, path);
    let want = mobivis_bake::raycast::render(vol, s);
    let psnr = psnr_rgb8(&got, &want);
    eprintln!("{name}: PSNR {psnr:.1} dB, max diff {}", max_diff_rgb8(&got, &want));
    if psnr < PSNR_MIN {
        save(&format!("{name}-actual.png"), s.width, s.height, &got);
        save(&format!("{name}-expected.png"), s.width, s.height, &want);
        save(&format!("{name}-diff.png"), s.width, s.height, &diff_image(&got, &want, 8));
    }
    psnr
}

/// The caster (every tier has the mosaic path); under the `minimal` tier
/// the 3D-texture path must refuse with a message pointing at the mosaic.
fn caster(gpu: &Gpu) -> Option<VolumeRaycaster> {
    let c = VolumeRaycaster::new(gpu).unwrap_or_else(|e| panic!("caster under tier {}: {e}", gpu.tier()));
    if !gpu.tier().has_3d_textures() {
        let vol = synthetic::sphere(4, 0.5, 1, 0);
        let up = VolumeTexture::upload(gpu, &vol);
        assert!(up.is_err_and(|e| e.to_string().contains("mosaic")));
    }
    Some(c)
}

fn volumes() -> Vec<(&'static str, Volume)> {
    vec![
        ("shepp-logan-i16", synthetic::shepp_logan(40)),
        ("marschner-lobb-f32", synthetic::marschner_lobb(33)),
        ("sphere-u8", synthetic::sphere(24, 0.7, 220, 10)),
    ]
}

#[test]
fn every_mode_matches_the_cpu_reference_in_perspective() {
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    let mut worst = f64::INFINITY;
    for (vname, vol) in volumes() {
        let orbit = Orbit { azimuth_deg: 35.0, elevation_deg: 20.0, distance: 1.0 };
        let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0);
        for mode in RenderMode::ALL {
            let s = settings(&vol, mode, cam, 64, false);
            for path in paths(&gpu) {
                let name = format!("{vname}-{}-persp-{path:?}", mode.name());
                let psnr = compare(&gpu, &caster, &name, &vol, &s, path);
                worst = worst.min(psnr);
                assert!(psnr >= PSNR_MIN, "{name}: PSNR {psnr:.1} < {PSNR_MIN}");
            }
        }
    }
    eprintln!("worst PSNR {worst:.1} dB on {}", gpu.capabilities().backend);
}

#[test]
fn cameras_inside_the_volume_and_along_every_axis_see_what_the_cpu_sees() {
    // The ray caster rasterizes the box's back faces: from inside the box
    // (distance 0.1 of the fitted one) they still cover every pixel, and
    // the axis views (whose image axes are voxel axes, some of them
    // mirrored) must cull the right faces. Against the CPU reference, which
    // has no proxy geometry.
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    let vol = synthetic::shepp_logan(40);
    let orbit = Orbit { azimuth_deg: 35.0, elevation_deg: 20.0, distance: 0.1 };
    let mut cams = vec![("inside".to_string(), Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0))];
    use ViewAxis::*;
    for v in [PosX, NegX, PosY, NegY, PosZ, NegZ] {
        cams.push((format!("{v:?}"), Camera::axis_view(v, vol.extent(), false, 1.0)));
    }
    for (what, cam) in cams {
        for mode in [RenderMode::Composite, RenderMode::Mip] {
            let s = settings(&vol, mode, cam, 48, false);
            for path in paths(&gpu) {
                let name = format!("{what}-{}-{path:?}", mode.name());
                let psnr = compare(&gpu, &caster, &name, &vol, &s, path);
                assert!(psnr >= PSNR_MIN, "{name}: PSNR {psnr:.1} < {PSNR_MIN}");
            }
        }
    }
}

#[test]
fn every_mode_matches_orthographic_with_jitter() {
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    for (vname, vol) in volumes() {
        let orbit = Orbit { azimuth_deg: -60.0, elevation_deg: 45.0, distance: 1.0 };
        let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, true, 1.0);
        for mode in RenderMode::ALL {
            let s = settings(&vol, mode, cam, 48, true);
            for path in paths(&gpu) {
                let name = format!("{vname}-{}-ortho-jitter-{path:?}", mode.name());
                let psnr = compare(&gpu, &caster, &name, &vol, &s, path);
                assert!(psnr >= PSNR_MIN, "{name}: PSNR {psnr:.1} < {PSNR_MIN}");
            }
        }
    }
}

#[test]
fn exact_mip_equals_voxel_maximum_on_the_gpu() {
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    let vol = synthetic::shepp_logan(36);
    let view = ViewAxis::NegY;
    let (ca, ra) = view.image_axes();
    let d = vol.dims();
    let mut s = settings(&vol, RenderMode::Mip, Camera::exact_view(view, vol.extent()), 0, false);
    s.width = d[ca];
    s.height = d[ra];
    s.step = vol.spacing()[view.axis()];
    for path in paths(&gpu) {
        let got = render(&gpu, &caster, &vol, &s, path);
        exact_mip_check(&vol, &got, d, ca, ra, path);
    }
}

fn exact_mip_check(vol: &Volume, got: &[u8], d: [u32; 3], ca: usize, ra: usize, path: VolumePath) {
    // -y view: columns along +x, rows from z = dims.z - 1 down.
    let (lo, hi) = vol.range();
    let mut sq = 0.0f64;
    for py in 0..d[ra] {
        for px in 0..d[ca] {
            let m = (0..d[1]).map(|y| vol.voxel(px as i64, y as i64, (d[2] - 1 - py) as i64)).fold(f32::MIN, f32::max);
            let want = (m - lo) / (hi - lo) * 255.0;
            let e = got[((py * d[ca] + px) * 4) as usize] as f64 - want as f64;
            sq += e * e;
        }
    }
    let rms = (sq / (d[ca] * d[ra]) as f64).sqrt();
    assert!(rms <= 1.0, "{path:?}: exact MIP RMS {rms:.3} > 1/255 of the window");
}

#[test]
fn textures_keep_sixteen_bits_where_filterable() {
    let Some(gpu) = test_gpu() else { return };
    if caster(&gpu).is_none() {
        return;
    }
    let vol = synthetic::shepp_logan(8);
    let tex = VolumeTexture::upload_path(&gpu, &vol, VolumePath::Auto).unwrap();
    let r16 = gpu.is_filterable(mobivis_gpu::wgpu::TextureFormat::R16Unorm);
    assert_eq!(tex.encoding.bits == 16, r16, "{:?}", tex.encoding);
    assert_eq!(tex.notes.is_empty(), r16, "a precision fallback must be stated: {:?}", tex.notes);
}

#[test]
fn mobile_tier_downsamples_volumes_beyond_256_and_says_so() {
    let Some(gpu) = test_gpu() else { return };
    if !gpu.tier().has_3d_textures() {
        return;
    }
    // 300 × 4 × 4: beyond the mobile limit along x only.
    let vol =
        mobivis_data::Volume::new([300, 4, 4], glam::Vec3::ONE, mobivis_data::VoxelData::U8(vec![7; 4800])).unwrap();
    let tex = VolumeTexture::upload(&gpu, &vol).unwrap();
    if gpu.max_texture_3d() >= 300 {
        assert_eq!(tex.dims, [300, 4, 4]);
    } else {
        assert_eq!(tex.dims, [150, 4, 4]);
        assert!(tex.notes.iter().any(|n| n.contains("downsampled 300×4×4 → 150×4×4")), "{:?}", tex.notes);
        assert!((tex.extent - vol.extent()).length() < 1e-4);
    }
}

#[test]
fn the_mosaic_matches_the_3d_texture() {
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    if !gpu.tier().has_3d_textures() {
        eprintln!("skipped: tier {} has no 3D textures to compare with", gpu.tier());
        return;
    }
    let mut worst = f64::INFINITY;
    for (vname, vol) in volumes() {
        let orbit = Orbit { azimuth_deg: 120.0, elevation_deg: -25.0, distance: 1.0 };
        let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0);
        for mode in RenderMode::ALL {
            let s = settings(&vol, mode, cam, 64, false);
            let a = render(&gpu, &caster, &vol, &s, VolumePath::Texture3d);
            let b = render(&gpu, &caster, &vol, &s, VolumePath::Mosaic);
            let psnr = psnr_rgb8(&b, &a);
            worst = worst.min(psnr);
            if psnr < 40.0 {
                save(&format!("{vname}-{}-mosaic.png", mode.name()), 64, 64, &b);
                save(&format!("{vname}-{}-3d.png", mode.name()), 64, 64, &a);
            }
            assert!(psnr >= 40.0, "{vname} {mode:?}: mosaic vs 3D texture {psnr:.1} dB");
        }
    }
    eprintln!("mosaic vs 3D texture: worst {worst:.1} dB");
}

#[test]
fn mosaic_tiles_do_not_bleed_into_each_other() {
    // Slices of distinct constant values side by side in the pages: any
    // texel read from a neighbouring tile shows as a wrong value.
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    let (w, h, d) = (5usize, 4usize, 24usize);
    let voxels: Vec<u8> = (0..w * h * d).map(|i| ((i / (w * h)) * 10) as u8).collect();
    let vol =
        Volume::new([w as u32, h as u32, d as u32], glam::Vec3::ONE, mobivis_data::VoxelData::U8(voxels)).unwrap();
    let tex = VolumeTexture::upload_path(&gpu, &vol, VolumePath::Mosaic).unwrap();
    assert!(matches!(tex.layout, mobivis_render::volume::VolumeLayout::Mosaic(m) if m.tiles_x > 1), "{}", tex.choice);
    for (az, el, ortho) in [(90.0, 0.0, true), (30.0, 40.0, false), (0.0, 89.0, true)] {
        let orbit = Orbit { azimuth_deg: az, elevation_deg: el, distance: 1.0 };
        let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, ortho, 1.0);
        for mode in [RenderMode::Mip, RenderMode::MinIp, RenderMode::Average] {
            let s = settings(&vol, mode, cam, 48, false);
            let name = format!("bleed-{}-{az}-{el}", mode.name());
            let psnr = compare(&gpu, &caster, &name, &vol, &s, VolumePath::Mosaic);
            assert!(psnr >= 40.0, "{name}: {psnr:.1} dB against the CPU reference");
        }
    }
}

#[test]
fn auto_takes_the_mosaic_beyond_the_3d_limit_and_says_why() {
    let Some(gpu) = test_gpu() else { return };
    let vol =
        mobivis_data::Volume::new([300, 4, 4], glam::Vec3::ONE, mobivis_data::VoxelData::U8(vec![7; 4800])).unwrap();
    let tex = VolumeTexture::upload_path(&gpu, &vol, VolumePath::Auto).unwrap();
    if gpu.max_texture_3d() >= 300 {
        assert!(tex.choice.starts_with("3d:"), "{}", tex.choice);
    } else {
        assert!(tex.choice.starts_with("mosaic:"), "{}", tex.choice);
        assert_eq!(tex.dims, [300, 4, 4], "the mosaic keeps every voxel");
        assert!(tex.notes.iter().all(|n| !n.contains("downsampled")), "{:?}", tex.notes);
    }
}

#[test]
fn real_volumes_render_through_the_mosaic_without_downsampling() {
    // The CT, the MNI T1 MRI (197 × 233 × 189) and the 500 × 470 × 136 frog segmentation (beyond the mobile
    // 3D limit): every mode through the mosaic at full resolution, against
    // the CPU reference and, where a 3D texture holds the volume, against it.
    let Some(gpu) = test_gpu() else { return };
    let Some(caster) = caster(&gpu) else { return };
    let Some(dir) = data::data_dir("volumes") else { return };
    for file in [
        "volumes/cranium_ct.nhdr",
        "volumes/frog_tissues.vti",
        "volumes/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz",
    ] {
        let vol = mobivis_io::read_volume(&dir.join(file), &Default::default()).unwrap();
        let tex = VolumeTexture::upload_path(&gpu, &vol, VolumePath::Mosaic).unwrap();
        assert_eq!(tex.dims, vol.dims(), "{file}: {:?}", tex.notes);
        let auto = VolumeTexture::upload_path(&gpu, &vol, VolumePath::Auto).unwrap();
        assert_eq!(auto.dims, vol.dims(), "{file}: auto keeps every voxel ({})", auto.choice);
        eprintln!("{file}: auto chose {}", auto.choice);
        let fits3 = gpu.max_texture_3d() >= *vol.dims().iter().max().unwrap();
        let orbit = Orbit { azimuth_deg: 30.0, elevation_deg: 15.0, distance: 1.0 };
        let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0);
        for mode in RenderMode::ALL {
            let s = settings(&vol, mode, cam, 64, false);
            let name = format!("{}-{}-mosaic", file.replace('/', "-"), mode.name());
            let psnr = compare(&gpu, &caster, &name, &vol, &s, VolumePath::Mosaic);
            assert!(psnr >= PSNR_MIN, "{name}: {psnr:.1} dB against the CPU reference");
            if fits3 {
                let a = render(&gpu, &caster, &vol, &s, VolumePath::Texture3d);
                let b = render(&gpu, &caster, &vol, &s, VolumePath::Mosaic);
                let p = psnr_rgb8(&b, &a);
                assert!(p >= 40.0, "{name}: mosaic vs 3D texture {p:.1} dB");
            }
        }
    }
}

/// `tf` with opacity points added on its own lines (the same function) until
/// it has more than the closed form takes: it goes through the table.
fn same_function_through_the_table(
    tf: &mobivis_data::TransferFunction,
    range: (f32, f32),
) -> mobivis_data::TransferFunction {
    let mut t = tf.clone();
    let n = mobivis_data::transfer::MAX_ANALYTIC_POINTS + 1;
    for i in 0..n {
        let u = (i as f32 + 0.5) / n as f32;
        let x = match t.units {
            mobivis_data::transfer::TfUnits::Value => range.0 + u * (range.1 - range.0),
            mobivis_data::transfer::TfUnits::Normalized => u,
        };
        let a = tf.eval(range.0 + u * (range.1 - range.0), range)[3];
        t.add_opacity_point(x, a).unwrap();
    }
    t
}

#[test]
fn the_closed_form_and_the_table_draw_the_same_composite() {
    // Small functions are evaluated in closed form, large ones through the
    // table: the same function both ways agrees on the CPU (≥ 45 dB: the
    // table rounds to its entries), and the GPU's table path matches the
    // CPU's (≥ 35 dB, as every mode).
    let vol = synthetic::shepp_logan(40);
    let orbit = Orbit { azimuth_deg: 35.0, elevation_deg: 20.0, distance: 1.0 };
    let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0);
    for shade in [false, true] {
        let mut closed = settings(&vol, RenderMode::Composite, cam, 64, true);
        closed.tf.shade = shade;
        assert!(closed.analytic(vol.range()).is_some(), "the test function fits the closed form");
        let mut table = closed.clone();
        table.tf = same_function_through_the_table(&closed.tf, vol.range());
        assert!(table.analytic(vol.range()).is_none(), "the padded function needs the table");
        let (a, b) = (mobivis_bake::raycast::render(&vol, &closed), mobivis_bake::raycast::render(&vol, &table));
        let psnr = psnr_rgb8(&a, &b);
        eprintln!("closed form vs table (CPU), shade {shade}: {psnr:.1} dB");
        assert!(psnr >= 45.0, "shade {shade}: the closed form and the table differ: {psnr:.1} dB");
        let Some(gpu) = test_gpu() else { return };
        let Some(caster) = caster(&gpu) else { return };
        for path in paths(&gpu) {
            let name = format!("table-shade-{shade}-{path:?}");
            let psnr = compare(&gpu, &caster, &name, &vol, &table, path);
            assert!(psnr >= PSNR_MIN, "{name}: PSNR {psnr:.1} < {PSNR_MIN}");
        }
    }
}
