//! Clipping, compositing with opaque geometry and the value × gradient
//! transfer function (gradient opacity), on the GPU against the CPU
//! reference (every mode, 3D texture and mosaic), and against closed
//! forms: a crop box or plane at x = 0 seen along z leaves the kept half of
//! the image exactly as without clipping and the other half empty; geometry
//! in front of the volume hides it entirely; geometry through its middle
//! stops the rays there.

use glam::Vec3;
use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_bake::raycast::render_with;
use mobivis_data::raycast::{Backdrop, Clip, ClipPlane};
use mobivis_data::{Camera, RaycastSettings, RenderMode, ViewAxis, Volume, synthetic};
use mobivis_gpu::test_gpu;
use mobivis_render::volume::BackdropTexture;
use mobivis_render::{VolumeRaycaster, VolumeTexture};

#[path = "support/settings.rs"]
mod settings;
use settings::{Extra, gpu_frame, orbit_camera, paths, settings};

/// The fraction of pixels where `a` and `b` differ by more than 4/255.
fn changed_fraction(a: &[u8], b: &[u8]) -> f64 {
    let n = a.chunks(4).zip(b.chunks(4)).filter(|(p, q)| (0..3).any(|c| p[c].abs_diff(q[c]) > 4)).count();
    n as f64 / (a.len() / 4) as f64
}

fn cpu_frame(vol: &Volume, s: &RaycastSettings, backdrop: Option<&Backdrop>) -> Vec<u8> {
    render_with(vol, s, vol.range(), None, backdrop).0
}

/// The kept x ≤ 0 half, as a crop box and as a plane.
fn half_clips(vol: &Volume) -> [Clip; 2] {
    let h = vol.extent() * 0.5;
    let crop = Clip { crop: Some((-h, Vec3::new(0.0, h.y, h.z))), planes: vec![] };
    let plane = Clip { crop: None, planes: vec![ClipPlane::through(Vec3::ZERO, Vec3::new(-1.0, 0.0, 0.0)).unwrap()] };
    [crop, plane]
}

#[test]
fn a_half_clip_keeps_one_half_exactly_and_empties_the_other() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(48);
    for mode in RenderMode::ALL {
        let mut s = settings(&vol, mode, Camera::exact_view(ViewAxis::PosZ, vol.extent()), 48, false);
        let full = cpu_frame(&vol, &s, None);
        for clip in half_clips(&vol) {
            s.clip = clip.clone();
            let cpu = cpu_frame(&vol, &s, None);
            // Image column i is voxel column i (x grows to the right).
            for y in 0..48usize {
                for x in 0..48usize {
                    let i = (y * 48 + x) * 4;
                    if x < 24 {
                        assert_eq!(cpu[i..i + 3], full[i..i + 3], "{mode:?} {clip:?}: kept pixel ({x}, {y}) changed");
                    } else {
                        assert_eq!(cpu[i..i + 3], [0, 0, 0], "{mode:?} {clip:?}: clipped pixel ({x}, {y}) not empty");
                    }
                }
            }
            assert!(full[24 * 4 * 48 + 30 * 4] > 0 || mode == RenderMode::MinIp, "{mode:?}: the test needs content");
            for path in paths(&gpu) {
                let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
                let got = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
                let psnr = psnr_rgb8(&got, &cpu);
                assert!(psnr >= 35.0, "{mode:?} {path:?} {clip:?}: GPU vs CPU {psnr:.1} dB");
                let right: u32 = (0..48 * 48)
                    .filter(|p| p % 48 >= 24)
                    .map(|p| got[p * 4..p * 4 + 3].iter().map(|&v| v as u32).sum::<u32>())
                    .sum();
                assert_eq!(right, 0, "{mode:?} {path:?}: the GPU drew in the clipped half");
            }
        }
    }
}

#[test]
fn oblique_planes_and_a_crop_box_match_the_cpu_reference() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(40);
    let h = vol.extent() * 0.5;
    let clip = Clip {
        crop: Some((Vec3::new(-h.x, -0.6 * h.y, -h.z), Vec3::new(0.8 * h.x, h.y, 0.7 * h.z))),
        planes: vec![
            ClipPlane::through(Vec3::new(0.1, 0.0, 0.0) * h, Vec3::new(0.3, 1.0, 0.2)).unwrap(),
            ClipPlane::through(Vec3::ZERO, Vec3::new(-0.5, 0.2, -1.0)).unwrap(),
            ClipPlane::through(Vec3::new(0.0, 0.0, -0.3) * h, Vec3::new(0.0, 0.0, 1.0)).unwrap(),
        ],
    };
    for (az, el, ortho) in [(35.0, 20.0, false), (120.0, -30.0, true)] {
        let cam = orbit_camera(&vol, az, el, 1.0, ortho);
        for mode in RenderMode::ALL {
            let mut s = settings(&vol, mode, cam, 64, true);
            let unclipped = cpu_frame(&vol, &s, None);
            s.clip = clip.clone();
            let cpu = cpu_frame(&vol, &s, None);
            let changed = changed_fraction(&cpu, &unclipped);
            assert!(changed > 0.01, "{mode:?}: clipping changed only {:.1} % of the CPU image", changed * 100.0);
            for path in paths(&gpu) {
                let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
                let got = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
                let psnr = psnr_rgb8(&got, &cpu);
                eprintln!("clip {mode:?} {path:?} az {az}: {psnr:.1} dB ({:.0} % of pixels clipped)", changed * 100.0);
                assert!(psnr >= 35.0, "{mode:?} {path:?} az {az}: GPU vs CPU {psnr:.1} dB");
            }
        }
    }
}

