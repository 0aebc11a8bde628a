//! Block-compressed volumes: for every format the adapter samples (on the
//! mosaic, and in 3D textures where the adapter allows sliced-3D blocks),
//! the GPU's frames of the compressed texture against the CPU reference
//! ray caster run on the CPU decoder's voxels — so what is tested is the
//! GPU's block decoding, the tile padding and the channel weights, not the
//! encoder's loss (measured against the source separately, and reported).

use mobivis_bake::compress::slice_codec;
use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_data::gpu_volume::{Compress, TexelFormat, VolumeAsset, VolumeCodec, VolumeLayout, VolumeRequest};
use mobivis_data::{Camera, Orbit, RaycastSettings, RenderMode, Volume, synthetic};
use mobivis_gpu::{Gpu, OffscreenTarget, test_gpu};
use mobivis_render::volume::{VolumePath, plan, volume_caps};
use mobivis_render::{VolumeRaycaster, VolumeTexture, render_volume_frame};

#[path = "support/settings.rs"]
mod settings;
use settings::settings;

/// The (format, path) pairs this adapter samples.
fn formats(gpu: &Gpu) -> Vec<(VolumeCodec, VolumePath)> {
    let caps = volume_caps(gpu);
    let mut v = vec![];
    for c in VolumeCodec::ALL {
        if caps.has(c) {
            v.push((c, VolumePath::Mosaic));
        }
        if caps.has_3d(c) {
            v.push((c, VolumePath::Texture3d));
        }
    }
    v
}

fn frame(gpu: &Gpu, caster: &VolumeRaycaster, tex: &VolumeTexture, s: &RaycastSettings) -> Vec<u8> {
    let lut = caster.lut_table(gpu, tex, s).unwrap();
    let target = OffscreenTarget::new(gpu, s.width, s.height, "test frame").unwrap();
    render_volume_frame(gpu, caster, &mobivis_render::VolumeInputs::new(tex, &lut), s, &target).unwrap();
    target.read(gpu).unwrap()
}

#[test]
fn every_compressed_format_samples_like_its_cpu_decoder() {
    let Some(gpu) = test_gpu() else { return };
    let caster = VolumeRaycaster::new(&gpu).unwrap();
    let caps = gpu.capabilities();
    let pairs = formats(&gpu);
    eprintln!("{} ({}, tier {}): {} format × path pairs", caps.adapter, caps.backend, caps.tier, pairs.len());
    // 38 voxels per axis: not a multiple of 4, 6 or 8, so tiles and 3D slices are padded.
    let vol = synthetic::shepp_logan(38);
    let orbit = Orbit { azimuth_deg: 35.0, elevation_deg: 20.0, distance: 1.0 };
    let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, false, 1.0);
    for (codec, path) in pairs {
        let req = VolumeRequest { path, compress: Compress::Codec(codec), budget: None, pack: false };
        let p = plan(&gpu, &vol, &req).unwrap();
        assert_eq!(p.dims, vol.dims(), "{codec} {path:?}: {}", p.choice);
        let enc = slice_codec(codec);
        let asset = VolumeAsset::build(&vol, &p, Some(enc.as_ref())).unwrap();
        let decoded = asset.decode(Some(enc.as_ref())).unwrap();
        let tex = VolumeTexture::from_asset(&gpu, &asset).unwrap();
        assert_eq!(tex.gpu_bytes(), codec.slice_bytes(p.size[0], p.size[1]) * p.size[2] as u64);
        if let VolumeLayout::Mosaic(m) = p.layout {
            assert_eq!((m.stride[0] % codec.block(), m.stride[1] % codec.block()), (0, 0));
        }
        for mode in RenderMode::ALL {
            let s = settings(&vol, mode, cam, 64, false);
            let got = frame(&gpu, &caster, &tex, &s);
            let want = mobivis_bake::raycast::render_in_range(&decoded, &s, asset.range);
            let vs_decoder = psnr_rgb8(&got, &want);
            let vs_source = psnr_rgb8(&got, &mobivis_bake::raycast::render(&vol, &s));
            eprintln!(
                "{codec} {path:?} {}: {vs_decoder:.1} dB vs the CPU decoder (max diff {}), {vs_source:.1} dB vs the source",
                mode.name(),
                max_diff_rgb8(&got, &want)
            );
            // The uncompressed paths hold 35 dB against the CPU reference;
            // the GPU decodes blocks to 8 bits (BC, ETC2, ASTC unorm8) where
            // the CPU decoder keeps full precision, so the same floor.
            assert!(vs_decoder >= 35.0, "{codec} {path:?} {}: {vs_decoder:.1} dB vs the CPU decoder", mode.name());
        }
    }
}

