//! Block-compressed volumes: for every format the adapter samples (on the
//! mosaic, and in 3D textures where the adapter allows sliced-3D blocks),
//! the GPU's frames of the compressed texture against the CPU reference
//! ray caster run on the CPU decoder's voxels — so what is tested is the
//! GPU's block decoding, the tile padding and the channel weights, not the
//! encoder's loss (measured against the source separately, and reported).

use mobivis_bake::compress::slice_codec;
use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_data::gpu_volume::{Compress, VolumeAsset, VolumeCodec, VolumeLayout, VolumeRequest};
use mobivis_data::{Camera, Lighting, Orbit, RaycastSettings, RenderMode, TransferFunction, Volume, synthetic};
use mobivis_gpu::{Gpu, OffscreenTarget, test_gpu};
use mobivis_render::volume::{VolumePath, plan, volume_caps};
use mobivis_render::{VolumeRaycaster, VolumeTexture, render_volume_frame};

fn settings(vol: &Volume, mode: RenderMode, camera: Camera, size: u32) -> RaycastSettings {
    let (lo, hi) = vol.range();
    let tf = TransferFunction::from_json(
        r#"{"name":"test","units":"normalized",
            "color":[[0,0.1,0.1,0.4],[0.3,0.9,0.4,0.2],[0.6,1,0.9,0.7],[1,1,1,1]],
            "opacity":[[0,0],[0.15,0],[0.3,0.15],[0.6,0.5],[1,0.9]]}"#,
    )
    .unwrap();
    RaycastSettings {
        mode,
        camera,
        width: size,
        height: size,
        step: 0.5 * vol.spacing().min_element(),
        step_voxels: 0.5,
        jitter: false,
        window: (lo, hi),
        iso: lo + 0.45 * (hi - lo),
        iso_color: [0.95, 0.9, 0.8],
        tf,
        lighting: Lighting::default(),
    }
}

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
    let lut = caster.lut_texture(gpu, tex, s).unwrap();
    let target = OffscreenTarget::new(gpu, s.width, s.height, "test frame").unwrap();
    render_volume_frame(gpu, caster, tex, &lut, s, &target).unwrap();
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
        let req = VolumeRequest { path, compress: Compress::Codec(codec), budget: None };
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
            let s = settings(&vol, mode, cam, 64);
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
        let req = VolumeRequest { path, compress: Compress::Codec(codec), budget: None };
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
            let s = settings(&vol, RenderMode::Mip, cam, 48);
            let got = frame(&gpu, &caster, &tex, &s);
            let want = mobivis_bake::raycast::render(&vol, &s);
            let db = psnr_rgb8(&got, &want);
            assert!(db >= 40.0, "{codec} bleed {az}/{el}: {db:.1} dB against the source");
        }
    }
}