#[test]
fn opaque_geometry_stops_rays_and_shows_behind_the_volume() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(40);
    let cam = orbit_camera(&vol, 25.0, 10.0, 1.0, false);
    let size = 64u32;
    let eye_to_centre = cam.ray_params(size, size).forward.dot(-cam.ray_params(size, size).eye);
    // A colourful wall through the middle of the volume, at half the
    // backdrop resolution (sampled nearest), and one in front of everything.
    let wall = |depth: f32| {
        let (w, h) = (size / 2, size / 2);
        Backdrop {
            width: w,
            height: h,
            depth: vec![depth; (w * h) as usize],
            color: (0..w * h).map(|i| [(i % w * 8) as u8, (i / w * 8) as u8, 180, 255]).collect(),
        }
    };
    for mode in RenderMode::ALL {
        let s = settings(&vol, mode, cam, size, false);
        let plain = cpu_frame(&vol, &s, None);
        let front = wall(1e-3);
        let hidden = cpu_frame(&vol, &s, Some(&front));
        for py in 0..size {
            for px in 0..size {
                let i = ((py * size + px) * 4) as usize;
                let b = front.color[front.texel(px, py, size, size)];
                assert_eq!(hidden[i..i + 3], b[..3], "{mode:?}: the volume shows through a wall in front");
            }
        }
        let middle = wall(eye_to_centre);
        let cpu = cpu_frame(&vol, &s, Some(&middle));
        let changed = changed_fraction(&cpu, &plain);
        assert!(changed > 0.02, "{mode:?}: the wall changed only {:.1} % of the CPU image", changed * 100.0);
        for path in paths(&gpu) {
            let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
            for (b, want, what) in [(&front, &hidden, "in front"), (&middle, &cpu, "through the middle")] {
                let bt = BackdropTexture::new(&gpu, b).unwrap();
                let got = gpu_frame(&gpu, &c, &tex, &s, Extra { backdrop: Some(&bt), ..Default::default() });
                let psnr = psnr_rgb8(&got, want);
                eprintln!("backdrop {what} {mode:?} {path:?}: {psnr:.1} dB");
                if what == "in front" {
                    assert!(
                        max_diff_rgb8(&got, want) == 0,
                        "{mode:?} {path:?}: the GPU shows the volume through the wall"
                    );
                } else {
                    assert!(psnr >= 35.0, "{mode:?} {path:?} {what}: GPU vs CPU {psnr:.1} dB");
                }
            }
        }
    }
    // Bad backdrops are errors, not panics.
    let bad = Backdrop { width: 4, height: 4, depth: vec![1.0; 3], color: vec![[0; 4]; 16] };
    assert!(BackdropTexture::new(&gpu, &bad).is_err());
}

#[test]
fn gradient_opacity_matches_the_cpu_reference_and_fades_flat_regions() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(40);
    let cam = orbit_camera(&vol, 30.0, 15.0, 1.0, false);
    let (lo, hi) = vol.range();
    for shade in [false, true] {
        let mut s = settings(&vol, RenderMode::Composite, cam, 64, false);
        s.tf.shade = shade;
        let plain = cpu_frame(&vol, &s, None);
        // Opaque only where the value changes by a tenth of its range per
        // voxel or more: the ellipsoids' interiors go, their boundaries stay.
        let g = (hi - lo) / vol.spacing().min_element();
        s.tf.gradient_opacity = vec![[0.0, 0.0], [0.02 * g, 0.0], [0.1 * g, 1.0]];
        let cpu = cpu_frame(&vol, &s, None);
        let changed = changed_fraction(&cpu, &plain);
        assert!(changed > 0.05, "shade {shade}: gradient opacity changed only {:.1} %", changed * 100.0);
        for path in paths(&gpu) {
            let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
            let got = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
            let psnr = psnr_rgb8(&got, &cpu);
            eprintln!("gradient opacity shade {shade} {path:?}: {psnr:.1} dB ({:.0} % changed)", changed * 100.0);
            assert!(psnr >= 35.0, "shade {shade} {path:?}: GPU vs CPU {psnr:.1} dB");
        }
    }
}