#[test]
fn distinct_constant_slices_do_not_bleed_through_compressed_tiles() {
    // Blocks never straddle two tiles: slices of distinct constant values
    // decode exactly in every single-channel format (a constant block is
    // exact in BC4 and EAC), so the MIP sees no neighbour.
    let Some(gpu) = test_gpu() else { return };
    let caster = VolumeRaycaster::new(&gpu).unwrap();
    let (w, h, d) = (5usize, 7usize, 24usize);
    let voxels: Vec<u8> = (0..w * h * d).map(|i| ((i / (w * h)) * 10) as u8).collect();
    let vol =
        Volume::new([w as u32, h as u32, d as u32], glam::Vec3::ONE, mobivis_data::VoxelData::U8(voxels)).unwrap();
    for (codec, path) in formats(&gpu) {
        if path != VolumePath::Mosaic || !matches!(codec, VolumeCodec::Bc4 | VolumeCodec::Eac) {
            continue;
        }
        let req = VolumeRequest { path, compress: Compress::Codec(codec), budget: None, pack: false };
        let p = plan(&gpu, &vol, &req).unwrap();
        let enc = slice_codec(codec);
        let asset = VolumeAsset::build(&vol, &p, Some(enc.as_ref())).unwrap();
        let decoded = asset.decode(Some(enc.as_ref())).unwrap();
        for z in 0..d as i64 {
            let got = decoded.voxel(2, 3, z);
            assert!((got - z as f32 * 10.0).abs() < 0.6, "{codec}: slice {z} decodes to {got}");
        }
        let tex = VolumeTexture::from_asset(&gpu, &asset).unwrap();
        for (az, el) in [(90.0, 0.0), (0.0, 89.0)] {
            let orbit = Orbit { azimuth_deg: az, elevation_deg: el, distance: 1.0 };
            let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, true, 1.0);
            let s = settings(&vol, RenderMode::Mip, cam, 48, false);
            let got = frame(&gpu, &caster, &tex, &s);
            let want = mobivis_bake::raycast::render(&vol, &s);
            let db = psnr_rgb8(&got, &want);
            assert!(db >= 40.0, "{codec} bleed {az}/{el}: {db:.1} dB against the source");
        }
    }
}

/// Four slices per tile in RGBA: the asset, uploaded, against the CPU
/// reference of its decoded voxels (every mode, three volumes), and slices
/// of distinct constant values against the source (no channel or tile mixes).
#[test]
fn packed_slices_sample_like_the_cpu_reference() {
    let Some(gpu) = test_gpu() else { return };
    let caster = VolumeRaycaster::new(&gpu).unwrap();
    let packed = VolumeRequest { path: VolumePath::Mosaic, compress: Compress::None, budget: None, pack: true };
    let (w, h, d) = (5usize, 7usize, 23usize);
    let steps: Vec<u8> = (0..w * h * d).map(|i| ((i / (w * h)) * 11) as u8).collect();
    let steps =
        Volume::new([w as u32, h as u32, d as u32], glam::Vec3::ONE, mobivis_data::VoxelData::U8(steps)).unwrap();
    let vols = [
        ("shepp-logan-i16", synthetic::shepp_logan(38)),
        ("sphere-u8", synthetic::sphere(24, 0.7, 220, 10)),
        ("marschner-lobb-f32", synthetic::marschner_lobb(29)),
    ];
    for (name, vol) in vols.iter().chain([("steps-u8", steps.clone())].iter()) {
        let p = plan(&gpu, vol, &packed).unwrap();
        let VolumeLayout::Mosaic(m) = p.layout else { panic!("{name}: {}", p.choice) };
        assert_eq!(m.channels, 4, "{name}");
        assert_eq!(m.pages * m.per_page, vol.dims()[2].div_ceil(4).div_ceil(m.pages) * m.pages);
        let asset = VolumeAsset::build(vol, &p, None).unwrap();
        let decoded = asset.decode(None).unwrap();
        let tex = VolumeTexture::from_asset(&gpu, &asset).unwrap();
        assert_eq!(tex.gpu_bytes(), m.width as u64 * m.height as u64 * m.pages.max(2) as u64 * 4);
        // The same 8-bit texels unpacked (R8 tiles): a budget just under full precision.
        let plain = VolumeRequest { pack: false, ..packed };
        let full = plan(&gpu, vol, &plain).unwrap();
        let r8 =
            plan(&gpu, vol, &VolumeRequest { budget: Some(full.bytes.saturating_sub(1).max(1)), ..plain }).unwrap();
        let r8 = if full.format == TexelFormat::R8Unorm { full } else { r8 };
        assert_eq!((r8.format, r8.factors), (TexelFormat::R8Unorm, [1, 1, 1]), "{name}: {}", r8.choice);
        let unpacked = VolumeTexture::from_asset(&gpu, &VolumeAsset::build(vol, &r8, None).unwrap()).unwrap();
        for mode in RenderMode::ALL {
            for (az, el, ortho) in [(35.0, 20.0, false), (90.0, 0.0, true), (0.0, 89.0, true)] {
                let orbit = Orbit { azimuth_deg: az, elevation_deg: el, distance: 1.0 };
                let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, ortho, 1.0);
                let s = settings(vol, mode, cam, 48, false);
                let got = frame(&gpu, &caster, &tex, &s);
                let want = mobivis_bake::raycast::render_in_range(&decoded, &s, asset.range);
                let db = psnr_rgb8(&got, &want);
                let vs_r8 = psnr_rgb8(&got, &frame(&gpu, &caster, &unpacked, &s));
                eprintln!(
                    "{name} {} {az}/{el}: {db:.1} dB vs the CPU reference, {vs_r8:.1} dB vs R8 tiles",
                    mode.name()
                );
                assert!(vs_r8 >= 50.0, "{name} {} {az}/{el}: packed vs R8 tiles {vs_r8:.1} dB", mode.name());
                // Marschner–Lobb quantized to 8 bits, iso: the first hit
                // of a smooth field moves with the sampler's 8-bit filter
                // weights (R8 tiles give the same frame, 71 dB apart, and
                // 34.7 dB against the f32 interpolation of the CPU): the
                // packing is checked against R8 tiles above.
                if !(*name == "marschner-lobb-f32" && mode == RenderMode::Iso) {
                    assert!(db >= 35.0, "{name} {} {az}/{el}: packed {db:.1} dB vs the CPU reference", mode.name());
                }
                if *name == "steps-u8" && mode != RenderMode::Iso {
                    let src = psnr_rgb8(&got, &mobivis_bake::raycast::render(vol, &s));
                    assert!(src >= 40.0, "steps {} {az}/{el}: {src:.1} dB vs the source (bleeding?)", mode.name());
                }
            }
        }
    }
}
