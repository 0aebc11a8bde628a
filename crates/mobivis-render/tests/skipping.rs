//! Empty-space skipping: the GPU frame with skipping against the frame
//! without (max difference ≤ 2/255, composite and iso, 3D texture and
//! mosaic), the CPU twin against the CPU reference, and the samples saved
//! on the real CT with `ct-bone` (≥ 3× fewer).

use mobivis_bake::metrics::max_diff_rgb8;
use mobivis_bake::raycast::{Skip, render_skipping};
use mobivis_data::bricks::{BRICK, BrickGrid};
use mobivis_data::{Camera, Orbit, RenderMode, TransferFunction, Volume, synthetic};
use mobivis_gpu::{Gpu, test_gpu};
use mobivis_render::volume::SkipTexture;
use mobivis_render::{VolumeRaycaster, VolumeTexture};

#[path = "support/settings.rs"]
mod settings;
use settings::{Extra, gpu_frame, orbit_camera, paths, settings};

#[path = "support/data.rs"]
mod data;

/// The texture's quantization step in value units (the occupancy margin).
fn margin(tex: &VolumeTexture) -> f32 {
    let (lo, hi) = tex.range;
    (hi - lo) / (1u64 << tex.encoding.bits.min(16)) as f32
}

/// GPU frames with and without skipping, and the CPU twin's samples.
fn check(gpu: &Gpu, c: &VolumeRaycaster, name: &str, vol: &Volume, s: &mobivis_data::RaycastSettings) -> (u64, u64) {
    let grid = BrickGrid::build(vol, BRICK);
    let mut counts = (0, 0);
    for path in paths(gpu) {
        let tex = VolumeTexture::upload_path(gpu, vol, path).unwrap();
        let occ = grid.occupancy(s, tex.range, margin(&tex)).unwrap();
        let skip = SkipTexture::new(gpu, &grid, &occ).unwrap();
        let with = gpu_frame(gpu, c, &tex, s, Extra { skip: Some(&skip), ..Default::default() });
        let without = gpu_frame(gpu, c, &tex, s, Extra::default());
        let m = max_diff_rgb8(&with, &without);
        assert!(m <= 2, "{name} {path:?} {}: skipping changed the image by {m}/255", s.mode.name());
        // The CPU twin: the same image, fewer samples.
        let (cpu_with, n_with) = render_skipping(vol, s, vol.range(), Some(Skip { grid: &grid, occupancy: &occ }));
        let (cpu_without, n_without) = render_skipping(vol, s, vol.range(), None);
        let mc = max_diff_rgb8(&cpu_with, &cpu_without);
        assert!(mc <= 2, "{name} {}: the CPU twin's skipping changed the image by {mc}/255", s.mode.name());
        assert!(n_with <= n_without);
        counts = (n_with, n_without);
        eprintln!("{name} {path:?} {}: max diff {m}, samples {n_with} of {n_without}", s.mode.name());
    }
    counts
}

#[test]
fn skipping_empty_bricks_keeps_the_image() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    for (name, vol) in [("shepp-logan", synthetic::shepp_logan(48)), ("sphere", synthetic::sphere(40, 0.45, 220, 0))] {
        for (az, el, ortho) in [(35.0, 20.0, false), (100.0, -40.0, true)] {
            let cam = orbit_camera(&vol, az, el, 1.0, ortho);
            for mode in [RenderMode::Composite, RenderMode::Iso] {
                for jitter in [false, true] {
                    let s = settings(&vol, mode, cam, 64, jitter);
                    let (w, wo) = check(&gpu, &c, name, &vol, &s);
                    if name == "sphere" {
                        assert!(wo > 2 * w, "{name}: {w} of {wo} samples (the ball fills a tenth of the box)");
                    }
                }
            }
        }
    }
    // The projections do not skip.
    let vol = synthetic::sphere(8, 0.5, 200, 0);
    let cam = Camera::orbit(vol.anatomical_axes(), vol.extent(), Orbit::default(), false, 1.0);
    assert!(
        BrickGrid::build(&vol, BRICK)
            .occupancy(&settings(&vol, RenderMode::Mip, cam, 8, false), vol.range(), 0.0)
            .is_none()
    );
}

#[test]
fn skipping_on_the_real_ct_saves_three_quarters_of_the_samples() {
    let Some(gpu) = test_gpu() else { return };
    let Some(dir) = data::data_dir("volumes") else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = mobivis_io::read_volume(&dir.join("volumes/cranium_ct.nhdr"), &Default::default()).unwrap();
    let cam = orbit_camera(&vol, 30.0, 15.0, 1.0, false);
    let mut s = settings(&vol, RenderMode::Composite, cam, 96, true);
    s.tf = TransferFunction::preset("ct-bone").unwrap();
    let (w, wo) = check(&gpu, &c, "ct ct-bone", &vol, &s);
    let ratio = wo as f64 / w as f64;
    eprintln!("CT ct-bone: {ratio:.2}× fewer samples");
    assert!(ratio >= 3.0, "CT with ct-bone: only {ratio:.2}× fewer samples");
}
